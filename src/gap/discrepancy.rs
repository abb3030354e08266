//! What the baseline gets wrong: the lack-of-fit test over all standardised residuals, residuals
//! per measurement, residual trends against every condition key (numeric: slope test;
//! categorical: group test), and residuals along measured curves with a one-line finding
//! ("simulated force_n 30 % low beyond 12.0 mm").
//!
//! Units: `rmse` and `noise_sd` are in units of the measurement sd of one replicate of each
//! response (so mixed responses can be pooled); `noise_sd` is the rmse a correct model would
//! show (measurement noise of the mean plus simulation noise of the seed mean).

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::{Map, Value};

use super::measurements::numeric_covariate;
use super::problem::{EntryKind, Prediction, Problem};
use super::stats;

#[derive(Debug, Clone, Serialize)]
pub struct Discrepancy {
    pub significant: bool,
    pub p_value: f64,
    pub rmse: f64,
    pub noise_sd: f64,
    /// `zᵀ R⁻¹ z` (`Σ z²` where the prediction's seed noise is independent between conditions,
    /// the shared seed draw counted once where it is not: [`Problem::chi2`]) and the number of
    /// residuals.
    pub chi2: f64,
    pub n_residuals: usize,
    /// Pure-error degrees of freedom behind the noise estimate (`null`: declared noise).
    pub noise_df: Option<usize>,
    /// Parameters fitted to these residuals (0 for the baseline as given): the lack-of-fit test
    /// then has `n_residuals − fitted_parameters` degrees of freedom.
    pub fitted_parameters: usize,
    /// Correlation between conditions' simulation seed noise in the assessed prediction, which
    /// the statistic allows for (0: independent, or not testable).
    pub seed_correlation: f64,
    pub by_measurement: Vec<MeasurementResidual>,
    pub trends: Vec<Trend>,
    pub summary: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct MeasurementResidual {
    pub id: String,
    pub experiment: String,
    pub conditions: Map<String, Value>,
    pub responses: Vec<ResponseResidual>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curve: Option<CurveResidual>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ResponseResidual {
    pub response: String,
    pub measured: f64,
    pub simulated: f64,
    pub simulated_sd: f64,
    /// measured − simulated.
    pub residual: f64,
    pub relative_percent: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct CurveResidual {
    pub points: Vec<CurvePoint>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub finding: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CurvePoint {
    pub x: f64,
    pub measured: f64,
    pub simulated: f64,
    /// (measured − simulated) / peak of the measured curve, in %.
    pub relative_percent: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Trend {
    pub covariate: String,
    pub response: String,
    /// Slope of the standardised residual per unit covariate (numeric covariates only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slope: Option<f64>,
    pub p_value: f64,
    pub significant: bool,
    pub description: String,
}

/// rmse and noise level (module header units) over the entries selected by `keep`.
pub fn rmse_in_noise_units(
    p: &Problem,
    pred: &Prediction,
    keep: impl Fn(usize) -> bool,
) -> (f64, f64) {
    let (mut s, mut v, mut n) = (0.0, 0.0, 0usize);
    for (i, e) in p.entries.iter().enumerate() {
        if !keep(i) || !pred.mean[i].is_finite() {
            continue;
        }
        s += ((e.y - pred.mean[i]) / e.scale).powi(2);
        v += (p.sd[i] / e.scale).powi(2);
        n += 1;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    ((s / n as f64).sqrt(), (v / n as f64).sqrt())
}

/// What the baseline, as given, gets wrong.
pub fn assess(p: &Problem, pred: &Prediction) -> Discrepancy {
    assess_fitted(p, pred, 0)
}

/// What a model with `fitted` parameters fitted to these very residuals still gets wrong (the
/// extension's own lack of fit): the same residuals and weights as the baseline's test, with `fitted`
/// degrees of freedom fewer.
pub fn assess_fitted(p: &Problem, pred: &Prediction, fitted: usize) -> Discrepancy {
    let z = p.z(pred);
    let (q, seed_correlation) = p.chi2(&z, pred);
    let n = z.len();
    let dof = n.saturating_sub(fitted).max(1);
    let p_value = stats::lack_of_fit_p(q, dof, p.noise_df);
    let alpha = p.model.analysis.alpha;
    let (rmse, noise_sd) = rmse_in_noise_units(p, pred, |_| true);
    let by_measurement = per_measurement(p, pred, &z);
    let trends = trends(p, &z, alpha);
    let significant = p_value < alpha;
    let mut dof_note = if fitted == 0 {
        String::new()
    } else {
        format!(", {dof} degrees of freedom after {fitted} fitted")
    };
    if seed_correlation > 0.0 {
        dof_note.push_str(&format!(
            ", seed noise shared between conditions (ρ = {seed_correlation:.2}) counted once"
        ));
    }
    let mut summary = match (significant, fitted) {
        (true, _) => format!(
            "misfit beyond noise: χ² = {q:.1} over {n} residuals{dof_note} (p = {p_value:.2e}), rmse {rmse:.2} vs noise {noise_sd:.2}"
        ),
        (false, 0) => format!(
            "no misfit beyond noise: χ² = {q:.1} over {n} residuals{dof_note} (p = {p_value:.3}); the model is adequate for these data"
        ),
        (false, _) => format!(
            "no misfit beyond noise: χ² = {q:.1} over {n} residuals{dof_note} (p = {p_value:.3}); what remains is consistent with noise"
        ),
    };
    for t in trends.iter().filter(|t| t.significant) {
        summary.push_str("; ");
        summary.push_str(&t.description);
    }
    for f in by_measurement.iter().filter_map(|m| {
        m.curve
            .as_ref()
            .and_then(|c| c.finding.as_ref().map(|f| (m, f)))
    }) {
        summary.push_str(&format!("; {}: {}", f.0.id, f.1));
    }
    Discrepancy {
        significant,
        p_value,
        rmse,
        noise_sd,
        chi2: q,
        n_residuals: n,
        noise_df: p.noise_df,
        fitted_parameters: fitted,
        seed_correlation,
        by_measurement,
        trends,
        summary,
    }
}

fn per_measurement(p: &Problem, pred: &Prediction, z: &[f64]) -> Vec<MeasurementResidual> {
    p.data
        .measurements
        .iter()
        .enumerate()
        .map(|(mi, m)| {
            let mut responses = Vec::new();
            let mut points = Vec::new();
            let curve_peak = m.curve.as_ref().map_or(0.0, |c| {
                c.points.iter().map(|p| p[1].abs()).fold(0.0, f64::max)
            });
            for (i, e) in p
                .entries
                .iter()
                .enumerate()
                .filter(|(_, e)| e.measurement == mi)
            {
                let sim = pred.mean[i];
                let rel = 100.0 * (e.y - sim) / sim.abs().max(1e-300);
                match &e.kind {
                    EntryKind::Response(r) => responses.push(ResponseResidual {
                        response: r.clone(),
                        measured: e.y,
                        simulated: sim,
                        simulated_sd: pred.var[i].max(0.0).sqrt(),
                        residual: e.y - sim,
                        relative_percent: rel,
                        z: z[i],
                    }),
                    EntryKind::CurvePoint { x, .. } => {
                        let peak = curve_peak.max(1e-300);
                        points.push(CurvePoint {
                            x: *x,
                            measured: e.y,
                            simulated: sim,
                            relative_percent: 100.0 * (e.y - sim) / peak,
                            z: z[i],
                        })
                    }
                }
            }
            let curve = m.curve.as_ref().map(|c| CurveResidual {
                finding: curve_finding(&points, &c.x, &c.y),
                points,
            });
            MeasurementResidual {
                id: m.id.clone(),
                experiment: m.experiment.clone(),
                conditions: m.conditions.clone(),
                responses,
                curve,
            }
        })
        .collect()
}

/// The longest run (≥ 2 points) of same-signed residuals beyond 2 sd, in words.
fn curve_finding(points: &[CurvePoint], x_name: &str, y_name: &str) -> Option<String> {
    let sign = |c: &CurvePoint| {
        if c.z > 2.0 {
            1
        } else if c.z < -2.0 {
            -1
        } else {
            0
        }
    };
    let (mut best, mut start) = ((0usize, 0usize), 0usize);
    for i in 0..=points.len() {
        let brk = i == points.len()
            || sign(&points[i]) == 0
            || (i > start && sign(&points[i]) != sign(&points[start]));
        if brk {
            if i > start && i - start > best.1 - best.0 {
                best = (start, i);
            }
            start = if i < points.len() && sign(&points[i]) != 0 {
                i
            } else {
                i + 1
            };
        }
    }
    let (a, b) = best;
    if b < a + 2 {
        return None;
    }
    let run = &points[a..b];
    let (ms, ss) = run
        .iter()
        .fold((0.0, 0.0), |(m, s), c| (m + c.measured, s + c.simulated));
    let pct = 100.0 * (ms - ss).abs() / ms.abs().max(ss.abs()).max(1e-300);
    let word = if ms > ss { "low" } else { "high" };
    let unit = x_name.rsplit_once('_').map_or("", |(_, u)| u);
    let where_ = if b == points.len() {
        format!("beyond {:.1} {unit}", run[0].x)
    } else if a == 0 {
        format!("below {:.1} {unit}", run[run.len() - 1].x)
    } else {
        format!(
            "between {:.1} and {:.1} {unit}",
            run[0].x,
            run[run.len() - 1].x
        )
    };
    Some(format!(
        "simulated {y_name} {pct:.0} % {word} {}",
        where_.trim_end()
    ))
}

fn trends(p: &Problem, z: &[f64], alpha: f64) -> Vec<Trend> {
    // covariate → response → (numeric x or category, z)
    let mut keys: Vec<String> = p
        .data
        .measurements
        .iter()
        .flat_map(|m| m.conditions.keys().cloned())
        .collect();
    keys.sort();
    keys.dedup();
    let mut out = Vec::new();
    for key in keys {
        let mut by_resp: BTreeMap<String, Vec<(Value, f64)>> = BTreeMap::new();
        for (i, e) in p.entries.iter().enumerate() {
            let m = &p.data.measurements[e.measurement];
            let Some(v) = m.conditions.get(&key) else {
                continue;
            };
            let name = match &e.kind {
                EntryKind::Response(r) => r.clone(),
                EntryKind::CurvePoint { .. } => format!("curve {}", e.response_name(p.data)),
            };
            by_resp.entry(name).or_default().push((v.clone(), z[i]));
        }
        for (resp, pts) in by_resp {
            let numeric: Option<Vec<f64>> = pts.iter().map(|(v, _)| numeric_covariate(v)).collect();
            let zs: Vec<f64> = pts.iter().map(|(_, z)| *z).collect();
            let (slope, pv) = match numeric {
                Some(x) => match stats::slope_test(&x, &zs) {
                    Some((b, pv)) => (Some(b), pv),
                    None => continue,
                },
                None => {
                    let mut groups: BTreeMap<String, Vec<f64>> = BTreeMap::new();
                    for (v, z) in &pts {
                        groups
                            .entry(super::model::group_name(v))
                            .or_default()
                            .push(*z);
                    }
                    match stats::group_test(&groups.into_values().collect::<Vec<_>>()) {
                        Some(pv) => (None, pv),
                        None => continue,
                    }
                }
            };
            let description = match slope {
                Some(b) => format!(
                    "{resp}: simulation increasingly too {} as {key} rises (p = {pv:.2e})",
                    if b > 0.0 { "low" } else { "high" }
                ),
                None => format!("{resp}: residuals differ between {key} groups (p = {pv:.2e})"),
            };
            out.push(Trend {
                covariate: key.clone(),
                response: resp,
                slope,
                p_value: pv,
                significant: pv < alpha,
                description,
            });
        }
    }
    out
}
