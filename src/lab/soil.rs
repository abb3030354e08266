//! Soil materials per plough layer, and the sample-mass → particle-count mapping through the
//! particle scaling factor (docs/physics.md §6, §0.1, §7.1).
//!
//! The paper calibrates only three soil parameters per layer — JKR surface energy X1, restitution
//! X2 and "kinetic friction" X3, read here as EDEM's rolling friction (docs/physics.md §0.1, an
//! interpretation) — and gives no soil density, particle size, shear modulus, Poisson ratio or
//! static friction. Those are the documented defaults of [`SoilLayer::korla`] (see
//! `docs/repose.md`): they are assumptions, recorded in every result, never data.
//!
//! Invariants: a [`SoilSpec`] resolves to a [`SoilLayer`] whose every field is checked; overrides
//! always win over the layer set they start from; at scaling factor h = 1 the model parameters
//! equal the stated ones bit for bit.

use serde::{Deserialize, Serialize};

use super::LabError;
use super::kernel::range::SURFACE_ENERGY_J_M2;
use super::kernel::scaling::ParticleScaling;
use crate::dem::{
    AdhesiveLoad, CdtForm, DampingModel, Interaction, JkrForm, Material, RollingModel,
};

/// The paper's four plough layers (depth range in mm, as `korla_2024.toml` keys them).
pub const KORLA_LAYERS: [&str; 4] = ["0-50", "50-100", "100-150", "150-200"];

/// Measured funnel angles of repose per layer (°), `korla_2024.toml [measured.repose]`.
pub const KORLA_MEASURED_ANGLE_DEG: [f64; 4] = [44.42, 45.84, 47.90, 49.72];

/// The paper's own EDEM verification angles per layer (°), `sim_angle_deg`.
pub const KORLA_PAPER_SIM_ANGLE_DEG: [f64; 4] = [44.40, 45.84, 47.83, 49.76];

/// Calibrated (γ J/m², e, μ_r) per layer: 0–50 mm from the Box–Behnken optimum, the others from
/// Table 5 (`korla_2024.toml [calibrated.soil]`).
const KORLA_CALIBRATED: [(f64, f64, f64); 4] = [
    (0.855, 0.409, 0.126),
    (2.102, 0.626, 0.125),
    (2.180, 0.681, 0.124),
    (2.221, 0.621, 0.150),
];

/// Everything the engine needs to model one soil layer, at the reference ("physical") particle
/// size. Units in the names; dimensionless coefficients bare.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilLayer {
    /// Layer label (`"0-50"` …) or `"custom"`.
    pub layer: String,
    pub density_kg_m3: f64,
    pub poisson: f64,
    pub shear_modulus_pa: f64,
    /// Soil–soil JKR surface energy γ (J/m², docs/physics.md §3.1), the paper's X1.
    pub surface_energy_j_m2: f64,
    /// Soil–soil restitution, the paper's X2.
    pub restitution: f64,
    /// Soil–soil Coulomb friction (not reported in the paper: assumed).
    pub static_friction: f64,
    /// Soil–soil rolling friction, the paper's X3 ("kinetic friction", docs/physics.md §0.1).
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    /// Which constant-torque form when `rolling_model = cdt` (docs/physics.md §2.1).
    #[serde(default)]
    pub cdt_form: CdtForm,
    /// EPSD rolling damping ratio η_r (docs/physics.md §2.2).
    pub rolling_damping_ratio: f64,
    /// Load of the Coulomb cap and of rolling resistance under JKR (docs/physics.md §3.1).
    #[serde(default)]
    pub adhesive_load: AdhesiveLoad,
    /// Mean particle radius at the reference size (m); model particles are `h ×` this.
    pub radius_m: f64,
    /// Radii are uniform in `radius_m · [1 − spread, 1 + spread]`.
    pub radius_spread: f64,
    /// LAMMPS-equivalent options (docs/physics.md §1.2, §2.4, §3.2; docs/repose.md "LAMMPS
    /// reference check"), left out of the JSON at their defaults: the JKR form (EDEM V1 or
    /// LAMMPS's hysteretic), the dashpot (EDEM β(e) or Tsuji) and the sds rolling spring and
    /// dashpot (N/m, N·s/m, at model size: not scaled by h), and the tangential spring's
    /// rescale on projection (LAMMPS `mindlin` keeps |ξ|).
    #[serde(default, skip_serializing_if = "JkrForm::is_edem_v1")]
    pub jkr_form: JkrForm,
    #[serde(default, skip_serializing_if = "DampingModel::is_restitution")]
    pub damping_model: DampingModel,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rolling_stiffness_n_m: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rolling_damping_n_s_m: f64,
    #[serde(default, skip_serializing_if = "is_false")]
    pub tangential_rescale: bool,
}

pub(crate) fn is_false(v: &bool) -> bool {
    !*v
}

pub(crate) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Default soil density: mineral solids of a sandy loam, 2.60–2.70 g/cm³ (assumption).
pub const DEFAULT_DENSITY_KG_M3: f64 = 2600.0;
/// Default Poisson ratio, the common EDEM soil value 0.3 (assumption).
pub const DEFAULT_POISSON: f64 = 0.3;
/// Default shear modulus: a reduced stiffness of 5 MPa, typical of EDEM soil models and enough
/// to keep overlaps small at pouring speeds (assumption; docs/physics.md §9.3: γ is tied to G).
pub const DEFAULT_SHEAR_MODULUS_PA: f64 = 5e6;
/// Default soil–soil static friction 0.5 (assumption: sandy loam, friction angle ≈ 27°).
pub const DEFAULT_STATIC_FRICTION: f64 = 0.5;
/// Default reference particle radius 2 mm (assumption: soil aggregates of ~4 mm).
pub const DEFAULT_RADIUS_M: f64 = 2e-3;
/// Default radius spread ±10 % (a little polydispersity prevents crystallisation).
pub const DEFAULT_RADIUS_SPREAD: f64 = 0.1;
/// Default EPSD damping ratio (LIGGGHTS examples use 0.3).
pub const DEFAULT_ROLLING_DAMPING_RATIO: f64 = 0.3;

impl SoilLayer {
    /// The paper's calibrated set for `layer` with the documented defaults for everything the
    /// paper does not report. `None` for an unknown layer label.
    pub fn korla(layer: &str) -> Option<SoilLayer> {
        let i = KORLA_LAYERS.iter().position(|l| *l == layer)?;
        let (gamma, e, mu_r) = KORLA_CALIBRATED[i];
        Some(SoilLayer {
            layer: layer.to_string(),
            density_kg_m3: DEFAULT_DENSITY_KG_M3,
            poisson: DEFAULT_POISSON,
            shear_modulus_pa: DEFAULT_SHEAR_MODULUS_PA,
            surface_energy_j_m2: gamma,
            restitution: e,
            static_friction: DEFAULT_STATIC_FRICTION,
            rolling_friction: mu_r,
            rolling_model: RollingModel::Cdt,
            cdt_form: CdtForm::Edem,
            rolling_damping_ratio: DEFAULT_ROLLING_DAMPING_RATIO,
            adhesive_load: AdhesiveLoad::Repulsive,
            radius_m: DEFAULT_RADIUS_M,
            radius_spread: DEFAULT_RADIUS_SPREAD,
            jkr_form: JkrForm::EdemV1,
            damping_model: DampingModel::Restitution,
            rolling_stiffness_n_m: 0.0,
            rolling_damping_n_s_m: 0.0,
            tangential_rescale: false,
        })
    }

    /// Index of the layer in [`KORLA_LAYERS`], if it is one of the paper's.
    pub fn korla_index(&self) -> Option<usize> {
        KORLA_LAYERS.iter().position(|l| *l == self.layer)
    }

    pub fn validate(&self, field: &str) -> Result<(), LabError> {
        let check = |name: &str, v: f64, lo: f64, hi: f64, lo_open: bool| {
            let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && v <= hi;
            if ok {
                Ok(())
            } else {
                let open = if lo_open { "(" } else { "[" };
                Err(LabError::invalid(
                    format!("{field}.{name}"),
                    format!("{v} outside {open}{lo}, {hi}]"),
                ))
            }
        };
        check("density_kg_m3", self.density_kg_m3, 0.0, 3e4, true)?;
        if !(self.poisson.is_finite() && self.poisson > -1.0 && self.poisson < 0.5) {
            return Err(LabError::invalid(
                format!("{field}.poisson"),
                format!("{} outside (-1, 0.5)", self.poisson),
            ));
        }
        check("shear_modulus_pa", self.shear_modulus_pa, 0.0, 1e12, true)?;
        SURFACE_ENERGY_J_M2.check(
            &format!("{field}.surface_energy_j_m2"),
            self.surface_energy_j_m2,
        )?;
        check("restitution", self.restitution, 0.0, 1.0, true)?;
        check("static_friction", self.static_friction, 0.0, 10.0, false)?;
        check("rolling_friction", self.rolling_friction, 0.0, 10.0, false)?;
        check(
            "rolling_damping_ratio",
            self.rolling_damping_ratio,
            0.0,
            10.0,
            false,
        )?;
        check("radius_m", self.radius_m, 0.0, 1.0, true)?;
        check(
            "rolling_stiffness_n_m",
            self.rolling_stiffness_n_m,
            0.0,
            1e12,
            self.rolling_model == RollingModel::Sds,
        )?;
        check(
            "rolling_damping_n_s_m",
            self.rolling_damping_n_s_m,
            0.0,
            1e9,
            false,
        )?;
        if !(self.radius_spread.is_finite() && (0.0..0.9).contains(&self.radius_spread)) {
            return Err(LabError::invalid(
                format!("{field}.radius_spread"),
                format!("{} outside [0, 0.9)", self.radius_spread),
            ));
        }
        Ok(())
    }

    /// The engine material (density, G, ν are scale-invariant, docs/physics.md §6).
    pub fn material(&self) -> Material {
        Material {
            density_kg_m3: self.density_kg_m3,
            shear_modulus_pa: self.shear_modulus_pa,
            poisson: self.poisson,
        }
    }

    /// Soil–soil interaction for model particles `h` times the reference size: γ scales by h (the
    /// only soil parameter that does, docs/physics.md §6 table: JKR is invariant only with γ·h).
    pub fn interaction(&self, scaling: &ParticleScaling) -> Interaction {
        Interaction {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            rolling_model: self.rolling_model,
            cdt_form: self.cdt_form,
            rolling_damping_ratio: self.rolling_damping_ratio,
            surface_energy_j_m2: scaling.surface_energy(self.surface_energy_j_m2),
            adhesive_load: self.adhesive_load,
            jkr_form: self.jkr_form,
            damping_model: self.damping_model,
            rolling_stiffness_n_m: self.rolling_stiffness_n_m,
            rolling_damping_n_s_m: self.rolling_damping_n_s_m,
            tangential_rescale: self.tangential_rescale,
            ..Default::default()
        }
    }

    /// Mean model radius (m): `h ·` the reference radius.
    pub fn model_radius_m(&self, scaling: &ParticleScaling) -> f64 {
        scaling.length(self.radius_m)
    }

    /// Mean model diameter (m).
    pub fn model_diameter_m(&self, scaling: &ParticleScaling) -> f64 {
        scaling.length(2.0 * self.radius_m)
    }

    /// Model radius range `[min, max]` (m) at scaling factor `h`.
    pub fn model_radius_range_m(&self, scaling: &ParticleScaling) -> [f64; 2] {
        let r = self.model_radius_m(scaling);
        [
            r * (1.0 - self.radius_spread),
            r * (1.0 + self.radius_spread),
        ]
    }

    /// Mean mass of one model particle (kg) at scaling factor `h`: for radii uniform in
    /// `r̄[1−s, 1+s]`, `E[r³] = r̄³ (1 + s²)` exactly, so `m̄ = 4/3 π ρ r̄³ (1 + s²)`.
    pub fn mean_particle_mass_kg(&self, scaling: &ParticleScaling) -> f64 {
        let r = self.model_radius_m(scaling);
        4.0 / 3.0
            * std::f64::consts::PI
            * self.density_kg_m3
            * r.powi(3)
            * (1.0 + self.radius_spread.powi(2))
    }

    /// Number of model particles that carry `sample_mass_kg` at scaling factor `h` (rounded, ≥ 1):
    /// the sample mass is kept, so the count falls as h⁻³.
    pub fn particle_count(&self, sample_mass_kg: f64, scaling: &ParticleScaling) -> usize {
        ((sample_mass_kg / self.mean_particle_mass_kg(scaling)).round() as usize).max(1)
    }
}

/// How a spec states the soil: optionally a paper layer to start from, then any overrides.
/// Unknown fields are rejected so that a typo never silently runs the default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoilSpec {
    /// One of `0-50`, `50-100`, `100-150`, `150-200` (default `0-50`).
    pub layer: Option<String>,
    pub density_kg_m3: Option<f64>,
    pub poisson: Option<f64>,
    pub shear_modulus_pa: Option<f64>,
    pub surface_energy_j_m2: Option<f64>,
    pub restitution: Option<f64>,
    pub static_friction: Option<f64>,
    pub rolling_friction: Option<f64>,
    pub rolling_model: Option<RollingModel>,
    pub cdt_form: Option<CdtForm>,
    pub rolling_damping_ratio: Option<f64>,
    pub adhesive_load: Option<AdhesiveLoad>,
    pub radius_m: Option<f64>,
    pub radius_spread: Option<f64>,
    /// Moisture cohesion law (gap-analysis mechanism `moisture_cohesion`): with a `moisture`
    /// covariate on the spec, γ = surface_energy + slope · (moisture − reference). Slope 0 (the
    /// default) leaves γ untouched bit for bit.
    pub surface_energy_moisture_slope_j_m2: Option<f64>,
    pub moisture_reference: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jkr_form: Option<JkrForm>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_model: Option<DampingModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling_stiffness_n_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling_damping_n_s_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangential_rescale: Option<bool>,
}

impl SoilSpec {
    /// Resolve into a checked layer. `layer_covariate` is a spec-level `layer` (used when the soil
    /// table names none); `moisture` a spec-level covariate; `field` the dotted path of this table.
    pub fn resolve(
        &self,
        layer_covariate: Option<&str>,
        moisture: Option<f64>,
        field: &str,
    ) -> Result<SoilLayer, LabError> {
        let name = self
            .layer
            .as_deref()
            .or(layer_covariate)
            .unwrap_or(KORLA_LAYERS[0]);
        let mut s = SoilLayer::korla(name).ok_or_else(|| {
            LabError::invalid(
                format!("{field}.layer"),
                format!(
                    "unknown layer {name:?}; expected one of {}",
                    KORLA_LAYERS.join(", ")
                ),
            )
        })?;
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut s.density_kg_m3, self.density_kg_m3);
        set(&mut s.poisson, self.poisson);
        set(&mut s.shear_modulus_pa, self.shear_modulus_pa);
        set(&mut s.surface_energy_j_m2, self.surface_energy_j_m2);
        set(&mut s.restitution, self.restitution);
        set(&mut s.static_friction, self.static_friction);
        set(&mut s.rolling_friction, self.rolling_friction);
        set(&mut s.rolling_damping_ratio, self.rolling_damping_ratio);
        set(&mut s.radius_m, self.radius_m);
        set(&mut s.radius_spread, self.radius_spread);
        set(&mut s.rolling_stiffness_n_m, self.rolling_stiffness_n_m);
        set(&mut s.rolling_damping_n_s_m, self.rolling_damping_n_s_m);
        if let Some(f) = self.jkr_form {
            s.jkr_form = f;
        }
        if let Some(d) = self.damping_model {
            s.damping_model = d;
        }
        if let Some(t) = self.tangential_rescale {
            s.tangential_rescale = t;
        }
        if let Some(m) = self.rolling_model {
            s.rolling_model = m;
        }
        if let Some(f) = self.cdt_form {
            s.cdt_form = f;
        }
        if let Some(l) = self.adhesive_load {
            s.adhesive_load = l;
        }
        let slope = self.surface_energy_moisture_slope_j_m2.unwrap_or(0.0);
        if !slope.is_finite() {
            return Err(LabError::invalid(
                format!("{field}.surface_energy_moisture_slope_j_m2"),
                "must be finite",
            ));
        }
        if slope != 0.0 {
            let m = moisture.ok_or_else(|| {
                LabError::invalid(
                    format!("{field}.surface_energy_moisture_slope_j_m2"),
                    "needs a `moisture` covariate on the spec",
                )
            })?;
            s.surface_energy_j_m2 += slope * (m - self.moisture_reference.unwrap_or(0.0));
            if s.surface_energy_j_m2 < 0.0 {
                return Err(LabError::invalid(
                    format!("{field}.surface_energy_moisture_slope_j_m2"),
                    format!(
                        "moisture law gives a negative surface energy {:.4} J/m²",
                        s.surface_energy_j_m2
                    ),
                ));
            }
        }
        s.validate(field)?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_follows_mass_and_h_cubed() {
        let s = SoilLayer::korla("0-50").expect("layer");
        let n1 = s.particle_count(1.0, &ParticleScaling::identity());
        let n2 = s.particle_count(1.0, &ParticleScaling::new(2.0, "h").unwrap());
        // 2 mm, ρ = 2600, spread 0.1: m̄ = 4/3 π 2600 (2e-3)³ 1.01 = 8.80e-5 kg → 11 364 particles.
        assert_eq!(n1, 11364);
        assert!((n1 as f64 / n2 as f64 - 8.0).abs() < 0.01);
    }

    #[test]
    fn overrides_win_and_unknown_layer_is_named() {
        let spec = SoilSpec {
            layer: Some("150-200".into()),
            static_friction: Some(0.7),
            ..Default::default()
        };
        let s = spec.resolve(None, None, "soil").expect("resolves");
        assert_eq!((s.surface_energy_j_m2, s.static_friction), (2.221, 0.7));
        let bad = SoilSpec {
            layer: Some("0-40".into()),
            ..Default::default()
        };
        let e = bad.resolve(None, None, "soil").unwrap_err().to_string();
        assert!(e.contains("soil.layer") && e.contains("0-50"), "{e}");
        let neg = SoilSpec {
            restitution: Some(0.0),
            ..Default::default()
        };
        assert!(
            neg.resolve(None, None, "soil")
                .unwrap_err()
                .to_string()
                .contains("soil.restitution")
        );
    }

    #[test]
    fn moisture_law_is_nested() {
        let base = SoilSpec::default()
            .resolve(None, Some(0.18), "soil")
            .expect("base");
        let zero = SoilSpec {
            surface_energy_moisture_slope_j_m2: Some(0.0),
            ..Default::default()
        };
        assert_eq!(
            zero.resolve(None, Some(0.18), "soil").expect("zero slope"),
            base
        );
        let wet = SoilSpec {
            surface_energy_moisture_slope_j_m2: Some(10.0),
            moisture_reference: Some(0.15),
            ..Default::default()
        };
        let s = wet.resolve(None, Some(0.18), "soil").expect("wet");
        assert!((s.surface_energy_j_m2 - (0.855 + 0.3)).abs() < 1e-12);
    }

    #[test]
    fn surface_energy_scales_with_h_only() {
        let s = SoilLayer::korla("50-100").expect("layer");
        assert_eq!(
            s.interaction(&ParticleScaling::identity())
                .surface_energy_j_m2,
            2.102
        );
        let i = s.interaction(&ParticleScaling::new(2.0, "h").unwrap());
        assert!((i.surface_energy_j_m2 - 4.204).abs() < 1e-12);
        assert_eq!((i.restitution, i.rolling_friction), (0.626, 0.125));
    }
}
