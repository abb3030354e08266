//! The model file: experiment templates, the calibrated parameter set (the baseline) with the spec
//! paths each parameter is written to, the measurement noise, mechanism settings and analysis
//! options. TOML or JSON; the extended model the analysis reports has the same shape, so it can be
//! fed back as a model file (lineage: `parent` names the baseline).
//!
//! Invariants after [`Model::validate`]: every parameter value lies in `[lower, upper]`, grouped
//! parameters (`by = "layer"`) have a value for every group they are asked about (checked against
//! the measurements in [`Model::check_against`]), all spec paths parse, `seeds >= 1`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::measurements::MeasurementsFile;
use super::{GapError, spec_path};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    #[serde(default)]
    pub name: String,
    /// Name of the model this one was derived from (baseline → extended).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
    /// Simulation seeds per condition (simulation noise is estimated from their spread).
    #[serde(default = "default_seeds")]
    pub seeds: usize,
    /// First seed; seeds are `seed0, seed0 + 1, …` (common random numbers across parameter sets).
    #[serde(default = "default_seed0")]
    pub seed0: u64,
    /// Condition keys that describe the sample but are not written into the spec.
    #[serde(default = "default_covariates")]
    pub covariates: Vec<String>,
    /// Experiment name → spec template (conditions and parameters are written into a copy).
    #[serde(default)]
    pub templates: BTreeMap<String, Value>,
    #[serde(default)]
    pub parameters: BTreeMap<String, ParamDef>,
    /// Response name (or `curve`) → measurement sd of one replicate: a number (absolute) or a
    /// string `"2%"` (relative to the measured value). Used where replicates cannot give it.
    #[serde(default)]
    pub noise: BTreeMap<String, NoiseSpec>,
    /// Mechanism overrides (paths, steps, bounds) keyed by mechanism name.
    #[serde(default)]
    pub mechanisms: BTreeMap<String, super::mechanism::MechanismOverride>,
    /// Mechanism parameter values switched on in this model (absent or 0 = baseline).
    #[serde(default)]
    pub mechanism_values: BTreeMap<String, f64>,
    #[serde(default)]
    pub analysis: AnalysisOptions,
}

fn default_seeds() -> usize {
    3
}
fn default_seed0() -> u64 {
    1
}
fn default_covariates() -> Vec<String> {
    vec!["moisture".into(), "layer".into(), "depth_mm".into()]
}

/// One calibrated parameter and where it goes in the spec.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamDef {
    /// Spec paths the value is written to (dotted, see `spec_path`).
    #[serde(default)]
    pub paths: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Single value (when `by` is absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// Condition key whose value selects the group (e.g. `layer`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<String>,
    /// Group name → value (when `by` is set).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub values: BTreeMap<String, f64>,
    pub lower: f64,
    pub upper: f64,
    /// Refit together with a mechanism (a nuisance parameter of the attribution).
    #[serde(default = "yes")]
    pub calibrated: bool,
    /// Finite-difference step; default 2 % of the range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// Experiments the parameter applies to (default: all).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub experiments: Vec<String>,
    /// Paths per experiment where its template puts the value elsewhere (the soil's surface
    /// energy is `/soil/surface_energy_j_m2` in a repose spec and
    /// `/layers/0/soil/surface_energy_j_m2` in a mixture): an experiment listed here takes these
    /// instead of `path`/`paths`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub experiment_paths: BTreeMap<String, Vec<String>>,
}

fn yes() -> bool {
    true
}

impl ParamDef {
    /// The paths the value is written to in a spec of `experiment`.
    pub fn paths_for(&self, experiment: &str) -> Vec<&str> {
        match self.experiment_paths.get(experiment) {
            Some(paths) => paths.iter().map(String::as_str).collect(),
            None => self
                .path
                .iter()
                .map(String::as_str)
                .chain(self.paths.iter().map(String::as_str))
                .collect(),
        }
    }

    /// Every path of every experiment (for checking their syntax).
    pub fn all_paths(&self) -> Vec<&str> {
        self.path
            .iter()
            .chain(&self.paths)
            .chain(self.experiment_paths.values().flatten())
            .map(String::as_str)
            .collect()
    }
    pub fn applies_to(&self, experiment: &str) -> bool {
        self.experiments.is_empty() || self.experiments.iter().any(|e| e == experiment)
    }
    pub fn fd_step(&self) -> f64 {
        self.step.unwrap_or(0.02 * (self.upper - self.lower))
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NoiseSpec {
    Absolute(f64),
    Text(String),
}

impl NoiseSpec {
    /// Parse `"0.5"`, `"2%"` or a number into an absolute or relative sd.
    pub fn parse_text(text: &str, field: &str) -> Result<NoiseSpec, GapError> {
        let t = text.trim();
        let bad = || {
            GapError::invalid(
                field,
                format!("{text:?} is not a number or a percentage such as \"2%\""),
            )
        };
        if let Some(p) = t.strip_suffix('%') {
            let v: f64 = p.trim().parse().map_err(|_| bad())?;
            if !(v.is_finite() && v > 0.0) {
                return Err(GapError::invalid(field, "percentage must be > 0"));
            }
            Ok(NoiseSpec::Text(format!("{v}%")))
        } else {
            let v: f64 = t.parse().map_err(|_| bad())?;
            if !(v.is_finite() && v > 0.0) {
                return Err(GapError::invalid(field, "noise sd must be > 0"));
            }
            Ok(NoiseSpec::Absolute(v))
        }
    }

    /// The sd of one replicate at measured value `y`.
    pub fn sd_at(&self, y: f64) -> f64 {
        match self {
            NoiseSpec::Absolute(v) => *v,
            NoiseSpec::Text(t) => match t
                .trim()
                .strip_suffix('%')
                .and_then(|p| p.trim().parse::<f64>().ok())
            {
                Some(p) => p / 100.0 * y.abs(),
                None => t.trim().parse().unwrap_or(f64::NAN),
            },
        }
    }
}

/// Knobs of the analysis, all with defaults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisOptions {
    /// Significance level for the lack-of-fit test and for naming a cause.
    pub alpha: f64,
    /// Points per measured curve entering the residuals (evenly spaced over its x range).
    pub curve_points: usize,
    /// Candidates refitted for real (the leading ones by explained fraction).
    pub max_refit: usize,
    /// Levenberg–Marquardt iterations per refit.
    pub refit_iterations: usize,
    /// |cos| between nuisance-projected signatures above which two candidates are confounded.
    pub confounding_cosine: f64,
    /// Extra conditions considered when suggesting a discriminating measurement.
    pub probe_conditions: Vec<ProbeCondition>,
    /// Condition key → values to try when suggesting a discriminating measurement.
    pub design_space: BTreeMap<String, Vec<Value>>,
    /// Leave-one-condition-out refits: `linearised` (a Gauss–Newton step from the full fit with
    /// its Jacobian, then `fold_iterations` chord steps, then a real simulation of the held-out
    /// condition) or `exact` (full refit per fold).
    pub heldout: String,
    /// Fresh seeds of the held-out phase (default: see `Problem::heldout_seeds`, 4 × `seeds`
    /// where seed noise is independent between conditions, else the fitting seeds).
    pub heldout_seeds: Option<usize>,
    /// Chord iterations of each linearised fold after its Gauss–Newton step (0 = the step only).
    pub fold_iterations: usize,
    /// Intervals of a named cause's parameters: `profile` (profile likelihood over real
    /// simulations, `gap::profile`) or `wald` (`(GᵀG)⁻¹` at the optimum: cheaper, too narrow
    /// on saturating responses and noisy Jacobians; docs/gap.md, "Intervals").
    pub intervals: String,
    /// Mechanisms to consider (default: every registered one).
    pub candidates: Vec<String>,
    /// Experiments to analyse (default: all); measurements of other experiments are left out
    /// and listed in the report's `skipped` (e.g. a data file with a mixture test when the model
    /// has no mixture template yet).
    pub experiments: Vec<String>,
    /// A simulated repose pour that forms no heap (a standing column, `lab::heap`) is poured
    /// again on the next replacement seed, at most this many times (0 = stop the analysis).
    /// A lab discards such a pour and repeats it, so measured and simulated means are censored
    /// alike; the report counts the replacements per measurement (`no_heap`).
    pub no_heap_retries: usize,
    /// Where no registered mechanism is the whole cause, test generic laws of every calibrated
    /// parameter in every measured covariate (`gap::open_world`; docs/gap.md, "Open-world
    /// extensions").
    pub open_world: bool,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        AnalysisOptions {
            alpha: 0.01,
            curve_points: 10,
            max_refit: 2,
            refit_iterations: 8,
            confounding_cosine: 0.99,
            probe_conditions: Vec::new(),
            design_space: BTreeMap::new(),
            heldout: "linearised".into(),
            heldout_seeds: None,
            fold_iterations: 2,
            intervals: "profile".into(),
            candidates: Vec::new(),
            experiments: Vec::new(),
            no_heap_retries: 10,
            open_world: true,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProbeCondition {
    pub experiment: String,
    #[serde(default)]
    pub conditions: Map<String, Value>,
}

impl Model {
    /// Parse TOML or JSON text and validate.
    pub fn parse(text: &str) -> Result<Model, GapError> {
        let mut model: Model = if text.trim_start().starts_with('{') {
            serde_json::from_str(text)
                .map_err(|e| GapError::invalid("model", format!("not valid JSON: {e}")))?
        } else {
            toml::from_str(text)
                .map_err(|e| GapError::invalid("model", format!("not valid TOML: {e}")))?
        };
        model.validate()?;
        Ok(model)
    }

    pub fn validate(&mut self) -> Result<(), GapError> {
        if self.seeds == 0 || self.seeds > 64 {
            return Err(GapError::invalid("seeds", "must be in 1..=64"));
        }
        for (name, p) in &self.parameters {
            let f = format!("parameters.{name}");
            if !(p.lower.is_finite() && p.upper.is_finite() && p.lower < p.upper) {
                return Err(GapError::invalid(
                    format!("{f}.lower"),
                    "lower and upper must be finite with lower < upper",
                ));
            }
            for path in p.all_paths() {
                spec_path::check(path, &format!("{f}.paths"))?;
            }
            let in_range = |v: f64| v.is_finite() && v >= p.lower && v <= p.upper;
            match (&p.by, p.value) {
                (None, Some(v)) => {
                    if !in_range(v) {
                        return Err(GapError::invalid(
                            format!("{f}.value"),
                            format!("{v} outside [{}, {}]", p.lower, p.upper),
                        ));
                    }
                }
                (None, None) => {
                    return Err(GapError::invalid(
                        format!("{f}.value"),
                        "required (or `by` with `values`)",
                    ));
                }
                (Some(_), _) => {
                    if p.values.is_empty() {
                        return Err(GapError::invalid(
                            format!("{f}.values"),
                            "required when `by` is set",
                        ));
                    }
                    for (g, v) in &p.values {
                        if !in_range(*v) {
                            return Err(GapError::invalid(
                                format!("{f}.values.{g}"),
                                format!("{v} outside [{}, {}]", p.lower, p.upper),
                            ));
                        }
                    }
                }
            }
            if let Some(s) = p.step
                && !(s.is_finite() && s > 0.0)
            {
                return Err(GapError::invalid(format!("{f}.step"), "must be > 0"));
            }
        }
        for (name, n) in &self.noise {
            let f = format!("noise.{name}");
            match n {
                NoiseSpec::Absolute(v) if !(v.is_finite() && *v > 0.0) => {
                    return Err(GapError::invalid(f, "noise sd must be > 0"));
                }
                NoiseSpec::Text(t) => {
                    NoiseSpec::parse_text(t, &f)?;
                }
                _ => {}
            }
        }
        let a = &self.analysis;
        if !(a.alpha > 0.0 && a.alpha < 0.5) {
            return Err(GapError::invalid("analysis.alpha", "must be in (0, 0.5)"));
        }
        if !(2..=200).contains(&a.curve_points) {
            return Err(GapError::invalid(
                "analysis.curve_points",
                "must be in 2..=200",
            ));
        }
        if !(0.5..1.0).contains(&a.confounding_cosine) {
            return Err(GapError::invalid(
                "analysis.confounding_cosine",
                "must be in [0.5, 1)",
            ));
        }
        if a.refit_iterations == 0 || a.refit_iterations > 100 {
            return Err(GapError::invalid(
                "analysis.refit_iterations",
                "must be in 1..=100",
            ));
        }
        if a.heldout != "linearised" && a.heldout != "exact" {
            return Err(GapError::invalid(
                "analysis.heldout",
                "must be \"linearised\" or \"exact\"",
            ));
        }
        if a.intervals != "profile" && a.intervals != "wald" {
            return Err(GapError::invalid(
                "analysis.intervals",
                format!("{:?} must be \"profile\" or \"wald\"", a.intervals),
            ));
        }
        if a.fold_iterations > 20 {
            return Err(GapError::invalid(
                "analysis.fold_iterations",
                format!("{} is not in 0..=20", a.fold_iterations),
            ));
        }
        if a.no_heap_retries > 50 {
            return Err(GapError::invalid(
                "analysis.no_heap_retries",
                format!("{} is not in 0..=50", a.no_heap_retries),
            ));
        }
        if let Some(n) = a.heldout_seeds
            && !(1..=256).contains(&n)
        {
            return Err(GapError::invalid(
                "analysis.heldout_seeds",
                format!("{n} is not in 1..=256"),
            ));
        }
        for (i, e) in a.experiments.iter().enumerate() {
            if !super::measurements::EXPERIMENTS.contains(&e.as_str()) {
                return Err(GapError::invalid(
                    format!("analysis.experiments[{i}]"),
                    format!(
                        "{e:?} is not one of {}",
                        super::measurements::EXPERIMENTS.join(", ")
                    ),
                ));
            }
        }
        for (name, v) in &self.mechanism_values {
            if !v.is_finite() {
                return Err(GapError::invalid(
                    format!("mechanism_values.{name}"),
                    "must be finite",
                ));
            }
        }
        Ok(())
    }

    /// Checks that need the measurements: grouped parameters cover every group measured.
    pub fn check_against(&self, data: &MeasurementsFile) -> Result<(), GapError> {
        for (name, p) in &self.parameters {
            let Some(by) = &p.by else { continue };
            for (i, m) in data.measurements.iter().enumerate() {
                if !p.applies_to(&m.experiment) {
                    continue;
                }
                let group = m.conditions.get(by).map(group_name).ok_or_else(|| {
                    GapError::invalid(
                        format!("measurements[{i}].conditions.{by}"),
                        format!("required: parameter `{name}` is grouped by `{by}`"),
                    )
                })?;
                if !p.values.contains_key(&group) {
                    return Err(GapError::invalid(
                        format!("parameters.{name}.values.{group}"),
                        format!("missing: measurement {} has {by} = {group}", m.id),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The group a condition value names (`"0-50"`, `3` → `"3"`).
pub fn group_name(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
