//! The mixture test's spec: the raw, serde-derived [`MixtureSpec`] (every field and its default)
//! and the checked [`MixtureConfig`] every later step takes. The spec is read once
//! ([`MixtureConfig::from_spec`]); ranges are checked there and nowhere else.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use crate::dem::bond::BondParams;
use crate::dem::{Material, RollingModel};
use crate::lab::LabError;
use crate::lab::angle::AngleSettings;
use crate::lab::budget::Budget;
use crate::lab::film::{PieceClass, SheetSpec};
use crate::lab::heap::HeapCriteria;
use crate::lab::kernel::range::{self, Range, SURFACE_ENERGY_J_M2};
use crate::lab::kernel::replicates::ReplicatePlan;
use crate::lab::kernel::rest::RestSpec;
use crate::lab::kernel::runner::engine_err;
use crate::lab::kernel::scaling::ParticleScaling;
use crate::lab::kernel::spec::{SCALING_FACTOR_ALIAS, parse_over, reads_spec, refuse_set};
use crate::lab::kernel::walls::{GrainContact, WallsSpec};
use crate::lab::repose::spec::{PourSpec, check_heap_measurement, check_pour, covariates};
use crate::lab::soil::{KORLA_LAYERS, SoilLayer, SoilSpec};
use crate::provenance;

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
            bond: crate::lab::film::paper_bond(),
        }
    }
}

/// One pair law of Table 1 ([`GrainContact`]).
pub type PairSpec = GrainContact;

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
    /// Lift speed (m/s; docs/physics.md §7.1: 0.01–0.05, faster lifts give lower angles).
    pub lift_speed_m_s: f64,
}

impl Default for LiftSpec {
    fn default() -> Self {
        LiftSpec {
            lift_speed_m_s: 0.05,
        }
    }
}

/// How the mixture reaches the plate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MixtureMethod {
    /// The paper's block construction (§7.3): settled layer blocks stacked in a cylinder that is
    /// lifted. Bonded pieces hold the cohesive stack together, so at the calibrated surface
    /// energies it stands as a column (docs/repose.md, mixture section).
    #[default]
    Cylinder,
    /// The rising pour of [`PourSpec`] with soil grains and whole bonded pieces in batches
    /// ([`super::pour`]): the mixture is deposited grain by grain and piece by piece, as the
    /// paper's funnel test pours its sample, so no bonded body ever stands.
    Pour,
}

/// The mixture spec as written: every field with its default (`deny_unknown_fields`, so a typo
/// is an error naming it). Laid over [`MixtureSpec::default`] by the one merge rule of
/// [`crate::lab::kernel::spec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixtureSpec {
    /// `"mixture_repose"` (the dispatch reads it).
    pub experiment: Option<String>,
    pub seed: u64,
    pub replicates: usize,
    /// Free covariates carried through to the result.
    #[serde(rename = "covariates")]
    pub free_covariates: Map<String, Value>,
    /// Layer covariate (recorded; every block states its own layer).
    pub layer: Option<String>,
    /// Moisture covariate (for the soils' moisture law, recorded with the result).
    pub moisture: Option<f64>,
    /// Particle scaling factor h of the soil (docs/physics.md §6); the old name `h` is accepted.
    #[serde(alias = "h")]
    pub scaling_factor: f64,
    /// The layer blocks, top (0-50) first.
    #[serde(rename = "layers")]
    pub layer_specs: Vec<LayerSpec>,
    pub film: FilmSpec,
    pub interactions: InteractionsSpec,
    /// Deposition protocol (default `cylinder`, the original protocol, bit for bit).
    pub method: MixtureMethod,
    pub block: BlockSpec,
    pub cylinder: LiftSpec,
    /// The rising pour (`method = "pour"`): the repose test's stream, batches and drop height.
    pub pour: PourSpec,
    pub walls: WallsSpec,
    pub rest: RestSpec,
    pub angle: AngleSettings,
    pub heap: HeapCriteria,
    pub time_step_fraction: f64,
    pub threads: Option<usize>,
    /// Directory of the block cache (default [`super::blocks::cache_dir`]).
    pub cache_dir: Option<PathBuf>,
    pub use_cache: bool,
}

impl Default for MixtureSpec {
    fn default() -> Self {
        MixtureSpec {
            experiment: None,
            seed: 0,
            replicates: 1,
            free_covariates: Map::new(),
            layer: None,
            moisture: None,
            scaling_factor: 2.0,
            layer_specs: default_layers(),
            film: FilmSpec::default(),
            interactions: InteractionsSpec::default(),
            method: MixtureMethod::Cylinder,
            block: BlockSpec::default(),
            cylinder: LiftSpec::default(),
            pour: PourSpec::default(),
            walls: WallsSpec::default(),
            rest: RestSpec {
                max_time_s: 4.0,
                ..RestSpec::default()
            },
            angle: AngleSettings::default(),
            heap: HeapCriteria::default(),
            time_step_fraction: 0.2,
            threads: None,
            cache_dir: None,
            use_cache: true,
        }
    }
}

/// The bond fields the test sets itself (a value in the spec would be overwritten).
const SET_BY_THE_TEST: [(&str, &str); 1] = [(
    "/film/bond/strength_seed",
    "each replicate draws its bond strengths from its own seed",
)];

/// A checked layer: resolved soil, particle count and pieces.
#[derive(Debug, Clone, Serialize)]
pub struct LayerConfig {
    pub layer: String,
    pub soil: SoilLayer,
    pub soil_mass_g: f64,
    pub soil_particles: usize,
    pub pieces: PieceCounts,
}

/// A checked mixture spec: the spec with every range checked (read its fields through `Deref`)
/// and what the parse resolved. Serialized as the result's `settings`.
#[derive(Debug, Clone)]
pub struct MixtureConfig {
    spec: MixtureSpec,
    /// `seed`, `replicates` and `threads`.
    pub plan: ReplicatePlan,
    pub scaling: ParticleScaling,
    /// The layers with their soils resolved and grain counts.
    pub layers: Vec<LayerConfig>,
    /// Covariates carried through to the result (`layer`, `moisture`, anything under `covariates`).
    pub covariates: Value,
    pub input_hash: String,
    /// The film's own scaling h_f = particle_radius_mm / reference_radius_mm (§6).
    pub film_scaling: ParticleScaling,
}

reads_spec!(MixtureConfig => MixtureSpec, settings = resolved);

impl MixtureConfig {
    /// What the parse resolved, recorded in the settings in place of what the spec gave.
    fn resolved(&self) -> Vec<(&'static str, Value)> {
        vec![
            ("layers", json!(self.layers)),
            ("covariates", self.covariates.clone()),
        ]
    }
}

fn check_pair(p: &PairSpec, field: &str) -> Result<(), LabError> {
    p.interaction(&ParticleScaling::identity())
        .validate(field)
        .map_err(engine_err)?;
    SURFACE_ENERGY_J_M2.check(
        &format!("{field}.surface_energy_j_m2"),
        p.surface_energy_j_m2,
    )?;
    Ok(())
}

impl MixtureConfig {
    /// Read and check a mixture spec (nothing is built). Errors name the dotted field.
    pub fn from_spec(spec: &Value) -> Result<Self, LabError> {
        let aliases = [SCALING_FACTOR_ALIAS];
        let parsed = parse_over(spec, &MixtureSpec::default(), &aliases)?;
        let h_field = parsed.name_of(&aliases, "scaling_factor");
        refuse_set(spec, &SET_BY_THE_TEST)?;
        let s = parsed.value;
        let plan = ReplicatePlan::checked(s.seed, s.replicates, s.threads)?;
        let covariates = covariates(&s.layer, s.moisture, &s.free_covariates)?;
        let scaling = ParticleScaling::new(s.scaling_factor, h_field)?;
        if s.layer_specs.is_empty() || s.layer_specs.len() > 16 {
            return Err(LabError::invalid("layers", "must hold 1 to 16 layers"));
        }
        let mut layers = Vec::with_capacity(s.layer_specs.len());
        for (i, l) in s.layer_specs.iter().enumerate() {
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
                .resolve(Some(&l.layer), s.moisture, &format!("{field}.soil"))?;
            Range::above(0.0, 1e5, "g").check(&format!("{field}.soil_mass_g"), l.soil_mass_g)?;
            if l.pieces.total() > 500 {
                return Err(LabError::invalid(
                    format!("{field}.pieces"),
                    format!("{} pieces in one block (limit 500)", l.pieces.total()),
                ));
            }
            layers.push(LayerConfig {
                layer: l.layer.clone(),
                soil_particles: soil.particle_count(l.soil_mass_g * 1e-3, &scaling),
                soil,
                soil_mass_g: l.soil_mass_g,
                pieces: l.pieces,
            });
        }
        let film = &s.film;
        Material {
            density_kg_m3: film.density_kg_m3,
            shear_modulus_pa: film.shear_modulus_pa,
            poisson: film.poisson,
        }
        .validate("film")
        .map_err(engine_err)?;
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
        crate::dem::bond::validate(&film.bond, "film.bond").map_err(engine_err)?;
        let film_scaling = ParticleScaling::new(
            film.particle_radius_mm / film.reference_radius_mm,
            "film.particle_radius_mm",
        )?;
        check_pair(&s.interactions.soil_film, "interactions.soil_film")?;
        check_pair(&s.interactions.film_film, "interactions.film_film")?;
        check_heap_measurement(&s.walls, &s.angle, &s.heap)?;
        range::TIME_STEP_FRACTION.check("time_step_fraction", s.time_step_fraction)?;
        if s.cache_dir
            .as_ref()
            .is_some_and(|d| d.as_os_str().is_empty())
        {
            return Err(LabError::invalid(
                "cache_dir",
                "must be a non-empty directory path",
            ));
        }
        let cfg = MixtureConfig {
            spec: s,
            plan,
            scaling,
            layers,
            covariates,
            input_hash: provenance::input_hash(spec),
            film_scaling,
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
        range::FILL_PACKING.check("block.fill_packing", b.fill_packing)?;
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
        check_pour(&self.pour, d_soil)?;
        range::FILL_PACKING.check("pour.batch_packing", self.pour.batch_packing)?;
        self.rest.validate()
    }

    fn soil_radius_max_m(&self) -> f64 {
        self.layers
            .iter()
            .map(|l| l.soil.model_radius_range_m(&self.scaling)[1])
            .fold(0.0, f64::max)
    }

    /// Mean soil model diameter over layers (m), weighted by particle count.
    pub fn mean_soil_diameter_m(&self) -> f64 {
        let n: usize = self.layers.iter().map(|l| l.soil_particles).sum();
        self.layers
            .iter()
            .map(|l| l.soil.model_diameter_m(&self.scaling) * l.soil_particles as f64)
            .sum::<f64>()
            / n.max(1) as f64
    }

    pub fn film_radius_m(&self) -> f64 {
        self.film.particle_radius_mm * 1e-3
    }

    /// Model bond of one piece class: §6 scaling by h_f = r / r_ref and the section factor of the
    /// piece (its one layer of spheres stands for a 0.8 mm sheet), as the tensile test does.
    pub fn model_bond(&self, class: PieceClass, seed: u64) -> BondParams {
        let mut b = self.film_scaling.bond(&self.film.bond);
        let (w, l) = class.size_m();
        let sheet = SheetSpec {
            length_m: l,
            width_m: w,
            thickness_m: self.film.thickness_mm * 1e-3,
            radius_m: self.film_radius_m(),
            ..SheetSpec::paper_strip()
        };
        let c = sheet.section_factor();
        b.normal_stiffness_n_m3 *= c;
        b.shear_stiffness_n_m3 *= c;
        b.critical_normal_stress_pa *= c;
        b.critical_shear_stress_pa *= c;
        b.strength_seed = seed;
        b
    }

    /// Everything a block of layer `k` depends on (hashed into its cache key).
    pub fn block_key(&self, k: usize, seed: u64) -> Value {
        json!({
            "layer": self.layers[k],
            "film": self.film,
            "interactions": self.interactions,
            "block": self.block,
            "walls": self.walls,
            "rest": self.rest,
            "scaling_factor": self.scaling,
            "time_step_fraction": self.time_step_fraction,
            "seed": block_seed(seed, k),
            "engine_version": provenance::ENGINE_VERSION,
        })
    }

    /// What this test costs ([`crate::lab::budget`]): the stacked model's soil grains and film spheres
    /// (every layer, every replicate — replicates run side by side) and the simulated time of
    /// one run: each block's settling, the stack's settling, the lift of the cylinder past the
    /// stack (its height estimated at the loose fill packing, an upper bound) and the rest phase;
    /// for the pour, every batch's fall time and the rest phase.
    pub fn budget(&self) -> Budget {
        let spheres = |class: PieceClass| -> u64 {
            let (w, l) = class.size_m();
            SheetSpec {
                length_m: l,
                width_m: w,
                thickness_m: self.film.thickness_mm * 1e-3,
                radius_m: self.film_radius_m(),
                ..SheetSpec::paper_strip()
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
        let deposit_s = match self.method {
            MixtureMethod::Cylinder => settle + stack_h / self.cylinder.lift_speed_m_s,
            MixtureMethod::Pour => super::pour::duration_s(self),
        };
        Budget {
            particles: total.saturating_mul(self.plan.replicates.max(1) as u64),
            particles_field: format!("layers[{worst}].soil_mass_g"),
            simulated_s: deposit_s + self.rest.max_time_s,
            simulated_field: "rest.max_time_s".into(),
            steps: None,
        }
    }
}

/// The seed of layer block `k` in a replicate with seed `seed`.
pub fn block_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k as u64 + 1)
}
