//! Coding of factors: `coded = (actual − centre) / half_range`, so the design region is the cube
//! `[−1, 1]ᵏ` (docs/physics.md App. A).
//!
//! Invariant: `half_range > 0` and both numbers are finite, so coding is a bijection; a round trip
//! `actual(code(x))` returns `x` up to one rounding.

use serde::{Deserialize, Serialize};

use super::error::{DoeError, invalid};

/// One factor's name and coding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Factor {
    pub name: String,
    pub centre: f64,
    pub half_range: f64,
}

impl Factor {
    /// A factor from its low and high actual levels (coded −1 and +1).
    pub fn new(name: &str, low: f64, high: f64) -> Result<Factor, DoeError> {
        let field = format!("factors.{name}");
        if !(low.is_finite() && high.is_finite()) {
            return Err(invalid(
                field,
                format!("levels must be finite, got {low} and {high}"),
            ));
        }
        if high <= low {
            return Err(invalid(
                field,
                format!("high level {high} must exceed low level {low}"),
            ));
        }
        Ok(Factor {
            name: name.to_string(),
            centre: (low + high) / 2.0,
            half_range: (high - low) / 2.0,
        })
    }
    /// A factor coded from the smallest and largest of its observed levels (as Design-Expert does).
    pub fn from_levels(name: &str, levels: &[f64]) -> Result<Factor, DoeError> {
        let lo = levels.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = levels.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
            return Err(invalid(
                format!("factors.{name}"),
                format!("needs at least two distinct finite levels, got min {lo} and max {hi}"),
            ));
        }
        Factor::new(name, lo, hi)
    }
    /// A coded factor `X_i` with centre 0 and half range 1 (for designs built before units are known).
    pub fn unit(name: &str) -> Factor {
        Factor {
            name: name.to_string(),
            centre: 0.0,
            half_range: 1.0,
        }
    }
    pub fn low(&self) -> f64 {
        self.centre - self.half_range
    }
    pub fn high(&self) -> f64 {
        self.centre + self.half_range
    }
    pub fn code(&self, actual: f64) -> f64 {
        (actual - self.centre) / self.half_range
    }
    pub fn actual(&self, coded: f64) -> f64 {
        self.centre + coded * self.half_range
    }
}

/// Code a point (one value per factor).
pub fn code_point(factors: &[Factor], actual: &[f64]) -> Vec<f64> {
    factors
        .iter()
        .zip(actual)
        .map(|(f, x)| f.code(*x))
        .collect()
}

/// Decode a point.
pub fn actual_point(factors: &[Factor], coded: &[f64]) -> Vec<f64> {
    factors
        .iter()
        .zip(coded)
        .map(|(f, x)| f.actual(*x))
        .collect()
}
