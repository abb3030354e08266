//! Building a tensile test: the model bond (scaled, sectioned, oriented) and the strip of one
//! seed with its clamps, bonds and initial velocities.

use crate::dem::bond::BondParams;
use crate::dem::{InteractionTable, ParticleInit, TimeStepRule, Vec3, World, WorldConfig};
use crate::lab::LabError;
use crate::lab::film::SheetSpec;
use crate::lab::kernel::runner::engine_err;

use super::measure::clamps_connected;
use super::spec::{PullDirection, TensileConfig};

impl TensileConfig {
    /// Bond parameters of the model: §6 scaling, the sheet's section factor on stiffnesses and
    /// strengths (see [`SheetSpec::section_factor`]), machine direction from `direction`, and the
    /// viscosity divided by `speedup` so that the viscous stress is the one of the physical speed.
    /// The strength seed, machine direction and film normal are the test's (a spec giving them is
    /// refused at parse time).
    pub fn model_bond(&self, sheet: &SheetSpec, seed: u64) -> BondParams {
        let mut b = self.scaling.bond(&self.bond);
        let c = sheet.section_factor();
        if c != 1.0 {
            b.normal_stiffness_n_m3 *= c;
            b.shear_stiffness_n_m3 *= c;
            b.critical_normal_stress_pa *= c;
            b.critical_shear_stress_pa *= c;
        }
        b.strength_seed = seed;
        b.machine_direction = match self.direction {
            PullDirection::Machine => [1.0, 0.0, 0.0],
            PullDirection::Transverse => [0.0, 1.0, 0.0],
        };
        b.film_normal = [0.0, 0.0, 1.0];
        if b.viscosity_pa_s > 0.0 {
            b.viscosity_pa_s /= self.speedup;
        }
        b
    }
}

/// The model of one seed, built and ready to pull.
pub struct Strip {
    pub world: World,
    pub lower: Vec<usize>,
    pub upper: Vec<usize>,
    pub bond: BondParams,
    pub bonds_formed: usize,
    pub gauge_length_m: f64,
    pub section_factor: f64,
}

/// Build the strip of one seed: sheet, clamps, bonds, initial velocities.
pub fn build_strip(cfg: &TensileConfig, seed: u64, threads: usize) -> Result<Strip, LabError> {
    let sheet = cfg.sheet_spec(seed);
    let model_bond = cfg.model_bond(&sheet, seed);
    let mut interaction = cfg.interaction.clone();
    interaction.bond = Some(model_bond.clone());
    let mut table = InteractionTable::new(1);
    table.set(0, 0, interaction.law("interaction").map_err(engine_err)?);
    let config = WorldConfig {
        gravity_m_s2: Vec3::new(-cfg.gravity_m_s2, 0.0, 0.0),
        time_step: TimeStepRule::Fraction(cfg.time_step_fraction),
        skin_m: cfg.skin_m,
        max_speed_m_s: WorldConfig::default()
            .max_speed_m_s
            .max(20.0 * cfg.simulated_speed_m_s()),
        threads,
    };
    let mut world = World::new(vec![cfg.material.clone()], table, config).map_err(engine_err)?;
    let lattice = sheet.generate();
    let cols = cfg.clamp_columns(&sheet);
    let nx = lattice.counts[0];
    let v = cfg.simulated_speed_m_s();
    let x_lo = sheet.radius_m + (cols as f64 - 1.0) * sheet.spacing_m();
    let x_hi = sheet.radius_m + (nx - cols) as f64 * sheet.spacing_m();
    let (mut lower, mut upper) = (Vec::new(), Vec::new());
    for (p, idx) in lattice.positions.iter().zip(&lattice.lattice_index) {
        let x = Vec3::new(p[0], p[1], p[2]);
        let mut init = ParticleInit::new(0, lattice.radius_m, x);
        if idx[0] < cols {
            init.kinematic = true;
        } else if idx[0] >= nx - cols {
            init.kinematic = true;
            init.velocity_m_s = Vec3::new(v, 0.0, 0.0);
        } else if cfg.affine_start {
            init.velocity_m_s = Vec3::new(v * (p[0] - x_lo) / (x_hi - x_lo), 0.0, 0.0);
        }
        let id = world.add_particle(init).map_err(engine_err)?;
        if idx[0] < cols {
            lower.push(id);
        } else if idx[0] >= nx - cols {
            upper.push(id);
        }
    }
    let bonds_formed = world.form_bonds().map_err(engine_err)?;
    Ok(Strip {
        world,
        lower,
        upper,
        bond: model_bond,
        bonds_formed,
        gauge_length_m: x_hi - x_lo,
        section_factor: sheet.section_factor(),
    })
}

impl Strip {
    /// Pull on the upper clamp (N, positive in tension) and on the lower clamp.
    pub fn jaw_forces(&self) -> (f64, f64) {
        jaw_forces(&self.world, &self.lower, &self.upper)
    }

    pub fn bond_energy_j(&self) -> f64 {
        bond_energy_j(&self.world, &self.bond)
    }

    pub fn connected(&self) -> bool {
        clamps_connected(
            self.world.particle_count(),
            self.world.bonds().map(|(a, b, _)| (a, b)),
            &self.lower,
            &self.upper,
        )
    }
}

/// Pull on the upper clamp particles (N, positive in tension) and on the lower ones.
pub fn jaw_forces(world: &World, lower: &[usize], upper: &[usize]) -> (f64, f64) {
    let upper = -upper.iter().map(|&i| world.contact_force(i).x).sum::<f64>();
    let lower = lower.iter().map(|&i| world.contact_force(i).x).sum::<f64>();
    (upper, lower)
}

/// Elastic energy stored in the intact bonds (J).
pub fn bond_energy_j(world: &World, bond: &BondParams) -> f64 {
    world
        .bonds()
        .map(|(_, _, s)| s.elastic_energy_j(bond))
        .sum()
}
