//! Open-world extensions: when no registered mechanism explains the misfit, or only part of
//! it, the analysis proposes generic laws of each calibrated parameter in each measured
//! covariate and tests them like registered mechanisms (docs/gap.md, "Open-world extensions").
//!
//! For a calibrated parameter P and a numeric condition c measured at ≥ 2 values, each law is a
//! one-parameter extension `P(c) = P + θ·(b(c) − b̄)` ([`Law`]): linear, log-linear (c > 0), a step
//! between each pair of neighbouring measured values, and saturating (scale a third of the
//! measured range). θ = 0 is the reference model bit for bit, so every law is nested in it and
//! is tested like a registered mechanism: refitted with the calibrated parameters, its nested
//! test scaled by its own remaining misfit, its held-out error from leave-one-condition-out
//! folds, and the naming rules of [`super::naming`] (at α / number of laws). Shapes that
//! coincide on the measured conditions (any two shapes at two values) are tested once and
//! reported as one.
//!
//! The upper bound of what any law of P in c can explain is P free per value of c (the
//! parameter grouped by c and refitted): its share of the misfit, and its held-out error (a
//! free value cannot predict a condition it was not fitted on, so each fold falls back to the
//! reference's P there).
//!
//! The best-supported law is the named law with the smallest χ²; laws whose χ² lies within
//! χ²₁(0.95) of it (scaled by its remaining misfit) fit the data as well, and then the report
//! says the data cannot separate the shapes and ranks the probe conditions by how well they would
//! ([`super::attribution::discriminating_measurements`]).

use std::collections::BTreeMap;

use serde::Serialize;

use super::attribution::{Discriminator, discriminating_measurements};
use super::discrepancy::{assess_fitted, rmse_in_noise_units};
use super::gain;
use super::measurements::numeric_covariate;
use super::mechanism::{Law, Mapping, Mechanism, Registry, fmt_num};
use super::model::group_name;
use super::naming::{self, Evidence, Standing, sig};
use super::params::Point;
use super::problem::{Prediction, Problem};
use super::refit::{FitResult, FitVars, reevaluate, refit};
use super::{GapError, stats};

/// One law, fitted and judged.
#[derive(Debug, Clone, Serialize)]
pub struct LawFit {
    /// Registry name, e.g. `surface_energy~step(depth_mm>50)`.
    pub name: String,
    /// In words: `surface_energy step at depth_mm > 50`.
    pub label: String,
    pub parameter: String,
    pub covariate: String,
    pub law: Law,
    /// θ: the parameter's change per unit of the law's basis (for a step: the jump).
    pub value: f64,
    /// Wald 95 % interval of θ.
    pub interval: [f64; 2],
    /// The parameter the law gives at each measured value of the covariate.
    pub parameter_at: Vec<[f64; 2]>,
    pub sse: f64,
    pub explained_fraction: f64,
    /// Nested test against the reference, scaled by the law's own remaining misfit.
    pub p_value: f64,
    pub remaining_p: f64,
    pub heldout_rmse: f64,
    pub heldout_expected_rmse: f64,
    pub heldout_consistency_p: f64,
    pub converged: bool,
    pub standing: Standing,
    /// The naming rules it fails (for a partial law: why it is not complete).
    pub unmet: Vec<String>,
    /// Other shapes identical to this one on the measured conditions.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub same_as: Vec<String>,
}

/// A calibrated parameter free per measured value of a covariate: the most any law of it in
/// that covariate can explain.
#[derive(Debug, Clone, Serialize)]
pub struct FreeBound {
    pub parameter: String,
    pub covariate: String,
    /// The refitted value per covariate value.
    pub values: BTreeMap<String, f64>,
    pub sse: f64,
    pub explained_fraction: f64,
    pub remaining_p: f64,
    pub heldout_rmse: f64,
    pub converged: bool,
}

/// What the open-world search found.
#[derive(Debug, Clone, Serialize)]
pub struct OpenWorld {
    /// The model the laws extend: the recalibrated baseline, or the baseline with a partial
    /// cause fixed at its estimate.
    pub reference: String,
    pub reference_sse: f64,
    pub reference_heldout_rmse: f64,
    pub noise_sd: f64,
    /// Every law tested, best χ² first.
    pub laws: Vec<LawFit>,
    pub free: Vec<FreeBound>,
    /// The best-supported named law (its label).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub best: Option<String>,
    /// Laws the data cannot tell from the best one (labels).
    pub indistinguishable: Vec<String>,
    /// Probe conditions ranked by how well they would separate the best law from those.
    pub discriminating_measurements: Vec<Discriminator>,
    pub verdict: String,
}

/// What the laws are tested against.
pub struct Reference<'r> {
    /// In words, for the report.
    pub name: String,
    pub fit: &'r FitResult,
    pub vars: FitVars,
    /// Its held-out predictions on the held-out seeds, if already made.
    pub heldout: Option<&'r Prediction>,
}

/// The laws of every calibrated (ungrouped) parameter in every numeric covariate measured at
/// two values or more where the parameter acts, with identical shapes merged: (mechanism, the
/// labels of the shapes it stands for).
pub fn laws(p: &Problem) -> Vec<(Mechanism, Vec<String>)> {
    let mut out: Vec<(Mechanism, Vec<String>)> = Vec::new();
    for slot in p.layout.slots.iter().filter(|s| s.group.is_none()) {
        let def = &p.model.parameters[&slot.param];
        let acts: Vec<&super::measurements::Measurement> = p
            .data
            .measurements
            .iter()
            .filter(|m| def.applies_to(&m.experiment))
            .collect();
        let mut keys: Vec<&String> = acts.iter().flat_map(|m| m.conditions.keys()).collect();
        keys.sort();
        keys.dedup();
        let mut seen: Vec<Vec<Option<f64>>> = Vec::new();
        for key in keys {
            let c: Vec<Option<f64>> = acts
                .iter()
                .map(|m| m.conditions.get(key).and_then(numeric_covariate))
                .collect();
            let mut distinct: Vec<f64> = c.iter().flatten().copied().collect();
            distinct.sort_by(f64::total_cmp);
            distinct.dedup();
            // A covariate that repeats another one's values (a layer name and its depth) adds
            // no law.
            if distinct.len() < 2 || seen.contains(&c) {
                continue;
            }
            seen.push(c.clone());
            let (lo, hi) = (distinct[0], distinct[distinct.len() - 1]);
            let mut shapes = vec![Law::Linear];
            if lo > 0.0 {
                shapes.push(Law::LogLinear);
            }
            shapes.extend(distinct.windows(2).take(8).map(|w| Law::Step {
                at: 0.5 * (w[0] + w[1]),
            }));
            shapes.push(Law::Saturating {
                from: lo,
                scale: (hi - lo) / 3.0,
            });
            let mut kept: Vec<(Law, Vec<f64>, Vec<String>)> = Vec::new();
            for law in shapes {
                let b: Vec<f64> = c
                    .iter()
                    .map(|v| v.and_then(|v| law.basis(v)).unwrap_or(f64::NAN))
                    .collect();
                let present: Vec<f64> = b.iter().copied().filter(|v| v.is_finite()).collect();
                let mean = present.iter().sum::<f64>() / present.len().max(1) as f64;
                let centred: Vec<f64> = b
                    .iter()
                    .map(|v| if v.is_finite() { v - mean } else { 0.0 })
                    .collect();
                let label = format!("{} {}", slot.param, law.describe(key));
                match kept.iter_mut().find(|k| parallel(&k.1, &centred)) {
                    Some(k) => k.2.push(label),
                    None => kept.push((law, centred, vec![label])),
                }
            }
            for (law, centred, labels) in kept {
                let reach = centred.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if reach <= 0.0 {
                    continue;
                }
                let b_mean = {
                    let v: Vec<f64> = c.iter().flatten().filter_map(|&v| law.basis(v)).collect();
                    v.iter().sum::<f64>() / v.len().max(1) as f64
                };
                let range = slot.upper - slot.lower;
                let mut experiments: Vec<String> =
                    acts.iter().map(|m| m.experiment.clone()).collect();
                experiments.sort();
                experiments.dedup();
                out.push((
                    Mechanism {
                        name: format!("{}~{}({key}{})", slot.param, law.shape(), suffix(&law)),
                        parameter: format!("{}_law", slot.param),
                        unit: "parameter units per unit of the basis".into(),
                        physics: format!("a generic law: {} (no registered mechanism)", labels[0]),
                        experiments,
                        mapping: Mapping::ParameterShift {
                            parameter: slot.param.clone(),
                            covariate: key.clone(),
                            reference: Some(b_mean),
                            law,
                        },
                        step: slot.step / reach,
                        lower: -range / reach,
                        upper: range / reach,
                    },
                    labels,
                ));
            }
        }
    }
    out
}

fn suffix(law: &Law) -> String {
    match law {
        Law::Step { at } => format!(">{}", fmt_num(*at)),
        _ => String::new(),
    }
}

/// Whether two centred basis vectors are the same shape (|cos| > 0.9999).
fn parallel(a: &[f64], b: &[f64]) -> bool {
    let (ab, aa, bb) = a
        .iter()
        .zip(b)
        .fold((0.0, 0.0, 0.0), |(ab, aa, bb), (x, y)| {
            (ab + x * y, aa + x * x, bb + y * y)
        });
    aa > 0.0 && bb > 0.0 && (ab / (aa * bb).sqrt()).abs() > 0.9999
}

/// Search the laws against `reference` (docs/gap.md, "Open-world extensions"). `base` is the
/// baseline as given: a fold resets a variable the kept conditions do not inform to it.
/// `None` when no calibrated parameter varies with any measured covariate.
pub fn explore(
    p: &Problem,
    base: &Point,
    reference: Reference,
    exact: bool,
) -> Result<Option<OpenWorld>, GapError> {
    let generated = laws(p);
    if generated.is_empty() {
        return Ok(None);
    }
    let alpha = p.model.analysis.alpha;
    let iters = p.model.analysis.refit_iterations;
    let mut registry: Registry = p.registry.clone();
    registry
        .mechanisms
        .extend(generated.iter().map(|(m, _)| m.clone()));
    let pl = p.with_model(p.model, registry);
    let all = pl.all();
    let ph = pl.on_seeds(pl.heldout_seeds());
    let reseeded = ph.seeds() != pl.seeds();
    let ref_fit = reference.fit;
    let ref_heldout = match reference.heldout {
        Some(h) => h.clone(),
        None => {
            let rh = if reseeded {
                reevaluate(&ph, ref_fit, &reference.vars)?
            } else {
                ref_fit.clone()
            };
            gain::heldout(&ph, base, &rh, &reference.vars, exact)?.pred
        }
    };
    let (ref_heldout_rmse, noise_sd) = rmse_in_noise_units(&ph, &ref_heldout, |_| true);
    let level = alpha / generated.len() as f64;
    let mut fits: Vec<(LawFit, FitResult)> = Vec::new();
    for (mech, labels) in &generated {
        let vars = FitVars {
            slots: reference.vars.slots.clone(),
            mechanism: Some(mech.name.clone()),
        };
        let start = ref_fit.point.with_mechanism(&mech.name, 0.0);
        let mut fit = refit(&pl, &start, &vars, &all, iters)?;
        if !fit.converged {
            let again = refit(&pl, &fit.point, &vars, &all, iters)?;
            if again.sse <= fit.sse {
                fit = again;
            }
        }
        let k = fit.values.len() - 1;
        let (v, s) = (fit.values[k], fit.sd[k]);
        let interval = [
            (v - 1.96 * s).max(mech.lower),
            (v + 1.96 * s).min(mech.upper),
        ];
        let fh = if reseeded {
            reevaluate(&ph, &fit, &vars)?
        } else {
            fit.clone()
        };
        let ho = gain::heldout(&ph, base, &fh, &vars, exact)?;
        let heldout_rmse = rmse_in_noise_units(&ph, &ho.pred, |_| true).0;
        let expected = expected_rmse(&ph, &ho.expected_var);
        let consistency = naming::consistency_p(
            (0..ph.entries.len())
                .map(|i| (ph.entries[i].y - ho.pred.mean[i], ho.expected_var[i].sqrt())),
        );
        let remaining = assess_fitted(&pl, &fit.pred, fit.values.len());
        let delta = ref_fit.sse - fit.sse;
        let share = (delta / ref_fit.sse.max(1e-300)).clamp(0.0, 1.0);
        let pv = naming::scaled_nested_p(
            delta,
            fit.sse,
            fit.n_residuals,
            fit.values.len(),
            p.noise_df,
        );
        let judgement = naming::judge(
            &Evidence {
                interval,
                explained_fraction: share,
                p_value: pv,
                level,
                heldout_rmse_before: ref_heldout_rmse,
                heldout_rmse_after: heldout_rmse,
                noise_sd,
                heldout_consistency_p: consistency,
                remaining_p: remaining.p_value,
                converged: fit.converged,
            },
            alpha,
        );
        let (param, covariate, law) = match &mech.mapping {
            Mapping::ParameterShift {
                parameter,
                covariate,
                law,
                ..
            } => (parameter.clone(), covariate.clone(), *law),
            Mapping::Spec { .. } => continue,
        };
        let p0 = reference
            .vars
            .slots
            .iter()
            .position(|&sl| {
                pl.layout.slots[sl].param == param && pl.layout.slots[sl].group.is_none()
            })
            .map_or(f64::NAN, |i| fit.values[i]);
        let mut at: Vec<f64> = p
            .data
            .measurements
            .iter()
            .filter_map(|m| m.conditions.get(&covariate).and_then(numeric_covariate))
            .collect();
        at.sort_by(f64::total_cmp);
        at.dedup();
        fits.push((
            LawFit {
                name: mech.name.clone(),
                label: labels[0].clone(),
                parameter: param,
                covariate,
                law,
                value: v,
                interval,
                parameter_at: at
                    .iter()
                    .map(|&c| [c, p0 + v * mech.shift_per_unit(c)])
                    .collect(),
                sse: fit.sse,
                explained_fraction: share,
                p_value: pv,
                remaining_p: remaining.p_value,
                heldout_rmse,
                heldout_expected_rmse: expected,
                heldout_consistency_p: consistency,
                converged: fit.converged,
                standing: judgement.standing,
                unmet: judgement.unmet,
                same_as: labels[1..].to_vec(),
            },
            fit,
        ));
    }
    fits.sort_by(|a, b| a.0.sse.total_cmp(&b.0.sse));
    let free = free_bounds(p, &reference, &fits, exact)?;
    let best = fits
        .iter()
        .find(|(l, _)| l.standing.named())
        .map(|(l, f)| (l.clone(), f.clone()));
    let mut indistinguishable = Vec::new();
    let mut alternatives: Vec<(String, Point)> = Vec::new();
    if let Some((b, bfit)) = &best {
        let dof = b_dof(bfit);
        let s2 = (b.sse / dof).max(1.0);
        let crit = stats::chi2_quantile(0.95, 1.0);
        alternatives.push((b.label.clone(), bfit.point.clone()));
        for (l, f) in &fits {
            if l.name != b.name && l.converged && (l.sse - b.sse) / s2 < crit {
                indistinguishable.push(l.label.clone());
                alternatives.push((l.label.clone(), f.point.clone()));
            }
        }
    }
    let discriminating = if alternatives.len() >= 2 {
        discriminating_measurements(&pl, &alternatives, 5)?
    } else {
        Vec::new()
    };
    let laws: Vec<LawFit> = fits.into_iter().map(|(l, _)| l).collect();
    let verdict = verdict(
        &laws,
        &free,
        best.as_ref().map(|(b, _)| b),
        &indistinguishable,
        &discriminating,
        p,
    );
    Ok(Some(OpenWorld {
        reference: reference.name,
        reference_sse: ref_fit.sse,
        reference_heldout_rmse: ref_heldout_rmse,
        noise_sd,
        best: laws
            .iter()
            .find(|l| l.standing.named())
            .map(|l| l.label.clone()),
        laws,
        free,
        indistinguishable,
        discriminating_measurements: discriminating,
        verdict,
    }))
}

fn b_dof(f: &FitResult) -> f64 {
    f.n_residuals.saturating_sub(f.values.len()).max(1) as f64
}

/// Root mean of the folds' expected squared residuals, noise units (as `gain.heldout_expected_rmse`).
fn expected_rmse(p: &Problem, var: &[f64]) -> f64 {
    let v: Vec<f64> = p
        .entries
        .iter()
        .zip(var)
        .filter(|(_, v)| v.is_finite())
        .map(|(e, v)| v / (e.scale * e.scale))
        .collect();
    (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// Each (parameter, covariate) pair the laws use, with the parameter free per covariate value.
fn free_bounds(
    p: &Problem,
    reference: &Reference,
    fits: &[(LawFit, FitResult)],
    exact: bool,
) -> Result<Vec<FreeBound>, GapError> {
    let mut pairs: Vec<(String, String)> = fits
        .iter()
        .map(|(l, _)| (l.parameter.clone(), l.covariate.clone()))
        .collect();
    pairs.sort();
    pairs.dedup();
    let ref_fit = reference.fit;
    let mut out = Vec::new();
    for (param, cov) in pairs {
        let mut model = p.model.clone();
        let ref_value = ref_fit
            .names
            .iter()
            .position(|n| *n == param)
            .map(|i| ref_fit.values[i]);
        let Some(ref_value) = ref_value else { continue };
        let Some(def) = model.parameters.get_mut(&param) else {
            continue;
        };
        let groups: Vec<String> = p
            .data
            .measurements
            .iter()
            .filter(|m| def.applies_to(&m.experiment))
            .filter_map(|m| m.conditions.get(&cov).map(group_name))
            .collect();
        def.by = Some(cov.clone());
        def.value = Some(ref_value);
        def.values = groups.iter().map(|g| (g.clone(), ref_value)).collect();
        let pf = p.with_model(&model, p.registry.clone());
        let start = Point {
            slots: pf
                .layout
                .slots
                .iter()
                .map(|s| {
                    if s.param == param {
                        ref_value
                    } else {
                        ref_fit
                            .names
                            .iter()
                            .position(|n| *n == s.label())
                            .map_or(f64::NAN, |i| ref_fit.values[i])
                    }
                })
                .collect(),
            mechanisms: ref_fit.point.mechanisms.clone(),
        };
        if start.slots.iter().any(|v| !v.is_finite()) {
            continue;
        }
        let vars = FitVars {
            slots: (0..pf.layout.slots.len()).collect(),
            mechanism: None,
        };
        let all = pf.all();
        let fit = refit(&pf, &start, &vars, &all, p.model.analysis.refit_iterations)?;
        let ph = pf.on_seeds(pf.heldout_seeds());
        let fh = if ph.seeds() != pf.seeds() {
            reevaluate(&ph, &fit, &vars)?
        } else {
            fit.clone()
        };
        let ho = gain::heldout(&ph, &start, &fh, &vars, exact)?;
        let remaining = assess_fitted(&pf, &fit.pred, fit.values.len());
        out.push(FreeBound {
            values: pf
                .layout
                .slots
                .iter()
                .zip(&fit.values)
                .filter(|(s, _)| s.param == param)
                .filter_map(|(s, v)| Some((s.group.clone()?, *v)))
                .collect(),
            parameter: param,
            covariate: cov,
            sse: fit.sse,
            explained_fraction: ((ref_fit.sse - fit.sse) / ref_fit.sse.max(1e-300)).clamp(0.0, 1.0),
            remaining_p: remaining.p_value,
            heldout_rmse: rmse_in_noise_units(&ph, &ho.pred, |_| true).0,
            converged: fit.converged,
        });
    }
    Ok(out)
}

fn verdict(
    laws: &[LawFit],
    free: &[FreeBound],
    best: Option<&LawFit>,
    indistinguishable: &[String],
    discriminating: &[Discriminator],
    p: &Problem,
) -> String {
    let bound = |l: &LawFit| {
        free.iter()
            .find(|f| f.parameter == l.parameter && f.covariate == l.covariate)
            .map_or(String::new(), |f| {
                format!(
                    "; {} free per {} value explains {:.0} % (the most any law in {} can; held-out rmse {:.2})",
                    f.parameter,
                    f.covariate,
                    100.0 * f.explained_fraction,
                    f.covariate,
                    f.heldout_rmse
                )
            })
    };
    let Some(b) = best else {
        return match laws.iter().find(|l| l.converged) {
            Some(top) => format!(
                "no law of a calibrated parameter in a measured covariate is a cause; the best fitting, {} \
                 (θ = {} [{}, {}]), is a candidate only: {}{}",
                top.label,
                sig(top.value),
                sig(top.interval[0]),
                sig(top.interval[1]),
                top.unmet.join("; "),
                bound(top)
            ),
            None => "no law of a calibrated parameter in a measured covariate converged".into(),
        };
    };
    let at: Vec<String> = b
        .parameter_at
        .iter()
        .map(|[c, v]| format!("{} at {} {}", sig(*v), b.covariate, fmt_num(*c)))
        .collect();
    let mut s = format!(
        "the best-supported law is {} ({}): θ = {} (95 % interval {} to {}), {}; it explains {:.0} % of the misfit, \
         held-out rmse {:.2} (expected of a correct model {:.2}), nested p = {:.1e}{}",
        b.label,
        if b.standing == Standing::Complete {
            "complete".to_string()
        } else {
            format!("partial: {}", b.unmet.join("; "))
        },
        sig(b.value),
        sig(b.interval[0]),
        sig(b.interval[1]),
        at.join(", "),
        100.0 * b.explained_fraction,
        b.heldout_rmse,
        b.heldout_expected_rmse,
        b.p_value,
        bound(b)
    );
    if !b.same_as.is_empty() {
        s.push_str(&format!(
            "; on these conditions it is the same shape as {}",
            b.same_as.join(", ")
        ));
    }
    if indistinguishable.is_empty() {
        s.push_str("; the other shapes fit worse (χ² beyond χ²₁(0.95) of it)");
    } else {
        s.push_str(&format!(
            "; the data cannot separate it from {}",
            indistinguishable.join(", ")
        ));
        if let Some(d) = discriminating.first() {
            s.push_str(&format!(
                ": measuring {} at {} would separate them by {:.1} sd",
                d.response,
                serde_json::to_string(&d.conditions).unwrap_or_default(),
                d.separation_sigma
            ));
        }
    }
    let registered = super::mechanism::builtin();
    let absent: Vec<&str> = registered
        .iter()
        .filter_map(|m| match &m.mapping {
            Mapping::ParameterShift { covariate, .. } => Some(covariate.as_str()),
            Mapping::Spec { .. } => None,
        })
        .filter(|c| *c != b.covariate)
        .filter(|c| {
            !p.data
                .measurements
                .iter()
                .any(|m| m.conditions.contains_key(*c))
        })
        .collect();
    if !absent.is_empty() {
        s.push_str(&format!(
            ". A law in {} says where the parameter changes, not why: {} at each {} value would tell a physical law from a reading of {}",
            b.covariate,
            absent.join(", "),
            b.covariate,
            b.covariate
        ));
    }
    s
}
