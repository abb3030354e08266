//! What one experiment will cost, stated by the experiment itself from its parsed config before
//! anything is built: the particles it holds in memory at once and the simulated time (and, where
//! the spec fixes the time step, the steps) of one run.
//!
//! Why this exists: the server must refuse a job that would exhaust memory or run for days
//! *before* it builds anything, since building is where the memory goes (a generator of 2^40
//! spheres allocates 8 TiB, and an allocation failure aborts the process — no `catch_unwind`
//! can stop that). Guessing the size from key names missed whole kinds (`mixture_repose`), so
//! each experiment computes its own [`Budget`] from the same parse that validates it.
//!
//! Every count here is computed with saturating arithmetic: a budget can only come out too large
//! (and be refused), never wrap around to something small.

use serde::Serialize;
use serde_json::Value;

use super::LabError;
use super::spec::Experiment;

/// The size of one job, as its experiment states it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Budget {
    /// Particles in memory at once: the particles of one run times the replicates that run side
    /// by side (saturating at `u64::MAX`).
    pub particles: u64,
    /// The field (dotted path inside the spec) that sets `particles`, named in the 422.
    pub particles_field: String,
    /// Upper estimate of one run's simulated time (s): the sum of its phases' stated maxima.
    pub simulated_s: f64,
    /// The field that sets `simulated_s`.
    pub simulated_field: String,
    /// Time steps of one run, where the spec fixes the step (`time_step_s`); `None` where the
    /// step follows from the particles' Rayleigh time (bounded through `simulated_s`).
    pub steps: Option<u64>,
}

impl Budget {
    /// A job that simulates nothing (kinds outside the lab, test kinds).
    pub fn none() -> Budget {
        Budget {
            particles: 0,
            particles_field: String::new(),
            simulated_s: 0.0,
            simulated_field: String::new(),
            steps: None,
        }
    }

    /// The larger of two budgets, field by field (a job that runs several simulations one after
    /// the other, such as a gap analysis, costs at most its largest one at a time).
    pub fn max(self, other: Budget) -> Budget {
        let (particles, particles_field) = if other.particles > self.particles {
            (other.particles, other.particles_field)
        } else {
            (self.particles, self.particles_field)
        };
        let (simulated_s, simulated_field) = if other.simulated_s > self.simulated_s {
            (other.simulated_s, other.simulated_field)
        } else {
            (self.simulated_s, self.simulated_field)
        };
        let steps = match (self.steps, other.steps) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        Budget {
            particles,
            particles_field,
            simulated_s,
            simulated_field,
            steps,
        }
    }

    /// This budget with every field path prefixed (`templates.repose.` for a gap template).
    pub fn prefixed(mut self, prefix: &str) -> Budget {
        for f in [&mut self.particles_field, &mut self.simulated_field] {
            if !f.is_empty() {
                *f = format!("{prefix}{f}");
            }
        }
        self
    }
}

/// A count from a float that may be anything (NaN, negative, 1e300): saturating, never wrapping.
pub fn saturating_count(x: f64) -> u64 {
    if x.is_nan() || x <= 0.0 {
        0
    } else {
        // `as` saturates at u64::MAX for large and infinite values.
        x.ceil() as u64
    }
}

/// The budget of a lab spec ([`Experiment::parse`], then [`Experiment::budget`]). An error is the
/// experiment's own parse error (a spec that cannot be parsed has no size).
pub fn spec_budget(spec: &Value) -> Result<Budget, LabError> {
    Experiment::parse(spec).map(|e| e.budget())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturating_count_never_wraps() {
        assert_eq!(saturating_count(f64::NAN), 0);
        assert_eq!(saturating_count(-5.0), 0);
        assert_eq!(saturating_count(2.5), 3);
        assert_eq!(saturating_count(1e300), u64::MAX);
        assert_eq!(saturating_count(f64::INFINITY), u64::MAX);
    }

    #[test]
    fn max_takes_each_field_from_the_larger() {
        let a = Budget {
            particles: 10,
            particles_field: "a".into(),
            simulated_s: 5.0,
            simulated_field: "ta".into(),
            steps: None,
        };
        let b = Budget {
            particles: 20,
            particles_field: "b".into(),
            simulated_s: 1.0,
            simulated_field: "tb".into(),
            steps: Some(7),
        };
        let m = a.max(b);
        assert_eq!((m.particles, m.particles_field.as_str()), (20, "b"));
        assert_eq!((m.simulated_s, m.simulated_field.as_str()), (5.0, "ta"));
        assert_eq!(m.steps, Some(7));
    }
}
