//! Errors of the model-gap analysis. Input errors name the field by its dotted path and the
//! allowed range, and are raised before any simulation runs.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum GapError {
    /// The measurements file, model file, plan or an option is invalid; nothing ran.
    #[error("invalid input: {field}: {message}")]
    Invalid { field: String, message: String },
    /// One simulation of one measured condition failed.
    #[error("simulation of measurement {measurement} (seed {seed}) failed: {source}")]
    Simulation {
        measurement: String,
        seed: u64,
        #[source]
        source: crate::lab::LabError,
    },
    /// A simulation returned a result without a response the measurement needs.
    #[error("simulation of measurement {measurement} returned no finite `{response}`")]
    MissingResponse {
        measurement: String,
        response: String,
    },
    #[error("cancelled")]
    Cancelled,
}

impl GapError {
    /// A pour that formed no heap on its seed and on every replacement seed
    /// (`analysis.no_heap_retries`): the parameter point lies where the lab test cannot measure an
    /// angle. A search treats such a trial point as one that fits worse (docs/gap.md, step 5);
    /// anywhere else it stops the analysis.
    pub fn is_no_heap(&self) -> bool {
        matches!(
            self,
            GapError::Simulation {
                source: crate::lab::LabError::NoHeap { .. },
                ..
            }
        )
    }

    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        GapError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
