//! Model-gap analysis: what a calibrated model still gets wrong on measured data, which physical
//! mechanism is the cause, the extended model, and how much better it predicts held-out data.
//!
//! | module | role |
//! | --- | --- |
//! | [`measurements`], [`korla`] | the measurements file (and the Korla data file read as one) |
//! | [`model`] | the model file: templates, calibrated parameters with spec paths, noise, options |
//! | [`mechanism`] | the registry of candidate mechanisms (θ = 0 is the baseline bit for bit) |
//! | [`params`] | refittable slots and their resolution into per-condition values |
//! | [`simulator`] | the `Simulator` trait and the lab implementation |
//! | [`sim_cache`] | finished lab simulations on disk, keyed by engine version and spec |
//! | [`problem`] | residual entries, fixed noise weights, cached parallel prediction |
//! | [`discrepancy`] | lack-of-fit test, residual trends, residuals along curves |
//! | [`attribution`] | signatures, score test, confounding, discriminating measurement |
//! | [`refit`] | Levenberg–Marquardt over simulations |
//! | [`profile`] | profile-likelihood intervals of a fit's parameters |
//! | [`gain`] | before/after and held-out errors, AIC/BIC, nested test |
//! | [`naming`] | the rules a refitted extension must pass to be named a cause (partial or complete) |
//! | [`open_world`] | generic laws of calibrated parameters in measured covariates, tested like mechanisms |
//! | [`analysis`] | the pipeline and the report |
//! | [`synth`] | synthetic measurements from any model |
//! | [`svg`] | the report plot |
//! | [`observer`] | what the analysis reports to its runner (progress) and asks of it (stop?) |
//! | [`job`] | a gap job's spec parsed and checked once, and its run (the server's kind is `jobs::kinds::gap`) |
//!
//! The method and its statistics are described in `docs/gap.md`.

pub mod analysis;
pub mod attribution;
pub mod discrepancy;
pub mod error;
pub mod gain;
pub mod job;
pub mod korla;
pub mod measurements;
pub mod mechanism;
pub mod model;
pub mod naming;
pub mod observer;
pub mod open_world;
pub mod params;
pub mod problem;
pub mod profile;
pub mod refit;
pub mod sim_cache;
pub mod simulator;
pub mod spec_path;
pub mod stats;
pub mod svg;
pub mod synth;

pub use analysis::{Report, analyze};
pub use error::GapError;
pub use job::GapJob;
pub use measurements::MeasurementsFile;
pub use model::Model;
pub use observer::{Observer, OnProgress, Unobserved};
pub use sim_cache::SimCache;
pub use simulator::{LabSimulator, SimCase, SimOutput, Simulator};
