//! Profile-likelihood intervals for a fit's parameters.
//!
//! The Wald interval `x̂ ± 1.96 sd`, with `sd` from `(GᵀG)⁻¹` at the optimum, assumes a
//! quadratic χ² surface whose curvature the forward-difference Jacobian measures. On these
//! problems neither holds: a saturating response (a heap's angle against adhesion, a strip's
//! plateau) bends the surface within the interval, and `G` carries the seed noise of the
//! simulations it differences. The profile interval asks the data directly: it is every value
//! `v` of one parameter for which the best fit with that parameter held at `v` (the others
//! refitted) is not worse than the optimum by more than the 95 % quantile of one degree of
//! freedom — χ²₁ with declared noise, F(1, ν) when the noise was estimated from ν pure-error
//! degrees of freedom — scaled by the residual variance when the fit is worse than noise, as
//! the Wald interval is. Every point of
//! the profile is a real simulation; the Jacobian only guides the refit of the other parameters.
//!
//! Cost: two brackets of at most [`MAX_EXPANSIONS`] + [`BISECTIONS`] profile points per
//! parameter, each one prediction plus [`CHORD_STEPS`] chord steps of the others.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::GapError;
use super::params::Point;
use super::problem::Problem;
use super::refit::{FitResult, FitVars, sse};
use super::stats::{one_df_quantile, pinv_sym_scaled};

/// Doublings of the Wald half-width while looking for the profile's crossing.
const MAX_EXPANSIONS: usize = 6;
/// Bisections of the bracket once the crossing is bracketed.
const BISECTIONS: usize = 5;
/// Gauss–Newton steps of the other parameters (frozen Jacobian) at each profile point.
const CHORD_STEPS: usize = 2;

/// One parameter's profile interval.
#[derive(Debug, Clone, Serialize)]
pub struct ProfileInterval {
    pub name: String,
    pub value: f64,
    /// 95 % profile interval (clipped to the bounds; a bound is an end when the profile never
    /// rises far enough on that side).
    pub interval: [f64; 2],
    /// Wald interval from `(GᵀG)⁻¹` at the optimum, for comparison.
    pub wald: [f64; 2],
    /// The χ² rise that defines the interval: χ²₁(0.95) or F(1, ν; 0.95), × max(1, χ²/(N − k)).
    pub threshold: f64,
    /// Lowest SSE met on the profile: below the fit's own when the optimiser stopped short.
    pub min_sse: f64,
    /// Simulated profile points `[value, SSE]`, for plotting.
    pub points: Vec<[f64; 2]>,
}

/// Profile intervals of every fitted variable of `fit`.
pub fn intervals(
    p: &Problem,
    fit: &FitResult,
    vars: &FitVars,
) -> Result<Vec<ProfileInterval>, GapError> {
    (0..vars.len()).map(|k| interval(p, fit, vars, k)).collect()
}

/// The profile interval of variable `k` of `fit`.
pub fn interval(
    p: &Problem,
    fit: &FitResult,
    vars: &FitVars,
    k: usize,
) -> Result<ProfileInterval, GapError> {
    let which: Vec<usize> = p
        .all()
        .into_iter()
        .filter(|&m| fit.rows.iter().any(|&i| p.entries[i].measurement == m))
        .collect();
    let bs = vars.bounds_steps(p);
    let (lo, hi, step) = bs[k];
    let x_hat = fit.values.clone();
    let n = fit.rows.len();
    let dof = n.saturating_sub(vars.len()).max(1) as f64;
    let threshold = one_df_quantile(0.95, p.noise_df) * (fit.sse / dof).max(1.0);
    let g = &fit.jacobian.value;
    let others: Vec<usize> = (0..vars.len()).filter(|&j| j != k).collect();
    let g_o = DMatrix::from_fn(g.nrows(), others.len(), |r, c| g[(r, others[c])]);
    let g_k = g.column(k).into_owned();
    // Least-squares solve of the other parameters against a residual vector (frozen Jacobian).
    let solve_o = pinv_sym_scaled(&(g_o.transpose() * &g_o), 1e-12) * g_o.transpose();
    let shift_o = &solve_o * &g_k;
    let wald_sd = fit.sd.get(k).copied().unwrap_or(0.0);
    let wald = [
        (x_hat[k] - 1.96 * wald_sd).max(lo),
        (x_hat[k] + 1.96 * wald_sd).min(hi),
    ];
    let mut points: Vec<[f64; 2]> = vec![[x_hat[k], fit.sse]];
    let mut min_sse = fit.sse;
    // The profile at v: the others start at their conditional linear optimum and take chord
    // steps from simulated residuals; the lowest SSE met is the profile's value.
    let profile = |v: f64| -> Result<f64, GapError> {
        let mut x = x_hat.clone();
        x[k] = v;
        for (c, &j) in others.iter().enumerate() {
            x[j] = (x_hat[j] - shift_o[c] * (v - x_hat[k])).clamp(bs[j].0, bs[j].1);
        }
        let mut best = f64::INFINITY;
        for it in 0..=CHORD_STEPS {
            let point: Point = vars.set(&fit.point, &x);
            let pred = p.predict(&point, &which)?;
            let s = sse(p, &pred, &fit.rows);
            if s >= best {
                break;
            }
            best = s;
            if it == CHORD_STEPS || others.is_empty() {
                break;
            }
            let z = p.z(&pred);
            let zr = DVector::from_iterator(n, fit.rows.iter().map(|&i| z[i]));
            let d = &solve_o * zr;
            for (c, &j) in others.iter().enumerate() {
                x[j] = (x[j] + d[c]).clamp(bs[j].0, bs[j].1);
            }
        }
        Ok(best)
    };
    let mut ends = [lo, hi];
    for (side, dir) in [(0usize, -1.0f64), (1, 1.0)] {
        let bound = if dir < 0.0 { lo } else { hi };
        // The first probe at the Wald half-width: the profile's own scale. A mechanism's step
        // is the scale of its finite difference, which can be far beyond the interval (the lab
        // strip's viscosity: a step of 10 000 Pa·s against a Wald half-width of 63), and
        // [`BISECTIONS`] halvings of such a bracket leave it wider than the interval itself.
        let mut w = if wald_sd > 0.0 && wald_sd.is_finite() {
            1.96 * wald_sd
        } else {
            step
        };
        let mut inside = x_hat[k];
        let mut s_inside = fit.sse;
        let mut crossed: Option<(f64, f64)> = None;
        for _ in 0..MAX_EXPANSIONS {
            let v = (x_hat[k] + dir * w).clamp(lo, hi);
            if (v - inside).abs() <= 1e-12 * step.max(1e-300) {
                break;
            }
            let s = profile(v)?;
            points.push([v, s]);
            min_sse = min_sse.min(s);
            if s - min_sse > threshold {
                crossed = Some((v, s));
                break;
            }
            (inside, s_inside) = (v, s);
            if v == bound {
                break;
            }
            w *= 2.0;
        }
        ends[side] = match crossed {
            None => bound,
            Some((mut out, mut s_out)) => {
                for _ in 0..BISECTIONS {
                    let mid = 0.5 * (inside + out);
                    let s = profile(mid)?;
                    points.push([mid, s]);
                    min_sse = min_sse.min(s);
                    if s - min_sse > threshold {
                        (out, s_out) = (mid, s);
                    } else {
                        (inside, s_inside) = (mid, s);
                    }
                }
                crossing(inside, s_inside, out, s_out, min_sse + threshold)
            }
        };
    }
    points.sort_by(|a, b| a[0].total_cmp(&b[0]));
    Ok(ProfileInterval {
        name: fit.names.get(k).cloned().unwrap_or_default(),
        value: x_hat[k],
        interval: [ends[0].min(x_hat[k]), ends[1].max(x_hat[k])],
        wald,
        threshold,
        min_sse,
        points,
    })
}

/// Where the profile crosses `level` in the last bracket `[inside, out]`: the secant through
/// its two simulated ends (the profile is near quadratic over a bracket 1/32 of the search
/// width, so the secant is accurate to the square of that), the midpoint when the ends do not
/// straddle `level` (the minimum moved during the search). The midpoint alone left the edge
/// up to half a bracket from the crossing.
fn crossing(inside: f64, s_inside: f64, out: f64, s_out: f64, level: f64) -> f64 {
    let (below, above) = (level - s_inside, s_out - level);
    if below >= 0.0 && above > 0.0 && (below + above).is_finite() {
        inside + (out - inside) * below / (below + above)
    } else {
        0.5 * (inside + out)
    }
}

#[cfg(test)]
mod tests {
    use super::crossing;

    #[test]
    fn the_edge_is_the_secant_crossing_of_the_last_bracket() {
        // SSE 1 at 0, 5 at 1, level 2: a quarter of the way out.
        assert!((crossing(0.0, 1.0, 1.0, 5.0, 2.0) - 0.25).abs() < 1e-15);
        // Downwards too.
        assert!((crossing(0.0, 1.0, -2.0, 3.0, 2.0) + 1.0).abs() < 1e-15);
        // Ends that do not straddle the level (the minimum fell below both): the midpoint.
        assert_eq!(crossing(0.0, 3.0, 1.0, 5.0, 2.0), 0.5);
    }
}
