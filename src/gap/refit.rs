//! Refits by optimisation over simulations: Levenberg–Marquardt (Marquardt's diagonal scaling, so
//! parameters of very different size mix) on the standardised residuals, with forward-difference
//! Jacobians from real simulations at each variable's step, a coordinate probe (± 1, 4, 16 steps per
//! variable) when a damped step no longer helps, bounds by clipping, and the
//! covariance `(GᵀG)⁻¹ · max(1, χ²/(N − k))` at the optimum (inflated when the fit is still
//! worse than noise, so intervals stay honest).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;

use super::GapError;
use super::params::Point;
use super::problem::{Prediction, Problem};
use super::stats::pinv_sym_scaled;

/// What is free in a fit: calibrated-parameter slots and at most one mechanism.
#[derive(Debug, Clone, Default)]
pub struct FitVars {
    pub slots: Vec<usize>,
    pub mechanism: Option<String>,
}

impl FitVars {
    pub fn len(&self) -> usize {
        self.slots.len() + usize::from(self.mechanism.is_some())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn names(&self, p: &Problem) -> Vec<String> {
        let mut v: Vec<String> = self
            .slots
            .iter()
            .map(|&s| p.layout.slots[s].label())
            .collect();
        if let Some(m) = &self.mechanism {
            v.push(m.clone());
        }
        v
    }

    pub fn get(&self, point: &Point) -> Vec<f64> {
        let mut v: Vec<f64> = self.slots.iter().map(|&s| point.slots[s]).collect();
        if let Some(m) = &self.mechanism {
            v.push(point.mechanisms.get(m).copied().unwrap_or(0.0));
        }
        v
    }

    pub fn set(&self, base: &Point, x: &[f64]) -> Point {
        let mut p = base.clone();
        for (k, &s) in self.slots.iter().enumerate() {
            p.slots[s] = x[k];
        }
        if let Some(m) = &self.mechanism {
            p.mechanisms.insert(m.clone(), x[self.slots.len()]);
        }
        p
    }

    pub(super) fn bounds_steps(&self, p: &Problem) -> Vec<(f64, f64, f64)> {
        let mut v: Vec<(f64, f64, f64)> = self
            .slots
            .iter()
            .map(|&s| {
                let sl = &p.layout.slots[s];
                (sl.lower, sl.upper, sl.step)
            })
            .collect();
        if let Some(m) = &self.mechanism
            && let Some(mech) = p.registry.get(m)
        {
            v.push((mech.lower, mech.upper, mech.step));
        }
        v
    }

    fn affected(&self, p: &Problem, k: usize) -> Vec<usize> {
        if k < self.slots.len() {
            p.slot_measurements(self.slots[k])
        } else {
            p.mechanism_measurements(self.mechanism.as_deref().unwrap_or(""))
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct FitResult {
    pub names: Vec<String>,
    pub values: Vec<f64>,
    pub sd: Vec<f64>,
    pub sse: f64,
    pub n_residuals: usize,
    pub iterations: usize,
    /// Whether the search ended at a minimum it can resolve ([`material_decrease`]): a fit that stalled
    /// (the damped steps and coordinate probes all failed while the Gauss–Newton model still
    /// promises a material decrease) or ran out of iterations still descending is not one, and
    /// is never reported as a cause (docs/gap.md, "Naming").
    pub converged: bool,
    /// The SSE decrease the undamped Gauss–Newton step promises at the end, `bᵀ(GᵀG)⁺b` with
    /// `b = Gᵀz`: ~0 at a minimum.
    pub predicted_decrease: f64,
    #[serde(skip)]
    pub point: Point,
    #[serde(skip)]
    pub pred: Prediction,
    /// d(μ/sd)/dx at the optimum with its seed noise, rows = entries of the fitted measurements.
    #[serde(skip)]
    pub jacobian: Jacobian,
    #[serde(skip)]
    pub rows: Vec<usize>,
}

/// Entries (row indices) belonging to the measurements in `which`.
pub fn rows_of(p: &Problem, which: &[usize]) -> Vec<usize> {
    p.entries
        .iter()
        .enumerate()
        .filter(|(_, e)| which.contains(&e.measurement))
        .map(|(i, _)| i)
        .collect()
}

pub fn sse(p: &Problem, pred: &Prediction, rows: &[usize]) -> f64 {
    let z = p.z(pred);
    rows.iter().map(|&i| z[i] * z[i]).sum()
}

/// A forward-difference Jacobian and the seed noise of each of its entries.
#[derive(Debug, Clone)]
pub struct Jacobian {
    /// `G[row, k] = (μ(x + h_k e_k) − μ(x)) / (h_k sd)`: z units per unit of variable `k`.
    pub value: DMatrix<f64>,
    /// Standard error of each entry from the paired per-seed differences (both predictions run
    /// the same seeds): sd of the differences / √seeds, same units. 0 where a row is not
    /// affected by the variable or the model runs one seed.
    pub noise: DMatrix<f64>,
}

/// Forward differences over `rows` at each variable's step (inward at an upper bound).
pub fn jacobian(
    p: &Problem,
    point: &Point,
    vars: &FitVars,
    which: &[usize],
    rows: &[usize],
    at: &Prediction,
) -> Result<Jacobian, GapError> {
    let x = vars.get(point);
    let bs = vars.bounds_steps(p);
    let cols: Vec<(Vec<f64>, Vec<f64>)> = (0..vars.len())
        .into_par_iter()
        .map(|k| {
            let (lo, hi, h) = bs[k];
            let h = if x[k] + h <= hi {
                h
            } else if x[k] - h >= lo {
                -h
            } else {
                0.5 * (hi - lo) * (hi - x[k]).signum()
            };
            let affected: Vec<usize> = vars
                .affected(p, k)
                .into_iter()
                .filter(|m| which.contains(m))
                .collect();
            let mut col = vec![0.0; rows.len()];
            let mut noise = vec![0.0; rows.len()];
            if affected.is_empty() || h == 0.0 {
                return Ok((col, noise));
            }
            let mut xk = x.clone();
            xk[k] += h;
            let (h, pk) = match p.predict(&vars.set(point, &xk), &affected) {
                Ok(pk) => (h, pk),
                // No heap one step on: difference backwards when the other side is in bounds.
                Err(e) if e.is_no_heap() && x[k] - h >= lo && x[k] - h <= hi => {
                    xk[k] = x[k] - h;
                    (-h, p.predict(&vars.set(point, &xk), &affected)?)
                }
                Err(e) => return Err(e),
            };
            for (r, &i) in rows.iter().enumerate() {
                if pk.mean[i].is_finite() {
                    col[r] = (pk.mean[i] - at.mean[i]) / (h * p.sd[i]);
                    noise[r] = paired_se(&pk.per_seed[i], &at.per_seed[i]) / (h.abs() * p.sd[i]);
                }
            }
            Ok((col, noise))
        })
        .collect::<Result<_, GapError>>()?;
    Ok(Jacobian {
        value: DMatrix::from_fn(rows.len(), vars.len(), |r, k| cols[k].0[r]),
        noise: DMatrix::from_fn(rows.len(), vars.len(), |r, k| cols[k].1[r]),
    })
}

/// Standard error of the mean of the paired differences `a − b` (0 for fewer than two pairs).
pub(super) fn paired_se(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    if n < 2 || b.len() != n {
        return 0.0;
    }
    let m = d.iter().sum::<f64>() / n as f64;
    let v = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (v / n as f64).sqrt()
}

/// The best of the coordinate moves `x ± {1, 4, 16} step_k` (within bounds), if any lowers the
/// SSE: a response quantised by the recording (a break one sample later) hides a slope below
/// some multiple of the step.
fn pattern_step(
    p: &Problem,
    point: &Point,
    vars: &FitVars,
    which: &[usize],
    rows: &[usize],
    cur: f64,
    bs: &[(f64, f64, f64)],
) -> Result<Option<(Point, Prediction, f64)>, GapError> {
    let x0 = vars.get(point);
    let moves: Vec<Vec<f64>> = (0..x0.len())
        .flat_map(|k| [-16.0, -4.0, -1.0, 1.0, 4.0, 16.0].map(|m| (k, m)))
        .filter_map(|(k, m)| {
            let (lo, hi, h) = bs[k];
            let v = (x0[k] + m * h).clamp(lo, hi);
            ((v - x0[k]).abs() > 1e-6 * h).then(|| {
                let mut x = x0.clone();
                x[k] = v;
                x
            })
        })
        .collect();
    let tried: Vec<Option<(Point, Prediction, f64)>> = moves
        .into_par_iter()
        .map(|x| {
            let cand = vars.set(point, &x);
            match p.predict(&cand, which) {
                Ok(pred) => {
                    let c = sse(p, &pred, rows);
                    Ok(Some((cand, pred, c)))
                }
                Err(e) if e.is_no_heap() => Ok(None),
                Err(e) => Err(e),
            }
        })
        .collect::<Result<_, GapError>>()?;
    Ok(tried
        .into_iter()
        .flatten()
        .filter(|t| t.2 < cur)
        .min_by(|a, b| a.2.total_cmp(&b.2)))
}

/// Fraction of a parameter's standard error below which a damped step counts as no move.
const RESOLVABLE_SE: f64 = 0.05;

fn a_kk(diag: &[f64], k: usize) -> f64 {
    diag.get(k).copied().unwrap_or(0.0)
}

/// The smallest move of a variable worth a prediction: a twentieth of its standard error with
/// the others held, `1/√(GᵀG)ₖₖ` in the units of the standardised residuals, and never below a
/// millionth of its step.
///
/// Why: every trial point costs a full prediction (on the Korla data, 8 mixture heaps), and the
/// damping loop shrinks the step fourfold per rejection. Without a floor it probed surface
/// energies differing in the fifth to seventh digit (0.53836…0.53847 J/m², a staircase the seed
/// noise cannot resolve) for hours; a move of 5 % of the standard error changes the χ² by
/// ~0.0025 at the optimum.
fn smallest_move(step: f64, a_kk: f64) -> f64 {
    let floor = 1e-6 * step;
    if a_kk > 0.0 && a_kk.is_finite() {
        (RESOLVABLE_SE / a_kk.sqrt()).max(floor)
    } else {
        floor
    }
}

/// Levenberg–Marquardt from `start` over the measurements `which`.
pub fn refit(
    p: &Problem,
    start: &Point,
    vars: &FitVars,
    which: &[usize],
    iterations: usize,
) -> Result<FitResult, GapError> {
    let rows = rows_of(p, which);
    let bs = vars.bounds_steps(p);
    let clip = |x: &mut Vec<f64>| {
        for (k, v) in x.iter_mut().enumerate() {
            *v = v.clamp(bs[k].0, bs[k].1);
        }
    };
    let mut point = start.clone();
    let mut pred = p.predict(&point, which)?;
    let mut cur = sse(p, &pred, &rows);
    let mut lambda = 1e-3;
    let mut its = 0;
    let mut jac = jacobian(p, &point, vars, which, &rows, &pred)?;
    if !vars.is_empty() {
        for _ in 0..iterations {
            its += 1;
            let z = p.z(&pred);
            let zr = DVector::from_iterator(rows.len(), rows.iter().map(|&i| z[i]));
            let g = &jac.value;
            let a = g.transpose() * g;
            let b = g.transpose() * zr;
            let dmax = a.diagonal().max().max(1e-300);
            let a_diag: Vec<f64> = a.diagonal().iter().copied().collect();
            let mut accepted = false;
            let x0 = vars.get(&point);
            for _ in 0..10 {
                let mut damped = a.clone();
                for k in 0..a.nrows() {
                    damped[(k, k)] += lambda * (a[(k, k)] + 1e-9 * dmax);
                }
                let step = pinv_sym_scaled(&damped, 1e-12) * &b;
                let mut x1: Vec<f64> = x0.iter().zip(step.iter()).map(|(a, d)| a + d).collect();
                clip(&mut x1);
                let moved =
                    x1.iter().zip(&x0).enumerate().any(|(k, (a, b))| {
                        (a - b).abs() > smallest_move(bs[k].2, a_kk(&a_diag, k))
                    });
                if !moved {
                    break;
                }
                let cand = vars.set(&point, &x1);
                let cpred = match p.predict(&cand, which) {
                    Ok(cpred) => cpred,
                    Err(e) if e.is_no_heap() => {
                        lambda *= 4.0;
                        continue;
                    }
                    Err(e) => return Err(e),
                };
                let c = sse(p, &cpred, &rows);
                if c < cur {
                    let gain = cur - c;
                    point = cand;
                    pred = cpred;
                    cur = c;
                    lambda = (lambda / 3.0).max(1e-7);
                    accepted = gain > 1e-4 * cur.max(1.0);
                    break;
                }
                lambda *= 4.0;
            }
            if !accepted {
                // A bond that breaks one step later makes a response piecewise in the parameters,
                // so a forward-difference Jacobian can miss a direction the data still pull along
                // (seen: the bond stiffness frozen while a 2-residual fit stayed 8 χ² units above
                // an exact one). Before giving up, probe each variable by ± 1, 4 and 16 steps.
                match pattern_step(p, &point, vars, which, &rows, cur, &bs)? {
                    Some((cand, cpred, c)) if cur - c > 1e-4 * cur.max(1.0) => {
                        point = cand;
                        pred = cpred;
                        cur = c;
                    }
                    _ => break,
                }
            }
            jac = jacobian(p, &point, vars, which, &rows, &pred)?;
        }
    }
    Ok(fit_result(p, vars, point, pred, jac, rows, its))
}

/// A fit's optimum simulated again on `p`'s seeds (e.g. [`Problem::on_seeds`] with seeds the
/// optimiser never saw): prediction, SSE, Jacobian and parameter sd from those seeds.
pub fn reevaluate(p: &Problem, fit: &FitResult, vars: &FitVars) -> Result<FitResult, GapError> {
    let which: Vec<usize> = p
        .all()
        .into_iter()
        .filter(|&m| fit.rows.iter().any(|&i| p.entries[i].measurement == m))
        .collect();
    let pred = p.predict(&fit.point, &which)?;
    let jac = jacobian(p, &fit.point, vars, &which, &fit.rows, &pred)?;
    let rows = fit.rows.clone();
    Ok(fit_result(
        p,
        vars,
        fit.point.clone(),
        pred,
        jac,
        rows,
        fit.iterations,
    ))
}

/// Gauss–Newton covariance at the optimum, inflated by the residual variance when it exceeds 1.
fn fit_result(
    p: &Problem,
    vars: &FitVars,
    point: Point,
    pred: Prediction,
    jac: Jacobian,
    rows: Vec<usize>,
    iterations: usize,
) -> FitResult {
    let k = vars.len();
    let cur = sse(p, &pred, &rows);
    let dof = rows.len().saturating_sub(k).max(1) as f64;
    let g = &jac.value;
    let cov = pinv_sym_scaled(&(g.transpose() * g), 1e-12) * (cur / dof).max(1.0);
    let sd = (0..k).map(|i| cov[(i, i)].max(0.0).sqrt()).collect();
    let predicted_decrease = gauss_newton_decrease(p, &pred, &jac, &rows);
    FitResult {
        converged: predicted_decrease <= material_decrease(cur, k),
        names: vars.names(p),
        values: vars.get(&point),
        sd,
        sse: cur,
        n_residuals: rows.len(),
        iterations,
        predicted_decrease,
        point,
        pred,
        jacobian: jac,
        rows,
    }
}

/// `bᵀ(GᵀG)⁺b`, `b = Gᵀz` over `rows`: the SSE decrease of the undamped Gauss–Newton step from
/// `pred` (0 when nothing is free).
fn gauss_newton_decrease(p: &Problem, pred: &Prediction, jac: &Jacobian, rows: &[usize]) -> f64 {
    let g = &jac.value;
    if g.ncols() == 0 || g.nrows() != rows.len() {
        return 0.0;
    }
    let z = p.z(pred);
    let zr = DVector::from_iterator(rows.len(), rows.iter().map(|&i| z[i]));
    let b = g.transpose() * zr;
    let step = pinv_sym_scaled(&(g.transpose() * g), 1e-12) * &b;
    b.dot(&step).max(0.0)
}

/// The promised SSE decrease above which a fit of `k` variables has not converged: the χ²ₖ 99 %
/// quantile (a forward-difference Jacobian with seed noise promises a decrease of about χ²ₖ
/// at a true minimum, so only more than that is a direction left unexplored), or 1 % of the SSE
/// where the fit is far worse than noise (a large χ² carries a large Gauss–Newton error of
/// its own).
///
/// Found on an unseen anisotropy twin: LM stalled with the bond stiffness at 4.785e8 against
/// 5.19e8 and χ² 8235 over 48, and the report called the true mechanism a partial cause.
pub fn material_decrease(sse: f64, k: usize) -> f64 {
    super::stats::chi2_quantile(0.99, k.max(1) as f64).max(0.01 * sse)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_smallest_move_is_a_twentieth_of_the_conditional_standard_error() {
        // (GᵀG)ₖₖ = 100: conditional sd 0.1, floor 0.005.
        assert!((smallest_move(1.0, 100.0) - 0.005).abs() < 1e-15);
        // No information on the variable, or so much that 5 % of its sd is below the step's
        // millionth: the millionth.
        assert_eq!(smallest_move(2.0, 0.0), 2e-6);
        assert_eq!(smallest_move(2.0, f64::INFINITY), 2e-6);
        assert_eq!(smallest_move(2.0, 1e20), 2e-6);
    }
}
