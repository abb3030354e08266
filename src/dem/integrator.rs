//! Time integration: velocity Verlet (kick–drift–kick) for translation and rotation of spheres
//! (docs/physics.md §5.1) and the choice of the time step from the Rayleigh step of the smallest,
//! stiffest particle and the bond limit (§5.2, §5.4).
//!
//! The forces of step n+1 use the full-step positions and the half-step velocities (the one
//! consistent choice §5.1 asks for; test B4). Each particle's update is independent, so the
//! per-particle loops are split into chunks across threads without changing a bit.

use rayon::prelude::*;

use super::bond;
use super::contact::{ContactHistory, PairLaw};
use super::guards::{self, Fault};
use super::material::Material;
use super::neighbour::PairIdx;
use super::state::Particles;
use super::{DemError, Vec3};

/// Upper bound on `time_step_fraction` and on an explicit step, as a fraction of the Rayleigh
/// step: the top of the usual range 0.1–0.4 (docs/physics.md §5.2). Dense frictional packs already
/// jitter at 0.4 (the tangential–rotational contact mode is stiffer than the normal one); the
/// settling test measured a kinetic-energy plateau of 7e-5 of the potential drop at 0.4 against
/// < 1e-7 at 0.2, so keep the default 0.2.
pub const MAX_TIME_STEP_FRACTION: f64 = 0.4;

/// How the time step is chosen (docs/physics.md §5.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStepRule {
    /// `fraction × T_R` of the smallest/stiffest particle present (default 0.2).
    Fraction(f64),
    /// An explicit step (s), rejected above `MAX_TIME_STEP_FRACTION × T_R`.
    Fixed(f64),
}

/// Particles per parallel chunk in the integrator.
const CHUNK: usize = 1024;

/// `min T_R` over the particles present (§5.2), before any fraction; `None` without particles.
pub(crate) fn rayleigh_time_step_s(p: &Particles, materials: &[Material]) -> Option<f64> {
    let mut min_r = vec![f64::INFINITY; materials.len()];
    for (r, &m) in p.radius.iter().zip(&p.mat) {
        min_r[m as usize] = min_r[m as usize].min(*r);
    }
    min_r
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite())
        .map(|(m, &r)| materials[m].rayleigh_time_step_s(r))
        .reduce(f64::min)
}

/// Stable step imposed by the bonds (§5.4), if any bond exists: the minimum over the bonded
/// particles of [`bond::stable_time_step`] with the particle's bond count.
pub(crate) fn bond_time_step_s(
    p: &Particles,
    pairs: &[PairIdx],
    hist: &[ContactHistory],
    laws: &[PairLaw],
) -> Option<f64> {
    let mut count = vec![0usize; p.len()];
    for (pr, h) in pairs.iter().zip(hist) {
        if h.bond.is_some() {
            count[pr.i as usize] += 1;
            count[pr.j as usize] += 1;
        }
    }
    let mut best: Option<f64> = None;
    for (pr, h) in pairs.iter().zip(hist) {
        if h.bond.is_none() {
            continue;
        }
        let Some(params) = &laws[pr.law as usize].bond else {
            continue;
        };
        for s in [pr.i as usize, pr.j as usize] {
            if let Some(t) =
                bond::stable_time_step(params, p.mass[s], p.inertia[s], p.radius[s], count[s])
            {
                best = Some(best.map_or(t, |b| b.min(t)));
            }
        }
    }
    best
}

/// The step for `rule` given the Rayleigh step `t_r` and the bond step `t_b` (∞ when absent).
pub(crate) fn choose_time_step(rule: TimeStepRule, t_r: f64, t_b: f64) -> Result<f64, DemError> {
    match rule {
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

/// First half kick and drift of every particle: `v += ½Δt (F/m + g)`, `ω += ½Δt T/I` (free
/// particles only), `x += Δt v`. Returns the largest squared displacement since the last
/// rebuild (max is exact, so the chunking does not matter).
pub(crate) fn kick_drift(
    p: &mut Particles,
    dt: f64,
    g: Vec3,
    pool: Option<&rayon::ThreadPool>,
) -> f64 {
    let half = 0.5 * dt;
    let n = p.len();
    let (force, torque, pos_ref) = (&p.force[..n], &p.torque[..n], &p.pos_ref[..n]);
    let (inv_m, inv_i, kin) = (&p.inv_mass[..n], &p.inv_inertia[..n], &p.kinematic[..n]);
    let kick_drift = |lo: usize, pos: &mut [Vec3], vel: &mut [Vec3], omega: &mut [Vec3]| -> f64 {
        let mut max_d2: f64 = 0.0;
        for (k, ((x, v), w)) in pos
            .iter_mut()
            .zip(vel.iter_mut())
            .zip(omega.iter_mut())
            .enumerate()
        {
            let s = lo + k;
            // Updated in locals and stored once, the new position is read back from registers
            // (see `Kick::apply` for why).
            let (mut nv, mut nw) = (*v, *w);
            if !kin[s] {
                nv += half * (force[s] * inv_m[s] + g);
                nw += (half * inv_i[s]) * torque[s];
            }
            *v = nv;
            *w = nw;
            let nx = *x + dt * nv;
            *x = nx;
            max_d2 = max_d2.max((nx - pos_ref[s]).norm_squared());
        }
        max_d2
    };
    let (pos, vel, omega) = (&mut p.pos[..n], &mut p.vel[..n], &mut p.omega[..n]);
    match pool {
        None => kick_drift(0, pos, vel, omega),
        Some(pool) => pool.install(|| {
            pos.par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .zip(omega.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, ((x, v), w))| kick_drift(c * CHUNK, x, v, w))
                .reduce(|| 0.0, f64::max)
        }),
    }
}

/// Second half kick with the new forces, fused with the divergence guard
/// ([`guards::check`]) so the state is read once; returns the lowest particle id at fault.
pub(crate) fn kick(
    p: &mut Particles,
    dt: f64,
    g: Vec3,
    max_speed_m_s: f64,
    pool: Option<&rayon::ThreadPool>,
) -> Fault {
    let k = Kick::new(dt, g, max_speed_m_s);
    let n = p.len();
    let (pos, force, torque) = (&p.pos[..n], &p.force[..n], &p.torque[..n]);
    let fixed = KickInputs {
        pos,
        inv_mass: &p.inv_mass[..n],
        inv_inertia: &p.inv_inertia[..n],
        kinematic: &p.kinematic[..n],
        id_of: &p.id_of[..n],
    };
    let (vel, omega) = (&mut p.vel[..n], &mut p.omega[..n]);
    match pool {
        None => k.apply(&fixed, 0, force, torque, vel, omega),
        Some(pool) => pool.install(|| {
            vel.par_chunks_mut(CHUNK)
                .zip(omega.par_chunks_mut(CHUNK))
                .enumerate()
                .map(|(c, (v, w))| {
                    let lo = c * CHUNK;
                    let hi = lo + v.len();
                    k.apply(&fixed, lo, &force[lo..hi], &torque[lo..hi], v, w)
                })
                .reduce(|| None, guards::first)
        }),
    }
}

/// The constants of the final half kick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Kick {
    half: f64,
    g: Vec3,
    bound2: f64,
}

/// What the final kick reads of every particle (whole arrays, indexed by slot).
pub(crate) struct KickInputs<'a> {
    pub pos: &'a [Vec3],
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub kinematic: &'a [bool],
    pub id_of: &'a [u32],
}

impl Kick {
    pub fn new(dt: f64, g: Vec3, max_speed_m_s: f64) -> Kick {
        Kick {
            half: 0.5 * dt,
            g,
            bound2: max_speed_m_s * max_speed_m_s,
        }
    }

    /// `v += ½Δt (F/m + g)`, `ω += ½Δt T/I` for the slots `lo..lo + vel.len()` (`force`,
    /// `torque`, `vel`, `omega` are that range), then the divergence guard.
    #[inline]
    pub fn apply(
        &self,
        fixed: &KickInputs<'_>,
        lo: usize,
        force: &[Vec3],
        torque: &[Vec3],
        vel: &mut [Vec3],
        omega: &mut [Vec3],
    ) -> Fault {
        let (half, g) = (self.half, self.g);
        let mut bad: Fault = None;
        for (k, (((v, w), f), q)) in vel
            .iter_mut()
            .zip(omega.iter_mut())
            .zip(force)
            .zip(torque)
            .enumerate()
        {
            let s = lo + k;
            // The new velocities are kept in locals for the guard. Written as `*v += …` and
            // then read back through `v`, the compiler stored x,y as one 16-byte and z as one
            // 8-byte store and reloaded y,z as one 16-byte load spanning both stores, which the
            // CPU cannot forward: a profile put a third of this loop's time on that load. Same
            // arithmetic, so the same bits.
            let (mut nv, mut nw) = (*v, *w);
            if !fixed.kinematic[s] {
                nv += half * (*f * fixed.inv_mass[s] + g);
                nw += (half * fixed.inv_inertia[s]) * *q;
            }
            *v = nv;
            *w = nw;
            if let Some(why) = guards::check(&nv, &fixed.pos[s], &nw, self.bound2) {
                guards::note(&mut bad, fixed.id_of[s], why);
            }
        }
        bad
    }
}
