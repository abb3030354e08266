//! The persistent queue and its worker pool, bridging tokio (claims, heartbeats, store writes) and
//! a dedicated rayon pool (the simulations).
//!
//! Invariants (docs/design.md, "Queue rules"):
//! - one tokio task per worker slot claims a job, hands the simulation to the rayon pool and then
//!   only waits: the tokio runtime never runs simulation code;
//! - while a job runs its slot renews the lease and writes progress every `heartbeat` — a tokio
//!   timer, so a busy simulation thread cannot starve it;
//! - every write after the claim is fenced on the claim's [`Lease`]; a worker that lost its lease
//!   stops the simulation and writes nothing;
//! - a panic inside a simulation is caught at the job boundary and fails that job only;
//! - cancel: a queued job is cancelled in the store and never starts; a running job gets its
//!   [`RunContext`] cancel flag set at once (in this process) or at its next heartbeat (from the
//!   store's `cancel_requested`), and stops at the experiment's next progress check;
//! - shutdown: slots stop claiming, running simulations are stopped and their jobs handed back to
//!   the queue uncounted; jobs left `running` by a crash are requeued at start-up
//!   ([`Queue::recover`]), counting a crash, up to `max_crashes`.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use tokio::sync::{Notify, oneshot, watch};
use tokio::task::JoinHandle;
use tracing::{error, info, warn};

use super::kinds::{ErasedKind, LabError, ParsedJob, RunContext};
use super::metrics::Metrics;
use super::registry::Registry;
use super::submission::CheckedJob;
use crate::store::{
    CancelOutcome, JobFailure, JobRow, JobStatus, Lease, NewJob, RecoveryReport, Store, StoreError,
};

/// A simulation's outcome — the spec as its kind parsed it with the result, or the kind's error;
/// a panic becomes the outer `Err` — and its wall time in s.
type RunOutcome = (
    Result<Result<(Arc<dyn ParsedJob>, Value), LabError>, String>,
    f64,
);

/// Worker-pool settings (`[queue]` in `configs/default.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QueueConfig {
    /// Concurrent simulations (rayon threads); 0 = number of cores.
    pub workers: usize,
    /// Threads each simulation may use inside itself (`RunContext::threads`).
    pub threads_per_job: usize,
    /// Lease length; a job whose lease is not renewed for this long goes back to the queue.
    pub lease_ms: u64,
    /// Heartbeat (lease renewal + progress write) period; well under `lease_ms` and ≤ 2 s.
    pub heartbeat_ms: u64,
    /// How often idle slots look for work without a wake-up.
    pub poll_ms: u64,
    /// Crashes of the process while running a job before the job is failed.
    pub max_crashes: i64,
    /// Run simulations in this process (`serve`). `false` (`serve --no-local-workers`) keeps only
    /// the API, the lease reaper and the campaign driver, in front of a fleet of `demcal worker`s.
    pub local_workers: bool,
    /// OS nice value (0–19) of the simulation threads. The simulations are pure CPU and would
    /// otherwise share every core equally with the tokio threads that answer HTTP and write to
    /// SQLite; on a machine with as many busy simulations as cores the request threads then wait
    /// a full scheduler slice (several ms) for a core. At nice 10 the Linux CFS weight of a
    /// simulation thread is 110 against 1024 for a request thread, so a request gets a core
    /// almost at once and the simulations still use every idle cycle. 0 turns this off.
    pub sim_nice: i32,
}

impl Default for QueueConfig {
    fn default() -> Self {
        QueueConfig {
            workers: 0,
            threads_per_job: 1,
            lease_ms: 30_000,
            heartbeat_ms: 500,
            poll_ms: 500,
            max_crashes: 3,
            local_workers: true,
            sim_nice: 10,
        }
    }
}

impl QueueConfig {
    pub fn worker_count(&self) -> usize {
        if self.workers == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.workers
        }
    }
}

/// How a process takes part in the queue. `serve` uses [`Shape::of_config`]; `demcal worker`
/// runs one slot on a pool of `--threads` threads, optionally restricted to some kinds.
#[derive(Debug, Clone)]
pub struct Shape {
    /// Worker slots: jobs this process runs at once (0 = none, an API-only server).
    pub slots: usize,
    /// Threads of the rayon pool the simulations run on.
    pub pool_threads: usize,
    /// Claim only jobs of these kinds (`None` = any kind).
    pub kinds: Option<Vec<String>>,
    /// This process is the only one that runs jobs on its store (a `serve` with local workers);
    /// only then may start-up recovery take back jobs whose lease has not yet expired.
    pub exclusive: bool,
}

impl Shape {
    pub fn of_config(config: &QueueConfig) -> Shape {
        let n = config.worker_count();
        Shape {
            slots: if config.local_workers { n } else { 0 },
            pool_threads: n,
            kinds: None,
            exclusive: config.local_workers,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("could not start the simulation thread pool: {0}")]
    Pool(String),
}

/// Give the calling thread the nice value `nice` (threads it starts inherit it). Linux keeps the
/// nice value per thread, so this leaves the tokio threads alone. Best effort: raising one's own
/// nice value needs no privilege, and a failure only costs latency, so it is logged, not fatal.
fn lower_thread_priority(nice: i32) {
    if nice <= 0 {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        // SAFETY: gettid and setpriority take plain integers and touch no memory of ours.
        let rc = unsafe {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            libc::setpriority(libc::PRIO_PROCESS, tid, nice)
        };
        if rc != 0 {
            warn!(nice, error = %std::io::Error::last_os_error(), "could not lower the simulation thread's priority");
        }
    }
}

/// The queue shared by the API, the worker slots and the campaign driver.
pub struct Queue {
    pub store: Store,
    pub registry: Arc<Registry>,
    pub config: QueueConfig,
    pub metrics: Arc<Metrics>,
    /// Wakes one idle worker slot when a job is queued.
    wake: Notify,
    /// Wakes the campaign driver when a campaign's job finished.
    pub campaign_wake: Notify,
    /// Cancel flags of the jobs running in this process, by job id.
    running: Mutex<HashMap<String, Arc<AtomicBool>>>,
    pool: rayon::ThreadPool,
    /// Distinguishes this process's lease owners from an earlier process's.
    instance: String,
    shape: Shape,
    /// Jobs running in this process now.
    busy: AtomicUsize,
    /// When this process last had a job running (ms since the epoch), for `--exit-when-idle`.
    last_busy_ms: AtomicI64,
}

impl Queue {
    pub fn new(
        store: Store,
        registry: Registry,
        config: QueueConfig,
    ) -> Result<Arc<Queue>, QueueError> {
        let shape = Shape::of_config(&config);
        Self::with_shape(store, registry, config, shape)
    }

    pub fn with_shape(
        store: Store,
        registry: Registry,
        config: QueueConfig,
        shape: Shape,
    ) -> Result<Arc<Queue>, QueueError> {
        let nice = config.sim_nice.clamp(0, 19);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(shape.pool_threads.max(1))
            .thread_name(|i| format!("demcal-sim-{i}"))
            .start_handler(move |_| lower_thread_priority(nice))
            .build()
            .map_err(|e| QueueError::Pool(e.to_string()))?;
        Ok(Arc::new(Queue {
            store,
            registry: Arc::new(registry),
            config,
            metrics: Arc::new(Metrics::default()),
            wake: Notify::new(),
            campaign_wake: Notify::new(),
            running: Mutex::new(HashMap::new()),
            pool,
            instance: uuid::Uuid::new_v4().simple().to_string()[..12].to_string(),
            shape,
            busy: AtomicUsize::new(0),
            last_busy_ms: AtomicI64::new(crate::store::now_ms()),
        }))
    }

    /// This process's name in lease owners (`<instance>-<slot>`) and role leases.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// Worker slots running simulations in this process (0 for an API-only server).
    pub fn local_slots(&self) -> usize {
        self.shape.slots
    }

    /// Milliseconds this process has had no job running (0 while one runs).
    pub fn idle_ms(&self) -> i64 {
        if self.busy.load(Ordering::SeqCst) > 0 {
            0
        } else {
            crate::store::now_ms() - self.last_busy_ms.load(Ordering::SeqCst)
        }
    }

    /// At start-up: jobs a crash left `running` go back to the queue (or fail at the cap).
    ///
    /// A server running its own workers on an embedded SQLite file is the only process that can
    /// have been running them, so every `running` job is an orphan of its previous life. On a
    /// shared PostgreSQL store, for an API-only server or for a `demcal worker`, other live
    /// processes may hold leases, so only jobs whose lease has expired are taken back.
    pub async fn recover(&self) -> Result<RecoveryReport, StoreError> {
        let sole_runner =
            self.store.backend() == crate::store::Backend::Sqlite && self.shape.exclusive;
        let report = if sole_runner {
            self.store
                .recover_orphans(self.config.max_crashes, None)
                .await?
        } else {
            self.store.recover_expired(self.config.max_crashes).await?
        };
        if report != RecoveryReport::default() {
            warn!(
                requeued = report.requeued,
                failed = report.failed,
                cancelled = report.cancelled,
                "recovered jobs left running by a crash"
            );
        }
        Ok(report)
    }

    /// Store a checked job and wake a worker. A repeated idempotency key returns the first job.
    pub async fn submit(
        &self,
        job: CheckedJob,
        idempotency_key: Option<String>,
    ) -> Result<(JobRow, bool), StoreError> {
        let new = NewJob {
            id: uuid::Uuid::new_v4().to_string(),
            kind: job.kind,
            spec: job.spec,
            input_hash: job.input_hash,
            priority: job.priority,
            idempotency_key,
            request_hash: job.request_hash,
            campaign_id: None,
        };
        let out = self.store.submit_job(&new).await?;
        if out.1 {
            self.wake.notify_one();
        }
        Ok(out)
    }

    /// Wake workers after jobs were inserted elsewhere (campaign transitions).
    pub fn wake_workers(&self) {
        for _ in 0..self.shape.slots {
            self.wake.notify_one();
        }
    }

    /// Cancel a job (see the module header for what that means in each state).
    pub async fn cancel(&self, id: &str) -> Result<Option<CancelOutcome>, StoreError> {
        let out = self.store.cancel_job(id).await?;
        if let Some(CancelOutcome::Requested(_)) = &out {
            self.flag_running(std::slice::from_ref(&id.to_string()));
        }
        Ok(out)
    }

    /// Set the cancel flag of those of `ids` that run in this process.
    pub fn flag_running(&self, ids: &[String]) {
        if let Ok(running) = self.running.lock() {
            for id in ids {
                if let Some(flag) = running.get(id) {
                    flag.store(true, Ordering::Relaxed);
                }
            }
        }
    }

    /// Start the worker slots, the lease reaper and (PostgreSQL) the LISTEN/NOTIFY listener; they
    /// stop when `shutdown` turns true.
    pub fn spawn(self: &Arc<Self>, shutdown: watch::Receiver<bool>) -> Vec<JoinHandle<()>> {
        let mut handles: Vec<JoinHandle<()>> = (0..self.shape.slots)
            .map(|slot| {
                let q = Arc::clone(self);
                let rx = shutdown.clone();
                tokio::spawn(async move { q.worker_slot(slot, rx).await })
            })
            .collect();
        let q = Arc::clone(self);
        let rx = shutdown.clone();
        handles.push(tokio::spawn(async move { q.reap_expired(rx).await }));
        if self.store.backend() == crate::store::Backend::Postgres {
            let q = Arc::clone(self);
            handles.push(tokio::spawn(async move { q.listen(shutdown).await }));
        }
        handles
    }

    /// PostgreSQL wake-ups (migration 0003): `demcal_jobs` wakes idle slots, `demcal_cancel` sets
    /// the cancel flag of a job running here, `demcal_campaigns` wakes the campaign driver. sqlx's
    /// listener reconnects by itself after a lost connection (a database restart); notifications
    /// sent meanwhile are lost, which the slots' and the driver's polling covers.
    async fn listen(self: Arc<Self>, mut shutdown: watch::Receiver<bool>) {
        use sqlx::postgres::PgListener;
        let retry = Duration::from_millis(self.config.poll_ms.max(100));
        let mut listener = loop {
            if *shutdown.borrow() {
                return;
            }
            match PgListener::connect(self.store.url()).await {
                Ok(mut l) => match l
                    .listen_all(["demcal_jobs", "demcal_cancel", "demcal_campaigns"])
                    .await
                {
                    Ok(()) => break l,
                    Err(e) => warn!(error = %e, "LISTEN failed; polling only until it works"),
                },
                Err(e) => {
                    warn!(error = %e, "listener connection failed; polling only until it works")
                }
            }
            tokio::select! {
                _ = tokio::time::sleep(retry) => {}
                _ = shutdown.changed() => {}
            }
        };
        while !*shutdown.borrow() {
            tokio::select! {
                n = listener.recv() => match n {
                    Ok(n) => match n.channel() {
                        "demcal_jobs" => self.wake_workers(),
                        "demcal_cancel" => self.flag_running(&[n.payload().to_string()]),
                        _ => self.campaign_wake.notify_one(),
                    },
                    Err(e) => {
                        warn!(error = %e, "listener lost its connection; reconnecting");
                        tokio::select! {
                            _ = tokio::time::sleep(retry) => {}
                            _ = shutdown.changed() => {}
                        }
                    }
                },
                _ = shutdown.changed() => {}
            }
        }
    }

    async fn worker_slot(self: Arc<Self>, slot: usize, mut shutdown: watch::Receiver<bool>) {
        let owner = format!("{}-{slot}", self.instance);
        let poll = Duration::from_millis(self.config.poll_ms.max(10));
        while !*shutdown.borrow() {
            match self
                .store
                .claim_next(
                    &owner,
                    self.config.lease_ms as i64,
                    self.shape.kinds.as_deref(),
                )
                .await
            {
                Ok(Some(job)) => {
                    self.busy.fetch_add(1, Ordering::SeqCst);
                    self.execute(job, &owner, &mut shutdown).await;
                    self.last_busy_ms
                        .store(crate::store::now_ms(), Ordering::SeqCst);
                    self.busy.fetch_sub(1, Ordering::SeqCst);
                }
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(poll) => {}
                        _ = shutdown.changed() => {}
                    }
                }
                Err(e) => {
                    error!(error = %e, "claiming a job failed");
                    tokio::time::sleep(poll).await;
                }
            }
        }
    }

    async fn reap_expired(self: Arc<Self>, mut shutdown: watch::Receiver<bool>) {
        let period = Duration::from_millis((self.config.lease_ms / 2).max(100));
        while !*shutdown.borrow() {
            tokio::select! {
                _ = tokio::time::sleep(period) => {}
                _ = shutdown.changed() => break,
            }
            match self.store.recover_expired(self.config.max_crashes).await {
                Ok(r) if r != RecoveryReport::default() => {
                    warn!(
                        requeued = r.requeued,
                        failed = r.failed,
                        "requeued jobs whose lease expired"
                    );
                    self.wake_workers();
                }
                Ok(_) => {}
                Err(e) => error!(error = %e, "lease reaper failed"),
            }
        }
    }

    async fn execute(&self, job: JobRow, owner: &str, shutdown: &mut watch::Receiver<bool>) {
        let lease = Lease {
            id: job.id.clone(),
            owner: owner.to_string(),
            attempt: job.attempt,
        };
        let Some(kind) = self.registry.get(&job.kind).cloned() else {
            let msg = format!("this server cannot run jobs of kind {:?}", job.kind);
            self.write_with_retry(|| self.store.finish_job(&lease, JobStatus::Failed, Some(&msg)))
                .await;
            return;
        };
        info!(job = %job.id, kind = %job.kind, attempt = job.attempt, "job started");
        let cancel = Arc::new(AtomicBool::new(job.cancel_requested));
        if let Ok(mut running) = self.running.lock() {
            running.insert(job.id.clone(), Arc::clone(&cancel));
        }
        let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
        let rx = self.start_simulation(
            kind,
            job.spec.clone(),
            Arc::clone(&cancel),
            Arc::clone(&progress),
        );
        let (outcome, lost, stopping) = self
            .supervise(&lease, rx, &cancel, &progress, shutdown)
            .await;
        if let Ok(mut running) = self.running.lock() {
            running.remove(&job.id);
        }
        let Some((outcome, seconds)) = outcome else {
            return;
        };
        if lost {
            warn!(job = %job.id, "lease lost while running; result discarded");
            return;
        }
        let label = match outcome {
            Ok(Ok((parsed, result))) => self.complete(&job, &lease, parsed, result, seconds).await,
            Ok(Err(LabError::Cancelled)) if stopping => {
                self.write_with_retry(|| self.store.release_job(&lease))
                    .await;
                "released"
            }
            Ok(Err(LabError::Cancelled)) => {
                self.write_with_retry(|| {
                    self.store.finish_job(
                        &lease,
                        JobStatus::Cancelled,
                        Some("cancelled while running"),
                    )
                })
                .await;
                "cancelled"
            }
            Ok(Err(e)) => {
                let msg = e.to_string();
                let failure = failure_of(&e);
                self.write_with_retry(|| self.store.fail_job(&lease, &msg, &failure))
                    .await;
                "failed"
            }
            Err(panic) => {
                let msg = format!("the simulation panicked: {panic}");
                error!(job = %job.id, "{msg}");
                self.write_with_retry(|| self.store.fail_job(&lease, &msg, &JobFailure::Panic))
                    .await;
                "panicked"
            }
        };
        info!(job = %job.id, outcome = label, seconds, "job finished");
        self.metrics.record_run(&job.kind, label, seconds);
        if job.campaign_id.is_some() {
            self.campaign_wake.notify_one();
        }
    }

    /// Store a success: the kind's side effects and the result in the one fenced transaction
    /// ([`Store::complete_job_with`]), retried on database errors like every outcome write. If it
    /// still cannot be stored, the attempt fails and the job goes back to the queue with the
    /// reason (counted like a crash, failing at `max_crashes`): a finished run is never stored
    /// as succeeded without its side effects.
    async fn complete(
        &self,
        job: &JobRow,
        lease: &Lease,
        parsed: Arc<dyn ParsedJob>,
        result: Value,
        seconds: f64,
    ) -> &'static str {
        let effects = crate::store::completion_effects(|c| {
            let (parsed, job, result) = (Arc::clone(&parsed), job.clone(), result.clone());
            Box::pin(async move {
                parsed
                    .on_success(c, &job, result)
                    .await
                    .map(with_engine_source)
            })
        });
        // Retried for half a lease only: the heartbeat has stopped, and the attempt must be
        // handed back (below) while the lease is still this worker's.
        let budget = Duration::from_millis(self.config.lease_ms / 2);
        let mut last_error = String::new();
        let stored = self
            .write_or_last_error(
                || self.store.complete_job_with(lease, seconds, &effects),
                budget,
                &mut last_error,
            )
            .await;
        match stored {
            Some(true) => "succeeded",
            Some(false) => "lost",
            None => {
                let reason = format!(
                    "attempt {}: the run finished but its result could not be stored ({last_error}); retrying",
                    lease.attempt
                );
                warn!(job = %job.id, "{reason}");
                self.write_with_retry(|| {
                    self.store
                        .retry_job(lease, &reason, self.config.max_crashes)
                })
                .await;
                "retried"
            }
        }
    }

    /// Hand the job to the rayon pool: its kind parses the stored spec (once) and runs it; the
    /// answer (or the panic message) comes back on the channel, with the parsed spec for the
    /// kind's `on_success`.
    fn start_simulation(
        &self,
        kind: Arc<dyn ErasedKind>,
        spec: Value,
        cancel: Arc<AtomicBool>,
        progress: Arc<AtomicU64>,
    ) -> oneshot::Receiver<RunOutcome> {
        let (tx, rx) = oneshot::channel();
        let threads = self.config.threads_per_job;
        self.pool.spawn(move || {
            let started = Instant::now();
            let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<_, LabError> {
                let report = |f: f64| progress.store(f.to_bits(), Ordering::Relaxed);
                let ctx = RunContext::new(threads, Some(&report), Some(&cancel));
                let parsed = kind.parse(&spec)?;
                let result = parsed.run(&ctx)?;
                Ok((parsed, result))
            }))
            .map_err(|payload| {
                payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic payload".into())
            });
            let _ = tx.send((outcome, started.elapsed().as_secs_f64()));
        });
        rx
    }

    /// Heartbeat until the simulation answers. Returns the answer (None if the simulation thread
    /// vanished), whether the lease was lost, and whether the server is shutting down.
    async fn supervise(
        &self,
        lease: &Lease,
        mut rx: oneshot::Receiver<RunOutcome>,
        cancel: &AtomicBool,
        progress: &AtomicU64,
        shutdown: &mut watch::Receiver<bool>,
    ) -> (Option<RunOutcome>, bool, bool) {
        let mut tick = tokio::time::interval(Duration::from_millis(
            self.config.heartbeat_ms.clamp(10, 2_000),
        ));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let (mut lost, mut stopping) = (false, *shutdown.borrow());
        if stopping {
            cancel.store(true, Ordering::Relaxed);
        }
        loop {
            tokio::select! {
                answer = &mut rx => {
                    return (answer.ok(), lost, stopping);
                }
                _ = tick.tick() => {
                    if lost { continue; }
                    let p = f64::from_bits(progress.load(Ordering::Relaxed));
                    match self.store.heartbeat(lease, p, self.config.lease_ms as i64).await {
                        Ok(crate::store::HeartbeatOutcome::Held { cancel_requested }) => {
                            if cancel_requested { cancel.store(true, Ordering::Relaxed); }
                        }
                        Ok(crate::store::HeartbeatOutcome::Lost) => {
                            lost = true;
                            cancel.store(true, Ordering::Relaxed);
                        }
                        Err(e) => warn!(job = %lease.id, error = %e, "heartbeat failed"),
                    }
                }
                _ = shutdown.changed(), if !stopping => {
                    stopping = true;
                    cancel.store(true, Ordering::Relaxed);
                }
            }
        }
    }

    /// A fenced write, retried on database errors (busy past the timeout, I/O, a database server
    /// restarting) for up to one lease length, with backoff capped at 2 s. Past the lease the job
    /// is someone else's to rerun anyway, and the fence would refuse the write. A retry after a
    /// commit whose acknowledgement was lost reports `false` (the fence sees the job finished),
    /// with the outcome already stored.
    async fn write_with_retry<F, Fut>(&self, write: F) -> bool
    where
        F: Fn() -> Fut,
        Fut: std::future::Future<Output = Result<bool, StoreError>>,
    {
        let budget = Duration::from_millis(self.config.lease_ms.max(5_000));
        let mut last_error = String::new();
        self.write_or_last_error(write, budget, &mut last_error)
            .await
            .unwrap_or(false)
    }

    /// [`Self::write_with_retry`] for up to `budget`, telling a write that was given up (`None`,
    /// the last error in `last_error`) from one the fence refused (`Some(false)`).
    async fn write_or_last_error<F, Fut>(
        &self,
        write: F,
        budget: Duration,
        last_error: &mut String,
    ) -> Option<bool>
    where
        F: Fn() -> Fut,
        Fut: std::future::Future<Output = Result<bool, StoreError>>,
    {
        let give_up = Instant::now() + budget;
        let mut attempt = 0u32;
        loop {
            match write().await {
                Ok(done) => return Some(done),
                Err(e) if Instant::now() < give_up => {
                    error!(error = %e, attempt, "writing a job's outcome failed; retrying");
                    let wait = (200u64 << attempt.min(4)).min(2_000);
                    tokio::time::sleep(Duration::from_millis(wait)).await;
                    attempt += 1;
                }
                Err(e) => {
                    error!(error = %e, "writing a job's outcome failed; giving up");
                    *last_error = e.to_string();
                    return None;
                }
            }
        }
    }
}

/// Every stored result names the build that made it: `engine_version` names the release,
/// `engine_source` (the fingerprint of `src/dem`, `src/lab` and `Cargo.lock`) the exact engine
/// sources, so two builds of one version can be told apart when their numbers differ.
fn with_engine_source(mut result: Value) -> Value {
    if let Some(o) = result.as_object_mut() {
        o.entry("engine_source")
            .or_insert_with(|| Value::from(crate::provenance::ENGINE_SOURCE));
    }
    result
}

/// The typed cause stored with a failed job (`jobs.failure`), from the kind's error.
fn failure_of(e: &LabError) -> JobFailure {
    match e {
        LabError::NoHeap { seed, causes } => JobFailure::NoHeap {
            seed: *seed,
            causes: causes.clone(),
        },
        LabError::Invalid { field, .. } => JobFailure::Invalid {
            field: field.clone(),
        },
        LabError::Engine(_) => JobFailure::Engine,
        LabError::Cancelled | LabError::Other(_) => JobFailure::Other,
    }
}
