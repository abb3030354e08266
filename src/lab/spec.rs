//! Dispatch from a spec object (`experiment = "..."`) to the experiment that runs it, and the
//! typed [`Experiment`]: a spec read once into its experiment's checked config.
//!
//! The job layer can parse once and keep the typed value ([`Experiment::parse`], then
//! [`Experiment::budget`], [`Experiment::check`], [`run`]); the JSON entry points
//! ([`validate_spec`], [`crate::lab::spec_budget`], [`run_experiment`]) parse once per call and
//! take the same path.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::budget::Budget;
use super::mixture::MixtureConfig;
use super::repose::ReposeConfig;
use super::scene::SceneConfig;
use super::tensile::TensileConfig;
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

/// A spec read once into its experiment's checked config (nothing built yet).
#[derive(Debug, Clone)]
pub enum Experiment {
    Scene(Box<SceneConfig>),
    Repose(Box<ReposeConfig>),
    Tensile(Box<TensileConfig>),
    MixtureRepose(Box<MixtureConfig>),
}

impl Experiment {
    /// Read and check a spec: every field typed, every range checked, the input hashed. Builds
    /// nothing, so it is safe before the budget is known.
    pub fn parse(spec: &Value) -> Result<Experiment, LabError> {
        Ok(match ExperimentKind::of_spec(spec)? {
            ExperimentKind::Scene => Experiment::Scene(Box::new(SceneConfig::from_spec(spec)?)),
            ExperimentKind::Repose => Experiment::Repose(Box::new(ReposeConfig::from_spec(spec)?)),
            ExperimentKind::Tensile => {
                Experiment::Tensile(Box::new(TensileConfig::from_spec(spec)?))
            }
            ExperimentKind::MixtureRepose => {
                Experiment::MixtureRepose(Box::new(MixtureConfig::from_spec(spec)?))
            }
        })
    }

    pub fn kind(&self) -> ExperimentKind {
        match self {
            Experiment::Scene(_) => ExperimentKind::Scene,
            Experiment::Repose(_) => ExperimentKind::Repose,
            Experiment::Tensile(_) => ExperimentKind::Tensile,
            Experiment::MixtureRepose(_) => ExperimentKind::MixtureRepose,
        }
    }

    /// What one job of this spec costs, as the experiment states it ([`crate::lab::budget`]).
    pub fn budget(&self) -> Budget {
        match self {
            Experiment::Scene(c) => c.budget(),
            Experiment::Repose(c) => c.budget(),
            Experiment::Tensile(c) => c.budget(),
            Experiment::MixtureRepose(c) => c.budget(),
        }
    }

    /// The checks that need the model built: a scene's overlaps, missing material pairs and
    /// probe indices (the scene is built and dropped). Every other experiment is fully checked by
    /// [`Experiment::parse`]. Call it after the budget has been accepted: building is where the
    /// memory goes.
    pub fn check(&self) -> Result<(), LabError> {
        match self {
            Experiment::Scene(c) => c.build(1).map(|_| ()),
            _ => Ok(()),
        }
    }

    /// SHA-256 of the spec as given (the result's `input_hash`).
    pub fn input_hash(&self) -> &str {
        match self {
            Experiment::Scene(c) => &c.input_hash,
            Experiment::Repose(c) => &c.input_hash,
            Experiment::Tensile(c) => &c.input_hash,
            Experiment::MixtureRepose(c) => &c.input_hash,
        }
    }
}

/// Run a parsed experiment and return its result JSON (the object `demcal run` prints).
pub fn run(experiment: &Experiment, ctx: &RunContext) -> Result<Value, LabError> {
    match experiment {
        Experiment::Scene(c) => super::scene::run_config(c, ctx),
        Experiment::Repose(c) => super::repose::run_config(c, ctx),
        Experiment::Tensile(c) => super::tensile::run_config(c, ctx),
        Experiment::MixtureRepose(c) => super::mixture::run_config(c, ctx),
    }
}

/// Check a spec completely without running it (the server's 422 path): [`Experiment::parse`]
/// and [`Experiment::check`].
pub fn validate_spec(spec: &Value) -> Result<ExperimentKind, LabError> {
    let experiment = Experiment::parse(spec)?;
    experiment.check()?;
    Ok(experiment.kind())
}

/// Parse a spec once and run it.
pub fn run_experiment(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    run(&Experiment::parse(spec)?, ctx)
}

/// The SVG plot that belongs to a result (pile profile, force–displacement curve, …), if any.
pub fn plot_svg(kind: ExperimentKind, result: &Value) -> Option<String> {
    match kind {
        ExperimentKind::Scene => super::scene::plot_svg(result),
        ExperimentKind::Tensile => super::tensile::plot_svg(result),
        ExperimentKind::Repose | ExperimentKind::MixtureRepose => super::repose::plot_svg(result),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every table with an `experiment` key in every `configs/*.toml` (run specs, campaign and
    /// gap templates, target files).
    fn specs_in(v: &Value, path: &str, out: &mut Vec<(String, Value)>) {
        match v {
            Value::Object(m) => {
                // Target and measurement records name their experiment beside `config` or
                // `conditions`; they are not specs.
                let record = m.contains_key("config") || m.contains_key("conditions");
                if m.get("experiment").is_some_and(Value::is_string) && !record {
                    out.push((path.to_string(), v.clone()));
                    return;
                }
                for (k, x) in m {
                    specs_in(x, &format!("{path}.{k}"), out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    specs_in(x, &format!("{path}[{i}]"), out);
                }
            }
            _ => {}
        }
    }

    #[test]
    fn every_config_spec_parses() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut seen = 0;
        let mut failures = Vec::new();
        for entry in std::fs::read_dir(&dir).expect("configs/") {
            let path = entry.expect("entry").path();
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("readable");
            let value: Value = toml::from_str(&text).expect("TOML");
            let mut specs = Vec::new();
            specs_in(&value, "", &mut specs);
            for (at, spec) in specs {
                seen += 1;
                if let Err(e) = Experiment::parse(&spec) {
                    failures.push(format!("{}{at}: {e}", path.display()));
                }
            }
        }
        assert!(seen > 20, "{seen} specs");
        assert!(failures.is_empty(), "{}", failures.join("\n"));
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
