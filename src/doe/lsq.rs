//! Ordinary least squares by Householder QR (nalgebra), with an explicit rank check that names
//! the aliased columns.
//!
//! Invariants on success: the model matrix has full column rank and more rows than columns, so
//! `(XᵀX)⁻¹ = R⁻¹R⁻ᵀ` exists, the residual has ≥ 1 degree of freedom and leverages lie in (0, 1].

use nalgebra::{DMatrix, DVector};

use super::error::DoeError;

/// A least-squares solution and the quantities the statistics need.
#[derive(Debug, Clone)]
pub struct Ols {
    pub coefficients: DVector<f64>,
    /// `(XᵀX)⁻¹`, the unscaled covariance of the coefficients.
    pub xtx_inv: DMatrix<f64>,
    /// Diagonal of the hat matrix `H = X(XᵀX)⁻¹Xᵀ`.
    pub leverage: Vec<f64>,
    pub sse: f64,
}

/// Relative size below which a column counts as a linear combination of the earlier ones.
const ALIAS_TOL: f64 = 1e-9;

/// Names of columns that are (numerically) linear combinations of earlier columns, found by
/// modified Gram–Schmidt in column order.
pub fn aliased_columns(x: &DMatrix<f64>, names: &[String]) -> Vec<String> {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let mut aliased = Vec::new();
    for (j, col) in x.column_iter().enumerate() {
        let mut v: DVector<f64> = col.into_owned();
        let norm0 = v.norm();
        for q in &basis {
            let c = q.dot(&v);
            v -= q * c;
        }
        let norm = v.norm();
        if norm0 == 0.0 || norm <= ALIAS_TOL * norm0.max(1.0) {
            aliased.push(
                names
                    .get(j)
                    .cloned()
                    .unwrap_or_else(|| format!("column {j}")),
            );
        } else {
            basis.push(v / norm);
        }
    }
    aliased
}

/// Solve `min ‖y − Xb‖²`.
pub fn least_squares(
    x: &DMatrix<f64>,
    y: &DVector<f64>,
    names: &[String],
) -> Result<Ols, DoeError> {
    let (n, p) = x.shape();
    let aliased = aliased_columns(x, names);
    if !aliased.is_empty() {
        return Err(DoeError::Aliased { aliased, n, p });
    }
    if n <= p {
        return Err(DoeError::TooFewRuns { n, p });
    }
    let qr = x.clone().qr();
    let q = qr.q();
    let r = qr.r();
    let identity = DMatrix::<f64>::identity(p, p);
    let r_inv = r
        .solve_upper_triangular(&identity)
        .ok_or(DoeError::Aliased {
            aliased: names.to_vec(),
            n,
            p,
        })?;
    let coefficients = &r_inv * (q.transpose() * y);
    let xtx_inv = &r_inv * r_inv.transpose();
    let fitted = x * &coefficients;
    let residuals = y - &fitted;
    let leverage = (0..n).map(|i| q.row(i).norm_squared()).collect();
    let sse = residuals.norm_squared();
    Ok(Ols {
        coefficients,
        xtx_inv,
        leverage,
        sse,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_exact() {
        // y = 1 + 2x + e with e = (+0.1, −0.2, +0.1): b1 = 2, b0 = 1 (e orthogonal to 1 and x).
        let x = DMatrix::from_row_slice(3, 2, &[1.0, -1.0, 1.0, 0.0, 1.0, 1.0]);
        let y = DVector::from_vec(vec![-1.0 + 0.1, 1.0 - 0.2, 3.0 + 0.1]);
        let names = vec!["intercept".to_string(), "X1".to_string()];
        let o = least_squares(&x, &y, &names).expect("full rank");
        assert!((o.coefficients[0] - 1.0).abs() < 1e-12);
        assert!((o.coefficients[1] - 2.0).abs() < 1e-12);
        assert!((o.sse - 0.06).abs() < 1e-12);
        // Leverage of a 3-point line: 1/3 + x²/2.
        assert!((o.leverage[0] - (1.0 / 3.0 + 0.5)).abs() < 1e-12);
        assert!((o.xtx_inv[(1, 1)] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn aliased_column_is_named() {
        let x = DMatrix::from_row_slice(3, 3, &[1.0, 1.0, 2.0, 1.0, 2.0, 3.0, 1.0, 3.0, 4.0]);
        let names: Vec<String> = ["intercept", "X1", "X2"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let y = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        match least_squares(&x, &y, &names) {
            Err(DoeError::Aliased { aliased, .. }) => assert_eq!(aliased, vec!["X2".to_string()]),
            other => panic!("expected aliasing, got {other:?}"),
        }
    }
}
