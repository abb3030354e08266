//! Polynomial response-surface fits in coded units: coefficients with standard errors, the
//! same model in actual units, predictions with confidence and prediction intervals, and
//! backward elimination that keeps the model hierarchical.
//!
//! Invariants: a [`Fit`] always has full column rank and ≥ 1 residual degree of freedom
//! (rank-deficient designs fail with the aliased terms named); `coefficients[i]` belongs to
//! `terms[i]`; everything needed to predict or refit is stored, so a deserialised fit works.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::coding::{Factor, code_point};
use super::dataset::Dataset;
use super::error::{DoeError, invalid};
use super::lsq::least_squares;
use super::stats::{f_sf, t_crit};
use super::terms::{Term, quadratic_terms};
use super::variance::VarianceModel;

/// A fitted response surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub response: String,
    pub factors: Vec<Factor>,
    pub terms: Vec<Term>,
    /// Coefficients of `terms` in coded units.
    pub coefficients: Vec<f64>,
    /// Standard errors `√(MSE·[(XᵀX)⁻¹]ᵢᵢ)` of the coded coefficients.
    pub std_errors: Vec<f64>,
    /// Runs in coded units, as fitted.
    pub coded_runs: Vec<Vec<f64>>,
    pub observed: Vec<f64>,
    pub fitted: Vec<f64>,
    pub leverage: Vec<f64>,
    /// Residual sum of squares.
    pub sse: f64,
    pub df_residual: usize,
    /// Residual mean square, the estimate of σ².
    pub mse: f64,
    /// `(XᵀX)⁻¹` row by row (`(XᵀWX)⁻¹` for a weighted fit).
    pub xtx_inv: Vec<Vec<f64>>,
    /// The seed-variance model the runs are weighted by ([`super::variance`]); `None` for
    /// ordinary least squares. A weighted fit's `sse` and `mse` are on the weighted scale
    /// (`Σ wᵢ rᵢ²`, weights of mean 1), its `observed` and `fitted` on the response's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variance: Option<VarianceModel>,
}

/// A coefficient with its standard error (and, for coded coefficients, its t-test).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Coefficient {
    pub term: String,
    pub estimate: f64,
    pub std_error: f64,
}

/// A prediction at one point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub value: f64,
    /// Standard error of the fitted mean, `√(MSE·fᵀ(XᵀX)⁻¹f)`.
    pub se_fit: f64,
    /// Confidence interval of the mean response.
    pub ci: [f64; 2],
    /// Prediction interval for the mean of `n_runs` new runs, `ŷ ± t·√(MSE(1/n + fᵀ(XᵀX)⁻¹f))`.
    pub pi: [f64; 2],
    pub confidence: f64,
    pub n_runs: usize,
}

/// A term dropped by backward elimination and its p-value when it left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Removed {
    pub term: String,
    pub p: f64,
}

/// Full quadratic fit of `response` (Design-Expert's "quadratic model").
pub fn fit_quadratic(data: &Dataset, response: &str) -> Result<Fit, DoeError> {
    fit_model(data, response, &quadratic_terms(data.factors.len()))
}

/// Fit `response` with the given terms (coded units).
pub fn fit_model(data: &Dataset, response: &str, terms: &[Term]) -> Result<Fit, DoeError> {
    let y = data.response(response)?.to_vec();
    fit_coded(response, data.factors.clone(), data.coded_runs(), y, terms)
}

/// Fit from coded runs directly (ordinary least squares).
pub fn fit_coded(
    response: &str,
    factors: Vec<Factor>,
    coded_runs: Vec<Vec<f64>>,
    observed: Vec<f64>,
    terms: &[Term],
) -> Result<Fit, DoeError> {
    fit_coded_weighted(response, factors, coded_runs, observed, terms, None)
}

/// Fit from coded runs, weighted by `variance` when given: weighted least squares as ordinary
/// least squares on the whitened rows `√wᵢ·xᵢ`, `√wᵢ·yᵢ` with `wᵢ = 1/σ²(xᵢ)` (so
/// `b = (XᵀWX)⁻¹XᵀWy`, and the leverages are those of the whitened hat matrix).
pub fn fit_coded_weighted(
    response: &str,
    factors: Vec<Factor>,
    coded_runs: Vec<Vec<f64>>,
    observed: Vec<f64>,
    terms: &[Term],
    variance: Option<VarianceModel>,
) -> Result<Fit, DoeError> {
    let k = factors.len();
    if let Some(t) = terms.iter().find(|t| t.factors().iter().any(|&i| i >= k)) {
        return Err(invalid(
            "model.terms",
            format!("term {t} refers to a factor beyond the {k} given"),
        ));
    }
    if terms.is_empty() {
        return Err(invalid("model.terms", "no terms"));
    }
    if coded_runs.len() != observed.len() {
        return Err(invalid(
            "runs",
            format!("{} runs but {} responses", coded_runs.len(), observed.len()),
        ));
    }
    let n = coded_runs.len();
    let p = terms.len();
    let x = model_matrix(terms, &coded_runs);
    let names: Vec<String> = terms.iter().map(Term::to_string).collect();
    let root_w: Vec<f64> = coded_runs
        .iter()
        .map(|c| variance.as_ref().map_or(1.0, |v| v.weight(c).sqrt()))
        .collect();
    let xw = DMatrix::from_fn(n, p, |r, c| root_w[r] * x[(r, c)]);
    let yw = DVector::from_fn(n, |r, _| root_w[r] * observed[r]);
    let ols = least_squares(&xw, &yw, &names)?;
    let fitted = &x * &ols.coefficients;
    let df_residual = n - p;
    let mse = ols.sse / df_residual as f64;
    let std_errors = (0..p).map(|i| (mse * ols.xtx_inv[(i, i)]).sqrt()).collect();
    Ok(Fit {
        response: response.to_string(),
        factors,
        terms: terms.to_vec(),
        coefficients: ols.coefficients.iter().copied().collect(),
        std_errors,
        coded_runs,
        observed,
        fitted: fitted.iter().copied().collect(),
        leverage: ols.leverage,
        sse: ols.sse,
        df_residual,
        mse,
        xtx_inv: (0..p)
            .map(|i| ols.xtx_inv.row(i).iter().copied().collect())
            .collect(),
        variance,
    })
}

/// The model matrix: one row per run, one column per term.
pub fn model_matrix(terms: &[Term], coded_runs: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(coded_runs.len(), terms.len(), |r, c| {
        terms[c].eval(&coded_runs[r])
    })
}

impl Fit {
    /// The weight of a run at a coded point: 1 for ordinary least squares.
    pub fn weight_at(&self, coded: &[f64]) -> f64 {
        self.variance.as_ref().map_or(1.0, |v| v.weight(coded))
    }

    /// The weight of every fitted run.
    pub fn weights(&self) -> Vec<f64> {
        self.coded_runs.iter().map(|c| self.weight_at(c)).collect()
    }

    /// Predicted response at a coded point (no interval).
    pub fn value(&self, coded: &[f64]) -> f64 {
        self.terms
            .iter()
            .zip(&self.coefficients)
            .map(|(t, b)| b * t.eval(coded))
            .sum()
    }

    /// Predicted response at an actual point.
    pub fn value_actual(&self, actual: &[f64]) -> f64 {
        self.value(&code_point(&self.factors, actual))
    }

    /// Prediction with 95 % intervals for one new run, at a coded point.
    pub fn predict(&self, coded: &[f64]) -> Result<Prediction, DoeError> {
        self.predict_with(coded, 0.95, 1)
    }

    /// Prediction at a coded point with intervals at `confidence` (two-sided), the prediction
    /// interval being for the mean of `n_runs` new runs (Design-Expert's confirmation interval).
    /// A weighted fit's new runs scatter as the variance model says there:
    /// `MSE·(1/(n·w(x₀)) + fᵀ(XᵀWX)⁻¹f)`.
    pub fn predict_with(
        &self,
        coded: &[f64],
        confidence: f64,
        n_runs: usize,
    ) -> Result<Prediction, DoeError> {
        if coded.len() != self.factors.len() || coded.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                "point",
                format!(
                    "needs {} finite coded values, got {:?}",
                    self.factors.len(),
                    coded
                ),
            ));
        }
        if !(confidence > 0.0 && confidence < 1.0) {
            return Err(invalid(
                "confidence",
                format!("must lie in (0, 1), got {confidence}"),
            ));
        }
        if n_runs == 0 {
            return Err(invalid("n_runs", "must be at least 1"));
        }
        let f: Vec<f64> = self.terms.iter().map(|t| t.eval(coded)).collect();
        let mut q = 0.0;
        for (i, fi) in f.iter().enumerate() {
            for (j, fj) in f.iter().enumerate() {
                q += fi * self.xtx_inv[i][j] * fj;
            }
        }
        let value = self.value(coded);
        let se_fit = (self.mse * q).sqrt();
        let se_pred = (self.mse * (1.0 / (n_runs as f64 * self.weight_at(coded)) + q)).sqrt();
        let t = t_crit(confidence, self.df_residual as f64);
        Ok(Prediction {
            value,
            se_fit,
            ci: [value - t * se_fit, value + t * se_fit],
            pi: [value - t * se_pred, value + t * se_pred],
            confidence,
            n_runs,
        })
    }

    /// Prediction at an actual point (see [`Fit::predict_with`]).
    pub fn predict_actual(
        &self,
        actual: &[f64],
        confidence: f64,
        n_runs: usize,
    ) -> Result<Prediction, DoeError> {
        if actual.len() != self.factors.len() {
            return Err(invalid(
                "point",
                format!("needs {} values, got {}", self.factors.len(), actual.len()),
            ));
        }
        self.predict_with(&code_point(&self.factors, actual), confidence, n_runs)
    }

    /// Coded coefficients with standard errors.
    pub fn coded_coefficients(&self) -> Vec<Coefficient> {
        self.terms
            .iter()
            .zip(self.coefficients.iter().zip(&self.std_errors))
            .map(|(t, (b, se))| Coefficient {
                term: t.to_string(),
                estimate: *b,
                std_error: *se,
            })
            .collect()
    }

    /// Coefficient of a term in coded units (0 if the term is not in the model).
    pub fn coefficient(&self, term: Term) -> f64 {
        self.terms
            .iter()
            .position(|t| *t == term)
            .map_or(0.0, |i| self.coefficients[i])
    }

    /// The same polynomial in actual units. Substituting `xᵢ = (Xᵢ − cᵢ)/hᵢ` is linear in the
    /// coded coefficients, `b_actual = T·b`, so the standard errors come from `T·Cov·Tᵀ`.
    pub fn actual_coefficients(&self) -> Vec<Coefficient> {
        let k = self.factors.len();
        let mut rows: BTreeMap<Vec<u8>, Vec<f64>> = BTreeMap::new();
        for (c, term) in self.terms.iter().enumerate() {
            for (expo, coef) in expand_coded_monomial(&term.exponents(k), &self.factors) {
                rows.entry(expo)
                    .or_insert_with(|| vec![0.0; self.terms.len()])[c] += coef;
            }
        }
        let mut monomials: Vec<(Term, Vec<f64>)> = rows
            .into_iter()
            .filter_map(|(e, row)| Term::from_exponents(&e).map(|t| (t, row)))
            .collect();
        monomials.sort_by_key(|(t, _)| (t.degree(), *t));
        // Design-Expert order: intercept, linear, interactions, squares.
        monomials.sort_by_key(|(t, _)| match t {
            Term::Intercept => 0,
            Term::Linear(_) => 1,
            Term::Interaction(..) => 2,
            Term::Square(_) => 3,
        });
        monomials
            .into_iter()
            .map(|(t, row)| {
                let estimate: f64 = row.iter().zip(&self.coefficients).map(|(a, b)| a * b).sum();
                let mut var = 0.0;
                for (i, ri) in row.iter().enumerate() {
                    for (j, rj) in row.iter().enumerate() {
                        var += ri * self.xtx_inv[i][j] * rj;
                    }
                }
                Coefficient {
                    term: t.to_string(),
                    estimate,
                    std_error: (self.mse * var).sqrt(),
                }
            })
            .collect()
    }

    /// Partial (Type III) F-test of one term: `SS = b²/[(XᵀX)⁻¹]ᵢᵢ`, `F = SS/MSE` on (1, df_res).
    pub fn term_test(&self, index: usize) -> (f64, f64, f64) {
        let ss = self.coefficients[index].powi(2) / self.xtx_inv[index][index];
        let f = ss / self.mse;
        (ss, f, f_sf(f, 1.0, self.df_residual as f64))
    }

    /// Backward elimination: repeatedly drop the term with the largest p-value above `alpha_out`
    /// among those no remaining term depends on (hierarchy: `X1` stays while `X1X2` or `X1^2`
    /// stays; the intercept always stays), refitting after each removal.
    pub fn reduce(&self, alpha_out: f64) -> Result<(Fit, Vec<Removed>), DoeError> {
        if !(alpha_out > 0.0 && alpha_out < 1.0) {
            return Err(invalid(
                "alpha_out",
                format!("must lie in (0, 1), got {alpha_out}"),
            ));
        }
        let mut fit = self.clone();
        let mut removed = Vec::new();
        loop {
            let candidate = fit
                .terms
                .iter()
                .enumerate()
                .filter(|(_, t)| **t != Term::Intercept)
                .filter(|(_, t)| !fit.terms.iter().any(|o| t.is_parent_of(o)))
                .map(|(i, t)| (i, *t, fit.term_test(i).2))
                .filter(|(_, _, p)| *p > alpha_out)
                .max_by(|a, b| a.2.total_cmp(&b.2));
            let Some((_, term, p)) = candidate else { break };
            let terms: Vec<Term> = fit.terms.iter().copied().filter(|t| *t != term).collect();
            fit = fit_coded_weighted(
                &fit.response,
                fit.factors.clone(),
                fit.coded_runs.clone(),
                fit.observed.clone(),
                &terms,
                fit.variance.clone(),
            )?;
            removed.push(Removed {
                term: term.to_string(),
                p,
            });
        }
        Ok((fit, removed))
    }

    /// The coded equation as text, e.g. `Y = 45.288 + 2.3812·X1 − …`.
    pub fn equation(&self) -> String {
        let mut s = format!(
            "{} = {}",
            self.response,
            fmt_coef(self.coefficient(Term::Intercept))
        );
        for (t, b) in self
            .terms
            .iter()
            .zip(&self.coefficients)
            .filter(|(t, _)| **t != Term::Intercept)
        {
            let sign = if *b < 0.0 { "-" } else { "+" };
            s.push_str(&format!(" {sign} {}·{t}", fmt_coef(b.abs())));
        }
        s
    }
}

fn fmt_coef(v: f64) -> String {
    crate::plot::format_value(v)
}

/// Expand `Πᵢ ((Xᵢ − cᵢ)/hᵢ)^{eᵢ}` into monomials of the actual `Xᵢ` (exponents → coefficient).
fn expand_coded_monomial(expo: &[u8], factors: &[Factor]) -> Vec<(Vec<u8>, f64)> {
    let k = factors.len();
    let mut poly: Vec<(Vec<u8>, f64)> = vec![(vec![0; k], 1.0)];
    for (i, &e) in expo.iter().enumerate() {
        let (c, h) = (factors[i].centre, factors[i].half_range);
        // ((X − c)/h)^e = Σ_a C(e, a) X^a (−c)^{e−a} / h^e
        let binom = |e: u8, a: u8| -> f64 { if a == 0 || a == e { 1.0 } else { e as f64 } };
        let mut next = Vec::new();
        for (mono, coef) in &poly {
            for a in 0..=e {
                let mut m = mono.clone();
                m[i] += a;
                let term = binom(e, a) * (-c).powi((e - a) as i32) / h.powi(e as i32);
                next.push((m, coef * term));
            }
        }
        poly = next;
    }
    poly
}
