//! Measuring the gain of an extension: error before and after on the fitted data and on held-out
//! conditions (leave-one-condition-out), information criteria, and the nested-model test.
//!
//! Held-out folds leave one measurement out, refit on the rest and simulate the left-out
//! condition for real. `linearised` folds take one Gauss–Newton step from the full-data optimum
//! with the full-data Jacobian; `exact` folds rerun Levenberg–Marquardt. In both, a variable
//! that only the left-out measurement informs is reset to its starting (baseline) value, so the
//! held-out prediction never sees the held-out data. "Informs" is a test, not a norm: the
//! finite-difference slopes of the kept rows must stand out of their paired seed noise
//! ([`informed`]), so a slope that is only simulation noise does not count as information; or
//! the variable's whole excursion from its start must ([`excursion_informs`]), so a saturated
//! response whose local slope is flat still counts.
//! The whole held-out phase runs on [`Problem::heldout_seeds`]: 4 × as many seeds where the
//! baseline's seed noise is independent between conditions, the fitting seeds where it is shared.
//! AIC = χ² + 2k and BIC = χ² + k ln N for Gaussian residuals of known scale (constants dropped).

use nalgebra::DVector;
use serde::Serialize;

use super::GapError;
use super::discrepancy::rmse_in_noise_units;
use super::params::Point;
use super::problem::{EntryKind, Prediction, Problem};
use super::refit::{FitResult, FitVars, Jacobian, paired_se, refit};
use super::stats::{self, pinv_sym_scaled};

#[derive(Debug, Clone, Serialize)]
pub struct Gain {
    /// The baseline as given.
    pub rmse_before: f64,
    /// The baseline with its calibrated parameters refitted to these data.
    pub rmse_recalibrated: f64,
    pub rmse_after: f64,
    /// `rmse_after` with the extended optimum simulated again on the held-out seeds: where those
    /// are more than the fitting seeds, the optimiser selected on the noise of only a quarter of
    /// them, so this is the in-sample error mostly without the winner's curse (equal to
    /// `rmse_after` when the held-out phase keeps the fitting seeds).
    pub rmse_after_heldout_seeds: f64,
    pub heldout_rmse_before: f64,
    pub heldout_rmse_after: f64,
    /// The held-out rmse (after) a correct model would be expected to show on these folds
    /// (root mean of [`HeldOutPrediction::expected_var`], noise units): with few conditions a
    /// fold extrapolates, and its leverage multiplies the kept conditions' noise.
    pub heldout_expected_rmse: f64,
    pub noise_sd: f64,
    pub aic_before: f64,
    pub aic_after: f64,
    pub bic_before: f64,
    pub bic_after: f64,
    /// Nested test: extended vs recalibrated baseline (χ²₁, or F(1, ν) with estimated noise),
    /// scaled by the extension's own remaining misfit ([`super::naming::scaled_nested_p`]).
    pub p_value: f64,
    pub heldout_method: String,
    /// Seeds of every held-out prediction ([`Problem::heldout_seeds`]).
    pub heldout_seeds: usize,
    /// p-value that the baseline's seed noise is shared between conditions (`null`: untestable,
    /// e.g. fewer than 3 seeds); below 0.05 the held-out predictions keep the fitting seeds.
    pub seed_noise_shared_p: Option<f64>,
    /// Each held-out prediction next to its measurement (seed means, the response's units), so
    /// a poor held-out rmse shows which condition the folds could not predict.
    pub heldout: Vec<HeldOut>,
}

#[derive(Debug, Clone, Serialize)]
pub struct HeldOut {
    pub measurement: String,
    pub response: String,
    pub measured: f64,
    pub before: f64,
    pub after: f64,
    /// sd of `measured − after` expected of a correct model on this fold (response units).
    pub expected_sd: f64,
}

/// Held-out predictions of every entry, each from the fold that left its measurement out.
pub struct HeldOutPrediction {
    pub pred: Prediction,
    /// Variance of each entry's held-out residual that a correct model would show on these
    /// folds ([`fold_variance`]), in the response's units squared.
    pub expected_var: Vec<f64>,
}

/// Held-out seed-mean predictions of every entry (each from the fold that left it out), on
/// `p`'s seeds; `fit` must have been evaluated on the same seeds ([`super::refit::reevaluate`]).
pub fn heldout(
    p: &Problem,
    start: &Point,
    fit: &FitResult,
    vars: &FitVars,
    exact: bool,
) -> Result<HeldOutPrediction, GapError> {
    let n_m = p.data.measurements.len();
    let mut expected_var = vec![f64::NAN; p.entries.len()];
    let mut out = Prediction {
        mean: vec![f64::NAN; p.entries.len()],
        var: vec![f64::NAN; p.entries.len()],
        per_seed: vec![Vec::new(); p.entries.len()],
        curves: Default::default(),
    };
    let x_star = vars.get(&fit.point);
    let x_start = vars.get(start);
    let z = p.z(&fit.pred);
    let measured: Vec<usize> = (0..n_m)
        .filter(|&m| fit.rows.iter().any(|&i| p.entries[i].measurement == m))
        .collect();
    let excursions: Vec<Option<Prediction>> = (0..vars.len())
        .map(|c| {
            if x_star[c] == x_start[c] {
                return Ok(None);
            }
            let mut x = x_star.clone();
            x[c] = x_start[c];
            p.predict(&vars.set(&fit.point, &x), &measured).map(Some)
        })
        .collect::<Result<_, GapError>>()?;
    for k in 0..n_m {
        let keep: Vec<usize> = (0..fit.rows.len())
            .filter(|&r| p.entries[fit.rows[r]].measurement != k)
            .collect();
        let mut ident: Vec<bool> = (0..vars.len())
            .map(|c| {
                informed(&fit.jacobian, &keep, c)
                    || excursions[c]
                        .as_ref()
                        .is_some_and(|e| excursion_informs(p, fit, e, &keep))
            })
            .collect();
        separately_identified(&fit.jacobian.value, &keep, &mut ident);
        let mut x = x_star.clone();
        for c in 0..vars.len() {
            if !ident[c] {
                x[c] = x_start[c];
            }
        }
        let cols: Vec<usize> = (0..vars.len()).filter(|&c| ident[c]).collect();
        for (r, &i) in fit.rows.iter().enumerate() {
            if p.entries[i].measurement == k {
                expected_var[i] = fold_variance(p, &fit.jacobian.value, fit, &keep, &cols, r);
            }
        }
        let point = if exact {
            let others: Vec<usize> = (0..n_m).filter(|&m| m != k).collect();
            let sub = FitVars {
                slots: vars
                    .slots
                    .iter()
                    .enumerate()
                    .filter(|(c, _)| ident[*c])
                    .map(|(_, s)| *s)
                    .collect(),
                mechanism: vars.mechanism.clone().filter(|_| ident[vars.len() - 1]),
            };
            refit(
                p,
                &vars.set(&fit.point, &x),
                &sub,
                &others,
                p.model.analysis.refit_iterations,
            )?
            .point
        } else {
            if !cols.is_empty() && !keep.is_empty() {
                let j = nalgebra::DMatrix::from_fn(keep.len(), cols.len(), |r, c| {
                    fit.jacobian.value[(keep[r], cols[c])]
                });
                let solve = pinv_sym_scaled(&(j.transpose() * &j), 1e-12) * j.transpose();
                let fold = Fold {
                    vars,
                    point: &fit.point,
                    cols: &cols,
                    kept_rows: keep.iter().map(|&r| fit.rows[r]).collect(),
                    kept: measured.iter().copied().filter(|&m| m != k).collect(),
                    solve,
                    bounds: vars_bounds(p, vars),
                };
                let zr = DVector::from_iterator(keep.len(), keep.iter().map(|&r| z[fit.rows[r]]));
                x = fold.step(&x, &zr, 1.0);
                x = fold.chord(p, x, p.model.analysis.fold_iterations)?;
            }
            vars.set(&fit.point, &x)
        };
        let pred = p.predict(&point, &[k])?;
        for (i, e) in p.entries.iter().enumerate() {
            if e.measurement == k {
                out.mean[i] = pred.mean[i];
                out.var[i] = pred.var[i];
            }
        }
    }
    Ok(HeldOutPrediction {
        pred: out,
        expected_var,
    })
}

/// One linearised fold: the kept rows' least-squares solve `(JᵀJ)⁺Jᵀ` over the informed
/// variables `cols`, frozen at the full-data optimum.
struct Fold<'f> {
    vars: &'f FitVars,
    point: &'f Point,
    cols: &'f [usize],
    kept_rows: Vec<usize>,
    kept: Vec<usize>,
    solve: nalgebra::DMatrix<f64>,
    bounds: Vec<(f64, f64)>,
}

impl Fold<'_> {
    /// `x` moved by `scale` × the Gauss–Newton step for kept residuals `z`, within the bounds.
    fn step(&self, x: &[f64], z: &DVector<f64>, scale: f64) -> Vec<f64> {
        let step = &self.solve * z;
        let mut x = x.to_vec();
        for (c, &col) in self.cols.iter().enumerate() {
            x[col] = (x[col] + scale * step[c]).clamp(self.bounds[col].0, self.bounds[col].1);
        }
        x
    }

    fn kept_z(&self, p: &Problem, x: &[f64]) -> Result<DVector<f64>, GapError> {
        let pred = p.predict(&self.vars.set(self.point, x), &self.kept)?;
        let z = p.z(&pred);
        Ok(DVector::from_iterator(
            self.kept_rows.len(),
            self.kept_rows.iter().map(|&i| z[i]),
        ))
    }

    /// Chord iterations: further steps with the same frozen solve from residuals simulated at
    /// the current point, each accepted only if it lowers the kept rows' SSE (full, half or
    /// quarter step). One Gauss–Newton step overshoots on a concave response: the forward
    /// difference at the optimum is flatter than the response below it (the 12-piece mixture
    /// heap between γ 0.25 and 0.54 J/m² rises 13°/(J/m²), above 0.54 it rises 8°/(J/m²)).
    fn chord(&self, p: &Problem, mut x: Vec<f64>, iterations: usize) -> Result<Vec<f64>, GapError> {
        if iterations == 0 {
            return Ok(x);
        }
        let mut z = self.kept_z(p, &x)?;
        let mut cur = z.norm_squared();
        for _ in 0..iterations {
            let mut accepted = false;
            for scale in [1.0, 0.5, 0.25] {
                let xt = self.step(&x, &z, scale);
                if xt == x {
                    break;
                }
                let zt = match self.kept_z(p, &xt) {
                    Ok(zt) => zt,
                    Err(e) if e.is_no_heap() => continue,
                    Err(e) => return Err(e),
                };
                let c = zt.norm_squared();
                if c < cur {
                    (x, z, cur, accepted) = (xt, zt, c, true);
                    break;
                }
            }
            if !accepted {
                break;
            }
        }
        Ok(x)
    }
}

/// Variance of the residual of entry `i`'s seed mean on `p`'s seeds, in z units (the fixed sd
/// is measurement noise of the mean plus simulation noise of a mean over the fitting seeds; the
/// simulation part scales with the number of seeds, a curve point's strip-to-strip part does not).
fn residual_var_z(p: &Problem, i: usize) -> f64 {
    let e = &p.entries[i];
    let sd2 = p.sd[i] * p.sd[i];
    match e.kind {
        EntryKind::Response(_) => {
            let meas = e.scale * e.scale / e.n as f64;
            let sim = (sd2 - meas).max(0.0) * p.model.seeds as f64 / p.seeds().len() as f64;
            (meas + sim) / sd2
        }
        EntryKind::CurvePoint { .. } => 1.0,
    }
}

/// Expected squared held-out residual of fit row `r` (response units²) for a correct model: the
/// residual's own variance plus the fold's prediction variance, `l Σ lᵀ` with `l = G_r,cols ·
/// (JᵀJ)⁺Jᵀ` the linear leverage of the kept rows on the left-out prediction (the
/// linearised fold itself; for exact folds its first-order approximation) and `Σ` the kept
/// residuals' variances. A fold that extrapolates to a condition more sensitive to its
/// parameters than the kept ones (leverage > 1) amplifies their measurement noise, so its
/// held-out error is expected above the noise level even when the model is right.
fn fold_variance(
    p: &Problem,
    g: &nalgebra::DMatrix<f64>,
    fit: &FitResult,
    keep: &[usize],
    cols: &[usize],
    r: usize,
) -> f64 {
    let i = fit.rows[r];
    let own = residual_var_z(p, i);
    let pred = if cols.is_empty() || keep.is_empty() {
        0.0
    } else {
        let j = nalgebra::DMatrix::from_fn(keep.len(), cols.len(), |a, c| g[(keep[a], cols[c])]);
        let a = pinv_sym_scaled(&(j.transpose() * &j), 1e-12) * j.transpose();
        let gr = nalgebra::RowDVector::from_fn(cols.len(), |_, c| g[(r, cols[c])]);
        let l = gr * a;
        keep.iter()
            .enumerate()
            .map(|(q, &kr)| l[q] * l[q] * residual_var_z(p, fit.rows[kr]))
            .sum()
    };
    (own + pred) * p.sd[i] * p.sd[i]
}

/// Smallest eigenvalue of the kept rows' unit-diagonal `JᵀJ` at which the informed variables
/// are still told apart.
const IDENTIFIED_EIGENVALUE: f64 = 1e-6;

/// Clears `ident` of the last informed variables until the kept rows tell the rest apart (the
/// unit-diagonal scaled `JᵀJ` over them has no eigenvalue below [`IDENTIFIED_EIGENVALUE`]).
/// The extension's own parameter is last, so it goes first.
///
/// Why: each variable can be informed by the kept rows and still not separately. A step law of
/// the surface energy between the top layer and the rest, in the fold that leaves the top layer
/// out, acts on the kept layers exactly like the surface energy itself; the fold's solve then
/// leaves the step at the full-data optimum, fitted with the left-out layer, and its held-out
/// prediction would see the held-out data.
fn separately_identified(g: &nalgebra::DMatrix<f64>, keep: &[usize], ident: &mut [bool]) {
    // A variable informed only through its excursion (a flat local slope on a saturated
    // response) has no column to compare; it is left as the excursion test found it.
    let sloped = |c: usize| keep.iter().any(|&r| g[(r, c)] != 0.0);
    loop {
        let cols: Vec<usize> = (0..ident.len())
            .filter(|&c| ident[c] && sloped(c))
            .collect();
        if cols.len() < 2 {
            return;
        }
        let j = nalgebra::DMatrix::from_fn(keep.len(), cols.len(), |r, c| g[(keep[r], cols[c])]);
        let a = j.transpose() * &j;
        let d: Vec<f64> = (0..cols.len())
            .map(|k| a[(k, k)].max(1e-300).sqrt())
            .collect();
        let scaled =
            nalgebra::DMatrix::from_fn(cols.len(), cols.len(), |r, c| a[(r, c)] / (d[r] * d[c]));
        let smallest = scaled
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if smallest >= IDENTIFIED_EIGENVALUE {
            return;
        }
        if let Some(&last) = cols.last() {
            ident[last] = false;
        }
    }
}

/// Level at which kept rows' slopes must stand out of their seed noise to inform a variable.
const INFORMED_LEVEL: f64 = 0.05;

/// Whether the kept rows inform variable `c` through its local slope: slopes without seed noise
/// (one seed, or a deterministic response) that are not negligible next to the full data's, or
/// noisy slopes that are jointly significant. Forward differences of a chaotic response (a heap
/// of grains) on rows a variable hardly acts on are noise; a fold fitted to the two or three
/// conditions left would use that noise as signal, solve a nearly singular system and throw the
/// variable to a bound.
fn informed(j: &Jacobian, keep: &[usize], c: usize) -> bool {
    let full = j.value.column(c).norm();
    full > 0.0
        && stands_out(
            keep.iter().map(|&r| (j.value[(r, c)], j.noise[(r, c)])),
            1e-6 * full,
        )
}

/// Whether the kept rows inform a variable through its whole excursion: the fit with the variable
/// moved back to its start (`reset`) against the fit itself, paired over seeds. On a saturating
/// response (adhesion beyond its threshold) the local slope at the optimum can be lost in seed
/// noise while a kept condition still carries the variable's full effect.
fn excursion_informs(p: &Problem, fit: &FitResult, reset: &Prediction, keep: &[usize]) -> bool {
    let effect = |i: usize| {
        let d = (fit.pred.mean[i] - reset.mean[i]) / p.sd[i];
        let se = paired_se(&fit.pred.per_seed[i], &reset.per_seed[i]) / p.sd[i];
        (
            if d.is_finite() { d } else { 0.0 },
            if se.is_finite() { se } else { 0.0 },
        )
    };
    let full = fit
        .rows
        .iter()
        .map(|&i| effect(i).0.powi(2))
        .sum::<f64>()
        .sqrt();
    full > 0.0 && stands_out(keep.iter().map(|&r| effect(fit.rows[r])), 1e-6 * full)
}

/// (effect, its standard error) pairs in z units: effects with an error are tested jointly,
/// Σ (g/se)² above the χ²(df) quantile at [`INFORMED_LEVEL`]; effects without one count when
/// their norm exceeds `negligible`.
fn stands_out(effects: impl Iterator<Item = (f64, f64)>, negligible: f64) -> bool {
    let (mut q, mut df, mut exact) = (0.0, 0usize, 0.0);
    for (g, se) in effects {
        if se > 0.0 {
            q += (g / se).powi(2);
            df += 1;
        } else {
            exact += g * g;
        }
    }
    exact.sqrt() > negligible
        || (df > 0 && q > stats::chi2_quantile(1.0 - INFORMED_LEVEL, df as f64))
}

fn vars_bounds(p: &Problem, vars: &FitVars) -> Vec<(f64, f64)> {
    let mut b: Vec<(f64, f64)> = vars
        .slots
        .iter()
        .map(|&s| (p.layout.slots[s].lower, p.layout.slots[s].upper))
        .collect();
    if let Some(m) = vars.mechanism.as_deref().and_then(|m| p.registry.get(m)) {
        b.push((m.lower, m.upper));
    }
    b
}

pub struct GainInputs<'a> {
    pub baseline_pred: &'a Prediction,
    pub recalibrated: &'a FitResult,
    pub extended: &'a FitResult,
    /// `extended` re-evaluated on the held-out seeds ([`super::refit::reevaluate`]).
    pub extended_reseeded: &'a FitResult,
    pub heldout_before: &'a Prediction,
    pub heldout_after: &'a HeldOutPrediction,
    pub exact: bool,
}

pub fn measure(p: &Problem, g: GainInputs) -> Gain {
    let (rmse_before, noise_sd) = rmse_in_noise_units(p, g.baseline_pred, |_| true);
    let n = p.entries.len() as f64;
    let k0 = g.recalibrated.names.len() as f64;
    let k1 = g.extended.names.len() as f64;
    let delta = (g.recalibrated.sse - g.extended.sse).max(0.0);
    Gain {
        rmse_before,
        rmse_recalibrated: rmse_in_noise_units(p, &g.recalibrated.pred, |_| true).0,
        rmse_after: rmse_in_noise_units(p, &g.extended.pred, |_| true).0,
        rmse_after_heldout_seeds: rmse_in_noise_units(p, &g.extended_reseeded.pred, |_| true).0,
        heldout_rmse_before: rmse_in_noise_units(p, g.heldout_before, |_| true).0,
        heldout_rmse_after: rmse_in_noise_units(p, &g.heldout_after.pred, |_| true).0,
        heldout_expected_rmse: {
            let v: Vec<f64> = p
                .entries
                .iter()
                .zip(&g.heldout_after.expected_var)
                .filter(|(_, v)| v.is_finite())
                .map(|(e, v)| v / (e.scale * e.scale))
                .collect();
            (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
        },
        noise_sd,
        aic_before: g.recalibrated.sse + 2.0 * k0,
        aic_after: g.extended.sse + 2.0 * k1,
        bic_before: g.recalibrated.sse + k0 * n.ln(),
        bic_after: g.extended.sse + k1 * n.ln(),
        p_value: super::naming::scaled_nested_p(
            delta,
            g.extended.sse,
            g.extended.n_residuals,
            g.extended.names.len(),
            p.noise_df,
        ),
        heldout_method: if g.exact {
            "exact".into()
        } else {
            "linearised".into()
        },
        heldout_seeds: p.heldout_seeds().len(),
        seed_noise_shared_p: p.seed_noise_shared_p,
        heldout: p
            .entries
            .iter()
            .enumerate()
            .map(|(i, e)| HeldOut {
                measurement: p.data.measurements[e.measurement].id.clone(),
                response: e.label(),
                measured: e.y,
                before: g.heldout_before.mean[i],
                after: g.heldout_after.pred.mean[i],
                expected_sd: g.heldout_after.expected_var[i].sqrt(),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn jac(value: &[f64], noise: &[f64]) -> Jacobian {
        Jacobian {
            value: DMatrix::from_column_slice(value.len(), 1, value),
            noise: DMatrix::from_column_slice(noise.len(), 1, noise),
        }
    }

    /// Two kept rows whose slopes are one seed-noise unit each: Σ (G/se)² = 2 < χ²₂(0.95) = 5.99.
    #[test]
    fn slopes_within_their_seed_noise_do_not_inform() {
        let j = jac(&[40.0, 30.0, -30.0], &[5.0, 30.0, 30.0]);
        assert!(!informed(&j, &[1, 2], 0));
        assert!(informed(&j, &[0, 1], 0), "row 0 is 8 se from zero");
    }

    /// One kept row just either side of the χ²₁(0.95) = 3.841 line (|G/se| = 1.960).
    #[test]
    fn one_row_is_tested_at_the_five_percent_level() {
        assert!(informed(&jac(&[1.97, 9.0], &[1.0, 1.0]), &[0], 0));
        assert!(!informed(&jac(&[1.95, 9.0], &[1.0, 1.0]), &[0], 0));
    }

    /// One seed: no noise estimate, so any slope that is not negligible next to the full column
    /// counts, and a variable no kept row responds to does not.
    #[test]
    fn deterministic_slopes_inform_unless_negligible() {
        assert!(informed(&jac(&[1e-3, 2.0], &[0.0, 0.0]), &[0], 0));
        assert!(!informed(&jac(&[1e-7, 2.0], &[0.0, 0.0]), &[0], 0));
        assert!(!informed(&jac(&[0.0, 0.0], &[0.0, 0.0]), &[0, 1], 0));
    }
}
