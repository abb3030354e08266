//! The discrete-element engine: spheres, Hertz–Mindlin contacts with optional rolling resistance,
//! JKR cohesion and bonds, analytic walls, a cell grid with Verlet skin and a velocity-Verlet
//! integrator. Formulas follow `docs/physics.md` (cited by section); the engine knows nothing of
//! experiments, HTTP or SQL.
//!
//! | module | role |
//! | --- | --- |
//! | [`material`] | materials, the flat [`Interaction`] sheet of a spec, the [`InteractionTable`] |
//! | [`law`] | the [`ContactLaw`] of a material pair: slots normal, damping, tangential, rolling, bond |
//! | [`combine`] | combination rules: effective E*, G*, R*, m*; pair values of two materials |
//! | [`contact`] | one contact evaluation composed of the resolved slots |
//! | [`jkr`] | JKR V1 force law, root solve, cut-off (§3.1) |
//! | [`bond`] | bonded-particle hook (§4) |
//! | [`wall`] | analytic walls (§1.5) |
//! | [`world`] | the [`World`]: composes the parts below, step order, public accessors |
//! | `state` | particles as structure of arrays (slot order = cell order, ids stable) |
//! | `grid`, `neighbour` | cell grid; Verlet pair list with skin, reorder on rebuild, contact histories |
//! | `forces` | pair and wall kernels, thread-parallel schedule, wall reactions (§1–§4) |
//! | `pair_batch`, `simd` | two Hertz–Mindlin pairs at once in SIMD lanes, bit-identical to `forces` |
//! | `integrator` | velocity Verlet, Rayleigh and bond time step (§5) |
//! | `guards` | settings refused before a run, divergence test after each step |
//! | [`benchmark`] | the reference performance scenario (`demcal bench`) |
//!
//! ```
//! use demcal::dem::{ContactLaw, InteractionTable, Material, ParticleInit, Vec3, Wall, WallShape, World, WorldConfig, Control};
//!
//! let soil = Material { density_kg_m3: 2600.0, shear_modulus_pa: 1e7, poisson: 0.3 };
//! let mut table = InteractionTable::new(1);
//! table.set(0, 0, ContactLaw::hertz_mindlin(0.5, 0.5));
//! let mut world = World::new(vec![soil], table, WorldConfig::default()).unwrap();
//! let floor = world.add_wall(Wall {
//!     shape: WallShape::Plane { point_m: [0.0; 3], normal: [0.0, 0.0, 1.0] },
//!     material: 0,
//!     velocity_m_s: Vec3::zeros(),
//! }).unwrap();
//! let id = world.add_particle(ParticleInit::new(0, 1e-3, Vec3::new(0.0, 0.0, 2e-3))).unwrap();
//! let stop = world.run_for(0.05, 100, |_w| Control::Continue).unwrap();
//! assert!(stop.into_result().unwrap());
//! // The sphere has come to rest on the floor, which carries its weight.
//! let weight = world.mass(id) * 9.81;
//! assert!((world.position(id).z - 1e-3).abs() < 1e-5);
//! assert!((world.wall_force(floor).z + weight).abs() < 1e-3 * weight);
//! ```

pub mod benchmark;
pub mod bond;
pub mod combine;
pub mod contact;
pub mod error;
mod forces;
mod grid;
mod guards;
mod integrator;
pub mod jkr;
pub mod law;
pub mod material;
mod neighbour;
mod pair_batch;
mod simd;
mod state;
pub mod wall;
pub mod world;

/// Vectors are nalgebra 3-vectors of f64, SI units.
pub type Vec3 = nalgebra::Vector3<f64>;

pub use error::DemError;
pub use law::{
    ContactLaw, Damping, DampingModel, FrictionLoad, JkrForm, Normal, Rolling, RollingLoad,
    Tangential,
};
pub use material::{
    AdhesiveLoad, CdtForm, FrictionCap, Interaction, InteractionTable, Material, RollingModel,
};
pub use wall::{Wall, WallShape};
pub use world::{
    Control, MAX_TIME_STEP_FRACTION, ParticleInit, StopReason, TimeStepRule, World, WorldConfig,
};
