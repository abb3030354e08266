//! Numerical optimisation on fitted surfaces: Derringer–Suich desirability (targets, maximise,
//! minimise, in range; weights and importance) maximised by multi-start Nelder–Mead inside the
//! coded design box, and the non-uniqueness of a target (how much of the box predicts it).
//!
//! Invariants: every returned point lies inside the box; the same objectives, options and seed
//! give the same answer; among equally desirable optima the one nearest the design centre is
//! returned (lowest prediction variance, least extrapolation).
//!
//! Desirability (Derringer & Suich 1980): for a target T with limits L < T < U,
//! `d = ((y − L)/(T − L))^s` below T, `((U − y)/(U − T))^t` above T, 0 outside [L, U]; maximise:
//! `((y − L)/(U − L))^s` (1 above U); minimise: `((U − y)/(U − L))^t` (1 below L); overall `D = (Π dᵢ^{rᵢ})^{1/Σrᵢ}` with
//! importance rᵢ ∈ 1…5. Default limits are the observed range of the response (Design-Expert),
//! widened to include the target.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::coding::actual_point;
use super::error::{DoeError, invalid};
use super::fit::Fit;

/// What a response should do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "goal")]
pub enum Goal {
    Target { target: f64 },
    Maximize,
    Minimize,
    InRange,
}

/// One response's goal on its fitted surface.
#[derive(Debug, Clone)]
pub struct Objective<'a> {
    pub fit: &'a Fit,
    pub goal: Goal,
    pub lower: f64,
    pub upper: f64,
    /// Exponent below the target (or for maximise).
    pub lower_weight: f64,
    /// Exponent above the target (or for minimise).
    pub upper_weight: f64,
    /// 1…5.
    pub importance: u8,
}

impl<'a> Objective<'a> {
    fn with_goal(fit: &'a Fit, goal: Goal) -> Objective<'a> {
        let lo = fit.observed.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = fit
            .observed
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = match goal {
            Goal::Target { target } => (lo.min(target), hi.max(target)),
            _ => (lo, hi),
        };
        Objective {
            fit,
            goal,
            lower: lo,
            upper: hi,
            lower_weight: 1.0,
            upper_weight: 1.0,
            importance: 3,
        }
    }
    /// Bring the response to `target`.
    pub fn target(fit: &'a Fit, target: f64) -> Objective<'a> {
        Objective::with_goal(fit, Goal::Target { target })
    }
    pub fn maximize(fit: &'a Fit) -> Objective<'a> {
        Objective::with_goal(fit, Goal::Maximize)
    }
    pub fn minimize(fit: &'a Fit) -> Objective<'a> {
        Objective::with_goal(fit, Goal::Minimize)
    }
    pub fn in_range(fit: &'a Fit, lower: f64, upper: f64) -> Objective<'a> {
        Objective::with_goal(fit, Goal::InRange).limits(lower, upper)
    }
    /// Desirability limits (the response range over which d > 0).
    pub fn limits(mut self, lower: f64, upper: f64) -> Objective<'a> {
        self.lower = lower;
        self.upper = upper;
        self
    }
    /// Same exponent on both sides.
    pub fn weight(mut self, w: f64) -> Objective<'a> {
        self.lower_weight = w;
        self.upper_weight = w;
        self
    }
    pub fn importance(mut self, r: u8) -> Objective<'a> {
        self.importance = r;
        self
    }

    fn validate(&self, i: usize) -> Result<(), DoeError> {
        let field = format!("objectives[{i}]");
        if !(self.lower.is_finite() && self.upper.is_finite() && self.lower < self.upper) {
            return Err(invalid(
                format!("{field}.limits"),
                format!(
                    "need finite lower < upper, got [{}, {}]",
                    self.lower, self.upper
                ),
            ));
        }
        if let Goal::Target { target } = self.goal
            && !(target >= self.lower && target <= self.upper)
        {
            return Err(invalid(
                format!("{field}.target"),
                format!(
                    "{target} must lie within the limits [{}, {}]",
                    self.lower, self.upper
                ),
            ));
        }
        for (name, w) in [
            ("lower_weight", self.lower_weight),
            ("upper_weight", self.upper_weight),
        ] {
            if !(0.1..=10.0).contains(&w) {
                return Err(invalid(
                    format!("{field}.{name}"),
                    format!("must lie in [0.1, 10], got {w}"),
                ));
            }
        }
        if !(1..=5).contains(&self.importance) {
            return Err(invalid(
                format!("{field}.importance"),
                format!("must be 1 to 5, got {}", self.importance),
            ));
        }
        Ok(())
    }

    /// Individual desirability of a response value.
    pub fn desirability_of(&self, y: f64) -> f64 {
        let (l, u) = (self.lower, self.upper);
        match self.goal {
            Goal::Maximize if y >= u => return 1.0,
            Goal::Minimize if y <= l => return 1.0,
            _ if !(y >= l && y <= u) => return 0.0,
            _ => {}
        }
        match self.goal {
            Goal::Target { target } => {
                if y < target {
                    ((y - l) / (target - l)).powf(self.lower_weight)
                } else if y > target {
                    ((u - y) / (u - target)).powf(self.upper_weight)
                } else {
                    1.0
                }
            }
            Goal::Maximize => ((y - l) / (u - l)).powf(self.lower_weight),
            Goal::Minimize => ((u - y) / (u - l)).powf(self.upper_weight),
            Goal::InRange => 1.0,
        }
    }

    /// Distance outside the limits relative to their width (0 inside): guides the search where
    /// every desirability is 0.
    fn violation(&self, y: f64) -> f64 {
        let below = if self.goal == Goal::Minimize {
            0.0
        } else {
            (self.lower - y).max(0.0)
        };
        let above = if self.goal == Goal::Maximize {
            0.0
        } else {
            (y - self.upper).max(0.0)
        };
        (below + above) / (self.upper - self.lower)
    }
}

/// Search settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Options {
    /// Number of Nelder–Mead starts (the centre, then seeded uniform points in the box).
    pub starts: usize,
    pub seed: u64,
    /// Coded bounds of the search box (default the design cube [−1, 1]ᵏ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Vec<[f64; 2]>>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            starts: 40,
            seed: 1,
            bounds: None,
        }
    }
}

/// A response at the optimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedResponse {
    pub response: String,
    #[serde(flatten)]
    pub goal: Goal,
    pub value: f64,
    pub desirability: f64,
}

/// The best settings found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    pub factors: Vec<String>,
    pub coded: Vec<f64>,
    pub actual: Vec<f64>,
    pub predictions: Vec<PredictedResponse>,
    /// Overall desirability D ∈ [0, 1].
    pub desirability: f64,
    /// Distinct local optima found from the starts, best first (at most 10).
    pub solutions: Vec<Solution>,
}

/// One local optimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    pub coded: Vec<f64>,
    pub actual: Vec<f64>,
    pub desirability: f64,
}

struct Problem<'o, 'f> {
    objectives: &'o [Objective<'f>],
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Problem<'_, '_> {
    fn clamp(&self, x: &mut [f64]) {
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.lo[i], self.hi[i]);
        }
    }
    fn overall(&self, x: &[f64]) -> f64 {
        let total: f64 = self.objectives.iter().map(|o| o.importance as f64).sum();
        let mut log = 0.0;
        for o in self.objectives {
            let d = o.desirability_of(o.fit.value(x));
            if d <= 0.0 {
                return 0.0;
            }
            log += o.importance as f64 * d.ln();
        }
        (log / total).exp()
    }
    /// Minimised by Nelder–Mead: −D where D > 0, otherwise the total limit violation.
    fn cost(&self, x: &[f64]) -> f64 {
        let d = self.overall(x);
        if d > 0.0 {
            -d
        } else {
            self.objectives
                .iter()
                .map(|o| o.violation(o.fit.value(x)))
                .sum::<f64>()
        }
    }
}

/// Nelder–Mead (standard coefficients 1, 2, ½, ½) with every vertex clamped into the box.
fn nelder_mead(p: &Problem, start: &[f64], scale: f64) -> (Vec<f64>, f64) {
    let k = start.len();
    let mut simplex: Vec<Vec<f64>> = vec![start.to_vec()];
    for i in 0..k {
        let mut v = start.to_vec();
        let span = p.hi[i] - p.lo[i];
        v[i] += if v[i] + scale * span <= p.hi[i] {
            scale * span
        } else {
            -scale * span
        };
        p.clamp(&mut v);
        simplex.push(v);
    }
    let mut f: Vec<f64> = simplex.iter().map(|v| p.cost(v)).collect();
    for _ in 0..4000 {
        let mut order: Vec<usize> = (0..=k).collect();
        order.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        f = order.iter().map(|&i| f[i]).collect();
        let size = simplex
            .iter()
            .skip(1)
            .map(|v| {
                v.iter()
                    .zip(&simplex[0])
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if (f[k] - f[0]).abs() < 1e-14 && size < 1e-10 {
            break;
        }
        let centroid: Vec<f64> = (0..k)
            .map(|j| simplex[..k].iter().map(|v| v[j]).sum::<f64>() / k as f64)
            .collect();
        let along = |t: f64| {
            let mut v: Vec<f64> = (0..k)
                .map(|j| centroid[j] + t * (simplex[k][j] - centroid[j]))
                .collect();
            p.clamp(&mut v);
            v
        };
        let xr = along(-1.0);
        let fr = p.cost(&xr);
        if fr < f[0] {
            let xe = along(-2.0);
            let fe = p.cost(&xe);
            if fe < fr {
                simplex[k] = xe;
                f[k] = fe;
            } else {
                simplex[k] = xr;
                f[k] = fr;
            }
        } else if fr < f[k - 1] {
            simplex[k] = xr;
            f[k] = fr;
        } else {
            let (xc, fc) = if fr < f[k] {
                let x = along(-0.5);
                let c = p.cost(&x);
                (x, c)
            } else {
                let x = along(0.5);
                let c = p.cost(&x);
                (x, c)
            };
            if fc < f[k].min(fr) {
                simplex[k] = xc;
                f[k] = fc;
            } else {
                for i in 1..=k {
                    let v: Vec<f64> = (0..k)
                        .map(|j| simplex[0][j] + 0.5 * (simplex[i][j] - simplex[0][j]))
                        .collect();
                    f[i] = p.cost(&v);
                    simplex[i] = v;
                }
            }
        }
    }
    let best = (0..=k).min_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap_or(0);
    (simplex[best].clone(), f[best])
}

fn check_same_factors(objectives: &[Objective]) -> Result<(), DoeError> {
    let first = objectives
        .first()
        .ok_or_else(|| invalid("objectives", "at least one objective is needed"))?;
    for (i, o) in objectives.iter().enumerate() {
        if o.fit.factors != first.fit.factors {
            return Err(invalid(
                format!("objectives[{i}]"),
                format!(
                    "response {} was fitted on other factors than {}",
                    o.fit.response, first.fit.response
                ),
            ));
        }
    }
    Ok(())
}

fn bounds(k: usize, opts_bounds: &Option<Vec<[f64; 2]>>) -> Result<(Vec<f64>, Vec<f64>), DoeError> {
    match opts_bounds {
        None => Ok((vec![-1.0; k], vec![1.0; k])),
        Some(b) => {
            if b.len() != k {
                return Err(invalid(
                    "options.bounds",
                    format!("{} bounds for {k} factors", b.len()),
                ));
            }
            if let Some(i) = b
                .iter()
                .position(|[l, h]| !(l.is_finite() && h.is_finite() && l < h))
            {
                return Err(invalid(
                    format!("options.bounds[{i}]"),
                    format!("need finite lower < upper, got {:?}", b[i]),
                ));
            }
            Ok((
                b.iter().map(|x| x[0]).collect(),
                b.iter().map(|x| x[1]).collect(),
            ))
        }
    }
}

/// Maximise the overall desirability of `objectives` (all fitted on the same factors).
pub fn desirability(objectives: &[Objective], opts: &Options) -> Result<Optimum, DoeError> {
    check_same_factors(objectives)?;
    for (i, o) in objectives.iter().enumerate() {
        o.validate(i)?;
    }
    if opts.starts == 0 {
        return Err(invalid("options.starts", "must be at least 1"));
    }
    let factors = &objectives[0].fit.factors;
    let k = factors.len();
    let (lo, hi) = bounds(k, &opts.bounds)?;
    let problem = Problem {
        objectives,
        lo: lo.clone(),
        hi: hi.clone(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut found: Vec<(Vec<f64>, f64)> = Vec::new();
    for s in 0..opts.starts {
        let start: Vec<f64> = if s == 0 {
            (0..k).map(|i| (lo[i] + hi[i]) / 2.0).collect()
        } else {
            (0..k).map(|i| rng.gen_range(lo[i]..=hi[i])).collect()
        };
        let (x, _) = nelder_mead(&problem, &start, 0.1);
        // Restart once from the result to escape a collapsed simplex.
        let (x, _) = nelder_mead(&problem, &x, 0.02);
        found.push((x.clone(), problem.overall(&x)));
    }
    let best_d = found.iter().map(|s| s.1).fold(0.0, f64::max);
    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>();
    found.sort_by(|a, b| {
        let tie = (a.1 - b.1).abs() <= 1e-9 * best_d.max(1e-12);
        if tie {
            norm(&a.0).total_cmp(&norm(&b.0))
        } else {
            b.1.total_cmp(&a.1)
        }
    });
    let mut distinct: Vec<(Vec<f64>, f64)> = Vec::new();
    for s in found {
        if distinct.iter().all(|d| {
            d.0.iter()
                .zip(&s.0)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                > 1e-3
        }) {
            distinct.push(s);
        }
    }
    let (coded, d) = distinct[0].clone();
    let predictions = objectives
        .iter()
        .map(|o| {
            let value = o.fit.value(&coded);
            PredictedResponse {
                response: o.fit.response.clone(),
                goal: o.goal,
                value,
                desirability: o.desirability_of(value),
            }
        })
        .collect();
    Ok(Optimum {
        factors: factors.iter().map(|f| f.name.clone()).collect(),
        actual: actual_point(factors, &coded),
        coded,
        predictions,
        desirability: d,
        solutions: distinct
            .into_iter()
            .take(10)
            .map(|(x, d)| Solution {
                actual: actual_point(factors, &x),
                coded: x,
                desirability: d,
            })
            .collect(),
    })
}

/// A response target with the tolerance within which a prediction counts as meeting it.
#[derive(Debug, Clone)]
pub struct TargetTolerance<'a> {
    pub fit: &'a Fit,
    pub target: f64,
    pub tolerance: f64,
}

/// Range of one factor over the settings that meet every target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FactorSpread {
    pub factor: String,
    /// NaN (JSON `null`) when no setting meets the targets.
    #[serde(deserialize_with = "range_or_nan")]
    pub coded: [f64; 2],
    #[serde(deserialize_with = "range_or_nan")]
    pub actual: [f64; 2],
    /// Share of the factor's box range spanned, 0…1.
    pub fraction_of_range: f64,
}

/// A stored range whose ends JSON wrote as `null` (NaN: nothing met the targets) reads back as NaN.
fn range_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let [a, b] = <[Option<f64>; 2]>::deserialize(d)?;
    Ok([a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)])
}

/// How non-unique the answer to "which settings give these targets?" is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSet {
    pub targets: Vec<(String, f64, f64)>,
    /// Grid points per factor of the search.
    pub grid_per_factor: usize,
    pub grid_points: usize,
    pub matching_points: usize,
    /// Share of the box volume whose prediction meets every target.
    pub fraction_of_box: f64,
    pub factors: Vec<FactorSpread>,
    /// True when the matching settings span at least half of every factor's range.
    pub covers_most_of_box: bool,
    pub summary: String,
}

/// Scan the box on a regular grid (≤ 200 000 points, ≤ 41 per factor) and report the range of
/// each factor over the grid points whose predictions are within tolerance of every target.
pub fn target_set(
    targets: &[TargetTolerance],
    bounds_opt: &Option<Vec<[f64; 2]>>,
) -> Result<TargetSet, DoeError> {
    let first = targets
        .first()
        .ok_or_else(|| invalid("targets", "at least one target is needed"))?;
    for (i, t) in targets.iter().enumerate() {
        if t.fit.factors != first.fit.factors {
            return Err(invalid(
                format!("targets[{i}]"),
                "fitted on other factors than the first target",
            ));
        }
        if !(t.tolerance > 0.0 && t.tolerance.is_finite() && t.target.is_finite()) {
            return Err(invalid(
                format!("targets[{i}].tolerance"),
                format!("must be positive and finite, got {}", t.tolerance),
            ));
        }
    }
    let factors = &first.fit.factors;
    let k = factors.len();
    let (lo, hi) = bounds(k, bounds_opt)?;
    let m = ((200_000f64).powf(1.0 / k as f64).floor() as usize).clamp(2, 41);
    let total = m.pow(k as u32);
    let mut min = vec![f64::INFINITY; k];
    let mut max = vec![f64::NEG_INFINITY; k];
    let mut matching = 0usize;
    let mut x = vec![0.0; k];
    for idx in 0..total {
        let mut r = idx;
        for i in 0..k {
            x[i] = lo[i] + (hi[i] - lo[i]) * (r % m) as f64 / (m - 1) as f64;
            r /= m;
        }
        if targets
            .iter()
            .all(|t| (t.fit.value(&x) - t.target).abs() <= t.tolerance)
        {
            matching += 1;
            for i in 0..k {
                min[i] = min[i].min(x[i]);
                max[i] = max[i].max(x[i]);
            }
        }
    }
    let spreads: Vec<FactorSpread> = (0..k)
        .map(|i| {
            let (a, b) = if matching > 0 {
                (min[i], max[i])
            } else {
                (f64::NAN, f64::NAN)
            };
            FactorSpread {
                factor: factors[i].name.clone(),
                coded: [a, b],
                actual: [factors[i].actual(a), factors[i].actual(b)],
                fraction_of_range: if matching > 0 {
                    (b - a) / (hi[i] - lo[i])
                } else {
                    0.0
                },
            }
        })
        .collect();
    let least = spreads
        .iter()
        .map(|s| s.fraction_of_range)
        .fold(f64::INFINITY, f64::min);
    let covers = matching > 0 && least >= 0.5;
    let what: Vec<String> = targets
        .iter()
        .map(|t| {
            let v = crate::plot::format_value;
            format!("{} = {} ± {}", t.fit.response, v(t.target), v(t.tolerance))
        })
        .collect();
    let summary = if matching == 0 {
        format!(
            "no grid setting predicts {} (grid of {m} per factor)",
            what.join(" and ")
        )
    } else {
        let spans: Vec<String> = spreads
            .iter()
            .map(|s| format!("{} {:.0} %", s.factor, 100.0 * s.fraction_of_range))
            .collect();
        let verdict = if covers {
            "the targets do not pin the factors: settings meeting them span most of the design box, so the optimum is one choice among many"
        } else {
            "the targets confine the factors to part of the box"
        };
        format!(
            "{:.1} % of the box predicts {}; ranges spanned: {}; {verdict}",
            100.0 * matching as f64 / total as f64,
            what.join(" and "),
            spans.join(", ")
        )
    };
    Ok(TargetSet {
        targets: targets
            .iter()
            .map(|t| (t.fit.response.clone(), t.target, t.tolerance))
            .collect(),
        grid_per_factor: m,
        grid_points: total,
        matching_points: matching,
        fraction_of_box: matching as f64 / total as f64,
        factors: spreads,
        covers_most_of_box: covers,
        summary,
    })
}
