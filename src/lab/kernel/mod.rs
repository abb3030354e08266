//! The lab kernel: what every experiment is built from, written once.
//!
//! | module | its one job |
//! | --- | --- |
//! | [`spec`] | read a spec into an experiment's typed spec (one deep-merge rule, errors naming the field, old field names) |
//! | [`range`] | the allowed range of each quantity set by more than one experiment |
//! | [`scaling`] | particle scaling by h (docs/physics.md §6): the only place h multiplies anything |
//! | [`rest`] | rest detection of a settling body |
//! | [`runner`] | the runner loop on [`crate::dem::World::run_for`]: phases, observers, progress, cancellation, stop reason |
//! | [`replicates`] | the replicate fan-out over seeds and the replicate summary |
//! | [`walls`] | wall materials and the apparatus walls of the heap experiments |
//! | [`cache`] | the one disk cache (atomic writes, keys by content hash) |

pub mod cache;
pub mod range;
pub mod replicates;
pub mod rest;
pub mod runner;
pub mod scaling;
pub mod spec;
pub mod walls;
