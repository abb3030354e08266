//! Jobs: what a submitted job is ([`submission`]), the job kinds ([`kinds`]) and which of them a
//! server runs ([`registry`]), the persistent queue with its worker pool ([`queue`]) and the
//! calibration campaigns that expand into jobs ([`campaign`]). No HTTP here; the store does the
//! SQL.
//!
//! Lifecycle of a job: `queued → running → succeeded | failed | cancelled`; a crash or an expired
//! lease puts a `running` job back to `queued` (counted, capped); a `succeeded` job's result is
//! stored once, with the completion, and never recomputed.
//!
//! Each job kind is a type in [`kinds`] that owns its hooks (parse, budget, validate, run, plot,
//! on_success); the queue and the submission check reach them only through the [`Registry`]. To
//! add a kind, write its type in `src/jobs/kinds/` and register it in
//! [`registry::Registry::standard_cached`] — one line; see the header of [`kinds`].

pub mod campaign;
pub mod kinds;
pub mod metrics;
pub mod queue;
pub mod registry;
pub mod submission;

pub use kinds::{ErasedKind, FnKind, GapKind, Kind, LabKind};
pub use metrics::Metrics;
pub use queue::{Queue, QueueConfig, QueueError, Shape};
pub use registry::Registry;
pub use submission::{CheckedJob, FieldError, Limits, check_job};
