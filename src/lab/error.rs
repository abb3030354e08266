//! Errors of the virtual experiments.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum LabError {
    /// The spec is invalid; nothing ran. `field` is a dotted path such as `materials.soil.poisson`
    /// or `interactions[2].restitution`.
    #[error("invalid input: {field}: {message}")]
    Invalid { field: String, message: String },
    /// The simulation itself failed (diverged, NaN, …); the engine error names particle and time.
    #[error(transparent)]
    Engine(#[from] crate::dem::DemError),
    #[error("cancelled")]
    Cancelled,
    /// The run finished but no cone formed (`super::heap`): a failed measurement, never an angle.
    #[error(
        "no heap formed (seed {seed}): {causes}; this run is a failed measurement, not an angle"
    )]
    NoHeap { seed: u64, causes: String },
    #[error("{0}")]
    Other(String),
}

impl LabError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        LabError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
