//! `demcal slurm-script`: write an `sbatch --array` script whose tasks are pilot jobs, each one
//! `demcal worker --exit-when-idle S` against the shared database. Slurm supplies the machines;
//! the database is the queue, so a pilot that starts late or dies early loses nothing: its job's
//! lease runs out and another worker reruns it.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

#[derive(Args, Debug)]
pub struct SlurmArgs {
    /// The shared PostgreSQL database the pilots work from (`postgres://user@host/db`).
    #[arg(long, env = "DEMCAL_DB")]
    pub db: String,
    /// Pilot jobs in the array (1–10000).
    #[arg(long, default_value_t = 4)]
    pub pilots: u32,
    /// CPUs per pilot (`--cpus-per-task`), also the worker's `--threads` (1–1024).
    #[arg(long, default_value_t = 1)]
    pub threads: u32,
    /// Seconds a pilot stays with nothing to do before it exits and frees its allocation.
    #[arg(long, default_value_t = 60.0)]
    pub exit_when_idle: f64,
    /// Slurm wall-time limit of each pilot (`--time`, e.g. `02:00:00`).
    #[arg(long, default_value = "01:00:00")]
    pub time: String,
    /// Slurm partition (`--partition`); the cluster's default when absent.
    #[arg(long)]
    pub partition: Option<String>,
    /// Where each pilot's log goes (`--output`, Slurm patterns such as %A and %a allowed).
    #[arg(long, default_value = "demcal-pilot-%A_%a.out")]
    pub output: String,
    /// The demcal binary on the compute nodes (default: this binary's path).
    #[arg(long)]
    pub demcal: Option<PathBuf>,
    /// A config file passed to each worker (`--config`), as readable on the compute nodes.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Kinds the pilots claim (comma-separated); default any.
    #[arg(long, value_delimiter = ',')]
    pub kinds: Vec<String>,
    /// Write the script here instead of to standard output.
    #[arg(long, short = 'o')]
    pub out: Option<PathBuf>,
}

/// Single-quote `s` for a POSIX shell.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The script text for `args` (`demcal` is the binary path the pilots run).
pub fn script(args: &SlurmArgs, demcal: &str) -> anyhow::Result<String> {
    anyhow::ensure!(
        (1..=10_000).contains(&args.pilots),
        "--pilots {}: expected 1 to 10000",
        args.pilots
    );
    anyhow::ensure!(
        (1..=1024).contains(&args.threads),
        "--threads {}: expected 1 to 1024",
        args.threads
    );
    anyhow::ensure!(
        args.exit_when_idle.is_finite() && args.exit_when_idle >= 0.0,
        "--exit-when-idle {}: expected a number of seconds ≥ 0",
        args.exit_when_idle
    );
    anyhow::ensure!(
        !args.time.is_empty()
            && args
                .time
                .chars()
                .all(|c| c.is_ascii_digit() || c == ':' || c == '-'),
        "--time {:?}: expected a Slurm time such as 30:00, 02:00:00 or 1-00:00:00",
        args.time
    );
    for (flag, v) in [
        ("--output", Some(args.output.as_str())),
        ("--partition", args.partition.as_deref()),
    ] {
        if let Some(v) = v {
            anyhow::ensure!(
                !v.is_empty() && !v.chars().any(|c| c.is_whitespace() || c == '\''),
                "{flag} {v:?}: expected a value without spaces or quotes"
            );
        }
    }
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str(
        "# demcal pilot jobs: each array task is one `demcal worker` that takes jobs from the\n",
    );
    s.push_str("# shared database until it has been idle for --exit-when-idle seconds.\n");
    s.push_str("#SBATCH --job-name=demcal-pilot\n");
    s.push_str(&format!("#SBATCH --array=0-{}\n", args.pilots - 1));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!("#SBATCH --cpus-per-task={}\n", args.threads));
    s.push_str(&format!("#SBATCH --time={}\n", args.time));
    s.push_str(&format!("#SBATCH --output={}\n", args.output));
    if let Some(p) = &args.partition {
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!("export DEMCAL_DB={}\n", sh_quote(&args.db)));
    let mut cmd = format!(
        "exec {} worker --threads \"${{SLURM_CPUS_PER_TASK:-{}}}\" --exit-when-idle {}",
        sh_quote(demcal),
        args.threads,
        args.exit_when_idle
    );
    if let Some(c) = &args.config {
        cmd.push_str(&format!(" --config {}", sh_quote(&c.display().to_string())));
    }
    if !args.kinds.is_empty() {
        cmd.push_str(&format!(" --kinds {}", sh_quote(&args.kinds.join(","))));
    }
    s.push_str(&cmd);
    s.push('\n');
    Ok(s)
}

pub fn run(args: SlurmArgs) -> anyhow::Result<()> {
    let demcal = match &args.demcal {
        Some(p) => p.display().to_string(),
        None => std::env::current_exe()
            .context("finding this binary's path (give --demcal)")?
            .display()
            .to_string(),
    };
    let text = script(&args, &demcal)?;
    match &args.out {
        Some(path) => {
            std::fs::write(path, &text).with_context(|| format!("writing {}", path.display()))?;
            eprintln!(
                "wrote {}; submit it with `sbatch {}`",
                path.display(),
                path.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}
