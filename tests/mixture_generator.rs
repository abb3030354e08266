//! The coupled soil–film mixture (docs/physics.md §7.3; docs/repose.md): the block generator places exactly
//! the requested film pieces per class and layer, blocks are cached and reused without changing a
//! number, the same seed gives the same result, a small mixture heap stands at a plausible angle,
//! and bad input names the field. Run: `cargo test --release --test mixture_generator`.

use demcal::lab::film::PieceClass;
use demcal::lab::mixture::{Grain, MixtureConfig, generate_block};
use demcal::lab::{ExperimentKind, RunContext, plot_svg, run_experiment, validate_spec};
use serde_json::{Value, json};

fn tiny() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/mixture_tiny.toml"
    ))
    .expect("tiny mixture config");
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// Spheres of one piece of each class at the tiny config's 2.5 mm film spheres (square lattice,
/// spacing 5 mm, one layer): 10 × 20 → 2 × 4, 20 × 60 → 4 × 12, 40 × 90 → 8 × 18.
fn spheres_per_piece(class: PieceClass) -> usize {
    match class {
        PieceClass::Small => 8,
        PieceClass::Medium => 48,
        PieceClass::Large => 144,
    }
}

#[test]
fn generator_places_exactly_the_requested_pieces() {
    let mut spec = tiny();
    // Different counts per layer and class, including a large piece and a layer without film.
    let counts = [[3, 1, 0], [0, 2, 0], [1, 0, 1], [0, 0, 0]];
    spec["block"]["diameter_mm"] = json!(80.0);
    for (k, c) in counts.iter().enumerate() {
        spec["layers"][k]["pieces"] = json!({"small": c[0], "medium": c[1], "large": c[2]});
    }
    let cfg = MixtureConfig::from_spec(&spec).expect("valid spec");
    for (k, c) in counts.iter().enumerate() {
        let b = generate_block(&cfg, k, 7, &RunContext::serial()).expect("block");
        let got = b.piece_counts();
        assert_eq!(
            [got.small, got.medium, got.large],
            *c,
            "layer {}",
            cfg.layers[k].layer
        );
        // Every piece owns exactly its lattice's spheres, and every soil grain requested is there.
        for (p, class) in b.pieces.iter().enumerate() {
            let n = b
                .grains
                .iter()
                .filter(|g| **g == Grain::Film { piece: p })
                .count();
            assert_eq!(n, spheres_per_piece(*class), "piece {p} ({class:?})");
        }
        let soil = b
            .grains
            .iter()
            .filter(|g| matches!(g, Grain::Soil { .. }))
            .count();
        assert_eq!(soil, cfg.layers[k].soil_particles);
        // Intra-piece bonds of a square lattice: (nx−1)·ny + nx·(ny−1) per piece.
        let expected_bonds: usize = b
            .pieces
            .iter()
            .map(|c| match c {
                PieceClass::Small => 4 + 6,
                PieceClass::Medium => 3 * 12 + 4 * 11,
                PieceClass::Large => 7 * 18 + 8 * 17,
            })
            .sum();
        assert_eq!(b.bonds_formed, expected_bonds, "layer {k} bonds");
        // The block is the settled state: nothing below the base or outside the cylinder.
        let rc = 0.5 * cfg.block.diameter_mm * 1e-3;
        for (p, r) in b.positions().iter().zip(b.radii()) {
            assert!(p[2] > 0.5 * r, "grain below the base: {p:?}");
            assert!(
                (p[0] * p[0] + p[1] * p[1]).sqrt() < rc,
                "grain outside the cylinder"
            );
        }
    }
}

#[test]
fn same_seed_same_mixture_and_cache_reuse_is_exact() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut spec = tiny();
    spec["cache_dir"] = json!(dir.path().to_str().expect("utf-8 path"));
    let a = run_experiment(&spec, &RunContext::serial()).expect("first run");
    let layers = a["layers"].as_array().expect("layers");
    assert_eq!(layers.len(), 4);
    assert!(layers.iter().all(|l| l["reused"] == json!(false)));
    let b = run_experiment(&spec, &RunContext::serial()).expect("second run");
    assert!(
        b["layers"]
            .as_array()
            .expect("layers")
            .iter()
            .all(|l| l["reused"] == json!(true)),
        "second run must reuse the cached blocks"
    );
    // `a` generated its blocks and continued from their saved form; `b` loaded them.
    for key in ["angle_deg", "angles_deg", "steps", "particles", "profile"] {
        assert_eq!(a[key], b[key], "{key}: cached run differs");
    }
    for key in [
        "angle_deg",
        "angles_deg",
        "angle_sd_deg",
        "particles",
        "soil_particles",
        "film_particles",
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
    for l in layers {
        assert_eq!(l["pieces"], json!({"small": 2, "medium": 1, "large": 0}));
        assert_eq!(l["film_particles"], json!(2 * 8 + 48));
    }
    // The tiny heap of 5 mm grains with JKR cohesion and film: a plausible soil angle, between
    // a cohesionless sphere pile (~20°) and a vertical wall.
    let angle = a["angle_deg"].as_f64().expect("angle");
    eprintln!(
        "tiny mixture: {angle:.2}° ± {:.2}°, {} particles, {:.1} s wall",
        a["angle_sd_deg"], a["particles"], a["wall_time_s"]
    );
    assert!(
        (15.0..=70.0).contains(&angle),
        "tiny mixture angle {angle:.2}° outside 15–70°"
    );
    let mut other = spec.clone();
    other["seed"] = json!(2);
    let d = run_experiment(&other, &RunContext::serial()).expect("other seed");
    assert_ne!(a["angle_deg"], d["angle_deg"]);
    let svg = plot_svg(ExperimentKind::MixtureRepose, &a).expect("plot");
    assert!(svg.contains("Angle of repose"));
}

#[test]
fn bad_input_names_the_field() {
    let cases: [(&str, Value, &str); 6] = [
        (
            "interactions",
            json!({"soil_film": {"surface_energy_j_m2": -1.0}}),
            "interactions.soil_film.surface_energy_j_m2",
        ),
        (
            "interactions",
            json!({"film_film": {"restitution": 1.5}}),
            "interactions.film_film.restitution",
        ),
        (
            "film",
            json!({"particle_radius_mm": 8.0}),
            "film.particle_radius_mm",
        ),
        ("block", json!({"fill_packing": 0.9}), "block.fill_packing"),
        ("seed", json!(-3), "seed"),
        ("layerz", json!([]), "layerz"),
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
    let mut spec = tiny();
    spec["layers"][2]["layer"] = json!("200-250");
    let e = validate_spec(&spec).expect_err("bad layer").to_string();
    assert!(e.contains("layers[2].layer"), "{e}");
    let mut spec = tiny();
    spec["layers"][1]["pieces"] = json!({"small": 1, "huge": 2});
    let e = validate_spec(&spec).expect_err("bad class").to_string();
    assert!(e.contains("layers[1]") && e.contains("huge"), "{e}");
    let mut spec = tiny();
    spec["layers"][0]["soil_mass_g"] = json!(0.0);
    let e = validate_spec(&spec).expect_err("bad mass").to_string();
    assert!(e.contains("layers[0].soil_mass_g"), "{e}");
    assert!(validate_spec(&tiny()).is_ok());
}

fn config(name: &str) -> Value {
    let path = format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let t: toml::Value = toml::from_str(&text).expect("toml");
    serde_json::to_value(t).expect("json")
}

/// Lattice bonds of one piece at 2.5 mm spheres (square lattice, nearest neighbours only):
/// 2 × 4 → 1·4 + 2·3 = 10, 4 × 12 → 3·12 + 4·11 = 80, 8 × 18 → 7·18 + 8·17 = 262.
fn bonds_per_piece(class: PieceClass) -> usize {
    match class {
        PieceClass::Small => 10,
        PieceClass::Medium => 80,
        PieceClass::Large => 262,
    }
}

/// The rising pour of soil and whole bonded pieces (`configs/mixture_pour_tiny.toml`, γ 0.2 J/m²
/// in every layer) forms a cone by the heap verdict, records its protocol in the result and in
/// the settings, puts every piece and grain on the plate, and forms exactly the pieces' lattice
/// bonds (none across a sheared or folded piece).
#[test]
fn the_rising_pour_of_soil_and_pieces_forms_a_cone() {
    let spec = config("mixture_pour_tiny.toml");
    let r =
        run_experiment(&spec, &RunContext::serial()).expect("a single seed without a cone fails");
    eprintln!(
        "poured tiny mixture: {:.2}° (geometric {:.2}°, R² {:.2}, sd {:.2}°), {} particles, {} batches, {:.1} s wall",
        r["angle_deg"].as_f64().unwrap_or(f64::NAN),
        r["geometric_angle_deg"].as_f64().unwrap_or(f64::NAN),
        r["mean_r2"].as_f64().unwrap_or(f64::NAN),
        r["angle_sd_deg"].as_f64().unwrap_or(f64::NAN),
        r["particles"],
        r["batches"],
        r["wall_time_s"].as_f64().unwrap_or(f64::NAN)
    );
    assert_eq!(r["heap"]["formed"], json!(true), "{}", r["heap"]);
    assert_eq!(r["heap"]["defects"], json!([]));
    assert_eq!(r["method"], json!("pour"));
    assert_eq!(r["settings"]["method"], json!("pour"));
    assert_eq!(r["settings"]["pour"]["stream_diameter_mm"], json!(30.0));
    let layers = r["layers"].as_array().expect("layers");
    assert_eq!(layers.len(), 4);
    let cfg = MixtureConfig::from_spec(&spec).expect("config");
    let mut film = 0;
    for (l, c) in layers.iter().zip(&cfg.layers) {
        assert_eq!(l["pieces"], json!({"small": 2, "medium": 1, "large": 0}));
        assert_eq!(l["soil_particles"], json!(c.soil_particles));
        assert!(l["batches"].as_u64().unwrap_or(0) >= 2, "{l}");
        film += 2 * spheres_per_piece(PieceClass::Small) + spheres_per_piece(PieceClass::Medium);
    }
    assert_eq!(r["film_particles"], json!(film));
    let soil: usize = cfg.layers.iter().map(|l| l.soil_particles).sum();
    assert_eq!(r["particles"], json!(soil + film));
    let bonds = 4 * (2 * bonds_per_piece(PieceClass::Small) + bonds_per_piece(PieceClass::Medium));
    assert_eq!(r["bonds_formed"], json!(bonds));
    assert_eq!(r["at_rest"], json!(true));
    let angle = r["angle_deg"].as_f64().expect("angle");
    assert!(
        (15.0..=60.0).contains(&angle),
        "poured tiny mixture angle {angle:.2}° outside 15–60°"
    );
}

/// `configs/mixture.toml` (rising pour, 1000 g, 40 pieces) forms a cone on at least 3 of 4 seeds
/// at surface energies in the region the Korla calibration is expected in (0.1 / 0.2 / 0.25 /
/// 0.3 J/m² from the top layer down) and reports every seed's verdict (docs/repose.md, mixture
/// section). Heavy: about 5 min of CPU per seed.
/// `cargo test --release --test mixture_generator -- --ignored full_mixture --nocapture`
#[test]
#[ignore]
fn full_mixture_pour_forms_cones_at_the_expected_korla_surface_energies() {
    let mut spec = config("mixture.toml");
    spec["replicates"] = json!(4);
    for (l, g) in spec["layers"]
        .as_array_mut()
        .expect("layers")
        .iter_mut()
        .zip([0.1, 0.2, 0.25, 0.3])
    {
        l["soil"] = json!({"surface_energy_j_m2": g});
    }
    let r =
        run_experiment(&spec, &RunContext::serial()).expect("at least half the seeds form a cone");
    let verdicts = r["verdicts"].as_array().expect("verdicts");
    eprintln!(
        "{}",
        serde_json::to_string_pretty(verdicts).unwrap_or_default()
    );
    assert_eq!(verdicts.len(), 4);
    let formed = verdicts
        .iter()
        .filter(|v| v["formed"] == json!(true))
        .count();
    assert!(
        formed >= 3,
        "{formed} of 4 seeds formed a cone: {verdicts:?}"
    );
}
