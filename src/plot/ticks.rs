//! "Nice" axis ticks (steps of 1, 2 or 5 × 10ᵏ, Heckbert 1990) and their labels.
//!
//! Invariant: the returned axis range contains the data range and starts and ends on a tick.

/// Ticks for an axis covering `[lo, hi]` with about `target` intervals.
#[derive(Debug, Clone, PartialEq)]
pub struct Ticks {
    /// Axis start (a tick).
    pub lo: f64,
    /// Axis end (a tick).
    pub hi: f64,
    /// Distance between ticks.
    pub step: f64,
    /// Tick positions, `lo..=hi` by `step`.
    pub values: Vec<f64>,
}

fn nice_number(x: f64, round: bool) -> f64 {
    let exp = x.log10().floor();
    let f = x / 10f64.powf(exp);
    let nf = if round {
        if f < 1.5 {
            1.0
        } else if f < 3.0 {
            2.0
        } else if f < 7.0 {
            5.0
        } else {
            10.0
        }
    } else if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nf * 10f64.powf(exp)
}

/// Nice ticks for the data range `[lo, hi]` (order does not matter; non-finite or equal bounds
/// give a unit-wide axis around the value).
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if !lo.is_finite() || !hi.is_finite() {
        lo = 0.0;
        hi = 1.0;
    }
    if hi - lo <= f64::EPSILON * lo.abs().max(hi.abs()).max(1e-300) {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        lo -= pad;
        hi += pad;
    }
    let target = target.max(2) as f64;
    let range = nice_number(hi - lo, false);
    let step = nice_number(range / (target - 1.0), true);
    let start = (lo / step).floor() * step;
    let end = (hi / step).ceil() * step;
    let count = ((end - start) / step).round() as usize;
    let values = (0..=count)
        .map(|i| clean(start + i as f64 * step, step))
        .collect();
    Ticks {
        lo: clean(start, step),
        hi: clean(end, step),
        step,
        values,
    }
}

/// Remove floating-point dust (0.30000000000000004 → 0.3) relative to the step.
fn clean(v: f64, step: f64) -> f64 {
    let e = (step.log10() + 1e-9).floor() as i32;
    let m = (step / 10f64.powi(e)).round();
    let k = (v / step).round();
    let r = if e < 0 {
        k * m / 10f64.powi(-e)
    } else {
        k * m * 10f64.powi(e)
    };
    if r == 0.0 { 0.0 } else { r }
}

/// Label for a tick value given the tick step: fixed-point with just enough decimals, or
/// scientific (`7e7`, `2.5e-5`) for very large or very small magnitudes.
pub fn format_tick(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    let mag = v.abs().max(step.abs());
    if !(1e-3..1e5).contains(&mag) {
        let exp = v.abs().log10().floor() as i32;
        let mant = v / 10f64.powi(exp);
        let step_mant = step / 10f64.powi(exp);
        let dec = decimals(step_mant).min(4);
        let m = format!("{mant:.dec$}");
        return format!("{m}e{exp}");
    }
    let dec = decimals(step);
    format!("{v:.dec$}")
}

/// A value printed with about four significant digits, trailing zeros dropped (`12.5`, `61`,
/// `0.0096`, `7.5e7`).
pub fn format_value(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() {
            "0".to_string()
        } else {
            format!("{v}")
        };
    }
    let step = 10f64.powi(v.abs().log10().floor() as i32 - 3);
    let s = format_tick(v, step);
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", trim_zeros(m)),
        None => trim_zeros(&s).to_string(),
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

fn decimals(step: f64) -> usize {
    if step <= 0.0 || !step.is_finite() {
        return 2;
    }
    let d = -(step.log10() + 1e-9).floor();
    if d > 0.0 { d as usize } else { 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_cover_data_with_nice_steps() {
        let t = nice_ticks(0.13, 0.87, 5);
        assert_eq!(t.step, 0.2);
        assert_eq!(t.values, vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let t = nice_ticks(39.06, 55.43, 6);
        assert!(t.lo <= 39.06 && t.hi >= 55.43);
        assert_eq!(t.step, 5.0);
    }

    #[test]
    fn degenerate_range_gets_width() {
        let t = nice_ticks(3.0, 3.0, 5);
        assert!(t.lo < 3.0 && t.hi > 3.0);
        let t = nice_ticks(f64::NAN, 1.0, 5);
        assert_eq!((t.lo, t.hi), (0.0, 1.0));
    }

    #[test]
    fn labels() {
        assert_eq!(format_tick(0.4, 0.2), "0.4");
        assert_eq!(format_tick(45.0, 5.0), "45");
        assert_eq!(format_tick(7e7, 1e7), "7e7");
        assert_eq!(format_tick(7.5e7, 5e6), "7.5e7");
        assert_eq!(format_tick(0.235, 0.005), "0.235");
        assert_eq!(format_value(12.5), "12.5");
        assert_eq!(format_value(61.0), "61");
        assert_eq!(format_value(0.0096), "0.0096");
        assert_eq!(format_value(-1.0466), "-1.047");
        assert_eq!(format_value(7.49e7), "7.49e7");
    }
}
