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
