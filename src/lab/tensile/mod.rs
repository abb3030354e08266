//! `experiment = "tensile"`: a bonded film strip pulled between two jaws (docs/physics.md §7.2).
//!
//! The strip (a [`SheetSpec`](crate::lab::film::SheetSpec) lattice, coarsened by h per §6) lies along x. Particles whose lattice
//! column lies within `clamp_length_mm` of an end are clamped: the lower jaw's are kinematic at
//! rest, the upper jaw's kinematic at the simulated jaw speed `V = speed_mm_s × speedup` along +x
//! (ω = 0). The free particles start on the affine velocity field `v = V (x − x_lo)/(x_hi − x_lo)`,
//! which is the exact quasi-static motion of the elastic strip, so pulling faster than 5 mm/s does
//! not launch a stress wave; the energy check below still flags a pull that is not quasi-static.
//!
//! Measured every `sample_mm` of jaw travel u = V t: the jaw force F (the pull the upper clamp
//! particles receive from the rest of the strip, −Σ F_x, N), the broken-bond count, the kinetic
//! energy of the free particles and the elastic bond energy. Definitions (docs/film.md §4):
//! - `peak_force_n` = max F; `displacement_at_peak_mm` = u there.
//! - `tensile_distance_mm` = u at the first sample at which the intact bonds no longer connect the
//!   two clamp sets (union–find), i.e. jaw travel at complete fracture; `force_drop_distance_mm` =
//!   u at the first sample after the peak with F < 10 % of the peak (reported alongside).
//! - `kinetic_to_strain_energy_ratio` = kinetic energy of the free particles / elastic bond
//!   energy, at the highest-force sample before the first bond breaks; above
//!   `quasi_static_limit` the result carries a warning.
//!
//! Invariants: the spec is checked (dotted field paths) before anything runs; the same spec and
//!
//! | module | its job |
//! | --- | --- |
//! | [`spec`] | the typed spec and the checked [`TensileConfig`] |
//! | [`build`] | the model bond and the strip with its clamps |
//! | [`measure`] | curve samples, responses, result objects |

pub mod build;
pub mod measure;
pub mod settle;
pub mod spec;

use std::time::Instant;

use serde_json::Value;

use crate::dem::Control;
use crate::lab::kernel::replicates::replicated;
use crate::lab::kernel::runner::{Progress, Span, run_phase};
use crate::lab::{LabError, RunContext};

pub use build::{Strip, build_strip};
pub use measure::{
    CurveAnalysis, Sample, TensileRun, UnionFind, analyze, clamps_connected, plot_svg, run_json,
    slope,
};
pub use spec::{
    PostFracture, PullDirection, StripSpec, TensileConfig, TensileSpec, paper_film_interaction,
    paper_film_material, parse_spec,
};

/// Run one seed to fracture (plus `post_break_mm`) or `max_displacement_mm`.
pub fn run_seed(
    cfg: &TensileConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<TensileRun, LabError> {
    let start = Instant::now();
    let mut strip = build_strip(cfg, seed, threads)?;
    let v = cfg.simulated_speed_m_s();
    strip.world.prepare()?;
    let dt = strip.world.time_step_s().unwrap_or(0.0);
    let every = ((cfg.sample_mm * 1e-3 / (v * dt)).round() as u64).max(1);
    let duration = cfg.max_displacement_mm * 1e-3 / v;
    let expected_mm = {
        let b = &strip.bond;
        let spacing = 2.0 * cfg.scaling.length(cfg.sheet.radius_mm * 1e-3);
        let strain = b.critical_normal_stress_pa / b.normal_stiffness_n_m3 / spacing;
        (1.1 * strain * strip.gauge_length_m * 1e3 + cfg.post_break_mm).min(cfg.max_displacement_mm)
    };
    let mut curve = Vec::new();
    let mut broken_seen = usize::MAX;
    let mut connected = true;
    let mut break_mm: Option<f64> = None;
    let (f0, fl0) = strip.jaw_forces();
    curve.push(Sample {
        displacement_mm: 0.0,
        force_n: f0,
        lower_force_n: fl0,
        broken_bonds: 0,
        connected: true,
        kinetic_energy_j: strip.world.kinetic_energy(),
        bond_energy_j: strip.bond_energy_j(),
    });
    let Strip {
        world,
        lower,
        upper,
        bond: bondp,
        bonds_formed: formed,
        ..
    } = &mut strip;
    let (lower, upper, bondp, formed) = (&*lower, &*upper, &*bondp, *formed);
    let settling = cfg.post_fracture == PostFracture::Settle && cfg.post_break_mm > 0.0;
    run_phase(
        world,
        Span::Exactly {
            duration_s: duration,
            every_steps: every,
        },
        ctx,
        Progress::Observer,
        |w| {
            let broken = formed - w.bond_count();
            if connected && broken != broken_seen {
                broken_seen = broken;
                connected = clamps_connected(
                    w.particle_count(),
                    w.bonds().map(|(a, b, _)| (a, b)),
                    lower,
                    upper,
                );
            }
            let u_mm = v * w.time_s() * 1e3;
            let (force_n, lower_force_n) = build::jaw_forces(w, lower, upper);
            curve.push(Sample {
                displacement_mm: u_mm,
                force_n,
                lower_force_n,
                broken_bonds: broken,
                connected,
                kinetic_energy_j: w.kinetic_energy(),
                bond_energy_j: build::bond_energy_j(w, bondp),
            });
            if !connected && break_mm.is_none() {
                break_mm = Some(u_mm);
            }
            ctx.progress(u_mm / expected_mm);
            match break_mm {
                Some(_) if settling => Control::Stop,
                Some(b) if u_mm >= b + cfg.post_break_mm => Control::Stop,
                _ => Control::Continue,
            }
        },
    )?;
    let settled = match break_mm {
        Some(b) if settling => Some(settle::settle_and_resume(
            world,
            &settle::Jaws {
                lower,
                upper,
                bond: bondp,
                bonds_formed: formed,
            },
            settle_stiffness_n_mm(&analyze(&curve), b),
            cfg.settle_time_constants,
            v,
            every,
            b,
            cfg.post_break_mm,
            &mut curve,
            ctx,
        )?),
        _ => None,
    };
    let analysis = analyze(&curve);
    let mut warnings = Vec::new();
    if analysis.tensile_distance_mm.is_none() {
        warnings.push(format!(
            "the strip did not fracture within max_displacement_mm = {} mm",
            cfg.max_displacement_mm
        ));
    }
    if analysis.kinetic_to_strain_energy_ratio > cfg.quasi_static_limit {
        warnings.push(format!(
            "not quasi-static: kinetic/strain energy before the first break = {:.3e} > quasi_static_limit = {:.3e}; lower speedup (simulated jaw speed {:.1} mm/s)",
            analysis.kinetic_to_strain_energy_ratio,
            cfg.quasi_static_limit,
            v * 1e3
        ));
    }
    Ok(TensileRun {
        seed,
        analysis,
        curve,
        particles: strip.world.particle_count(),
        bonds_formed: strip.bonds_formed,
        clamped_particles: [strip.lower.len(), strip.upper.len()],
        gauge_length_mm: strip.gauge_length_m * 1e3,
        section_factor: strip.section_factor,
        time_step_s: dt,
        steps: strip.world.step_count(),
        wall_time_s: start.elapsed().as_secs_f64(),
        settle: settled,
        warnings,
    })
}

/// Run a checked config: one seed, or `replicates` seeds in parallel (rayon) with a summary.
pub fn run_config(cfg: &TensileConfig, ctx: &RunContext) -> Result<Value, LabError> {
    replicated(
        cfg,
        &cfg.plan,
        ctx,
        run_seed,
        |cfg, run| Ok(run_json(cfg, &run)),
        |cfg, runs, wall_time_s| Ok(measure::replicates_json(cfg, &runs, wall_time_s)),
    )
}

/// The strip's stiffness for the settling hold's time constant: the fitted initial stiffness, or
/// where that fit has no value (a strip that yields or breaks within the first samples) the
/// secant stiffness, peak force over the travel to fracture. τ depends on it as K^(−1/2), so the
/// secant (softer than the initial slope) only lengthens the hold.
fn settle_stiffness_n_mm(a: &measure::CurveAnalysis, break_mm: f64) -> f64 {
    if a.initial_stiffness_n_mm.is_finite() && a.initial_stiffness_n_mm > 0.0 {
        a.initial_stiffness_n_mm
    } else {
        a.peak_force_n / break_mm
    }
}
