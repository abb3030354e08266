//! The registry of candidate mechanisms: model extensions with one parameter θ where θ = 0 is the
//! baseline bit for bit (the spec is not touched at θ = 0, so nested models are exact).
//!
//! A mechanism maps θ onto a simulation in one of two ways:
//! * [`Mapping::Spec`]: θ is written to spec paths — an optional engine part (bond plasticity,
//!   bond viscosity, film anisotropy, soil–film JKR adhesion) that is off at 0;
//! * [`Mapping::ParameterShift`]: a calibrated parameter is shifted by θ·(c − c_ref) with c a
//!   condition covariate — `moisture_cohesion` is the JKR surface energy varying linearly with
//!   moisture, built on the baseline's own surface-energy parameter.
//!
//! Paths, steps and bounds of the built-in mechanisms can be overridden per model file
//! (`[mechanisms.NAME]`), so a registry entry adapts to an experiment's spec layout.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::measurements::{Measurement, numeric_covariate};
use super::{GapError, Model, spec_path};

#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Mapping {
    Spec {
        paths: Vec<String>,
    },
    ParameterShift {
        parameter: String,
        covariate: String,
        /// The law's basis averaged over the measured conditions (the shift is
        /// `θ·(b(c) − reference)`, so the parameter's own value is the conditions' mean).
        reference: Option<f64>,
        #[serde(default, skip_serializing_if = "Law::is_linear")]
        law: Law,
    },
}

/// The shape of a covariate law `b(c)`: a parameter shifted by `θ·(b(c) − b̄)`
/// (docs/gap.md, "Open-world extensions").
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Law {
    /// `b = c`.
    #[default]
    Linear,
    /// `b = ln c` (c > 0).
    LogLinear,
    /// `b = 1` above `at`, 0 at or below it: a different value beyond a condition.
    Step { at: f64 },
    /// `b = 1 − exp(−(c − from)/scale)` for c ≥ from (0 below): a rise that levels off.
    Saturating { from: f64, scale: f64 },
}

impl Law {
    pub fn is_linear(&self) -> bool {
        *self == Law::Linear
    }

    /// The basis `b(c)`; `None` where the law is undefined (the log of c ≤ 0).
    pub fn basis(&self, c: f64) -> Option<f64> {
        match *self {
            Law::Linear => Some(c),
            Law::LogLinear => (c > 0.0).then(|| c.ln()),
            Law::Step { at } => Some(if c > at { 1.0 } else { 0.0 }),
            Law::Saturating { from, scale } => {
                Some(1.0 - (-(c - from).max(0.0) / scale.max(1e-300)).exp())
            }
        }
    }

    /// The shape in words, e.g. `step at depth_mm > 50`.
    pub fn describe(&self, covariate: &str) -> String {
        match *self {
            Law::Linear => format!("linear in {covariate}"),
            Law::LogLinear => format!("log-linear in {covariate}"),
            Law::Step { at } => format!("step at {covariate} > {}", fmt_num(at)),
            Law::Saturating { scale, .. } => {
                format!("saturating in {covariate} (scale {})", fmt_num(scale))
            }
        }
    }

    /// Short name of the shape: `linear`, `log_linear`, `step`, `saturating`.
    pub fn shape(&self) -> &'static str {
        match self {
            Law::Linear => "linear",
            Law::LogLinear => "log_linear",
            Law::Step { .. } => "step",
            Law::Saturating { .. } => "saturating",
        }
    }
}

/// A condition value in the fewest digits that name it (50, 12.5, 0.075).
pub fn fmt_num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Mechanism {
    pub name: String,
    /// Name of θ with its unit, e.g. `plastic_stretch` (dimensionless).
    pub parameter: String,
    pub unit: String,
    /// The physical mechanism in one sentence (used in the report's explanation).
    pub physics: String,
    pub experiments: Vec<String>,
    pub mapping: Mapping,
    /// Finite-difference step for the signature (a physically noticeable amount of θ).
    pub step: f64,
    pub lower: f64,
    pub upper: f64,
}

/// Per-model adjustments of a registered mechanism (or a new one with `physics` given).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanismOverride {
    #[serde(default)]
    pub enabled: Option<bool>,
    #[serde(default)]
    pub paths: Option<Vec<String>>,
    #[serde(default)]
    pub shift_parameter: Option<String>,
    #[serde(default)]
    pub covariate: Option<String>,
    /// Shape of the covariate law (default linear), e.g. `{ shape = "step", at = 50.0 }`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<Law>,
    #[serde(default)]
    pub reference: Option<f64>,
    #[serde(default)]
    pub step: Option<f64>,
    #[serde(default)]
    pub lower: Option<f64>,
    #[serde(default)]
    pub upper: Option<f64>,
    #[serde(default)]
    pub experiments: Option<Vec<String>>,
    #[serde(default)]
    pub parameter: Option<String>,
    #[serde(default)]
    pub unit: Option<String>,
    #[serde(default)]
    pub physics: Option<String>,
}

#[allow(clippy::too_many_arguments)]
fn spec(
    name: &str,
    parameter: &str,
    unit: &str,
    physics: &str,
    experiments: &[&str],
    path: &str,
    step: f64,
    upper: f64,
) -> Mechanism {
    Mechanism {
        name: name.into(),
        parameter: parameter.into(),
        unit: unit.into(),
        physics: physics.into(),
        experiments: experiments.iter().map(|s| s.to_string()).collect(),
        mapping: Mapping::Spec {
            paths: vec![path.into()],
        },
        step,
        lower: 0.0,
        upper,
    }
}

/// The built-in candidates (docs/gap.md, "Method", step 3), with the spec paths the lab experiments read.
pub fn builtin() -> Vec<Mechanism> {
    vec![
        spec(
            "soil_film_adhesion",
            "surface_energy",
            "J/m²",
            "JKR adhesion at soil–film contacts makes soil cling to film pieces, steepening the mixture heap",
            &["mixture_repose"],
            "soil_film_adhesion",
            0.5,
            50.0,
        ),
        spec(
            "bond_plasticity",
            "plastic_strain_capacity",
            "1 (plastic elongation / bond length)",
            "film bonds yield at their critical stress and flow before they break, so the strip stretches on a force plateau",
            &["tensile"],
            "bond.plasticity",
            0.05,
            5.0,
        ),
        spec(
            "bond_viscosity",
            "viscosity",
            "Pa·s",
            "bond stress grows with stretch rate (viscosity × stretch rate), so faster pulls carry more force",
            &["tensile"],
            "bond.viscosity_pa_s",
            1e4,
            1e9,
        ),
        Mechanism {
            lower: -0.9,
            ..spec(
                "film_anisotropy",
                "anisotropy",
                "1 (critical stresses × (1 ± a) along the machine / transverse direction)",
                "the film is stronger along one in-plane direction, so force and elongation depend on the pull direction",
                &["tensile"],
                "bond.anisotropy",
                0.1,
                0.9,
            )
        },
        Mechanism {
            name: "moisture_cohesion".into(),
            parameter: "surface_energy_per_moisture".into(),
            unit: "J/m² per unit moisture".into(),
            physics:
                "capillary cohesion: the soil's JKR surface energy rises linearly with moisture"
                    .into(),
            experiments: vec!["repose".into(), "mixture_repose".into()],
            mapping: Mapping::ParameterShift {
                parameter: "surface_energy".into(),
                covariate: "moisture".into(),
                reference: None,
                law: Law::Linear,
            },
            step: 5.0,
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
        },
    ]
}

/// The candidates of one analysis: built-ins adjusted by the model file, restricted to
/// `analysis.candidates` when given, references of covariate shifts fixed from the data.
#[derive(Debug, Clone, Serialize)]
pub struct Registry {
    pub mechanisms: Vec<Mechanism>,
}

impl Registry {
    pub fn for_model(model: &Model, data: &[Measurement]) -> Result<Registry, GapError> {
        let mut list = builtin();
        for (name, o) in &model.mechanisms {
            let f = format!("mechanisms.{name}");
            let idx = match list.iter().position(|m| &m.name == name) {
                Some(i) => i,
                None => {
                    let physics = o.physics.clone().ok_or_else(|| {
                        GapError::invalid(
                            format!("{f}.physics"),
                            "required for a mechanism that is not built in",
                        )
                    })?;
                    list.push(Mechanism {
                        name: name.clone(),
                        parameter: o.parameter.clone().unwrap_or_else(|| "theta".into()),
                        unit: o.unit.clone().unwrap_or_default(),
                        physics,
                        experiments: o.experiments.clone().unwrap_or_default(),
                        mapping: Mapping::Spec {
                            paths: o.paths.clone().unwrap_or_default(),
                        },
                        step: o.step.unwrap_or(0.0),
                        lower: o.lower.unwrap_or(0.0),
                        upper: o.upper.unwrap_or(f64::INFINITY),
                    });
                    list.len() - 1
                }
            };
            let m = &mut list[idx];
            if let Some(p) = &o.parameter {
                m.parameter = p.clone();
            }
            if let Some(u) = &o.unit {
                m.unit = u.clone();
            }
            if let Some(p) = &o.physics {
                m.physics = p.clone();
            }
            if let Some(e) = &o.experiments {
                m.experiments = e.clone();
            }
            if let Some(s) = o.step {
                m.step = s;
            }
            if let Some(l) = o.lower {
                m.lower = l;
            }
            if let Some(u) = o.upper {
                m.upper = u;
            }
            match &mut m.mapping {
                Mapping::Spec { paths } => {
                    if let Some(p) = &o.paths {
                        *paths = p.clone();
                    }
                    if o.shift_parameter.is_some() {
                        m.mapping = Mapping::ParameterShift {
                            parameter: o.shift_parameter.clone().unwrap_or_default(),
                            covariate: o.covariate.clone().unwrap_or_else(|| "moisture".into()),
                            reference: o.reference,
                            law: o.law.unwrap_or_default(),
                        };
                    }
                }
                Mapping::ParameterShift {
                    parameter,
                    covariate,
                    reference,
                    law,
                } => {
                    if let Some(p) = &o.shift_parameter {
                        *parameter = p.clone();
                    }
                    if let Some(c) = &o.covariate {
                        *covariate = c.clone();
                    }
                    if o.reference.is_some() {
                        *reference = o.reference;
                    }
                    if let Some(l) = o.law {
                        *law = l;
                    }
                }
            }
            // A covariate law is named by the covariate it uses: `moisture_cohesion` on a depth
            // covariate is a law in depth, and the report must not read it as moisture.
            if let Mapping::ParameterShift { covariate, .. } = &m.mapping
                && m.name == "moisture_cohesion"
                && covariate != "moisture"
            {
                let cov = covariate.clone();
                if o.physics.is_none() {
                    m.physics = format!(
                        "the soil's JKR surface energy changes linearly with {cov} (a law in {cov}: \
                         moisture is not what these data measure)"
                    );
                }
                if o.parameter.is_none() {
                    m.parameter = format!("surface_energy_per_{cov}");
                }
                if o.unit.is_none() {
                    m.unit = format!("J/m² per unit of {cov}");
                }
            }
            if o.enabled == Some(false) {
                list.remove(idx);
            }
        }
        if !model.analysis.candidates.is_empty() {
            for c in &model.analysis.candidates {
                if !list.iter().any(|m| &m.name == c) {
                    return Err(GapError::invalid(
                        "analysis.candidates",
                        format!("unknown mechanism {c:?}; registered: {}", names(&list)),
                    ));
                }
            }
            list.retain(|m| model.analysis.candidates.contains(&m.name));
        }
        for m in &mut list {
            let f = format!("mechanisms.{}", m.name);
            if !(m.step.is_finite() && m.step > 0.0) {
                return Err(GapError::invalid(format!("{f}.step"), "must be > 0"));
            }
            if !(m.lower <= 0.0 && m.upper > 0.0) {
                return Err(GapError::invalid(
                    format!("{f}.lower"),
                    "bounds must contain 0 (0 = baseline) with upper > 0",
                ));
            }
            match &mut m.mapping {
                Mapping::Spec { paths } => {
                    if paths.is_empty() {
                        return Err(GapError::invalid(
                            format!("{f}.paths"),
                            "at least one spec path is required",
                        ));
                    }
                    for p in paths.iter() {
                        spec_path::check(p, &format!("{f}.paths"))?;
                    }
                }
                Mapping::ParameterShift {
                    parameter,
                    covariate,
                    reference,
                    law,
                } => {
                    if !model.parameters.contains_key(parameter.as_str()) {
                        // Without the parameter it shifts, the mechanism cannot act on this model.
                        m.experiments.clear();
                        continue;
                    }
                    if reference.is_none() {
                        let vals: Vec<f64> = data
                            .iter()
                            .filter_map(|d| {
                                d.conditions
                                    .get(covariate.as_str())
                                    .and_then(numeric_covariate)
                                    .and_then(|c| law.basis(c))
                            })
                            .collect();
                        *reference = Some(if vals.is_empty() {
                            0.0
                        } else {
                            vals.iter().sum::<f64>() / vals.len() as f64
                        });
                    }
                }
            }
        }
        for (name, v) in &model.mechanism_values {
            let m = list.iter().find(|m| &m.name == name).ok_or_else(|| {
                GapError::invalid(
                    format!("mechanism_values.{name}"),
                    format!("unknown mechanism; registered: {}", names(&list)),
                )
            })?;
            if *v < m.lower || *v > m.upper {
                return Err(GapError::invalid(
                    format!("mechanism_values.{name}"),
                    format!("{v} outside [{}, {}]", m.lower, m.upper),
                ));
            }
        }
        Ok(Registry { mechanisms: list })
    }

    pub fn get(&self, name: &str) -> Option<&Mechanism> {
        self.mechanisms.iter().find(|m| m.name == name)
    }
}

fn names(list: &[Mechanism]) -> String {
    list.iter()
        .map(|m| m.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Mechanism {
    /// Whether θ changes the prediction of this measurement at all.
    pub fn acts_on(&self, m: &Measurement) -> bool {
        if !self.experiments.iter().any(|e| e == &m.experiment) {
            return false;
        }
        match &self.mapping {
            Mapping::Spec { .. } => true,
            Mapping::ParameterShift {
                covariate,
                reference,
                law,
                ..
            } => m
                .conditions
                .get(covariate)
                .and_then(numeric_covariate)
                .and_then(|c| law.basis(c))
                .is_some_and(|b| b != reference.unwrap_or(0.0)),
        }
    }

    /// The shift of the parameter a covariate law moves, per unit θ, for condition value `c`:
    /// `b(c) − reference` (0 where the law is undefined).
    pub fn shift_per_unit(&self, c: f64) -> f64 {
        match &self.mapping {
            Mapping::ParameterShift { reference, law, .. } => {
                law.basis(c).map_or(0.0, |b| b - reference.unwrap_or(0.0))
            }
            Mapping::Spec { .. } => 0.0,
        }
    }

    /// The name the report uses: a covariate law says which parameter moves with which
    /// covariate and how (`surface_energy linear in depth_mm`), whatever it is registered as; a
    /// spec mechanism is its name.
    pub fn label(&self) -> String {
        match &self.mapping {
            Mapping::ParameterShift {
                parameter,
                covariate,
                law,
                ..
            } => format!("{parameter} {}", law.describe(covariate)),
            Mapping::Spec { .. } => self.name.clone(),
        }
    }
}

/// Mechanism values in effect (nonzero only), by name.
pub type MechanismValues = BTreeMap<String, f64>;
