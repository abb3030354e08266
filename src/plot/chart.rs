//! XY charts: lines, dashed lines, markers with optional error bars, horizontal/vertical
//! reference lines, legend and nice axes.
//!
//! Invariant: non-finite points are skipped (a line is broken there), so a NaN in the data never
//! produces an invalid path.

use std::fmt::Write;

use super::svg::{PALETTE, escape, fitted_text, n, text, text_width, wrap};
use super::ticks::{Ticks, format_tick, nice_ticks};
use super::{Frame, Plot};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Style {
    Line,
    Dashed,
    Points,
}

#[derive(Debug, Clone)]
struct Series {
    name: String,
    style: Style,
    colour: Option<String>,
    points: Vec<(f64, f64)>,
    /// Half-widths of vertical error bars (same length as `points`).
    errors: Option<Vec<f64>>,
}

#[derive(Debug, Clone)]
enum Rule {
    Horizontal(String, f64),
    Vertical(String, f64),
}

/// A line/scatter chart built fluently and rendered with [`Plot::to_svg`].
#[derive(Debug, Clone)]
pub struct Chart {
    title: String,
    x_label: String,
    y_label: String,
    width: f64,
    height: f64,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    series: Vec<Series>,
    rules: Vec<Rule>,
}

impl Chart {
    /// An empty 640 × 400 px chart.
    pub fn new(title: &str) -> Self {
        Chart {
            title: title.to_string(),
            x_label: String::new(),
            y_label: String::new(),
            width: 640.0,
            height: 400.0,
            x_range: None,
            y_range: None,
            series: Vec::new(),
            rules: Vec::new(),
        }
    }
    pub fn x_label(mut self, label: &str) -> Self {
        self.x_label = label.to_string();
        self
    }
    pub fn y_label(mut self, label: &str) -> Self {
        self.y_label = label.to_string();
        self
    }
    /// Overall size in px.
    pub fn size(mut self, width: f64, height: f64) -> Self {
        self.width = width.max(200.0);
        self.height = height.max(150.0);
        self
    }
    /// Force the x axis to cover at least `[lo, hi]` (ticks are still nice).
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    /// Force the y axis to cover at least `[lo, hi]`.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
    fn push(
        mut self,
        name: &str,
        style: Style,
        points: &[(f64, f64)],
        errors: Option<&[f64]>,
    ) -> Self {
        self.series.push(Series {
            name: name.to_string(),
            style,
            colour: None,
            points: points.to_vec(),
            errors: errors.map(|e| e.to_vec()),
        });
        self
    }
    /// A solid polyline through `points` (in the given order).
    pub fn line(self, name: &str, points: &[(f64, f64)]) -> Self {
        self.push(name, Style::Line, points, None)
    }
    /// A dashed polyline (fits, predictions, model curves).
    pub fn dashed_line(self, name: &str, points: &[(f64, f64)]) -> Self {
        self.push(name, Style::Dashed, points, None)
    }
    /// Markers at `points` (measurements, runs).
    pub fn points(self, name: &str, points: &[(f64, f64)]) -> Self {
        self.push(name, Style::Points, points, None)
    }
    /// Markers with vertical error bars `y ± errors[i]` (missing entries mean no bar).
    pub fn points_with_errors(self, name: &str, points: &[(f64, f64)], errors: &[f64]) -> Self {
        self.push(name, Style::Points, points, Some(errors))
    }
    /// Set the colour (any SVG colour) of the most recently added series.
    pub fn colour(mut self, colour: &str) -> Self {
        if let Some(s) = self.series.last_mut() {
            s.colour = Some(colour.to_string());
        }
        self
    }
    /// A labelled horizontal reference line (e.g. a measured target), drawn dotted in grey.
    pub fn hline(mut self, name: &str, y: f64) -> Self {
        self.rules.push(Rule::Horizontal(name.to_string(), y));
        self
    }
    /// A labelled vertical reference line.
    pub fn vline(mut self, name: &str, x: f64) -> Self {
        self.rules.push(Rule::Vertical(name.to_string(), x));
        self
    }

    fn data_bounds(&self) -> ((f64, f64), (f64, f64)) {
        let mut xb = (f64::INFINITY, f64::NEG_INFINITY);
        let mut yb = (f64::INFINITY, f64::NEG_INFINITY);
        let add = |b: &mut (f64, f64), v: f64| {
            if v.is_finite() {
                b.0 = b.0.min(v);
                b.1 = b.1.max(v);
            }
        };
        for s in &self.series {
            for (i, &(x, y)) in s.points.iter().enumerate() {
                if !(x.is_finite() && y.is_finite()) {
                    continue;
                }
                add(&mut xb, x);
                add(&mut yb, y);
                if let Some(e) = s
                    .errors
                    .as_ref()
                    .and_then(|e| e.get(i))
                    .filter(|e| e.is_finite())
                {
                    add(&mut yb, y - e.abs());
                    add(&mut yb, y + e.abs());
                }
            }
        }
        for r in &self.rules {
            match r {
                Rule::Horizontal(_, y) => add(&mut yb, *y),
                Rule::Vertical(_, x) => add(&mut xb, *x),
            }
        }
        if let Some((lo, hi)) = self.x_range {
            add(&mut xb, lo);
            add(&mut xb, hi);
        }
        if let Some((lo, hi)) = self.y_range {
            add(&mut yb, lo);
            add(&mut yb, hi);
        }
        (xb, yb)
    }

    fn has_legend(&self) -> bool {
        self.series.iter().any(|s| !s.name.is_empty())
            || self.rules.iter().any(|r| match r {
                Rule::Horizontal(name, _) | Rule::Vertical(name, _) => !name.is_empty(),
            })
    }
}

impl Plot for Chart {
    fn width(&self) -> f64 {
        self.width
    }
    fn height(&self) -> f64 {
        self.height
    }
    fn render_body(&self) -> String {
        let ((x0, x1), (y0, y1)) = self.data_bounds();
        let xt = nice_ticks(x0, x1, 7);
        let yt = nice_ticks(y0, y1, 6);
        let legend_w = self.legend_width();
        let frame = Frame::new(self.width, self.height, legend_w);
        let mut out = String::new();
        frame.draw_axes(
            &mut out,
            &self.title,
            &self.x_label,
            &self.y_label,
            &xt,
            &yt,
        );
        let _ = writeln!(
            out,
            "<clipPath id=\"{id}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>\n<g clip-path=\"url(#{id})\">",
            n(frame.left),
            n(frame.top),
            n(frame.plot_w()),
            n(frame.plot_h()),
            id = frame.clip_id()
        );
        let map = |x: f64, y: f64| (frame.sx(x, &xt), frame.sy(y, &yt));
        let mut legend: Vec<(String, String, Style)> = Vec::new();
        // Markers are drawn unclipped so points on the axis box stay whole.
        let mut marks = String::new();
        for (k, s) in self.series.iter().enumerate() {
            let colour = s
                .colour
                .clone()
                .unwrap_or_else(|| PALETTE[k % PALETTE.len()].to_string());
            match s.style {
                Style::Line | Style::Dashed => {
                    let dash = if s.style == Style::Dashed {
                        " stroke-dasharray=\"6 4\""
                    } else {
                        ""
                    };
                    for run in s.points.split(|p| !(p.0.is_finite() && p.1.is_finite())) {
                        if run.is_empty() {
                            continue;
                        }
                        let mut d = String::new();
                        for (i, &(x, y)) in run.iter().enumerate() {
                            let (px, py) = map(x, y);
                            let _ =
                                write!(d, "{}{},{} ", if i == 0 { "M" } else { "L" }, n(px), n(py));
                        }
                        let _ = writeln!(
                            out,
                            "<path d=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>",
                            d.trim_end()
                        );
                    }
                }
                Style::Points => {
                    for (i, &(x, y)) in s.points.iter().enumerate() {
                        if !(x.is_finite() && y.is_finite()) {
                            continue;
                        }
                        let (px, py) = map(x, y);
                        if let Some(e) = s
                            .errors
                            .as_ref()
                            .and_then(|e| e.get(i))
                            .filter(|e| e.is_finite())
                        {
                            let (_, lo) = map(x, y - e.abs());
                            let (_, hi) = map(x, y + e.abs());
                            let _ = writeln!(
                                marks,
                                "<path d=\"M{x},{lo} L{x},{hi} M{a},{lo} L{b},{lo} M{a},{hi} L{b},{hi}\" stroke=\"{colour}\" stroke-width=\"1.2\" fill=\"none\"/>",
                                x = n(px),
                                lo = n(lo),
                                hi = n(hi),
                                a = n(px - 4.0),
                                b = n(px + 4.0)
                            );
                        }
                        let _ = writeln!(
                            marks,
                            "<circle cx=\"{}\" cy=\"{}\" r=\"3.5\" fill=\"{colour}\" stroke=\"white\" stroke-width=\"0.8\"/>",
                            n(px),
                            n(py)
                        );
                    }
                }
            }
            if !s.name.is_empty() {
                legend.push((s.name.clone(), colour, s.style));
            }
        }
        for r in &self.rules {
            let (name, d) = match r {
                Rule::Horizontal(name, y) => {
                    let py = frame.sy(*y, &yt);
                    (
                        name,
                        format!(
                            "M{},{} L{},{}",
                            n(frame.left),
                            n(py),
                            n(frame.right()),
                            n(py)
                        ),
                    )
                }
                Rule::Vertical(name, x) => {
                    let px = frame.sx(*x, &xt);
                    (
                        name,
                        format!(
                            "M{},{} L{},{}",
                            n(px),
                            n(frame.top),
                            n(px),
                            n(frame.bottom())
                        ),
                    )
                }
            };
            let _ = writeln!(
                out,
                "<path d=\"{d}\" stroke=\"#555\" stroke-width=\"1.2\" stroke-dasharray=\"2 3\" fill=\"none\"/>"
            );
            if !name.is_empty() {
                legend.push((name.clone(), "#555".to_string(), Style::Dashed));
            }
        }
        out.push_str("</g>\n");
        out.push_str(&marks);
        let lx = frame.right() + 14.0;
        let text_room = legend_w - LEGEND_KEY_PX;
        let mut ly = frame.top + 8.0;
        for (name, colour, style) in &legend {
            match style {
                Style::Points => {
                    let _ = writeln!(
                        out,
                        "<circle cx=\"{}\" cy=\"{}\" r=\"3.5\" fill=\"{colour}\"/>",
                        n(lx + 10.0),
                        n(ly)
                    );
                }
                Style::Line | Style::Dashed => {
                    let dash = if *style == Style::Dashed {
                        " stroke-dasharray=\"6 4\""
                    } else {
                        ""
                    };
                    let _ = writeln!(
                        out,
                        "<path d=\"M{},{} L{},{}\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>",
                        n(lx),
                        n(ly),
                        n(lx + 20.0),
                        n(ly)
                    );
                }
            }
            for line in wrap(name, text_room, 12.0) {
                let w = text_width(&line, 12.0);
                let extra = if w > text_room {
                    format!(
                        " textLength=\"{}\" lengthAdjust=\"spacingAndGlyphs\"",
                        n(text_room)
                    )
                } else {
                    String::new()
                };
                text(&mut out, lx + 26.0, ly + 4.0, "start", &extra, &line);
                ly += 15.0;
            }
            ly += 3.0;
        }
        out
    }
}

/// Room left of a legend entry's text: 14 px gap, 26 px of key, 6 px to the figure's edge.
const LEGEND_KEY_PX: f64 = 46.0;

impl Chart {
    /// Legend width: the longest entry's estimated width plus its key, at least 110 px and at
    /// most 40 % of the figure (longer entries wrap onto more lines instead of being cut:
    /// "demcal, rising pour (…" lost what it said).
    fn legend_width(&self) -> f64 {
        if !self.has_legend() {
            return 0.0;
        }
        let longest = self
            .series
            .iter()
            .map(|s| s.name.as_str())
            .chain(self.rules.iter().map(|r| match r {
                Rule::Horizontal(name, _) | Rule::Vertical(name, _) => name.as_str(),
            }))
            .map(|s| text_width(s, 12.0))
            .fold(0.0, f64::max);
        (longest + LEGEND_KEY_PX).clamp(110.0, 0.4 * self.width)
    }
}

/// Width of an average character of the bold 15 px title, generously estimated (sans-serif
/// bold runs at 0.55–0.6 em), so that a title estimated to fit does fit.
const TITLE_CHAR_PX: f64 = 9.0;
/// Space kept between the title and the figure's edges.
const TITLE_MARGIN_PX: f64 = 6.0;

impl Frame {
    /// Where the title goes and its attributes: centred over the plot area when it fits there,
    /// moved towards the figure's centre when centring over the plot area (left of a legend or
    /// colour bar) would push it past an edge, and set smaller and held to the figure's width
    /// by `textLength` when it is wider than the whole figure. Long contour titles ("angle_deg
    /// over surface_energy_j_m2 and restitution …") used to start left of x = 0 and lose their
    /// first words.
    pub(crate) fn title_placement(&self, title: &str) -> (f64, String) {
        let avail = (self.width - 2.0 * TITLE_MARGIN_PX).max(10.0);
        let est = title.chars().count() as f64 * TITLE_CHAR_PX;
        if est <= avail {
            let half = est / 2.0;
            let x = (self.left + self.plot_w() / 2.0)
                .clamp(TITLE_MARGIN_PX + half, self.width - TITLE_MARGIN_PX - half);
            return (x, " font-size=\"15\" font-weight=\"bold\"".to_string());
        }
        let size = (15.0 * avail / est).max(10.0);
        (
            self.width / 2.0,
            format!(
                " font-size=\"{}\" font-weight=\"bold\" textLength=\"{}\" lengthAdjust=\"spacingAndGlyphs\"",
                n(size),
                n(avail)
            ),
        )
    }

    /// Axes box, grid, tick labels, title and axis labels.
    pub(crate) fn draw_axes(
        &self,
        out: &mut String,
        title: &str,
        xl: &str,
        yl: &str,
        xt: &Ticks,
        yt: &Ticks,
    ) {
        let _ = writeln!(
            out,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>",
            n(self.left),
            n(self.top),
            n(self.plot_w()),
            n(self.plot_h())
        );
        for &v in &xt.values {
            let px = self.sx(v, xt);
            let _ = writeln!(
                out,
                "<path d=\"M{x},{t} L{x},{b}\" stroke=\"#e4e4e4\"/><path d=\"M{x},{b} L{x},{b5}\" stroke=\"#333\"/>",
                x = n(px),
                t = n(self.top),
                b = n(self.bottom()),
                b5 = n(self.bottom() + 5.0)
            );
            text(
                out,
                px,
                self.bottom() + 18.0,
                "middle",
                "",
                &format_tick(v, xt.step),
            );
        }
        for &v in &yt.values {
            let py = self.sy(v, yt);
            let _ = writeln!(
                out,
                "<path d=\"M{l},{y} L{r},{y}\" stroke=\"#e4e4e4\"/><path d=\"M{l5},{y} L{l},{y}\" stroke=\"#333\"/>",
                y = n(py),
                l = n(self.left),
                r = n(self.right()),
                l5 = n(self.left - 5.0)
            );
            text(
                out,
                self.left - 8.0,
                py + 4.0,
                "end",
                "",
                &format_tick(v, yt.step),
            );
        }
        let (x, attrs) = self.title_placement(title);
        text(out, x, self.offset_top + 20.0, "middle", &attrs, title);
        fitted_text(
            out,
            self.left + self.plot_w() / 2.0,
            self.bottom() + 38.0,
            TITLE_MARGIN_PX,
            self.width - TITLE_MARGIN_PX,
            12.0,
            "",
            xl,
        );
        let cx = self.left - 52.0;
        let cy = self.top + self.plot_h() / 2.0;
        // Rotated: its extent is vertical, within the panel's height.
        let span = (self.height - 2.0 * TITLE_MARGIN_PX).max(10.0);
        let w = text_width(yl, 12.0);
        let (cy, fit) = if w <= span {
            (
                cy.clamp(
                    self.offset_top + TITLE_MARGIN_PX + w / 2.0,
                    self.offset_top + self.height - TITLE_MARGIN_PX - w / 2.0,
                ),
                String::new(),
            )
        } else {
            (
                self.offset_top + self.height / 2.0,
                format!(
                    " font-size=\"{}\" textLength=\"{}\" lengthAdjust=\"spacingAndGlyphs\"",
                    n((12.0 * span / w).max(9.0)),
                    n(span)
                ),
            )
        };
        let _ = writeln!(
            out,
            "<text x=\"{x}\" y=\"{y}\" text-anchor=\"middle\" transform=\"rotate(-90 {x} {y})\"{fit}>{}</text>",
            escape(yl),
            x = n(cx),
            y = n(cy)
        );
    }
}
