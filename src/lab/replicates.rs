//! Replicate statistics (mean, sample standard deviation, 95 % t-interval of the mean) and the
//! parallel runner that produces the replicates ([`run_seeds`]).

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::sync::Mutex;

use rayon::prelude::*;

use super::{LabError, RunContext};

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
