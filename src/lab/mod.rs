//! Virtual laboratory experiments built on the [`crate::dem`] engine.
//!
//! Every experiment takes a spec (the object `demcal run FILE` reads and `POST /api/v1/jobs`
//! carries), validates it into a checked type before anything runs, runs it with a
//! [`RunContext`] (progress, cancellation, thread count) and returns one JSON result that always
//! carries `seed`, `input_hash` and `engine_version`.
//!
//! | experiment | module |
//! | --- | --- |
//! | `scene` | [`scene`]: a generic scene file (particles, walls, probes) |
//! | `repose` | angle of repose by funnel pour |
//! | `tensile` | bonded film strip pulled between jaws |
//! | `mixture_repose` | layered soil–film mixture, then a repose test |

pub mod angle;
pub mod budget;
pub mod context;
pub mod error;
pub mod film;
pub mod generate;
pub mod heap;
pub mod mixture;
pub mod replicates;
pub mod repose;
pub mod scaling;
pub mod scene;
pub mod soil;
pub mod spec;
pub mod tensile;

pub use budget::{Budget, spec_budget};
pub use context::RunContext;
pub use error::LabError;
pub use spec::{ExperimentKind, plot_svg, run_experiment, validate_spec};
