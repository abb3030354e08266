//! The virtual experiments of [`crate::lab`] as job kinds, one per [`ExperimentKind`]
//! (`scene`, `repose`, `tensile`, `mixture_repose`): the spec is the object `demcal run` reads,
//! its `experiment` field naming the kind.

use serde_json::Value;

use super::Kind;
use crate::lab::{self, Budget, ExperimentKind, LabError, RunContext};

/// One lab experiment as a job kind.
#[derive(Debug, Clone, Copy)]
pub struct LabKind(pub ExperimentKind);

/// A lab spec as the kind's hooks take it: the experiment it names and the spec itself, which
/// the experiment parses into its own config.
#[derive(Debug, Clone)]
pub struct LabSpec {
    pub experiment: ExperimentKind,
    pub spec: Value,
}

impl Kind for LabKind {
    type Spec = LabSpec;

    fn name(&self) -> &str {
        self.0.as_str()
    }

    fn experiment_field(&self) -> bool {
        true
    }

    fn parse(&self, spec: &Value) -> Result<LabSpec, LabError> {
        let experiment = ExperimentKind::of_spec(spec)?;
        if experiment != self.0 {
            return Err(LabError::invalid(
                "experiment",
                format!(
                    "is {:?} but this is a {:?} job",
                    experiment.as_str(),
                    self.0.as_str()
                ),
            ));
        }
        Ok(LabSpec {
            experiment,
            spec: spec.clone(),
        })
    }

    fn budget(&self, spec: &LabSpec) -> Result<Budget, LabError> {
        lab::spec_budget(&spec.spec)
    }

    fn validate(&self, spec: &LabSpec) -> Result<(), LabError> {
        lab::validate_spec(&spec.spec).map(|_| ())
    }

    fn run(&self, spec: &LabSpec, ctx: &RunContext) -> Result<Value, LabError> {
        lab::run_experiment(&spec.spec, ctx)
    }

    fn plot(&self, result: &Value) -> Option<String> {
        lab::plot_svg(self.0, result)
    }
}
