//! `experiment = "repose"`: the virtual angle-of-repose test (physics.md §7.1).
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

use std::time::Instant;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::angle::{AngleFit, AngleSettings, extract, profile_chart};
use super::generate::{RadiusDistribution, Region, fill};
use super::heap::{HeapCriteria, HeapVerdict};
use super::replicates::{run_seeds, summarize};
use super::soil::{SoilLayer, SoilSpec};
use super::{LabError, RunContext};
use crate::dem::{
    Control, Interaction, InteractionTable, Material, ParticleInit, RollingModel, TimeStepRule,
    Vec3, Wall, WallShape, World, WorldConfig,
};
use crate::plot::Plot;
use crate::provenance;

/// Which protocol builds the heap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// A cone-frustum funnel whose outlet is opened under the settled sample ([`FunnelSpec`]).
    Funnel,
    Cylinder,
    /// A slow pour onto the apex from a release point that rises with the heap ([`PourSpec`]);
    /// the default: the protocol demcal's soil model was chosen on (docs/repose.md).
    #[default]
    Pour,
}

/// The rising pour: grains are released in small batches from a column of `stream_diameter_mm`
/// whose bottom stays `drop_height_d` mean diameters above the current heap top, one batch once
/// the previous one has fallen clear.
///
/// Why: the paper's funnel test pours real soil, whose aggregates are hundreds of times smaller
/// than the outlet, slowly down the funnel wall onto a heap just below it, so the heap forms
/// quasi-statically. At model scale (8 mm grains at h = 2) a funnel outlet is ~10 grains wide:
/// cohesive samples arch over it, and a wide one dumps the whole sample at once from a fixed
/// height, whose impact flattens the heap (docs/repose.md, "Protocol": the outlet height alone
/// moved the cohesionless angle from 26° to 34°). The rising pour keeps the deposition gentle and
/// cannot jam; it is what a funnel whose outlet follows the apex does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PourSpec {
    /// Diameter of the release column (the stream), mm.
    pub stream_diameter_mm: f64,
    /// Gap between the heap top and the bottom of the release column, in mean diameters.
    pub drop_height_d: f64,
    /// Height of the release column, in mean diameters.
    pub batch_height_d: f64,
    /// Solid fraction of one batch in the release column.
    pub batch_packing: f64,
}

impl Default for PourSpec {
    fn default() -> Self {
        PourSpec {
            stream_diameter_mm: 48.0,
            drop_height_d: 2.0,
            batch_height_d: 10.0,
            batch_packing: 0.15,
        }
    }
}

/// How the sample enters the funnel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FunnelFill {
    /// Outlet closed by a disk while the sample falls in and settles, then the disk is removed.
    #[default]
    SettleThenOpen,
    /// Outlet open from the start.
    Pour,
}

/// Funnel geometry (a cone frustum; the paper's home-made funnel is not described, so these
/// defaults are assumptions sized for a 1000 g sample: 200 mm mouth, 60 mm outlet, 100 mm tall,
/// outlet 140 mm above the plate, well above a ~100 mm heap).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FunnelSpec {
    pub top_diameter_mm: f64,
    pub outlet_diameter_mm: f64,
    pub height_mm: f64,
    /// Height of the outlet above the base plate.
    pub outlet_height_mm: f64,
    pub fill: FunnelFill,
    /// Solid fraction of the random insertion column above the funnel (loose: 0.2; random
    /// sequential addition jams near 0.3 in a narrow column).
    pub fill_packing: f64,
    /// Longest time given to the sample to settle in the closed funnel (s).
    pub settle_max_s: f64,
}

impl Default for FunnelSpec {
    fn default() -> Self {
        FunnelSpec {
            top_diameter_mm: 200.0,
            outlet_diameter_mm: 60.0,
            height_mm: 100.0,
            outlet_height_mm: 140.0,
            fill: FunnelFill::SettleThenOpen,
            fill_packing: 0.2,
            settle_max_s: 0.6,
        }
    }
}

/// Lifted-cylinder geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderSpec {
    pub diameter_mm: f64,
    /// Lift speed (m/s; physics.md §7.1: 0.01–0.05, faster lifts give lower angles).
    pub lift_speed_m_s: f64,
    pub fill_packing: f64,
    pub settle_max_s: f64,
}

impl Default for CylinderSpec {
    fn default() -> Self {
        CylinderSpec {
            diameter_mm: 100.0,
            lift_speed_m_s: 0.05,
            fill_packing: 0.2,
            settle_max_s: 0.6,
        }
    }
}

/// A wall's material and its interaction with the soil.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallContact {
    pub density_kg_m3: f64,
    pub shear_modulus_pa: f64,
    pub poisson: f64,
    pub restitution: f64,
    pub static_friction: f64,
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    pub surface_energy_j_m2: f64,
}

impl WallContact {
    /// Funnel/cylinder: smooth steel-like wall (assumption).
    pub fn funnel_default() -> Self {
        WallContact {
            density_kg_m3: 7800.0,
            shear_modulus_pa: 7e10,
            poisson: 0.3,
            restitution: 0.5,
            static_friction: 0.3,
            rolling_friction: 0.05,
            rolling_model: RollingModel::Epsd,
            surface_energy_j_m2: 0.0,
        }
    }
    /// Base plate: rough, so the first layer sticks (physics.md §7.1, §9.1).
    pub fn base_default() -> Self {
        WallContact {
            restitution: 0.3,
            static_friction: 0.9,
            rolling_friction: 0.3,
            ..Self::funnel_default()
        }
    }

    pub(crate) fn validate(&self, field: &str) -> Result<(), LabError> {
        self.material().validate(field)?;
        self.interaction(1.0).validate(field)?;
        Ok(())
    }

    pub(crate) fn material(&self) -> Material {
        Material {
            density_kg_m3: self.density_kg_m3,
            shear_modulus_pa: self.shear_modulus_pa,
            poisson: self.poisson,
        }
    }

    /// Interaction with soil particles `h` times the reference size (γ × h, physics.md §6).
    pub(crate) fn interaction(&self, scaling_factor: f64) -> Interaction {
        Interaction {
            restitution: self.restitution,
            static_friction: self.static_friction,
            rolling_friction: self.rolling_friction,
            rolling_model: self.rolling_model,
            rolling_damping_ratio: super::soil::DEFAULT_ROLLING_DAMPING_RATIO,
            surface_energy_j_m2: self.surface_energy_j_m2 * scaling_factor,
            ..Default::default()
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallsSpec {
    pub funnel: WallContact,
    pub base: WallContact,
}

impl Default for WallsSpec {
    fn default() -> Self {
        WallsSpec {
            funnel: WallContact::funnel_default(),
            base: WallContact::base_default(),
        }
    }
}

/// The rest criterion (physics.md §7.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestSpec {
    /// At rest when KE/N < ke_ratio · m̄ g d̄ …
    pub ke_ratio: f64,
    /// … and the heap height changes by less than this many d̄ …
    pub height_tolerance_d: f64,
    /// … over this long (s).
    pub hold_s: f64,
    /// How often the criterion is evaluated (s of simulated time).
    pub check_every_s: f64,
    /// Give up (at_rest = false) after this much simulated time from the release (s).
    pub max_time_s: f64,
}

impl Default for RestSpec {
    fn default() -> Self {
        RestSpec {
            ke_ratio: 1e-3,
            height_tolerance_d: 0.5,
            hold_s: 0.1,
            check_every_s: 0.01,
            max_time_s: 6.0,
        }
    }
}

impl RestSpec {
    /// Every threshold positive and bounded; the check interval within the hold time.
    pub fn validate(&self) -> Result<(), LabError> {
        let r = self;
        for (field, v, hi) in [
            ("rest.ke_ratio", r.ke_ratio, 1.0),
            ("rest.height_tolerance_d", r.height_tolerance_d, 100.0),
            ("rest.hold_s", r.hold_s, 100.0),
            ("rest.check_every_s", r.check_every_s, 10.0),
            ("rest.max_time_s", r.max_time_s, 1000.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(LabError::invalid(field, format!("{v} outside (0, {hi}]")));
            }
        }
        if r.check_every_s > r.hold_s {
            return Err(LabError::invalid(
                "rest.check_every_s",
                "must not exceed rest.hold_s",
            ));
        }
        Ok(())
    }
}

/// A parsed, checked repose spec.
#[derive(Debug, Clone, Serialize)]
pub struct ReposeConfig {
    pub seed: u64,
    pub replicates: usize,
    pub method: Method,
    pub soil: SoilLayer,
    pub scaling_factor: f64,
    pub sample_mass_g: f64,
    pub particles: usize,
    pub funnel: FunnelSpec,
    pub cylinder: CylinderSpec,
    pub pour: PourSpec,
    pub walls: WallsSpec,
    pub rest: RestSpec,
    pub angle: AngleSettings,
    /// When a heap counts as a cone (`super::heap`).
    pub heap: HeapCriteria,
    pub time_step_fraction: f64,
    pub threads: Option<usize>,
    /// Covariates carried through to the result (`layer`, `moisture`, anything under `covariates`).
    pub covariates: Value,
    #[serde(skip)]
    pub input_hash: String,
}

const TOP_LEVEL: [&str; 20] = [
    "experiment",
    "seed",
    "replicates",
    "method",
    "layer",
    "moisture",
    "covariates",
    "soil",
    "scaling_factor",
    "sample_mass_g",
    "particles",
    "funnel",
    "cylinder",
    "pour",
    "walls",
    "rest",
    "angle",
    "heap",
    "time_step_fraction",
    "threads",
];

/// Deserialize an optional sub-table laid over `default` field by field (a partial table keeps the
/// defaults of the fields it omits, nested tables included), naming the table in errors.
pub(crate) fn section_over<T: serde::de::DeserializeOwned + Serialize>(
    spec: &Value,
    key: &str,
    default: T,
) -> Result<T, LabError> {
    let Some(over) = spec.get(key).filter(|v| !v.is_null()) else {
        return Ok(default);
    };
    if !over.is_object() {
        return Err(LabError::invalid(key, "must be a table"));
    }
    let mut base = serde_json::to_value(&default).map_err(|e| LabError::Other(e.to_string()))?;
    merge(&mut base, over);
    serde_json::from_value(base).map_err(|e| LabError::invalid(key, e.to_string()))
}

/// Deserialize an optional sub-table over its type's default.
pub(crate) fn section<T: serde::de::DeserializeOwned + Serialize + Default>(
    spec: &Value,
    key: &str,
) -> Result<T, LabError> {
    section_over(spec, key, T::default())
}

fn merge(base: &mut Value, over: &Value) {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v),
                    _ => {
                        b.insert(k.clone(), v.clone());
                    }
                }
            }
        }
        (b, o) => *b = o.clone(),
    }
}

pub(crate) fn number(
    spec: &Value,
    key: &str,
    default: f64,
    lo: f64,
    hi: f64,
) -> Result<f64, LabError> {
    match spec.get(key) {
        None | Some(Value::Null) => Ok(default),
        Some(v) => match v.as_f64() {
            Some(x) if x.is_finite() && x >= lo && x <= hi => Ok(x),
            _ => Err(LabError::invalid(
                key,
                format!("must be a number in [{lo}, {hi}], got {v}"),
            )),
        },
    }
}

pub(crate) fn integer(spec: &Value, key: &str, lo: u64, hi: u64) -> Result<Option<u64>, LabError> {
    match spec.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => match v.as_u64() {
            Some(x) if (lo..=hi).contains(&x) => Ok(Some(x)),
            _ => Err(LabError::invalid(
                key,
                format!("must be an integer in [{lo}, {hi}], got {v}"),
            )),
        },
    }
}

/// Reject keys outside `allowed` so that a typo never silently runs a default.
pub(crate) fn reject_unknown(spec: &Value, allowed: &[&str]) -> Result<(), LabError> {
    let obj = spec
        .as_object()
        .ok_or_else(|| LabError::invalid("spec", "must be an object"))?;
    for k in obj.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(LabError::invalid(
                k.as_str(),
                format!("unknown field; expected one of {}", allowed.join(", ")),
            ));
        }
    }
    Ok(())
}

/// The `layer`, `moisture` and free `covariates` of a spec, resolved into the soil and recorded.
pub(crate) fn covariates(spec: &Value) -> Result<(Option<String>, Option<f64>, Value), LabError> {
    let layer = match spec.get("layer") {
        None | Some(Value::Null) => None,
        Some(Value::String(s)) => Some(s.clone()),
        Some(_) => {
            return Err(LabError::invalid(
                "layer",
                "must be a layer label such as \"0-50\"",
            ));
        }
    };
    let moisture = match spec.get("moisture") {
        None | Some(Value::Null) => None,
        Some(v) => Some(
            v.as_f64()
                .filter(|m| m.is_finite())
                .ok_or_else(|| LabError::invalid("moisture", "must be a number"))?,
        ),
    };
    let mut cov = match spec.get("covariates") {
        None | Some(Value::Null) => serde_json::Map::new(),
        Some(Value::Object(m)) => m.clone(),
        Some(_) => return Err(LabError::invalid("covariates", "must be a table")),
    };
    if let Some(l) = &layer {
        cov.insert("layer".into(), json!(l));
    }
    if let Some(m) = moisture {
        cov.insert("moisture".into(), json!(m));
    }
    Ok((layer, moisture, Value::Object(cov)))
}

impl ReposeConfig {
    pub fn from_spec(spec: &Value) -> Result<Self, LabError> {
        reject_unknown(spec, &TOP_LEVEL)?;
        let seed = integer(spec, "seed", 0, u64::MAX)?.unwrap_or(0);
        let replicates = integer(spec, "replicates", 1, 1000)?.unwrap_or(1) as usize;
        let method: Method = match spec.get("method") {
            None => Method::Pour,
            Some(v) => serde_json::from_value(v.clone()).map_err(|_| {
                LabError::invalid(
                    "method",
                    format!("{v} is not one of \"funnel\", \"cylinder\", \"pour\""),
                )
            })?,
        };
        let (layer, moisture, covariates) = covariates(spec)?;
        let soil_spec: SoilSpec = match spec.get("soil") {
            None | Some(Value::Null) => SoilSpec::default(),
            Some(v) => serde_json::from_value(v.clone())
                .map_err(|e| LabError::invalid("soil", e.to_string()))?,
        };
        let soil = soil_spec.resolve(layer.as_deref(), moisture, "soil")?;
        let scaling_factor = number(spec, "scaling_factor", 2.0, 0.1, 100.0)?;
        let sample_mass_g = number(spec, "sample_mass_g", 1000.0, 1e-3, 1e6)?;
        let particles = match integer(spec, "particles", 1, 2_000_000)? {
            Some(n) => n as usize,
            None => soil.particle_count(sample_mass_g * 1e-3, scaling_factor),
        };
        let funnel: FunnelSpec = section(spec, "funnel")?;
        let cylinder: CylinderSpec = section(spec, "cylinder")?;
        let pour: PourSpec = section(spec, "pour")?;
        let walls: WallsSpec = section(spec, "walls")?;
        walls.funnel.validate("walls.funnel")?;
        walls.base.validate("walls.base")?;
        let rest: RestSpec = section(spec, "rest")?;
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
        let cfg = ReposeConfig {
            seed,
            replicates,
            method,
            soil,
            scaling_factor,
            sample_mass_g,
            particles,
            funnel,
            cylinder,
            pour,
            walls,
            rest,
            angle,
            heap,
            time_step_fraction,
            threads,
            covariates,
            input_hash: provenance::input_hash(spec),
        };
        cfg.check_geometry()?;
        Ok(cfg)
    }

    /// Mean model particle diameter (m).
    pub fn mean_diameter_m(&self) -> f64 {
        2.0 * self.soil.radius_m * self.scaling_factor
    }

    fn check_geometry(&self) -> Result<(), LabError> {
        let d_max = 2.0 * self.soil.model_radius_range_m(self.scaling_factor)[1];
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(LabError::invalid(field, format!("must be > 0, got {v}")))
            }
        };
        let f = &self.funnel;
        pos("funnel.top_diameter_mm", f.top_diameter_mm)?;
        pos("funnel.outlet_diameter_mm", f.outlet_diameter_mm)?;
        pos("funnel.height_mm", f.height_mm)?;
        pos("funnel.outlet_height_mm", f.outlet_height_mm)?;
        if f.outlet_diameter_mm >= f.top_diameter_mm {
            return Err(LabError::invalid(
                "funnel.outlet_diameter_mm",
                "must be smaller than funnel.top_diameter_mm",
            ));
        }
        if self.method == Method::Funnel && f.outlet_diameter_mm * 1e-3 < 3.0 * d_max {
            return Err(LabError::invalid(
                "funnel.outlet_diameter_mm",
                format!(
                    "{} mm is under 3 particle diameters ({:.2} mm each at scaling_factor {}): the funnel cannot discharge",
                    f.outlet_diameter_mm,
                    d_max * 1e3,
                    self.scaling_factor
                ),
            ));
        }
        let c = &self.cylinder;
        pos("cylinder.diameter_mm", c.diameter_mm)?;
        pos("cylinder.lift_speed_m_s", c.lift_speed_m_s)?;
        if self.method == Method::Cylinder && c.diameter_mm * 1e-3 < 4.0 * d_max {
            return Err(LabError::invalid(
                "cylinder.diameter_mm",
                "must be at least 4 particle diameters",
            ));
        }
        let p = &self.pour;
        for (field, v, lo, hi) in [
            ("pour.drop_height_d", p.drop_height_d, 0.0, 100.0),
            ("pour.batch_height_d", p.batch_height_d, 1.0, 100.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(LabError::invalid(
                    field,
                    format!("{v} outside [{lo}, {hi}]"),
                ));
            }
        }
        if !(p.stream_diameter_mm.is_finite()
            && p.stream_diameter_mm * 1e-3 >= 2.0 * d_max
            && p.stream_diameter_mm <= 1e4)
        {
            return Err(LabError::invalid(
                "pour.stream_diameter_mm",
                format!(
                    "{} outside [{:.2}, 10000] mm (at least 2 particle diameters)",
                    p.stream_diameter_mm,
                    2e3 * d_max
                ),
            ));
        }
        for (field, v) in [
            ("funnel.fill_packing", f.fill_packing),
            ("cylinder.fill_packing", c.fill_packing),
            ("pour.batch_packing", p.batch_packing),
        ] {
            if !(v.is_finite() && v > 0.01 && v <= 0.4) {
                return Err(LabError::invalid(
                    field,
                    format!("{v} outside (0.01, 0.4] (random insertion cannot go denser)"),
                ));
            }
        }
        for (field, v) in [
            ("funnel.settle_max_s", f.settle_max_s),
            ("cylinder.settle_max_s", c.settle_max_s),
        ] {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(LabError::invalid(field, format!("{v} outside [0, 100] s")));
            }
        }
        self.rest.validate()
    }

    fn radii(&self) -> RadiusDistribution {
        let [min_m, max_m] = self.soil.model_radius_range_m(self.scaling_factor);
        RadiusDistribution::Uniform { min_m, max_m }
    }
}

/// Material ids in a repose world.
const SOIL: usize = 0;
const FUNNEL_WALL: usize = 1;
const BASE_WALL: usize = 2;

/// A world with the soil, funnel-wall and base materials and their interactions, plus the plate.
fn base_world(cfg: &ReposeConfig, threads: usize) -> Result<World, LabError> {
    let h = cfg.scaling_factor;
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
    world.add_wall(Wall {
        shape: WallShape::Plane {
            point_m: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
        },
        material: BASE_WALL,
        velocity_m_s: Vec3::zeros(),
    })?;
    Ok(world)
}

fn add_grains(world: &mut World, grains: &[(Vec3, f64)]) -> Result<(), LabError> {
    for &(p, r) in grains {
        world.add_particle(ParticleInit::new(SOIL, r, p))?;
    }
    Ok(())
}

/// Random non-overlapping insertion of the sample; a failure names the packing setting to lower.
fn fill_or_explain(
    region: &Region,
    cfg: &ReposeConfig,
    seed: u64,
    field: &str,
) -> Result<Vec<(Vec3, f64)>, LabError> {
    fill(region, &cfg.radii(), cfg.particles, seed, &[], "fill").map_err(|e| match e {
        LabError::Invalid { message, .. } => {
            LabError::invalid(field, format!("{message}; lower {field}"))
        }
        other => other,
    })
}

/// Height of a column of radius `radius_m` holding `n` grains of the config at solid fraction `packing`.
fn column_height_m(cfg: &ReposeConfig, n: usize, radius_m: f64, packing: f64) -> f64 {
    let s = cfg.soil.radius_spread;
    let r = cfg.soil.radius_m * cfg.scaling_factor;
    let solid = n as f64 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * (1.0 + s * s);
    solid / (packing * std::f64::consts::PI * radius_m * radius_m)
}

/// Measurements of the state used by the rest criterion.
pub(crate) struct Watch {
    pub(crate) ke_threshold_j: f64,
    pub(crate) height_tol_m: f64,
    pub(crate) below_z_m: f64,
    pub(crate) calm_since: Option<f64>,
    pub(crate) height_at_calm: f64,
}

impl Watch {
    /// Translational kinetic energy per particle (J). Rotation is left out on purpose: the contact
    /// model has no twisting resistance, so a grain spinning about its contact normal on the plate
    /// keeps spinning for ever without moving — a heap at rest would never be recognised.
    pub(crate) fn translational_ke_per_particle(world: &World) -> f64 {
        let v = world.velocities();
        let m = world.masses();
        let ke: f64 = v
            .iter()
            .zip(&m)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum();
        ke / v.len().max(1) as f64
    }

    pub(crate) fn heap_height(world: &World, below_z_m: f64) -> f64 {
        let pos = world.positions();
        let rad = world.radii();
        pos.iter()
            .zip(&rad)
            .filter(|(p, r)| p.z + **r < below_z_m)
            .map(|(p, r)| p.z + r)
            .fold(0.0, f64::max)
    }

    /// Update with the current state; true once the criterion has held for `hold_s`.
    pub(crate) fn at_rest(&mut self, world: &World, hold_s: f64) -> bool {
        let calm = Self::translational_ke_per_particle(world) < self.ke_threshold_j;
        let t = world.time_s();
        if !calm {
            self.calm_since = None;
            return false;
        }
        let h = Self::heap_height(world, self.below_z_m);
        match self.calm_since {
            None => {
                self.calm_since = Some(t);
                self.height_at_calm = h;
                false
            }
            Some(t0) => {
                if (h - self.height_at_calm).abs() > self.height_tol_m {
                    self.calm_since = Some(t);
                    self.height_at_calm = h;
                    false
                } else {
                    t - t0 >= hold_s - 1e-12
                }
            }
        }
    }
}

/// Advance in chunks of `check_every_s` until `done(world)` or `max_s` has passed; reports
/// progress mapped into `[p0, p1]` and honours cancellation. Returns whether `done` fired.
pub(crate) fn run_until(
    world: &mut World,
    max_s: f64,
    check_every_s: f64,
    ctx: &RunContext,
    (p0, p1): (f64, f64),
    mut done: impl FnMut(&World) -> bool,
) -> Result<bool, LabError> {
    world.prepare()?;
    let dt = world
        .time_step_s()
        .ok_or_else(|| LabError::Other("the engine chose no time step".into()))?;
    let chunk_steps = ((check_every_s / dt).round() as u64).max(1);
    let total_steps = ((max_s / dt).ceil() as u64).max(1);
    let mut done_steps = 0;
    let mut last_report = Instant::now();
    while done_steps < total_steps {
        if ctx.cancelled() {
            return Err(LabError::Cancelled);
        }
        let k = chunk_steps.min(total_steps - done_steps);
        world
            .run_for(k as f64 * dt, u64::MAX, |_| Control::Continue)?
            .into_result()?;
        done_steps += k;
        if last_report.elapsed().as_secs_f64() > 0.25 {
            ctx.progress(p0 + (p1 - p0) * (done_steps as f64 / total_steps as f64));
            last_report = Instant::now();
        }
        tracing::debug!(
            t_s = world.time_s(),
            ke_translational_per_particle_j = Watch::translational_ke_per_particle(world),
            contacts = world.contact_count(),
            "repose progress"
        );
        if done(world) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The rising pour's release column (radius and height, m), grains per batch at
/// `pour.batch_packing`, and the time between batches: a batch released at rest clears its column
/// and the gap below it by then.
struct PourSchedule {
    radius_m: f64,
    height_m: f64,
    per_batch: usize,
    interval_s: f64,
}

fn pour_schedule(cfg: &ReposeConfig) -> PourSchedule {
    let p = &cfg.pour;
    let d = cfg.mean_diameter_m();
    let r_max = cfg.soil.model_radius_range_m(cfg.scaling_factor)[1];
    let radius_m = 0.5 * p.stream_diameter_mm * 1e-3 - r_max;
    let height_m = p.batch_height_d * d;
    let mean_volume = cfg.soil.mean_particle_mass_kg(cfg.scaling_factor) / cfg.soil.density_kg_m3;
    let per_batch = ((p.batch_packing * std::f64::consts::PI * radius_m * radius_m * height_m
        / mean_volume)
        .floor() as usize)
        .max(1);
    PourSchedule {
        radius_m,
        height_m,
        per_batch,
        interval_s: (2.0 * (height_m + p.drop_height_d * d + d) / 9.81).sqrt(),
    }
}

/// Release the sample in batches above the rising heap top ([`PourSpec`]); returns once the last
/// batch has fallen clear of its release column.
fn pour(
    world: &mut World,
    cfg: &ReposeConfig,
    seed: u64,
    ctx: &RunContext,
) -> Result<(), LabError> {
    let p = &cfg.pour;
    let d = cfg.mean_diameter_m();
    let r_max = cfg.soil.model_radius_range_m(cfg.scaling_factor)[1];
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
        let pos = world.positions();
        let rad = world.radii();
        // Above every grain: after `interval_s` the previous batch, if still falling, is below its
        // own release column, so this is the heap top or at most the last release height.
        let top = pos
            .iter()
            .zip(&rad)
            .map(|(x, r)| x.z + r)
            .fold(0.0, f64::max);
        let bottom = top + p.drop_height_d * d;
        let region = Region::Cylinder {
            center_m: [0.0, 0.0, bottom + r_max],
            radius_m: radius,
            height_m: height,
        };
        let placed = fill(
            &region,
            &cfg.radii(),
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

/// One seed's outcome.
#[derive(Debug, Clone)]
pub struct ReposeRun {
    pub seed: u64,
    pub fit: AngleFit,
    /// The cone verdict (always `formed`: a run without a heap is an error).
    pub heap: HeapVerdict,
    pub particles: usize,
    pub particles_in_heap: usize,
    pub particles_retained: usize,
    pub at_rest: bool,
    pub settle_time_s: f64,
    pub simulated_time_s: f64,
    pub ke_per_particle_j: f64,
    pub ke_threshold_j: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub warnings: Vec<String>,
}

/// Run one seed of the configured protocol.
pub fn run_seed(
    cfg: &ReposeConfig,
    seed: u64,
    threads: usize,
    ctx: &RunContext,
) -> Result<ReposeRun, LabError> {
    let start = Instant::now();
    let mut world = base_world(cfg, threads)?;
    let d = cfg.mean_diameter_m();
    let r_max = cfg.soil.model_radius_range_m(cfg.scaling_factor)[1];
    let mean_mass = cfg.soil.mean_particle_mass_kg(cfg.scaling_factor);
    let g = 9.81;
    let mut warnings = Vec::new();
    let (release_t, below_z) = match cfg.method {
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
            world.add_wall(Wall {
                shape: WallShape::Cylinder {
                    center_m: [0.0, 0.0, z_top],
                    axis: [0.0, 0.0, 1.0],
                    radius_m: r_top,
                    height_m: col_h + 2.0 * d,
                },
                material: FUNNEL_WALL,
                velocity_m_s: Vec3::zeros(),
            })?;
            let region = Region::Cylinder {
                center_m: [0.0, 0.0, z_top + 0.5 * d],
                radius_m: col_r,
                height_m: col_h,
            };
            add_grains(
                &mut world,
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
                let mut watch = Watch {
                    ke_threshold_j: cfg.rest.ke_ratio * mean_mass * g * d,
                    height_tol_m: f64::INFINITY,
                    below_z_m: f64::INFINITY,
                    calm_since: None,
                    height_at_calm: 0.0,
                };
                let hold = cfg.rest.hold_s;
                // A minimum fall time so that the calm check cannot fire before the grains land.
                let fall_s = (2.0 * (col_h + f.height_mm * 1e-3) / g).sqrt();
                run_until(
                    &mut world,
                    f.settle_max_s.max(fall_s),
                    cfg.rest.check_every_s,
                    ctx,
                    (0.0, 0.2),
                    |w| w.time_s() > fall_s && watch.at_rest(w, hold),
                )?;
                world.remove_wall(gate);
            }
            (world.time_s(), z_out)
        }
        Method::Cylinder => {
            let c = &cfg.cylinder;
            let rc = 0.5 * c.diameter_mm * 1e-3;
            let col_h = column_height_m(cfg, cfg.particles, rc - r_max, c.fill_packing);
            let cyl = world.add_wall(Wall {
                shape: WallShape::Cylinder {
                    center_m: [0.0, 0.0, 0.0],
                    axis: [0.0, 0.0, 1.0],
                    radius_m: rc,
                    height_m: col_h + 2.0 * d,
                },
                material: FUNNEL_WALL,
                velocity_m_s: Vec3::zeros(),
            })?;
            let region = Region::Cylinder {
                center_m: [0.0, 0.0, 0.0],
                radius_m: rc - r_max,
                height_m: col_h,
            };
            add_grains(
                &mut world,
                &fill_or_explain(&region, cfg, seed, "cylinder.fill_packing")?,
            )?;
            let mut watch = Watch {
                ke_threshold_j: cfg.rest.ke_ratio * mean_mass * g * d,
                height_tol_m: cfg.rest.height_tolerance_d * d,
                below_z_m: f64::INFINITY,
                calm_since: None,
                height_at_calm: 0.0,
            };
            let hold = cfg.rest.hold_s;
            let fall_s = (2.0 * col_h / g).sqrt();
            run_until(
                &mut world,
                c.settle_max_s.max(fall_s),
                cfg.rest.check_every_s,
                ctx,
                (0.0, 0.2),
                |w| w.time_s() > fall_s && watch.at_rest(w, hold),
            )?;
            let fill_top = Watch::heap_height(&world, f64::INFINITY);
            world.set_wall_velocity(cyl, Vec3::new(0.0, 0.0, c.lift_speed_m_s));
            let lift_s = (fill_top + 2.0 * d) / c.lift_speed_m_s;
            run_until(
                &mut world,
                lift_s,
                cfg.rest.check_every_s,
                ctx,
                (0.2, 0.5),
                |_| false,
            )?;
            world.remove_wall(cyl);
            (world.time_s(), f64::INFINITY)
        }
        Method::Pour => {
            pour(&mut world, cfg, seed, ctx)?;
            (world.time_s(), f64::INFINITY)
        }
    };
    let mut watch = Watch {
        ke_threshold_j: cfg.rest.ke_ratio * mean_mass * g * d,
        height_tol_m: cfg.rest.height_tolerance_d * d,
        below_z_m: below_z,
        calm_since: None,
        height_at_calm: 0.0,
    };
    let hold = cfg.rest.hold_s;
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
        |w| watch.at_rest(w, hold),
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
    let positions = world.positions();
    let radii = world.radii();
    let mut heap_p = Vec::with_capacity(positions.len());
    let mut heap_r = Vec::with_capacity(positions.len());
    for (p, r) in positions.iter().zip(&radii) {
        if p.z + r < below_z && p.z > -r {
            heap_p.push([p.x, p.y, p.z]);
            heap_r.push(*r);
        }
    }
    let retained = positions.len() - heap_p.len();
    if (heap_p.len() as f64) < 0.5 * positions.len() as f64 {
        return Err(LabError::Other(format!(
            "funnel jammed: {retained} of {} grains stayed in the funnel after {:.2} s (cohesion or a narrow outlet); \
             widen funnel.outlet_diameter_mm or use method = \"cylinder\"",
            positions.len(),
            end_t - release_t
        )));
    }
    if retained as f64 > 0.05 * positions.len() as f64 {
        warnings.push(format!(
            "{retained} of {} grains stayed in the funnel (jammed or sticking): the heap is short of sample",
            positions.len()
        ));
    }
    let fit = extract(&heap_p, &heap_r, 0.0, None, &cfg.angle)?;
    let wall_radius_m = match cfg.method {
        Method::Cylinder => Some(0.5 * cfg.cylinder.diameter_mm * 1e-3),
        Method::Funnel | Method::Pour => None,
    };
    let heap = HeapVerdict::judge(&fit, wall_radius_m, &cfg.heap).into_result(seed)?;
    if cfg.method == Method::Funnel && fit.heap_height_m > below_z - 2.0 * d {
        warnings
            .push("the heap reaches the funnel outlet: raise funnel.outlet_height_mm".to_string());
    }
    ctx.progress(1.0);
    Ok(ReposeRun {
        seed,
        particles: positions.len(),
        particles_in_heap: heap_p.len(),
        particles_retained: retained,
        at_rest,
        settle_time_s: end_t - release_t,
        simulated_time_s: end_t,
        ke_per_particle_j: Watch::translational_ke_per_particle(&world),
        ke_threshold_j: watch.ke_threshold_j,
        time_step_s: world.time_step_s().unwrap_or(f64::NAN),
        steps: world.step_count(),
        wall_time_s: start.elapsed().as_secs_f64(),
        fit,
        heap,
        warnings,
    })
}

/// JSON of one run (what `demcal run` prints for `replicates = 1`).
pub fn run_json(cfg: &ReposeConfig, run: &ReposeRun) -> Value {
    json!({
        "experiment": "repose",
        "method": cfg.method,
        "angle_deg": run.fit.angle_deg,
        "angles_deg": run.fit.angles_deg,
        "angle_sd_deg": run.fit.angle_sd_deg,
        "mean_r2": run.fit.mean_r2,
        "geometric_angle_deg": run.fit.geometric_angle_deg,
        "heap": run.heap,
        "heap_height_mm": run.fit.heap_height_m * 1e3,
        "base_radius_mm": run.fit.base_radius_m * 1e3,
        "particles": run.particles,
        "particles_in_heap": run.particles_in_heap,
        "particles_retained": run.particles_retained,
        "at_rest": run.at_rest,
        "settle_time_s": run.settle_time_s,
        "simulated_time_s": run.simulated_time_s,
        "rest": {
            "ke_per_particle_j": run.ke_per_particle_j,
            "ke_threshold_j": run.ke_threshold_j,
            "criterion": "translational KE/N < ke_ratio * m_mean * g * d_mean and heap height steady within height_tolerance_d * d_mean, both for hold_s",
        },
        "time_step_s": run.time_step_s,
        "steps": run.steps,
        "wall_time_s": run.wall_time_s,
        "seed": run.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "covariates": cfg.covariates,
        "settings": cfg,
        "profile": run.fit,
        "warnings": run.warnings,
    })
}

/// Parse and check a spec without running it.
pub fn validate(spec: &Value) -> Result<(), LabError> {
    ReposeConfig::from_spec(spec).map(|_| ())
}

/// Run a repose spec: one seed, or `replicates` seeds in parallel (rayon) with a summary.
pub fn run(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    let cfg = ReposeConfig::from_spec(spec)?;
    run_config(&cfg, ctx)
}

/// Run a checked config (also used by the mixture test, which builds its own world).
pub fn run_config(cfg: &ReposeConfig, ctx: &RunContext) -> Result<Value, LabError> {
    let start = Instant::now();
    if cfg.replicates == 1 {
        let r = run_seed(cfg, cfg.seed, cfg.threads.unwrap_or(ctx.threads), ctx)?;
        return Ok(run_json(cfg, &r));
    }
    let outcomes = run_seeds(cfg.replicates, cfg.seed, ctx, |seed, sub| {
        match run_seed(cfg, seed, cfg.threads.unwrap_or(1), sub) {
            Ok(run) => Ok(Ok(run)),
            Err(LabError::NoHeap { seed, causes }) => Ok(Err((seed, causes))),
            Err(other) => Err(other),
        }
    })?;
    let (runs, failed) = split_failed(outcomes)?;
    Ok(replicates_json(
        cfg,
        &runs,
        &failed,
        start.elapsed().as_secs_f64(),
    ))
}

/// A seed whose heap did not form, with its causes.
pub(crate) type NoHeapSeed = (u64, String);

/// Seeds whose heap did not form are failed measurements: they are listed, never averaged. The
/// replicate set stands only while at least half of its seeds formed a cone.
pub(crate) fn split_failed<T>(
    outcomes: Vec<Result<T, NoHeapSeed>>,
) -> Result<(Vec<T>, Vec<NoHeapSeed>), LabError> {
    let n = outcomes.len();
    let (mut runs, mut failed) = (Vec::new(), Vec::new());
    for o in outcomes {
        match o {
            Ok(r) => runs.push(r),
            Err(f) => failed.push(f),
        }
    }
    if runs.is_empty() || 2 * failed.len() > n {
        let causes: Vec<String> = failed
            .iter()
            .map(|(seed, c)| format!("seed {seed}: {c}"))
            .collect();
        return Err(LabError::NoHeap {
            seed: failed.first().map_or(0, |f| f.0),
            causes: format!(
                "{} of {n} seeds formed no heap ({})",
                failed.len(),
                causes.join("; ")
            ),
        });
    }
    Ok((runs, failed))
}

fn replicates_json(
    cfg: &ReposeConfig,
    runs: &[ReposeRun],
    failed: &[NoHeapSeed],
    wall_time_s: f64,
) -> Value {
    let angles: Vec<f64> = runs.iter().map(|r| r.fit.angle_deg).collect();
    let summary = summarize(&angles);
    let settle = summarize(&runs.iter().map(|r| r.settle_time_s).collect::<Vec<_>>());
    let warnings: Vec<String> =
        runs.iter()
            .flat_map(|r| {
                r.warnings
                    .iter()
                    .map(move |w| format!("seed {}: {w}", r.seed))
            })
            .chain(failed.iter().map(|(seed, c)| {
                format!("seed {seed}: no heap formed ({c}); left out of the summary")
            }))
            .collect();
    json!({
        "experiment": "repose",
        "method": cfg.method,
        "replicates": cfg.replicates,
        "angle_deg": summary.mean,
        "angle_sd_deg": summary.sd,
        "angles_deg": angles,
        "summary": { "angle_deg": summary, "settle_time_s": settle },
        "heaps_not_formed": failed.iter().map(|(seed, c)| json!({"seed": seed, "causes": c})).collect::<Vec<_>>(),
        "particles": runs[0].particles,
        "settle_time_s": settle.mean,
        "at_rest": runs.iter().all(|r| r.at_rest),
        "seed": cfg.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "covariates": cfg.covariates,
        "settings": cfg,
        "profile": runs[0].fit,
        "runs": runs.iter().map(|r| {
            let mut j = run_json(cfg, r);
            if let Some(o) = j.as_object_mut() {
                for k in ["settings", "profile", "input_hash", "engine_version", "experiment", "covariates"] {
                    o.remove(k);
                }
            }
            j
        }).collect::<Vec<_>>(),
        "warnings": warnings,
        "wall_time_s": wall_time_s,
    })
}

/// The pile profile of the (first) run with the fitted lines.
pub fn plot_svg(result: &Value) -> Option<String> {
    let fit: AngleFit = serde_json::from_value(result.get("profile")?.clone()).ok()?;
    Some(profile_chart(&fit).to_svg())
}

impl ReposeConfig {
    /// What this test costs ([`super::budget`]): every replicate's grains (they run side by side)
    /// and the simulated time of one run — settling (at least the fall through the fill
    /// column), the cylinder's lift, and the rest phase up to `rest.max_time_s`.
    pub fn budget(&self) -> super::budget::Budget {
        let implied = self
            .soil
            .particle_count(self.sample_mass_g * 1e-3, self.scaling_factor);
        let particles_field = if self.particles == implied {
            "sample_mass_g"
        } else {
            "particles"
        };
        let r_max = self.soil.model_radius_range_m(self.scaling_factor)[1];
        let d = self.mean_diameter_m();
        let fall = |h: f64| (2.0 * h.max(0.0) / 9.81).sqrt();
        let before_rest = match self.method {
            Method::Funnel => {
                let f = &self.funnel;
                let col_r = 0.5 * f.top_diameter_mm * 1e-3 - r_max;
                let col_h = column_height_m(self, self.particles, col_r, f.fill_packing);
                match f.fill {
                    FunnelFill::SettleThenOpen => {
                        f.settle_max_s.max(fall(col_h + f.height_mm * 1e-3))
                    }
                    FunnelFill::Pour => 0.0,
                }
            }
            Method::Cylinder => {
                let c = &self.cylinder;
                let rc = 0.5 * c.diameter_mm * 1e-3;
                let col_h = column_height_m(self, self.particles, rc - r_max, c.fill_packing);
                c.settle_max_s.max(fall(col_h)) + (col_h + 2.0 * d) / c.lift_speed_m_s
            }
            Method::Pour => {
                let pour = pour_schedule(self);
                self.particles.div_ceil(pour.per_batch) as f64 * pour.interval_s
            }
        };
        super::budget::Budget {
            particles: (self.particles as u64).saturating_mul(self.replicates.max(1) as u64),
            particles_field: particles_field.into(),
            simulated_s: before_rest + self.rest.max_time_s,
            simulated_field: "rest.max_time_s".into(),
            steps: None,
        }
    }
}
