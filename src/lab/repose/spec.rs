//! The repose test's spec: the raw, serde-derived [`ReposeSpec`] (every field and its default)
//! and the checked [`ReposeConfig`] every later step takes. The spec is read once
//! ([`ReposeConfig::from_spec`]); ranges are checked there and nowhere else.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};

use crate::lab::LabError;
use crate::lab::angle::AngleSettings;
use crate::lab::budget::Budget;
use crate::lab::heap::HeapCriteria;
use crate::lab::kernel::range::{self, Range, check_count};
use crate::lab::kernel::replicates::ReplicatePlan;
use crate::lab::kernel::rest::RestSpec;
use crate::lab::kernel::scaling::ParticleScaling;
use crate::lab::kernel::spec::{SCALING_FACTOR_ALIAS, parse_over, reads_spec};
use crate::lab::kernel::walls::WallsSpec;
use crate::lab::soil::{SoilLayer, SoilSpec};
use crate::provenance;

use super::build::{column_height_m, pour_schedule};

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
    /// Lift speed (m/s; docs/physics.md §7.1: 0.01–0.05, faster lifts give lower angles).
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

/// The repose spec as written: every field with its default (`deny_unknown_fields`, so a typo is
/// an error naming it). Laid over [`ReposeSpec::default`] by the one merge rule of
/// [`crate::lab::kernel::spec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReposeSpec {
    /// `"repose"` (the dispatch reads it).
    pub experiment: Option<String>,
    pub seed: u64,
    pub replicates: usize,
    pub method: Method,
    /// Soil layer covariate: the paper layer the soil starts from unless `soil.layer` names one.
    pub layer: Option<String>,
    /// Moisture covariate (for the soil's moisture law, recorded with the result).
    pub moisture: Option<f64>,
    /// Free covariates carried through to the result.
    #[serde(rename = "covariates")]
    pub free_covariates: Map<String, Value>,
    /// The soil: a paper layer to start from and overrides.
    #[serde(rename = "soil")]
    pub soil_spec: SoilSpec,
    /// Particle scaling factor h (docs/physics.md §6; old name `h`).
    #[serde(alias = "h")]
    pub scaling_factor: f64,
    pub sample_mass_g: f64,
    /// Grain count; default: the count that carries `sample_mass_g` at h.
    #[serde(rename = "particles")]
    pub particles_given: Option<usize>,
    pub funnel: FunnelSpec,
    pub cylinder: CylinderSpec,
    pub pour: PourSpec,
    pub walls: WallsSpec,
    pub rest: RestSpec,
    pub angle: AngleSettings,
    pub heap: HeapCriteria,
    pub time_step_fraction: f64,
    pub threads: Option<usize>,
}

impl Default for ReposeSpec {
    fn default() -> Self {
        ReposeSpec {
            experiment: None,
            seed: 0,
            replicates: 1,
            method: Method::Pour,
            layer: None,
            moisture: None,
            free_covariates: Map::new(),
            soil_spec: SoilSpec::default(),
            scaling_factor: 2.0,
            sample_mass_g: 1000.0,
            particles_given: None,
            funnel: FunnelSpec::default(),
            cylinder: CylinderSpec::default(),
            pour: PourSpec::default(),
            walls: WallsSpec::default(),
            rest: RestSpec::default(),
            angle: AngleSettings::default(),
            heap: HeapCriteria::default(),
            time_step_fraction: 0.2,
            threads: None,
        }
    }
}

/// Sample mass of a repose test (g).
const SAMPLE_MASS_G: Range = Range::closed(1e-3, 1e6, "g");
/// Explicit grain counts of a repose test.
const PARTICLES: std::ops::RangeInclusive<usize> = 1..=2_000_000;

/// A checked repose spec: the spec with every range checked (read its fields through `Deref`)
/// and what the parse resolved. Serialized as the result's `settings`.
#[derive(Debug, Clone)]
pub struct ReposeConfig {
    spec: ReposeSpec,
    /// `seed`, `replicates` and `threads`.
    pub plan: ReplicatePlan,
    /// The soil layer resolved from `layer`, `soil` and `moisture`.
    pub soil: SoilLayer,
    pub scaling: ParticleScaling,
    /// The grain count (given, or the one that carries `sample_mass_g`).
    pub particles: usize,
    /// Covariates carried through to the result (`layer`, `moisture`, anything under `covariates`).
    pub covariates: Value,
    pub input_hash: String,
}

reads_spec!(ReposeConfig => ReposeSpec, settings = resolved);

impl ReposeConfig {
    /// What the parse resolved, recorded in the settings in place of what the spec gave.
    fn resolved(&self) -> Vec<(&'static str, Value)> {
        vec![
            ("soil", json!(self.soil)),
            ("particles", json!(self.particles)),
            ("covariates", self.covariates.clone()),
        ]
    }
}

/// The checked `layer` and `moisture` covariates, merged into the free `covariates` table.
pub(crate) fn covariates(
    layer: &Option<String>,
    moisture: Option<f64>,
    free: &Map<String, Value>,
) -> Result<Value, LabError> {
    if let Some(m) = moisture
        && !m.is_finite()
    {
        return Err(LabError::invalid("moisture", "must be a finite number"));
    }
    let mut cov = free.clone();
    if let Some(l) = layer {
        cov.insert("layer".into(), json!(l));
    }
    if let Some(m) = moisture {
        cov.insert("moisture".into(), json!(m));
    }
    Ok(Value::Object(cov))
}

/// The walls, the angle extraction and the cone criteria of a heap test (repose, mixture).
pub(crate) fn check_heap_measurement(
    walls: &WallsSpec,
    angle: &AngleSettings,
    heap: &HeapCriteria,
) -> Result<(), LabError> {
    walls.validate()?;
    angle.validate("angle")?;
    heap.validate("heap")
}

/// The stream and batch geometry of a rising pour (repose, mixture) for grains of largest
/// diameter `d_max_m` (the batch packing is checked with the other fill packings).
pub(crate) fn check_pour(p: &PourSpec, d_max_m: f64) -> Result<(), LabError> {
    Range::closed(0.0, 100.0, "").check("pour.drop_height_d", p.drop_height_d)?;
    Range::closed(1.0, 100.0, "").check("pour.batch_height_d", p.batch_height_d)?;
    if !(p.stream_diameter_mm.is_finite()
        && p.stream_diameter_mm * 1e-3 >= 2.0 * d_max_m
        && p.stream_diameter_mm <= 1e4)
    {
        return Err(LabError::invalid(
            "pour.stream_diameter_mm",
            format!(
                "{} outside [{:.2}, 10000] mm (at least 2 particle diameters)",
                p.stream_diameter_mm,
                2e3 * d_max_m
            ),
        ));
    }
    Ok(())
}

impl ReposeConfig {
    /// Read and check a repose spec (nothing is built). Errors name the dotted field.
    pub fn from_spec(spec: &Value) -> Result<Self, LabError> {
        let aliases = [SCALING_FACTOR_ALIAS];
        let parsed = parse_over(spec, &ReposeSpec::default(), &aliases)?;
        let h_field = parsed.name_of(&aliases, "scaling_factor");
        let s = parsed.value;
        let plan = ReplicatePlan::checked(s.seed, s.replicates, s.threads)?;
        let covariates = covariates(&s.layer, s.moisture, &s.free_covariates)?;
        let soil = s
            .soil_spec
            .resolve(s.layer.as_deref(), s.moisture, "soil")?;
        let scaling = ParticleScaling::new(s.scaling_factor, h_field)?;
        SAMPLE_MASS_G.check("sample_mass_g", s.sample_mass_g)?;
        let particles = match s.particles_given {
            Some(n) => check_count("particles", n, PARTICLES)?,
            None => soil.particle_count(s.sample_mass_g * 1e-3, &scaling),
        };
        check_heap_measurement(&s.walls, &s.angle, &s.heap)?;
        range::TIME_STEP_FRACTION.check("time_step_fraction", s.time_step_fraction)?;
        let cfg = ReposeConfig {
            spec: s,
            plan,
            soil,
            scaling,
            particles,
            covariates,
            input_hash: provenance::input_hash(spec),
        };
        cfg.check_geometry()?;
        Ok(cfg)
    }

    /// Mean model particle diameter (m).
    pub fn mean_diameter_m(&self) -> f64 {
        self.soil.model_diameter_m(&self.scaling)
    }

    /// Model radius range of the grains (m).
    pub fn radius_range_m(&self) -> [f64; 2] {
        self.soil.model_radius_range_m(&self.scaling)
    }

    fn check_geometry(&self) -> Result<(), LabError> {
        let d_max = 2.0 * self.radius_range_m()[1];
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
                    self.scaling.h()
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
        check_pour(p, d_max)?;
        for (field, v) in [
            ("funnel.fill_packing", f.fill_packing),
            ("cylinder.fill_packing", c.fill_packing),
            ("pour.batch_packing", p.batch_packing),
        ] {
            range::FILL_PACKING.check(field, v)?;
        }
        for (field, v) in [
            ("funnel.settle_max_s", f.settle_max_s),
            ("cylinder.settle_max_s", c.settle_max_s),
        ] {
            Range::closed(0.0, 100.0, "s").check(field, v)?;
        }
        self.rest.validate()
    }

    /// What this test costs ([`crate::lab::budget`]): every replicate's grains (they run side by
    /// side) and the simulated time of one run — settling (at least the fall through the fill
    /// column), the cylinder's lift, and the rest phase up to `rest.max_time_s`.
    pub fn budget(&self) -> Budget {
        let implied = self
            .soil
            .particle_count(self.sample_mass_g * 1e-3, &self.scaling);
        let particles_field = if self.particles == implied {
            "sample_mass_g"
        } else {
            "particles"
        };
        let r_max = self.radius_range_m()[1];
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
        Budget {
            particles: (self.particles as u64).saturating_mul(self.plan.replicates.max(1) as u64),
            particles_field: particles_field.into(),
            simulated_s: before_rest + self.rest.max_time_s,
            simulated_field: "rest.max_time_s".into(),
            steps: None,
        }
    }
}
