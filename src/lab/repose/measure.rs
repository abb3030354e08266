//! Measuring a repose test: the heap's grains, its angle and cone verdict, and the result objects
//! of one run and of a replicate set.

use serde_json::{Value, json};

use crate::dem::World;
use crate::lab::LabError;
use crate::lab::angle::{AngleFit, extract, profile_chart};
use crate::lab::heap::HeapVerdict;
use crate::lab::kernel::replicates::{
    NoHeapSeed, SeedRun, run_entry, seed_warnings, split_failed, summarize,
};
use crate::plot::Plot;
use crate::provenance;

use super::spec::{Method, ReposeConfig};

/// One seed's outcome.
#[derive(Debug, Clone)]
pub struct ReposeRun {
    pub seed: u64,
    pub fit: AngleFit,
    /// The cone verdict (always `formed`: a run without a heap is an error).
    pub heap: HeapVerdict,
    pub particles: usize,
    pub particles_in_heap: usize,
    pub particles_retained: usize,
    pub at_rest: bool,
    pub settle_time_s: f64,
    pub simulated_time_s: f64,
    pub ke_per_particle_j: f64,
    pub ke_threshold_j: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub warnings: Vec<String>,
}

impl SeedRun for ReposeRun {
    fn seed(&self) -> u64 {
        self.seed
    }
    fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The heap on the plate: its angle, its cone verdict and the grains left above `below_z` (in
/// the funnel). A jammed funnel is an error; a heap that is no cone is [`LabError::NoHeap`].
pub(super) struct Heap {
    pub fit: AngleFit,
    pub verdict: HeapVerdict,
    pub in_heap: usize,
    pub retained: usize,
}

pub(super) fn measure_heap(
    world: &World,
    cfg: &ReposeConfig,
    seed: u64,
    below_z: f64,
    settle_s: f64,
    warnings: &mut Vec<String>,
) -> Result<Heap, LabError> {
    let positions = world.positions();
    let radii = world.radii();
    let mut heap_p = Vec::with_capacity(positions.len());
    let mut heap_r = Vec::with_capacity(positions.len());
    for (p, r) in positions.iter().zip(&radii) {
        if p.z + r < below_z && p.z > -r {
            heap_p.push([p.x, p.y, p.z]);
            heap_r.push(*r);
        }
    }
    let retained = positions.len() - heap_p.len();
    if (heap_p.len() as f64) < 0.5 * positions.len() as f64 {
        return Err(LabError::Other(format!(
            "funnel jammed: {retained} of {} grains stayed in the funnel after {:.2} s (cohesion or a narrow outlet); \
             widen funnel.outlet_diameter_mm or use method = \"cylinder\"",
            positions.len(),
            settle_s
        )));
    }
    if retained as f64 > 0.05 * positions.len() as f64 {
        warnings.push(format!(
            "{retained} of {} grains stayed in the funnel (jammed or sticking): the heap is short of sample",
            positions.len()
        ));
    }
    let fit = extract(&heap_p, &heap_r, 0.0, None, &cfg.angle)?;
    let wall_radius_m = match cfg.method {
        Method::Cylinder => Some(0.5 * cfg.cylinder.diameter_mm * 1e-3),
        Method::Funnel | Method::Pour => None,
    };
    let verdict = HeapVerdict::judge(&fit, wall_radius_m, &cfg.heap).into_result(seed)?;
    if cfg.method == Method::Funnel && fit.heap_height_m > below_z - 2.0 * cfg.mean_diameter_m() {
        warnings
            .push("the heap reaches the funnel outlet: raise funnel.outlet_height_mm".to_string());
    }
    Ok(Heap {
        fit,
        verdict,
        in_heap: heap_p.len(),
        retained,
    })
}

/// JSON of one run (what `demcal run` prints for `replicates = 1`).
pub fn run_json(cfg: &ReposeConfig, run: &ReposeRun) -> Value {
    let out = json!({
        "experiment": "repose",
        "method": cfg.method,
        "particles": run.particles,
        "particles_in_heap": run.particles_in_heap,
        "particles_retained": run.particles_retained,
        "at_rest": run.at_rest,
        "settle_time_s": run.settle_time_s,
        "simulated_time_s": run.simulated_time_s,
        "rest": {
            "ke_per_particle_j": run.ke_per_particle_j,
            "ke_threshold_j": run.ke_threshold_j,
            "criterion": "translational KE/N < ke_ratio * m_mean * g * d_mean and heap height steady within height_tolerance_d * d_mean, both for hold_s",
        },
        "time_step_s": run.time_step_s,
        "steps": run.steps,
        "wall_time_s": run.wall_time_s,
        "seed": run.seed,
        "warnings": run.warnings,
    });
    with_heap(out, &run.fit, &run.heap, cfg)
}

/// What a heap test's result records of its config.
pub(crate) trait HeapSettings: serde::Serialize {
    fn input_hash(&self) -> &str;
    fn covariates(&self) -> &Value;
}

impl HeapSettings for ReposeConfig {
    fn input_hash(&self) -> &str {
        &self.input_hash
    }
    fn covariates(&self) -> &Value {
        &self.covariates
    }
}

/// A heap test's run object with the heap's angle, shape and verdict and the provenance of its
/// config added (repose, mixture).
pub(crate) fn with_heap(
    mut out: Value,
    fit: &AngleFit,
    heap: &HeapVerdict,
    cfg: &impl HeapSettings,
) -> Value {
    if let Some(o) = out.as_object_mut() {
        for (k, v) in [
            ("input_hash", json!(cfg.input_hash())),
            ("engine_version", json!(provenance::ENGINE_VERSION)),
            ("covariates", cfg.covariates().clone()),
            ("settings", json!(cfg)),
            ("angle_deg", json!(fit.angle_deg)),
            ("angles_deg", json!(fit.angles_deg)),
            ("angle_sd_deg", json!(fit.angle_sd_deg)),
            ("mean_r2", json!(fit.mean_r2)),
            ("geometric_angle_deg", json!(fit.geometric_angle_deg)),
            ("heap", json!(heap)),
            ("heap_height_mm", json!(fit.heap_height_m * 1e3)),
            ("base_radius_mm", json!(fit.base_radius_m * 1e3)),
            ("profile", json!(fit)),
        ] {
            o.insert(k.to_string(), v);
        }
    }
    out
}

/// The fields a replicate result states once, left out of its `runs` entries.
pub(crate) const SHARED_FIELDS: [&str; 6] = [
    "settings",
    "profile",
    "input_hash",
    "engine_version",
    "experiment",
    "covariates",
];

/// The result of a single seed (a seed without a heap is [`LabError::NoHeap`]).
pub(super) fn one_json(
    cfg: &ReposeConfig,
    outcome: Result<ReposeRun, NoHeapSeed>,
) -> Result<Value, LabError> {
    match outcome {
        Ok(run) => Ok(run_json(cfg, &run)),
        Err((seed, causes)) => Err(LabError::NoHeap { seed, causes }),
    }
}

/// The result of a replicate set: seeds without a heap are listed, never averaged, and the set
/// stands only while at least half of its seeds formed one ([`split_failed`]).
pub(super) fn many_json(
    cfg: &ReposeConfig,
    outcomes: Vec<Result<ReposeRun, NoHeapSeed>>,
    wall_time_s: f64,
) -> Result<Value, LabError> {
    let (runs, failed) = split_failed(outcomes)?;
    Ok(replicates_json(cfg, &runs, &failed, wall_time_s))
}

/// JSON of a replicate set: the angle summarized over the seeds that formed a heap, the failed
/// seeds listed.
fn replicates_json(
    cfg: &ReposeConfig,
    runs: &[ReposeRun],
    failed: &[NoHeapSeed],
    wall_time_s: f64,
) -> Value {
    let angles: Vec<f64> = runs.iter().map(|r| r.fit.angle_deg).collect();
    let summary = summarize(&angles);
    let settle = summarize(&runs.iter().map(|r| r.settle_time_s).collect::<Vec<_>>());
    let mut warnings = seed_warnings(runs);
    warnings.extend(
        failed
            .iter()
            .map(|(seed, c)| format!("seed {seed}: no heap formed ({c}); left out of the summary")),
    );
    json!({
        "experiment": "repose",
        "method": cfg.method,
        "replicates": cfg.plan.replicates,
        "angle_deg": summary.mean,
        "angle_sd_deg": summary.sd,
        "angles_deg": angles,
        "summary": { "angle_deg": summary, "settle_time_s": settle },
        "heaps_not_formed": failed.iter().map(|(seed, c)| json!({"seed": seed, "causes": c})).collect::<Vec<_>>(),
        "particles": runs[0].particles,
        "settle_time_s": settle.mean,
        "at_rest": runs.iter().all(|r| r.at_rest),
        "seed": cfg.plan.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "covariates": cfg.covariates,
        "settings": cfg,
        "profile": runs[0].fit,
        "runs": runs.iter().map(|r| run_entry(run_json(cfg, r), &SHARED_FIELDS)).collect::<Vec<_>>(),
        "warnings": warnings,
        "wall_time_s": wall_time_s,
    })
}

/// The pile profile of the (first) run with the fitted lines (repose and mixture results).
pub fn plot_svg(result: &Value) -> Option<String> {
    let fit: AngleFit = serde_json::from_value(result.get("profile")?.clone()).ok()?;
    Some(profile_chart(&fit).to_svg())
}
