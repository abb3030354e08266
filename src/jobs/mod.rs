//! Jobs: what a submitted job is ([`submission`]), which kinds exist ([`registry`]), the persistent
//! queue with its worker pool ([`queue`]) and the calibration campaigns that expand into jobs
//! ([`campaign`]). No HTTP here; the store does the SQL.
//!
//! Lifecycle of a job: `queued → running → succeeded | failed | cancelled`; a crash or an expired
//! lease puts a `running` job back to `queued` (counted, capped); a `succeeded` job's result is
//! stored once, with the completion, and never recomputed.
//!
//! To add a job kind (e.g. `gap`), register it in [`registry::Registry::standard`] — one line; see
//! the header of [`registry`].

pub mod campaign;
pub mod metrics;
pub mod queue;
pub mod registry;
pub mod submission;

pub use metrics::Metrics;
pub use queue::{Queue, QueueConfig, QueueError, Shape};
pub use registry::{JobKind, Registry};
pub use submission::{CheckedJob, FieldError, Limits, check_job};
