//! Contour plots of a scalar field over a rectangular grid: a colour-filled heat map, iso-lines
//! found by marching squares with their level printed on them, a colour bar, and optional
//! overlaid points (design runs) and labelled markers (an optimum).
//!
//! Invariants: the grid is `z[j][i]` at `(xs[i], ys[j])` with both axes strictly increasing;
//! non-finite values leave their cells blank and draw no iso-line through them.

use std::fmt::Write;

use super::svg::{n, text};
use super::ticks::{Ticks, format_tick, nice_ticks};
use super::{Frame, Plot};

/// A contour plot. Build with [`Contour::new`] (tabulated grid) or [`Contour::from_fn`].
#[derive(Debug, Clone)]
pub struct Contour {
    title: String,
    x_label: String,
    y_label: String,
    z_label: String,
    width: f64,
    height: f64,
    xs: Vec<f64>,
    ys: Vec<f64>,
    z: Vec<Vec<f64>>,
    levels: Option<Vec<f64>>,
    points: Vec<(String, Vec<(f64, f64)>)>,
    markers: Vec<(String, (f64, f64))>,
}

/// Viridis at five stops: perceptually uniform and readable in greyscale.
const RAMP: [(f64, f64, f64); 5] = [
    (68.0, 1.0, 84.0),
    (59.0, 82.0, 139.0),
    (33.0, 145.0, 140.0),
    (94.0, 201.0, 98.0),
    (253.0, 231.0, 37.0),
];

fn ramp(t: f64) -> String {
    let t = t.clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let i = (t.floor() as usize).min(RAMP.len() - 2);
    let f = t - i as f64;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    let c = |u: f64, v: f64| (u + (v - u) * f).round() as u8;
    format!("#{:02x}{:02x}{:02x}", c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

impl Contour {
    /// A contour plot of the tabulated field `z[j][i]` at `(xs[i], ys[j])`.
    /// Rows or columns of the wrong length are treated as missing values.
    pub fn new(title: &str, xs: &[f64], ys: &[f64], z: Vec<Vec<f64>>) -> Self {
        Contour {
            title: title.to_string(),
            x_label: String::new(),
            y_label: String::new(),
            z_label: String::new(),
            width: 640.0,
            height: 520.0,
            xs: xs.to_vec(),
            ys: ys.to_vec(),
            z,
            levels: None,
            points: Vec::new(),
            markers: Vec::new(),
        }
    }
    /// Tabulate `f(x, y)` on a `resolution × resolution` grid over the box.
    pub fn from_fn(
        title: &str,
        x: (f64, f64),
        y: (f64, f64),
        resolution: usize,
        f: impl Fn(f64, f64) -> f64,
    ) -> Self {
        let m = resolution.max(2);
        let axis = |(lo, hi): (f64, f64)| {
            (0..m)
                .map(|i| lo + (hi - lo) * i as f64 / (m - 1) as f64)
                .collect::<Vec<_>>()
        };
        let xs = axis(x);
        let ys = axis(y);
        let z = ys
            .iter()
            .map(|&yv| xs.iter().map(|&xv| f(xv, yv)).collect())
            .collect();
        Contour::new(title, &xs, &ys, z)
    }
    pub fn x_label(mut self, label: &str) -> Self {
        self.x_label = label.to_string();
        self
    }
    pub fn y_label(mut self, label: &str) -> Self {
        self.y_label = label.to_string();
        self
    }
    /// Label of the colour bar (the response and its unit).
    pub fn z_label(mut self, label: &str) -> Self {
        self.z_label = label.to_string();
        self
    }
    pub fn size(mut self, width: f64, height: f64) -> Self {
        self.width = width.max(250.0);
        self.height = height.max(200.0);
        self
    }
    /// Draw iso-lines at these levels instead of nice ticks over the data range.
    pub fn levels(mut self, levels: &[f64]) -> Self {
        self.levels = Some(levels.iter().copied().filter(|v| v.is_finite()).collect());
        self
    }
    /// Overlay markers (e.g. the design runs).
    pub fn points(mut self, name: &str, points: &[(f64, f64)]) -> Self {
        self.points.push((name.to_string(), points.to_vec()));
        self
    }
    /// A labelled red cross (e.g. the optimum).
    pub fn marker(mut self, name: &str, at: (f64, f64)) -> Self {
        self.markers.push((name.to_string(), at));
        self
    }

    fn value(&self, i: usize, j: usize) -> f64 {
        self.z
            .get(j)
            .and_then(|row| row.get(i))
            .copied()
            .unwrap_or(f64::NAN)
    }

    fn z_bounds(&self) -> (f64, f64) {
        let mut b = (f64::INFINITY, f64::NEG_INFINITY);
        for j in 0..self.ys.len() {
            for i in 0..self.xs.len() {
                let v = self.value(i, j);
                if v.is_finite() {
                    b = (b.0.min(v), b.1.max(v));
                }
            }
        }
        if b.0 > b.1 { (0.0, 1.0) } else { b }
    }

    /// Iso-line levels: the chosen ones, or the interior nice ticks of the data range.
    pub fn level_values(&self) -> Vec<f64> {
        if let Some(l) = &self.levels {
            return l.clone();
        }
        let (lo, hi) = self.z_bounds();
        nice_ticks(lo, hi, 9)
            .values
            .into_iter()
            .filter(|v| *v > lo && *v < hi)
            .collect()
    }

    /// Marching-squares segments of the iso-line at `level`, in data coordinates.
    pub fn iso_segments(&self, level: f64) -> Vec<[(f64, f64); 2]> {
        let mut segs = Vec::new();
        if self.xs.len() < 2 || self.ys.len() < 2 {
            return segs;
        }
        for j in 0..self.ys.len() - 1 {
            for i in 0..self.xs.len() - 1 {
                let c = [
                    self.value(i, j),
                    self.value(i + 1, j),
                    self.value(i + 1, j + 1),
                    self.value(i, j + 1),
                ];
                if c.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                let p = [
                    (self.xs[i], self.ys[j]),
                    (self.xs[i + 1], self.ys[j]),
                    (self.xs[i + 1], self.ys[j + 1]),
                    (self.xs[i], self.ys[j + 1]),
                ];
                let crossing = |a: usize, b: usize| {
                    let t = (level - c[a]) / (c[b] - c[a]);
                    (
                        p[a].0 + t * (p[b].0 - p[a].0),
                        p[a].1 + t * (p[b].1 - p[a].1),
                    )
                };
                let above: Vec<bool> = c.iter().map(|v| *v >= level).collect();
                let edges: Vec<usize> =
                    (0..4).filter(|&e| above[e] != above[(e + 1) % 4]).collect();
                match edges.len() {
                    2 => segs.push([
                        crossing(edges[0], (edges[0] + 1) % 4),
                        crossing(edges[1], (edges[1] + 1) % 4),
                    ]),
                    4 => {
                        // Saddle: the centre value decides which corners connect.
                        let centre = c.iter().sum::<f64>() / 4.0;
                        let pts: Vec<(f64, f64)> =
                            (0..4).map(|e| crossing(e, (e + 1) % 4)).collect();
                        if (centre >= level) == above[0] {
                            segs.push([pts[0], pts[1]]);
                            segs.push([pts[2], pts[3]]);
                        } else {
                            segs.push([pts[3], pts[0]]);
                            segs.push([pts[1], pts[2]]);
                        }
                    }
                    _ => {}
                }
            }
        }
        segs
    }

    fn axis_ticks(v: &[f64]) -> Ticks {
        let lo = v.first().copied().unwrap_or(0.0);
        let hi = v.last().copied().unwrap_or(1.0);
        let mut t = nice_ticks(lo, hi, 6);
        // The field fills exactly its box: ticks outside it are dropped, the axis is the box.
        t.values
            .retain(|x| *x >= lo - 1e-12 * t.step && *x <= hi + 1e-12 * t.step);
        t.lo = lo;
        t.hi = hi;
        t
    }
}

impl Plot for Contour {
    fn width(&self) -> f64 {
        self.width
    }
    fn height(&self) -> f64 {
        self.height
    }
    fn render_body(&self) -> String {
        let xt = Self::axis_ticks(&self.xs);
        let yt = Self::axis_ticks(&self.ys);
        let legend = if self.points.is_empty() && self.markers.is_empty() {
            0.0
        } else {
            90.0
        };
        let frame = Frame::new(self.width, self.height, 90.0 + legend);
        let (zlo, zhi) = self.z_bounds();
        let span = if zhi > zlo { zhi - zlo } else { 1.0 };
        let mut out = String::new();
        for j in 0..self.ys.len().saturating_sub(1) {
            for i in 0..self.xs.len().saturating_sub(1) {
                let c = [
                    self.value(i, j),
                    self.value(i + 1, j),
                    self.value(i + 1, j + 1),
                    self.value(i, j + 1),
                ];
                if c.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                let mean = c.iter().sum::<f64>() / 4.0;
                let (x0, x1) = (frame.sx(self.xs[i], &xt), frame.sx(self.xs[i + 1], &xt));
                let (y0, y1) = (frame.sy(self.ys[j], &yt), frame.sy(self.ys[j + 1], &yt));
                let _ = writeln!(
                    out,
                    "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{}\" stroke=\"none\" shape-rendering=\"crispEdges\"/>",
                    n(x0.min(x1)),
                    n(y0.min(y1)),
                    n((x1 - x0).abs() + 0.5),
                    n((y1 - y0).abs() + 0.5),
                    ramp((mean - zlo) / span)
                );
            }
        }
        frame.draw_axes(
            &mut out,
            &self.title,
            &self.x_label,
            &self.y_label,
            &xt,
            &yt,
        );
        let level_step = {
            let l = self.level_values();
            if l.len() >= 2 {
                (l[1] - l[0]).abs()
            } else {
                span / 10.0
            }
        };
        for level in self.level_values() {
            let segs = self.iso_segments(level);
            if segs.is_empty() {
                continue;
            }
            let mut d = String::new();
            for s in &segs {
                let (a, b) = (
                    (frame.sx(s[0].0, &xt), frame.sy(s[0].1, &yt)),
                    (frame.sx(s[1].0, &xt), frame.sy(s[1].1, &yt)),
                );
                let _ = write!(d, "M{},{} L{},{} ", n(a.0), n(a.1), n(b.0), n(b.1));
            }
            let _ = writeln!(
                out,
                "<path d=\"{}\" stroke=\"#111\" stroke-width=\"1\" fill=\"none\"/>",
                d.trim_end()
            );
            let mid = segs[segs.len() / 2];
            let (lx, ly) = (
                frame.sx((mid[0].0 + mid[1].0) / 2.0, &xt),
                frame.sy((mid[0].1 + mid[1].1) / 2.0, &yt),
            );
            text(
                &mut out,
                lx,
                ly + 4.0,
                "middle",
                " font-size=\"10\" paint-order=\"stroke\" stroke=\"white\" stroke-width=\"3\"",
                &format_tick(level, level_step),
            );
        }
        let mut lrow = 0.0;
        let lx = frame.right() + 100.0;
        for (name, pts) in &self.points {
            for &(x, y) in pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
                let _ = writeln!(
                    out,
                    "<circle cx=\"{}\" cy=\"{}\" r=\"3\" fill=\"white\" stroke=\"black\"/>",
                    n(frame.sx(x, &xt)),
                    n(frame.sy(y, &yt))
                );
            }
            let ly = frame.top + 8.0 + lrow;
            let _ = writeln!(
                out,
                "<circle cx=\"{}\" cy=\"{}\" r=\"3\" fill=\"white\" stroke=\"black\"/>",
                n(lx),
                n(ly)
            );
            text(&mut out, lx + 8.0, ly + 4.0, "start", "", name);
            lrow += 18.0;
        }
        for (name, (x, y)) in &self.markers {
            let (px, py) = (frame.sx(*x, &xt), frame.sy(*y, &yt));
            let cross = |cx: f64, cy: f64| {
                format!(
                    "<path d=\"M{},{} L{},{} M{},{} L{},{}\" stroke=\"#d62728\" stroke-width=\"2.5\"/>",
                    n(cx - 5.0),
                    n(cy - 5.0),
                    n(cx + 5.0),
                    n(cy + 5.0),
                    n(cx - 5.0),
                    n(cy + 5.0),
                    n(cx + 5.0),
                    n(cy - 5.0)
                )
            };
            if x.is_finite() && y.is_finite() {
                let _ = writeln!(out, "{}", cross(px, py));
            }
            let ly = frame.top + 8.0 + lrow;
            let _ = writeln!(out, "{}", cross(lx, ly));
            text(&mut out, lx + 8.0, ly + 4.0, "start", "", name);
            lrow += 18.0;
        }
        // Colour bar with the iso-levels as ticks.
        let bx = frame.right() + 18.0;
        let bands = 40;
        let bh = frame.plot_h() / bands as f64;
        for k in 0..bands {
            let t = (k as f64 + 0.5) / bands as f64;
            let _ = writeln!(
                out,
                "<rect x=\"{}\" y=\"{}\" width=\"16\" height=\"{}\" fill=\"{}\" stroke=\"none\"/>",
                n(bx),
                n(frame.bottom() - (k + 1) as f64 * bh),
                n(bh + 0.5),
                ramp(t)
            );
        }
        let _ = writeln!(
            out,
            "<rect x=\"{}\" y=\"{}\" width=\"16\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>",
            n(bx),
            n(frame.top),
            n(frame.plot_h())
        );
        for level in self
            .level_values()
            .into_iter()
            .filter(|l| *l >= zlo && *l <= zhi)
        {
            let py = frame.bottom() - (level - zlo) / span * frame.plot_h();
            let _ = writeln!(
                out,
                "<path d=\"M{},{y} L{},{y}\" stroke=\"#111\"/>",
                n(bx),
                n(bx + 20.0),
                y = n(py)
            );
            text(
                &mut out,
                bx + 23.0,
                py + 4.0,
                "start",
                " font-size=\"10\"",
                &format_tick(level, level_step),
            );
        }
        let cx = bx + 8.0;
        let cy = frame.top - 8.0;
        text(
            &mut out,
            cx,
            cy,
            "middle",
            " font-size=\"11\"",
            &self.z_label,
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_line_of_a_plane_is_straight() {
        // z = x + y: the level-1 line is x + y = 1.
        let c = Contour::from_fn("", (0.0, 1.0), (0.0, 1.0), 11, |x, y| x + y);
        let segs = c.iso_segments(1.0);
        assert!(!segs.is_empty());
        for s in segs {
            for p in s {
                assert!((p.0 + p.1 - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn iso_line_of_a_cone_is_a_circle() {
        let c = Contour::from_fn("", (-1.0, 1.0), (-1.0, 1.0), 81, |x, y| {
            (x * x + y * y).sqrt()
        });
        let segs = c.iso_segments(0.5);
        // Linear interpolation on a 0.025 grid: radius error below 1e-3.
        for s in &segs {
            for p in s {
                assert!(((p.0 * p.0 + p.1 * p.1).sqrt() - 0.5).abs() < 1e-3);
            }
        }
        let len: f64 = segs
            .iter()
            .map(|s| ((s[1].0 - s[0].0).powi(2) + (s[1].1 - s[0].1).powi(2)).sqrt())
            .sum();
        assert!((len - std::f64::consts::PI).abs() < 0.01, "perimeter {len}");
    }
}
