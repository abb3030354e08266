//! The load cell after full fracture (`post_fracture = "settle"`, docs/film.md §4 "After
//! fracture").
//!
//! Why: the model's strip is elastic–brittle (EDEM's bond, [physics.md](../../docs/physics.md)
//! §9 pitfall 6), so at fracture it holds the elastic energy of ~50 % strain; the fragments snap
//! back, ring undamped and collide with the clamps. The release wave needs L/c ≈ 2 ms (sim and
//! real time alike) to reach the jaw. At the real 5 mm/s the jaw moves a few micrometres in
//! that time and the real film's plastic and viscous losses absorb the recoil, so a texture
//! analyser reads about 0 N right after fracture. The sped-up pull (200×) stretches the same
//! milliseconds over millimetres of travel: `configs/tensile_tiny.toml` read −6.1 N (3× the
//! peak; −11.2 N between samples) in its 0.5 mm after fracture. Measured on that config, a
//! low-pass filter of the force cannot separate the two (an exponential filter of 0.04 mm still
//! swings to −3.8 N, and lowers the peak), because the recoil lasts as long as the travel the
//! filter would have to average over.
//!
//! What it does. At the first sample at which the clamps are disconnected (the tensile distance)
//! both jaws are held and every free sphere's velocity and spin are damped,
//! `v ← v e^(−Δt/τ)`, for `settle_time_constants` τ. τ = 1/(π √(K/m)) is the critical damping
//! time of the strip's slowest mode: K the measured initial stiffness (N/m), m the free spheres'
//! mass, and the fixed–free bar's fundamental ω₁ = (π/2)√(K/m) (critical for `2ω₁ = 1/τ`). Then
//! the pull resumes: the fragment bonded to the upper jaw is set moving with it (no jolt), the
//! others rest, and the damping continues relative to those velocities while `post_break_mm`
//! is recorded. In jaw travel the hold takes no time, as the real test's recoil takes none.
//!
//! Invariant: everything up to and including the fracture sample is the undamped run, bit for
//! bit, so the peak force (when it precedes the disconnection, as at h = 2 and 4) and the tensile
//! distance do not change.

use serde::Serialize;

use crate::dem::{Vec3, World};
use crate::lab::{LabError, RunContext};

use super::build;
use super::measure::{Sample, UnionFind};
use crate::dem::bond::BondParams;

/// What the settling hold did (recorded in the result's `post_fracture`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SettleReport {
    /// Damping time constant τ (s).
    pub tau_s: f64,
    pub hold_s: f64,
    pub hold_steps: u64,
    /// The strip stiffness and free mass τ was computed from.
    pub stiffness_n_m: f64,
    pub free_mass_kg: f64,
}

/// The strip's parts the settling needs.
pub(super) struct Jaws<'a> {
    pub lower: &'a [usize],
    pub upper: &'a [usize],
    pub bond: &'a BondParams,
    pub bonds_formed: usize,
}

/// Damp every free sphere toward its reference velocity by the factor `keep` (spin toward 0).
fn damp(world: &mut World, reference: &[Vec3], keep: f64) {
    for (i, r) in reference.iter().enumerate() {
        if world.is_kinematic(i) {
            continue;
        }
        let v = world.velocity(i);
        world.set_velocity(i, *r + (v - *r) * keep);
        let w = world.angular_velocity(i);
        world.set_angular_velocity(i, w * keep);
    }
}

/// Hold, settle and resume after the fracture sample at `break_mm` (see the module header);
/// appends the samples of `post_break_mm` of travel to `curve`.
#[allow(clippy::too_many_arguments)]
pub(super) fn settle_and_resume(
    world: &mut World,
    jaws: &Jaws,
    stiffness_n_mm: f64,
    settle_time_constants: f64,
    speed_m_s: f64,
    every_steps: u64,
    break_mm: f64,
    post_break_mm: f64,
    curve: &mut Vec<Sample>,
    ctx: &RunContext,
) -> Result<SettleReport, LabError> {
    let n = world.particle_count();
    let dt = world
        .time_step_s()
        .ok_or_else(|| LabError::Other("the engine chose no time step".into()))?;
    let free_mass_kg: f64 = (0..n)
        .filter(|&i| !world.is_kinematic(i))
        .map(|i| world.mass(i))
        .sum();
    let stiffness_n_m = stiffness_n_mm * 1e3;
    if !(stiffness_n_m.is_finite() && stiffness_n_m > 0.0 && free_mass_kg > 0.0) {
        return Err(LabError::Other(format!(
            "post_fracture = \"settle\" needs a positive initial stiffness (measured {stiffness_n_mm} N/mm); use post_fracture = \"raw\""
        )));
    }
    let tau_s = 1.0 / (std::f64::consts::PI * (stiffness_n_m / free_mass_kg).sqrt());
    let keep = (-dt / tau_s).exp();
    let hold_steps = (settle_time_constants * tau_s / dt).round() as u64;
    for &i in jaws.upper {
        world.set_velocity(i, Vec3::zeros());
    }
    let mut reference = vec![Vec3::zeros(); n];
    for k in 0..hold_steps {
        world.step()?;
        damp(world, &reference, keep);
        if k % 1000 == 0 && ctx.cancelled() {
            return Err(LabError::Cancelled);
        }
    }
    let mut uf = UnionFind::new(n);
    for (a, b, _) in world.bonds() {
        uf.union(a, b);
    }
    let mut upper_roots: Vec<usize> = jaws.upper.iter().map(|&i| uf.find(i)).collect();
    upper_roots.sort_unstable();
    upper_roots.dedup();
    let pull = Vec3::new(speed_m_s, 0.0, 0.0);
    for (i, r) in reference.iter_mut().enumerate() {
        if upper_roots.binary_search(&uf.find(i)).is_ok() {
            *r = pull;
            world.set_velocity(i, pull);
        }
    }
    for &i in jaws.upper {
        world.set_velocity(i, pull);
    }
    let t0 = world.time_s();
    let end_mm = break_mm + post_break_mm;
    let mut steps = 0u64;
    loop {
        world.step()?;
        damp(world, &reference, keep);
        steps += 1;
        let u_mm = break_mm + speed_m_s * (world.time_s() - t0) * 1e3;
        if steps.is_multiple_of(every_steps) || u_mm >= end_mm {
            let (force_n, lower_force_n) = build::jaw_forces(world, jaws.lower, jaws.upper);
            curve.push(Sample {
                displacement_mm: u_mm,
                force_n,
                lower_force_n,
                broken_bonds: jaws.bonds_formed - world.bond_count(),
                connected: false,
                kinetic_energy_j: world.kinetic_energy(),
                bond_energy_j: build::bond_energy_j(world, jaws.bond),
            });
            ctx.progress((u_mm / end_mm).min(1.0));
            if ctx.cancelled() {
                return Err(LabError::Cancelled);
            }
        }
        if u_mm >= end_mm {
            break;
        }
    }
    Ok(SettleReport {
        tau_s,
        hold_s: hold_steps as f64 * dt,
        hold_steps,
        stiffness_n_m,
        free_mass_kg,
    })
}
