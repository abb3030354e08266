//! The campaign report (`GET /campaigns/{id}/report`): one self-contained HTML page with the
//! tables of every stored run, fit, ANOVA, optimum and verification, and inline SVG plots drawn with
//! [`crate::plot`]. Everything shown is read from the store; nothing is recomputed except the
//! response surface drawn from the stored Box–Behnken runs.
//!
//! The same sections are the body of the dashboard's campaign page ([`render_body`] with
//! [`Links::Dashboard`]), so the two views never disagree; only where a run row links to differs.

use std::fmt::Write;

use serde_json::Value;

use crate::doe::Term;
use crate::jobs::campaign::state::{CampaignState, TargetSearch};
use crate::jobs::campaign::{Campaign, CampaignPlan, driver::campaign_fits};
use crate::plot::{Chart, Contour, Plot, escape, format_value};
use crate::store::{DoeRunRow, DoeStage, JobStatus};

/// Where a run row's links point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Links {
    /// The API's resources (the standalone report, `GET /campaigns/{id}/report`).
    Api,
    /// The dashboard's job page (`/jobs/{id}`: spec, result, plot, downloads).
    Dashboard,
}

impl Links {
    /// The links of one run: its job, and once it succeeded its plot (a repose run's heap
    /// profile) and its result JSON.
    fn run_cell(self, r: &DoeRunRow) -> String {
        let id = escape(&r.job_id);
        let job = match self {
            Links::Api => format!("<a href=\"/api/v1/jobs/{id}\">job</a>"),
            Links::Dashboard => format!("<a href=\"/jobs/{id}\">job</a>"),
        };
        if r.job_status != JobStatus::Succeeded {
            return job;
        }
        format!(
            "{job} · <a href=\"/api/v1/jobs/{id}/plot.svg\">plot</a> · <a href=\"/api/v1/jobs/{id}/result\">result</a>"
        )
    }
}

/// Factor settings as `name = value` pairs with readable numbers (stored vectors hold the
/// raw floats, e.g. 0.10999999999999999 for a centre reached by steps of −0.02).
fn named_values(plan: &CampaignPlan, v: Option<&[f64]>, prefix: &str) -> String {
    let Some(values) = v else {
        return "–".into();
    };
    values
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let name = plan
                .factors
                .get(i)
                .map_or_else(|| format!("X{}", i + 1), |f| f.name.clone());
            format!("{} = {prefix}{}", escape(&name), format_value(*x))
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Design-Expert's order of model terms: intercept, X1…Xk, X1X2, X1X3 … X(k−1)Xk, X1²…Xk²
/// ([`Term`]'s `Ord`). The stored fit is a JSON object, whose keys come back sorted as strings
/// (X1, X1X2, X1^2, X2 …); terms that do not parse (none are expected) keep their place at the end.
fn design_expert_order(rows: &mut [(String, Value)]) {
    rows.sort_by_key(|(t, _)| t.parse::<Term>().map_or((1, None), |t| (0, Some(t))));
}

fn num(v: &Value) -> String {
    v.as_f64().map_or_else(|| "–".to_string(), format_value)
}

fn inline(svg: String) -> String {
    match svg.find("<svg") {
        Some(i) => svg[i..].to_string(),
        None => svg,
    }
}

fn runs_table(
    out: &mut String,
    plan: &CampaignPlan,
    runs: &[&DoeRunRow],
    highlight: Option<i64>,
    links: Links,
) {
    // The links and the status come right after the run's name: a wide table scrolls, and
    // they must not be the part that scrolls off the page.
    let _ = write!(
        out,
        "<div class=\"scroll\"><table class=\"runs\"><tr><th>run</th><th>label</th><th>links</th><th>status</th>"
    );
    for f in &plan.factors {
        let _ = write!(
            out,
            "<th>{} (coded)</th><th>{}</th>",
            escape(&f.name),
            escape(&f.name)
        );
    }
    let _ = write!(out, "<th>seed</th>");
    for r in &plan.responses {
        let _ = write!(out, "<th>{}</th>", escape(&r.name));
    }
    out.push_str("</tr>");
    for r in runs {
        let class = if Some(r.run_order) == highlight {
            " class=\"best\""
        } else {
            ""
        };
        let why = match (r.job_status, r.job_error.as_deref()) {
            (JobStatus::Failed | JobStatus::Cancelled, Some(e)) => {
                format!("<br><span class=\"error\">{}</span>", escape(e))
            }
            _ => String::new(),
        };
        let _ = write!(
            out,
            "<tr{class}><td>{}</td><td>{}</td><td class=\"links\">{}</td><td class=\"status s-{}\">{}{why}</td>",
            r.run_order + 1,
            escape(&r.label),
            links.run_cell(r),
            r.job_status.as_str(),
            r.job_status.as_str()
        );
        for (i, a) in r.actual.iter().enumerate() {
            let coded = if r.stage == DoeStage::Steepest {
                "–".to_string()
            } else {
                r.coded.get(i).map_or("–".into(), |c| format_value(*c))
            };
            let _ = write!(out, "<td>{coded}</td><td>{}</td>", format_value(*a));
        }
        let _ = write!(out, "<td>{}</td>", r.seed);
        for rp in &plan.responses {
            let v = r
                .responses
                .as_ref()
                .map(|v| num(&v[&rp.name]))
                .unwrap_or_else(|| "–".into());
            let _ = write!(out, "<td>{v}</td>");
        }
        out.push_str("</tr>");
    }
    out.push_str("</table></div>");
}

/// The path points the plot above cannot show (no response: the run failed, was cancelled or
/// has not finished), each with its state and reason, so that none drops out silently.
fn missing_points(out: &mut String, plan: &CampaignPlan, path: &[&DoeRunRow]) {
    let missing: Vec<String> = path
        .iter()
        .filter(|r| {
            plan.responses.iter().any(|rp| {
                r.responses
                    .as_ref()
                    .and_then(|v| v[&rp.name].as_f64())
                    .is_none()
            })
        })
        .map(|r| {
            let why = r
                .job_error
                .as_deref()
                .map(|e| format!(": {}", escape(e)))
                .unwrap_or_default();
            format!(
                "<li>path point {} {}{why}</li>",
                r.run_order + 1,
                r.job_status.as_str()
            )
        })
        .collect();
    if !missing.is_empty() {
        let _ = write!(
            out,
            "<p class=\"missing\">Not in the plot (no response):</p><ul class=\"missing\">{}</ul>",
            missing.concat()
        );
    }
}

fn fit_section(out: &mut String, response: &str, fit: &Value) {
    let _ = write!(
        out,
        "<h3>Fit of {}</h3><p><code>{}</code></p>",
        escape(response),
        escape(fit["equation"].as_str().unwrap_or(""))
    );
    out.push_str("<table><tr><th>term</th><th>coded coefficient</th><th>std. error</th><th>actual coefficient</th></tr>");
    let pairs = |v: &Value| -> Vec<(String, Value)> {
        match v {
            Value::Object(m) => m.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            Value::Array(a) => a
                .iter()
                .filter_map(|p| Some((p.get(0)?.as_str()?.to_string(), p.get(1)?.clone())))
                .collect(),
            _ => Vec::new(),
        }
    };
    let se = pairs(&fit["coded_std_errors"]);
    let actual = pairs(&fit["actual_coefficients"]);
    let mut coded = pairs(&fit["coded_coefficients"]);
    design_expert_order(&mut coded);
    for (term, c) in coded {
        let s = se
            .iter()
            .find(|(t, _)| *t == term)
            .map_or("–".into(), |(_, v)| num(v));
        let a = actual
            .iter()
            .find(|(t, _)| *t == term)
            .map_or("–".into(), |(_, v)| num(v));
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{s}</td><td>{a}</td></tr>",
            escape(&term),
            num(&c)
        );
    }
    out.push_str("</table><table><tr><th>source</th><th>SS</th><th>df</th><th>MS</th><th>F</th><th>p</th></tr>");
    let mut rows: Vec<(String, Value)> = vec![("model".into(), fit["model"].clone())];
    let mut terms = pairs(&fit["anova_terms"]);
    design_expert_order(&mut terms);
    rows.extend(terms);
    for k in ["residual", "lack_of_fit", "pure_error", "total"] {
        if !fit[k].is_null() {
            rows.push((k.replace('_', " "), fit[k].clone()));
        }
    }
    for (name, s) in rows {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&name),
            num(&s["ss"]),
            s["df"],
            num(&s["ms"]),
            num(&s["f"]),
            num(&s["p"])
        );
    }
    let _ = write!(
        out,
        "</table><p>R² {} · adjusted R² {} · predicted R² {} · adequate precision {} · CV {} %</p>",
        num(&fit["r2"]),
        num(&fit["adj_r2"]),
        num(&fit["pred_r2"]),
        num(&fit["adeq_precision"]),
        num(&fit["cv_percent"])
    );
    if let Some(w) = fit["weighting"].as_str().filter(|w| !w.is_empty()) {
        let _ = write!(out, "<p>{}</p>", escape(w));
    }
}

/// The whole report page.
pub fn render(campaign: &Campaign, runs: &[DoeRunRow], fits: &[(String, Value)]) -> String {
    let c = &campaign.row;
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>demcal campaign {}</title><style>\
         body{{font-family:sans-serif;margin:2em;max-width:80em}}table{{border-collapse:collapse;margin:0.6em 0}}\
         td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}tr.best{{background:#ffe9a8}}\
         svg{{display:block;margin:0.6em 0;max-width:100%;height:auto}}</style></head><body>",
        escape(&c.name)
    );
    let _ = write!(
        out,
        "<h1>Campaign {}</h1><p>id {} · experiment {} · status <b>{}</b> · stage {}</p>",
        escape(&c.name),
        escape(&c.id),
        escape(&c.kind),
        c.status.as_str(),
        c.stage.as_str()
    );
    if let Some(e) = &c.error {
        let _ = write!(out, "<p><b>error:</b> {}</p>", escape(e));
    }
    out.push_str(&render_body(campaign, runs, fits, Links::Api));
    out.push_str("</body></html>");
    out
}

/// The report's sections after the title (targets, path, design, fits with ANOVA, plots,
/// optimum, verification), as an HTML fragment.
pub fn render_body(
    c: &Campaign,
    runs: &[DoeRunRow],
    fits: &[(String, Value)],
    links: Links,
) -> String {
    let mut out = String::new();
    let plan = &c.plan;
    let state = &c.state;
    out.push_str("<h2>Targets</h2><ul>");
    for r in &plan.responses {
        let _ = write!(
            out,
            "<li>{} = {}</li>",
            escape(&r.name),
            format_value(r.target)
        );
    }
    out.push_str("</ul>");
    let of = |s: DoeStage| runs.iter().filter(|r| r.stage == s).collect::<Vec<_>>();
    let path = of(DoeStage::Steepest);
    if !path.is_empty() {
        let best = state.steepest.as_ref().map(|s| s.best_point as i64 - 1);
        out.push_str("<h2>Steepest path</h2>");
        runs_table(&mut out, plan, &path, best, links);
        for rp in &plan.responses {
            let pts: Vec<(f64, f64)> = path
                .iter()
                .filter_map(|r| {
                    Some((
                        (r.run_order + 1) as f64,
                        r.responses.as_ref()?[&rp.name].as_f64()?,
                    ))
                })
                .collect();
            let chart = Chart::new(&format!("{} along the path", rp.name))
                .x_label("path point")
                .y_label(&rp.name)
                .line("simulated", &pts)
                .hline("target", rp.target);
            out.push_str(&inline(chart.to_svg()));
        }
        missing_points(&mut out, plan, &path);
    }
    let bbd = of(DoeStage::BoxBehnken);
    if !bbd.is_empty() {
        let _ = write!(
            out,
            "<h2>Box–Behnken design</h2><p>centre: {} · half ranges: {}</p>",
            named_values(plan, state.box_behnken.as_ref().map(|b| &b.centre[..]), ""),
            named_values(
                plan,
                state.box_behnken.as_ref().map(|b| &b.half_range[..]),
                "±"
            )
        );
        runs_table(&mut out, plan, &bbd, None, links);
    }
    if !fits.is_empty() {
        out.push_str("<h2>Response surfaces</h2>");
        for (name, fit) in fits {
            fit_section(&mut out, name, fit);
        }
        let optimum_coded: Vec<f64> = state
            .optimum
            .as_ref()
            .map_or_else(Vec::new, |o| o.coded.clone());
        if let Some(models) = campaign_fits(c, runs) {
            for fit in &models {
                let observed: Vec<(f64, f64)> = fit
                    .fitted
                    .iter()
                    .copied()
                    .zip(fit.observed.iter().copied())
                    .collect();
                let (lo, hi) = observed
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, y)| {
                        (a.min(x.min(*y)), b.max(x.max(*y)))
                    });
                let chart = Chart::new(&format!("{}: observed vs predicted", fit.response))
                    .x_label("predicted")
                    .y_label("observed")
                    .points("runs", &observed)
                    .dashed_line("y = x", &[(lo, lo), (hi, hi)]);
                out.push_str(&inline(chart.to_svg()));
                if optimum_coded.len() >= 2 {
                    let at = optimum_coded.clone();
                    let contour = Contour::from_fn(
                        &format!(
                            "{} over {} and {} (others at the optimum)",
                            fit.response, plan.factors[0].name, plan.factors[1].name
                        ),
                        (-1.0, 1.0),
                        (-1.0, 1.0),
                        41,
                        |x, y| {
                            let mut p = at.clone();
                            p[0] = x;
                            p[1] = y;
                            fit.value(&p)
                        },
                    )
                    .x_label(&format!("{} (coded)", plan.factors[0].name))
                    .y_label(&format!("{} (coded)", plan.factors[1].name))
                    .z_label(&fit.response)
                    .marker("optimum", (optimum_coded[0], optimum_coded[1]));
                    out.push_str(&inline(contour.to_svg()));
                }
            }
        }
    }
    if let Some(opt) = &state.optimum {
        out.push_str(
            "<h2>Optimum</h2><table><tr><th>factor</th><th>coded</th><th>actual</th></tr>",
        );
        for (i, f) in plan.factors.iter().enumerate() {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(&f.name),
                opt.coded.get(i).map_or("–".into(), |x| format_value(*x)),
                opt.actual.get(i).map_or("–".into(), |x| format_value(*x))
            );
        }
        out.push_str(
            "</table><table><tr><th>response</th><th>predicted</th><th>desirability</th></tr>",
        );
        for p in &opt.predictions {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(&p.response),
                format_value(p.value),
                format_value(p.desirability)
            );
        }
        let _ = write!(
            out,
            "</table><p>overall desirability {}</p>",
            format_value(opt.desirability)
        );
        if let Some(t) = &state.target_set {
            let _ = write!(out, "<p>non-uniqueness: {}</p>", escape(&t.summary));
        }
    }
    sequential_section(&mut out, &c.row.id, plan, state, links);
    infeasible_section(&mut out, state);
    let ver = of(DoeStage::Verification);
    if !ver.is_empty() {
        out.push_str("<h2>Verification</h2>");
        runs_table(&mut out, plan, &ver, None, links);
        if let Some(checks) = &state.verification {
            out.push_str("<table><tr><th>response</th><th>n</th><th>mean</th><th>sd</th><th>predicted</th><th>prediction interval</th><th>within</th><th>vs prediction %</th><th>target</th><th>vs target %</th></tr>");
            for v in checks {
                let _ = write!(
                    out,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>[{}, {}]</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    escape(v["response"].as_str().unwrap_or("")),
                    v["n"],
                    num(&v["mean"]),
                    num(&v["sd"]),
                    num(&v["predicted"]),
                    num(&v["pi"][0]),
                    num(&v["pi"][1]),
                    v["within"],
                    num(&v["relative_error_percent"]),
                    num(&v["target"]),
                    num(&v["error_vs_target_percent"])
                );
            }
            out.push_str("</table>");
            for v in checks {
                if let Some(n) = v["note"].as_str() {
                    let _ = write!(out, "<p>{}</p>", escape(n));
                }
            }
        }
    }
    out
}

/// One target's row of the sequential stage's table, formatted for display. The dashboard's
/// campaign page renders these rows and `GET /campaigns/{id}/sequential.json` serves them, so the
/// live view updates the very cells the page drew.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SequentialRow {
    /// The target's name (the plan's response, or one of its `[[targets]]`).
    pub name: String,
    /// The measured value the search aims at.
    pub measured: String,
    /// The factor settings: the verified point once ended, else the current next probe.
    pub actual: Vec<String>,
    /// Mean of the last verification (`–` before one ran).
    pub mean: String,
    /// Its 95 % confidence interval.
    pub ci: String,
    /// Seeds in that verification.
    pub n: String,
    /// `searching`, or what ended the search (verified, budget, unreachable).
    pub ended_by: String,
    /// Simulations this target's search has used.
    pub runs: String,
    /// Probe rounds run so far.
    pub rounds: usize,
}

/// The table rows of every target's search (see [`SequentialRow`]).
pub fn sequential_rows(state: &CampaignState) -> Vec<SequentialRow> {
    const NONE: &str = "–";
    state
        .sequential
        .iter()
        .map(|s| {
            let actual = match (&s.outcome, &s.proposal) {
                (Some(o), _) => o.actual.clone(),
                (None, Some(p)) => s.actual_at(p.next),
                (None, None) => s.start.clone(),
            };
            let verification = s
                .outcome
                .as_ref()
                .and_then(|o| o.verification.as_ref())
                .or_else(|| s.rounds.iter().rev().find_map(|r| r.verification.as_ref()));
            let (mean, ci, n) = verification.map_or_else(
                || (NONE.to_string(), NONE.to_string(), NONE.to_string()),
                |v| {
                    (
                        format_value(v.mean),
                        format!("[{}, {}]", format_value(v.ci[0]), format_value(v.ci[1])),
                        v.n.to_string(),
                    )
                },
            );
            SequentialRow {
                name: s.name.clone(),
                measured: format_value(s.search.target),
                actual: actual.into_iter().map(format_value).collect(),
                mean,
                ci,
                n,
                ended_by: s.outcome.as_ref().map_or_else(
                    || "searching".to_string(),
                    |o| format!("{:?}", o.ended_by).to_lowercase(),
                ),
                runs: s
                    .outcome
                    .as_ref()
                    .map_or(s.runs_used, |o| o.runs_used)
                    .to_string(),
                rounds: s.rounds.len(),
            }
        })
        .collect()
}

/// One target's search as a plot: the probe means with their 95 % intervals, every verification
/// with its CI, the target line, and while the search runs the local line it steers by (through
/// the next probe at the target, with the current slope), the bracket and the next probe.
pub fn sequential_chart(plan: &CampaignPlan, s: &TargetSearch) -> Option<String> {
    let response = plan.responses.first().map_or("", |r| r.name.as_str());
    let mut verified = Vec::new();
    let mut verified_err = Vec::new();
    for r in &s.rounds {
        if let Some(v) = &r.verification {
            verified.push((r.t, v.mean));
            verified_err.push(v.ci[1] - v.mean);
        }
    }
    let (probes, errors): (Vec<_>, Vec<_>) = s
        .proposal
        .iter()
        .flat_map(|p| &p.probes)
        .map(|q| ((q.t, q.mean), 1.96 * q.se))
        .unzip();
    if probes.is_empty() && verified.is_empty() {
        return None;
    }
    let mut chart = Chart::new(&format!("{}: {} against {}", s.name, response, s.factor))
        .x_label(&s.factor)
        .y_label(response)
        .points_with_errors("probe means (95 %)", &probes, &errors)
        .hline("target", s.search.target);
    if !verified.is_empty() {
        chart = chart.points_with_errors("verifications (95 % CI)", &verified, &verified_err);
    }
    if let (None, Some(p)) = (&s.outcome, &s.proposal) {
        let ts: Vec<f64> = probes.iter().map(|q| q.0).chain([p.next]).collect();
        let lo = ts.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if p.slope.is_finite() && hi > lo {
            let at = |t: f64| (t, s.search.target + p.slope * (t - p.next));
            chart = chart.dashed_line("local line", &[at(lo), at(hi)]);
        }
        if let Some([a, b]) = p.bracket {
            chart = chart.vline("bracket", a).vline("bracket", b);
        }
        chart = chart.vline("next probe", p.next);
    }
    Some(chart.to_svg())
}

/// Each target's search: the calibrated set beside the measured value, how the search ended, its
/// verification, the non-uniqueness of one target, and a plot of the probes. On the dashboard
/// the plots are images of `/campaigns/{id}/sequential/{k}/plot.svg` and the rows carry
/// `data-sequential`, so `live.js` redraws both as probes finish.
fn sequential_section(
    out: &mut String,
    campaign_id: &str,
    plan: &CampaignPlan,
    state: &CampaignState,
    links: Links,
) {
    if state.sequential.is_empty() {
        return;
    }
    let response = plan.responses.first().map_or("", |r| r.name.as_str());
    let _ = write!(
        out,
        "<h2>Sequential stage</h2><table class=\"sequential\" data-sequential-live=\"/campaigns/{}/sequential.json\"><tr><th>target</th><th>measured</th>",
        escape(campaign_id)
    );
    for f in &plan.factors {
        let _ = write!(out, "<th>{}</th>", escape(&f.name));
    }
    out.push_str("<th>verified mean</th><th>95 % CI</th><th>n</th><th>ended by</th><th>runs</th><th>rounds</th></tr>");
    for (k, row) in sequential_rows(state).iter().enumerate() {
        let _ = write!(
            out,
            "<tr data-sequential=\"{k}\"><td>{}</td><td>{}</td>",
            escape(&row.name),
            row.measured
        );
        for (i, x) in row.actual.iter().enumerate() {
            let _ = write!(out, "<td class=\"seq-x{i}\">{x}</td>");
        }
        let _ = write!(
            out,
            "<td class=\"seq-mean\">{}</td><td class=\"seq-ci\">{}</td><td class=\"seq-n\">{}</td><td class=\"seq-ended\">{}</td><td class=\"seq-runs\">{}</td><td class=\"seq-rounds\">{}</td></tr>",
            row.mean, row.ci, row.n, row.ended_by, row.runs, row.rounds
        );
    }
    out.push_str("</table>");
    for (k, s) in state.sequential.iter().enumerate() {
        let _ = write!(
            out,
            "<h3>{}: {} = {} along {}</h3><p>one-shot optimum predicted {} there.</p>",
            escape(&s.name),
            escape(response),
            format_value(s.search.target),
            escape(&s.factor),
            format_value(s.one_shot_prediction),
        );
        if let Some(o) = &s.outcome {
            let _ = write!(out, "<p>rule: {}</p>", escape(&o.rule));
            if let Some(t) = &o.target_set {
                let _ = write!(out, "<p>not unique: {}</p>", escape(&t.summary));
            }
        }
        match links {
            Links::Dashboard => {
                let _ = write!(
                    out,
                    "<p><img class=\"plot live-plot\" alt=\"{} search\" src=\"/campaigns/{}/sequential/{k}/plot.svg?r={}\"></p>",
                    escape(&s.name),
                    escape(campaign_id),
                    s.runs_used
                );
            }
            Links::Api => {
                if let Some(svg) = sequential_chart(plan, s) {
                    out.push_str(&inline(svg));
                }
            }
        }
    }
}

/// Design points where every pour failed to form a heap.
fn infeasible_section(out: &mut String, state: &CampaignState) {
    if state.infeasible.is_empty() && state.no_heap_runs.is_empty() {
        return;
    }
    let _ = write!(
        out,
        "<h2>Pours without a heap</h2><p>{} pours formed no heap; {} were poured again on new seeds.</p>",
        state.no_heap_runs.len(),
        state.replacements.len()
    );
    if !state.infeasible.is_empty() {
        out.push_str("<table><tr><th>stage</th><th>point</th><th>settings</th><th>pours</th><th>causes</th></tr>");
        for p in &state.infeasible {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                p.stage.as_str(),
                escape(&p.label),
                escape(&crate::jobs::campaign::plan::fmt_point(&p.actual)),
                p.pours,
                escape(&p.causes.join("; "))
            );
        }
        out.push_str("</table>");
    }
}
