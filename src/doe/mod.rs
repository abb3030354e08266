//! Design of experiments and response surfaces, on tables only (no engine): designs, coding,
//! quadratic least-squares fits with ANOVA as Design-Expert prints it, desirability
//! optimisation, confirmation runs and a centre-point diagnostic. See `docs/doe.md`.
//!
//! Invariants: all model algebra happens in coded units (`coded = (actual − centre)/half_range`,
//! [`coding`]); term names are `intercept`, `X1…Xk`, `XiXj` (i < j), `Xi^2` with factors numbered
//! in the order given; every public result is serde-serialisable; bad input returns a
//! [`DoeError`] naming the field.
//!
//! ```
//! use demcal::doe::{self, Dataset, Response};
//!
//! // A Box–Behnken plan for 3 factors with 5 centre points, in a seeded random run order.
//! let plan = doe::design::box_behnken(3, 5).unwrap().with_factors(vec![
//!     doe::Factor::new("surface_energy_j_m2", 0.6, 1.8).unwrap(),
//!     doe::Factor::new("restitution", 0.27, 0.51).unwrap(),
//!     doe::Factor::new("kinetic_friction", 0.09, 0.13).unwrap(),
//! ]).unwrap().randomized(42);
//! assert_eq!(plan.coded.len(), 17);
//!
//! // ... run the experiments (a campaign does this), then fit the responses:
//! let noise = |i: usize| 0.3 * ((i * 37 % 11) as f64 / 5.0 - 1.0);
//! let y: Vec<f64> = plan.coded.iter().enumerate()
//!     .map(|(i, x)| 45.0 + 2.0 * x[0] - x[1] * x[1] + 0.5 * x[2] * x[0] + noise(i)).collect();
//! let data = Dataset::new(plan.factors.clone(), plan.actual(), vec![Response { name: "angle".into(), values: y }]).unwrap();
//! let fit = doe::fit_quadratic(&data, "angle").unwrap();
//! let anova = fit.anova();                      // SS/df/MS/F/p per term, model, residual, LoF, …
//! let p = fit.predict(&[0.5, 0.0, 0.0]).unwrap(); // value, ci, pi
//! assert!((p.value - 46.0).abs() < 0.5 && anova.r2 > 0.9);
//!
//! // Settings that bring the response to a target (Derringer–Suich desirability, multi-start).
//! let goal = doe::optimize::Objective::target(&fit, 45.5);
//! let best = doe::optimize::desirability(&[goal], &doe::optimize::Options::default()).unwrap();
//! assert!((best.predictions[0].value - 45.5).abs() < 0.01);
//!
//! // Confirmation: mean of n verification runs against the prediction interval of an n-run mean.
//! let check = doe::confirm(&fit, &best.coded, &[45.4, 45.7, 45.6], 0.95).unwrap();
//! assert!(check.within);
//! ```
//!
//! | module | role |
//! | --- | --- |
//! | [`coding`] | [`Factor`]: name, centre, half range; coded ↔ actual |
//! | [`design`] | steepest path + closest-to-target pick, Box–Behnken (3–7), CCD, full factorial, run order |
//! | [`dataset`] | [`Dataset`]: runs and responses from CSV or code |
//! | [`terms`] | [`Term`] and model term lists |
//! | [`fit`] | [`Fit`]: least squares, coded/actual coefficients, predictions, backward elimination |
//! | [`anova`] | [`Anova`]: Design-Expert ANOVA and fit statistics |
//! | [`optimize`] | desirability optimiser, non-uniqueness of a target |
//! | [`confirm`](mod@confirm) | confirmation of an optimum by verification runs |
//! | [`centre`] | centre-point diagnostic: curvature vs a centre offset |
//! | [`variance`] | seed-variance model from replicated points; weights for the fits |
//! | [`root`] | the noisy root of a monotone response on one factor (the sequential stage) |
//! | [`report`] | the `demcal fit` JSON report and text table |
//! | [`contour`](mod@contour) | SVG contour plot of a fitted response over two factors |

pub mod anova;
pub mod centre;
pub mod coding;
pub mod confirm;
pub mod contour;
pub mod dataset;
pub mod design;
mod error;
pub mod fit;
mod lsq;
pub mod named;
pub mod optimize;
pub mod report;
pub mod root;
mod stats;
pub mod terms;
pub mod variance;

pub use anova::{Anova, Source};
pub use centre::{CentreDiagnostic, centre_diagnostic};
pub use coding::Factor;
pub use confirm::{Confirmation, confirm};
pub use dataset::{Dataset, Response};
pub use design::Design;
pub use error::DoeError;
pub use fit::{Fit, Prediction, fit_model, fit_quadratic};
pub use named::Named;
pub use report::{FitReport, ResponseReport};
pub use terms::Term;
pub use variance::{VarianceFinding, VarianceModel, fit_variance};
