//! The job kinds the server can run: for each, how to validate a spec (the 422 path), how to run
//! it with a [`RunContext`], and how to draw its result.
//!
//! Adding a kind is one line in [`Registry::standard`], e.g. for the model-gap analysis:
//!
//! ```ignore
//! r.register(JobKind::new("gap", crate::gap::validate_job, crate::gap::run_job, crate::gap::plot_job));
//! ```
//!
//! with `validate_job(&Value) -> Result<(), LabError>` (report bad input as
//! `LabError::Invalid { field, message }`, `field` a dotted path inside the spec),
//! `run_job(&Value, &RunContext) -> Result<Value, LabError>` (call `ctx.progress` and honour
//! `ctx.cancelled()`; the result JSON carries `seed`, `input_hash`, `engine_version`; the queue
//! adds `engine_source`) and
//! `plot_job(&Value) -> Option<String>` (an SVG of the result, if any).

use std::collections::BTreeMap;
use std::sync::Arc;

use serde_json::Value;

use crate::gap::SimCache;
use crate::lab::{self, Budget, ExperimentKind, LabError, RunContext};

pub type ValidateFn = dyn Fn(&Value) -> Result<(), LabError> + Send + Sync;
/// What a spec will cost ([`Budget`]), computed before `validate` builds anything.
pub type BudgetFn = dyn Fn(&Value) -> Result<Budget, LabError> + Send + Sync;
pub type RunFn = dyn Fn(&Value, &RunContext) -> Result<Value, LabError> + Send + Sync;
pub type PlotFn = dyn Fn(&Value) -> Option<String> + Send + Sync;

/// One job kind: its name (the `kind` of `POST /jobs`) and its three functions.
#[derive(Clone)]
pub struct JobKind {
    pub name: String,
    pub validate: Arc<ValidateFn>,
    pub run: Arc<RunFn>,
    pub plot: Arc<PlotFn>,
    /// The kind's own statement of its size; the server checks it against `limits` before
    /// `validate` runs (kinds that simulate nothing keep the default [`Budget::none`]).
    pub budget: Arc<BudgetFn>,
    /// Whether specs of this kind carry an `experiment` field naming the kind (the lab kinds do).
    pub experiment_field: bool,
}

impl JobKind {
    pub fn new(
        name: impl Into<String>,
        validate: impl Fn(&Value) -> Result<(), LabError> + Send + Sync + 'static,
        run: impl Fn(&Value, &RunContext) -> Result<Value, LabError> + Send + Sync + 'static,
        plot: impl Fn(&Value) -> Option<String> + Send + Sync + 'static,
    ) -> Self {
        JobKind {
            name: name.into(),
            validate: Arc::new(validate),
            run: Arc::new(run),
            plot: Arc::new(plot),
            budget: Arc::new(|_| Ok(Budget::none())),
            experiment_field: false,
        }
    }

    /// This kind with its budget function (see [`JobKind::budget`]).
    pub fn with_budget(
        mut self,
        budget: impl Fn(&Value) -> Result<Budget, LabError> + Send + Sync + 'static,
    ) -> Self {
        self.budget = Arc::new(budget);
        self
    }

    /// A virtual experiment of [`crate::lab`], dispatched by the spec's `experiment` field.
    pub fn experiment(kind: ExperimentKind) -> Self {
        JobKind {
            experiment_field: true,
            ..JobKind::new(
                kind.as_str(),
                |spec| lab::validate_spec(spec).map(|_| ()),
                lab::run_experiment,
                move |result| lab::plot_svg(kind, result),
            )
            .with_budget(lab::spec_budget)
        }
    }
}

/// The kinds one server knows, by name.
#[derive(Clone, Default)]
pub struct Registry {
    kinds: BTreeMap<String, JobKind>,
}

impl Registry {
    pub fn empty() -> Self {
        Registry::default()
    }

    /// Every kind of this build: the lab experiments and `gap` (model-gap analysis, `src/gap/job.rs`).
    pub fn standard() -> Self {
        Registry::standard_cached(None)
    }

    /// [`Registry::standard`] with the `gap` kind's lab simulations kept in `cache`
    /// (`server.sim_cache_dir`; see [`crate::gap::sim_cache`]).
    pub fn standard_cached(cache: Option<SimCache>) -> Self {
        let mut r = Registry::empty();
        for kind in ExperimentKind::ALL {
            r.register(JobKind::experiment(kind));
        }
        r.register(
            JobKind::new(
                "gap",
                crate::gap::job::validate_job,
                move |spec, ctx| crate::gap::job::run_job_cached(spec, ctx, cache.clone()),
                crate::gap::job::plot_job,
            )
            .with_budget(gap_budget),
        );
        r
    }

    /// Add (or replace) a kind.
    pub fn register(&mut self, kind: JobKind) -> &mut Self {
        self.kinds.insert(kind.name.clone(), kind);
        self
    }

    pub fn with(mut self, kind: JobKind) -> Self {
        self.register(kind);
        self
    }

    pub fn get(&self, name: &str) -> Option<&JobKind> {
        self.kinds.get(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.kinds.keys().map(String::as_str)
    }
}

/// The budget of a `gap` job: the largest simulation it runs, i.e. the largest of its templates
/// with each measurement's conditions written in (the analysis runs them one after the other).
/// Templates a measurement does not use are counted too: they cost nothing to check and a
/// model file's template is what a later analysis will run.
pub fn gap_budget(spec: &Value) -> Result<Budget, LabError> {
    let (model, data) = crate::gap::job::parse_spec(spec)?;
    let template = |name: &str| -> Option<Value> {
        let mut t = model.templates.get(name)?.clone();
        let o = t.as_object_mut()?;
        o.insert("experiment".into(), Value::String(name.to_string()));
        o.remove("replicates");
        Some(t)
    };
    // A spec whose parse fails adds nothing: the run parses it the same way and fails before
    // it builds anything, and the analysis reports that failure with its own field names.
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
    for m in &data.measurements {
        let Some(mut t) = template(&m.experiment) else {
            continue;
        };
        for (k, v) in &m.conditions {
            if model.covariates.contains(k) {
                continue;
            }
            if crate::gap::spec_path::set(&mut t, k, v.clone(), k).is_err() {
                continue;
            }
        }
        total = total.max(of(&t, &format!("model.templates.{}.", m.experiment)));
    }
    Ok(total)
}
