//! Repose test on the tiny configuration (configs/repose_tiny.toml): the angle must rise with the
//! JKR surface energy and with the rolling friction, over three levels each, by more than the
//! replicate spread (issue #4). Each level runs 3 seeds in parallel. The tiny configuration uses
//! the lifted-cylinder protocol; the cohesionless case is checked against the literature range.

use demcal::lab::{RunContext, run_experiment};
use serde_json::{Value, json};

fn tiny() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/repose_tiny.toml"
    ))
    .expect("tiny config");
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// The tiny pile poured through a small funnel instead of the lifted cylinder: a cohesive sample
/// in a cylinder this small stands as a column when the cylinder is lifted, so cohesion is tested
/// with the paper's funnel protocol.
fn tiny_funnel() -> Value {
    let mut spec = tiny();
    spec["method"] = json!("funnel");
    spec["funnel"] = json!({"top_diameter_mm": 80.0, "outlet_diameter_mm": 35.0, "height_mm": 40.0, "outlet_height_mm": 45.0});
    spec
}

/// Mean and sample sd of the replicate angles for one soil override.
fn angles(soil: &[(&str, Value)]) -> (f64, f64, Vec<f64>) {
    angles_of(tiny(), soil)
}

fn angles_of(mut spec: Value, soil: &[(&str, Value)]) -> (f64, f64, Vec<f64>) {
    for (k, v) in soil {
        spec["soil"][*k] = v.clone();
    }
    spec["replicates"] = json!(3);
    let out = run_experiment(&spec, &RunContext::serial()).expect("repose runs");
    let a: Vec<f64> = out["angles_deg"]
        .as_array()
        .expect("replicate angles")
        .iter()
        .map(|v| v.as_f64().expect("angle"))
        .collect();
    (
        out["summary"]["angle_deg"]["mean"].as_f64().expect("mean"),
        out["summary"]["angle_deg"]["sd"].as_f64().expect("sd"),
        a,
    )
}

fn assert_rising(name: &str, levels: &[f64], results: &[(f64, f64, Vec<f64>)]) {
    for k in 1..results.len() {
        let (m0, s0, a0) = &results[k - 1];
        let (m1, s1, a1) = &results[k];
        assert!(
            m1 - m0 > s0 + s1,
            "{name}: angle at {} = {m1:.2}° ({a1:?}) is not above the angle at {} = {m0:.2}° ({a0:?}) by more than the replicate spread {:.2}°",
            levels[k],
            levels[k - 1],
            s0 + s1
        );
    }
}

#[test]
fn angle_rises_with_surface_energy() {
    let levels = [0.0, 0.4, 0.8];
    let results: Vec<_> = levels
        .iter()
        .map(|&g| angles_of(tiny_funnel(), &[("surface_energy_j_m2", json!(g))]))
        .collect();
    eprintln!(
        "surface energy {levels:?} → {:?}",
        results.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>()
    );
    assert_rising("surface energy", &levels, &results);
}

#[test]
fn angle_rises_with_rolling_friction() {
    let levels = [0.02, 0.15, 0.4];
    let results: Vec<_> = levels
        .iter()
        .map(|&m| {
            angles(&[
                ("rolling_friction", json!(m)),
                ("surface_energy_j_m2", json!(0.0)),
            ])
        })
        .collect();
    eprintln!(
        "rolling friction {levels:?} → {:?}",
        results.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>()
    );
    assert_rising("rolling friction", &levels, &results);
}

/// A cohesionless pile of spheres with glass-bead-like friction (sliding 0.5, Type C rolling 0.1)
/// must stand at an angle within the range measured for glass beads, about 20–30° (Al-Hashemi &
/// Al-Amoudi 2018, "A review on the angle of repose of granular materials", Powder Technology 330,
/// 397–417 — the review the Korla paper cites for its repose test); the bounds are widened by 2°
/// for the tiny heap's scatter. Rolling friction 0 must stand clearly lower: spheres without
/// rolling resistance flatten (physics.md §2, Wensrich & Katterfeld 2012).
#[test]
fn cohesionless_pile_stands_in_the_literature_range() {
    let (m, s, a) = angles(&[
        ("surface_energy_j_m2", json!(0.0)),
        ("rolling_friction", json!(0.1)),
        ("static_friction", json!(0.5)),
    ]);
    eprintln!("cohesionless μs 0.5 μr 0.1 → {m:.2}° ± {s:.2}° {a:?}");
    assert!(
        (18.0..=32.0).contains(&m),
        "cohesionless angle {m:.2}° outside 18–32° ({a:?})"
    );
    let (m0, s0, a0) = angles(&[
        ("surface_energy_j_m2", json!(0.0)),
        ("rolling_friction", json!(0.0)),
        ("static_friction", json!(0.5)),
    ]);
    eprintln!("cohesionless μs 0.5 μr 0 → {m0:.2}° ± {s0:.2}° {a0:?}");
    assert!(
        m - m0 > s + s0,
        "rolling friction 0.1 ({m:.2}°) should stand above 0 ({m0:.2}°)"
    );
}
