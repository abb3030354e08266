//! `experiment = "mixture_repose"`: the paper's coupled soil–residual-film model (docs/physics.md §7.3)
//! and a repose test on it.
//!
//! Pipeline, as the paper describes its block-based construction:
//! 1. **Blocks.** Per plough layer, a cylindrical block of that layer's soil mixed with bonded film
//!    pieces of the three size classes (10 × 20, 20 × 60, 40 × 90 mm from [`crate::lab::film::piece`]) in
//!    the counts the spec gives (inputs: the paper shows its counts only graphically, and
//!    `korla_2024.toml`'s shares 0.6/0.3/0.1 are an assumption). Pieces get a uniformly random
//!    orientation and position, soil grains are inserted around them at random
//!    ([`crate::lab::generate::fill`]), and the block falls freely and settles in the cylinder.
//! 2. **Cache.** A settled block is saved as JSON (positions and radii as exact `f64` bit patterns)
//!    under `cache_dir`, keyed by the SHA-256 of everything that determines it (layer, soil, film,
//!    interactions, block geometry, scaling, seed, time step, engine version), and reused by any
//!    later run with the same key. A run always continues from the saved representation, so a
//!    fresh and a cached run give identical numbers.
//! 3. **Coupled model.** The four blocks are stacked in one cylinder, deepest layer (150–200 mm)
//!    at the bottom and 0–50 mm on top, as in the field; bonds are re-formed stress-free in the
//!    saved configuration (§4.1).
//! 4. **Repose.** The stack settles, the cylinder is lifted (lifted-cylinder method, §7.1; a 90 mm
//!    piece cannot pass a funnel outlet without folding, so the funnel is not used here) and the
//!    heap's angle is extracted by [`crate::lab::angle::extract`] over all grains, soil and film.
//!
//! `method = "pour"` replaces steps 1–4 up to the release by the rising pour of [`pour`]: soil
//! grains and whole bonded pieces in interleaved batches onto the growing heap (the stack of
//! blocks stands as a column at the calibrated surface energies; docs/repose.md, mixture
//! section). Rest, angle and heap verdict are the same for both methods.
//!
//! Interactions (Table 1 of the paper): soil–film restitution 0.31, static friction 0.68, rolling
//! ("kinetic") 0.28; film–film 0.86, 0.65, 0.43. The soil–film JKR surface energy is not reported:
//! it is the spec field `interactions.soil_film.surface_energy_j_m2` (default 0, docs/physics.md §7.3
//! UNVERIFIED), the handle of the gap-analysis mechanism `soil_film_adhesion`. Like every surface
//! energy in demcal it is stated at the reference size and multiplied by `scaling_factor` (§6).
//! Soil–soil pairs of two different layers use the mean of the two layers' coefficients (not
//! reported; assumption).
//!
//! Each film piece has a material of its own (same properties, same film–film law): bonds form
//! only between spheres of one material, so two pieces that touch never fuse when bonds are formed
//! in a settled block.
//!
//! Invariants: the spec is fully checked before anything runs (errors name the dotted field); the
//! generator places exactly the requested pieces per class and layer; same spec and seed ⇒ same
//! result; results record seed, input_hash, engine_version and the resolved settings.
//!
//! | module | its job |
//! | --- | --- |
//! | [`spec`] | the typed spec and the checked [`MixtureConfig`] |
//! | [`build`] | the world, piece placement, block generation, the stack |
//! | [`blocks`] | settled blocks through the lab's disk cache |
//! | [`pour`] | the rising pour of soil and pieces (`method = "pour"`) |
//! | [`measure`] | result objects |

pub mod blocks;
pub mod build;
pub mod measure;
pub mod pour;
pub mod spec;

use std::time::Instant;

use serde_json::Value;

use crate::lab::angle::extract;
use crate::lab::heap::HeapVerdict;
use crate::lab::kernel::replicates::{NoHeapSeed, no_heap_as_failed, replicated};
use crate::lab::kernel::rest::Watch;
use crate::lab::kernel::runner::run_until;
use crate::lab::{LabError, RunContext};

pub use crate::lab::repose::plot_svg;
pub use blocks::{BlockSource, block, cache_dir};
pub use build::{Block, Grain, generate_block};
pub use measure::{MixtureRun, run_json};
pub use pour::PouredLayer;
pub use spec::{
    BlockSpec, FilmSpec, InteractionsSpec, LayerConfig, LayerSpec, LiftSpec, MixtureConfig,
    MixtureMethod, MixtureSpec, PairSpec, PieceCounts,
};

/// How the mixture reached the plate: the lifted stack of blocks, or the poured batches.
#[derive(Debug, Clone)]
pub enum Deposit {
    Cylinder {
        blocks: Vec<(Block, BlockSource)>,
        block_wall_time_s: f64,
    },
    Pour {
        layers: Vec<PouredLayer>,
        batches: usize,
    },
}

/// The mixture on the plate, released, before it comes to rest.
struct Released {
    world: crate::dem::World,
    deposit: Deposit,
    soil_particles: usize,
    film_particles: usize,
    bonds_formed: usize,
    warnings: Vec<String>,
}

/// Mean soil grain mass over all layers (kg), weighted by grain count.
fn mean_soil_mass_kg(cfg: &MixtureConfig) -> f64 {
    let n: usize = cfg.layers.iter().map(|l| l.soil_particles).sum();
    cfg.layers
        .iter()
        .map(|l| l.soil.mean_particle_mass_kg(&cfg.scaling) * l.soil_particles as f64)
        .sum::<f64>()
        / n.max(1) as f64
}

/// The lifted cylinder: blocks, stack, settle, lift.
fn lift_cylinder(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<Released, LabError> {
    let start = Instant::now();
    let nl = cfg.layers.len();
    let mut blocks = Vec::with_capacity(nl);
    for k in 0..nl {
        let report = |f: f64| ctx.progress(0.4 * (k as f64 + f) / nl as f64);
        let sub = ctx.with_progress(&report);
        blocks.push(block(cfg, k, seed, &sub)?);
    }
    let block_wall_time_s = start.elapsed().as_secs_f64();
    let mut warnings = Vec::new();
    for (b, _) in &blocks {
        if !b.at_rest {
            warnings.push(format!(
                "block {} not at rest after block.settle_max_s = {} s",
                b.layer, cfg.block.settle_max_s
            ));
        }
    }
    let settled: Vec<&Block> = blocks.iter().map(|(b, _)| b).collect();
    let build::Stack {
        mut world,
        cylinder: cyl,
        soil_particles,
        film_particles,
        bonds_formed,
    } = build::stack(cfg, &settled, seed, threads)?;
    let d = cfg.mean_soil_diameter_m();
    let mut watch = cfg.rest.watch(mean_soil_mass_kg(cfg), d, f64::INFINITY);
    run_until(
        &mut world,
        cfg.block.settle_max_s,
        cfg.rest.check_every_s,
        ctx,
        (0.4, 0.5),
        |w| watch.at_rest(w),
    )?;
    let fill_top = Watch::heap_height(&world, f64::INFINITY);
    world.set_wall_velocity(
        cyl,
        crate::dem::Vec3::new(0.0, 0.0, cfg.cylinder.lift_speed_m_s),
    );
    run_until(
        &mut world,
        (fill_top + 2.0 * d) / cfg.cylinder.lift_speed_m_s,
        cfg.rest.check_every_s,
        ctx,
        (0.5, 0.7),
        |_| false,
    )?;
    world.remove_wall(cyl);
    Ok(Released {
        world,
        deposit: Deposit::Cylinder {
            blocks,
            block_wall_time_s,
        },
        soil_particles,
        film_particles,
        bonds_formed,
        warnings,
    })
}

/// The rising pour of soil grains and whole pieces ([`pour`]).
fn pour_batches(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<Released, LabError> {
    let p = pour::pour(cfg, seed, threads, ctx)?;
    Ok(Released {
        world: p.world,
        deposit: Deposit::Pour {
            layers: p.layers,
            batches: p.batches,
        },
        soil_particles: p.soil_particles,
        film_particles: p.film_particles,
        bonds_formed: p.bonds_formed,
        warnings: Vec::new(),
    })
}

/// Run one seed: deposit the mixture by the configured method, rest, angle, heap verdict.
pub fn run_seed(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<MixtureRun, LabError> {
    let start = Instant::now();
    let Released {
        mut world,
        deposit,
        soil_particles,
        film_particles,
        bonds_formed,
        mut warnings,
    } = match cfg.method {
        MixtureMethod::Cylinder => lift_cylinder(cfg, seed, threads, ctx)?,
        MixtureMethod::Pour => pour_batches(cfg, seed, threads, ctx)?,
    };
    let d = cfg.mean_soil_diameter_m();
    let release_t = world.time_s();
    let mut watch = cfg.rest.watch(mean_soil_mass_kg(cfg), d, f64::INFINITY);
    let ke_threshold_j = watch.ke_threshold_j;
    let at_rest = run_until(
        &mut world,
        cfg.rest.max_time_s,
        cfg.rest.check_every_s,
        ctx,
        (0.7, 1.0),
        |w| watch.at_rest(w),
    )?;
    if !at_rest {
        warnings.push(format!(
            "not at rest after rest.max_time_s = {} s (KE/N = {:.3e} J, threshold {:.3e} J); the angle is of a moving pile",
            cfg.rest.max_time_s,
            Watch::translational_ke_per_particle(&world),
            ke_threshold_j
        ));
    }
    let positions: Vec<[f64; 3]> = world.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    let radii = world.radii();
    let fit = extract(&positions, &radii, 0.0, None, &cfg.angle)?;
    let wall_radius_m = match cfg.method {
        MixtureMethod::Cylinder => Some(0.5 * cfg.block.diameter_mm * 1e-3),
        MixtureMethod::Pour => None,
    };
    let heap = HeapVerdict::judge(&fit, wall_radius_m, &cfg.heap).into_result(seed)?;
    ctx.progress(1.0);
    Ok(MixtureRun {
        seed,
        fit,
        heap,
        particles: positions.len(),
        soil_particles,
        film_particles,
        bonds_formed,
        bonds_intact: world.bond_count(),
        at_rest,
        settle_time_s: world.time_s() - release_t,
        simulated_time_s: world.time_s(),
        time_step_s: world.time_step_s().unwrap_or(f64::NAN),
        steps: world.step_count(),
        wall_time_s: start.elapsed().as_secs_f64(),
        deposit,
        warnings,
    })
}

/// Run a checked config: one seed (a seed without a heap is [`LabError::NoHeap`]), or
/// `replicates` seeds in parallel with mean, sd and 95 % CI over the seeds that formed a cone and
/// the others listed with their causes (the repose test's rule, [`crate::lab::kernel::replicates::split_failed`]).
pub fn run_config(cfg: &MixtureConfig, ctx: &RunContext) -> Result<Value, LabError> {
    replicated(
        cfg,
        &cfg.plan,
        ctx,
        run_seed_or_no_heap,
        |cfg, outcome| match outcome {
            Ok(run) => Ok(run_json(cfg, &run)),
            Err((seed, causes)) => Err(LabError::NoHeap { seed, causes }),
        },
        measure::many_json,
    )
}

/// A seed whose heap did not form is a failed measurement, kept for the summary to list.
fn run_seed_or_no_heap(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<Result<MixtureRun, NoHeapSeed>, LabError> {
    no_heap_as_failed(run_seed(cfg, seed, threads, ctx))
}
