//! The virtual tensile test on a small coarse strip (30 × 10 × 0.8 mm at h = 4, 108 particles):
//! initial slope against the lattice's closed form and proportional to S_n, fracture disconnects
//! the jaws and the jaw force then decays, seed reproducibility, the quasi-static check, the
//! anisotropy mechanism through `direction`, replicates, and the JSON/plot contract.

use demcal::lab::{ExperimentKind, RunContext, plot_svg, run_experiment, tensile, validate_spec};
use serde_json::{Value, json};

fn small(extra: Value) -> Value {
    let mut spec = json!({
        "experiment": "tensile",
        "seed": 3,
        "h": 4.0,
        "speedup": 200.0,
        "sheet": {"length_mm": 30.0, "width_mm": 10.0},
        "bond": {
            "normal_stiffness_n_m3": 5.0e8,
            "shear_stiffness_n_m3": 5.0e8,
            "critical_normal_stress_pa": 1.0e5,
            "critical_shear_stress_pa": 1.0e5,
            "strength_cv": 0.03
        }
    });
    merge(&mut spec, extra);
    spec
}

fn merge(a: &mut Value, b: Value) {
    match (a, b) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in b {
                merge(a.entry(k).or_insert(Value::Null), v);
            }
        }
        (a, b) => *a = b,
    }
}

fn run(spec: &Value) -> Value {
    run_experiment(spec, &RunContext::serial()).expect("tensile run")
}

fn f(v: &Value, key: &str) -> f64 {
    v.get(key)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn initial_slope_matches_lattice_and_scales_with_normal_stiffness() {
    let elastic = json!({"max_displacement_mm": 2.0, "bond": {"critical_normal_stress_pa": 1e9, "critical_shear_stress_pa": 1e9}});
    let a = run(&small(elastic.clone()));
    let mut doubled = elastic;
    merge(
        &mut doubled,
        json!({"bond": {"normal_stiffness_n_m3": 1.0e9}}),
    );
    let b = run(&small(doubled));
    let (ka, kb) = (
        f(&a, "initial_stiffness_n_mm"),
        f(&b, "initial_stiffness_n_mm"),
    );
    assert!(
        (kb / ka - 2.0).abs() < 0.03 * 2.0,
        "slope ratio {}",
        kb / ka
    );
    // Square lattice at h = 4: 6 rows × 1 layer of chains, 18 columns of which 3 are clamped at
    // each end (13 bonds in series); K_n = S_n/h · c · π(h R_B)² with section factor c.
    let c = 10.0 * 0.8 / (6.0 * 1.6 * 1.6);
    let k_bond = 5.0e8 / 4.0 * c * std::f64::consts::PI * (4.0 * 0.243e-3f64).powi(2);
    let expected = 6.0 * k_bond / 13.0 * 1e-3;
    assert!(
        (ka - expected).abs() < 0.01 * expected,
        "slope {ka} N/mm, lattice {expected} N/mm"
    );
    // docs/physics.md §7.2 cross-check: in quasi-static loading the force through every transverse
    // section is the same, so the lower jaw's reaction equals the upper jaw's pull.
    let up: Vec<f64> = serde_json::from_value(a["curve"]["force_n"].clone()).unwrap();
    let low: Vec<f64> = serde_json::from_value(a["curve"]["lower_force_n"].clone()).unwrap();
    let f_end = *up.last().unwrap();
    assert!(f_end > 0.0);
    let worst = up
        .iter()
        .zip(&low)
        .skip(up.len() / 4)
        .map(|(u, l)| (u - l).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 1e-3 * f_end,
        "upper and lower jaw forces differ by {worst} N (final pull {f_end} N)"
    );
    let warnings = a["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap_or("").contains("did not fracture")),
        "{warnings:?}"
    );
    assert_eq!(a["tensile_distance_mm"], Value::Null);
}

#[test]
fn fracture_disconnects_the_jaws_and_the_force_decays() {
    // Bond dashpots (ζ = 0.5) let the fragments settle; EDEM's undamped bonds ring (pitfall 6).
    let r = run(&small(
        json!({"post_break_mm": 8.0, "bond": {"damping_ratio": 0.5}}),
    ));
    let peak = f(&r, "peak_force_n");
    let d = f(&r, "tensile_distance_mm");
    assert!(d > 0.5 * f(&r, "displacement_at_peak_mm"));
    let curve = &r["curve"];
    let u: Vec<f64> = serde_json::from_value(curve["displacement_mm"].clone()).unwrap();
    let up: Vec<f64> = serde_json::from_value(curve["force_n"].clone()).unwrap();
    let low: Vec<f64> = serde_json::from_value(curve["lower_force_n"].clone()).unwrap();
    // Median over the late samples: detached particles still hit the clamps now and then (short
    // Hertz spikes), but no load path remains.
    let median = |xs: &[f64]| {
        let mut v: Vec<f64> = xs
            .iter()
            .zip(&u)
            .filter(|(_, x)| **x > d + 4.0)
            .map(|(f, _)| f.abs())
            .collect();
        assert!(v.len() > 10);
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(
        median(&up) < 0.05 * peak,
        "upper jaw {} N, peak {peak} N",
        median(&up)
    );
    assert!(
        median(&low) < 0.05 * peak,
        "lower jaw {} N, peak {peak} N",
        median(&low)
    );
    assert!(f(&r, "post_fracture_force_ratio") < 0.05);
    let broken: Vec<u64> = serde_json::from_value(curve["broken_bonds"].clone()).unwrap();
    assert!(
        broken.windows(2).all(|w| w[0] <= w[1]),
        "broken-bond count never decreases"
    );
    assert!(*broken.last().unwrap() > 0);
}

#[test]
fn same_seed_same_numbers_any_thread_count_other_seed_differs() {
    let spec = small(json!({"post_break_mm": 0.5}));
    let a = run(&spec);
    let b = run_experiment(&spec, &RunContext::new(2, None, None)).unwrap();
    for key in [
        "peak_force_n",
        "tensile_distance_mm",
        "initial_stiffness_n_mm",
        "input_hash",
        "seed",
        "curve",
    ] {
        assert_eq!(a[key], b[key], "{key} differs between runs");
    }
    let c = run(&small(json!({"post_break_mm": 0.5, "seed": 4})));
    assert_ne!(a["peak_force_n"], c["peak_force_n"]);
    assert_ne!(a["input_hash"], c["input_hash"]);
    assert_eq!(
        a["engine_version"],
        json!(demcal::provenance::ENGINE_VERSION)
    );
}

#[test]
fn quasi_static_check_flags_a_too_fast_pull() {
    let ok = run(&small(json!({"post_break_mm": 0.5})));
    assert_eq!(
        ok["quasi_static"],
        json!(true),
        "{}",
        ok["kinetic_to_strain_energy_ratio"]
    );
    let fast = run(&small(json!({"post_break_mm": 0.5, "speedup": 3000.0})));
    assert_eq!(fast["quasi_static"], json!(false));
    assert!(f(&fast, "kinetic_to_strain_energy_ratio") > 0.01);
    let warnings = fast["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap_or("").contains("not quasi-static")),
        "{warnings:?}"
    );
}

#[test]
fn anisotropy_changes_strength_with_the_pulled_direction() {
    let a = 0.2;
    let md = run(&small(
        json!({"post_break_mm": 0.5, "bond": {"anisotropy": a, "strength_cv": 0.0}}),
    ));
    let td = run(&small(
        json!({"post_break_mm": 0.5, "direction": "transverse", "bond": {"anisotropy": a, "strength_cv": 0.0}}),
    ));
    let base = run(&small(
        json!({"post_break_mm": 0.5, "bond": {"strength_cv": 0.0}}),
    ));
    let (pm, pt, p0) = (
        f(&md, "peak_force_n"),
        f(&td, "peak_force_n"),
        f(&base, "peak_force_n"),
    );
    assert!(
        (pm / p0 - (1.0 + a)).abs() < 0.03 * (1.0 + a),
        "machine {pm} vs isotropic {p0}"
    );
    assert!(
        (pt / p0 - (1.0 - a)).abs() < 0.03 * (1.0 - a),
        "transverse {pt} vs isotropic {p0}"
    );
    assert!(
        (f(&md, "initial_stiffness_n_mm") / f(&base, "initial_stiffness_n_mm") - 1.0).abs() < 1e-9,
        "anisotropy changes strength only"
    );
}

#[test]
fn replicates_report_mean_sd_and_interval() {
    let r = run(&small(json!({"replicates": 3, "post_break_mm": 0.5})));
    let s = &r["summary"]["peak_force_n"];
    assert_eq!(s["n"], json!(3));
    let peaks: Vec<f64> = r["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| f(x, "peak_force_n"))
        .collect();
    let mean = peaks.iter().sum::<f64>() / 3.0;
    assert!((f(s, "mean") - mean).abs() < 1e-12);
    assert!((f(&r, "peak_force_n") - mean).abs() < 1e-12);
    let ci: Vec<f64> = serde_json::from_value(s["ci95"].clone()).unwrap();
    assert!(ci[0] < mean && mean < ci[1]);
    assert_eq!(r["runs"][1]["seed"], json!(4));
}

#[test]
fn result_json_and_plot_contract() {
    let spec = small(json!({"post_break_mm": 0.5}));
    assert_eq!(validate_spec(&spec).unwrap(), ExperimentKind::Tensile);
    let r = run(&spec);
    for key in [
        "peak_force_n",
        "tensile_distance_mm",
        "seed",
        "input_hash",
        "engine_version",
        "kinetic_to_strain_energy_ratio",
    ] {
        assert!(r.get(key).is_some_and(|v| !v.is_null()), "{key}");
    }
    assert_eq!(
        r["input_hash"],
        json!(demcal::provenance::input_hash(&spec))
    );
    let n = r["curve"]["displacement_mm"].as_array().unwrap().len();
    assert!(n >= 200, "{n} samples");
    assert_eq!(r["curve"]["force_n"].as_array().unwrap().len(), n);
    assert_eq!(r["curve"]["broken_bonds"].as_array().unwrap().len(), n);
    let svg = plot_svg(ExperimentKind::Tensile, &r).expect("a tensile result has a plot");
    assert!(svg.starts_with("<?xml") && svg.contains("jaw displacement"));
    let e = validate_spec(&small(json!({"bond": {"viscosity_pa_s": -1.0}}))).unwrap_err();
    assert!(e.to_string().contains("bond.viscosity_pa_s"), "{e}");
    assert!(
        tensile::parse_spec(&small(
            json!({"speed_mm_s": 50.0, "direction": "transverse"})
        ))
        .is_ok()
    );
}

/// Resolution study (docs/physics.md §6; docs/film.md §6): the
/// default `configs/tensile.toml` at h = 1 (the paper's r = 0.2 mm: 15 000 particles, 37 100
/// bonds, ~2·10⁵ steps, tens of minutes of CPU), 2 and 4 with the same seed and the same h = 1
/// bond parameters (§6 scaling and the section factor applied inside the experiment). Asserts the
/// target (docs/film.md §6): the default configuration's peak force lies within 3 % of the paper-resolution
/// result. Heavy, so ignored by default:
/// `cargo test --release --test film_tensile -- --ignored resolution_study --nocapture`
/// (`DEMCAL_STUDY_H="1,2,4"` chooses the resolutions; h = 1 must be among them).
#[test]
#[ignore]
fn resolution_study_default_config_within_3_percent_of_paper_resolution() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/tensile.toml");
    let spec = demcal::lab::spec::read_spec_file(&path).expect("configs/tensile.toml");
    let default_h = f(&spec, "h");
    let hs: Vec<f64> = std::env::var("DEMCAL_STUDY_H")
        .unwrap_or_else(|_| "1,2,4".into())
        .split(',')
        .map(|x| {
            x.trim()
                .parse()
                .expect("DEMCAL_STUDY_H: comma-separated numbers")
        })
        .collect();
    assert!(hs.contains(&1.0), "the study needs h = 1 as its reference");
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rows = Vec::new();
    for &h in &hs {
        let mut s = spec.clone();
        s["h"] = json!(h);
        let r = run_experiment(&s, &RunContext::new(threads, None, None)).expect("tensile run");
        println!(
            "h = {h}: particles {}, bonds {}, steps {}, peak {:.4} N, tensile distance {} mm, wall {:.1} s ({threads} threads), KE/U {:.2e}",
            r["model"]["particles"],
            r["model"]["bonds_formed"],
            r["model"]["steps"],
            f(&r, "peak_force_n"),
            r["tensile_distance_mm"],
            f(&r, "wall_time_s"),
            f(&r, "kinetic_to_strain_energy_ratio"),
        );
        rows.push((h, r));
    }
    let reference = rows
        .iter()
        .find(|(h, _)| *h == 1.0)
        .map(|(_, r)| f(r, "peak_force_n"));
    let reference = reference.expect("h = 1 ran");
    for (h, r) in &rows {
        let p = f(r, "peak_force_n");
        println!(
            "h = {h}: peak / peak(h = 1) − 1 = {:+.2} %",
            100.0 * (p / reference - 1.0)
        );
        if *h == default_h {
            assert!(
                (p / reference - 1.0).abs() < 0.03,
                "default h = {h}: peak {p} N vs paper resolution {reference} N"
            );
        }
    }
}

fn tensile_tiny() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/tensile_tiny.toml");
    let text = std::fs::read_to_string(path).expect("configs/tensile_tiny.toml");
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// The load cell after full fracture (docs/film.md §4 "After fracture"): on
/// `configs/tensile_tiny.toml` the raw sped-up pull swings to −6.1 N after its 1.88 N peak; with
/// the settling hold every sample after the jaws disconnect stays within 2 % of the peak and above
/// −0.5 % of it. Up to the fracture sample the run is the raw one, so peak force, its
/// displacement and the tensile distance are identical.
#[test]
fn after_full_fracture_the_load_cell_reads_about_zero() {
    let settled = run(&tensile_tiny());
    let mut raw_spec = tensile_tiny();
    raw_spec["post_fracture"] = json!("raw");
    let raw = run(&raw_spec);
    for key in [
        "peak_force_n",
        "displacement_at_peak_mm",
        "tensile_distance_mm",
        "initial_stiffness_n_mm",
        "kinetic_to_strain_energy_ratio",
    ] {
        assert_eq!(settled[key], raw[key], "{key} moved");
    }
    let peak = f(&settled, "peak_force_n");
    let d = f(&settled, "tensile_distance_mm");
    let after = |r: &Value| -> Vec<f64> {
        let u: Vec<f64> = serde_json::from_value(r["curve"]["displacement_mm"].clone()).unwrap();
        let fs: Vec<f64> = serde_json::from_value(r["curve"]["force_n"].clone()).unwrap();
        u.iter()
            .zip(fs)
            .filter(|(x, _)| **x > d)
            .map(|(_, f)| f)
            .collect()
    };
    let (s, r) = (after(&settled), after(&raw));
    let lo = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    eprintln!(
        "peak {peak:.4} N; after fracture raw {:.4}..{:.4} N, settled {:.4}..{:.4} N over {} samples; hold {}",
        lo(&r),
        hi(&r),
        lo(&s),
        hi(&s),
        s.len(),
        settled["post_fracture"]["settle"]
    );
    assert!(
        lo(&r) < -peak,
        "the raw pull no longer rings ({} N)",
        lo(&r)
    );
    assert!(s.len() >= 20, "{} samples after fracture", s.len());
    assert!(
        s.iter().all(|x| x.abs() <= 0.02 * peak),
        "settled force {}..{} N beyond 2 % of the {peak} N peak",
        lo(&s),
        hi(&s)
    );
    assert!(
        lo(&s) >= -0.005 * peak,
        "settled force dips to {} N",
        lo(&s)
    );
    assert_eq!(settled["post_fracture"]["mode"], json!("settle"));
    assert!(f(&settled["post_fracture"]["settle"], "tau_s") > 0.0);
}
