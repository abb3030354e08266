//! Guards: the settings a [`super::World`] refuses before it runs, and the
//! divergence test applied to every particle after each step (non-finite state, or a speed above
//! `max_speed_m_s`). A diverged run names the lowest particle id at fault and the time.

use super::integrator::{MAX_TIME_STEP_FRACTION, TimeStepRule};
use super::world::WorldConfig;
use super::{DemError, Vec3};

/// A particle at fault (id) and why.
pub(crate) type Fault = Option<(u32, &'static str)>;

/// Check the global settings; the error names the field and the allowed range.
pub(crate) fn validate_config(config: &WorldConfig) -> Result<(), DemError> {
    let g = config.gravity_m_s2;
    if !(g.x.is_finite() && g.y.is_finite() && g.z.is_finite()) {
        return Err(DemError::invalid("gravity_m_s2", "must be finite"));
    }
    match config.time_step {
        TimeStepRule::Fraction(f) if !(f > 0.0 && f <= MAX_TIME_STEP_FRACTION) => {
            return Err(DemError::invalid(
                "time_step_fraction",
                format!("must lie in (0, {MAX_TIME_STEP_FRACTION}], got {f}"),
            ));
        }
        TimeStepRule::Fixed(dt) if !(dt.is_finite() && dt > 0.0) => {
            return Err(DemError::invalid(
                "time_step_s",
                format!("must be > 0, got {dt}"),
            ));
        }
        _ => {}
    }
    if let Some(s) = config.skin_m
        && !(s.is_finite() && s > 0.0)
    {
        return Err(DemError::invalid("skin_m", format!("must be > 0, got {s}")));
    }
    if config.max_speed_m_s.is_nan() || config.max_speed_m_s <= 0.0 {
        return Err(DemError::invalid("max_speed_m_s", "must be > 0"));
    }
    if config.threads == 0 {
        return Err(DemError::invalid("threads", "must be >= 1"));
    }
    Ok(())
}

/// Check the numbers of a particle to add (`field` = `particles[id]`).
pub(crate) fn validate_particle(
    field: &str,
    radius_m: f64,
    vectors: [(&str, Vec3); 3],
) -> Result<(), DemError> {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(DemError::invalid(
            format!("{field}.radius_m"),
            format!("must be > 0, got {radius_m}"),
        ));
    }
    for (name, v) in vectors {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(DemError::invalid(
                format!("{field}.{name}"),
                "must be finite",
            ));
        }
    }
    Ok(())
}

/// The divergence test of one particle after its final kick: `None` when sound. One comparison
/// catches NaN/inf in any component (a non-finite sum is never ≤ the bound); the slow path only
/// runs for a particle at fault, to say which it is.
#[inline(always)]
pub(crate) fn check(v: &Vec3, p: &Vec3, w: &Vec3, bound2: f64) -> Option<&'static str> {
    let v2 = v.norm_squared();
    let sum = v2 + p.x + p.y + p.z + w.x + w.y + w.z;
    if v2 <= bound2 && sum.is_finite() {
        return None;
    }
    let finite =
        v2.is_finite() && p.iter().all(|x| x.is_finite()) && w.iter().all(|x| x.is_finite());
    Some(if finite {
        "speed above max_speed_m_s"
    } else {
        "non-finite position, velocity or angular velocity"
    })
}

/// Record a fault of particle `id`, keeping the lowest id.
#[inline]
pub(crate) fn note(bad: &mut Fault, id: u32, why: &'static str) {
    if bad.is_none_or(|(b, _)| id < b) {
        *bad = Some((id, why));
    }
}

/// The lower-id fault of two (for the parallel reduction; the result does not depend on the
/// chunking).
pub(crate) fn first(a: Fault, b: Fault) -> Fault {
    match (a, b) {
        (Some(x), Some(y)) => Some(if y.0 < x.0 { y } else { x }),
        (x, None) => x,
        (None, y) => y,
    }
}

/// The error of a diverged run.
pub(crate) fn diverged(
    id: u32,
    why: &str,
    time_s: f64,
    step: u64,
    speed: f64,
    bound: f64,
) -> DemError {
    DemError::Diverged {
        particle: id as usize,
        time_s,
        step,
        reason: format!("{why} (|v| = {speed:e} m/s, bound {bound:e})"),
    }
}
