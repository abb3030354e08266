//! Angle extraction on synthetic, analytically generated heaps (docs/repose.md: recover the cone slope to
//! within 0.3° from 20° to 60°).
//!
//! The synthetic heap is a cone of known slope θ with a rounded top cap, built from polydisperse
//! spheres by random sequential addition in a shell below the cone surface (so the free surface is
//! as rough as a random loose packing), each sphere allowed to protrude through the analytic
//! surface by up to 30 % of its radius, plus a single grain layer spreading beyond the toe and a
//! few runaway grains far out on the plate — the features a real poured heap shows.

use demcal::lab::angle::{AngleSettings, extract, profile_chart};
use demcal::plot::Plot;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

struct Heap {
    positions: Vec<[f64; 3]>,
    radii: Vec<f64>,
}

/// Hash grid for the non-overlap test of random sequential addition.
struct Grid {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
}

impl Grid {
    fn key(&self, p: &[f64; 3]) -> (i64, i64, i64) {
        (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
            (p[2] / self.cell).floor() as i64,
        )
    }
    fn free(&self, heap: &Heap, p: &[f64; 3], r: f64) -> bool {
        let (i, j, k) = self.key(p);
        for di in -1..=1 {
            for dj in -1..=1 {
                for dk in -1..=1 {
                    if let Some(list) = self.cells.get(&(i + di, j + dj, k + dk)) {
                        for &q in list {
                            let o = heap.positions[q];
                            let d2 = (o[0] - p[0]).powi(2)
                                + (o[1] - p[1]).powi(2)
                                + (o[2] - p[2]).powi(2);
                            if d2 < (r + heap.radii[q]).powi(2) {
                                return false;
                            }
                        }
                    }
                }
            }
        }
        true
    }
    fn insert(&mut self, heap: &mut Heap, p: [f64; 3], r: f64) {
        let key = self.key(&p);
        self.cells
            .entry(key)
            .or_default()
            .push(heap.positions.len());
        heap.positions.push(p);
        heap.radii.push(r);
    }
}

/// A heap of slope `theta_deg`, base radius `base_radius_d` mean diameters, mean diameter `d`
/// (20 d: a base diameter of 40 d, docs/physics.md §9.1 asks for ≥ 20–30 d).
fn synthetic_heap(theta_deg: f64, d: f64, base_radius_d: f64, seed: u64) -> Heap {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let t = theta_deg.to_radians().tan();
    let cos = theta_deg.to_radians().cos();
    let rb = base_radius_d * d;
    let h = rb * t;
    let r_cap = 2.0 * d;
    // Rounded top: a paraboloid tangent to the cone at r_cap.
    let surface = |r: f64| {
        if r >= r_cap {
            h - t * r
        } else {
            h - t * (0.5 * r_cap + r * r / (2.0 * r_cap))
        }
    };
    let shell = 3.0 * d;
    let mut heap = Heap {
        positions: Vec::new(),
        radii: Vec::new(),
    };
    let mut grid = Grid {
        cell: 1.2 * d,
        cells: HashMap::new(),
    };
    // Surface layer first (centres between 0.3 R above and 0.5 R below the touching depth), then
    // the interior below it: the free surface is one saturated random layer everywhere, as on a
    // real heap, rather than whatever deeper grains happened to leave uncovered.
    for (lo, hi) in [(-0.3, 0.5), (-0.3, 6.0)] {
        let mut fails = 0;
        while fails < 4_000 {
            let rad = 0.5 * d * rng.gen_range(0.8..1.2);
            let r = rb * rng.r#gen::<f64>().sqrt();
            let phi = rng.gen_range(0.0..std::f64::consts::TAU);
            let depth = rad * (1.0 + rng.gen_range(lo..hi));
            let z = surface(r) - depth / cos;
            if z < rad || depth > shell {
                fails += 1;
                continue;
            }
            let p = [r * phi.cos(), r * phi.sin(), z];
            if grid.free(&heap, &p, rad) {
                grid.insert(&mut heap, p, rad);
                fails = 0;
            } else {
                fails += 1;
            }
        }
    }
    // One grain layer running out beyond the toe.
    let mut fails = 0;
    while fails < 5_000 {
        let rad = 0.5 * d * rng.gen_range(0.8..1.2);
        let r = rng.gen_range(rb - d..rb + 3.0 * d);
        let phi = rng.gen_range(0.0..std::f64::consts::TAU);
        let p = [r * phi.cos(), r * phi.sin(), rad];
        if grid.free(&heap, &p, rad) {
            grid.insert(&mut heap, p, rad);
            fails = 0;
        } else {
            fails += 1;
        }
    }
    for _ in 0..12 {
        let rad = 0.5 * d;
        let r = rng.gen_range(rb + 6.0 * d..rb + 12.0 * d);
        let phi = rng.gen_range(0.0..std::f64::consts::TAU);
        let p = [r * phi.cos(), r * phi.sin(), rad];
        if grid.free(&heap, &p, rad) {
            grid.insert(&mut heap, p, rad);
        }
    }
    heap
}

#[test]
fn recovers_cone_slope_from_20_to_60_degrees_within_0_3() {
    let d = 4e-3;
    let settings = AngleSettings::default();
    let mut worst: f64 = 0.0;
    for (i, theta) in [20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0]
        .into_iter()
        .enumerate()
    {
        for seed in 0..2u64 {
            let heap = synthetic_heap(theta, d, 25.0, 100 * i as u64 + seed);
            let fit = extract(&heap.positions, &heap.radii, 0.0, None, &settings).expect("angle");
            let err = fit.angle_deg - theta;
            worst = worst.max(err.abs());
            assert!(
                err.abs() < 0.3,
                "θ = {theta}°, seed {seed}: extracted {:.3}° (sd {:.3}°, {} sectors, {} grains)",
                fit.angle_deg,
                fit.angle_sd_deg,
                fit.angles_deg.len(),
                heap.radii.len()
            );
            assert_eq!(fit.angles_deg.len(), 8, "every sector fitted");
            assert!(fit.mean_r2 > 0.9, "θ = {theta}°: mean R² {}", fit.mean_r2);
            // The geometric h/r estimate is biased (rounded cap lowers H, toe layer widens r_base)
            // but must agree roughly.
            assert!(
                (fit.geometric_angle_deg - theta).abs() < 6.0,
                "θ = {theta}°: geometric {:.2}°",
                fit.geometric_angle_deg
            );
        }
    }
    eprintln!("worst synthetic-cone error: {worst:.3}°");
}

#[test]
fn axis_given_or_centroid_agree_on_a_centred_heap() {
    let heap = synthetic_heap(40.0, 4e-3, 20.0, 7);
    let s = AngleSettings::default();
    let a = extract(&heap.positions, &heap.radii, 0.0, None, &s).expect("centroid axis");
    let b = extract(&heap.positions, &heap.radii, 0.0, Some([0.0, 0.0]), &s).expect("given axis");
    assert!(
        (a.angle_deg - b.angle_deg).abs() < 0.3,
        "{} vs {}",
        a.angle_deg,
        b.angle_deg
    );
}

#[test]
fn more_sectors_are_honoured() {
    let heap = synthetic_heap(35.0, 4e-3, 20.0, 3);
    let s = AngleSettings {
        sectors: 16,
        ..Default::default()
    };
    let fit = extract(&heap.positions, &heap.radii, 0.0, None, &s).expect("angle");
    assert_eq!(fit.sectors.len(), 16);
    assert!((fit.angle_deg - 35.0).abs() < 0.4, "{}", fit.angle_deg);
}

#[test]
fn flat_layer_has_no_heap() {
    // A single layer of grains: no point reaches the toe height, so no angle.
    let mut positions = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            positions.push([i as f64 * 4e-3, j as f64 * 4e-3, 2e-3]);
        }
    }
    let radii = vec![2e-3; positions.len()];
    assert!(extract(&positions, &radii, 0.0, None, &AngleSettings::default()).is_err());
}

#[test]
fn profile_plot_shows_every_fitted_sector() {
    let heap = synthetic_heap(45.0, 4e-3, 20.0, 11);
    let fit = extract(
        &heap.positions,
        &heap.radii,
        0.0,
        None,
        &AngleSettings::default(),
    )
    .expect("angle");
    let svg = profile_chart(&fit).to_svg();
    assert!(svg.starts_with("<?xml") && svg.contains("</svg>"));
    assert!(
        svg.matches("sector ").count() >= 8,
        "one legend entry per fitted sector"
    );
    if let Ok(dir) = std::env::var("DEMCAL_PLOT_DIR") {
        std::fs::write(format!("{dir}/angle_synthetic_45.svg"), &svg).expect("write plot");
    }
}
