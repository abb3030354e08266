//! The tensile test's spec: the raw, serde-derived [`TensileSpec`] (every field and its default)
//! and the checked [`TensileConfig`] every later step takes. The spec is read once
//! ([`TensileConfig::from_spec`]); ranges are checked there and nowhere else.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::dem::bond::{self, BondParams};
use crate::dem::{Interaction, Material, RollingModel};
use crate::lab::LabError;
use crate::lab::budget::Budget;
use crate::lab::film::{Lattice, SheetSpec};
use crate::lab::kernel::range::{self, Range};
use crate::lab::kernel::replicates::ReplicatePlan;
use crate::lab::kernel::runner::engine_err;
use crate::lab::kernel::scaling::ParticleScaling;
use crate::lab::kernel::spec::{SCALING_FACTOR_ALIAS, parse_over, reads_spec, refuse_set};
use crate::provenance;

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

/// The paper's film material (Table 1).
pub fn paper_film_material() -> Material {
    Material {
        density_kg_m3: 910.0,
        shear_modulus_pa: 8.3e8,
        poisson: 0.42,
    }
}

/// The paper's film–film interaction (Table 1; "kinetic friction" read as EDEM rolling friction,
/// docs/physics.md §0.1, with EDEM's default Type A model).
pub fn paper_film_interaction() -> Interaction {
    Interaction {
        restitution: 0.86,
        static_friction: 0.65,
        rolling_friction: 0.43,
        rolling_model: RollingModel::Cdt,
        ..Interaction::default()
    }
}

/// What happens after the jaws disconnect (see [`TensileSpec::post_fracture`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PostFracture {
    #[default]
    Settle,
    Raw,
}

/// The tensile spec as written: every field with its default (`deny_unknown_fields`, so a typo
/// is an error naming it). Laid over [`TensileSpec::default`] by the one merge rule of
/// [`crate::lab::kernel::spec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensileSpec {
    /// `"tensile"` (the dispatch reads it).
    pub experiment: Option<String>,
    pub seed: u64,
    pub replicates: usize,
    /// Particle scaling factor h (docs/physics.md §6); the old name `h` is accepted.
    #[serde(alias = "h")]
    pub scaling_factor: f64,
    /// Physical jaw speed (mm/s).
    pub speed_mm_s: f64,
    /// Simulated speed / physical speed.
    pub speedup: f64,
    pub direction: PullDirection,
    /// Clamped length at each end (mm).
    pub clamp_length_mm: f64,
    /// Jaw travel between curve samples (mm).
    pub sample_mm: f64,
    /// Stop without fracture after this travel (mm).
    pub max_displacement_mm: f64,
    /// Travel recorded after fracture (mm).
    pub post_break_mm: f64,
    /// What the load cell reads after full fracture ([`super::settle`]): `"settle"` (default) holds
    /// the jaws at the fracture sample and lets the damped fragments come to rest before the
    /// pull resumes, as the real test's fragments do within micrometres of travel; `"raw"` keeps
    /// pulling the undamped fragments at the sped-up speed (their snap-back rings in the force).
    pub post_fracture: PostFracture,
    /// Length of the settling hold in damping time constants τ = 1/(π √(K/m)) ([`super::settle`]).
    pub settle_time_constants: f64,
    /// Largest kinetic/strain energy ratio accepted as quasi-static.
    pub quasi_static_limit: f64,
    pub time_step_fraction: f64,
    /// Gravity along −pull (m/s²).
    pub gravity_m_s2: f64,
    pub affine_start: bool,
    pub threads: Option<usize>,
    /// Verlet skin (m).
    pub skin_m: Option<f64>,
    pub sheet: StripSpec,
    pub material: Material,
    pub interaction: Interaction,
    /// Bond parameters at the reference resolution h = 1.
    pub bond: BondParams,
    /// A free label, ignored by the test.
    pub label: Option<Value>,
}

impl Default for TensileSpec {
    fn default() -> Self {
        TensileSpec {
            experiment: None,
            seed: 0,
            replicates: 1,
            scaling_factor: 2.0,
            speed_mm_s: 5.0,
            speedup: 200.0,
            direction: PullDirection::Machine,
            clamp_length_mm: 5.0,
            sample_mm: 0.02,
            max_displacement_mm: 100.0,
            post_break_mm: 2.0,
            post_fracture: PostFracture::Settle,
            settle_time_constants: 10.0,
            quasi_static_limit: 0.01,
            time_step_fraction: 0.2,
            gravity_m_s2: 0.0,
            affine_start: true,
            threads: None,
            skin_m: None,
            sheet: StripSpec::default(),
            material: paper_film_material(),
            interaction: paper_film_interaction(),
            bond: crate::lab::film::paper_bond(),
            label: None,
        }
    }
}

/// The bond fields the test sets itself (a value in the spec would be overwritten).
const SET_BY_THE_TEST: [(&str, &str); 3] = [
    (
        "/bond/strength_seed",
        "each replicate draws its bond strengths from its own seed",
    ),
    (
        "/bond/machine_direction",
        "`direction` chooses it: x for machine, y for transverse",
    ),
    ("/bond/film_normal", "the strip lies in the x-y plane: z"),
];

/// The checked tensile test: the spec with every range checked ([`TensileConfig::from_spec`];
/// read its fields through `Deref`), the replicate plan and the scaling.
#[derive(Debug, Clone, PartialEq)]
pub struct TensileConfig {
    spec: TensileSpec,
    /// `seed`, `replicates` and `threads`.
    pub plan: ReplicatePlan,
    pub scaling: ParticleScaling,
    /// The name the spec gave the scaling factor (`scaling_factor`, or the old `h`), for errors.
    pub scaling_field: &'static str,
    pub input_hash: String,
}

reads_spec!(TensileConfig => TensileSpec);

impl TensileConfig {
    /// Read and check a tensile spec (nothing is built). Errors name the dotted field.
    pub fn from_spec(spec: &Value) -> Result<Self, LabError> {
        let aliases = [SCALING_FACTOR_ALIAS];
        let parsed = parse_over(spec, &TensileSpec::default(), &aliases)?;
        let scaling_field = parsed.name_of(&aliases, "scaling_factor");
        refuse_set(spec, &SET_BY_THE_TEST)?;
        let s = parsed.value;
        let plan = ReplicatePlan::checked(s.seed, s.replicates, s.threads)?;
        let scaling = ParticleScaling::new(s.scaling_factor, scaling_field)?;
        if let Some(skin) = s.skin_m {
            Range::closed(1e-9, 1.0, "m").check("skin_m", skin)?;
        }
        for (field, v, range) in [
            ("speed_mm_s", s.speed_mm_s, Range::closed(1e-3, 1e5, "mm/s")),
            ("speedup", s.speedup, Range::closed(1.0, 1e6, "")),
            (
                "clamp_length_mm",
                s.clamp_length_mm,
                Range::closed(0.0, 1e4, "mm"),
            ),
            ("sample_mm", s.sample_mm, Range::closed(1e-4, 10.0, "mm")),
            (
                "max_displacement_mm",
                s.max_displacement_mm,
                Range::closed(0.01, 1e4, "mm"),
            ),
            (
                "post_break_mm",
                s.post_break_mm,
                Range::closed(0.0, 1e3, "mm"),
            ),
            (
                "settle_time_constants",
                s.settle_time_constants,
                Range::closed(0.0, 1e3, ""),
            ),
            (
                "quasi_static_limit",
                s.quasi_static_limit,
                Range::closed(0.0, 1e6, ""),
            ),
            (
                "time_step_fraction",
                s.time_step_fraction,
                range::TIME_STEP_FRACTION,
            ),
            (
                "gravity_m_s2",
                s.gravity_m_s2,
                Range::closed(0.0, 1e3, "m/s²"),
            ),
        ] {
            range.check(field, v)?;
        }
        s.material.validate("material").map_err(engine_err)?;
        if s.interaction.bond.is_some() {
            return Err(LabError::invalid(
                "interaction.bond",
                "give the bond parameters in the top-level [bond] table",
            ));
        }
        s.interaction.validate("interaction").map_err(engine_err)?;
        bond::validate(&s.bond, "bond").map_err(engine_err)?;
        let cfg = TensileConfig {
            spec: s,
            plan,
            scaling,
            scaling_field,
            input_hash: provenance::input_hash(spec),
        };
        cfg.sheet.validate()?;
        let model = cfg.sheet_spec(cfg.plan.seed);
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

    /// The model sheet: strip geometry with particles `h` times larger.
    pub fn sheet_spec(&self, seed: u64) -> SheetSpec {
        let s = &self.sheet;
        SheetSpec {
            length_m: s.length_mm * 1e-3,
            width_m: s.width_mm * 1e-3,
            thickness_m: s.thickness_mm * 1e-3,
            radius_m: self.scaling.length(s.radius_mm * 1e-3),
            lattice: s.lattice,
            gap_fraction: s.gap_fraction,
            jitter_fraction: s.jitter_fraction,
            seed,
        }
    }

    /// Lattice columns clamped at each end: as many whole spacings as fit in the clamp length.
    pub fn clamp_columns(&self, sheet: &SheetSpec) -> usize {
        (self.clamp_length_mm * 1e-3 / sheet.spacing_m() + 1e-9).floor() as usize
    }

    pub fn simulated_speed_m_s(&self) -> f64 {
        self.speed_mm_s * self.speedup * 1e-3
    }

    /// What this test costs ([`crate::lab::budget`]): the strip's lattice (all replicates, which
    /// run side by side) and the simulated time to pull the jaw `max_displacement_mm` at the
    /// simulated speed — the run stops earlier at fracture plus `post_break_mm`, never later.
    pub fn budget(&self) -> Budget {
        let per_strip = self
            .sheet_spec(self.plan.seed)
            .counts()
            .iter()
            .fold(1u64, |n, &k| n.saturating_mul(k as u64));
        Budget {
            particles: per_strip.saturating_mul(self.plan.replicates.max(1) as u64),
            particles_field: self.scaling_field.into(),
            simulated_s: self.max_displacement_mm * 1e-3 / self.simulated_speed_m_s(),
            simulated_field: "max_displacement_mm".into(),
            steps: None,
        }
    }
}

/// Parse and check a tensile spec (nothing runs); [`TensileConfig::from_spec`].
pub fn parse_spec(spec: &Value) -> Result<TensileConfig, LabError> {
    TensileConfig::from_spec(spec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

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
        let e = parse_spec(&json!({"experiment": "tensile", "h": 0.01})).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "h"),
            "{e}"
        );
        let e =
            parse_spec(&json!({"experiment": "tensile", "scaling_factor": 1000.0})).unwrap_err();
        assert!(
            matches!(&e, LabError::Invalid { field, .. } if field == "scaling_factor"),
            "{e}"
        );
        let a = parse_spec(&json!({"experiment": "tensile", "h": 4.0})).unwrap();
        let b = parse_spec(&json!({"experiment": "tensile", "scaling_factor": 4.0})).unwrap();
        assert_eq!(a.scaling_factor, b.scaling_factor);
        for field in ["strength_seed", "machine_direction", "film_normal"] {
            let v = if field == "strength_seed" {
                json!(3)
            } else {
                json!([0.0, 1.0, 0.0])
            };
            let e = parse_spec(&json!({"experiment": "tensile", "bond": {field: v}})).unwrap_err();
            assert!(e.to_string().contains(&format!("bond.{field}")), "{e}");
        }
    }
}
