//! Property-based fuzzing of the spec parsers (proptest; cargo-fuzz would need a nightly
//! toolchain in CI): repose, tensile, mixture, scene, gap models and measurement files, and
//! campaign plans, each through the server's own check (`check_job` / `check_plan`, i.e. budget
//! first, then validation) and the parsers directly.
//!
//! Inputs are valid specs with random mutations — any leaf replaced by a hostile value (u64::MAX,
//! 2^40, −1, 1e308, 5e-324, strings, arrays, objects, null), keys deleted or added — plus whole
//! random JSON documents. Properties, for every input:
//! - no panic (proptest catches and shrinks one);
//! - no allocation beyond the budget: while one input is checked, no single allocation exceeds
//!   [`MAX_ONE_ALLOC`] and the live heap grows by at most [`MAX_HEAP_GROWTH`] (the server limits
//!   here allow 2 000 particles, a few MB of world);
//! - an accepted spec's stated budget is within the limits.
//!
//! The normal suite runs a short pass ([`CASES`] inputs per target). The long run:
//!
//! ```text
//! FUZZ_SECONDS=600 cargo test --release --test fuzz_parsers -- --ignored --nocapture
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::{Duration, Instant};

use demcal::jobs::campaign::check_plan;
use demcal::jobs::{Limits, Registry, check_job};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use serde_json::{Value, json};

/// Largest single allocation one checked input may make.
const MAX_ONE_ALLOC: usize = 64 << 20;
/// Largest growth of the live heap while one input is checked.
const MAX_HEAP_GROWTH: usize = 256 << 20;
/// Inputs per target in the normal suite.
const CASES: u32 = 48;

/// Counts, per thread, the live heap and the largest single request, so that a property can
/// bound what one parse allocates (the parsers run on the calling thread).
struct Counting;

thread_local! {
    static LIVE: Cell<usize> = const { Cell::new(0) };
    static PEAK: Cell<usize> = const { Cell::new(0) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note_alloc(size: usize) {
    let _ = LIVE.try_with(|l| {
        let now = l.get().saturating_add(size);
        l.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
    let _ = LARGEST.try_with(|m| m.set(m.get().max(size)));
}

fn note_free(size: usize) {
    let _ = LIVE.try_with(|l| l.set(l.get().saturating_sub(size)));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc(layout.size());
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note_free(layout.size());
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_free(layout.size());
        note_alloc(new_size);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Run `f` and return its value with (largest single allocation, live-heap growth at peak).
fn measured<T>(f: impl FnOnce() -> T) -> (T, usize, usize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    LARGEST.with(|m| m.set(0));
    let out = f();
    let largest = LARGEST.with(Cell::get);
    let growth = PEAK.with(Cell::get).saturating_sub(base);
    (out, largest, growth)
}

fn limits() -> Limits {
    Limits {
        max_particles: 2_000,
        ..Limits::default()
    }
}

fn toml_file(name: &str) -> Value {
    let path = format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::to_value(table).expect("TOML as JSON")
}

fn tiny_scene() -> Value {
    json!({"experiment": "scene", "seed": 3, "duration_s": 0.1, "gravity_m_s2": [0.0, 0.0, -9.81], "time_step_fraction": 0.2,
        "materials": {"soil": {"density_kg_m3": 2600.0, "shear_modulus_pa": 1e7, "poisson": 0.3}},
        "interactions": [{"pair": ["soil", "soil"], "restitution": 0.4, "static_friction": 0.5, "rolling_friction": 0.1}],
        "particles": [{"material": "soil", "radius_m": 0.002, "position_m": [0.0, 0.0, 0.03]}],
        "generators": [{"material": "soil", "count": 20,
            "region": {"shape": "cylinder", "center_m": [0.0, 0.0, 0.01], "radius_m": 0.01, "height_m": 0.01},
            "radius": {"distribution": "uniform", "min_m": 0.0015, "max_m": 0.002}}],
        "walls": [{"shape": "plane", "material": "soil", "point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  {"shape": "cylinder", "material": "soil", "center_m": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius_m": 0.012, "height_m": 0.05}],
        "probes": [{"kind": "particle", "index": 0, "every_s": 0.01}]})
}

fn repose() -> Value {
    json!({"experiment": "repose", "seed": 1, "layer": "0-50", "method": "cylinder", "sample_mass_g": 50.0,
           "scaling_factor": 1.0, "soil": {"radius_m": 2.5e-3}, "cylinder": {"diameter_mm": 50.0},
           "rest": {"max_time_s": 2.0}, "funnel": {"outlet_diameter_mm": 40.0}, "replicates": 2})
}

fn gap_measurements() -> Value {
    json!({"measurements": [
        {"id": "md-5", "experiment": "tensile", "conditions": {"speed_mm_s": 5.0, "direction": "machine"},
         "responses": {"peak_force_n": [0.52, 0.55, 0.53], "tensile_distance_mm": [5.9, 6.1, 6.0]}},
        {"id": "td-5", "experiment": "tensile", "conditions": {"speed_mm_s": 5.0, "direction": "transverse"},
         "responses": {"peak_force_n": {"mean": 0.5, "n": 3, "sd": 0.02}}}]})
}

/// `(kind, valid base spec)` of every job kind the server checks.
fn job_bases() -> Vec<(&'static str, Value)> {
    let mut mixture = toml_file("mixture_tiny.toml");
    mixture["experiment"] = json!("mixture_repose");
    let mut tensile = toml_file("tensile_tiny.toml");
    tensile["experiment"] = json!("tensile");
    let gap =
        json!({"model": toml_file("gap_tensile_tiny.toml"), "measurements": gap_measurements()});
    vec![
        ("scene", tiny_scene()),
        ("repose", repose()),
        ("tensile", tensile),
        ("mixture_repose", mixture),
        ("gap", gap),
    ]
}

fn plan_bases() -> Vec<Value> {
    let mut scene_plan = json!({
        "name": "fuzz", "template": tiny_scene(),
        "factors": [{"name": "e", "path": "/interactions/0/restitution"},
                    {"name": "mu", "path": "/interactions/0/static_friction"},
                    {"name": "mur", "path": "/interactions/0/rolling_friction"}],
        "responses": [{"name": "particles", "target": 20.0}],
        "box_behnken": {"centre": [0.4, 0.5, 0.1], "half_range": [0.1, 0.1, 0.05]}
    });
    scene_plan["verification"] = json!({"replicates": 2});
    vec![
        toml_file("campaign_demo.toml"),
        toml_file("campaign_film.toml"),
        scene_plan,
    ]
}

/// A hostile leaf.
fn leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(json!(u64::MAX)),
        Just(json!(1u64 << 40)),
        Just(json!(u64::MAX - (1u64 << 40) + 1)),
        Just(json!(i64::MIN)),
        Just(json!(-1)),
        Just(json!(0)),
        Just(json!(1e308)),
        Just(json!(-1e308)),
        Just(json!(5e-324)),
        Just(json!(1e30)),
        Just(json!("")),
        Just(json!("nan")),
        Just(json!(null)),
        Just(json!(true)),
        Just(json!([])),
        Just(json!({})),
        Just(json!([1e308, -1, "x"])),
        any::<i64>().prop_map(Value::from),
        any::<u32>().prop_map(Value::from),
        (-1e6f64..1e6).prop_map(Value::from),
        "[a-z_/0-9~]{0,12}".prop_map(Value::from),
    ]
}

/// A random JSON document, a few levels deep.
fn document() -> impl Strategy<Value = Value> {
    leaf().prop_recursive(4, 48, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::btree_map("[a-z_]{1,10}", inner, 0..6)
                .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// One edit of a document: which node (by index into its nodes) and what happens to it.
#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, Value),
    Delete(usize),
    AddKey(usize, String, Value),
    /// Repeat an array element (a long generator list, many layers).
    Grow(usize, usize),
    /// Scale a number by a factor (an integer stays an integer): mostly still valid, so that
    /// the experiments' own checks and budgets are reached, not only the first type check.
    Scale(usize, f64),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        4 => (any::<usize>(), leaf()).prop_map(|(i, v)| Edit::Replace(i, v)),
        1 => (any::<usize>(), document()).prop_map(|(i, v)| Edit::Replace(i, v)),
        2 => any::<usize>().prop_map(Edit::Delete),
        1 => (any::<usize>(), "[a-z_]{1,12}", leaf()).prop_map(|(i, k, v)| Edit::AddKey(i, k, v)),
        1 => (any::<usize>(), 1usize..40).prop_map(|(i, n)| Edit::Grow(i, n)),
        6 => (any::<usize>(), prop_oneof![0.3f64..3.0, 1.0f64..1e4]).prop_map(|(i, f)| Edit::Scale(i, f)),
    ];
    prop::collection::vec(edit, 1..5)
}

/// JSON pointers of every node under `v` (the root excluded).
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, c) in m {
                let p = format!("{at}/{}", k.replace('~', "~0").replace('/', "~1"));
                out.push(p.clone());
                pointers(c, p, out);
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                let p = format!("{at}/{i}");
                out.push(p.clone());
                pointers(c, p, out);
            }
        }
        _ => {}
    }
}

fn apply(mut v: Value, edits: &[Edit]) -> Value {
    for e in edits {
        let mut ps = Vec::new();
        pointers(&v, String::new(), &mut ps);
        if ps.is_empty() {
            continue;
        }
        let pick = |i: usize| ps[i % ps.len()].clone();
        match e {
            Edit::Replace(i, x) => {
                if let Some(slot) = v.pointer_mut(&pick(*i)) {
                    *slot = x.clone();
                }
            }
            Edit::Delete(i) => {
                let p = pick(*i);
                let (parent, key) = p.rsplit_once('/').unwrap_or(("", ""));
                match v.pointer_mut(parent) {
                    Some(Value::Object(m)) => {
                        m.remove(&key.replace("~1", "/").replace("~0", "~"));
                    }
                    Some(Value::Array(a)) => {
                        if let Ok(k) = key.parse::<usize>()
                            && k < a.len()
                        {
                            a.remove(k);
                        }
                    }
                    _ => {}
                }
            }
            Edit::AddKey(i, k, x) => {
                if let Some(Value::Object(m)) = v.pointer_mut(&pick(*i)) {
                    m.insert(k.clone(), x.clone());
                } else if let Value::Object(m) = &mut v {
                    m.insert(k.clone(), x.clone());
                }
            }
            Edit::Scale(i, f) => {
                let numbers: Vec<&String> = ps
                    .iter()
                    .filter(|p| v.pointer(p).is_some_and(Value::is_number))
                    .collect();
                if numbers.is_empty() {
                    continue;
                }
                let p = numbers[i % numbers.len()].clone();
                if let Some(slot) = v.pointer_mut(&p) {
                    *slot = match (slot.as_u64(), slot.as_f64()) {
                        (Some(n), _) => json!(((n as f64) * f).round() as u64),
                        (None, Some(x)) => json!(x * f),
                        _ => slot.clone(),
                    };
                }
            }
            Edit::Grow(i, n) => {
                if let Some(Value::Array(a)) = v.pointer_mut(&pick(*i))
                    && let Some(first) = a.first().cloned()
                {
                    a.extend(std::iter::repeat_n(first, *n));
                }
            }
        }
    }
    v
}

fn bounded(what: &str, input: &Value, largest: usize, growth: usize) -> Result<(), TestCaseError> {
    prop_assert!(
        largest <= MAX_ONE_ALLOC && growth <= MAX_HEAP_GROWTH,
        "{what}: allocated {largest} bytes at once, {growth} bytes of heap, for {input}"
    );
    Ok(())
}

// Inputs the server's check accepted, this thread (a pass that accepts nothing never reached
// the experiments' own validation).
thread_local! {
    static ACCEPTED: Cell<u64> = const { Cell::new(0) };
}

/// The job check the server runs, on one input; an accepted spec's budget is within the limits.
fn check_one_job(registry: &Registry, kind: &str, spec: &Value) -> Result<(), TestCaseError> {
    let body = json!({"kind": kind, "spec": spec});
    let limits = limits();
    let (out, largest, growth) = measured(|| check_job(&body, registry, &limits));
    bounded(kind, spec, largest, growth)?;
    if out.is_ok() {
        ACCEPTED.with(|a| a.set(a.get() + 1));
    }
    if let Ok(job) = out
        && job.kind != "gap"
    {
        let b =
            demcal::lab::spec_budget(&job.spec).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(
            b.particles <= limits.max_particles,
            "{b:?} accepted: {spec}"
        );
        prop_assert!(
            b.simulated_s <= limits.max_simulated_s,
            "{b:?} accepted: {spec}"
        );
    }
    // The parsers directly (what `demcal run` does before its own run).
    let (_, largest, growth) = measured(|| {
        let _ = match kind {
            "repose" => demcal::lab::repose::ReposeConfig::from_spec(spec).map(|_| ()),
            "tensile" => demcal::lab::tensile::parse_spec(spec).map(|_| ()),
            "mixture_repose" => demcal::lab::mixture::MixtureConfig::from_spec(spec).map(|_| ()),
            "scene" => demcal::lab::scene::SceneConfig::from_spec(spec).map(|_| ()),
            "gap" => demcal::gap::GapJob::parse(spec)
                .map(|_| ())
                .map_err(|e| demcal::lab::LabError::Other(e.to_string())),
            _ => Ok(()),
        };
    });
    bounded(kind, spec, largest, growth)
}

fn check_one_plan(registry: &Registry, plan: &Value) -> Result<(), TestCaseError> {
    let limits = limits();
    let (_, largest, growth) = measured(|| check_plan(plan, registry, &limits));
    bounded("campaign plan", plan, largest, growth)
}

fn gap_files(model: &Value, data: &Value) -> Result<(), TestCaseError> {
    let (_, largest, growth) = measured(|| {
        let _ = demcal::gap::Model::parse(&model.to_string());
        let _ = demcal::gap::MeasurementsFile::parse(&data.to_string());
    });
    bounded("gap files", model, largest, growth)
}

/// Every target with mutated bases and random documents, `cases` inputs each, from `seed`.
/// Returns how many mutated specs of each job kind the server's check accepted.
fn fuzz_all(cases: u32, seed: u64) -> Vec<(&'static str, u64)> {
    let mut accepted = Vec::new();
    let registry = Registry::standard();
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    };
    let rng = |k: u64| {
        let mut bytes = [0u8; 32];
        bytes[..8].copy_from_slice(&seed.to_le_bytes());
        bytes[8..16].copy_from_slice(&k.to_le_bytes());
        TestRng::from_seed(RngAlgorithm::ChaCha, &bytes)
    };
    for (k, (kind, base)) in job_bases().into_iter().enumerate() {
        let mut runner = TestRunner::new_with_rng(config.clone(), rng(k as u64));
        ACCEPTED.with(|a| a.set(0));
        runner
            .run(&edits(), |e| {
                check_one_job(&registry, kind, &apply(base.clone(), &e))
            })
            .unwrap_or_else(|e| panic!("{kind} (seed {seed}): {e}"));
        accepted.push((kind, ACCEPTED.with(Cell::get)));
        let mut runner = TestRunner::new_with_rng(config.clone(), rng(100 + k as u64));
        runner
            .run(&document(), |d| check_one_job(&registry, kind, &d))
            .unwrap_or_else(|e| panic!("{kind}, random documents (seed {seed}): {e}"));
    }
    for (k, base) in plan_bases().into_iter().enumerate() {
        let mut runner = TestRunner::new_with_rng(config.clone(), rng(200 + k as u64));
        runner
            .run(&edits(), |e| {
                check_one_plan(&registry, &apply(base.clone(), &e))
            })
            .unwrap_or_else(|e| panic!("campaign plan {k} (seed {seed}): {e}"));
    }
    let (model, data) = (toml_file("gap_tensile_tiny.toml"), gap_measurements());
    let mut runner = TestRunner::new_with_rng(config, rng(300));
    runner
        .run(&(edits(), edits()), |(em, ed)| {
            gap_files(&apply(model.clone(), &em), &apply(data.clone(), &ed))
        })
        .unwrap_or_else(|e| panic!("gap files (seed {seed}): {e}"));
    accepted
}

#[test]
fn fuzz_bases_are_valid_so_mutations_reach_deep() {
    let registry = Registry::standard();
    for (kind, spec) in job_bases() {
        let body = json!({"kind": kind, "spec": spec});
        if let Err(e) = check_job(&body, &registry, &limits()) {
            panic!("{kind} base is rejected: {e:?}");
        }
    }
    for plan in plan_bases() {
        // The shipped plans are checked against the default limits (their templates are larger
        // than the 2 000 particles the fuzz limits allow).
        if let Err(e) = check_plan(&plan, &registry, &Limits::default()) {
            panic!("plan base is rejected: {e:?}");
        }
    }
}

#[test]
fn allocation_counter_sees_a_large_allocation() {
    let (v, largest, growth) = measured(|| vec![0u8; 10 << 20]);
    assert_eq!(v.len(), 10 << 20);
    assert!(
        largest >= 10 << 20 && growth >= 10 << 20,
        "{largest} {growth}"
    );
}

#[test]
fn fuzz_spec_parsers_short() {
    let accepted = fuzz_all(CASES, 18);
    // Some mutations leave a spec valid (a changed seed, a deleted optional table): each kind's
    // validation itself was reached, not only the first type check.
    for (kind, n) in &accepted {
        assert!(*n > 0, "no mutated {kind} spec was accepted: {accepted:?}");
    }
    eprintln!("accepted mutated specs per kind (of {CASES}): {accepted:?}");
}

/// The long run: `FUZZ_SECONDS` (default 60) of rounds with fresh seeds.
#[test]
#[ignore]
fn fuzz_spec_parsers_long() {
    let seconds: u64 = std::env::var("FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let start = Instant::now();
    let mut round = 0u64;
    let first_seed = std::env::var("FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000);
    while start.elapsed() < Duration::from_secs(seconds) {
        let accepted = fuzz_all(256, first_seed + round);
        round += 1;
        eprintln!(
            "fuzz round {round} (seed {}) passed, {:.0} s; accepted per kind: {accepted:?}",
            first_seed + round - 1,
            start.elapsed().as_secs_f64()
        );
    }
    eprintln!(
        "fuzz: {round} rounds of 256 inputs per target, seeds {first_seed}..{}, {:.0} s, no failure",
        first_seed + round,
        start.elapsed().as_secs_f64()
    );
}
