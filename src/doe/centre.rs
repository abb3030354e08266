//! Centre-point diagnostic: do the replicated centre runs sit off the surface the other runs
//! imply, and can the design tell such an offset from curvature?
//!
//! Method (see docs/doe.md): let c be the indicator of a centre run. The *step*
//! δ = (centre mean − others), adjusted for the first-order and interaction terms, is the
//! coefficient of c in `interactions + c`; it is tested against replicate scatter (pure error).
//! If c lies in the span of the full quadratic (Box–Behnken: c = 1 − Σxᵢ²/2 on every run), the
//! quadratic fits a pure centre offset exactly: the design cannot tell curvature from an offset,
//! and the only checkable part of the curvature is what the squares explain *beyond* a common
//! offset (F-test of the quadratic against `interactions + c`). Otherwise (CCD, axial runs) c is
//! tested on top of the quadratic, which separates an offset from curvature.
//!
//! Invariant: the diagnostic needs ≥ 2 centre runs and ≥ 1 other run; otherwise it is an error.

use serde::{Deserialize, Serialize};

use super::anova::pure_error;
use super::error::{DoeError, invalid};
use super::fit::{Fit, model_matrix};
use super::lsq::{aliased_columns, least_squares};
use super::stats::f_sf;
use super::terms::{interaction_terms, quadratic_terms};

/// An F-test of nested models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NestedTest {
    pub ss: f64,
    pub df: usize,
    pub df_denominator: usize,
    pub f: f64,
    pub p: f64,
}

/// Result of the centre-point diagnostic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentreDiagnostic {
    pub response: String,
    pub centre_runs: usize,
    pub other_runs: usize,
    pub centre_mean: f64,
    pub centre_range: [f64; 2],
    pub other_mean: f64,
    pub other_range: [f64; 2],
    /// Centre offset δ adjusted for linear and interaction effects.
    pub step: f64,
    pub step_se: f64,
    /// Two-sided p of δ = 0 against pure error (absent without replicate df).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_p: Option<f64>,
    /// Step in units of the replicate standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_in_replicate_sd: Option<f64>,
    /// True when the centre indicator lies in the span of the full quadratic.
    pub offset_confounded_with_curvature: bool,
    /// Share of the squared terms' sum of squares (after linear and interaction terms) that a
    /// single centre offset already explains (1 = the curvature is entirely a centre step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature_share_explained_by_offset: Option<f64>,
    /// Confounded designs: the quadratic against `interactions + offset` (curvature beyond a step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature_beyond_offset: Option<NestedTest>,
    /// Unconfounded designs: the offset on top of the full quadratic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_beyond_curvature: Option<NestedTest>,
    pub verdict: String,
}

fn sse_of(
    terms_x: &nalgebra::DMatrix<f64>,
    y: &[f64],
    names: &[String],
) -> Result<(f64, usize, nalgebra::DMatrix<f64>), DoeError> {
    let o = least_squares(terms_x, &nalgebra::DVector::from_vec(y.to_vec()), names)?;
    Ok((o.sse, y.len() - terms_x.ncols(), o.xtx_inv))
}

fn with_column(x: &nalgebra::DMatrix<f64>, col: &[f64]) -> nalgebra::DMatrix<f64> {
    let n = x.ncols();
    let mut m = x.clone().insert_column(n, 0.0);
    for (r, v) in col.iter().enumerate() {
        m[(r, n)] = *v;
    }
    m
}

/// Run the diagnostic on the runs of a fit (its terms do not matter; the models are rebuilt).
pub fn centre_diagnostic(fit: &Fit) -> Result<CentreDiagnostic, DoeError> {
    let runs = &fit.coded_runs;
    let y = &fit.observed;
    let k = fit.factors.len();
    let is_centre: Vec<bool> = runs
        .iter()
        .map(|r| r.iter().all(|v| v.abs() < 1e-9))
        .collect();
    let nc = is_centre.iter().filter(|c| **c).count();
    let no = runs.len() - nc;
    if nc < 2 || no == 0 {
        return Err(invalid(
            "centre_points",
            format!("needs ≥ 2 centre runs and ≥ 1 other run, got {nc} and {no}"),
        ));
    }
    let pick = |want: bool| -> Vec<f64> {
        y.iter()
            .zip(&is_centre)
            .filter(|(_, c)| **c == want)
            .map(|(v, _)| *v)
            .collect()
    };
    let (cy, oy) = (pick(true), pick(false));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let range = |v: &[f64]| {
        [
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ]
    };
    let indicator: Vec<f64> = is_centre
        .iter()
        .map(|c| if *c { 1.0 } else { 0.0 })
        .collect();

    let base_terms = interaction_terms(k);
    let mut names: Vec<String> = base_terms.iter().map(|t| t.to_string()).collect();
    let x_base = model_matrix(&base_terms, runs);
    let x_off = with_column(&x_base, &indicator);
    names.push("centre_offset".into());
    let off = least_squares(&x_off, &nalgebra::DVector::from_vec(y.clone()), &names)?;
    let p_off = x_off.ncols();
    let step = off.coefficients[p_off - 1];
    let (pe_ss, pe_df) = pure_error(runs, y);
    let pe_ms = (pe_df > 0).then(|| pe_ss / pe_df as f64);
    let step_var_unit = off.xtx_inv[(p_off - 1, p_off - 1)];
    let (step_se, step_p) = match pe_ms {
        Some(ms) => {
            let se = (ms * step_var_unit).sqrt();
            let t = step / se;
            (se, Some(f_sf(t * t, 1.0, pe_df as f64)))
        }
        None => (
            (off.sse / (runs.len() - p_off) as f64 * step_var_unit).sqrt(),
            None,
        ),
    };

    let quad_terms = quadratic_terms(k);
    let quad_names: Vec<String> = quad_terms.iter().map(|t| t.to_string()).collect();
    let x_quad = model_matrix(&quad_terms, runs);
    let quad_ok = aliased_columns(&x_quad, &quad_names).is_empty() && runs.len() > quad_terms.len();
    let mut qn = quad_names.clone();
    qn.push("centre_offset".into());
    let x_quad_off = with_column(&x_quad, &indicator);
    let confounded = quad_ok && !aliased_columns(&x_quad_off, &qn).is_empty();

    let (base_sse, _, _) = sse_of(&x_base, y, &names[..names.len() - 1])?;
    let mut share = None;
    let mut beyond_offset = None;
    let mut beyond_curv = None;
    if quad_ok {
        let (quad_sse, quad_df, _) = sse_of(&x_quad, y, &quad_names)?;
        let sq_ss = base_sse - quad_sse;
        if sq_ss > 0.0 {
            share = Some(((base_sse - off.sse) / sq_ss).clamp(0.0, 1.0));
        }
        if confounded {
            let df = quad_terms.len() - p_off;
            if df > 0 && quad_df > 0 {
                let ss = off.sse - quad_sse;
                let f = (ss / df as f64) / (quad_sse / quad_df as f64);
                beyond_offset = Some(NestedTest {
                    ss,
                    df,
                    df_denominator: quad_df,
                    f,
                    p: f_sf(f, df as f64, quad_df as f64),
                });
            }
        } else if runs.len() > x_quad_off.ncols() {
            let (qo_sse, qo_df, _) = sse_of(&x_quad_off, y, &qn)?;
            let ss = quad_sse - qo_sse;
            let f = ss / (qo_sse / qo_df as f64);
            beyond_curv = Some(NestedTest {
                ss,
                df: 1,
                df_denominator: qo_df,
                f,
                p: f_sf(f, 1.0, qo_df as f64),
            });
        }
    }

    let sd_pe = pe_ms.map(f64::sqrt);
    let step_sd = sd_pe.map(|s| step / s);
    let significant = step_p.is_some_and(|p| p < 0.05);
    let mut verdict = format!(
        "centre runs ({nc}, {:.4}…{:.4}, mean {:.4}) sit {:+.4} from the surface of the other runs ({no}, {:.4}…{:.4}); ",
        range(&cy)[0],
        range(&cy)[1],
        mean(&cy),
        step,
        range(&oy)[0],
        range(&oy)[1]
    );
    verdict.push_str(&match step_p {
        Some(p) if significant => format!(
            "the step is {:.1} replicate SDs (p = {p:.2e}), far beyond replicate scatter; ",
            step_sd.unwrap_or(f64::NAN)
        ),
        Some(p) => format!("the step is within replicate scatter (p = {p:.3}); "),
        None => "no replicates, so the step cannot be tested against scatter; ".to_string(),
    });
    if confounded {
        verdict.push_str(&format!(
            "in this design a centre offset is a combination of the squared terms, so the quadratic absorbs it exactly and no residual can show it: \
             {:.0} % of the squared terms' sum of squares is the centre step alone",
            100.0 * share.unwrap_or(f64::NAN)
        ));
        if let Some(t) = &beyond_offset {
            verdict.push_str(&format!(
                ", and the curvature beyond a common step is {} (F = {:.3}, p = {:.4}). ",
                if t.p < 0.05 {
                    "significant"
                } else {
                    "not significant"
                },
                t.f,
                t.p
            ));
        } else {
            verdict.push_str(". ");
        }
        if significant {
            verdict.push_str(
                "The quadratic cannot tell curvature from an offset of the centre runs; add axial or intermediate runs (e.g. face-centred points ±1 on each axis, or points at ±0.5) to separate them before trusting the optimum.",
            );
        }
    } else if let Some(t) = &beyond_curv {
        verdict.push_str(&format!(
            "axial runs separate the two: an offset on top of the quadratic is {} (F = {:.3}, p = {:.4}).",
            if t.p < 0.05 { "significant — the centre runs are off the surface" } else { "not significant — the step is curvature" },
            t.f,
            t.p
        ));
    } else {
        verdict.push_str("the design cannot estimate a full quadratic, so a step at the centre is all it can show (curvature and offset are the same contrast).");
    }
    Ok(CentreDiagnostic {
        response: fit.response.clone(),
        centre_runs: nc,
        other_runs: no,
        centre_mean: mean(&cy),
        centre_range: range(&cy),
        other_mean: mean(&oy),
        other_range: range(&oy),
        step,
        step_se,
        step_p,
        step_in_replicate_sd: step_sd,
        offset_confounded_with_curvature: confounded,
        curvature_share_explained_by_offset: share,
        curvature_beyond_offset: beyond_offset,
        offset_beyond_curvature: beyond_curv,
        verdict,
    })
}
