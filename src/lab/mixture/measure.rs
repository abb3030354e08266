//! Measuring a mixture test: the result objects of one run and of a replicate set (the heap's
//! angle and verdict come from [`crate::lab::angle`] and [`crate::lab::heap`]).

use serde_json::{Value, json};

use crate::lab::LabError;
use crate::lab::angle::AngleFit;
use crate::lab::heap::HeapVerdict;
use crate::lab::kernel::replicates::{
    NoHeapSeed, SeedRun, run_entry, seed_warnings, split_failed, summarize,
};
use crate::lab::repose::measure::{HeapSettings, SHARED_FIELDS, with_heap};

use super::Deposit;
use super::blocks::BlockSource;
use super::build::Block;
use super::spec::{MixtureConfig, MixtureMethod};

/// One seed's outcome.
#[derive(Debug, Clone)]
pub struct MixtureRun {
    pub seed: u64,
    pub fit: AngleFit,
    /// The cone verdict (always `formed`: a run without a heap is an error).
    pub heap: HeapVerdict,
    /// How the mixture reached the plate (blocks of the lifted cylinder, or the pour's batches).
    pub deposit: Deposit,
    pub particles: usize,
    pub soil_particles: usize,
    pub film_particles: usize,
    pub bonds_formed: usize,
    pub bonds_intact: usize,
    pub at_rest: bool,
    pub settle_time_s: f64,
    pub simulated_time_s: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    pub warnings: Vec<String>,
}

/// The per-layer entries of a block (lifted cylinder).
fn block_json(b: &Block, src: &BlockSource) -> Value {
    let c = b.piece_counts();
    json!({
        "layer": b.layer,
        "pieces": { "small": c.small, "medium": c.medium, "large": c.large },
        "film_particles": b.film_particles(),
        "soil_particles": b.grains.len() - b.film_particles(),
        "bonds_formed": b.bonds_formed,
        "bonds_intact": b.bonds_intact,
        "block_height_mm": b.height_m * 1e3,
        "block_at_rest": b.at_rest,
        "block_seed": b.seed,
        "cache_key": src.key,
        "cache_file": src.file,
        "reused": src.reused,
    })
}

/// JSON of one run (what `demcal run` prints for `replicates = 1`).
pub fn run_json(cfg: &MixtureConfig, run: &MixtureRun) -> Value {
    let (method, layers) = match &run.deposit {
        Deposit::Cylinder { blocks, .. } => (
            MixtureMethod::Cylinder,
            blocks.iter().map(|(b, src)| block_json(b, src)).collect(),
        ),
        Deposit::Pour { layers, .. } => (MixtureMethod::Pour, json!(layers)),
    };
    let mut out = json!({
        "experiment": "mixture_repose",
        "method": method,
        "particles": run.particles,
        "soil_particles": run.soil_particles,
        "film_particles": run.film_particles,
        "layers": layers,
        "bonds_formed": run.bonds_formed,
        "bonds_intact": run.bonds_intact,
        "at_rest": run.at_rest,
        "settle_time_s": run.settle_time_s,
        "simulated_time_s": run.simulated_time_s,
        "time_step_s": run.time_step_s,
        "steps": run.steps,
        "wall_time_s": run.wall_time_s,
        "seed": run.seed,
        "warnings": run.warnings,
    });
    if let Some(o) = out.as_object_mut() {
        match &run.deposit {
            Deposit::Cylinder {
                block_wall_time_s, ..
            } => {
                o.insert("block_wall_time_s".into(), json!(block_wall_time_s));
            }
            Deposit::Pour { batches, .. } => {
                o.insert("batches".into(), json!(batches));
            }
        }
    }
    with_heap(out, &run.fit, &run.heap, cfg)
}

impl HeapSettings for MixtureConfig {
    fn input_hash(&self) -> &str {
        &self.input_hash
    }
    fn covariates(&self) -> &Value {
        &self.covariates
    }
}

impl SeedRun for MixtureRun {
    fn seed(&self) -> u64 {
        self.seed
    }
    fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The result of a replicate set: seeds without a heap are listed with their causes, never
/// averaged, and the set stands only while at least half of its seeds formed one
/// ([`split_failed`]).
pub(super) fn many_json(
    cfg: &MixtureConfig,
    outcomes: Vec<Result<MixtureRun, NoHeapSeed>>,
    wall_time_s: f64,
) -> Result<Value, LabError> {
    let verdicts: Vec<Value> = outcomes
        .iter()
        .map(|o| match o {
            Ok(r) => json!({"seed": r.seed, "formed": true, "angle_deg": r.fit.angle_deg}),
            Err((seed, causes)) => json!({"seed": seed, "formed": false, "causes": causes}),
        })
        .collect();
    let (runs, failed) = split_failed(outcomes)?;
    let angles: Vec<f64> = runs.iter().map(|r| r.fit.angle_deg).collect();
    let summary = summarize(&angles);
    let mut first = run_json(cfg, &runs[0]);
    let per_run: Vec<Value> = runs
        .iter()
        .map(|r| run_entry(run_json(cfg, r), &SHARED_FIELDS))
        .collect();
    let mut warnings = seed_warnings(&runs);
    warnings.extend(
        failed
            .iter()
            .map(|(seed, c)| format!("seed {seed}: no heap formed ({c}); left out of the summary")),
    );
    if let Some(o) = first.as_object_mut() {
        o.insert("replicates".into(), json!(cfg.plan.replicates));
        o.insert("angle_deg".into(), json!(summary.mean));
        o.insert("angle_sd_deg".into(), json!(summary.sd));
        o.insert("angles_deg".into(), json!(angles));
        o.insert("summary".into(), json!({ "angle_deg": summary }));
        o.insert("verdicts".into(), json!(verdicts));
        o.insert(
            "heaps_not_formed".into(),
            json!(
                failed
                    .iter()
                    .map(|(seed, c)| json!({"seed": seed, "causes": c}))
                    .collect::<Vec<_>>()
            ),
        );
        o.insert("at_rest".into(), json!(runs.iter().all(|r| r.at_rest)));
        o.insert("seed".into(), json!(cfg.plan.seed));
        o.insert("runs".into(), json!(per_run));
        o.insert("warnings".into(), json!(warnings));
        o.insert("wall_time_s".into(), json!(wall_time_s));
    }
    Ok(first)
}
