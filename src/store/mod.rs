//! Persistence for the job server: jobs and their results (`runs`), campaigns with their design
//! points (`doe_runs`) and fits, versioned parameter sets with lineage, measurements and API
//! tokens — all behind the one [`Store`] type so that a PostgreSQL back end can follow with the same
//! methods.
//!
//! Invariants the methods keep (design.md, "Queue rules"):
//! - every job state change after the claim is fenced on `(id, lease_owner, attempt)` ([`Lease`]);
//!   a stale worker's write changes nothing and reports `false`;
//! - claims, completions and campaign transitions run in `BEGIN IMMEDIATE` transactions, so two
//!   writers never interleave a read-then-write;
//! - a job's result row is inserted in the same transaction that marks the job `succeeded`, and a
//!   `succeeded` job is never claimed again: a stored result is never recomputed;
//! - SQLite runs in WAL mode with a busy timeout; `synchronous = NORMAL` keeps every committed
//!   transaction across a process crash (SIGKILL) — only an OS crash or power loss can drop the
//!   last commits;
//! - one writer connection: SQLite admits one writer at a time anyway, and several writer
//!   connections contend through SQLite's busy handler, which *sleeps* (1, 2, 5, 10 … 100 ms
//!   steps) instead of queueing. With a single writer connection, writes wait in sqlx's fair
//!   async queue and are served in order the moment the previous commit ends; reads (plain
//!   `SELECT`s) use a separate pool of connections and never wait for writes (WAL readers see the
//!   last committed snapshot);
//! - checkpoints off the write path: SQLite's automatic checkpoint runs inside the commit that
//!   crosses 1000 WAL pages and fsyncs the WAL and the database there — measured on this disk
//!   at 4 ms typical and > 100 ms at worst, which every queued writer waits out. The writer
//!   connection therefore has `wal_autocheckpoint = 0` and a background task runs
//!   `PRAGMA wal_checkpoint(PASSIVE)` on a read connection every [`CHECKPOINT_EVERY`]; a passive
//!   checkpoint never blocks the writer. Durability is unchanged: a commit is in the WAL whether
//!   or not it has been checkpointed.
//!
//! Measured effect on the submission benchmark: README, "Submission throughput".

mod campaigns;
mod jobs;
mod listing;
mod params;
mod tokens;

use std::str::FromStr;
use std::time::Duration;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use thiserror::Error;

pub use campaigns::{
    CampaignAdvance, CampaignRow, CampaignStage, CampaignStatus, DoeRunRow, DoeStage, NewCampaign,
    NewDoeRun,
};
pub use jobs::{
    CancelOutcome, HeartbeatOutcome, JobFilter, JobRow, JobStatus, Lease, NewJob, RecoveryReport,
    RunRow,
};
pub use listing::{CampaignBrief, JobBrief, RunCounts};
pub use params::{MeasurementRow, NewMeasurement, NewParameterSet, ParameterSetRow};
pub use tokens::{Role, TokenRow};

#[derive(Debug, Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration: {0}")]
    Migration(#[from] sqlx::migrate::MigrateError),
    /// A stored JSON column did not parse (the database was edited by hand or is corrupt).
    #[error("stored JSON in {column}: {source}")]
    Json {
        column: &'static str,
        source: serde_json::Error,
    },
    /// The idempotency key was used before with a different request body.
    #[error("idempotency key reused with a different request")]
    IdempotencyConflict,
    #[error("unknown value {value:?} in column {column}")]
    BadEnum { column: &'static str, value: String },
}

/// Connection settings of the store.
#[derive(Debug, Clone)]
pub struct StoreOptions {
    /// A plain file path (`./demcal.db`) or a sqlx URL (`sqlite://path?mode=rwc`, `sqlite::memory:`).
    pub url: String,
    /// Connections of the read pool (the write side always has exactly one).
    pub max_connections: u32,
    pub busy_timeout: Duration,
}

impl StoreOptions {
    pub fn new(url: impl Into<String>) -> Self {
        StoreOptions {
            url: url.into(),
            max_connections: 8,
            busy_timeout: Duration::from_secs(10),
        }
    }
}

/// The database handle shared by the API, the worker pool and the campaign driver (cheap to clone).
#[derive(Clone)]
pub struct Store {
    /// The single writer connection: every `INSERT`/`UPDATE` and every `BEGIN IMMEDIATE`.
    pool: SqlitePool,
    /// Read-only queries (the same pool as `pool` for an in-memory database, which a second pool
    /// would not share).
    read: SqlitePool,
}

/// Period of the background WAL checkpoint (see the module header).
pub const CHECKPOINT_EVERY: Duration = Duration::from_secs(2);

static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations");

impl Store {
    /// Open (creating the file if needed) and apply the migrations.
    pub async fn open(opts: &StoreOptions) -> Result<Store, StoreError> {
        let base = if opts.url.starts_with("sqlite:") {
            SqliteConnectOptions::from_str(&opts.url)?
        } else {
            SqliteConnectOptions::new().filename(&opts.url)
        };
        let connect = base
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(opts.busy_timeout)
            .foreign_keys(true);
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(connect.clone().pragma("wal_autocheckpoint", "0"))
            .await?;
        MIGRATOR.run(&pool).await?;
        let in_memory = opts.url.contains(":memory:") || opts.url.contains("mode=memory");
        let read = if in_memory {
            pool.clone()
        } else {
            SqlitePoolOptions::new()
                .max_connections(opts.max_connections.max(1))
                .connect_with(connect)
                .await?
        };
        if !in_memory {
            tokio::spawn(checkpoint_loop(read.clone()));
        }
        Ok(Store { pool, read })
    }

    pub async fn close(&self) {
        self.read.close().await;
        self.pool.close().await;
    }

    /// A trivial query, for `/health`.
    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.read).await?;
        Ok(())
    }
}

/// Passive WAL checkpoints until the store is closed (see the module header).
async fn checkpoint_loop(read: SqlitePool) {
    loop {
        tokio::time::sleep(CHECKPOINT_EVERY).await;
        if read.is_closed() {
            return;
        }
        if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&read)
            .await
        {
            if read.is_closed() {
                return;
            }
            tracing::warn!(error = %e, "WAL checkpoint failed; retrying later");
        }
    }
}

/// Milliseconds since the Unix epoch (the unit of every timestamp column).
pub fn now_ms() -> i64 {
    chrono::Utc::now().timestamp_millis()
}

fn parse_json(column: &'static str, text: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(|source| StoreError::Json { column, source })
}

/// A key of the one Idempotency-Key namespace (table `idempotency_keys`, schema 2).
pub(crate) struct SeenKey {
    pub resource: String,
    pub resource_id: String,
    pub request_hash: String,
}

/// The resource `key` created, read inside the caller's write transaction.
pub(crate) async fn seen_key(
    conn: &mut sqlx::SqliteConnection,
    key: &str,
) -> Result<Option<SeenKey>, StoreError> {
    use sqlx::Row;
    let row = sqlx::query(
        "SELECT resource, resource_id, request_hash FROM idempotency_keys WHERE key = ?",
    )
    .bind(key)
    .fetch_optional(&mut *conn)
    .await?;
    row.map(|r| {
        Ok(SeenKey {
            resource: r.try_get("resource")?,
            resource_id: r.try_get("resource_id")?,
            request_hash: r.try_get("request_hash")?,
        })
    })
    .transpose()
}

/// Record that `key` created `resource` `id`, in the transaction that creates it.
pub(crate) async fn record_key(
    conn: &mut sqlx::SqliteConnection,
    key: &str,
    resource: &str,
    id: &str,
    request_hash: &str,
    now: i64,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO idempotency_keys (key, resource, resource_id, request_hash, created_at) \
         VALUES (?, ?, ?, ?, ?)",
    )
    .bind(key)
    .bind(resource)
    .bind(id)
    .bind(request_hash)
    .bind(now)
    .execute(&mut *conn)
    .await?;
    Ok(())
}
