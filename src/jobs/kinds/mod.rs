//! Job kinds: each is a type implementing [`Kind`], which owns every hook the server calls for
//! it. The queue and the submission check know no kind by name; they go through the
//! [`Registry`](super::Registry), which holds the kinds as [`ErasedKind`]s.
//!
//! The life of a spec, in hooks:
//!
//! 1. submission ([`super::submission::check_spec`]): [`Kind::parse`] once, then
//!    [`Kind::budget`] against the server limits, then [`Kind::validate`] (which may build the
//!    experiment, so it must never see a spec whose size was not checked first);
//! 2. the worker ([`super::queue`]): [`Kind::parse`] once more (the store holds JSON), then
//!    [`Kind::run`] with the job's [`RunContext`] and, after a success, [`Kind::on_success`] with
//!    the same parsed spec, inside the fenced transaction that stores the result;
//! 3. `GET …/plot.svg` and the dashboard: [`Kind::plot`] on the stored result.
//!
//! Where a new kind goes: a module here with a type implementing [`Kind`] (see [`lab`] and
//! [`gap`]), and one line in [`super::Registry::standard_cached`]. A kind whose spec stays JSON
//! (tests, small tools) can be built from closures with [`FnKind`].

pub mod closures;
pub mod gap;
pub mod lab;

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

use serde_json::Value;

use crate::store::{Completion, JobRow, StoreError};

/// The types every kind's hooks speak, shared with the lab: the cost of a job, its error (bad
/// input names the field), and the run context (threads, progress, cancellation).
pub use crate::lab::{Budget, LabError, RunContext};

pub use closures::FnKind;
pub use gap::GapKind;
pub use lab::LabKind;

/// A boxed future that may move between threads (what [`ErasedKind`] returns for
/// [`Kind::on_success`]).
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// One job kind and its hooks. Errors are [`LabError`]s: bad input as
/// `LabError::Invalid { field, message }` with `field` a dotted path inside the spec (the server
/// prefixes `spec.`), naming the allowed range in `message`.
pub trait Kind: Send + Sync + 'static {
    /// The spec parsed and checked: what every later hook takes instead of JSON.
    type Spec: Send + Sync + 'static;

    /// The `kind` of `POST /api/v1/jobs`.
    fn name(&self) -> &str;

    /// Whether specs of this kind carry an `experiment` field naming the kind (the lab kinds);
    /// the submission fills it in when left out and refuses a different one.
    fn experiment_field(&self) -> bool {
        false
    }

    /// Parse the raw spec. Must build nothing whose size depends on the spec: the server checks
    /// [`Kind::budget`] between this and [`Kind::validate`].
    fn parse(&self, spec: &Value) -> Result<Self::Spec, LabError>;

    /// What the job will cost at most at once (particles, simulated time), checked against the
    /// server limits before [`Kind::validate`]. Kinds that simulate nothing cost [`Budget::none`].
    fn budget(&self, _spec: &Self::Spec) -> Result<Budget, LabError> {
        Ok(Budget::none())
    }

    /// Every check not done by [`Kind::parse`] (the server's 422 path).
    fn validate(&self, _spec: &Self::Spec) -> Result<(), LabError> {
        Ok(())
    }

    /// Run the job. Report progress with `ctx.progress` and return `LabError::Cancelled` soon
    /// after `ctx.cancelled()` turns true. The result JSON carries `seed`, `input_hash` and
    /// `engine_version`; the queue adds `engine_source`.
    fn run(&self, spec: &Self::Spec, ctx: &RunContext) -> Result<Value, LabError>;

    /// An SVG of a stored result, if the kind draws one.
    fn plot(&self, _result: &Value) -> Option<String> {
        None
    }

    /// What is kept after a success, written through `tx` — the fenced transaction that marks the
    /// job succeeded and stores the result — and the result as it will be stored (a kind may add
    /// the ids of what it wrote). Everything commits together or not at all: an error here rolls
    /// back and fails this attempt, which is retried (the job is never stored as succeeded
    /// without its side effects, nor are they stored twice).
    fn on_success(
        &self,
        _tx: &mut Completion,
        _job: &JobRow,
        _spec: &Self::Spec,
        result: Value,
    ) -> impl Future<Output = Result<Value, StoreError>> + Send {
        async move { Ok(result) }
    }
}

/// A [`Kind`] behind `dyn`, as the registry holds it: the spec's type is hidden inside the
/// [`ParsedJob`] that [`ErasedKind::parse`] returns.
pub trait ErasedKind: Send + Sync {
    fn name(&self) -> &str;
    fn experiment_field(&self) -> bool;
    /// [`Kind::parse`], keeping the parsed spec with its kind for the later hooks.
    fn parse(&self, spec: &Value) -> Result<Arc<dyn ParsedJob>, LabError>;
    fn plot(&self, result: &Value) -> Option<String>;
}

/// A spec parsed by its kind: the hooks that take the parsed spec.
pub trait ParsedJob: Send + Sync {
    fn budget(&self) -> Result<Budget, LabError>;
    fn validate(&self) -> Result<(), LabError>;
    fn run(&self, ctx: &RunContext) -> Result<Value, LabError>;
    fn on_success<'a>(
        &'a self,
        tx: &'a mut Completion,
        job: &'a JobRow,
        result: Value,
    ) -> BoxFuture<'a, Result<Value, StoreError>>;
}

/// A [`Kind`] as an [`ErasedKind`] (what [`erase`] makes).
struct Erased<K>(Arc<K>);

struct Parsed<K: Kind> {
    kind: Arc<K>,
    spec: K::Spec,
}

/// `kind` as the registry holds it.
pub fn erase<K: Kind>(kind: K) -> Arc<dyn ErasedKind> {
    Arc::new(Erased(Arc::new(kind)))
}

impl<K: Kind> ErasedKind for Erased<K> {
    fn name(&self) -> &str {
        self.0.name()
    }

    fn experiment_field(&self) -> bool {
        self.0.experiment_field()
    }

    fn parse(&self, spec: &Value) -> Result<Arc<dyn ParsedJob>, LabError> {
        let spec = self.0.parse(spec)?;
        Ok(Arc::new(Parsed {
            kind: Arc::clone(&self.0),
            spec,
        }))
    }

    fn plot(&self, result: &Value) -> Option<String> {
        self.0.plot(result)
    }
}

impl<K: Kind> ParsedJob for Parsed<K> {
    fn budget(&self) -> Result<Budget, LabError> {
        self.kind.budget(&self.spec)
    }

    fn validate(&self) -> Result<(), LabError> {
        self.kind.validate(&self.spec)
    }

    fn run(&self, ctx: &RunContext) -> Result<Value, LabError> {
        self.kind.run(&self.spec, ctx)
    }

    fn on_success<'a>(
        &'a self,
        tx: &'a mut Completion,
        job: &'a JobRow,
        result: Value,
    ) -> BoxFuture<'a, Result<Value, StoreError>> {
        Box::pin(self.kind.on_success(tx, job, &self.spec, result))
    }
}
