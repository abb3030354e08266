//! Engine errors.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum DemError {
    /// Invalid scene input, detected before the run starts. `field` is a dotted path.
    #[error("invalid input: {field}: {message}")]
    Invalid { field: String, message: String },
    /// The integration blew up: a non-finite value or a particle faster than the speed bound.
    #[error("simulation diverged at particle {particle}, t = {time_s:.6e} s (step {step}): {reason}")]
    Diverged { particle: usize, time_s: f64, step: u64, reason: String },
}
