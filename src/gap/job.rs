//! A gap analysis as one job: the spec the server's `gap` job kind carries, parsed and checked
//! once into a [`GapJob`], and the analysis run on it. gap knows no store and no server: the
//! kind (`jobs::kinds::gap`) turns errors into the server's, draws the plot and keeps the
//! extended parameter set after a success.
//!
//! Spec:
//! ```json
//! {"model": {…model file as JSON…} | "…model file as TOML text…",
//!  "measurements": {"measurements": […]} | "…TOML or JSON text…",
//!  "baseline_parameter_set_id": 12}
//! ```
//! `baseline_parameter_set_id` (optional) names the stored set the model's parameters came from
//! (e.g. a campaign's calibrated set).

use serde_json::Value;

use super::mechanism::Registry;
use super::observer::Observer;
use super::{
    GapError, LabSimulator, MeasurementsFile, Model, Report, SimCache, Simulator, analyze,
};

const FIELDS: [&str; 3] = ["model", "measurements", "baseline_parameter_set_id"];

/// A checked gap spec: the model, the measurements and the mechanisms they admit, ready to run.
#[derive(Debug, Clone)]
pub struct GapJob {
    pub model: Model,
    pub data: MeasurementsFile,
    /// The candidate mechanisms of `model` on `data` ([`Registry::for_model`]).
    pub registry: Registry,
    /// The stored parameter set the model's parameters came from, if the spec names one.
    pub baseline_parameter_set_id: Option<i64>,
}

fn text_or_json(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// `e` with its field named from the spec's top (`model.templates.repose`).
fn under(prefix: &str, e: GapError) -> GapError {
    match e {
        GapError::Invalid { field, message } => GapError::Invalid {
            field: format!("{prefix}{field}"),
            message,
        },
        other => other,
    }
}

impl GapJob {
    /// Parse and check the spec's model and measurements (no simulation runs). Fields are named
    /// from the spec's top: `model.…`, `measurements.…`.
    pub fn parse(spec: &Value) -> Result<GapJob, GapError> {
        let obj = spec.as_object().ok_or_else(|| {
            GapError::invalid("spec", "must be an object with model and measurements")
        })?;
        for k in obj.keys() {
            if !FIELDS.contains(&k.as_str()) {
                return Err(GapError::invalid(
                    k.clone(),
                    format!("unknown field; allowed: {}", FIELDS.join(", ")),
                ));
            }
        }
        let model = obj.get("model").ok_or_else(|| {
            GapError::invalid("model", "required: the model file (object or TOML text)")
        })?;
        let data = obj.get("measurements").ok_or_else(|| {
            GapError::invalid(
                "measurements",
                "required: the measurements file (object or text)",
            )
        })?;
        let baseline_parameter_set_id = match obj.get("baseline_parameter_set_id") {
            None => None,
            Some(id) => Some(id.as_i64().filter(|i| *i >= 1).ok_or_else(|| {
                GapError::invalid(
                    "baseline_parameter_set_id",
                    "must be a positive integer (a stored parameter set id)",
                )
            })?),
        };
        let model = Model::parse(&text_or_json(model)).map_err(|e| under("model.", e))?;
        let data =
            MeasurementsFile::parse(&text_or_json(data)).map_err(|e| under("measurements.", e))?;
        model.check_against(&data).map_err(|e| under("model.", e))?;
        let registry =
            Registry::for_model(&model, &data.measurements).map_err(|e| under("model.", e))?;
        Ok(GapJob {
            model,
            data,
            registry,
            baseline_parameter_set_id,
        })
    }

    /// The lab simulator of this job's model, keeping its simulations in `cache` when given (the
    /// server's `server.sim_cache_dir`): a rerun of an analysis with other options, or after a
    /// crash, simulates only the cases no earlier job finished.
    pub fn lab_simulator(&self, cache: Option<SimCache>) -> LabSimulator {
        let lab = LabSimulator::new(&self.model, &self.registry);
        match cache {
            Some(c) => lab.with_cache(c),
            None => lab,
        }
    }

    /// Run the analysis on `sim`, reporting to and stopped by `observer`.
    pub fn run(&self, sim: &dyn Simulator, observer: &dyn Observer) -> Result<Report, GapError> {
        analyze(&self.model, &self.data, sim, observer)
    }
}
