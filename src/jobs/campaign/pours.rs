//! Pours that formed no heap, and their replacements. A repose run that stands as a column or a
//! lumpy pile is a failed measurement of that seed (`lab::heap`), not of the settings: under
//! `no_heap = "replace"` (the default) the same settings are poured again on a new seed, up to
//! `no_heap_replacements` times, and only a point where every pour failed is infeasible. The
//! failure is read from the job's typed cause (`jobs.failure`), never from its error text.

use super::plan::{CampaignPlan, NoHeapPolicy};
use super::state::{CampaignState, InfeasiblePoint, NoHeapRun, Replacement};
use crate::store::{DoeRunRow, DoeStage, JobStatus};

/// A design point's runs (the original and its replacements), as far as they have come.
#[derive(Debug)]
pub enum Chain<'a> {
    /// A run is queued or running.
    Pending,
    /// A pour formed a heap: this is the point's measurement.
    Measured(&'a DoeRunRow),
    /// Every pour formed no heap (or the policy allows no replacement).
    Infeasible(InfeasiblePoint),
    /// The last pour formed no heap and another is allowed.
    Replace { root: &'a DoeRunRow, pours: usize },
    /// A failure the campaign cannot go on from (not a missing heap, or `no_heap = "stop"`).
    Fatal(&'a DoeRunRow),
}

fn no_heap(r: &DoeRunRow) -> Option<String> {
    match &r.job_failure {
        Some(crate::store::JobFailure::NoHeap { causes, .. })
            if r.job_status == JobStatus::Failed =>
        {
            Some(causes.clone())
        }
        _ => None,
    }
}

/// Every design point of `stage`, keyed by its original run order, with its chain's standing.
pub fn chains<'a>(
    plan: &CampaignPlan,
    state: &CampaignState,
    stage: DoeStage,
    runs: &'a [&'a DoeRunRow],
) -> Vec<(i64, Chain<'a>)> {
    let mut roots: Vec<&DoeRunRow> = runs
        .iter()
        .copied()
        .filter(|r| state.root_of(stage, r.run_order) == r.run_order)
        .collect();
    roots.sort_by_key(|r| r.run_order);
    roots
        .into_iter()
        .map(|root| {
            let mut pours: Vec<&DoeRunRow> = runs
                .iter()
                .copied()
                .filter(|r| state.root_of(stage, r.run_order) == root.run_order)
                .collect();
            pours.sort_by_key(|r| r.run_order);
            (root.run_order, standing(plan, stage, root, &pours))
        })
        .collect()
}

fn standing<'a>(
    plan: &CampaignPlan,
    stage: DoeStage,
    root: &'a DoeRunRow,
    pours: &[&'a DoeRunRow],
) -> Chain<'a> {
    if let Some(ok) = pours.iter().find(|r| r.job_status == JobStatus::Succeeded) {
        return Chain::Measured(ok);
    }
    if pours
        .iter()
        .any(|r| matches!(r.job_status, JobStatus::Queued | JobStatus::Running))
    {
        return Chain::Pending;
    }
    let causes: Vec<String> = pours.iter().filter_map(|r| no_heap(r)).collect();
    if causes.len() != pours.len() || plan.no_heap == NoHeapPolicy::Stop {
        let bad = pours
            .iter()
            .find(|r| no_heap(r).is_none())
            .or(pours.last())
            .copied()
            .unwrap_or(root);
        return Chain::Fatal(bad);
    }
    let allowed = match plan.no_heap {
        NoHeapPolicy::Replace => plan.no_heap_replacements,
        _ => 0,
    };
    if pours.len() <= allowed {
        return Chain::Replace {
            root,
            pours: pours.len(),
        };
    }
    Chain::Infeasible(InfeasiblePoint {
        stage,
        label: root.label.clone(),
        actual: root.actual.clone(),
        pours: pours.len(),
        causes,
    })
}

/// Record the runs of `stage` that formed no heap (once each) and the infeasible points.
pub fn record(
    state: &mut CampaignState,
    stage: DoeStage,
    runs: &[&DoeRunRow],
    chains: &[(i64, Chain)],
) {
    for r in runs {
        if let Some(causes) = no_heap(r)
            && !state.no_heap_runs.iter().any(|n| n.job == r.job_id)
        {
            state.no_heap_runs.push(NoHeapRun {
                stage,
                run: r.run_order + 1,
                label: r.label.clone(),
                job: r.job_id.clone(),
                seed: r.seed,
                causes,
            });
        }
    }
    for (_, c) in chains {
        if let Chain::Infeasible(p) = c
            && !state
                .infeasible
                .iter()
                .any(|q| q.stage == p.stage && q.label == p.label && q.actual == p.actual)
        {
            state.infeasible.push(p.clone());
        }
    }
}

/// The replacement's bookkeeping entry and its run order (after every run order of the stage).
pub fn replacement(
    state: &mut CampaignState,
    stage: DoeStage,
    root: &DoeRunRow,
    next_order: i64,
) -> Replacement {
    let r = Replacement {
        stage,
        run_order: next_order,
        replaces: root.run_order,
    };
    state.replacements.push(r.clone());
    r
}
