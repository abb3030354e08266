//! `experiment = "tensile"`: a bonded film strip pulled between two jaws (physics.md §7.2).
//!
//! The strip (a [`SheetSpec`] lattice, coarsened by h per §6) lies along x. Particles whose lattice
//! column lies within `clamp_length_mm` of an end are clamped: the lower jaw's are kinematic at
//! rest, the upper jaw's kinematic at the simulated jaw speed `V = speed_mm_s × speedup` along +x
//! (ω = 0). The free particles start on the affine velocity field `v = V (x − x_lo)/(x_hi − x_lo)`,
//! which is the exact quasi-static motion of the elastic strip, so pulling faster than 5 mm/s does
//! not launch a stress wave; the energy check below still flags a pull that is not quasi-static.
//!
//! Measured every `sample_mm` of jaw travel u = V t: the jaw force F (the pull the upper clamp
//! particles receive from the rest of the strip, −Σ F_x, N), the broken-bond count, the kinetic
//! energy of the free particles and the elastic bond energy. Definitions (README "Film tensile
//! test"):
//! - `peak_force_n` = max F; `displacement_at_peak_mm` = u there.
//! - `tensile_distance_mm` = u at the first sample at which the intact bonds no longer connect the
//!   two clamp sets (union–find), i.e. jaw travel at complete fracture; `force_drop_distance_mm` =
//!   u at the first sample after the peak with F < 10 % of the peak (reported alongside).
//! - `kinetic_to_strain_energy_ratio` = kinetic energy of the free particles / elastic bond
//!   energy, at the highest-force sample before the first bond breaks; above
//!   `quasi_static_limit` the result carries a warning.
//!
//! Invariants: the spec is checked (dotted field paths) before anything runs; the same spec and
//! seed give the same numbers for any thread count; replicates use seeds `seed, seed+1, …`.

use std::time::Instant;

use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use super::film::{Lattice, SheetSpec};
use super::replicates::{Summary, summarize};
use super::scaling::ParticleScaling;
use super::{LabError, RunContext};
use crate::dem::bond::{self, BondParams};
use crate::dem::{
    self, Control, Interaction, InteractionTable, Material, ParticleInit, RollingModel, StopReason,
    TimeStepRule, Vec3, World, WorldConfig,
};
use crate::plot::{Chart, Plot};
use crate::provenance;

const TOP_LEVEL: [&str; 22] = [
    "experiment",
    "seed",
    "replicates",
    "h",
    "speed_mm_s",
    "speedup",
    "direction",
    "clamp_length_mm",
    "sample_mm",
    "max_displacement_mm",
    "post_break_mm",
    "quasi_static_limit",
    "time_step_fraction",
    "gravity_m_s2",
    "affine_start",
    "threads",
    "skin_m",
    "sheet",
    "material",
    "interaction",
    "bond",
    "label",
];

/// Which film direction lies along the pull (the strip's length).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PullDirection {
    /// The film's machine direction is pulled (`bond.machine_direction` = x).
    #[default]
    Machine,
    /// The transverse direction is pulled (`bond.machine_direction` = y).
    Transverse,
}

/// Strip geometry in millimetres (the reference resolution h = 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StripSpec {
    pub length_mm: f64,
    pub width_mm: f64,
    pub thickness_mm: f64,
    /// Particle radius at h = 1 (the paper's 0.2 mm); the model uses `radius_mm × h`.
    pub radius_mm: f64,
    pub lattice: Lattice,
    pub gap_fraction: f64,
    pub jitter_fraction: f64,
}

impl Default for StripSpec {
    fn default() -> Self {
        StripSpec {
            length_mm: 60.0,
            width_mm: 20.0,
            thickness_mm: 0.8,
            radius_mm: 0.2,
            lattice: Lattice::Square,
            gap_fraction: 0.0,
            jitter_fraction: 0.0,
        }
    }
}

impl StripSpec {
    fn validate(&self) -> Result<(), LabError> {
        for (name, v) in [
            ("length_mm", self.length_mm),
            ("width_mm", self.width_mm),
            ("thickness_mm", self.thickness_mm),
            ("radius_mm", self.radius_mm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LabError::invalid(
                    format!("sheet.{name}"),
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// The checked tensile test.
#[derive(Debug, Clone, PartialEq)]
pub struct TensileConfig {
    pub seed: u64,
    pub replicates: usize,
    pub h: f64,
    pub speed_mm_s: f64,
    pub speedup: f64,
    pub direction: PullDirection,
    pub clamp_length_mm: f64,
    pub sample_mm: f64,
    pub max_displacement_mm: f64,
    pub post_break_mm: f64,
    pub quasi_static_limit: f64,
    pub time_step_fraction: f64,
    pub gravity_m_s2: f64,
    pub affine_start: bool,
    pub threads: Option<usize>,
    pub skin_m: Option<f64>,
    pub sheet: StripSpec,
    pub material: Material,
    pub interaction: Interaction,
    /// Bond parameters at the reference resolution h = 1.
    pub bond: BondParams,
    pub input_hash: String,
}

/// The paper's film material (Table 1).
pub fn paper_film_material() -> Material {
    Material {
        density_kg_m3: 910.0,
        shear_modulus_pa: 8.3e8,
        poisson: 0.42,
    }
}

/// The paper's film–film interaction (Table 1; "kinetic friction" read as EDEM rolling friction,
/// physics.md §0.1, with EDEM's default Type A model).
pub fn paper_film_interaction() -> Interaction {
    Interaction {
        restitution: 0.86,
        static_friction: 0.65,
        rolling_friction: 0.43,
        rolling_model: RollingModel::Cdt,
        ..Interaction::default()
    }
}

fn parse<T: DeserializeOwned>(v: &Value, field: &str) -> Result<T, LabError> {
    serde_json::from_value(v.clone()).map_err(|e| LabError::invalid(field, e.to_string()))
}

/// `default` with the fields given in `table` replaced (so a spec names only what it changes).
fn overlay<T: Serialize + DeserializeOwned>(
    default: T,
    table: Option<&Value>,
    field: &str,
) -> Result<T, LabError> {
    let Some(table) = table else {
        return Ok(default);
    };
    let given = table
        .as_object()
        .ok_or_else(|| LabError::invalid(field, "must be a table"))?;
    let mut base = serde_json::to_value(default).map_err(|e| LabError::Other(e.to_string()))?;
    if let Some(b) = base.as_object_mut() {
        for (k, x) in given {
            b.insert(k.clone(), x.clone());
        }
    }
    parse(&base, field)
}

fn number(
    obj: &Map<String, Value>,
    key: &str,
    default: f64,
    range: (f64, f64),
    why: &str,
) -> Result<f64, LabError> {
    let x = match obj.get(key) {
        None => return Ok(default),
        Some(v) => v
            .as_f64()
            .ok_or_else(|| LabError::invalid(key, "must be a number"))?,
    };
    if x.is_finite() && x >= range.0 && x <= range.1 {
        Ok(x)
    } else {
        Err(LabError::invalid(
            key,
            format!("must lie in [{}, {}] ({why}), got {x}", range.0, range.1),
        ))
    }
}

fn engine_err(e: dem::DemError) -> LabError {
    match e {
        dem::DemError::Invalid { field, message } => LabError::Invalid { field, message },
        other => LabError::Engine(other),
    }
}

/// Parse and check a tensile spec (nothing runs).
pub fn parse_spec(spec: &Value) -> Result<TensileConfig, LabError> {
    let obj = spec
        .as_object()
        .ok_or_else(|| LabError::invalid("", "a tensile spec must be an object"))?;
    for k in obj.keys() {
        if !TOP_LEVEL.contains(&k.as_str()) {
            return Err(LabError::invalid(
                k,
                format!("unknown field; expected one of {}", TOP_LEVEL.join(", ")),
            ));
        }
    }
    let seed = match obj.get("seed") {
        None => 0,
        Some(v) => v
            .as_u64()
            .ok_or_else(|| LabError::invalid("seed", "must be a non-negative integer"))?,
    };
    let replicates = match obj.get("replicates") {
        None => 1,
        Some(v) => match v.as_u64() {
            Some(n) if (1..=1000).contains(&n) => n as usize,
            _ => {
                return Err(LabError::invalid(
                    "replicates",
                    "must be an integer in [1, 1000]",
                ));
            }
        },
    };
    let threads = match obj.get("threads") {
        None => None,
        Some(v) => match v.as_u64() {
            Some(n) if (1..=256).contains(&n) => Some(n as usize),
            _ => {
                return Err(LabError::invalid(
                    "threads",
                    "must be an integer in [1, 256]",
                ));
            }
        },
    };
    let direction = match obj.get("direction") {
        None => PullDirection::Machine,
        Some(v) => parse(v, "direction")
            .map_err(|_| LabError::invalid("direction", "must be \"machine\" or \"transverse\""))?,
    };
    let affine_start = match obj.get("affine_start") {
        None => true,
        Some(v) => v
            .as_bool()
            .ok_or_else(|| LabError::invalid("affine_start", "must be true or false"))?,
    };
    let skin_m = match obj.get("skin_m") {
        None => None,
        Some(_) => Some(number(
            obj,
            "skin_m",
            0.0,
            (1e-9, 1.0),
            "Verlet skin in metres",
        )?),
    };
    let sheet: StripSpec = obj
        .get("sheet")
        .map(|v| parse(v, "sheet"))
        .transpose()?
        .unwrap_or_default();
    let material: Material = obj
        .get("material")
        .map(|v| parse(v, "material"))
        .transpose()?
        .unwrap_or_else(paper_film_material);
    material.validate("material").map_err(engine_err)?;
    let mut interaction: Interaction = overlay(
        paper_film_interaction(),
        obj.get("interaction"),
        "interaction",
    )?;
    if interaction.bond.is_some() {
        return Err(LabError::invalid(
            "interaction.bond",
            "give the bond parameters in the top-level [bond] table",
        ));
    }
    interaction.validate("interaction").map_err(engine_err)?;
    let bond: BondParams = overlay(super::film::paper_bond(), obj.get("bond"), "bond")?;
    bond::validate(&bond, "bond").map_err(engine_err)?;
    interaction.bond = None;

    let cfg = TensileConfig {
        seed,
        replicates,
        h: number(obj, "h", 2.0, (0.25, 8.0), "particle scaling factor")?,
        speed_mm_s: number(obj, "speed_mm_s", 5.0, (1e-3, 1e5), "physical jaw speed")?,
        speedup: number(
            obj,
            "speedup",
            200.0,
            (1.0, 1e6),
            "simulated speed / physical speed",
        )?,
        direction,
        clamp_length_mm: number(
            obj,
            "clamp_length_mm",
            5.0,
            (0.0, 1e4),
            "clamped length at each end",
        )?,
        sample_mm: number(
            obj,
            "sample_mm",
            0.02,
            (1e-4, 10.0),
            "jaw travel between curve samples",
        )?,
        max_displacement_mm: number(
            obj,
            "max_displacement_mm",
            100.0,
            (0.01, 1e4),
            "stop without fracture after this travel",
        )?,
        post_break_mm: number(
            obj,
            "post_break_mm",
            2.0,
            (0.0, 1e3),
            "travel recorded after fracture",
        )?,
        quasi_static_limit: number(
            obj,
            "quasi_static_limit",
            0.01,
            (0.0, 1e6),
            "largest kinetic/strain energy ratio accepted",
        )?,
        time_step_fraction: number(
            obj,
            "time_step_fraction",
            0.2,
            (1e-4, dem::MAX_TIME_STEP_FRACTION),
            "of the Rayleigh step",
        )?,
        gravity_m_s2: number(
            obj,
            "gravity_m_s2",
            0.0,
            (0.0, 1e3),
            "gravity along −pull, m/s²",
        )?,
        affine_start,
        threads,
        skin_m,
        sheet,
        material,
        interaction,
        bond,
        input_hash: provenance::input_hash(spec),
    };
    cfg.sheet.validate()?;
    let model = cfg.sheet_spec(seed)?;
    model.validate("sheet")?;
    let n = model.counts();
    let clamp_cols = cfg.clamp_columns(&model);
    if clamp_cols == 0 || 2 * clamp_cols + 1 > n[0] {
        return Err(LabError::invalid(
            "clamp_length_mm",
            format!(
                "clamps {clamp_cols} particle columns at each end of {} (need at least 1 each and a free gauge between them)",
                n[0]
            ),
        ));
    }
    if cfg.sample_mm > cfg.max_displacement_mm {
        return Err(LabError::invalid(
            "sample_mm",
            "must not exceed max_displacement_mm",
        ));
    }
    Ok(cfg)
}

/// Check a spec without running it.
pub fn validate(spec: &Value) -> Result<(), LabError> {
    parse_spec(spec).map(|_| ())
}

impl TensileConfig {
    pub fn scaling(&self) -> ParticleScaling {
        ParticleScaling::new(self.h, "h").unwrap_or_else(|_| ParticleScaling::identity())
    }

    /// The model sheet: strip geometry with particles `h` times larger.
    pub fn sheet_spec(&self, seed: u64) -> Result<SheetSpec, LabError> {
        let s = &self.sheet;
        Ok(SheetSpec {
            length_m: s.length_mm * 1e-3,
            width_m: s.width_mm * 1e-3,
            thickness_m: s.thickness_mm * 1e-3,
            radius_m: s.radius_mm * 1e-3 * ParticleScaling::new(self.h, "h")?.h(),
            lattice: s.lattice,
            gap_fraction: s.gap_fraction,
            jitter_fraction: s.jitter_fraction,
            seed,
        })
    }

    /// Lattice columns clamped at each end: as many whole spacings as fit in the clamp length.
    fn clamp_columns(&self, sheet: &SheetSpec) -> usize {
        (self.clamp_length_mm * 1e-3 / sheet.spacing_m() + 1e-9).floor() as usize
    }

    /// Bond parameters of the model: §6 scaling, the sheet's section factor on stiffnesses and
    /// strengths (see [`SheetSpec::section_factor`]), machine direction from `direction`, and the
    /// viscosity divided by `speedup` so that the viscous stress is the one of the physical speed.
    pub fn model_bond(&self, sheet: &SheetSpec, seed: u64) -> BondParams {
        let mut b = self.scaling().bond(&self.bond);
        let c = sheet.section_factor();
        if c != 1.0 {
            b.normal_stiffness_n_m3 *= c;
            b.shear_stiffness_n_m3 *= c;
            b.critical_normal_stress_pa *= c;
            b.critical_shear_stress_pa *= c;
        }
        b.strength_seed = seed;
        b.machine_direction = match self.direction {
            PullDirection::Machine => [1.0, 0.0, 0.0],
            PullDirection::Transverse => [0.0, 1.0, 0.0],
        };
        b.film_normal = [0.0, 0.0, 1.0];
        if b.viscosity_pa_s > 0.0 {
            b.viscosity_pa_s /= self.speedup;
        }
        b
    }

    pub fn simulated_speed_m_s(&self) -> f64 {
        self.speed_mm_s * self.speedup * 1e-3
    }
}

/// One curve sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub displacement_mm: f64,
    pub force_n: f64,
    /// Force on the lower jaw (N, positive in tension); equals `force_n` when quasi-static.
    pub lower_force_n: f64,
    pub broken_bonds: usize,
    pub connected: bool,
    pub kinetic_energy_j: f64,
    pub bond_energy_j: f64,
}

/// Responses extracted from a curve (see the module header for the definitions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveAnalysis {
    pub peak_force_n: f64,
    pub displacement_at_peak_mm: f64,
    pub tensile_distance_mm: Option<f64>,
    pub force_drop_distance_mm: Option<f64>,
    /// Least-squares slope of F(u) over the samples before the peak with F ≤ 50 % of it (N/mm).
    pub initial_stiffness_n_mm: f64,
    /// Median |F| over the second half of the samples recorded after fracture, divided by the peak
    /// force (the median ignores the short collision spikes of the retracting fragment).
    pub post_fracture_force_ratio: Option<f64>,
    pub kinetic_to_strain_energy_ratio: f64,
}

/// Extract the responses from a sampled curve.
pub fn analyze(curve: &[Sample]) -> CurveAnalysis {
    let (k_peak, peak) = curve
        .iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(k, m), (i, s)| {
            if s.force_n > m {
                (i, s.force_n)
            } else {
                (k, m)
            }
        });
    let at_peak = curve.get(k_peak);
    let break_at = curve.iter().position(|s| !s.connected);
    let drop = curve
        .iter()
        .skip(k_peak)
        .find(|s| s.force_n < 0.1 * peak)
        .map(|s| s.displacement_mm);
    let rising: Vec<(f64, f64)> = curve[..k_peak.min(curve.len())]
        .iter()
        .take_while(|s| s.force_n <= 0.5 * peak)
        .map(|s| (s.displacement_mm, s.force_n))
        .collect();
    let post = break_at
        .map(|k| &curve[k + (curve.len() - k) / 2..])
        .filter(|c| !c.is_empty());
    CurveAnalysis {
        peak_force_n: peak,
        displacement_at_peak_mm: at_peak.map_or(f64::NAN, |s| s.displacement_mm),
        tensile_distance_mm: break_at.map(|k| curve[k].displacement_mm),
        force_drop_distance_mm: drop,
        initial_stiffness_n_mm: slope(&rising),
        post_fracture_force_ratio: post
            .map(|c| median(c.iter().map(|s| s.force_n.abs()).collect()) / peak),
        kinetic_to_strain_energy_ratio: energy_check_sample(curve).map_or(f64::NAN, |s| {
            if s.bond_energy_j > 0.0 {
                s.kinetic_energy_j / s.bond_energy_j
            } else {
                f64::INFINITY
            }
        }),
    }
}

/// The sample at which the quasi-static energy check is made: the highest force among the samples
/// before the first bond breaks (breakage itself releases kinetic energy, whatever the speed).
fn energy_check_sample(curve: &[Sample]) -> Option<&Sample> {
    curve
        .iter()
        .take_while(|s| s.broken_bonds == 0)
        .max_by(|a, b| a.force_n.total_cmp(&b.force_n))
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Ordinary least-squares slope of y on x (NaN with fewer than two distinct x).
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    if sxx > 0.0 { sxy / sxx } else { f64::NAN }
}

/// Union–find over particle ids.
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    pub fn find(&mut self, mut a: usize) -> usize {
        while self.parent[a] as usize != a {
            let p = self.parent[a] as usize;
            self.parent[a] = self.parent[p];
            a = p;
        }
        a
    }

    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb)] = ra.min(rb) as u32;
        }
    }
}

/// Whether the `bonds` (pairs of particle ids < n) connect any particle of `lower` to any of `upper`.
pub fn clamps_connected(
    n: usize,
    bonds: impl Iterator<Item = (usize, usize)>,
    lower: &[usize],
    upper: &[usize],
) -> bool {
    let mut uf = UnionFind::new(n);
    for (a, b) in bonds {
        uf.union(a, b);
    }
    let mut roots: Vec<usize> = lower.iter().map(|&i| uf.find(i)).collect();
    roots.sort_unstable();
    roots.dedup();
    upper
        .iter()
        .any(|&j| roots.binary_search(&uf.find(j)).is_ok())
}

/// Everything one seed produced.
#[derive(Debug, Clone, Serialize)]
pub struct TensileRun {
    pub seed: u64,
    pub analysis: CurveAnalysis,
    pub curve: Vec<Sample>,
    pub particles: usize,
    pub bonds_formed: usize,
    pub clamped_particles: [usize; 2],
    pub gauge_length_mm: f64,
    pub section_factor: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub warnings: Vec<String>,
}

/// The model of one seed, built and ready to pull.
pub struct Strip {
    pub world: World,
    pub lower: Vec<usize>,
    pub upper: Vec<usize>,
    pub bond: BondParams,
    pub bonds_formed: usize,
    pub gauge_length_m: f64,
    pub section_factor: f64,
}

/// Build the strip of one seed: sheet, clamps, bonds, initial velocities.
pub fn build_strip(cfg: &TensileConfig, seed: u64, threads: usize) -> Result<Strip, LabError> {
    let sheet = cfg.sheet_spec(seed)?;
    let model_bond = cfg.model_bond(&sheet, seed);
    let mut interaction = cfg.interaction.clone();
    interaction.bond = Some(model_bond.clone());
    let mut table = InteractionTable::new(1);
    table.set(0, 0, interaction.law("interaction").map_err(engine_err)?);
    let config = WorldConfig {
        gravity_m_s2: Vec3::new(-cfg.gravity_m_s2, 0.0, 0.0),
        time_step: TimeStepRule::Fraction(cfg.time_step_fraction),
        skin_m: cfg.skin_m,
        max_speed_m_s: WorldConfig::default()
            .max_speed_m_s
            .max(20.0 * cfg.simulated_speed_m_s()),
        threads,
    };
    let mut world = World::new(vec![cfg.material.clone()], table, config).map_err(engine_err)?;
    let lattice = sheet.generate();
    let cols = cfg.clamp_columns(&sheet);
    let nx = lattice.counts[0];
    let v = cfg.simulated_speed_m_s();
    let x_lo = sheet.radius_m + (cols as f64 - 1.0) * sheet.spacing_m();
    let x_hi = sheet.radius_m + (nx - cols) as f64 * sheet.spacing_m();
    let (mut lower, mut upper) = (Vec::new(), Vec::new());
    for (p, idx) in lattice.positions.iter().zip(&lattice.lattice_index) {
        let x = Vec3::new(p[0], p[1], p[2]);
        let mut init = ParticleInit::new(0, lattice.radius_m, x);
        if idx[0] < cols {
            init.kinematic = true;
        } else if idx[0] >= nx - cols {
            init.kinematic = true;
            init.velocity_m_s = Vec3::new(v, 0.0, 0.0);
        } else if cfg.affine_start {
            init.velocity_m_s = Vec3::new(v * (p[0] - x_lo) / (x_hi - x_lo), 0.0, 0.0);
        }
        let id = world.add_particle(init).map_err(engine_err)?;
        if idx[0] < cols {
            lower.push(id);
        } else if idx[0] >= nx - cols {
            upper.push(id);
        }
    }
    let bonds_formed = world.form_bonds().map_err(engine_err)?;
    Ok(Strip {
        world,
        lower,
        upper,
        bond: model_bond,
        bonds_formed,
        gauge_length_m: x_hi - x_lo,
        section_factor: sheet.section_factor(),
    })
}

impl Strip {
    /// Pull on the upper clamp (N, positive in tension) and on the lower clamp.
    pub fn jaw_forces(&self) -> (f64, f64) {
        let upper = -self
            .upper
            .iter()
            .map(|&i| self.world.contact_force(i).x)
            .sum::<f64>();
        let lower = self
            .lower
            .iter()
            .map(|&i| self.world.contact_force(i).x)
            .sum::<f64>();
        (upper, lower)
    }

    pub fn bond_energy_j(&self) -> f64 {
        self.world
            .bonds()
            .map(|(_, _, s)| s.elastic_energy_j(&self.bond))
            .sum()
    }

    pub fn connected(&self) -> bool {
        clamps_connected(
            self.world.particle_count(),
            self.world.bonds().map(|(a, b, _)| (a, b)),
            &self.lower,
            &self.upper,
        )
    }
}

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
    strip.world.prepare().map_err(engine_err)?;
    let dt = strip.world.time_step_s().unwrap_or(0.0);
    let every = ((cfg.sample_mm * 1e-3 / (v * dt)).round() as u64).max(1);
    let duration = cfg.max_displacement_mm * 1e-3 / v;
    let expected_mm = {
        let b = &strip.bond;
        let spacing = 2.0 * cfg.sheet.radius_mm * 1e-3 * cfg.h;
        let strain = b.critical_normal_stress_pa / b.normal_stiffness_n_m3 / spacing;
        (1.1 * strain * strip.gauge_length_m * 1e3 + cfg.post_break_mm).min(cfg.max_displacement_mm)
    };
    let mut curve = Vec::new();
    let mut broken_seen = usize::MAX;
    let mut connected = true;
    let mut break_mm: Option<f64> = None;
    let mut cancelled = false;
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
    let stop = {
        let Strip {
            world,
            lower,
            upper,
            bond: bondp,
            bonds_formed: formed,
            ..
        } = &mut strip;
        let (lower, upper, bondp, formed) = (&*lower, &*upper, &*bondp, *formed);
        let mut observer_state: Vec<Sample> = Vec::new();
        let reason = world
            .run_for(duration, every, |w| {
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
                let upper_f = -upper.iter().map(|&i| w.contact_force(i).x).sum::<f64>();
                let lower_f = lower.iter().map(|&i| w.contact_force(i).x).sum::<f64>();
                observer_state.push(Sample {
                    displacement_mm: u_mm,
                    force_n: upper_f,
                    lower_force_n: lower_f,
                    broken_bonds: broken,
                    connected,
                    kinetic_energy_j: w.kinetic_energy(),
                    bond_energy_j: w.bonds().map(|(_, _, s)| s.elastic_energy_j(bondp)).sum(),
                });
                if !connected && break_mm.is_none() {
                    break_mm = Some(u_mm);
                }
                ctx.progress(u_mm / expected_mm);
                if ctx.cancelled() {
                    cancelled = true;
                    return Control::Stop;
                }
                match break_mm {
                    Some(b) if u_mm >= b + cfg.post_break_mm => Control::Stop,
                    _ => Control::Continue,
                }
            })
            .map_err(engine_err)?;
        curve.extend(observer_state);
        reason
    };
    if cancelled {
        return Err(LabError::Cancelled);
    }
    if let StopReason::Diverged { error, .. } = stop {
        return Err(LabError::Engine(error));
    }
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
        warnings,
    })
}

/// JSON of one run (the object `demcal run` prints for `replicates = 1`).
fn run_json(cfg: &TensileConfig, r: &TensileRun) -> Value {
    let a = &r.analysis;
    json!({
        "experiment": "tensile",
        "seed": r.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "peak_force_n": a.peak_force_n,
        "tensile_distance_mm": a.tensile_distance_mm,
        "displacement_at_peak_mm": a.displacement_at_peak_mm,
        "force_drop_distance_mm": a.force_drop_distance_mm,
        "initial_stiffness_n_mm": a.initial_stiffness_n_mm,
        "post_fracture_force_ratio": a.post_fracture_force_ratio,
        "kinetic_to_strain_energy_ratio": a.kinetic_to_strain_energy_ratio,
        "quasi_static": a.kinetic_to_strain_energy_ratio <= cfg.quasi_static_limit,
        "warnings": r.warnings,
        "curve": {
            "displacement_mm": r.curve.iter().map(|s| s.displacement_mm).collect::<Vec<_>>(),
            "force_n": r.curve.iter().map(|s| s.force_n).collect::<Vec<_>>(),
            "lower_force_n": r.curve.iter().map(|s| s.lower_force_n).collect::<Vec<_>>(),
            "broken_bonds": r.curve.iter().map(|s| s.broken_bonds).collect::<Vec<_>>(),
            "kinetic_energy_j": r.curve.iter().map(|s| s.kinetic_energy_j).collect::<Vec<_>>(),
            "bond_energy_j": r.curve.iter().map(|s| s.bond_energy_j).collect::<Vec<_>>(),
            "t_s": r.curve.iter().map(|s| s.displacement_mm * 1e-3 / cfg.simulated_speed_m_s()).collect::<Vec<_>>(),
        },
        "model": {
            "h": cfg.h,
            "particles": r.particles,
            "bonds_formed": r.bonds_formed,
            "clamped_particles": r.clamped_particles,
            "gauge_length_mm": r.gauge_length_mm,
            "section_factor": r.section_factor,
            "time_step_s": r.time_step_s,
            "steps": r.steps,
            "simulated_speed_mm_s": cfg.simulated_speed_m_s() * 1e3,
            "speed_mm_s": cfg.speed_mm_s,
            "direction": cfg.direction,
        },
        "wall_time_s": r.wall_time_s,
    })
}

/// Run a tensile spec: one seed, or `replicates` seeds in parallel (rayon) with a summary.
pub fn run(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    let cfg = parse_spec(spec)?;
    let start = Instant::now();
    if cfg.replicates == 1 {
        let r = run_seed(&cfg, cfg.seed, cfg.threads.unwrap_or(ctx.threads), ctx)?;
        return Ok(run_json(&cfg, &r));
    }
    let done = std::sync::Mutex::new(vec![0.0f64; cfg.replicates]);
    let runs: Vec<TensileRun> = (0..cfg.replicates)
        .into_par_iter()
        .map(|k| {
            let report = |f: f64| {
                if let Ok(mut d) = done.lock() {
                    d[k] = f;
                    ctx.progress(d.iter().sum::<f64>() / d.len() as f64);
                }
            };
            let sub = ctx.with_progress(&report);
            run_seed(&cfg, cfg.seed + k as u64, cfg.threads.unwrap_or(1), &sub)
        })
        .collect::<Result<_, _>>()?;
    let pick = |f: &dyn Fn(&CurveAnalysis) -> Option<f64>| -> Summary {
        let xs: Vec<f64> = runs.iter().filter_map(|r| f(&r.analysis)).collect();
        summarize(&xs)
    };
    let peak = pick(&|a| Some(a.peak_force_n));
    let dist = pick(&|a| a.tensile_distance_mm);
    let at_peak = pick(&|a| Some(a.displacement_at_peak_mm));
    let stiff = pick(&|a| Some(a.initial_stiffness_n_mm));
    let ratio = runs
        .iter()
        .map(|r| r.analysis.kinetic_to_strain_energy_ratio)
        .fold(0.0, f64::max);
    let warnings: Vec<String> = runs
        .iter()
        .flat_map(|r| {
            r.warnings
                .iter()
                .map(move |w| format!("seed {}: {w}", r.seed))
        })
        .collect();
    let mut first = run_json(&cfg, &runs[0]);
    let curve = first
        .get_mut("curve")
        .map(Value::take)
        .unwrap_or(Value::Null);
    Ok(json!({
        "experiment": "tensile",
        "seed": cfg.seed,
        "replicates": cfg.replicates,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "peak_force_n": peak.mean,
        "tensile_distance_mm": if dist.n > 0 { json!(dist.mean) } else { Value::Null },
        "displacement_at_peak_mm": at_peak.mean,
        "initial_stiffness_n_mm": stiff.mean,
        "kinetic_to_strain_energy_ratio": ratio,
        "quasi_static": ratio <= cfg.quasi_static_limit,
        "summary": {
            "peak_force_n": peak,
            "tensile_distance_mm": dist,
            "displacement_at_peak_mm": at_peak,
            "initial_stiffness_n_mm": stiff,
        },
        "warnings": warnings,
        "curve": curve,
        "model": first.get("model").cloned().unwrap_or(Value::Null),
        "runs": runs.iter().map(|r| {
            let mut j = run_json(&cfg, r);
            if let Some(o) = j.as_object_mut() { o.remove("model"); o.remove("input_hash"); o.remove("engine_version"); o.remove("experiment"); }
            j
        }).collect::<Vec<_>>(),
        "wall_time_s": start.elapsed().as_secs_f64(),
    }))
}

/// Force–displacement curve (first replicate) with the peak and fracture marked.
pub fn plot_svg(result: &Value) -> Option<String> {
    let curve = result.get("curve")?;
    let xs = curve.get("displacement_mm")?.as_array()?;
    let fs = curve.get("force_n")?.as_array()?;
    let pts: Vec<(f64, f64)> = xs
        .iter()
        .zip(fs)
        .filter_map(|(x, f)| Some((x.as_f64()?, f.as_f64()?)))
        .collect();
    let mut chart = Chart::new("Film tensile test")
        .x_label("jaw displacement (mm)")
        .y_label("force (N)")
        .line("simulated", &pts);
    if let Some(p) = result.get("peak_force_n").and_then(Value::as_f64) {
        chart = chart.hline(&format!("peak {p:.3} N"), p);
    }
    if let Some(d) = result.get("tensile_distance_mm").and_then(Value::as_f64) {
        chart = chart.vline(&format!("fracture {d:.2} mm"), d);
    }
    Some(chart.to_svg())
}

impl TensileConfig {
    /// What this test costs ([`super::budget`]): the strip's lattice (all replicates, which run
    /// side by side) and the simulated time to pull the jaw `max_displacement_mm` at the
    /// simulated speed — the run stops earlier at fracture plus `post_break_mm`, never later.
    pub fn budget(&self) -> super::budget::Budget {
        let per_strip = self
            .sheet_spec(self.seed)
            .map(|s| {
                s.counts()
                    .iter()
                    .fold(1u64, |n, &k| n.saturating_mul(k as u64))
            })
            .unwrap_or(u64::MAX);
        super::budget::Budget {
            particles: per_strip.saturating_mul(self.replicates.max(1) as u64),
            particles_field: "h".into(),
            simulated_s: self.max_displacement_mm * 1e-3 / self.simulated_speed_m_s(),
            simulated_field: "max_displacement_mm".into(),
            steps: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(u: f64, f: f64, connected: bool) -> Sample {
        Sample {
            displacement_mm: u,
            force_n: f,
            lower_force_n: f,
            broken_bonds: 0,
            connected,
            kinetic_energy_j: 1e-6,
            bond_energy_j: 1e-3,
        }
    }

    #[test]
    fn analysis_of_a_triangle_curve() {
        let mut c: Vec<Sample> = (0..=100)
            .map(|k| s(k as f64 * 0.1, k as f64 * 0.02, true))
            .collect();
        c.push(s(10.1, 1.0, true));
        c.push(s(10.2, 0.5, true));
        c.push(s(10.3, 0.05, false));
        c.push(s(10.4, 0.0, false));
        let a = analyze(&c);
        assert!((a.peak_force_n - 2.0).abs() < 1e-12);
        assert!((a.displacement_at_peak_mm - 10.0).abs() < 1e-12);
        assert_eq!(a.tensile_distance_mm, Some(10.3));
        assert_eq!(a.force_drop_distance_mm, Some(10.3));
        assert!((a.initial_stiffness_n_mm - 0.2).abs() < 1e-9);
        assert!((a.post_fracture_force_ratio.unwrap() - 0.0).abs() < 1e-12);
        assert!((a.kinetic_to_strain_energy_ratio - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn union_find_connectivity() {
        let chain = [(0, 1), (1, 2), (2, 3)];
        assert!(clamps_connected(5, chain.iter().copied(), &[0], &[3]));
        assert!(!clamps_connected(5, chain.iter().copied(), &[0], &[4]));
        let cut = [(0, 1), (2, 3)];
        assert!(!clamps_connected(4, cut.iter().copied(), &[0, 1], &[3]));
    }

    #[test]
    fn spec_errors_name_the_field() {
        let e = parse_spec(&json!({"experiment": "tensile", "speedup": 0.5})).unwrap_err();
        assert!(e.to_string().contains("speedup"), "{e}");
        let e = parse_spec(&json!({"experiment": "tensile", "bond": {"plasticity": -1.0}}))
            .unwrap_err();
        assert!(e.to_string().contains("bond.plasticity"), "{e}");
        let e =
            parse_spec(&json!({"experiment": "tensile", "sheet": {"width_mm": -2.0}})).unwrap_err();
        assert!(e.to_string().contains("sheet.width_mm"), "{e}");
        let e = parse_spec(&json!({"experiment": "tensile", "direction": "diagonal"})).unwrap_err();
        assert!(e.to_string().contains("direction"), "{e}");
        let e = parse_spec(&json!({"experiment": "tensile", "clamp_length_mm": 40.0})).unwrap_err();
        assert!(e.to_string().contains("clamp_length_mm"), "{e}");
        let e = parse_spec(&json!({"experiment": "tensile", "colour": 1})).unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
        assert!(parse_spec(&json!({"experiment": "tensile"})).is_ok());
    }
}
