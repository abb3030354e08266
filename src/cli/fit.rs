//! `demcal fit CSV --factors A,B,C --responses Y1[,Y2]`: quadratic response surfaces with ANOVA.
//!
//! Prints JSON shaped like one element of `data/paper/reference_fits.json` (plus `seed`,
//! `input_hash`, `engine_version` and the sections the flags ask for); `--table` prints the
//! Design-Expert style text instead. `--optimize Y=T[,Y2=T2]` adds the desirability optimum and
//! how non-unique it is; `--at` + `--confirm` checks verification runs; `--centre` adds the
//! centre-point diagnostic; `--reduce ALPHA` backward elimination; `--plot Xi,Xj --out F.svg` a
//! contour plot per response.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use serde_json::{Value, json};

use demcal::doe::{self, Dataset, Fit, FitReport, optimize};
use demcal::plot::{self, Plot};
use demcal::provenance;

#[derive(Args, Debug)]
pub struct FitArgs {
    /// CSV with a header row, one run per line.
    pub csv: PathBuf,
    /// Factor columns, in the order that numbers them X1, X2, …
    #[arg(long, value_delimiter = ',', required = true)]
    pub factors: Vec<String>,
    /// Response columns.
    #[arg(long, value_delimiter = ',', required = true)]
    pub responses: Vec<String>,
    /// Print the human ANOVA table instead of JSON.
    #[arg(long)]
    pub table: bool,
    /// Targets for the desirability optimiser, e.g. `angle=44.42,force=1.877`.
    #[arg(long, value_delimiter = ',')]
    pub optimize: Vec<String>,
    /// Tolerance per target for the non-uniqueness scan, e.g. `angle=0.1` (default: the
    /// response's replicate SD, or its residual SD without replicates).
    #[arg(long, value_delimiter = ',')]
    pub tolerance: Vec<String>,
    /// Seed of the optimiser's multi-start.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Backward elimination of terms with p above ALPHA (hierarchy kept), e.g. 0.1.
    #[arg(long)]
    pub reduce: Option<f64>,
    /// Actual factor settings of verification runs (one value per factor); default the optimum.
    #[arg(long, value_delimiter = ',')]
    pub at: Vec<f64>,
    /// Verification runs, e.g. `angle=44.40:44.1:45.0` (colon-separated values per response).
    #[arg(long, value_delimiter = ',')]
    pub confirm: Vec<String>,
    /// Add the centre-point diagnostic (curvature vs centre offset).
    #[arg(long)]
    pub centre: bool,
    /// Two factors to draw a contour plot over, as X-numbers or column names, e.g. `X1,X2`.
    #[arg(long, value_delimiter = ',')]
    pub plot: Vec<String>,
    /// Where to write the SVG of `--plot`.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The printed JSON: the reference-shaped report (key order kept), then the optional sections.
#[derive(Serialize)]
struct Output {
    #[serde(flatten)]
    report: FitReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    reduction: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    optimum: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    target_set: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    confirmation: Option<Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    centre_diagnostic: Option<Value>,
    seed: u64,
    input_hash: String,
    engine_version: &'static str,
}

fn pairs(field: &str, items: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    items
        .iter()
        .map(|s| {
            s.split_once('=')
                .map(|(a, b)| (a.trim().to_string(), b.trim().to_string()))
                .with_context(|| format!("{field}: `{s}` is not NAME=VALUE"))
        })
        .collect()
}

fn number(field: &str, s: &str) -> anyhow::Result<f64> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .with_context(|| format!("{field}: `{s}` is not a finite number"))
}

fn fit_of<'a>(fits: &'a [Fit], field: &str, name: &str) -> anyhow::Result<&'a Fit> {
    fits.iter().find(|f| f.response == name).with_context(|| {
        let names: Vec<&str> = fits.iter().map(|f| f.response.as_str()).collect();
        format!(
            "{field}: `{name}` is not one of the responses ({})",
            names.join(", ")
        )
    })
}

fn factor_index(data: &Dataset, s: &str) -> anyhow::Result<usize> {
    if let Some(i) = data.factors.iter().position(|f| f.name == s) {
        return Ok(i);
    }
    s.strip_prefix('X')
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|n| (1..=data.factors.len()).contains(n))
        .map(|n| n - 1)
        .with_context(|| {
            format!(
                "--plot: `{s}` is neither X1…X{} nor a factor name",
                data.factors.len()
            )
        })
}

pub fn run(args: FitArgs) -> anyhow::Result<()> {
    if args.factors.is_empty() || args.responses.is_empty() {
        bail!("--factors and --responses need at least one column each");
    }
    if !args.plot.is_empty() && (args.plot.len() != 2 || args.out.is_none()) {
        bail!("--plot takes exactly two factors and needs --out FILE.svg");
    }
    if let Some(a) = args.reduce
        && !(a > 0.0 && a < 1.0)
    {
        bail!("--reduce: ALPHA must lie in (0, 1), got {a}");
    }
    let csv_text = std::fs::read_to_string(&args.csv)
        .with_context(|| format!("reading {}", args.csv.display()))?;
    let factor_refs: Vec<&str> = args.factors.iter().map(String::as_str).collect();
    let response_refs: Vec<&str> = args.responses.iter().map(String::as_str).collect();
    let data = Dataset::from_csv_str(&csv_text, &factor_refs, &response_refs)
        .with_context(|| format!("reading {}", args.csv.display()))?;
    let mut fits = Vec::new();
    let mut reductions = serde_json::Map::new();
    for r in &args.responses {
        let full = doe::fit_quadratic(&data, r).with_context(|| format!("fitting {r}"))?;
        match args.reduce {
            Some(alpha) => {
                let (reduced, removed) = full.reduce(alpha)?;
                reductions.insert(r.clone(), json!({ "alpha_out": alpha, "removed": removed }));
                fits.push(reduced);
            }
            None => fits.push(full),
        }
    }
    let file = args
        .csv
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let report = FitReport::new(&file, &data.factors, &fits);
    let mut out = Output {
        report,
        reduction: None,
        optimum: None,
        target_set: None,
        confirmation: None,
        centre_diagnostic: None,
        seed: args.seed,
        input_hash: String::new(),
        engine_version: provenance::ENGINE_VERSION,
    };
    let mut text = String::new();
    for f in &fits {
        text.push_str(&doe::report::anova_table(f));
        text.push('\n');
    }
    if !reductions.is_empty() {
        out.reduction = Some(Value::Object(reductions));
    }

    let mut optimum_coded: Option<Vec<f64>> = None;
    if !args.optimize.is_empty() {
        let targets = pairs("--optimize", &args.optimize)?;
        let tolerances = pairs("--tolerance", &args.tolerance)?;
        let mut objectives = Vec::new();
        let mut scans = Vec::new();
        for (name, t) in &targets {
            let fit = fit_of(&fits, "--optimize", name)?;
            let target = number(&format!("--optimize {name}"), t)?;
            objectives.push(optimize::Objective::target(fit, target));
            let tol = match tolerances.iter().find(|(n, _)| n == name) {
                Some((_, v)) => number(&format!("--tolerance {name}"), v)?,
                None => {
                    let a = fit.anova();
                    a.pure_error
                        .as_ref()
                        .and_then(|p| p.ms)
                        .map_or(a.std_dev, f64::sqrt)
                }
            };
            scans.push(optimize::TargetTolerance {
                fit,
                target,
                tolerance: tol,
            });
        }
        let opts = optimize::Options {
            seed: args.seed,
            ..optimize::Options::default()
        };
        let best = optimize::desirability(&objectives, &opts)?;
        let spread = optimize::target_set(&scans, &None)?;
        text.push_str(&format!(
            "Optimum (desirability {:.4}): {}\n",
            best.desirability,
            best.factors
                .iter()
                .zip(best.actual.iter().zip(&best.coded))
                .map(|(n, (a, c))| format!("{n} = {} (coded {c:.4})", plot::format_value(*a)))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        for p in &best.predictions {
            let pi = fit_of(&fits, "--optimize", &p.response)?.predict(&best.coded)?;
            text.push_str(&format!(
                "  {} predicted {:.4} (95 % CI {:.4}…{:.4}, PI {:.4}…{:.4}), d = {:.4}\n",
                p.response, p.value, pi.ci[0], pi.ci[1], pi.pi[0], pi.pi[1], p.desirability
            ));
        }
        text.push_str(&format!("  Non-uniqueness: {}\n\n", spread.summary));
        out.optimum = Some(serde_json::to_value(&best)?);
        out.target_set = Some(serde_json::to_value(&spread)?);
        optimum_coded = Some(best.coded.clone());
    }

    if !args.confirm.is_empty() {
        let at = if args.at.is_empty() {
            optimum_coded
                .clone()
                .context("--confirm needs --at SETTINGS or --optimize")?
        } else {
            if args.at.len() != data.factors.len() {
                bail!(
                    "--at: {} values for {} factors",
                    args.at.len(),
                    data.factors.len()
                );
            }
            doe::coding::code_point(&data.factors, &args.at)
        };
        let mut checks = Vec::new();
        for (name, vals) in pairs("--confirm", &args.confirm)? {
            let fit = fit_of(&fits, "--confirm", &name)?;
            let runs = vals
                .split(':')
                .map(|v| number(&format!("--confirm {name}"), v))
                .collect::<anyhow::Result<Vec<f64>>>()?;
            let c = doe::confirm(fit, &at, &runs, 0.95)?;
            text.push_str(&format!(
                "Confirmation of {}: mean {:.4} of {} run(s) vs predicted {:.4}, 95 % PI {:.4}…{:.4}: {}\n  {}\n",
                c.response,
                c.mean,
                c.n,
                c.predicted,
                c.pi[0],
                c.pi[1],
                if c.within { "consistent" } else { "NOT consistent" },
                c.note
            ));
            checks.push(c);
        }
        text.push('\n');
        out.confirmation = Some(serde_json::to_value(&checks)?);
    }

    if args.centre {
        let mut diags = serde_json::Map::new();
        for f in &fits {
            let d = doe::centre_diagnostic(f)?;
            text.push_str(&format!(
                "Centre-point diagnostic, {}: {}\n",
                f.response, d.verdict
            ));
            diags.insert(f.response.clone(), serde_json::to_value(&d)?);
        }
        text.push('\n');
        out.centre_diagnostic = Some(Value::Object(diags));
    }

    if let (Some(path), false) = (&args.out, args.plot.is_empty()) {
        let (i, j) = (
            factor_index(&data, &args.plot[0])?,
            factor_index(&data, &args.plot[1])?,
        );
        let mut panels = Vec::new();
        for f in &fits {
            let marker = optimum_coded.as_deref().map(|c| ("optimum", c));
            let fixed = optimum_coded.as_deref();
            panels.push(doe::contour::response_contour(f, i, j, fixed, marker)?);
        }
        let svg = match panels.as_slice() {
            [one] => one.to_svg(),
            many => plot::stack(&many.iter().map(|p| p as &dyn Plot).collect::<Vec<_>>()),
        };
        std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }

    let spec = json!({
        "csv": csv_text, "factors": args.factors, "responses": args.responses, "optimize": args.optimize,
        "tolerance": args.tolerance, "reduce": args.reduce, "at": args.at, "confirm": args.confirm, "seed": args.seed,
    });
    out.input_hash = provenance::input_hash(&spec);
    if args.table {
        print!("{text}");
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}
