//! The `demcal` command line. With no subcommand it starts the job server (`demcal serve`).
//!
//! The subcommands live in [`cli`], part of the binary, not the library: they are where flags
//! are parsed, errors become `anyhow` reports and results are printed, so the library keeps
//! typed (`thiserror`) errors only.

use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "demcal",
    version,
    about = "Calibrate DEM models of soil and mulch film against lab data"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Start the job server (the default with no subcommand).
    Serve(cli::serve::ServeArgs),
    /// Run one experiment file (scene, repose, tensile, mixture_repose) and print its result JSON.
    Run(cli::run::RunArgs),
    /// Fit a quadratic response surface with ANOVA to a CSV of DOE runs.
    Fit(cli::fit::FitArgs),
    /// Run the engine throughput benchmark (docs/perf/engine.md).
    Bench(cli::bench::BenchArgs),
    /// Model-gap analysis: what the calibrated model gets wrong, and why.
    Gap(cli::gap::GapArgs),
    /// Write a synthetic measurements file from a model (for planning and testing `gap`).
    Synth(cli::gap::SynthArgs),
    /// Manage API tokens.
    Token(cli::serve::TokenArgs),
    /// Take jobs from a shared database and run them (no HTTP server): one of a fleet.
    Worker(cli::worker::WorkerArgs),
    /// Write an `sbatch --array` script of pilot jobs, each a `demcal worker --exit-when-idle`.
    SlurmScript(cli::slurm::SlurmArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => cli::serve::run(cli::serve::ServeArgs::default()),
        Some(Command::Serve(a)) => cli::serve::run(a),
        Some(Command::Run(a)) => cli::run::run(a),
        Some(Command::Fit(a)) => cli::fit::run(a),
        Some(Command::Bench(a)) => cli::bench::run(a),
        Some(Command::Gap(a)) => cli::gap::run(a),
        Some(Command::Synth(a)) => cli::gap::synth(a),
        Some(Command::Token(a)) => cli::serve::token(a),
        Some(Command::Worker(a)) => cli::worker::run(a),
        Some(Command::SlurmScript(a)) => cli::slurm::run(a),
    }
}
