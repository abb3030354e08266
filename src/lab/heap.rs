//! Did a cone form? The verdict a repose measurement needs before its angle means anything
//! (docs/physics.md §7.1; docs/repose.md "Heaps that did not form").
//!
//! Why: a cohesive sample in a lifted cylinder can stay a standing plug about as wide as the
//! cylinder. The sector fits of [`super::angle::extract`] then run across its flat top and report
//! 10–25° for a body whose flanks stand at 50°+. Such a number is not an angle of repose, and a
//! campaign, a fit or a gap analysis that took it as one would calibrate against an artefact.
//!
//! The criteria were read off measured plugs and cones (docs/repose.md, "Heaps that did not
//! form"): plugs had mean R² 0.18–0.47, sector angle 25–46° below the geometric angle
//! atan(H/r_base), sector spread 8–12° and their edge at the cylinder wall; cones (cohesionless
//! to γ = 3 J/m²) had R² ≥ 0.70, sector angle at most 6.8° below the geometric one and spread
//! 1–12°. So R², the flat top and the wall separate them; the spread alone does not, and its
//! limit only catches a heap with no common slope at all.
//!
//! Invariant: the verdict is a pure function of the fit, the container and the criteria, and
//! every threshold it used is echoed in it.

use serde::{Deserialize, Serialize};

use super::LabError;
use super::angle::AngleFit;

/// Thresholds of the verdict (stored with every result; `[heap]` in a spec).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeapCriteria {
    /// Smallest mean R² of the sector line fits of a cone.
    pub min_mean_r2: f64,
    /// Largest standard deviation of the sector angles of a cone (°).
    pub max_sector_sd_deg: f64,
    /// Largest amount by which the sector angle may fall below the geometric angle
    /// atan(H/r_base) (°): more means the fits ran over the flat top of a standing body.
    pub max_flat_top_deg: f64,
    /// The heap edge must lie this many mean diameters outside the container wall (lifted
    /// cylinder): a body that never spread beyond its container did not slump.
    pub wall_margin_d: f64,
}

impl Default for HeapCriteria {
    fn default() -> Self {
        HeapCriteria {
            min_mean_r2: 0.6,
            max_sector_sd_deg: 15.0,
            max_flat_top_deg: 10.0,
            wall_margin_d: 1.0,
        }
    }
}

impl HeapCriteria {
    pub fn validate(&self, prefix: &str) -> Result<(), LabError> {
        for (name, v, lo, hi) in [
            ("min_mean_r2", self.min_mean_r2, 0.0, 1.0),
            ("max_sector_sd_deg", self.max_sector_sd_deg, 0.0, 90.0),
            ("max_flat_top_deg", self.max_flat_top_deg, 0.0, 90.0),
            ("wall_margin_d", self.wall_margin_d, 0.0, 100.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(LabError::invalid(
                    format!("{prefix}.{name}"),
                    format!("{v} outside [{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }
}

/// One reason a heap is not a cone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cause", rename_all = "snake_case")]
pub enum HeapDefect {
    /// The heap edge stayed at the container wall.
    EdgeAtWall {
        base_radius_m: f64,
        wall_radius_m: f64,
        margin_m: f64,
    },
    /// A standing column: the sector fits ran over its flat top.
    StandingColumn {
        angle_deg: f64,
        geometric_angle_deg: f64,
        limit_deg: f64,
    },
    PoorSectorFits {
        mean_r2: f64,
        limit: f64,
    },
    LargeSectorSpread {
        angle_sd_deg: f64,
        limit_deg: f64,
    },
}

impl std::fmt::Display for HeapDefect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HeapDefect::EdgeAtWall {
                base_radius_m,
                wall_radius_m,
                margin_m,
            } => write!(
                f,
                "edge at the container wall (base radius {:.1} mm, wall {:.1} mm, a cone reaches past {:.1} mm)",
                base_radius_m * 1e3,
                wall_radius_m * 1e3,
                (wall_radius_m + margin_m) * 1e3
            ),
            HeapDefect::StandingColumn {
                angle_deg,
                geometric_angle_deg,
                limit_deg,
            } => write!(
                f,
                "standing column (sector angle {angle_deg:.1}° is {:.1}° below atan(H/r_base) = {geometric_angle_deg:.1}°, at most {limit_deg}° allowed)",
                geometric_angle_deg - angle_deg
            ),
            HeapDefect::PoorSectorFits { mean_r2, limit } => {
                write!(f, "poor sector fits (mean R² {mean_r2:.2} < {limit})")
            }
            HeapDefect::LargeSectorSpread {
                angle_sd_deg,
                limit_deg,
            } => write!(
                f,
                "large sector spread (sd {angle_sd_deg:.1}° > {limit_deg}°)"
            ),
        }
    }
}

/// Whether a cone formed, and if not, every reason why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeapVerdict {
    pub formed: bool,
    pub defects: Vec<HeapDefect>,
    pub criteria: HeapCriteria,
}

impl HeapVerdict {
    /// Judge `fit`; `wall_radius_m` is the radius of a container the heap was released from
    /// (lifted cylinder), `None` when there is none around the heap (funnel).
    pub fn judge(fit: &AngleFit, wall_radius_m: Option<f64>, criteria: &HeapCriteria) -> Self {
        let mut defects = Vec::new();
        if let Some(wall) = wall_radius_m {
            let margin = criteria.wall_margin_d * fit.mean_diameter_m;
            if fit.base_radius_m <= wall + margin {
                defects.push(HeapDefect::EdgeAtWall {
                    base_radius_m: fit.base_radius_m,
                    wall_radius_m: wall,
                    margin_m: margin,
                });
            }
        }
        if fit.geometric_angle_deg - fit.angle_deg > criteria.max_flat_top_deg {
            defects.push(HeapDefect::StandingColumn {
                angle_deg: fit.angle_deg,
                geometric_angle_deg: fit.geometric_angle_deg,
                limit_deg: criteria.max_flat_top_deg,
            });
        }
        if fit.mean_r2 < criteria.min_mean_r2 {
            defects.push(HeapDefect::PoorSectorFits {
                mean_r2: fit.mean_r2,
                limit: criteria.min_mean_r2,
            });
        }
        if fit.angle_sd_deg > criteria.max_sector_sd_deg {
            defects.push(HeapDefect::LargeSectorSpread {
                angle_sd_deg: fit.angle_sd_deg,
                limit_deg: criteria.max_sector_sd_deg,
            });
        }
        HeapVerdict {
            formed: defects.is_empty(),
            defects,
            criteria: criteria.clone(),
        }
    }

    /// The failure of a measurement whose heap did not form, naming every cause; `Ok` for a cone.
    pub fn into_result(self, seed: u64) -> Result<HeapVerdict, LabError> {
        if self.formed {
            return Ok(self);
        }
        let causes: Vec<String> = self.defects.iter().map(ToString::to_string).collect();
        Err(LabError::NoHeap {
            seed,
            causes: causes.join("; "),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lab::angle::AngleSettings;

    fn fit(angle: f64, geometric: f64, sd: f64, r2: f64, base_mm: f64) -> AngleFit {
        AngleFit {
            angle_deg: angle,
            angles_deg: vec![angle; 8],
            angle_sd_deg: sd,
            mean_r2: r2,
            geometric_angle_deg: geometric,
            heap_height_m: 0.03,
            base_radius_m: base_mm * 1e-3,
            axis_m: [0.0, 0.0],
            mean_diameter_m: 5e-3,
            apex_radius_m: 0.0,
            toe_height_m: 0.0,
            sectors: vec![],
            settings: AngleSettings::default(),
        }
    }

    /// The measured plug of docs/repose.md (tiny cylinder, γ 0.855, seed 1) fails on the wall,
    /// the flat top and the fits; the measured cone (γ 0, seed 1) passes.
    #[test]
    fn a_measured_plug_fails_on_every_count_and_a_measured_cone_passes() {
        let c = HeapCriteria::default();
        let plug = HeapVerdict::judge(&fit(11.1, 51.8, 12.0, 0.37, 25.0), Some(0.025), &c);
        assert!(!plug.formed);
        assert_eq!(plug.defects.len(), 3, "{:?}", plug.defects);
        let cone = HeapVerdict::judge(&fit(25.9, 29.2, 4.0, 0.87, 37.0), Some(0.025), &c);
        assert!(cone.formed, "{:?}", cone.defects);
        let err = plug.into_result(7).unwrap_err().to_string();
        assert!(
            err.contains("seed 7") && err.contains("edge at the container wall"),
            "{err}"
        );
    }

    /// Each criterion fires on its own, just past its threshold, and not just before it.
    #[test]
    fn each_criterion_fires_just_past_its_threshold() {
        let c = HeapCriteria::default();
        let ok = |f: AngleFit, wall| HeapVerdict::judge(&f, wall, &c).formed;
        assert!(ok(fit(30.0, 39.9, 1.0, 0.9, 30.1), Some(0.025)));
        assert!(!ok(fit(30.0, 40.1, 1.0, 0.9, 40.0), None));
        assert!(!ok(fit(30.0, 30.0, 1.0, 0.59, 40.0), None));
        assert!(ok(fit(30.0, 30.0, 1.0, 0.61, 40.0), None));
        assert!(!ok(fit(30.0, 30.0, 15.1, 0.9, 40.0), None));
        assert!(ok(fit(30.0, 30.0, 14.9, 0.9, 40.0), None));
        assert!(!ok(fit(30.0, 30.0, 1.0, 0.9, 29.9), Some(0.025)));
        assert!(ok(fit(30.0, 30.0, 1.0, 0.9, 29.9), None));
    }

    #[test]
    fn criteria_out_of_range_name_the_field() {
        let c = HeapCriteria {
            min_mean_r2: 1.5,
            ..Default::default()
        };
        match c.validate("heap") {
            Err(LabError::Invalid { field, .. }) => assert_eq!(field, "heap.min_mean_r2"),
            other => panic!("{other:?}"),
        }
    }
}
