//! The `demcal fit` report: per response the coded coefficients and the ANOVA, in exactly the
//! field names and nesting of `data/paper/reference_fits.json` (one element of its array), plus
//! extra fields (`ms`, `adeq_precision`, standard errors, actual-unit coefficients, equation);
//! and the human-readable ANOVA table.

use std::fmt::Write;

use serde::{Deserialize, Serialize};

use super::anova::{Anova, Source};
use super::coding::Factor;
use super::fit::Fit;
use super::named::Named;

/// Coding of one factor as the reference file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coding {
    pub centre: f64,
    pub half_range: f64,
}

/// One response's fit in the reference shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseReport {
    pub coded_coefficients: Named<f64>,
    #[serde(flatten)]
    pub anova: Anova,
    pub coded_std_errors: Named<f64>,
    /// Coefficients of the same polynomial in actual units (term names refer to factor order).
    pub actual_coefficients: Named<f64>,
    pub equation: String,
    /// How the runs were weighted: by a significant seed-variance trend the replicates measured,
    /// or equally, and why ([`super::variance`]).
    #[serde(default)]
    pub weighting: String,
}

/// One CSV's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    pub file: String,
    pub coding: Named<Coding>,
    pub responses: Named<ResponseReport>,
}

impl ResponseReport {
    pub fn new(fit: &Fit) -> ResponseReport {
        let coded = fit.coded_coefficients();
        ResponseReport {
            coded_coefficients: coded.iter().map(|c| (c.term.clone(), c.estimate)).collect(),
            anova: fit.anova(),
            coded_std_errors: coded
                .iter()
                .map(|c| (c.term.clone(), c.std_error))
                .collect(),
            actual_coefficients: fit
                .actual_coefficients()
                .into_iter()
                .map(|c| (c.term, c.estimate))
                .collect(),
            equation: fit.equation(),
            weighting: weighting(fit),
        }
    }
}

fn weighting(fit: &Fit) -> String {
    use super::variance::{VarianceFinding, fit_variance};
    match &fit.variance {
        Some(m) => VarianceFinding::Trend(m.clone()).describe(),
        None => match fit_variance(&fit.coded_runs, &fit.observed) {
            VarianceFinding::Trend(_) => "unweighted (ordinary least squares was asked for)".into(),
            other => other.describe(),
        },
    }
}

impl FitReport {
    /// Report of several fits of the same factors (one per response).
    pub fn new(file: &str, factors: &[Factor], fits: &[Fit]) -> FitReport {
        FitReport {
            file: file.to_string(),
            coding: factors
                .iter()
                .map(|f| {
                    (
                        f.name.clone(),
                        Coding {
                            centre: f.centre,
                            half_range: f.half_range,
                        },
                    )
                })
                .collect(),
            responses: fits
                .iter()
                .map(|f| (f.response.clone(), ResponseReport::new(f)))
                .collect(),
        }
    }
}

fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{:.4}", v)
    }
}

fn p_text(p: f64) -> String {
    let star = if p < 0.01 {
        "**"
    } else if p < 0.05 {
        "* "
    } else {
        "  "
    };
    if p < 0.0001 {
        format!("< 0.0001 {star}")
    } else {
        format!("{p:.4} {star}")
    }
}

/// Design-Expert style ANOVA table, coefficients and fit statistics as plain text.
pub fn anova_table(fit: &Fit) -> String {
    let a = fit.anova();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "ANOVA for the {} model of {}",
        model_name(fit),
        fit.response
    );
    let _ = writeln!(
        s,
        "{:<14} {:>14} {:>4} {:>14} {:>10} {:>12}",
        "Source", "Sum of Sq", "df", "Mean Sq", "F", "p"
    );
    let row = |s: &mut String, name: &str, r: &Source| {
        let ms = r.ms.map(num).unwrap_or_default();
        let f = r.f.map(|f| format!("{f:.4}")).unwrap_or_default();
        let p = r.p.map(p_text).unwrap_or_default();
        let line = format!(
            "{:<14} {:>14} {:>4} {:>14} {:>10} {:>12}",
            name,
            num(r.ss),
            r.df,
            ms,
            f,
            p
        );
        let _ = writeln!(s, "{}", line.trim_end());
    };
    row(&mut s, "Model", &a.model);
    for (name, r) in a.anova_terms.iter() {
        row(&mut s, &format!("  {name}"), r);
    }
    row(&mut s, "Residual", &a.residual);
    match (&a.lack_of_fit, &a.pure_error) {
        (Some(l), Some(p)) => {
            row(&mut s, "  Lack of fit", l);
            row(&mut s, "  Pure error", p);
        }
        _ => {
            let _ = writeln!(
                s,
                "  (no replicated settings: residual not split into lack of fit and pure error)"
            );
        }
    }
    row(&mut s, "Cor total", &a.total);
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "Std dev {}   Mean {}   C.V. % {:.3}   R² {:.4}   Adj R² {:.4}   Pred R² {}   PRESS {}   Adeq precision {:.3}",
        num(a.std_dev),
        num(a.mean),
        a.cv_percent,
        a.r2,
        a.adj_r2,
        a.pred_r2.map_or("n/a".into(), |v| format!("{v:.4}")),
        a.press.map_or("n/a".into(), num),
        a.adeq_precision
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<12} {:>14} {:>14}   {:<12} {:>14}",
        "Coded term", "Estimate", "Std error", "Actual term", "Estimate"
    );
    let actual = fit.actual_coefficients();
    for (i, c) in fit.coded_coefficients().iter().enumerate() {
        let (at, av) = actual.get(i).map_or((String::new(), String::new()), |a| {
            (a.term.clone(), num(a.estimate))
        });
        let _ = writeln!(
            s,
            "{:<12} {:>14} {:>14}   {:<12} {:>14}",
            c.term,
            num(c.estimate),
            num(c.std_error),
            at,
            av
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "Coded equation: {}", fit.equation());
    let names: Vec<String> = fit
        .factors
        .iter()
        .enumerate()
        .map(|(i, f)| format!("X{} = {}", i + 1, f.name))
        .collect();
    let _ = writeln!(s, "Factors: {}", names.join(", "));
    s
}

fn model_name(fit: &Fit) -> &'static str {
    let full = super::terms::quadratic_terms(fit.factors.len());
    if fit.terms == full {
        "quadratic"
    } else {
        "reduced"
    }
}
