//! Read queries for the dashboard (`crate::web`) and the event feed (`crate::api::events`): small
//! "brief" rows of jobs and campaigns that changed since a time, run counts per campaign, and the
//! parameter sets around one set or campaign.
//!
//! Plain portable SQL only (no SQLite functions, `$n` placeholders, `IN` lists bound one value at
//! a time), so that both back ends run the same statements. Every query is either bounded by a
//! `LIMIT` or by a key the caller holds (a page of ids), so a page costs the same with 10 000 jobs
//! as with 10.

use std::collections::HashMap;

use serde::Serialize;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::{JobStatus, Store, StoreError};

/// What the live views need of a job: enough to update a table row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobBrief {
    pub id: String,
    pub kind: String,
    pub status: JobStatus,
    pub progress: f64,
    pub campaign_id: Option<String>,
    pub cancel_requested: bool,
    pub error: Option<String>,
    pub created_at: i64,
    pub updated_at: i64,
}

/// What the live views need of a campaign, with its design runs counted by their jobs' state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignBrief {
    pub id: String,
    pub name: String,
    pub kind: String,
    pub status: String,
    pub stage: String,
    pub error: Option<String>,
    pub created_at: i64,
    pub updated_at: i64,
    #[serde(flatten)]
    pub runs: RunCounts,
}

/// Design runs of one campaign by state of their jobs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RunCounts {
    pub runs_total: i64,
    pub runs_succeeded: i64,
    pub runs_running: i64,
    /// Failed or cancelled.
    pub runs_unsuccessful: i64,
}

const JOB_BRIEF_COLUMNS: &str =
    "id, kind, status, progress, campaign_id, cancel_requested, error, created_at, updated_at";

fn job_brief(row: &AnyRow) -> Result<JobBrief, StoreError> {
    let status: String = row.try_get("status")?;
    Ok(JobBrief {
        id: row.try_get("id")?,
        kind: row.try_get("kind")?,
        status: JobStatus::parse(&status).ok_or(StoreError::BadEnum {
            column: "jobs.status",
            value: status,
        })?,
        progress: row.try_get("progress")?,
        campaign_id: row.try_get("campaign_id")?,
        cancel_requested: row.try_get::<i64, _>("cancel_requested")? != 0,
        error: row.try_get("error")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

/// `($first, $first+1, …)`: one numbered placeholder per id (both back ends take `$n`).
fn in_list(first: usize, n: usize) -> String {
    let list: Vec<String> = (first..first + n).map(|i| format!("${i}")).collect();
    format!("({})", list.join(", "))
}

impl Store {
    /// Jobs whose row changed at or after `since_ms` (any write sets `updated_at`: claim,
    /// heartbeat with progress, completion, cancellation), oldest change first, at most `limit`.
    pub async fn job_briefs_changed_since(
        &self,
        since_ms: i64,
        limit: i64,
    ) -> Result<Vec<JobBrief>, StoreError> {
        let sql = format!(
            "SELECT {JOB_BRIEF_COLUMNS} FROM jobs WHERE updated_at >= $1 ORDER BY updated_at, seq LIMIT $2"
        );
        let rows = sqlx::query(&sql)
            .bind(since_ms)
            .bind(limit)
            .fetch_all(&self.read)
            .await?;
        rows.iter().map(job_brief).collect()
    }

    /// Campaigns changed at or after `since_ms` or named in `ids`, with their run counts.
    pub async fn campaign_briefs(
        &self,
        since_ms: Option<i64>,
        ids: &[String],
        limit: i64,
    ) -> Result<Vec<CampaignBrief>, StoreError> {
        if since_ms.is_none() && ids.is_empty() {
            return Ok(Vec::new());
        }
        let mut sql = String::from(
            "SELECT id, name, kind, status, stage, error, created_at, updated_at FROM campaigns WHERE 1 = 0",
        );
        let mut next = 1;
        if since_ms.is_some() {
            sql.push_str(&format!(" OR updated_at >= ${next}"));
            next += 1;
        }
        if !ids.is_empty() {
            sql.push_str(&format!(" OR id IN {}", in_list(next, ids.len())));
            next += ids.len();
        }
        sql.push_str(&format!(" ORDER BY updated_at, seq LIMIT ${next}"));
        let mut q = sqlx::query(&sql);
        if let Some(s) = since_ms {
            q = q.bind(s);
        }
        for id in ids {
            q = q.bind(id.as_str());
        }
        let rows = q.bind(limit).fetch_all(&self.read).await?;
        let found: Vec<String> = rows
            .iter()
            .map(|r| r.try_get("id"))
            .collect::<Result<_, _>>()?;
        let counts = self.campaign_run_counts(&found).await?;
        rows.iter()
            .map(|r| {
                let id: String = r.try_get("id")?;
                Ok(CampaignBrief {
                    runs: counts.get(&id).copied().unwrap_or_default(),
                    id,
                    name: r.try_get("name")?,
                    kind: r.try_get("kind")?,
                    status: r.try_get("status")?,
                    stage: r.try_get("stage")?,
                    error: r.try_get("error")?,
                    created_at: r.try_get("created_at")?,
                    updated_at: r.try_get("updated_at")?,
                })
            })
            .collect()
    }

    /// Design runs of each campaign in `ids` counted by their jobs' state (campaigns without runs
    /// are absent from the map).
    pub async fn campaign_run_counts(
        &self,
        ids: &[String],
    ) -> Result<HashMap<String, RunCounts>, StoreError> {
        if ids.is_empty() {
            return Ok(HashMap::new());
        }
        let sql = format!(
            "SELECT d.campaign_id AS campaign_id, COUNT(*) AS total, \
             SUM(CASE WHEN j.status = 'succeeded' THEN 1 ELSE 0 END) AS succeeded, \
             SUM(CASE WHEN j.status = 'running' THEN 1 ELSE 0 END) AS running, \
             SUM(CASE WHEN j.status IN ('failed', 'cancelled') THEN 1 ELSE 0 END) AS unsuccessful \
             FROM doe_runs d JOIN jobs j ON j.id = d.job_id WHERE d.campaign_id IN {} \
             GROUP BY d.campaign_id",
            in_list(1, ids.len())
        );
        let mut q = sqlx::query(&sql);
        for id in ids {
            q = q.bind(id.as_str());
        }
        let rows = q.fetch_all(&self.read).await?;
        rows.iter()
            .map(|r| {
                Ok((
                    r.try_get("campaign_id")?,
                    RunCounts {
                        runs_total: r.try_get("total")?,
                        runs_succeeded: r.try_get("succeeded")?,
                        runs_running: r.try_get("running")?,
                        runs_unsuccessful: r.try_get("unsuccessful")?,
                    },
                ))
            })
            .collect()
    }

    /// Ids of the parameter sets whose parent is `id` (the sets derived from it), oldest first.
    pub async fn parameter_set_children(&self, id: i64) -> Result<Vec<i64>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT id FROM parameter_sets WHERE parent_id = $1 ORDER BY id")
                .bind(id)
                .fetch_all(&self.read)
                .await?,
        )
    }

    /// Ids of the parameter sets a campaign produced, oldest first.
    pub async fn parameter_sets_of_campaign(
        &self,
        campaign_id: &str,
    ) -> Result<Vec<i64>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT id FROM parameter_sets WHERE campaign_id = $1 ORDER BY id")
                .bind(campaign_id)
                .fetch_all(&self.read)
                .await?,
        )
    }
}
