//! The rules that decide whether a refitted extension is named as a cause (docs/gap.md,
//! "Naming"). They are written so that noise cannot be named: a named cause, partial or
//! complete, must have
//!
//! * a 95 % interval that excludes the no-effect value (θ = 0, the baseline bit for bit);
//! * a material share of the misfit: at least [`MIN_SHARE`] of the recalibrated baseline's χ²;
//! * a material held-out gain: the leave-one-condition-out rmse falls by at least
//!   [`MIN_HELDOUT_GAIN`] × the noise level (the rmse a correct model shows, in the same units);
//! * a significant nested test, scaled by the extension's own remaining misfit
//!   ([`scaled_nested_p`]), at α / (number of extensions refitted);
//! * a refit that converged ([`super::refit::FitResult::converged`]).
//!
//! "Complete" further needs the extension's remaining misfit to be noise *and* its held-out
//! errors to be what a correct model shows on these folds ([`heldout_consistency_p`]).
//! Anything short of that is a candidate (a trend), reported with the rules it fails.

use serde::Serialize;

use super::gain::Gain;
use super::stats;

/// Smallest share of the recalibrated baseline's χ² a named cause must remove.
pub const MIN_SHARE: f64 = 0.10;

/// Smallest fall of the held-out rmse, in units of the noise level `gain.noise_sd`.
pub const MIN_HELDOUT_GAIN: f64 = 0.5;

/// What a refitted extension shows, as the rules read it.
#[derive(Debug, Clone, Serialize)]
pub struct Evidence {
    /// 95 % interval of θ.
    pub interval: [f64; 2],
    /// Share of the recalibrated baseline's χ² the extension removes.
    pub explained_fraction: f64,
    /// Nested test, scaled by the remaining misfit ([`scaled_nested_p`]).
    pub p_value: f64,
    /// The level it is tested at (α / extensions refitted).
    pub level: f64,
    pub heldout_rmse_before: f64,
    pub heldout_rmse_after: f64,
    pub noise_sd: f64,
    /// [`heldout_consistency_p`] of the extension's folds.
    pub heldout_consistency_p: f64,
    /// p of the extension's own lack-of-fit test.
    pub remaining_p: f64,
    pub converged: bool,
}

/// Where an extension stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Standing {
    /// Every rule holds and nothing is left: the whole cause.
    Complete,
    /// Every naming rule holds, but a misfit remains or the held-out errors exceed a correct
    /// model's.
    Partial,
    /// A trend the data show, not a cause: at least one naming rule fails.
    Candidate,
    /// The refit did not reach a minimum: nothing can be said of it.
    NotConverged,
}

impl Standing {
    pub fn named(self) -> bool {
        matches!(self, Standing::Complete | Standing::Partial)
    }
}

/// The standing and, in words, every rule that failed (for a partial cause: why it is not
/// complete).
#[derive(Debug, Clone, Serialize)]
pub struct Judgement {
    pub standing: Standing,
    pub unmet: Vec<String>,
}

/// Apply the rules at level `alpha` (docs/gap.md, "Naming"). Each rule is written as "not
/// (holds)", so a NaN (an undefined share or p-value) fails it.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn judge(e: &Evidence, alpha: f64) -> Judgement {
    if !e.converged {
        return Judgement {
            standing: Standing::NotConverged,
            unmet: vec!["its refit did not converge".into()],
        };
    }
    let mut unmet = Vec::new();
    if !(e.interval[0] > 0.0 || e.interval[1] < 0.0) {
        unmet.push(format!(
            "its 95 % interval [{}, {}] includes the no-effect value 0",
            sig(e.interval[0]),
            sig(e.interval[1])
        ));
    }
    if !(e.explained_fraction >= MIN_SHARE) {
        unmet.push(format!(
            "it explains {:.1} % of the misfit (a cause needs ≥ {:.0} %)",
            100.0 * e.explained_fraction,
            100.0 * MIN_SHARE
        ));
    }
    if !(e.p_value < e.level) {
        unmet.push(format!(
            "its nested test, scaled by its own remaining misfit, gives p = {:.2e} (needs < {:.1e})",
            e.p_value, e.level
        ));
    }
    let fall = e.heldout_rmse_before - e.heldout_rmse_after;
    if !(fall >= MIN_HELDOUT_GAIN * e.noise_sd) {
        unmet.push(format!(
            "held-out rmse {:.2} → {:.2} falls by {:.2}, less than {MIN_HELDOUT_GAIN} × the noise level {:.2}",
            e.heldout_rmse_before, e.heldout_rmse_after, fall, e.noise_sd
        ));
    }
    if !unmet.is_empty() {
        return Judgement {
            standing: Standing::Candidate,
            unmet,
        };
    }
    if e.remaining_p < alpha {
        unmet.push(format!(
            "a significant misfit remains (lack-of-fit p = {:.1e})",
            e.remaining_p
        ));
    }
    if e.heldout_consistency_p < alpha {
        unmet.push(format!(
            "its held-out errors exceed a correct model's on these folds (p = {:.1e})",
            e.heldout_consistency_p
        ));
    }
    Judgement {
        standing: if unmet.is_empty() {
            Standing::Complete
        } else {
            Standing::Partial
        },
        unmet,
    }
}

/// The nested test of an extension (k₁ parameters, SSE `sse_ext` over `n` residuals) against
/// its reference (`delta` = SSE removed, one parameter more), scaled by the extension's own
/// remaining misfit: where `s² = sse_ext/(n − k₁)` exceeds 1, `F = delta/s²` on F(1, n − k₁);
/// otherwise the plain test (χ²₁, or F(1, ν) with noise estimated from ν pure-error degrees of
/// freedom).
///
/// Why: against declared noise a misfit the extension does not touch inflates every χ²
/// difference. On an unseen tensile twin (a rate-dependent strength no registered mechanism
/// models) plasticity removed 1 % of a χ² of thousands and read as p ~ 1e-20; scaled, p = 0.50,
/// while the true partial mimic stays at p = 1e-18.
pub fn scaled_nested_p(
    delta: f64,
    sse_ext: f64,
    n: usize,
    k_ext: usize,
    noise_df: Option<usize>,
) -> f64 {
    let df = n.saturating_sub(k_ext);
    let delta = delta.max(0.0);
    if df > 0 {
        let s2 = sse_ext / df as f64;
        if s2 > 1.0 {
            return stats::f_sf(delta / s2, 1.0, df as f64);
        }
    }
    stats::nested_p(delta, noise_df)
}

/// p that an extension's held-out errors are what a correct model shows on these folds:
/// `Σ ((measured − after)/expected_sd)²` over the held-out entries against χ²ₙ (each fold's
/// residual standardised by its own expected sd, leverage included; `gain.heldout`). The folds'
/// residuals are treated as independent, which they are to first order.
pub fn heldout_consistency_p(g: &Gain) -> f64 {
    consistency_p(
        g.heldout
            .iter()
            .map(|h| (h.measured - h.after, h.expected_sd)),
    )
}

/// [`heldout_consistency_p`] of (residual, expected sd) pairs; pairs without a positive,
/// finite sd or a finite residual are left out, and none at all gives 1.
pub fn consistency_p(pairs: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (q, n) = pairs
        .filter(|(r, sd)| *sd > 0.0 && sd.is_finite() && r.is_finite())
        .fold((0.0, 0usize), |(q, n), (r, sd)| {
            (q + (r / sd).powi(2), n + 1)
        });
    if n == 0 {
        return 1.0;
    }
    stats::chi2_sf(q, n as f64)
}

/// A number in 4 significant digits.
pub fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        format!("{v}")
    } else {
        let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
        format!("{v:.digits$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn named() -> Evidence {
        Evidence {
            interval: [0.1, 0.3],
            explained_fraction: 0.8,
            p_value: 1e-10,
            level: 0.005,
            heldout_rmse_before: 4.0,
            heldout_rmse_after: 0.5,
            noise_sd: 0.5,
            heldout_consistency_p: 0.4,
            remaining_p: 0.3,
            converged: true,
        }
    }

    #[test]
    fn every_rule_holds_gives_a_complete_cause() {
        let j = judge(&named(), 0.01);
        assert_eq!(j.standing, Standing::Complete, "{:?}", j.unmet);
    }

    /// The issue's case: plasticity 0.046 with interval 0.000–0.227, 1 % of the misfit,
    /// held-out 18.87 → 18.67 against a noise level of 0.61. Each failing rule alone is enough.
    #[test]
    fn an_interval_on_zero_a_small_share_or_a_small_heldout_gain_is_a_candidate() {
        let issue = Evidence {
            interval: [0.0, 0.227],
            explained_fraction: 0.01,
            p_value: 0.50,
            heldout_rmse_before: 18.87,
            heldout_rmse_after: 18.67,
            noise_sd: 0.61,
            ..named()
        };
        let j = judge(&issue, 0.01);
        assert_eq!(j.standing, Standing::Candidate);
        assert_eq!(j.unmet.len(), 4, "{:?}", j.unmet);
        for e in [
            Evidence {
                interval: [-0.01, 0.3],
                ..named()
            },
            Evidence {
                explained_fraction: 0.099,
                ..named()
            },
            Evidence {
                p_value: 0.006,
                ..named()
            },
            Evidence {
                heldout_rmse_after: 3.76,
                ..named()
            },
        ] {
            let j = judge(&e, 0.01);
            assert_eq!(j.standing, Standing::Candidate, "{e:?}");
            assert_eq!(j.unmet.len(), 1, "{:?}", j.unmet);
        }
        // An interval wholly below zero excludes it too.
        let below = Evidence {
            interval: [-0.3, -0.1],
            ..named()
        };
        assert!(judge(&below, 0.01).standing.named());
    }

    #[test]
    fn a_stalled_refit_is_never_named() {
        let e = Evidence {
            converged: false,
            ..named()
        };
        let j = judge(&e, 0.01);
        assert_eq!(j.standing, Standing::NotConverged);
        assert!(!j.standing.named());
    }

    /// The Korla depth law: remaining χ² consistent with noise, but held-out errors far above a
    /// correct model's. Partial, not complete.
    #[test]
    fn complete_needs_heldout_errors_a_correct_model_would_show() {
        let e = Evidence {
            heldout_consistency_p: 1e-4,
            ..named()
        };
        let j = judge(&e, 0.01);
        assert_eq!(j.standing, Standing::Partial);
        assert!(j.unmet[0].contains("held-out errors"), "{:?}", j.unmet);
        let e = Evidence {
            remaining_p: 1e-5,
            ..named()
        };
        assert_eq!(judge(&e, 0.01).standing, Standing::Partial);
    }

    /// Against closed form: with s² = 2 over 40 − 2 dof, F = 20 / 2 = 10 on F(1, 38); with
    /// s² ≤ 1 the plain χ²₁ of the SSE removed.
    #[test]
    fn the_nested_test_is_scaled_by_the_remaining_misfit() {
        let scaled = scaled_nested_p(20.0, 76.0, 40, 2, None);
        assert!((scaled - stats::f_sf(10.0, 1.0, 38.0)).abs() < 1e-15);
        let plain = scaled_nested_p(20.0, 30.0, 40, 2, None);
        assert!((plain - stats::chi2_sf(20.0, 1.0)).abs() < 1e-15);
        assert!(scaled > 100.0 * plain);
    }
}
