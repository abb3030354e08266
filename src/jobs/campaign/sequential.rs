//! The sequential stage: after the one-shot design, each target's setting is searched along one
//! factor by replicated probes until a verification on fresh seeds passes or the run budget is
//! spent (docs/doe.md, "Sequential stage"; the search itself is [`crate::doe::root`]).
//!
//! One round of the stage runs, for every target still searching, either a probe
//! (`sequential.replicates` seeds at the proposed setting) or a verification
//! (`verification.replicates` fresh seeds there, once the local line is tight enough). A failed
//! verification's runs join the probes; the search then goes on from all of them. The other
//! factors stay at the one-shot desirability optimum for the target: one angle determines one
//! combination of the factors, and the report says how little it pins down the rest
//! ([`TargetOutcome::target_set`]).

use serde_json::{Value, json};
use tracing::info;

use super::driver::{DesignPoint, Step, make_target_run, target_spread};
use super::plan::{TargetPlan, fmt_point};
use super::state::{CampaignState, EndedBy, Round, RoundKind, TargetOutcome, TargetSearch};
use crate::doe::optimize::Optimum;
use crate::doe::root::{self, Probe, Search};
use crate::doe::{Factor, Fit};
use crate::store::{CampaignAdvance, CampaignStage, DoeRunRow, DoeStage, NewDoeRun};

/// d(fit)/d(coded factor j) at `coded`, by central difference.
fn coded_slope(fit: &Fit, coded: &[f64], j: usize) -> f64 {
    let h = 1e-3;
    let (mut up, mut down) = (coded.to_vec(), coded.to_vec());
    up[j] += h;
    down[j] -= h;
    (fit.value(&up) - fit.value(&down)) / (2.0 * h)
}

/// The factor with the largest effect on `fit` at `coded` (in coded units).
fn steepest_factor(fit: &Fit, coded: &[f64]) -> usize {
    (0..coded.len())
        .max_by(|&a, &b| {
            coded_slope(fit, coded, a)
                .abs()
                .total_cmp(&coded_slope(fit, coded, b).abs())
        })
        .unwrap_or(0)
}

/// The seed sd the design measured: its pure error (replicated and centre runs) when it has at
/// least 2 degrees of freedom, else the residual sd.
fn design_seed_sd(fit: &Fit) -> Option<f64> {
    let a = fit.anova();
    a.pure_error
        .as_ref()
        .filter(|p| p.df >= 2)
        .and_then(|p| p.ms)
        .or(Some(fit.mse))
        .map(f64::sqrt)
        .filter(|s| s.is_finite() && *s > 0.0)
}

fn coded_of(factors: &[Factor], actual: &[f64]) -> Vec<f64> {
    factors
        .iter()
        .zip(actual)
        .map(|(f, a)| (a - f.centre) / f.half_range)
        .collect()
}

/// The plan's own target of its first response (what the path aims at).
fn plan_target(plan: &super::plan::CampaignPlan) -> TargetPlan {
    TargetPlan {
        name: plan.name.clone(),
        value: plan.responses[0].target,
        tolerance: plan.responses[0].tolerance,
        set: serde_json::Map::new(),
    }
}

/// The first round of every target's search: a probe at its one-shot optimum (several targets:
/// on the shared line, one prior-slope step from its optimum towards each target).
pub(crate) fn start(
    step: &Step,
    mut state: CampaignState,
    fits: &[Fit],
    factors: &[Factor],
    targets: &[TargetPlan],
    optima: &[Optimum],
    fit_rows: Vec<(String, Value)>,
) -> Option<CampaignAdvance> {
    let plan = step.plan;
    let q = &plan.sequential;
    let fit = fits.first()?;
    // Several targets share one line: the one-shot optimum for the plan's own target.
    let shared = if plan.targets.is_empty() {
        None
    } else {
        match super::driver::optimise(plan, fits, &plan_target(plan)) {
            Ok(o) => Some(o),
            Err(e) => {
                return Some(step.fail(&state, format!("optimiser for the shared line: {e}")));
            }
        }
    };
    let mut searches = Vec::new();
    for (target, optimum) in targets.iter().zip(optima) {
        let base = shared.as_ref().unwrap_or(optimum);
        let j = q
            .factor
            .as_ref()
            .and_then(|name| plan.factors.iter().position(|f| &f.name == name))
            .unwrap_or_else(|| steepest_factor(fit, &base.coded));
        // The effect per actual unit of the searched factor.
        let slope = coded_slope(fit, &base.coded, j) / factors[j].half_range;
        let f = &factors[j];
        let bounds = q
            .bounds
            .unwrap_or([f.centre - 2.0 * f.half_range, f.centre + 2.0 * f.half_range]);
        let tolerance = plan.tolerance_of(target);
        let mut start = base.actual.clone();
        if shared.is_some() && slope != 0.0 {
            let step_t = ((target.value - fit.value(&base.coded)) / slope)
                .clamp(-f.half_range, f.half_range);
            start[j] += step_t;
        }
        start[j] = start[j].clamp(bounds[0], bounds[1]);
        let bounds = runnable_bounds(step, &start, j, bounds);
        let search = Search {
            target: target.value,
            tolerance,
            bounds,
            prior_slope: slope,
            max_step: f.half_range,
            prior_sd: design_seed_sd(fit).unwrap_or(tolerance),
            infeasible: Vec::new(),
            confidence: plan.verification.confidence,
        };
        searches.push(TargetSearch {
            name: target.name.clone(),
            factor: plan.factors[j].name.clone(),
            factor_index: j,
            start,
            one_shot: optimum.actual.clone(),
            one_shot_prediction: fit.value(&optimum.coded),
            search,
            rounds: Vec::new(),
            proposal: None,
            runs_used: 0,
            outcome: None,
        });
    }
    let mut new_runs = Vec::new();
    let mut next_order = 0;
    for s in &mut searches {
        let t0 = s.start[s.factor_index].clamp(s.search.bounds[0], s.search.bounds[1]);
        match runnable(step, s, t0, t0) {
            Some(t) => push_round(
                step,
                factors,
                s,
                RoundKind::Probe,
                t,
                &mut next_order,
                &mut new_runs,
            ),
            None => {
                return Some(step.fail(
                    &state,
                    format!(
                        "sequential: the one-shot optimum of target {} ({}) cannot run",
                        s.name,
                        fmt_point(&s.start)
                    ),
                ));
            }
        }
    }
    state.sequential = searches;
    info!(campaign = %step.c.id, targets = targets.len(), "fitted; searching each target from its one-shot optimum");
    Some(step.go(CampaignStage::Verification, &state, fit_rows, new_runs))
}

/// The part of `bounds` the experiment accepts along factor `j` from `start`: where an end's
/// spec fails the experiment's check (γ < 0 J/m² past the design's lower edge), the end moves to
/// the boundary of what passes, found by bisection. Proposals clamped to it are always runnable,
/// so a search whose target lies at the edge probes the edge instead of being pulled back
/// towards its best probe by [`runnable`] round after round.
fn runnable_bounds(step: &Step, start: &[f64], j: usize, bounds: [f64; 2]) -> [f64; 2] {
    let passes = |t: f64| {
        let mut a = start.to_vec();
        a[j] = t;
        passes_check(step, &a)
    };
    if !passes(start[j]) {
        return bounds;
    }
    let edge = |mut bad: f64| {
        if passes(bad) {
            return bad;
        }
        let mut good = start[j];
        for _ in 0..60 {
            let mid = 0.5 * (good + bad);
            if passes(mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        good
    };
    [edge(bounds[0]), edge(bounds[1])]
}

/// Whether the experiment's check accepts the template at these factor values.
fn passes_check(step: &Step, actual: &[f64]) -> bool {
    (step.check)(&step.plan.spec_at(actual, step.plan.seed)).is_ok()
}

/// The setting nearest `t` on the way back to `safe` whose spec passes the experiment's check.
fn runnable(step: &Step, s: &TargetSearch, t: f64, safe: f64) -> Option<f64> {
    let mut t = t;
    for _ in 0..30 {
        if passes_check(step, &s.actual_at(t)) {
            return Some(t);
        }
        t = 0.5 * (t + safe);
    }
    None
}

/// Seeds a round of `kind` runs.
fn round_size(plan: &super::plan::CampaignPlan, kind: RoundKind) -> usize {
    match kind {
        RoundKind::Probe => plan.sequential.replicates,
        RoundKind::Verification => plan.verification.replicates,
    }
}

fn push_round(
    step: &Step,
    factors: &[Factor],
    s: &mut TargetSearch,
    kind: RoundKind,
    t: f64,
    next_order: &mut i64,
    new_runs: &mut Vec<NewDoeRun>,
) {
    let plan = step.plan;
    let n = round_size(plan, kind);
    let number = s.rounds.iter().filter(|r| r.kind == kind).count() + 1;
    let what = match kind {
        RoundKind::Probe => "probe",
        RoundKind::Verification => "verification",
    };
    let actual = s.actual_at(t);
    let coded = coded_of(factors, &actual);
    let mut orders = Vec::new();
    for i in 0..n {
        let label = format!(
            "{}: {what} {number} at {} = {t:.6}, seed {}",
            s.name,
            s.factor,
            i + 1
        );
        let point: DesignPoint = (label, coded.clone(), actual.clone());
        let target = plan
            .calibration_targets()
            .into_iter()
            .find(|t| t.name == s.name);
        new_runs.push(make_target_run(
            plan,
            target.as_ref(),
            &step.c.id,
            DoeStage::Verification,
            *next_order,
            &point,
        ));
        orders.push(*next_order);
        *next_order += 1;
    }
    s.runs_used += n;
    s.rounds.push(Round {
        kind,
        t,
        run_orders: orders,
        verification: None,
    });
}

/// Every target's next round after the last one's runs are in, or the end of the campaign.
pub(crate) fn after_round(
    step: &Step,
    mut state: CampaignState,
    measured: &[(i64, DoeRunRow)],
) -> Option<CampaignAdvance> {
    let plan = step.plan;
    let factors = match super::driver::design_of(step, &state, "sequential") {
        Ok(f) => f,
        Err(failed) => return Some(*failed),
    };
    let name = plan.responses[0].name.clone();
    let value_of = |root: i64| -> Option<f64> {
        measured
            .iter()
            .find(|(r, _)| *r == root)
            .and_then(|(_, row)| super::driver::stored_response(row, &name))
    };
    let mut next_order = state
        .sequential
        .iter()
        .flat_map(|s| s.rounds.iter().flat_map(|r| r.run_orders.iter().copied()))
        .chain(
            state
                .replacements
                .iter()
                .filter(|r| r.stage == DoeStage::Verification)
                .map(|r| r.run_order),
        )
        .max()
        .unwrap_or(-1)
        + 1;
    let replacements = state.replacements.clone();
    let fits = super::driver::design_fits(plan, &state, step.runs);
    // Every search's rounds as they stood after the last round (probes on one line are shared).
    let lines: Vec<(TargetSearch, Vec<Round>)> = state
        .sequential
        .iter()
        .map(|s| (s.clone(), s.rounds.clone()))
        .collect();
    let mut new_runs = Vec::new();
    let mut failure = None;
    for s in state.sequential.iter_mut().filter(|s| s.outcome.is_none()) {
        let replaced = replacements
            .iter()
            .filter(|r| {
                r.stage == DoeStage::Verification
                    && s.rounds
                        .iter()
                        .any(|round| round.run_orders.contains(&r.replaces))
            })
            .count();
        let runs_used = s.rounds.iter().map(|r| r.run_orders.len()).sum::<usize>() + replaced;
        s.runs_used = runs_used;
        let Some(last) = s.rounds.last_mut() else {
            continue;
        };
        let ys: Vec<f64> = last
            .run_orders
            .iter()
            .filter_map(|o| value_of(*o))
            .collect();
        let infeasible = ys.len() < last.run_orders.len();
        if infeasible && !s.search.infeasible.contains(&last.t) {
            s.search.infeasible.push(last.t);
        }
        if last.kind == RoundKind::Verification && ys.len() >= 2 {
            let v = root::verify(
                last.t,
                &ys,
                s.search.target,
                s.search.tolerance,
                s.search.confidence,
            );
            let Ok(mut v) = v else { continue };
            v.passed &= !infeasible;
            last.verification = Some(v.clone());
            if v.passed {
                let t = last.t;
                s.outcome = Some(outcome(plan, &fits, s, EndedBy::Verified, t, Some(v)));
                continue;
            }
        }
        let probes: Vec<Probe> = lines
            .iter()
            .filter(|(line, _)| s.same_line(line))
            .flat_map(|(_, rounds)| rounds.iter())
            .map(|r| Probe {
                t: r.t,
                ys: r.run_orders.iter().filter_map(|o| value_of(*o)).collect(),
            })
            .filter(|p| !p.ys.is_empty())
            .collect();
        for t in lines
            .iter()
            .filter(|(line, _)| s.same_line(line))
            .flat_map(|(_, rounds)| rounds.iter())
            .filter(|r| r.run_orders.iter().any(|o| value_of(*o).is_none()))
            .map(|r| r.t)
            .collect::<Vec<_>>()
        {
            if !s.search.infeasible.contains(&t) {
                s.search.infeasible.push(t);
            }
        }
        let last_t = s.rounds.last().map_or(s.start[s.factor_index], |r| r.t);
        let dir = if s.search.prior_slope < 0.0 {
            -1.0
        } else {
            1.0
        };
        let (next, ready, unreachable, best) = if probes.is_empty() {
            // Nothing formed a heap yet: step down the response, away from the columns.
            let t = last_t - dir * s.search.max_step;
            let [lo, hi] = s.search.bounds;
            (t.clamp(lo, hi), false, !(lo..=hi).contains(&t), last_t)
        } else {
            match root::propose(&s.search, &probes) {
                Ok(p) => {
                    let best = p
                        .probes
                        .iter()
                        .min_by(|a, b| {
                            ((a.mean - s.search.target).abs() / a.se)
                                .total_cmp(&((b.mean - s.search.target).abs() / b.se))
                        })
                        .map_or(p.next, |b| b.t);
                    let r = (p.next, p.ready, p.unreachable, best);
                    s.proposal = Some(p);
                    r
                }
                Err(e) => {
                    failure = Some(format!("sequential search of {}: {e}", s.name));
                    break;
                }
            }
        };
        let last_verification = s.rounds.iter().rev().find_map(|r| r.verification.clone());
        if unreachable {
            s.outcome = Some(outcome(
                plan,
                &fits,
                s,
                EndedBy::Unreachable,
                best,
                last_verification,
            ));
            continue;
        }
        let kind = if ready {
            RoundKind::Verification
        } else {
            RoundKind::Probe
        };
        let size = round_size(plan, kind);
        if runs_used + size > plan.sequential.max_runs {
            s.outcome = Some(outcome(
                plan,
                &fits,
                s,
                EndedBy::Budget,
                next,
                last_verification,
            ));
            continue;
        }
        match runnable(step, s, next, best) {
            Some(t) => push_round(step, &factors, s, kind, t, &mut next_order, &mut new_runs),
            None => {
                s.outcome = Some(outcome(
                    plan,
                    &fits,
                    s,
                    EndedBy::Unreachable,
                    best,
                    last_verification,
                ));
            }
        }
    }
    if let Some(e) = failure {
        return Some(step.fail(&state, e));
    }
    if state.sequential.iter().all(|s| s.outcome.is_some()) {
        let targets = plan.calibration_targets();
        let sets = state
            .sequential
            .iter()
            .filter_map(|s| {
                let o = s.outcome.as_ref()?;
                if o.ended_by != EndedBy::Verified {
                    return None;
                }
                let target = targets.iter().find(|t| t.name == s.name)?;
                Some(step.parameter_set(
                    target,
                    &o.actual,
                    json!({"method": "sequential", "verified": true,
                           "verification": o.verification, "searched_factor": s.factor,
                           "rule": o.rule, "runs_used": o.runs_used}),
                ))
            })
            .collect();
        for s in &state.sequential {
            if let Some(o) = &s.outcome {
                info!(campaign = %step.c.id, target = %s.name, ended_by = ?o.ended_by, runs = o.runs_used, "target calibrated");
            }
        }
        return Some(step.done(&state, sets));
    }
    Some(step.go(CampaignStage::Verification, &state, Vec::new(), new_runs))
}

fn outcome(
    plan: &super::plan::CampaignPlan,
    fits: &Option<Vec<Fit>>,
    s: &TargetSearch,
    ended_by: EndedBy,
    t: f64,
    verification: Option<root::Verification>,
) -> TargetOutcome {
    let target = TargetPlan {
        name: s.name.clone(),
        value: s.search.target,
        tolerance: Some(s.search.tolerance),
        set: serde_json::Map::new(),
    };
    TargetOutcome {
        ended_by,
        actual: s.actual_at(t),
        verification,
        runs_used: s.runs_used,
        rule: format!(
            "the setting of {} where the mean response meets {} (the root of the monotone fit and \
             local line through the replicated probes, verified on fresh seeds), the other factors \
             held at the one-shot desirability optimum for this target; of the many settings that meet one target this is the one reached from that \
             optimum along the factor with the largest effect",
            s.factor, s.search.target
        ),
        target_set: fits.as_ref().and_then(|f| target_spread(plan, f, &target)),
    }
}
