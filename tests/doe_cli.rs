//! `demcal fit` end to end: JSON matching the reference file, the text table, the optimum, and
//! the contour plot.

use std::process::Command;

use serde_json::Value;

fn data(file: &str) -> String {
    format!("{}/tests/data/paper/{file}", env!("CARGO_MANIFEST_DIR"))
}

fn demcal(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args(args)
        .output()
        .expect("run demcal");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const T3_FACTORS: &str = "surface_energy_j_m2,restitution,kinetic_friction";

#[test]
fn json_matches_reference_entry() {
    let (ok, out, err) = demcal(&[
        "fit",
        &data("table3_bbd_soil_0_50.csv"),
        "--factors",
        T3_FACTORS,
        "--responses",
        "angle_of_repose_deg",
    ]);
    assert!(ok, "{err}");
    let ours: Value = serde_json::from_str(&out).expect("json");
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(data("reference_fits.json")).expect("ref"))
            .expect("json");
    let r = &reference[0];
    assert_eq!(ours["file"], r["file"]);
    let got = &ours["responses"]["angle_of_repose_deg"];
    let want = &r["responses"]["angle_of_repose_deg"];
    for key in ["r2", "adj_r2", "pred_r2", "press", "cv_percent"] {
        let (a, b) = (
            got[key].as_f64().expect("ours"),
            want[key].as_f64().expect("ref"),
        );
        assert!((a - b).abs() <= 1e-4 * b.abs(), "{key}: {a} vs {b}");
    }
    assert!((got["lack_of_fit"]["ss"].as_f64().expect("lof") - 3.344275).abs() < 1e-5);
    // Term order follows the model (intercept, linear, interactions, squares).
    let terms: Vec<&String> = got["coded_coefficients"]
        .as_object()
        .expect("obj")
        .keys()
        .collect();
    assert_eq!(terms.len(), 10);
    assert!(out.find("\"X1^2\"").expect("X1^2") > out.find("\"X2X3\"").expect("X2X3"));
    for key in ["seed", "input_hash", "engine_version"] {
        assert!(ours.get(key).is_some(), "missing {key}");
    }
    // Same input, same hash.
    let (_, again, _) = demcal(&[
        "fit",
        &data("table3_bbd_soil_0_50.csv"),
        "--factors",
        T3_FACTORS,
        "--responses",
        "angle_of_repose_deg",
    ]);
    assert_eq!(out, again);
}

#[test]
fn table_optimum_and_plot() {
    let svg = tempfile::NamedTempFile::new().expect("tmp");
    let svg_path = svg.path().to_string_lossy().to_string();
    let (ok, out, err) = demcal(&[
        "fit",
        &data("table3_bbd_soil_0_50.csv"),
        "--factors",
        T3_FACTORS,
        "--responses",
        "angle_of_repose_deg",
        "--table",
        "--optimize",
        "angle_of_repose_deg=44.42",
        "--plot",
        "X1,X2",
        "--out",
        &svg_path,
    ]);
    assert!(ok, "{err}");
    for needle in [
        "Lack of fit",
        "Pure error",
        "Cor total",
        "Optimum (desirability 1.0000)",
        "most of the design box",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    let svg = std::fs::read_to_string(&svg_path).expect("svg");
    assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("optimum") && svg.contains("X1 surface_energy_j_m2"));
}

#[test]
fn bad_arguments_are_named() {
    let (ok, _, err) = demcal(&[
        "fit",
        &data("table3_bbd_soil_0_50.csv"),
        "--factors",
        "nope,restitution",
        "--responses",
        "angle_of_repose_deg",
    ]);
    assert!(!ok && err.contains("`nope` not found"), "{err}");
    let (ok, _, err) = demcal(&[
        "fit",
        &data("table3_bbd_soil_0_50.csv"),
        "--factors",
        T3_FACTORS,
        "--responses",
        "angle_of_repose_deg",
        "--optimize",
        "angle=44",
    ]);
    assert!(
        !ok && err.contains("--optimize: `angle` is not one of the responses"),
        "{err}"
    );
}
