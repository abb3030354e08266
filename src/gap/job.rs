//! The `gap` job kind of the server (`POST /api/v1/jobs` with `kind = "gap"`): the spec carries
//! the model and the measurements, the result JSON is the report (the same document `demcal gap
//! --out` writes), `plot.svg` is the report plot, and when a cause is named the baseline and the
//! extended parameter set are stored with lineage baseline → extended ([`store_parameter_sets`]).
//!
//! Spec:
//! ```json
//! {"model": {…model file as JSON…} | "…model file as TOML text…",
//!  "measurements": {"measurements": […]} | "…TOML or JSON text…",
//!  "baseline_parameter_set_id": 12}
//! ```
//! `baseline_parameter_set_id` (optional) names the stored set the model's parameters came from
//! (e.g. a campaign's calibrated set); without it the baseline model itself is stored first as
//! the parent of the extension.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde_json::{Value, json};

use super::mechanism::Registry;
use super::{GapError, LabSimulator, MeasurementsFile, Model, SimCache, Simulator, analyze, svg};
use crate::lab::{LabError, RunContext};
use crate::store::{NewParameterSet, Store};

const FIELDS: [&str; 3] = ["model", "measurements", "baseline_parameter_set_id"];

fn to_lab(e: GapError, prefix: &str) -> LabError {
    match e {
        GapError::Invalid { field, message } => {
            LabError::invalid(format!("{prefix}{field}"), message)
        }
        GapError::Cancelled => LabError::Cancelled,
        GapError::Simulation {
            source: LabError::Cancelled,
            ..
        } => LabError::Cancelled,
        other => LabError::Other(other.to_string()),
    }
}

fn text_or_json(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Parse and check the spec's model and measurements (no simulation runs).
pub fn parse_spec(spec: &Value) -> Result<(Model, MeasurementsFile), LabError> {
    let obj = spec.as_object().ok_or_else(|| {
        LabError::invalid("spec", "must be an object with model and measurements")
    })?;
    for k in obj.keys() {
        if !FIELDS.contains(&k.as_str()) {
            return Err(LabError::invalid(
                k.clone(),
                format!("unknown field; allowed: {}", FIELDS.join(", ")),
            ));
        }
    }
    let model = obj.get("model").ok_or_else(|| {
        LabError::invalid("model", "required: the model file (object or TOML text)")
    })?;
    let data = obj.get("measurements").ok_or_else(|| {
        LabError::invalid(
            "measurements",
            "required: the measurements file (object or text)",
        )
    })?;
    if let Some(id) = obj.get("baseline_parameter_set_id")
        && id.as_i64().is_none_or(|i| i < 1)
    {
        return Err(LabError::invalid(
            "baseline_parameter_set_id",
            "must be a positive integer (a stored parameter set id)",
        ));
    }
    let model = Model::parse(&text_or_json(model)).map_err(|e| to_lab(e, "model."))?;
    let data =
        MeasurementsFile::parse(&text_or_json(data)).map_err(|e| to_lab(e, "measurements."))?;
    model
        .check_against(&data)
        .map_err(|e| to_lab(e, "model."))?;
    Registry::for_model(&model, &data.measurements).map_err(|e| to_lab(e, "model."))?;
    Ok((model, data))
}

pub fn validate_job(spec: &Value) -> Result<(), LabError> {
    parse_spec(spec).map(|_| ())
}

/// Run the analysis with the job's progress and cancellation. The report's `plot` field carries
/// what [`plot_job`] needs to draw the SVG from the stored result alone.
pub fn run_job(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    run_job_with(spec, ctx, None)
}

/// [`run_job`] with its lab simulations kept in `cache` when given (the server's
/// `server.sim_cache_dir`): a rerun of an analysis with other options, or after a crash,
/// simulates only the cases no earlier job finished.
pub fn run_job_cached(
    spec: &Value,
    ctx: &RunContext,
    cache: Option<SimCache>,
) -> Result<Value, LabError> {
    let (model, data) = parse_spec(spec)?;
    let registry =
        Registry::for_model(&model, &data.measurements).map_err(|e| to_lab(e, "model."))?;
    let mut lab = LabSimulator::new(&model, &registry);
    if let Some(c) = cache {
        lab = lab.with_cache(c);
    }
    run_job_with(spec, ctx, Some(&lab))
}

/// [`run_job`] on a given simulator instead of the lab (`None`): the server's tests use a
/// closed-form stand-in to exercise the job, its stored lineage and its report page in seconds.
pub fn run_job_with(
    spec: &Value,
    ctx: &RunContext,
    simulator: Option<&dyn Simulator>,
) -> Result<Value, LabError> {
    let (model, data) = parse_spec(spec)?;
    let registry =
        Registry::for_model(&model, &data.measurements).map_err(|e| to_lab(e, "model."))?;
    let lab;
    let sim: &dyn Simulator = match simulator {
        Some(s) => s,
        None => {
            lab = LabSimulator::new(&model, &registry);
            &lab
        }
    };
    // The analysis polls an AtomicBool; mirror the job's cancellation into it while it runs.
    let cancel = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    let progress = |f: f64, _stage: &str| ctx.progress(f);
    let report = std::thread::scope(|s| {
        s.spawn(|| {
            while !done.load(Ordering::Relaxed) {
                if ctx.cancelled() {
                    cancel.store(true, Ordering::Relaxed);
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        let r = analyze(&model, &data, sim, Some(&progress), Some(&cancel));
        done.store(true, Ordering::Relaxed);
        r
    })
    .map_err(|e| to_lab(e, ""))?;
    serde_json::to_value(&report)
        .map_err(|e| LabError::Other(format!("serialising the report: {e}")))
}

pub fn plot_job(result: &Value) -> Option<String> {
    svg::report_svg_from_json(result)
}

/// After a `gap` job succeeded with a named cause: store the baseline (unless the spec names a
/// stored baseline set) and the extended model as parameter sets, the extension's `parent_id`
/// = the baseline's id (lineage baseline → extended), and add their ids to the result as
/// `parameter_sets = {baseline_id, extended_id}`. Other kinds and reports without a cause are
/// returned unchanged. A failing store write is reported in the result (`parameter_sets.error`)
/// rather than failing a finished analysis.
pub async fn store_parameter_sets(
    store: &Store,
    kind: &str,
    spec: &Value,
    mut result: Value,
) -> Value {
    if kind != "gap" {
        return result;
    }
    let Some(ext) = result
        .get("extended_model")
        .filter(|v| !v.is_null())
        .cloned()
    else {
        return result;
    };
    let outcome = async {
        let baseline_id = match spec
            .get("baseline_parameter_set_id")
            .and_then(Value::as_i64)
        {
            Some(id) => store.parameter_set(id).await?.map(|s| s.id),
            None => None,
        };
        let baseline_id = match baseline_id {
            Some(id) => id,
            None => {
                let model: Value = Model::parse(&text_or_json(&spec["model"]))
                    .ok()
                    .and_then(|m| serde_json::to_value(m).ok())
                    .unwrap_or(Value::Null);
                let name = model["name"]
                    .as_str()
                    .filter(|s| !s.is_empty())
                    .unwrap_or("gap baseline")
                    .to_string();
                let parent = store.latest_parameter_set(&name).await?.map(|s| s.id);
                store
                    .insert_parameter_set(&NewParameterSet {
                        name,
                        parent_id: parent,
                        source: "gap".into(),
                        campaign_id: None,
                        params: model,
                        note: Some("baseline of a gap analysis".into()),
                    })
                    .await?
                    .id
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
        let extended = store
            .insert_parameter_set(&NewParameterSet {
                name,
                parent_id: Some(baseline_id),
                source: "gap".into(),
                campaign_id: None,
                params: ext,
                note,
            })
            .await?;
        Ok::<_, crate::store::StoreError>(
            json!({"baseline_id": baseline_id, "extended_id": extended.id}),
        )
    }
    .await;
    result["parameter_sets"] = match outcome {
        Ok(ids) => ids,
        Err(e) => json!({"error": e.to_string()}),
    };
    result
}
