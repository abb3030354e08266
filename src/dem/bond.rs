//! Bonded-particle hook (physics.md §4). **First version: zero force, never forms.** The film
//! engineer replaces the physics in this file; the engine only relies on the items below.
//!
//! How the engine drives bonds (the contract):
//! - A pair can bond only if its [`crate::dem::Interaction::bond`] is `Some(params)`.
//! - [`crate::dem::World::form_bonds`] rebuilds the neighbour list with the search range enlarged
//!   by [`formation_gap_m`] and calls [`form`] for every candidate pair of bondable materials; a
//!   returned state is stored in that pair's contact history (`ContactHistory::bond`), keyed by the
//!   ordered pair (min id, max id). Pairs listed in the world's broken-bond set never re-form.
//! - A pair whose history holds a bond is kept in the pair list at every rebuild **whatever the
//!   distance** (carried over explicitly), and evaluated every step: [`apply`] is called with the
//!   pair kinematics *in addition to* the base contact (which acts only when δ > 0, or within the
//!   JKR range). Forces add.
//! - When [`apply`] reports `broken`, the engine drops the state and records the pair as broken.
//!   Pairs are evaluated independently and written into per-pair buffers, so breakage does not
//!   depend on the thread count.
//! - [`stable_time_step`] is combined (minimum) with the Rayleigh step when bonds exist.

use serde::{Deserialize, Serialize};

use super::{DemError, Vec3};

/// Bond parameters of a material pair (§4.1).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BondParams {}

/// Per-bond state (§4.2), stored in the pair's contact history.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BondState {}

/// Kinematics of a (possibly separated) pair, in SI units. `normal` points from j to i.
#[derive(Debug, Clone, Copy)]
pub struct PairKinematics {
    pub normal: Vec3,
    pub distance_m: f64,
    pub radius_i_m: f64,
    pub radius_j_m: f64,
    pub velocity_i_m_s: Vec3,
    pub velocity_j_m_s: Vec3,
    pub angular_velocity_i_rad_s: Vec3,
    pub angular_velocity_j_rad_s: Vec3,
    pub mass_i_kg: f64,
    pub mass_j_kg: f64,
}

/// What a bond contributes this step: force on i (j gets −force), torques on i and j.
#[derive(Debug, Clone, Copy, Default)]
pub struct BondOutput {
    pub force_i: Vec3,
    pub torque_i: Vec3,
    pub torque_j: Vec3,
    pub broken: bool,
}

pub fn validate(_params: &BondParams, _field: &str) -> Result<(), DemError> {
    Ok(())
}

/// Extra centre gap beyond `R_i + R_j` within which a pair may bond at formation (contact radius).
pub fn formation_gap_m(_params: &BondParams, _radius_i_m: f64, _radius_j_m: f64) -> f64 {
    0.0
}

/// The bond formed between a pair at formation time, if it qualifies.
pub fn form(_params: &BondParams, _kin: &PairKinematics) -> Option<BondState> {
    None
}

/// Advance a bond by `dt_s` and return its force and torques (§4.2–§4.3).
pub fn apply(
    _params: &BondParams,
    _state: &mut BondState,
    _kin: &PairKinematics,
    _dt_s: f64,
) -> BondOutput {
    BondOutput::default()
}

/// Stable time step of a particle of mass `mass_kg`, inertia `inertia_kg_m2` and radius `radius_m`
/// carrying `bonds` bonds of these parameters (§5.4), or `None` if bonds impose no limit.
pub fn stable_time_step(
    _params: &BondParams,
    _mass_kg: f64,
    _inertia_kg_m2: f64,
    _radius_m: f64,
    _bonds: usize,
) -> Option<f64> {
    None
}
