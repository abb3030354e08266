//! JKR cohesion, EDEM "Hertz–Mindlin with JKR" V1 (docs/physics.md §3.1): the force–overlap relation
//! through the contact radius `a`, its root solve, and the EDEM cut-off `δ_c`.
//!
//! Invariant: [`contact_radius_sqrt`] returns the largest positive root of
//! `x⁴ − c x − R*δ = 0` (x = √a, `c = 2R*√(πγ/E*)`), i.e. the stable branch, for every δ ≥ δ_min.

use std::f64::consts::PI;

/// `F_JKR = 4E*a³/(3R*) − 4√(πγE*) a^{3/2}` (N, positive = repulsive).
#[inline]
pub fn force(a: f64, gamma: f64, e_star: f64, r_star: f64) -> f64 {
    4.0 * e_star * a * a * a / (3.0 * r_star) - 4.0 * (PI * gamma * e_star).sqrt() * a * a.sqrt()
}

/// `δ(a) = a²/R* − √(4πγa/E*)`.
#[inline]
pub fn overlap(a: f64, gamma: f64, e_star: f64, r_star: f64) -> f64 {
    a * a / r_star - (4.0 * PI * gamma * a / e_star).sqrt()
}

/// EDEM cut-off contact radius `a_c = [9πγR*²/(2E*)·(3/4 − 1/√2)]^{1/3}`.
pub fn cutoff_radius(gamma: f64, e_star: f64, r_star: f64) -> f64 {
    (9.0 * PI * gamma * r_star * r_star / (2.0 * e_star) * (0.75 - std::f64::consts::FRAC_1_SQRT_2))
        .cbrt()
}

/// EDEM cut-off overlap `δ_c = δ(a_c)` (< 0): no JKR force for δ < δ_c.
pub fn cutoff_overlap(gamma: f64, e_star: f64, r_star: f64) -> f64 {
    overlap(cutoff_radius(gamma, e_star, r_star), gamma, e_star, r_star)
}

/// Pull-off overlap of the hysteretic form (LAMMPS `jkr`, docs/physics.md §3.2), the overlap of
/// maximum tension: `δ_po = −(3π²γ²R*/(16E*²))^{1/3}` (< 0), where
/// `a = (9πγR*²/(4E*))^{1/3}` and `F = −F_c`. A formed contact breaks below it.
pub fn pull_off_overlap(gamma: f64, e_star: f64, r_star: f64) -> f64 {
    -(3.0 * PI * PI * gamma * gamma * r_star / (16.0 * e_star * e_star)).cbrt()
}

/// √a of the stable branch at overlap `delta`, by Newton from `warm` (the previous step's root,
/// or 0). Started where f' > 0 (above `x_m = (c/4)^{1/3}`), f is increasing and convex, so
/// Newton converges monotonically after at most one overshoot (§3.1).
#[inline]
pub fn contact_radius_sqrt(delta: f64, gamma: f64, e_star: f64, r_star: f64, warm: f64) -> f64 {
    root(
        2.0 * r_star * (PI * gamma / e_star).sqrt(),
        r_star * delta,
        warm,
    )
}

/// Largest root of `x⁴ − c x − rd = 0` (`c = 2R*√(πγ/E*)`, `rd = R*δ`), warm-started.
#[inline]
pub(crate) fn root(c: f64, rd: f64, warm: f64) -> f64 {
    let cold = || (2.0 * c).cbrt().max((2.0 * rd.max(0.0)).sqrt().sqrt());
    let mut x = if warm > 0.0 && 4.0 * warm * warm * warm > c {
        warm
    } else {
        cold()
    };
    for _ in 0..60 {
        let x2 = x * x;
        let f = x2 * x2 - c * x - rd;
        let fp = 4.0 * x2 * x - c;
        if fp <= 0.0 {
            x = cold();
            continue;
        }
        let dx = f / fp;
        x -= dx;
        if dx.abs() <= 1e-12 * x {
            break;
        }
    }
    x
}

/// Characteristic points of §3.1 (closed form), for tests and diagnostics.
#[derive(Debug, Clone, Copy)]
pub struct JkrPoints {
    /// `F_c = 3πγR*` (peak attraction).
    pub pull_off_force_n: f64,
    /// Zero-load contact radius `a₀ = (9πγR*²/E*)^{1/3}` and overlap `δ₀ = a₀²/(3R*)`.
    pub a0_m: f64,
    pub delta0_m: f64,
    /// Overlap of maximum tension `−(3π²γ²R*/(16E*²))^{1/3}`.
    pub delta_peak_m: f64,
    /// End of solutions `δ_min = −3a_m²/R*`, `a_m = (πγR*²/(4E*))^{1/3}`.
    pub delta_min_m: f64,
    /// EDEM cut-off overlap.
    pub delta_cutoff_m: f64,
}

pub fn points(gamma: f64, e_star: f64, r_star: f64) -> JkrPoints {
    let a0 = (9.0 * PI * gamma * r_star * r_star / e_star).cbrt();
    let a_m = (PI * gamma * r_star * r_star / (4.0 * e_star)).cbrt();
    JkrPoints {
        pull_off_force_n: 3.0 * PI * gamma * r_star,
        a0_m: a0,
        delta0_m: a0 * a0 / (3.0 * r_star),
        delta_peak_m: -(3.0 * PI * PI * gamma * gamma * r_star / (16.0 * e_star * e_star)).cbrt(),
        delta_min_m: -3.0 * a_m * a_m / r_star,
        delta_cutoff_m: cutoff_overlap(gamma, e_star, r_star),
    }
}
