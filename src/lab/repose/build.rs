//! Building a repose test: the world (soil, funnel wall and base plate materials, the plate), the
//! sample's random insertion, and the protocol that releases it onto the plate ([`release`]).

use crate::dem::{
    InteractionTable, ParticleInit, TimeStepRule, Vec3, Wall, WallShape, World, WorldConfig,
};
use crate::lab::generate::{RadiusDistribution, Region, fill};
use crate::lab::kernel::rest::{GRAVITY_M_S2, Watch};
use crate::lab::kernel::runner::run_until;
use crate::lab::kernel::walls::{base_plate, upright_cylinder};
use crate::lab::{LabError, RunContext};

use super::spec::{FunnelFill, Method, ReposeConfig};

/// Material ids in a repose world.
const SOIL: usize = 0;
const FUNNEL_WALL: usize = 1;
const BASE_WALL: usize = 2;

/// A world with the soil, funnel-wall and base materials and their interactions, plus the plate.
pub(super) fn base_world(cfg: &ReposeConfig, threads: usize) -> Result<World, LabError> {
    let h = &cfg.scaling;
    let mut table = InteractionTable::new(3);
    let soil = cfg.soil.interaction(h).law("soil")?;
    let funnel = cfg.walls.funnel.interaction(h).law("walls.funnel")?;
    let base = cfg.walls.base.interaction(h).law("walls.base")?;
    table.set(SOIL, SOIL, soil);
    table.set(SOIL, FUNNEL_WALL, funnel);
    table.set(SOIL, BASE_WALL, base);
    let config = WorldConfig {
        time_step: TimeStepRule::Fraction(cfg.time_step_fraction),
        threads,
        ..Default::default()
    };
    let mut world = World::new(
        vec![
            cfg.soil.material(),
            cfg.walls.funnel.material(),
            cfg.walls.base.material(),
        ],
        table,
        config,
    )?;
    world.add_wall(base_plate(BASE_WALL))?;
    Ok(world)
}

fn add_grains(world: &mut World, grains: &[(Vec3, f64)]) -> Result<(), LabError> {
    for &(p, r) in grains {
        world.add_particle(ParticleInit::new(SOIL, r, p))?;
    }
    Ok(())
}

fn radii(cfg: &ReposeConfig) -> RadiusDistribution {
    let [min_m, max_m] = cfg.radius_range_m();
    RadiusDistribution::Uniform { min_m, max_m }
}

/// Random non-overlapping insertion of the sample; a failure names the packing setting to lower.
fn fill_or_explain(
    region: &Region,
    cfg: &ReposeConfig,
    seed: u64,
    field: &str,
) -> Result<Vec<(Vec3, f64)>, LabError> {
    fill(region, &radii(cfg), cfg.particles, seed, &[], "fill").map_err(|e| match e {
        LabError::Invalid { message, .. } => {
            LabError::invalid(field, format!("{message}; lower {field}"))
        }
        other => other,
    })
}

/// Height of a column of radius `radius_m` holding `n` grains of the config at solid fraction `packing`.
pub(super) fn column_height_m(cfg: &ReposeConfig, n: usize, radius_m: f64, packing: f64) -> f64 {
    let s = cfg.soil.radius_spread;
    let r = cfg.soil.model_radius_m(&cfg.scaling);
    let solid = n as f64 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * (1.0 + s * s);
    solid / (packing * std::f64::consts::PI * radius_m * radius_m)
}

/// The rising pour's release column (radius and height, m), grains per batch at
/// `pour.batch_packing`, and the time between batches: a batch released at rest clears its column
/// and the gap below it by then.
pub(super) struct PourSchedule {
    pub radius_m: f64,
    pub height_m: f64,
    pub per_batch: usize,
    pub interval_s: f64,
}

pub(super) fn pour_schedule(cfg: &ReposeConfig) -> PourSchedule {
    let p = &cfg.pour;
    let d = cfg.mean_diameter_m();
    let r_max = cfg.radius_range_m()[1];
    let radius_m = 0.5 * p.stream_diameter_mm * 1e-3 - r_max;
    let height_m = p.batch_height_d * d;
    let mean_volume = cfg.soil.mean_particle_mass_kg(&cfg.scaling) / cfg.soil.density_kg_m3;
    let per_batch = ((p.batch_packing * std::f64::consts::PI * radius_m * radius_m * height_m
        / mean_volume)
        .floor() as usize)
        .max(1);
    PourSchedule {
        radius_m,
        height_m,
        per_batch,
        interval_s: (2.0 * (height_m + p.drop_height_d * d + d) / GRAVITY_M_S2).sqrt(),
    }
}

/// Release the sample in batches above the rising heap top ([`super::spec::PourSpec`]); returns
/// once the last batch has fallen clear of its release column.
fn pour(
    world: &mut World,
    cfg: &ReposeConfig,
    seed: u64,
    ctx: &RunContext,
) -> Result<(), LabError> {
    let p = &cfg.pour;
    let d = cfg.mean_diameter_m();
    let r_max = cfg.radius_range_m()[1];
    let PourSchedule {
        radius_m: radius,
        height_m: height,
        per_batch,
        interval_s,
    } = pour_schedule(cfg);
    let mut released = 0;
    let mut batch = 0u64;
    let mut waits = 0;
    while released < cfg.particles {
        let count = per_batch.min(cfg.particles - released);
        // Above every grain: after `interval_s` the previous batch, if still falling, is below its
        // own release column, so this is the heap top or at most the last release height.
        let top = Watch::heap_height(world, f64::INFINITY);
        let bottom = top + p.drop_height_d * d;
        let region = Region::Cylinder {
            center_m: [0.0, 0.0, bottom + r_max],
            radius_m: radius,
            height_m: height,
        };
        let placed = fill(
            &region,
            &radii(cfg),
            count,
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(batch),
            &[],
            "pour",
        );
        let grains = match placed {
            Ok(g) => g,
            // A dense batch of large radii can fail to insert at random; wait and draw again.
            Err(LabError::Invalid { message, .. }) => {
                waits += 1;
                batch += 1;
                if waits > 20 {
                    return Err(LabError::invalid(
                        "pour.batch_packing",
                        format!("{message}; lower pour.batch_packing"),
                    ));
                }
                continue;
            }
            Err(other) => return Err(other),
        };
        add_grains(world, &grains)?;
        released += count;
        batch += 1;
        let share = released as f64 / cfg.particles as f64;
        run_until(
            world,
            interval_s,
            cfg.rest.check_every_s,
            ctx,
            (
                0.8 * (share - count as f64 / cfg.particles as f64),
                0.8 * share,
            ),
            |_| false,
        )?;
    }
    Ok(())
}

/// Fill the apparatus and release the sample onto the plate by the configured protocol. Returns
/// the release time (s) and the height below which grains belong to the heap (the funnel outlet;
/// infinity without a funnel).
pub(super) fn release(
    world: &mut World,
    cfg: &ReposeConfig,
    seed: u64,
    ctx: &RunContext,
) -> Result<(f64, f64), LabError> {
    let d = cfg.mean_diameter_m();
    let r_max = cfg.radius_range_m()[1];
    let mean_mass = cfg.soil.mean_particle_mass_kg(&cfg.scaling);
    let g = GRAVITY_M_S2;
    match cfg.method {
        Method::Funnel => {
            let f = &cfg.funnel;
            let z_out = f.outlet_height_mm * 1e-3;
            let z_top = z_out + f.height_mm * 1e-3;
            let r_top = 0.5 * f.top_diameter_mm * 1e-3;
            let r_out = 0.5 * f.outlet_diameter_mm * 1e-3;
            world.add_wall(Wall {
                shape: WallShape::Cone {
                    center_m: [0.0, 0.0, z_out],
                    axis: [0.0, 0.0, 1.0],
                    radius_bottom_m: r_out,
                    radius_top_m: r_top,
                    height_m: f.height_mm * 1e-3,
                },
                material: FUNNEL_WALL,
                velocity_m_s: Vec3::zeros(),
            })?;
            let col_r = r_top - r_max;
            let col_h = column_height_m(cfg, cfg.particles, col_r, f.fill_packing);
            world.add_wall(upright_cylinder(z_top, r_top, col_h + 2.0 * d, FUNNEL_WALL))?;
            let region = Region::Cylinder {
                center_m: [0.0, 0.0, z_top + 0.5 * d],
                radius_m: col_r,
                height_m: col_h,
            };
            add_grains(
                world,
                &fill_or_explain(&region, cfg, seed, "funnel.fill_packing")?,
            )?;
            if f.fill == FunnelFill::SettleThenOpen {
                let gate = world.add_wall(Wall {
                    shape: WallShape::Disk {
                        center_m: [0.0, 0.0, z_out],
                        normal: [0.0, 0.0, 1.0],
                        radius_m: r_out + d,
                    },
                    material: FUNNEL_WALL,
                    velocity_m_s: Vec3::zeros(),
                })?;
                let mut watch = cfg.rest.watch(mean_mass, d, f64::INFINITY).without_height();
                // A minimum fall time so that the calm check cannot fire before the grains land.
                let fall_s = (2.0 * (col_h + f.height_mm * 1e-3) / g).sqrt();
                run_until(
                    world,
                    f.settle_max_s.max(fall_s),
                    cfg.rest.check_every_s,
                    ctx,
                    (0.0, 0.2),
                    |w| w.time_s() > fall_s && watch.at_rest(w),
                )?;
                world.remove_wall(gate);
            }
            Ok((world.time_s(), z_out))
        }
        Method::Cylinder => {
            let c = &cfg.cylinder;
            let rc = 0.5 * c.diameter_mm * 1e-3;
            let col_h = column_height_m(cfg, cfg.particles, rc - r_max, c.fill_packing);
            let cyl = world.add_wall(upright_cylinder(0.0, rc, col_h + 2.0 * d, FUNNEL_WALL))?;
            let region = Region::Cylinder {
                center_m: [0.0, 0.0, 0.0],
                radius_m: rc - r_max,
                height_m: col_h,
            };
            add_grains(
                world,
                &fill_or_explain(&region, cfg, seed, "cylinder.fill_packing")?,
            )?;
            let mut watch = cfg.rest.watch(mean_mass, d, f64::INFINITY);
            let fall_s = (2.0 * col_h / g).sqrt();
            run_until(
                world,
                c.settle_max_s.max(fall_s),
                cfg.rest.check_every_s,
                ctx,
                (0.0, 0.2),
                |w| w.time_s() > fall_s && watch.at_rest(w),
            )?;
            let fill_top = Watch::heap_height(world, f64::INFINITY);
            world.set_wall_velocity(cyl, Vec3::new(0.0, 0.0, c.lift_speed_m_s));
            let lift_s = (fill_top + 2.0 * d) / c.lift_speed_m_s;
            run_until(
                world,
                lift_s,
                cfg.rest.check_every_s,
                ctx,
                (0.2, 0.5),
                |_| false,
            )?;
            world.remove_wall(cyl);
            Ok((world.time_s(), f64::INFINITY))
        }
        Method::Pour => {
            pour(world, cfg, seed, ctx)?;
            Ok((world.time_s(), f64::INFINITY))
        }
    }
}
