//! Low-level SVG writing: text escaping, number formatting and the document wrapper.
//!
//! Invariant: every string that reaches the output through [`escape`] is valid XML character
//! data, so titles such as `F < 5 & p > 0.1` cannot break the document.

use std::fmt::Write;

/// Escape the five XML special characters and drop control characters XML 1.0 forbids.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' && c != '\r' => {}
            c => out.push(c),
        }
    }
    out
}

/// Coordinate with two decimals (enough for screen units, keeps files small).
pub(crate) fn n(v: f64) -> String {
    if v.is_finite() {
        let s = format!("{v:.2}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".to_string()
        } else {
            s.to_string()
        }
    } else {
        "0".to_string()
    }
}

/// Wrap a body into a standalone SVG document of the given size (px).
pub(crate) fn document(width: f64, height: f64, body: &str) -> String {
    let mut s = String::with_capacity(body.len() + 400);
    let _ = write!(
        s,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" \
         width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"Helvetica, Arial, sans-serif\" \
         font-size=\"12\">\n<rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n",
        w = n(width),
        h = n(height)
    );
    s.push_str(body);
    s.push_str("</svg>\n");
    s
}

/// A `<text>` element; `anchor` is `start`, `middle` or `end`.
pub(crate) fn text(out: &mut String, x: f64, y: f64, anchor: &str, extra: &str, content: &str) {
    let _ = writeln!(
        out,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\"{extra}>{}</text>",
        n(x),
        n(y),
        escape(content)
    );
}

/// Estimated advance of an average character in em, generously: Helvetica/Arial run at
/// 0.50–0.56 em on mixed text and bold at up to 0.6, so text estimated to fit does fit.
pub const CHAR_EM: f64 = 0.6;

/// Estimated width of `s` at `font_px`.
pub fn text_width(s: &str, font_px: f64) -> f64 {
    s.chars().count() as f64 * CHAR_EM * font_px
}

/// `s` broken at spaces into lines no wider than `max_px` at `font_px`; a single word wider than
/// that keeps its own line (the caller compresses it with [`fitted_text`]).
pub fn wrap(s: &str, max_px: f64, font_px: f64) -> Vec<String> {
    let cap = ((max_px / (CHAR_EM * font_px)).floor() as usize).max(1);
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for word in s.split(' ').filter(|w| !w.is_empty()) {
        let len = cur.chars().count();
        if len > 0 && len + 1 + word.chars().count() > cap {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    if !cur.is_empty() || lines.is_empty() {
        lines.push(cur);
    }
    lines
}

/// A horizontal `<text>` line of `font_px` centred at `x` and kept inside `[lo, hi]`: moved in
/// where centring would cross an edge, and set to the span with `textLength` (and a smaller
/// font, down to 9 px) where it is wider than the whole span. An axis key of 110 characters
/// centred over a 490 px plot area used to lose its ends at both edges of the figure.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fitted_text(
    out: &mut String,
    x: f64,
    y: f64,
    lo: f64,
    hi: f64,
    font_px: f64,
    extra: &str,
    content: &str,
) {
    let span = (hi - lo).max(10.0);
    let w = text_width(content, font_px);
    if w <= span {
        let x = x.clamp(lo + w / 2.0, hi - w / 2.0);
        text(
            out,
            x,
            y,
            "middle",
            &format!(" font-size=\"{}\"{extra}", n(font_px)),
            content,
        );
    } else {
        let size = (font_px * span / w).max(9.0);
        text(
            out,
            (lo + hi) / 2.0,
            y,
            "middle",
            &format!(
                " font-size=\"{}\" textLength=\"{}\" lengthAdjust=\"spacingAndGlyphs\"{extra}",
                n(size),
                n(span)
            ),
            content,
        );
    }
}

/// Categorical palette (Tableau 10): distinguishable, also in greyscale print.
pub const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(escape("a<b & c>\"d'"), "a&lt;b &amp; c&gt;&quot;d&apos;");
        assert_eq!(escape("x\u{1}y"), "xy");
    }

    #[test]
    fn numbers_are_compact() {
        assert_eq!(n(1.0), "1");
        assert_eq!(n(1.256), "1.26");
        assert_eq!(n(-0.001), "0");
        assert_eq!(n(f64::NAN), "0");
    }
}
