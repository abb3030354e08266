//! Moisture cohesion hidden in repose heaps across soil layers (issue 19, part 3), on the real
//! lab simulator: the tiny rising-pour heap of `configs/repose_tiny.toml` (~290 grains of 5 mm,
//! ~1 s of CPU per pour).
//!
//! The twin: four plough layers, each measured at two moistures (field and wetted, 0.06–0.20),
//! 24 pours per condition. The truth's surface energy rises with moisture,
//! γ(w) = γ₀ + θ (w − w̄), θ = 2.5 J/m² per unit moisture around γ₀ = 0.25 J/m² (γ from 0.075 to
//! 0.425 J/m²). The baseline has one γ for every layer (refitted). Pours that stand as columns
//! (from γ ≈ 0.3 up, `lab::heap`) are poured again on a replacement seed, in the synthetic lab
//! as in the model (`analysis.no_heap_retries`).
//!
//! Why `#[ignore]`: docs/gap.md, "Moisture cohesion on real heaps", has the power calculation.
//! Pinning θ to 15 % needs the residual of one condition's mean to be ≲ 1.3° against a seed
//! scatter of ~2.8° per pour, i.e. ~24 measured pours and 6 simulation seeds per condition:
//! about 4 000 pours per analysis by estimate (the run of 2026-12-22 took 8 232, ~2 h of CPU),
//! against the ~300 a 3-minute CI budget buys.
//! What CI runs instead is the replacement itself, on a heap known to stand as a column
//! (`a_column_pour_is_replaced_by_a_seed_that_forms_a_heap`).
//!
//! Run: `GAP_CACHE=/tmp/gapcache cargo test --release --test gap_moisture -- --ignored --nocapture`.

mod gap_common;

use demcal::gap::mechanism::Registry;
use demcal::gap::simulator::{SimCase, SimOutput, Simulator, replacement_seed};
use demcal::gap::{GapError, LabSimulator, MeasurementsFile, Model, Report};
use gap_common::lab::{gap, read, synth as synth_plan};

const TRUTH: f64 = 2.5;
const MOISTURES: [(&str, f64); 8] = [
    ("0-50", 0.06),
    ("0-50", 0.08),
    ("50-100", 0.10),
    ("50-100", 0.12),
    ("100-150", 0.14),
    ("100-150", 0.16),
    ("150-200", 0.18),
    ("150-200", 0.20),
];

/// The baseline: the tiny heap with one surface energy for every layer (fitted), the moisture
/// mechanism's step sized to the 0.14 moisture range.
fn model() -> Model {
    let mut template: serde_json::Value = serde_json::to_value(
        toml::from_str::<toml::Value>(&read("configs/repose_tiny.toml")).expect("repose_tiny"),
    )
    .expect("json");
    if let Some(o) = template.as_object_mut() {
        o.remove("seed");
    }
    let mut m = Model::parse(
        r#"
name = "tiny heap, one surface energy for all layers"
seeds = 6
[parameters.surface_energy]
path = "soil.surface_energy_j_m2"
value = 0.25
lower = 0.0
upper = 1.0
step = 0.03
[mechanisms.moisture_cohesion]
step = 0.5
[analysis]
intervals = "wald"
"#,
    )
    .expect("model parses");
    m.templates.insert("repose".into(), template);
    m
}

fn plan() -> String {
    let items: Vec<serde_json::Value> = MOISTURES
        .iter()
        .map(|(layer, w)| {
            serde_json::json!({
                "id": format!("{layer} w{:.0}", 100.0 * w),
                "experiment": "repose",
                "conditions": {"layer": layer, "moisture": w},
                "replicates": 24,
                "responses": ["angle_deg"],
            })
        })
        .collect();
    serde_json::json!({ "measurements": items }).to_string()
}

fn with_moisture(base: &Model, theta: f64) -> Model {
    let mut m = base.clone();
    m.mechanism_values.insert("moisture_cohesion".into(), theta);
    m
}

fn synth(truth: &Model, seed: u64) -> MeasurementsFile {
    synth_plan(truth, &plan(), "angle_deg=0.5", seed)
}

fn print(name: &str, r: &Report, secs: f64) {
    eprintln!("--- {name} ({secs:.0} s, {} simulations)", r.simulations);
    eprintln!("{}", r.discrepancy.summary);
    for m in &r.discrepancy.by_measurement {
        for q in &m.responses {
            eprintln!(
                "  {:>12}: measured {:.2}°, simulated {:.2} ± {:.2}°, z {:+.2}",
                m.id, q.measured, q.simulated, q.simulated_sd, q.z
            );
        }
    }
    if let Some(note) = r.no_heap_note() {
        eprintln!("{note}");
    }
    if let Some(c) = &r.cause {
        eprintln!(
            "cause {} = {:.4} (truth {TRUTH}), complete {}, explained {:.1} %",
            c.mechanism,
            c.value,
            c.complete,
            100.0 * c.explained_fraction
        );
    }
    if let Some(g) = &r.gain {
        eprintln!(
            "held-out rmse {:.3} -> {:.3} (noise {:.3}, expected of a correct model {:.3})",
            g.heldout_rmse_before, g.heldout_rmse_after, g.noise_sd, g.heldout_expected_rmse
        );
    }
    eprintln!("verdict: {}", r.verdict);
}

/// One pour of the baseline's tiny heap at γ = 0.45 J/m² on `seed`, with `retries` replacements.
fn pour_at_045(retries: usize, seed: u64) -> Result<SimOutput, GapError> {
    let mut base = model();
    base.analysis.no_heap_retries = retries;
    let registry = Registry::for_model(&base, &[]).expect("registry");
    let sim = LabSimulator::new(&base, &registry);
    let parameters = [("surface_energy".to_string(), 0.45)].into_iter().collect();
    let case = SimCase {
        id: "heap",
        experiment: "repose",
        conditions: &serde_json::Map::new(),
        parameters: &parameters,
        mechanisms: &Default::default(),
    };
    sim.simulate(&case, seed)
}

/// At γ = 0.45 J/m² one of the tiny heap's first four seeds stands as a column (docs/gap.md).
/// The simulator pours it again on its replacement seed, and the output is that seed's heap.
#[test]
fn a_column_pour_is_replaced_by_a_seed_that_forms_a_heap() {
    let mut replaced = 0;
    for seed in 1..=4 {
        let out = pour_at_045(10, seed).expect("a heap within 10 replacements");
        let angle = out.responses["angle_deg"];
        assert!((15.0..75.0).contains(&angle), "seed {seed}: {angle}°");
        if let Some(&first) = out.no_heap_seeds.first() {
            assert_eq!(first, seed, "the seed asked for is the first replaced");
            let used = replacement_seed(seed, out.no_heap_seeds.len() as u64).expect("seed");
            let direct = pour_at_045(0, used).expect("the replacement seed forms a heap");
            assert_eq!(direct.responses, out.responses, "seed {seed} → {used}");
        }
        replaced += out.no_heap_seeds.len();
    }
    assert!(replaced >= 1, "no column among seeds 1–4 at γ = 0.45");
}

/// Set `analysis.no_heap_retries = 0` and the first column stops the simulation, naming the
/// measurement and the seed.
#[test]
fn without_retries_a_column_stops_with_its_seed() {
    let errors: Vec<String> = (1..=4)
        .filter_map(|s| pour_at_045(0, s).err().map(|e| e.to_string()))
        .collect();
    assert!(!errors.is_empty(), "no column among seeds 1–4 at γ = 0.45");
    assert!(
        errors
            .iter()
            .all(|e| e.contains("heap") && e.contains("seed")),
        "{errors:?}"
    );
}

#[test]
#[ignore = "moisture study: ~8 000 heap pours (~2 h of CPU); see the module doc"]
fn moisture_cohesion_hidden_in_heaps_across_layers_is_found() {
    let base = model();
    let data = synth(&with_moisture(&base, TRUTH), 19);
    let (r, secs) = gap(&base, &data);
    print("moisture_cohesion", &r, secs);
    assert!(r.discrepancy.significant, "{}", r.discrepancy.summary);
    let cause = r
        .cause
        .as_ref()
        .unwrap_or_else(|| panic!("no cause named: {}", r.verdict));
    assert_eq!(cause.mechanism, "moisture_cohesion");
    assert!(
        (cause.value - TRUTH).abs() <= 0.15 * TRUTH,
        "θ = {} vs truth {TRUTH}",
        cause.value
    );
    let g = r.gain.as_ref().expect("gain");
    assert!(g.heldout_rmse_after <= 1.5 * g.noise_sd, "{g:?}");
}

/// The negative control: the same plan measured on the baseline itself (no moisture effect).
#[test]
#[ignore = "moisture study's negative control: ~300 heap pours; see the module doc"]
fn moisture_negative_control_names_nothing() {
    let base = model();
    let data = synth(&base, 20);
    let (r, secs) = gap(&base, &data);
    print("negative control", &r, secs);
    assert!(r.cause.is_none(), "{}", r.verdict);
    // With no effect every condition is one simulation on the same seeds: its seed error is one
    // draw shared by all residuals, which the lack-of-fit test must count once (docs/gap.md,
    // "Method", step 2). Counted per condition, this data set read as a misfit at p = 2e-7.
    assert!(!r.discrepancy.significant, "{}", r.discrepancy.summary);
}
