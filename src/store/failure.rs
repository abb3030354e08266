//! Why a job failed, as a typed value in `jobs.failure` beside the human-readable `jobs.error`
//! (migration 0006). Campaigns act on the kind — a run whose heap did not form is poured again on
//! a replacement seed — so nothing downstream matches error text.

use serde::{Deserialize, Serialize};

use super::{JobStatus, Store, StoreError, jobs::Lease};

/// The cause of a failed job, by what a consumer may do about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobFailure {
    /// The run finished but no cone formed (`lab::heap`): a failed measurement of this seed, which
    /// another seed at the same settings may well make.
    NoHeap { seed: u64, causes: String },
    /// The spec was refused by the experiment's own validation when the worker parsed it.
    Invalid { field: String },
    /// The simulation itself failed (diverged, NaN); the error names particle and step.
    Engine,
    /// The simulation thread panicked.
    Panic,
    /// Anything else (the error text says what).
    Other,
}

impl JobFailure {
    pub fn is_no_heap(&self) -> bool {
        matches!(self, JobFailure::NoHeap { .. })
    }

    /// The stored column value.
    pub fn to_column(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|_| r#"{"kind":"other"}"#.into())
    }

    /// Read the column; an unreadable value (a hand-edited row) reads as `Other`.
    pub fn from_column(text: Option<&str>) -> Option<JobFailure> {
        text.map(|t| serde_json::from_str(t).unwrap_or(JobFailure::Other))
    }
}

impl Store {
    /// Fail a running job under its lease, storing the message and the typed cause in one write
    /// (`false` if the lease is no longer this worker's).
    pub async fn fail_job(
        &self,
        lease: &Lease,
        error: &str,
        failure: &JobFailure,
    ) -> Result<bool, StoreError> {
        self.end_running_job(lease, JobStatus::Failed, Some(error), Some(failure))
            .await
    }
}
