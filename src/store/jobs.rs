//! The `jobs` and `runs` tables: submission (with idempotency keys), the claim, heartbeats,
//! fenced completion, cancellation and crash recovery.

use serde::Serialize;
use serde_json::Value;
use sqlx::Row;
use sqlx::any::AnyRow;

use super::Backend;

use super::{Store, StoreError, now_ms, parse_json};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    pub const ALL: [JobStatus; 5] = [
        JobStatus::Queued,
        JobStatus::Running,
        JobStatus::Succeeded,
        JobStatus::Failed,
        JobStatus::Cancelled,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            JobStatus::Queued => "queued",
            JobStatus::Running => "running",
            JobStatus::Succeeded => "succeeded",
            JobStatus::Failed => "failed",
            JobStatus::Cancelled => "cancelled",
        }
    }

    pub fn parse(s: &str) -> Option<JobStatus> {
        Self::ALL.into_iter().find(|k| k.as_str() == s)
    }

    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

/// A job to insert. `request_hash` identifies the request body for idempotency checks.
#[derive(Debug, Clone)]
pub struct NewJob {
    pub id: String,
    pub kind: String,
    pub spec: Value,
    pub input_hash: String,
    pub priority: i64,
    pub idempotency_key: Option<String>,
    pub request_hash: String,
    pub campaign_id: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct JobRow {
    #[serde(skip)]
    pub seq: i64,
    pub id: String,
    pub kind: String,
    #[serde(skip)]
    pub spec: Value,
    pub input_hash: String,
    pub status: JobStatus,
    pub priority: i64,
    pub progress: f64,
    pub attempt: i64,
    pub crash_count: i64,
    #[serde(skip)]
    pub lease_owner: Option<String>,
    #[serde(skip)]
    pub lease_expires_at: Option<i64>,
    pub cancel_requested: bool,
    #[serde(skip)]
    pub idempotency_key: Option<String>,
    #[serde(skip)]
    pub request_hash: String,
    pub campaign_id: Option<String>,
    pub error: Option<String>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub updated_at: i64,
}

/// The fence of a claimed job: every later write names all three.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lease {
    pub id: String,
    pub owner: String,
    pub attempt: i64,
}

#[derive(Debug, Clone)]
pub struct RunRow {
    pub job_id: String,
    pub result: Value,
    pub seed: Option<i64>,
    pub input_hash: Option<String>,
    pub engine_version: Option<String>,
    pub wall_time_s: f64,
    pub created_at: i64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatOutcome {
    /// The lease was renewed; `cancel_requested` mirrors the job's column.
    Held { cancel_requested: bool },
    /// The job is no longer ours (requeued after an expired lease, or finished elsewhere).
    Lost,
}

#[derive(Debug, Clone)]
pub enum CancelOutcome {
    /// The job was queued and is now cancelled; it will never start.
    Cancelled(JobRow),
    /// The job is running; its worker has been asked to stop.
    Requested(JobRow),
    /// The job had already finished; nothing changed.
    AlreadyFinished(JobRow),
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecoveryReport {
    pub requeued: u64,
    pub failed: u64,
    pub cancelled: u64,
}

#[derive(Debug, Clone, Default)]
pub struct JobFilter {
    pub status: Option<JobStatus>,
    pub kind: Option<String>,
    pub campaign_id: Option<String>,
}

fn job_from_row(row: &AnyRow) -> Result<JobRow, StoreError> {
    let status: String = row.try_get("status")?;
    let spec: String = row.try_get("spec")?;
    Ok(JobRow {
        seq: row.try_get("seq")?,
        id: row.try_get("id")?,
        kind: row.try_get("kind")?,
        spec: parse_json("jobs.spec", &spec)?,
        input_hash: row.try_get("input_hash")?,
        status: JobStatus::parse(&status).ok_or(StoreError::BadEnum {
            column: "jobs.status",
            value: status,
        })?,
        priority: row.try_get("priority")?,
        progress: row.try_get("progress")?,
        attempt: row.try_get("attempt")?,
        crash_count: row.try_get("crash_count")?,
        lease_owner: row.try_get("lease_owner")?,
        lease_expires_at: row.try_get("lease_expires_at")?,
        cancel_requested: row.try_get::<i64, _>("cancel_requested")? != 0,
        idempotency_key: row.try_get("idempotency_key")?,
        request_hash: row.try_get("request_hash")?,
        campaign_id: row.try_get("campaign_id")?,
        error: row.try_get("error")?,
        created_at: row.try_get("created_at")?,
        started_at: row.try_get("started_at")?,
        finished_at: row.try_get("finished_at")?,
        updated_at: row.try_get("updated_at")?,
    })
}

/// Which running jobs recovery takes back.
enum Cutoff {
    /// Every running job (start-up of the only process running jobs on its store).
    All,
    /// Those whose lease expired before this time.
    At(i64),
    /// Those whose lease has expired by the database's clock.
    DatabaseNow,
}

/// The database's clock in epoch milliseconds, as SQL: every lease is granted and reaped on it,
/// so on a fleet one machine's clock skew cannot reap a live job or keep a dead one (SQLite: the
/// one machine's clock; PostgreSQL: the server's, `clock_timestamp()` so that it moves within a
/// transaction).
pub fn db_now_sql(backend: Backend) -> &'static str {
    match backend {
        Backend::Sqlite => "CAST((julianday('now') - 2440587.5) * 86400000.0 AS INTEGER)",
        Backend::Postgres => "CAST(EXTRACT(EPOCH FROM clock_timestamp()) * 1000 AS BIGINT)",
    }
}

/// A boxed future that may move between threads.
pub type BoxFuture<'a, T> = std::pin::Pin<Box<dyn std::future::Future<Output = T> + Send + 'a>>;

/// A job's side effects at completion: given the open [`Completion`], store what the kind keeps
/// and return the result to store (a kind may add the ids of what it wrote). Called again from
/// the start when a completion is retried after a database error.
pub type Effects<'a> = dyn for<'c> Fn(&'c mut Completion) -> BoxFuture<'c, Result<Value, StoreError>>
    + Send
    + Sync
    + 'a;

/// `f` as [`Effects`] (a closure's higher-ranked signature is inferred only where one is
/// expected).
pub fn completion_effects<F>(f: F) -> F
where
    F: for<'c> Fn(&'c mut Completion) -> BoxFuture<'c, Result<Value, StoreError>> + Send + Sync,
{
    f
}

/// The open transaction of a fenced completion ([`Store::complete_job_with`]): what a kind's
/// side effects may read and write, committed with the job's result or not at all.
pub struct Completion {
    tx: sqlx::Transaction<'static, sqlx::Any>,
    backend: Backend,
    now: i64,
}

impl Completion {
    /// Whether parameter set `id` exists.
    pub async fn parameter_set_exists(&mut self, id: i64) -> Result<bool, StoreError> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM parameter_sets WHERE id = $1")
            .bind(id)
            .fetch_one(&mut *self.tx)
            .await?;
        Ok(n > 0)
    }

    /// The id of the newest version of the set called `name`.
    pub async fn latest_parameter_set_id(&mut self, name: &str) -> Result<Option<i64>, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT id FROM parameter_sets WHERE name = $1 ORDER BY version DESC LIMIT 1",
        )
        .bind(name)
        .fetch_optional(&mut *self.tx)
        .await?)
    }

    /// Store a new version of a parameter set; its id.
    pub async fn insert_parameter_set(
        &mut self,
        p: &super::NewParameterSet,
    ) -> Result<i64, StoreError> {
        super::params::insert_parameter_set_in(&mut self.tx, self.backend, p, self.now).await
    }
}

/// The one INSERT of a new, queued job (shared by [`Store::submit_job`] and campaign expansion).
macro_rules! insert_job_sql {
    () => {
        "INSERT INTO jobs (id, kind, spec, input_hash, status, priority, idempotency_key, request_hash, \
         campaign_id, created_at, updated_at) VALUES ($1, $2, $3, $4, 'queued', $5, $6, $7, $8, $9, $10)"
    };
}

/// Binds a [`NewJob`] to the placeholders of `insert_job_sql!`, in column order.
fn bind_new_job<'q>(
    query: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>>,
    job: &'q NewJob,
    now: i64,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>> {
    query
        .bind(&job.id)
        .bind(&job.kind)
        .bind(job.spec.to_string())
        .bind(&job.input_hash)
        .bind(job.priority)
        .bind(&job.idempotency_key)
        .bind(&job.request_hash)
        .bind(&job.campaign_id)
        .bind(now)
        .bind(now)
}

/// Insert one job inside an open transaction (shared with campaign transitions).
pub(super) async fn insert_job_in(
    conn: &mut sqlx::AnyConnection,
    job: &NewJob,
    now: i64,
) -> Result<(), StoreError> {
    bind_new_job(sqlx::query(insert_job_sql!()), job, now)
        .execute(&mut *conn)
        .await?;
    Ok(())
}

impl Store {
    /// Insert a job. With an idempotency key that was seen before, return the first job instead
    /// (`created == false`), or [`StoreError::IdempotencyConflict`] if the body differed or the
    /// key created a campaign (one key namespace across jobs and campaigns, schema 2).
    pub async fn submit_job(&self, job: &NewJob) -> Result<(JobRow, bool), StoreError> {
        let now = now_ms();
        let Some(key) = &job.idempotency_key else {
            // Without a key: one statement in autocommit mode (one round trip to the writer
            // connection, no explicit transaction) — the submission fast path.
            let row = bind_new_job(
                sqlx::query(concat!(insert_job_sql!(), " RETURNING *")),
                job,
                now,
            )
            .fetch_one(&self.pool)
            .await?;
            return Ok((job_from_row(&row)?, true));
        };
        // With a key: the key's row and the job in one `BEGIN IMMEDIATE` transaction, so two
        // racing requests with the same key — to /jobs or /campaigns — create one resource; the
        // loser reads the winner's key row.
        let mut tx = self.begin_write().await?;
        if let Some(seen) = super::seen_key(&mut tx, self.backend, key).await? {
            tx.rollback().await?;
            if seen.resource != "job" || seen.request_hash != job.request_hash {
                return Err(StoreError::IdempotencyConflict);
            }
            let row = self
                .job(&seen.resource_id)
                .await?
                .ok_or(StoreError::Database(sqlx::Error::RowNotFound))?;
            return Ok((row, false));
        }
        let row = bind_new_job(
            sqlx::query(concat!(insert_job_sql!(), " RETURNING *")),
            job,
            now,
        )
        .fetch_one(&mut *tx)
        .await?;
        super::record_key(&mut tx, key, "job", &job.id, &job.request_hash, now).await?;
        tx.commit().await?;
        Ok((job_from_row(&row)?, true))
    }

    pub async fn job(&self, id: &str) -> Result<Option<JobRow>, StoreError> {
        let row = sqlx::query("SELECT * FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.read)
            .await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Jobs matching `filter`, newest first, with the total count of matches.
    pub async fn list_jobs(
        &self,
        filter: &JobFilter,
        limit: i64,
        offset: i64,
    ) -> Result<(Vec<JobRow>, i64), StoreError> {
        // The WHERE clause names only the filters given (so SQLite can use its indexes), with
        // `$n` placeholders numbered in bind order.
        let mut clause = String::from(" WHERE 1 = 1");
        let mut binds: Vec<&str> = Vec::new();
        for (column, value) in [
            ("status", filter.status.map(JobStatus::as_str)),
            ("kind", filter.kind.as_deref()),
            ("campaign_id", filter.campaign_id.as_deref()),
        ] {
            if let Some(v) = value {
                binds.push(v);
                clause.push_str(&format!(" AND {column} = ${}", binds.len()));
            }
        }
        let count_sql = format!("SELECT COUNT(*) FROM jobs{clause}");
        let mut count = sqlx::query_scalar::<_, i64>(&count_sql);
        for v in &binds {
            count = count.bind(*v);
        }
        let total = count.fetch_one(&self.read).await?;
        let list_sql = format!(
            "SELECT * FROM jobs{clause} ORDER BY seq DESC LIMIT ${} OFFSET ${}",
            binds.len() + 1,
            binds.len() + 2
        );
        let mut list = sqlx::query(&list_sql);
        for v in &binds {
            list = list.bind(*v);
        }
        let rows = list.bind(limit).bind(offset).fetch_all(&self.read).await?;
        let jobs = rows
            .iter()
            .map(job_from_row)
            .collect::<Result<Vec<_>, _>>()?;
        Ok((jobs, total))
    }

    /// Claim the oldest queued job of the highest priority for `owner`, with a lease of
    /// `lease_ms` on the database's clock ([`db_now_sql`]); with `kinds`, only a job of one of
    /// those kinds. The attempt counter is incremented: it is the claim's fencing token.
    ///
    /// One statement on both back ends. SQLite runs it on the single writer connection, so it is
    /// atomic by construction. PostgreSQL's subquery takes `FOR UPDATE SKIP LOCKED`: concurrent
    /// claimers on other machines each lock a different queued row instead of queueing behind
    /// (or double-claiming) the same one.
    pub async fn claim_next(
        &self,
        owner: &str,
        lease_ms: i64,
        kinds: Option<&[String]>,
    ) -> Result<Option<JobRow>, StoreError> {
        let now = now_ms();
        let kinds = kinds.filter(|k| !k.is_empty());
        let kind_clause = kinds.map_or(String::new(), |k| {
            let list: Vec<String> = (0..k.len()).map(|i| format!("${}", i + 5)).collect();
            format!(" AND kind IN ({})", list.join(", "))
        });
        let lock = match self.backend {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE SKIP LOCKED",
        };
        let sql = format!(
            "UPDATE jobs SET status = 'running', attempt = attempt + 1, lease_owner = $1, lease_expires_at = {db_now} + $2, \
             progress = 0, started_at = COALESCE(started_at, $3), updated_at = $4 \
             WHERE seq = (SELECT seq FROM jobs WHERE status = 'queued'{kind_clause} \
             ORDER BY priority DESC, seq LIMIT 1{lock}) AND status = 'queued' RETURNING *",
            db_now = db_now_sql(self.backend)
        );
        let mut q = sqlx::query(&sql)
            .bind(owner)
            .bind(lease_ms)
            .bind(now)
            .bind(now);
        for k in kinds.unwrap_or_default() {
            q = q.bind(k.as_str());
        }
        let row = q.fetch_optional(&self.pool).await?;
        row.as_ref().map(job_from_row).transpose()
    }

    /// Renew the lease (`lease_ms` from now on the database's clock) and record progress (0–1).
    pub async fn heartbeat(
        &self,
        lease: &Lease,
        progress: f64,
        lease_ms: i64,
    ) -> Result<HeartbeatOutcome, StoreError> {
        let now = now_ms();
        let sql = format!(
            "UPDATE jobs SET progress = $1, lease_expires_at = {} + $2, updated_at = $3 \
             WHERE id = $4 AND lease_owner = $5 AND attempt = $6 AND status = 'running' RETURNING cancel_requested",
            db_now_sql(self.backend)
        );
        let flag: Option<i64> = sqlx::query_scalar(&sql)
            .bind(progress.clamp(0.0, 1.0))
            .bind(lease_ms)
            .bind(now)
            .bind(&lease.id)
            .bind(&lease.owner)
            .bind(lease.attempt)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match flag {
            Some(f) => HeartbeatOutcome::Held {
                cancel_requested: f != 0,
            },
            None => HeartbeatOutcome::Lost,
        })
    }

    /// Mark the job succeeded and store its result, in one transaction. `false` if the lease was lost.
    pub async fn complete_job(
        &self,
        lease: &Lease,
        result: &Value,
        wall_time_s: f64,
    ) -> Result<bool, StoreError> {
        let stored = completion_effects(move |_| {
            let r = result.clone();
            Box::pin(async move { Ok(r) })
        });
        self.complete_job_with(lease, wall_time_s, &stored).await
    }

    /// Mark the job succeeded, run `effects` — a kind's side effects (rows it stores with its
    /// result) — and store the result they return, all in the one transaction fenced on `lease`.
    /// A lost lease (`Ok(false)`) runs no effects; an error from the effects rolls everything
    /// back, so a killed, paused or failing completion leaves nothing behind and its rerun starts
    /// from the same store (docs/design.md, "Queue rules").
    pub async fn complete_job_with(
        &self,
        lease: &Lease,
        wall_time_s: f64,
        effects: &Effects<'_>,
    ) -> Result<bool, StoreError> {
        let tx = self.begin_write().await?;
        let now = now_ms();
        let mut c = Completion {
            tx,
            backend: self.backend,
            now,
        };
        let done = sqlx::query(
            "UPDATE jobs SET status = 'succeeded', progress = 1, error = NULL, lease_expires_at = NULL, \
             finished_at = $1, updated_at = $2 WHERE id = $3 AND lease_owner = $4 AND attempt = $5 AND status = 'running'",
        )
        .bind(now)
        .bind(now)
        .bind(&lease.id)
        .bind(&lease.owner)
        .bind(lease.attempt)
        .execute(&mut *c.tx)
        .await?;
        if done.rows_affected() != 1 {
            c.tx.rollback().await?;
            return Ok(false);
        }
        // On an error the transaction is dropped, which rolls it back.
        let result = effects(&mut c).await?;
        sqlx::query(
            "INSERT INTO runs (job_id, result, seed, input_hash, engine_version, wall_time_s, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(&lease.id)
        .bind(result.to_string())
        .bind(result.get("seed").and_then(Value::as_i64))
        .bind(result.get("input_hash").and_then(Value::as_str))
        .bind(result.get("engine_version").and_then(Value::as_str))
        .bind(wall_time_s)
        .bind(now)
        .execute(&mut *c.tx)
        .await?;
        c.tx.commit().await?;
        Ok(true)
    }

    /// The attempt failed after the run (its completion could not be stored): hand the job back
    /// to the queue with the reason, counted like a crash; at `max_crashes` it fails with it.
    /// `false` if the lease was lost.
    pub async fn retry_job(
        &self,
        lease: &Lease,
        reason: &str,
        max_crashes: i64,
    ) -> Result<bool, StoreError> {
        let now = now_ms();
        let done = sqlx::query(
            "UPDATE jobs SET status = CASE WHEN crash_count + 1 >= $1 THEN 'failed' ELSE 'queued' END, \
             crash_count = crash_count + 1, error = $2, lease_owner = NULL, lease_expires_at = NULL, progress = 0, \
             finished_at = CASE WHEN crash_count + 1 >= $3 THEN $4 ELSE NULL END, updated_at = $5 \
             WHERE id = $6 AND lease_owner = $7 AND attempt = $8 AND status = 'running'",
        )
        .bind(max_crashes)
        .bind(reason)
        .bind(max_crashes)
        .bind(now)
        .bind(now)
        .bind(&lease.id)
        .bind(&lease.owner)
        .bind(lease.attempt)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Finish the job as `failed` or `cancelled` with a reason. `false` if the lease was lost.
    pub async fn finish_job(
        &self,
        lease: &Lease,
        status: JobStatus,
        error: Option<&str>,
    ) -> Result<bool, StoreError> {
        self.end_running_job(lease, status, error, None).await
    }

    /// End a running job under its lease as `failed` or `cancelled`, with its reason and, when
    /// given, the typed failure ([`Store::fail_job`]); `false` if the lease was lost.
    pub(crate) async fn end_running_job(
        &self,
        lease: &Lease,
        status: JobStatus,
        error: Option<&str>,
        failure: Option<&super::JobFailure>,
    ) -> Result<bool, StoreError> {
        debug_assert!(matches!(status, JobStatus::Failed | JobStatus::Cancelled));
        let now = now_ms();
        let done = sqlx::query(
            "UPDATE jobs SET status = $1, error = $2, failure = COALESCE($3, failure), \
             lease_expires_at = NULL, finished_at = $4, updated_at = $5 \
             WHERE id = $6 AND lease_owner = $7 AND attempt = $8 AND status = 'running'",
        )
        .bind(status.as_str())
        .bind(error)
        .bind(failure.map(|f| f.to_column()))
        .bind(now)
        .bind(now)
        .bind(&lease.id)
        .bind(&lease.owner)
        .bind(lease.attempt)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Hand a running job back to the queue without counting a crash (graceful shutdown).
    pub async fn release_job(&self, lease: &Lease) -> Result<bool, StoreError> {
        let now = now_ms();
        let done = sqlx::query(
            "UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_at = NULL, progress = 0, \
             updated_at = $1 WHERE id = $2 AND lease_owner = $3 AND attempt = $4 AND status = 'running'",
        )
        .bind(now)
        .bind(&lease.id)
        .bind(&lease.owner)
        .bind(lease.attempt)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Cancel a job: a queued job is cancelled at once, a running one gets `cancel_requested`.
    pub async fn cancel_job(&self, id: &str) -> Result<Option<CancelOutcome>, StoreError> {
        let mut tx = self.begin_write().await?;
        let now = now_ms();
        let lock = match self.backend {
            Backend::Sqlite => "",
            Backend::Postgres => " FOR UPDATE",
        };
        let Some(row) = sqlx::query(&format!("SELECT * FROM jobs WHERE id = $1{lock}"))
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?
        else {
            tx.rollback().await?;
            return Ok(None);
        };
        let job = job_from_row(&row)?;
        let outcome = match job.status {
            JobStatus::Queued => {
                let row = sqlx::query(
                    "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, error = 'cancelled before it started', \
                     finished_at = $1, updated_at = $2 WHERE id = $3 AND status = 'queued' RETURNING *",
                )
                .bind(now)
                .bind(now)
                .bind(id)
                .fetch_one(&mut *tx)
                .await?;
                CancelOutcome::Cancelled(job_from_row(&row)?)
            }
            JobStatus::Running => {
                let row = sqlx::query(
                    "UPDATE jobs SET cancel_requested = 1, updated_at = $1 WHERE id = $2 AND status = 'running' RETURNING *",
                )
                .bind(now)
                .bind(id)
                .fetch_one(&mut *tx)
                .await?;
                CancelOutcome::Requested(job_from_row(&row)?)
            }
            _ => CancelOutcome::AlreadyFinished(job),
        };
        tx.commit().await?;
        Ok(Some(outcome))
    }

    /// Put back jobs whose worker died: every `running` job (at start-up, `expired_before = None`)
    /// or those whose lease expired before the given time. Each counts as a crash; a job at
    /// `max_crashes` fails with the reason, a job whose cancel was requested is cancelled.
    pub async fn recover_orphans(
        &self,
        max_crashes: i64,
        expired_before: Option<i64>,
    ) -> Result<RecoveryReport, StoreError> {
        self.recover_before(max_crashes, expired_before.map_or(Cutoff::All, Cutoff::At))
            .await
    }

    /// Put back the jobs whose lease has expired by the database's clock — the lease reaper of
    /// every process on a shared store, whatever its own clock says (leases are granted on the
    /// same clock by [`Store::claim_next`] and [`Store::heartbeat`]).
    pub async fn recover_expired(&self, max_crashes: i64) -> Result<RecoveryReport, StoreError> {
        self.recover_before(max_crashes, Cutoff::DatabaseNow).await
    }

    /// The database's clock in epoch milliseconds.
    pub async fn db_now_ms(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar(&format!("SELECT {}", db_now_sql(self.backend)))
                .fetch_one(&self.pool)
                .await?,
        )
    }

    async fn recover_before(
        &self,
        max_crashes: i64,
        cutoff: Cutoff,
    ) -> Result<RecoveryReport, StoreError> {
        let mut tx = self.begin_write().await?;
        let now = now_ms();
        let cutoff = match cutoff {
            Cutoff::All => i64::MAX,
            Cutoff::At(t) => t,
            Cutoff::DatabaseNow => {
                sqlx::query_scalar(&format!("SELECT {}", db_now_sql(self.backend)))
                    .fetch_one(&mut *tx)
                    .await?
            }
        };
        // `$n` is the cutoff's placeholder in each statement.
        let orphan = |n: usize| {
            format!("status = 'running' AND (lease_expires_at IS NULL OR lease_expires_at < ${n})")
        };
        let cancelled = sqlx::query(&format!(
            "UPDATE jobs SET status = 'cancelled', crash_count = crash_count + 1, lease_expires_at = NULL, \
             error = 'cancelled (its worker stopped)', finished_at = $1, updated_at = $2 WHERE {} AND cancel_requested = 1",
            orphan(3)
        ))
        .bind(now)
        .bind(now)
        .bind(cutoff)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let failed = sqlx::query(&format!(
            "UPDATE jobs SET status = 'failed', crash_count = crash_count + 1, lease_expires_at = NULL, \
             error = 'the worker running this job crashed ' || (crash_count + 1) || ' times (cap ' || $1 || ')', \
             finished_at = $2, updated_at = $3 WHERE {} AND crash_count + 1 >= $5",
            orphan(4)
        ))
        .bind(max_crashes)
        .bind(now)
        .bind(now)
        .bind(cutoff)
        .bind(max_crashes)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let requeued = sqlx::query(&format!(
            "UPDATE jobs SET status = 'queued', crash_count = crash_count + 1, lease_owner = NULL, \
             lease_expires_at = NULL, progress = 0, updated_at = $1 WHERE {}",
            orphan(2)
        ))
        .bind(now)
        .bind(cutoff)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(RecoveryReport {
            requeued,
            failed,
            cancelled,
        })
    }

    pub async fn run(&self, job_id: &str) -> Result<Option<RunRow>, StoreError> {
        let row = sqlx::query("SELECT * FROM runs WHERE job_id = $1")
            .bind(job_id)
            .fetch_optional(&self.read)
            .await?;
        row.map(|row| {
            let result: String = row.try_get("result")?;
            Ok(RunRow {
                job_id: row.try_get("job_id")?,
                result: parse_json("runs.result", &result)?,
                seed: row.try_get("seed")?,
                input_hash: row.try_get("input_hash")?,
                engine_version: row.try_get("engine_version")?,
                wall_time_s: row.try_get("wall_time_s")?,
                created_at: row.try_get("created_at")?,
            })
        })
        .transpose()
    }

    /// Number of jobs in each state and kind (for `/metrics`).
    pub async fn job_counts(&self) -> Result<Vec<(String, JobStatus, i64)>, StoreError> {
        let rows = sqlx::query("SELECT kind, status, COUNT(*) AS n FROM jobs GROUP BY kind, status ORDER BY kind, status")
            .fetch_all(&self.read)
            .await?;
        rows.iter()
            .map(|r| {
                let status: String = r.try_get("status")?;
                let s = JobStatus::parse(&status).ok_or(StoreError::BadEnum {
                    column: "jobs.status",
                    value: status,
                })?;
                Ok((r.try_get("kind")?, s, r.try_get("n")?))
            })
            .collect()
    }

    /// Jobs waiting for a worker (the admission cap, `/metrics`).
    pub async fn queued_count(&self) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE status = 'queued'")
                .fetch_one(&self.read)
                .await?,
        )
    }

    /// Total rows in `jobs` (tests check that rejected payloads wrote nothing).
    pub async fn job_total(&self) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM jobs")
            .fetch_one(&self.read)
            .await?)
    }
}
