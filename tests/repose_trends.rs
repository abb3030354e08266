//! Repose test on the tiny configuration (configs/repose_tiny.toml): the angle must rise with the
//! JKR surface energy and with the rolling friction, over three levels each, by more than the
//! replicate spread. Each level runs 3 seeds in parallel. Surface energy: the tiny
//! sample's rising pour. Rolling friction and the cohesionless literature check (Type C rolling):
//! the lifted-cylinder protocol on a 150 g sample (see [`rolling_levels`] for why the tiny pile
//! is too small for that trend). Run: `cargo test --release --test repose_trends`.

use demcal::lab::{RunContext, run_experiment};
use serde_json::{Value, json};
use std::sync::OnceLock;

fn tiny() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/repose_tiny.toml"
    ))
    .expect("tiny config");
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// The tiny pile of `configs/repose_tiny.toml` (rising pour): a cohesive sample in a cylinder this
/// small stands as a column when the cylinder is lifted, and a funnel this small jams.
fn tiny_pour() -> Value {
    tiny()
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
    // Measured 2026-12-21: 21.81 ± 2.37°, 30.16 ± 2.43°, 35.55 ± 0.92° (3 seeds each). Before the
    // rolling law saw the adhesive load, 0 / 0.4 / 0.8 J/m² through a tiny funnel gave only
    // 12.3 / 15.1 / 20.1°, and 0.855 made a plug.
    let levels = [0.0, 0.1, 0.2];
    let results: Vec<_> = levels
        .iter()
        .map(|&g| angles_of(tiny_pour(), &[("surface_energy_j_m2", json!(g))]))
        .collect();
    eprintln!(
        "surface energy {levels:?} → {:?}",
        results.iter().map(|r| (r.0, r.1)).collect::<Vec<_>>()
    );
    assert_rising("surface energy", &levels, &results);
}

/// Mean angle (°), its replicate sd (°) and the replicate angles at one level.
type LevelResult = (f64, f64, Vec<f64>);

/// The rolling-friction levels and their replicate angles, computed once and shared by the
/// rolling-friction trend and the cohesionless literature check (each level is 3 seeds).
///
/// The pile is larger than the tiny configuration (150 g instead of 50 g of 5 mm grains, ~870
/// grains in a 60 mm cylinder: heap ≈ 6 d tall on a ≈ 23 d base instead of 4 d on 15 d). On the
/// tiny pile the seed-to-seed scatter of the angle (sd 1–2.3°) was as large as the whole rise from
/// μ_r = 0.05 to 0.4 (the heap is too small for its exclusion zones, docs/physics.md §9.1: base ≥ 20–30 d),
/// and the old levels 0.02, 0.15, 0.4 sat on the plateau: with μ_s = 0.5 the angle saturates once
/// rolling is locked (measured on the tiny pile: 19.8°, 23.0°, 23.1°, 25.2°, 25.4° at μ_r = 0, 0.05,
/// 0.1, 0.2, 0.4), so 0.15 → 0.4 is a small step by physics, not by noise. The levels 0, 0.1, 0.3
/// span the rising part of the curve.
fn rolling_levels() -> &'static [(f64, LevelResult)] {
    static CELL: OnceLock<Vec<(f64, LevelResult)>> = OnceLock::new();
    CELL.get_or_init(|| {
        ROLLING_LEVELS
            .iter()
            .map(|&m| {
                let mut spec = tiny();
                spec["method"] = json!("cylinder");
                spec["sample_mass_g"] = json!(150.0);
                spec["cylinder"]["diameter_mm"] = json!(60.0);
                spec["soil"]["rolling_model"] = json!("epsd");
                (
                    m,
                    angles_of(
                        spec,
                        &[
                            ("rolling_friction", json!(m)),
                            ("surface_energy_j_m2", json!(0.0)),
                            ("static_friction", json!(0.5)),
                        ],
                    ),
                )
            })
            .collect()
    })
}

const ROLLING_LEVELS: [f64; 3] = [0.0, 0.1, 0.3];

#[test]
fn angle_rises_with_rolling_friction() {
    let levels = rolling_levels();
    eprintln!(
        "rolling friction {ROLLING_LEVELS:?} → {:?}",
        levels
            .iter()
            .map(|(_, r)| (r.0, r.1, r.2.clone()))
            .collect::<Vec<_>>()
    );
    let results: Vec<_> = levels.iter().map(|(_, r)| r.clone()).collect();
    assert_rising("rolling friction", &ROLLING_LEVELS, &results);
}

/// A cohesionless pile of spheres with glass-bead-like friction (sliding 0.5, Type C rolling 0.1)
/// must stand at an angle within the range measured for glass beads, about 20–30° (Al-Hashemi &
/// Al-Amoudi 2018, "A review on the angle of repose of granular materials", Powder Technology 330,
/// 397–417 — the review the Korla paper cites for its repose test); the bounds are widened by 2°
/// for the small heap's scatter. Rolling friction 0 must stand clearly lower: spheres without
/// rolling resistance flatten (docs/physics.md §2, Wensrich & Katterfeld 2012).
#[test]
fn cohesionless_pile_stands_in_the_literature_range() {
    let levels = rolling_levels();
    let (_, (m0, s0, a0)) = &levels[0];
    let (mu, (m, s, a)) = &levels[1];
    assert_eq!(*mu, 0.1);
    eprintln!(
        "cohesionless μs 0.5 μr 0.1 → {m:.2}° ± {s:.2}° {a:?}; μr 0 → {m0:.2}° ± {s0:.2}° {a0:?}"
    );
    assert!(
        (18.0..=32.0).contains(m),
        "cohesionless angle {m:.2}° outside 18–32° ({a:?})"
    );
    assert!(
        m - m0 > s + s0,
        "rolling friction 0.1 ({m:.2}°) should stand above 0 ({m0:.2}°)"
    );
}
