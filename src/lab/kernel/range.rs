//! The allowed range of every quantity a lab spec sets more than once, in one place: a quantity
//! checked here is checked nowhere else in the lab, so two experiments cannot disagree about it.
//!
//! Errors name the field and the range: `soil.surface_energy_j_m2: 120 outside [0, 100] J/m²`.

use std::ops::RangeInclusive;

use crate::lab::LabError;

/// An interval of allowed values. Non-finite values are always outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
    /// Whether `lo` itself is excluded (`(lo, hi]`).
    pub lo_open: bool,
    pub unit: &'static str,
}

impl Range {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64, unit: &'static str) -> Range {
        Range {
            lo,
            hi,
            lo_open: false,
            unit,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64, unit: &'static str) -> Range {
        Range {
            lo,
            hi,
            lo_open: true,
            unit,
        }
    }

    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && (if self.lo_open {
                v > self.lo
            } else {
                v >= self.lo
            })
            && v <= self.hi
    }

    /// `v` if it lies in the range, else an error naming `field` and the range.
    pub fn check(&self, field: &str, v: f64) -> Result<f64, LabError> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(LabError::invalid(field, format!("{v} outside {self}")))
        }
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let open = if self.lo_open { "(" } else { "[" };
        write!(f, "{open}{}, {}]", self.lo, self.hi)?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// An integer in `range`, else an error naming `field`.
pub fn check_count(field: &str, v: usize, range: RangeInclusive<usize>) -> Result<usize, LabError> {
    if range.contains(&v) {
        Ok(v)
    } else {
        Err(LabError::invalid(
            field,
            format!("{v} outside [{}, {}]", range.start(), range.end()),
        ))
    }
}

/// Particle scaling factor h (model size / reference size, docs/physics.md §6). Why [0.1, 100]: the
/// similarity rules hold at any h, so the range only bounds the particle count (h⁻³) and the
/// grain size; whether a model of that h fits its apparatus (a strip at least one sphere wide, a
/// funnel outlet of three grains) is each experiment's own geometry check, with its own message.
/// It was [0.1, 100] for repose and mixture, and [0.25, 8] as `h` for the tensile test, whose
/// lattice limit (5·10⁶ spheres) and width check already refuse the ends that do not fit.
pub const SCALING_FACTOR: Range = Range::closed(0.1, 100.0, "");

/// JKR surface energy γ at the reference size (J/m²), soil–soil, soil–film, film–film and
/// soil–wall alike. The engine only needs γ ≥ 0; 100 J/m² is far above any soil (the paper's are
/// 0.9–2.2), so a larger value is a unit error.
pub const SURFACE_ENERGY_J_M2: Range = Range::closed(0.0, 100.0, "J/m²");

/// Fraction of the Rayleigh time step.
pub const TIME_STEP_FRACTION: Range = Range::closed(1e-4, crate::dem::MAX_TIME_STEP_FRACTION, "");

/// Solid fraction of a random insertion column: random sequential addition cannot go denser.
pub const FILL_PACKING: Range = Range::above(0.01, 0.4, "");

/// Replicates of one spec (seeds `seed, seed + 1, …`).
pub const REPLICATES: RangeInclusive<usize> = 1..=1000;

/// Engine threads inside one simulation.
pub const THREADS: RangeInclusive<usize> = 1..=256;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_name_field_and_bounds() {
        assert_eq!(SURFACE_ENERGY_J_M2.check("g", 0.0).unwrap(), 0.0);
        let e = SURFACE_ENERGY_J_M2.check("soil.g", 120.0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid input: soil.g: 120 outside [0, 100] J/m²"
        );
        assert!(!FILL_PACKING.contains(0.01) && FILL_PACKING.contains(0.4));
        assert!(!SCALING_FACTOR.contains(f64::NAN));
        assert!(check_count("replicates", 0, REPLICATES).is_err());
    }
}
