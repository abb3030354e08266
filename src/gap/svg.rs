//! The report plot (via [`crate::plot`]): measured vs simulated before and after the extension
//! (as % of the measured value, noise as error bars), standardised residuals, measured and
//! simulated curves, and the candidates' explained shares.

use crate::plot::{self, BarChart, Chart, Plot};

use super::Report;

pub fn report_svg(r: &Report) -> String {
    let pts = &r.plot.points;
    let idx = |i: usize| (i + 1) as f64;
    let rel = |sim: f64, y: f64| 100.0 * (sim / y - 1.0);
    let zero: Vec<(f64, f64)> = pts.iter().enumerate().map(|(i, _)| (idx(i), 0.0)).collect();
    let err: Vec<f64> = pts.iter().map(|p| 100.0 * p.5 / p.2.abs().max(1e-300)).collect();
    let before: Vec<(f64, f64)> = pts.iter().enumerate().map(|(i, p)| (idx(i), rel(p.3, p.2))).collect();
    let after: Vec<(f64, f64)> =
        pts.iter().enumerate().filter(|(_, p)| p.4.is_finite()).map(|(i, p)| (idx(i), rel(p.4, p.2))).collect();
    let names: String = pts.iter().enumerate().map(|(i, p)| format!("{}={} {}", i + 1, p.0, p.1)).collect::<Vec<_>>().join("; ");
    let mut mvs = Chart::new("Measured vs simulated (simulated − measured, % of measured)")
        .x_label(&truncate(&names, 110))
        .y_label("%")
        .size(760.0, 300.0)
        .points_with_errors("measured ± noise", &zero, &err)
        .colour("black")
        .points("baseline", &before);
    if !after.is_empty() {
        mvs = mvs.points("extended", &after);
    }
    let zb: Vec<(f64, f64)> = pts.iter().enumerate().map(|(i, p)| (idx(i), (p.2 - p.3) / p.5)).collect();
    let za: Vec<(f64, f64)> =
        pts.iter().enumerate().filter(|(_, p)| p.4.is_finite()).map(|(i, p)| (idx(i), (p.2 - p.4) / p.5)).collect();
    let mut res = Chart::new("Standardised residuals (measured − simulated) / sd")
        .x_label("response #")
        .y_label("z")
        .size(760.0, 260.0)
        .points("baseline", &zb)
        .hline("+2", 2.0)
        .hline("−2", -2.0);
    if !za.is_empty() {
        res = res.points("extended", &za);
    }
    let mut curves: Vec<Chart> = Vec::new();
    for (id, measured, base, ext) in r.plot.curves.iter().take(3) {
        let t = |c: &[[f64; 2]]| c.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
        let mut c = Chart::new(&format!("Curve {id}"))
            .x_label("displacement (mm)")
            .y_label("force (N)")
            .size(760.0, 260.0)
            .points("measured", &t(measured))
            .colour("black")
            .dashed_line("baseline", &t(base));
        if let Some(e) = ext {
            c = c.line("extended", &t(e));
        }
        curves.push(c);
    }
    let mut bars = BarChart::new("Share of the misfit each candidate explains").y_label("%").size(760.0, 260.0);
    for c in &r.candidates {
        bars = bars.bar(&format!("{} ({})", c.mechanism, c.explained_by), 100.0 * c.explained_fraction);
    }
    let mut panels: Vec<&dyn Plot> = vec![&mvs, &res];
    for c in &curves {
        panels.push(c);
    }
    panels.push(&bars);
    plot::stack(&panels)
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n { s.to_string() } else { format!("{}…", s.chars().take(n).collect::<String>()) }
}
