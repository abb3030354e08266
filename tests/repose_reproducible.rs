//! Same spec and seed ⇒ the same result bit for bit; another seed ⇒ another heap. Also the result
//! carries the provenance and the fields other tools read, and bad input is refused with the field.

use demcal::lab::{RunContext, run_experiment, validate_spec};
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

#[test]
fn same_seed_same_heap_other_seed_other_heap() {
    let spec = tiny();
    let a = run_experiment(&spec, &RunContext::serial()).expect("run a");
    let b = run_experiment(&spec, &RunContext::serial()).expect("run b");
    for key in [
        "angle_deg",
        "angles_deg",
        "angle_sd_deg",
        "settle_time_s",
        "steps",
        "profile",
        "input_hash",
    ] {
        assert_eq!(a[key], b[key], "{key} differs between identical runs");
    }
    for key in [
        "angle_deg",
        "angles_deg",
        "angle_sd_deg",
        "particles",
        "settle_time_s",
        "seed",
        "input_hash",
        "engine_version",
    ] {
        assert!(
            a.get(key).is_some_and(|v| !v.is_null()),
            "result lacks {key}"
        );
    }
    assert_eq!(a["angles_deg"].as_array().map(|v| v.len()), Some(8));
    assert!(
        a["at_rest"].as_bool().expect("at_rest"),
        "tiny pile must come to rest: {:?}",
        a["warnings"]
    );
    let mut other = spec.clone();
    other["seed"] = json!(2);
    let c = run_experiment(&other, &RunContext::serial()).expect("run c");
    assert_ne!(a["angle_deg"], c["angle_deg"]);
    assert_ne!(a["input_hash"], c["input_hash"]);
    let svg = demcal::lab::plot_svg(demcal::lab::ExperimentKind::Repose, &a)
        .expect("a pile profile plot");
    assert!(svg.contains("Angle of repose"));
}

#[test]
fn bad_input_names_the_field() {
    let cases: [(&str, Value, &str); 6] = [
        ("soil", json!({"restitution": 1.5}), "soil.restitution"),
        ("soil", json!({"layer": "0-40"}), "soil.layer"),
        (
            "pour",
            json!({"stream_diameter_mm": 5.0}),
            "pour.stream_diameter_mm",
        ),
        ("angle", json!({"sectors": 4}), "angle.sectors"),
        ("sample_mass_g", json!(-1.0), "sample_mass_g"),
        ("fuunel", json!({}), "fuunel"),
    ];
    for (key, value, field) in cases {
        let mut spec = tiny();
        spec[key] = value;
        let e = validate_spec(&spec)
            .expect_err("must be refused")
            .to_string();
        assert!(
            e.contains(field),
            "error for {key} should name {field}: {e}"
        );
    }
    assert!(validate_spec(&tiny()).is_ok());
}

/// A cohesionless run gives exactly the numbers it gave before the rolling law learned about
/// adhesion (main at 2f0bf7a, measured 2026-12-21): the JKR fix must not touch the Hertz path.
/// Lifted cylinder, 50 g of 5 mm grains, γ = 0, one thread, EPSD and CDT.
#[test]
fn cohesionless_heaps_are_bit_identical_to_the_reference_commit() {
    for (model, reference_deg) in [("epsd", 25.874507317717658), ("cdt", 29.415686146189074)] {
        let mut spec = tiny();
        spec["method"] = json!("cylinder");
        spec["threads"] = json!(1);
        spec["soil"]["surface_energy_j_m2"] = json!(0.0);
        spec["soil"]["rolling_model"] = json!(model);
        let out = run_experiment(&spec, &RunContext::serial()).expect("runs");
        let angle = out["angle_deg"].as_f64().expect("angle");
        assert_eq!(
            angle.to_bits(),
            f64::to_bits(reference_deg),
            "{model}: {angle} vs the reference {reference_deg}"
        );
    }
}
