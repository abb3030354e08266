//! The campaign state machine: `steepest → box_behnken → verification → done`, where the
//! verification stage is the sequential search (its probes and fresh-seed verifications, stored
//! as verification runs; `state.sequential`) or, with `sequential.enabled = false`, the paper's
//! one-shot verification of the optimum; or
//! `failed` / `cancelled`. Each stage's runs are jobs; when every design point of a stage is
//! measured (a pour that formed no heap is first poured again, [`super::pours`]) the driver
//! reads their responses, does the stage's analysis (closest path point; quadratic fit + ANOVA +
//! desirability optimum; the noisy root search and its verifications, [`super::sequential`]) and
//! writes the results and the next runs in one fenced transaction
//! ([`Store::advance_campaign`](crate::store::Store::advance_campaign)).
//!
//! Invariants: the driver keeps no state of its own — everything it needs is re-read from the
//! store, and every analysis is a deterministic function of stored runs — so after a crash it
//! continues where the store says, reusing every stored result. Run orders are unique per stage
//! (a database constraint), so a transition computed twice by two drivers is written once.

use std::sync::Arc;
use std::time::Duration;

use serde_json::{Value, json};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tracing::{error, info, warn};

use super::plan::{CampaignPlan, SEED_STRIDE, TargetPlan, fmt_point};
use super::pours::{self, Chain};
use super::state::{CampaignState, DesignBox, SteepestOutcome};
use crate::doe::{self, Dataset, Factor, Fit, Response, ResponseReport};
use crate::jobs::queue::Queue;
use crate::jobs::submission::Limits;
use crate::store::{
    CampaignAdvance, CampaignRow, CampaignStage, CampaignStatus, DoeRunRow, DoeStage, NewCampaign,
    NewDoeRun, NewJob, NewParameterSet, StoreError,
};

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The stored plan or state no longer parses (the database was edited by hand).
    #[error("stored plan or state of campaign {0} is unreadable: {1}")]
    Plan(String, String),
}

fn stage_index(stage: DoeStage) -> u64 {
    match stage {
        DoeStage::Steepest => 0,
        DoeStage::BoxBehnken => 1,
        DoeStage::Verification => 2,
    }
}

/// One design point: its label, coded settings and actual settings.
pub(crate) type DesignPoint = (String, Vec<f64>, Vec<f64>);

/// One design run with its job; its seed is `plan seed + 1000·stage + run order`.
pub(crate) fn make_run(
    plan: &CampaignPlan,
    campaign_id: &str,
    stage: DoeStage,
    run_order: i64,
    point: &DesignPoint,
) -> NewDoeRun {
    make_target_run(plan, None, campaign_id, stage, run_order, point)
}

/// [`make_run`] for one target's own runs (its `set` fields applied).
pub(crate) fn make_target_run(
    plan: &CampaignPlan,
    target: Option<&TargetPlan>,
    campaign_id: &str,
    stage: DoeStage,
    run_order: i64,
    (label, coded, actual): &DesignPoint,
) -> NewDoeRun {
    let seed = plan.seed + SEED_STRIDE * stage_index(stage) + run_order as u64;
    let spec = plan.target_spec_at(target, actual, seed);
    let input_hash = crate::provenance::input_hash(&spec);
    NewDoeRun {
        stage,
        run_order,
        label: label.clone(),
        coded: coded.clone(),
        actual: actual.clone(),
        seed,
        job: NewJob {
            id: uuid::Uuid::new_v4().to_string(),
            kind: plan.kind().to_string(),
            request_hash: input_hash.clone(),
            input_hash,
            spec,
            priority: 0,
            idempotency_key: None,
            campaign_id: Some(campaign_id.to_string()),
        },
    }
}

/// The runs of `points`, numbered from `first_order`.
pub(crate) fn make_runs(
    plan: &CampaignPlan,
    campaign_id: &str,
    stage: DoeStage,
    first_order: i64,
    points: &[DesignPoint],
) -> Vec<NewDoeRun> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| make_run(plan, campaign_id, stage, first_order + i as i64, p))
        .collect()
}

/// Box–Behnken runs around `centre` with `half` ranges, labelled `edge` / `centre`, each point
/// `box_behnken.replicates` times.
pub(crate) fn box_behnken_points(
    plan: &CampaignPlan,
    centre: &[f64],
    half: &[f64],
) -> Result<(Vec<Factor>, Vec<DesignPoint>), String> {
    let factors = plan
        .factors
        .iter()
        .zip(centre.iter().zip(half))
        .map(|(f, (c, h))| Factor::new(&f.name, c - h.abs(), c + h.abs()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let design = doe::design::box_behnken(factors.len(), plan.box_behnken.centre_points)
        .and_then(|d| d.with_factors(factors.clone()))
        .map_err(|e| e.to_string())?;
    let reps = plan.box_behnken.replicates.max(1);
    let mut points = Vec::new();
    for rep in 0..reps {
        for (c, a) in design.coded.iter().zip(design.actual()) {
            let kind = if c.iter().all(|x| *x == 0.0) {
                "centre"
            } else {
                "edge"
            };
            let label = if reps > 1 {
                format!("{kind} (replicate {})", rep + 1)
            } else {
                kind.to_string()
            };
            points.push((label, c.clone(), a));
        }
    }
    Ok((factors, points))
}

/// The coded design factors of the Box–Behnken stage.
fn design_factors(plan: &CampaignPlan, b: &DesignBox) -> Result<Vec<Factor>, String> {
    box_behnken_points(plan, &b.centre, &b.half_range).map(|(f, _)| f)
}

/// The stored design box's coded factors, or the failed transition naming `stage`.
pub(crate) fn design_of(
    step: &Step,
    state: &CampaignState,
    stage: &str,
) -> Result<Vec<Factor>, Box<CampaignAdvance>> {
    let Some(design) = &state.box_behnken else {
        return Err(Box::new(step.fail(
            state,
            format!("{stage}: the design box is not in the state"),
        )));
    };
    design_factors(step.plan, design)
        .map_err(|e| Box::new(step.fail(state, format!("{stage}: {e}"))))
}

/// A new campaign row and its first runs (steepest path, or the Box–Behnken design if no path).
pub fn new_campaign(
    plan: &CampaignPlan,
    idempotency_key: Option<String>,
    request_hash: String,
) -> Result<(NewCampaign, Vec<NewDoeRun>), String> {
    let id = uuid::Uuid::new_v4().to_string();
    let (stage, state, runs) = match plan.path() {
        Some(path) => {
            let points: Vec<_> = path
                .into_iter()
                .enumerate()
                .map(|(i, p)| (format!("step {}", i + 1), vec![i as f64], p))
                .collect();
            (
                CampaignStage::Steepest,
                CampaignState::default(),
                make_runs(plan, &id, DoeStage::Steepest, 0, &points),
            )
        }
        None => {
            let centre = plan.box_behnken.centre.clone().unwrap_or_default();
            let half = plan.box_behnken.half_range.clone().unwrap_or_default();
            let (_, points) = box_behnken_points(plan, &centre, &half)?;
            let state = CampaignState {
                box_behnken: Some(DesignBox {
                    centre,
                    half_range: half,
                    from: "plan".into(),
                }),
                ..Default::default()
            };
            (
                CampaignStage::BoxBehnken,
                state,
                make_runs(plan, &id, DoeStage::BoxBehnken, 0, &points),
            )
        }
    };
    let c = NewCampaign {
        id,
        name: plan.name.clone(),
        kind: plan.kind().to_string(),
        stage,
        plan: serde_json::to_value(plan).unwrap_or(Value::Null),
        state: state.to_value(),
        idempotency_key,
        request_hash,
    };
    Ok((c, runs))
}

/// Read a response from a result: a top-level number, a `{ "mean": … }` object, or a JSON pointer.
pub fn response_value(result: &Value, name: &str) -> Option<f64> {
    let v = if name.starts_with('/') {
        result.pointer(name)
    } else {
        result.get(name)
    }?;
    v.as_f64()
        .or_else(|| v.get("mean").and_then(Value::as_f64))
        .filter(|x| x.is_finite())
}

/// The value of response `name` stored with a measured run.
pub(crate) fn stored_response(run: &DoeRunRow, name: &str) -> Option<f64> {
    run.responses
        .as_ref()
        .and_then(|v| v.get(name))
        .and_then(Value::as_f64)
}

/// Fit the quadratic model of every response to the measured Box–Behnken runs.
fn fit_all(
    plan: &CampaignPlan,
    factors: &[Factor],
    runs: &[&DoeRunRow],
) -> Result<Vec<Fit>, String> {
    let actual: Vec<Vec<f64>> = runs.iter().map(|r| r.actual.clone()).collect();
    let responses = plan
        .responses
        .iter()
        .map(|r| Response {
            name: r.name.clone(),
            values: runs
                .iter()
                .map(|run| stored_response(run, &r.name).unwrap_or(f64::NAN))
                .collect(),
        })
        .collect();
    let data = Dataset::new(factors.to_vec(), actual, responses).map_err(|e| e.to_string())?;
    plan.responses
        .iter()
        .map(|r| fit_what_the_runs_allow(&data, &r.name).map_err(|e| e.to_string()))
        .collect()
}

/// The full quadratic, or — when infeasible points left the design unable to estimate some
/// terms (a factor measured at two levels has no curvature) — the quadratic without them, down
/// to the first-order model. The fit lists its terms, so the report shows which model it is.
/// Where the replicates show the seed variance changing across the box significantly, the fit
/// is weighted by it ([`doe::variance`]; `box_behnken.replicates` ≥ 2 gives it the groups).
fn fit_what_the_runs_allow(data: &Dataset, response: &str) -> Result<Fit, doe::DoeError> {
    let coded = data.coded_runs();
    let y = data.response(response)?.to_vec();
    let variance = doe::fit_variance(&coded, &y).weights().cloned();
    let fit = |terms: &[doe::Term]| {
        doe::fit::fit_coded_weighted(
            response,
            data.factors.clone(),
            coded.clone(),
            y.clone(),
            terms,
            variance.clone(),
        )
    };
    let mut terms = doe::terms::quadratic_terms(data.factors.len());
    for _ in 0..terms.len() {
        match fit(&terms) {
            Err(doe::DoeError::Aliased { aliased, .. }) if !aliased.is_empty() => {
                terms.retain(|t| !aliased.contains(&t.to_string()));
            }
            Err(doe::DoeError::TooFewRuns { .. }) if terms.len() > data.factors.len() + 1 => {
                terms = doe::terms::linear_terms(data.factors.len());
            }
            other => return other,
        }
    }
    fit(&terms)
}

/// The desirability optimum with the first response aimed at `target`.
pub(crate) fn optimise(
    plan: &CampaignPlan,
    fits: &[Fit],
    target: &TargetPlan,
) -> Result<doe::optimize::Optimum, String> {
    let objectives: Vec<_> = plan
        .responses
        .iter()
        .zip(fits)
        .enumerate()
        .map(|(i, (r, fit))| {
            let aim = if i == 0 { target.value } else { r.target };
            doe::optimize::Objective::target(fit, aim)
                .weight(r.weight)
                .importance(r.importance)
        })
        .collect();
    let opts = doe::optimize::Options {
        seed: plan.seed,
        ..Default::default()
    };
    doe::optimize::desirability(&objectives, &opts).map_err(|e| e.to_string())
}

/// Where in the design box the fits meet `target` (the first response) and every other
/// response's target, within tolerance.
pub(crate) fn target_spread(
    plan: &CampaignPlan,
    fits: &[Fit],
    target: &TargetPlan,
) -> Option<doe::optimize::TargetSet> {
    let targets: Vec<_> = plan
        .responses
        .iter()
        .zip(fits)
        .enumerate()
        .map(|(i, (r, fit))| {
            let (aim, tolerance) = if i == 0 {
                (target.value, plan.tolerance_of(target))
            } else {
                (
                    r.target,
                    r.tolerance.unwrap_or(0.01 * r.target.abs().max(1e-12)),
                )
            };
            doe::optimize::TargetTolerance {
                fit,
                target: aim,
                tolerance,
            }
        })
        .collect();
    doe::optimize::target_set(&targets, &None).ok()
}

/// One campaign's transition being computed: the row, its plan, and the spec check of the
/// experiment (its own validation and the server limits).
pub(crate) struct Step<'a> {
    pub c: &'a CampaignRow,
    pub plan: &'a CampaignPlan,
    pub check: &'a dyn Fn(&Value) -> Result<(), String>,
    /// Every run of the campaign.
    pub runs: &'a [DoeRunRow],
    /// `(doe_runs.id, responses)` of the runs measured in this stage.
    pub responses: Vec<(i64, Value)>,
}

impl Step<'_> {
    pub fn fail(&self, state: &CampaignState, msg: String) -> CampaignAdvance {
        CampaignAdvance {
            from_stage: self.c.stage,
            to_stage: self.c.stage,
            status: CampaignStatus::Failed,
            state: state.to_value(),
            error: Some(msg),
            responses: self.responses.clone(),
            fits: Vec::new(),
            new_runs: Vec::new(),
            parameter_sets: Vec::new(),
        }
    }

    pub fn go(
        &self,
        to_stage: CampaignStage,
        state: &CampaignState,
        fits: Vec<(String, Value)>,
        new_runs: Vec<NewDoeRun>,
    ) -> CampaignAdvance {
        CampaignAdvance {
            from_stage: self.c.stage,
            to_stage,
            status: CampaignStatus::Running,
            state: state.to_value(),
            error: None,
            responses: self.responses.clone(),
            fits,
            new_runs,
            parameter_sets: Vec::new(),
        }
    }

    pub fn done(&self, state: &CampaignState, sets: Vec<NewParameterSet>) -> CampaignAdvance {
        CampaignAdvance {
            status: CampaignStatus::Succeeded,
            parameter_sets: sets,
            ..self.go(CampaignStage::Done, state, Vec::new(), Vec::new())
        }
    }

    /// The calibrated parameter set of one target at `actual`.
    pub fn parameter_set(
        &self,
        target: &TargetPlan,
        actual: &[f64],
        extra: Value,
    ) -> NewParameterSet {
        let plan = self.plan;
        let name = if plan.targets.is_empty() {
            plan.name.clone()
        } else {
            format!("{}-{}", plan.name, target.name)
        };
        let mut params = json!({
            "experiment": plan.kind(),
            "factors": plan.factors.iter().zip(actual).map(|(f, x)| json!({"name": f.name, "path": f.path, "value": x})).collect::<Vec<_>>(),
            "spec": plan.target_spec_at(Some(target), actual, plan.seed),
            "targets": [{"name": plan.responses[0].name, "target": target.value, "target_name": target.name}],
        });
        if let (Some(obj), Value::Object(more)) = (params.as_object_mut(), extra) {
            obj.extend(more);
        }
        NewParameterSet {
            name,
            parent_id: None,
            source: "campaign".into(),
            campaign_id: Some(self.c.id.clone()),
            params,
            note: Some(format!(
                "calibrated by campaign {} to {} = {} ({})",
                self.c.id, plan.responses[0].name, target.value, target.name
            )),
        }
    }
}

/// What the stage's finished runs lead to (pure: depends only on the plan, state and runs).
pub(crate) fn next_step(
    c: &CampaignRow,
    plan: &CampaignPlan,
    runs: &[DoeRunRow],
    check: &dyn Fn(&Value) -> Result<(), String>,
) -> Option<CampaignAdvance> {
    let stage = c.stage.doe_stage()?;
    let mut step = Step {
        c,
        plan,
        check,
        runs,
        responses: Vec::new(),
    };
    let mut state = match CampaignState::parse(&c.id, &c.state) {
        Ok(s) => s,
        Err(e) => return Some(step.fail(&CampaignState::default(), e)),
    };
    let mine: Vec<&DoeRunRow> = runs.iter().filter(|r| r.stage == stage).collect();
    if mine.is_empty() {
        return None;
    }
    let chains = pours::chains(plan, &state, stage, &mine);
    if let Some(bad) = chains.iter().find_map(|(_, ch)| match ch {
        Chain::Fatal(r) => Some(*r),
        _ => None,
    }) {
        pours::record(&mut state, stage, &mine, &chains);
        return Some(step.fail(
            &state,
            format!(
                "{} run {} ({}, job {}) {}: {}",
                stage.as_str(),
                bad.run_order + 1,
                bad.label,
                bad.job_id,
                bad.job_status.as_str(),
                bad.job_error.as_deref().unwrap_or("no reason recorded")
            ),
        ));
    }
    let replace: Vec<&DoeRunRow> = chains
        .iter()
        .filter_map(|(_, ch)| match ch {
            Chain::Replace { root, .. } => Some(*root),
            _ => None,
        })
        .collect();
    if !replace.is_empty() {
        pours::record(&mut state, stage, &mine, &chains);
        let first = mine.iter().map(|r| r.run_order).max().unwrap_or(0) + 1;
        let mut new_runs = Vec::new();
        for (next, root) in (first..).zip(replace) {
            let r = pours::replacement(&mut state, stage, root, next);
            let pours = state
                .replacements
                .iter()
                .filter(|q| q.stage == stage && q.replaces == root.run_order)
                .count();
            let label = format!(
                "{} (replacement pour {pours} of run {})",
                root.label,
                root.run_order + 1
            );
            let target = state
                .sequential
                .iter()
                .find(|s| {
                    s.rounds
                        .iter()
                        .any(|q| q.run_orders.contains(&root.run_order))
                })
                .and_then(|s| {
                    plan.calibration_targets()
                        .into_iter()
                        .find(|t| t.name == s.name)
                });
            let point = (label, root.coded.clone(), root.actual.clone());
            new_runs.push(make_target_run(
                plan,
                target.as_ref().filter(|_| stage == DoeStage::Verification),
                &c.id,
                stage,
                r.run_order,
                &point,
            ));
        }
        info!(campaign = %c.id, stage = stage.as_str(), pours = new_runs.len(), "no heap formed; pouring again on new seeds");
        return Some(step.go(c.stage, &state, Vec::new(), new_runs));
    }
    if chains.iter().any(|(_, ch)| matches!(ch, Chain::Pending)) {
        return None;
    }
    pours::record(&mut state, stage, &mine, &chains);
    // Every point is measured or infeasible: read the measured responses.
    let mut measured: Vec<(i64, DoeRunRow)> = Vec::new();
    for (root, ch) in &chains {
        let Chain::Measured(r) = ch else { continue };
        let result = r.result.clone().unwrap_or(Value::Null);
        let mut obj = serde_json::Map::new();
        for rp in &plan.responses {
            match response_value(&result, &rp.name) {
                Some(v) => {
                    obj.insert(rp.name.clone(), json!(v));
                }
                None => {
                    return Some(step.fail(
                        &state,
                        format!(
                            "{} run {} (job {}): the result has no finite number at {:?}",
                            stage.as_str(),
                            r.run_order + 1,
                            r.job_id,
                            rp.name
                        ),
                    ));
                }
            }
        }
        let v = Value::Object(obj);
        step.responses.push((r.id, v.clone()));
        let mut row = (*r).clone();
        row.responses = Some(v);
        measured.push((*root, row));
    }
    if measured.is_empty() {
        return Some(step.fail(
            &state,
            format!(
                "{}: no point of this stage formed a heap on any pour ({} infeasible)",
                stage.as_str(),
                chains.len()
            ),
        ));
    }
    match stage {
        DoeStage::Steepest => after_steepest(&step, state, &measured),
        DoeStage::BoxBehnken => after_box_behnken(&step, state, &measured),
        // The sequential stage stores its probes and verifications as verification runs.
        DoeStage::Verification if !state.sequential.is_empty() => {
            super::sequential::after_round(&step, state, &measured)
        }
        DoeStage::Verification => after_one_shot_verification(&step, state, runs, &measured),
    }
}

/// The path point closest to the targets whose whole design can run, and the design around it.
fn after_steepest(
    step: &Step,
    mut state: CampaignState,
    measured: &[(i64, DoeRunRow)],
) -> Option<CampaignAdvance> {
    let plan = step.plan;
    let steepest = plan.steepest.as_ref()?;
    let aims = plan.calibration_targets();
    let first_aim = aims.iter().map(|t| t.value).sum::<f64>() / aims.len().max(1) as f64;
    // Composite distance to the targets, relative to each target's size; several targets of the
    // first response are aimed at through their mean.
    let distance_of = |r: &DoeRunRow| -> f64 {
        plan.responses
            .iter()
            .enumerate()
            .map(|(i, rp)| {
                let aim = if i == 0 { first_aim } else { rp.target };
                let y = stored_response(r, &rp.name).unwrap_or(f64::NAN);
                (y - aim).abs() / aim.abs().max(1e-12)
            })
            .sum()
    };
    let path = plan.path()?;
    let distance: Vec<Option<f64>> = (0..path.len())
        .map(|i| {
            measured
                .iter()
                .find(|(root, _)| *root == i as i64)
                .map(|(_, r)| distance_of(r))
                .filter(|d| d.is_finite())
        })
        .collect();
    let half = plan
        .box_behnken
        .half_range
        .clone()
        .unwrap_or_else(|| steepest.step.iter().map(|d| d.abs()).collect());
    // The closest path point whose whole design is runnable: at the end of a path the design
    // reaches past it (e.g. a negative surface energy below the paper's first point), and such
    // a point is passed over for the next closest, with the reason kept.
    // Consecutive measured points whose first response brackets the aim come first: the design
    // belongs where the path crosses the target (on a steep response the nearest point can sit
    // on a plateau past the crossing, where no design reaches back).
    let first_y = |i: usize| -> Option<f64> {
        measured
            .iter()
            .find(|(root, _)| *root == i as i64)
            .and_then(|(_, r)| stored_response(r, &plan.responses[0].name))
    };
    // A point where no pour formed a heap stood as a column: above every target.
    let side = |k: usize| first_y(k).map_or(1.0, |y| (y - first_aim).signum());
    let crossing = |i: usize| -> bool {
        let before = i.checked_sub(1).is_some_and(|k| side(k) * side(i) <= 0.0);
        let after = i + 1 < path.len() && side(i + 1) * side(i) <= 0.0;
        before || after
    };
    let mut order: Vec<usize> = (0..path.len()).filter(|&i| distance[i].is_some()).collect();
    order.sort_by(|&a, &b| {
        crossing(b).cmp(&crossing(a)).then(
            distance[a]
                .unwrap_or(f64::INFINITY)
                .total_cmp(&distance[b].unwrap_or(f64::INFINITY)),
        )
    });
    let mut skipped = Vec::new();
    let mut chosen = None;
    for &i in &order {
        let centre = path[i].clone();
        let points = match box_behnken_points(plan, &centre, &half) {
            Ok((_, p)) => p,
            Err(e) => {
                skipped.push(json!({"point": i + 1, "reason": e}));
                continue;
            }
        };
        match points.iter().find_map(|(_, _, a)| (step.check)(&plan.spec_at(a, plan.seed)).err().map(|e| (a.clone(), e))) {
            Some((a, e)) => skipped.push(json!({"point": i + 1, "reason": format!("design point ({}) is invalid: {e}", fmt_point(&a))})),
            None => {
                chosen = Some((i, centre, points));
                break;
            }
        }
    }
    let Some((best, centre, points)) = chosen else {
        return Some(step.fail(
            &state,
            format!(
                "box_behnken: no path point has a runnable design around it: {}",
                json!(skipped)
            ),
        ));
    };
    state.steepest = Some(SteepestOutcome {
        best_point: best + 1,
        best_actual: centre.clone(),
        best_responses: measured
            .iter()
            .find(|(root, _)| *root == best as i64)
            .and_then(|(_, r)| r.responses.clone()),
        rule: "of the path points next to where the first response crosses its target (several targets: their mean), the one closest to the targets (sum of |y − target|/|target|) with a runnable design around it; without a crossing, the closest such point".into(),
        distance,
        skipped,
    });
    state.box_behnken = Some(DesignBox {
        centre,
        half_range: half,
        from: format!("steepest point {}", best + 1),
    });
    let new_runs = make_runs(plan, &step.c.id, DoeStage::BoxBehnken, 0, &points);
    Some(step.go(CampaignStage::BoxBehnken, &state, Vec::new(), new_runs))
}

/// The quadratic fits, the optimum for every target, and the next stage: the sequential search
/// from those optima, or the paper's one-shot verification.
fn after_box_behnken(
    step: &Step,
    mut state: CampaignState,
    measured: &[(i64, DoeRunRow)],
) -> Option<CampaignAdvance> {
    let plan = step.plan;
    let factors = match design_of(step, &state, "box_behnken") {
        Ok(f) => f,
        Err(failed) => return Some(*failed),
    };
    let rows: Vec<&DoeRunRow> = measured.iter().map(|(_, r)| r).collect();
    let fits = match fit_all(plan, &factors, &rows) {
        Ok(f) => f,
        Err(e) => {
            return Some(step.fail(
                &state,
                format!(
                    "quadratic fit on {} measured runs ({} infeasible): {e}",
                    rows.len(),
                    state.infeasible.len()
                ),
            ));
        }
    };
    let fit_rows = fits
        .iter()
        .map(|f| {
            let mut v = serde_json::to_value(ResponseReport::new(f)).unwrap_or(Value::Null);
            v["coding"] = json!(factors.iter().map(|x| json!({"factor": x.name, "centre": x.centre, "half_range": x.half_range})).collect::<Vec<_>>());
            v["centre_diagnostic"] = doe::centre_diagnostic(f).ok().and_then(|d| serde_json::to_value(d).ok()).unwrap_or(Value::Null);
            (f.response.clone(), v)
        })
        .collect();
    let targets = plan.calibration_targets();
    let mut optima = Vec::new();
    for t in &targets {
        match optimise(plan, &fits, t) {
            Ok(o) => optima.push(o),
            Err(e) => {
                return Some(step.fail(&state, format!("optimiser for target {}: {e}", t.name)));
            }
        }
    }
    state.optimum = optima.first().cloned();
    state.target_set = targets.first().and_then(|t| target_spread(plan, &fits, t));
    if plan.sequential_enabled() {
        return super::sequential::start(step, state, &fits, &factors, &targets, &optima, fit_rows);
    }
    let optimum = optima.first()?;
    // The optimum is a point no earlier stage ran: it passes the same checks (budget first,
    // then the experiment's validation) before any job is made for it.
    if let Err(e) = (step.check)(&plan.spec_at(&optimum.actual, plan.seed)) {
        return Some(step.fail(
            &state,
            format!(
                "verification: the optimum ({}) cannot run: {e}",
                fmt_point(&optimum.actual)
            ),
        ));
    }
    let points: Vec<DesignPoint> = (0..plan.verification.replicates)
        .map(|i| {
            (
                format!("replicate {}", i + 1),
                optimum.coded.clone(),
                optimum.actual.clone(),
            )
        })
        .collect();
    let new_runs = make_runs(plan, &step.c.id, DoeStage::Verification, 0, &points);
    info!(campaign = %step.c.id, optimum = %fmt_point(&optimum.actual), "fitted; verifying the optimum");
    Some(step.go(CampaignStage::Verification, &state, fit_rows, new_runs))
}

/// The paper's one-shot verification: the mean of the replicates against the fit's prediction
/// interval, and against the target with its confidence interval and tolerance.
fn after_one_shot_verification(
    step: &Step,
    mut state: CampaignState,
    runs: &[DoeRunRow],
    measured: &[(i64, DoeRunRow)],
) -> Option<CampaignAdvance> {
    let plan = step.plan;
    let factors = match design_of(step, &state, "verification") {
        Ok(f) => f,
        Err(failed) => return Some(*failed),
    };
    let bbd: Vec<&DoeRunRow> = runs
        .iter()
        .filter(|r| r.stage == DoeStage::BoxBehnken && r.responses.is_some())
        .collect();
    let fits = match fit_all(plan, &factors, &bbd) {
        Ok(f) => f,
        Err(e) => return Some(step.fail(&state, format!("refit for verification: {e}"))),
    };
    let Some(optimum) = state.optimum.clone() else {
        return Some(step.fail(&state, "verification: no optimum in the state".into()));
    };
    let target = plan.calibration_targets().into_iter().next()?;
    let mut checks = Vec::new();
    let mut passed = true;
    for (i, (rp, fit)) in plan.responses.iter().zip(&fits).enumerate() {
        let ys: Vec<f64> = measured
            .iter()
            .filter_map(|(_, r)| stored_response(r, &rp.name))
            .collect();
        let conf = match doe::confirm(fit, &optimum.coded, &ys, plan.verification.confidence) {
            Ok(conf) => conf,
            Err(e) => return Some(step.fail(&state, format!("confirmation of {}: {e}", rp.name))),
        };
        let mut v = serde_json::to_value(&conf).unwrap_or(Value::Null);
        v["runs"] = json!(ys);
        v["target"] = json!(rp.target);
        v["error_vs_target_percent"] = json!(100.0 * (conf.mean - rp.target) / rp.target);
        if i == 0 && ys.len() >= 2 {
            let tol = plan.tolerance_of(&target);
            if let Ok(ver) = doe::root::verify(
                optimum.actual[0],
                &ys,
                target.value,
                tol,
                plan.verification.confidence,
            ) {
                passed = ver.passed;
                v["against_target"] = serde_json::to_value(&ver).unwrap_or(Value::Null);
            }
        }
        checks.push(v);
    }
    state.verification = Some(checks);
    let set = step.parameter_set(
        &target,
        &optimum.actual,
        json!({"method": "one_shot", "verified": passed}),
    );
    Some(step.done(&state, vec![set]))
}

/// Look at one running campaign and apply its next transition if its stage is complete.
pub async fn advance(queue: &Queue, id: &str, limits: &Limits) -> Result<bool, CampaignError> {
    let Some(c) = queue.store.campaign(id).await? else {
        return Ok(false);
    };
    if c.status != CampaignStatus::Running {
        return Ok(false);
    }
    let plan: CampaignPlan = serde_json::from_value(c.plan.clone())
        .map_err(|e| CampaignError::Plan(c.id.clone(), e.to_string()))?;
    let runs = queue.store.doe_runs(id).await?;
    let kind = queue.registry.get(plan.kind()).cloned();
    let check = |spec: &Value| -> Result<(), String> {
        let Some(kind) = &kind else {
            return Err(format!("kind {:?} is not registered", plan.kind()));
        };
        crate::jobs::submission::check_spec(&**kind, spec, limits, "template").map_err(|errors| {
            errors
                .iter()
                .map(|e| format!("{}: {}", e.field, e.message))
                .collect::<Vec<_>>()
                .join("; ")
        })
    };
    let Some(mut step) = next_step(&c, &plan, &runs, &check) else {
        return Ok(false);
    };
    for set in &mut step.parameter_sets {
        set.parent_id = queue
            .store
            .latest_parameter_set(&set.name)
            .await?
            .map(|p| p.id);
    }
    let applied = queue.store.advance_campaign(id, &step).await?;
    if applied {
        match step.status {
            CampaignStatus::Failed => {
                warn!(campaign = %id, error = step.error.as_deref().unwrap_or(""), "campaign failed")
            }
            _ => {
                info!(campaign = %id, stage = step.to_stage.as_str(), new_runs = step.new_runs.len(), "campaign advanced")
            }
        }
        if !step.new_runs.is_empty() {
            queue.wake_workers();
        }
    }
    Ok(applied)
}

/// The role lease under which one process at a time drives campaigns (`role_leases`).
pub const DRIVER_ROLE: &str = "campaign_driver";

/// The driver task: on every campaign job completion (and every `poll_ms`) advance running campaigns.
///
/// Every process that runs a driver (each `serve`, each `demcal worker`) first takes or renews
/// the [`DRIVER_ROLE`] lease (`queue.lease_ms` long) and drives only while it holds it, so one
/// process advances campaigns at a time; when it dies its lease runs out and the next sweep of
/// another process takes the role over. A holder paused past its lease that wakes mid-sweep
/// can still compute a transition, but [`crate::store::Store::advance_campaign`] is fenced on the
/// campaign's stage, so a transition is applied once.
pub fn spawn_driver(
    queue: Arc<Queue>,
    limits: Limits,
    poll_ms: u64,
    mut shutdown: watch::Receiver<bool>,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        let poll = Duration::from_millis(poll_ms.max(10));
        let owner = format!("{}-driver", queue.instance());
        let lease_ms = queue.config.lease_ms as i64;
        while !*shutdown.borrow() {
            let held = match queue.store.hold_role(DRIVER_ROLE, &owner, lease_ms).await {
                Ok(held) => held,
                Err(e) => {
                    error!(error = %e, "renewing the campaign driver lease failed");
                    false
                }
            };
            let ids = if held {
                queue.store.running_campaign_ids().await
            } else {
                Ok(Vec::new())
            };
            match ids {
                Ok(ids) => {
                    for id in ids {
                        // A transition may complete the next stage at once (nothing to run), so loop.
                        loop {
                            match advance(&queue, &id, &limits).await {
                                Ok(true) => continue,
                                Ok(false) => break,
                                Err(e) => {
                                    error!(campaign = %id, error = %e, "advancing campaign failed");
                                    break;
                                }
                            }
                        }
                    }
                }
                Err(e) => error!(error = %e, "listing running campaigns failed"),
            }
            tokio::select! {
                _ = queue.campaign_wake.notified() => {}
                _ = tokio::time::sleep(poll) => {}
                _ = shutdown.changed() => {}
            }
        }
        if let Err(e) = queue.store.release_role(DRIVER_ROLE, &owner).await {
            warn!(error = %e, "could not release the campaign driver lease");
        }
    })
}

/// The response-surface fits of a campaign, recomputed from its stored Box–Behnken runs (for
/// plots); `None` before those runs have responses.
pub fn campaign_fits(c: &super::Campaign, runs: &[DoeRunRow]) -> Option<Vec<Fit>> {
    design_fits(&c.plan, &c.state, runs)
}

/// The quadratic fits of the measured Box–Behnken runs.
pub(crate) fn design_fits(
    plan: &CampaignPlan,
    state: &CampaignState,
    runs: &[DoeRunRow],
) -> Option<Vec<Fit>> {
    let factors = design_factors(plan, state.box_behnken.as_ref()?).ok()?;
    let bbd: Vec<&DoeRunRow> = runs
        .iter()
        .filter(|r| r.stage == DoeStage::BoxBehnken && r.responses.is_some())
        .collect();
    if bbd.is_empty() {
        return None;
    }
    fit_all(plan, &factors, &bbd).ok()
}

#[cfg(test)]
#[path = "tests.rs"]
mod tests;
