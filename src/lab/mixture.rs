//! `experiment = "mixture_repose"`: the paper's coupled soil–residual-film model (physics.md §7.3)
//! and a repose test on it.
//!
//! Pipeline, as the paper describes its block-based construction:
//! 1. **Blocks.** Per plough layer, a cylindrical block of that layer's soil mixed with bonded film
//!    pieces of the three size classes (10 × 20, 20 × 60, 40 × 90 mm from [`super::film::piece`]) in
//!    the counts the spec gives (inputs: the paper shows its counts only graphically, and
//!    `korla_2024.toml`'s shares 0.6/0.3/0.1 are an assumption). Pieces get a uniformly random
//!    orientation and position, soil grains are inserted around them at random
//!    ([`super::generate::fill`]), and the block falls freely and settles in the cylinder.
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
//!    heap's angle is extracted by [`super::angle::extract`] over all grains, soil and film.
//!
//! Interactions (Table 1 of the paper): soil–film restitution 0.31, static friction 0.68, rolling
//! ("kinetic") 0.28; film–film 0.86, 0.65, 0.43. The soil–film JKR surface energy is not reported:
//! it is the spec field `interactions.soil_film.surface_energy_j_m2` (default 0, physics.md §7.3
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

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::angle::{AngleFit, AngleSettings, extract, profile_chart};
use super::film::{PieceClass, piece};
use super::generate::{RadiusDistribution, Region, fill};
use super::heap::{HeapCriteria, HeapVerdict};
use super::replicates::{run_seeds, summarize};
use super::repose::{
    RestSpec, WallsSpec, Watch, covariates, integer, number, reject_unknown, run_until, section,
    section_over,
};
use super::scaling::ParticleScaling;
use super::soil::{KORLA_LAYERS, SoilLayer, SoilSpec};
use super::{LabError, RunContext};
use crate::dem::bond::BondParams;
use crate::dem::combine::mean_interaction;
use crate::dem::{
    Interaction, InteractionTable, Material, ParticleInit, RollingModel, TimeStepRule, Vec3, Wall,
    WallShape, World, WorldConfig,
};
use crate::plot::Plot;
use crate::provenance;

/// One film sphere: the index of its piece and its position (m).
type PiecePlacement = (usize, [f64; 3]);

/// Film material and the model resolution of the pieces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilmSpec {
    /// Table 1: 0.91 g/cm³.
    pub density_kg_m3: f64,
    /// Table 1 gives 8.3e8 Pa. The default is a reduced contact modulus of 5 MPa (the soil's):
    /// with 8.3e8 Pa the film's Rayleigh step is ~30× the soil's smaller and a mixture run takes
    /// over an hour. Film–film contacts get softer; soil–film contacts are dominated by the soft
    /// soil either way (E* changes by ~45 %, the pull-off force 3πγR* not at all). Bonds keep
    /// their own calibrated stiffness. Set 8.3e8 for the paper's value (slow).
    pub shear_modulus_pa: f64,
    /// Table 1: 0.42.
    pub poisson: f64,
    /// Film sheet thickness of the paper's model (mm).
    pub thickness_mm: f64,
    /// Radius of the film model spheres (mm). The paper's 0.2 mm would give ~25 000 spheres for one
    /// 40 × 90 mm piece; 2.5 mm gives 8, 48 and 144 spheres per small/medium/large piece.
    pub particle_radius_mm: f64,
    /// Radius at which the bond parameters are stated (the paper's 0.2 mm); the bonds are scaled
    /// by h = particle_radius_mm / reference_radius_mm (§6) and by the sheet's section factor.
    pub reference_radius_mm: f64,
    /// Bond parameters at the reference radius (default: the paper's Table 6 optimum).
    pub bond: BondParams,
}

impl Default for FilmSpec {
    fn default() -> Self {
        FilmSpec {
            density_kg_m3: 910.0,
            shear_modulus_pa: 5e6,
            poisson: 0.42,
            thickness_mm: 0.8,
            particle_radius_mm: 2.5,
            reference_radius_mm: 0.2,
            bond: super::film::paper_bond(),
        }
    }
}

/// One pair law of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairSpec {
    pub restitution: f64,
    pub static_friction: f64,
    /// The paper's "kinetic friction", read as rolling friction (physics.md §0.1).
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    /// JKR surface energy at the reference size (J/m²; × scaling_factor in the model).
    pub surface_energy_j_m2: f64,
}

impl PairSpec {
    fn interaction(&self, h: f64) -> Interaction {
        Interaction {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            rolling_model: self.rolling_model,
            rolling_damping_ratio: super::soil::DEFAULT_ROLLING_DAMPING_RATIO,
            surface_energy_j_m2: self.surface_energy_j_m2 * h,
            ..Default::default()
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InteractionsSpec {
    pub soil_film: PairSpec,
    pub film_film: PairSpec,
}

impl Default for InteractionsSpec {
    fn default() -> Self {
        InteractionsSpec {
            soil_film: PairSpec {
                restitution: 0.31,
                static_friction: 0.68,
                rolling_friction: 0.28,
                rolling_model: RollingModel::Epsd,
                surface_energy_j_m2: 0.0,
            },
            film_film: PairSpec {
                restitution: 0.86,
                static_friction: 0.65,
                rolling_friction: 0.43,
                rolling_model: RollingModel::Epsd,
                surface_energy_j_m2: 0.0,
            },
        }
    }
}

/// Film pieces per size class in one layer block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PieceCounts {
    /// < 4 cm² → 10 × 20 mm.
    pub small: usize,
    /// 4–25 cm² → 20 × 60 mm.
    pub medium: usize,
    /// > 25 cm² → 40 × 90 mm.
    pub large: usize,
}

impl PieceCounts {
    pub fn of(&self, class: PieceClass) -> usize {
        match class {
            PieceClass::Small => self.small,
            PieceClass::Medium => self.medium,
            PieceClass::Large => self.large,
        }
    }
    /// Saturating: counts come from input, and a wrapped sum would pass the 500-piece limit.
    pub fn total(&self) -> usize {
        self.small
            .saturating_add(self.medium)
            .saturating_add(self.large)
    }
}

/// One layer block as the spec states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerSpec {
    /// `0-50`, `50-100`, `100-150` or `150-200`.
    pub layer: String,
    /// Soil mass of the block (g); particle count through the scaling factor (§6).
    pub soil_mass_g: f64,
    pub pieces: PieceCounts,
    /// Overrides of this layer's soil (same fields as a repose `soil` table).
    #[serde(default)]
    pub soil: SoilSpec,
}

/// Scaled-down default: the four Korla layers, 250 g of soil each (the paper's 1000 g sample in
/// total), pieces 6/3/1 (the assumed 0.6/0.3/0.1 shares of 10 pieces per layer).
fn default_layers() -> Vec<LayerSpec> {
    KORLA_LAYERS
        .iter()
        .map(|l| LayerSpec {
            layer: l.to_string(),
            soil_mass_g: 250.0,
            pieces: PieceCounts {
                small: 6,
                medium: 3,
                large: 1,
            },
            soil: SoilSpec::default(),
        })
        .collect()
}

/// Geometry of the blocks and of the cylinder the stack is lifted from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockSpec {
    /// Inner diameter of the block cylinder (and of the lifted cylinder), mm.
    pub diameter_mm: f64,
    /// Solid fraction of the random insertion column (loose).
    pub fill_packing: f64,
    /// Longest free-fall/settling time of one block, and of the stacked model before the lift (s).
    pub settle_max_s: f64,
    /// Gap between stacked blocks in mean soil diameters.
    pub stack_gap_d: f64,
}

impl Default for BlockSpec {
    fn default() -> Self {
        BlockSpec {
            diameter_mm: 100.0,
            fill_packing: 0.2,
            settle_max_s: 0.8,
            stack_gap_d: 0.5,
        }
    }
}

/// The lift of the cylinder (its diameter is `block.diameter_mm`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftSpec {
    /// Lift speed (m/s; physics.md §7.1: 0.01–0.05, faster lifts give lower angles).
    pub lift_speed_m_s: f64,
}

impl Default for LiftSpec {
    fn default() -> Self {
        LiftSpec {
            lift_speed_m_s: 0.05,
        }
    }
}

const TOP_LEVEL: [&str; 20] = [
    "experiment",
    "seed",
    "replicates",
    "covariates",
    "layer",
    "moisture",
    "scaling_factor",
    "layers",
    "film",
    "interactions",
    "block",
    "cylinder",
    "walls",
    "rest",
    "angle",
    "heap",
    "time_step_fraction",
    "threads",
    "cache_dir",
    "use_cache",
];

/// A checked layer: resolved soil, particle count and pieces.
#[derive(Debug, Clone, Serialize)]
pub struct LayerConfig {
    pub layer: String,
    pub soil: SoilLayer,
    pub soil_mass_g: f64,
    pub soil_particles: usize,
    pub pieces: PieceCounts,
}

/// A parsed, checked mixture spec.
#[derive(Debug, Clone, Serialize)]
pub struct MixtureConfig {
    pub seed: u64,
    pub replicates: usize,
    pub scaling_factor: f64,
    pub layers: Vec<LayerConfig>,
    pub film: FilmSpec,
    pub interactions: InteractionsSpec,
    pub block: BlockSpec,
    pub cylinder: LiftSpec,
    pub walls: WallsSpec,
    pub rest: RestSpec,
    pub angle: AngleSettings,
    /// When a heap counts as a cone (`super::heap`).
    pub heap: HeapCriteria,
    pub time_step_fraction: f64,
    pub threads: Option<usize>,
    pub cache_dir: Option<PathBuf>,
    pub use_cache: bool,
    pub covariates: Value,
    #[serde(skip)]
    pub input_hash: String,
}

fn check_pair(p: &PairSpec, field: &str) -> Result<(), LabError> {
    p.interaction(1.0).validate(field)?;
    if !(p.surface_energy_j_m2.is_finite() && (0.0..=100.0).contains(&p.surface_energy_j_m2)) {
        return Err(LabError::invalid(
            format!("{field}.surface_energy_j_m2"),
            format!("{} outside [0, 100] J/m²", p.surface_energy_j_m2),
        ));
    }
    Ok(())
}

impl MixtureConfig {
    pub fn from_spec(spec: &Value) -> Result<Self, LabError> {
        reject_unknown(spec, &TOP_LEVEL)?;
        let seed = integer(spec, "seed", 0, u64::MAX)?.unwrap_or(0);
        let replicates = integer(spec, "replicates", 1, 1000)?.unwrap_or(1) as usize;
        let (_, moisture, covariates) = covariates(spec)?;
        let scaling_factor = number(spec, "scaling_factor", 2.0, 0.1, 100.0)?;
        let layer_specs: Vec<LayerSpec> = match spec.get("layers") {
            None | Some(Value::Null) => default_layers(),
            Some(Value::Array(items)) => items
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    serde_json::from_value(v.clone())
                        .map_err(|e| LabError::invalid(format!("layers[{i}]"), e.to_string()))
                })
                .collect::<Result<_, _>>()?,
            Some(_) => return Err(LabError::invalid("layers", "must be an array of tables")),
        };
        if layer_specs.is_empty() || layer_specs.len() > 16 {
            return Err(LabError::invalid("layers", "must hold 1 to 16 layers"));
        }
        let mut layers = Vec::with_capacity(layer_specs.len());
        for (i, l) in layer_specs.iter().enumerate() {
            let field = format!("layers[{i}]");
            if !KORLA_LAYERS.contains(&l.layer.as_str()) {
                return Err(LabError::invalid(
                    format!("{field}.layer"),
                    format!(
                        "unknown layer {:?}; expected one of {}",
                        l.layer,
                        KORLA_LAYERS.join(", ")
                    ),
                ));
            }
            let soil = l
                .soil
                .resolve(Some(&l.layer), moisture, &format!("{field}.soil"))?;
            if !(l.soil_mass_g.is_finite() && l.soil_mass_g > 0.0 && l.soil_mass_g <= 1e5) {
                return Err(LabError::invalid(
                    format!("{field}.soil_mass_g"),
                    format!("{} outside (0, 1e5] g", l.soil_mass_g),
                ));
            }
            if l.pieces.total() > 500 {
                return Err(LabError::invalid(
                    format!("{field}.pieces"),
                    format!("{} pieces in one block (limit 500)", l.pieces.total()),
                ));
            }
            layers.push(LayerConfig {
                layer: l.layer.clone(),
                soil_particles: soil.particle_count(l.soil_mass_g * 1e-3, scaling_factor),
                soil,
                soil_mass_g: l.soil_mass_g,
                pieces: l.pieces,
            });
        }
        let film: FilmSpec = section(spec, "film")?;
        Material {
            density_kg_m3: film.density_kg_m3,
            shear_modulus_pa: film.shear_modulus_pa,
            poisson: film.poisson,
        }
        .validate("film")?;
        for (name, v) in [
            ("film.thickness_mm", film.thickness_mm),
            ("film.particle_radius_mm", film.particle_radius_mm),
            ("film.reference_radius_mm", film.reference_radius_mm),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 100.0) {
                return Err(LabError::invalid(name, format!("{v} outside (0, 100) mm")));
            }
        }
        if 2.0 * film.particle_radius_mm > 10.0 {
            return Err(LabError::invalid(
                "film.particle_radius_mm",
                "a film sphere must be no wider than the 10 mm small piece",
            ));
        }
        crate::dem::bond::validate(&film.bond, "film.bond")?;
        ParticleScaling::new(
            film.particle_radius_mm / film.reference_radius_mm,
            "film.particle_radius_mm",
        )?;
        let interactions: InteractionsSpec = section(spec, "interactions")?;
        check_pair(&interactions.soil_film, "interactions.soil_film")?;
        check_pair(&interactions.film_film, "interactions.film_film")?;
        let block: BlockSpec = section(spec, "block")?;
        let cylinder: LiftSpec = section(spec, "cylinder")?;
        let walls: WallsSpec = section(spec, "walls")?;
        walls.funnel.validate("walls.funnel")?;
        walls.base.validate("walls.base")?;
        let rest: RestSpec = section_over(
            spec,
            "rest",
            RestSpec {
                max_time_s: 4.0,
                ..RestSpec::default()
            },
        )?;
        let angle: AngleSettings = section(spec, "angle")?;
        angle.validate("angle")?;
        let heap: HeapCriteria = section(spec, "heap")?;
        heap.validate("heap")?;
        let time_step_fraction = number(
            spec,
            "time_step_fraction",
            0.2,
            1e-4,
            crate::dem::MAX_TIME_STEP_FRACTION,
        )?;
        let threads = integer(spec, "threads", 1, 256)?.map(|t| t as usize);
        let cache_dir = match spec.get("cache_dir") {
            None | Some(Value::Null) => None,
            Some(Value::String(s)) if !s.is_empty() => Some(PathBuf::from(s)),
            Some(_) => {
                return Err(LabError::invalid(
                    "cache_dir",
                    "must be a non-empty directory path",
                ));
            }
        };
        let use_cache = match spec.get("use_cache") {
            None | Some(Value::Null) => true,
            Some(Value::Bool(b)) => *b,
            Some(_) => return Err(LabError::invalid("use_cache", "must be true or false")),
        };
        let cfg = MixtureConfig {
            seed,
            replicates,
            scaling_factor,
            layers,
            film,
            interactions,
            block,
            cylinder,
            walls,
            rest,
            angle,
            heap,
            time_step_fraction,
            threads,
            cache_dir,
            use_cache,
            covariates,
            input_hash: provenance::input_hash(spec),
        };
        cfg.check_geometry()?;
        Ok(cfg)
    }

    fn check_geometry(&self) -> Result<(), LabError> {
        let b = &self.block;
        let largest = self
            .layers
            .iter()
            .flat_map(|l| {
                PieceClass::ALL
                    .into_iter()
                    .filter(move |c| l.pieces.of(*c) > 0)
            })
            .map(|c| {
                let (w, l) = c.size_m();
                (w * w + l * l).sqrt()
            })
            .fold(0.0, f64::max);
        let d_soil = 2.0 * self.soil_radius_max_m();
        if !(b.diameter_mm.is_finite() && b.diameter_mm * 1e-3 >= 6.0 * d_soil) {
            return Err(LabError::invalid(
                "block.diameter_mm",
                format!(
                    "{} mm must be at least 6 soil diameters ({:.1} mm)",
                    b.diameter_mm,
                    6e3 * d_soil
                ),
            ));
        }
        if b.diameter_mm * 1e-3 < 0.5 * largest {
            return Err(LabError::invalid(
                "block.diameter_mm",
                format!(
                    "{} mm is under half the diagonal of the largest piece ({:.0} mm): pieces cannot be placed",
                    b.diameter_mm,
                    largest * 1e3
                ),
            ));
        }
        if !(b.fill_packing.is_finite() && b.fill_packing > 0.01 && b.fill_packing <= 0.4) {
            return Err(LabError::invalid(
                "block.fill_packing",
                format!("{} outside (0.01, 0.4]", b.fill_packing),
            ));
        }
        if !(b.settle_max_s.is_finite() && b.settle_max_s > 0.0 && b.settle_max_s <= 100.0) {
            return Err(LabError::invalid(
                "block.settle_max_s",
                format!("{} outside (0, 100] s", b.settle_max_s),
            ));
        }
        if !(b.stack_gap_d.is_finite() && (0.0..=10.0).contains(&b.stack_gap_d)) {
            return Err(LabError::invalid(
                "block.stack_gap_d",
                format!("{} outside [0, 10]", b.stack_gap_d),
            ));
        }
        if !(self.cylinder.lift_speed_m_s.is_finite()
            && self.cylinder.lift_speed_m_s > 0.0
            && self.cylinder.lift_speed_m_s <= 10.0)
        {
            return Err(LabError::invalid(
                "cylinder.lift_speed_m_s",
                "must lie in (0, 10] m/s",
            ));
        }
        self.rest.validate()
    }

    fn soil_radius_max_m(&self) -> f64 {
        self.layers
            .iter()
            .map(|l| l.soil.model_radius_range_m(self.scaling_factor)[1])
            .fold(0.0, f64::max)
    }

    /// Mean soil model diameter over layers (m), weighted by particle count.
    pub fn mean_soil_diameter_m(&self) -> f64 {
        let n: usize = self.layers.iter().map(|l| l.soil_particles).sum();
        self.layers
            .iter()
            .map(|l| 2.0 * l.soil.radius_m * self.scaling_factor * l.soil_particles as f64)
            .sum::<f64>()
            / n.max(1) as f64
    }

    fn film_radius_m(&self) -> f64 {
        self.film.particle_radius_mm * 1e-3
    }

    /// Model bond of one piece class: §6 scaling by h_f = r / r_ref and the section factor of the
    /// piece (its one layer of spheres stands for a 0.8 mm sheet), as the tensile test does.
    fn model_bond(&self, class: PieceClass, seed: u64) -> Result<BondParams, LabError> {
        let h = ParticleScaling::new(
            self.film.particle_radius_mm / self.film.reference_radius_mm,
            "film.particle_radius_mm",
        )?;
        let mut b = h.bond(&self.film.bond);
        let (w, l) = class.size_m();
        let sheet = super::film::SheetSpec {
            length_m: l,
            width_m: w,
            thickness_m: self.film.thickness_mm * 1e-3,
            radius_m: self.film_radius_m(),
            ..super::film::SheetSpec::paper_strip()
        };
        let c = sheet.section_factor();
        b.normal_stiffness_n_m3 *= c;
        b.shear_stiffness_n_m3 *= c;
        b.critical_normal_stress_pa *= c;
        b.critical_shear_stress_pa *= c;
        b.strength_seed = seed;
        Ok(b)
    }

    /// Everything a block of layer `k` depends on (hashed into its cache key).
    fn block_key(&self, k: usize, seed: u64) -> Value {
        json!({
            "layer": self.layers[k],
            "film": self.film,
            "interactions": self.interactions,
            "block": self.block,
            "walls": self.walls,
            "rest": self.rest,
            "scaling_factor": self.scaling_factor,
            "time_step_fraction": self.time_step_fraction,
            "seed": block_seed(seed, k),
            "engine_version": provenance::ENGINE_VERSION,
        })
    }
}

/// The seed of layer block `k` in a replicate with seed `seed`.
fn block_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k as u64 + 1)
}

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
const WALL: usize = 0;
const BASE: usize = 1;
const SOIL0: usize = 2;

/// A world with walls, all soil layers and `piece_classes.len()` film materials.
fn mixture_world(
    cfg: &MixtureConfig,
    piece_classes: &[PieceClass],
    seed: u64,
    threads: usize,
) -> Result<World, LabError> {
    let h = cfg.scaling_factor;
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
        .collect::<Result<_, _>>()?;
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
    world.add_wall(Wall {
        shape: WallShape::Plane {
            point_m: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
        },
        material: BASE,
        velocity_m_s: Vec3::zeros(),
    })?;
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
fn place_pieces(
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
            for _ in 0..super::generate::MAX_ATTEMPTS {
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
                        super::generate::MAX_ATTEMPTS
                    ),
                ));
            }
        }
    }
    Ok((classes, spheres))
}

/// Solid volume of the soil of layer `l` and of `film` film spheres (m³).
fn solid_volume_m3(cfg: &MixtureConfig, l: &LayerConfig, film: usize) -> f64 {
    let r = l.soil.radius_m * cfg.scaling_factor;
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
    let [_, r_max] = l.soil.model_radius_range_m(cfg.scaling_factor);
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
    let [rmin, rmax] = l.soil.model_radius_range_m(cfg.scaling_factor);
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
    let threads = cfg.threads.unwrap_or(ctx.threads);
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
    world.add_wall(Wall {
        shape: WallShape::Cylinder {
            center_m: [0.0, 0.0, 0.0],
            axis: [0.0, 0.0, 1.0],
            radius_m: rc,
            height_m: col_h + 4.0 * r_max,
        },
        material: WALL,
        velocity_m_s: Vec3::zeros(),
    })?;
    let bonds_formed = world.form_bonds()?;
    let d = 2.0 * l.soil.radius_m * cfg.scaling_factor;
    let mean_mass = l.soil.mean_particle_mass_kg(cfg.scaling_factor);
    let mut watch = Watch {
        ke_threshold_j: cfg.rest.ke_ratio * mean_mass * 9.81 * d,
        height_tol_m: cfg.rest.height_tolerance_d * d,
        below_z_m: f64::INFINITY,
        calm_since: None,
        height_at_calm: 0.0,
    };
    let fall_s = (2.0 * col_h / 9.81).sqrt();
    let hold = cfg.rest.hold_s;
    let at_rest = run_until(
        &mut world,
        cfg.block.settle_max_s.max(fall_s),
        cfg.rest.check_every_s,
        ctx,
        (0.0, 1.0),
        |w| w.time_s() > fall_s && watch.at_rest(w, hold),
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

/// The directory blocks are cached in: `cache_dir`, else `$DEMCAL_CACHE_DIR/mixture_blocks`, else
/// `<system temp>/demcal/mixture_blocks`.
pub fn cache_dir(cfg: &MixtureConfig) -> PathBuf {
    cfg.cache_dir.clone().unwrap_or_else(|| {
        std::env::var_os("DEMCAL_CACHE_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| std::env::temp_dir().join("demcal"))
            .join("mixture_blocks")
    })
}

/// Where and how a block came from.
#[derive(Debug, Clone, Serialize)]
pub struct BlockSource {
    pub layer: String,
    pub key: String,
    pub file: Option<String>,
    pub reused: bool,
}

/// Load the block of layer `k` from the cache or generate (and save) it. The returned block is
/// always the saved representation, so cached and fresh runs continue from identical states.
pub fn block(
    cfg: &MixtureConfig,
    k: usize,
    seed: u64,
    ctx: &RunContext,
) -> Result<(Block, BlockSource), LabError> {
    let key = provenance::input_hash(&cfg.block_key(k, seed));
    let layer = cfg.layers[k].layer.clone();
    if !cfg.use_cache {
        let b = generate_block(cfg, k, seed, ctx)?;
        return Ok((
            b,
            BlockSource {
                layer,
                key,
                file: None,
                reused: false,
            },
        ));
    }
    let dir = cache_dir(cfg);
    let path = dir.join(format!("block-{key}.json"));
    if let Some(b) = read_block(&path) {
        return Ok((
            b,
            BlockSource {
                layer,
                key,
                file: Some(path.display().to_string()),
                reused: true,
            },
        ));
    }
    let b = generate_block(cfg, k, seed, ctx)?;
    write_block(&dir, &path, &b)?;
    Ok((
        b,
        BlockSource {
            layer,
            key,
            file: Some(path.display().to_string()),
            reused: false,
        },
    ))
}

fn read_block(path: &Path) -> Option<Block> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Write atomically (temp file + rename) so that parallel replicates never read half a file.
fn write_block(dir: &Path, path: &Path, b: &Block) -> Result<(), LabError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| LabError::Other(format!("cache_dir {}: {e}", dir.display())))?;
    let text = serde_json::to_string(b).map_err(|e| LabError::Other(e.to_string()))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        path.file_name().and_then(|s| s.to_str()).unwrap_or("block"),
        std::process::id()
    ));
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| LabError::Other(format!("cache {}: {e}", path.display())))
}

/// One seed's outcome.
#[derive(Debug, Clone)]
pub struct MixtureRun {
    pub seed: u64,
    pub fit: AngleFit,
    /// The cone verdict (always `formed`: a run without a heap is an error).
    pub heap: HeapVerdict,
    pub blocks: Vec<(Block, BlockSource)>,
    pub particles: usize,
    pub soil_particles: usize,
    pub film_particles: usize,
    pub bonds_formed: usize,
    pub bonds_intact: usize,
    pub at_rest: bool,
    pub settle_time_s: f64,
    pub simulated_time_s: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub block_wall_time_s: f64,
    pub warnings: Vec<String>,
}

/// Run one seed: blocks, stack, settle, lift, rest, angle.
pub fn run_seed(
    cfg: &MixtureConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<MixtureRun, LabError> {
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
    // Stack: the config lists layers top (0-50) first; the last one goes to the bottom.
    let mut classes = Vec::new();
    let mut piece_offset = Vec::with_capacity(nl);
    for (b, _) in &blocks {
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
        let (b, _) = &blocks[k];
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
    let cyl = world.add_wall(Wall {
        shape: WallShape::Cylinder {
            center_m: [0.0, 0.0, 0.0],
            axis: [0.0, 0.0, 1.0],
            radius_m: rc,
            height_m: z0 + 2.0 * d,
        },
        material: WALL,
        velocity_m_s: Vec3::zeros(),
    })?;
    let bonds_formed = world.form_bonds()?;
    let mean_mass = {
        let n: usize = cfg.layers.iter().map(|l| l.soil_particles).sum();
        cfg.layers
            .iter()
            .map(|l| l.soil.mean_particle_mass_kg(cfg.scaling_factor) * l.soil_particles as f64)
            .sum::<f64>()
            / n.max(1) as f64
    };
    let ke_threshold_j = cfg.rest.ke_ratio * mean_mass * 9.81 * d;
    let hold = cfg.rest.hold_s;
    let mut watch = Watch {
        ke_threshold_j,
        height_tol_m: cfg.rest.height_tolerance_d * d,
        below_z_m: f64::INFINITY,
        calm_since: None,
        height_at_calm: 0.0,
    };
    run_until(
        &mut world,
        cfg.block.settle_max_s,
        cfg.rest.check_every_s,
        ctx,
        (0.4, 0.5),
        |w| watch.at_rest(w, hold),
    )?;
    let fill_top = Watch::heap_height(&world, f64::INFINITY);
    world.set_wall_velocity(cyl, Vec3::new(0.0, 0.0, cfg.cylinder.lift_speed_m_s));
    run_until(
        &mut world,
        (fill_top + 2.0 * d) / cfg.cylinder.lift_speed_m_s,
        cfg.rest.check_every_s,
        ctx,
        (0.5, 0.7),
        |_| false,
    )?;
    world.remove_wall(cyl);
    let release_t = world.time_s();
    let mut watch = Watch {
        ke_threshold_j,
        height_tol_m: cfg.rest.height_tolerance_d * d,
        below_z_m: f64::INFINITY,
        calm_since: None,
        height_at_calm: 0.0,
    };
    let at_rest = run_until(
        &mut world,
        cfg.rest.max_time_s,
        cfg.rest.check_every_s,
        ctx,
        (0.7, 1.0),
        |w| watch.at_rest(w, hold),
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
    let wall_radius_m = Some(0.5 * cfg.block.diameter_mm * 1e-3);
    let heap = HeapVerdict::judge(&fit, wall_radius_m, &cfg.heap).into_result(seed)?;
    ctx.progress(1.0);
    Ok(MixtureRun {
        seed,
        fit,
        heap,
        particles: positions.len(),
        soil_particles: soil_n,
        film_particles: film_n,
        bonds_formed,
        bonds_intact: world.bond_count(),
        at_rest,
        settle_time_s: world.time_s() - release_t,
        simulated_time_s: world.time_s(),
        time_step_s: world.time_step_s().unwrap_or(f64::NAN),
        steps: world.step_count(),
        wall_time_s: start.elapsed().as_secs_f64(),
        block_wall_time_s,
        blocks,
        warnings,
    })
}

/// JSON of one run (what `demcal run` prints for `replicates = 1`).
pub fn run_json(cfg: &MixtureConfig, run: &MixtureRun) -> Value {
    let layers: Vec<Value> = run
        .blocks
        .iter()
        .map(|(b, src)| {
            let c = b.piece_counts();
            json!({
                "layer": b.layer,
                "pieces": { "small": c.small, "medium": c.medium, "large": c.large },
                "film_particles": b.film_particles(),
                "soil_particles": b.grains.len() - b.film_particles(),
                "bonds_formed": b.bonds_formed,
                "bonds_intact": b.bonds_intact,
                "block_height_mm": b.height_m * 1e3,
                "block_at_rest": b.at_rest,
                "block_seed": b.seed,
                "cache_key": src.key,
                "cache_file": src.file,
                "reused": src.reused,
            })
        })
        .collect();
    json!({
        "experiment": "mixture_repose",
        "method": "cylinder",
        "angle_deg": run.fit.angle_deg,
        "angles_deg": run.fit.angles_deg,
        "angle_sd_deg": run.fit.angle_sd_deg,
        "mean_r2": run.fit.mean_r2,
        "geometric_angle_deg": run.fit.geometric_angle_deg,
        "heap": run.heap,
        "heap_height_mm": run.fit.heap_height_m * 1e3,
        "base_radius_mm": run.fit.base_radius_m * 1e3,
        "particles": run.particles,
        "soil_particles": run.soil_particles,
        "film_particles": run.film_particles,
        "layers": layers,
        "bonds_formed": run.bonds_formed,
        "bonds_intact": run.bonds_intact,
        "at_rest": run.at_rest,
        "settle_time_s": run.settle_time_s,
        "simulated_time_s": run.simulated_time_s,
        "time_step_s": run.time_step_s,
        "steps": run.steps,
        "wall_time_s": run.wall_time_s,
        "block_wall_time_s": run.block_wall_time_s,
        "seed": run.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "covariates": cfg.covariates,
        "settings": cfg,
        "profile": run.fit,
        "warnings": run.warnings,
    })
}

pub fn validate(spec: &Value) -> Result<(), LabError> {
    MixtureConfig::from_spec(spec).map(|_| ())
}

/// Run a mixture spec: one seed, or `replicates` seeds in parallel with mean, sd and 95 % CI.
pub fn run(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    let cfg = MixtureConfig::from_spec(spec)?;
    let start = Instant::now();
    if cfg.replicates == 1 {
        let r = run_seed(&cfg, cfg.seed, cfg.threads.unwrap_or(ctx.threads), ctx)?;
        return Ok(run_json(&cfg, &r));
    }
    let runs = run_seeds(cfg.replicates, cfg.seed, ctx, |seed, sub| {
        run_seed(&cfg, seed, cfg.threads.unwrap_or(1), sub)
    })?;
    let angles: Vec<f64> = runs.iter().map(|r| r.fit.angle_deg).collect();
    let summary = summarize(&angles);
    let mut first = run_json(&cfg, &runs[0]);
    let warnings: Vec<String> = runs
        .iter()
        .flat_map(|r| {
            r.warnings
                .iter()
                .map(move |w| format!("seed {}: {w}", r.seed))
        })
        .collect();
    let per_run: Vec<Value> = runs
        .iter()
        .map(|r| {
            let mut j = run_json(&cfg, r);
            if let Some(o) = j.as_object_mut() {
                for k in [
                    "settings",
                    "profile",
                    "input_hash",
                    "engine_version",
                    "experiment",
                    "covariates",
                ] {
                    o.remove(k);
                }
            }
            j
        })
        .collect();
    if let Some(o) = first.as_object_mut() {
        o.insert("replicates".into(), json!(cfg.replicates));
        o.insert("angle_deg".into(), json!(summary.mean));
        o.insert("angle_sd_deg".into(), json!(summary.sd));
        o.insert("angles_deg".into(), json!(angles));
        o.insert("summary".into(), json!({ "angle_deg": summary }));
        o.insert("at_rest".into(), json!(runs.iter().all(|r| r.at_rest)));
        o.insert("seed".into(), json!(cfg.seed));
        o.insert("runs".into(), json!(per_run));
        o.insert("warnings".into(), json!(warnings));
        o.insert("wall_time_s".into(), json!(start.elapsed().as_secs_f64()));
    }
    Ok(first)
}

/// The heap profile of the (first) run with the fitted lines.
pub fn plot_svg(result: &Value) -> Option<String> {
    let fit: AngleFit = serde_json::from_value(result.get("profile")?.clone()).ok()?;
    Some(profile_chart(&fit).to_svg())
}

impl MixtureConfig {
    /// What this test costs ([`super::budget`]): the stacked model's soil grains and film spheres
    /// (every layer, every replicate — replicates run side by side) and the simulated time of
    /// one run: each block's settling, the stack's settling, the lift of the cylinder past the
    /// stack (its height estimated at the loose fill packing, an upper bound) and the rest phase.
    pub fn budget(&self) -> super::budget::Budget {
        let spheres = |class: PieceClass| -> u64 {
            let (w, l) = class.size_m();
            super::film::SheetSpec {
                length_m: l,
                width_m: w,
                thickness_m: self.film.thickness_mm * 1e-3,
                radius_m: self.film_radius_m(),
                ..super::film::SheetSpec::paper_strip()
            }
            .counts()
            .iter()
            .fold(1u64, |n, &k| n.saturating_mul(k as u64))
        };
        let per_class: Vec<(PieceClass, u64)> = PieceClass::ALL
            .into_iter()
            .map(|c| (c, spheres(c)))
            .collect();
        let mut total = 0u64;
        let (mut worst, mut worst_n) = (0usize, 0u64);
        for (i, l) in self.layers.iter().enumerate() {
            let film = per_class.iter().fold(0u64, |n, &(c, k)| {
                n.saturating_add(k.saturating_mul(l.pieces.of(c) as u64))
            });
            let n = (l.soil_particles as u64).saturating_add(film);
            if n > worst_n {
                (worst, worst_n) = (i, n);
            }
            total = total.saturating_add(n);
        }
        let r_block = 0.5 * self.block.diameter_mm * 1e-3;
        let soil_volume: f64 = self
            .layers
            .iter()
            .map(|l| l.soil_mass_g * 1e-3 / l.soil.density_kg_m3)
            .sum();
        let stack_h =
            soil_volume / (self.block.fill_packing * std::f64::consts::PI * r_block * r_block);
        let settle = self.block.settle_max_s * (self.layers.len() as f64 + 1.0);
        super::budget::Budget {
            particles: total.saturating_mul(self.replicates.max(1) as u64),
            particles_field: format!("layers[{worst}].soil_mass_g"),
            simulated_s: settle + stack_h / self.cylinder.lift_speed_m_s + self.rest.max_time_s,
            simulated_field: "rest.max_time_s".into(),
            steps: None,
        }
    }
}
