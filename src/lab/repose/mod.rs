//! `experiment = "repose"`: the virtual angle-of-repose test (docs/physics.md §7.1).
//!
//! Two protocols on a rough base plate (high sliding and rolling friction, so the bottom layer
//! cannot run away, §7.1/§9.1):
//! * **funnel** (default, the paper's method): the sample is placed by random non-overlapping
//!   insertion in a column above a cone-frustum funnel whose outlet is closed by a disk; it falls in
//!   and settles; the disk is removed and the stream builds a heap on the plate. `fill = "pour"`
//!   keeps the outlet open from the start instead (the sample streams straight through).
//! * **cylinder** (lifted cylinder): the sample settles in a cylinder standing on the plate, the
//!   cylinder is lifted at constant speed and removed once clear of the grains.
//!
//! The run ends when the pile is at rest — translational kinetic energy per particle below
//! `rest.ke_ratio · m̄ g d̄` and the heap height changing by less than `rest.height_tolerance_d · d̄`,
//! both held for `rest.hold_s` — or at `rest.max_time_s` (then `at_rest = false` and a warning).
//! The angle comes from [`super::angle::extract`] on the grains below the funnel outlet.
//!
//! Invariants: the spec is fully checked before anything runs (errors name the dotted field);
//! the same spec and seed give the same numbers (the engine is deterministic for a thread count,
//! replicates use seeds `seed, seed+1, …`); every result records the resolved settings.

//!
//! | module | its job |
//! | --- | --- |
//! | [`spec`] | the typed spec and the checked [`ReposeConfig`] |
//! | [`build`] | the world, the sample's insertion and the release protocols |
//! | [`measure`] | the heap's angle and verdict, result objects |

pub mod build;
pub mod measure;
pub mod spec;

use std::time::Instant;

use serde_json::Value;

use crate::lab::kernel::replicates::{NoHeapSeed, replicated};
use crate::lab::kernel::rest::Watch;
use crate::lab::kernel::runner::run_until;
use crate::lab::{LabError, RunContext};

pub use measure::{ReposeRun, plot_svg, run_json};
pub use spec::{CylinderSpec, FunnelFill, FunnelSpec, Method, PourSpec, ReposeConfig, ReposeSpec};

/// Run one seed of the configured protocol.
pub fn run_seed(
    cfg: &ReposeConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<ReposeRun, LabError> {
    let start = Instant::now();
    let mut world = build::base_world(cfg, threads)?;
    let d = cfg.mean_diameter_m();
    let mean_mass = cfg.soil.mean_particle_mass_kg(&cfg.scaling);
    let mut warnings = Vec::new();
    let (release_t, below_z) = build::release(&mut world, cfg, seed, ctx)?;
    let mut watch = cfg.rest.watch(mean_mass, d, below_z);
    let rest_progress = if cfg.method == Method::Pour {
        (0.8, 1.0)
    } else {
        (0.2, 1.0)
    };
    let at_rest = run_until(
        &mut world,
        cfg.rest.max_time_s,
        cfg.rest.check_every_s,
        ctx,
        rest_progress,
        |w| watch.at_rest(w),
    )?;
    let end_t = world.time_s();
    if !at_rest {
        warnings.push(format!(
            "not at rest after rest.max_time_s = {} s (KE/N = {:.3e} J, threshold {:.3e} J); the angle is of a moving pile",
            cfg.rest.max_time_s,
            Watch::translational_ke_per_particle(&world),
            watch.ke_threshold_j
        ));
    }
    let heap = measure::measure_heap(&world, cfg, seed, below_z, end_t - release_t, &mut warnings)?;
    ctx.progress(1.0);
    Ok(ReposeRun {
        seed,
        particles: world.particle_count(),
        particles_in_heap: heap.in_heap,
        particles_retained: heap.retained,
        at_rest,
        settle_time_s: end_t - release_t,
        simulated_time_s: end_t,
        ke_per_particle_j: Watch::translational_ke_per_particle(&world),
        ke_threshold_j: watch.ke_threshold_j,
        time_step_s: world.time_step_s().unwrap_or(f64::NAN),
        steps: world.step_count(),
        wall_time_s: start.elapsed().as_secs_f64(),
        fit: heap.fit,
        heap: heap.verdict,
        warnings,
    })
}

/// Run a checked config: one seed, or `replicates` seeds in parallel with a summary over the
/// seeds that formed a heap (a seed without a heap is listed, not averaged).
pub fn run_config(cfg: &ReposeConfig, ctx: &RunContext) -> Result<Value, LabError> {
    replicated(
        cfg,
        &cfg.plan,
        ctx,
        run_seed_or_no_heap,
        measure::one_json,
        measure::many_json,
    )
}

/// A seed whose heap did not form is a failed measurement, kept for the summary to list.
fn run_seed_or_no_heap(
    cfg: &ReposeConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<Result<ReposeRun, NoHeapSeed>, LabError> {
    match run_seed(cfg, seed, threads, ctx) {
        Ok(run) => Ok(Ok(run)),
        Err(LabError::NoHeap { seed, causes }) => Ok(Err((seed, causes))),
        Err(other) => Err(other),
    }
}
