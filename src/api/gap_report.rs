//! The gap report page (`GET /api/v1/jobs/{id}/report` for a succeeded `gap` job): one
//! self-contained HTML page drawn from the stored report JSON alone (the document `demcal gap
//! --out` writes, the field names of docs/gap.md, "Report") — what the baseline gets wrong (lack-of-fit test,
//! residual per measurement, trends against covariates, curve findings), the ranked candidate
//! mechanisms with the share of the misfit each explains and their p-values, the named cause or
//! why none was named, confounded candidates with the measurement that would separate them, the
//! gain (fitted and held-out error, AIC/BIC, nested-model p-value), the stored parameter sets
//! (lineage baseline → extended) and the report SVG inline. Nothing is recomputed.

use std::fmt::Write;

use serde_json::Value;

use crate::plot::{escape, format_value};

fn num(v: &Value) -> String {
    v.as_f64().map_or_else(|| "–".to_string(), format_value)
}

/// A p-value with enough digits to tell 0.04 from 1e-9.
fn p(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() && x > 0.0 && x < 1e-3 => format!("{x:.2e}"),
        Some(x) if x.is_finite() => format!("{x:.4}"),
        _ => "–".to_string(),
    }
}

fn percent(v: &Value) -> String {
    v.as_f64()
        .filter(|x| x.is_finite())
        .map_or_else(|| "–".to_string(), |x| format!("{:.1} %", 100.0 * x))
}

fn text(v: &Value) -> String {
    match v {
        Value::String(s) => escape(s),
        Value::Null => "–".to_string(),
        other => escape(&other.to_string()),
    }
}

fn yes_no(v: &Value) -> &'static str {
    match v.as_bool() {
        Some(true) => "yes",
        Some(false) => "no",
        None => "–",
    }
}

fn conditions(v: &Value) -> String {
    match v.as_object() {
        Some(m) if !m.is_empty() => m
            .iter()
            .map(|(k, v)| format!("{}={}", escape(k), text(v)))
            .collect::<Vec<_>>()
            .join(", "),
        _ => "–".to_string(),
    }
}

fn items(v: &Value) -> &[Value] {
    v.as_array().map_or(&[], Vec::as_slice)
}

/// Measurements in the order of their experiment (as first listed) and conditions
/// ([`crate::gap::measurements::condition_order`]: layers by depth, pulls by speed), not by name.
fn by_condition(ms: &[Value]) -> Vec<&Value> {
    let mut experiments: Vec<&str> = Vec::new();
    for m in ms {
        let e = m["experiment"].as_str().unwrap_or("");
        if !experiments.contains(&e) {
            experiments.push(e);
        }
    }
    let rank = |m: &Value| {
        experiments
            .iter()
            .position(|e| Some(*e) == m["experiment"].as_str())
    };
    let empty = serde_json::Map::new();
    let mut out: Vec<&Value> = ms.iter().collect();
    out.sort_by(|a, b| {
        rank(a).cmp(&rank(b)).then_with(|| {
            crate::gap::measurements::condition_order(
                a["conditions"].as_object().unwrap_or(&empty),
                b["conditions"].as_object().unwrap_or(&empty),
            )
        })
    });
    out
}

fn discrepancy(out: &mut String, d: &Value) {
    out.push_str("<h2>What the baseline gets wrong</h2>");
    let _ = write!(
        out,
        "<p>Lack of fit beyond noise: <b id=\"significant\">{}</b> (p = {}); RMSE of the scaled \
         residuals {} against a noise SD of {}.</p>",
        yes_no(&d["significant"]),
        p(&d["p_value"]),
        num(&d["rmse"]),
        num(&d["noise_sd"])
    );
    if let Some(s) = d["summary"].as_str() {
        let _ = write!(out, "<p>{}</p>", escape(s));
    }
    out.push_str(
        "<table id=\"discrepancy\"><tr><th>measurement</th><th>experiment</th><th>conditions</th>\
         <th>response</th><th>measured</th><th>simulated</th><th>sim. SD</th><th>residual</th>\
         <th>residual %</th><th>z</th></tr>",
    );
    let mut findings = Vec::new();
    for m in by_condition(items(&d["by_measurement"])) {
        for r in items(&m["responses"]) {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
                 <td>{}</td><td>{}</td><td>{}</td></tr>",
                text(&m["id"]),
                text(&m["experiment"]),
                conditions(&m["conditions"]),
                text(&r["response"]),
                num(&r["measured"]),
                num(&r["simulated"]),
                num(&r["simulated_sd"]),
                num(&r["residual"]),
                num(&r["relative_percent"]),
                num(&r["z"])
            );
        }
        if let Some(f) = m["curve"]["finding"].as_str() {
            findings.push(format!("{}: {}", text(&m["id"]), escape(f)));
        }
    }
    out.push_str("</table>");
    if !findings.is_empty() {
        out.push_str("<h3>Along the measured curves</h3><ul>");
        for f in findings {
            let _ = write!(out, "<li>{f}</li>");
        }
        out.push_str("</ul>");
    }
    let trends = items(&d["trends"]);
    if !trends.is_empty() {
        out.push_str(
            "<h3>Residual trends against covariates</h3><table id=\"trends\"><tr><th>covariate</th>\
             <th>response</th><th>slope</th><th>p</th><th>significant</th><th>what it says</th></tr>",
        );
        for t in trends {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                text(&t["covariate"]),
                text(&t["response"]),
                num(&t["slope"]),
                p(&t["p_value"]),
                yes_no(&t["significant"]),
                text(&t["description"])
            );
        }
        out.push_str("</table>");
    }
}

fn candidates(out: &mut String, cands: &[Value], cause: Option<&str>) {
    out.push_str(
        "<h2>Candidate mechanisms</h2><p>Ranked by the share of the weighted misfit each one's \
         signature can explain (score test); the leading ones refitted by simulation.</p>\
         <table id=\"candidates\"><tr><th>rank</th><th>mechanism</th><th>parameter</th>\
         <th>explained share</th><th>p (score test)</th><th>linear estimate</th>\
         <th>refitted value</th><th>interval</th><th>p (refit)</th><th>refit converged</th></tr>",
    );
    for (i, c) in cands.iter().enumerate() {
        let named = cause.is_some() && c["mechanism"].as_str() == cause;
        let refit = &c["refit"];
        let interval = match items(&refit["interval"]) {
            [a, b] => format!("[{}, {}]", num(a), num(b)),
            _ => "–".to_string(),
        };
        let _ = write!(
            out,
            "<tr{}><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td></tr>",
            if named { " class=\"best\"" } else { "" },
            i + 1,
            label(c),
            text(&c["parameter"]),
            percent(&c["explained_fraction"]),
            p(&c["p_value"]),
            num(&c["linear_estimate"]),
            num(&refit["value"]),
            interval,
            p(&refit["p_value"]),
            yes_no(&refit["converged"])
        );
    }
    out.push_str("</table>");
}

/// A mechanism by the name the report gives it (a covariate law by its parameter, shape and
/// covariate), with its registered name where that differs.
fn label(c: &Value) -> String {
    match (c["label"].as_str(), c["mechanism"].as_str()) {
        (Some(l), Some(m)) if l != m => format!("{} ({})", escape(l), escape(m)),
        _ => text(&c["mechanism"]),
    }
}

/// The generic laws tested where no registered mechanism was the whole cause, the per-condition
/// upper bound, and which measurements would separate the shapes.
fn open_world(out: &mut String, o: &Value) {
    if !o.is_object() {
        return;
    }
    let _ = write!(
        out,
        "<h2>Open-world laws</h2><p>Generic laws of each calibrated parameter in each measured \
         covariate, fitted like registered mechanisms to {} (χ² {}, held-out RMSE {}, noise {}). \
         A law is named only if its 95 % interval excludes 0, it explains ≥ 10 % of the misfit, its \
         held-out RMSE falls by ≥ 0.5 × the noise, its nested test (scaled by its own remaining \
         misfit) is significant and its refit converged.</p><p id=\"open-world\">{}</p>",
        text(&o["reference"]),
        num(&o["reference_sse"]),
        num(&o["reference_heldout_rmse"]),
        num(&o["noise_sd"]),
        text(&o["verdict"])
    );
    out.push_str(
        "<table id=\"laws\"><tr><th>law</th><th>θ</th><th>95 % interval</th><th>χ²</th>\
         <th>explained share</th><th>p (nested, scaled)</th><th>held-out RMSE</th>\
         <th>expected of a correct model</th><th>standing</th><th>why not named / not complete</th></tr>",
    );
    let best = o["best"].as_str();
    for l in items(&o["laws"]) {
        let interval = match items(&l["interval"]) {
            [a, b] => format!("[{}, {}]", num(a), num(b)),
            _ => "–".to_string(),
        };
        let unmet: Vec<String> = items(&l["unmet"]).iter().map(text).collect();
        let _ = write!(
            out,
            "<tr{}><td>{}</td><td>{}</td><td>{interval}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td><td>{}</td></tr>",
            if best.is_some() && l["label"].as_str() == best {
                " class=\"best\""
            } else {
                ""
            },
            text(&l["label"]),
            num(&l["value"]),
            num(&l["sse"]),
            percent(&l["explained_fraction"]),
            p(&l["p_value"]),
            num(&l["heldout_rmse"]),
            num(&l["heldout_expected_rmse"]),
            text(&l["standing"]),
            unmet.join("; ")
        );
    }
    out.push_str("</table>");
    let free = items(&o["free"]);
    if !free.is_empty() {
        out.push_str(
            "<table id=\"free\"><tr><th>upper bound</th><th>values</th><th>χ²</th>\
             <th>explained share</th><th>held-out RMSE</th></tr>",
        );
        for f in free {
            let values = f["values"]
                .as_object()
                .map(|m| {
                    m.iter()
                        .map(|(k, v)| format!("{} {}", escape(k), num(v)))
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .unwrap_or_default();
            let _ = write!(
                out,
                "<tr><td>{} free per {}</td><td>{values}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                text(&f["parameter"]),
                text(&f["covariate"]),
                num(&f["sse"]),
                percent(&f["explained_fraction"]),
                num(&f["heldout_rmse"])
            );
        }
        out.push_str("</table>");
    }
    discriminators(out, items(&o["discriminating_measurements"]));
}

/// Probe conditions ranked by how well they separate the alternatives.
fn discriminators(out: &mut String, ds: &[Value]) {
    if ds.is_empty() {
        return;
    }
    out.push_str(
        "<h3>Measurements that would separate the alternatives, best first</h3><ol class=\"probes\">",
    );
    for d in ds {
        let preds = d["predictions"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, v)| format!("{} → {}", escape(k), num(v)))
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .unwrap_or_default();
        let _ = write!(
            out,
            "<li>{} at {} ({}): {preds}; {} σ apart</li>",
            text(&d["experiment"]),
            conditions(&d["conditions"]),
            text(&d["response"]),
            num(&d["separation_sigma"])
        );
    }
    out.push_str("</ol>");
}

fn cause_section(out: &mut String, r: &Value) {
    out.push_str("<h2>Cause</h2>");
    let c = &r["cause"];
    if c.is_object() {
        let interval = match items(&c["interval"]) {
            [a, b] => format!("[{}, {}]", num(a), num(b)),
            _ => "–".to_string(),
        };
        let complete = c["complete"].as_bool().unwrap_or(true);
        let (label, class) = if complete {
            ("Named cause", "complete")
        } else {
            ("Partial explanation", "partial")
        };
        let _ = write!(
            out,
            "<p id=\"cause\" class=\"{class}\">{label}: <b>{}</b> — {} = {} (interval {interval}); \
             it explains {} of the misfit.</p><p>{}</p>",
            self::label(c),
            text(&c["parameter"]),
            num(&c["value"]),
            percent(&c["explained_fraction"]),
            text(&c["explanation"])
        );
        let why: Vec<String> = items(&c["not_complete_because"]).iter().map(text).collect();
        if !why.is_empty() {
            let _ = write!(
                out,
                "<p id=\"not-complete\">Not complete: {}.</p>",
                why.join("; ")
            );
        }
        parameters_table(out, items(&c["parameters"]));
        remaining_section(out, &r["remaining"], complete);
    } else {
        out.push_str("<p id=\"cause\">No cause named.</p>");
    }
    let confounded = items(&r["confounded_with"]);
    if !confounded.is_empty() {
        let names: Vec<String> = confounded.iter().map(text).collect();
        let _ = write!(
            out,
            "<p>Confounded on these data (nearly parallel signatures): {}.</p>",
            names.join(", ")
        );
    }
    let d = &r["discriminating_measurement"];
    if d.is_object() {
        let preds = d["predictions"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, v)| format!("{} → {}", escape(k), num(v)))
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .unwrap_or_default();
        let _ = write!(
            out,
            "<p>Measurement that would separate them best: {} at {} ({}), predictions {preds}, \
             {} σ apart.</p>",
            text(&d["experiment"]),
            conditions(&d["conditions"]),
            text(&d["response"]),
            num(&d["separation_sigma"])
        );
    }
}

/// Every fitted parameter of the extension with its profile-likelihood and Wald intervals.
fn parameters_table(out: &mut String, params: &[Value]) {
    if params.is_empty() {
        return;
    }
    out.push_str(
        "<table id=\"parameters\"><tr><th>parameter</th><th>value</th>\
         <th>95 % profile interval</th><th>95 % Wald interval</th></tr>",
    );
    let pair = |v: &Value| match items(v) {
        [a, b] => format!("[{}, {}]", num(a), num(b)),
        _ => "–".to_string(),
    };
    for q in params {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            text(&q["name"]),
            num(&q["value"]),
            pair(&q["interval"]),
            pair(&q["wald"])
        );
    }
    out.push_str("</table>");
}

/// The extension's own lack of fit: a partial explanation says plainly that a significant misfit
/// remains, and where (trends against conditions, curve regions).
fn remaining_section(out: &mut String, d: &Value, complete: bool) {
    if !d.is_object() {
        return;
    }
    out.push_str("<h3>What the extended model still gets wrong</h3>");
    let what = if complete {
        "The remaining misfit is consistent with noise: the mechanism explains the whole misfit."
    } else {
        "A significant misfit remains after the extension: the mechanism explains only part of it, \
         and some other effect, registered or not, is at work."
    };
    let _ = write!(
        out,
        "<p id=\"remaining\">{what} Lack of fit χ² = {} over {} residuals ({} fitted parameters), \
         p = {}.</p>",
        num(&d["chi2"]),
        num(&d["n_residuals"]),
        num(&d["fitted_parameters"]),
        p(&d["p_value"])
    );
    let mut lines: Vec<String> = items(&d["trends"])
        .iter()
        .filter(|t| t["significant"].as_bool() == Some(true))
        .map(|t| text(&t["description"]))
        .collect();
    lines.extend(items(&d["by_measurement"]).iter().filter_map(|m| {
        m["curve"]["finding"]
            .as_str()
            .map(|f| format!("{}: {}", text(&m["id"]), escape(f)))
    }));
    if !lines.is_empty() {
        out.push_str("<ul id=\"remaining-where\">");
        for l in lines {
            let _ = write!(out, "<li>{l}</li>");
        }
        out.push_str("</ul>");
    }
}

fn gain(out: &mut String, g: &Value) {
    out.push_str("<h2>Gain</h2>");
    if !g.is_object() {
        out.push_str("<p>No extension was fitted, so there is no gain to report.</p>");
        return;
    }
    let _ = write!(
        out,
        "<table id=\"gain\"><tr><th></th><th>baseline</th><th>extended</th></tr>\
         <tr><td>RMSE (fitted data)</td><td>{}</td><td>{}</td></tr>\
         <tr><td>RMSE (fitted data, re-simulated on the held-out seeds)</td><td>–</td><td>{}</td></tr>\
         <tr><td>RMSE held out ({} folds, {} seeds per prediction)</td><td>{}</td><td>{}</td></tr>\
         <tr><td>AIC</td><td>{}</td><td>{}</td></tr>\
         <tr><td>BIC</td><td>{}</td><td>{}</td></tr></table>\
         <p>Recalibrated baseline RMSE {}; noise SD {}; held-out RMSE expected of a correct model \
         on these folds {}; nested-model test p = {}; \
         seed noise shared between conditions: p = {}.</p>",
        num(&g["rmse_before"]),
        num(&g["rmse_after"]),
        num(&g["rmse_after_heldout_seeds"]),
        text(&g["heldout_method"]),
        text(&g["heldout_seeds"]),
        num(&g["heldout_rmse_before"]),
        num(&g["heldout_rmse_after"]),
        num(&g["aic_before"]),
        num(&g["aic_after"]),
        num(&g["bic_before"]),
        num(&g["bic_after"]),
        num(&g["rmse_recalibrated"]),
        num(&g["noise_sd"]),
        num(&g["heldout_expected_rmse"]),
        p(&g["p_value"]),
        p(&g["seed_noise_shared_p"])
    );
}

fn extended(out: &mut String, r: &Value) {
    let ext = &r["extended_model"];
    if !ext.is_object() {
        return;
    }
    out.push_str(
        "<h2>Extended model</h2><table id=\"extended\"><tr><th>name</th><th>value</th></tr>",
    );
    for key in ["parameters", "mechanism_values"] {
        if let Some(m) = ext[key].as_object() {
            for (k, v) in m {
                let v = if v.is_object() { &v["value"] } else { v };
                let _ = write!(out, "<tr><td>{}</td><td>{}</td></tr>", escape(k), num(v));
            }
        }
    }
    out.push_str("</table>");
    let sets = &r["parameter_sets"];
    if let (Some(b), Some(e)) = (sets["baseline_id"].as_i64(), sets["extended_id"].as_i64()) {
        let _ = write!(
            out,
            "<p>Stored parameter sets (lineage baseline → extended): \
             <a href=\"/api/v1/parameter-sets/{b}\">{b}</a> → \
             <a id=\"extended-set\" href=\"/api/v1/parameter-sets/{e}\">{e}</a>.</p>"
        );
    } else if let Some(err) = sets["error"].as_str() {
        let _ = write!(
            out,
            "<p>Storing the parameter sets failed: {}</p>",
            escape(err)
        );
    }
}

/// The page for the stored report `r` of gap job `job_id`.
pub fn render(job_id: &str, r: &Value) -> String {
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>demcal gap report {}</title><style>\
         body{{font-family:sans-serif;margin:2em;max-width:80em}}table{{border-collapse:collapse;margin:0.6em 0}}\
         td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}tr.best{{background:#ffe9a8}}\
         svg{{display:block;margin:0.6em 0}}</style></head><body>",
        escape(job_id)
    );
    let _ = write!(
        out,
        "<h1>Model-gap report: {}</h1><p>job {} · seed {} · input hash {} · {} (engine source {}) · {} simulations</p>",
        text(&r["model"]),
        escape(job_id),
        text(&r["seed"]),
        text(&r["input_hash"]),
        text(&r["engine_version"]),
        text(&r["engine_source"]),
        text(&r["simulations"])
    );
    if let Some(v) = r["verdict"].as_str() {
        let _ = write!(out, "<p id=\"verdict\"><b>Verdict:</b> {}</p>", escape(v));
    }
    discrepancy(&mut out, &r["discrepancy"]);
    candidates(
        &mut out,
        items(&r["candidates"]),
        r["cause"]["mechanism"].as_str(),
    );
    cause_section(&mut out, r);
    discriminators(&mut out, items(&r["discriminating_measurements"]));
    open_world(&mut out, &r["open_world"]);
    gain(&mut out, &r["gain"]);
    extended(&mut out, r);
    let replaced = serde_json::from_value(r["no_heap_replaced"].clone()).unwrap_or_default();
    let simulations = r["simulations"].as_u64().unwrap_or(0) as usize;
    if let Some(note) = crate::gap::analysis::no_heap_note(&replaced, simulations) {
        let _ = write!(out, "<p class=\"no-heap\">{}.</p>", escape(&note));
    }
    let skipped = items(&r["skipped"]);
    if !skipped.is_empty() {
        let names: Vec<String> = skipped.iter().map(text).collect();
        let _ = write!(
            out,
            "<p>Measurements left out by analysis.experiments: {}.</p>",
            names.join(", ")
        );
    }
    if let Some(svg) = crate::gap::svg::report_svg_from_json(r) {
        out.push_str("<h2>Measured vs simulated, residuals, candidates</h2>");
        out.push_str(match svg.find("<svg") {
            Some(i) => &svg[i..],
            None => &svg,
        });
    }
    out.push_str("</body></html>");
    out
}
