//! The walls of the heap experiments: their materials and contact with the grains as a spec
//! states them (`[walls.funnel]`, `[walls.base]`), and the base plate and upright cylinders the
//! apparatus is built of.

use serde::{Deserialize, Serialize};

use crate::dem::{DampingModel, Interaction, Material, RollingModel, Vec3, Wall, WallShape};
use crate::lab::LabError;

use super::range::SURFACE_ENERGY_J_M2;
use super::runner::engine_err;
use super::scaling::ParticleScaling;

/// A wall's material and its interaction with the grains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallContact {
    pub density_kg_m3: f64,
    pub shear_modulus_pa: f64,
    pub poisson: f64,
    pub restitution: f64,
    pub static_friction: f64,
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    /// JKR surface energy with the grains at the reference size (J/m²).
    pub surface_energy_j_m2: f64,
    /// LAMMPS-equivalent options, as in [`crate::lab::soil::SoilLayer`]: the dashpot and the sds
    /// rolling spring and dashpot (model size), the tangential spring's rescale.
    #[serde(default, skip_serializing_if = "DampingModel::is_restitution")]
    pub damping_model: DampingModel,
    #[serde(default, skip_serializing_if = "crate::lab::soil::is_zero")]
    pub rolling_stiffness_n_m: f64,
    #[serde(default, skip_serializing_if = "crate::lab::soil::is_zero")]
    pub rolling_damping_n_s_m: f64,
    #[serde(default, skip_serializing_if = "crate::lab::soil::is_false")]
    pub tangential_rescale: bool,
}

impl WallContact {
    /// Funnel/cylinder: smooth steel-like wall (assumption).
    pub fn funnel_default() -> Self {
        WallContact {
            density_kg_m3: 7800.0,
            shear_modulus_pa: 7e10,
            poisson: 0.3,
            restitution: 0.5,
            static_friction: 0.3,
            rolling_friction: 0.05,
            rolling_model: RollingModel::Epsd,
            surface_energy_j_m2: 0.0,
            damping_model: DampingModel::Restitution,
            rolling_stiffness_n_m: 0.0,
            rolling_damping_n_s_m: 0.0,
            tangential_rescale: false,
        }
    }

    /// Base plate: rough, so the first layer sticks (docs/physics.md §7.1, §9.1).
    pub fn base_default() -> Self {
        WallContact {
            restitution: 0.3,
            static_friction: 0.9,
            rolling_friction: 0.3,
            ..Self::funnel_default()
        }
    }

    pub fn validate(&self, field: &str) -> Result<(), LabError> {
        self.material().validate(field).map_err(engine_err)?;
        SURFACE_ENERGY_J_M2.check(
            &format!("{field}.surface_energy_j_m2"),
            self.surface_energy_j_m2,
        )?;
        self.interaction(&ParticleScaling::identity())
            .validate(field)
            .map_err(engine_err)?;
        Ok(())
    }

    pub fn material(&self) -> Material {
        Material {
            density_kg_m3: self.density_kg_m3,
            shear_modulus_pa: self.shear_modulus_pa,
            poisson: self.poisson,
        }
    }

    /// Interaction with grains at model size (γ scaled, docs/physics.md §6).
    pub fn interaction(&self, scaling: &ParticleScaling) -> Interaction {
        GrainContact {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            rolling_model: self.rolling_model,
            surface_energy_j_m2: self.surface_energy_j_m2,
        }
        .interaction(scaling)
        .with_lammps_options(
            self.damping_model,
            self.rolling_stiffness_n_m,
            self.rolling_damping_n_s_m,
            self.tangential_rescale,
        )
    }
}

/// The contact of grains with a wall or with grains of another material as the paper's Table 1
/// states it: restitution, sliding and rolling friction, and the JKR surface energy at the
/// reference size (J/m²), with the default EPSD rolling damping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainContact {
    pub restitution: f64,
    pub static_friction: f64,
    /// The paper's "kinetic friction", read as rolling friction (docs/physics.md §0.1).
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    /// JKR surface energy at the reference size (J/m²; × scaling_factor in the model).
    pub surface_energy_j_m2: f64,
}

impl GrainContact {
    /// The interaction at model size (γ scaled, docs/physics.md §6).
    pub fn interaction(&self, scaling: &ParticleScaling) -> Interaction {
        Interaction {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            rolling_model: self.rolling_model,
            rolling_damping_ratio: crate::lab::soil::DEFAULT_ROLLING_DAMPING_RATIO,
            surface_energy_j_m2: scaling.surface_energy(self.surface_energy_j_m2),
            ..Default::default()
        }
    }
}

/// The funnel (or cylinder) wall and the base plate of a heap experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallsSpec {
    pub funnel: WallContact,
    pub base: WallContact,
}

impl Default for WallsSpec {
    fn default() -> Self {
        WallsSpec {
            funnel: WallContact::funnel_default(),
            base: WallContact::base_default(),
        }
    }
}

impl WallsSpec {
    pub fn validate(&self) -> Result<(), LabError> {
        self.funnel.validate("walls.funnel")?;
        self.base.validate("walls.base")
    }
}

/// The base plate z = 0, facing up.
pub fn base_plate(material: usize) -> Wall {
    Wall {
        shape: WallShape::Plane {
            point_m: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
        },
        material,
        velocity_m_s: Vec3::zeros(),
    }
}

/// An upright cylinder on the axis, its bottom at `bottom_z_m`.
pub fn upright_cylinder(bottom_z_m: f64, radius_m: f64, height_m: f64, material: usize) -> Wall {
    Wall {
        shape: WallShape::Cylinder {
            center_m: [0.0, 0.0, bottom_z_m],
            axis: [0.0, 0.0, 1.0],
            radius_m,
            height_m,
        },
        material,
        velocity_m_s: Vec3::zeros(),
    }
}
