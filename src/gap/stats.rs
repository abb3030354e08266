//! Distribution tails and small least-squares helpers used by the tests of the analysis.

use nalgebra::{DMatrix, DVector};
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// P(χ²_df > x).
pub fn chi2_sf(x: f64, df: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 1.0;
    }
    ChiSquared::new(df).map(|d| d.sf(x)).unwrap_or(f64::NAN)
}

/// P(F(d1, d2) > x).
pub fn f_sf(x: f64, d1: f64, d2: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 1.0;
    }
    FisherSnedecor::new(d1, d2)
        .map(|d| d.sf(x))
        .unwrap_or(f64::NAN)
}

/// Two-sided P(|T_df| > |t|); the normal limit for `df = ∞`.
pub fn t_two_sided(t: f64, df: f64) -> f64 {
    let t = t.abs();
    if df.is_infinite() {
        return 2.0 * Normal::new(0.0, 1.0).map(|d| d.sf(t)).unwrap_or(f64::NAN);
    }
    2.0 * StudentsT::new(0.0, 1.0, df)
        .map(|d| d.sf(t))
        .unwrap_or(f64::NAN)
}

/// Upper α quantile of χ²_df.
pub fn chi2_quantile(p: f64, df: f64) -> f64 {
    ChiSquared::new(df)
        .map(|d| d.inverse_cdf(p))
        .unwrap_or(f64::NAN)
}

/// The quantile `p` of one degree of freedom's χ² rise: χ²₁ with declared noise, F(1, ν) when the
/// noise was estimated from ν pure-error degrees of freedom (the profile analogue of Student's t:
/// with three replicates per condition the noise itself is uncertain).
pub fn one_df_quantile(p: f64, noise_df: Option<usize>) -> f64 {
    match noise_df {
        Some(nu) if nu > 0 => FisherSnedecor::new(1.0, nu as f64)
            .map(|d| d.inverse_cdf(p))
            .unwrap_or(f64::NAN),
        _ => chi2_quantile(p, 1.0),
    }
}

/// Lack-of-fit p-value of `q = Σ z²` over `n` standardised residuals: χ²_n when the noise is
/// known, `(q/n) ~ F(n, ν)` when it was estimated from ν pure-error degrees of freedom.
pub fn lack_of_fit_p(q: f64, n: usize, noise_df: Option<usize>) -> f64 {
    match noise_df {
        Some(nu) if nu > 0 => f_sf(q / n as f64, n as f64, nu as f64),
        _ => chi2_sf(q, n as f64),
    }
}

/// p-value of adding one parameter that lowers the weighted SSE by `delta` (χ²₁ or F(1, ν)).
pub fn nested_p(delta: f64, noise_df: Option<usize>) -> f64 {
    match noise_df {
        Some(nu) if nu > 0 => f_sf(delta, 1.0, nu as f64),
        _ => chi2_sf(delta, 1.0),
    }
}

/// Straight-line fit `z = a + b x` of unit-variance residuals: slope, its p-value (normal,
/// because z is standardised) and the fit's weighted SS reduction. `None` with < 3 distinct x.
pub fn slope_test(x: &[f64], z: &[f64]) -> Option<(f64, f64)> {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let distinct = {
        let mut v: Vec<f64> = x.to_vec();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    if distinct < 2 || sxx <= 0.0 {
        return None;
    }
    let sxz: f64 = x.iter().zip(z).map(|(a, b)| (a - mx) * b).sum();
    let b = sxz / sxx;
    let se = (1.0 / sxx).sqrt();
    Some((b, t_two_sided(b / se, f64::INFINITY)))
}

/// One-way test that group means of unit-variance residuals differ: Σ n_g z̄_g² − n z̄² ~ χ²_{G−1}.
pub fn group_test(groups: &[Vec<f64>]) -> Option<f64> {
    let g: Vec<&Vec<f64>> = groups.iter().filter(|v| !v.is_empty()).collect();
    if g.len() < 2 {
        return None;
    }
    let n: f64 = g.iter().map(|v| v.len() as f64).sum();
    let grand: f64 = g.iter().flat_map(|v| v.iter()).sum::<f64>() / n;
    let between: f64 = g
        .iter()
        .map(|v| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.len() as f64 * (m - grand).powi(2)
        })
        .sum();
    Some(chi2_sf(between, (g.len() - 1) as f64))
}

/// Two-way analysis of variance without replication on `rows[m][s]` (rows = conditions, columns
/// = simulation seeds), each row standardised first so conditions of different scatter weigh
/// alike: the seed (column) and residual mean squares, on (S − 1) and (S − 1)(M − 1) degrees of
/// freedom. `None` with fewer than 2 rows, 3 seeds or any row without scatter.
struct SeedAnova {
    rows: usize,
    ms_seed: f64,
    ms_resid: f64,
    d1: f64,
    d2: f64,
    /// The residual vanishes: every condition moves with the seed exactly.
    exact: bool,
}

fn seed_anova(rows: &[Vec<f64>]) -> Option<SeedAnova> {
    let m = rows.len();
    let s = rows.first()?.len();
    if m < 2 || s < 3 || rows.iter().any(|r| r.len() != s) {
        return None;
    }
    let mut u = Vec::with_capacity(m);
    for r in rows {
        let mean = r.iter().sum::<f64>() / s as f64;
        let sd = (r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (s - 1) as f64).sqrt();
        if !(sd.is_finite() && sd > 0.0) {
            return None;
        }
        u.push(r.iter().map(|v| (v - mean) / sd).collect::<Vec<f64>>());
    }
    let col: Vec<f64> = (0..s)
        .map(|j| u.iter().map(|r| r[j]).sum::<f64>() / m as f64)
        .collect();
    let ss_seed = m as f64 * col.iter().map(|c| c * c).sum::<f64>();
    let ss_total: f64 = u.iter().flatten().map(|v| v * v).sum();
    let ss_resid = ss_total - ss_seed;
    let (d1, d2) = ((s - 1) as f64, ((s - 1) * (m - 1)) as f64);
    Some(SeedAnova {
        rows: m,
        ms_seed: ss_seed / d1,
        ms_resid: ss_resid.max(0.0) / d2,
        d1,
        d2,
        exact: ss_resid <= 1e-12 * ss_total,
    })
}

/// p-value of the seed effect of [`seed_anova`], F = MS_seed / MS_residual. A small p says a seed
/// pushes every condition the same way (shared seed noise).
pub fn seed_effect_p(rows: &[Vec<f64>]) -> Option<f64> {
    let a = seed_anova(rows)?;
    if a.exact {
        return Some(0.0);
    }
    Some(f_sf(a.ms_seed / a.ms_resid, a.d1, a.d2))
}

/// Correlation between two conditions' seed noise in the random-effects model of
/// [`seed_anova`] (a shared draw per seed plus one per condition and seed): the intraclass
/// correlation ICC(1) = (MS_seed − MS_res) / (MS_seed + (M − 1) MS_res), clamped to [0, 1];
/// 1 when the residual vanishes (identical conditions on the same seeds).
pub fn seed_intraclass(rows: &[Vec<f64>]) -> Option<f64> {
    let a = seed_anova(rows)?;
    if a.exact {
        return Some(1.0);
    }
    let icc = (a.ms_seed - a.ms_resid) / (a.ms_seed + (a.rows - 1) as f64 * a.ms_resid);
    Some(icc.clamp(0.0, 1.0))
}

/// Σ-weighted sum of squares `zᵀ R⁻¹ z` of standardised residuals whose correlation matrix is
/// `R = I − diag(w²) + w wᵀ`: independent unit-variance parts plus one shared draw that enters
/// residual i with weight `w_i` (the seed noise of predictions on common seeds, shared by every
/// condition). Sherman–Morrison on the rank-one part. With all `w = 0` it is `Σ z²`; with one
/// common residual r over n conditions it is the χ²₁ of their mean (tested below).
pub fn chi2_shared(z: &[f64], w: &[f64]) -> f64 {
    let (mut q, mut zw, mut ww) = (0.0, 0.0, 0.0);
    for (zi, wi) in z.iter().zip(w.iter().chain(std::iter::repeat(&0.0))) {
        let a = (1.0 - wi * wi).max(1e-12);
        q += zi * zi / a;
        zw += zi * wi / a;
        ww += wi * wi / a;
    }
    q - zw * zw / (1.0 + ww)
}

/// Residual of `r` after least-squares projection onto the columns of `j` (pseudo-inverse, so
/// unidentifiable combinations are harmless).
pub fn project_out(j: &DMatrix<f64>, r: &DVector<f64>) -> DVector<f64> {
    if j.ncols() == 0 {
        return r.clone();
    }
    // Unit columns: the column space is the same, and a parameter measured in Pa next to one of
    // order 1 is not lost below the SVD tolerance.
    let mut j = j.clone();
    for mut c in j.column_iter_mut() {
        let n = c.norm();
        if n > 0.0 {
            c /= n;
        }
    }
    match j
        .clone()
        .svd(true, true)
        .solve(r, 1e-10 * j.norm().max(1e-300))
    {
        Ok(beta) => r - j * beta,
        Err(_) => r.clone(),
    }
}

/// Pseudo-inverse of a symmetric positive semi-definite matrix after scaling it to unit
/// diagonal, `D⁻¹ pinv(D⁻¹ A D⁻¹) D⁻¹` with `D = √diag(A)`: invariant to the units of the
/// variables (a bond stiffness in N/m³ next to a plastic strain of order 0.1 differ by 10⁹ in
/// scale, and without the scaling the stiffness direction falls below the eigenvalue cut).
pub fn pinv_sym_scaled(a: &DMatrix<f64>, rel: f64) -> DMatrix<f64> {
    let n = a.nrows();
    let d: Vec<f64> = (0..n)
        .map(|k| {
            if a[(k, k)] > 0.0 {
                a[(k, k)].sqrt()
            } else {
                1.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(n, n, |i, k| a[(i, k)] / (d[i] * d[k]));
    let p = pinv_sym(&scaled, rel);
    DMatrix::from_fn(n, n, |i, k| p[(i, k)] / (d[i] * d[k]))
}

/// Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues below
/// `rel · λ_max` dropped).
pub fn pinv_sym(a: &DMatrix<f64>, rel: f64) -> DMatrix<f64> {
    let n = a.nrows();
    if n == 0 {
        return a.clone();
    }
    let eig = a.clone().symmetric_eigen();
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut out = DMatrix::zeros(n, n);
    for k in 0..n {
        let l = eig.eigenvalues[k];
        if l > rel * lmax && l > 0.0 {
            let v = eig.eigenvectors.column(k);
            out += (v * v.transpose()) / l;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_pseudo_inverse_keeps_badly_scaled_variables() {
        // Columns of scale 1e-8 and 1e2 (stiffness in Pa next to a strain): the unscaled cut
        // drops the first direction, the scaled one inverts exactly.
        let g = DMatrix::from_row_slice(3, 2, &[1e-8, 1e2, 2e-8, -1e2, 0.5e-8, 3e2]);
        let a = g.transpose() * &g;
        let p = pinv_sym_scaled(&a, 1e-12);
        let id = &p * &a;
        // P·A − I in the variables' own scales (d_i = √a_ii): the raw (0, 1) entry carries the
        // unit ratio d_1/d_0 ≈ 1e10, so only the scaled error is a dimensionless round-off.
        let (d0, d1) = (a[(0, 0)].sqrt(), a[(1, 1)].sqrt());
        let off = [id[(0, 1)] * d0 / d1, id[(1, 0)] * d1 / d0];
        assert!(
            (id[(0, 0)] - 1.0).abs() < 1e-9 && (id[(1, 1)] - 1.0).abs() < 1e-9,
            "{id}"
        );
        assert!(
            off.iter().all(|e| e.abs() < 1e-9),
            "scaled off-diagonal {off:?} of {id}"
        );
        assert!(
            pinv_sym(&a, 1e-12)[(0, 0)].abs() < 1e-6 * p[(0, 0)],
            "the unscaled cut drops the small direction"
        );
    }

    #[test]
    fn tails_match_tables() {
        // χ²₁ upper 5 % point 3.841459; χ²₁₀ upper 5 % point 18.307038.
        assert!((chi2_sf(3.841459, 1.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(18.307038, 10.0) - 0.05).abs() < 1e-6);
        // F(1, 10) upper 5 % point 4.964603.
        assert!((f_sf(4.964603, 1.0, 10.0) - 0.05).abs() < 1e-6);
        assert!((t_two_sided(1.959964, f64::INFINITY) - 0.05).abs() < 1e-6);
    }

    /// Hand-computed two-way table: rows (1, 2, 3, 4) and (1, 3, 2, 4), each with sd √(5/3).
    /// Standardised, the seed means are (−1.5, 0, 0, 1.5)·√(3/5) (in units of the rows' sd),
    /// SS_seed = 2 · 4.5 · 3/5 = 5.4 of SS_total = 6, so F = (5.4/3)/(0.6/3) = 9 on (3, 3).
    #[test]
    fn seed_effect_matches_a_hand_computed_table() {
        let p = seed_effect_p(&[vec![1.0, 2.0, 3.0, 4.0], vec![1.0, 3.0, 2.0, 4.0]]).unwrap();
        assert!((p - f_sf(9.0, 3.0, 3.0)).abs() < 1e-12, "{p}");
        let opposite = seed_effect_p(&[vec![1.0, 2.0, 3.0], vec![3.0, 2.0, 1.0]]).unwrap();
        assert!((opposite - 1.0).abs() < 1e-12, "{opposite}");
        assert_eq!(
            seed_effect_p(&[vec![1.0, 2.0, 3.0], vec![2.0, 4.0, 6.0]]),
            Some(0.0)
        );
        assert_eq!(seed_effect_p(&[vec![1.0, 2.0, 3.0]]), None);
        assert_eq!(
            seed_effect_p(&[vec![1.0, 1.0, 1.0], vec![1.0, 2.0, 3.0]]),
            None
        );
    }

    /// The same table: MS_seed = 1.8, MS_res = 0.2, M = 2, so ICC = 1.6 / 2.0 = 0.8; identical
    /// rows give 1, opposite rows 0 (clamped from a negative estimate).
    #[test]
    fn seed_intraclass_matches_the_hand_computed_table() {
        let icc = seed_intraclass(&[vec![1.0, 2.0, 3.0, 4.0], vec![1.0, 3.0, 2.0, 4.0]]).unwrap();
        assert!((icc - 0.8).abs() < 1e-12, "{icc}");
        assert_eq!(
            seed_intraclass(&[vec![1.0, 2.0, 3.0], vec![2.0, 4.0, 6.0]]),
            Some(1.0)
        );
        assert_eq!(
            seed_intraclass(&[vec![1.0, 2.0, 3.0], vec![3.0, 2.0, 1.0]]),
            Some(0.0)
        );
    }

    /// n conditions that all carry one common residual r, of measurement variance m each and a
    /// shared prediction variance c²: the statistic is the χ²₁ of their mean, r² / (m/n + c²),
    /// where `Σ z²` would count the shared draw n times.
    #[test]
    fn chi2_with_a_shared_draw_is_the_chi2_of_the_common_mean() {
        let (n, r, m, c2) = (8usize, 3.2f64, 0.28f64, 1.05f64);
        let sd = (m + c2).sqrt();
        let z = vec![r / sd; n];
        let w = vec![c2.sqrt() / sd; n];
        let q = chi2_shared(&z, &w);
        assert!((q - r * r / (m / n as f64 + c2)).abs() < 1e-9, "{q}");
        assert!((chi2_shared(&z, &[0.0; 8]) - n as f64 * r * r / (m + c2)).abs() < 1e-9);
    }

    /// A negative control the old `Σ z²` failed: 8 conditions on common seeds whose prediction
    /// error is one shared draw (the tiny heap's 8 moisture conditions at one surface energy,
    /// docs/gap.md). Over 4 000 such data sets the shared-draw statistic rejects at its nominal
    /// 5 % (binomial sd 0.34 %); `Σ z²` rejects 14 % of them (576 of 4 000).
    #[test]
    fn the_shared_draw_statistic_holds_its_false_alarm_rate() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
        // Box–Muller.
        let mut normal = move || {
            let (u, v): (f64, f64) = (rng.r#gen::<f64>().max(1e-300), rng.r#gen());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let (n, m, c2) = (8usize, 0.28f64, 1.05f64);
        let sd = (m + c2).sqrt();
        let w = vec![c2.sqrt() / sd; n];
        let draws = 4000;
        let (mut shared, mut naive) = (0usize, 0usize);
        for _ in 0..draws {
            let b = normal();
            let z: Vec<f64> = (0..n)
                .map(|_| {
                    let e = normal();
                    (c2.sqrt() * b + m.sqrt() * e) / sd
                })
                .collect();
            shared += usize::from(chi2_sf(chi2_shared(&z, &w), n as f64) < 0.05);
            naive += usize::from(chi2_sf(z.iter().map(|v| v * v).sum(), n as f64) < 0.05);
        }
        let rate = shared as f64 / draws as f64;
        assert!(
            (0.04..0.06).contains(&rate),
            "shared-draw false alarms {rate}"
        );
        assert!(
            naive as f64 / draws as f64 > 0.1,
            "Σ z² false alarms {naive}"
        );
    }

    #[test]
    fn projection_removes_the_span() {
        let j = DMatrix::from_row_slice(3, 1, &[1.0, 1.0, 1.0]);
        let r = DVector::from_vec(vec![1.0, 2.0, 6.0]);
        let p = project_out(&j, &r);
        assert!((p.sum()).abs() < 1e-12);
        assert!((p[2] - 3.0).abs() < 1e-12);
    }
}
