//! Bonded-particle model, EDEM "Hertz–Mindlin with Bonding" after Potyondy & Cundall (2004),
//! exactly as docs/physics.md §4 gives it, plus three mechanisms for the model-gap analysis
//! (plasticity, viscosity, anisotropy), each off by default.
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
//!
//! Invariants of this module:
//! - Sign convention of §0/§4.2: the stored scalar `F_n > 0` is compression; separation
//!   (`v_n > 0`) drives it negative, so tension is negative and only tension raises σ_max.
//! - Stored shear force and bending moment are re-expressed in the current contact plane every step
//!   with their magnitudes kept (rot⊥, §4.2; pitfall 7).
//! - Every mechanism beyond §4 (bond damping, `plasticity`, `viscosity_pa_s`, `anisotropy`,
//!   `strength_cv`) is guarded so that its zero value runs the baseline code path bit for bit.
//! - Per-bond randomness (strength scatter) is a pure function of `(strength_seed, min id, max id)`,
//!   independent of evaluation order and thread count.

use serde::{Deserialize, Serialize};

use super::{DemError, Vec3};

/// Bond parameters of a material pair (docs/physics.md §4.1), SI units. Lengths scale with h,
/// stiffnesses per area with 1/h, stresses not at all (§6; see `crate::lab::scaling`). The five
/// section values and the contact radius factor have no default: a calibrated set is data (the
/// paper's film bond is `crate::lab::film::paper_bond`); every mechanism beyond §4 defaults to off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BondParams {
    /// Normal stiffness per unit area `S_n` (N/m³; the paper's text says N/m, Table 6 is right).
    pub normal_stiffness_n_m3: f64,
    /// Shear stiffness per unit area `S_t` (N/m³).
    pub shear_stiffness_n_m3: f64,
    /// Bonded-disk radius `R_B` (m), legacy EDEM absolute radius; may exceed the particle radius.
    pub radius_m: f64,
    /// Critical normal (tensile) stress `σ_c` (Pa).
    pub critical_normal_stress_pa: f64,
    /// Critical shear stress `τ_c` (Pa).
    pub critical_shear_stress_pa: f64,
    /// Contact radius as a multiple of the physical radius, ≥ 1. A pair bonds at formation if
    /// `d < f (R_i + R_j)` (docs/physics.md §4.1).
    pub contact_radius_factor: f64,
    /// Bond dashpot damping ratio ζ (§4.4, Guo et al. 2013): `F_d = −2ζ√(m* K_n) v_n`,
    /// `−2ζ√(m* K_t) v_t`, moments `−2ζ√(I* k) ω`. 0 (default) = EDEM's undamped bond.
    #[serde(default)]
    pub damping_ratio: f64,
    /// Coefficient of variation of the per-bond strength factor (log-normal, mean 1) that
    /// multiplies both σ_c and τ_c. 0 (default) = every bond equally strong.
    #[serde(default)]
    pub strength_cv: f64,
    /// Seed of the per-bond strength scatter (set by the experiment from its `seed`).
    #[serde(default)]
    pub strength_seed: u64,
    /// Mechanism `bond_plasticity`: plastic strain capacity ε_p (dimensionless, plastic elongation
    /// divided by the bond length at formation). A bond whose σ_max reaches its σ_c flows at
    /// constant normal stress until its accumulated plastic elongation exceeds `ε_p · L₀`, then
    /// breaks. 0 (default) = brittle (§4.3).
    #[serde(default)]
    pub plasticity: f64,
    /// Mechanism `bond_viscosity`: η (Pa·s) of a normal dashpot in parallel with the bond spring,
    /// adding the normal stress `σ_v = η · ε̇` with `ε̇ = v_n / L₀` (1/s, positive when stretching).
    /// The viscous stress acts on the particles but does not count toward breakage (the spring's
    /// stress breaks), so a faster pull raises the peak force. 0 (default) = rate independent.
    #[serde(default)]
    pub viscosity_pa_s: f64,
    /// Mechanism `film_anisotropy`: a ∈ (−1, 1). A bond's critical stresses are multiplied by
    /// `1 + a ((b·m)² − (b·t)²)`, with b its unit direction at formation, m the machine direction
    /// and t = film normal × m the transverse direction: `1 + a` along the machine direction,
    /// `1 − a` across it, 1 through the thickness, smooth in between. 0 (default) = isotropic.
    #[serde(default)]
    pub anisotropy: f64,
    /// Film machine direction (unit vector after normalisation), used by `anisotropy`.
    #[serde(default = "default_machine_direction")]
    pub machine_direction: [f64; 3],
    /// Film plane normal (unit vector after normalisation), used by `anisotropy`.
    #[serde(default = "default_film_normal")]
    pub film_normal: [f64; 3],
}

fn default_machine_direction() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}
fn default_film_normal() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// Derived section properties and stiffnesses of a bond (§4.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BondSection {
    /// `A = π R_B²` (m²).
    pub area_m2: f64,
    /// Polar moment `J = π R_B⁴ / 2` (m⁴).
    pub polar_m4: f64,
    /// `K_n = S_n A` (N/m).
    pub normal_n_m: f64,
    /// `K_t = S_t A` (N/m).
    pub shear_n_m: f64,
    /// Twisting stiffness `S_t J` (N·m/rad).
    pub twist_nm_rad: f64,
    /// Bending stiffness `S_n J/2` (N·m/rad).
    pub bend_nm_rad: f64,
}

impl BondParams {
    pub fn section(&self) -> BondSection {
        let r = self.radius_m;
        let area = std::f64::consts::PI * r * r;
        let polar = std::f64::consts::PI * r.powi(4) / 2.0;
        BondSection {
            area_m2: area,
            polar_m4: polar,
            normal_n_m: self.normal_stiffness_n_m3 * area,
            shear_n_m: self.shear_stiffness_n_m3 * area,
            twist_nm_rad: self.shear_stiffness_n_m3 * polar,
            bend_nm_rad: self.normal_stiffness_n_m3 * polar / 2.0,
        }
    }
}

/// Per-bond state (§4.2), stored in the pair's contact history.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BondState {
    /// Normal force `F_n` (N), > 0 compression, < 0 tension.
    pub normal_force_n: f64,
    /// Shear force `F_t` (N), ⟂ n.
    pub shear_force_n: [f64; 3],
    /// Twisting moment `M_n` (N·m) about n.
    pub twist_moment_nm: f64,
    /// Bending moment `M_t` (N·m), ⟂ n.
    pub bend_moment_nm: [f64; 3],
    /// Centre distance at formation `L₀` (m), the stress-free reference.
    pub length0_m: f64,
    /// This bond's critical normal stress (σ_c × scatter × anisotropy factor, Pa).
    pub critical_normal_stress_pa: f64,
    /// This bond's critical shear stress (τ_c × scatter × anisotropy factor, Pa).
    pub critical_shear_stress_pa: f64,
    /// Accumulated plastic elongation (m), only with `plasticity > 0`.
    pub plastic_elongation_m: f64,
}

impl BondState {
    /// Elastic energy stored in the bond springs (J):
    /// `F_n²/2K_n + |F_t|²/2K_t + M_n²/2k_twist + |M_t|²/2k_bend`.
    pub fn elastic_energy_j(&self, params: &BondParams) -> f64 {
        let s = params.section();
        let ft = norm2(self.shear_force_n);
        let mt = norm2(self.bend_moment_nm);
        self.normal_force_n.powi(2) / (2.0 * s.normal_n_m)
            + ft / (2.0 * s.shear_n_m)
            + self.twist_moment_nm.powi(2) / (2.0 * s.twist_nm_rad)
            + mt / (2.0 * s.bend_nm_rad)
    }
}

fn norm2(a: [f64; 3]) -> f64 {
    a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
}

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
    /// Particle ids (insertion order), used only to draw the per-bond strength scatter.
    pub id_i: usize,
    pub id_j: usize,
}

/// What a bond contributes this step: force on i (j gets −force), torques on i and j.
#[derive(Debug, Clone, Copy, Default)]
pub struct BondOutput {
    pub force_i: Vec3,
    pub torque_i: Vec3,
    pub torque_j: Vec3,
    pub broken: bool,
}

/// Check every field, naming it as `{field}.<name>` with its allowed range.
pub fn validate(params: &BondParams, field: &str) -> Result<(), DemError> {
    let positive = [
        ("normal_stiffness_n_m3", params.normal_stiffness_n_m3),
        ("shear_stiffness_n_m3", params.shear_stiffness_n_m3),
        ("radius_m", params.radius_m),
        (
            "critical_normal_stress_pa",
            params.critical_normal_stress_pa,
        ),
        ("critical_shear_stress_pa", params.critical_shear_stress_pa),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(DemError::invalid(
                format!("{field}.{name}"),
                format!("must be finite and > 0, got {v}"),
            ));
        }
    }
    if !(params.contact_radius_factor.is_finite() && params.contact_radius_factor >= 1.0) {
        return Err(DemError::invalid(
            format!("{field}.contact_radius_factor"),
            format!(
                "must be finite and >= 1 (contact radius / physical radius), got {}",
                params.contact_radius_factor
            ),
        ));
    }
    let non_negative = [
        ("damping_ratio", params.damping_ratio),
        ("strength_cv", params.strength_cv),
        ("plasticity", params.plasticity),
        ("viscosity_pa_s", params.viscosity_pa_s),
    ];
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(DemError::invalid(
                format!("{field}.{name}"),
                format!("must be finite and >= 0, got {v}"),
            ));
        }
    }
    if params.strength_cv > 2.0 {
        return Err(DemError::invalid(
            format!("{field}.strength_cv"),
            format!("must lie in [0, 2], got {}", params.strength_cv),
        ));
    }
    if !(params.anisotropy > -1.0 && params.anisotropy < 1.0) {
        return Err(DemError::invalid(
            format!("{field}.anisotropy"),
            format!("must lie in (-1, 1), got {}", params.anisotropy),
        ));
    }
    let m = params.machine_direction;
    let z = params.film_normal;
    for (name, v) in [("machine_direction", m), ("film_normal", z)] {
        if !(v.iter().all(|c| c.is_finite()) && norm2(v) > 1e-24) {
            return Err(DemError::invalid(
                format!("{field}.{name}"),
                "must be a finite non-zero vector",
            ));
        }
    }
    let cos = (m[0] * z[0] + m[1] * z[1] + m[2] * z[2]) / (norm2(m) * norm2(z)).sqrt();
    if cos.abs() > 1e-6 {
        return Err(DemError::invalid(
            format!("{field}.machine_direction"),
            "must be perpendicular to film_normal (it lies in the film plane)",
        ));
    }
    Ok(())
}

/// Extra centre gap beyond `R_i + R_j` within which a pair may bond at formation (contact radius).
pub fn formation_gap_m(params: &BondParams, radius_i_m: f64, radius_j_m: f64) -> f64 {
    (params.contact_radius_factor - 1.0) * (radius_i_m + radius_j_m)
}

/// The bond formed between a pair at formation time, if its contact radii overlap (§4.1):
/// `d < f (R_i + R_j)`. Forces and moments start at zero (stress-free reference).
pub fn form(params: &BondParams, kin: &PairKinematics) -> Option<BondState> {
    if kin.distance_m >= params.contact_radius_factor * (kin.radius_i_m + kin.radius_j_m) {
        return None;
    }
    let mut factor = 1.0;
    if params.strength_cv > 0.0 {
        factor *= strength_factor(params.strength_seed, kin.id_i, kin.id_j, params.strength_cv);
    }
    if params.anisotropy != 0.0 {
        factor *= anisotropy_factor(params, [kin.normal[0], kin.normal[1], kin.normal[2]]);
    }
    Some(BondState {
        length0_m: kin.distance_m,
        critical_normal_stress_pa: params.critical_normal_stress_pa * factor,
        critical_shear_stress_pa: params.critical_shear_stress_pa * factor,
        ..BondState::default()
    })
}

/// `1 + a ((b·m)² − (b·t)²)` for a bond of unit direction `b` (see [`BondParams::anisotropy`]).
pub fn anisotropy_factor(params: &BondParams, direction: [f64; 3]) -> f64 {
    let unit = |v: [f64; 3]| {
        let l = norm2(v).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let b = unit(direction);
    let m = unit(params.machine_direction);
    let z = unit(params.film_normal);
    let t = [
        z[1] * m[2] - z[2] * m[1],
        z[2] * m[0] - z[0] * m[2],
        z[0] * m[1] - z[1] * m[0],
    ];
    let bm = b[0] * m[0] + b[1] * m[1] + b[2] * m[2];
    let bt = b[0] * t[0] + b[1] * t[1] + b[2] * t[2];
    1.0 + params.anisotropy * (bm * bm - bt * bt)
}

/// Log-normal strength factor with mean 1 and coefficient of variation `cv`, a pure function of
/// the seed and the unordered pair of ids (SplitMix64 → two uniforms → Box–Muller).
pub fn strength_factor(seed: u64, id_a: usize, id_b: usize, cv: f64) -> f64 {
    let (lo, hi) = if id_a <= id_b {
        (id_a, id_b)
    } else {
        (id_b, id_a)
    };
    let mut x = seed
        ^ (lo as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (hi as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    let u1 = unit_open(splitmix64(&mut x));
    let u2 = unit_open(splitmix64(&mut x));
    let z = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
    let s2 = (1.0 + cv * cv).ln();
    (s2.sqrt() * z - s2 / 2.0).exp()
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in (0, 1), never 0 (so `ln` is finite).
fn unit_open(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

/// Remove the component of `v` along `n` and restore the magnitude (rot⊥, §2.2/§4.2).
pub fn rotate_into_plane(v: Vec3, n: Vec3) -> Vec3 {
    let old2 = v.norm_squared();
    if old2 == 0.0 {
        return v;
    }
    let p = v - n * v.dot(&n);
    let new2 = p.norm_squared();
    if new2 > 0.0 {
        p * (old2 / new2).sqrt()
    } else {
        p
    }
}

/// Maximum tensile and shear stress of a bond state (§4.3, paper eqs. 9–10):
/// `σ_max = −F_n/A + 2|M_t| R_B/J` (signed F_n: compression lowers it),
/// `τ_max = |F_t|/A + |M_n| R_B/J`. Returns `(σ_max, τ_max)` in Pa.
pub fn max_stresses(
    section: &BondSection,
    radius_m: f64,
    normal_force_n: f64,
    shear_force_n: f64,
    twist_nm: f64,
    bend_nm: f64,
) -> (f64, f64) {
    let bend_stress = 2.0 * bend_nm * radius_m / section.polar_m4;
    let sigma = -normal_force_n / section.area_m2 + bend_stress;
    let tau = shear_force_n / section.area_m2 + twist_nm.abs() * radius_m / section.polar_m4;
    (sigma, tau)
}

/// Advance a bond by `dt_s` and return its force and torques (§4.2–§4.3).
///
/// Order per step: rotate the stored shear force and bending moment into the current plane,
/// increment all four springs from the relative velocities, test breakage (or plastic flow), then
/// add the optional dashpots (which never count toward breakage) and assemble forces/torques.
pub fn apply(
    params: &BondParams,
    state: &mut BondState,
    kin: &PairKinematics,
    dt_s: f64,
) -> BondOutput {
    let sec = params.section();
    let n = kin.normal;
    let sum_r = kin.radius_i_m + kin.radius_j_m;
    let l_i = kin.distance_m * kin.radius_i_m / sum_r;
    let l_j = kin.distance_m * kin.radius_j_m / sum_r;
    let w_i = kin.angular_velocity_i_rad_s;
    let w_j = kin.angular_velocity_j_rad_s;
    let v_c = (kin.velocity_i_m_s - kin.velocity_j_m_s) - (w_i * l_i + w_j * l_j).cross(&n);
    let v_n = v_c.dot(&n);
    let v_t = v_c - n * v_n;
    let w_r = w_i - w_j;
    let w_n = w_r.dot(&n);
    let w_t = w_r - n * w_n;

    let mut f_t = rotate_into_plane(Vec3::from(state.shear_force_n), n);
    let mut m_t = rotate_into_plane(Vec3::from(state.bend_moment_nm), n);
    let mut f_n = state.normal_force_n - v_n * sec.normal_n_m * dt_s;
    f_t -= v_t * (sec.shear_n_m * dt_s);
    let m_n = state.twist_moment_nm - w_n * sec.twist_nm_rad * dt_s;
    m_t -= w_t * (sec.bend_nm_rad * dt_s);

    let (sigma, tau) = max_stresses(&sec, params.radius_m, f_n, f_t.norm(), m_n, m_t.norm());
    if tau > state.critical_shear_stress_pa {
        return BondOutput {
            broken: true,
            ..BondOutput::default()
        };
    }
    if sigma > state.critical_normal_stress_pa {
        let bend_stress = sigma + f_n / sec.area_m2;
        if params.plasticity > 0.0 && bend_stress < state.critical_normal_stress_pa {
            let capped = -(state.critical_normal_stress_pa - bend_stress) * sec.area_m2;
            state.plastic_elongation_m += (capped - f_n) / sec.normal_n_m;
            f_n = capped;
            if state.plastic_elongation_m > params.plasticity * state.length0_m {
                return BondOutput {
                    broken: true,
                    ..BondOutput::default()
                };
            }
        } else {
            return BondOutput {
                broken: true,
                ..BondOutput::default()
            };
        }
    }

    state.normal_force_n = f_n;
    state.shear_force_n = [f_t[0], f_t[1], f_t[2]];
    state.twist_moment_nm = m_n;
    state.bend_moment_nm = [m_t[0], m_t[1], m_t[2]];

    let mut normal_total = f_n;
    let mut shear_total = f_t;
    let mut twist_total = m_n;
    let mut bend_total = m_t;
    if params.viscosity_pa_s > 0.0 {
        normal_total -= params.viscosity_pa_s * (v_n / state.length0_m) * sec.area_m2;
    }
    if params.damping_ratio > 0.0 {
        let z2 = 2.0 * params.damping_ratio;
        let m_eff = kin.mass_i_kg * kin.mass_j_kg / (kin.mass_i_kg + kin.mass_j_kg);
        let inertia_i = 0.4 * kin.mass_i_kg * kin.radius_i_m * kin.radius_i_m;
        let inertia_j = 0.4 * kin.mass_j_kg * kin.radius_j_m * kin.radius_j_m;
        let i_eff = inertia_i * inertia_j / (inertia_i + inertia_j);
        normal_total -= z2 * (m_eff * sec.normal_n_m).sqrt() * v_n;
        shear_total -= v_t * (z2 * (m_eff * sec.shear_n_m).sqrt());
        twist_total -= z2 * (i_eff * sec.twist_nm_rad).sqrt() * w_n;
        bend_total -= w_t * (z2 * (i_eff * sec.bend_nm_rad).sqrt());
    }

    let couple = n * twist_total + bend_total;
    let n_x_ft = n.cross(&shear_total);
    BondOutput {
        force_i: n * normal_total + shear_total,
        torque_i: couple - n_x_ft * l_i,
        torque_j: -couple - n_x_ft * l_j,
        broken: false,
    }
}

/// Stable time step of a particle of mass `mass_kg`, inertia `inertia_kg_m2` and radius `radius_m`
/// carrying `bonds` bonds of these parameters (§5.4), or `None` if bonds impose no limit:
/// `0.2 · min(√(m/Σ K_n), √(I/Σ(S_n J/2 + K_t R²)))`. Dashpots (bond damping, viscosity with
/// `L₀ ≈ 2R`) shrink it by the damped-oscillator factor `√(1+ζ²) − ζ`.
pub fn stable_time_step(
    params: &BondParams,
    mass_kg: f64,
    inertia_kg_m2: f64,
    radius_m: f64,
    bonds: usize,
) -> Option<f64> {
    if bonds == 0 {
        return None;
    }
    let sec = params.section();
    let nb = bonds as f64;
    let k_trans = nb * sec.normal_n_m;
    let k_rot = nb * (sec.bend_nm_rad + sec.shear_n_m * radius_m * radius_m);
    let mut zeta = params.damping_ratio;
    if params.viscosity_pa_s > 0.0 {
        let c = params.viscosity_pa_s * sec.area_m2 / (2.0 * radius_m);
        zeta += nb * c / (2.0 * (mass_kg * k_trans).sqrt());
    }
    let damped = (1.0 + zeta * zeta).sqrt() - zeta;
    let dt = (mass_kg / k_trans)
        .sqrt()
        .min((inertia_kg_m2 / k_rot).sqrt());
    Some(0.2 * dt * damped)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's film bond (Table 6 optimum, `crate::lab::film::paper_bond`) with strengths of
    /// 1 MPa: the numbers docs/physics.md §5.4 works its example with.
    fn params() -> BondParams {
        BondParams {
            normal_stiffness_n_m3: 7.49e7,
            shear_stiffness_n_m3: 7.52e7,
            radius_m: 0.243e-3,
            critical_normal_stress_pa: 1e6,
            critical_shear_stress_pa: 1e6,
            contact_radius_factor: 1.25,
            damping_ratio: 0.0,
            strength_cv: 0.0,
            strength_seed: 0,
            plasticity: 0.0,
            viscosity_pa_s: 0.0,
            anisotropy: 0.0,
            machine_direction: [1.0, 0.0, 0.0],
            film_normal: [0.0, 0.0, 1.0],
        }
    }

    fn kin(normal: Vec3, v_i: Vec3) -> PairKinematics {
        PairKinematics {
            normal,
            distance_m: 4e-4,
            radius_i_m: 2e-4,
            radius_j_m: 2e-4,
            velocity_i_m_s: v_i,
            velocity_j_m_s: Vec3::zeros(),
            angular_velocity_i_rad_s: Vec3::zeros(),
            angular_velocity_j_rad_s: Vec3::zeros(),
            mass_i_kg: 3e-8,
            mass_j_kg: 3e-8,
            id_i: 3,
            id_j: 8,
        }
    }

    #[test]
    fn separating_pair_goes_into_tension() {
        let p = params();
        let n = Vec3::new(1.0, 0.0, 0.0);
        let mut s = form(&p, &kin(n, Vec3::zeros())).expect("touching pair bonds");
        let out = apply(&p, &mut s, &kin(n, Vec3::new(1e-3, 0.0, 0.0)), 1e-3);
        let expected = -p.section().normal_n_m * 1e-6;
        assert!((s.normal_force_n - expected).abs() < 1e-15);
        assert!(out.force_i[0] < 0.0, "tension pulls i back toward j");
    }

    #[test]
    fn formation_respects_contact_radius() {
        let p = params();
        let mut k = kin(Vec3::new(1.0, 0.0, 0.0), Vec3::zeros());
        k.distance_m = 1.249 * 4e-4;
        assert!(form(&p, &k).is_some());
        k.distance_m = 1.251 * 4e-4;
        assert!(form(&p, &k).is_none());
        assert!((formation_gap_m(&p, 2e-4, 2e-4) - 1e-4).abs() < 1e-18);
    }

    #[test]
    fn stored_shear_is_rotated_into_new_plane_keeping_magnitude() {
        let v = Vec3::new(0.0, 3.0, 4.0);
        let n = Vec3::new(0.6, 0.8, 0.0);
        let r = rotate_into_plane(v, n);
        assert!(r.dot(&n).abs() < 1e-14);
        assert!((r.norm() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn strength_scatter_has_requested_mean_and_cv_and_ignores_id_order() {
        let cv = 0.1;
        let n = 40_000;
        let xs: Vec<f64> = (0..n).map(|k| strength_factor(42, k, k + 1, cv)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!((mean - 1.0).abs() < 3e-3, "mean {mean}");
        assert!((sd / mean - cv).abs() < 3e-3, "cv {}", sd / mean);
        assert_eq!(strength_factor(42, 5, 9, cv), strength_factor(42, 9, 5, cv));
        assert_ne!(strength_factor(42, 5, 9, cv), strength_factor(43, 5, 9, cv));
    }

    #[test]
    fn anisotropy_factor_along_across_and_through() {
        let p = BondParams {
            anisotropy: 0.3,
            ..params()
        };
        assert!((anisotropy_factor(&p, [1.0, 0.0, 0.0]) - 1.3).abs() < 1e-15);
        assert!((anisotropy_factor(&p, [0.0, -2.0, 0.0]) - 0.7).abs() < 1e-15);
        assert!((anisotropy_factor(&p, [0.0, 0.0, 1.0]) - 1.0).abs() < 1e-15);
        assert!((anisotropy_factor(&p, [1.0, 1.0, 0.0]) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn validate_names_field() {
        let p = BondParams {
            anisotropy: 1.5,
            ..params()
        };
        let e = validate(&p, "interactions[0].bond").unwrap_err();
        assert!(
            e.to_string().contains("interactions[0].bond.anisotropy"),
            "{e}"
        );
        let p = BondParams {
            radius_m: 0.0,
            ..params()
        };
        assert!(
            validate(&p, "b")
                .unwrap_err()
                .to_string()
                .contains("b.radius_m")
        );
    }

    #[test]
    fn bond_time_step_matches_section_5_4_example() {
        // docs/physics.md §5.4: K_n = 13.9 N/m for the paper's film bond; √(m/K_n) ≈ 3.3e-5 s for
        // m = 4/3 π (0.2 mm)³ · 910 kg/m³ (one bond, translation governs).
        let p = params();
        let sec = p.section();
        assert!(
            (sec.normal_n_m - 13.9).abs() < 0.05,
            "K_n {}",
            sec.normal_n_m
        );
        let r = 2e-4;
        let m = 4.0 / 3.0 * std::f64::consts::PI * r * r * r * 910.0;
        let i = 0.4 * m * r * r;
        let dt = stable_time_step(&p, m, i, r, 1).unwrap();
        let expected = 0.2
            * (m / sec.normal_n_m)
                .sqrt()
                .min((i / (sec.bend_nm_rad + sec.shear_n_m * r * r)).sqrt());
        assert!((dt - expected).abs() < 1e-18);
        assert!(((m / 2.0 / sec.normal_n_m).sqrt() - 3.3e-5).abs() < 0.05e-5);
        assert!(stable_time_step(&p, m, i, r, 0).is_none());
        let damped = stable_time_step(
            &BondParams {
                damping_ratio: 0.5,
                ..p.clone()
            },
            m,
            i,
            r,
            1,
        )
        .unwrap();
        assert!((damped / dt - ((1.25f64).sqrt() - 0.5)).abs() < 1e-12);
    }
}
