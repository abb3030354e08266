//! The virtual experiments of [`crate::lab`] as job kinds, one per [`ExperimentKind`]
//! (`scene`, `repose`, `tensile`, `mixture_repose`): the spec is the object `demcal run` reads,
//! its `experiment` field naming the kind. The kind's spec is the experiment's checked config
//! ([`Experiment`]): read once at submission and once in the worker, and every hook after that
//! takes the typed value.

use serde_json::Value;

use super::Kind;
use crate::lab::{self, Budget, Experiment, ExperimentKind, LabError, RunContext};

/// One lab experiment as a job kind.
#[derive(Debug, Clone, Copy)]
pub struct LabKind(pub ExperimentKind);

impl Kind for LabKind {
    type Spec = Experiment;

    fn name(&self) -> &str {
        self.0.as_str()
    }

    fn experiment_field(&self) -> bool {
        true
    }

    /// The `experiment` field is checked against this kind first (a cheap, clear error), then
    /// the whole spec is read into its config ([`Experiment::parse`], which builds nothing).
    fn parse(&self, spec: &Value) -> Result<Experiment, LabError> {
        let named = ExperimentKind::of_spec(spec)?;
        if named != self.0 {
            return Err(LabError::invalid(
                "experiment",
                format!(
                    "is {:?} but this is a {:?} job",
                    named.as_str(),
                    self.0.as_str()
                ),
            ));
        }
        Experiment::parse(spec)
    }

    fn budget(&self, experiment: &Experiment) -> Result<Budget, LabError> {
        Ok(experiment.budget())
    }

    fn validate(&self, experiment: &Experiment) -> Result<(), LabError> {
        experiment.check()
    }

    fn run(&self, experiment: &Experiment, ctx: &RunContext) -> Result<Value, LabError> {
        lab::run(experiment, ctx)
    }

    fn plot(&self, result: &Value) -> Option<String> {
        lab::plot_svg(self.0, result)
    }
}
