//! Analysis of variance of a response-surface fit, as Design-Expert prints it: partial (Type III)
//! sums of squares per term, model, residual, lack of fit and pure error (only when some factor
//! settings are replicated), total; R², adjusted R², predicted R² from PRESS, adequate
//! precision and CV %.
//!
//! Invariants: `model.ss + residual.ss = total.ss` (corrected for the mean when the model has an
//! intercept); `lack_of_fit` and `pure_error` are both present or both absent, and when present
//! `lack_of_fit.ss + pure_error.ss = residual.ss` with positive degrees of freedom each.

use serde::{Deserialize, Serialize};

use super::fit::Fit;
use super::named::Named;
use super::stats::f_sf;
use super::terms::Term;

/// One row of the ANOVA table; `ms`, `f` and `p` are absent where the table leaves them blank.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Source {
    pub ss: f64,
    pub df: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<f64>,
}

impl Source {
    fn tested(ss: f64, df: usize, denominator_ms: f64, denominator_df: usize) -> Source {
        let ms = ss / df as f64;
        let f = ms / denominator_ms;
        Source {
            ss,
            df,
            ms: Some(ms),
            f: Some(f),
            p: Some(f_sf(f, df as f64, denominator_df as f64)),
        }
    }
    fn plain(ss: f64, df: usize) -> Source {
        Source {
            ss,
            df,
            ms: (df > 0).then(|| ss / df as f64),
            f: None,
            p: None,
        }
    }
}

/// The ANOVA table and fit statistics of one response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Anova {
    /// Per model term (not the intercept), in model order.
    pub anova_terms: Named<Source>,
    pub model: Source,
    pub residual: Source,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lack_of_fit: Option<Source>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pure_error: Option<Source>,
    pub total: Source,
    pub r2: f64,
    pub adj_r2: f64,
    /// `1 − PRESS/SS_total`; absent when some run has leverage 1 (PRESS undefined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pred_r2: Option<f64>,
    /// Σ (eᵢ/(1 − hᵢ))², the leave-one-out prediction error sum of squares.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub press: Option<f64>,
    /// `(max ŷ − min ŷ)/√(p·MSE/n)` over the design points (Design-Expert; > 4 is adequate).
    pub adeq_precision: f64,
    /// `100·√MSE / ȳ`.
    pub cv_percent: f64,
    /// `√MSE`.
    pub std_dev: f64,
    pub mean: f64,
}

/// Groups of runs at identical coded settings (tolerance 1e-9), in order of first appearance.
pub fn replicate_groups(coded_runs: &[Vec<f64>]) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, run) in coded_runs.iter().enumerate() {
        let same = |g: &Vec<usize>| {
            coded_runs[g[0]]
                .iter()
                .zip(run)
                .all(|(a, b)| (a - b).abs() < 1e-9)
        };
        match groups.iter_mut().find(|g| same(g)) {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    groups
}

/// Pure-error sum of squares and degrees of freedom (within replicate groups).
pub fn pure_error(coded_runs: &[Vec<f64>], y: &[f64]) -> (f64, usize) {
    pure_error_weighted(coded_runs, y, &vec![1.0; y.len()])
}

/// Pure error with run weights: `Σ wᵢ (yᵢ − ȳ_g)²` within each replicate group, `ȳ_g` the
/// weighted group mean (all runs of a group share one weight under a variance model of the
/// factors, so this is the unweighted pure error scaled by the group's weight).
pub fn pure_error_weighted(coded_runs: &[Vec<f64>], y: &[f64], w: &[f64]) -> (f64, usize) {
    let mut ss = 0.0;
    let mut df = 0;
    for g in replicate_groups(coded_runs) {
        if g.len() > 1 {
            let sw: f64 = g.iter().map(|&i| w[i]).sum();
            let mean = g.iter().map(|&i| w[i] * y[i]).sum::<f64>() / sw;
            ss += g.iter().map(|&i| w[i] * (y[i] - mean).powi(2)).sum::<f64>();
            df += g.len() - 1;
        }
    }
    (ss, df)
}

impl Fit {
    /// The ANOVA table of this fit.
    pub fn anova(&self) -> Anova {
        let n = self.observed.len();
        let p = self.terms.len();
        let has_intercept = self.terms.contains(&Term::Intercept);
        // Weighted sums of squares for a weighted fit (weights of mean 1; all 1 for OLS).
        let w = self.weights();
        let sw: f64 = w.iter().sum();
        let mean = self
            .observed
            .iter()
            .zip(&w)
            .map(|(y, w)| w * y)
            .sum::<f64>()
            / sw;
        let centre = if has_intercept { mean } else { 0.0 };
        let total_ss: f64 = self
            .observed
            .iter()
            .zip(&w)
            .map(|(y, w)| w * (y - centre).powi(2))
            .sum();
        let total_df = if has_intercept { n - 1 } else { n };
        let model_df = if has_intercept { p - 1 } else { p };
        let df_res = self.df_residual;
        let mse = self.mse;

        let anova_terms = self
            .terms
            .iter()
            .enumerate()
            .filter(|(_, t)| **t != Term::Intercept)
            .map(|(i, t)| {
                let (ss, f, pv) = self.term_test(i);
                (
                    t.to_string(),
                    Source {
                        ss,
                        df: 1,
                        ms: Some(ss),
                        f: Some(f),
                        p: Some(pv),
                    },
                )
            })
            .collect();
        let model_ss = total_ss - self.sse;
        let model = if model_df > 0 {
            Source::tested(model_ss, model_df, mse, df_res)
        } else {
            Source::plain(model_ss, 0)
        };
        let residual = Source::plain(self.sse, df_res);
        let (pe_ss, pe_df) = pure_error_weighted(&self.coded_runs, &self.observed, &w);
        let (lack_of_fit, pure_error) = if pe_df > 0 && df_res > pe_df {
            let pe = Source::plain(pe_ss, pe_df);
            let lof = Source::tested(
                self.sse - pe_ss,
                df_res - pe_df,
                pe_ss / pe_df as f64,
                pe_df,
            );
            (Some(lof), Some(pe))
        } else {
            (None, None)
        };
        let press = if self.leverage.iter().all(|h| *h < 1.0 - 1e-10) {
            Some(
                self.observed
                    .iter()
                    .zip(&self.fitted)
                    .zip(&self.leverage)
                    .zip(&w)
                    .map(|(((y, f), h), w)| w * ((y - f) / (1.0 - h)).powi(2))
                    .sum::<f64>(),
            )
        } else {
            None
        };
        let max = self
            .fitted
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let min = self.fitted.iter().copied().fold(f64::INFINITY, f64::min);
        Anova {
            anova_terms,
            model,
            residual,
            lack_of_fit,
            pure_error,
            total: Source {
                ss: total_ss,
                df: total_df,
                ms: None,
                f: None,
                p: None,
            },
            r2: 1.0 - self.sse / total_ss,
            adj_r2: 1.0 - mse / (total_ss / total_df as f64),
            pred_r2: press.map(|pr| 1.0 - pr / total_ss),
            press,
            adeq_precision: (max - min) / (p as f64 * mse / n as f64).sqrt(),
            cv_percent: 100.0 * mse.sqrt() / mean,
            std_dev: mse.sqrt(),
            mean,
        }
    }
}
