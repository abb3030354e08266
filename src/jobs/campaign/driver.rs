//! The campaign state machine: `steepest → box_behnken → verification → done` (or `failed` /
//! `cancelled`). Each stage's runs are jobs; when all of a stage's jobs have succeeded the driver
//! reads their responses, does the stage's analysis (closest path point; quadratic fit + ANOVA +
//! desirability optimum; confirmation against the prediction interval) and writes the results and
//! the next stage's runs in one fenced transaction ([`Store::advance_campaign`](crate::store::Store::advance_campaign)).
//!
//! Invariants: the driver keeps no state of its own — everything it needs is re-read from the
//! store, and every analysis is a deterministic function of stored runs — so after a crash it
//! continues where the store says, reusing every stored result.

use std::sync::Arc;
use std::time::Duration;

use serde_json::{Value, json};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tracing::{error, info, warn};

use super::plan::{CampaignPlan, NoHeapPolicy, SEED_STRIDE, fmt_point};
use crate::doe::{self, Dataset, Factor, Fit, Response, ResponseReport};
use crate::jobs::queue::Queue;
use crate::jobs::submission::Limits;
use crate::store::{
    CampaignAdvance, CampaignRow, CampaignStage, CampaignStatus, DoeRunRow, DoeStage, JobStatus,
    NewCampaign, NewDoeRun, NewJob, NewParameterSet, StoreError,
};

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The stored plan no longer parses (the database was edited by hand).
    #[error("stored plan of campaign {0} is unreadable: {1}")]
    Plan(String, String),
}

fn stage_index(stage: DoeStage) -> u64 {
    match stage {
        DoeStage::Steepest => 0,
        DoeStage::BoxBehnken => 1,
        DoeStage::Verification => 2,
    }
}

/// The design runs (with their jobs) of one stage.
fn make_runs(
    plan: &CampaignPlan,
    campaign_id: &str,
    stage: DoeStage,
    points: &[(String, Vec<f64>, Vec<f64>)],
) -> Vec<NewDoeRun> {
    points
        .iter()
        .enumerate()
        .map(|(i, (label, coded, actual))| {
            let seed = plan.seed + SEED_STRIDE * stage_index(stage) + i as u64;
            let spec = plan.spec_at(actual, seed);
            let input_hash = crate::provenance::input_hash(&spec);
            NewDoeRun {
                stage,
                run_order: i as i64,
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
        })
        .collect()
}

/// One design point: its label, coded settings and actual settings.
type DesignFactorRow = (String, Vec<f64>, Vec<f64>);

/// Box–Behnken runs around `centre` with `half` ranges, labelled `edge` / `centre`.
pub(crate) fn box_behnken_points(
    plan: &CampaignPlan,
    centre: &[f64],
    half: &[f64],
) -> Result<(Vec<Factor>, Vec<DesignFactorRow>), String> {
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
    let points = design
        .coded
        .iter()
        .zip(design.actual())
        .map(|(c, a)| {
            let label = if c.iter().all(|x| *x == 0.0) {
                "centre"
            } else {
                "edge"
            };
            (label.to_string(), c.clone(), a)
        })
        .collect();
    Ok((factors, points))
}

/// The coded design factors of the Box–Behnken stage, from the plan and the chosen path point.
fn design_factors(plan: &CampaignPlan, state: &Value) -> Result<Vec<Factor>, String> {
    let centre: Vec<f64> = serde_json::from_value(state["box_behnken"]["centre"].clone())
        .map_err(|e| e.to_string())?;
    let half: Vec<f64> = serde_json::from_value(state["box_behnken"]["half_range"].clone())
        .map_err(|e| e.to_string())?;
    box_behnken_points(plan, &centre, &half).map(|(f, _)| f)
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
                json!({}),
                make_runs(plan, &id, DoeStage::Steepest, &points),
            )
        }
        None => {
            let centre = plan.box_behnken.centre.clone().unwrap_or_default();
            let half = plan.box_behnken.half_range.clone().unwrap_or_default();
            let (_, points) = box_behnken_points(plan, &centre, &half)?;
            let state =
                json!({"box_behnken": {"centre": centre, "half_range": half, "from": "plan"}});
            (
                CampaignStage::BoxBehnken,
                state,
                make_runs(plan, &id, DoeStage::BoxBehnken, &points),
            )
        }
    };
    let c = NewCampaign {
        id,
        name: plan.name.clone(),
        kind: plan.kind().to_string(),
        stage,
        plan: serde_json::to_value(plan).unwrap_or(Value::Null),
        state,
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

/// Fit the quadratic model of every response to the Box–Behnken runs.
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
                .map(|run| {
                    run.responses
                        .as_ref()
                        .and_then(|v| v[&r.name].as_f64())
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        })
        .collect();
    let data = Dataset::new(factors.to_vec(), actual, responses).map_err(|e| e.to_string())?;
    plan.responses
        .iter()
        .map(|r| doe::fit_quadratic(&data, &r.name).map_err(|e| e.to_string()))
        .collect()
}

fn optimise(plan: &CampaignPlan, fits: &[Fit]) -> Result<doe::optimize::Optimum, String> {
    let objectives: Vec<_> = plan
        .responses
        .iter()
        .zip(fits)
        .map(|(r, fit)| {
            doe::optimize::Objective::target(fit, r.target)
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

fn target_spread(plan: &CampaignPlan, fits: &[Fit]) -> Option<Value> {
    let targets: Vec<_> = plan
        .responses
        .iter()
        .zip(fits)
        .map(|(r, fit)| doe::optimize::TargetTolerance {
            fit,
            target: r.target,
            tolerance: r.tolerance.unwrap_or(0.01 * r.target.abs().max(1e-12)),
        })
        .collect();
    doe::optimize::target_set(&targets, &None)
        .ok()
        .and_then(|t| serde_json::to_value(t).ok())
}

/// What the stage's finished runs lead to (pure: depends only on the plan, state and runs).
/// `check` validates a spec the next stage would run (the experiment's own validation and the
/// server limits).
fn next_step(
    c: &CampaignRow,
    plan: &CampaignPlan,
    runs: &[DoeRunRow],
    check: &dyn Fn(&Value) -> Result<(), String>,
) -> Option<CampaignAdvance> {
    let stage = c.stage.doe_stage()?;
    let mine: Vec<&DoeRunRow> = runs.iter().filter(|r| r.stage == stage).collect();
    let fail = |msg: String| CampaignAdvance {
        from_stage: c.stage,
        to_stage: c.stage,
        status: CampaignStatus::Failed,
        state: c.state.clone(),
        error: Some(msg),
        responses: Vec::new(),
        fits: Vec::new(),
        new_runs: Vec::new(),
        parameter_set: None,
    };
    let no_heap = |r: &DoeRunRow| {
        plan.no_heap == NoHeapPolicy::Skip
            && r.job_status == JobStatus::Failed
            && r.job_error
                .as_deref()
                .is_some_and(|e| e.contains("no heap formed"))
    };
    let skipped: Vec<Value> = mine
        .iter()
        .filter(|r| no_heap(r))
        .map(|r| {
            json!({"stage": stage.as_str(), "run": r.run_order + 1, "label": r.label,
                   "job": r.job_id, "error": r.job_error})
        })
        .collect();
    let mine: Vec<&DoeRunRow> = mine.iter().filter(|r| !no_heap(r)).copied().collect();
    if mine.is_empty() && !skipped.is_empty() {
        return Some(fail(format!(
            "{}: no run of this stage formed a heap ({} left out)",
            stage.as_str(),
            skipped.len()
        )));
    }
    if let Some(bad) = mine
        .iter()
        .find(|r| matches!(r.job_status, JobStatus::Failed | JobStatus::Cancelled))
    {
        return Some(fail(format!(
            "{} run {} ({}, job {}) {}: {}",
            stage.as_str(),
            bad.run_order + 1,
            bad.label,
            bad.job_id,
            bad.job_status.as_str(),
            bad.job_error.as_deref().unwrap_or("no reason recorded")
        )));
    }
    if mine.is_empty() || mine.iter().any(|r| r.job_status != JobStatus::Succeeded) {
        return None;
    }
    // Responses of this stage's runs.
    let mut responses = Vec::new();
    let mut table: Vec<DoeRunRow> = Vec::new();
    for r in &mine {
        let result = r.result.clone().unwrap_or(Value::Null);
        let mut obj = serde_json::Map::new();
        for rp in &plan.responses {
            match response_value(&result, &rp.name) {
                Some(v) => {
                    obj.insert(rp.name.clone(), json!(v));
                }
                None => {
                    return Some(fail(format!(
                        "{} run {} (job {}): the result has no finite number at {:?}",
                        stage.as_str(),
                        r.run_order + 1,
                        r.job_id,
                        rp.name
                    )));
                }
            }
        }
        let v = Value::Object(obj);
        responses.push((r.id, v.clone()));
        let mut row = (*r).clone();
        row.responses = Some(v);
        table.push(row);
    }
    let mut state = c.state.clone();
    if !skipped.is_empty() {
        let mut all: Vec<Value> = state["no_heap_runs"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        all.retain(|v| v["stage"] != json!(stage.as_str()));
        all.extend(skipped);
        state["no_heap_runs"] = Value::Array(all);
    }
    let advance = |to_stage, status, state, fits, new_runs, parameter_set| CampaignAdvance {
        from_stage: c.stage,
        to_stage,
        status,
        state,
        error: None,
        responses: responses.clone(),
        fits,
        new_runs,
        parameter_set,
    };
    let first = &plan.responses[0];
    match stage {
        DoeStage::Steepest => {
            // Composite distance to the targets, relative to each target's size.
            let distance: Vec<f64> = table
                .iter()
                .map(|r| {
                    plan.responses
                        .iter()
                        .map(|rp| {
                            let y = r
                                .responses
                                .as_ref()
                                .and_then(|v| v[&rp.name].as_f64())
                                .unwrap_or(f64::NAN);
                            (y - rp.target).abs() / rp.target.abs().max(1e-12)
                        })
                        .sum()
                })
                .collect();
            if let Err(e) = doe::design::closest_to_target(&distance, 0.0) {
                return Some(fail(format!("steepest path: {e}")));
            }
            let steepest = plan.steepest.as_ref()?;
            let half = plan
                .box_behnken
                .half_range
                .clone()
                .unwrap_or_else(|| steepest.step.iter().map(|d| d.abs()).collect());
            // The closest path point whose whole design is runnable: at the end of a path the
            // design reaches past it (e.g. a negative surface energy below the paper's first
            // point), and such a point is passed over for the next closest, with the reason kept.
            let mut order: Vec<usize> = (0..table.len())
                .filter(|&i| distance[i].is_finite())
                .collect();
            order.sort_by(|&a, &b| distance[a].total_cmp(&distance[b]));
            let mut skipped = Vec::new();
            let mut chosen = None;
            for &i in &order {
                let centre = table[i].actual.clone();
                let points = match box_behnken_points(plan, &centre, &half) {
                    Ok((_, p)) => p,
                    Err(e) => {
                        skipped.push(json!({"point": i + 1, "reason": e}));
                        continue;
                    }
                };
                match points.iter().find_map(|(_, _, a)| check(&plan.spec_at(a, plan.seed)).err().map(|e| (a.clone(), e))) {
                    Some((a, e)) => skipped.push(json!({"point": i + 1, "reason": format!("design point ({}) is invalid: {e}", fmt_point(&a))})),
                    None => {
                        chosen = Some((i, centre, points));
                        break;
                    }
                }
            }
            let Some((best, centre, points)) = chosen else {
                return Some(fail(format!(
                    "box_behnken: no path point has a runnable design around it: {}",
                    json!(skipped)
                )));
            };
            state["steepest"] = json!({
                "best_point": best + 1,
                "best_actual": centre,
                "best_responses": table[best].responses,
                "rule": "the path point whose responses are closest to the targets (sum of |y − target|/|target|) among those with a runnable design around them",
                "distance": distance,
                "skipped": skipped,
            });
            state["box_behnken"] = json!({"centre": centre, "half_range": half, "from": format!("steepest point {}", best + 1)});
            let new_runs = make_runs(plan, &c.id, DoeStage::BoxBehnken, &points);
            Some(advance(
                CampaignStage::BoxBehnken,
                CampaignStatus::Running,
                state,
                Vec::new(),
                new_runs,
                None,
            ))
        }
        DoeStage::BoxBehnken => {
            let factors = match design_factors(plan, &state) {
                Ok(f) => f,
                Err(e) => return Some(fail(format!("box_behnken: {e}"))),
            };
            let rows: Vec<&DoeRunRow> = table.iter().collect();
            let fits = match fit_all(plan, &factors, &rows) {
                Ok(f) => f,
                Err(e) => return Some(fail(format!("quadratic fit: {e}"))),
            };
            let optimum = match optimise(plan, &fits) {
                Ok(o) => o,
                Err(e) => return Some(fail(format!("optimiser: {e}"))),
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
            state["optimum"] = serde_json::to_value(&optimum).unwrap_or(Value::Null);
            state["target_set"] = target_spread(plan, &fits).unwrap_or(Value::Null);
            // The optimum is a point no earlier stage ran: it passes the same checks (budget
            // first, then the experiment's validation) before any job is made for it.
            if let Err(e) = check(&plan.spec_at(&optimum.actual, plan.seed)) {
                return Some(fail(format!(
                    "verification: the optimum ({}) cannot run: {e}",
                    fmt_point(&optimum.actual)
                )));
            }
            let n = plan.verification.replicates;
            let points: Vec<_> = (0..n)
                .map(|i| {
                    (
                        format!("replicate {}", i + 1),
                        optimum.coded.clone(),
                        optimum.actual.clone(),
                    )
                })
                .collect();
            let new_runs = make_runs(plan, &c.id, DoeStage::Verification, &points);
            info!(campaign = %c.id, optimum = %fmt_point(&optimum.actual), "fitted; verifying the optimum");
            Some(advance(
                CampaignStage::Verification,
                CampaignStatus::Running,
                state,
                fit_rows,
                new_runs,
                None,
            ))
        }
        DoeStage::Verification => {
            let factors = match design_factors(plan, &state) {
                Ok(f) => f,
                Err(e) => return Some(fail(format!("verification: {e}"))),
            };
            let bbd: Vec<&DoeRunRow> = runs
                .iter()
                .filter(|r| r.stage == DoeStage::BoxBehnken)
                .collect();
            let fits = match fit_all(plan, &factors, &bbd) {
                Ok(f) => f,
                Err(e) => return Some(fail(format!("refit for verification: {e}"))),
            };
            let coded: Vec<f64> =
                serde_json::from_value(state["optimum"]["coded"].clone()).unwrap_or_default();
            let actual: Vec<f64> =
                serde_json::from_value(state["optimum"]["actual"].clone()).unwrap_or_default();
            let mut checks = Vec::new();
            for (rp, fit) in plan.responses.iter().zip(&fits) {
                let ys: Vec<f64> = table
                    .iter()
                    .filter_map(|r| r.responses.as_ref().and_then(|v| v[&rp.name].as_f64()))
                    .collect();
                match doe::confirm(fit, &coded, &ys, plan.verification.confidence) {
                    Ok(conf) => {
                        let mut v = serde_json::to_value(&conf).unwrap_or(Value::Null);
                        v["runs"] = json!(ys);
                        v["target"] = json!(rp.target);
                        v["error_vs_target_percent"] =
                            json!(100.0 * (conf.mean - rp.target) / rp.target);
                        checks.push(v);
                    }
                    Err(e) => return Some(fail(format!("confirmation of {}: {e}", rp.name))),
                }
            }
            state["verification"] = json!(checks);
            let params = json!({
                "experiment": plan.kind(),
                "factors": plan.factors.iter().zip(&actual).map(|(f, x)| json!({"name": f.name, "path": f.path, "value": x})).collect::<Vec<_>>(),
                "spec": plan.spec_at(&actual, plan.seed),
                "targets": plan.responses.iter().map(|r| json!({"name": r.name, "target": r.target})).collect::<Vec<_>>(),
            });
            let set = NewParameterSet {
                name: plan.name.clone(),
                parent_id: None,
                source: "campaign".into(),
                campaign_id: Some(c.id.clone()),
                params,
                note: Some(format!(
                    "optimum of campaign {}; verification error vs {} target {}",
                    c.id, first.name, first.target
                )),
            };
            Some(advance(
                CampaignStage::Done,
                CampaignStatus::Succeeded,
                state,
                Vec::new(),
                Vec::new(),
                Some(set),
            ))
        }
    }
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
    if let Some(set) = step.parameter_set.as_mut() {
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
pub fn campaign_fits(c: &CampaignRow, runs: &[DoeRunRow]) -> Option<Vec<Fit>> {
    let plan: CampaignPlan = serde_json::from_value(c.plan.clone()).ok()?;
    let factors = design_factors(&plan, &c.state).ok()?;
    let bbd: Vec<&DoeRunRow> = runs
        .iter()
        .filter(|r| r.stage == DoeStage::BoxBehnken)
        .collect();
    if bbd.is_empty() || bbd.iter().any(|r| r.responses.is_none()) {
        return None;
    }
    fit_all(&plan, &factors, &bbd).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(no_heap: &str) -> CampaignPlan {
        serde_json::from_value(json!({
            "name": "t",
            "template": {"experiment": "repose",
                         "soil": {"surface_energy_j_m2": 0.0, "restitution": 0.3, "rolling_friction": 0.15}},
            "factors": [{"name": "g", "path": "/soil/surface_energy_j_m2"},
                        {"name": "e", "path": "/soil/restitution"},
                        {"name": "mu_r", "path": "/soil/rolling_friction"}],
            "responses": [{"name": "angle_deg", "target": 40.0}],
            "steepest": {"start": [0.0, 0.3, 0.15], "step": [0.5, 0.1, -0.02], "points": 3},
            "no_heap": no_heap,
        }))
        .expect("plan")
    }

    fn run(order: i64, g: f64, result: Result<f64, &str>) -> DoeRunRow {
        DoeRunRow {
            id: order,
            stage: DoeStage::Steepest,
            run_order: order,
            label: format!("path {}", order + 1),
            coded: vec![0.0; 3],
            actual: vec![g, 0.3 + 0.2 * g, 0.15 - 0.04 * g],
            seed: 1,
            job_id: format!("job-{order}"),
            job_status: if result.is_ok() {
                JobStatus::Succeeded
            } else {
                JobStatus::Failed
            },
            job_error: result.err().map(str::to_string),
            responses: None,
            result: result.ok().map(|a| json!({"angle_deg": a})),
        }
    }

    fn campaign(plan: &CampaignPlan) -> CampaignRow {
        CampaignRow {
            id: "c".into(),
            name: "t".into(),
            kind: "repose".into(),
            status: CampaignStatus::Running,
            stage: CampaignStage::Steepest,
            plan: serde_json::to_value(plan).expect("plan json"),
            state: json!({}),
            error: None,
            request_hash: String::new(),
            created_at: 0,
            updated_at: 0,
            finished_at: None,
        }
    }

    /// A path point whose heap did not form stops the campaign by default; with `no_heap = "skip"`
    /// it is left out, listed in `state.no_heap_runs`, and never chosen as the closest point.
    #[test]
    fn a_run_without_a_heap_stops_or_is_skipped_as_the_plan_says() {
        let no_heap = "no heap formed (seed 1): standing column; this run is a failed measurement";
        let runs = [
            run(0, 0.0, Ok(30.0)),
            run(1, 0.5, Err(no_heap)),
            run(2, 1.0, Ok(45.0)),
        ];
        let ok = |_: &Value| Ok(());
        let stop = plan("stop");
        let a = next_step(&campaign(&stop), &stop, &runs, &ok).expect("advance");
        assert_eq!(a.status, CampaignStatus::Failed);
        assert!(
            a.error
                .as_deref()
                .is_some_and(|e| e.contains("no heap formed"))
        );

        let skip = plan("skip");
        let a = next_step(&campaign(&skip), &skip, &runs, &ok).expect("advance");
        assert_eq!(a.status, CampaignStatus::Running, "{:?}", a.error);
        assert_eq!(a.state["no_heap_runs"][0]["run"], 2);
        assert_eq!(a.responses.len(), 2, "only the two heaps carry responses");
        assert!(a.responses.iter().all(|(id, _)| *id != 1));
    }
}
