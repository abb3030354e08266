//! Replicates of one spec: the fan-out over seeds ([`fan_out`], [`run_seeds`]), the statistics
//! of a replicate set (mean, sample standard deviation, 95 % t-interval of the mean) and the
//! pieces every experiment's replicate result is assembled from (seed-prefixed warnings, per-run
//! objects without the shared fields, failed measurements left out of the summary).

use serde::Serialize;
use serde_json::Value;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::sync::Mutex;

use rayon::prelude::*;

use std::time::Instant;

use super::range::{self, check_count};
use crate::lab::{LabError, RunContext};

/// How a spec asks to be replicated: `replicates` seeds from `seed`, and the engine threads of
/// one simulation when the spec fixes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ReplicatePlan {
    pub seed: u64,
    pub replicates: usize,
    pub threads: Option<usize>,
}

impl ReplicatePlan {
    /// The plan of a spec's `seed`, `replicates` and `threads`, checked against
    /// [`range::REPLICATES`] and [`range::THREADS`].
    pub fn checked(seed: u64, replicates: usize, threads: Option<usize>) -> Result<Self, LabError> {
        Ok(ReplicatePlan {
            seed,
            replicates: check_count("replicates", replicates, range::REPLICATES)?,
            threads: threads
                .map(|t| check_count("threads", t, range::THREADS))
                .transpose()?,
        })
    }
}

/// Run an experiment's replicate plan ([`fan_out`]): `run` for each seed (with the seed, the
/// engine threads and its sub-context), then `one` for the result of a single-seed plan or
/// `many` for a replicate set (with the set's wall time, s).
pub fn replicated<C: Sync, T: Send>(
    cfg: &C,
    plan: &ReplicatePlan,
    ctx: &RunContext,
    run: fn(&C, u64, usize, &RunContext) -> Result<T, LabError>,
    one: fn(&C, T) -> Result<Value, LabError>,
    many: fn(&C, Vec<T>, f64) -> Result<Value, LabError>,
) -> Result<Value, LabError> {
    let start = Instant::now();
    let mut runs = fan_out(plan, ctx, |seed, threads, sub| run(cfg, seed, threads, sub))?;
    if plan.replicates == 1
        && let Some(run) = runs.pop()
    {
        return one(cfg, run);
    }
    many(cfg, runs, start.elapsed().as_secs_f64())
}

/// One seed's run, as the replicate summary needs it.
pub trait SeedRun {
    fn seed(&self) -> u64;
    fn warnings(&self) -> &[String];
}

/// Run the plan: one seed with the spec's threads (else the context's), or `replicates` seeds in
/// parallel (rayon, [`run_seeds`]) with the spec's threads (else 1 each, since the replicates
/// already fill the cores). `run` gets the seed, the engine threads and its sub-context.
pub fn fan_out<T: Send>(
    plan: &ReplicatePlan,
    ctx: &RunContext,
    run: impl Fn(u64, usize, &RunContext) -> Result<T, LabError> + Sync,
) -> Result<Vec<T>, LabError> {
    if plan.replicates == 1 {
        return Ok(vec![run(
            plan.seed,
            plan.threads.unwrap_or(ctx.threads),
            ctx,
        )?]);
    }
    let threads = plan.threads.unwrap_or(1);
    run_seeds(plan.replicates, plan.seed, ctx, |seed, sub| {
        run(seed, threads, sub)
    })
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1 in the denominator); 0 for n = 1.
    pub sd: f64,
    /// 95 % confidence interval of the mean, `mean ± t(0.975, n−1)·sd/√n`; equal to the mean for n = 1.
    pub ci95: [f64; 2],
}

/// Run `n` replicates with seeds `seed, seed + 1, …` in parallel (rayon), each with a sub-context
/// whose progress is folded into the caller's as the mean over replicates. Results come back in
/// seed order; the first error wins.
pub fn run_seeds<T: Send>(
    n: usize,
    seed: u64,
    ctx: &RunContext,
    run: impl Fn(u64, &RunContext) -> Result<T, LabError> + Sync,
) -> Result<Vec<T>, LabError> {
    let done = Mutex::new(vec![0.0f64; n]);
    (0..n)
        .into_par_iter()
        .map(|k| {
            let report = |f: f64| {
                if let Ok(mut d) = done.lock() {
                    d[k] = f;
                    ctx.progress(d.iter().sum::<f64>() / d.len() as f64);
                }
            };
            let sub = ctx.with_progress(&report);
            run(seed.wrapping_add(k as u64), &sub)
        })
        .collect()
}

/// A seed whose heap did not form, with its causes.
pub type NoHeapSeed = (u64, String);

/// One seed's outcome with a heap that did not form kept as a failed measurement
/// ([`LabError::NoHeap`] → `Err((seed, causes))`); every other error stays an error.
pub fn no_heap_as_failed<T>(
    outcome: Result<T, LabError>,
) -> Result<Result<T, NoHeapSeed>, LabError> {
    match outcome {
        Ok(run) => Ok(Ok(run)),
        Err(LabError::NoHeap { seed, causes }) => Ok(Err((seed, causes))),
        Err(other) => Err(other),
    }
}

/// Seeds whose heap did not form are failed measurements: they are listed, never averaged. The
/// replicate set stands only while at least half of its seeds formed a cone.
pub fn split_failed<T>(
    outcomes: Vec<Result<T, NoHeapSeed>>,
) -> Result<(Vec<T>, Vec<NoHeapSeed>), LabError> {
    let n = outcomes.len();
    let (mut runs, mut failed) = (Vec::new(), Vec::new());
    for o in outcomes {
        match o {
            Ok(r) => runs.push(r),
            Err(f) => failed.push(f),
        }
    }
    if runs.is_empty() || 2 * failed.len() > n {
        let causes: Vec<String> = failed
            .iter()
            .map(|(seed, c)| format!("seed {seed}: {c}"))
            .collect();
        return Err(LabError::NoHeap {
            seed: failed.first().map_or(0, |f| f.0),
            causes: format!(
                "{} of {n} seeds formed no heap ({})",
                failed.len(),
                causes.join("; ")
            ),
        });
    }
    Ok((runs, failed))
}

/// Every run's warnings, each prefixed with its seed.
pub fn seed_warnings<R: SeedRun>(runs: &[R]) -> Vec<String> {
    runs.iter()
        .flat_map(|r| {
            r.warnings()
                .iter()
                .map(move |w| format!("seed {}: {w}", r.seed()))
        })
        .collect()
}

/// One run's result object as an entry of a replicate result's `runs`: without the fields the
/// replicate result states once for all (`keys`).
pub fn run_entry(mut run_json: Value, keys: &[&str]) -> Value {
    if let Some(o) = run_json.as_object_mut() {
        for k in keys {
            o.remove(*k);
        }
    }
    run_json
}

/// The summary of one quantity over the runs that have it.
pub fn summarize_by<R>(runs: &[R], value: impl Fn(&R) -> Option<f64>) -> Summary {
    let xs: Vec<f64> = runs.iter().filter_map(value).collect();
    summarize(&xs)
}

pub fn summarize(values: &[f64]) -> Summary {
    let n = values.len();
    if n == 0 {
        return Summary {
            n,
            mean: f64::NAN,
            sd: f64::NAN,
            ci95: [f64::NAN, f64::NAN],
        };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Summary {
            n,
            mean,
            sd: 0.0,
            ci95: [mean, mean],
        };
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let sd = var.sqrt();
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(f64::NAN);
    let half = t * sd / (n as f64).sqrt();
    Summary {
        n,
        mean,
        sd,
        ci95: [mean - half, mean + half],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_interval_matches_table() {
        // n = 3, t(0.975, 2) = 4.302653
        let s = summarize(&[1.0, 2.0, 3.0]);
        assert!((s.mean - 2.0).abs() < 1e-12);
        assert!((s.sd - 1.0).abs() < 1e-12);
        let half = 4.302652729749464 / 3f64.sqrt();
        assert!((s.ci95[1] - (2.0 + half)).abs() < 1e-9);
    }
}
