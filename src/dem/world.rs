//! The [`World`]: what a simulation is made of, and the order of one step. Each part lives in its
//! own module (read them in this order):
//!
//! | module | job |
//! | --- | --- |
//! | `state` | particles as structure of arrays, slot ↔ id |
//! | `neighbour` | cell-sorted Verlet pair list with contact histories (Verlet skin) |
//! | `forces` | pair and wall kernels, their thread schedule, wall reactions |
//! | `integrator` | velocity Verlet, Rayleigh/bond time step (docs/physics.md §5) |
//! | `guards` | settings refused up front, divergence test after each step |
//!
//! One step ([`World::step`], docs/physics.md §5.1): half kick + drift → move walls → rebuild the
//! pair list if the skin is used up → forces → half kick + divergence guard.
//!
//! Invariants:
//! - Particle ids are insertion order and never change; every public accessor takes or returns
//!   ids/input order (storage slots are an internal detail of `state`).
//! - A listed pair is oriented by id, so its history keeps its sign across reorderings.
//! - Every particle's force is summed in the same order whatever the thread count, so results are
//!   bit-identical for any thread count (`forces`).

use std::collections::BTreeSet;

use super::bond::{self, PairKinematics};
use super::contact::PairLaw;
use rayon::prelude::*;

use super::forces::{self, ForceContext, Reduce, Schedule};
use super::guards;
use super::integrator::{self, Kick, KickInputs};
pub use super::integrator::{MAX_TIME_STEP_FRACTION, TimeStepRule};
use super::law::ContactLaw;
use super::material::{InteractionTable, Material};
use super::neighbour::{self, BONDED, PairList};
use super::state::Particles;
use super::wall::{Wall, WallGeom, WallSlot};
use super::{DemError, Vec3};

/// Global settings of a [`World`].
#[derive(Debug, Clone)]
pub struct WorldConfig {
    pub gravity_m_s2: Vec3,
    pub time_step: TimeStepRule,
    /// Verlet skin (m); default half the largest radius.
    pub skin_m: Option<f64>,
    /// A particle faster than this stops the run as diverged.
    pub max_speed_m_s: f64,
    /// Threads for contact evaluation (1 = serial).
    pub threads: usize,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            gravity_m_s2: Vec3::new(0.0, 0.0, -9.81),
            time_step: TimeStepRule::Fraction(0.2),
            skin_m: None,
            max_speed_m_s: 100.0,
            threads: 1,
        }
    }
}

/// A particle to add. `kinematic`: its velocity is prescribed (forces are still recorded).
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleInit {
    pub material: usize,
    pub radius_m: f64,
    pub position_m: Vec3,
    pub velocity_m_s: Vec3,
    pub angular_velocity_rad_s: Vec3,
    pub kinematic: bool,
}

impl ParticleInit {
    /// A free particle at rest.
    pub fn new(material: usize, radius_m: f64, position_m: Vec3) -> Self {
        ParticleInit {
            material,
            radius_m,
            position_m,
            velocity_m_s: Vec3::zeros(),
            angular_velocity_rad_s: Vec3::zeros(),
            kinematic: false,
        }
    }
}

/// What the observer of [`World::run_for`] tells the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    Stop,
}

/// Why [`World::run_for`] returned.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    Completed,
    Cancelled,
    Diverged {
        particle: usize,
        time_s: f64,
        error: DemError,
    },
}

impl StopReason {
    /// `Err` for a diverged run, `Ok(completed?)` otherwise.
    pub fn into_result(self) -> Result<bool, DemError> {
        match self {
            StopReason::Completed => Ok(true),
            StopReason::Cancelled => Ok(false),
            StopReason::Diverged { error, .. } => Err(error),
        }
    }
}

/// The DEM world. See the module header for its parts and invariants and [`crate::dem`] for an
/// example.
pub struct World {
    materials: Vec<Material>,
    table: InteractionTable,
    /// Precomputed contact law of each material pair, index `a · nmat + b`.
    laws: Vec<PairLaw>,
    nmat: usize,
    config: WorldConfig,
    /// Materials in use by particles / by walls (their interactions have been checked).
    particle_material: Vec<bool>,
    wall_material: Vec<bool>,

    p: Particles,
    walls: Vec<WallSlot>,
    list: PairList,
    sched: Schedule,

    dt: Option<f64>,
    skin: f64,
    /// Extra interaction range beyond touching (JKR, §3.1), fixed by [`World::prepare`].
    range_extra: f64,
    /// Extra search range while bonds are being formed (§4.1).
    bond_gap: f64,
    time_s: f64,
    steps: u64,
    rebuilds: u64,
    needs_rebuild: bool,
    forces_valid: bool,
    bonds: usize,
    broken: BTreeSet<(u32, u32)>,
    /// Shared so that [`World::step`] can run the whole step inside it (see there).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

impl World {
    /// A world with `materials` (ids = positions in the vector) and their interaction table.
    /// Pairs are checked when a material is first used (a particle or wall of it is added).
    pub fn new(
        materials: Vec<Material>,
        table: InteractionTable,
        config: WorldConfig,
    ) -> Result<World, DemError> {
        for (k, m) in materials.iter().enumerate() {
            m.validate(&format!("materials[{k}]"))?;
        }
        let nmat = materials.len();
        if table.materials() != nmat {
            return Err(DemError::invalid(
                "interactions",
                format!("table has {} materials, expected {nmat}", table.materials()),
            ));
        }
        if nmat > u16::MAX as usize {
            return Err(DemError::invalid("materials", "too many materials"));
        }
        let mut laws = Vec::with_capacity(nmat * nmat);
        for a in 0..nmat {
            for b in 0..nmat {
                let law = match table.get(a, b) {
                    Some(law) => {
                        law.validate(&format!("interactions[{a},{b}]"))?;
                        PairLaw::new(&materials[a], &materials[b], law)
                    }
                    // Never evaluated: a material pair without a law is refused when both
                    // materials come into use (`use_material`).
                    None => PairLaw::new(
                        &materials[a],
                        &materials[b],
                        &ContactLaw::hertz_mindlin(1.0, 0.0),
                    ),
                };
                laws.push(law);
            }
        }
        guards::validate_config(&config)?;
        let pool = if config.threads > 1 {
            Some(std::sync::Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(config.threads)
                    .build()
                    .map_err(|e| DemError::invalid("threads", e.to_string()))?,
            ))
        } else {
            None
        };
        Ok(World {
            particle_material: vec![false; nmat],
            wall_material: vec![false; nmat],
            materials,
            table,
            laws,
            nmat,
            config,
            p: Particles::default(),
            walls: vec![],
            list: PairList::new(),
            sched: Schedule::default(),
            dt: None,
            skin: 0.0,
            range_extra: 0.0,
            bond_gap: 0.0,
            time_s: 0.0,
            steps: 0,
            rebuilds: 0,
            needs_rebuild: true,
            forces_valid: false,
            bonds: 0,
            broken: BTreeSet::new(),
            pool,
        })
    }

    /// Register material `m` as used by a particle (`by_particle`) or a wall, checking that the
    /// interactions it needs exist: particle–particle and particle–wall pairs (walls never meet).
    fn use_material(&mut self, m: usize, by_particle: bool, field: &str) -> Result<(), DemError> {
        if m >= self.nmat {
            return Err(DemError::invalid(
                field,
                format!("unknown material id {m} ({} materials)", self.nmat),
            ));
        }
        let known = if by_particle {
            self.particle_material[m]
        } else {
            self.wall_material[m]
        };
        if known {
            return Ok(());
        }
        for other in 0..self.nmat {
            let needed = self.particle_material[other]
                || (by_particle && (other == m || self.wall_material[other]));
            if needed && self.table.get(m, other).is_none() {
                return Err(DemError::invalid(
                    "interactions",
                    format!("missing interaction for material pair ({m}, {other})"),
                ));
            }
        }
        if by_particle {
            self.particle_material[m] = true;
        } else {
            self.wall_material[m] = true;
        }
        Ok(())
    }
    /// Add a particle; returns its id (insertion order).
    pub fn add_particle(&mut self, p: ParticleInit) -> Result<usize, DemError> {
        let id = self.p.slot_of.len();
        let field = format!("particles[{id}]");
        guards::validate_particle(
            &field,
            p.radius_m,
            [
                ("position_m", p.position_m),
                ("velocity_m_s", p.velocity_m_s),
                ("angular_velocity_rad_s", p.angular_velocity_rad_s),
            ],
        )?;
        self.use_material(p.material, true, &format!("{field}.material"))?;
        let m = &self.materials[p.material];
        if let Some(dt) = self.dt {
            let limit = MAX_TIME_STEP_FRACTION * m.rayleigh_time_step_s(p.radius_m);
            if dt > limit {
                return Err(DemError::invalid(
                    format!("{field}.radius_m"),
                    format!(
                        "the running time step {dt:e} s exceeds this particle's stable limit {limit:e} s"
                    ),
                ));
            }
        }
        let mass = 4.0 / 3.0 * std::f64::consts::PI * p.radius_m.powi(3) * m.density_kg_m3;
        self.p.push(
            p.material as u16,
            p.radius_m,
            mass,
            p.position_m,
            p.velocity_m_s,
            p.angular_velocity_rad_s,
            p.kinematic,
        );
        self.needs_rebuild = true;
        self.forces_valid = false;
        Ok(id)
    }

    /// Add a wall; returns its id (insertion order, never reused).
    pub fn add_wall(&mut self, wall: Wall) -> Result<usize, DemError> {
        let id = self.walls.len();
        let field = format!("walls[{id}]");
        let geom = WallGeom::new(&wall.shape, &field)?;
        if !wall.velocity_m_s.iter().all(|x| x.is_finite()) {
            return Err(DemError::invalid(
                format!("{field}.velocity_m_s"),
                "must be finite",
            ));
        }
        self.use_material(wall.material, false, &format!("{field}.material"))?;
        self.walls.push(WallSlot {
            wall,
            geom,
            active: true,
            force: Vec3::zeros(),
            torque: Vec3::zeros(),
            moved_m: 0.0,
        });
        self.needs_rebuild = true;
        self.forces_valid = false;
        Ok(id)
    }

    /// Deactivate a wall for good (e.g. open a funnel outlet); its id stays valid.
    pub fn remove_wall(&mut self, wall: usize) {
        if let Some(w) = self.walls.get_mut(wall) {
            w.active = false;
            w.force = Vec3::zeros();
            w.torque = Vec3::zeros();
            self.needs_rebuild = true;
            self.forces_valid = false;
        }
    }

    pub fn set_wall_velocity(&mut self, wall: usize, velocity_m_s: Vec3) {
        if let Some(w) = self.walls.get_mut(wall) {
            w.wall.velocity_m_s = velocity_m_s;
        }
    }
    /// The Rayleigh-based stable limit for the particles present (s), before any fraction:
    /// `min T_R` over particles (docs/physics.md §5.2), or `None` without particles.
    pub fn rayleigh_time_step_s(&self) -> Option<f64> {
        integrator::rayleigh_time_step_s(&self.p, &self.materials)
    }

    fn choose_time_step(&self) -> Result<f64, DemError> {
        let t_r = self.rayleigh_time_step_s().unwrap_or(f64::INFINITY);
        let t_b = if self.bonds == 0 {
            None
        } else {
            integrator::bond_time_step_s(&self.p, &self.list.pairs, &self.list.hist, &self.laws)
        };
        integrator::choose_time_step(self.config.time_step, t_r, t_b.unwrap_or(f64::INFINITY))
    }

    /// Fix the time step, build the neighbour list and compute the initial forces. Called by the
    /// first [`World::step`]; call it directly to read [`World::time_step_s`] before running.
    pub fn prepare(&mut self) -> Result<(), DemError> {
        if self.dt.is_none() {
            self.dt = Some(self.choose_time_step()?);
            let r_max = self.p.max_radius();
            self.skin = self.config.skin_m.unwrap_or(0.5 * r_max);
            let mut range: f64 = 0.0;
            for a in 0..self.nmat {
                for b in 0..self.nmat {
                    if self.particle_material[a]
                        && (self.particle_material[b] || self.wall_material[b])
                    {
                        range = range.max(self.laws[a * self.nmat + b].range_m(r_max));
                    }
                }
            }
            self.range_extra = range;
        }
        if self.needs_rebuild {
            self.rebuild();
        }
        if !self.forces_valid {
            self.compute_forces();
        }
        Ok(())
    }

    /// One velocity-Verlet step (kick–drift–kick, §5.1): forces of step n+1 use the full-step
    /// positions and the half-step velocities.
    ///
    /// With several threads the whole step runs inside the thread pool: the parallel phases
    /// (first kick + drift, forces, final kick) then fork from a pool thread, which works on
    /// its own share at once, instead of each phase being injected from the caller's thread,
    /// which sleeps until the pool is done and must be woken (three cross-thread hand-overs
    /// per step, on two cores a third thread that competes with the workers for a core). Not a
    /// bit changes: the same work, in the same order per particle.
    pub fn step(&mut self) -> Result<(), DemError> {
        match self.pool.clone() {
            Some(pool) => pool.install(|| self.step_here()),
            None => self.step_here(),
        }
    }

    /// `n` steps ([`World::step`]), stopping at the first error. With several threads they run
    /// in one hand-over to the pool instead of one per step: each `install` from outside the
    /// pool wakes a worker and then blocks the caller on a latch that the worker must set and
    /// the caller be woken from, twice per step (~20 µs of a ~1.6 ms step measured under load,
    /// outside the step's own work). The same steps in the same order, so the same bits.
    pub fn step_n(&mut self, n: u64) -> Result<(), DemError> {
        match self.pool.clone() {
            Some(pool) => pool.install(|| (0..n).try_for_each(|_| self.step_here())),
            None => (0..n).try_for_each(|_| self.step_here()),
        }
    }

    /// [`World::step`] on the current thread.
    fn step_here(&mut self) -> Result<(), DemError> {
        self.prepare()?;
        let dt = self.dt.unwrap_or(0.0);
        let g = self.config.gravity_m_s2;
        let max_d2 = integrator::kick_drift(&mut self.p, dt, g, self.pool.as_deref());
        let mut max_wall: f64 = 0.0;
        for w in &mut self.walls {
            if w.active {
                let d = dt * w.wall.velocity_m_s;
                w.geom.translate(d);
                w.moved_m += d.norm();
                max_wall = max_wall.max(w.moved_m);
            }
        }
        if neighbour::needs_rebuild(max_d2.sqrt(), max_wall, self.skin) {
            self.needs_rebuild = true;
        }
        if self.needs_rebuild {
            self.rebuild();
        }
        let bad = self.forces_and_kick(dt, g);
        self.steps += 1;
        self.time_s = self.steps as f64 * dt;
        if let Some((id, why)) = bad {
            let s = self.p.slot(id as usize);
            return Err(guards::diverged(
                id,
                why,
                self.time_s,
                self.steps,
                self.p.vel[s].norm(),
                self.config.max_speed_m_s,
            ));
        }
        Ok(())
    }

    /// Run for `duration_s` (rounded to whole steps), calling `observer` every `every_steps`
    /// steps and after the last one; the observer can stop the run (→ `Cancelled`).
    pub fn run_for(
        &mut self,
        duration_s: f64,
        every_steps: u64,
        mut observer: impl FnMut(&World) -> Control,
    ) -> Result<StopReason, DemError> {
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(DemError::invalid(
                "duration_s",
                format!("must be >= 0, got {duration_s}"),
            ));
        }
        self.prepare()?;
        let dt = self.dt.unwrap_or(1.0);
        let n = (duration_s / dt).round() as u64;
        let every = every_steps.max(1);
        let mut k = 0;
        while k < n {
            // Up to the next observer call, in one hand-over to the pool (`step_n`).
            let m = (every - k % every).min(n - k);
            if let Err(e) = self.step_n(m) {
                return Ok(match e {
                    DemError::Diverged {
                        particle, time_s, ..
                    } => StopReason::Diverged {
                        particle,
                        time_s,
                        error: e,
                    },
                    other => return Err(other),
                });
            }
            k += m;
            if observer(self) == Control::Stop {
                return Ok(StopReason::Cancelled);
            }
        }
        Ok(StopReason::Completed)
    }

    /// Rebuild the pair list (particles are re-sorted) and re-plan the thread schedule.
    fn rebuild(&mut self) {
        self.rebuilds += 1;
        let reach = self.skin + self.range_extra + self.bond_gap;
        self.list
            .rebuild(&mut self.p, &mut self.walls, self.nmat, reach);
        self.sched
            .plan(&mut self.list, self.p.len(), self.config.threads);
        self.needs_rebuild = false;
    }

    /// Forces of the current state ([`forces::compute`]), then collect the bonds that broke.
    fn compute_forces(&mut self) {
        self.evaluate_forces(Reduce::Now);
    }

    fn evaluate_forces(&mut self, reduce: Reduce) {
        let ctx = ForceContext {
            laws: &self.laws,
            dt: self.dt.unwrap_or(0.0),
            range_extra: self.range_extra,
            pool: self.pool.as_deref(),
        };
        forces::compute(
            &ctx,
            &mut self.p,
            &mut self.list,
            &mut self.walls,
            &mut self.sched,
            reduce,
        );
        self.collect_broken_bonds();
        self.forces_valid = true;
    }

    /// The second half of a step: forces, then the final half kick and the divergence guard.
    /// With several threads the boundary reduction of the forces runs inside the kick's parallel
    /// region, each thread summing the boundary particles of a slot range of its own
    /// ([`forces::Schedule::kick_bounds`]) before kicking that range — no serial reduction, one fork–join fewer, and the same bits (each particle's
    /// sum and kick are the same arithmetic whichever thread does them).
    fn forces_and_kick(&mut self, dt: f64, g: Vec3) -> guards::Fault {
        let max_speed = self.config.max_speed_m_s;
        let nt = self.sched.bounds().len() - 1;
        if self.pool.is_none() || nt < 2 {
            self.compute_forces();
            return integrator::kick(&mut self.p, dt, g, max_speed, self.pool.as_deref());
        }
        self.evaluate_forces(Reduce::Later);
        // Checked just above; `?` only keeps the borrow short.
        let pool = self.pool.as_deref()?;
        let kick = Kick::new(dt, g, max_speed);
        let n = self.p.len();
        let p = &mut self.p;
        let fixed = KickInputs {
            pos: &p.pos[..n],
            inv_mass: &p.inv_mass[..n],
            inv_inertia: &p.inv_inertia[..n],
            kinematic: &p.kinematic[..n],
            id_of: &p.id_of[..n],
        };
        let (sched, list) = (&self.sched, &self.list);
        let bounds = sched.kick_bounds();
        // One task per thread range: (lo, force, torque, vel, omega) of that range.
        type Range<'a> = (
            usize,
            &'a mut [Vec3],
            &'a mut [Vec3],
            &'a mut [Vec3],
            &'a mut [Vec3],
        );
        let mut tasks: Vec<Range<'_>> = Vec::with_capacity(nt);
        let (mut f, mut q) = (&mut p.force[..n], &mut p.torque[..n]);
        let (mut v, mut w) = (&mut p.vel[..n], &mut p.omega[..n]);
        for t in 0..nt {
            let len = bounds[t + 1] - bounds[t];
            let (f0, f1) = std::mem::take(&mut f).split_at_mut(len);
            let (q0, q1) = std::mem::take(&mut q).split_at_mut(len);
            let (v0, v1) = std::mem::take(&mut v).split_at_mut(len);
            let (w0, w1) = std::mem::take(&mut w).split_at_mut(len);
            (f, q, v, w) = (f1, q1, v1, w1);
            tasks.push((bounds[t], f0, q0, v0, w0));
        }
        pool.install(|| {
            tasks
                .into_par_iter()
                .map(|(lo, f, q, v, w)| {
                    forces::reduce_boundary(sched, list, lo, f, q);
                    kick.apply(&fixed, lo, f, q, v, w)
                })
                .reduce(|| None, guards::first)
        })
    }

    fn collect_broken_bonds(&mut self) {
        if self.bonds > 0 {
            for (pr, h) in self.list.pairs.iter().zip(self.list.hist.iter_mut()) {
                if h.bond_broken {
                    h.bond_broken = false;
                    self.bonds -= 1;
                    self.broken
                        .insert((self.p.id_of[pr.i as usize], self.p.id_of[pr.j as usize]));
                }
            }
        }
    }

    /// Form bonds (docs/physics.md §4.1) between every pair of bondable materials that
    /// [`bond::form`] accepts now, with the search range enlarged by [`bond::formation_gap_m`].
    /// Pairs that broke before never re-form. Returns the number of new bonds.
    pub fn form_bonds(&mut self) -> Result<usize, DemError> {
        self.prepare()?;
        let r_max = self.p.max_radius();
        let gap = self
            .laws
            .iter()
            .filter_map(|l| l.bond.as_ref())
            .map(|b| bond::formation_gap_m(b, r_max, r_max))
            .fold(0.0, f64::max);
        self.bond_gap = gap;
        self.rebuild();
        self.bond_gap = 0.0;
        let mut formed = 0;
        for (pr, h) in self.list.pairs.iter().zip(self.list.hist.iter_mut()) {
            let law = &self.laws[pr.law as usize];
            let Some(params) = &law.bond else { continue };
            let key = (self.p.id_of[pr.i as usize], self.p.id_of[pr.j as usize]);
            if h.bond.is_some() || self.broken.contains(&key) {
                continue;
            }
            let (i, j) = (pr.i as usize, pr.j as usize);
            let d = self.p.pos[i] - self.p.pos[j];
            let dist = d.norm();
            if dist <= 0.0 {
                continue;
            }
            let kin = PairKinematics {
                normal: d / dist,
                distance_m: dist,
                radius_i_m: self.p.radius[i],
                radius_j_m: self.p.radius[j],
                velocity_i_m_s: self.p.vel[i],
                velocity_j_m_s: self.p.vel[j],
                angular_velocity_i_rad_s: self.p.omega[i],
                angular_velocity_j_rad_s: self.p.omega[j],
                mass_i_kg: self.p.mass[i],
                mass_j_kg: self.p.mass[j],
                id_i: self.p.id_of[i] as usize,
                id_j: self.p.id_of[j] as usize,
            };
            if let Some(state) = bond::form(params, &kin) {
                h.bond = Some(Box::new(state));
                formed += 1;
            }
        }
        for (f, h) in self.list.flags.iter_mut().zip(&self.list.hist) {
            if h.bond.is_some() {
                *f |= BONDED;
            }
        }
        self.bonds += formed;
        if formed > 0 {
            let dt = self.choose_time_step()?;
            self.dt = Some(match self.config.time_step {
                TimeStepRule::Fraction(_) => dt.min(self.dt.unwrap_or(dt)),
                TimeStepRule::Fixed(_) => dt,
            });
        }
        self.compute_forces();
        Ok(formed)
    }

    /// Reject explicit particles overlapping by more than `max_fraction` of the smaller radius.
    /// `name(id)` gives the field path reported for a particle (e.g. `particles[3]`).
    pub fn check_overlaps(
        &mut self,
        max_fraction: f64,
        name: impl Fn(usize) -> String,
    ) -> Result<(), DemError> {
        self.prepare()?;
        for pr in &self.list.pairs {
            let (i, j) = (pr.i as usize, pr.j as usize);
            let delta =
                self.p.radius[i] + self.p.radius[j] - (self.p.pos[i] - self.p.pos[j]).norm();
            let rmin = self.p.radius[i].min(self.p.radius[j]);
            if delta > max_fraction * rmin {
                let (a, b) = (self.p.id_of[i] as usize, self.p.id_of[j] as usize);
                return Err(DemError::invalid(
                    name(a),
                    format!(
                        "overlaps {} by {:.3} % of its radius (at most {} % allowed)",
                        name(b),
                        100.0 * delta / rmin,
                        100.0 * max_fraction
                    ),
                ));
            }
        }
        Ok(())
    }

    // ----------------------------------------------------------------------------------------
    // accessors (ids / input order)

    pub fn particle_count(&self) -> usize {
        self.p.slot_of.len()
    }
    pub fn wall_count(&self) -> usize {
        self.walls.len()
    }
    fn slot(&self, id: usize) -> usize {
        self.p.slot(id)
    }
    pub fn position(&self, id: usize) -> Vec3 {
        self.p.pos[self.slot(id)]
    }
    pub fn velocity(&self, id: usize) -> Vec3 {
        self.p.vel[self.slot(id)]
    }
    pub fn angular_velocity(&self, id: usize) -> Vec3 {
        self.p.omega[self.slot(id)]
    }
    pub fn radius(&self, id: usize) -> f64 {
        self.p.radius[self.slot(id)]
    }
    pub fn mass(&self, id: usize) -> f64 {
        self.p.mass[self.slot(id)]
    }
    pub fn material(&self, id: usize) -> usize {
        self.p.mat[self.slot(id)] as usize
    }
    pub fn is_kinematic(&self, id: usize) -> bool {
        self.p.kinematic[self.slot(id)]
    }
    /// Total contact (and bond) force on the particle at the last force evaluation, gravity excluded.
    pub fn contact_force(&self, id: usize) -> Vec3 {
        self.p.force[self.slot(id)]
    }
    pub fn contact_torque(&self, id: usize) -> Vec3 {
        self.p.torque[self.slot(id)]
    }
    pub fn positions(&self) -> Vec<Vec3> {
        self.p.by_id(&self.p.pos)
    }
    pub fn velocities(&self) -> Vec<Vec3> {
        self.p.by_id(&self.p.vel)
    }
    pub fn angular_velocities(&self) -> Vec<Vec3> {
        self.p.by_id(&self.p.omega)
    }
    pub fn radii(&self) -> Vec<f64> {
        self.p.by_id(&self.p.radius)
    }
    pub fn masses(&self) -> Vec<f64> {
        self.p.by_id(&self.p.mass)
    }
    pub fn contact_forces(&self) -> Vec<Vec3> {
        self.p.by_id(&self.p.force)
    }
    pub fn set_velocity(&mut self, id: usize, v: Vec3) {
        let s = self.slot(id);
        self.p.vel[s] = v;
    }
    pub fn set_angular_velocity(&mut self, id: usize, w: Vec3) {
        let s = self.slot(id);
        self.p.omega[s] = w;
    }
    pub fn set_kinematic(&mut self, id: usize, kinematic: bool) {
        let s = self.slot(id);
        self.p.kinematic[s] = kinematic;
    }
    /// Move a particle (forces a neighbour-list rebuild).
    pub fn set_position(&mut self, id: usize, x: Vec3) {
        let s = self.slot(id);
        self.p.pos[s] = x;
        self.needs_rebuild = true;
        self.forces_valid = false;
    }
    /// Kinetic energy (translational + rotational) of the free (non-kinematic) particles, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.p.kinetic_energy()
    }
    /// Force the particles exert on the wall (N), at the last force evaluation.
    pub fn wall_force(&self, wall: usize) -> Vec3 {
        self.walls[wall].force
    }
    /// Torque the particles exert on the wall about its reference point (N·m).
    pub fn wall_torque(&self, wall: usize) -> Vec3 {
        self.walls[wall].torque
    }
    /// Current reference point of the wall (it moves with the wall's velocity).
    pub fn wall_reference_m(&self, wall: usize) -> Vec3 {
        self.walls[wall].geom.reference()
    }
    pub fn wall_velocity_m_s(&self, wall: usize) -> Vec3 {
        self.walls[wall].wall.velocity_m_s
    }
    pub fn wall_is_active(&self, wall: usize) -> bool {
        self.walls[wall].active
    }
    /// Live particle–particle contacts (including JKR contacts in the attractive gap).
    pub fn pair_contact_count(&self) -> usize {
        self.list.pair_contacts()
    }
    pub fn wall_contact_count(&self) -> usize {
        self.list.wall_contacts()
    }
    /// Particle–particle plus particle–wall contacts.
    pub fn contact_count(&self) -> usize {
        self.pair_contact_count() + self.wall_contact_count()
    }
    pub fn bond_count(&self) -> usize {
        self.bonds
    }
    /// Pairs (min id, max id) whose bond broke, in order.
    pub fn broken_bonds(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.broken.iter().map(|&(a, b)| (a as usize, b as usize))
    }
    /// Bonded pairs (min id, max id) with their state, in the pair list's order.
    pub fn bonds(&self) -> impl Iterator<Item = (usize, usize, &bond::BondState)> + '_ {
        self.list
            .pairs
            .iter()
            .zip(&self.list.hist)
            .filter_map(|(pr, h)| {
                h.bond.as_deref().map(|b| {
                    (
                        self.p.id_of[pr.i as usize] as usize,
                        self.p.id_of[pr.j as usize] as usize,
                        b,
                    )
                })
            })
    }
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    pub fn step_count(&self) -> u64 {
        self.steps
    }
    /// The time step once fixed (after [`World::prepare`] or the first step).
    pub fn time_step_s(&self) -> Option<f64> {
        self.dt
    }
    pub fn skin_m(&self) -> f64 {
        self.skin
    }
    pub fn rebuild_count(&self) -> u64 {
        self.rebuilds
    }
    pub fn gravity_m_s2(&self) -> Vec3 {
        self.config.gravity_m_s2
    }
    pub fn threads(&self) -> usize {
        self.config.threads
    }
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }
}
