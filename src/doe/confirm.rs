//! Confirmation of an optimum by verification runs, as Design-Expert's confirmation step does:
//! the mean of n new runs is compared with the prediction interval for an n-run mean,
//! `ŷ ± t(df_res)·√(MSE·(1/n + fᵀ(XᵀX)⁻¹f))`.
//!
//! Invariant: the verdict only says the runs are *consistent* with the model; with n = 1 the
//! interval is wide (a single run matching to 0.05 % proves little when replicates scatter by
//! ~0.8°), and the report says so.

use serde::{Deserialize, Serialize};

use super::error::{DoeError, invalid};
use super::fit::Fit;
use crate::lab::replicates::summarize;

/// Outcome of a confirmation check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confirmation {
    pub response: String,
    pub predicted: f64,
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation of the verification runs (absent for n = 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd: Option<f64>,
    /// Prediction interval for the mean of `n` runs.
    pub pi: [f64; 2],
    pub confidence: f64,
    pub within: bool,
    /// `100·(mean − predicted)/predicted`.
    pub relative_error_percent: f64,
    /// Half-width of the interval relative to the prediction, in %.
    pub interval_half_width_percent: f64,
    pub note: String,
}

/// Check verification `runs` made at the coded point `coded` against the fit.
pub fn confirm(
    fit: &Fit,
    coded: &[f64],
    runs: &[f64],
    confidence: f64,
) -> Result<Confirmation, DoeError> {
    if runs.is_empty() {
        return Err(invalid(
            "confirmation.runs",
            "at least one verification run is needed",
        ));
    }
    if let Some(i) = runs.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            format!("confirmation.runs[{i}]"),
            "is not a finite number",
        ));
    }
    let pred = fit.predict_with(coded, confidence, runs.len())?;
    let s = summarize(runs);
    let within = s.mean >= pred.pi[0] && s.mean <= pred.pi[1];
    let half = (pred.pi[1] - pred.pi[0]) / 2.0;
    let pct = 100.0 * confidence;
    let note = match (within, s.n) {
        (true, 1) => format!(
            "the single run lies inside the {pct:.0} % prediction interval (±{half:.4}); one run cannot \
             separate a good model from luck: repeat the verification (n ≥ 3) to narrow the interval"
        ),
        (true, n) => format!(
            "the mean of {n} runs lies inside the {pct:.0} % prediction interval for a {n}-run mean (±{half:.4})"
        ),
        (false, n) => format!(
            "the mean of {n} run(s) lies outside the {pct:.0} % prediction interval (±{half:.4}): the model does \
             not predict this setting; check for a model gap before using the optimum"
        ),
    };
    Ok(Confirmation {
        response: fit.response.clone(),
        predicted: pred.value,
        n: s.n,
        mean: s.mean,
        sd: (s.n > 1).then_some(s.sd),
        pi: pred.pi,
        confidence,
        within,
        relative_error_percent: 100.0 * (s.mean - pred.value) / pred.value,
        interval_half_width_percent: 100.0 * half / pred.value.abs(),
        note,
    })
}
