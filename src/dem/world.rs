//! The simulation state and its step loop: particles as structure of arrays (storage order =
//! sorted by grid cell, rebuilt with the neighbour list), analytic walls, the Verlet pair list
//! with contact history stored beside it, and a velocity-Verlet integrator (physics.md §5).
//!
//! Invariants:
//! - Particle ids are insertion order and never change; every public accessor takes or returns
//!   ids/input order. `slot_of[id]` is the current storage index, `id_of[slot]` its inverse.
//! - A pair (i, j) in the list is oriented by id (`id_i < id_j`), so its history (tangential
//!   spring on i, rolling torque, bond state) keeps its sign across reorderings.
//! - The neighbour list holds every pair with `d < R_i + R_j + skin + range` at build time; it is
//!   rebuilt when a particle moved more than skin/2 (or a particle and a wall together more than
//!   the skin), so no contact within range is ever missed. Bonded pairs are carried over whatever
//!   their distance.
//! - Pair forces are computed independently into per-pair buffers and summed per particle in a
//!   fixed (pair-index) order, so results are bit-identical for any thread count.

use std::collections::{BTreeSet, HashMap};

use rayon::prelude::*;

use super::bond::{self, PairKinematics};
use super::contact::{self, ContactHistory, Geometry, PairLaw};
use super::grid::CellGrid;
use super::material::{InteractionTable, Material};
use super::wall::{Wall, WallGeom};
use super::{DemError, Vec3};

/// Upper bound on `time_step_fraction` and on an explicit step, as a fraction of the Rayleigh
/// step: the top of the usual range 0.1–0.4 (physics.md §5.2). Dense frictional packs already
/// jitter at 0.4 (the tangential–rotational contact mode is stiffer than the normal one); the
/// settling test measured a kinetic-energy plateau of 7e-5 of the potential drop at 0.4 against
/// < 1e-7 at 0.2, so keep the default 0.2.
pub const MAX_TIME_STEP_FRACTION: f64 = 0.4;

/// How the time step is chosen (physics.md §5.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStepRule {
    /// `fraction × T_R` of the smallest/stiffest particle present (default 0.2).
    Fraction(f64),
    /// An explicit step (s), rejected above `MAX_TIME_STEP_FRACTION × T_R`.
    Fixed(f64),
}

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

#[derive(Debug, Clone, Copy)]
struct PairIdx {
    i: u32,
    j: u32,
    law: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct PairOut {
    force: Vec3,
    torque_i: Vec3,
    torque_j: Vec3,
}

#[derive(Debug, Clone, Copy)]
struct WallPair {
    p: u32,
    w: u32,
    law: u32,
}

#[derive(Debug, Clone, Copy, Default)]
struct WallOut {
    force: Vec3,
    torque: Vec3,
    couple: Vec3,
    point: Vec3,
}

#[derive(Debug, Clone)]
struct WallSlot {
    wall: Wall,
    geom: WallGeom,
    active: bool,
    force: Vec3,
    torque: Vec3,
    moved_m: f64,
}

/// Particles per parallel chunk in the integrator.
const CHUNK: usize = 1024;
/// Pair flags: `LIVE` when the pair contributed a force this step, `BONDED` when its history
/// holds a bond, `DIRECT_I`/`DIRECT_J` when that end is summed directly by the thread that
/// evaluates the pair (fixed at each rebuild; see [`World::partition`]).
const LIVE: u8 = 1;
const BONDED: u8 = 2;
const DIRECT_I: u8 = 4;
const DIRECT_J: u8 = 8;

/// One thread's share of a force evaluation: a slot range of the particles (`lo..lo+len`) and
/// the pair and wall-pair ranges it evaluates.
struct Task<'a> {
    lo: usize,
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    pairs: &'a [PairIdx],
    hist: &'a mut [ContactHistory],
    flags: &'a mut [u8],
    out: &'a mut [PairOut],
    wpairs: &'a [WallPair],
    whist: &'a mut [ContactHistory],
    wout: &'a mut [WallOut],
}

/// The DEM world. See the module header for its invariants and [`crate::dem`] for an example.
pub struct World {
    materials: Vec<Material>,
    table: InteractionTable,
    laws: Vec<PairLaw>,
    nmat: usize,
    config: WorldConfig,
    particle_material: Vec<bool>,
    wall_material: Vec<bool>,

    pos: Vec<Vec3>,
    vel: Vec<Vec3>,
    omega: Vec<Vec3>,
    force: Vec<Vec3>,
    torque: Vec<Vec3>,
    radius: Vec<f64>,
    mass: Vec<f64>,
    inertia: Vec<f64>,
    inv_mass: Vec<f64>,
    inv_inertia: Vec<f64>,
    mat: Vec<u16>,
    kinematic: Vec<bool>,
    id_of: Vec<u32>,
    slot_of: Vec<u32>,
    pos_ref: Vec<Vec3>,

    walls: Vec<WallSlot>,

    pairs: Vec<PairIdx>,
    hist: Vec<ContactHistory>,
    out: Vec<PairOut>,
    /// Per pair: the `LIVE`/`BONDED`/`DIRECT_*` bits. Kept apart from the history so that
    /// pairs out of range touch one byte.
    flags: Vec<u8>,
    /// Thread partition (fixed at each rebuild): thread t owns slots `bounds[t]..bounds[t+1]`
    /// and evaluates pairs `pbounds[t]..pbounds[t+1]`.
    bounds: Vec<usize>,
    pbounds: Vec<usize>,
    /// Slots whose contributions are summed by the boundary reduction (`bnd`), with their
    /// incident pairs (pair index << 1 | side, in pair order) in `binc[binc_start[b]..]`.
    boundary: Vec<bool>,
    bnd: Vec<u32>,
    binc_start: Vec<u32>,
    binc: Vec<u32>,
    wpairs: Vec<WallPair>,
    whist: Vec<ContactHistory>,
    wout: Vec<WallOut>,
    wstart: Vec<u32>,

    grid: CellGrid,
    cell_of: Vec<u32>,
    perm: Vec<u32>,
    carry: HashMap<(u32, u32), ContactHistory>,
    wcarry: HashMap<(u32, u32), ContactHistory>,

    dt: Option<f64>,
    skin: f64,
    range_extra: f64,
    bond_gap: f64,
    time_s: f64,
    steps: u64,
    rebuilds: u64,
    needs_rebuild: bool,
    forces_valid: bool,
    max_disp: f64,
    bonds: usize,
    broken: BTreeSet<(u32, u32)>,
    pool: Option<rayon::ThreadPool>,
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
                    Some(it) => {
                        it.validate(&format!("interactions[{a},{b}]"))?;
                        PairLaw::new(&materials[a], &materials[b], it)
                    }
                    None => PairLaw::new(&materials[a], &materials[b], &Default::default()),
                };
                laws.push(law);
            }
        }
        let g = config.gravity_m_s2;
        if !(g.x.is_finite() && g.y.is_finite() && g.z.is_finite()) {
            return Err(DemError::invalid("gravity_m_s2", "must be finite"));
        }
        match config.time_step {
            TimeStepRule::Fraction(f) if !(f > 0.0 && f <= MAX_TIME_STEP_FRACTION) => {
                return Err(DemError::invalid(
                    "time_step_fraction",
                    format!("must lie in (0, {MAX_TIME_STEP_FRACTION}], got {f}"),
                ));
            }
            TimeStepRule::Fixed(dt) if !(dt.is_finite() && dt > 0.0) => {
                return Err(DemError::invalid(
                    "time_step_s",
                    format!("must be > 0, got {dt}"),
                ));
            }
            _ => {}
        }
        if let Some(s) = config.skin_m
            && !(s.is_finite() && s > 0.0)
        {
            return Err(DemError::invalid("skin_m", format!("must be > 0, got {s}")));
        }
        if config.max_speed_m_s.is_nan() || config.max_speed_m_s <= 0.0 {
            return Err(DemError::invalid("max_speed_m_s", "must be > 0"));
        }
        if config.threads == 0 {
            return Err(DemError::invalid("threads", "must be >= 1"));
        }
        let pool = if config.threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(config.threads)
                    .build()
                    .map_err(|e| DemError::invalid("threads", e.to_string()))?,
            )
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
            pos: vec![],
            vel: vec![],
            omega: vec![],
            force: vec![],
            torque: vec![],
            radius: vec![],
            mass: vec![],
            inertia: vec![],
            inv_mass: vec![],
            inv_inertia: vec![],
            mat: vec![],
            kinematic: vec![],
            id_of: vec![],
            slot_of: vec![],
            pos_ref: vec![],
            walls: vec![],
            pairs: vec![],
            hist: vec![],
            out: vec![],
            flags: vec![],
            bounds: vec![0, 0],
            pbounds: vec![0, 0],
            boundary: vec![],
            bnd: vec![],
            binc_start: vec![0],
            binc: vec![],
            wpairs: vec![],
            whist: vec![],
            wout: vec![],
            wstart: vec![0],
            grid: CellGrid::default(),
            cell_of: vec![],
            perm: vec![],
            carry: HashMap::new(),
            wcarry: HashMap::new(),
            dt: None,
            skin: 0.0,
            range_extra: 0.0,
            bond_gap: 0.0,
            time_s: 0.0,
            steps: 0,
            rebuilds: 0,
            needs_rebuild: true,
            forces_valid: false,
            max_disp: 0.0,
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
        let id = self.slot_of.len();
        let field = format!("particles[{id}]");
        if !(p.radius_m.is_finite() && p.radius_m > 0.0) {
            return Err(DemError::invalid(
                format!("{field}.radius_m"),
                format!("must be > 0, got {}", p.radius_m),
            ));
        }
        for (name, v) in [
            ("position_m", p.position_m),
            ("velocity_m_s", p.velocity_m_s),
            ("angular_velocity_rad_s", p.angular_velocity_rad_s),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(DemError::invalid(
                    format!("{field}.{name}"),
                    "must be finite",
                ));
            }
        }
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
        let slot = self.pos.len() as u32;
        self.pos.push(p.position_m);
        self.vel.push(p.velocity_m_s);
        self.omega.push(p.angular_velocity_rad_s);
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.radius.push(p.radius_m);
        self.mass.push(mass);
        self.inertia.push(0.4 * mass * p.radius_m * p.radius_m);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia
            .push(1.0 / (0.4 * mass * p.radius_m * p.radius_m));
        self.mat.push(p.material as u16);
        self.kinematic.push(p.kinematic);
        self.id_of.push(id as u32);
        self.slot_of.push(slot);
        self.pos_ref.push(p.position_m);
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
    /// `min T_R` over particles (physics.md §5.2), or `None` without particles.
    pub fn rayleigh_time_step_s(&self) -> Option<f64> {
        let mut min_r = vec![f64::INFINITY; self.nmat];
        for (r, &m) in self.radius.iter().zip(&self.mat) {
            min_r[m as usize] = min_r[m as usize].min(*r);
        }
        min_r
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite())
            .map(|(m, &r)| self.materials[m].rayleigh_time_step_s(r))
            .reduce(f64::min)
    }

    /// Stable step imposed by bonds (§5.4), if any bond exists.
    fn bond_time_step_s(&self) -> Option<f64> {
        if self.bonds == 0 {
            return None;
        }
        let mut count = vec![0usize; self.pos.len()];
        for (pr, h) in self.pairs.iter().zip(&self.hist) {
            if h.bond.is_some() {
                count[pr.i as usize] += 1;
                count[pr.j as usize] += 1;
            }
        }
        let mut best: Option<f64> = None;
        for (pr, h) in self.pairs.iter().zip(&self.hist) {
            if h.bond.is_none() {
                continue;
            }
            let Some(params) = &self.laws[pr.law as usize].bond else {
                continue;
            };
            for s in [pr.i as usize, pr.j as usize] {
                if let Some(t) = bond::stable_time_step(
                    params,
                    self.mass[s],
                    self.inertia[s],
                    self.radius[s],
                    count[s],
                ) {
                    best = Some(best.map_or(t, |b| b.min(t)));
                }
            }
        }
        best
    }

    fn choose_time_step(&self) -> Result<f64, DemError> {
        let t_r = self.rayleigh_time_step_s().unwrap_or(f64::INFINITY);
        let t_b = self.bond_time_step_s().unwrap_or(f64::INFINITY);
        match self.config.time_step {
            TimeStepRule::Fraction(f) => {
                let dt = (f * t_r).min(t_b);
                if dt.is_finite() {
                    Ok(dt)
                } else {
                    Err(DemError::invalid(
                        "time_step_fraction",
                        "no particles to derive a time step from; give time_step_s",
                    ))
                }
            }
            TimeStepRule::Fixed(dt) => {
                let limit = (MAX_TIME_STEP_FRACTION * t_r).min(t_b);
                if dt > limit {
                    Err(DemError::invalid(
                        "time_step_s",
                        format!(
                            "{dt:e} s is above the stable limit {limit:e} s ({MAX_TIME_STEP_FRACTION} x Rayleigh step, bonds)"
                        ),
                    ))
                } else {
                    Ok(dt)
                }
            }
        }
    }

    /// Fix the time step, build the neighbour list and compute the initial forces. Called by the
    /// first [`World::step`]; call it directly to read [`World::time_step_s`] before running.
    pub fn prepare(&mut self) -> Result<(), DemError> {
        if self.dt.is_none() {
            self.dt = Some(self.choose_time_step()?);
            let r_max = self.radius.iter().cloned().fold(0.0, f64::max);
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
    pub fn step(&mut self) -> Result<(), DemError> {
        self.prepare()?;
        let dt = self.dt.unwrap_or(0.0);
        let half = 0.5 * dt;
        let g = self.config.gravity_m_s2;
        // First kick and drift, per particle (chunked across threads; each particle's arithmetic
        // is the same whatever the chunking, and max is exact, so results do not depend on it).
        let max_d2 = {
            let n = self.pos.len();
            let (force, torque, pos_ref) =
                (&self.force[..n], &self.torque[..n], &self.pos_ref[..n]);
            let (inv_m, inv_i, kin) = (
                &self.inv_mass[..n],
                &self.inv_inertia[..n],
                &self.kinematic[..n],
            );
            let kick_drift =
                |lo: usize, pos: &mut [Vec3], vel: &mut [Vec3], omega: &mut [Vec3]| -> f64 {
                    let mut max_d2: f64 = 0.0;
                    for (k, ((p, v), w)) in pos
                        .iter_mut()
                        .zip(vel.iter_mut())
                        .zip(omega.iter_mut())
                        .enumerate()
                    {
                        let s = lo + k;
                        if !kin[s] {
                            *v += half * (force[s] * inv_m[s] + g);
                            *w += (half * inv_i[s]) * torque[s];
                        }
                        *p += dt * *v;
                        max_d2 = max_d2.max((*p - pos_ref[s]).norm_squared());
                    }
                    max_d2
                };
            let (pos, vel, omega) = (&mut self.pos[..n], &mut self.vel[..n], &mut self.omega[..n]);
            match self.pool.as_ref() {
                None => kick_drift(0, pos, vel, omega),
                Some(pool) => pool.install(|| {
                    pos.par_chunks_mut(CHUNK)
                        .zip(vel.par_chunks_mut(CHUNK))
                        .zip(omega.par_chunks_mut(CHUNK))
                        .enumerate()
                        .map(|(c, ((p, v), w))| kick_drift(c * CHUNK, p, v, w))
                        .reduce(|| 0.0, f64::max)
                }),
            }
        };
        let mut max_wall: f64 = 0.0;
        for w in &mut self.walls {
            if w.active {
                let d = dt * w.wall.velocity_m_s;
                w.geom.translate(d);
                w.moved_m += d.norm();
                max_wall = max_wall.max(w.moved_m);
            }
        }
        self.max_disp = max_d2.sqrt();
        if self.max_disp > 0.5 * self.skin || self.max_disp + max_wall > self.skin {
            self.needs_rebuild = true;
        }
        if self.needs_rebuild {
            self.rebuild();
        }
        self.compute_forces();
        let bound2 = self.config.max_speed_m_s * self.config.max_speed_m_s;
        // Second kick and the divergence guard; the reported particle is the lowest id at fault.
        let bad: Option<(u32, &'static str)> = {
            let n = self.pos.len();
            let (pos, force, torque) = (&self.pos[..n], &self.force[..n], &self.torque[..n]);
            let (inv_m, inv_i, kin, id_of) = (
                &self.inv_mass[..n],
                &self.inv_inertia[..n],
                &self.kinematic[..n],
                &self.id_of[..n],
            );
            let kick =
                |lo: usize, vel: &mut [Vec3], omega: &mut [Vec3]| -> Option<(u32, &'static str)> {
                    let mut bad: Option<(u32, &'static str)> = None;
                    for (k, (v, w)) in vel.iter_mut().zip(omega.iter_mut()).enumerate() {
                        let s = lo + k;
                        if !kin[s] {
                            *v += half * (force[s] * inv_m[s] + g);
                            *w += (half * inv_i[s]) * torque[s];
                        }
                        let v2 = v.norm_squared();
                        // One test catches NaN/inf in any component: a non-finite sum is never <= bound.
                        let sum = v2 + pos[s].x + pos[s].y + pos[s].z + w.x + w.y + w.z;
                        if !(v2 <= bound2 && sum.is_finite()) {
                            let ok_finite = v2.is_finite()
                                && pos[s].iter().all(|x| x.is_finite())
                                && w.iter().all(|x| x.is_finite());
                            let id = id_of[s];
                            if bad.is_none_or(|(b, _)| id < b) {
                                bad = Some((
                                    id,
                                    if ok_finite {
                                        "speed above max_speed_m_s"
                                    } else {
                                        "non-finite position, velocity or angular velocity"
                                    },
                                ));
                            }
                        }
                    }
                    bad
                };
            let first =
                |a: Option<(u32, &'static str)>, b: Option<(u32, &'static str)>| match (a, b) {
                    (Some(x), Some(y)) => Some(if y.0 < x.0 { y } else { x }),
                    (x, None) => x,
                    (None, y) => y,
                };
            let (vel, omega) = (&mut self.vel[..n], &mut self.omega[..n]);
            match self.pool.as_ref() {
                None => kick(0, vel, omega),
                Some(pool) => pool.install(|| {
                    vel.par_chunks_mut(CHUNK)
                        .zip(omega.par_chunks_mut(CHUNK))
                        .enumerate()
                        .map(|(c, (v, w))| kick(c * CHUNK, v, w))
                        .reduce(|| None, first)
                }),
            }
        };
        self.steps += 1;
        self.time_s = self.steps as f64 * dt;
        if let Some((id, why)) = bad {
            let s = self.slot_of[id as usize] as usize;
            return Err(DemError::Diverged {
                particle: id as usize,
                time_s: self.time_s,
                step: self.steps,
                reason: format!(
                    "{why} (|v| = {:e} m/s, bound {:e})",
                    self.vel[s].norm(),
                    self.config.max_speed_m_s
                ),
            });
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
        for k in 1..=n {
            if let Err(e) = self.step() {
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
            if (k % every == 0 || k == n) && observer(self) == Control::Stop {
                return Ok(StopReason::Cancelled);
            }
        }
        Ok(StopReason::Completed)
    }

    // ----------------------------------------------------------------------------------------
    // neighbour list

    fn rebuild(&mut self) {
        self.rebuilds += 1;
        // 1. Park live histories under their id key.
        self.carry.clear();
        for (pr, h) in self.pairs.iter().zip(self.hist.drain(..)) {
            if h.active || h.bond.is_some() {
                self.carry
                    .insert((self.id_of[pr.i as usize], self.id_of[pr.j as usize]), h);
            }
        }
        self.wcarry.clear();
        for (wp, h) in self.wpairs.iter().zip(self.whist.drain(..)) {
            if h.active {
                self.wcarry.insert((self.id_of[wp.p as usize], wp.w), h);
            }
        }
        // 2. Sort particles by cell.
        let r_max = self.radius.iter().cloned().fold(0.0, f64::max);
        let reach = self.skin + self.range_extra + self.bond_gap;
        self.grid
            .layout(&self.pos, 2.0 * r_max + reach, &mut self.cell_of);
        self.grid.sort_permutation(&self.cell_of, &mut self.perm);
        let perm = &self.perm;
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
        apply(&mut self.mat, perm);
        apply(&mut self.kinematic, perm);
        apply(&mut self.id_of, perm);
        apply(&mut self.cell_of, perm);
        for (s, &id) in self.id_of.iter().enumerate() {
            self.slot_of[id as usize] = s as u32;
        }
        self.pos_ref.clear();
        self.pos_ref.extend_from_slice(&self.pos);
        // 3. Pairs within reach, oriented by id.
        self.pairs.clear();
        let n = self.pos.len();
        for i in 0..n {
            let c = self.grid.coords(self.pos[i]);
            let (pi, ri) = (self.pos[i], self.radius[i]);
            let grid = &self.grid;
            let pairs = &mut self.pairs;
            let (pos, radius, mat, id_of) = (&self.pos, &self.radius, &self.mat, &self.id_of);
            let nmat = self.nmat;
            grid.for_neighbour_cells(c, |cell| {
                let (a, b) = (grid.start[cell] as usize, grid.start[cell + 1] as usize);
                for j in a.max(i + 1)..b {
                    let cut = ri + radius[j] + reach;
                    if (pi - pos[j]).norm_squared() < cut * cut {
                        let (x, y) = if id_of[i] < id_of[j] { (i, j) } else { (j, i) };
                        pairs.push(PairIdx {
                            i: x as u32,
                            j: y as u32,
                            law: (mat[x] as usize * nmat + mat[y] as usize) as u32,
                        });
                    }
                }
            });
        }
        self.hist.clear();
        for pr in &self.pairs {
            let key = (self.id_of[pr.i as usize], self.id_of[pr.j as usize]);
            self.hist.push(self.carry.remove(&key).unwrap_or_default());
        }
        let ngen = self.pairs.len();
        // 4. Bonded pairs out of reach are kept, in a fixed order.
        let mut left: Vec<((u32, u32), ContactHistory)> = self
            .carry
            .drain()
            .filter(|(_, h)| h.bond.is_some())
            .collect();
        left.sort_by_key(|(k, _)| *k);
        for ((a, b), mut h) in left {
            let (i, j) = (self.slot_of[a as usize], self.slot_of[b as usize]);
            h.end();
            self.pairs.push(PairIdx {
                i,
                j,
                law: (self.mat[i as usize] as usize * self.nmat + self.mat[j as usize] as usize)
                    as u32,
            });
            self.hist.push(h);
        }
        self.out.clear();
        self.out.resize(self.pairs.len(), PairOut::default());
        self.flags.clear();
        self.flags.extend(self.hist.iter().map(|h| {
            (if h.bond.is_some() { BONDED } else { 0 }) | if h.active { LIVE } else { 0 }
        }));
        // 6. Wall pairs, grouped by particle.
        self.wpairs.clear();
        self.whist.clear();
        self.wstart.clear();
        self.wstart.push(0);
        for s in 0..n {
            for (w, slot) in self.walls.iter().enumerate() {
                if !slot.active {
                    continue;
                }
                let (_, dist) = slot.geom.nearest(self.pos[s]);
                if self.radius[s] - dist > -reach {
                    self.wpairs.push(WallPair {
                        p: s as u32,
                        w: w as u32,
                        law: (self.mat[s] as usize * self.nmat + slot.wall.material) as u32,
                    });
                    self.whist.push(
                        self.wcarry
                            .remove(&(self.id_of[s], w as u32))
                            .unwrap_or_default(),
                    );
                }
            }
            self.wstart.push(self.wpairs.len() as u32);
        }
        self.wout.clear();
        self.wout.resize(self.wpairs.len(), WallOut::default());
        for w in &mut self.walls {
            w.moved_m = 0.0;
        }
        self.partition(ngen);
        self.needs_rebuild = false;
    }

    /// Split the work among the threads (physics-neutral, depends only on the thread count).
    /// Pairs `0..ngen` are in generation order, sorted by their lower slot; thread t owns the
    /// slots `bounds[t]..bounds[t+1]` (chosen to balance pairs + wall pairs + particles) and
    /// evaluates the pairs whose lower slot it owns (the carried bonded pairs after `ngen` go to
    /// the last thread). A particle touched by a pair evaluated by another thread is a boundary
    /// particle: all its contributions are buffered and summed afterwards in pair order, then
    /// its walls, which is exactly the order in which a serial pass sums every other particle.
    /// So the result is the same for every thread count.
    fn partition(&mut self, ngen: usize) {
        let n = self.pos.len();
        let nt = self.config.threads.max(1).min(n.max(1));
        let mut work = vec![1u64; n];
        for pr in &self.pairs[..ngen] {
            work[pr.i.min(pr.j) as usize] += 2;
        }
        for (s, w) in work.iter_mut().enumerate() {
            *w += 2 * (self.wstart[s + 1] - self.wstart[s]) as u64;
        }
        let total: u64 = work.iter().sum();
        self.bounds.clear();
        self.bounds.push(0);
        let mut acc = 0u64;
        let mut t = 1;
        for (s, &w) in work.iter().enumerate() {
            while t < nt && acc * nt as u64 >= t as u64 * total {
                self.bounds.push(s);
                t += 1;
            }
            acc += w;
        }
        while self.bounds.len() < nt {
            self.bounds.push(n);
        }
        self.bounds.push(n);
        let bounds = &self.bounds;
        let owner = |s: u32| -> usize { bounds.partition_point(|&b| b <= s as usize) - 1 };
        self.pbounds.clear();
        for t in 0..nt {
            let b = self.bounds[t];
            self.pbounds
                .push(self.pairs[..ngen].partition_point(|pr| (pr.i.min(pr.j) as usize) < b));
        }
        self.pbounds.push(self.pairs.len());
        // Which thread evaluates pair k; mark the ends it does not own.
        self.boundary.clear();
        self.boundary.resize(n, false);
        for t in 0..nt {
            for pr in &self.pairs[self.pbounds[t]..self.pbounds[t + 1]] {
                for s in [pr.i, pr.j] {
                    if owner(s) != t {
                        self.boundary[s as usize] = true;
                    }
                }
            }
        }
        for (k, pr) in self.pairs.iter().enumerate() {
            let mut f = self.flags[k] & !(DIRECT_I | DIRECT_J);
            if !self.boundary[pr.i as usize] {
                f |= DIRECT_I;
            }
            if !self.boundary[pr.j as usize] {
                f |= DIRECT_J;
            }
            self.flags[k] = f;
        }
        // Incidence lists of the boundary particles, in pair order.
        self.bnd.clear();
        let mut index = vec![u32::MAX; n];
        for (s, &b) in self.boundary.iter().enumerate() {
            if b {
                index[s] = self.bnd.len() as u32;
                self.bnd.push(s as u32);
            }
        }
        self.binc_start.clear();
        self.binc_start.resize(self.bnd.len() + 1, 0);
        for pr in &self.pairs {
            for s in [pr.i, pr.j] {
                if self.boundary[s as usize] {
                    self.binc_start[index[s as usize] as usize + 1] += 1;
                }
            }
        }
        for b in 0..self.bnd.len() {
            self.binc_start[b + 1] += self.binc_start[b];
        }
        self.binc.clear();
        self.binc
            .resize(self.binc_start[self.bnd.len()] as usize, 0);
        let mut next: Vec<u32> = self.binc_start[..self.bnd.len()].to_vec();
        for (k, pr) in self.pairs.iter().enumerate() {
            for (s, side) in [(pr.i, 0u32), (pr.j, 1u32)] {
                if self.boundary[s as usize] {
                    let slot = &mut next[index[s as usize] as usize];
                    self.binc[*slot as usize] = ((k as u32) << 1) | side;
                    *slot += 1;
                }
            }
        }
    }

    // ----------------------------------------------------------------------------------------
    // forces

    fn compute_forces(&mut self) {
        let dt = self.dt.unwrap_or(0.0);
        let laws = &self.laws;
        // Re-sliced to one length so that the optimiser can drop the bounds checks.
        let np = self.pos.len();
        let (pos, vel, omega, radius, mass, inertia) = (
            &self.pos[..np],
            &self.vel[..np],
            &self.omega[..np],
            &self.radius[..np],
            &self.mass[..np],
            &self.inertia[..np],
        );
        let id_of = &self.id_of;
        let reach = self.range_extra;
        // One pair: its force and torques, or `None` when it contributes nothing this step.
        let pair_kernel =
            |pr: &PairIdx, h: &mut ContactHistory, flag: &mut u8| -> Option<PairOut> {
                let (i, j) = (pr.i as usize, pr.j as usize);
                if i >= np || j >= np {
                    return None;
                }
                let d = pos[i] - pos[j];
                let dist2 = d.norm_squared();
                let (ri, rj) = (radius[i], radius[j]);
                let rsum = ri + rj;
                let cut = rsum + reach;
                if dist2 >= cut * cut && *flag & BONDED == 0 {
                    if *flag & LIVE != 0 {
                        // Out of range from now on: end the history once.
                        h.end();
                        *flag &= !LIVE;
                    }
                    return None;
                }
                let law = &laws[pr.law as usize];
                let dist = dist2.sqrt();
                let n = d * (1.0 / dist);
                let delta = rsum - dist;
                let (mi, mj) = (mass[i], mass[j]);
                let g = Geometry {
                    n,
                    delta,
                    r_star: ri * rj / rsum,
                    m_star: mi * mj / (mi + mj),
                    l_i: ri - 0.5 * delta,
                    l_j: rj - 0.5 * delta,
                    v_rel: vel[i] - vel[j],
                    omega_i: omega[i],
                    omega_j: omega[j],
                    inertia_i: inertia[i],
                    inertia_j: inertia[j],
                    roll_i: inertia[i] + mi * ri * ri,
                    roll_j: inertia[j] + mj * rj * rj,
                };
                let cf = contact::evaluate(law, &g, h, dt);
                let mut live = cf.is_some();
                let cf = cf.unwrap_or_default();
                let mut o = PairOut {
                    force: cf.force,
                    torque_i: cf.torque_i,
                    torque_j: cf.torque_j,
                };
                if let (Some(state), Some(params)) = (h.bond.as_mut(), law.bond.as_ref()) {
                    let kin = PairKinematics {
                        normal: n,
                        distance_m: dist,
                        radius_i_m: ri,
                        radius_j_m: rj,
                        velocity_i_m_s: vel[i],
                        velocity_j_m_s: vel[j],
                        angular_velocity_i_rad_s: omega[i],
                        angular_velocity_j_rad_s: omega[j],
                        mass_i_kg: mi,
                        mass_j_kg: mj,
                        id_i: id_of[i] as usize,
                        id_j: id_of[j] as usize,
                    };
                    let b = bond::apply(params, state, &kin, dt);
                    o.force += b.force_i;
                    o.torque_i += b.torque_i;
                    o.torque_j += b.torque_j;
                    live = true;
                    if b.broken {
                        h.bond = None;
                        h.bond_broken = true;
                    }
                }
                *flag = (*flag & (DIRECT_I | DIRECT_J))
                    | if live { LIVE } else { 0 }
                    | if h.bond.is_some() { BONDED } else { 0 };
                live.then_some(o)
            };
        let walls = &self.walls;
        let wall_kernel = |wp: &WallPair, h: &mut ContactHistory| -> WallOut {
            let s = wp.p as usize;
            let slot = &walls[wp.w as usize];
            let law = &laws[wp.law as usize];
            let (n, dist) = slot.geom.nearest(pos[s]);
            let r = radius[s];
            let delta = r - dist;
            let l_i = r - 0.5 * delta;
            let g = Geometry {
                n,
                delta,
                r_star: r,
                m_star: mass[s],
                l_i,
                l_j: 0.0,
                v_rel: vel[s] - slot.wall.velocity_m_s,
                omega_i: omega[s],
                omega_j: Vec3::zeros(),
                inertia_i: inertia[s],
                inertia_j: f64::INFINITY,
                roll_i: inertia[s] + mass[s] * r * r,
                roll_j: f64::INFINITY,
            };
            match contact::evaluate(law, &g, h, dt) {
                Some(cf) => WallOut {
                    force: cf.force,
                    torque: cf.torque_i,
                    couple: cf.couple_i,
                    point: pos[s] - l_i * n,
                },
                None => WallOut::default(),
            }
        };
        let boundary = &self.boundary;
        // One thread's share: the pairs whose lower slot it owns, then the wall pairs of its
        // particles. Ends it owns that are not boundary particles are summed directly, in pair
        // order then wall order, exactly the order a serial pass uses; everything else goes
        // through the buffers and the boundary reduction below.
        let run_task = |t: Task<'_>| {
            let lo = t.lo;
            for (f, q) in t.force.iter_mut().zip(t.torque.iter_mut()) {
                *f = Vec3::zeros();
                *q = Vec3::zeros();
            }
            for (((pr, h), fl), o) in t
                .pairs
                .iter()
                .zip(t.hist.iter_mut())
                .zip(t.flags.iter_mut())
                .zip(t.out.iter_mut())
            {
                let Some(po) = pair_kernel(pr, h, fl) else {
                    continue;
                };
                let direct = *fl & (DIRECT_I | DIRECT_J);
                if direct & DIRECT_I != 0 {
                    let k = pr.i as usize - lo;
                    t.force[k] += po.force;
                    t.torque[k] += po.torque_i;
                }
                if direct & DIRECT_J != 0 {
                    let k = pr.j as usize - lo;
                    t.force[k] -= po.force;
                    t.torque[k] += po.torque_j;
                }
                if direct != DIRECT_I | DIRECT_J {
                    *o = po;
                }
            }
            for ((wp, h), o) in t
                .wpairs
                .iter()
                .zip(t.whist.iter_mut())
                .zip(t.wout.iter_mut())
            {
                *o = wall_kernel(wp, h);
                let s = wp.p as usize;
                if h.active && !boundary[s] {
                    t.force[s - lo] += o.force;
                    t.torque[s - lo] += o.torque;
                }
            }
        };
        {
            let nt = self.bounds.len() - 1;
            let mut tasks: Vec<Task<'_>> = Vec::with_capacity(nt);
            let (mut force, mut torque) = (&mut self.force[..], &mut self.torque[..]);
            let (mut pairs, mut hist, mut flags, mut out) = (
                &self.pairs[..],
                &mut self.hist[..],
                &mut self.flags[..],
                &mut self.out[..],
            );
            let (mut wpairs, mut whist, mut wout) =
                (&self.wpairs[..], &mut self.whist[..], &mut self.wout[..]);
            for t in 0..nt {
                let ns = self.bounds[t + 1] - self.bounds[t];
                let npr = self.pbounds[t + 1] - self.pbounds[t];
                let nw = (self.wstart[self.bounds[t + 1]] - self.wstart[self.bounds[t]]) as usize;
                let (f, fr) = std::mem::take(&mut force).split_at_mut(ns);
                let (q, qr) = std::mem::take(&mut torque).split_at_mut(ns);
                let (p, pr) = pairs.split_at(npr);
                let (h, hr) = std::mem::take(&mut hist).split_at_mut(npr);
                let (fl, flr) = std::mem::take(&mut flags).split_at_mut(npr);
                let (o, or) = std::mem::take(&mut out).split_at_mut(npr);
                let (wp, wpr) = wpairs.split_at(nw);
                let (wh, whr) = std::mem::take(&mut whist).split_at_mut(nw);
                let (wo, wor) = std::mem::take(&mut wout).split_at_mut(nw);
                (force, torque, pairs, hist, flags, out, wpairs, whist, wout) =
                    (fr, qr, pr, hr, flr, or, wpr, whr, wor);
                tasks.push(Task {
                    lo: self.bounds[t],
                    force: f,
                    torque: q,
                    pairs: p,
                    hist: h,
                    flags: fl,
                    out: o,
                    wpairs: wp,
                    whist: wh,
                    wout: wo,
                });
            }
            match self.pool.as_ref() {
                Some(pool) if nt > 1 => pool.install(|| tasks.into_par_iter().for_each(run_task)),
                _ => tasks.into_iter().for_each(run_task),
            }
        }
        // Boundary particles: their pairs in pair order, then their walls (the serial order).
        for (b, &s) in self.bnd.iter().enumerate() {
            let s = s as usize;
            let mut fs = Vec3::zeros();
            let mut ts = Vec3::zeros();
            for &e in &self.binc[self.binc_start[b] as usize..self.binc_start[b + 1] as usize] {
                let k = (e >> 1) as usize;
                if self.flags[k] & LIVE == 0 {
                    continue;
                }
                let o = &self.out[k];
                if e & 1 == 0 {
                    fs += o.force;
                    ts += o.torque_i;
                } else {
                    fs -= o.force;
                    ts += o.torque_j;
                }
            }
            for m in self.wstart[s] as usize..self.wstart[s + 1] as usize {
                if self.whist[m].active {
                    fs += self.wout[m].force;
                    ts += self.wout[m].torque;
                }
            }
            self.force[s] = fs;
            self.torque[s] = ts;
        }
        for w in &mut self.walls {
            w.force = Vec3::zeros();
            w.torque = Vec3::zeros();
        }
        for (wp, o) in self.wpairs.iter().zip(&self.wout) {
            let w = &mut self.walls[wp.w as usize];
            let r = o.point - w.geom.reference();
            w.force -= o.force;
            w.torque += r.cross(&(-o.force)) - o.couple;
        }
        if self.bonds > 0 {
            for (pr, h) in self.pairs.iter().zip(self.hist.iter_mut()) {
                if h.bond_broken {
                    h.bond_broken = false;
                    self.bonds -= 1;
                    self.broken
                        .insert((self.id_of[pr.i as usize], self.id_of[pr.j as usize]));
                }
            }
        }
        self.forces_valid = true;
    }

    /// Form bonds (physics.md §4.1) between every pair of bondable materials that
    /// [`bond::form`] accepts now, with the search range enlarged by [`bond::formation_gap_m`].
    /// Pairs that broke before never re-form. Returns the number of new bonds.
    pub fn form_bonds(&mut self) -> Result<usize, DemError> {
        self.prepare()?;
        let r_max = self.radius.iter().cloned().fold(0.0, f64::max);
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
        for (pr, h) in self.pairs.iter().zip(self.hist.iter_mut()) {
            let law = &self.laws[pr.law as usize];
            let Some(params) = &law.bond else { continue };
            let key = (self.id_of[pr.i as usize], self.id_of[pr.j as usize]);
            if h.bond.is_some() || self.broken.contains(&key) {
                continue;
            }
            let (i, j) = (pr.i as usize, pr.j as usize);
            let d = self.pos[i] - self.pos[j];
            let dist = d.norm();
            if dist <= 0.0 {
                continue;
            }
            let kin = PairKinematics {
                normal: d / dist,
                distance_m: dist,
                radius_i_m: self.radius[i],
                radius_j_m: self.radius[j],
                velocity_i_m_s: self.vel[i],
                velocity_j_m_s: self.vel[j],
                angular_velocity_i_rad_s: self.omega[i],
                angular_velocity_j_rad_s: self.omega[j],
                mass_i_kg: self.mass[i],
                mass_j_kg: self.mass[j],
                id_i: self.id_of[i] as usize,
                id_j: self.id_of[j] as usize,
            };
            if let Some(state) = bond::form(params, &kin) {
                h.bond = Some(Box::new(state));
                formed += 1;
            }
        }
        for (f, h) in self.flags.iter_mut().zip(&self.hist) {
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
        for pr in &self.pairs {
            let (i, j) = (pr.i as usize, pr.j as usize);
            let delta = self.radius[i] + self.radius[j] - (self.pos[i] - self.pos[j]).norm();
            let rmin = self.radius[i].min(self.radius[j]);
            if delta > max_fraction * rmin {
                let (a, b) = (self.id_of[i] as usize, self.id_of[j] as usize);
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
        self.slot_of.len()
    }
    pub fn wall_count(&self) -> usize {
        self.walls.len()
    }
    fn slot(&self, id: usize) -> usize {
        self.slot_of[id] as usize
    }
    pub fn position(&self, id: usize) -> Vec3 {
        self.pos[self.slot(id)]
    }
    pub fn velocity(&self, id: usize) -> Vec3 {
        self.vel[self.slot(id)]
    }
    pub fn angular_velocity(&self, id: usize) -> Vec3 {
        self.omega[self.slot(id)]
    }
    pub fn radius(&self, id: usize) -> f64 {
        self.radius[self.slot(id)]
    }
    pub fn mass(&self, id: usize) -> f64 {
        self.mass[self.slot(id)]
    }
    pub fn material(&self, id: usize) -> usize {
        self.mat[self.slot(id)] as usize
    }
    pub fn is_kinematic(&self, id: usize) -> bool {
        self.kinematic[self.slot(id)]
    }
    /// Total contact (and bond) force on the particle at the last force evaluation, gravity excluded.
    pub fn contact_force(&self, id: usize) -> Vec3 {
        self.force[self.slot(id)]
    }
    pub fn contact_torque(&self, id: usize) -> Vec3 {
        self.torque[self.slot(id)]
    }
    fn bulk<T: Copy>(&self, v: &[T]) -> Vec<T> {
        self.slot_of.iter().map(|&s| v[s as usize]).collect()
    }
    pub fn positions(&self) -> Vec<Vec3> {
        self.bulk(&self.pos)
    }
    pub fn velocities(&self) -> Vec<Vec3> {
        self.bulk(&self.vel)
    }
    pub fn angular_velocities(&self) -> Vec<Vec3> {
        self.bulk(&self.omega)
    }
    pub fn radii(&self) -> Vec<f64> {
        self.bulk(&self.radius)
    }
    pub fn masses(&self) -> Vec<f64> {
        self.bulk(&self.mass)
    }
    pub fn contact_forces(&self) -> Vec<Vec3> {
        self.bulk(&self.force)
    }
    pub fn set_velocity(&mut self, id: usize, v: Vec3) {
        let s = self.slot(id);
        self.vel[s] = v;
    }
    pub fn set_angular_velocity(&mut self, id: usize, w: Vec3) {
        let s = self.slot(id);
        self.omega[s] = w;
    }
    pub fn set_kinematic(&mut self, id: usize, kinematic: bool) {
        let s = self.slot(id);
        self.kinematic[s] = kinematic;
    }
    /// Move a particle (forces a neighbour-list rebuild).
    pub fn set_position(&mut self, id: usize, x: Vec3) {
        let s = self.slot(id);
        self.pos[s] = x;
        self.needs_rebuild = true;
        self.forces_valid = false;
    }
    /// Kinetic energy (translational + rotational) of the free (non-kinematic) particles, J.
    pub fn kinetic_energy(&self) -> f64 {
        (0..self.pos.len())
            .filter(|&s| !self.kinematic[s])
            .map(|s| {
                0.5 * self.mass[s] * self.vel[s].norm_squared()
                    + 0.5 * self.inertia[s] * self.omega[s].norm_squared()
            })
            .sum()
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
        self.hist.iter().filter(|h| h.active).count()
    }
    pub fn wall_contact_count(&self) -> usize {
        self.whist.iter().filter(|h| h.active).count()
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
        self.pairs.iter().zip(&self.hist).filter_map(|(pr, h)| {
            h.bond.as_deref().map(|b| {
                (
                    self.id_of[pr.i as usize] as usize,
                    self.id_of[pr.j as usize] as usize,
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
