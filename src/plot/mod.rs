//! Dependency-free SVG charts shared by every layer (pile profiles with fitted lines,
//! force–displacement curves, residuals, measured-vs-simulated, explained-share bars, response
//! surface contours, campaign reports).
//!
//! Every chart type implements [`Plot`]: `to_svg()` gives a standalone, valid SVG 1.1 document
//! (all text is XML-escaped, non-finite data points are skipped), and [`stack`] puts several
//! panels one under the other in a single document. Axes use "nice" ticks (1, 2, 5 × 10ᵏ, see
//! [`nice_ticks`]); series get the Tableau-10 colours in order unless [`Chart::colour`] sets one.
//! Output is deterministic: the same chart gives the same bytes.
//!
//! ```
//! use demcal::plot::{self, BarChart, Chart, Contour, Plot};
//!
//! let measured = [(0.0, 0.0), (1.0, 2.1), (2.0, 3.9)];
//! let chart = Chart::new("Force–displacement")
//!     .x_label("displacement (mm)")
//!     .y_label("force (N)")
//!     .points_with_errors("measured", &measured, &[0.1, 0.2, 0.2])
//!     .dashed_line("model", &[(0.0, 0.0), (2.0, 4.0)])
//!     .colour("black")
//!     .hline("peak 1.877 N", 1.877);
//! let svg: String = chart.to_svg();
//! assert!(svg.starts_with("<?xml"));
//!
//! let shares = BarChart::new("Explained share").y_label("%").bar("rolling", 61.0).bar("JKR", 12.5);
//! let surface = Contour::from_fn("Angle of repose", (-1.0, 1.0), (-1.0, 1.0), 41, |x, y| 45.0 + 2.4 * x + 1.6 * y)
//!     .x_label("X1").y_label("X2").z_label("deg")
//!     .marker("optimum", (0.2, 0.1));
//! let report: String = plot::stack(&[&chart, &shares, &surface]);
//! assert_eq!(report.matches("<svg").count(), 1);
//! ```
//!
//! | type | what |
//! | --- | --- |
//! | [`Chart`] | XY: `line`, `dashed_line`, `points`, `points_with_errors`, `hline`, `vline`, legend |
//! | [`BarChart`] | categories: `bar`, `bar_with_error`, `reference_line` |
//! | [`Contour`] | heat map + labelled iso-lines over a grid (`new`) or a function (`from_fn`), `points`, `marker` |
//! | [`Notes`] | a title and wrapped lines of text (a figure's key) |
//! | [`stack`] | several panels in one SVG, top to bottom |

mod bar;
mod chart;
mod contour;
mod notes;
mod svg;
mod ticks;

pub use bar::BarChart;
pub use chart::Chart;
pub use contour::Contour;
pub use notes::Notes;
pub use svg::{CHAR_EM, PALETTE, escape, text_width, wrap};
pub use ticks::{Ticks, format_tick, format_value, nice_ticks};

/// Anything that renders to SVG.
pub trait Plot {
    /// Width in px.
    fn width(&self) -> f64;
    /// Height in px.
    fn height(&self) -> f64;
    /// The SVG elements of the panel in its own coordinates (origin top left), without the
    /// `<svg>` wrapper. Element ids start with `clip`, so [`stack`] can make them unique.
    fn render_body(&self) -> String;
    /// A standalone SVG document.
    fn to_svg(&self) -> String {
        svg::document(self.width(), self.height(), &self.render_body())
    }
}

/// Several panels in one SVG document, stacked top to bottom, left aligned.
pub fn stack(panels: &[&dyn Plot]) -> String {
    let width = panels
        .iter()
        .map(|p| p.width())
        .fold(0.0, f64::max)
        .max(1.0);
    let mut y = 0.0;
    let mut body = String::new();
    for (i, p) in panels.iter().enumerate() {
        let inner = p
            .render_body()
            .replace("id=\"clip", &format!("id=\"p{i}clip"))
            .replace("url(#clip", &format!("url(#p{i}clip"));
        body.push_str(&format!("<g transform=\"translate(0 {})\">\n", svg::n(y)));
        body.push_str(&inner);
        body.push_str("</g>\n");
        y += p.height();
    }
    svg::document(width, y.max(1.0), &body)
}

/// Plot-area geometry of one panel and the data → pixel maps.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub left: f64,
    pub top: f64,
    pub offset_top: f64,
    width: f64,
    height: f64,
    right_margin: f64,
}

impl Frame {
    /// Margins: 78 px left (tick labels + rotated y label), 40 top (title), 52 bottom, 24 right
    /// plus `extra_right` (legend, colour bar).
    pub fn new(width: f64, height: f64, extra_right: f64) -> Self {
        Frame {
            left: 78.0,
            top: 40.0,
            offset_top: 0.0,
            width,
            height,
            right_margin: 24.0 + extra_right,
        }
    }
    pub fn plot_w(&self) -> f64 {
        (self.width - self.left - self.right_margin).max(10.0)
    }
    pub fn plot_h(&self) -> f64 {
        (self.height - self.top - 52.0).max(10.0)
    }
    pub fn right(&self) -> f64 {
        self.left + self.plot_w()
    }
    pub fn bottom(&self) -> f64 {
        self.top + self.plot_h()
    }
    pub fn clip_id(&self) -> &'static str {
        "clip-area"
    }
    pub fn sx(&self, x: f64, t: &Ticks) -> f64 {
        self.left + (x - t.lo) / (t.hi - t.lo) * self.plot_w()
    }
    pub fn sy(&self, y: f64, t: &Ticks) -> f64 {
        self.bottom() - (y - t.lo) / (t.hi - t.lo) * self.plot_h()
    }
}
