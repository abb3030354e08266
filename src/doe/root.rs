//! Where does a noisy, monotone response meet its target? The sequential stage of a calibration
//! campaign (docs/doe.md, "Sequential stage") asks this along one factor after the one-shot
//! design, because a quadratic over the Box–Behnken box cannot resolve a response that climbs
//! most of its range over a fraction of the box: the angle of repose rises 13° from γ = 0 to
//! 0.6 J/m² and the Korla targets lie inside that first step (docs/repose.md).
//!
//! The search is a stochastic regula falsi on replicated probes, read through a monotone fit:
//!
//! - **Noise.** Each probe is `n` seeds at one setting `t`. The seed variance is pooled over the
//!   probes' within-probe scatter, shrunk towards a prior `prior_sd` with 2 degrees of freedom
//!   (`s² = (SS + 2 s₀²)/(dof + 2)`) so that the first probes, with few replicates, neither trust
//!   a lucky small scatter nor stall without one.
//! - **Monotone fit.** The probe means are smoothed by weighted isotonic regression (pool
//!   adjacent violators, weights nᵢ) in the response's direction. On a noisy plateau raw means
//!   run backwards; the fit pools them, so the search sees one flat stretch instead of a
//!   zig-zag it cannot bracket.
//! - **Bracket.** The largest setting whose fitted value is below the target and the smallest
//!   above it (a setting where no heap formed on any pour counts as above every target: a
//!   standing column is steeper than any cone). The fit is monotone, so whenever both sides
//!   have probes there is a bracket. Inside it the next setting is the fit's interpolated root,
//!   at least 10 % of the bracket's width from either end, so the bracket shrinks even when the
//!   response is poorly known; and when one end has gathered two more probes within a bracket
//!   width of it than the other (interpolation on a bent response keeps landing on one side,
//!   regula falsi's known stall), the bracket is bisected instead (the Illinois idea).
//! - **Beyond the probes.** Without a bracket the search steps from the probe furthest towards
//!   the target: by the local line's root when its slope is significant, else by the prior slope
//!   of the one-shot fit but at least half of `max_step` (a flat stretch is crossed in a few
//!   rounds, not in steps of the noise), never more than `max_step` (a trust region).
//! - **Local line.** The probes around that setting (two on each side) are fitted by weighted
//!   least squares, weights `nᵢ/s²`. When its slope has the expected sign and is significant
//!   (|b| > 2 se(b)) its root refines the setting, inside the bracket. It is trusted for
//!   verification only through at least three settings and without significant lack of fit
//!   (χ² of the means about it, p ≥ 0.05): two points cannot show that a climb bends.
//! - **Ready.** The search asks for verification when a line puts the target within the
//!   tolerance at the next setting with `confidence`: its confidence half-width there at most the
//!   tolerance and its value within half the tolerance of the target. Either the local line,
//!   inside a bracket whose ends' fitted values are at most four tolerances apart (a line across
//!   the foot and the top of a climb is a line through a bend); or the line through the probes
//!   the monotone fit puts inside the tolerance band, when the next setting lies among them (a
//!   stretch flat within noise, or a bracket narrower than the noise can split), whose interval
//!   carries its slope's uncertainty. Verification ([`verify`]) is then a fresh set of seeds at that
//!   setting, judged on its own; a failed one joins the probes.

use serde::{Deserialize, Serialize};

use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::error::{DoeError, invalid};
use super::stats::t_crit;

/// One setting of the searched factor and the finite responses of its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    pub t: f64,
    pub ys: Vec<f64>,
}

/// The question and what is known before any probe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Search {
    pub target: f64,
    /// Half width of the band around the target that counts as meeting it.
    pub tolerance: f64,
    /// The range the factor may take.
    pub bounds: [f64; 2],
    /// d(response)/d(factor) of the one-shot fit at its optimum; its sign is the response's
    /// direction along the factor.
    pub prior_slope: f64,
    /// The largest move from the most target-like probe while the root is not bracketed.
    pub max_step: f64,
    /// Seed standard deviation assumed before replicates measure it.
    pub prior_sd: f64,
    /// Settings where no heap formed on any pour (read as above every target).
    #[serde(default)]
    pub infeasible: Vec<f64>,
    pub confidence: f64,
}

/// A probe setting summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProbeSummary {
    pub t: f64,
    pub n: usize,
    pub mean: f64,
    /// Standard error of the mean with the pooled seed sd.
    pub se: f64,
}

/// Where the slope of the local line came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlopeSource {
    /// The weighted line through the nearby probes.
    Probes,
    /// The one-shot fit's slope at its optimum (too few probes, or their slope not significant).
    Prior,
}

/// The next step of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// The next setting to probe, or to verify when `ready`.
    pub next: f64,
    /// Every probe setting, in order of `t`.
    pub probes: Vec<ProbeSummary>,
    /// Pooled seed standard deviation and its degrees of freedom (replicates only).
    pub seed_sd: f64,
    pub seed_sd_dof: usize,
    pub slope: f64,
    pub slope_source: SlopeSource,
    /// Settings below and above the root, when probes on both sides exist in order.
    pub bracket: Option<[f64; 2]>,
    /// Confidence half-width of the local line's value at `next`, or without a significant line
    /// of the mean of a probe at `next`; `None` when neither exists.
    pub half_width_at_next: Option<f64>,
    /// Verify at `next`.
    pub ready: bool,
    /// `next` sits on a bound with the nearest probe there still short of the target beyond
    /// noise: the target is out of the factor's reach.
    pub unreachable: bool,
}

/// The next setting of the search, from every probe so far (pure).
pub fn propose(search: &Search, probes: &[Probe]) -> Result<Proposal, DoeError> {
    check(search)?;
    let mut points: Vec<(f64, Vec<f64>)> = Vec::new();
    for p in probes {
        if !p.t.is_finite() || p.ys.iter().any(|y| !y.is_finite()) {
            return Err(invalid("probes", "settings and responses must be finite"));
        }
        if p.ys.is_empty() {
            continue;
        }
        // Settings closer than a billionth of the range are one (bounds found by bisection
        // differ in their last bits).
        let same = 1e-9 * (search.bounds[1] - search.bounds[0]);
        match points.iter_mut().find(|(t, _)| (*t - p.t).abs() <= same) {
            Some((_, ys)) => ys.extend(&p.ys),
            None => points.push((p.t, p.ys.clone())),
        }
    }
    if points.is_empty() {
        return Err(invalid(
            "probes",
            "at least one probe with a response is needed",
        ));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (sd, dof) = pooled_sd(&points, search.prior_sd);
    let summaries: Vec<ProbeSummary> = points
        .iter()
        .map(|(t, ys)| ProbeSummary {
            t: *t,
            n: ys.len(),
            mean: mean(ys),
            se: sd / (ys.len() as f64).sqrt(),
        })
        .collect();
    let dir = if search.prior_slope < 0.0 { -1.0 } else { 1.0 };
    let monotone = isotonic(&summaries, dir);
    let bracket = bracket(search, &summaries, &monotone, dir);
    let [blo, bhi] = search.bounds;
    // The root of the monotone fit: interpolated inside a bracket, else a step beyond the probe
    // furthest towards the target.
    // The fitted values at the bracket's ends (`None` at an infeasible end, which has no probe).
    let fitted_at = |t: f64| summaries.iter().position(|q| q.t == t).map(|i| monotone[i]);
    let ends = bracket.map(|[lo, hi]| (fitted_at(lo), fitted_at(hi)));
    let mut bisected = false;
    let first = match bracket {
        Some([lo, hi]) => {
            let root = match ends {
                Some((Some(yl), Some(yh))) if (yh - yl) * dir > 0.0 => {
                    lo + (search.target - yl) / (yh - yl) * (hi - lo)
                }
                _ => 0.5 * (lo + hi),
            };
            let w = hi - lo;
            // The Illinois safeguard: when one end has gathered at least two more probes within
            // a bracket width of it than the other, the other end is stale (interpolation on a
            // bent response keeps landing on one side) and the bracket is bisected.
            let count = |a: f64, b: f64| summaries.iter().filter(|q| q.t >= a && q.t <= b).count();
            let (near_side, far_side) = (count(lo - w, lo), count(hi, hi + w));
            if near_side.abs_diff(far_side) >= 2 {
                bisected = true;
                0.5 * (lo + hi)
            } else {
                root.clamp(lo + 0.1 * w, hi - 0.1 * w)
            }
        }
        None => {
            let below = monotone.iter().all(|m| (m - search.target) * dir < 0.0);
            let edge = if below { summaries.len() - 1 } else { 0 };
            let e = &summaries[edge];
            let local = nearest(&summaries, e.t, 3);
            let step = match weighted_line(&local, e.t, sd) {
                Some(l) if l.rises_significantly(dir) => (search.target - l.intercept) / l.slope,
                // No slope of its own: the prior's step, but at least half the trust region
                // (a flat stretch would otherwise be crossed in steps of the noise).
                Some(_) => {
                    let s = (search.target - monotone[edge]) / search.prior_slope;
                    s.signum() * s.abs().max(0.5 * search.max_step)
                }
                None => (search.target - monotone[edge]) / search.prior_slope,
            };
            e.t + step.clamp(-search.max_step, search.max_step)
        }
    }
    .clamp(blo, bhi);
    // Refine with the weighted line through the probes around that setting (two on each side),
    // when its slope is significant and its root stays in the bracket (not after a bisection).
    let local = around(&summaries, first);
    let line = weighted_line(&local, first, sd).filter(|l| l.rises_significantly(dir));
    let mut next = first;
    if let Some(l) = line.filter(|_| !bisected) {
        let root = first + (search.target - l.intercept) / l.slope;
        next = match bracket {
            Some([lo, hi]) => {
                let w = hi - lo;
                root.clamp(lo + 0.1 * w, hi - 0.1 * w)
            }
            None => root.clamp(first - search.max_step, first + search.max_step),
        }
        .clamp(blo, bhi);
    }
    let (slope, source) = match line {
        Some(l) => (l.slope, SlopeSource::Probes),
        None => (search.prior_slope, SlopeSource::Prior),
    };
    // Ready: a line puts the target within the tolerance at `next` with `confidence` (the
    // module header: the local line inside a short bracket, or the tolerance band's line).
    let close = |h: f64, predicted: f64| {
        h <= search.tolerance && (predicted - search.target).abs() <= 0.5 * search.tolerance
    };
    // Inside a bracket a line is trusted only across a short rise: its ends' fitted values at
    // most four tolerances apart (the foot and the top of a climb are a line through a bend).
    let short_bracket =
        matches!(ends, Some((Some(a), Some(b))) if (b - a).abs() <= 4.0 * search.tolerance);
    let by_line = line.filter(|_| short_bracket).map(|l| {
        // A straight line is trusted only where it is seen to be one: through at least three
        // settings without significant lack of fit.
        let h = l.half_width(next - first, search.confidence);
        let straight = l.lack_of_fit_p.is_some_and(|p| p >= 0.05);
        (
            h,
            straight && close(h, l.intercept + l.slope * (next - first)),
        )
    });
    // The probes the monotone fit puts inside the tolerance band (a stretch flat within noise,
    // or a bracket narrower than the noise can split) predict `next` by their own weighted
    // line, significant or not — its interval carries the slope's uncertainty — when `next`
    // lies among them.
    let by_band = {
        let band: Vec<ProbeSummary> = summaries
            .iter()
            .zip(&monotone)
            .filter(|(_, m)| (*m - search.target).abs() <= search.tolerance)
            .map(|(q, _)| q.clone())
            .collect();
        let margin = 0.05 * search.max_step;
        let inside = band
            .first()
            .zip(band.last())
            .is_some_and(|(a, b)| a.t - margin <= next && next <= b.t + margin);
        let n: usize = band.iter().map(|q| q.n).sum();
        match weighted_line(&band, next, sd) {
            _ if !inside => None,
            Some(l) => {
                let h = l.half_width(0.0, search.confidence);
                Some((h, close(h, l.intercept)))
            }
            None => {
                let pooled = band.iter().map(|q| q.n as f64 * q.mean).sum::<f64>() / n as f64;
                let h = t_crit(search.confidence, dof.max(1) as f64) * sd / (n as f64).sqrt();
                Some((h, close(h, pooled)))
            }
        }
    };
    let ready = by_line.is_some_and(|b| b.1) || by_band.is_some_and(|b| b.1);
    let half_width_at_next = [by_line, by_band]
        .into_iter()
        .flatten()
        .find(|b| b.1 == ready)
        .or(by_line)
        .or(by_band)
        .map(|b| b.0)
        .or_else(|| line.map(|l| l.half_width(next - first, search.confidence)));
    let on_bound = next <= blo || next >= bhi;
    let short = summaries
        .iter()
        .min_by(|a, b| (a.t - next).abs().total_cmp(&(b.t - next).abs()))
        .is_some_and(|p| {
            (p.t - next).abs() <= 1e-9 * (bhi - blo)
                && (p.mean - search.target).abs() > 3.0 * p.se + search.tolerance
        });
    Ok(Proposal {
        next,
        probes: summaries,
        seed_sd: sd,
        seed_sd_dof: dof,
        slope,
        slope_source: source,
        bracket,
        half_width_at_next,
        ready,
        unreachable: bracket.is_none() && on_bound && short,
    })
}

/// The weighted isotonic regression of the probe means on `t` (pool-adjacent-violators, weights
/// nᵢ), non-decreasing in `dir · y`: the response as the search assumes it, monotone, with the
/// seed noise pooled where it makes neighbouring means run backwards. One value per probe.
fn isotonic(p: &[ProbeSummary], dir: f64) -> Vec<f64> {
    // Blocks of (weighted sum of dir·y, weight, count of probes).
    let mut blocks: Vec<(f64, f64, usize)> = Vec::new();
    for q in p {
        blocks.push((dir * q.mean * q.n as f64, q.n as f64, 1));
        while blocks.len() >= 2 {
            let b = blocks[blocks.len() - 1];
            let a = blocks[blocks.len() - 2];
            if a.0 / a.1 <= b.0 / b.1 {
                break;
            }
            blocks.pop();
            blocks.pop();
            blocks.push((a.0 + b.0, a.1 + b.1, a.2 + b.2));
        }
    }
    blocks
        .into_iter()
        .flat_map(|(s, w, k)| std::iter::repeat_n(dir * s / w, k))
        .collect()
}

fn check(s: &Search) -> Result<(), DoeError> {
    if !s.target.is_finite() {
        return Err(invalid("target", "must be finite"));
    }
    if !(s.tolerance > 0.0 && s.tolerance.is_finite()) {
        return Err(invalid("tolerance", "must be positive"));
    }
    let [lo, hi] = s.bounds;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(invalid("bounds", "must be finite with low < high"));
    }
    if !(s.max_step > 0.0 && s.max_step.is_finite()) {
        return Err(invalid("max_step", "must be positive"));
    }
    if !(s.prior_sd > 0.0 && s.prior_sd.is_finite()) {
        return Err(invalid("prior_sd", "must be positive"));
    }
    if !s.prior_slope.is_finite() {
        return Err(invalid("prior_slope", "must be finite"));
    }
    if !(s.confidence > 0.5 && s.confidence < 1.0) {
        return Err(invalid("confidence", "must be in (0.5, 1)"));
    }
    Ok(())
}

fn mean(ys: &[f64]) -> f64 {
    ys.iter().sum::<f64>() / ys.len() as f64
}

/// Pooled within-probe sd, shrunk towards `prior` with 2 degrees of freedom; and the replicate
/// degrees of freedom.
fn pooled_sd(points: &[(f64, Vec<f64>)], prior: f64) -> (f64, usize) {
    let (mut ss, mut dof) = (0.0, 0usize);
    for (_, ys) in points {
        let m = mean(ys);
        ss += ys.iter().map(|y| (y - m).powi(2)).sum::<f64>();
        dof += ys.len() - 1;
    }
    (
        ((ss + 2.0 * prior * prior) / (dof as f64 + 2.0)).sqrt(),
        dof,
    )
}

/// The bracket of the root: the largest setting whose monotone-fit value lies on the near side
/// of the target (below it for a rising response) and the smallest on the far side. The fit is
/// monotone, so the two are in order whenever both sides have probes; raw means are not (noise
/// puts a near-side mean past a far-side one), which is why the bracket is read from the fit.
/// An infeasible setting reads as a response above every target.
fn bracket(search: &Search, p: &[ProbeSummary], fit: &[f64], dir: f64) -> Option<[f64; 2]> {
    let near = |y: f64| (y - search.target) * dir < 0.0;
    let (mut near_t, mut far_t): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    for (q, &m) in p.iter().zip(fit) {
        if near(m) {
            near_t.push(q.t);
        } else {
            far_t.push(q.t);
        }
    }
    if dir > 0.0 {
        far_t.extend(&search.infeasible);
    } else {
        near_t.extend(&search.infeasible);
    }
    let lo = near_t.into_iter().fold(f64::NEG_INFINITY, f64::max);
    let hi = far_t.into_iter().fold(f64::INFINITY, f64::min);
    (lo.is_finite() && hi.is_finite() && lo < hi).then_some([lo, hi])
}

/// The `k` probes nearest `t`.
fn nearest(p: &[ProbeSummary], t: f64, k: usize) -> Vec<ProbeSummary> {
    let mut by_distance: Vec<&ProbeSummary> = p.iter().collect();
    by_distance.sort_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()));
    by_distance.into_iter().take(k).cloned().collect()
}

/// Up to two probes on each side of `t` (a probe at `t` counts on the lower side): the
/// neighbourhood a local line through `t` is fitted to.
fn around(p: &[ProbeSummary], t: f64) -> Vec<ProbeSummary> {
    let below: Vec<&ProbeSummary> = p.iter().filter(|q| q.t <= t).collect();
    let above: Vec<&ProbeSummary> = p.iter().filter(|q| q.t > t).collect();
    below
        .iter()
        .rev()
        .take(2)
        .chain(above.iter().take(2))
        .map(|q| (*q).clone())
        .collect()
}

/// A weighted straight line `y = intercept + slope · (t − centre)`.
#[derive(Debug, Clone, Copy)]
struct Line {
    intercept: f64,
    slope: f64,
    se_slope: f64,
    /// Σ wᵢ (xᵢ − x̄)², Σ wᵢ, x̄, the sd and the residual degrees of freedom for intervals.
    sxx: f64,
    sw: f64,
    xbar: f64,
    sd: f64,
    dof: f64,
    /// p-value of the lack-of-fit χ² `Σ nᵢ(ȳᵢ − ŷᵢ)²/s²` on (settings − 2) degrees of freedom;
    /// `None` with two settings, where a line fits any two means.
    lack_of_fit_p: Option<f64>,
}

impl Line {
    /// The slope has the response's direction and is significant (|b| > 2 se(b)).
    fn rises_significantly(&self, dir: f64) -> bool {
        self.slope * dir > 0.0 && self.slope.abs() > 2.0 * self.se_slope
    }

    /// Confidence half-width of the line's value at `x` (offset from the centre).
    fn half_width(&self, x: f64, confidence: f64) -> f64 {
        let se = self.sd * (1.0 / self.sw + (x - self.xbar).powi(2) / self.sxx).sqrt();
        t_crit(confidence, self.dof.max(1.0)) * se
    }
}

/// Weighted least squares on probe means with weights nᵢ (variance s²/nᵢ); `None` with fewer
/// than two settings.
fn weighted_line(p: &[ProbeSummary], centre: f64, sd: f64) -> Option<Line> {
    if p.len() < 2 {
        return None;
    }
    let w: Vec<f64> = p.iter().map(|q| q.n as f64).collect();
    let x: Vec<f64> = p.iter().map(|q| q.t - centre).collect();
    let sw: f64 = w.iter().sum();
    let xbar = w.iter().zip(&x).map(|(w, x)| w * x).sum::<f64>() / sw;
    let ybar = w.iter().zip(p).map(|(w, q)| w * q.mean).sum::<f64>() / sw;
    let sxx: f64 = w.iter().zip(&x).map(|(w, x)| w * (x - xbar).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = w
        .iter()
        .zip(&x)
        .zip(p)
        .map(|((w, x), q)| w * (x - xbar) * (q.mean - ybar))
        .sum();
    let slope = sxy / sxx;
    let intercept = ybar - slope * xbar;
    let n_total: usize = p.iter().map(|q| q.n).sum();
    let lof: f64 = p
        .iter()
        .zip(&x)
        .map(|(q, x)| q.n as f64 * (q.mean - intercept - slope * x).powi(2))
        .sum::<f64>()
        / (sd * sd);
    let settings = {
        let mut ts: Vec<f64> = p.iter().map(|q| q.t).collect();
        ts.sort_by(f64::total_cmp);
        ts.dedup();
        ts.len()
    };
    let lack_of_fit_p = (settings >= 3)
        .then(|| ChiSquared::new((settings - 2) as f64).map_or(f64::NAN, |d| d.sf(lof)));
    Some(Line {
        intercept,
        slope,
        se_slope: sd / sxx.sqrt(),
        sxx,
        sw,
        xbar,
        sd,
        dof: (n_total as f64 - 2.0).max(1.0),
        lack_of_fit_p,
    })
}

/// A verification: fresh seeds at one setting, judged against the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub t: f64,
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    /// Confidence interval of the mean (Student t, n − 1 degrees of freedom).
    pub ci: [f64; 2],
    pub confidence: f64,
    pub target: f64,
    pub tolerance: f64,
    /// |mean − target| ≤ tolerance.
    pub within_tolerance: bool,
    /// The target lies inside the confidence interval of the mean.
    pub target_in_ci: bool,
    /// Both.
    pub passed: bool,
    pub runs: Vec<f64>,
}

/// Judge the responses of a verification at setting `t` (at least two seeds).
pub fn verify(
    t: f64,
    ys: &[f64],
    target: f64,
    tolerance: f64,
    confidence: f64,
) -> Result<Verification, DoeError> {
    if ys.len() < 2 {
        return Err(invalid(
            "verification.replicates",
            "at least two responses are needed for a confidence interval",
        ));
    }
    if ys.iter().any(|y| !y.is_finite()) {
        return Err(invalid("verification", "responses must be finite"));
    }
    let n = ys.len();
    let m = mean(ys);
    let sd = (ys.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt();
    let half = t_crit(confidence, n as f64 - 1.0) * sd / (n as f64).sqrt();
    let ci = [m - half, m + half];
    let within_tolerance = (m - target).abs() <= tolerance;
    // A response without seed scatter (a deterministic experiment) has a point for an interval;
    // then the tolerance alone decides.
    let target_in_ci = if sd == 0.0 {
        within_tolerance
    } else {
        ci[0] <= target && target <= ci[1]
    };
    Ok(Verification {
        t,
        n,
        mean: m,
        sd,
        ci,
        confidence,
        target,
        tolerance,
        within_tolerance,
        target_in_ci,
        passed: within_tolerance && target_in_ci,
        runs: ys.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn search() -> Search {
        Search {
            target: 44.0,
            tolerance: 1.0,
            bounds: [0.0, 2.0],
            prior_slope: 10.0,
            max_step: 0.5,
            prior_sd: 1.0,
            infeasible: Vec::new(),
            confidence: 0.95,
        }
    }

    /// On an exact straight line two probes put the root where the line crosses the target;
    /// verification waits for more settings, which show the line is straight, around a short
    /// bracket.
    #[test]
    fn probes_on_a_line_give_its_root_and_more_settings_make_it_ready() {
        // y = 30 + 20 t, target 44 at t = 0.7; probes at 0.5 (40) and 1.0 (50), each ±0.1.
        let at = |t: f64| Probe {
            t,
            ys: [-0.1, 0.1, 0.0, 0.0]
                .iter()
                .map(|e| 30.0 + 20.0 * t + e)
                .collect(),
        };
        let p = propose(&search(), &[at(0.5), at(1.0)]).unwrap();
        assert_eq!(p.bracket, Some([0.5, 1.0]));
        assert_eq!(p.slope_source, SlopeSource::Probes);
        assert!((p.next - 0.7).abs() < 1e-9, "{}", p.next);
        assert!(!p.ready, "two settings cannot show a bend");
        // More settings, two of them within four tolerances of each other around the root.
        let p = propose(&search(), &[at(0.5), at(0.65), at(0.75), at(1.0)]).unwrap();
        assert_eq!(p.bracket, Some([0.65, 0.75]));
        assert!((p.next - 0.7).abs() < 1e-9, "{}", p.next);
        assert!(
            p.ready,
            "a tight straight line predicts within tolerance: {:?}",
            p.half_width_at_next
        );
    }

    /// The foot and the top of a climb: the line through them bends (lack of fit), so the
    /// search probes the interpolated root instead of verifying it.
    #[test]
    fn a_line_that_bends_is_not_trusted_for_verification() {
        let probes = [
            Probe {
                t: 0.0,
                ys: vec![38.0, 38.2, 37.9, 38.1],
            },
            Probe {
                t: 0.5,
                ys: vec![48.0, 48.2, 47.9, 48.1],
            },
            Probe {
                t: 1.0,
                ys: vec![49.0, 49.2, 48.9, 49.1],
            },
        ];
        let p = propose(&search(), &probes).unwrap();
        assert!(p.bracket.is_some_and(|[lo, hi]| lo == 0.0 && hi == 0.5));
        assert!(!p.ready, "{p:?}");
        assert!(p.next > 0.05 && p.next < 0.45, "{}", p.next);
    }

    /// Noise that runs a plateau's means backwards still brackets the root: the bracket is read
    /// from the monotone fit, and a cluster of probes at the root is verified, not split forever.
    #[test]
    fn a_noisy_plateau_is_bracketed_through_the_monotone_fit() {
        let mut s = search();
        s.target = 48.0;
        s.prior_sd = 1.7;
        let probes = [
            Probe {
                t: 0.1,
                ys: vec![44.0, 45.0, 43.5, 44.5],
            },
            Probe {
                t: 0.3,
                ys: vec![49.0, 48.5, 49.5, 48.8],
            },
            Probe {
                t: 0.4,
                ys: vec![47.0, 47.5, 47.2, 47.4],
            },
            Probe {
                t: 0.6,
                ys: vec![49.2, 48.4, 49.0, 49.6],
            },
        ];
        // Raw means 44.25, 48.95, 47.28, 49.05: no raw bracket (0.4 below, 0.3 above).
        let p = propose(&s, &probes).unwrap();
        let [lo, hi] = p.bracket.expect("bracket from the monotone fit");
        assert!(lo == 0.1 && hi == 0.3, "{lo} {hi}");
        assert!(p.next > 0.1 && p.next < 0.3);
        // Many seeds at one setting whose mean is on target: ready there.
        let cluster = [
            Probe {
                t: 0.2,
                ys: vec![47.5, 48.6, 47.9, 48.3, 48.1, 47.7, 48.4, 47.8],
            },
            Probe {
                t: 0.2,
                ys: vec![48.2, 47.6, 48.0, 48.5, 47.9, 48.1, 47.7, 48.3],
            },
        ];
        let all: Vec<Probe> = probes.iter().cloned().chain(cluster).collect();
        let p = propose(&s, &all).unwrap();
        assert!(p.ready, "{p:?}");
        assert!((p.next - 0.2).abs() < 0.05, "{}", p.next);
    }

    /// One probe: the prior slope and the trust region decide, and nothing is ready.
    #[test]
    fn one_probe_steps_by_the_prior_slope_within_the_trust_region() {
        let far = [Probe {
            t: 0.2,
            ys: vec![30.0, 31.0],
        }];
        let p = propose(&search(), &far).unwrap();
        assert_eq!(p.slope_source, SlopeSource::Prior);
        // (44 − 30.5)/10 = 1.35 > max_step 0.5.
        assert!((p.next - 0.7).abs() < 1e-12);
        assert!(!p.ready && p.bracket.is_none());
    }

    /// A setting without a heap is above every target: it closes the bracket from above, and
    /// the next probe keeps 10 % of the bracket away from it.
    #[test]
    fn an_infeasible_setting_bounds_the_search_from_above() {
        let mut s = search();
        s.infeasible = vec![0.6];
        let probes = [Probe {
            t: 0.5,
            ys: vec![40.0, 40.2],
        }];
        let p = propose(&s, &probes).unwrap();
        assert_eq!(p.bracket, Some([0.5, 0.6]));
        assert!(
            p.next <= 0.59 + 1e-12 && p.next >= 0.51 - 1e-12,
            "{}",
            p.next
        );
    }

    /// Pooling: 4 probes of 4 seeds with sd 2 estimate the seed sd near 2, whatever the prior.
    #[test]
    fn the_seed_sd_is_pooled_from_replicates_and_shrunk_towards_the_prior() {
        let ys = |m: f64| vec![m - 2.0, m + 2.0, m - 2.0, m + 2.0]; // sd = 2.309
        let probes: Vec<Probe> = (0..4)
            .map(|i| Probe {
                t: i as f64 * 0.3,
                ys: ys(40.0 + i as f64),
            })
            .collect();
        let p = propose(&search(), &probes).unwrap();
        // SS = 4·4·4 = 64 over 12 dof, prior 1 with 2 dof: sqrt(66/14) = 2.171.
        assert_eq!(p.seed_sd_dof, 12);
        assert!((p.seed_sd - (66.0f64 / 14.0).sqrt()).abs() < 1e-12);
    }

    /// A decreasing response: the bracket and the step run the other way.
    #[test]
    fn a_falling_response_is_searched_the_other_way() {
        let mut s = search();
        s.prior_slope = -10.0;
        let probes = [
            Probe {
                t: 0.5,
                ys: vec![50.0, 50.0, 50.1],
            },
            Probe {
                t: 1.0,
                ys: vec![40.0, 40.0, 39.9],
            },
        ];
        let p = propose(&s, &probes).unwrap();
        assert_eq!(p.bracket, Some([0.5, 1.0]));
        assert!((p.next - 0.8).abs() < 0.01, "{}", p.next);
    }

    /// Verification: the t interval of 10 seeds, both criteria.
    #[test]
    fn verification_checks_tolerance_and_interval() {
        let ys = [43.0, 45.0, 44.0, 44.5, 43.5, 44.0, 45.0, 43.0, 44.2, 43.8];
        let v = verify(0.7, &ys, 44.0, 1.0, 0.95).unwrap();
        assert!((v.mean - 44.0).abs() < 1e-12);
        // sd = 0.6963, t(0.975, 9) = 2.262157: half width 0.4981.
        assert!((v.ci[1] - v.mean - 2.262157 * v.sd / 10f64.sqrt()).abs() < 1e-5);
        assert!(v.passed);
        let off = verify(0.7, &ys.map(|y| y + 1.5), 44.0, 1.0, 0.95).unwrap();
        assert!(!off.within_tolerance && !off.target_in_ci && !off.passed);
        assert!(verify(0.7, &[44.0], 44.0, 1.0, 0.95).is_err());
    }
}
