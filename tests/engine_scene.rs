//! The scene runner: validation errors name the field; a small scene runs and reports.

use demcal::lab::{self, LabError, RunContext};
use serde_json::{Value, json};

fn base() -> Value {
    json!({
        "experiment": "scene",
        "seed": 3,
        "duration_s": 0.02,
        "time_step_fraction": 0.2,
        "materials": { "a": { "density_kg_m3": 2500.0, "shear_modulus_pa": 1e7, "poisson": 0.3 } },
        "interactions": [ { "pair": ["a", "a"], "restitution": 0.5, "static_friction": 0.5 } ],
        "particles": [
            { "material": "a", "radius_m": 0.001, "position_m": [0.0, 0.0, 0.001] },
            { "material": "a", "radius_m": 0.001, "position_m": [0.0, 0.0, 0.004], "velocity_m_s": [0.0, 0.0, -0.2] }
        ],
        "walls": [ { "shape": "plane", "material": "a", "point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0] } ],
        "probes": [ { "kind": "particle", "index": 1, "every_s": 0.005 }, { "kind": "wall", "index": 0, "every_s": 0.01 } ]
    })
}

fn field_of(spec: &Value) -> String {
    match lab::validate_spec(spec) {
        Err(LabError::Invalid { field, .. }) => field,
        other => panic!("expected an invalid-input error, got {other:?}"),
    }
}

#[test]
fn invalid_scenes_name_the_field() {
    let mut s = base();
    s["interactions"][0]["restitution"] = json!(1.5);
    assert_eq!(field_of(&s), "interactions[0].restitution");
    let mut s = base();
    s["materials"]["a"]["poisson"] = json!(0.5);
    assert_eq!(field_of(&s), "materials.a.poisson");
    let mut s = base();
    s["particles"][1]["radius_m"] = json!(0.0);
    assert_eq!(field_of(&s), "particles[1].radius_m");
    let mut s = base();
    s["particles"][1]["material"] = json!("b");
    assert_eq!(field_of(&s), "particles[1].material");
    let mut s = base();
    s["particles"][1]["position_m"] = json!([0.0, 0.0, 0.0028]);
    assert_eq!(field_of(&s), "particles[0]");
    let mut s = base();
    s["materials"]["b"] =
        json!({ "density_kg_m3": 2500.0, "shear_modulus_pa": 1e7, "poisson": 0.3 });
    s["walls"][0]["material"] = json!("b");
    assert_eq!(field_of(&s), "interactions");
    let mut s = base();
    s["probes"][0]["index"] = json!(2);
    assert_eq!(field_of(&s), "probes[0].index");
    let mut s = base();
    s["duration"] = json!(1.0);
    assert_eq!(field_of(&s), "duration");
}

#[test]
fn a_small_scene_runs_and_reports_probes_and_provenance() {
    let spec = base();
    let r = lab::run_experiment(&spec, &RunContext::serial()).unwrap();
    assert_eq!(r["particles"].as_array().unwrap().len(), 2);
    let dt = r["time_step_s"].as_f64().unwrap();
    assert_eq!(r["steps"].as_u64().unwrap(), (0.02 / dt).round() as u64);
    let p = &r["probes"][0];
    let n = p["t_s"].as_array().unwrap().len();
    assert!(n >= 4, "{n} probe samples");
    assert_eq!(p["force_n"].as_array().unwrap().len(), n);
    assert_eq!(r["seed"], 3);
    assert_eq!(r["input_hash"], demcal::provenance::input_hash(&spec));
    assert_eq!(r["engine_version"], demcal::provenance::ENGINE_VERSION);
    // Same input, same numbers.
    let again = lab::run_experiment(&spec, &RunContext::serial()).unwrap();
    assert_eq!(r["particles"], again["particles"]);
}

#[test]
fn an_explicit_time_step_above_the_stable_limit_is_rejected_naming_the_field() {
    let mut s = base();
    s.as_object_mut().unwrap().remove("time_step_fraction");
    s["time_step_s"] = json!(1e-3);
    assert_eq!(field_of(&s), "time_step_s");
    // The Rayleigh step of these 1 mm spheres is ≈ 5.4e-5 s (docs/physics.md §5.2): the limit is
    // 0.4 × that ≈ 2.1e-5 s, so 1e-3 s is rejected and 1e-7 s runs.
    s["time_step_s"] = json!(1e-7);
    s["duration_s"] = json!(1e-5);
    let r = lab::run_experiment(&s, &RunContext::serial()).unwrap();
    assert_eq!(r["time_step_s"].as_f64().unwrap(), 1e-7);
    assert_eq!(r["steps"].as_u64().unwrap(), 100);
}

#[test]
fn a_wall_probe_reports_the_weight_of_a_resting_sphere() {
    let mut s = base();
    s["particles"] =
        json!([{ "material": "a", "radius_m": 0.001, "position_m": [0.0, 0.0, 0.001] }]);
    s["probes"] = json!([
        { "kind": "wall", "index": 0, "every_s": 0.01 },
        { "kind": "particle", "index": 0, "every_s": 0.01 }
    ]);
    s["duration_s"] = json!(0.05);
    let r = lab::run_experiment(&s, &RunContext::serial()).unwrap();
    let weight = 4.0 / 3.0 * std::f64::consts::PI * 1e-9 * 2500.0 * 9.81;
    let last = |p: &Value| -> Vec<f64> {
        let f = p["force_n"].as_array().unwrap();
        f[f.len() - 1]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    // Force on the wall: the weight pushing down; on the particle: the floor pushing up.
    let wall = last(&r["probes"][0]);
    let particle = last(&r["probes"][1]);
    assert!(r["probes"][0]["t_s"].as_array().unwrap().len() >= 5);
    assert!(
        (wall[2] + weight).abs() < 1e-3 * weight,
        "wall {wall:?}, weight {weight}"
    );
    assert!(
        (particle[2] - weight).abs() < 1e-3 * weight,
        "particle {particle:?}"
    );
    assert!(wall[0].abs() < 1e-9 && wall[1].abs() < 1e-9);
}

/// Spheres of the LAMMPS-settled bed (`tests/data/lammps_settled_bottom.csv`) as explicit scene
/// particles, in the bench box.
fn settled_bed_scene() -> (Value, f64) {
    let text = include_str!("data/lammps_settled_bottom.csv");
    let grains: Vec<[f64; 4]> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('x'))
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    let mut worst: f64 = 0.0;
    for (a, p) in grains.iter().enumerate() {
        for q in &grains[a + 1..] {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            worst = worst.max((p[3] + q[3] - d) / p[3].min(q[3]));
        }
    }
    let particles: Vec<Value> = grains
        .iter()
        .map(|g| json!({ "material": "soil", "radius_m": g[3], "position_m": [g[0], g[1], g[2]] }))
        .collect();
    let wall = |p: [f64; 3], n: [f64; 3]| json!({ "shape": "plane", "material": "soil", "point_m": p, "normal": n });
    let spec = json!({
        "experiment": "scene",
        "duration_s": 0.002,
        "time_step_s": 2e-5,
        "materials": { "soil": { "density_kg_m3": 2600.0, "shear_modulus_pa": 1e7, "poisson": 0.3 } },
        "interactions": [ { "pair": ["soil", "soil"], "restitution": 0.4, "static_friction": 0.5 } ],
        "particles": particles,
        "walls": [
            wall([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            wall([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            wall([0.08, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            wall([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            wall([0.0, 0.08, 0.0], [0.0, -1.0, 0.0]),
        ],
    });
    (spec, worst)
}

/// A packing settled in another code carries its equilibrium overlaps (here up to 1.9 % of a
/// radius, 121 contacts above 1 %; the old fixed limit of 1 % refused it): it is accepted under the
/// default limit and runs.
#[test]
fn a_packing_settled_in_lammps_is_accepted_with_its_equilibrium_overlaps() {
    let (spec, worst) = settled_bed_scene();
    assert!(
        worst > 0.01 && worst < lab::scene::DEFAULT_MAX_INITIAL_OVERLAP,
        "the bed's largest overlap is {worst}"
    );
    let out = lab::run_experiment(&spec, &RunContext::serial()).expect("the settled bed runs");
    // The bed was cut from under 8 800 more grains, so it springs back a little; it must not
    // explode (a 20 % overlap would launch grains at metres per second).
    let top = out["particles"]
        .as_array()
        .expect("particles")
        .iter()
        .map(|p| p["position_m"][2].as_f64().expect("z"))
        .fold(0.0, f64::max);
    assert!(
        top < 0.0125,
        "the bed stays a bed: highest centre at z = {top} m (was 0.0118)"
    );
}

/// The limit is configurable within its documented range, and a stricter one refuses the bed
/// naming a particle.
#[test]
fn the_initial_overlap_limit_is_configurable_and_range_checked() {
    let (mut spec, _) = settled_bed_scene();
    spec["max_initial_overlap"] = json!(0.01);
    assert!(field_of(&spec).starts_with("particles["));
    spec["max_initial_overlap"] = json!(0.2);
    assert_eq!(field_of(&spec), "max_initial_overlap");
    spec["max_initial_overlap"] = json!(-0.01);
    assert_eq!(field_of(&spec), "max_initial_overlap");
}

/// A particle placed inside another (20 % of its radius) is refused under any allowed limit,
/// with both particles named.
#[test]
fn a_twenty_percent_overlap_is_refused_naming_the_particles() {
    let mut s = base();
    s["particles"][1]["position_m"] = json!([0.0, 0.0, 0.0028]);
    s["max_initial_overlap"] = json!(lab::scene::MAX_INITIAL_OVERLAP_RANGE.end());
    match lab::validate_spec(&s) {
        Err(LabError::Invalid { field, message }) => {
            assert_eq!(field, "particles[0]");
            assert!(
                message.contains("particles[1]") && message.contains("20.000 %"),
                "{message}"
            );
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
}
