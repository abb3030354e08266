//! Back-pressure on submissions (`[admission]`, docs/server.md "Back-pressure").
//!
//! - **Validation slots.** Checking a heavy submission builds its whole experiment (a scene's
//!   spheres: about 50 MB and seconds of CPU at 190 000 particles). Such a check runs only in one
//!   of `validation_slots` (one per core by default), so memory is bounded by the slots times
//!   `limits.max_particles`, and the cores stay free enough for `/health` and the read routes. A
//!   submission waits for a slot at most `validation_wait_ms`, and at most `validation_waiters`
//!   wait at once; past either, it is answered 503 with `Retry-After`. A submission that builds
//!   little (below [`HEAVY_PARTICLES`]) needs no slot: the submission hot path is unchanged.
//! - **Queue depth.** Past `max_queued_jobs` queued jobs a submission is answered 429 with
//!   `Retry-After`. The count is read from the store at most every [`DEPTH_REFRESH`] (and counted
//!   up locally in between), so the cap costs the hot path no query per request.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::config::AdmissionSection;
use super::error::ApiError;
use crate::store::Store;

/// Particles above which a submission's check needs a validation slot: below, building it takes
/// well under a millisecond per thousand spheres and a few MB.
pub const HEAVY_PARTICLES: u64 = 10_000;

/// How stale the queue-depth count may be.
pub const DEPTH_REFRESH: Duration = Duration::from_millis(250);

pub struct Admission {
    config: AdmissionSection,
    slots: Arc<Semaphore>,
    waiting: AtomicUsize,
    depth: Mutex<Depth>,
    refreshing: AtomicBool,
}

#[derive(Clone, Copy)]
struct Depth {
    read_at: Option<Instant>,
    /// Queued jobs at `read_at` plus those accepted here since.
    queued: i64,
}

/// A held validation slot (released on drop).
pub struct Slot {
    _permit: OwnedSemaphorePermit,
}

/// Decrements the waiter count when the wait ends, however it ends.
struct Waiting<'a>(&'a AtomicUsize);

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Admission {
    pub fn new(config: &AdmissionSection) -> Admission {
        Admission {
            slots: Arc::new(Semaphore::new(config.slots())),
            config: config.clone(),
            waiting: AtomicUsize::new(0),
            depth: Mutex::new(Depth {
                read_at: None,
                queued: 0,
            }),
            refreshing: AtomicBool::new(false),
        }
    }

    fn busy(&self, message: String) -> ApiError {
        ApiError::Busy {
            message,
            retry_after_s: self.config.retry_after_s,
        }
    }

    /// A validation slot, waited for at most `validation_wait_ms`.
    pub async fn validation_slot(&self) -> Result<Slot, ApiError> {
        let before = self.waiting.fetch_add(1, Ordering::SeqCst);
        let _waiting = Waiting(&self.waiting);
        let (slots, waiters) = (self.config.slots(), self.config.waiters());
        if before >= waiters {
            return Err(self.busy(format!(
                "{slots} heavy submissions are being checked and {waiters} are waiting \
                 (admission.validation_slots, admission.validation_waiters)"
            )));
        }
        let wait = Duration::from_millis(self.config.validation_wait_ms);
        match tokio::time::timeout(wait, Arc::clone(&self.slots).acquire_owned()).await {
            Ok(Ok(permit)) => Ok(Slot { _permit: permit }),
            Ok(Err(_)) => Err(ApiError::Internal("validation semaphore closed".into())),
            Err(_) => Err(self.busy(format!(
                "no validation slot became free within {} ms (admission.validation_wait_ms)",
                self.config.validation_wait_ms
            ))),
        }
    }

    /// 429 while `max_queued_jobs` jobs are queued.
    pub async fn check_queue_depth(&self, store: &Store) -> Result<(), ApiError> {
        let cap = self.config.max_queued_jobs;
        if cap == 0 {
            return Ok(());
        }
        let cached = *self.depth.lock().unwrap_or_else(|e| e.into_inner());
        let stale = cached.read_at.is_none_or(|t| t.elapsed() >= DEPTH_REFRESH);
        let queued = if stale && !self.refreshing.swap(true, Ordering::SeqCst) {
            let read = store.queued_count().await;
            self.refreshing.store(false, Ordering::SeqCst);
            let n = read?;
            *self.depth.lock().unwrap_or_else(|e| e.into_inner()) = Depth {
                read_at: Some(Instant::now()),
                queued: n,
            };
            n
        } else {
            cached.queued
        };
        if queued >= cap {
            return Err(ApiError::QueueFull {
                queued,
                cap,
                retry_after_s: self.config.retry_after_s,
            });
        }
        Ok(())
    }

    /// Count `n` jobs accepted since the last read of the depth.
    pub fn note_queued(&self, n: i64) {
        self.depth.lock().unwrap_or_else(|e| e.into_inner()).queued += n;
    }
}
