//! The paper's tables through `demcal::doe`: Table 3 → Eq. (11) and Table 4; Table 7 → Eqs. (12),
//! (13) and Table 8; the verification run of §3; the centre-point diagnostic on Table 7.
//! Printed figures are asserted to their printed precision (half a unit of the last digit);
//! where the paper misprints, the value the data give is asserted and the misprint named.

use std::path::PathBuf;

use demcal::doe::{self, Dataset, Fit, Term};

fn path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/paper")
        .join(file)
}

fn table3() -> Fit {
    let data = Dataset::from_csv_path(
        &path("table3_bbd_soil_0_50.csv"),
        &["surface_energy_j_m2", "restitution", "kinetic_friction"],
        &["angle_of_repose_deg"],
    )
    .expect("table 3");
    doe::fit_quadratic(&data, "angle_of_repose_deg").expect("fit")
}

fn table7(response: &str) -> Fit {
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
    doe::fit_quadratic(&data, response).expect("fit")
}

/// `value` equals the printed figure to its printed precision.
fn printed(what: &str, value: f64, text: &str) {
    let p: f64 = text.parse().expect("printed number");
    let decimals = text.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    let half = 0.5 * 10f64.powi(-decimals) + 1e-12;
    assert!(
        (value - p).abs() <= half,
        "{what}: got {value}, paper prints {text}"
    );
}

fn coef(fit: &Fit, name: &str) -> f64 {
    fit.coefficient(name.parse::<Term>().expect("term"))
}

#[test]
fn table3_gives_eq11() {
    let fit = table3();
    let eq11 = [
        ("intercept", "45.29"),
        ("X1", "2.38"),
        ("X2", "1.58"),
        ("X3", "-0.645"),
        ("X1X2", "0.925"),
        ("X1X3", "-1.12"),
        ("X2X3", "0.1025"),
        ("X1^2", "-1.05"),
        ("X2^2", "0.9585"),
        ("X3^2", "1.06"),
    ];
    for (t, p) in eq11 {
        printed(t, coef(&fit, t), p);
    }
}

/// (source, SS, df, MS, F, p) as printed; `None` where the table is blank.
type Row<'a> = (
    &'a str,
    &'a str,
    usize,
    Option<&'a str>,
    Option<&'a str>,
    Option<&'a str>,
);

fn check_anova(fit: &Fit, rows: &[Row]) {
    let a = fit.anova();
    for &(name, ss, df, ms, f, p) in rows {
        let src = match name {
            "Model" => a.model.clone(),
            "Residual" => a.residual.clone(),
            "Lack of fit" => a.lack_of_fit.clone().expect("lack of fit"),
            "Pure error" => a.pure_error.clone().expect("pure error"),
            "Sum" => a.total.clone(),
            term => a
                .anova_terms
                .get(term)
                .cloned()
                .unwrap_or_else(|| panic!("no term {term}")),
        };
        printed(&format!("{name} SS"), src.ss, ss);
        assert_eq!(src.df, df, "{name} df");
        if let Some(ms) = ms {
            printed(&format!("{name} MS"), src.ms.expect("ms"), ms);
        }
        if let Some(f) = f {
            printed(&format!("{name} F"), src.f.expect("f"), f);
        }
        if let Some(p) = p {
            printed(&format!("{name} p"), src.p.expect("p"), p);
        }
    }
}

#[test]
fn table3_gives_table4_with_lack_of_fit_3_344() {
    let fit = table3();
    check_anova(
        &fit,
        &[
            (
                "Model",
                "89.81",
                9,
                Some("9.98"),
                Some("12.49"),
                Some("0.0015"),
            ),
            (
                "X1",
                "45.36",
                1,
                Some("45.36"),
                Some("56.76"),
                Some("0.0001"),
            ),
            (
                "X2",
                "19.88",
                1,
                Some("19.88"),
                Some("24.87"),
                Some("0.0016"),
            ),
            ("X3", "3.33", 1, Some("3.33"), Some("4.16"), Some("0.0806")),
            (
                "X1X2",
                "3.42",
                1,
                Some("3.42"),
                Some("4.28"),
                Some("0.0773"),
            ),
            (
                "X1X3",
                "5.04",
                1,
                Some("5.04"),
                Some("6.31"),
                Some("0.0403"),
            ),
            (
                "X2X3",
                "0.0420",
                1,
                Some("0.0420"),
                Some("0.0526"),
                Some("0.8252"),
            ),
            (
                "X1^2",
                "4.61",
                1,
                Some("4.61"),
                Some("5.77"),
                Some("0.0473"),
            ),
            (
                "X2^2",
                "3.87",
                1,
                Some("3.87"),
                Some("4.84"),
                Some("0.0637"),
            ),
            (
                "X3^2",
                "4.70",
                1,
                Some("4.70"),
                Some("5.88"),
                Some("0.0458"),
            ),
            ("Residual", "5.59", 7, Some("0.7992"), None, None),
            // The paper prints 3.43; residual − pure error = 5.594 − 2.250 = 3.344, and its
            // printed MS 1.11 and F 1.98 agree with 3.344.
            (
                "Lack of fit",
                "3.344",
                3,
                Some("1.11"),
                Some("1.98"),
                Some("0.2590"),
            ),
            ("Pure error", "2.25", 4, Some("0.5625"), None, None),
            ("Sum", "95.40", 16, None, None, None),
        ],
    );
    let a = fit.anova();
    // Independent check of the split: pure error is the scatter of the 5 centre runs.
    let centre = [45.8, 45.96, 44.1, 45.54, 45.04];
    let m = centre.iter().sum::<f64>() / 5.0;
    let pe: f64 = centre.iter().map(|v| (v - m).powi(2)).sum();
    assert!((a.pure_error.as_ref().expect("pe").ss - pe).abs() < 1e-9);
    assert!((a.lack_of_fit.as_ref().expect("lof").ss + pe - a.residual.ss).abs() < 1e-9);
    assert!((a.model.ss + a.residual.ss - a.total.ss).abs() < 1e-9);
    // The intercept of a Box–Behnken quadratic is the centre mean.
    assert!((coef(&fit, "intercept") - m).abs() < 1e-9);
}

#[test]
fn table7_gives_eq12_with_x2_squared_0_0096_and_eq13() {
    let y1 = table7("tensile_force_n");
    let eq12 = [
        ("intercept", "1.83"),
        ("X1", "0.0054"),
        ("X2", "0.0451"),
        ("X3", "0.0252"),
        ("X1X2", "0.0015"),
        ("X1X3", "-0.0102"),
        ("X2X3", "0.0038"),
        ("X1^2", "0.0196"),
        // Eq. (12) prints 0.0196 for X2^2: the data give 0.0096 (a misprint).
        ("X2^2", "0.0096"),
        ("X3^2", "0.0184"),
    ];
    for (t, p) in eq12 {
        printed(&format!("Y1 {t}"), coef(&y1, t), p);
    }
    let y2 = table7("tensile_distance_mm");
    let eq13 = [
        ("intercept", "25.6"),
        ("X1", "1.8"),
        ("X2", "-0.8"),
        ("X3", "0.2"),
        ("X1X2", "-0.6"),
        ("X1X3", "1.0"),
        ("X2X3", "-1.0"),
        ("X1^2", "-5.1"),
        ("X2^2", "-7.9"),
        ("X3^2", "-5.1"),
    ];
    for (t, p) in eq13 {
        printed(&format!("Y2 {t}"), coef(&y2, t), p);
    }
}

#[test]
fn table7_gives_table8() {
    check_anova(
        &table7("tensile_force_n"),
        &[
            (
                "Model",
                "0.0259",
                9,
                Some("0.0029"),
                Some("5.78"),
                Some("0.0153"),
            ),
            (
                "X1",
                "0.0002",
                1,
                Some("0.0002"),
                Some("0.4640"),
                Some("0.5177"),
            ),
            (
                "X2",
                "0.0163",
                1,
                Some("0.0163"),
                Some("32.70"),
                Some("0.0007"),
            ),
            (
                "X3",
                "0.0051",
                1,
                Some("0.0051"),
                Some("10.24"),
                Some("0.0151"),
            ),
            ("X1X2", "0.000009", 1, None, Some("0.0181"), Some("0.8969")),
            (
                "X1X3",
                "0.0004",
                1,
                Some("0.0004"),
                Some("0.8436"),
                Some("0.3889"),
            ),
            (
                "X2X3",
                "0.0001",
                1,
                Some("0.0001"),
                Some("0.1129"),
                Some("0.7467"),
            ),
            (
                "X1^2",
                "0.0016",
                1,
                Some("0.0016"),
                Some("3.25"),
                Some("0.1146"),
            ),
            (
                "X2^2",
                "0.0004",
                1,
                Some("0.0004"),
                Some("0.7790"),
                Some("0.4067"),
            ),
            (
                "X3^2",
                "0.0014",
                1,
                Some("0.0014"),
                Some("2.85"),
                Some("0.1355"),
            ),
            ("Residual", "0.0035", 7, Some("0.0005"), None, None),
            (
                "Lack of fit",
                "0.0005",
                3,
                Some("0.0002"),
                Some("0.2285"),
                Some("0.8724"),
            ),
            ("Pure error", "0.0030", 4, Some("0.0007"), None, None),
            ("Sum", "0.0294", 16, None, None, None),
        ],
    );
    check_anova(
        &table7("tensile_distance_mm"),
        &[
            (
                "Model",
                "575.60",
                9,
                Some("63.96"),
                Some("8.91"),
                Some("0.0044"),
            ),
            (
                "X1",
                "25.92",
                1,
                Some("25.92"),
                Some("3.61"),
                Some("0.0991"),
            ),
            (
                "X2",
                "5.12",
                1,
                Some("5.12"),
                Some("0.7134"),
                Some("0.4262"),
            ),
            (
                "X3",
                "0.32",
                1,
                Some("0.32"),
                Some("0.0446"),
                Some("0.8388"),
            ),
            (
                "X1X2",
                "1.44",
                1,
                Some("1.44"),
                Some("0.2006"),
                Some("0.6677"),
            ),
            (
                "X1X3",
                "4.00",
                1,
                Some("4.00"),
                Some("0.5573"),
                Some("0.4797"),
            ),
            (
                "X2X3",
                "4.00",
                1,
                Some("4.00"),
                Some("0.5573"),
                Some("0.4797"),
            ),
            (
                "X1^2",
                "109.52",
                1,
                Some("109.52"),
                Some("15.26"),
                Some("0.0059"),
            ),
            // The paper prints p = 0.0006; F(1, 7) = 36.61 gives 0.000516.
            (
                "X2^2",
                "262.78",
                1,
                Some("262.78"),
                Some("36.61"),
                Some("0.0005"),
            ),
            (
                "X3^2",
                "109.52",
                1,
                Some("109.52"),
                Some("15.26"),
                Some("0.0059"),
            ),
            // The paper prints MS 7.37; 50.24 / 7 = 7.177.
            ("Residual", "50.24", 7, Some("7.18"), None, None),
            (
                "Lack of fit",
                "41.28",
                3,
                Some("13.76"),
                Some("6.14"),
                Some("0.0560"),
            ),
            ("Pure error", "8.96", 4, Some("2.24"), None, None),
            ("Sum", "625.84", 16, None, None, None),
        ],
    );
}

#[test]
fn paper_optimum_and_its_single_verification_run() {
    let fit = table3();
    // docs/physics.md App. A: Eq. (11) at the reported optimum predicts 44.45°, not 44.42°.
    let p = fit
        .predict_actual(&[0.855, 0.409, 0.126], 0.95, 1)
        .expect("predict");
    printed("Eq. 11 at the optimum", p.value, "44.45");
    let c = doe::confirm(
        &fit,
        &doe::coding::code_point(&fit.factors, &[0.855, 0.409, 0.126]),
        &[44.40],
        0.95,
    )
    .expect("confirm");
    assert!(c.within);
    // One run: ±t(0.975, 7)·√(MSE(1 + fᵀVf)), with MSE = 0.7992 — wider than ±2°, so a 0.05 %
    // match says little.
    assert!(c.pi[1] - c.pi[0] > 4.0, "{:?}", c.pi);
    let se = (fit.mse * (1.0 + (p.se_fit * p.se_fit / fit.mse))).sqrt();
    assert!((c.pi[1] - c.predicted - 2.364624252 * se).abs() < 1e-6);
    assert!(c.note.contains("single run"));
    // Three runs narrow the interval for their mean.
    let c3 = doe::confirm(
        &fit,
        &doe::coding::code_point(&fit.factors, &[0.855, 0.409, 0.126]),
        &[44.4, 44.9, 43.9],
        0.95,
    )
    .expect("confirm");
    assert!(c3.pi[1] - c3.pi[0] < c.pi[1] - c.pi[0]);
    // A mean far off the prediction is rejected.
    let bad = doe::confirm(&fit, &p_coded(&fit), &[48.0, 48.2, 47.9], 0.95).expect("confirm");
    assert!(!bad.within);
}

fn p_coded(fit: &Fit) -> Vec<f64> {
    doe::coding::code_point(&fit.factors, &[0.855, 0.409, 0.126])
}

#[test]
fn centre_point_diagnostic_on_table7() {
    let d = doe::centre_diagnostic(&table7("tensile_distance_mm")).expect("diagnostic");
    assert_eq!((d.centre_runs, d.other_runs), (5, 12));
    // Closed form: in a Box–Behnken design the step adjusted for linear and interaction terms
    // is the plain difference of means (those columns are orthogonal to the indicator).
    let edges = [
        13.6, 17.6, 10.4, 9.6, 18.4, 11.2, 17.6, 15.2, 12.8, 12.0, 13.6, 10.4,
    ];
    let edge_mean = edges.iter().sum::<f64>() / 12.0;
    assert!(
        (d.step - (25.6 - edge_mean)).abs() < 1e-9,
        "step {}",
        d.step
    );
    assert_eq!(d.centre_range, [24.0, 27.2]);
    assert_eq!(d.other_range, [9.6, 18.4]);
    assert!(d.offset_confounded_with_curvature);
    // The step is ~8 replicate SDs: sd of the centre runs = √2.24.
    let sd = 2.24f64.sqrt();
    assert!((d.step_in_replicate_sd.expect("sd") - d.step / sd).abs() < 1e-9);
    assert!(d.step_p.expect("p") < 0.001);
    // Most of the squared terms' SS is the centre step; the rest is not significant.
    assert!(d.curvature_share_explained_by_offset.expect("share") > 0.9);
    let beyond = d.curvature_beyond_offset.as_ref().expect("test");
    assert_eq!(beyond.df, 2);
    assert!(beyond.p > 0.05);
    assert!(d.verdict.contains("cannot tell curvature from an offset"));
    // Table 3's centre runs sit within replicate scatter of the step the edges imply.
    let d3 = doe::centre_diagnostic(&table3()).expect("diagnostic");
    assert!(d3.step_p.expect("p") > 0.05);
}
