//! Materials and per-pair interaction parameters (physics.md §0.1, §1–§3), as the user writes them.
//!
//! Invariant: every optional part of an [`Interaction`] is off by default (`rolling_model = none`,
//! `surface_energy_j_m2 = 0`, `bond = None`, EDEM conventions), so a zero parameter reproduces the
//! plain Hertz–Mindlin contact bit for bit. Validation names the offending field.

use serde::{Deserialize, Serialize};

use super::DemError;
use super::bond::BondParams;

/// A particle or wall material. EDEM takes the shear modulus, not Young's modulus (physics.md §0.1).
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

    /// Rayleigh time step for a sphere of `radius_m` of this material (physics.md §5.2):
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

/// Rolling resistance model (physics.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RollingModel {
    #[default]
    None,
    /// Type A, constant directional torque (§2.1).
    Cdt,
    /// Type C, elastic–plastic spring–dashpot (§2.2).
    Epsd,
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

/// Normal force used by the Coulomb cap (§1.3 note a; §9 pitfall 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionCap {
    /// `μ_s · max(F_n, 0)` (default).
    #[default]
    PositiveNormal,
    /// `μ_s · |F_n|` (LIGGGHTS parity).
    AbsNormal,
}

/// Which normal load the Coulomb cap and the rolling law see under JKR cohesion (physics.md §3.1).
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

/// The contact parameters of one material pair. Wall–particle pairs use the same table.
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
    #[serde(default)]
    pub friction_cap: FrictionCap,
    /// Under JKR: the load of the Coulomb cap and of rolling resistance (`friction_cap` applies
    /// to Hertz contacts only).
    #[serde(default)]
    pub adhesive_load: AdhesiveLoad,
    /// Keep the magnitude of the tangential spring when projecting it onto the new contact plane
    /// (Luding 2008 eq. 17, LAMMPS; §1.3 step 1 option "rescale").
    #[serde(default)]
    pub tangential_rescale: bool,
    /// Bonded-particle parameters (§4); `None` = the pair never bonds.
    #[serde(default)]
    pub bond: Option<BondParams>,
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
            friction_cap: FrictionCap::PositiveNormal,
            adhesive_load: AdhesiveLoad::Repulsive,
            tangential_rescale: false,
            bond: None,
        }
    }
}

impl Interaction {
    pub fn validate(&self, field: &str) -> Result<(), DemError> {
        if !(self.restitution > 0.0 && self.restitution <= 1.0) {
            return Err(DemError::invalid(
                format!("{field}.restitution"),
                format!("must lie in (0, 1], got {}", self.restitution),
            ));
        }
        non_negative(&format!("{field}.static_friction"), self.static_friction)?;
        non_negative(&format!("{field}.rolling_friction"), self.rolling_friction)?;
        non_negative(
            &format!("{field}.rolling_damping_ratio"),
            self.rolling_damping_ratio,
        )?;
        non_negative(
            &format!("{field}.surface_energy_j_m2"),
            self.surface_energy_j_m2,
        )?;
        if let Some(b) = &self.bond {
            super::bond::validate(b, &format!("{field}.bond"))?;
        }
        Ok(())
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

fn non_negative(field: &str, v: f64) -> Result<(), DemError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(DemError::invalid(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

/// Symmetric table of [`Interaction`]s indexed by material id.
#[derive(Debug, Clone, Default)]
pub struct InteractionTable {
    n: usize,
    entries: Vec<Option<Interaction>>,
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

    /// Set the interaction of the pair (a, b) (and (b, a)).
    pub fn set(&mut self, a: usize, b: usize, interaction: Interaction) {
        assert!(a < self.n && b < self.n, "material id out of range");
        self.entries[a * self.n + b] = Some(interaction.clone());
        self.entries[b * self.n + a] = Some(interaction);
    }

    pub fn get(&self, a: usize, b: usize) -> Option<&Interaction> {
        if a < self.n && b < self.n {
            self.entries[a * self.n + b].as_ref()
        } else {
            None
        }
    }
}
