//! Building a mixture test: the world of soil layers, film pieces and walls, the random
//! placement of the pieces, the generation and settling of one layer block, and the stack of
//! blocks the repose test starts from.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dem::bond::BondParams;
use crate::dem::combine::mean_interaction;
use crate::dem::{
    InteractionTable, Material, ParticleInit, TimeStepRule, Vec3, World, WorldConfig,
};
use crate::lab::film::{PieceClass, piece};
use crate::lab::generate::{RadiusDistribution, Region, fill};
use crate::lab::kernel::rest::GRAVITY_M_S2;
use crate::lab::kernel::runner::run_until;
use crate::lab::kernel::walls::{base_plate, upright_cylinder};
use crate::lab::{LabError, RunContext};

use super::spec::{LayerConfig, MixtureConfig, PieceCounts, block_seed};

/// One film sphere: the index of its piece and its position (m).
type PiecePlacement = (usize, [f64; 3]);

/// What a grain is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Grain {
    /// A soil grain of layer `layer` (index into the config's layers).
    Soil { layer: usize },
    /// A sphere of film piece `piece` (index into the block's `pieces`).
    Film { piece: usize },
}

/// A settled layer block, as saved in the cache.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    pub layer: String,
    pub seed: u64,
    /// Class of every piece, in placement order (largest first).
    pub pieces: Vec<PieceClass>,
    pub grains: Vec<Grain>,
    /// Centres (m) as `f64::to_bits`, so that a reload is exact.
    pub positions_bits: Vec<[u64; 3]>,
    pub radii_bits: Vec<u64>,
    /// Bonds formed in the block before it fell, and intact when it was saved.
    pub bonds_formed: usize,
    pub bonds_intact: usize,
    pub at_rest: bool,
    pub settle_time_s: f64,
    pub height_m: f64,
}

impl Block {
    pub fn positions(&self) -> Vec<[f64; 3]> {
        self.positions_bits
            .iter()
            .map(|p| p.map(f64::from_bits))
            .collect()
    }
    pub fn radii(&self) -> Vec<f64> {
        self.radii_bits.iter().map(|r| f64::from_bits(*r)).collect()
    }
    /// Pieces per class.
    pub fn piece_counts(&self) -> PieceCounts {
        let n = |c: PieceClass| self.pieces.iter().filter(|p| **p == c).count();
        PieceCounts {
            small: n(PieceClass::Small),
            medium: n(PieceClass::Medium),
            large: n(PieceClass::Large),
        }
    }
    pub fn film_particles(&self) -> usize {
        self.grains
            .iter()
            .filter(|g| matches!(g, Grain::Film { .. }))
            .count()
    }
}

/// Material ids: 0 cylinder wall, 1 base, 2.. soil layers, then one per film piece.
pub(super) const WALL: usize = 0;
pub(super) const BASE: usize = 1;
pub(super) const SOIL0: usize = 2;

/// A world with walls, all soil layers and `piece_classes.len()` film materials.
pub(super) fn mixture_world(
    cfg: &MixtureConfig,
    piece_classes: &[PieceClass],
    seed: u64,
    threads: usize,
) -> Result<World, LabError> {
    let h = &cfg.scaling;
    let nl = cfg.layers.len();
    let film0 = SOIL0 + nl;
    let n = film0 + piece_classes.len();
    let film_mat = Material {
        density_kg_m3: cfg.film.density_kg_m3,
        shear_modulus_pa: cfg.film.shear_modulus_pa,
        poisson: cfg.film.poisson,
    };
    let mut materials = vec![cfg.walls.funnel.material(), cfg.walls.base.material()];
    materials.extend(cfg.layers.iter().map(|l| l.soil.material()));
    materials.extend(std::iter::repeat_n(film_mat, piece_classes.len()));
    let mut table = InteractionTable::new(n);
    let funnel = cfg.walls.funnel.interaction(h).law("walls.funnel")?;
    let base = cfg.walls.base.interaction(h).law("walls.base")?;
    let soil_film = cfg
        .interactions
        .soil_film
        .interaction(h)
        .law("interactions.soil_film")?;
    for a in 0..nl {
        let sa = &cfg.layers[a].soil;
        table.set(SOIL0 + a, WALL, funnel.clone());
        table.set(SOIL0 + a, BASE, base.clone());
        for b in a..nl {
            let sb = &cfg.layers[b].soil;
            let mut it = sa.interaction(h);
            if a != b {
                it = mean_interaction(&it, &sb.interaction(h));
            }
            table.set(SOIL0 + a, SOIL0 + b, it.law(&format!("layers[{a}].soil"))?);
        }
        for p in 0..piece_classes.len() {
            table.set(SOIL0 + a, film0 + p, soil_film.clone());
        }
    }
    let ff = cfg
        .interactions
        .film_film
        .interaction(h)
        .law("interactions.film_film")?;
    let bonds: Vec<BondParams> = PieceClass::ALL
        .iter()
        .map(|c| cfg.model_bond(*c, seed))
        .collect();
    for (p, class) in piece_classes.iter().enumerate() {
        table.set(film0 + p, WALL, funnel.clone());
        table.set(film0 + p, BASE, base.clone());
        let ci = PieceClass::ALL.iter().position(|c| c == class).unwrap_or(0);
        table.set(
            film0 + p,
            film0 + p,
            ff.clone().with_bond(bonds[ci].clone()),
        );
        for q in p + 1..piece_classes.len() {
            table.set(film0 + p, film0 + q, ff.clone());
        }
    }
    let config = WorldConfig {
        time_step: TimeStepRule::Fraction(cfg.time_step_fraction),
        threads,
        ..Default::default()
    };
    let mut world = World::new(materials, table, config)?;
    world.add_wall(base_plate(BASE))?;
    Ok(world)
}

/// Uniformly random rotation matrix (Shoemake's unit quaternion).
fn random_rotation(rng: &mut ChaCha8Rng) -> [[f64; 3]; 3] {
    let (u1, u2, u3): (f64, f64, f64) = (rng.r#gen(), rng.r#gen(), rng.r#gen());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (x, y, z, w) = (
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    );
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Random placements of a block's pieces: each piece (largest first) gets a uniformly random
/// orientation and position with all spheres inside the cylinder `radius_m × height_m` and every
/// sphere farther than the bond contact range from the spheres of earlier pieces.
pub(super) fn place_pieces(
    cfg: &MixtureConfig,
    counts: &PieceCounts,
    radius_m: f64,
    height_m: f64,
    rng: &mut ChaCha8Rng,
    field: &str,
) -> Result<(Vec<PieceClass>, Vec<PiecePlacement>), LabError> {
    let rf = cfg.film_radius_m();
    let min_dist = cfg.film.bond.contact_radius_factor.max(1.0) * 2.0 * rf * 1.05;
    let mut classes = Vec::new();
    let mut spheres: Vec<PiecePlacement> = Vec::new();
    for class in [PieceClass::Large, PieceClass::Medium, PieceClass::Small] {
        let template = piece(class, rf, cfg.film.thickness_mm * 1e-3)?;
        for _ in 0..counts.of(class) {
            let mut placed = false;
            for _ in 0..crate::lab::generate::MAX_ATTEMPTS {
                let rot = random_rotation(rng);
                let c = [
                    rng.gen_range(-radius_m..=radius_m),
                    rng.gen_range(-radius_m..=radius_m),
                    rng.gen_range(0.0..=height_m),
                ];
                let cand = template.clone().placed(rot, c);
                let inside = cand.positions.iter().all(|p| {
                    (p[0] * p[0] + p[1] * p[1]).sqrt() <= radius_m - rf
                        && p[2] >= rf
                        && p[2] <= height_m - rf
                });
                if !inside {
                    continue;
                }
                let clear = cand.positions.iter().all(|p| {
                    spheres.iter().all(|(_, q)| {
                        (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
                            >= min_dist * min_dist
                    })
                });
                if !clear {
                    continue;
                }
                let id = classes.len();
                classes.push(class);
                spheres.extend(cand.positions.iter().map(|p| (id, *p)));
                placed = true;
                break;
            }
            if !placed {
                return Err(LabError::invalid(
                    format!("{field}.pieces"),
                    format!(
                        "could not place a {class:?} piece after {} attempts: too many pieces for the block; lower the count or block.fill_packing",
                        crate::lab::generate::MAX_ATTEMPTS
                    ),
                ));
            }
        }
    }
    Ok((classes, spheres))
}

/// Solid volume of the soil of layer `l` and of `film` film spheres (m³).
fn solid_volume_m3(cfg: &MixtureConfig, l: &LayerConfig, film: usize) -> f64 {
    let r = l.soil.model_radius_m(&cfg.scaling);
    let s = l.soil.radius_spread;
    let v = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    l.soil_particles as f64 * v(r) * (1.0 + s * s) + film as f64 * v(cfg.film_radius_m())
}

/// Generate and settle the block of layer `k` (no cache).
pub fn generate_block(
    cfg: &MixtureConfig,
    k: usize,
    seed: u64,
    ctx: &RunContext,
) -> Result<Block, LabError> {
    let l = &cfg.layers[k];
    let field = format!("layers[{k}]");
    let bseed = block_seed(seed, k);
    let mut rng = ChaCha8Rng::seed_from_u64(bseed);
    let rc = 0.5 * cfg.block.diameter_mm * 1e-3;
    let [_, r_max] = l.soil.model_radius_range_m(&cfg.scaling);
    let inner = rc - r_max.max(cfg.film_radius_m());
    let film_estimate: usize = PieceClass::ALL
        .iter()
        .map(|c| {
            let (w, len) = c.size_m();
            let d = 2.0 * cfg.film_radius_m();
            l.pieces.of(*c) * ((w / d).ceil() as usize) * ((len / d).ceil() as usize)
        })
        .sum();
    // Loose column of the block's solids, at least tall enough for the longest piece to stand in
    // it (random orientations need the room; a narrow block would otherwise never place one).
    let longest = PieceClass::ALL
        .iter()
        .filter(|c| l.pieces.of(**c) > 0)
        .map(|c| c.size_m().1)
        .fold(0.0, f64::max);
    let col_h = (solid_volume_m3(cfg, l, film_estimate)
        / (cfg.block.fill_packing * std::f64::consts::PI * inner * inner))
        .max(longest + 4.0 * cfg.film_radius_m());
    let (classes, film) = place_pieces(cfg, &l.pieces, inner, col_h, &mut rng, &field)?;
    let existing: Vec<(Vec3, f64)> = film
        .iter()
        .map(|(_, p)| (Vec3::new(p[0], p[1], p[2]), cfg.film_radius_m()))
        .collect();
    let [rmin, rmax] = l.soil.model_radius_range_m(&cfg.scaling);
    let region = Region::Cylinder {
        center_m: [0.0, 0.0, 0.0],
        radius_m: inner,
        height_m: col_h,
    };
    let soil = fill(
        &region,
        &RadiusDistribution::Uniform {
            min_m: rmin,
            max_m: rmax,
        },
        l.soil_particles,
        bseed ^ 0x5011,
        &existing,
        &field,
    )
    .map_err(|e| match e {
        LabError::Invalid { message, .. } => LabError::invalid(
            format!("{field}.soil_mass_g"),
            format!("{message}; lower block.fill_packing or the soil mass"),
        ),
        other => other,
    })?;
    let threads = cfg.plan.threads.unwrap_or(ctx.threads);
    let mut world = mixture_world(cfg, &classes, bseed, threads)?;
    let film0 = SOIL0 + cfg.layers.len();
    let mut grains = Vec::new();
    for (piece_id, p) in &film {
        world.add_particle(ParticleInit::new(
            film0 + piece_id,
            cfg.film_radius_m(),
            Vec3::new(p[0], p[1], p[2]),
        ))?;
        grains.push(Grain::Film { piece: *piece_id });
    }
    for (p, r) in &soil {
        world.add_particle(ParticleInit::new(SOIL0 + k, *r, *p))?;
        grains.push(Grain::Soil { layer: k });
    }
    world.add_wall(upright_cylinder(0.0, rc, col_h + 4.0 * r_max, WALL))?;
    let bonds_formed = world.form_bonds()?;
    let d = l.soil.model_diameter_m(&cfg.scaling);
    let mean_mass = l.soil.mean_particle_mass_kg(&cfg.scaling);
    let mut watch = cfg.rest.watch(mean_mass, d, f64::INFINITY);
    let fall_s = (2.0 * col_h / GRAVITY_M_S2).sqrt();
    let at_rest = run_until(
        &mut world,
        cfg.block.settle_max_s.max(fall_s),
        cfg.rest.check_every_s,
        ctx,
        (0.0, 1.0),
        |w| w.time_s() > fall_s && watch.at_rest(w),
    )?;
    let positions = world.positions();
    let radii = world.radii();
    let height_m = positions
        .iter()
        .zip(&radii)
        .map(|(p, r)| p.z + r)
        .fold(0.0, f64::max);
    Ok(Block {
        layer: l.layer.clone(),
        seed: bseed,
        pieces: classes,
        grains,
        positions_bits: positions
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect(),
        radii_bits: radii.iter().map(|r| r.to_bits()).collect(),
        bonds_formed,
        bonds_intact: world.bond_count(),
        at_rest,
        settle_time_s: world.time_s(),
        height_m,
    })
}

/// The coupled model: the blocks stacked in one cylinder, the last layer of the config (the
/// deepest) at the bottom, bonds re-formed stress-free in the saved configuration (§4.1).
pub(super) struct Stack {
    pub world: World,
    /// The lifted cylinder's wall id.
    pub cylinder: usize,
    pub soil_particles: usize,
    pub film_particles: usize,
    pub bonds_formed: usize,
}

pub(super) fn stack(
    cfg: &MixtureConfig,
    blocks: &[&Block],
    seed: u64,
    threads: usize,
) -> Result<Stack, LabError> {
    let nl = blocks.len();
    let mut classes = Vec::new();
    let mut piece_offset = Vec::with_capacity(nl);
    for b in blocks {
        piece_offset.push(classes.len());
        classes.extend(b.pieces.iter().copied());
    }
    let mut world = mixture_world(cfg, &classes, seed, threads)?;
    let film0 = SOIL0 + nl;
    let d = cfg.mean_soil_diameter_m();
    let rf = cfg.film_radius_m();
    let mut z0 = 0.0;
    let (mut soil_n, mut film_n) = (0, 0);
    for k in (0..nl).rev() {
        let b = blocks[k];
        let zmin = b
            .positions()
            .iter()
            .zip(b.radii())
            .map(|(p, r)| p[2] - r)
            .fold(f64::INFINITY, f64::min);
        let shift = z0 - zmin.min(0.0);
        for ((p, r), g) in b.positions().iter().zip(b.radii()).zip(&b.grains) {
            let (mat, radius) = match g {
                Grain::Soil { layer } => {
                    soil_n += 1;
                    (SOIL0 + layer, r)
                }
                Grain::Film { piece } => {
                    film_n += 1;
                    (film0 + piece_offset[k] + piece, rf)
                }
            };
            world.add_particle(ParticleInit::new(
                mat,
                radius,
                Vec3::new(p[0], p[1], p[2] + shift),
            ))?;
        }
        z0 = shift + b.height_m + cfg.block.stack_gap_d * d;
    }
    let rc = 0.5 * cfg.block.diameter_mm * 1e-3;
    let cylinder = world.add_wall(upright_cylinder(0.0, rc, z0 + 2.0 * d, WALL))?;
    let bonds_formed = world.form_bonds()?;
    Ok(Stack {
        world,
        cylinder,
        soil_particles: soil_n,
        film_particles: film_n,
        bonds_formed,
    })
}
