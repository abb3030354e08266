//! Persistence for the job server: jobs and their results (`runs`), campaigns with their design
//! points (`doe_runs`) and fits, versioned parameter sets with lineage, measurements, API tokens
//! and role leases — all behind the one [`Store`] type, with two back ends ([`Backend`]): an
//! embedded SQLite file (the default) and a PostgreSQL server shared by a fleet of workers.
//!
//! Both back ends go through sqlx's `Any` driver with one set of SQL (`$n` placeholders,
//! `RETURNING`, `ON CONFLICT`, which both engines speak); the few statements that must differ
//! branch on [`Backend`]: how a write transaction starts, `FOR UPDATE SKIP LOCKED` in the claim,
//! `FOR UPDATE` and advisory locks where a transaction reads before it writes. Each back end has
//! its own migrations (`migrations/`, `migrations/postgres/`) with the same tables and column
//! types that read back as the same Rust types; JSON is stored as serde_json text on both, so a
//! result reads back bit for bit.
//!
//! Invariants the methods keep (docs/design.md, "Queue rules"), on both back ends:
//! - every job state change after the claim is fenced on `(id, lease_owner, attempt)` ([`Lease`]);
//!   a stale worker's write changes nothing and reports `false`;
//! - a claim is one `UPDATE … WHERE seq = (SELECT … LIMIT 1)`: atomic on SQLite's single writer
//!   connection, and `FOR UPDATE SKIP LOCKED` on PostgreSQL, so concurrent claimers on any number
//!   of machines never take the same job;
//! - SQLite: claims, completions and campaign transitions run in `BEGIN IMMEDIATE` transactions,
//!   so two writers never interleave a read-then-write. PostgreSQL (read committed): every
//!   conditional `UPDATE` re-checks its `WHERE` on the latest row version after waiting for a
//!   concurrent writer's lock, a read-then-write locks the row (`FOR UPDATE`), and a
//!   read-then-insert of a row that does not exist yet (an idempotency key, a parameter set's next
//!   version) serialises on a transaction-scoped advisory lock;
//! - a job's result row is inserted in the same transaction that marks the job `succeeded`, and a
//!   `succeeded` job is never claimed again: a stored result is never recomputed;
//! - exactly one process drives campaigns: it holds the `campaign_driver` role lease
//!   ([`Store::hold_role`]), which another process takes over once it expires;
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
//! Measured effect on the submission benchmark: docs/perf/submission.md.

mod campaigns;
mod failure;
mod jobs;
mod listing;
mod params;
mod roles;
mod tokens;

use std::time::Duration;

use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::sqlite::SqliteConnectOptions;
use sqlx::{Any, AnyPool, ConnectOptions, Executor, Transaction};
use thiserror::Error;

pub use campaigns::{
    CampaignAdvance, CampaignRow, CampaignStage, CampaignStatus, DoeRunRow, DoeStage, NewCampaign,
    NewDoeRun,
};
pub use failure::JobFailure;
pub use jobs::{
    BoxFuture, CancelOutcome, Completion, Effects, HeartbeatOutcome, JobFilter, JobRow, JobStatus,
    Lease, NewJob, RecoveryReport, RunRow, completion_effects,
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
    /// `--db` / `server.database_url` names a database this build cannot open.
    #[error("database URL {url:?}: {reason}")]
    BadUrl { url: String, reason: String },
}

/// Which database engine a [`Store`] talks to. The SQL is shared (`$n` placeholders, `RETURNING`,
/// `ON CONFLICT`, which both engines accept); the few statements that differ (how a write
/// transaction starts, `FOR UPDATE SKIP LOCKED` in the claim, advisory locks) branch on this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// An embedded file: one machine, one writer connection (see the module header).
    Sqlite,
    /// A PostgreSQL server shared by the API server and any number of `demcal worker`s.
    Postgres,
}

impl Backend {
    /// The back end a URL names: `postgres://` or `postgresql://` is PostgreSQL, everything else
    /// (a plain path, `sqlite:`) SQLite.
    pub fn of_url(url: &str) -> Backend {
        if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            Backend::Postgres
        } else {
            Backend::Sqlite
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Sqlite => "sqlite",
            Backend::Postgres => "postgres",
        }
    }
}

/// Connection settings of the store.
#[derive(Debug, Clone)]
pub struct StoreOptions {
    /// A plain file path (`./demcal.db`), a sqlx SQLite URL (`sqlite://path?mode=rwc`,
    /// `sqlite::memory:`) or a PostgreSQL URL (`postgres://user@host:5432/db`).
    pub url: String,
    /// Connections of the read pool (SQLite; the write side always has exactly one), or of the one
    /// pool (PostgreSQL, where readers and writers share it).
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
    /// The writer: for SQLite the single writer connection (every `INSERT`/`UPDATE` and every
    /// `BEGIN IMMEDIATE`), for PostgreSQL the one pool.
    pool: AnyPool,
    /// Read-only queries (the same pool as `pool` for an in-memory SQLite database, which a second
    /// pool would not share, and for PostgreSQL).
    read: AnyPool,
    backend: Backend,
    /// The URL it was opened with (a PostgreSQL listener opens its own connection from it).
    url: String,
}

/// Period of the background WAL checkpoint (see the module header).
pub const CHECKPOINT_EVERY: Duration = Duration::from_secs(2);

static SQLITE_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations");
static POSTGRES_MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations/postgres");

impl Store {
    /// Open (creating a SQLite file if needed) and apply the migrations of the URL's back end.
    pub async fn open(opts: &StoreOptions) -> Result<Store, StoreError> {
        sqlx::any::install_default_drivers();
        match Backend::of_url(&opts.url) {
            Backend::Sqlite => Self::open_sqlite(opts).await,
            Backend::Postgres => Self::open_postgres(opts).await,
        }
    }

    async fn open_sqlite(opts: &StoreOptions) -> Result<Store, StoreError> {
        // The Any driver connects from a URL; a plain path becomes one through sqlx's own encoder
        // (percent-encoding, `mode=rwc` to create the file).
        let url = if opts.url.starts_with("sqlite:") {
            opts.url.clone()
        } else {
            SqliteConnectOptions::new()
                .filename(&opts.url)
                .create_if_missing(true)
                .to_url_lossy()
                .to_string()
        };
        let url = if url.contains(":memory:") || url.contains("mode=") {
            url
        } else if url.contains('?') {
            format!("{url}&mode=rwc")
        } else {
            format!("{url}?mode=rwc")
        };
        let connect: AnyConnectOptions =
            url.parse().map_err(|e: sqlx::Error| StoreError::BadUrl {
                url: opts.url.clone(),
                reason: e.to_string(),
            })?;
        let busy_ms = opts.busy_timeout.as_millis();
        let pragmas = format!(
            "PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL; \
             PRAGMA busy_timeout = {busy_ms}; PRAGMA foreign_keys = ON;"
        );
        let writer_pragmas = format!("{pragmas} PRAGMA wal_autocheckpoint = 0;");
        let pool = AnyPoolOptions::new()
            .max_connections(1)
            .after_connect(move |conn, _| {
                let sql = writer_pragmas.clone();
                Box::pin(async move {
                    conn.execute(sql.as_str()).await?;
                    Ok(())
                })
            })
            .connect_with(connect.clone())
            .await?;
        SQLITE_MIGRATOR.run(&pool).await?;
        let in_memory = opts.url.contains(":memory:") || opts.url.contains("mode=memory");
        let read = if in_memory {
            pool.clone()
        } else {
            AnyPoolOptions::new()
                .max_connections(opts.max_connections.max(1))
                .after_connect(move |conn, _| {
                    let sql = pragmas.clone();
                    Box::pin(async move {
                        conn.execute(sql.as_str()).await?;
                        Ok(())
                    })
                })
                .connect_with(connect)
                .await?
        };
        if !in_memory {
            tokio::spawn(checkpoint_loop(read.clone()));
        }
        Ok(Store {
            pool,
            read,
            backend: Backend::Sqlite,
            url: opts.url.clone(),
        })
    }

    /// PostgreSQL: one pool for reads and writes (the server orders concurrent writers with row
    /// locks, so the single-writer arrangement of SQLite is not needed). Migrations take
    /// PostgreSQL's advisory lock, so a fleet starting at once applies them once.
    async fn open_postgres(opts: &StoreOptions) -> Result<Store, StoreError> {
        let connect: AnyConnectOptions =
            opts.url
                .parse()
                .map_err(|e: sqlx::Error| StoreError::BadUrl {
                    url: opts.url.clone(),
                    reason: e.to_string(),
                })?;
        let pool = AnyPoolOptions::new()
            .max_connections(opts.max_connections.max(2))
            .acquire_timeout(opts.busy_timeout)
            .connect_with(connect)
            .await?;
        POSTGRES_MIGRATOR.run(&pool).await?;
        Ok(Store {
            read: pool.clone(),
            pool,
            backend: Backend::Postgres,
            url: opts.url.clone(),
        })
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The URL the store was opened with.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Start a write transaction. SQLite: `BEGIN IMMEDIATE` takes the write lock up front, so a
    /// read-then-write never interleaves with another writer. PostgreSQL: a plain (read committed)
    /// transaction; the statements that read before they write lock what they read (`FOR UPDATE`,
    /// advisory locks) or re-check their condition in the `UPDATE`'s `WHERE`.
    pub(crate) async fn begin_write(&self) -> Result<Transaction<'static, Any>, StoreError> {
        Ok(match self.backend {
            Backend::Sqlite => self.pool.begin_with("BEGIN IMMEDIATE").await?,
            Backend::Postgres => self.pool.begin().await?,
        })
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
async fn checkpoint_loop(read: AnyPool) {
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

/// Milliseconds since the Unix epoch (the unit of every timestamp column), on this machine's
/// clock. Leases never use it: they are granted and reaped on the database's clock
/// ([`Store::recover_expired`]).
pub fn now_ms() -> i64 {
    chrono::Utc::now().timestamp_millis()
        + LOCAL_CLOCK_SKEW_MS.load(std::sync::atomic::Ordering::Relaxed)
}

static LOCAL_CLOCK_SKEW_MS: std::sync::atomic::AtomicI64 = std::sync::atomic::AtomicI64::new(0);

/// Fault injection for tests of a fleet with skewed clocks: [`now_ms`] runs `skew_ms` ahead
/// (negative: behind) in this process from now on.
#[doc(hidden)]
pub fn skew_local_clock_for_tests(skew_ms: i64) {
    LOCAL_CLOCK_SKEW_MS.store(skew_ms, std::sync::atomic::Ordering::Relaxed);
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
///
/// On PostgreSQL the transaction first takes an advisory lock on the key, so two racing requests
/// with one key serialise here (SQLite's `BEGIN IMMEDIATE` already did) and the second sees the
/// first's key row instead of failing on the unique index.
pub(crate) async fn seen_key(
    conn: &mut sqlx::AnyConnection,
    backend: Backend,
    key: &str,
) -> Result<Option<SeenKey>, StoreError> {
    use sqlx::Row;
    lock_in_tx(conn, backend, "idempotency", key).await?;
    let row = sqlx::query(
        "SELECT resource, resource_id, request_hash FROM idempotency_keys WHERE key = $1",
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
    conn: &mut sqlx::AnyConnection,
    key: &str,
    resource: &str,
    id: &str,
    request_hash: &str,
    now: i64,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO idempotency_keys (key, resource, resource_id, request_hash, created_at) \
         VALUES ($1, $2, $3, $4, $5)",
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

/// PostgreSQL: a transaction-scoped advisory lock on `(scope, name)`, released at commit or
/// rollback; serialises read-then-insert sequences that no row lock covers (a row that does not
/// exist yet cannot be locked). SQLite: nothing to do, the transaction holds the write lock.
pub(crate) async fn lock_in_tx(
    conn: &mut sqlx::AnyConnection,
    backend: Backend,
    scope: &str,
    name: &str,
) -> Result<(), StoreError> {
    if backend == Backend::Postgres {
        sqlx::query("SELECT pg_advisory_xact_lock(hashtext($1), hashtext($2))")
            .bind(scope)
            .bind(name)
            .execute(&mut *conn)
            .await?;
    }
    Ok(())
}
