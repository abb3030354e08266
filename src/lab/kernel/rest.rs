//! Rest detection (docs/physics.md §7.1): a granular body is at rest when the translational kinetic
//! energy per particle stays below `ke_ratio · m̄ g d̄` and its height changes by less than
//! `height_tolerance_d · d̄`, both for `hold_s`. Every settling phase of every experiment uses
//! this one criterion ([`Watch`]).

use serde::{Deserialize, Serialize};

use crate::dem::World;
use crate::lab::LabError;

use super::range::Range;

/// Gravity of the rest threshold `m̄ g d̄` (m/s²).
pub const GRAVITY_M_S2: f64 = 9.81;

/// The rest criterion as a spec states it (`[rest]`).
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
            Range::above(0.0, hi, "").check(field, v)?;
        }
        if r.check_every_s > r.hold_s {
            return Err(LabError::invalid(
                "rest.check_every_s",
                "must not exceed rest.hold_s",
            ));
        }
        Ok(())
    }

    /// The kinetic-energy threshold per particle `ke_ratio · m̄ g d̄` (J).
    pub fn ke_threshold_j(&self, mean_mass_kg: f64, mean_diameter_m: f64) -> f64 {
        self.ke_ratio * mean_mass_kg * GRAVITY_M_S2 * mean_diameter_m
    }

    /// A watch of this criterion for grains of mean mass `m̄` and diameter `d̄`, over the
    /// particles below `below_z_m` (the heap under a funnel outlet; infinity for all).
    pub fn watch(&self, mean_mass_kg: f64, mean_diameter_m: f64, below_z_m: f64) -> Watch {
        Watch {
            ke_threshold_j: self.ke_threshold_j(mean_mass_kg, mean_diameter_m),
            height_tol_m: self.height_tolerance_d * mean_diameter_m,
            hold_s: self.hold_s,
            below_z_m,
            calm_since: None,
            height_at_calm: 0.0,
        }
    }
}

/// The rest criterion applied to a running world, one evaluation at a time.
#[derive(Debug, Clone)]
pub struct Watch {
    pub ke_threshold_j: f64,
    pub height_tol_m: f64,
    pub hold_s: f64,
    pub below_z_m: f64,
    calm_since: Option<f64>,
    height_at_calm: f64,
}

impl Watch {
    /// The same criterion with the height check switched off (a body settling in a closed funnel,
    /// whose top is not the heap's).
    pub fn without_height(mut self) -> Watch {
        self.height_tol_m = f64::INFINITY;
        self
    }

    /// Translational kinetic energy per particle (J). Rotation is left out on purpose: the contact
    /// model has no twisting resistance, so a grain spinning about its contact normal on the plate
    /// keeps spinning for ever without moving — a heap at rest would never be recognised.
    pub fn translational_ke_per_particle(world: &World) -> f64 {
        let v = world.velocities();
        let m = world.masses();
        let ke: f64 = v
            .iter()
            .zip(&m)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum();
        ke / v.len().max(1) as f64
    }

    /// Top of the highest particle whose top lies below `below_z_m` (m; 0 for none).
    pub fn heap_height(world: &World, below_z_m: f64) -> f64 {
        let pos = world.positions();
        let rad = world.radii();
        pos.iter()
            .zip(&rad)
            .filter(|(p, r)| p.z + **r < below_z_m)
            .map(|(p, r)| p.z + r)
            .fold(0.0, f64::max)
    }

    /// Update with the current state; true once the criterion has held for `hold_s`.
    pub fn at_rest(&mut self, world: &World) -> bool {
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
                    t - t0 >= self.hold_s - 1e-12
                }
            }
        }
    }
}
