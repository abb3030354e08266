//! `experiment = "scene"`: a generic scene file (materials, interactions, particles, generators,
//! walls, probes) run for a fixed duration. The format is documented in the README.

use serde_json::Value;

use super::{LabError, RunContext};

pub fn validate(_spec: &Value) -> Result<(), LabError> {
    Err(LabError::Other("scene runner not built yet".into()))
}

pub fn run(_spec: &Value, _ctx: &RunContext) -> Result<Value, LabError> {
    Err(LabError::Other("scene runner not built yet".into()))
}

pub fn plot_svg(_result: &Value) -> Option<String> {
    None
}
