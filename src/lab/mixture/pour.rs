//! `method = "pour"`: the rising pour of the soil–film mixture (docs/repose.md, mixture section).
//!
//! Why: the lifted cylinder releases the settled stack as one body. Bonded pieces tie its cohesive
//! soil together, and at the calibrated surface energies the body stands as a column when the
//! cylinder is lifted, so no heap forms and there is no angle to compare with the measured
//! 50.38°. The paper's test pours its mixed sample through a funnel, which deposits it grain by
//! grain and piece by piece on the growing heap. This protocol does the same at model scale, with
//! the repose test's rising pour ([`crate::lab::repose::PourSpec`]).
//!
//! Protocol. Every layer's soil is split into batches of one stream column
//! (`pour.stream_diameter_mm` × `pour.batch_height_d` d̄ at `pour.batch_packing`), and the
//! layer's pieces are spread evenly over its batches in a seeded random order. The batches of
//! all layers are interleaved by their share of their layer (batch j of n_k at (j + ½)/n_k), so
//! the poured sample is mixed as the paper's is. For each batch, `pour.drop_height_d` d̄ above the
//! highest grain:
//! 1. its whole pieces, each with a uniformly random orientation, in a zone as wide as the stream
//!    or the largest piece's diagonal and as tall as the longest piece;
//! 2. above them, one diameter higher, the soil column, filled at random.
//!
//! The next batch follows once this one had the time to fall from its top to the release height,
//! `sqrt(2 (H + drop + d̄) / g)`. After the last batch the heap comes to rest as in the cylinder
//! protocol and is judged by the same heap verdict, without a container wall.
//!
//! Bonds: every piece is built once, flat and unloaded, in a parking stack beside the apparatus
//! (kinematic at rest, farther apart than the bond range), and its bonds are formed there at the
//! start, stress-free: exactly its lattice bonds. A batch moves its pieces rigidly into the
//! release zone and sets them free. Bonds are never formed again, so a piece that sheared or
//! folded on the heap gains no bonds between spheres that were not lattice neighbours (forming
//! bonds per batch gave 20 such bonds over the 12 pieces of `configs/mixture_pour_tiny.toml`).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::dem::{ParticleInit, Vec3, World};
use crate::lab::film::{PieceClass, piece};
use crate::lab::generate::{RadiusDistribution, Region, fill};
use crate::lab::kernel::rest::GRAVITY_M_S2;
use crate::lab::kernel::runner::run_until;
use crate::lab::{LabError, RunContext};

use super::build::{SOIL0, mixture_world, place_pieces};
use super::spec::{MixtureConfig, PieceCounts, block_seed};

/// One batch of the pour: soil grains and pieces of one layer.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Batch {
    pub layer: usize,
    pub soil: usize,
    pub pieces: PieceCounts,
}

/// What the pour put on the plate, per layer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PouredLayer {
    pub layer: String,
    pub pieces: PieceCounts,
    pub soil_particles: usize,
    pub film_particles: usize,
    pub batches: usize,
}

/// The poured heap before it comes to rest.
pub(super) struct Poured {
    pub world: World,
    pub layers: Vec<PouredLayer>,
    pub soil_particles: usize,
    pub film_particles: usize,
    pub bonds_formed: usize,
    pub batches: usize,
}

/// Stream radius for grain centres (m) and height (m) of one soil column.
fn column(cfg: &MixtureConfig, layer: usize) -> (f64, f64) {
    let r_max = cfg.layers[layer].soil.model_radius_range_m(&cfg.scaling)[1];
    (
        0.5 * cfg.pour.stream_diameter_mm * 1e-3 - r_max,
        cfg.pour.batch_height_d * cfg.mean_soil_diameter_m(),
    )
}

/// The batches of the pour, in pouring order (see the module header).
pub(super) fn schedule(cfg: &MixtureConfig, seed: u64) -> Vec<Batch> {
    let mut rng = ChaCha8Rng::seed_from_u64(block_seed(seed, cfg.layers.len()) ^ 0x9047);
    let mut keyed: Vec<(f64, usize, Batch)> = Vec::new();
    for (k, l) in cfg.layers.iter().enumerate() {
        let (radius_m, height_m) = column(cfg, k);
        let grain_m3 = l.soil.mean_particle_mass_kg(&cfg.scaling) / l.soil.density_kg_m3;
        let per_batch =
            ((cfg.pour.batch_packing * std::f64::consts::PI * radius_m * radius_m * height_m
                / grain_m3)
                .floor() as usize)
                .max(1);
        let n = l
            .soil_particles
            .div_ceil(per_batch)
            .max(usize::from(l.pieces.total() > 0));
        let mut order: Vec<PieceClass> = PieceClass::ALL
            .iter()
            .flat_map(|c| std::iter::repeat_n(*c, l.pieces.of(*c)))
            .collect();
        order.shuffle(&mut rng);
        let np = order.len();
        for j in 0..n {
            let mut pieces = PieceCounts::default();
            for c in &order[j * np / n..(j + 1) * np / n] {
                match c {
                    PieceClass::Small => pieces.small += 1,
                    PieceClass::Medium => pieces.medium += 1,
                    PieceClass::Large => pieces.large += 1,
                }
            }
            let soil = (j + 1) * l.soil_particles / n - j * l.soil_particles / n;
            keyed.push((
                (j as f64 + 0.5) / n as f64,
                k,
                Batch {
                    layer: k,
                    soil,
                    pieces,
                },
            ));
        }
    }
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    keyed.into_iter().map(|(_, _, b)| b).collect()
}

/// Piece classes of the schedule in placement order (per batch largest first, as
/// [`place_pieces`] places them): one film material each.
fn piece_classes(batches: &[Batch]) -> Vec<PieceClass> {
    batches
        .iter()
        .flat_map(|b| {
            [PieceClass::Large, PieceClass::Medium, PieceClass::Small]
                .into_iter()
                .flat_map(move |c| std::iter::repeat_n(c, b.pieces.of(c)))
        })
        .collect()
}

/// Radius and height (m) of the zone a batch's pieces are placed in.
fn piece_zone(cfg: &MixtureConfig, pieces: &PieceCounts) -> (f64, f64) {
    let rf = cfg.film_radius_m();
    let (diagonal, longest) = PieceClass::ALL
        .iter()
        .filter(|c| pieces.of(**c) > 0)
        .map(|c| {
            let (w, l) = c.size_m();
            ((w * w + l * l).sqrt(), l)
        })
        .fold((0.0, 0.0), |(d, l), (dc, lc)| {
            (f64::max(d, dc), f64::max(l, lc))
        });
    (
        (0.5 * cfg.pour.stream_diameter_mm * 1e-3).max(0.5 * diagonal + 2.0 * rf),
        longest + 4.0 * rf,
    )
}

/// Simulated time of the pour (s), for the budget: every batch's fall time.
pub(super) fn duration_s(cfg: &MixtureConfig) -> f64 {
    let d = cfg.mean_soil_diameter_m();
    schedule(cfg, cfg.plan.seed)
        .iter()
        .map(|b| {
            let pieces_h = if b.pieces.total() > 0 {
                piece_zone(cfg, &b.pieces).1 + d
            } else {
                0.0
            };
            fall_time_s(cfg, column(cfg, b.layer).1 + pieces_h)
        })
        .sum()
}

/// Time for a batch released `height_m` tall to fall clear of its release zone (s).
fn fall_time_s(cfg: &MixtureConfig, height_m: f64) -> f64 {
    let d = cfg.mean_soil_diameter_m();
    (2.0 * (height_m + cfg.pour.drop_height_d * d + d) / GRAVITY_M_S2).sqrt()
}

/// Highest grain top among the free particles (m; 0 on an empty plate): the parked pieces do
/// not count.
fn heap_top_m(world: &World) -> f64 {
    world
        .positions()
        .iter()
        .zip(world.radii())
        .enumerate()
        .filter(|(id, _)| !world.is_kinematic(*id))
        .map(|(_, (p, r))| p.z + r)
        .fold(0.0, f64::max)
}

/// Park every piece flat, one above the other, beside the apparatus (x beyond twice the radius of
/// a 30° cone holding the whole sample), form their bonds, and return the particle ids of each
/// piece in template order.
fn park(
    world: &mut World,
    cfg: &MixtureConfig,
    classes: &[PieceClass],
    film0: usize,
) -> Result<(Vec<Vec<usize>>, usize), LabError> {
    let rf = cfg.film_radius_m();
    let thickness_m = cfg.film.thickness_mm * 1e-3;
    let solid_m3: f64 = cfg
        .layers
        .iter()
        .map(|l| l.soil_mass_g * 1e-3 / l.soil.density_kg_m3)
        .sum();
    let cone_r = (3.0 * solid_m3 / 0.55 / (std::f64::consts::PI * 30f64.to_radians().tan())).cbrt();
    let x_park = 2.0 * cone_r + 0.5 * 0.09 + 0.5 * cfg.pour.stream_diameter_mm * 1e-3;
    let spacing = 1.1 * cfg.film.bond.contact_radius_factor.max(1.0) * 2.0 * rf;
    let mut ids = Vec::with_capacity(classes.len());
    let mut own = 0;
    for (p, class) in classes.iter().enumerate() {
        let template = piece(*class, rf, thickness_m)?;
        own += template
            .bond_pairs(cfg.film.bond.contact_radius_factor)
            .len();
        let z = rf + p as f64 * spacing;
        let mut piece_ids = Vec::with_capacity(template.len());
        for q in &template.positions {
            let mut init =
                ParticleInit::new(film0 + p, rf, Vec3::new(q[0] + x_park, q[1], q[2] + z));
            init.kinematic = true;
            piece_ids.push(world.add_particle(init)?);
        }
        ids.push(piece_ids);
    }
    let formed = world.form_bonds()?;
    if formed != own {
        return Err(LabError::Other(format!(
            "the parked pieces formed {formed} bonds, their lattices have {own}"
        )));
    }
    Ok((ids, formed))
}

/// Pour the mixture onto the plate; returns once the last batch has fallen clear.
pub(super) fn pour(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<Poured, LabError> {
    let batches = schedule(cfg, seed);
    let classes = piece_classes(&batches);
    let mut world = mixture_world(cfg, &classes, seed, threads)?;
    let film0 = SOIL0 + cfg.layers.len();
    let rf = cfg.film_radius_m();
    let (parked, bonds_formed) = park(&mut world, cfg, &classes, film0)?;
    let d = cfg.mean_soil_diameter_m();
    let mut rng = ChaCha8Rng::seed_from_u64(block_seed(seed, cfg.layers.len()) ^ 0x9055);
    let mut layers: Vec<PouredLayer> = cfg
        .layers
        .iter()
        .map(|l| PouredLayer {
            layer: l.layer.clone(),
            pieces: PieceCounts::default(),
            soil_particles: 0,
            film_particles: 0,
            batches: 0,
        })
        .collect();
    let mut next_piece = 0usize;
    let mut draw = 0u64;
    for (i, b) in batches.iter().enumerate() {
        let field = format!("layers[{}]", b.layer);
        let top = heap_top_m(&world);
        let mut bottom = top + cfg.pour.drop_height_d * d;
        if b.pieces.total() > 0 {
            let (zone_r, zone_h) = piece_zone(cfg, &b.pieces);
            let (placed, spheres) =
                place_pieces(cfg, &b.pieces, zone_r - rf, zone_h, &mut rng, &field)?;
            let mut sphere_of = vec![0usize; placed.len()];
            for (local, p) in &spheres {
                let id = parked[next_piece + local][sphere_of[*local]];
                sphere_of[*local] += 1;
                world.set_position(id, Vec3::new(p[0], p[1], p[2] + bottom));
                world.set_kinematic(id, false);
            }
            next_piece += placed.len();
            let l = &mut layers[b.layer];
            l.pieces.small += b.pieces.small;
            l.pieces.medium += b.pieces.medium;
            l.pieces.large += b.pieces.large;
            l.film_particles += spheres.len();
            bottom += zone_h + d;
        }
        let (radius_m, height_m) = column(cfg, b.layer);
        if b.soil > 0 {
            let soil = &cfg.layers[b.layer].soil;
            let [min_m, max_m] = soil.model_radius_range_m(&cfg.scaling);
            let region = Region::Cylinder {
                center_m: [0.0, 0.0, bottom + max_m],
                radius_m,
                height_m,
            };
            let grains = fill_batch(&region, min_m, max_m, b.soil, seed, &mut draw, &field)?;
            for (p, r) in grains {
                world.add_particle(ParticleInit::new(SOIL0 + b.layer, r, p))?;
            }
        }
        let l = &mut layers[b.layer];
        l.soil_particles += b.soil;
        l.batches += 1;
        let released = bottom + height_m - top - cfg.pour.drop_height_d * d;
        let share = |k: usize| 0.7 * k as f64 / batches.len() as f64;
        run_until(
            &mut world,
            fall_time_s(cfg, released),
            cfg.rest.check_every_s,
            ctx,
            (share(i), share(i + 1)),
            |_| false,
        )?;
    }
    Ok(Poured {
        world,
        soil_particles: layers.iter().map(|l| l.soil_particles).sum(),
        film_particles: layers.iter().map(|l| l.film_particles).sum(),
        layers,
        bonds_formed,
        batches: batches.len(),
    })
}

/// Random insertion of one soil batch; a dense draw that fails is drawn again (up to 20 times),
/// as in the repose test's pour.
fn fill_batch(
    region: &Region,
    min_m: f64,
    max_m: f64,
    count: usize,
    seed: u64,
    draw: &mut u64,
    field: &str,
) -> Result<Vec<(Vec3, f64)>, LabError> {
    let radii = RadiusDistribution::Uniform { min_m, max_m };
    for _ in 0..20 {
        let s = (seed ^ 0x5011)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(*draw);
        *draw += 1;
        match fill(region, &radii, count, s, &[], field) {
            Ok(g) => return Ok(g),
            Err(LabError::Invalid { .. }) => continue,
            Err(other) => return Err(other),
        }
    }
    Err(LabError::invalid(
        "pour.batch_packing",
        format!(
            "{field}: a soil batch of {count} grains did not fit its stream column after 20 draws; lower pour.batch_packing"
        ),
    ))
}
