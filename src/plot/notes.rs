//! A panel of text: a title and lines wrapped to the panel's width (a figure's key, e.g. which
//! response each number on an axis stands for), so a key of any length stays inside the figure
//! instead of running off both ends of an axis label.

use super::Plot;
use super::svg::{fitted_text, n, text, wrap};

/// Font size of the lines, px.
const LINE_PX: f64 = 12.0;
/// Baseline-to-baseline distance of the lines, px.
const LEADING_PX: f64 = 16.0;
/// Left and right margin, px.
const MARGIN_PX: f64 = 12.0;

/// Lines of text under a bold title, each wrapped to the width.
#[derive(Debug, Clone)]
pub struct Notes {
    title: String,
    width: f64,
    lines: Vec<String>,
}

impl Notes {
    /// An empty 640 px wide panel.
    pub fn new(title: &str) -> Self {
        Notes {
            title: title.to_string(),
            width: 640.0,
            lines: Vec::new(),
        }
    }
    /// Width in px (the height follows from the wrapped lines).
    pub fn width_px(mut self, width: f64) -> Self {
        self.width = width.max(200.0);
        self
    }
    /// One entry; wrapped onto as many lines as it needs.
    pub fn line(mut self, line: &str) -> Self {
        self.lines.push(line.to_string());
        self
    }

    fn wrapped(&self) -> Vec<String> {
        let room = self.width - 2.0 * MARGIN_PX;
        self.lines
            .iter()
            .flat_map(|l| wrap(l, room, LINE_PX))
            .collect()
    }
}

impl Plot for Notes {
    fn width(&self) -> f64 {
        self.width
    }
    fn height(&self) -> f64 {
        34.0 + LEADING_PX * self.wrapped().len() as f64
    }
    fn render_body(&self) -> String {
        let mut out = String::new();
        fitted_text(
            &mut out,
            self.width / 2.0,
            20.0,
            MARGIN_PX,
            self.width - MARGIN_PX,
            13.0,
            " font-weight=\"bold\"",
            &self.title,
        );
        let room = self.width - 2.0 * MARGIN_PX;
        for (k, line) in self.wrapped().iter().enumerate() {
            let y = 40.0 + LEADING_PX * k as f64;
            if super::svg::text_width(line, LINE_PX) <= room {
                text(&mut out, MARGIN_PX, y, "start", "", line);
            } else {
                text(
                    &mut out,
                    MARGIN_PX,
                    y,
                    "start",
                    &format!(
                        " textLength=\"{}\" lengthAdjust=\"spacingAndGlyphs\"",
                        n(room)
                    ),
                    line,
                );
            }
        }
        out
    }
}
