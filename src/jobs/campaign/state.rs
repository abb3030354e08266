//! A campaign's state, typed: what each finished stage concluded. The driver reads it once per
//! transition ([`CampaignState::parse`]), changes it, and writes it back whole with the
//! transition; the API, the report and the dashboard read the same fields (`state.optimum`,
//! `state.sequential[i].outcome`, …; `api/openapi.yaml`, CampaignDetail).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::doe::optimize::{Optimum, TargetSet};
use crate::doe::root::{Proposal, Search, Verification};
use crate::store::DoeStage;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CampaignState {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steepest: Option<SteepestOutcome>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_behnken: Option<DesignBox>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimum: Option<Optimum>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_set: Option<TargetSet>,
    /// The one-shot verification (`sequential.enabled = false`): one check per response.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verification: Option<Vec<Value>>,
    /// Runs whose heap did not form, with their cause.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub no_heap_runs: Vec<NoHeapRun>,
    /// Replacement pours: which run each one stands in for.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replacements: Vec<Replacement>,
    /// Design points where every pour failed to form a heap.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub infeasible: Vec<InfeasiblePoint>,
    /// One search per target (the sequential stage).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sequential: Vec<TargetSearch>,
}

impl CampaignState {
    /// The stored state; an unreadable one is an error naming the campaign, never a silent
    /// default.
    pub fn parse(id: &str, v: &Value) -> Result<CampaignState, String> {
        serde_path_to_error::deserialize(v.clone())
            .map_err(|e| format!("state of campaign {id}: {}: {}", e.path(), e.inner()))
    }

    pub fn to_value(&self) -> Value {
        serde_json::to_value(self).unwrap_or(Value::Null)
    }

    /// The run a replacement pour stands in for (itself if it is none).
    pub fn root_of(&self, stage: DoeStage, run_order: i64) -> i64 {
        self.replacements
            .iter()
            .find(|r| r.stage == stage && r.run_order == run_order)
            .map_or(run_order, |r| r.replaces)
    }
}

/// The steepest path's pick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SteepestOutcome {
    /// 1-based path point the design is centred on.
    pub best_point: usize,
    pub best_actual: Vec<f64>,
    pub best_responses: Option<Value>,
    pub rule: String,
    /// Distance of each path point to the targets (NaN-free: infeasible points are left out).
    pub distance: Vec<Option<f64>>,
    /// Path points passed over, with the reason.
    pub skipped: Vec<Value>,
}

/// The Box–Behnken box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignBox {
    pub centre: Vec<f64>,
    pub half_range: Vec<f64>,
    /// Where the centre came from (`steepest point 2`, or the plan's own box); empty in states
    /// stored before it was recorded.
    #[serde(default)]
    pub from: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoHeapRun {
    pub stage: DoeStage,
    /// 1-based run number in its stage.
    pub run: i64,
    pub label: String,
    pub job: String,
    pub seed: u64,
    pub causes: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replacement {
    pub stage: DoeStage,
    /// The replacement's run order.
    pub run_order: i64,
    /// The run order of the original run it replaces.
    pub replaces: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfeasiblePoint {
    pub stage: DoeStage,
    pub label: String,
    pub actual: Vec<f64>,
    /// Pours tried (the original and its replacements).
    pub pours: usize,
    /// The heap verdict of each pour.
    pub causes: Vec<String>,
}

/// Why a target's search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndedBy {
    /// A verification on fresh seeds passed.
    Verified,
    /// The run budget (`sequential.max_runs`) is spent.
    Budget,
    /// The target is beyond the searched factor's bounds.
    Unreachable,
}

/// What one probe or verification round ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoundKind {
    Probe,
    Verification,
}

/// One round of a target's search: its setting and its runs (root run orders of the stage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Round {
    pub kind: RoundKind,
    pub t: f64,
    pub run_orders: Vec<i64>,
    /// The round's verdict once its runs are in (verification rounds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verification: Option<Verification>,
}

/// The search for one target along one factor, the other factors at the one-shot optimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSearch {
    pub name: String,
    pub factor: String,
    /// Index of the factor in the plan.
    pub factor_index: usize,
    /// The line searched (actual units): the other factors' values; the searched factor's entry
    /// is the first probe. With several targets every search runs on one line (the one-shot
    /// optimum for the plan's own target), so every probe informs every target.
    pub start: Vec<f64>,
    /// This target's own one-shot desirability optimum (the paper's answer, for comparison).
    pub one_shot: Vec<f64>,
    /// What the one-shot fit predicts at `one_shot`.
    pub one_shot_prediction: f64,
    pub search: Search,
    pub rounds: Vec<Round>,
    /// The latest proposal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub proposal: Option<Proposal>,
    /// Runs made so far for this target (replacements included).
    pub runs_used: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<TargetOutcome>,
}

impl TargetSearch {
    /// Whether `other` searches the same line (same factor, same values of the others).
    pub fn same_line(&self, other: &TargetSearch) -> bool {
        self.factor_index == other.factor_index
            && self
                .start
                .iter()
                .zip(&other.start)
                .enumerate()
                .all(|(j, (a, b))| j == self.factor_index || a == b)
    }

    /// The factor values of a setting `t` of the searched factor.
    pub fn actual_at(&self, t: f64) -> Vec<f64> {
        let mut a = self.start.clone();
        a[self.factor_index] = t;
        a
    }
}

/// How a target's search ended, and the calibrated setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetOutcome {
    pub ended_by: EndedBy,
    /// The calibrated factor values (the verified setting, or the best probe otherwise).
    pub actual: Vec<f64>,
    /// The last verification (the passing one when verified).
    pub verification: Option<Verification>,
    pub runs_used: usize,
    /// The rule that picked this point among the many that meet one target.
    pub rule: String,
    /// How much of each factor's design range meets the target by the one-shot fit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_set: Option<TargetSet>,
}
