//! Particle state as a structure of arrays (docs/physics.md §0 for units and signs).
//!
//! Every array is indexed by *slot*, the storage position. Slots follow the cell order of the last
//! neighbour-list rebuild ([`super::neighbour`] permutes them), so particles that touch sit close
//! in memory. Particle *ids* are insertion order and never change: `slot_of[id]` is the current
//! slot, `id_of[slot]` its inverse. Everything outside the engine talks in ids.

use super::Vec3;

/// The particles of a [`super::World`], one entry per slot in each array.
#[derive(Debug, Default)]
pub(crate) struct Particles {
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub omega: Vec<Vec3>,
    /// Contact (and bond) force and torque of the last force evaluation, gravity excluded.
    pub force: Vec<Vec3>,
    pub torque: Vec<Vec3>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    /// Moment of inertia of a solid sphere, `0.4 m R²`.
    pub inertia: Vec<f64>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    /// `I + m R²`, the sphere's share of the rolling inertia `I_r` of docs/physics.md §2.2 (fixed per
    /// particle, so the pair kernel need not recompute it for every contact).
    pub roll: Vec<f64>,
    pub mat: Vec<u16>,
    /// Velocity prescribed: the integrator does not kick it (forces are still recorded).
    pub kinematic: Vec<bool>,
    pub id_of: Vec<u32>,
    pub slot_of: Vec<u32>,
    /// Position at the last rebuild, for the Verlet-skin displacement test.
    pub pos_ref: Vec<Vec3>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Append a sphere of `mass` (kg); returns its id (= its slot until the next rebuild).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        material: u16,
        radius: f64,
        mass: f64,
        position: Vec3,
        velocity: Vec3,
        angular_velocity: Vec3,
        kinematic: bool,
    ) -> usize {
        let id = self.slot_of.len();
        let slot = self.pos.len() as u32;
        let inertia = 0.4 * mass * radius * radius;
        self.pos.push(position);
        self.vel.push(velocity);
        self.omega.push(angular_velocity);
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(inertia);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia.push(1.0 / inertia);
        self.roll.push(inertia + mass * radius * radius);
        self.mat.push(material);
        self.kinematic.push(kinematic);
        self.id_of.push(id as u32);
        self.slot_of.push(slot);
        self.pos_ref.push(position);
        id
    }

    /// Reorder every array by `perm` (`perm[new] = old`), update `slot_of`, and take the new
    /// positions as the skin reference.
    pub fn permute(&mut self, perm: &[u32]) {
        fn apply<T: Copy>(v: &mut Vec<T>, perm: &[u32]) {
            *v = perm.iter().map(|&o| v[o as usize]).collect();
        }
        apply(&mut self.pos, perm);
        apply(&mut self.vel, perm);
        apply(&mut self.omega, perm);
        apply(&mut self.force, perm);
        apply(&mut self.torque, perm);
        apply(&mut self.radius, perm);
        apply(&mut self.mass, perm);
        apply(&mut self.inertia, perm);
        apply(&mut self.inv_mass, perm);
        apply(&mut self.inv_inertia, perm);
        apply(&mut self.roll, perm);
        apply(&mut self.mat, perm);
        apply(&mut self.kinematic, perm);
        apply(&mut self.id_of, perm);
        for (s, &id) in self.id_of.iter().enumerate() {
            self.slot_of[id as usize] = s as u32;
        }
        self.pos_ref.clear();
        self.pos_ref.extend_from_slice(&self.pos);
    }

    #[inline]
    pub fn slot(&self, id: usize) -> usize {
        self.slot_of[id] as usize
    }

    /// `v` (slot order) gathered into id order.
    pub fn by_id<T: Copy>(&self, v: &[T]) -> Vec<T> {
        self.slot_of.iter().map(|&s| v[s as usize]).collect()
    }

    pub fn max_radius(&self) -> f64 {
        self.radius.iter().cloned().fold(0.0, f64::max)
    }

    /// Translational + rotational kinetic energy of the free (non-kinematic) particles, J.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.len())
            .filter(|&s| !self.kinematic[s])
            .map(|s| {
                0.5 * self.mass[s] * self.vel[s].norm_squared()
                    + 0.5 * self.inertia[s] * self.omega[s].norm_squared()
            })
            .sum()
    }
}
