//! Calibration campaigns: the paper's workflow run unattended. A [`plan::CampaignPlan`] names an
//! experiment template, the factors (JSON pointers into it), the responses with measured targets
//! and the stages; [`driver`] expands it into jobs stage by stage and stores every run, fit,
//! optimum and verification. The plan format: `api/openapi.yaml` (CampaignPlan) and docs/server.md,
//! "Campaigns"; examples in `configs/campaign_*.toml`.

pub mod driver;
pub mod plan;
pub mod pours;
pub mod sequential;
pub mod state;

/// The `kind` that makes `POST /api/v1/jobs` create a campaign (its `spec` the plan) instead of
/// a job; no registered kind may take this name.
pub const KIND: &str = "campaign";

pub use driver::{CampaignError, advance, new_campaign, response_value, spawn_driver};
pub use plan::{CampaignPlan, check_plan};

use crate::store::CampaignRow;
use state::CampaignState;

/// A stored campaign with its plan and state parsed once, where it is read from the store: the
/// driver, the API, the report and the dashboard read typed fields, never keys of the stored
/// JSON. The store keeps both as JSON text (its `Any` driver has no typed JSON column), so this
/// is the one place they are decoded, and a plan or state that no longer parses is an error
/// naming the campaign and the path inside it.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub row: CampaignRow,
    pub plan: CampaignPlan,
    pub state: CampaignState,
}

impl Campaign {
    pub fn parse(row: CampaignRow) -> Result<Campaign, CampaignError> {
        let plan = serde_path_to_error::deserialize(row.plan.clone()).map_err(|e| {
            CampaignError::Plan(row.id.clone(), format!("{}: {}", e.path(), e.inner()))
        })?;
        let state = CampaignState::parse(&row.id, &row.state)
            .map_err(|e| CampaignError::Plan(row.id.clone(), e))?;
        Ok(Campaign { row, plan, state })
    }
}
