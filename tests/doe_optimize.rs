//! The desirability optimiser and the non-uniqueness scan on the paper's surfaces: Eq. (11) with
//! the measured 44.42°, the film's two targets (1.877 N, 25.36 mm) against a brute-force grid,
//! and input validation.

use std::path::PathBuf;

use demcal::doe::optimize::{self, Objective, Options, TargetTolerance};
use demcal::doe::{self, Dataset, DoeError, Fit};

fn path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/paper")
        .join(file)
}

fn eq11() -> Fit {
    let data = Dataset::from_csv_path(
        &path("table3_bbd_soil_0_50.csv"),
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &["angle_of_repose_deg"],
    )
    .expect("table 3");
    doe::fit_quadratic(&data, "angle_of_repose_deg").expect("fit")
}

fn film() -> (Fit, Fit) {
    let data = Dataset::from_csv_path(
        &path("table7_bbd_film.csv"),
        &[
            "normal_stiffness_n_m3",
            "tangential_stiffness_n_m3",
            "bond_radius_mm",
        ],
        &["tensile_force_n", "tensile_distance_mm"],
    )
    .expect("table 7");
    (
        doe::fit_quadratic(&data, "tensile_force_n").expect("fit"),
        doe::fit_quadratic(&data, "tensile_distance_mm").expect("fit"),
    )
}

fn inside(x: &[f64]) -> bool {
    x.iter().all(|v| (-1.0..=1.0).contains(v))
}

#[test]
fn eq11_hits_the_measured_angle_inside_the_region() {
    let fit = eq11();
    let best = optimize::desirability(&[Objective::target(&fit, 44.42)], &Options::default())
        .expect("optimum");
    assert!(inside(&best.coded), "{:?}", best.coded);
    let y = fit.value(&best.coded);
    assert!((y - 44.42).abs() < 0.01, "predicted {y}");
    assert!((best.predictions[0].value - y).abs() < 1e-12);
    assert!(best.desirability > 0.999);
    // Actual settings are the decoded point, inside the factor ranges.
    for (f, (a, c)) in fit.factors.iter().zip(best.actual.iter().zip(&best.coded)) {
        assert!((f.actual(*c) - a).abs() < 1e-12);
        assert!(*a >= f.low() - 1e-12 && *a <= f.high() + 1e-12);
    }
    // Same seed, same answer.
    let again = optimize::desirability(&[Objective::target(&fit, 44.42)], &Options::default())
        .expect("optimum");
    assert_eq!(best.coded, again.coded);
}

#[test]
fn eq11_target_set_covers_most_of_the_box() {
    let fit = eq11();
    let set = optimize::target_set(
        &[TargetTolerance {
            fit: &fit,
            target: 44.42,
            tolerance: 0.1,
        }],
        &None,
    )
    .expect("scan");
    assert_eq!(set.grid_per_factor, 41);
    assert!(set.matching_points > 0);
    assert!(set.covers_most_of_box, "{}", set.summary);
    for f in &set.factors {
        assert!(
            f.fraction_of_range >= 0.9,
            "{} spans {}",
            f.factor,
            f.fraction_of_range
        );
    }
    // Independent count on a coarser grid: every grid point within 0.1° of 44.42 is counted.
    let m = 41usize;
    let mut count = 0;
    for a in 0..m {
        for b in 0..m {
            for c in 0..m {
                let x = [a, b, c].map(|i| -1.0 + 2.0 * i as f64 / 40.0);
                if (fit.value(&x) - 44.42).abs() <= 0.1 {
                    count += 1;
                }
            }
        }
    }
    assert_eq!(count, set.matching_points);
    assert!(set.summary.contains("most of the design box"));
}

#[test]
fn film_two_targets_best_compromise() {
    let (force, distance) = film();
    let objectives = [
        Objective::target(&force, 1.877),
        Objective::target(&distance, 25.36),
    ];
    let best = optimize::desirability(&objectives, &Options::default()).expect("optimum");
    assert!(inside(&best.coded));
    // D = √(d1·d2) with the Derringer–Suich target form over the observed ranges.
    let (f, d) = (force.value(&best.coded), distance.value(&best.coded));
    let d1 = if f <= 1.877 {
        (f - 1.793) / (1.877 - 1.793)
    } else {
        (1.926 - f) / (1.926 - 1.877)
    };
    let d2 = if d <= 25.36 {
        (d - 9.6) / (25.36 - 9.6)
    } else {
        (27.2 - d) / (27.2 - 25.36)
    };
    assert!(
        (best.desirability - (d1 * d2).sqrt()).abs() < 1e-9,
        "{} vs {}",
        best.desirability,
        (d1 * d2).sqrt()
    );
    // Both targets cannot be met at once: the best compromise has D < 1.
    assert!(
        best.desirability < 0.99 && best.desirability > 0.5,
        "D = {}",
        best.desirability
    );
    // Brute force: no point of a 41³ grid is more desirable (up to grid resolution).
    let problem_d = |x: &[f64]| {
        let d: Vec<f64> = objectives
            .iter()
            .map(|o| o.desirability_of(o.fit.value(x)))
            .collect();
        (d[0] * d[1]).sqrt()
    };
    let mut grid_best: f64 = 0.0;
    for a in 0..41 {
        for b in 0..41 {
            for c in 0..41 {
                grid_best = grid_best.max(problem_d(&[a, b, c].map(|i| -1.0 + i as f64 / 20.0)));
            }
        }
    }
    assert!(
        best.desirability >= grid_best - 1e-9,
        "optimiser {} < grid {grid_best}",
        best.desirability
    );
    // Better than the paper's reported settings evaluated on the same equations.
    let paper = doe::coding::code_point(&force.factors, &[7.49e7, 7.52e7, 0.243]);
    assert!(best.desirability > problem_d(&paper));
    // The reported per-response desirabilities multiply to D².
    let prod: f64 = best.predictions.iter().map(|p| p.desirability).product();
    assert!((prod.sqrt() - best.desirability).abs() < 1e-9);
}

#[test]
fn importance_shifts_the_compromise() {
    let (force, distance) = film();
    let heavy_force = [
        Objective::target(&force, 1.877).importance(5),
        Objective::target(&distance, 25.36).importance(1),
    ];
    let heavy_distance = [
        Objective::target(&force, 1.877).importance(1),
        Objective::target(&distance, 25.36).importance(5),
    ];
    let a = optimize::desirability(&heavy_force, &Options::default()).expect("a");
    let b = optimize::desirability(&heavy_distance, &Options::default()).expect("b");
    assert!((force.value(&a.coded) - 1.877).abs() < (force.value(&b.coded) - 1.877).abs());
    assert!((distance.value(&b.coded) - 25.36).abs() < (distance.value(&a.coded) - 25.36).abs());
}

#[test]
fn maximise_matches_grid_maximum() {
    let fit = eq11();
    // Anything above the upper limit is fully desirable (Derringer–Suich), so put it out of reach.
    let best = optimize::desirability(
        &[Objective::maximize(&fit).limits(40.0, 60.0)],
        &Options::default(),
    )
    .expect("max");
    assert_eq!(Objective::maximize(&fit).desirability_of(55.0), 1.0);
    assert_eq!(Objective::minimize(&fit).desirability_of(30.0), 1.0);
    assert_eq!(Objective::target(&fit, 44.42).desirability_of(30.0), 0.0);
    let mut grid: f64 = f64::NEG_INFINITY;
    for a in 0..21 {
        for b in 0..21 {
            for c in 0..21 {
                grid = grid.max(fit.value(&[a, b, c].map(|i| -1.0 + i as f64 / 10.0)));
            }
        }
    }
    assert!(fit.value(&best.coded) >= grid - 1e-9);
}

#[test]
fn invalid_objectives_name_the_field() {
    let fit = eq11();
    let e = optimize::desirability(
        &[Objective::target(&fit, 44.42).limits(45.0, 50.0)],
        &Options::default(),
    )
    .expect_err("target outside limits");
    assert!(
        matches!(&e, DoeError::Invalid { field, .. } if field == "objectives[0].target"),
        "{e}"
    );
    let e = optimize::desirability(
        &[Objective::target(&fit, 44.42).importance(9)],
        &Options::default(),
    )
    .expect_err("importance");
    assert!(e.to_string().contains("objectives[0].importance"));
    let (force, _) = film();
    let e = optimize::desirability(
        &[
            Objective::target(&fit, 44.42),
            Objective::target(&force, 1.877),
        ],
        &Options::default(),
    )
    .expect_err("different factors");
    assert!(e.to_string().contains("objectives[1]"));
    assert!(optimize::desirability(&[], &Options::default()).is_err());
}
