//! Contour plot of a fitted response over two factors (others held at a chosen coded point,
//! by default the centre), in actual units, with the design runs projected onto the plane.
//!
//! Invariant: the plotted field is `Fit::value` on a 61 × 61 grid over the two factors'
//! low…high range; nothing is extrapolated beyond the design box.

use super::error::{DoeError, invalid};
use super::fit::Fit;
use crate::plot::Contour;

/// Contour plot of `fit` over factors `i` and `j` (0-based); the other factors sit at
/// `fixed` (coded; `None` = centre). `marker` (coded) is drawn as a labelled cross.
pub fn response_contour(
    fit: &Fit,
    i: usize,
    j: usize,
    fixed: Option<&[f64]>,
    marker: Option<(&str, &[f64])>,
) -> Result<Contour, DoeError> {
    let k = fit.factors.len();
    if i >= k || j >= k || i == j {
        return Err(invalid(
            "plot.factors",
            format!(
                "need two different factors among the {k}, got X{} and X{}",
                i + 1,
                j + 1
            ),
        ));
    }
    let base: Vec<f64> = match fixed {
        Some(f) if f.len() == k => f.to_vec(),
        Some(f) => {
            return Err(invalid(
                "plot.fixed",
                format!("{} values for {k} factors", f.len()),
            ));
        }
        None => vec![0.0; k],
    };
    let (fi, fj) = (&fit.factors[i], &fit.factors[j]);
    let held: Vec<String> = (0..k)
        .filter(|&m| m != i && m != j)
        .map(|m| {
            format!(
                "{} = {}",
                fit.factors[m].name,
                crate::plot::format_value(fit.factors[m].actual(base[m]))
            )
        })
        .collect();
    let title = if held.is_empty() {
        fit.response.clone()
    } else {
        format!("{} ({})", fit.response, held.join(", "))
    };
    let eval = |x: f64, y: f64| {
        let mut p = base.clone();
        p[i] = fi.code(x);
        p[j] = fj.code(y);
        fit.value(&p)
    };
    let runs: Vec<(f64, f64)> = fit
        .coded_runs
        .iter()
        .map(|r| (fi.actual(r[i]), fj.actual(r[j])))
        .collect();
    let mut c = Contour::from_fn(
        &title,
        (fi.low(), fi.high()),
        (fj.low(), fj.high()),
        61,
        eval,
    )
    .x_label(&format!("X{} {}", i + 1, fi.name))
    .y_label(&format!("X{} {}", j + 1, fj.name))
    .z_label(&fit.response)
    .points("design runs", &runs);
    if let Some((name, at)) = marker.filter(|(_, at)| at.len() == k) {
        c = c.marker(name, (fi.actual(at[i]), fj.actual(at[j])));
    }
    Ok(c)
}
