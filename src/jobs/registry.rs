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
use crate::lab::{self, ExperimentKind, LabError, RunContext};

pub type ValidateFn = dyn Fn(&Value) -> Result<(), LabError> + Send + Sync;
pub type RunFn = dyn Fn(&Value, &RunContext) -> Result<Value, LabError> + Send + Sync;
pub type PlotFn = dyn Fn(&Value) -> Option<String> + Send + Sync;

/// One job kind: its name (the `kind` of `POST /jobs`) and its three functions.
#[derive(Clone)]
pub struct JobKind {
    pub name: String,
    pub validate: Arc<ValidateFn>,
    pub run: Arc<RunFn>,
    pub plot: Arc<PlotFn>,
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
            experiment_field: false,
        }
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
        r.register(JobKind::new(
            "gap",
            crate::gap::job::validate_job,
            move |spec, ctx| crate::gap::job::run_job_cached(spec, ctx, cache.clone()),
            crate::gap::job::plot_job,
        ));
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
