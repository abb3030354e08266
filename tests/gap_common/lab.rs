//! Helpers of the hidden-effect tests on the real lab simulator (`LabSimulator` →
//! `lab::run_experiment`): config files, the optional simulation cache, `demcal synth` and
//! `demcal gap` in-process.

use std::time::Instant;

use demcal::gap::mechanism::Registry;
use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{LabSimulator, MeasurementsFile, Model, Report, SimCache, Unobserved, analyze};

/// A file of the repository, by path from its root.
pub fn read(rel: &str) -> String {
    std::fs::read_to_string(format!("{}/{rel}", env!("CARGO_MANIFEST_DIR")))
        .expect("config file readable")
}

/// With `GAP_CACHE=DIR`, finished simulations are kept there and reused by a rerun (e.g. after a
/// change to the held-out folds only the new cases run).
pub fn cached(sim: LabSimulator) -> LabSimulator {
    match std::env::var("GAP_CACHE") {
        Ok(dir) => sim.with_cache(SimCache::open(dir).expect("GAP_CACHE directory")),
        Err(_) => sim,
    }
}

/// `demcal synth` in-process: the truth model simulated on the plan with the real lab.
pub fn synth(truth: &Model, plan: &str, noise: &str, seed: u64) -> MeasurementsFile {
    let plan = Plan::parse(plan).expect("plan parses");
    let sim = cached(LabSimulator::for_plan(truth, &plan).expect("simulator for the plan"));
    synthesize(
        truth,
        &plan,
        &parse_noise(noise).expect("noise parses"),
        seed,
        &sim,
    )
    .expect("synth runs")
}

/// `demcal gap` in-process on the baseline `base`, with its wall time in seconds.
pub fn gap(base: &Model, data: &MeasurementsFile) -> (Report, f64) {
    let registry = Registry::for_model(base, &data.measurements).expect("registry");
    let sim = cached(LabSimulator::new(base, &registry));
    let t = Instant::now();
    let r = analyze(base, data, &sim, &Unobserved).expect("analysis runs");
    (r, t.elapsed().as_secs_f64())
}
