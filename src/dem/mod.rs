//! The discrete-element engine: spheres, Hertz–Mindlin contacts with optional rolling resistance,
//! JKR cohesion and bonds, analytic walls, a cell grid with Verlet skin and a velocity-Verlet
//! integrator. Formulas follow `docs/physics.md`; the engine knows nothing of experiments, HTTP or SQL.

pub mod error;

pub use error::DemError;
