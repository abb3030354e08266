//! Analytic walls (docs/physics.md §1.5): infinite plane (one-sided half-space), finite disk and
//! rectangle (two-sided thin plates), cylinder and cone frustum (thin shells, two-sided; a
//! cylinder is a frustum with equal radii). Each wall has a material, an optional constant
//! translation velocity, and accumulates the force and torque particles exert on it.
//!
//! Invariant: `WallGeom::nearest` returns the wall point nearest to a sphere centre and the unit
//! normal from that point towards the centre, so `δ = R − distance` as in §1.5.

use serde::{Deserialize, Serialize};

use super::{DemError, Vec3};

/// A wall as written in a scene file (`shape = "plane" | "disk" | "rectangle" | "cylinder" | "cone"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum WallShape {
    /// Half-space boundary through `point_m`; particles live on the side `normal` points to.
    Plane { point_m: [f64; 3], normal: [f64; 3] },
    /// Disk of `radius_m` centred at `center_m`, plane normal `normal`.
    Disk {
        center_m: [f64; 3],
        normal: [f64; 3],
        radius_m: f64,
    },
    /// Rectangle centred at `center_m`, plane normal `normal`, first side along `edge_u`
    /// (projected into the plane), full side lengths `size_m = [along u, along normal × u]`.
    Rectangle {
        center_m: [f64; 3],
        normal: [f64; 3],
        edge_u: [f64; 3],
        size_m: [f64; 2],
    },
    /// Cylinder shell: axis from `center_m` (bottom centre) along `axis`, length `height_m`.
    Cylinder {
        center_m: [f64; 3],
        axis: [f64; 3],
        radius_m: f64,
        height_m: f64,
    },
    /// Cone frustum shell (funnel): bottom circle `radius_bottom_m` at `center_m`, top circle
    /// `radius_top_m` at `center_m + height_m · axis`.
    Cone {
        center_m: [f64; 3],
        axis: [f64; 3],
        radius_bottom_m: f64,
        radius_top_m: f64,
        height_m: f64,
    },
}

/// A wall of the engine: shape, material id, translation velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    pub shape: WallShape,
    pub material: usize,
    pub velocity_m_s: Vec3,
}

/// A wall inside the engine: the user's [`Wall`], its checked geometry, and the reaction the
/// particles exerted on it at the last force evaluation (jaw force, base load; §1.5).
#[derive(Debug, Clone)]
pub(crate) struct WallSlot {
    pub wall: Wall,
    pub geom: WallGeom,
    /// `false` once removed (e.g. a funnel outlet opened); the id stays valid.
    pub active: bool,
    pub force: Vec3,
    /// About [`WallGeom::reference`].
    pub torque: Vec3,
    /// Distance travelled since the last neighbour-list rebuild (Verlet-skin test).
    pub moved_m: f64,
}

/// Checked, normalised geometry (unit vectors), moved by the wall's velocity.
#[derive(Debug, Clone)]
pub(crate) enum WallGeom {
    Plane {
        p: Vec3,
        n: Vec3,
    },
    Disk {
        c: Vec3,
        n: Vec3,
        r: f64,
    },
    Rect {
        c: Vec3,
        n: Vec3,
        u: Vec3,
        v: Vec3,
        half: [f64; 2],
    },
    Shell {
        c: Vec3,
        axis: Vec3,
        r0: f64,
        r1: f64,
        h: f64,
    },
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn finite3(field: &str, a: [f64; 3]) -> Result<Vec3, DemError> {
    if a.iter().all(|x| x.is_finite()) {
        Ok(v3(a))
    } else {
        Err(DemError::invalid(field, "must be three finite numbers"))
    }
}

fn unit(field: &str, a: [f64; 3]) -> Result<Vec3, DemError> {
    let v = finite3(field, a)?;
    let n = v.norm();
    if n < 1e-12 {
        return Err(DemError::invalid(field, "must be a non-zero vector"));
    }
    Ok(v / n)
}

fn positive(field: &str, x: f64) -> Result<f64, DemError> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(DemError::invalid(field, format!("must be > 0, got {x}")))
    }
}

impl WallGeom {
    /// Validate a shape (field names relative to `field`, e.g. `walls[2]`).
    pub(crate) fn new(shape: &WallShape, field: &str) -> Result<WallGeom, DemError> {
        let f = |s: &str| format!("{field}.{s}");
        Ok(match *shape {
            WallShape::Plane { point_m, normal } => WallGeom::Plane {
                p: finite3(&f("point_m"), point_m)?,
                n: unit(&f("normal"), normal)?,
            },
            WallShape::Disk {
                center_m,
                normal,
                radius_m,
            } => WallGeom::Disk {
                c: finite3(&f("center_m"), center_m)?,
                n: unit(&f("normal"), normal)?,
                r: positive(&f("radius_m"), radius_m)?,
            },
            WallShape::Rectangle {
                center_m,
                normal,
                edge_u,
                size_m,
            } => {
                let n = unit(&f("normal"), normal)?;
                let u0 = unit(&f("edge_u"), edge_u)?;
                let u = u0 - u0.dot(&n) * n;
                if u.norm() < 1e-9 {
                    return Err(DemError::invalid(
                        f("edge_u"),
                        "must not be parallel to the normal",
                    ));
                }
                let u = u.normalize();
                WallGeom::Rect {
                    c: finite3(&f("center_m"), center_m)?,
                    n,
                    u,
                    v: n.cross(&u),
                    half: [
                        0.5 * positive(&f("size_m[0]"), size_m[0])?,
                        0.5 * positive(&f("size_m[1]"), size_m[1])?,
                    ],
                }
            }
            WallShape::Cylinder {
                center_m,
                axis,
                radius_m,
                height_m,
            } => {
                let r = positive(&f("radius_m"), radius_m)?;
                WallGeom::Shell {
                    c: finite3(&f("center_m"), center_m)?,
                    axis: unit(&f("axis"), axis)?,
                    r0: r,
                    r1: r,
                    h: positive(&f("height_m"), height_m)?,
                }
            }
            WallShape::Cone {
                center_m,
                axis,
                radius_bottom_m,
                radius_top_m,
                height_m,
            } => {
                let nonneg = |name: &str, x: f64| {
                    if x.is_finite() && x >= 0.0 {
                        Ok(x)
                    } else {
                        Err(DemError::invalid(f(name), format!("must be >= 0, got {x}")))
                    }
                };
                let r0 = nonneg("radius_bottom_m", radius_bottom_m)?;
                let r1 = nonneg("radius_top_m", radius_top_m)?;
                if r0 == 0.0 && r1 == 0.0 {
                    return Err(DemError::invalid(
                        f("radius_top_m"),
                        "a cone needs one non-zero radius",
                    ));
                }
                WallGeom::Shell {
                    c: finite3(&f("center_m"), center_m)?,
                    axis: unit(&f("axis"), axis)?,
                    r0,
                    r1,
                    h: positive(&f("height_m"), height_m)?,
                }
            }
        })
    }

    /// Reference point: torques on the wall are taken about it; it moves with the wall.
    pub(crate) fn reference(&self) -> Vec3 {
        match self {
            WallGeom::Plane { p, .. } => *p,
            WallGeom::Disk { c, .. } | WallGeom::Rect { c, .. } | WallGeom::Shell { c, .. } => *c,
        }
    }

    pub(crate) fn translate(&mut self, d: Vec3) {
        match self {
            WallGeom::Plane { p, .. } => *p += d,
            WallGeom::Disk { c, .. } | WallGeom::Rect { c, .. } | WallGeom::Shell { c, .. } => {
                *c += d
            }
        }
    }

    /// Nearest wall point to `x`: (unit normal from the wall towards x, distance). For the plane
    /// the distance is signed (negative behind it).
    #[inline]
    pub(crate) fn nearest(&self, x: Vec3) -> (Vec3, f64) {
        match *self {
            WallGeom::Plane { p, n } => (n, (x - p).dot(&n)),
            WallGeom::Disk { c, n, r } => {
                let d = x - c;
                let h = d.dot(&n);
                let q = d - h * n;
                let qn = q.norm();
                let near = if qn <= r { c + q } else { c + q * (r / qn) };
                towards(x, near, if h >= 0.0 { n } else { -n })
            }
            WallGeom::Rect { c, n, u, v, half } => {
                let d = x - c;
                let h = d.dot(&n);
                let near = c
                    + d.dot(&u).clamp(-half[0], half[0]) * u
                    + d.dot(&v).clamp(-half[1], half[1]) * v;
                towards(x, near, if h >= 0.0 { n } else { -n })
            }
            WallGeom::Shell { c, axis, r0, r1, h } => {
                let d = x - c;
                let z = d.dot(&axis);
                let q = d - z * axis;
                let r = q.norm();
                let e_r = if r > 1e-300 {
                    q / r
                } else {
                    any_perpendicular(axis)
                };
                // Segment (0, r0) → (h, r1) in the meridian half-plane (z, r).
                let (sz, sr) = (h, r1 - r0);
                let t = (((z * sz) + (r - r0) * sr) / (sz * sz + sr * sr)).clamp(0.0, 1.0);
                let (nz, nr) = (t * sz, r0 + t * sr);
                let near = c + nz * axis + nr * e_r;
                // Fallback normal for a centre exactly on the shell: towards the axis.
                let len = (sz * sz + sr * sr).sqrt();
                let inward = (sr / len) * axis - (sz / len) * e_r;
                towards(x, near, inward)
            }
        }
    }
}

#[inline]
fn towards(x: Vec3, near: Vec3, fallback: Vec3) -> (Vec3, f64) {
    let d = x - near;
    let dist = d.norm();
    if dist > 1e-300 {
        (d / dist, dist)
    } else {
        (fallback, 0.0)
    }
}

fn any_perpendicular(a: Vec3) -> Vec3 {
    let t = if a.x.abs() < 0.9 {
        Vec3::x()
    } else {
        Vec3::y()
    };
    (t - t.dot(&a) * a).normalize()
}
