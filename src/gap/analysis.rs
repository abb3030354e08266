//! The whole analysis, in the order of docs/gap.md, "Method": what the baseline gets wrong → candidate
//! ranking by signatures and score test → refits of the leading candidates together with the
//! calibrated parameters → held-out gain → a named cause only when the gain is significant,
//! the extension predicts held-out conditions better, and no other candidate explains the data
//! as well (otherwise: confounded, with the measurement that would separate them).

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::attribution::{self, Candidate, CandidateFit, Discriminator};
use super::discrepancy::{self, Discrepancy};
use super::gain::{self, Gain, GainInputs};
use super::measurements::MeasurementsFile;
use super::naming::{self, Evidence, Standing};
use super::observer::{Observer, Unobserved};
use super::open_world::{self, OpenWorld, Reference};
use super::params::Point;
use super::problem::{Prediction, Problem};
use super::profile::{self, ProfileInterval};
use super::refit::{self, FitResult, FitVars, refit};
use super::simulator::Simulator;
use super::{GapError, Model, stats};

#[derive(Debug, Clone, Serialize)]
pub struct Cause {
    pub mechanism: String,
    /// What the report calls it: a covariate law by its parameter, shape and covariate
    /// (`surface_energy linear in depth_mm`), a spec mechanism by its name.
    pub label: String,
    pub parameter: String,
    pub value: f64,
    /// 95 % interval of `value`: the profile-likelihood interval (`analysis.intervals =
    /// "profile"`, the default) or the Wald interval, clipped to the bounds.
    pub interval: [f64; 2],
    /// Every parameter of the extended fit (the recalibrated ones and the mechanism's), each
    /// with its profile and Wald intervals.
    pub parameters: Vec<ProfileInterval>,
    /// `true` only when the extended model's own lack of fit ([`Report::remaining`]) is
    /// consistent with noise. Otherwise the mechanism is a *partial* explanation: it explains
    /// `explained_fraction` of the misfit and a significant misfit remains.
    pub complete: bool,
    /// Share of the recalibrated baseline's χ² the extension removes.
    pub explained_fraction: f64,
    pub explanation: String,
    /// For a partial cause: the rules of "complete" it fails (docs/gap.md, "Naming").
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub not_complete_because: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub seed: u64,
    pub input_hash: String,
    pub engine_version: String,
    /// Fingerprint of the engine sources (`provenance::ENGINE_SOURCE`).
    pub engine_source: String,
    pub model: String,
    pub discrepancy: Discrepancy,
    pub candidates: Vec<Candidate>,
    pub cause: Option<Cause>,
    pub confounded_with: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub discriminating_measurement: Option<Discriminator>,
    /// Probe conditions ranked by how well they would separate the confounded candidates.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub discriminating_measurements: Vec<Discriminator>,
    /// Generic laws of the calibrated parameters in the measured covariates, tested where no
    /// registered mechanism is the whole cause (`gap::open_world`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub open_world: Option<OpenWorld>,
    pub extended_model: Option<Value>,
    /// The extension's own lack of fit on the same residuals and weights as `discrepancy`
    /// (its degrees of freedom less the fitted parameters), with its trends and curve regions:
    /// what a named cause still leaves unexplained.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remaining: Option<Discrepancy>,
    pub gain: Option<Gain>,
    /// Every refit: the recalibrated baseline first, then each leading candidate.
    pub refits: Vec<FitResult>,
    pub verdict: String,
    pub simulations: usize,
    /// Repose pours that formed no heap and were poured again on a replacement seed
    /// (`analysis.no_heap_retries`), by measurement id; empty when every pour formed a cone.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub no_heap_replaced: BTreeMap<String, usize>,
    /// Measurements left out by `analysis.experiments`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<String>,
    /// What the SVG is drawn from (so a stored report can be plotted again, e.g. by the server).
    pub plot: PlotData,
}

/// What the SVG needs beyond the report.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PlotData {
    pub points: Vec<PlotPoint>,
    pub curves: Vec<PlotCurve>,
}

/// One scalar response: measured mean, baseline and extended seed means, residual sd.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlotPoint {
    pub measurement: String,
    /// The measurement's experiment and conditions: the plot orders responses by them
    /// ([`super::measurements::condition_order`]), not by name.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub experiment: String,
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub conditions: serde_json::Map<String, Value>,
    pub entry: String,
    pub measured: f64,
    pub baseline: Option<f64>,
    pub extended: Option<f64>,
    pub sd: f64,
}

/// A measured curve with the baseline's (and the extension's) seed-mean curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlotCurve {
    pub measurement: String,
    pub measured: Vec<[f64; 2]>,
    pub baseline: Vec<[f64; 2]>,
    pub extended: Option<Vec<[f64; 2]>>,
}

/// Run the whole analysis on `data`, reporting progress to `observer` and stopping with
/// [`GapError::Cancelled`] when it asks to ([`Observer`]).
pub fn analyze(
    model: &Model,
    data: &MeasurementsFile,
    sim: &dyn Simulator,
    observer: &dyn Observer,
) -> Result<Report, GapError> {
    let say = |f: f64, s: &str| observer.progress(f, s);
    let kept: MeasurementsFile;
    let mut skipped: Vec<String> = Vec::new();
    let data = if model.analysis.experiments.is_empty() {
        data
    } else {
        let wanted = |m: &super::measurements::Measurement| {
            model.analysis.experiments.contains(&m.experiment)
        };
        skipped = data
            .measurements
            .iter()
            .filter(|m| !wanted(m))
            .map(|m| m.id.clone())
            .collect();
        kept = MeasurementsFile {
            name: data.name.clone(),
            measurements: data
                .measurements
                .iter()
                .filter(|m| wanted(m))
                .cloned()
                .collect(),
        };
        if kept.measurements.is_empty() {
            return Err(GapError::invalid(
                "analysis.experiments",
                "no measurement of these experiments in the data",
            ));
        }
        &kept
    };
    say(0.0, "baseline");
    let p = Problem::new(model, data, sim, observer)?;
    let base = p.layout.baseline(model);
    let all = p.all();
    let base_pred = p.predict(&base, &all)?;
    let disc = discrepancy::assess(&p, &base_pred);
    say(0.1, "signatures");
    let sig = attribution::signatures(&p, &base, &base_pred)?;
    let mut candidates = attribution::rank(&p, &sig);
    let alpha = model.analysis.alpha;
    let input_hash = crate::provenance::input_hash(&serde_json::json!({
        "measurements": serde_json::to_value(data).unwrap_or(Value::Null),
        "model": serde_json::to_value(model).unwrap_or(Value::Null),
    }));
    let mut report = Report {
        seed: model.seed0,
        input_hash,
        engine_version: crate::provenance::ENGINE_VERSION.to_string(),
        engine_source: crate::provenance::ENGINE_SOURCE.to_string(),
        model: model.name.clone(),
        discrepancy: disc,
        candidates: Vec::new(),
        cause: None,
        confounded_with: Vec::new(),
        discriminating_measurement: None,
        discriminating_measurements: Vec::new(),
        open_world: None,
        extended_model: None,
        remaining: None,
        gain: None,
        refits: Vec::new(),
        verdict: String::new(),
        simulations: 0,
        no_heap_replaced: BTreeMap::new(),
        skipped,
        plot: PlotData::default(),
    };
    if !report.discrepancy.significant {
        report.verdict = format!(
            "the model is adequate: no misfit beyond noise (lack-of-fit p = {:.3} ≥ α = {alpha}); no cause named",
            report.discrepancy.p_value
        );
        report.candidates = candidates;
        report.plot = plot_data(&p, &base_pred, None);
        tally(&mut report, &p);
        say(1.0, "done");
        return Ok(report);
    }
    say(0.25, "recalibrating baseline");
    let nuisance: Vec<usize> = (0..p.layout.slots.len()).collect();
    let recal = recalibrate(&p, &base, &nuisance, &all)?;
    let significant: Vec<usize> = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.p_value < alpha && c.explained_fraction > 0.0)
        .map(|(i, _)| i)
        .collect();
    let mut leading: Vec<usize> = significant
        .iter()
        .copied()
        .take(model.analysis.max_refit)
        .collect();
    // Ties (parallel signatures explain the same share): which of them is cut off would be an
    // accident of ordering, so every candidate tied with the last one taken is refitted too.
    if let Some(&last) = leading.last() {
        let cut = candidates[last].explained_fraction;
        for &i in significant.iter().skip(leading.len()) {
            if candidates[i].explained_fraction >= cut - 0.01 * cut.max(1e-12)
                && leading.len() < model.analysis.max_refit + 3
            {
                leading.push(i);
            }
        }
    }
    if leading.is_empty() {
        report.verdict = "misfit beyond noise, but no registered mechanism explains it (all score tests non-significant): \
                          no cause named"
            .into();
        if model.analysis.open_world {
            say(0.5, "open-world laws");
            let vars = FitVars {
                slots: nuisance.clone(),
                mechanism: None,
            };
            if let Some(ow) = open_world::explore(
                &p,
                &base,
                Reference {
                    name: "the recalibrated baseline".into(),
                    fit: &recal,
                    vars,
                    heldout: None,
                },
                model.analysis.heldout == "exact",
            )? {
                report.verdict = format!("{}. Open world: {}", report.verdict, ow.verdict);
                report.open_world = Some(ow);
            }
        }
        report.candidates = candidates;
        report.refits.push(recal);
        report.plot = plot_data(&p, &base_pred, None);
        tally(&mut report, &p);
        say(1.0, "done");
        return Ok(report);
    }
    let mut fits: Vec<(usize, FitResult)> = Vec::new();
    for (n, &ci) in leading.iter().enumerate() {
        say(
            0.3 + 0.4 * n as f64 / leading.len() as f64,
            &format!("refitting {}", candidates[ci].mechanism),
        );
        let c = &candidates[ci];
        let mech = p
            .registry
            .get(&c.mechanism)
            .ok_or_else(|| GapError::invalid("candidates", "unknown mechanism"))?;
        let fit = refit_mechanism(&p, &base, &recal, c, &nuisance, &all)?;
        let k = fit.values.len() - 1;
        let (v, s) = (fit.values[k], fit.sd[k]);
        candidates[ci].refit = Some(CandidateFit {
            value: v,
            interval: [
                (v - 1.96 * s).max(mech.lower),
                (v + 1.96 * s).min(mech.upper),
            ],
            sse: fit.sse,
            p_value: naming::scaled_nested_p(
                recal.sse - fit.sse,
                fit.sse,
                fit.n_residuals,
                fit.values.len(),
                p.noise_df,
            ),
            converged: fit.converged,
        });
        fits.push((ci, fit));
    }
    for (ci, f) in &fits {
        let c = &mut candidates[*ci];
        c.explained_fraction = ((recal.sse - f.sse) / recal.sse.max(1e-300)).clamp(0.0, 1.0);
        c.explained_by = "refit".into();
    }
    // A refit that did not converge is not a minimum: it is the best only if none converged
    // (and then it is reported as not converged, never named).
    let best_idx = fits
        .iter()
        .enumerate()
        .min_by(|a, b| {
            b.1.1
                .converged
                .cmp(&a.1.1.converged)
                .then(a.1.1.sse.total_cmp(&b.1.1.sse))
        })
        .map(|(i, _)| i)
        .unwrap_or(0);
    let (best_ci, best_fit) = (fits[best_idx].0, fits[best_idx].1.clone());
    let best_name = candidates[best_ci].mechanism.clone();
    let crit = stats::chi2_quantile(0.95, 1.0);
    let mut confounded: Vec<String> = Vec::new();
    let mut alternatives: Vec<(String, Point)> = vec![(best_name.clone(), best_fit.point.clone())];
    for (ci, f) in &fits {
        let c = &candidates[*ci];
        let sig_gain = c.refit.as_ref().is_some_and(|r| r.p_value < alpha);
        // Either the refits fit equally well, or the signatures are parallel once the calibrated
        // parameters are projected out: then the data cannot tell the two apart whatever SSE the
        // optimiser reached (with no residual degrees of freedom left, a piecewise response can
        // leave one fit a few χ² units short of an exact one).
        let parallel = attribution::cosine(&sig, &best_name, &c.mechanism).abs()
            >= model.analysis.confounding_cosine;
        if *ci != best_ci && sig_gain && (f.sse - best_fit.sse < crit || parallel) {
            confounded.push(c.mechanism.clone());
            alternatives.push((c.mechanism.clone(), f.point.clone()));
        }
    }
    let best_expl = candidates[best_ci].explained_fraction;
    for c in &candidates {
        if c.mechanism != best_name
            && c.refit.is_none()
            && c.explained_fraction >= 0.5 * best_expl
            && attribution::cosine(&sig, &best_name, &c.mechanism).abs()
                >= model.analysis.confounding_cosine
        {
            confounded.push(c.mechanism.clone());
        }
    }
    say(0.7, "held-out gain");
    let exact = model.analysis.heldout == "exact";
    let vars_best = FitVars {
        slots: nuisance.clone(),
        mechanism: Some(best_name.clone()),
    };
    let vars_recal = FitVars {
        slots: nuisance.clone(),
        mechanism: None,
    };
    let ph = p.on_seeds(p.heldout_seeds());
    let (best_h, recal_h) = if ph.seeds() == p.seeds() {
        (best_fit.clone(), recal.clone())
    } else {
        (
            refit::reevaluate(&ph, &best_fit, &vars_best)?,
            refit::reevaluate(&ph, &recal, &vars_recal)?,
        )
    };
    let ho_after = gain::heldout(&ph, &base, &best_h, &vars_best, exact)?;
    let ho_before = gain::heldout(&ph, &base, &recal_h, &vars_recal, exact)?.pred;
    let g = gain::measure(
        &p,
        GainInputs {
            baseline_pred: &base_pred,
            recalibrated: &recal,
            extended: &best_fit,
            extended_reseeded: &best_h,
            heldout_before: &ho_before,
            heldout_after: &ho_after,
            exact,
        },
    );
    let bonferroni = alpha / leading.len() as f64;
    let best = &candidates[best_ci];
    let mut bf = best
        .refit
        .clone()
        .ok_or_else(|| GapError::invalid("internal", "best candidate without refit"))?;
    let mech = p
        .registry
        .get(&best_name)
        .ok_or_else(|| GapError::invalid("internal", "unknown mechanism"))?;
    let label = mech.label();
    let remaining = discrepancy::assess_fitted(&p, &best_fit.pred, best_fit.values.len());
    let share = best.explained_fraction;
    let evidence = |interval: [f64; 2]| Evidence {
        interval,
        explained_fraction: share,
        p_value: g.p_value,
        level: bonferroni,
        heldout_rmse_before: g.heldout_rmse_before,
        heldout_rmse_after: g.heldout_rmse_after,
        noise_sd: g.noise_sd,
        heldout_consistency_p: naming::heldout_consistency_p(&g),
        remaining_p: remaining.p_value,
        // The mechanism's own refit: a recalibrated baseline that cannot fit a misspecified
        // model stalls at a kink of its curves (the toy strip's, χ² 2700 over 48 with a
        // Gauss–Newton promise of 67), which says nothing about the extension.
        converged: best_fit.converged,
    };
    let mut judgement = naming::judge(&evidence(bf.interval), alpha);
    // What the open-world laws extend: the recalibrated baseline where nothing is named, the
    // partial cause where one is.
    let mut open_from_partial = false;
    let named_as = if label == best_name {
        best_name.clone()
    } else {
        format!("{label} (registered as {best_name})")
    };
    if !confounded.is_empty() {
        say(0.9, "discriminating measurement");
        report.discriminating_measurements =
            attribution::discriminating_measurements(&p, &alternatives, 5)?;
        report.discriminating_measurement = report.discriminating_measurements.first().cloned();
        let d = report
            .discriminating_measurement
            .as_ref()
            .map_or(String::new(), |d| {
                format!(
                    "; measuring {} at {} would separate them by {:.1} sd",
                    d.response,
                    serde_json::to_string(&d.conditions).unwrap_or_default(),
                    d.separation_sigma
                )
            });
        report.verdict = format!(
            "misfit beyond noise; {best_name} and {} explain these data equally well (confounded): no cause named{d}",
            confounded.join(", ")
        );
    } else {
        let parameters = if judgement.standing.named() {
            say(0.95, "profile intervals");
            let parameters = if model.analysis.intervals == "profile" {
                profile::intervals(&p, &best_fit, &vars_best)?
            } else {
                wald_intervals(&p, &best_fit, &vars_best)
            };
            if let Some(last) = parameters.last() {
                bf.interval = last.interval;
            }
            judgement = naming::judge(&evidence(bf.interval), alpha);
            parameters
        } else {
            Vec::new()
        };
        let explanation = format!(
            "{}: {} = {:.4} {} (95 % interval {:.4} to {:.4}) explains {:.0} % of the misfit; held-out rmse {:.2} → {:.2} \
             (noise {:.2}; {:.2} expected of a correct model on these folds), nested test p = {:.1e}",
            mech.physics,
            mech.parameter,
            bf.value,
            mech.unit,
            bf.interval[0],
            bf.interval[1],
            100.0 * share,
            g.heldout_rmse_before,
            g.heldout_rmse_after,
            g.noise_sd,
            g.heldout_expected_rmse,
            g.p_value
        );
        match judgement.standing {
            Standing::Complete | Standing::Partial => {
                let complete = judgement.standing == Standing::Complete;
                report.verdict = if complete {
                    format!(
                        "cause named: {named_as}. {explanation}. The extended model's remaining misfit is consistent with noise \
                         (χ² = {:.1} over {} residuals, p = {:.3}) and its held-out errors are a correct model's",
                        remaining.chi2, remaining.n_residuals, remaining.p_value
                    )
                } else {
                    open_from_partial = true;
                    format!(
                        "partial explanation: {named_as} explains {:.0} % of the misfit, but {} \
                         (χ² = {:.1} over {} residuals after the extension, p = {:.1e}); {best_name} is not the whole cause. \
                         Where the remaining misfit lies: {}. {explanation}",
                        100.0 * share,
                        judgement.unmet.join(", and "),
                        remaining.chi2,
                        remaining.n_residuals,
                        remaining.p_value,
                        remaining_where(&remaining)
                    )
                };
                report.cause = Some(Cause {
                    mechanism: best_name.clone(),
                    label: label.clone(),
                    parameter: mech.parameter.clone(),
                    value: bf.value,
                    interval: bf.interval,
                    parameters,
                    complete,
                    explained_fraction: share,
                    explanation,
                    not_complete_because: judgement.unmet.clone(),
                });
                report.remaining = Some(remaining.clone());
                report.extended_model = Some(extended_model(model, &p, &best_fit.point));
            }
            Standing::Candidate => {
                report.verdict = format!(
                    "misfit beyond noise; the best candidate, {named_as} = {} (95 % interval {} to {}), is a trend, not a cause: {}: no cause named",
                    naming::sig(bf.value),
                    naming::sig(bf.interval[0]),
                    naming::sig(bf.interval[1]),
                    judgement.unmet.join("; ")
                );
            }
            Standing::NotConverged => {
                let f = &best_fit;
                report.verdict = format!(
                    "misfit beyond noise; the refit of {named_as} did not converge (χ² = {:.1} over {} residuals, \
                     a Gauss–Newton step still promises a decrease of {:.1}): it is not named and its share is not read; no cause named",
                    f.sse, f.n_residuals, f.predicted_decrease
                );
            }
        }
    }
    if confounded.is_empty() && model.analysis.open_world {
        say(0.97, "open-world laws");
        let ow = if open_from_partial {
            open_world::explore(
                &p,
                &base,
                Reference {
                    name: format!(
                        "the recalibrated baseline with {named_as} = {} fixed",
                        naming::sig(bf.value)
                    ),
                    fit: &best_fit,
                    vars: vars_recal.clone(),
                    heldout: Some(&ho_after.pred),
                },
                exact,
            )?
        } else if report.cause.is_none() {
            open_world::explore(
                &p,
                &base,
                Reference {
                    name: "the recalibrated baseline".into(),
                    fit: &recal,
                    vars: vars_recal.clone(),
                    heldout: Some(&ho_before),
                },
                exact,
            )?
        } else {
            None
        };
        if let Some(ow) = ow {
            report.verdict = format!("{}. Open world: {}", report.verdict, ow.verdict);
            report.open_world = Some(ow);
        }
    }
    report.confounded_with = confounded;
    report.gain = Some(g);
    report.plot = plot_data(&p, &base_pred, Some(&best_fit.pred));
    report.refits.push(recal);
    report.refits.extend(fits.into_iter().map(|(_, f)| f));
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    order.sort_by(|&a, &b| {
        let (ca, cb) = (&candidates[a], &candidates[b]);
        cb.refit
            .is_some()
            .cmp(&ca.refit.is_some())
            .then(cb.explained_fraction.total_cmp(&ca.explained_fraction))
    });
    report.candidates = order.into_iter().map(|i| candidates[i].clone()).collect();
    tally(&mut report, &p);
    say(1.0, "done");
    Ok(report)
}

impl Report {
    /// One sentence on the pours that formed no heap and were repeated (see [`no_heap_note`]).
    pub fn no_heap_note(&self) -> Option<String> {
        no_heap_note(&self.no_heap_replaced, self.simulations)
    }
}

/// One sentence on the pours that formed no heap and were poured again (`replaced`, by
/// measurement id, beside `simulations` kept), for the CLI and HTML summaries; `None` when
/// there were none.
pub fn no_heap_note(replaced: &BTreeMap<String, usize>, simulations: usize) -> Option<String> {
    if replaced.is_empty() {
        return None;
    }
    let total: usize = replaced.values().sum();
    let each: Vec<String> = replaced.iter().map(|(id, n)| format!("{id} {n}")).collect();
    Some(format!(
        "{total} of {} simulated pours formed no heap and were poured again on replacement seeds ({})",
        simulations + total,
        each.join(", ")
    ))
}

/// The simulation counts of `p` into `report`.
fn tally(report: &mut Report, p: &Problem) {
    report.simulations = p.simulations.load(Ordering::Relaxed);
    report.no_heap_replaced = p.no_heap_replaced();
}

/// The recalibrated baseline: the calibrated parameters (`nuisance` slots) refitted, no mechanism.
fn recalibrate(
    p: &Problem,
    base: &Point,
    nuisance: &[usize],
    all: &[usize],
) -> Result<FitResult, GapError> {
    let vars = FitVars {
        slots: nuisance.to_vec(),
        mechanism: None,
    };
    let fit = refit(p, base, &vars, all, p.model.analysis.refit_iterations)?;
    resume_unconverged(p, fit, &vars, all)
}

/// A fit that did not converge ([`FitResult::converged`]) searched once more from where it
/// stopped, with a fresh damping; the better of the two is kept, flagged as it stands.
fn resume_unconverged(
    p: &Problem,
    fit: FitResult,
    vars: &FitVars,
    all: &[usize],
) -> Result<FitResult, GapError> {
    if fit.converged {
        return Ok(fit);
    }
    let again = refit(p, &fit.point, vars, all, p.model.analysis.refit_iterations)?;
    Ok(if again.sse <= fit.sse { again } else { fit })
}

/// The refit of one candidate together with the calibrated parameters (`nuisance` slots), the
/// best of three starts.
///
/// Why three: the recalibrated baseline has already absorbed part of the mechanism's effect into
/// the calibrated parameters (a softer bond stretches further, like a yielding one), and from
/// there Levenberg–Marquardt can stall in that compensation; the calibrated baseline itself is the
/// other natural start. The third, at one step of θ from the recalibration, guards a very
/// nonlinear mechanism whose linear estimate overshoots: never report an extension that fits
/// worse than θ = 0.
fn refit_mechanism(
    p: &Problem,
    base: &Point,
    recal: &FitResult,
    c: &Candidate,
    nuisance: &[usize],
    all: &[usize],
) -> Result<FitResult, GapError> {
    let iters = p.model.analysis.refit_iterations;
    let mech = p
        .registry
        .get(&c.mechanism)
        .ok_or_else(|| GapError::invalid("candidates", "unknown mechanism"))?;
    let theta0 = if c.linear_estimate != 0.0 {
        c.linear_estimate.clamp(mech.lower, mech.upper)
    } else {
        mech.step
    };
    let vars = FitVars {
        slots: nuisance.to_vec(),
        mechanism: Some(c.mechanism.clone()),
    };
    let starts = [
        recal.point.with_mechanism(&c.mechanism, theta0),
        base.with_mechanism(&c.mechanism, theta0),
    ];
    let mut fit = refit(p, &starts[0], &vars, all, iters)?;
    for s in &starts[1..] {
        let other = refit(p, s, &vars, all, iters)?;
        if other.sse < fit.sse {
            fit = other;
        }
    }
    if fit.sse > recal.sse {
        fit = refit(
            p,
            &recal.point.with_mechanism(&c.mechanism, mech.step),
            &vars,
            all,
            iters,
        )?;
    }
    resume_unconverged(p, fit, &vars, all)
}

/// One mechanism's estimate on a data set, as the analysis makes it (score-step start, the
/// refit of [`refit_mechanism`]), with the intervals of every fitted parameter — without the
/// held-out phase, for studies of the estimate and its intervals (`tests/gap_coverage.rs`).
#[derive(Debug, Clone, Serialize)]
pub struct MechanismEstimate {
    pub mechanism: String,
    pub value: f64,
    pub sse: f64,
    pub recalibrated_sse: f64,
    /// Every fitted parameter, the mechanism's last (or the mechanism's only): profile and Wald
    /// intervals.
    pub parameters: Vec<ProfileInterval>,
    pub simulations: usize,
}

/// Estimate `mechanism` together with the calibrated parameters on `data` (see
/// [`MechanismEstimate`]); intervals as `analysis.intervals` says, for every fitted parameter or,
/// with `all_intervals = false`, for the mechanism's only (a third of the cost with two
/// calibrated parameters).
pub fn estimate_mechanism(
    model: &Model,
    data: &MeasurementsFile,
    sim: &dyn Simulator,
    mechanism: &str,
    all_intervals: bool,
) -> Result<MechanismEstimate, GapError> {
    let p = Problem::new(model, data, sim, &Unobserved)?;
    let base = p.layout.baseline(model);
    let all = p.all();
    let base_pred = p.predict(&base, &all)?;
    let sig = attribution::signatures(&p, &base, &base_pred)?;
    let candidates = attribution::rank(&p, &sig);
    let c = candidates
        .iter()
        .find(|c| c.mechanism == mechanism)
        .ok_or_else(|| {
            GapError::invalid(
                "mechanism",
                format!("{mechanism:?} is not a candidate of this model"),
            )
        })?;
    let nuisance: Vec<usize> = (0..p.layout.slots.len()).collect();
    let recal = recalibrate(&p, &base, &nuisance, &all)?;
    let fit = refit_mechanism(&p, &base, &recal, c, &nuisance, &all)?;
    let vars = FitVars {
        slots: nuisance,
        mechanism: Some(mechanism.to_string()),
    };
    let mut parameters = if model.analysis.intervals == "wald" {
        wald_intervals(&p, &fit, &vars)
    } else if all_intervals {
        profile::intervals(&p, &fit, &vars)?
    } else {
        vec![profile::interval(&p, &fit, &vars, vars.len() - 1)?]
    };
    if !all_intervals {
        parameters.drain(..parameters.len() - 1);
    }
    Ok(MechanismEstimate {
        mechanism: mechanism.to_string(),
        value: fit.values[fit.values.len() - 1],
        sse: fit.sse,
        recalibrated_sse: recal.sse,
        parameters,
        simulations: p.simulations.load(Ordering::Relaxed),
    })
}

/// Wald intervals only (`analysis.intervals = "wald"`), in the shape of the profile ones.
fn wald_intervals(p: &Problem, fit: &FitResult, vars: &FitVars) -> Vec<ProfileInterval> {
    let bounds = vars.bounds_steps(p);
    (0..vars.len())
        .map(|k| {
            let (v, s) = (fit.values[k], fit.sd[k]);
            let w = [
                (v - 1.96 * s).max(bounds[k].0),
                (v + 1.96 * s).min(bounds[k].1),
            ];
            ProfileInterval {
                name: fit.names[k].clone(),
                value: v,
                interval: w,
                wald: w,
                threshold: stats::chi2_quantile(0.95, 1.0),
                min_sse: fit.sse,
                points: Vec::new(),
            }
        })
        .collect()
}

/// The remaining misfit's significant trends against conditions and its curve regions, in words.
fn remaining_where(d: &Discrepancy) -> String {
    let mut parts: Vec<String> = d
        .trends
        .iter()
        .filter(|t| t.significant)
        .map(|t| t.description.clone())
        .collect();
    parts.extend(d.by_measurement.iter().filter_map(|m| {
        m.curve
            .as_ref()
            .and_then(|c| c.finding.as_ref())
            .map(|f| format!("{}: {f}", m.id))
    }));
    if parts.is_empty() {
        let worst = d
            .by_measurement
            .iter()
            .flat_map(|m| m.responses.iter().map(move |r| (m, r)))
            .max_by(|a, b| a.1.z.abs().total_cmp(&b.1.z.abs()));
        if let Some((m, r)) = worst {
            parts.push(format!(
                "spread over the residuals with no trend; the largest is {} {} ({:+.1} sd)",
                m.id, r.response, r.z
            ));
        } else {
            parts.push("spread over the curve bins with no run of same-signed residuals".into());
        }
    }
    parts.join("; ")
}

/// The model file of the extension (same shape as the input; `parent` = the baseline's name).
fn extended_model(model: &Model, p: &Problem, point: &Point) -> Value {
    let mut m = model.clone();
    m.parent = Some(model.name.clone());
    let names: Vec<&str> = point
        .mechanisms
        .iter()
        .filter(|(_, v)| **v != 0.0)
        .map(|(k, _)| k.as_str())
        .collect();
    m.name = format!("{}+{}", model.name, names.join("+"));
    for (s, v) in p.layout.slots.iter().zip(&point.slots) {
        if let Some(def) = m.parameters.get_mut(&s.param) {
            match &s.group {
                Some(g) => {
                    def.values.insert(g.clone(), *v);
                }
                None => def.value = Some(*v),
            }
        }
    }
    m.mechanism_values = point
        .mechanisms
        .iter()
        .filter(|(_, v)| **v != 0.0)
        .map(|(k, v)| (k.clone(), *v))
        .collect();
    // Mechanism references fixed from these data travel with the model.
    for mech in &p.registry.mechanisms {
        if let super::mechanism::Mapping::ParameterShift {
            reference: Some(r), ..
        } = &mech.mapping
            && m.mechanism_values.contains_key(&mech.name)
        {
            m.mechanisms.entry(mech.name.clone()).or_default().reference = Some(*r);
        }
    }
    serde_json::to_value(&m).unwrap_or(Value::Null)
}

fn plot_data(p: &Problem, base: &Prediction, ext: Option<&Prediction>) -> PlotData {
    let mut d = PlotData::default();
    for (i, e) in p.entries.iter().enumerate() {
        if let super::problem::EntryKind::Response(_) = e.kind {
            let m = &p.data.measurements[e.measurement];
            d.points.push(PlotPoint {
                measurement: m.id.clone(),
                experiment: m.experiment.clone(),
                conditions: m.conditions.clone(),
                entry: e.label(),
                measured: e.y,
                baseline: Some(base.mean[i]).filter(|v| v.is_finite()),
                extended: ext.map(|x| x.mean[i]).filter(|v| v.is_finite()),
                sd: p.sd[i],
            });
        }
    }
    for (mi, m) in p.data.measurements.iter().enumerate() {
        if let Some(c) = &m.curve {
            d.curves.push(PlotCurve {
                measurement: m.id.clone(),
                measured: c.points.clone(),
                baseline: base.curves.get(&mi).cloned().unwrap_or_default(),
                extended: ext.and_then(|x| x.curves.get(&mi).cloned()),
            });
        }
    }
    d
}
