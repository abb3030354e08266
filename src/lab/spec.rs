//! Dispatch from a spec object (`experiment = "..."`) to the experiment that runs it.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{LabError, RunContext};

/// The experiments `demcal run` and the job server know.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    Scene,
    Repose,
    Tensile,
    MixtureRepose,
}

impl ExperimentKind {
    pub const ALL: [ExperimentKind; 4] = [
        ExperimentKind::Scene,
        ExperimentKind::Repose,
        ExperimentKind::Tensile,
        ExperimentKind::MixtureRepose,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ExperimentKind::Scene => "scene",
            ExperimentKind::Repose => "repose",
            ExperimentKind::Tensile => "tensile",
            ExperimentKind::MixtureRepose => "mixture_repose",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == name)
    }

    /// The kind named by a spec's `experiment` field (default `scene`).
    pub fn of_spec(spec: &Value) -> Result<Self, LabError> {
        match spec.get("experiment") {
            None => Ok(ExperimentKind::Scene),
            Some(Value::String(s)) => Self::parse(s).ok_or_else(|| {
                LabError::invalid("experiment", format!("unknown experiment {s:?}; expected one of scene, repose, tensile, mixture_repose"))
            }),
            Some(_) => Err(LabError::invalid("experiment", "must be a string")),
        }
    }
}

/// Check a spec completely without running it (the server's 422 path).
pub fn validate_spec(spec: &Value) -> Result<ExperimentKind, LabError> {
    let kind = ExperimentKind::of_spec(spec)?;
    match kind {
        ExperimentKind::Scene => super::scene::validate(spec).map(|_| kind),
        ExperimentKind::Tensile => super::tensile::validate(spec).map(|_| kind),
        ExperimentKind::Repose => super::repose::validate(spec).map(|_| kind),
        ExperimentKind::MixtureRepose => super::mixture::validate(spec).map(|_| kind),
    }
}

/// Run a spec and return its result JSON (the object `demcal run` prints).
pub fn run_experiment(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    match ExperimentKind::of_spec(spec)? {
        ExperimentKind::Scene => super::scene::run(spec, ctx),
        ExperimentKind::Tensile => super::tensile::run(spec, ctx),
        ExperimentKind::Repose => super::repose::run(spec, ctx),
        ExperimentKind::MixtureRepose => super::mixture::run(spec, ctx),
    }
}

/// The SVG plot that belongs to a result (pile profile, force–displacement curve, …), if any.
pub fn plot_svg(kind: ExperimentKind, result: &Value) -> Option<String> {
    match kind {
        ExperimentKind::Scene => super::scene::plot_svg(result),
        ExperimentKind::Tensile => super::tensile::plot_svg(result),
        ExperimentKind::Repose => super::repose::plot_svg(result),
        ExperimentKind::MixtureRepose => super::mixture::plot_svg(result),
    }
}

/// Why a spec file could not be read ([`read_spec_file`]).
#[derive(Debug, thiserror::Error)]
pub enum SpecFileError {
    #[error("reading {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("parsing {path} as JSON: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    #[error("parsing {path} as TOML: {source}")]
    Toml {
        path: String,
        source: toml::de::Error,
    },
    #[error("{path}: expected a .toml or .json file")]
    Extension { path: String },
}

/// Read a spec file (`.toml` or `.json`, by extension) as the JSON value every experiment takes;
/// TOML is converted, so both spell the same spec.
pub fn read_spec_file(path: &std::path::Path) -> Result<Value, SpecFileError> {
    let name = || path.display().to_string();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let text = std::fs::read_to_string(path).map_err(|source| SpecFileError::Io {
        path: name(),
        source,
    })?;
    match ext.as_deref() {
        Some("json") => {
            return serde_json::from_str(&text).map_err(|source| SpecFileError::Json {
                path: name(),
                source,
            });
        }
        Some("toml") => {}
        _ => return Err(SpecFileError::Extension { path: name() }),
    }
    let t: toml::Value = toml::from_str(&text).map_err(|source| SpecFileError::Toml {
        path: name(),
        source,
    })?;
    serde_json::to_value(t).map_err(|source| SpecFileError::Json {
        path: name(),
        source,
    })
}
