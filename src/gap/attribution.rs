//! Naming the cause: signatures, the score test, confounding and the discriminating measurement.
//!
//! A candidate's signature is the change of every standardised prediction per unit θ near the
//! baseline (forward difference at the mechanism's step, real simulations). The calibrated
//! parameters' own signatures are projected out first (a mechanism that a recalibration can mimic
//! explains nothing new). With `g̃`, `r̃` the projected signature and residuals, the score
//! statistic `(g̃ᵀr̃)²/(g̃ᵀg̃)` is χ²₁ under "θ = 0"; the explained fraction is its share of
//! `r̃ᵀr̃`. Mechanisms bounded at 0 explain nothing when the best linear θ has the wrong sign.
//! Two candidates whose projected signatures have |cos| ≥ `analysis.confounding_cosine`, or whose
//! refits the data cannot tell apart, are confounded; then the measurement (condition) whose
//! predictions under the two refitted alternatives differ most, in noise units, is suggested.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Map, Value};

use super::measurements::Measurement;
use super::model::ProbeCondition;
use super::params::Point;
use super::problem::{EntryKind, Prediction, Problem, mean_var};
use super::refit::{FitVars, jacobian, rows_of};
use super::{GapError, stats};

#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    pub mechanism: String,
    /// What the report calls it ([`super::mechanism::Mechanism::label`]).
    pub label: String,
    pub parameter: String,
    pub explained_fraction: f64,
    /// `score` (signature and screening steps, nuisance projected) or `refit` (share of the
    /// recalibrated baseline's χ² removed by the real refit).
    pub explained_by: String,
    pub p_value: f64,
    /// Estimate of θ from the score step or the best screening step.
    pub linear_estimate: f64,
    /// Measurements the mechanism acts on.
    pub acts_on: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refit: Option<CandidateFit>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CandidateFit {
    pub value: f64,
    pub interval: [f64; 2],
    pub sse: f64,
    /// p-value of the nested test against the recalibrated baseline, scaled by the refit's
    /// own remaining misfit ([`super::naming::scaled_nested_p`]).
    pub p_value: f64,
    /// Whether the refit converged ([`super::refit::FitResult::converged`]).
    pub converged: bool,
}

/// Projected signatures of every candidate, in entry order (all entries).
pub struct Signatures {
    pub projected: BTreeMap<String, DVector<f64>>,
    pub residual: DVector<f64>,
    /// Largest reduction of the projected residual sum of squares over the screening steps.
    pub screened: BTreeMap<String, (f64, f64)>,
}

/// Screening multiples of a mechanism's step beyond the signature step: mechanisms whose effect
/// is very nonlinear near θ = 0 (a plastic plateau that only appears at finite θ) are still
/// ranked by what they can explain at a finite size.
const SCREEN: [f64; 2] = [4.0, 16.0];

pub fn signatures(
    p: &Problem,
    base: &Point,
    base_pred: &Prediction,
) -> Result<Signatures, GapError> {
    let all = p.all();
    let rows = rows_of(p, &all);
    let nuis = FitVars {
        slots: (0..p.layout.slots.len()).collect(),
        mechanism: None,
    };
    let jn = jacobian(p, base, &nuis, &all, &rows, base_pred)?.value;
    let z = p.z(base_pred);
    let r = DVector::from_iterator(rows.len(), rows.iter().map(|&i| z[i]));
    let residual = stats::project_out(&jn, &r);
    let names: Vec<String> = p
        .registry
        .mechanisms
        .iter()
        .map(|m| m.name.clone())
        .collect();
    let rr = residual.dot(&residual);
    let sigs: Vec<(String, DVector<f64>, (f64, f64))> = names
        .par_iter()
        .map(|name| {
            let vars = FitVars {
                slots: Vec::new(),
                mechanism: Some(name.clone()),
            };
            let g = jacobian(p, base, &vars, &all, &rows, base_pred)?.value;
            let mech = p
                .registry
                .get(name)
                .ok_or_else(|| GapError::invalid("candidates", "unknown mechanism"))?;
            let which = p.mechanism_measurements(name);
            let theta0 = base.mechanisms.get(name).copied().unwrap_or(0.0);
            let mut best = (0.0, theta0);
            if !which.is_empty() {
                for f in SCREEN {
                    for dir in [1.0, -1.0] {
                        let theta = theta0 + dir * f * mech.step;
                        if theta < mech.lower || theta > mech.upper {
                            continue;
                        }
                        // A screen the lab test cannot measure (no heap) shows nothing.
                        let mut pred = match p.predict(&base.with_mechanism(name, theta), &which) {
                            Ok(pred) => pred,
                            Err(e) if e.is_no_heap() => continue,
                            Err(e) => return Err(e),
                        };
                        for (i, e) in p.entries.iter().enumerate() {
                            if !which.contains(&e.measurement) {
                                pred.mean[i] = base_pred.mean[i];
                            }
                        }
                        let z = p.z(&pred);
                        let r = stats::project_out(
                            &jn,
                            &DVector::from_iterator(rows.len(), rows.iter().map(|&i| z[i])),
                        );
                        let drop = rr - r.dot(&r);
                        if drop > best.0 {
                            best = (drop, theta);
                        }
                    }
                }
            }
            Ok((
                name.clone(),
                stats::project_out(&jn, &g.column(0).into_owned()),
                best,
            ))
        })
        .collect::<Result<_, GapError>>()?;
    let screened = sigs.iter().map(|(n, _, b)| (n.clone(), *b)).collect();
    Ok(Signatures {
        projected: sigs.into_iter().map(|(n, g, _)| (n, g)).collect(),
        residual,
        screened,
    })
}

/// Candidates ranked by explained fraction (score test).
pub fn rank(p: &Problem, sig: &Signatures) -> Vec<Candidate> {
    let r = &sig.residual;
    let rr = r.dot(r).max(1e-300);
    let mut out: Vec<Candidate> = p
        .registry
        .mechanisms
        .iter()
        .map(|m| {
            let g = &sig.projected[&m.name];
            let gg = g.dot(g);
            let gr = g.dot(r);
            let (theta, lm) = if gg > 1e-24 {
                (gr / gg, gr * gr / gg)
            } else {
                (0.0, 0.0)
            };
            let base = p
                .model
                .mechanism_values
                .get(&m.name)
                .copied()
                .unwrap_or(0.0);
            let allowed = (base + theta) >= m.lower && (base + theta) <= m.upper || theta == 0.0;
            let lm = if allowed { lm } else { 0.0 };
            let (drop, at) = sig.screened.get(&m.name).copied().unwrap_or((0.0, 0.0));
            let (stat, estimate) = if drop > lm {
                (drop, at)
            } else {
                (lm, base + theta)
            };
            let (frac, pv) = if stat > 0.0 {
                let pv = stats::chi2_sf(stat, 1.0);
                // One-sided when the bound at 0 rules out the other sign.
                let pv = if m.lower == 0.0 || m.upper == 0.0 {
                    0.5 * pv
                } else {
                    pv
                };
                (stat / rr, pv)
            } else {
                (0.0, 1.0)
            };
            Candidate {
                mechanism: m.name.clone(),
                label: m.label(),
                parameter: m.parameter.clone(),
                explained_fraction: frac.min(1.0),
                explained_by: "score".into(),
                p_value: pv,
                linear_estimate: estimate,
                acts_on: p.mechanism_measurements(&m.name).len(),
                refit: None,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.explained_fraction
            .total_cmp(&a.explained_fraction)
            .then(a.mechanism.cmp(&b.mechanism))
    });
    out
}

pub fn cosine(sig: &Signatures, a: &str, b: &str) -> f64 {
    let (ga, gb) = (&sig.projected[a], &sig.projected[b]);
    let d = (ga.dot(ga) * gb.dot(gb)).sqrt();
    if d > 0.0 { ga.dot(gb) / d } else { 0.0 }
}

/// A suggested additional measurement and how well it separates two alternatives.
#[derive(Debug, Clone, Serialize)]
pub struct Discriminator {
    pub experiment: String,
    pub conditions: Map<String, Value>,
    pub response: String,
    /// Predicted response under each refitted alternative.
    pub predictions: BTreeMap<String, f64>,
    /// |difference| / sd of the difference (measurement + simulation noise).
    pub separation_sigma: f64,
}

/// Conditions worth measuring next: the model's probes, plus each measured condition with one
/// condition key moved to another value from the design space or from the other measurements.
pub fn probe_conditions(p: &Problem) -> Vec<(usize, ProbeCondition)> {
    let data = &p.data.measurements;
    let mut space: BTreeMap<String, Vec<Value>> = p.model.analysis.design_space.clone();
    for m in data {
        for (k, v) in &m.conditions {
            let e = space.entry(k.clone()).or_default();
            if !e.contains(v) {
                e.push(v.clone());
            }
        }
    }
    let exists = |c: &ProbeCondition| {
        data.iter()
            .any(|m| m.experiment == c.experiment && m.conditions == c.conditions)
    };
    let mut out: Vec<(usize, ProbeCondition)> = Vec::new();
    for c in &p.model.analysis.probe_conditions {
        if let Some(t) = data.iter().position(|m| m.experiment == c.experiment) {
            out.push((t, c.clone()));
        }
    }
    for (t, m) in data.iter().enumerate() {
        for (k, vals) in &space {
            for v in vals {
                if m.conditions.get(k) == Some(v) {
                    continue;
                }
                let mut conditions = m.conditions.clone();
                conditions.insert(k.clone(), v.clone());
                let c = ProbeCondition {
                    experiment: m.experiment.clone(),
                    conditions,
                };
                if !exists(&c) && !out.iter().any(|(_, o)| o == &c) {
                    out.push((t, c));
                }
            }
        }
    }
    out.truncate(24);
    out
}

/// The probe that best separates two refitted alternatives.
pub fn discriminating_measurement(
    p: &Problem,
    alternatives: &[(String, Point)],
) -> Result<Option<Discriminator>, GapError> {
    Ok(discriminating_measurements(p, alternatives, 1)?
        .into_iter()
        .next())
}

/// The `top` probes ranked by how well they separate every pair of `alternatives` (up to four,
/// the first the best-supported): each probe is simulated under every alternative on the
/// analysis seeds, and its score is the smallest pairwise separation `|Δ| / sd(Δ)` of its best
/// response, measurement noise of one condition's mean plus the seed means' variances, so a
/// probe ranks high only if it tells every alternative from every other.
pub fn discriminating_measurements(
    p: &Problem,
    alternatives: &[(String, Point)],
    top: usize,
) -> Result<Vec<Discriminator>, GapError> {
    if alternatives.len() < 2 {
        return Ok(Vec::new());
    }
    let alternatives = &alternatives[..alternatives.len().min(4)];
    let probes = probe_conditions(p);
    let seeds = p.seeds();
    let s = seeds.len() as f64;
    let scored: Vec<Option<Discriminator>> = probes
        .par_iter()
        .map(|(t, probe)| {
            let template = &p.data.measurements[*t];
            let m = Measurement {
                id: format!("probe:{}", template.id),
                experiment: probe.experiment.clone(),
                conditions: probe.conditions.clone(),
                responses: template.responses.clone(),
                curve: None,
            };
            let mut preds: Vec<BTreeMap<String, (f64, f64)>> = Vec::new();
            for (_, point) in alternatives {
                let (params, mechs) = p.layout.resolve(p.model, &p.registry, point, &m);
                let outs: Vec<_> = seeds
                    .iter()
                    .map(|&sd| p.simulate_case(&m, &params, &mechs, sd))
                    .collect::<Result<_, _>>()?;
                let mut by: BTreeMap<String, (f64, f64)> = BTreeMap::new();
                for r in m.responses.keys() {
                    let v: Vec<f64> = outs
                        .iter()
                        .filter_map(|o| o.responses.get(r).copied())
                        .collect();
                    if v.len() == outs.len() {
                        by.insert(r.clone(), mean_var(&v));
                    }
                }
                preds.push(by);
            }
            let mut best: Option<Discriminator> = None;
            for (r, data) in &m.responses {
                let Some(each) = preds.iter().map(|b| b.get(r)).collect::<Option<Vec<_>>>() else {
                    continue;
                };
                let scales: Vec<f64> = p
                    .entries
                    .iter()
                    .filter(|e| e.kind == EntryKind::Response(r.clone()))
                    .map(|e| e.scale)
                    .collect();
                let scale = scales.iter().sum::<f64>() / scales.len().max(1) as f64;
                let meas = scale * scale / data.n() as f64;
                let mut sep = f64::INFINITY;
                for a in 0..each.len() {
                    for b in a + 1..each.len() {
                        let var = each[a].1 / s + each[b].1 / s + meas;
                        sep = sep.min((each[a].0 - each[b].0).abs() / var.sqrt().max(1e-300));
                    }
                }
                if best.as_ref().is_none_or(|d| sep > d.separation_sigma) {
                    best = Some(Discriminator {
                        experiment: m.experiment.clone(),
                        conditions: m.conditions.clone(),
                        response: r.clone(),
                        predictions: alternatives
                            .iter()
                            .zip(&each)
                            .map(|((n, _), v)| (n.clone(), v.0))
                            .collect(),
                        separation_sigma: sep,
                    });
                }
            }
            Ok(best)
        })
        .collect::<Result<_, GapError>>()?;
    let mut out: Vec<Discriminator> = scored.into_iter().flatten().collect();
    out.sort_by(|a, b| b.separation_sigma.total_cmp(&a.separation_sigma));
    out.truncate(top);
    Ok(out)
}

/// `DMatrix` rows of a fit's Jacobian restricted to the entries of `keep` measurements.
pub fn rows_where(
    j: &DMatrix<f64>,
    rows: &[usize],
    p: &Problem,
    keep: impl Fn(usize) -> bool,
) -> (DMatrix<f64>, Vec<usize>) {
    let sel: Vec<usize> = (0..rows.len())
        .filter(|&r| keep(p.entries[rows[r]].measurement))
        .collect();
    (
        DMatrix::from_fn(sel.len(), j.ncols(), |r, k| j[(sel[r], k)]),
        sel.iter().map(|&r| rows[r]).collect(),
    )
}
