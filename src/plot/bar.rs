//! Bar charts: one bar per category, optional error bars, optional highlighted bars.
//!
//! Invariant: the value axis always includes zero, so bar lengths are honest.

use std::fmt::Write;

use super::svg::{PALETTE, fitted_text, n, text, wrap};
use super::ticks::{format_value, nice_ticks};
use super::{Frame, Plot};

#[derive(Debug, Clone)]
struct Bar {
    label: String,
    value: f64,
    error: Option<f64>,
    colour: Option<String>,
}

/// A vertical bar chart (explained shares, effect sizes, per-term F values…).
#[derive(Debug, Clone)]
pub struct BarChart {
    title: String,
    y_label: String,
    width: f64,
    height: f64,
    bars: Vec<Bar>,
    reference: Option<(String, f64)>,
}

impl BarChart {
    pub fn new(title: &str) -> Self {
        BarChart {
            title: title.to_string(),
            y_label: String::new(),
            width: 640.0,
            height: 400.0,
            bars: Vec::new(),
            reference: None,
        }
    }
    pub fn y_label(mut self, label: &str) -> Self {
        self.y_label = label.to_string();
        self
    }
    pub fn size(mut self, width: f64, height: f64) -> Self {
        self.width = width.max(200.0);
        self.height = height.max(150.0);
        self
    }
    /// Append a bar.
    pub fn bar(mut self, label: &str, value: f64) -> Self {
        self.bars.push(Bar {
            label: label.to_string(),
            value,
            error: None,
            colour: None,
        });
        self
    }
    /// Append a bar with an error bar `value ± error`.
    pub fn bar_with_error(mut self, label: &str, value: f64, error: f64) -> Self {
        self.bars.push(Bar {
            label: label.to_string(),
            value,
            error: Some(error),
            colour: None,
        });
        self
    }
    /// Colour of the most recently added bar (default: the first palette colour).
    pub fn colour(mut self, colour: &str) -> Self {
        if let Some(b) = self.bars.last_mut() {
            b.colour = Some(colour.to_string());
        }
        self
    }
    /// A labelled dotted horizontal line (e.g. a significance threshold).
    pub fn reference_line(mut self, name: &str, value: f64) -> Self {
        self.reference = Some((name.to_string(), value));
        self
    }
}

impl Plot for BarChart {
    fn width(&self) -> f64 {
        self.width
    }
    fn height(&self) -> f64 {
        self.height
    }
    fn render_body(&self) -> String {
        let mut lo: f64 = 0.0;
        let mut hi: f64 = 0.0;
        for b in self.bars.iter().filter(|b| b.value.is_finite()) {
            let e = b.error.filter(|e| e.is_finite()).map_or(0.0, f64::abs);
            lo = lo.min(b.value - e);
            hi = hi.max(b.value + e);
        }
        if let Some((_, r)) = self.reference.as_ref().filter(|r| r.1.is_finite()) {
            lo = lo.min(*r);
            hi = hi.max(*r);
        }
        let yt = nice_ticks(lo, hi, 6);
        let frame = Frame::new(self.width, self.height, 0.0);
        let mut out = String::new();
        // x ticks: none (categorical); draw the frame with an empty x tick set.
        let xt = super::ticks::Ticks {
            lo: 0.0,
            hi: 1.0,
            step: 1.0,
            values: Vec::new(),
        };
        frame.draw_axes(&mut out, &self.title, "", &self.y_label, &xt, &yt);
        let count = self.bars.len().max(1) as f64;
        let slot = frame.plot_w() / count;
        let bw = slot * 0.7;
        let zero = frame.sy(0.0, &yt);
        for (i, b) in self.bars.iter().enumerate() {
            let cx = frame.left + slot * (i as f64 + 0.5);
            if b.value.is_finite() {
                let py = frame.sy(b.value, &yt);
                let colour = b.colour.clone().unwrap_or_else(|| PALETTE[0].to_string());
                let _ = writeln!(
                    out,
                    "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{colour}\"/>",
                    n(cx - bw / 2.0),
                    n(py.min(zero)),
                    n(bw),
                    n((py - zero).abs())
                );
                if let Some(e) = b.error.filter(|e| e.is_finite()) {
                    let a = frame.sy(b.value - e.abs(), &yt);
                    let c = frame.sy(b.value + e.abs(), &yt);
                    let _ = writeln!(
                        out,
                        "<path d=\"M{x},{a} L{x},{c} M{l},{a} L{r},{a} M{l},{c} L{r},{c}\" stroke=\"#222\" fill=\"none\"/>",
                        x = n(cx),
                        a = n(a),
                        c = n(c),
                        l = n(cx - 5.0),
                        r = n(cx + 5.0)
                    );
                }
                let label_y = if b.value >= 0.0 { py - 4.0 } else { py + 14.0 };
                text(
                    &mut out,
                    cx,
                    label_y,
                    "middle",
                    " font-size=\"10\"",
                    &format_value(b.value),
                );
            }
            // A category label wider than its slot wraps onto a second line (and is compressed
            // to the slot beyond that), so neighbouring labels neither overlap nor leave the
            // figure.
            let mut lines = wrap(&b.label, 0.96 * slot, 12.0);
            let size = if lines.len() > 2 { 10.0 } else { 12.0 };
            if lines.len() > 3 {
                let rest = lines.split_off(2).join(" ");
                lines.push(rest);
            }
            for (k, line) in lines.iter().enumerate() {
                fitted_text(
                    &mut out,
                    cx,
                    frame.bottom() + 16.0 + k as f64 * (size + 1.0),
                    cx - 0.48 * slot,
                    cx + 0.48 * slot,
                    size,
                    "",
                    line,
                );
            }
        }
        let _ = writeln!(
            out,
            "<path d=\"M{},{z} L{},{z}\" stroke=\"#333\"/>",
            n(frame.left),
            n(frame.right()),
            z = n(zero)
        );
        if let Some((name, r)) = self.reference.as_ref().filter(|r| r.1.is_finite()) {
            let py = frame.sy(*r, &yt);
            let _ = writeln!(
                out,
                "<path d=\"M{},{y} L{},{y}\" stroke=\"#d62728\" stroke-dasharray=\"4 3\"/>",
                n(frame.left),
                n(frame.right()),
                y = n(py)
            );
            text(
                &mut out,
                frame.right() - 4.0,
                py - 4.0,
                "end",
                " fill=\"#d62728\"",
                name,
            );
        }
        out
    }
}
