//! Virtual laboratory experiments built on the [`crate::dem`] engine.
//!
//! Every experiment takes a spec (the object `demcal run FILE` reads and `POST /api/v1/jobs`
//! carries), reads it once into its typed, checked config ([`Experiment::parse`]) before
//! anything runs, runs it with a [`RunContext`] (progress, cancellation, thread count) and
//! returns one JSON result that always carries `seed`, `input_hash` and `engine_version`.
//!
//! | experiment | module |
//! | --- | --- |
//! | `scene` | [`scene`]: a generic scene file (particles, walls, probes) |
//! | `repose` | [`repose`]: angle of repose by funnel, lifted cylinder or rising pour |
//! | `tensile` | [`tensile`]: bonded film strip pulled between jaws |
//! | `mixture_repose` | [`mixture`]: layered soil–film mixture, then a repose test |
//!
//! `repose`, `tensile` and `mixture` are folders of the same shape (`spec`, `build`, `measure`)
//! built on the [`kernel`]: spec reading and ranges, particle scaling, rest detection, the runner
//! loop, the replicate fan-out and summary, walls and the disk cache.

pub mod angle;
pub mod budget;
pub mod context;
pub mod error;
pub mod film;
pub mod generate;
pub mod heap;
pub mod kernel;
pub mod mixture;
pub mod repose;
pub mod scene;
pub mod soil;
pub mod spec;
pub mod tensile;

pub use kernel::{replicates, scaling};

pub use budget::{Budget, spec_budget};
pub use context::RunContext;
pub use error::LabError;
pub use spec::{Experiment, ExperimentKind, plot_svg, run, run_experiment, validate_spec};
