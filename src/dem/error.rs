//! Engine errors.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DemError {
    /// Invalid scene input, detected before the run starts. `field` is a dotted path.
    #[error("invalid input: {field}: {message}")]
    Invalid { field: String, message: String },
    /// The integration blew up: a non-finite value or a particle faster than the speed bound.
    /// `particle` is the particle id (insertion order).
    #[error(
        "simulation diverged at particle {particle}, t = {time_s:.6e} s (step {step}): {reason}"
    )]
    Diverged {
        particle: usize,
        time_s: f64,
        step: u64,
        reason: String,
    },
}

impl DemError {
    pub fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        DemError::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }
}
