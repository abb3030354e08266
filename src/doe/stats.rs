//! Distribution helpers (statrs): F-test p-values and Student-t quantiles.

use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

/// Upper-tail probability `P(F > f)` of an F(df1, df2) variable; NaN if undefined.
pub fn f_sf(f: f64, df1: f64, df2: f64) -> f64 {
    if !(f.is_finite() && df1 > 0.0 && df2 > 0.0) {
        return if f == f64::INFINITY { 0.0 } else { f64::NAN };
    }
    FisherSnedecor::new(df1, df2)
        .map(|d| d.sf(f.max(0.0)))
        .unwrap_or(f64::NAN)
}

/// Two-sided Student-t critical value `t(1 − (1 − confidence)/2, df)`.
pub fn t_crit(confidence: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df)
        .map(|d| d.inverse_cdf(0.5 + confidence / 2.0))
        .unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn against_tables() {
        // F(1, 7) = 5.591 is the 5 % point; t(0.975, 7) = 2.364624.
        assert!((f_sf(5.591447851, 1.0, 7.0) - 0.05).abs() < 1e-6);
        assert!((t_crit(0.95, 7.0) - 2.364624252).abs() < 1e-6);
    }
}
