//! The report plot (via [`crate::plot`]): measured vs simulated before and after the extension
//! (as % of the measured value, noise as error bars), standardised residuals, a key of the
//! responses, measured and simulated curves, and the candidates' explained shares.
//!
//! Responses are numbered in the order of their experiment (as first measured) and conditions
//! ([`super::measurements::condition_order`]: plough layers by depth, pulls by speed), and the
//! key naming them is a panel of its own, wrapped to the figure's width.

use serde_json::Value;

use crate::plot::{self, BarChart, Chart, Notes, Plot};

use super::Report;
use super::analysis::{PlotData, PlotPoint};
use super::measurements::condition_order;

pub fn report_svg(r: &Report) -> String {
    let shares: Vec<(String, f64)> = r
        .candidates
        .iter()
        .map(|c| {
            (
                format!("{} ({})", c.label, c.explained_by),
                c.explained_fraction,
            )
        })
        .collect();
    render(&r.plot, &shares)
}

/// The same plot from a report's JSON (the server draws stored results); `None` if the JSON has
/// no `plot` section of the report's shape.
pub fn report_svg_from_json(v: &Value) -> Option<String> {
    let plot: PlotData = serde_json::from_value(v.get("plot")?.clone()).ok()?;
    let shares: Vec<(String, f64)> = v
        .get("candidates")?
        .as_array()?
        .iter()
        .map(|c| {
            let name = c
                .get("label")
                .or_else(|| c.get("mechanism"))
                .and_then(Value::as_str)
                .unwrap_or("?");
            let by = c.get("explained_by").and_then(Value::as_str).unwrap_or("?");
            (
                format!("{name} ({by})"),
                c.get("explained_fraction")
                    .and_then(Value::as_f64)
                    .unwrap_or(0.0),
            )
        })
        .collect();
    Some(render(&plot, &shares))
}

/// The responses to plot, ordered by experiment (in the order first measured) and conditions.
fn ordered(plot: &PlotData) -> Vec<&PlotPoint> {
    let mut pts: Vec<&PlotPoint> = plot
        .points
        .iter()
        .filter(|p| p.baseline.is_some() && p.measured != 0.0 && p.sd > 0.0)
        .collect();
    // A report stored before points carried their experiment: the id's first word.
    let experiment = |p: &PlotPoint| -> String {
        if p.experiment.is_empty() {
            p.measurement
                .split_whitespace()
                .next()
                .unwrap_or("")
                .to_string()
        } else {
            p.experiment.clone()
        }
    };
    let mut experiments: Vec<String> = Vec::new();
    for p in &pts {
        let e = experiment(p);
        if !experiments.contains(&e) {
            experiments.push(e);
        }
    }
    let rank = |p: &PlotPoint| experiments.iter().position(|e| *e == experiment(p));
    pts.sort_by(|a, b| {
        rank(a)
            .cmp(&rank(b))
            .then_with(|| condition_order(&conditions_of(a), &conditions_of(b)))
    });
    pts
}

/// A point's conditions; a report stored before they were plotted has none, and then the last
/// word of the measurement id stands for them (`repose 100-150` → layer midpoint 125 mm).
fn conditions_of(p: &PlotPoint) -> serde_json::Map<String, Value> {
    if !p.conditions.is_empty() {
        return p.conditions.clone();
    }
    let mut m = serde_json::Map::new();
    if let Some(last) = p.measurement.split_whitespace().last()
        && p.measurement.contains(' ')
    {
        m.insert("id".into(), Value::String(last.to_string()));
    }
    m
}

/// One key entry: `3 = korla-100-150 angle_deg (depth_mm 125, layer 100-150)`.
fn key_entry(i: usize, p: &PlotPoint) -> String {
    let cond: Vec<String> = p
        .conditions
        .iter()
        .map(|(k, v)| match v {
            Value::String(s) => format!("{k} {s}"),
            other => format!("{k} {other}"),
        })
        .collect();
    if cond.is_empty() {
        format!("{} = {} {}", i + 1, p.measurement, p.entry)
    } else {
        format!(
            "{} = {} {} ({})",
            i + 1,
            p.measurement,
            p.entry,
            cond.join(", ")
        )
    }
}

fn render(plot: &PlotData, shares: &[(String, f64)]) -> String {
    let pts = ordered(plot);
    let idx = |i: usize| (i + 1) as f64;
    let rel = |sim: f64, y: f64| 100.0 * (sim / y - 1.0);
    let zero: Vec<(f64, f64)> = pts.iter().enumerate().map(|(i, _)| (idx(i), 0.0)).collect();
    let err: Vec<f64> = pts
        .iter()
        .map(|p| 100.0 * p.sd / p.measured.abs())
        .collect();
    let before: Vec<(f64, f64)> = pts
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((idx(i), rel(p.baseline?, p.measured))))
        .collect();
    let after: Vec<(f64, f64)> = pts
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((idx(i), rel(p.extended?, p.measured))))
        .collect();
    let mut key = Notes::new("Responses (numbers on the x axes above)").width_px(760.0);
    for (i, p) in pts.iter().enumerate() {
        key = key.line(&key_entry(i, p));
    }
    let mut mvs = Chart::new("Measured vs simulated (simulated − measured, % of measured)")
        .x_label("response # (key below)")
        .y_label("%")
        .size(760.0, 300.0)
        .points_with_errors("measured ± noise", &zero, &err)
        .colour("black")
        .points("baseline", &before);
    if !after.is_empty() {
        mvs = mvs.points("extended", &after);
    }
    let zb: Vec<(f64, f64)> = pts
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((idx(i), (p.measured - p.baseline?) / p.sd)))
        .collect();
    let za: Vec<(f64, f64)> = pts
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((idx(i), (p.measured - p.extended?) / p.sd)))
        .collect();
    let mut res = Chart::new("Standardised residuals (measured − simulated) / sd")
        .x_label("response # (key below)")
        .y_label("z")
        .size(760.0, 260.0)
        .points("baseline", &zb)
        .hline("+2", 2.0)
        .hline("−2", -2.0);
    if !za.is_empty() {
        res = res.points("extended", &za);
    }
    let mut curves: Vec<Chart> = Vec::new();
    for c in plot.curves.iter().take(3) {
        let t = |c: &[[f64; 2]]| c.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
        let mut chart = Chart::new(&format!("Curve {}", c.measurement))
            .x_label("displacement (mm)")
            .y_label("force (N)")
            .size(760.0, 260.0)
            .points("measured", &t(&c.measured))
            .colour("black")
            .dashed_line("baseline", &t(&c.baseline));
        if let Some(e) = &c.extended {
            chart = chart.line("extended", &t(e));
        }
        curves.push(chart);
    }
    let mut bars = BarChart::new("Share of the misfit each candidate explains")
        .y_label("%")
        .size(760.0, 260.0);
    for (name, share) in shares {
        bars = bars.bar(name, 100.0 * share);
    }
    let mut panels: Vec<&dyn Plot> = vec![&mvs, &res, &key];
    for c in &curves {
        panels.push(c);
    }
    panels.push(&bars);
    plot::stack(&panels)
}
