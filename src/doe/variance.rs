//! A variance model from replicated design points, for weighted least squares.
//!
//! A DEM response scatters between seeds by an amount that depends on where in the box it is
//! measured (docs/repose.md: 0.8° at γ = 0, 2–3° at γ 0.6–1.8 J/m², more beyond). An ordinary fit
//! gives every run the same weight, so the noisy corner of a design pulls the surface as hard as
//! the quiet one. Where the design replicates its points, the replicates measure that scatter:
//!
//! - every group of runs at one design point gives a sample variance `s²_g` on `ν_g = n_g − 1`
//!   degrees of freedom;
//! - `ln s²_g` is modelled as linear in the coded factors, `ln σ²(x) = c₀ + Σ cⱼ xⱼ` (the
//!   log-linear variance model of Aitkin 1987 and Harvey 1976), fitted by weighted least squares
//!   with the known sampling law of a log variance: `E[ln s²] = ln σ² + ψ(ν/2) − ln(ν/2)` and
//!   `Var[ln s²] = ψ′(ν/2)` (ψ the digamma, ψ′ the trigamma function), so no scale is estimated;
//! - the trend is used only when it is significant: the Wald statistic of `c₁ … c_k` against
//!   χ²_k at level [`TREND_ALPHA`] (1 %: the χ² reading of log variances on 2 dof is liberal,
//!   2.75 % false trends measured at that level). Without that guard a design of equal
//!   variances would be weighted by the noise of its own variance estimates (a 1-df variance is
//!   uncertain by a factor of ~9).
//!
//! The weights `w(x) = 1/σ²(x)` are normalised to a mean of 1 over the fitted runs, so a
//! weighted fit's MSE stays in the response's squared units (the variance of a run of average
//! weight). docs/doe.md, "Weighted fits".

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};
use statrs::function::gamma::digamma;

use super::anova::replicate_groups;

/// Level of the test that the variance changes across the box at all.
pub const TREND_ALPHA: f64 = 0.01;

/// Fewest replicate groups the model is fitted from: its `k + 1` coefficients and at least two
/// degrees of freedom left.
fn min_groups(k: usize) -> usize {
    k + 3
}

/// `ln σ²(x) = c₀ + Σ cⱼ xⱼ` in coded units, with the test that chose it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VarianceModel {
    /// `c₀, c₁ … c_k`; `c₀` includes the normalisation that makes the mean weight of the fitted
    /// runs 1.
    pub log_coefficients: Vec<f64>,
    /// Standard errors of `c₁ … c_k` (from the sampling variance of a log variance).
    pub std_errors: Vec<f64>,
    /// Replicate groups it was fitted from.
    pub groups: usize,
    /// Wald χ² of the trend `c₁ … c_k` and its p-value.
    pub chi2: f64,
    pub p: f64,
}

impl VarianceModel {
    /// The weight `1/σ²(x)` of a run at a coded point.
    pub fn weight(&self, coded: &[f64]) -> f64 {
        (-self.log_ln_variance(coded)).exp()
    }

    fn log_ln_variance(&self, coded: &[f64]) -> f64 {
        self.log_coefficients[0]
            + self.log_coefficients[1..]
                .iter()
                .zip(coded)
                .map(|(c, x)| c * x)
                .sum::<f64>()
    }

    /// The ratio of the largest to the smallest seed sd over the fitted runs.
    pub fn sd_ratio(&self, coded_runs: &[Vec<f64>]) -> f64 {
        let sd: Vec<f64> = coded_runs
            .iter()
            .map(|x| (0.5 * self.log_ln_variance(x)).exp())
            .collect();
        let max = sd.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let min = sd.iter().copied().fold(f64::INFINITY, f64::min);
        max / min
    }
}

/// What the replicates said about the variance.
#[derive(Debug, Clone, PartialEq)]
pub enum VarianceFinding {
    /// Too few replicated points to model the variance (`groups` of the `needed`).
    TooFewGroups { groups: usize, needed: usize },
    /// A model was fitted, but its trend is not significant: the runs keep equal weights.
    NoTrend(VarianceModel),
    /// A significant trend: weight the fit by it.
    Trend(VarianceModel),
}

impl VarianceFinding {
    /// The model to weight by, if any.
    pub fn weights(&self) -> Option<&VarianceModel> {
        match self {
            VarianceFinding::Trend(m) => Some(m),
            _ => None,
        }
    }

    /// One sentence for a report.
    pub fn describe(&self) -> String {
        match self {
            VarianceFinding::TooFewGroups { groups, needed } => format!(
                "unweighted: {groups} replicated design points, a variance model needs {needed}"
            ),
            VarianceFinding::NoTrend(m) => format!(
                "unweighted: the seed variance does not change significantly across the box (χ² {:.2} on {}, p = {:.3}, {} replicated points)",
                m.chi2,
                m.log_coefficients.len() - 1,
                m.p,
                m.groups
            ),
            VarianceFinding::Trend(m) => format!(
                "weighted by the seed variance the replicates measure: ln σ² linear in the coded factors (slopes {}), χ² {:.2} on {}, p = {:.3}, {} replicated points",
                m.log_coefficients[1..]
                    .iter()
                    .map(|c| format!("{c:+.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                m.chi2,
                m.log_coefficients.len() - 1,
                m.p,
                m.groups
            ),
        }
    }
}

/// The trigamma function ψ′(x) for x > 0: the recurrence ψ′(x) = ψ′(x + 1) + 1/x² up to x ≥ 6,
/// then the asymptotic series (error below 1e-10 there).
pub fn trigamma(mut x: f64) -> f64 {
    let mut acc = 0.0;
    while x < 6.0 {
        acc += 1.0 / (x * x);
        x += 1.0;
    }
    let x2 = 1.0 / (x * x);
    acc + 1.0 / x
        + x2 / 2.0
        + (1.0 / x) * x2 * (1.0 / 6.0 - x2 * (1.0 / 30.0 - x2 * (1.0 / 42.0 - x2 / 30.0)))
}

/// Model the seed variance of `y` over the replicate groups of `coded_runs`.
pub fn fit_variance(coded_runs: &[Vec<f64>], y: &[f64]) -> VarianceFinding {
    let k = coded_runs.first().map_or(0, Vec::len);
    let needed = min_groups(k);
    let mut rows = Vec::new();
    for g in replicate_groups(coded_runs) {
        let vals: Vec<f64> = g.iter().map(|&i| y[i]).filter(|v| v.is_finite()).collect();
        if vals.len() < 2 {
            continue;
        }
        let n = vals.len() as f64;
        let mean = vals.iter().sum::<f64>() / n;
        let s2 = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        if s2 <= 0.0 {
            continue;
        }
        let half = (n - 1.0) / 2.0;
        // ln s² is biased by ψ(ν/2) − ln(ν/2) and scatters with variance ψ′(ν/2).
        let z = s2.ln() - (digamma(half) - half.ln());
        rows.push((coded_runs[g[0]].clone(), z, trigamma(half)));
    }
    if rows.len() < needed {
        return VarianceFinding::TooFewGroups {
            groups: rows.len(),
            needed,
        };
    }
    let m = rows.len();
    let sw: Vec<f64> = rows.iter().map(|r| 1.0 / r.2.sqrt()).collect();
    let x = DMatrix::from_fn(m, k + 1, |i, j| {
        sw[i] * if j == 0 { 1.0 } else { rows[i].0[j - 1] }
    });
    let z = DVector::from_fn(m, |i, _| sw[i] * rows[i].1);
    let xtx = x.transpose() * &x;
    let Some(cov) = xtx.try_inverse() else {
        return VarianceFinding::TooFewGroups {
            groups: m,
            needed: m + 1,
        };
    };
    let c = &cov * (x.transpose() * z);
    // Wald test of the slopes, their covariance known (no scale estimated).
    let slopes = c.rows(1, k).into_owned();
    let cov_slopes = cov.view((1, 1), (k, k)).into_owned();
    let chi2 = cov_slopes
        .clone()
        .try_inverse()
        .map_or(0.0, |inv| (slopes.transpose() * inv * &slopes)[(0, 0)]);
    let p = ChiSquared::new(k as f64).map_or(f64::NAN, |d| d.sf(chi2));
    let mut log_coefficients: Vec<f64> = c.iter().copied().collect();
    // Normalise: the mean weight over the fitted runs is 1.
    let raw = VarianceModel {
        log_coefficients: log_coefficients.clone(),
        std_errors: Vec::new(),
        groups: m,
        chi2,
        p,
    };
    let mean_w = coded_runs.iter().map(|x| raw.weight(x)).sum::<f64>() / coded_runs.len() as f64;
    log_coefficients[0] += mean_w.ln();
    let model = VarianceModel {
        log_coefficients,
        std_errors: (1..=k).map(|j| cov[(j, j)].sqrt()).collect(),
        groups: m,
        chi2,
        p,
    };
    if p < TREND_ALPHA {
        VarianceFinding::Trend(model)
    } else {
        VarianceFinding::NoTrend(model)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::doe::design::box_behnken;
    use crate::doe::terms::quadratic_terms;
    use crate::doe::{Factor, fit::fit_coded_weighted};

    #[test]
    fn trigamma_against_closed_forms() {
        // ψ′(1/2) = π²/2, ψ′(1) = π²/6, ψ′(2) = π²/6 − 1.
        let pi2 = std::f64::consts::PI.powi(2);
        assert!((trigamma(0.5) - pi2 / 2.0).abs() < 1e-9);
        assert!((trigamma(1.0) - pi2 / 6.0).abs() < 1e-9);
        assert!((trigamma(2.0) - (pi2 / 6.0 - 1.0)).abs() < 1e-9);
    }

    /// A 3-factor Box–Behnken design (5 centre points), every point replicated `reps` times.
    fn design(reps: usize) -> Vec<Vec<f64>> {
        let d = box_behnken(3, 5).expect("design");
        d.coded
            .iter()
            .flat_map(|r| std::iter::repeat_n(r.clone(), reps))
            .collect()
    }

    fn factors() -> Vec<Factor> {
        (0..3).map(|i| Factor::unit(&format!("x{i}"))).collect()
    }

    /// A standard normal draw (Box–Muller).
    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u: f64 = rng.gen_range(f64::EPSILON..1.0);
        let v: f64 = rng.r#gen();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// y = 40 + 5 x₁ + 2 x₂ − 3 x₁² + noise with sd `sd(x)`.
    fn sample(runs: &[Vec<f64>], sd: impl Fn(&[f64]) -> f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
        runs.iter()
            .map(|x| 40.0 + 5.0 * x[0] + 2.0 * x[1] - 3.0 * x[0] * x[0] + sd(x) * normal(rng))
            .collect()
    }

    fn var_of(v: &[f64]) -> f64 {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64
    }

    #[test]
    fn equal_variances_are_weighted_about_as_often_as_the_test_level() {
        let runs = design(3);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let trials = 400;
        let weighted = (0..trials)
            .filter(|_| {
                let y = sample(&runs, |_| 1.5, &mut rng);
                fit_variance(&runs, &y).weights().is_some()
            })
            .count();
        let rate = weighted as f64 / trials as f64;
        eprintln!("equal sds: trend found in {weighted}/{trials} data sets");
        // The test's nominal size is 1 %; the χ² reading of 14 log variances on 2 dof each is
        // somewhat liberal (measured 2.75 %). 400 trials: 1 sd of the rate is 0.8 %.
        assert!(rate <= 0.05, "false trend rate {rate}");
    }

    #[test]
    fn a_variance_trend_is_found_and_weighting_beats_ordinary_least_squares() {
        // sd = 1.5·exp(0.8 x₁): 0.67° at x₁ = −1, 3.3° at +1 (the γ trend of a repose box).
        let runs = design(3);
        let sd = |x: &[f64]| 1.5 * (0.8 * x[0]).exp();
        let terms = quadratic_terms(3);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut found, mut slope) = (0, Vec::new());
        let (mut ols_b, mut wls_b) = (Vec::new(), Vec::new());
        let (mut ols_cover, mut wls_cover, mut ols_width, mut wls_width) = (0, 0, 0.0, 0.0);
        let trials = 200;
        let quiet = [-1.0, 0.0, 0.0];
        for _ in 0..trials {
            let y = sample(&runs, sd, &mut rng);
            let finding = fit_variance(&runs, &y);
            // The slope of every fitted model, significant or not (the significant ones alone
            // are biased away from zero).
            if let VarianceFinding::Trend(m) | VarianceFinding::NoTrend(m) = &finding {
                slope.push(m.log_coefficients[1]);
            }
            let model = finding.weights().cloned();
            if model.is_some() {
                found += 1;
            }
            let ols = fit_coded_weighted("y", factors(), runs.clone(), y.clone(), &terms, None)
                .expect("ols");
            let wls = fit_coded_weighted("y", factors(), runs.clone(), y.clone(), &terms, model)
                .expect("wls");
            ols_b.push(ols.coefficients[1]);
            wls_b.push(wls.coefficients[1]);
            // One new run at the quiet corner: truth 40 − 5 − 3 = 32, sd 0.67.
            let new = 32.0 + sd(&quiet) * normal(&mut rng);
            for (fit, cover, width) in [
                (&ols, &mut ols_cover, &mut ols_width),
                (&wls, &mut wls_cover, &mut wls_width),
            ] {
                let p = fit.predict(&quiet).expect("predict");
                *cover += usize::from(p.pi[0] <= new && new <= p.pi[1]);
                *width += (p.pi[1] - p.pi[0]) / trials as f64;
            }
        }
        eprintln!(
            "trend sd 1.5 e^(0.8 x1): found {found}/{trials}; var(b1) WLS {:.4} OLS {:.4}; PI at the quiet corner: WLS covered {wls_cover}/{trials}, width {wls_width:.3}; OLS covered {ols_cover}/{trials}, width {ols_width:.3}",
            var_of(&wls_b),
            var_of(&ols_b)
        );
        assert!(
            found as f64 >= 0.55 * trials as f64,
            "trend found {found}/{trials}"
        );
        // ln σ² = const + 1.6 x₁.
        let mean_slope = slope.iter().sum::<f64>() / slope.len() as f64;
        eprintln!(
            "mean log-variance slope over {} fits: {mean_slope:.3} (truth 1.6)",
            slope.len()
        );
        assert!((mean_slope - 1.6).abs() < 0.2, "mean slope {mean_slope}");
        // A linear effect is a contrast of both sides of the box, so weighting cannot sharpen it
        // much; it must not lose. Where weighting pays is the prediction where the seeds agree:
        // the weighted interval at the quiet corner is honest and much narrower.
        let ratio = var_of(&wls_b) / var_of(&ols_b);
        assert!(ratio < 1.1, "var(b1) WLS/OLS = {ratio}");
        assert!(
            wls_cover as f64 >= 0.9 * trials as f64,
            "WLS PI covered {wls_cover}/{trials}"
        );
        assert!(
            wls_width < 0.7 * ols_width,
            "PI width WLS {wls_width} vs OLS {ols_width}"
        );
    }

    #[test]
    fn weighted_straight_line_matches_the_closed_form() {
        // w(x) = 2^x at x = −1, 0, 1 and y = 0, 1, 4: x̄_w = 3/7, ȳ_w = 18/7, S_xy = 29/7,
        // S_xx = 13/7, so b = 29/13 and a = 147/91.
        let model = VarianceModel {
            log_coefficients: vec![0.0, -std::f64::consts::LN_2],
            std_errors: vec![0.0],
            groups: 0,
            chi2: 0.0,
            p: 0.0,
        };
        let runs = vec![vec![-1.0], vec![0.0], vec![1.0]];
        let fit = fit_coded_weighted(
            "y",
            vec![Factor::unit("x")],
            runs,
            vec![0.0, 1.0, 4.0],
            &[crate::doe::Term::Intercept, crate::doe::Term::Linear(0)],
            Some(model),
        )
        .expect("fit");
        assert!((fit.coefficients[1] - 29.0 / 13.0).abs() < 1e-12);
        assert!((fit.coefficients[0] - 147.0 / 91.0).abs() < 1e-12);
        // The weighted residual sum Σ w r² with r = y − a − b x.
        let sse: f64 = [(-1.0, 0.0, 0.5), (0.0, 1.0, 1.0), (1.0, 4.0, 2.0)]
            .iter()
            .map(|&(x, y, w): &(f64, f64, f64)| w * (y - 147.0 / 91.0 - 29.0 / 13.0 * x).powi(2))
            .sum();
        assert!((fit.sse - sse).abs() < 1e-12, "{} vs {sse}", fit.sse);
        assert!((fit.fitted[2] - (147.0 / 91.0 + 29.0 / 13.0)).abs() < 1e-12);
    }

    #[test]
    fn too_few_replicated_points_keep_equal_weights() {
        let runs = design(1);
        let y: Vec<f64> = (0..runs.len()).map(|i| i as f64).collect();
        // Only the 5 centre points repeat: one group.
        assert_eq!(
            fit_variance(&runs, &y),
            VarianceFinding::TooFewGroups {
                groups: 1,
                needed: 6
            }
        );
    }
}
