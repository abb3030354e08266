//! Random non-overlapping fills of a box or an upright cylinder with spheres of a radius
//! distribution (random sequential addition), shared by the scene runner, repose and mixture.
//!
//! Invariants: the same region, distribution, count, seed and pre-existing spheres give the same
//! spheres in the same order; no two spheres (new or pre-existing) overlap; every sphere lies
//! entirely inside the region. Radii are drawn first and placed largest first (denser fills).

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::LabError;
use crate::dem::Vec3;

/// Region to fill.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Region {
    /// Axis-aligned box.
    Box { min_m: [f64; 3], max_m: [f64; 3] },
    /// Cylinder with a vertical (z) axis; `center_m` is the centre of its bottom face.
    Cylinder {
        center_m: [f64; 3],
        radius_m: f64,
        height_m: f64,
    },
}

/// Radius distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "distribution", rename_all = "snake_case", deny_unknown_fields)]
pub enum RadiusDistribution {
    Constant {
        radius_m: f64,
    },
    Uniform {
        min_m: f64,
        max_m: f64,
    },
    /// Normal, truncated to [min_m, max_m] by redrawing.
    Normal {
        mean_m: f64,
        sd_m: f64,
        min_m: f64,
        max_m: f64,
    },
}

impl RadiusDistribution {
    pub fn validate(&self, field: &str) -> Result<(), LabError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(LabError::invalid(
                    format!("{field}.{name}"),
                    format!("must be > 0, got {v}"),
                ))
            }
        };
        match *self {
            RadiusDistribution::Constant { radius_m } => pos("radius_m", radius_m),
            RadiusDistribution::Uniform { min_m, max_m } => {
                pos("min_m", min_m)?;
                pos("max_m", max_m)?;
                if max_m < min_m {
                    Err(LabError::invalid(
                        format!("{field}.max_m"),
                        "must be >= min_m",
                    ))
                } else {
                    Ok(())
                }
            }
            RadiusDistribution::Normal {
                mean_m,
                sd_m,
                min_m,
                max_m,
            } => {
                pos("mean_m", mean_m)?;
                pos("min_m", min_m)?;
                pos("max_m", max_m)?;
                if !(sd_m.is_finite() && sd_m >= 0.0) {
                    return Err(LabError::invalid(format!("{field}.sd_m"), "must be >= 0"));
                }
                if !(min_m <= mean_m && mean_m <= max_m) {
                    return Err(LabError::invalid(
                        format!("{field}.mean_m"),
                        "must lie in [min_m, max_m]",
                    ));
                }
                Ok(())
            }
        }
    }

    pub fn max_m(&self) -> f64 {
        match *self {
            RadiusDistribution::Constant { radius_m } => radius_m,
            RadiusDistribution::Uniform { max_m, .. }
            | RadiusDistribution::Normal { max_m, .. } => max_m,
        }
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        match *self {
            RadiusDistribution::Constant { radius_m } => radius_m,
            RadiusDistribution::Uniform { min_m, max_m } => {
                if max_m > min_m {
                    rng.gen_range(min_m..=max_m)
                } else {
                    min_m
                }
            }
            RadiusDistribution::Normal {
                mean_m,
                sd_m,
                min_m,
                max_m,
            } => {
                for _ in 0..1000 {
                    // Box–Muller.
                    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
                    let u2: f64 = rng.r#gen();
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    let r = mean_m + sd_m * z;
                    if (min_m..=max_m).contains(&r) {
                        return r;
                    }
                }
                mean_m
            }
        }
    }
}

impl Region {
    pub fn validate(&self, field: &str) -> Result<(), LabError> {
        let finite = |name: &str, a: [f64; 3]| {
            if a.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(LabError::invalid(
                    format!("{field}.{name}"),
                    "must be finite",
                ))
            }
        };
        match *self {
            Region::Box { min_m, max_m } => {
                finite("min_m", min_m)?;
                finite("max_m", max_m)?;
                if (0..3).any(|k| max_m[k] <= min_m[k]) {
                    return Err(LabError::invalid(
                        format!("{field}.max_m"),
                        "must exceed min_m in every coordinate",
                    ));
                }
                Ok(())
            }
            Region::Cylinder {
                center_m,
                radius_m,
                height_m,
            } => {
                finite("center_m", center_m)?;
                for (name, v) in [("radius_m", radius_m), ("height_m", height_m)] {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(LabError::invalid(
                            format!("{field}.{name}"),
                            format!("must be > 0, got {v}"),
                        ));
                    }
                }
                Ok(())
            }
        }
    }

    pub fn volume_m3(&self) -> f64 {
        match *self {
            Region::Box { min_m, max_m } => (0..3).map(|k| max_m[k] - min_m[k]).product(),
            Region::Cylinder {
                radius_m, height_m, ..
            } => std::f64::consts::PI * radius_m * radius_m * height_m,
        }
    }

    /// A uniformly random centre for a sphere of radius `r` lying inside, or `None` if it cannot fit.
    fn sample(&self, r: f64, rng: &mut ChaCha8Rng) -> Option<Vec3> {
        let span = |lo: f64, hi: f64, rng: &mut ChaCha8Rng| {
            if hi - lo >= 2.0 * r {
                Some(rng.gen_range(lo + r..=hi - r))
            } else {
                None
            }
        };
        match *self {
            Region::Box { min_m, max_m } => Some(Vec3::new(
                span(min_m[0], max_m[0], rng)?,
                span(min_m[1], max_m[1], rng)?,
                span(min_m[2], max_m[2], rng)?,
            )),
            Region::Cylinder {
                center_m,
                radius_m,
                height_m,
            } => {
                let rr = radius_m - r;
                if rr < 0.0 {
                    return None;
                }
                let z = span(center_m[2], center_m[2] + height_m, rng)?;
                let rho = rr * rng.r#gen::<f64>().sqrt();
                let phi = rng.gen_range(0.0..std::f64::consts::TAU);
                Some(Vec3::new(
                    center_m[0] + rho * phi.cos(),
                    center_m[1] + rho * phi.sin(),
                    z,
                ))
            }
        }
    }
}

/// Attempts per sphere before giving up (the region is then too full).
pub const MAX_ATTEMPTS: usize = 2000;

/// Place `count` spheres with radii from `radii` in `region`, not overlapping each other nor the
/// `existing` spheres `(centre, radius)`. `field` names the generator in errors.
pub fn fill(
    region: &Region,
    radii: &RadiusDistribution,
    count: usize,
    seed: u64,
    existing: &[(Vec3, f64)],
    field: &str,
) -> Result<Vec<(Vec3, f64)>, LabError> {
    region.validate(&format!("{field}.region"))?;
    radii.validate(&format!("{field}.radius"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rs: Vec<f64> = (0..count).map(|_| radii.sample(&mut rng)).collect();
    rs.sort_by(|a, b| b.total_cmp(a));
    let r_max = existing.iter().map(|e| e.1).fold(radii.max_m(), f64::max);
    let cell = 2.0 * r_max;
    let key = |p: Vec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    let mut all: Vec<(Vec3, f64)> = existing.to_vec();
    for (k, e) in existing.iter().enumerate() {
        grid.entry(key(e.0)).or_default().push(k);
    }
    for (placed, &r) in rs.iter().enumerate() {
        let mut ok = None;
        for _ in 0..MAX_ATTEMPTS {
            let Some(p) = region.sample(r, &mut rng) else {
                break;
            };
            let (cx, cy, cz) = key(p);
            let mut free = true;
            'scan: for dz in -1..=1 {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        if let Some(list) = grid.get(&(cx + dx, cy + dy, cz + dz)) {
                            for &q in list {
                                let (c, rq) = all[q];
                                if (c - p).norm_squared() < (r + rq) * (r + rq) {
                                    free = false;
                                    break 'scan;
                                }
                            }
                        }
                    }
                }
            }
            if free {
                ok = Some(p);
                break;
            }
        }
        let Some(p) = ok else {
            let solid: f64 = rs
                .iter()
                .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
                .sum();
            return Err(LabError::invalid(
                format!("{field}.count"),
                format!(
                    "could place only {placed} of {count} spheres (requested solid fraction {:.3} of the region); enlarge the region or lower the count",
                    solid / region.volume_m3()
                ),
            ));
        };
        grid.entry(key(p)).or_default().push(all.len());
        all.push((p, r));
    }
    Ok(all.split_off(existing.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_is_deterministic_inside_and_non_overlapping() {
        let region = Region::Cylinder {
            center_m: [0.0, 0.0, 0.0],
            radius_m: 0.01,
            height_m: 0.02,
        };
        let radii = RadiusDistribution::Uniform {
            min_m: 0.0008,
            max_m: 0.0012,
        };
        let a = fill(&region, &radii, 300, 3, &[], "g").unwrap();
        let b = fill(&region, &radii, 300, 3, &[], "g").unwrap();
        assert_eq!(a, b);
        for (k, &(p, r)) in a.iter().enumerate() {
            assert!((p.x * p.x + p.y * p.y).sqrt() + r <= 0.01 + 1e-15);
            assert!(p.z - r >= -1e-15 && p.z + r <= 0.02 + 1e-15);
            for &(q, s) in &a[..k] {
                assert!((p - q).norm() >= r + s);
            }
        }
        let too_many = fill(&region, &radii, 100_000, 3, &[], "generators[0]");
        assert!(
            matches!(too_many, Err(LabError::Invalid { field, .. }) if field == "generators[0].count")
        );
    }
}
