//! `demcal gap` and `demcal synth`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use demcal::gap::mechanism::Registry;
use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{LabSimulator, MeasurementsFile, Model, OnProgress, SimCache, analyze, svg};

#[derive(Args)]
pub struct GapArgs {
    /// Measurements file (JSON or TOML; a Korla-style data file is read as measurements).
    #[arg(long)]
    pub measurements: PathBuf,
    /// Model file (TOML or JSON): templates, calibrated parameters, noise, options.
    #[arg(long)]
    pub model: PathBuf,
    /// Write the report JSON here (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the report plot (SVG) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the extended model file (when a cause is named) here.
    #[arg(long)]
    pub extended_model: Option<PathBuf>,
    /// Keep finished simulations in this directory and reuse them when the same case (engine
    /// version, spec, seed) comes up again, e.g. in a rerun with other analysis options.
    #[arg(long)]
    pub cache: Option<PathBuf>,
}

#[derive(Args)]
pub struct SynthArgs {
    /// Model file to simulate (switch mechanisms on with `mechanism_values` or --mechanism).
    #[arg(long)]
    pub model: PathBuf,
    /// Plan: `[[measurements]]` with experiment, conditions, replicates, responses, curve_points.
    #[arg(long)]
    pub plan: PathBuf,
    /// Measurement noise per response: `angle_deg=0.5,peak_force_n=2%,curve=3%`.
    #[arg(long)]
    pub noise: String,
    #[arg(long)]
    pub seed: u64,
    /// Switch a mechanism on: `NAME=VALUE` (repeatable).
    #[arg(long = "mechanism")]
    pub mechanisms: Vec<String>,
    /// Write the measurements file here (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn read(path: &PathBuf) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

fn bar() -> ProgressBar {
    let pb = ProgressBar::new(1000);
    pb.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

fn write_or_print(path: &Option<PathBuf>, text: &str) -> anyhow::Result<()> {
    match path {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display())),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

pub fn run(args: GapArgs) -> anyhow::Result<()> {
    let data = MeasurementsFile::parse(&read(&args.measurements)?)?;
    let model = Model::parse(&read(&args.model)?)?;
    let registry = Registry::for_model(&model, &data.measurements)?;
    let mut sim = LabSimulator::new(&model, &registry);
    if let Some(dir) = &args.cache {
        sim = sim.with_cache(SimCache::open(dir)?);
    }
    let pb = bar();
    let progress = |f: f64, stage: &str| {
        pb.set_position((f * 1000.0) as u64);
        pb.set_message(stage.to_string());
    };
    let report = analyze(&model, &data, &sim, &OnProgress(progress))?;
    pb.finish_and_clear();
    eprintln!("{}", report.verdict);
    eprint!("{}", summary_table(&report));
    if let Some(p) = &args.plot {
        std::fs::write(p, svg::report_svg(&report))
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let (Some(p), Some(ext)) = (&args.extended_model, &report.extended_model) {
        std::fs::write(p, serde_json::to_string_pretty(ext)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    write_or_print(&args.out, &serde_json::to_string_pretty(&report)?)
}

/// The candidates and the cause as a plain-text table (stderr, beside the JSON on stdout).
fn summary_table(r: &demcal::gap::Report) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "\n{:<20} {:>9} {:>10} {:>12} {:>26} {:>10}",
        "mechanism", "explained", "score p", "refit value", "95 % Wald", "nested p"
    );
    for c in &r.candidates {
        let (v, iv, np) = match &c.refit {
            Some(f) => (
                format!("{:.4}", f.value),
                format!("[{:.4}, {:.4}]", f.interval[0], f.interval[1]),
                format!("{:.1e}", f.p_value),
            ),
            None => ("–".into(), "–".into(), "–".into()),
        };
        let _ = writeln!(
            t,
            "{:<20} {:>8.1}% {:>10.1e} {:>12} {:>26} {:>10}",
            c.mechanism,
            100.0 * c.explained_fraction,
            c.p_value,
            v,
            iv,
            np
        );
    }
    let _ = writeln!(
        t,
        "baseline misfit: χ² {:.1} over {} residuals, p {:.1e}",
        r.discrepancy.chi2, r.discrepancy.n_residuals, r.discrepancy.p_value
    );
    if let Some(note) = r.no_heap_note() {
        let _ = writeln!(t, "{note}");
    }
    match (&r.cause, &r.remaining) {
        (Some(c), Some(rem)) => {
            let _ = writeln!(
                t,
                "{}: {} ({:.0} % of the misfit); remaining misfit χ² {:.1} over {} residuals, p {:.1e}{}",
                if c.complete {
                    "cause (complete)"
                } else {
                    "PARTIAL explanation"
                },
                c.mechanism,
                100.0 * c.explained_fraction,
                rem.chi2,
                rem.n_residuals,
                rem.p_value,
                if c.complete {
                    ""
                } else {
                    " — a significant misfit remains"
                }
            );
        }
        _ => {
            let _ = writeln!(t, "no cause named");
        }
    }
    if let Some(c) = &r.cause {
        for q in &c.parameters {
            let _ = writeln!(
                t,
                "  {:<32} {:>14.6e}  profile [{:.6e}, {:.6e}]  Wald [{:.6e}, {:.6e}]",
                q.name, q.value, q.interval[0], q.interval[1], q.wald[0], q.wald[1]
            );
        }
    }
    t
}

pub fn synth(args: SynthArgs) -> anyhow::Result<()> {
    let mut model = Model::parse(&read(&args.model)?)?;
    for m in &args.mechanisms {
        let (k, v) = m
            .split_once('=')
            .with_context(|| format!("--mechanism {m:?}: expected NAME=VALUE"))?;
        let v: f64 = v
            .trim()
            .parse()
            .with_context(|| format!("--mechanism {m:?}: value is not a number"))?;
        model.mechanism_values.insert(k.trim().to_string(), v);
    }
    let plan = Plan::parse(&read(&args.plan)?)?;
    let noise = parse_noise(&args.noise)?;
    let sim = LabSimulator::for_plan(&model, &plan)?;
    let file = synthesize(&model, &plan, &noise, args.seed, &sim)?;
    write_or_print(&args.out, &serde_json::to_string_pretty(&file)?)
}
