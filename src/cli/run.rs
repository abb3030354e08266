//! `demcal run FILE [--out FILE] [--plot FILE.svg] [--threads N]`: read a TOML or JSON spec (by
//! extension), run it through [`demcal::lab::run_experiment`], print the result JSON.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use demcal::lab::spec::read_spec_file;
use indicatif::{ProgressBar, ProgressStyle};

use demcal::lab::{self, ExperimentKind, RunContext};

#[derive(Args)]
pub struct RunArgs {
    /// Experiment file (`.toml` or `.json`).
    pub file: PathBuf,
    /// Write the result JSON here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the experiment's SVG plot here (if it has one).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Threads for contact evaluation inside the simulation.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be >= 1");
    }
    let spec = read_spec_file(&args.file)?;
    let kind = lab::validate_spec(&spec)?;
    let started = Instant::now();
    let bar: Mutex<Option<ProgressBar>> = Mutex::new(None);
    let progress = |f: f64| {
        let mut b = bar.lock().unwrap_or_else(|e| e.into_inner());
        if b.is_none() && started.elapsed() > Duration::from_secs(1) {
            let pb = ProgressBar::new(1000);
            pb.set_style(
                ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent}% eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            *b = Some(pb);
        }
        if let Some(pb) = b.as_ref() {
            pb.set_position((f * 1000.0) as u64);
        }
    };
    let ctx = RunContext::new(args.threads, Some(&progress), None);
    let result = lab::run_experiment(&spec, &ctx);
    if let Some(pb) = bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
        pb.finish_and_clear();
    }
    let result = result?;
    let text = serde_json::to_string_pretty(&result)?;
    match &args.out {
        Some(p) => {
            std::fs::write(p, text + "\n").with_context(|| format!("writing {}", p.display()))?
        }
        None => println!("{text}"),
    }
    if let Some(p) = &args.plot {
        match lab::plot_svg(kind, &result) {
            Some(svg) => {
                std::fs::write(p, svg).with_context(|| format!("writing {}", p.display()))?
            }
            None => eprintln!(
                "note: the {} experiment has no plot; {} not written",
                kind_name(kind),
                p.display()
            ),
        }
    }
    Ok(())
}

fn kind_name(k: ExperimentKind) -> &'static str {
    k.as_str()
}
