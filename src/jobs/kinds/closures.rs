//! A job kind made of closures over the JSON spec, for kinds too small for a type of their own
//! (the server's tests add a `sleep` and a `surface` kind this way).

use std::sync::Arc;

use serde_json::Value;

use super::Kind;
use crate::lab::{Budget, LabError, RunContext};

type ValidateFn = dyn Fn(&Value) -> Result<(), LabError> + Send + Sync;
type BudgetFn = dyn Fn(&Value) -> Result<Budget, LabError> + Send + Sync;
type RunFn = dyn Fn(&Value, &RunContext) -> Result<Value, LabError> + Send + Sync;
type PlotFn = dyn Fn(&Value) -> Option<String> + Send + Sync;

/// A kind whose spec stays JSON: `validate`, `run` and `plot` (and optionally `budget`) are
/// closures. It stores nothing after a success.
#[derive(Clone)]
pub struct FnKind {
    name: String,
    validate: Arc<ValidateFn>,
    run: Arc<RunFn>,
    plot: Arc<PlotFn>,
    budget: Arc<BudgetFn>,
    experiment_field: bool,
}

impl FnKind {
    pub fn new(
        name: impl Into<String>,
        validate: impl Fn(&Value) -> Result<(), LabError> + Send + Sync + 'static,
        run: impl Fn(&Value, &RunContext) -> Result<Value, LabError> + Send + Sync + 'static,
        plot: impl Fn(&Value) -> Option<String> + Send + Sync + 'static,
    ) -> Self {
        FnKind {
            name: name.into(),
            validate: Arc::new(validate),
            run: Arc::new(run),
            plot: Arc::new(plot),
            budget: Arc::new(|_| Ok(Budget::none())),
            experiment_field: false,
        }
    }

    /// This kind with its budget (see [`Kind::budget`]; the default is [`Budget::none`]).
    pub fn with_budget(
        mut self,
        budget: impl Fn(&Value) -> Result<Budget, LabError> + Send + Sync + 'static,
    ) -> Self {
        self.budget = Arc::new(budget);
        self
    }

    /// This kind with specs that name it in their `experiment` field (see
    /// [`Kind::experiment_field`]), as the lab kinds do.
    pub fn with_experiment_field(mut self) -> Self {
        self.experiment_field = true;
        self
    }
}

impl Kind for FnKind {
    type Spec = Value;

    fn name(&self) -> &str {
        &self.name
    }

    fn experiment_field(&self) -> bool {
        self.experiment_field
    }

    fn parse(&self, spec: &Value) -> Result<Value, LabError> {
        Ok(spec.clone())
    }

    fn budget(&self, spec: &Value) -> Result<Budget, LabError> {
        (self.budget)(spec)
    }

    fn validate(&self, spec: &Value) -> Result<(), LabError> {
        (self.validate)(spec)
    }

    fn run(&self, spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
        (self.run)(spec, ctx)
    }

    fn plot(&self, result: &Value) -> Option<String> {
        (self.plot)(result)
    }
}
