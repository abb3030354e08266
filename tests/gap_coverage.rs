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
//! `cargo test --release --test gap_coverage -- --ignored --nocapture` (about 40 analyses;
//! `GAP_COVERAGE_SETS=N` for another size, `GAP_COVERAGE_OUT=FILE` writes every estimate as JSON
//! lines). Results: docs/gap.md, "Intervals".

use std::io::Write;
use std::path::Path;

use demcal::gap::analysis::estimate_mechanism;
use demcal::gap::mechanism::Registry;
use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{LabSimulator, Model};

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

fn study(mechanism: &str, truth: f64, sets: usize, out: &mut Option<std::fs::File>) -> Tally {
    let base = Model::parse(&read("configs/gap_tensile_tiny.toml")).expect("model");
    let plan = Plan::parse(&read("configs/gap_tensile_plan.toml")).expect("plan");
    let noise = parse_noise(NOISE).expect("noise");
    let mut truth_model = base.clone();
    truth_model
        .mechanism_values
        .insert(mechanism.to_string(), truth);
    let mut t = Tally {
        n: 0,
        profile: 0,
        wald: 0,
        errors: Vec::new(),
    };
    for set in 0..sets {
        let synth_seed = 1000 + set as u64;
        let skeleton = plan.skeleton();
        let reg_t = Registry::for_model(&truth_model, &skeleton).expect("registry");
        let data = synthesize(
            &truth_model,
            &plan,
            &noise,
            synth_seed,
            &LabSimulator::new(&truth_model, &reg_t),
        )
        .expect("synth");
        let reg = Registry::for_model(&base, &data.measurements).expect("registry");
        let sim = LabSimulator::new(&base, &reg);
        let e = estimate_mechanism(&base, &data, &sim, mechanism).expect("estimate");
        let m = e.parameters.last().expect("mechanism interval");
        let inside = |iv: [f64; 2]| iv[0] <= truth && truth <= iv[1];
        t.n += 1;
        t.profile += usize::from(inside(m.interval));
        t.wald += usize::from(inside(m.wald));
        t.errors.push(e.value - truth);
        let line = serde_json::json!({
            "mechanism": mechanism, "truth": truth, "synth_seed": synth_seed,
            "estimate": e.value, "profile": m.interval, "wald": m.wald,
            "threshold": m.threshold, "sse": e.sse, "min_profile_sse": m.min_sse,
            "recalibrated_sse": e.recalibrated_sse, "simulations": e.simulations,
            "parameters": e.parameters.iter().map(|q| serde_json::json!({
                "name": q.name, "value": q.value, "profile": q.interval, "wald": q.wald})).collect::<Vec<_>>(),
        });
        eprintln!("{line}");
        if let Some(f) = out.as_mut() {
            let _ = writeln!(f, "{line}");
        }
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
    let mut out = std::env::var("GAP_COVERAGE_OUT")
        .ok()
        .map(|p| std::fs::File::create(p).expect("GAP_COVERAGE_OUT"));
    let mut failures = Vec::new();
    for (mech, truth) in [("bond_viscosity", 6000.0), ("film_anisotropy", -0.2)] {
        let t = study(mech, truth, sets, &mut out);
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

#[test]
fn the_binomial_test_of_coverage_is_exact() {
    // 19/20 at q = 0.95 is the most likely outcome; 14/20 is far below (P(X ≤ 14) ≈ 3e-4).
    assert!((binomial_p(19, 20, 0.95) - 1.0).abs() < 1e-9);
    assert!(binomial_p(14, 20, 0.95) < 1e-3);
    let w = wilson(19, 20);
    assert!(w[0] < 0.95 && w[1] > 0.95 && w[0] > 0.7);
}
