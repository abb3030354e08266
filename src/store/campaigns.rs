//! The `campaigns`, `doe_runs` and `fits` tables. A campaign moves from stage to stage in single
//! transactions ([`Store::advance_campaign`]) fenced on its current stage, so a crash leaves it
//! either before or after a transition, never half-way, and a transition is never applied twice.

use serde::Serialize;
use serde_json::Value;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::failure::JobFailure;
use super::jobs::{JobStatus, NewJob, insert_job_in};
use super::params::{NewParameterSet, insert_parameter_set_in};
use super::{Store, StoreError, now_ms, parse_json};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CampaignStatus {
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl CampaignStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            CampaignStatus::Running => "running",
            CampaignStatus::Succeeded => "succeeded",
            CampaignStatus::Failed => "failed",
            CampaignStatus::Cancelled => "cancelled",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        [
            CampaignStatus::Running,
            CampaignStatus::Succeeded,
            CampaignStatus::Failed,
            CampaignStatus::Cancelled,
        ]
        .into_iter()
        .find(|k| k.as_str() == s)
    }
}

/// Where a campaign stands: the stage whose runs it is waiting for, or `done`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CampaignStage {
    Steepest,
    BoxBehnken,
    /// The one-shot verification, or the sequential stage's probes and verifications (the
    /// campaign state says which: `state.sequential`).
    Verification,
    Done,
}

impl CampaignStage {
    pub fn as_str(self) -> &'static str {
        match self {
            CampaignStage::Steepest => "steepest",
            CampaignStage::BoxBehnken => "box_behnken",
            CampaignStage::Verification => "verification",
            CampaignStage::Done => "done",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        [
            CampaignStage::Steepest,
            CampaignStage::BoxBehnken,
            CampaignStage::Verification,
            CampaignStage::Done,
        ]
        .into_iter()
        .find(|k| k.as_str() == s)
    }
    /// The design stage whose runs this campaign stage waits for.
    pub fn doe_stage(self) -> Option<DoeStage> {
        match self {
            CampaignStage::Steepest => Some(DoeStage::Steepest),
            CampaignStage::BoxBehnken => Some(DoeStage::BoxBehnken),
            CampaignStage::Verification => Some(DoeStage::Verification),
            CampaignStage::Done => None,
        }
    }
}

/// The design a DOE run belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DoeStage {
    Steepest,
    BoxBehnken,
    /// Verification runs, and the sequential stage's probes and verifications.
    Verification,
}

impl DoeStage {
    pub fn as_str(self) -> &'static str {
        match self {
            DoeStage::Steepest => "steepest",
            DoeStage::BoxBehnken => "box_behnken",
            DoeStage::Verification => "verification",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        [
            DoeStage::Steepest,
            DoeStage::BoxBehnken,
            DoeStage::Verification,
        ]
        .into_iter()
        .find(|k| k.as_str() == s)
    }
}

#[derive(Debug, Clone)]
pub struct NewCampaign {
    pub id: String,
    pub name: String,
    pub kind: String,
    pub stage: CampaignStage,
    pub plan: Value,
    pub state: Value,
    pub idempotency_key: Option<String>,
    pub request_hash: String,
}

/// One design point to insert with its job.
#[derive(Debug, Clone)]
pub struct NewDoeRun {
    pub stage: DoeStage,
    pub run_order: i64,
    pub label: String,
    pub coded: Vec<f64>,
    pub actual: Vec<f64>,
    pub seed: u64,
    pub job: NewJob,
}

#[derive(Debug, Clone, Serialize)]
pub struct CampaignRow {
    pub id: String,
    pub name: String,
    pub kind: String,
    pub status: CampaignStatus,
    pub stage: CampaignStage,
    pub plan: Value,
    pub state: Value,
    pub error: Option<String>,
    #[serde(skip)]
    pub request_hash: String,
    pub created_at: i64,
    pub updated_at: i64,
    pub finished_at: Option<i64>,
}

/// A design point with its job's state and, once stored, its responses and result.
#[derive(Debug, Clone, Serialize)]
pub struct DoeRunRow {
    pub id: i64,
    pub stage: DoeStage,
    pub run_order: i64,
    pub label: String,
    pub coded: Vec<f64>,
    pub actual: Vec<f64>,
    pub seed: u64,
    pub job_id: String,
    pub job_status: JobStatus,
    pub job_error: Option<String>,
    /// The typed cause when the job failed (`jobs.failure`).
    pub job_failure: Option<JobFailure>,
    pub responses: Option<Value>,
    #[serde(skip)]
    pub result: Option<Value>,
}

/// Everything one campaign transition writes, atomically.
#[derive(Debug, Clone)]
pub struct CampaignAdvance {
    pub from_stage: CampaignStage,
    pub to_stage: CampaignStage,
    pub status: CampaignStatus,
    pub state: Value,
    pub error: Option<String>,
    /// `(doe_runs.id, responses)` of the runs that just finished.
    pub responses: Vec<(i64, Value)>,
    /// `(response name, fit JSON)`.
    pub fits: Vec<(String, Value)>,
    pub new_runs: Vec<NewDoeRun>,
    /// Calibrated sets (one per target), each with its `parent_id` lineage already resolved.
    pub parameter_sets: Vec<NewParameterSet>,
}

fn campaign_from_row(row: &AnyRow) -> Result<CampaignRow, StoreError> {
    let status: String = row.try_get("status")?;
    let stage: String = row.try_get("stage")?;
    let plan: String = row.try_get("plan")?;
    let state: String = row.try_get("state")?;
    Ok(CampaignRow {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        kind: row.try_get("kind")?,
        status: CampaignStatus::parse(&status).ok_or(StoreError::BadEnum {
            column: "campaigns.status",
            value: status,
        })?,
        stage: CampaignStage::parse(&stage).ok_or(StoreError::BadEnum {
            column: "campaigns.stage",
            value: stage,
        })?,
        plan: parse_json("campaigns.plan", &plan)?,
        state: parse_json("campaigns.state", &state)?,
        error: row.try_get("error")?,
        request_hash: row.try_get("request_hash")?,
        created_at: row.try_get("created_at")?,
        updated_at: row.try_get("updated_at")?,
        finished_at: row.try_get("finished_at")?,
    })
}

fn floats(column: &'static str, text: &str) -> Result<Vec<f64>, StoreError> {
    serde_json::from_str(text).map_err(|source| StoreError::Json { column, source })
}

async fn insert_doe_runs_in(
    conn: &mut sqlx::AnyConnection,
    campaign_id: &str,
    runs: &[NewDoeRun],
    now: i64,
) -> Result<(), StoreError> {
    for run in runs {
        insert_job_in(conn, &run.job, now).await?;
        sqlx::query(
            "INSERT INTO doe_runs (campaign_id, stage, run_order, label, coded, actual, seed, job_id) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
        )
        .bind(campaign_id)
        .bind(run.stage.as_str())
        .bind(run.run_order)
        .bind(&run.label)
        .bind(serde_json::to_string(&run.coded).unwrap_or_default())
        .bind(serde_json::to_string(&run.actual).unwrap_or_default())
        .bind(run.seed as i64)
        .bind(&run.job.id)
        .execute(&mut *conn)
        .await?;
    }
    Ok(())
}

impl Store {
    /// Insert a campaign with its first design runs (and their jobs) in one transaction; a repeated
    /// idempotency key returns the first campaign (`created == false`).
    pub async fn create_campaign(
        &self,
        c: &NewCampaign,
        runs: &[NewDoeRun],
    ) -> Result<(CampaignRow, bool), StoreError> {
        let mut tx = self.begin_write().await?;
        if let Some(key) = &c.idempotency_key
            && let Some(seen) = super::seen_key(&mut tx, self.backend, key).await?
        {
            tx.rollback().await?;
            if seen.resource != "campaign" || seen.request_hash != c.request_hash {
                return Err(StoreError::IdempotencyConflict);
            }
            let row = self
                .campaign(&seen.resource_id)
                .await?
                .ok_or(StoreError::Database(sqlx::Error::RowNotFound))?;
            return Ok((row, false));
        }
        let now = now_ms();
        sqlx::query(
            "INSERT INTO campaigns (id, name, kind, status, stage, plan, state, idempotency_key, request_hash, \
             created_at, updated_at) VALUES ($1, $2, $3, 'running', $4, $5, $6, $7, $8, $9, $10)",
        )
        .bind(&c.id)
        .bind(&c.name)
        .bind(&c.kind)
        .bind(c.stage.as_str())
        .bind(c.plan.to_string())
        .bind(c.state.to_string())
        .bind(&c.idempotency_key)
        .bind(&c.request_hash)
        .bind(now)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        insert_doe_runs_in(&mut tx, &c.id, runs, now).await?;
        if let Some(key) = &c.idempotency_key {
            super::record_key(&mut tx, key, "campaign", &c.id, &c.request_hash, now).await?;
        }
        let row = sqlx::query("SELECT * FROM campaigns WHERE id = $1")
            .bind(&c.id)
            .fetch_one(&mut *tx)
            .await?;
        let row = campaign_from_row(&row)?;
        tx.commit().await?;
        Ok((row, true))
    }

    pub async fn campaign(&self, id: &str) -> Result<Option<CampaignRow>, StoreError> {
        let row = sqlx::query("SELECT * FROM campaigns WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.read)
            .await?;
        row.as_ref().map(campaign_from_row).transpose()
    }

    /// Campaigns, newest first, with the total count.
    pub async fn list_campaigns(
        &self,
        limit: i64,
        offset: i64,
    ) -> Result<(Vec<CampaignRow>, i64), StoreError> {
        let total: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM campaigns")
            .fetch_one(&self.read)
            .await?;
        let rows = sqlx::query("SELECT * FROM campaigns ORDER BY seq DESC LIMIT $1 OFFSET $2")
            .bind(limit)
            .bind(offset)
            .fetch_all(&self.read)
            .await?;
        Ok((
            rows.iter()
                .map(campaign_from_row)
                .collect::<Result<Vec<_>, _>>()?,
            total,
        ))
    }

    /// Ids of campaigns still `running`, oldest first.
    pub async fn running_campaign_ids(&self) -> Result<Vec<String>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT id FROM campaigns WHERE status = 'running' ORDER BY seq")
                .fetch_all(&self.read)
                .await?,
        )
    }

    /// The design points of a campaign in stage and run order, with their jobs' state and results.
    pub async fn doe_runs(&self, campaign_id: &str) -> Result<Vec<DoeRunRow>, StoreError> {
        let rows = sqlx::query(
            "SELECT d.*, j.status AS job_status, j.error AS job_error, j.failure AS job_failure, r.result AS result FROM doe_runs d \
             JOIN jobs j ON j.id = d.job_id LEFT JOIN runs r ON r.job_id = d.job_id \
             WHERE d.campaign_id = $1 ORDER BY d.id",
        )
        .bind(campaign_id)
        .fetch_all(&self.read)
        .await?;
        rows.iter()
            .map(|row| {
                let stage: String = row.try_get("stage")?;
                let status: String = row.try_get("job_status")?;
                let responses: Option<String> = row.try_get("responses")?;
                let result: Option<String> = row.try_get("result")?;
                let coded: String = row.try_get("coded")?;
                let failure: Option<String> = row.try_get("job_failure")?;
                let actual: String = row.try_get("actual")?;
                Ok(DoeRunRow {
                    id: row.try_get("id")?,
                    stage: DoeStage::parse(&stage).ok_or(StoreError::BadEnum {
                        column: "doe_runs.stage",
                        value: stage,
                    })?,
                    run_order: row.try_get("run_order")?,
                    label: row.try_get("label")?,
                    coded: floats("doe_runs.coded", &coded)?,
                    actual: floats("doe_runs.actual", &actual)?,
                    seed: row.try_get::<i64, _>("seed")? as u64,
                    job_id: row.try_get("job_id")?,
                    job_status: JobStatus::parse(&status).ok_or(StoreError::BadEnum {
                        column: "jobs.status",
                        value: status,
                    })?,
                    job_error: row.try_get("job_error")?,
                    job_failure: JobFailure::from_column(failure.as_deref()),
                    responses: responses
                        .map(|t| parse_json("doe_runs.responses", &t))
                        .transpose()?,
                    result: result.map(|t| parse_json("runs.result", &t)).transpose()?,
                })
            })
            .collect()
    }

    /// `(response, fit)` of a campaign.
    pub async fn fits(&self, campaign_id: &str) -> Result<Vec<(String, Value)>, StoreError> {
        let rows = sqlx::query("SELECT response, fit FROM fits WHERE campaign_id = $1 ORDER BY id")
            .bind(campaign_id)
            .fetch_all(&self.read)
            .await?;
        rows.iter()
            .map(|r| {
                let fit: String = r.try_get("fit")?;
                Ok((r.try_get("response")?, parse_json("fits.fit", &fit)?))
            })
            .collect()
    }

    /// Apply one transition. `false` (nothing written) if the campaign is no longer running in
    /// `from_stage` — another driver got there first, or it was cancelled.
    pub async fn advance_campaign(
        &self,
        id: &str,
        adv: &CampaignAdvance,
    ) -> Result<bool, StoreError> {
        let mut tx = self.begin_write().await?;
        let now = now_ms();
        let finished = (adv.status != CampaignStatus::Running).then_some(now);
        let done = sqlx::query(
            "UPDATE campaigns SET stage = $1, status = $2, state = $3, error = $4, updated_at = $5, finished_at = $6 \
             WHERE id = $7 AND stage = $8 AND status = 'running'",
        )
        .bind(adv.to_stage.as_str())
        .bind(adv.status.as_str())
        .bind(adv.state.to_string())
        .bind(&adv.error)
        .bind(now)
        .bind(finished)
        .bind(id)
        .bind(adv.from_stage.as_str())
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() != 1 {
            tx.rollback().await?;
            return Ok(false);
        }
        for (run_id, responses) in &adv.responses {
            sqlx::query("UPDATE doe_runs SET responses = $1 WHERE id = $2 AND campaign_id = $3")
                .bind(responses.to_string())
                .bind(run_id)
                .bind(id)
                .execute(&mut *tx)
                .await?;
        }
        for (response, fit) in &adv.fits {
            sqlx::query(
                "INSERT INTO fits (campaign_id, response, fit, created_at) VALUES ($1, $2, $3, $4) \
                 ON CONFLICT (campaign_id, response) DO UPDATE SET fit = excluded.fit, created_at = excluded.created_at",
            )
            .bind(id)
            .bind(response)
            .bind(fit.to_string())
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        insert_doe_runs_in(&mut tx, id, &adv.new_runs, now).await?;
        for p in &adv.parameter_sets {
            insert_parameter_set_in(&mut tx, self.backend, p, now).await?;
        }
        if adv.status != CampaignStatus::Running {
            cancel_campaign_jobs_in(&mut tx, id, now).await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// Cancel a running campaign: its queued jobs are cancelled, its running jobs asked to stop.
    /// Returns the ids of the running jobs (so in-process workers can be told at once), or `None`
    /// if the campaign was not running.
    pub async fn cancel_campaign(&self, id: &str) -> Result<Option<Vec<String>>, StoreError> {
        let mut tx = self.begin_write().await?;
        let now = now_ms();
        let done = sqlx::query(
            "UPDATE campaigns SET status = 'cancelled', error = 'cancelled by request', updated_at = $1, finished_at = $2 \
             WHERE id = $3 AND status = 'running'",
        )
        .bind(now)
        .bind(now)
        .bind(id)
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() != 1 {
            tx.rollback().await?;
            return Ok(None);
        }
        let running = cancel_campaign_jobs_in(&mut tx, id, now).await?;
        tx.commit().await?;
        Ok(Some(running))
    }
}

async fn cancel_campaign_jobs_in(
    conn: &mut sqlx::AnyConnection,
    id: &str,
    now: i64,
) -> Result<Vec<String>, StoreError> {
    sqlx::query(
        "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, error = 'campaign ended', finished_at = $1, \
         updated_at = $2 WHERE campaign_id = $3 AND status = 'queued'",
    )
    .bind(now)
    .bind(now)
    .bind(id)
    .execute(&mut *conn)
    .await?;
    Ok(sqlx::query_scalar(
        "UPDATE jobs SET cancel_requested = 1, updated_at = $1 WHERE campaign_id = $2 AND status = 'running' RETURNING id",
    )
    .bind(now)
    .bind(id)
    .fetch_all(&mut *conn)
    .await?)
}
