//! Where does a noisy, monotone response meet its target? The sequential stage of a calibration
//! campaign (docs/doe.md, "Sequential stage") asks this along one factor after the one-shot
//! design, because a quadratic over the Box–Behnken box cannot resolve a response that climbs
//! most of its range over a fraction of the box: the angle of repose rises 13° from γ = 0 to
//! 0.6 J/m² and the Korla targets lie inside that first step (docs/repose.md).
//!
//! The search is a stochastic secant with a bracket, on replicated probes:
//!
//! - **Noise.** Each probe is `n` seeds at one setting `t`. The seed variance is pooled over the
//!   probes' within-probe scatter, shrunk towards a prior `prior_sd` with 2 degrees of freedom
//!   (`s² = (SS + 2 s₀²)/(dof + 2)`) so that the first probes, with few replicates, neither trust
//!   a lucky small scatter nor stall without one.
//! - **Local line.** Around the most target-like probe `c` (smallest |ȳ − target| in standard
//!   errors) the up to three nearest probes, and the two bracket ends when there is a bracket,
//!   are fitted by weighted least squares, weights `nᵢ/s²` (the variance of a probe mean). Its
//!   slope is used when it has the expected sign and is significant (|b| > 2 se(b)); otherwise
//!   the prior slope of the one-shot fit stands in, through the local probes' means carried to
//!   `c` along it and averaged (weights nᵢ), so a well-replicated probe is never ignored. The
//!   next setting is the line's root.
//! - **Bracket.** Probes whose mean lies below the target and probes above it (a setting where no
//!   heap formed on any pour counts as above every target: a standing column is steeper than any
//!   cone) bracket the root; the next setting stays inside the bracket, at least 10 % of its width
//!   from either end, so the bracket shrinks even when the line is poor (the Illinois safeguard of
//!   regula falsi). Without a bracket a move is at most `max_step` (a trust region).
//! - **Ready.** The search asks for verification when the local line puts the target within ±
//!   the tolerance at the next setting with `confidence` — its confidence half-width there is at
//!   most the tolerance — and either the root is bracketed or the next setting is a move of at
//!   most half the tolerance from a probe whose own mean is that precise. Verification
//!   ([`verify`]) is then a fresh set of seeds at that setting, judged on its own.

use serde::{Deserialize, Serialize};

use super::error::{DoeError, invalid};
use super::stats::t_crit;

/// One setting of the searched factor and the finite responses of its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    pub t: f64,
    pub ys: Vec<f64>,
}

/// The question and what is known before any probe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Search {
    pub target: f64,
    /// Half width of the band around the target that counts as meeting it.
    pub tolerance: f64,
    /// The range the factor may take.
    pub bounds: [f64; 2],
    /// d(response)/d(factor) of the one-shot fit at its optimum; its sign is the response's
    /// direction along the factor.
    pub prior_slope: f64,
    /// The largest move from the most target-like probe while the root is not bracketed.
    pub max_step: f64,
    /// Seed standard deviation assumed before replicates measure it.
    pub prior_sd: f64,
    /// Settings where no heap formed on any pour (read as above every target).
    #[serde(default)]
    pub infeasible: Vec<f64>,
    pub confidence: f64,
}

/// A probe setting summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeSummary {
    pub t: f64,
    pub n: usize,
    pub mean: f64,
    /// Standard error of the mean with the pooled seed sd.
    pub se: f64,
}

/// Where the slope of the local line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlopeSource {
    /// The weighted line through the nearby probes.
    Probes,
    /// The one-shot fit's slope at its optimum (too few probes, or their slope not significant).
    Prior,
}

/// The next step of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// The next setting to probe, or to verify when `ready`.
    pub next: f64,
    /// Every probe setting, in order of `t`.
    pub probes: Vec<ProbeSummary>,
    /// Pooled seed standard deviation and its degrees of freedom (replicates only).
    pub seed_sd: f64,
    pub seed_sd_dof: usize,
    pub slope: f64,
    pub slope_source: SlopeSource,
    /// Settings below and above the root, when probes on both sides exist in order.
    pub bracket: Option<[f64; 2]>,
    /// Confidence half-width of the local line's value at `next` (with the prior slope: of the
    /// carried mean of the local probes, valid for the small move it then allows).
    pub half_width_at_next: Option<f64>,
    /// Verify at `next`.
    pub ready: bool,
    /// `next` sits on a bound with the nearest probe there still short of the target beyond
    /// noise: the target is out of the factor's reach.
    pub unreachable: bool,
}

/// The next setting of the search, from every probe so far (pure).
pub fn propose(search: &Search, probes: &[Probe]) -> Result<Proposal, DoeError> {
    check(search)?;
    let mut points: Vec<(f64, Vec<f64>)> = Vec::new();
    for p in probes {
        if !p.t.is_finite() || p.ys.iter().any(|y| !y.is_finite()) {
            return Err(invalid("probes", "settings and responses must be finite"));
        }
        if p.ys.is_empty() {
            continue;
        }
        match points.iter_mut().find(|(t, _)| *t == p.t) {
            Some((_, ys)) => ys.extend(&p.ys),
            None => points.push((p.t, p.ys.clone())),
        }
    }
    if points.is_empty() {
        return Err(invalid(
            "probes",
            "at least one probe with a response is needed",
        ));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (sd, dof) = pooled_sd(&points, search.prior_sd);
    let summaries: Vec<ProbeSummary> = points
        .iter()
        .map(|(t, ys)| ProbeSummary {
            t: *t,
            n: ys.len(),
            mean: mean(ys),
            se: sd / (ys.len() as f64).sqrt(),
        })
        .collect();
    let dir = if search.prior_slope < 0.0 { -1.0 } else { 1.0 };
    let bracket = bracket(search, &summaries, dir);
    let c = summaries
        .iter()
        .min_by(|a, b| {
            let za = (a.mean - search.target).abs() / a.se;
            let zb = (b.mean - search.target).abs() / b.se;
            za.total_cmp(&zb)
        })
        .cloned()
        .ok_or_else(|| invalid("probes", "no probe"))?;
    let local = local_points(&summaries, &c, bracket);
    let line = weighted_line(&local, c.t, sd);
    // With the prior slope every local probe still counts: each mean is carried to `c` along
    // that slope and the carried means are averaged with weights nᵢ.
    let n_local: usize = local.iter().map(|q| q.n).sum();
    let carried = |b: f64| -> f64 {
        local
            .iter()
            .map(|q| q.n as f64 * (q.mean - b * (q.t - c.t)))
            .sum::<f64>()
            / n_local as f64
    };
    let (slope, source, at_c) = match line {
        Some(l) if l.slope * dir > 0.0 && l.slope.abs() > 2.0 * l.se_slope => {
            (l.slope, SlopeSource::Probes, l.intercept)
        }
        _ => (
            search.prior_slope,
            SlopeSource::Prior,
            carried(search.prior_slope),
        ),
    };
    let slope = if slope == 0.0 { dir * 1e-12 } else { slope };
    let raw = c.t + (search.target - at_c) / slope;
    let mut next = match bracket {
        Some([lo, hi]) => {
            let w = hi - lo;
            raw.clamp(lo + 0.1 * w, hi - 0.1 * w)
        }
        None => raw.clamp(c.t - search.max_step, c.t + search.max_step),
    };
    let [blo, bhi] = search.bounds;
    next = next.clamp(blo, bhi);
    // With the prior slope the next setting is a small move from `c` or none: the uncertainty
    // there is that of c's mean (the move's own error is what `small_move` bounds).
    let dof_total = summaries
        .iter()
        .map(|p| p.n)
        .sum::<usize>()
        .saturating_sub(1)
        .max(1);
    let half_width_at_next = match (source, line) {
        (SlopeSource::Probes, Some(l)) => Some(l.half_width(next - c.t, search.confidence)),
        _ => Some(t_crit(search.confidence, dof_total as f64) * sd / (n_local as f64).sqrt()),
    };
    let small_move = (next - c.t).abs() * slope.abs() <= 0.5 * search.tolerance;
    let ready = (small_move || bracket.is_some() && source == SlopeSource::Probes)
        && half_width_at_next.is_some_and(|h| h <= search.tolerance);
    let on_bound = next <= blo || next >= bhi;
    let short = summaries
        .iter()
        .min_by(|a, b| (a.t - next).abs().total_cmp(&(b.t - next).abs()))
        .is_some_and(|p| {
            (p.t - next).abs() <= 1e-9 * (bhi - blo)
                && (p.mean - search.target).abs() > 3.0 * p.se + search.tolerance
        });
    Ok(Proposal {
        next,
        probes: summaries,
        seed_sd: sd,
        seed_sd_dof: dof,
        slope,
        slope_source: source,
        bracket,
        half_width_at_next,
        ready,
        unreachable: bracket.is_none() && on_bound && short,
    })
}

fn check(s: &Search) -> Result<(), DoeError> {
    if !s.target.is_finite() {
        return Err(invalid("target", "must be finite"));
    }
    if !(s.tolerance > 0.0 && s.tolerance.is_finite()) {
        return Err(invalid("tolerance", "must be positive"));
    }
    let [lo, hi] = s.bounds;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(invalid("bounds", "must be finite with low < high"));
    }
    if !(s.max_step > 0.0 && s.max_step.is_finite()) {
        return Err(invalid("max_step", "must be positive"));
    }
    if !(s.prior_sd > 0.0 && s.prior_sd.is_finite()) {
        return Err(invalid("prior_sd", "must be positive"));
    }
    if !s.prior_slope.is_finite() {
        return Err(invalid("prior_slope", "must be finite"));
    }
    if !(s.confidence > 0.5 && s.confidence < 1.0) {
        return Err(invalid("confidence", "must be in (0.5, 1)"));
    }
    Ok(())
}

fn mean(ys: &[f64]) -> f64 {
    ys.iter().sum::<f64>() / ys.len() as f64
}

/// Pooled within-probe sd, shrunk towards `prior` with 2 degrees of freedom; and the replicate
/// degrees of freedom.
fn pooled_sd(points: &[(f64, Vec<f64>)], prior: f64) -> (f64, usize) {
    let (mut ss, mut dof) = (0.0, 0usize);
    for (_, ys) in points {
        let m = mean(ys);
        ss += ys.iter().map(|y| (y - m).powi(2)).sum::<f64>();
        dof += ys.len() - 1;
    }
    (
        ((ss + 2.0 * prior * prior) / (dof as f64 + 2.0)).sqrt(),
        dof,
    )
}

/// The bracket of the root: the largest setting on the near side of the target (below it for a
/// rising response, above it for a falling one) and the smallest on the far side, if they are in
/// order (noise can put a near-side probe past a far-side one; then there is no bracket). An
/// infeasible setting reads as a response above every target.
fn bracket(search: &Search, p: &[ProbeSummary], dir: f64) -> Option<[f64; 2]> {
    let near = |y: f64| (y - search.target) * dir < 0.0;
    let (mut near_t, mut far_t): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for q in p {
        if near(q.mean) {
            near_t.push(q.t);
        } else {
            far_t.push(q.t);
        }
    }
    if dir > 0.0 {
        far_t.extend(&search.infeasible);
    } else {
        near_t.extend(&search.infeasible);
    }
    let lo = near_t.into_iter().fold(f64::NEG_INFINITY, f64::max);
    let hi = far_t.into_iter().fold(f64::INFINITY, f64::min);
    (lo.is_finite() && hi.is_finite() && lo < hi).then_some([lo, hi])
}

/// Up to three probes nearest to `c` in the setting, plus the bracket ends.
fn local_points(
    p: &[ProbeSummary],
    c: &ProbeSummary,
    bracket: Option<[f64; 2]>,
) -> Vec<ProbeSummary> {
    let mut by_distance: Vec<&ProbeSummary> = p.iter().collect();
    by_distance.sort_by(|a, b| (a.t - c.t).abs().total_cmp(&(b.t - c.t).abs()));
    let mut local: Vec<ProbeSummary> = by_distance.into_iter().take(3).cloned().collect();
    if let Some([lo, hi]) = bracket {
        for end in [lo, hi] {
            if !local.iter().any(|q| q.t == end)
                && let Some(q) = p.iter().find(|q| q.t == end)
            {
                local.push(q.clone());
            }
        }
    }
    local
}

/// A weighted straight line `y = intercept + slope · (t − centre)`.
#[derive(Debug, Clone, Copy)]
struct Line {
    intercept: f64,
    slope: f64,
    se_slope: f64,
    /// Σ wᵢ (xᵢ − x̄)², Σ wᵢ, x̄, the sd and the residual degrees of freedom for intervals.
    sxx: f64,
    sw: f64,
    xbar: f64,
    sd: f64,
    dof: f64,
}

impl Line {
    /// Confidence half-width of the line's value at `x` (offset from the centre).
    fn half_width(&self, x: f64, confidence: f64) -> f64 {
        let se = self.sd * (1.0 / self.sw + (x - self.xbar).powi(2) / self.sxx).sqrt();
        t_crit(confidence, self.dof.max(1.0)) * se
    }
}

/// Weighted least squares on probe means with weights nᵢ (variance s²/nᵢ); `None` with fewer
/// than two settings.
fn weighted_line(p: &[ProbeSummary], centre: f64, sd: f64) -> Option<Line> {
    if p.len() < 2 {
        return None;
    }
    let w: Vec<f64> = p.iter().map(|q| q.n as f64).collect();
    let x: Vec<f64> = p.iter().map(|q| q.t - centre).collect();
    let sw: f64 = w.iter().sum();
    let xbar = w.iter().zip(&x).map(|(w, x)| w * x).sum::<f64>() / sw;
    let ybar = w.iter().zip(p).map(|(w, q)| w * q.mean).sum::<f64>() / sw;
    let sxx: f64 = w.iter().zip(&x).map(|(w, x)| w * (x - xbar).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = w
        .iter()
        .zip(&x)
        .zip(p)
        .map(|((w, x), q)| w * (x - xbar) * (q.mean - ybar))
        .sum();
    let slope = sxy / sxx;
    let intercept = ybar - slope * xbar;
    let n_total: usize = p.iter().map(|q| q.n).sum();
    Some(Line {
        intercept,
        slope,
        se_slope: sd / sxx.sqrt(),
        sxx,
        sw,
        xbar,
        sd,
        dof: (n_total as f64 - 2.0).max(1.0),
    })
}

/// A verification: fresh seeds at one setting, judged against the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub t: f64,
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    /// Confidence interval of the mean (Student t, n − 1 degrees of freedom).
    pub ci: [f64; 2],
    pub confidence: f64,
    pub target: f64,
    pub tolerance: f64,
    /// |mean − target| ≤ tolerance.
    pub within_tolerance: bool,
    /// The target lies inside the confidence interval of the mean.
    pub target_in_ci: bool,
    /// Both.
    pub passed: bool,
    pub runs: Vec<f64>,
}

/// Judge the responses of a verification at setting `t` (at least two seeds).
pub fn verify(
    t: f64,
    ys: &[f64],
    target: f64,
    tolerance: f64,
    confidence: f64,
) -> Result<Verification, DoeError> {
    if ys.len() < 2 {
        return Err(invalid(
            "verification.replicates",
            "at least two responses are needed for a confidence interval",
        ));
    }
    if ys.iter().any(|y| !y.is_finite()) {
        return Err(invalid("verification", "responses must be finite"));
    }
    let n = ys.len();
    let m = mean(ys);
    let sd = (ys.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt();
    let half = t_crit(confidence, n as f64 - 1.0) * sd / (n as f64).sqrt();
    let ci = [m - half, m + half];
    let within_tolerance = (m - target).abs() <= tolerance;
    // A response without seed scatter (a deterministic experiment) has a point for an interval;
    // then the tolerance alone decides.
    let target_in_ci = if sd == 0.0 {
        within_tolerance
    } else {
        ci[0] <= target && target <= ci[1]
    };
    Ok(Verification {
        t,
        n,
        mean: m,
        sd,
        ci,
        confidence,
        target,
        tolerance,
        within_tolerance,
        target_in_ci,
        passed: within_tolerance && target_in_ci,
        runs: ys.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn search() -> Search {
        Search {
            target: 44.0,
            tolerance: 1.0,
            bounds: [0.0, 2.0],
            prior_slope: 10.0,
            max_step: 0.5,
            prior_sd: 1.0,
            infeasible: Vec::new(),
            confidence: 0.95,
        }
    }

    /// On an exact straight line two probes put the root where the line crosses the target.
    #[test]
    fn two_probes_on_a_line_give_its_root() {
        // y = 30 + 20 t, target 44 at t = 0.7; probes at 0.5 (40) and 1.0 (50), each ±0.1.
        let probes = [
            Probe {
                t: 0.5,
                ys: vec![39.9, 40.1, 40.0, 40.0],
            },
            Probe {
                t: 1.0,
                ys: vec![49.9, 50.1, 50.0, 50.0],
            },
        ];
        let p = propose(&search(), &probes).unwrap();
        assert_eq!(p.bracket, Some([0.5, 1.0]));
        assert_eq!(p.slope_source, SlopeSource::Probes);
        assert!((p.next - 0.7).abs() < 1e-9, "{}", p.next);
        assert!(
            p.ready,
            "a tight line predicts within tolerance: {:?}",
            p.half_width_at_next
        );
    }

    /// One probe: the prior slope and the trust region decide, and nothing is ready.
    #[test]
    fn one_probe_steps_by_the_prior_slope_within_the_trust_region() {
        let far = [Probe {
            t: 0.2,
            ys: vec![30.0, 31.0],
        }];
        let p = propose(&search(), &far).unwrap();
        assert_eq!(p.slope_source, SlopeSource::Prior);
        // (44 − 30.5)/10 = 1.35 > max_step 0.5.
        assert!((p.next - 0.7).abs() < 1e-12);
        assert!(!p.ready && p.bracket.is_none());
    }

    /// A setting without a heap is above every target: it closes the bracket from above, and
    /// the next probe keeps 10 % of the bracket away from it.
    #[test]
    fn an_infeasible_setting_bounds_the_search_from_above() {
        let mut s = search();
        s.infeasible = vec![0.6];
        let probes = [Probe {
            t: 0.5,
            ys: vec![40.0, 40.2],
        }];
        let p = propose(&s, &probes).unwrap();
        assert_eq!(p.bracket, Some([0.5, 0.6]));
        assert!(
            p.next <= 0.59 + 1e-12 && p.next >= 0.51 - 1e-12,
            "{}",
            p.next
        );
    }

    /// Pooling: 4 probes of 4 seeds with sd 2 estimate the seed sd near 2, whatever the prior.
    #[test]
    fn the_seed_sd_is_pooled_from_replicates_and_shrunk_towards_the_prior() {
        let ys = |m: f64| vec![m - 2.0, m + 2.0, m - 2.0, m + 2.0]; // sd = 2.309
        let probes: Vec<Probe> = (0..4)
            .map(|i| Probe {
                t: i as f64 * 0.3,
                ys: ys(40.0 + i as f64),
            })
            .collect();
        let p = propose(&search(), &probes).unwrap();
        // SS = 4·4·4 = 64 over 12 dof, prior 1 with 2 dof: sqrt(66/14) = 2.171.
        assert_eq!(p.seed_sd_dof, 12);
        assert!((p.seed_sd - (66.0f64 / 14.0).sqrt()).abs() < 1e-12);
    }

    /// A decreasing response: the bracket and the step run the other way.
    #[test]
    fn a_falling_response_is_searched_the_other_way() {
        let mut s = search();
        s.prior_slope = -10.0;
        let probes = [
            Probe {
                t: 0.5,
                ys: vec![50.0, 50.0, 50.1],
            },
            Probe {
                t: 1.0,
                ys: vec![40.0, 40.0, 39.9],
            },
        ];
        let p = propose(&s, &probes).unwrap();
        assert_eq!(p.bracket, Some([0.5, 1.0]));
        assert!((p.next - 0.8).abs() < 0.01, "{}", p.next);
    }

    /// Verification: the t interval of 10 seeds, both criteria.
    #[test]
    fn verification_checks_tolerance_and_interval() {
        let ys = [43.0, 45.0, 44.0, 44.5, 43.5, 44.0, 45.0, 43.0, 44.2, 43.8];
        let v = verify(0.7, &ys, 44.0, 1.0, 0.95).unwrap();
        assert!((v.mean - 44.0).abs() < 1e-12);
        // sd = 0.6963, t(0.975, 9) = 2.262157: half width 0.4981.
        assert!((v.ci[1] - v.mean - 2.262157 * v.sd / 10f64.sqrt()).abs() < 1e-5);
        assert!(v.passed);
        let off = verify(0.7, &ys.map(|y| y + 1.5), 44.0, 1.0, 0.95).unwrap();
        assert!(!off.within_tolerance && !off.target_in_ci && !off.passed);
        assert!(verify(0.7, &[44.0], 44.0, 1.0, 0.95).is_err());
    }
}
