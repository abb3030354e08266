//! # demcal — calibrate discrete-element models of soil and mulch film against lab data
//!
//! demcal runs the whole calibration loop of the Korla cotton-field study (see
//! `docs/` and the README): its own DEM engine, the virtual laboratory tests, the design of
//! experiments, the response-surface fits, the verification, and a model-gap analysis that says
//! what a calibrated model still gets wrong and why.
//!
//! Layers, with dependencies pointing one way (`api → jobs → lab/doe/gap → dem`):
//!
//! | module | role |
//! | --- | --- |
//! | [`dem`] | the engine: particle state, contact laws, bonds, walls, neighbour grid, integrator |
//! | [`lab`] | virtual experiments on the engine: scene files, angle of repose, tensile test, mixture |
//! | [`doe`] | designs, quadratic response surfaces, ANOVA, desirability optimiser (no engine) |
//! | [`gap`] | discrepancy analysis: residuals, candidate mechanisms, refit, gain |
//! | [`jobs`] | job specs, persistent queue semantics, worker pool, campaign state machine |
//! | [`store`] | SQLite persistence through sqlx |
//! | [`api`] | axum HTTP routes |
//! | [`plot`] | dependency-free SVG charts shared by every layer |
//!
//! The `demcal` command line belongs to the binary (`src/main.rs` and `src/cli/`), which turns
//! the library's typed (`thiserror`) errors into reports for the terminal.

pub mod api;
pub mod dem;
pub mod doe;
pub mod gap;
pub mod jobs;
pub mod lab;
pub mod plot;
pub mod provenance;
pub mod store;
pub mod web;
