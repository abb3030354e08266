//! The model-gap analysis ([`crate::gap`]) as the `gap` job kind: the spec carries the model and
//! the measurements ([`GapJob`]), the result JSON is the report (the document `demcal gap --out`
//! writes), `plot.svg` is the report plot, and when a cause is named the baseline and the
//! extended model are stored as parameter sets with lineage baseline → extended
//! ([`GapKind::on_success`]).

use std::sync::Arc;

use serde_json::{Value, json};

use super::Kind;
use crate::gap::{GapError, GapJob, Observer, SimCache, Simulator, spec_path, svg};
use crate::lab::{self, Budget, LabError, RunContext};
use crate::store::{Completion, JobRow, NewParameterSet, StoreError};

/// The `gap` kind, simulating with the lab or with a given [`Simulator`].
#[derive(Clone)]
pub struct GapKind {
    simulator: Simulation,
}

#[derive(Clone)]
enum Simulation {
    /// The lab experiments, their results kept in the cache when there is one.
    Lab(Option<SimCache>),
    /// A stand-in (the server's tests use a closed-form simulator to run the job in seconds).
    Given(Arc<dyn Simulator + Send + Sync>),
}

impl GapKind {
    /// Simulating with the lab, keeping its simulations in `cache` when given
    /// (`server.sim_cache_dir`; see [`crate::gap::sim_cache`]).
    pub fn lab(cache: Option<SimCache>) -> GapKind {
        GapKind {
            simulator: Simulation::Lab(cache),
        }
    }

    /// Simulating with `simulator` instead of the lab.
    pub fn with_simulator(simulator: Arc<dyn Simulator + Send + Sync>) -> GapKind {
        GapKind {
            simulator: Simulation::Given(simulator),
        }
    }
}

/// The analysis sees the job's own context: its progress goes to the job's progress, and it
/// stops at the next simulation once the job is cancelled.
impl Observer for RunContext<'_> {
    fn progress(&self, fraction: f64, _stage: &str) {
        RunContext::progress(self, fraction)
    }

    fn cancelled(&self) -> bool {
        RunContext::cancelled(self)
    }
}

fn to_lab(e: GapError) -> LabError {
    match e {
        GapError::Invalid { field, message } => LabError::Invalid { field, message },
        GapError::Cancelled
        | GapError::Simulation {
            source: LabError::Cancelled,
            ..
        } => LabError::Cancelled,
        other => LabError::Other(other.to_string()),
    }
}

impl Kind for GapKind {
    type Spec = GapJob;

    fn name(&self) -> &str {
        "gap"
    }

    fn parse(&self, spec: &Value) -> Result<GapJob, LabError> {
        GapJob::parse(spec).map_err(to_lab)
    }

    /// The largest simulation the analysis runs, i.e. the largest of its templates with each
    /// measurement's conditions written in (the analysis runs them one after the other).
    /// Templates no measurement uses are counted too: they cost nothing to check, and a model
    /// file's template is what a later analysis will run.
    fn budget(&self, job: &GapJob) -> Result<Budget, LabError> {
        let model = &job.model;
        let template = |name: &str| -> Option<Value> {
            let mut t = model.templates.get(name)?.clone();
            let o = t.as_object_mut()?;
            o.insert("experiment".into(), Value::String(name.to_string()));
            o.remove("replicates");
            Some(t)
        };
        // A template whose parse fails adds nothing: the run parses it the same way and fails
        // before it builds anything, and the analysis reports that failure with its own field
        // names.
        let of = |spec: &Value, prefix: &str| -> Budget {
            lab::spec_budget(spec)
                .map(|b| b.prefixed(prefix))
                .unwrap_or_else(|_| Budget::none())
        };
        let mut total = Budget::none();
        for name in model.templates.keys() {
            if let Some(t) = template(name) {
                total = total.max(of(&t, &format!("model.templates.{name}.")));
            }
        }
        for m in &job.data.measurements {
            let Some(mut t) = template(&m.experiment) else {
                continue;
            };
            for (k, v) in &m.conditions {
                if model.covariates.contains(k) {
                    continue;
                }
                if spec_path::set(&mut t, k, v.clone(), k).is_err() {
                    continue;
                }
            }
            total = total.max(of(&t, &format!("model.templates.{}.", m.experiment)));
        }
        Ok(total)
    }

    /// Run the analysis with the job's progress and cancellation. The report's `plot` field
    /// carries what [`GapKind::plot`] needs to draw the SVG from the stored result alone.
    fn run(&self, job: &GapJob, ctx: &RunContext) -> Result<Value, LabError> {
        let report = match &self.simulator {
            Simulation::Lab(cache) => job.run(&job.lab_simulator(cache.clone()), ctx),
            Simulation::Given(sim) => job.run(sim.as_ref(), ctx),
        }
        .map_err(to_lab)?;
        serde_json::to_value(&report)
            .map_err(|e| LabError::Other(format!("serialising the report: {e}")))
    }

    fn plot(&self, result: &Value) -> Option<String> {
        svg::report_svg_from_json(result)
    }

    /// After an analysis that named a cause: store the baseline (unless the spec names a stored
    /// baseline set) and the extended model as parameter sets, the extension's `parent_id` = the
    /// baseline's id (lineage baseline → extended), and add their ids to the result as
    /// `parameter_sets = {baseline_id, extended_id}`. Reports without a cause are returned
    /// unchanged. A failing store write is reported in the result (`parameter_sets.error`)
    /// rather than failing a finished analysis.
    async fn on_success(
        &self,
        tx: &mut Completion,
        _job: &JobRow,
        spec: &GapJob,
        mut result: Value,
    ) -> Result<Value, StoreError> {
        let Some(ext) = result
            .get("extended_model")
            .filter(|v| !v.is_null())
            .cloned()
        else {
            return Ok(result);
        };
        result["parameter_sets"] = store_lineage(tx, spec, &result, ext).await?;
        Ok(result)
    }
}

/// The baseline (found or stored) and the extended set `ext`, as `{baseline_id, extended_id}`,
/// written in the job's completion transaction.
async fn store_lineage(
    tx: &mut Completion,
    spec: &GapJob,
    result: &Value,
    ext: Value,
) -> Result<Value, StoreError> {
    let stored_baseline = match spec.baseline_parameter_set_id {
        Some(id) if tx.parameter_set_exists(id).await? => Some(id),
        _ => None,
    };
    let baseline_id = match stored_baseline {
        Some(id) => id,
        None => {
            let model = serde_json::to_value(&spec.model).unwrap_or(Value::Null);
            let name = model["name"]
                .as_str()
                .filter(|s| !s.is_empty())
                .unwrap_or("gap baseline")
                .to_string();
            let parent = tx.latest_parameter_set_id(&name).await?;
            tx.insert_parameter_set(&NewParameterSet {
                name,
                parent_id: parent,
                source: "gap".into(),
                campaign_id: None,
                params: model,
                note: Some("baseline of a gap analysis".into()),
            })
            .await?
        }
    };
    let name = ext["name"].as_str().unwrap_or("gap extended").to_string();
    let partial = result["cause"]["complete"].as_bool() == Some(false);
    let note = result["cause"]["explanation"].as_str().map(|e| {
        if partial {
            format!("partial explanation, a significant misfit remains: {e}")
        } else {
            e.to_string()
        }
    });
    let extended_id = tx
        .insert_parameter_set(&NewParameterSet {
            name,
            parent_id: Some(baseline_id),
            source: "gap".into(),
            campaign_id: None,
            params: ext,
            note,
        })
        .await?;
    Ok(json!({"baseline_id": baseline_id, "extended_id": extended_id}))
}
