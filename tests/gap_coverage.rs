//! Coverage of the named cause's 95 % interval, on the real lab simulator.
//!
//! For each of two mechanisms hidden in the tiny tensile strip (`configs/gap_tensile_tiny.toml`,
//! plan `configs/gap_tensile_plan.toml`, 2 % noise on every response and curve point), draw
//! `GAP_COVERAGE_SETS` (default 20) synthetic data sets, estimate the mechanism with the
//! calibrated parameters exactly as the analysis does, and count how often the interval holds the
//! truth. Both intervals are recorded, the Wald interval from `(GᵀG)⁻¹` and the profile interval
//! (docs/gap.md, "Intervals"); the test requires the profile interval's coverage to be consistent
//! with 95 % (the exact binomial two-sided p ≥ 0.05).
//!
//! `GAP_CACHE=/tmp/gapcache cargo test --release --test gap_coverage -- --ignored --nocapture`
//! (40 estimates, ~4 h of CPU; `GAP_COVERAGE_SETS=N` for another size,
//! `GAP_COVERAGE_MECHANISMS=bond_viscosity` for one of the two). Only the mechanism's interval is
//! profiled (the analysis profiles every parameter). Results: docs/gap.md, "Intervals".
//!
//! **Resumable.** Every estimate is one JSON line in the record `GAP_COVERAGE_OUT` (default
//! `docs/data/gap_coverage_lab.jsonl`, which is committed). A run reads the record first and
//! reuses a line only when it was computed by this build's analysis
//! (`provenance::ANALYSIS_SOURCE`: `src/dem`, `src/lab`, `src/gap`, `Cargo.lock`) on this study's
//! setup (the hash of model, plan, noise, mechanism, truth and synth seed); an estimate is a
//! function of those, so a reused line is exactly what the run would compute. Lines of another
//! build are dropped from the record, and every new estimate is appended as soon as it is done,
//! so the study can be run in pieces, across sessions.

mod gap_common;

use std::io::Write;
use std::path::{Path, PathBuf};

use demcal::gap::analysis::estimate_mechanism;
use demcal::gap::mechanism::Registry;
use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{LabSimulator, Model, SimCache};
use demcal::provenance::{ANALYSIS_SOURCE, input_hash};
use serde_json::{Value, json};

const NOISE: &str = "peak_force_n=2%,tensile_distance_mm=2%,curve=2%";

fn read(path: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Two-sided exact binomial p-value of `k` successes in `n` at probability `q`.
fn binomial_p(k: usize, n: usize, q: f64) -> f64 {
    let pmf = |i: usize| {
        let mut ln = 0.0;
        for j in 0..i {
            ln += ((n - j) as f64).ln() - ((j + 1) as f64).ln();
        }
        (ln + i as f64 * q.ln() + (n - i) as f64 * (1.0 - q).ln()).exp()
    };
    let pk = pmf(k);
    (0..=n)
        .map(pmf)
        .filter(|&x| x <= pk * (1.0 + 1e-9))
        .sum::<f64>()
        .min(1.0)
}

/// Clopper–Pearson-free quick 95 % interval of a proportion (Wilson score).
fn wilson(k: usize, n: usize) -> [f64; 2] {
    let (z, nf, ph) = (1.96f64, n as f64, k as f64 / n as f64);
    let c = (ph + z * z / (2.0 * nf)) / (1.0 + z * z / nf);
    let h = z / (1.0 + z * z / nf) * (ph * (1.0 - ph) / nf + z * z / (4.0 * nf * nf)).sqrt();
    [c - h, c + h]
}

struct Tally {
    n: usize,
    profile: usize,
    wald: usize,
    errors: Vec<f64>,
}

/// The study's record: reusable estimates by setup hash, and the file new ones are appended to.
struct Record {
    reusable: std::collections::HashMap<String, Value>,
    file: std::fs::File,
}

impl Record {
    /// Open the record, keep the lines of this build and rewrite the file with only those.
    fn open(path: &Path) -> Record {
        let old = std::fs::read_to_string(path).unwrap_or_default();
        let mut kept = Vec::new();
        let mut dropped = 0;
        for line in old.lines().filter(|l| !l.trim().is_empty()) {
            match serde_json::from_str::<Value>(line) {
                Ok(v) if v["analysis_source"] == ANALYSIS_SOURCE => kept.push(v),
                _ => dropped += 1,
            }
        }
        if dropped > 0 {
            eprintln!(
                "{}: {dropped} line(s) of another build or unreadable, dropped",
                path.display()
            );
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).expect("record directory");
        }
        let mut file = std::fs::File::create(path).expect("GAP_COVERAGE_OUT");
        for v in &kept {
            writeln!(file, "{v}").expect("record");
        }
        let reusable = kept
            .into_iter()
            .filter_map(|v| Some((v["setup"].as_str()?.to_string(), v)))
            .collect();
        Record { reusable, file }
    }
}

/// The study's inputs, read and parsed once: the model and plan texts (hashed into every
/// record line's setup) and what they parse to.
struct Setup {
    model_text: String,
    plan_text: String,
    base: Model,
    plan: Plan,
    noise: std::collections::BTreeMap<String, demcal::gap::model::NoiseSpec>,
}

impl Setup {
    fn read() -> Setup {
        let model_text = read("configs/gap_tensile_tiny.toml");
        let plan_text = read("configs/gap_tensile_plan.toml");
        Setup {
            base: Model::parse(&model_text).expect("model"),
            plan: Plan::parse(&plan_text).expect("plan"),
            noise: parse_noise(NOISE).expect("noise"),
            model_text,
            plan_text,
        }
    }
}

/// One estimate: reused from the record when this build already made it, else computed and
/// appended.
fn estimate(
    setup: &Setup,
    mechanism: &str,
    truth: f64,
    synth_seed: u64,
    cache: Option<&SimCache>,
    record: &mut Record,
) -> Value {
    let setup_hash = input_hash(&json!({
        "model": setup.model_text,
        "plan": setup.plan_text,
        "noise": NOISE, "mechanism": mechanism, "truth": truth, "synth_seed": synth_seed,
    }));
    if let Some(v) = record.reusable.get(&setup_hash) {
        eprintln!("reused {v}");
        return v.clone();
    }
    let (base, plan, noise) = (&setup.base, &setup.plan, &setup.noise);
    let mut truth_model = base.clone();
    truth_model
        .mechanism_values
        .insert(mechanism.to_string(), truth);
    let skeleton = plan.skeleton();
    let reg_t = Registry::for_model(&truth_model, &skeleton).expect("registry");
    let data = synthesize(
        &truth_model,
        plan,
        noise,
        synth_seed,
        &LabSimulator::new(&truth_model, &reg_t),
    )
    .expect("synth");
    let reg = Registry::for_model(base, &data.measurements).expect("registry");
    let mut sim = LabSimulator::new(base, &reg);
    if let Some(c) = cache {
        sim = sim.with_cache(c.clone());
    }
    let started = std::time::Instant::now();
    let e = estimate_mechanism(base, &data, &sim, mechanism, false).expect("estimate");
    let m = e.parameters.last().expect("mechanism interval");
    let line = json!({
        "mechanism": mechanism, "truth": truth, "synth_seed": synth_seed,
        "estimate": e.value, "profile": m.interval, "wald": m.wald,
        "threshold": m.threshold, "sse": e.sse, "min_profile_sse": m.min_sse,
        "profile_points": m.points,
        "recalibrated_sse": e.recalibrated_sse, "simulations": e.simulations,
        "wall_s": started.elapsed().as_secs_f64(),
        "parameters": e.parameters.iter().map(|q| json!({
            "name": q.name, "value": q.value, "profile": q.interval, "wald": q.wald})).collect::<Vec<_>>(),
        "analysis_source": ANALYSIS_SOURCE, "setup": setup_hash,
    });
    eprintln!("{line}");
    writeln!(record.file, "{line}").expect("record");
    line
}

fn study(
    setup: &Setup,
    mechanism: &str,
    truth: f64,
    sets: usize,
    cache: Option<&SimCache>,
    record: &mut Record,
) -> Tally {
    let mut t = Tally {
        n: 0,
        profile: 0,
        wald: 0,
        errors: Vec::new(),
    };
    for set in 0..sets {
        let v = estimate(setup, mechanism, truth, 1000 + set as u64, cache, record);
        // JSON has no infinity: an open end of an interval is written as null.
        let interval = |k: &str| {
            [
                v[k][0].as_f64().unwrap_or(f64::NEG_INFINITY),
                v[k][1].as_f64().unwrap_or(f64::INFINITY),
            ]
        };
        let inside = |iv: [f64; 2]| iv[0] <= truth && truth <= iv[1];
        t.n += 1;
        t.profile += usize::from(inside(interval("profile")));
        t.wald += usize::from(inside(interval("wald")));
        t.errors
            .push(v["estimate"].as_f64().expect("estimate") - truth);
    }
    t
}

#[test]
#[ignore = "coverage study, ~40 tensile analyses: cargo test --release --test gap_coverage -- --ignored --nocapture"]
fn profile_intervals_cover_the_truth_at_their_nominal_rate() {
    let sets: usize = std::env::var("GAP_COVERAGE_SETS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let record_path = std::env::var_os("GAP_COVERAGE_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/data/gap_coverage_lab.jsonl")
        });
    let mut record = Record::open(&record_path);
    let setup = Setup::read();
    let only = std::env::var("GAP_COVERAGE_MECHANISMS").ok();
    // Every data set starts from the same baseline, so the baseline, the signatures and most of
    // the first refit steps are the same simulations: keep them (docs/gap.md, "Simulation cache").
    let cache = std::env::var("GAP_CACHE")
        .ok()
        .map(|d| SimCache::open(Path::new(&d)).expect("GAP_CACHE"));
    let mut failures = Vec::new();
    // Truths off the grid of the analysis' starts (the signature step, its 4 and 16 multiples:
    // 0.05, 0.2, 0.8 for the anisotropy): at -0.2 the refit started at the truth and, its
    // moves below 5 % of a standard error, stayed there in 11 of 20 sets (docs/gap.md,
    // "Intervals"), which tests nothing.
    for (mech, truth) in [("bond_viscosity", 6000.0), ("film_anisotropy", -0.17)] {
        if only
            .as_deref()
            .is_some_and(|o| !o.split(',').any(|m| m == mech))
        {
            continue;
        }
        let t = study(&setup, mech, truth, sets, cache.as_ref(), &mut record);
        let n = t.n as f64;
        let bias = t.errors.iter().sum::<f64>() / n;
        let sd = (t.errors.iter().map(|e| (e - bias).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let p_profile = binomial_p(t.profile, t.n, 0.95);
        let p_wald = binomial_p(t.wald, t.n, 0.95);
        eprintln!(
            "{mech}: truth {truth}; profile coverage {}/{} (95 % CI {:.2}–{:.2}, binomial p {p_profile:.3}); \
             Wald {}/{} (p {p_wald:.3}); bias {bias:.4e} (sd of the estimates {sd:.4e}, se of the bias {:.2e})",
            t.profile,
            t.n,
            wilson(t.profile, t.n)[0],
            wilson(t.profile, t.n)[1],
            t.wald,
            t.n,
            sd / n.sqrt()
        );
        if p_profile < 0.05 {
            failures.push(format!("{mech}: {}/{} covered", t.profile, t.n));
        }
    }
    assert!(failures.is_empty(), "coverage below 95 %: {failures:?}");
}

/// The same study on the closed-form strip of `tests/gap_common` (seed noise of 1 % in the
/// strength, three seeds, forward-difference Jacobians through that noise, curves sampled at 40
/// points): 40 data sets per mechanism, in CI. Both intervals are counted; the profile interval
/// must be consistent with 95 % (binomial p ≥ 0.025 each: family-wise 5 %) and the Wald interval is reported beside it.
#[test]
fn toy_profile_intervals_cover_the_truth_at_their_nominal_rate() {
    use demcal::gap::synth::synthesize as synth;
    let base = gap_common::toy_model("");
    let plan = Plan::parse(gap_common::TENSILE_PLAN).unwrap();
    let noise = parse_noise(gap_common::TENSILE_NOISE).unwrap();
    let mut report = Vec::new();
    for (mech, truth) in [("bond_viscosity", 0.01), ("film_anisotropy", -0.2)] {
        let mut t = (0usize, 0usize, 0usize, Vec::new());
        let mut truth_model = base.clone();
        truth_model.mechanism_values.insert(mech.into(), truth);
        for set in 0..40u64 {
            let data = synth(&truth_model, &plan, &noise, 500 + set, &gap_common::Toy).unwrap();
            let e = estimate_mechanism(&base, &data, &gap_common::Toy, mech, false).unwrap();
            let m = e.parameters.last().unwrap();
            t.0 += 1;
            let covered = m.interval[0] <= truth && truth <= m.interval[1];
            if !covered {
                eprintln!(
                    "toy {mech} set {}: {} [{}, {}] misses {truth}",
                    500 + set,
                    e.value,
                    m.interval[0],
                    m.interval[1]
                );
            }
            t.1 += usize::from(covered);
            t.2 += usize::from(m.wald[0] <= truth && truth <= m.wald[1]);
            t.3.push(e.value - truth);
        }
        let bias = t.3.iter().sum::<f64>() / t.0 as f64;
        eprintln!(
            "toy {mech}: profile {}/{} (p {:.3}), Wald {}/{} (p {:.3}), bias {bias:.3e}",
            t.1,
            t.0,
            binomial_p(t.1, t.0, 0.95),
            t.2,
            t.0,
            binomial_p(t.2, t.0, 0.95)
        );
        report.push((mech, t.1, t.0));
    }
    // Two coverage tests in one: each at 0.025, so that a correct 95 % interval fails this
    // test 5 % of the time, not ~10 % (Bonferroni).
    let level = 0.05 / report.len() as f64;
    for (mech, k, n) in report {
        assert!(
            binomial_p(k, n, 0.95) >= level,
            "{mech}: the profile interval covered the truth {k} of {n} times (binomial p < {level})"
        );
    }
}

#[test]
fn the_binomial_test_of_coverage_is_exact() {
    // 19/20 at q = 0.95 is the most likely outcome; 14/20 is far below (P(X ≤ 14) ≈ 3e-4).
    assert!((binomial_p(19, 20, 0.95) - 1.0).abs() < 1e-9);
    assert!(binomial_p(14, 20, 0.95) < 1e-3);
    let w = wilson(19, 20);
    assert!(w[0] < 0.95 && w[1] > 0.95 && w[0] > 0.7);
}
