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
//!   last commits.

mod campaigns;
mod jobs;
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
    pool: SqlitePool,
}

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
            .max_connections(opts.max_connections.max(1))
            .connect_with(connect)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Store { pool })
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// A trivial query, for `/health`.
    pub async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }
}

/// Milliseconds since the Unix epoch (the unit of every timestamp column).
pub fn now_ms() -> i64 {
    chrono::Utc::now().timestamp_millis()
}

fn parse_json(column: &'static str, text: &str) -> Result<serde_json::Value, StoreError> {
    serde_json::from_str(text).map_err(|source| StoreError::Json { column, source })
}
