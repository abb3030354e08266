//! Film generator: a W × L × T sheet of equal spheres on a regular lattice (docs/physics.md §7.2), and
//! the paper's film pieces for mixtures (10 × 20, 20 × 60, 40 × 90 mm, §7.3).
//!
//! Frame: x along the sheet's length, y across its width, z through its thickness; the sheet's
//! lower corner is at the origin (particle surfaces touch the planes x = 0, y = 0, z = 0).
//! Invariants:
//! - Neighbours sit `spacing = 2r(1 + gap)` apart, so a lattice without jitter never overlaps
//!   (pitfall 8: pre-overlapped bonded assemblies explode); jitter is bounded by half the gap so
//!   no two spheres overlap after it either.
//! - Positions are a pure function of the spec (jitter uses its own ChaCha stream from `seed`).
//! - [`Sheet::bond_pairs`] lists exactly the pairs the engine's contact-radius rule (§4.1) bonds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::LabError;
use crate::dem::bond::BondParams;

/// The paper's calibrated film bond (Table 6 optimum: S_n = 7.49e7, S_t = 7.52e7 N/m³,
/// R_B = 0.243 mm; contact radius 0.25 mm on 0.2 mm spheres, factor 1.25). The paper does not
/// report σ_c, τ_c: 1e5 Pa is a placeholder of the right order for its 1.874 N strip
/// (docs/physics.md §4.5), to be calibrated. No mechanism beyond §4.
pub fn paper_bond() -> BondParams {
    BondParams {
        normal_stiffness_n_m3: 7.49e7,
        shear_stiffness_n_m3: 7.52e7,
        radius_m: 0.243e-3,
        critical_normal_stress_pa: 1.0e5,
        critical_shear_stress_pa: 1.0e5,
        contact_radius_factor: 1.25,
        damping_ratio: 0.0,
        strength_cv: 0.0,
        strength_seed: 0,
        plasticity: 0.0,
        viscosity_pa_s: 0.0,
        anisotropy: 0.0,
        machine_direction: [1.0, 0.0, 0.0],
        film_normal: [0.0, 0.0, 1.0],
    }
}

/// In-plane lattice of the sheet; layers are stacked directly above each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lattice {
    /// Square in-plane, simple cubic overall: 4 in-plane + up to 2 through-thickness bonds.
    #[default]
    Square,
    /// Triangular in-plane (rows along x, odd rows shifted by half a spacing): 6 in-plane bonds.
    Hexagonal,
}

/// What to generate. Lengths in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SheetSpec {
    pub length_m: f64,
    pub width_m: f64,
    pub thickness_m: f64,
    pub radius_m: f64,
    pub lattice: Lattice,
    /// Extra centre spacing as a fraction of the diameter (`spacing = 2r(1+gap)`), ≥ 0.
    pub gap_fraction: f64,
    /// Uniform position jitter per axis, as a fraction of the radius, ≤ gap_fraction/2.
    pub jitter_fraction: f64,
    pub seed: u64,
}

impl SheetSpec {
    /// The paper's tensile strip: 60 × 20 × 0.8 mm of r = 0.2 mm spheres (§7.2).
    pub fn paper_strip() -> Self {
        SheetSpec {
            length_m: 60e-3,
            width_m: 20e-3,
            thickness_m: 0.8e-3,
            radius_m: 0.2e-3,
            lattice: Lattice::Square,
            gap_fraction: 0.0,
            jitter_fraction: 0.0,
            seed: 0,
        }
    }

    /// Check the spec; `field` prefixes the dotted path of the offending field.
    pub fn validate(&self, field: &str) -> Result<(), LabError> {
        for (name, v) in [
            ("length_m", self.length_m),
            ("width_m", self.width_m),
            ("thickness_m", self.thickness_m),
            ("radius_m", self.radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LabError::invalid(
                    format!("{field}.{name}"),
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        if !(self.gap_fraction.is_finite() && (0.0..=0.2).contains(&self.gap_fraction)) {
            return Err(LabError::invalid(
                format!("{field}.gap_fraction"),
                format!("must lie in [0, 0.2], got {}", self.gap_fraction),
            ));
        }
        if !(self.jitter_fraction.is_finite()
            && self.jitter_fraction >= 0.0
            && self.jitter_fraction <= self.gap_fraction / 2.0)
        {
            return Err(LabError::invalid(
                format!("{field}.jitter_fraction"),
                format!(
                    "must lie in [0, gap_fraction/2 = {}] so that jittered spheres never overlap, got {}",
                    self.gap_fraction / 2.0,
                    self.jitter_fraction
                ),
            ));
        }
        let d = 2.0 * self.radius_m;
        if self.length_m < d || self.width_m < d {
            return Err(LabError::invalid(
                format!("{field}.radius_m"),
                format!("diameter {d} m exceeds the sheet's length or width"),
            ));
        }
        let n = self.counts();
        let total = n[0] as f64 * n[1] as f64 * n[2] as f64;
        if total > 5e6 {
            return Err(LabError::invalid(
                format!("{field}.radius_m"),
                format!("the sheet would hold {total:.0} particles (limit 5e6); coarsen with h"),
            ));
        }
        Ok(())
    }

    pub fn spacing_m(&self) -> f64 {
        2.0 * self.radius_m * (1.0 + self.gap_fraction)
    }

    /// Distance between neighbouring rows across the width.
    fn row_spacing_m(&self) -> f64 {
        match self.lattice {
            Lattice::Square => self.spacing_m(),
            Lattice::Hexagonal => self.spacing_m() * 3f64.sqrt() / 2.0,
        }
    }

    /// Particles along length, width (rows) and thickness (layers): as many as fit, at least one.
    pub fn counts(&self) -> [usize; 3] {
        let d = self.spacing_m();
        let fit = |span: f64, step: f64, shift: f64| {
            ((span - 2.0 * self.radius_m - shift) / step + 1e-9)
                .floor()
                .max(0.0) as usize
                + 1
        };
        let shift = if self.lattice == Lattice::Hexagonal {
            d / 2.0
        } else {
            0.0
        };
        [
            fit(self.length_m, d, shift),
            fit(self.width_m, self.row_spacing_m(), 0.0),
            fit(self.thickness_m, d, 0.0),
        ]
    }

    /// Ratio of the requested cross-section `W·T` to the section the lattice represents
    /// (`rows × layers × row spacing × layer spacing`). It is 1 when the sheet is filled exactly
    /// (the paper's strip at h = 1 and h = 2) and differs when whole rows or layers cannot fill it
    /// (e.g. one 1.6 mm layer for a 0.8 mm sheet at h = 4: ≈ 0.52). Experiments multiply bond
    /// stiffnesses per area and strengths by it so that forces per section stay right.
    pub fn section_factor(&self) -> f64 {
        let n = self.counts();
        let represented = n[1] as f64 * self.row_spacing_m() * n[2] as f64 * self.spacing_m();
        let f = self.width_m * self.thickness_m / represented;
        if (f - 1.0).abs() < 1e-9 { 1.0 } else { f }
    }

    /// Generate the sheet.
    pub fn generate(&self) -> Sheet {
        let [nx, ny, nz] = self.counts();
        let d = self.spacing_m();
        let row = self.row_spacing_m();
        let r = self.radius_m;
        let jitter = self.jitter_fraction * r;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut positions = Vec::with_capacity(nx * ny * nz);
        let mut lattice_index = Vec::with_capacity(nx * ny * nz);
        for iz in 0..nz {
            for iy in 0..ny {
                let shift = if self.lattice == Lattice::Hexagonal && iy % 2 == 1 {
                    d / 2.0
                } else {
                    0.0
                };
                for ix in 0..nx {
                    let mut p = [
                        r + shift + ix as f64 * d,
                        r + iy as f64 * row,
                        r + iz as f64 * d,
                    ];
                    if jitter > 0.0 {
                        for c in &mut p {
                            *c += rng.gen_range(-jitter..=jitter);
                        }
                    }
                    positions.push(p);
                    lattice_index.push([ix, iy, iz]);
                }
            }
        }
        Sheet {
            positions,
            lattice_index,
            counts: [nx, ny, nz],
            radius_m: r,
            spacing_m: d,
        }
    }
}

/// A generated sheet of equal spheres.
#[derive(Debug, Clone, PartialEq)]
pub struct Sheet {
    /// Particle centres (m), ordered x fastest, then y, then z.
    pub positions: Vec<[f64; 3]>,
    /// Lattice index (ix, iy, iz) of each particle.
    pub lattice_index: Vec<[usize; 3]>,
    pub counts: [usize; 3],
    pub radius_m: f64,
    pub spacing_m: f64,
}

impl Sheet {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Pairs (i < j) whose centres are closer than `contact_radius_factor · 2r`, the bonds the
    /// engine forms at t = 0 (§4.1). Searches a ±2 lattice-index window (all such pairs for a
    /// contact radius below twice the spacing).
    pub fn bond_pairs(&self, contact_radius_factor: f64) -> Vec<(usize, usize)> {
        let [nx, ny, nz] = self.counts;
        let cutoff = contact_radius_factor * 2.0 * self.radius_m;
        let at = |ix: usize, iy: usize, iz: usize| ix + nx * (iy + ny * iz);
        let mut pairs = Vec::new();
        for (i, &[ix, iy, iz]) in self.lattice_index.iter().enumerate() {
            for jz in iz.saturating_sub(2)..(iz + 3).min(nz) {
                for jy in iy.saturating_sub(2)..(iy + 3).min(ny) {
                    for jx in ix.saturating_sub(2)..(ix + 3).min(nx) {
                        let j = at(jx, jy, jz);
                        if j <= i {
                            continue;
                        }
                        let (a, b) = (self.positions[i], self.positions[j]);
                        let d2 =
                            (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
                        if d2 < cutoff * cutoff {
                            pairs.push((i, j));
                        }
                    }
                }
            }
        }
        pairs
    }

    /// Smallest centre distance minus one diameter (m); ≥ 0 means no overlap. O(N) via the lattice.
    pub fn min_surface_gap_m(&self) -> f64 {
        let pairs = self.bond_pairs(1.5);
        pairs
            .iter()
            .map(|&(i, j)| {
                let (a, b) = (self.positions[i], self.positions[j]);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                    - 2.0 * self.radius_m
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The same sheet with its centroid moved to the origin (for placing pieces).
    pub fn centred(mut self) -> Self {
        let n = self.positions.len().max(1) as f64;
        let mut c = [0.0; 3];
        for p in &self.positions {
            for k in 0..3 {
                c[k] += p[k] / n;
            }
        }
        for p in &mut self.positions {
            for k in 0..3 {
                p[k] -= c[k];
            }
        }
        self
    }

    /// Rotate (row-major 3×3 matrix, applied about the origin) and then translate every centre.
    pub fn placed(mut self, rotation: [[f64; 3]; 3], translation_m: [f64; 3]) -> Self {
        for p in &mut self.positions {
            let q = *p;
            for (k, row) in rotation.iter().enumerate() {
                p[k] = row[0] * q[0] + row[1] * q[1] + row[2] * q[2] + translation_m[k];
            }
        }
        self
    }
}

/// The paper's film-piece classes for mixtures (area < 4, 4–25, > 25 cm², §7.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PieceClass {
    /// 10 × 20 mm (area class < 4 cm²).
    Small,
    /// 20 × 60 mm (4–25 cm²).
    Medium,
    /// 40 × 90 mm (> 25 cm²).
    Large,
}

impl PieceClass {
    pub const ALL: [PieceClass; 3] = [PieceClass::Small, PieceClass::Medium, PieceClass::Large];

    /// (width, length) in metres.
    pub fn size_m(self) -> (f64, f64) {
        match self {
            PieceClass::Small => (10e-3, 20e-3),
            PieceClass::Medium => (20e-3, 60e-3),
            PieceClass::Large => (40e-3, 90e-3),
        }
    }
}

/// A film piece of the given class for particles of `radius_m` (the paper's 0.2 mm × h) in a sheet
/// of `thickness_m` (the paper's 0.8 mm), square lattice, centred at the origin and lying in the
/// x–y plane with its length along x. Place it with [`Sheet::placed`].
pub fn piece(class: PieceClass, radius_m: f64, thickness_m: f64) -> Result<Sheet, LabError> {
    let (w, l) = class.size_m();
    let spec = SheetSpec {
        length_m: l,
        width_m: w,
        thickness_m,
        radius_m,
        ..SheetSpec::paper_strip()
    };
    spec.validate("piece")?;
    Ok(spec.generate().centred())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_strip_counts_and_bonds() {
        let s = SheetSpec::paper_strip();
        assert_eq!(s.counts(), [150, 50, 2]);
        assert_eq!(s.section_factor(), 1.0);
        let sheet = s.generate();
        assert_eq!(sheet.len(), 15_000);
        // Simple cubic: (nx−1)·ny·nz + nx·(ny−1)·nz + nx·ny·(nz−1) axis-aligned bonds; the
        // diagonals (√2·0.4 mm) lie beyond the 0.5 mm contact-radius range.
        let pairs = sheet.bond_pairs(1.25);
        assert_eq!(pairs.len(), 149 * 50 * 2 + 150 * 49 * 2 + 150 * 50);
        assert!(sheet.min_surface_gap_m().abs() < 1e-15);
    }

    #[test]
    fn hexagonal_sheet_has_six_in_plane_neighbours() {
        let s = SheetSpec {
            lattice: Lattice::Hexagonal,
            length_m: 10e-3,
            width_m: 10e-3,
            thickness_m: 0.4e-3,
            ..SheetSpec::paper_strip()
        };
        let sheet = s.generate();
        let pairs = sheet.bond_pairs(1.25);
        let mut degree = vec![0usize; sheet.len()];
        for &(i, j) in &pairs {
            degree[i] += 1;
            degree[j] += 1;
        }
        let [nx, ny, _] = sheet.counts;
        let interior = nx + 3;
        assert!(ny > 3);
        assert_eq!(degree[interior + nx], 6);
        assert!(degree.iter().all(|&k| k <= 6));
    }

    #[test]
    fn coarse_sheets_and_section_factor() {
        let h2 = SheetSpec {
            radius_m: 0.4e-3,
            ..SheetSpec::paper_strip()
        };
        assert_eq!(h2.counts(), [75, 25, 1]);
        assert_eq!(h2.section_factor(), 1.0);
        let h4 = SheetSpec {
            radius_m: 0.8e-3,
            ..SheetSpec::paper_strip()
        };
        assert_eq!(h4.counts(), [37, 12, 1]);
        let expected = 20.0 * 0.8 / (12.0 * 1.6 * 1.6);
        assert!((h4.section_factor() - expected).abs() < 1e-12);
    }

    #[test]
    fn jitter_is_reproducible_and_never_overlaps() {
        let s = SheetSpec {
            gap_fraction: 0.02,
            jitter_fraction: 0.01,
            seed: 9,
            length_m: 10e-3,
            ..SheetSpec::paper_strip()
        };
        let a = s.generate();
        assert_eq!(a, s.generate());
        assert_ne!(
            a,
            SheetSpec {
                seed: 10,
                ..s.clone()
            }
            .generate()
        );
        assert!(a.min_surface_gap_m() >= 0.0);
        let bad = SheetSpec {
            jitter_fraction: 0.02,
            ..s
        };
        let e = bad.validate("tensile.sheet").unwrap_err();
        assert!(
            e.to_string().contains("tensile.sheet.jitter_fraction"),
            "{e}"
        );
    }

    #[test]
    fn pieces_have_paper_sizes() {
        for class in PieceClass::ALL {
            let p = piece(class, 0.8e-3, 0.8e-3).unwrap();
            let (w, l) = class.size_m();
            let span = |k: usize| {
                let (lo, hi) = p
                    .positions
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                        (lo.min(q[k]), hi.max(q[k]))
                    });
                hi - lo + 1.6e-3
            };
            assert!(
                span(0) <= l + 1e-12 && span(0) > l - 1.6e-3,
                "{class:?} length"
            );
            assert!(
                span(1) <= w + 1e-12 && span(1) > w - 1.6e-3,
                "{class:?} width"
            );
            let c: f64 = p.positions.iter().map(|q| q[0]).sum::<f64>() / p.len() as f64;
            assert!(c.abs() < 1e-12);
        }
        let turned = piece(PieceClass::Small, 0.8e-3, 0.8e-3).unwrap().placed(
            [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0, 0.0, 0.05],
        );
        assert!(turned.positions.iter().all(|q| (q[2] - 0.05).abs() < 1e-12));
    }
}
