//! Materials, the flat EDEM-style parameter sheet of one material pair ([`Interaction`], as specs
//! write it) and the table of the pairs' contact laws (docs/physics.md §0.1, §1–§4).
//!
//! Invariant: every optional part of an [`Interaction`] is off by default (`rolling_model = none`,
//! `surface_energy_j_m2 = 0`, `bond = None`, EDEM conventions), so a zero parameter reproduces the
//! plain Hertz–Mindlin contact bit for bit. [`Interaction::law`] is the one place that turns the
//! sheet into a [`ContactLaw`]. Validation names the offending field.

use serde::{Deserialize, Serialize};

use super::DemError;
use super::bond::BondParams;
use super::law::{
    self, ContactLaw, Damping, DampingModel, FrictionLoad, JkrForm, Normal, Rolling, RollingLoad,
    Tangential,
};

/// A particle or wall material. EDEM takes the shear modulus, not Young's modulus (docs/physics.md §0.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    pub density_kg_m3: f64,
    pub shear_modulus_pa: f64,
    pub poisson: f64,
}

impl Material {
    /// Young's modulus `E = 2G(1+ν)`.
    pub fn youngs_modulus_pa(&self) -> f64 {
        2.0 * self.shear_modulus_pa * (1.0 + self.poisson)
    }

    /// Rayleigh time step for a sphere of `radius_m` of this material (docs/physics.md §5.2):
    /// `T_R = π R √(ρ/G) / (0.1631 ν + 0.8766)`.
    pub fn rayleigh_time_step_s(&self, radius_m: f64) -> f64 {
        std::f64::consts::PI * radius_m * (self.density_kg_m3 / self.shear_modulus_pa).sqrt()
            / (0.1631 * self.poisson + 0.8766)
    }

    pub fn validate(&self, field: &str) -> Result<(), DemError> {
        positive(&format!("{field}.density_kg_m3"), self.density_kg_m3)?;
        positive(&format!("{field}.shear_modulus_pa"), self.shear_modulus_pa)?;
        if !(self.poisson > -1.0 && self.poisson < 0.5) {
            return Err(DemError::invalid(
                format!("{field}.poisson"),
                format!("must lie in (-1, 0.5), got {}", self.poisson),
            ));
        }
        Ok(())
    }
}

/// Rolling resistance model (docs/physics.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingModel {
    #[default]
    None,
    /// Type A, constant directional torque (§2.1).
    Cdt,
    /// Type C, elastic–plastic spring–dashpot (§2.2).
    Epsd,
    /// LAMMPS `rolling sds`, spring–dashpot–slider on the rolling displacement (§2.4).
    Sds,
}

/// Which form of the constant directional torque (§2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CdtForm {
    /// EDEM: `τ_i = −μ_r F_n^e l_i ω̂_i`, each particle's own angular velocity.
    #[default]
    Edem,
    /// LIGGGHTS `cdt`: `τ_i = −μ_r F_n^e R* ω̂_rel,t`, `τ_j = −τ_i`.
    Relative,
}

/// Normal force used by the Coulomb cap of a Hertz contact (docs/physics.md §1.3 note a, §9
/// pitfall 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionCap {
    /// `μ_s · max(F_n, 0)` (default).
    #[default]
    PositiveNormal,
    /// `μ_s · |F_n|` (LIGGGHTS parity).
    AbsNormal,
}

/// Which normal load the Coulomb cap and the rolling law see under JKR cohesion (docs/physics.md §3.1).
///
/// Why it matters: the net JKR force is ≈ 0 at rest and < 0 in tension, so a law fed with it lets
/// adhesive grains roll and slide as if they had no adhesion (§8 B12). Without cohesion both
/// forms reduce to the elastic normal force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdhesiveLoad {
    /// The repulsive Hertz part `4E*a³/(3R*)` (EDEM: "the positive repulsive part"; default).
    #[default]
    Repulsive,
    /// LAMMPS / Thornton: `|F_JKR + 2F_c|`, `F_c = 3πγR*` (LAMMPS `get_fncrit`).
    Thornton,
}

/// The contact parameters of one material pair as a spec writes them (EDEM's flat sheet), turned
/// into a [`ContactLaw`] by [`Interaction::law`]. Wall–particle pairs use the same table.
///
/// EDEM's convention selects the normal model: `surface_energy_j_m2 = 0` is Hertz–Mindlin, γ > 0
/// Hertz–Mindlin with JKR, so a calibration can sweep γ through 0. Values a model does not read
/// (`cdt_form` without CDT, `rolling_damping_ratio` without EPSD, `adhesive_load` without JKR,
/// `rolling_friction` without a rolling model) are accepted and unused; `friction_cap` under JKR
/// is refused (it would be ignored: the JKR cap sees `adhesive_load`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interaction {
    /// Coefficient of restitution `e ∈ (0, 1]` (§1.2).
    pub restitution: f64,
    /// Coulomb sliding friction `μ_s ≥ 0` (§1.3).
    #[serde(default)]
    pub static_friction: f64,
    /// Rolling friction `μ_r ≥ 0` (§2); the paper's "kinetic friction".
    #[serde(default)]
    pub rolling_friction: f64,
    #[serde(default)]
    pub rolling_model: RollingModel,
    /// EPSD viscous damping ratio `η_r ≥ 0` (§2.2); 0 = no rolling dashpot.
    #[serde(default)]
    pub rolling_damping_ratio: f64,
    #[serde(default)]
    pub cdt_form: CdtForm,
    /// JKR surface energy γ (J/m², §3.1); 0 = no cohesion.
    #[serde(default)]
    pub surface_energy_j_m2: f64,
    /// Clamp the total normal force so that damping never makes it more attractive than the
    /// elastic part (LIGGGHTS `limitForce`, §1.2 table: raises the restitution at low e).
    #[serde(default)]
    pub limit_force: bool,
    /// The Coulomb cap's load of a Hertz contact (default `positive_normal`); refused under JKR.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_cap: Option<FrictionCap>,
    /// Under JKR: the load of the Coulomb cap and of rolling resistance (docs/physics.md §3.1).
    #[serde(default)]
    pub adhesive_load: AdhesiveLoad,
    /// Keep the magnitude of the tangential spring when projecting it onto the new contact plane
    /// (Luding 2008 eq. 17, LAMMPS; §1.3 step 1 option "rescale").
    #[serde(default)]
    pub tangential_rescale: bool,
    /// Bonded-particle parameters (§4); `None` = the pair never bonds.
    #[serde(default)]
    pub bond: Option<BondParams>,
    /// Under JKR: EDEM V1 (default, §3.1) or LAMMPS's hysteretic form (§3.2).
    #[serde(default, skip_serializing_if = "JkrForm::is_edem_v1")]
    pub jkr_form: JkrForm,
    /// EDEM's β(e) dashpot (default) or LAMMPS `tsuji` (§1.2).
    #[serde(default, skip_serializing_if = "DampingModel::is_restitution")]
    pub damping_model: DampingModel,
    /// sds rolling stiffness k_roll (N/m, model size; > 0 under `rolling_model = sds`, §2.4).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rolling_stiffness_n_m: f64,
    /// sds rolling dashpot γ_roll (N·s/m, model size, §2.4).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rolling_damping_n_s_m: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for Interaction {
    fn default() -> Self {
        Interaction {
            restitution: 0.5,
            static_friction: 0.0,
            rolling_friction: 0.0,
            rolling_model: RollingModel::None,
            rolling_damping_ratio: 0.0,
            cdt_form: CdtForm::Edem,
            surface_energy_j_m2: 0.0,
            limit_force: false,
            friction_cap: None,
            adhesive_load: AdhesiveLoad::Repulsive,
            tangential_rescale: false,
            bond: None,
            jkr_form: JkrForm::EdemV1,
            damping_model: DampingModel::Restitution,
            rolling_stiffness_n_m: 0.0,
            rolling_damping_n_s_m: 0.0,
        }
    }
}

impl Interaction {
    /// The same sheet with the LAMMPS-equivalent dashpot, sds rolling values and spring rescale
    /// (§1.2, §1.3, §2.4).
    pub fn with_lammps_options(
        self,
        damping_model: DampingModel,
        rolling_stiffness_n_m: f64,
        rolling_damping_n_s_m: f64,
        tangential_rescale: bool,
    ) -> Interaction {
        Interaction {
            damping_model,
            rolling_stiffness_n_m,
            rolling_damping_n_s_m,
            tangential_rescale,
            ..self
        }
    }

    /// Check every value and the one combination the sheet can state that means nothing (a
    /// `friction_cap` under JKR), naming the field as `{field}.<name>` with its allowed range.
    pub fn validate(&self, field: &str) -> Result<(), DemError> {
        law::check_restitution(&format!("{field}.restitution"), self.restitution)?;
        law::check_non_negative(&format!("{field}.static_friction"), self.static_friction)?;
        law::check_non_negative(&format!("{field}.rolling_friction"), self.rolling_friction)?;
        law::check_non_negative(
            &format!("{field}.rolling_damping_ratio"),
            self.rolling_damping_ratio,
        )?;
        law::check_non_negative(
            &format!("{field}.surface_energy_j_m2"),
            self.surface_energy_j_m2,
        )?;
        law::check_non_negative(
            &format!("{field}.rolling_damping_n_s_m"),
            self.rolling_damping_n_s_m,
        )?;
        if self.rolling_model == RollingModel::Sds {
            law::check_positive(
                &format!("{field}.rolling_stiffness_n_m"),
                self.rolling_stiffness_n_m,
            )?;
        } else {
            law::check_non_negative(
                &format!("{field}.rolling_stiffness_n_m"),
                self.rolling_stiffness_n_m,
            )?;
        }
        if self.surface_energy_j_m2 > 0.0 && self.friction_cap.is_some() {
            return Err(DemError::invalid(
                format!("{field}.friction_cap"),
                "applies to Hertz contacts only (surface_energy_j_m2 = 0); under JKR the Coulomb \
                 cap sees adhesive_load (docs/physics.md §3.1)",
            ));
        }
        if let Some(b) = &self.bond {
            super::bond::validate(b, &format!("{field}.bond"))?;
        }
        Ok(())
    }

    /// The contact law this sheet states, checked: the normal model by EDEM's convention (γ > 0:
    /// JKR whose `adhesive_load` both the Coulomb cap and the rolling law see; γ = 0: Hertz,
    /// whose cap sees `friction_cap` and whose rolling law sees the elastic force).
    pub fn law(&self, field: &str) -> Result<ContactLaw, DemError> {
        self.validate(field)?;
        let jkr = self.surface_energy_j_m2 > 0.0;
        let normal = if jkr {
            Normal::Jkr {
                surface_energy_j_m2: self.surface_energy_j_m2,
                load: self.adhesive_load,
                form: self.jkr_form,
            }
        } else {
            Normal::Hertz
        };
        let cap = match (jkr, self.friction_cap.unwrap_or_default()) {
            (true, _) => FrictionLoad::Adhesive,
            (false, FrictionCap::PositiveNormal) => FrictionLoad::PositiveNormal,
            (false, FrictionCap::AbsNormal) => FrictionLoad::AbsNormal,
        };
        let load = if jkr {
            RollingLoad::Adhesive
        } else {
            RollingLoad::Elastic
        };
        let rolling = match self.rolling_model {
            RollingModel::None => Rolling::None,
            RollingModel::Cdt => Rolling::ConstantTorque {
                coefficient: self.rolling_friction,
                form: self.cdt_form,
                load,
            },
            RollingModel::Epsd => Rolling::ElasticPlastic {
                coefficient: self.rolling_friction,
                damping_ratio: self.rolling_damping_ratio,
                load,
            },
            RollingModel::Sds => Rolling::Sds {
                stiffness_n_m: self.rolling_stiffness_n_m,
                damping_n_s_m: self.rolling_damping_n_s_m,
                coefficient: self.rolling_friction,
            },
        };
        let law = ContactLaw {
            normal,
            damping: Damping {
                restitution: self.restitution,
                limit_force: self.limit_force,
                model: self.damping_model,
            },
            tangential: Tangential::Mindlin {
                friction: self.static_friction,
                load: cap,
                rescale: self.tangential_rescale,
            },
            rolling,
            bond: self.bond.clone(),
        };
        law.validate(field)?;
        Ok(law)
    }
}

fn positive(field: &str, v: f64) -> Result<(), DemError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(DemError::invalid(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// Symmetric table of the [`ContactLaw`]s of the material pairs, indexed by material id.
#[derive(Debug, Clone, Default)]
pub struct InteractionTable {
    n: usize,
    entries: Vec<Option<ContactLaw>>,
}

impl InteractionTable {
    pub fn new(materials: usize) -> Self {
        InteractionTable {
            n: materials,
            entries: vec![None; materials * materials],
        }
    }

    pub fn materials(&self) -> usize {
        self.n
    }

    /// Set the law of the pair (a, b) (and (b, a)); checked by [`crate::dem::World::new`].
    pub fn set(&mut self, a: usize, b: usize, law: ContactLaw) {
        assert!(a < self.n && b < self.n, "material id out of range");
        self.entries[a * self.n + b] = Some(law.clone());
        self.entries[b * self.n + a] = Some(law);
    }

    pub fn get(&self, a: usize, b: usize) -> Option<&ContactLaw> {
        if a < self.n && b < self.n {
            self.entries[a * self.n + b].as_ref()
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_maps_onto_the_slots_by_edem_convention() {
        let hertz = Interaction {
            restitution: 0.4,
            static_friction: 0.5,
            rolling_friction: 0.1,
            rolling_model: RollingModel::Epsd,
            rolling_damping_ratio: 0.3,
            friction_cap: Some(FrictionCap::AbsNormal),
            ..Default::default()
        };
        let law = hertz.law("it").unwrap();
        assert_eq!(law.normal, Normal::Hertz);
        assert_eq!(
            law.tangential,
            Tangential::Mindlin {
                friction: 0.5,
                load: FrictionLoad::AbsNormal,
                rescale: false
            }
        );
        assert_eq!(
            law.rolling,
            Rolling::ElasticPlastic {
                coefficient: 0.1,
                damping_ratio: 0.3,
                load: RollingLoad::Elastic
            }
        );
        let jkr = Interaction {
            surface_energy_j_m2: 2.0,
            adhesive_load: AdhesiveLoad::Thornton,
            rolling_model: RollingModel::Cdt,
            friction_cap: None,
            ..hertz.clone()
        };
        let law = jkr.law("it").unwrap();
        assert_eq!(
            law.normal,
            Normal::Jkr {
                surface_energy_j_m2: 2.0,
                load: AdhesiveLoad::Thornton,
                form: JkrForm::EdemV1,
            }
        );
        assert!(matches!(
            law.tangential,
            Tangential::Mindlin {
                load: FrictionLoad::Adhesive,
                ..
            }
        ));
        assert!(matches!(
            law.rolling,
            Rolling::ConstantTorque {
                load: RollingLoad::Adhesive,
                form: CdtForm::Edem,
                ..
            }
        ));
    }

    /// The defect this pins: `friction_cap` used to be ignored silently under JKR.
    #[test]
    fn friction_cap_under_jkr_is_refused_naming_the_field() {
        let it = Interaction {
            surface_energy_j_m2: 1.0,
            friction_cap: Some(FrictionCap::PositiveNormal),
            ..Default::default()
        };
        let e = it.law("interactions[0]").unwrap_err().to_string();
        assert!(e.contains("interactions[0].friction_cap"), "{e}");
        let e = Interaction {
            surface_energy_j_m2: -1.0,
            ..Default::default()
        }
        .law("it")
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("it.surface_energy_j_m2") && e.contains(">= 0"),
            "{e}"
        );
    }
}
