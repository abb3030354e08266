//! `demcal bench [--variant hm|jkr] [--packing FILE] [--threads N] [--warmup N] [--steps N]`:
//! the engine throughput benchmark of docs/perf/engine.md, one JSON object on stdout.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};

use demcal::dem::benchmark::{self, BenchConfig, Variant};

#[derive(Clone, Copy, ValueEnum)]
pub enum VariantArg {
    Hm,
    Jkr,
}

#[derive(Args)]
pub struct BenchArgs {
    #[arg(long, value_enum, default_value = "hm")]
    pub variant: VariantArg,
    /// Packing CSV (`id,x,y,z,radius`, `.gz` allowed).
    #[arg(
        long,
        default_value = "../shared/bench/packing_10k.csv",
        env = "DEMCAL_BENCH_PACKING"
    )]
    pub packing: PathBuf,
    /// Box side (m); default: the packing's extent rounded to whole centimetres (0.08 for 10k).
    #[arg(long)]
    pub box_m: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    #[arg(long, default_value_t = 1000)]
    pub warmup: u64,
    #[arg(long, default_value_t = 2000)]
    pub steps: u64,
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.threads >= 1, "--threads must be >= 1");
    let bytes = std::fs::read(&args.packing)
        .with_context(|| format!("reading {}", args.packing.display()))?;
    let gz = args.packing.extension().is_some_and(|e| e == "gz");
    let packing = benchmark::read_packing(&bytes, gz)?;
    let box_side_m = args
        .box_m
        .unwrap_or_else(|| benchmark::box_side_for(&packing));
    let config = BenchConfig {
        variant: match args.variant {
            VariantArg::Hm => Variant::Hm,
            VariantArg::Jkr => Variant::Jkr,
        },
        packing,
        box_side_m,
        threads: args.threads,
        warmup_steps: args.warmup,
        timed_steps: args.steps,
    };
    let report = benchmark::run(&config)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
