//! Angle of repose from a pile's free surface — pure geometry, no engine (docs/physics.md §7.1).
//!
//! Method 1 of §7.1 (the reported value): find the heap axis, split the azimuth into `sectors`
//! (≥ 8) sectors, bin the radial coordinate (width ≈ one mean diameter), keep the highest particle
//! top (z + R) per bin (per arc patch of a bin, so that every sample covers a similar area), discard the top cap and the toe, fit `z = a + b r` by least squares per
//! sector and report `atan|b|` averaged over sectors with its spread and the fits' R².
//! Method 2 (`geometric_angle_deg`, `atan(H / r_base)`) is kept as a sanity check only: the rounded
//! apex lowers H and the toe widens r_base, so it is biased low.
//!
//! Invariants: the input is not modified; every exclusion setting used is echoed in the result so
//! a reported angle can always be re-derived; a sector with fewer than `min_points` surface points
//! is dropped (and listed as such), never fitted.

use serde::{Deserialize, Serialize};

use super::LabError;
use crate::plot::{Chart, PALETTE};

/// Extraction settings (stored with every result). Lengths are in mean particle diameters `d̄`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AngleSettings {
    /// Number of azimuthal sectors (≥ 8).
    pub sectors: usize,
    /// Radial bin width in mean diameters.
    pub bin_width_d: f64,
    /// Top-cap exclusion radius: `r_apex = max(apex_exclusion_d · d̄, apex_exclusion_fraction · r_edge)`.
    pub apex_exclusion_d: f64,
    pub apex_exclusion_fraction: f64,
    /// Toe exclusion height above the base: `z_toe = max(toe_exclusion_d · d̄, toe_exclusion_fraction · H)`.
    pub toe_exclusion_d: f64,
    pub toe_exclusion_fraction: f64,
    /// A bin belongs to the heap body when its top is at least this high above the base (in d̄);
    /// the heap edge `r_edge` of a sector is where such bins stop (runaway grains are beyond it).
    pub edge_height_d: f64,
    /// Consecutive empty/low bins that end the heap body when scanning outwards.
    pub edge_gap_bins: usize,
    /// Arc length (in d̄) of the surface patches a radial bin is split into; each patch contributes
    /// its highest grain top as one surface point, so points come from similar areas at every r.
    pub patch_arc_d: f64,
    /// Minimum number of surface points a sector needs to be fitted.
    pub min_points: usize,
}

impl Default for AngleSettings {
    fn default() -> Self {
        AngleSettings {
            sectors: 8,
            bin_width_d: 1.0,
            apex_exclusion_d: 2.5,
            apex_exclusion_fraction: 0.15,
            toe_exclusion_d: 2.0,
            toe_exclusion_fraction: 0.1,
            edge_height_d: 1.0,
            edge_gap_bins: 2,
            patch_arc_d: 3.0,
            min_points: 3,
        }
    }
}

impl AngleSettings {
    /// Check ranges; `prefix` is the dotted path of these settings in the spec (e.g. `angle`).
    pub fn validate(&self, prefix: &str) -> Result<(), LabError> {
        let f = |name: &str| format!("{prefix}.{name}");
        if !(8..=360).contains(&self.sectors) {
            return Err(LabError::invalid(
                f("sectors"),
                format!("{} outside 8..=360", self.sectors),
            ));
        }
        let positive = [
            ("bin_width_d", self.bin_width_d, 0.1, 10.0),
            ("patch_arc_d", self.patch_arc_d, 0.5, 1e6),
        ];
        for (name, v, lo, hi) in positive {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(LabError::invalid(
                    f(name),
                    format!("{v} outside [{lo}, {hi}]"),
                ));
            }
        }
        let nonneg = [
            ("apex_exclusion_d", self.apex_exclusion_d, 50.0),
            ("toe_exclusion_d", self.toe_exclusion_d, 50.0),
            ("edge_height_d", self.edge_height_d, 10.0),
            ("apex_exclusion_fraction", self.apex_exclusion_fraction, 0.8),
            ("toe_exclusion_fraction", self.toe_exclusion_fraction, 0.8),
        ];
        for (name, v, hi) in nonneg {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(LabError::invalid(f(name), format!("{v} outside [0, {hi}]")));
            }
        }
        if !(1..=20).contains(&self.edge_gap_bins) {
            return Err(LabError::invalid(
                f("edge_gap_bins"),
                format!("{} outside 1..=20", self.edge_gap_bins),
            ));
        }
        if !(2..=1000).contains(&self.min_points) {
            return Err(LabError::invalid(
                f("min_points"),
                format!("{} outside 2..=1000", self.min_points),
            ));
        }
        Ok(())
    }
}

/// One azimuthal sector: its surface points and the fitted line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectorProfile {
    /// Azimuth of the sector centre, degrees from +x towards +y.
    pub azimuth_deg: f64,
    /// Highest particle top per surface patch (radial bin × arc of about one bin width):
    /// `[r_m, height_m]` (height above the base), sorted outwards.
    pub points: Vec<[f64; 2]>,
    /// Which of `points` entered the fit (inside the top-cap/toe exclusion limits).
    pub fitted: Vec<bool>,
    /// Heap edge of this sector, m from the axis.
    pub edge_radius_m: f64,
    /// Fitted `height = intercept_m + slope · r` (slope < 0 on a heap); `None` when too few points.
    pub intercept_m: Option<f64>,
    pub slope: Option<f64>,
    pub r2: Option<f64>,
    pub angle_deg: Option<f64>,
}

/// The extracted angle with everything needed to re-derive and plot it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AngleFit {
    /// Mean over fitted sectors of `atan|slope|`, degrees.
    pub angle_deg: f64,
    /// Per fitted sector, degrees (sectors without a fit are absent; see `sectors`).
    pub angles_deg: Vec<f64>,
    /// Sample standard deviation over sectors (0 with one sector).
    pub angle_sd_deg: f64,
    pub mean_r2: f64,
    /// `atan(H / mean r_edge)` — biased sanity check (§7.1 method 2).
    pub geometric_angle_deg: f64,
    pub heap_height_m: f64,
    pub base_radius_m: f64,
    pub axis_m: [f64; 2],
    pub mean_diameter_m: f64,
    /// Exclusion limits actually applied (mean over sectors for the apex radius).
    pub apex_radius_m: f64,
    pub toe_height_m: f64,
    pub sectors: Vec<SectorProfile>,
    pub settings: AngleSettings,
}

/// Why no angle could be extracted.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AngleError {
    #[error("angle extraction: no particles above the base plate")]
    Empty,
    #[error("angle extraction: positions and radii differ in length ({0} vs {1})")]
    Mismatch(usize, usize),
    #[error(
        "angle extraction: no sector has {min_points} surface points between the top cap and the toe (heap too small for the exclusion zones: height {height_m:.4} m, mean diameter {diameter_m:.4} m)"
    )]
    TooFewPoints {
        min_points: usize,
        height_m: f64,
        diameter_m: f64,
    },
}

impl From<AngleError> for LabError {
    fn from(e: AngleError) -> Self {
        LabError::Other(e.to_string())
    }
}

/// Extract the angle of repose of the heap formed by `positions_m`/`radii_m` on a horizontal base at
/// height `base_z_m`. Pass only grains that belong to the heap region (e.g. not those still in a
/// funnel); grains below the base are ignored. `axis_m` fixes the heap axis; `None` uses the x–y
/// centroid of the grains.
pub fn extract(
    positions_m: &[[f64; 3]],
    radii_m: &[f64],
    base_z_m: f64,
    axis_m: Option<[f64; 2]>,
    settings: &AngleSettings,
) -> Result<AngleFit, AngleError> {
    if positions_m.len() != radii_m.len() {
        return Err(AngleError::Mismatch(positions_m.len(), radii_m.len()));
    }
    let grains: Vec<([f64; 3], f64)> = positions_m
        .iter()
        .zip(radii_m)
        .filter(|(p, r)| p[2] + **r > base_z_m && p.iter().all(|c| c.is_finite()) && r.is_finite())
        .map(|(p, r)| (*p, *r))
        .collect();
    if grains.is_empty() {
        return Err(AngleError::Empty);
    }
    let n = grains.len() as f64;
    let d_mean = 2.0 * grains.iter().map(|g| g.1).sum::<f64>() / n;
    let axis = axis_m.unwrap_or_else(|| {
        let cx = grains.iter().map(|g| g.0[0]).sum::<f64>() / n;
        let cy = grains.iter().map(|g| g.0[1]).sum::<f64>() / n;
        [cx, cy]
    });
    let height = grains
        .iter()
        .map(|g| g.0[2] + g.1 - base_z_m)
        .fold(0.0, f64::max);
    let k = settings.sectors;
    let w = settings.bin_width_d * d_mean;
    let r_max = grains
        .iter()
        .map(|g| ((g.0[0] - axis[0]).powi(2) + (g.0[1] - axis[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    let nbins = (r_max / w).floor() as usize + 1;
    let sector_width = std::f64::consts::TAU / k as f64;
    // Each radial bin of a sector is split along the arc into patches of at least `arc`, so that
    // every surface sample (highest top per patch) comes from a similar area: the maximum of a
    // rough surface grows with the number of grains it is taken over, and unequal areas (a sector
    // bin's area ∝ r) would tilt the profile and bias the angle low (by ~1° at 20° on a 15 d heap).
    // Patches much smaller than ~3 d̄ of arc often miss the surface grain and add low outliers.
    let arc = settings.patch_arc_d * d_mean;
    let patches: Vec<usize> = (0..nbins)
        .map(|b| (((b as f64 + 0.5) * w * sector_width / arc).floor() as usize).max(1))
        .collect();
    let offsets: Vec<usize> = patches
        .iter()
        .scan(0, |acc, &m| {
            let o = *acc;
            *acc += m;
            Some(o)
        })
        .collect();
    let per_sector = offsets[nbins - 1] + patches[nbins - 1];
    // best[sector][patch] = (r, top height) of the highest grain top in that patch
    let mut best: Vec<Vec<Option<(f64, f64)>>> = vec![vec![None; per_sector]; k];
    for (p, rad) in &grains {
        let dx = p[0] - axis[0];
        let dy = p[1] - axis[1];
        let r = (dx * dx + dy * dy).sqrt();
        let phi = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
        let s = ((phi / sector_width) as usize).min(k - 1);
        let b = ((r / w) as usize).min(nbins - 1);
        let local = (phi - s as f64 * sector_width) / sector_width;
        let sub = ((local * patches[b] as f64) as usize).min(patches[b] - 1);
        let top = p[2] + rad - base_z_m;
        let slot = &mut best[s][offsets[b] + sub];
        let r_centre = (b as f64 + 0.5) * w;
        match *slot {
            Some((_, t)) if t >= top => {}
            _ => *slot = Some((r_centre, top)),
        }
    }
    let toe = (settings.toe_exclusion_d * d_mean).max(settings.toe_exclusion_fraction * height);
    let edge_h = settings.edge_height_d * d_mean;
    let mut sectors = Vec::with_capacity(k);
    for (s, cells) in best.iter().enumerate() {
        let bins: Vec<Option<(f64, f64)>> = (0..nbins)
            .map(|b| {
                cells[offsets[b]..offsets[b] + patches[b]]
                    .iter()
                    .flatten()
                    .copied()
                    .fold(None, |m: Option<(f64, f64)>, c| {
                        if m.is_some_and(|m| m.1 >= c.1) {
                            m
                        } else {
                            Some(c)
                        }
                    })
            })
            .collect();
        let edge_bin = heap_edge_bin(&bins, edge_h, settings.edge_gap_bins);
        let edge_radius = edge_bin.map_or(0.0, |b| (b + 1) as f64 * w);
        let apex = (settings.apex_exclusion_d * d_mean)
            .max(settings.apex_exclusion_fraction * edge_radius);
        let mut points: Vec<[f64; 2]> = cells.iter().flatten().map(|&(r, t)| [r, t]).collect();
        points.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let fitted: Vec<bool> = points
            .iter()
            .map(|&[r, t]| r >= apex && r <= edge_radius && t >= toe)
            .collect();
        let used: Vec<[f64; 2]> = points
            .iter()
            .zip(&fitted)
            .filter(|(_, f)| **f)
            .map(|(p, _)| *p)
            .collect();
        let line = if used.len() >= settings.min_points {
            fit_line(&used)
        } else {
            None
        };
        sectors.push(SectorProfile {
            azimuth_deg: ((s as f64 + 0.5) * sector_width).to_degrees(),
            points,
            fitted,
            edge_radius_m: edge_radius,
            intercept_m: line.map(|l| l.0),
            slope: line.map(|l| l.1),
            r2: line.map(|l| l.2),
            angle_deg: line.map(|l| l.1.abs().atan().to_degrees()),
        });
    }
    let angles: Vec<f64> = sectors.iter().filter_map(|s| s.angle_deg).collect();
    if angles.is_empty() {
        return Err(AngleError::TooFewPoints {
            min_points: settings.min_points,
            height_m: height,
            diameter_m: d_mean,
        });
    }
    let m = angles.len() as f64;
    let mean = angles.iter().sum::<f64>() / m;
    let sd = if angles.len() > 1 {
        (angles.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt()
    } else {
        0.0
    };
    let r2s: Vec<f64> = sectors.iter().filter_map(|s| s.r2).collect();
    let base_radius = sectors.iter().map(|s| s.edge_radius_m).sum::<f64>() / k as f64;
    let apex_mean = sectors
        .iter()
        .map(|s| {
            (settings.apex_exclusion_d * d_mean)
                .max(settings.apex_exclusion_fraction * s.edge_radius_m)
        })
        .sum::<f64>()
        / k as f64;
    Ok(AngleFit {
        angle_deg: mean,
        angles_deg: angles,
        angle_sd_deg: sd,
        mean_r2: r2s.iter().sum::<f64>() / r2s.len() as f64,
        geometric_angle_deg: if base_radius > 0.0 {
            (height / base_radius).atan().to_degrees()
        } else {
            f64::NAN
        },
        heap_height_m: height,
        base_radius_m: base_radius,
        axis_m: axis,
        mean_diameter_m: d_mean,
        apex_radius_m: apex_mean,
        toe_height_m: toe,
        sectors,
        settings: settings.clone(),
    })
}

/// The pile profile with the fitted lines: every sector drawn as a half-section, sectors in the
/// first half of the azimuth at `+r`, the opposite ones at `−r` (so a pair reads as a cut through
/// the heap axis); fitted surface points coloured, excluded ones grey, fits dashed, exclusion
/// limits as reference lines. Lengths in mm.
pub fn profile_chart(fit: &AngleFit) -> Chart {
    let k = fit.sectors.len();
    let side = |s: usize| if s < k.div_ceil(2) { 1.0 } else { -1.0 };
    let mut used = Vec::new();
    let mut excluded = Vec::new();
    for (s, sector) in fit.sectors.iter().enumerate() {
        for (p, f) in sector.points.iter().zip(&sector.fitted) {
            let q = (side(s) * p[0] * 1e3, p[1] * 1e3);
            if *f { used.push(q) } else { excluded.push(q) }
        }
    }
    let title = format!(
        "Angle of repose {:.2}° ± {:.2}° ({} of {} sectors, mean R² {:.3})",
        fit.angle_deg,
        fit.angle_sd_deg,
        fit.angles_deg.len(),
        k,
        fit.mean_r2
    );
    let mut chart = Chart::new(&title)
        .x_label("signed distance from heap axis (mm)")
        .y_label("height above base (mm)")
        .size(760.0, 440.0)
        .points("excluded (cap, toe)", &excluded)
        .colour("#bbbbbb")
        .points("fitted surface tops", &used)
        .colour("#444444");
    for (s, sector) in fit.sectors.iter().enumerate() {
        let (Some(a), Some(b), Some(angle)) = (sector.intercept_m, sector.slope, sector.angle_deg)
        else {
            continue;
        };
        let rs: Vec<f64> = sector
            .points
            .iter()
            .zip(&sector.fitted)
            .filter(|(_, f)| **f)
            .map(|(p, _)| p[0])
            .collect();
        let lo = rs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = rs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let line: Vec<(f64, f64)> = [lo, hi]
            .iter()
            .map(|&r| (side(s) * r * 1e3, (a + b * r) * 1e3))
            .collect();
        chart = chart
            .dashed_line(
                &format!("sector {:.0}°: {:.2}°", sector.azimuth_deg, angle),
                &line,
            )
            .colour(PALETTE[s % PALETTE.len()]);
    }
    chart
        .hline("toe limit", fit.toe_height_m * 1e3)
        .vline("top cap", fit.apex_radius_m * 1e3)
        .vline("top cap ", -fit.apex_radius_m * 1e3)
}

/// Last bin of the heap body scanning outwards: bins whose top reaches `min_height`, ended by
/// `gap` consecutive bins that are empty or lower (a narrow sector may miss a grain near the axis,
/// so single gaps are bridged).
fn heap_edge_bin(bins: &[Option<(f64, f64)>], min_height: f64, gap: usize) -> Option<usize> {
    let mut last = None;
    let mut misses = 0;
    for (b, bin) in bins.iter().enumerate() {
        if bin.is_some_and(|(_, t)| t >= min_height) {
            last = Some(b);
            misses = 0;
        } else {
            misses += 1;
            if last.is_some() && misses >= gap {
                break;
            }
        }
    }
    last
}

/// Ordinary least squares `y = a + b x`: returns `(a, b, R²)`; `None` for a degenerate x spread.
fn fit_line(points: &[[f64; 2]]) -> Option<(f64, f64, f64)> {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let sxx = points.iter().map(|p| (p[0] - mx).powi(2)).sum::<f64>();
    let sxy = points
        .iter()
        .map(|p| (p[0] - mx) * (p[1] - my))
        .sum::<f64>();
    let syy = points.iter().map(|p| (p[1] - my).powi(2)).sum::<f64>();
    if sxx <= f64::EPSILON * (mx * mx + 1e-30) || sxx == 0.0 {
        return None;
    }
    let b = sxy / sxx;
    let a = my - b * mx;
    let r2 = if syy > 0.0 {
        (sxy * sxy) / (sxx * syy)
    } else {
        1.0
    };
    Some((a, b, r2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_fit_is_exact_on_a_line() {
        let pts: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 3.0 - 0.5 * i as f64]).collect();
        let (a, b, r2) = fit_line(&pts).expect("fit");
        assert!((a - 3.0).abs() < 1e-12 && (b + 0.5).abs() < 1e-12 && (r2 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn settings_reject_too_few_sectors() {
        let s = AngleSettings {
            sectors: 4,
            ..Default::default()
        };
        let e = s.validate("angle").unwrap_err().to_string();
        assert!(e.contains("angle.sectors"), "{e}");
    }

    #[test]
    fn edge_bridges_single_gaps() {
        let bins = vec![
            None,
            Some((1.0, 5.0)),
            None,
            Some((3.0, 4.0)),
            None,
            None,
            Some((7.0, 3.0)),
        ];
        assert_eq!(heap_edge_bin(&bins, 1.0, 2), Some(3));
    }
}
