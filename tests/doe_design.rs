//! Design generators, coding, steepest path and model algebra: structure checks against the
//! definitions (Box & Behnken 1960; Box & Hunter 1957 rotatability) and the paper's Tables 2–3.

use std::path::PathBuf;

use demcal::doe::design::{self, Alpha};
use demcal::doe::terms::{linear_terms, quadratic_terms};
use demcal::doe::{self, Dataset, DoeError, Factor, Response};

fn path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/paper")
        .join(file)
}

#[test]
fn box_behnken_three_factors_structure() {
    let d = design::box_behnken(3, 5).expect("bbd");
    assert_eq!(d.coded.len(), 17);
    assert_eq!(d.centre_runs(), 5);
    let edges: Vec<&Vec<f64>> = d
        .coded
        .iter()
        .filter(|r| r.iter().any(|v| *v != 0.0))
        .collect();
    assert_eq!(edges.len(), 12);
    for r in &edges {
        // Edge mid-points: two factors at ±1, one at 0, all at distance √2 from the centre.
        assert_eq!(r.iter().filter(|v| v.abs() == 1.0).count(), 2);
        assert_eq!(r.iter().filter(|v| **v == 0.0).count(), 1);
    }
    for (a, ra) in edges.iter().enumerate() {
        for rb in &edges[a + 1..] {
            assert_ne!(ra, rb, "duplicate edge run");
        }
    }
    // Balance: every factor has 4 runs at −1, 4 at +1 and 4 + 5 at 0; columns of the linear and
    // interaction terms are mutually orthogonal, and the squares are orthogonal to linear terms.
    for i in 0..3 {
        let lo = d.coded.iter().filter(|r| r[i] == -1.0).count();
        let hi = d.coded.iter().filter(|r| r[i] == 1.0).count();
        assert_eq!((lo, hi), (4, 4));
    }
    let x = doe::fit::model_matrix(&quadratic_terms(3), &d.coded);
    let xtx = x.transpose() * &x;
    for a in 1..7 {
        for b in 0..10 {
            if a != b {
                assert_eq!(xtx[(a, b)], 0.0, "columns {a} and {b} not orthogonal");
            }
        }
    }
    // Table 3 is this design (as a multiset of coded runs) in another run order.
    let t3 = Dataset::from_csv_path(
        &path("table3_bbd_soil_0_50.csv"),
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &["angle_of_repose_deg"],
    )
    .expect("table 3");
    let key = |r: &Vec<f64>| r.iter().map(|v| v.round() as i64).collect::<Vec<_>>();
    let mut ours: Vec<_> = d.coded.iter().map(key).collect();
    let mut theirs: Vec<_> = t3.coded_runs().iter().map(key).collect();
    ours.sort();
    theirs.sort();
    assert_eq!(ours, theirs);
}

#[test]
fn box_behnken_sizes_and_estimability_3_to_7() {
    for (k, edges) in [(3, 12), (4, 24), (5, 40), (6, 48), (7, 56)] {
        let d = design::box_behnken(k, 3).expect("bbd");
        assert_eq!(d.coded.len(), edges + 3, "k = {k}");
        // Each factor is at ±1 equally often and the full quadratic is estimable.
        for i in 0..k {
            let lo = d.coded.iter().filter(|r| r[i] == -1.0).count();
            let hi = d.coded.iter().filter(|r| r[i] == 1.0).count();
            assert_eq!(lo, hi);
            assert!(lo > 0);
        }
        let y: Vec<f64> = d
            .coded
            .iter()
            .enumerate()
            .map(|(n, r)| r.iter().sum::<f64>() + (n % 3) as f64 * 0.01)
            .collect();
        let fit = doe::fit::fit_coded(
            "y",
            d.factors.clone(),
            d.coded.clone(),
            y,
            &quadratic_terms(k),
        );
        assert!(fit.is_ok(), "k = {k}: {fit:?}");
    }
    assert!(matches!(
        design::box_behnken(2, 3),
        Err(DoeError::Invalid { .. })
    ));
    assert!(matches!(
        design::box_behnken(8, 3),
        Err(DoeError::Invalid { .. })
    ));
}

#[test]
fn central_composite_rotatable_has_equal_variance_at_equal_radius() {
    let d = design::central_composite(3, Alpha::Rotatable, 6).expect("ccd");
    assert_eq!(d.coded.len(), 8 + 6 + 6);
    let alpha = 8f64.powf(0.25);
    assert!(d.coded.iter().any(|r| (r[0] - alpha).abs() < 1e-12));
    // Box–Hunter: prediction variance depends on the radius only. Fit any response; compare
    // fᵀ(XᵀX)⁻¹f at three directions with the same radius.
    let y: Vec<f64> = d
        .coded
        .iter()
        .enumerate()
        .map(|(n, r)| r[0] + (n % 4) as f64 * 0.1)
        .collect();
    let fit = doe::fit::fit_coded(
        "y",
        d.factors.clone(),
        d.coded.clone(),
        y,
        &quadratic_terms(3),
    )
    .expect("fit");
    let r: f64 = 1.2;
    let var = |p: &[f64]| fit.predict(p).expect("predict").se_fit.powi(2);
    let v1 = var(&[r, 0.0, 0.0]);
    let v2 = var(&[r / 2f64.sqrt(), r / 2f64.sqrt(), 0.0]);
    let v3 = var(&[r / 3f64.sqrt(), -r / 3f64.sqrt(), r / 3f64.sqrt()]);
    assert!(
        (v1 - v2).abs() < 1e-9 * v1 && (v1 - v3).abs() < 1e-9 * v1,
        "{v1} {v2} {v3}"
    );
    // Face-centred: three levels per factor.
    let f = design::central_composite(3, Alpha::FaceCentred, 1).expect("ccd");
    for i in 0..3 {
        let mut levels: Vec<i64> = f
            .coded
            .iter()
            .map(|r| (r[i] * 1e9).round() as i64)
            .collect();
        levels.sort();
        levels.dedup();
        assert_eq!(levels, vec![-1_000_000_000, 0, 1_000_000_000]);
    }
}

#[test]
fn full_factorial_levels_and_run_order() {
    let d = design::full_factorial(&[3, 2]).expect("ff");
    assert_eq!(
        d.coded,
        vec![
            vec![-1.0, -1.0],
            vec![0.0, -1.0],
            vec![1.0, -1.0],
            vec![-1.0, 1.0],
            vec![0.0, 1.0],
            vec![1.0, 1.0]
        ]
    );
    assert!(
        matches!(design::full_factorial(&[3, 1]), Err(DoeError::Invalid { field, .. }) if field == "design.levels[1]")
    );
    let a = design::box_behnken(4, 3).expect("bbd").randomized(7);
    let b = design::box_behnken(4, 3).expect("bbd").randomized(7);
    let c = design::box_behnken(4, 3).expect("bbd").randomized(8);
    assert_eq!(a.run_order, b.run_order);
    assert_ne!(a.run_order, c.run_order);
    let mut sorted = a.run_order.clone();
    sorted.sort();
    assert_eq!(sorted, (0..27).collect::<Vec<_>>());
    assert_ne!(
        a.run_order, sorted,
        "a shuffle of 27 runs left every run in place"
    );
}

#[test]
fn coding_round_trip_is_exact() {
    let f = Factor::new("surface_energy_j_m2", 0.6, 1.8).expect("factor");
    for &x in &[0.6, 0.855, 1.2, 1.8, 1.337, -3.0, 1e-9] {
        let back = f.actual(f.code(x));
        assert!(
            (back - x).abs() <= 4.0 * f64::EPSILON * x.abs().max(1.0),
            "{x} -> {back}"
        );
    }
    assert!(
        (f.code(0.6) + 1.0).abs() < 1e-15
            && (f.code(1.8) - 1.0).abs() < 1e-15
            && f.code(1.2).abs() < 1e-15
    );
    let film = Factor::new("bond_radius_mm", 0.23, 0.25).expect("factor");
    assert!((film.code(0.243) - 0.3).abs() < 1e-12);
    assert!(
        matches!(Factor::new("x", 1.0, 1.0), Err(DoeError::Invalid { field, .. }) if field == "factors.x")
    );
    // Design-level round trip: coded → actual → coded.
    let d = design::box_behnken(3, 1).expect("bbd").with_factors(vec![
        f.clone(),
        Factor::new("restitution", 0.27, 0.51).expect("f"),
        Factor::new("kinetic_friction", 0.09, 0.13).expect("f"),
    ]);
    let d = d.expect("factors");
    for (c, a) in d.coded.iter().zip(d.actual()) {
        let again = doe::coding::code_point(&d.factors, &a);
        for (u, v) in c.iter().zip(&again) {
            assert!((u - v).abs() < 1e-12);
        }
    }
}

#[test]
fn steepest_path_reproduces_table2_and_picks_run_3() {
    let path_runs =
        design::steepest_path(&[0.0, 0.15, 0.15], &[0.6, 0.12, -0.02], 6).expect("path");
    let table2 = [
        [0.0, 0.15, 0.15],
        [0.6, 0.27, 0.13],
        [1.2, 0.39, 0.11],
        [1.8, 0.51, 0.09],
        [2.4, 0.63, 0.07],
        [3.0, 0.75, 0.05],
    ];
    for (ours, theirs) in path_runs.iter().zip(table2) {
        for (a, b) in ours.iter().zip(theirs) {
            assert!((a - b).abs() < 1e-12);
        }
    }
    let angles = [39.06, 41.55, 44.60, 48.81, 50.93, 55.43];
    let best = design::closest_to_target(&angles, 44.42).expect("pick");
    assert_eq!(best, 2);
    // Runs 2 and 4 become the low and high levels of the Box–Behnken design (Table 3's coding).
    let factors = design::factors_around_path_point(
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &path_runs,
        best,
    )
    .expect("factors");
    let expect = [(1.2, 0.6), (0.39, 0.12), (0.11, 0.02)];
    for (f, (c, h)) in factors.iter().zip(expect) {
        assert!(
            (f.centre - c).abs() < 1e-12 && (f.half_range - h).abs() < 1e-12,
            "{f:?}"
        );
    }
    assert!(design::factors_around_path_point(&["a", "b", "c"], &path_runs, 5).is_err());
}

#[test]
fn no_replicates_means_no_lack_of_fit_split() {
    // Box–Behnken with a single centre point: no setting is repeated.
    let d = design::box_behnken(3, 1).expect("bbd");
    let y: Vec<f64> = d
        .coded
        .iter()
        .enumerate()
        .map(|(n, r)| 40.0 + r[0] - r[1] * r[2] + 0.3 * ((n * 7 % 5) as f64))
        .collect();
    let data = Dataset::new(
        d.factors.clone(),
        d.actual(),
        vec![Response {
            name: "y".into(),
            values: y,
        }],
    )
    .expect("data");
    let fit = doe::fit_quadratic(&data, "y").expect("fit");
    let a = fit.anova();
    assert!(a.lack_of_fit.is_none() && a.pure_error.is_none());
    assert_eq!(a.residual.df, 3);
    let json = serde_json::to_value(doe::ResponseReport::new(&fit)).expect("json");
    assert!(
        json.get("lack_of_fit").is_none() && json.get("pure_error").is_none(),
        "{json}"
    );
    assert!(
        json["residual"]["ss"]
            .as_f64()
            .is_some_and(|v| v.is_finite() && v > 0.0)
    );
    assert!(doe::report::anova_table(&fit).contains("no replicated settings"));
}

#[test]
fn rank_deficient_design_names_the_aliased_terms() {
    // Two-level factorial + centre runs: the three squares are one and the same column.
    let mut d = design::full_factorial(&[2, 2, 2]).expect("ff");
    d.coded.extend(std::iter::repeat_n(vec![0.0; 3], 3));
    let y: Vec<f64> = (0..d.coded.len()).map(|i| i as f64).collect();
    let err = doe::fit::fit_coded(
        "y",
        d.factors.clone(),
        d.coded.clone(),
        y,
        &quadratic_terms(3),
    )
    .expect_err("aliased");
    match err {
        DoeError::Aliased { aliased, .. } => {
            assert_eq!(aliased, vec!["X2^2".to_string(), "X3^2".to_string()])
        }
        other => panic!("{other:?}"),
    }
    assert!(err_text().contains("X2^2, X3^2"));
}

fn err_text() -> String {
    let mut d = design::full_factorial(&[2, 2, 2]).expect("ff");
    d.coded.push(vec![0.0; 3]);
    let y = vec![1.0; 9];
    doe::fit::fit_coded("y", d.factors.clone(), d.coded, y, &quadratic_terms(3))
        .expect_err("aliased")
        .to_string()
}

#[test]
fn straight_line_intervals_match_the_textbook_formula() {
    // y = a + b x: se_fit(x0) = s·√(1/n + (x0 − x̄)²/Sxx); prediction adds 1 under the root.
    let xs = [-1.0, -0.5, 0.0, 0.5, 1.0];
    let ys = [1.1, 1.9, 3.2, 3.8, 5.1];
    let fit = doe::fit::fit_coded(
        "y",
        vec![Factor::unit("x")],
        xs.iter().map(|x| vec![*x]).collect(),
        ys.to_vec(),
        &linear_terms(1),
    )
    .expect("fit");
    let n = 5.0;
    let sxx: f64 = xs.iter().map(|x| x * x).sum();
    let b = xs.iter().zip(&ys).map(|(x, y)| x * y).sum::<f64>() / sxx;
    let a = ys.iter().sum::<f64>() / n;
    let s2: f64 = xs
        .iter()
        .zip(&ys)
        .map(|(x, y)| (y - a - b * x).powi(2))
        .sum::<f64>()
        / 3.0;
    let p = fit.predict(&[0.8]).expect("predict");
    let t = 3.182446305; // t(0.975, 3)
    assert!((p.value - (a + b * 0.8)).abs() < 1e-12);
    assert!((p.se_fit - (s2 * (1.0 / n + 0.64 / sxx)).sqrt()).abs() < 1e-12);
    assert!((p.pi[1] - p.value - t * (s2 * (1.0 + 1.0 / n + 0.64 / sxx)).sqrt()).abs() < 1e-6);
    assert!((p.ci[1] - p.value - t * p.se_fit).abs() < 1e-6);
}

#[test]
fn actual_coefficients_reproduce_the_coded_surface() {
    let data = Dataset::from_csv_path(
        &path("table7_bbd_film.csv"),
        &[
            "normal_stiffness_n_m3",
            "tangential_stiffness_n_m3",
            "bond_radius_mm",
        ],
        &["tensile_distance_mm"],
    )
    .expect("table 7");
    let fit = doe::fit_quadratic(&data, "tensile_distance_mm").expect("fit");
    let actual = fit.actual_coefficients();
    assert_eq!(actual.len(), 10);
    for x in [
        [6.1e7, 8.2e7, 0.237],
        [5e7, 9e7, 0.25],
        [7.49e7, 7.52e7, 0.243],
    ] {
        let mut y = 0.0;
        for c in &actual {
            let t: doe::Term = c.term.parse().expect("term");
            y += c.estimate * t.eval(&x);
        }
        let want = fit.value_actual(&x);
        assert!((y - want).abs() < 1e-6 * want.abs(), "{y} vs {want}");
    }
    // The standard error of an actual linear coefficient of a pure-linear term scales by 1/h.
    let se_x1x2_coded = fit.std_errors[fit
        .terms
        .iter()
        .position(|t| t.to_string() == "X1X2")
        .expect("X1X2")];
    let se_x1x2_actual = actual
        .iter()
        .find(|c| c.term == "X1X2")
        .expect("X1X2")
        .std_error;
    assert!((se_x1x2_actual - se_x1x2_coded / (2e7 * 2e7)).abs() < 1e-9 * se_x1x2_actual);
}

#[test]
fn backward_elimination_keeps_hierarchy() {
    let data = Dataset::from_csv_path(
        &path("table3_bbd_soil_0_50.csv"),
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &["angle_of_repose_deg"],
    )
    .expect("table 3");
    let fit = doe::fit_quadratic(&data, "angle_of_repose_deg").expect("fit");
    let (reduced, removed) = fit.reduce(0.1).expect("reduce");
    assert_eq!(removed[0].term, "X2X3", "largest p (0.825) goes first");
    for (i, t) in reduced.terms.iter().enumerate() {
        let parent = reduced.terms.iter().any(|o| t.is_parent_of(o));
        if !parent && *t != doe::Term::Intercept {
            assert!(reduced.term_test(i).2 <= 0.1, "{t} left with p > 0.1");
        }
        for f in t.factors() {
            if t.degree() == 2 {
                assert!(
                    reduced.terms.contains(&doe::Term::Linear(f)),
                    "{t} without X{}",
                    f + 1
                );
            }
        }
    }
    // X3 (p = 0.08) stays anyway: X1X3 and X3^2 need it.
    assert!(reduced.terms.contains(&doe::Term::Linear(2)));
    let a = reduced.anova();
    assert_eq!(a.residual.df, 7 + removed.len());
    assert_eq!(a.lack_of_fit.as_ref().expect("lof").df, 3 + removed.len());
}

#[test]
fn fit_survives_serde_round_trip() {
    let data = Dataset::from_csv_path(
        &path("table3_bbd_soil_0_50.csv"),
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &["angle_of_repose_deg"],
    )
    .expect("table 3");
    let fit = doe::fit_quadratic(&data, "angle_of_repose_deg").expect("fit");
    let back: doe::Fit =
        serde_json::from_str(&serde_json::to_string(&fit).expect("ser")).expect("de");
    let x = [0.3, -0.2, 0.7];
    let (a, b) = (back.predict(&x).expect("p"), fit.predict(&x).expect("p"));
    // serde_json's default float parsing may differ in the last bit.
    for (u, v) in [
        (a.value, b.value),
        (a.se_fit, b.se_fit),
        (a.pi[0], b.pi[0]),
        (a.ci[1], b.ci[1]),
    ] {
        assert!((u - v).abs() <= 1e-13 * v.abs(), "{u} vs {v}");
    }
}

#[test]
fn bad_csv_input_names_the_field() {
    let csv = "a,b,y\n1,2,3\n2,x,4\n";
    let e = Dataset::from_csv_str(csv, &["a", "b"], &["y"]).expect_err("bad");
    assert!(
        matches!(&e, DoeError::BadNumber { row: 2, column, .. } if column == "b"),
        "{e}"
    );
    let e = Dataset::from_csv_str(csv, &["a", "c"], &["y"]).expect_err("missing");
    assert!(e.to_string().contains("`c` not found"), "{e}");
    let e = Dataset::from_csv_str("a,y\n1,2\n1,3\n", &["a"], &["y"]).expect_err("one level");
    assert!(e.to_string().contains("factors.a"), "{e}");
}
