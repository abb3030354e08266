//! One contact evaluation, composed from the slots of the pair's [`ContactLaw`] resolved into a
//! [`PairLaw`]: geometry → normal (Hertz or JKR) + restitution damping → Mindlin tangential with
//! Coulomb cap → rolling resistance. Formulas: docs/physics.md §1–§3; sign conventions §0 (n points
//! from j to i, δ > 0 is overlap, `F_n > 0` is repulsion).
//!
//! Invariant: with every optional part off the arithmetic is exactly the plain Hertz–Mindlin
//! model (no extra terms are added, not even zeros that could change rounding).

use super::bond::BondParams;
use super::combine;
use super::law::{ContactLaw, DampingModel, FrictionLoad, JkrForm, Normal, Rolling, Tangential};
use super::material::{AdhesiveLoad, CdtForm, FrictionCap, Material, RollingModel};
use super::{Vec3, jkr};

/// A [`ContactLaw`] resolved for one material pair into what the pair kernel reads: effective
/// moduli (docs/physics.md §1.1), the damping factor (§1.2), the slots as flat selectors, and the
/// JKR constants (§3.1). Built once per pair of materials, so the enum slots cost nothing per
/// contact.
#[derive(Debug, Clone)]
pub struct PairLaw {
    pub(crate) e_star: f64,
    pub(crate) g_star: f64,
    /// `γ_n = damping·√(S_n m*)`: EDEM `−2√(5/6)·β ≥ 0`, `β = ln e/√(ln²e + π²)`; Tsuji
    /// `(2/√3)·α(e)` (√2 α √(m* (4/3)E*a) with `S_n = 2E*a`, §1.2).
    pub(crate) damping: f64,
    pub(crate) mu_s: f64,
    pub(crate) mu_r: f64,
    pub(crate) rolling: RollingModel,
    /// sds: k_roll (N/m) and γ_roll (N·s/m) (§2.4).
    pub(crate) k_roll: f64,
    pub(crate) gamma_roll: f64,
    pub(crate) cdt_form: CdtForm,
    pub(crate) eta_r: f64,
    /// The JKR surface energy γ; 0 under the Hertz normal (the kernel's branch on `γ > 0` is
    /// the resolved [`Normal`] slot).
    pub(crate) gamma: f64,
    /// JKR in LAMMPS's hysteretic form (§3.2): forms at touch, stiffnesses from `a`, active in
    /// the gap down to the pull-off overlap.
    pub(crate) jkr_hysteretic: bool,
    pub(crate) limit_force: bool,
    /// The Coulomb cap's load under Hertz ([`FrictionLoad::PositiveNormal`] or
    /// [`FrictionLoad::AbsNormal`]).
    pub(crate) friction_cap: FrictionCap,
    /// Under JKR: the load the Coulomb cap and the rolling law see ([`FrictionLoad::Adhesive`],
    /// §3.1).
    pub(crate) adhesive_load: AdhesiveLoad,
    pub(crate) rescale: bool,
    pub(crate) bond: Option<BondParams>,
    /// `√(S_t/S_n) = √(4G*/E*)`, so `√(S_t m*) = √(S_t/S_n)·√(S_n m*)` costs no extra root.
    pub(crate) sqrt_t_over_n: f64,
    /// JKR: `√(πγ/E*)` (the root's `c = 2R*·this`) and `4√(πγE*)` (the attractive coefficient).
    pub(crate) jkr_c_per_r: f64,
    pub(crate) jkr_attract: f64,
    /// `2F_c/R* = 6πγ` of the Thornton load `|F_JKR + 2F_c|` (§3.1).
    pub(crate) jkr_two_fc_per_r: f64,
    /// EDEM cut-off overlap at R* = 1 m, `δ_c(1) < 0`: `δ_c(R*) = δ_c(1)·R*^{1/3}` exactly (a_c ∝
    /// R*^{2/3} in both terms of δ(a_c), §3.1), so the range test needs no root per pair. Under
    /// the hysteretic form the pull-off overlap at R* = 1 m, also ∝ R*^{1/3} (§3.2).
    pub(crate) jkr_cutoff_unit: f64,
}

impl PairLaw {
    /// Resolve `law` (checked by [`ContactLaw::validate`]) for a contact of materials `a`, `b`.
    pub fn new(a: &Material, b: &Material, law: &ContactLaw) -> PairLaw {
        let e_star = combine::effective_youngs_modulus_pa(a, b);
        let g_star = combine::effective_shear_modulus_pa(a, b);
        let ln_e = law.damping.restitution.ln();
        let beta = ln_e / (ln_e * ln_e + std::f64::consts::PI * std::f64::consts::PI).sqrt();
        let (gamma, adhesive_load, form) = match law.normal {
            Normal::Hertz => (0.0, AdhesiveLoad::Repulsive, JkrForm::EdemV1),
            Normal::Jkr {
                surface_energy_j_m2,
                load,
                form,
            } => (surface_energy_j_m2, load, form),
        };
        let jkr_hysteretic = form == JkrForm::Hysteretic;
        let damping = match law.damping.model {
            DampingModel::Restitution => -2.0 * (5.0f64 / 6.0).sqrt() * beta,
            DampingModel::Tsuji => 2.0 / 3.0f64.sqrt() * tsuji_alpha(law.damping.restitution),
        };
        let Tangential::Mindlin {
            friction,
            load,
            rescale,
        } = law.tangential;
        let friction_cap = match load {
            FrictionLoad::AbsNormal => FrictionCap::AbsNormal,
            FrictionLoad::PositiveNormal | FrictionLoad::Adhesive => FrictionCap::PositiveNormal,
        };
        let (mut k_roll, mut gamma_roll) = (0.0, 0.0);
        let (rolling, mu_r, cdt_form, eta_r) = match law.rolling {
            Rolling::None => (RollingModel::None, 0.0, CdtForm::Edem, 0.0),
            Rolling::Sds {
                stiffness_n_m,
                damping_n_s_m,
                coefficient,
            } => {
                (k_roll, gamma_roll) = (stiffness_n_m, damping_n_s_m);
                (RollingModel::Sds, coefficient, CdtForm::Edem, 0.0)
            }
            Rolling::ConstantTorque {
                coefficient, form, ..
            } => (RollingModel::Cdt, coefficient, form, 0.0),
            Rolling::ElasticPlastic {
                coefficient,
                damping_ratio,
                ..
            } => (
                RollingModel::Epsd,
                coefficient,
                CdtForm::Edem,
                damping_ratio,
            ),
        };
        PairLaw {
            e_star,
            g_star,
            damping,
            mu_s: friction,
            mu_r,
            rolling,
            k_roll,
            gamma_roll,
            cdt_form,
            eta_r,
            gamma,
            jkr_hysteretic,
            limit_force: law.damping.limit_force,
            friction_cap,
            adhesive_load,
            rescale,
            bond: law.bond.clone(),
            sqrt_t_over_n: (4.0 * g_star / e_star).sqrt(),
            jkr_c_per_r: 2.0 * (std::f64::consts::PI * gamma / e_star).sqrt(),
            jkr_attract: 4.0 * (std::f64::consts::PI * gamma * e_star).sqrt(),
            jkr_two_fc_per_r: 6.0 * std::f64::consts::PI * gamma,
            jkr_cutoff_unit: if gamma <= 0.0 {
                0.0
            } else if jkr_hysteretic {
                jkr::pull_off_overlap(gamma, e_star, 1.0)
            } else {
                jkr::cutoff_overlap(gamma, e_star, 1.0)
            },
        }
    }

    /// Extra gap beyond touching within which this law acts (|δ_c| for JKR V1, §3.1; the
    /// pull-off overlap for the hysteretic form, §3.2), for a pair whose effective radius is at
    /// most `r_star_max`.
    pub fn range_m(&self, r_star_max: f64) -> f64 {
        if self.gamma <= 0.0 {
            0.0
        } else if self.jkr_hysteretic {
            -jkr::pull_off_overlap(self.gamma, self.e_star, r_star_max)
        } else {
            -jkr::cutoff_overlap(self.gamma, self.e_star, r_star_max)
        }
    }
}

/// Tsuji's fit of the damping constant to the restitution, as LAMMPS `damping tsuji` evaluates
/// it (Marshall 2009 eq. 53): `α(e) = 1.2728 − 4.2783e + 11.087e² − 22.348e³ + 27.467e⁴ −
/// 18.022e⁵ + 4.8218e⁶` (docs/physics.md §1.2).
pub fn tsuji_alpha(e: f64) -> f64 {
    1.2728 - 4.2783 * e + 11.087 * e * e - 22.348 * e.powi(3) + 27.467 * e.powi(4)
        - 18.022 * e.powi(5)
        + 4.8218 * e.powi(6)
}

/// Per-contact history ("state"), keyed by the ordered pair (min id, max id) and carried across
/// neighbour-list rebuilds (§0).
#[derive(Debug, Clone, Default)]
pub struct ContactHistory {
    /// Tangential spring ξ (m), in the current contact plane (§1.3).
    pub xi: Vec3,
    /// EPSD accumulated spring torque `M_k` (N·m, §2.2); sds rolling displacement `ξ_r` (m, §2.4).
    pub roll: Vec3,
    /// JKR warm start: √a of the previous step (§3.1).
    pub jkr_x: f64,
    /// The contact is live (δ > 0, or within the JKR range); under the hysteretic JKR form also
    /// "formed": a contact that is not live forms only at touch (§3.2).
    pub active: bool,
    /// Boxed so that the history of an ordinary contact stays small (one cache line plus a
    /// pointer): bonds are rare, contacts are the hot loop.
    pub bond: Option<Box<super::bond::BondState>>,
    /// Set by the pair kernel when the bond broke this step; collected serially.
    pub bond_broken: bool,
}

impl ContactHistory {
    /// Contact ended: forget the springs (the bond, if any, is kept).
    #[inline]
    pub fn end(&mut self) {
        self.xi = Vec3::zeros();
        self.roll = Vec3::zeros();
        self.jkr_x = 0.0;
        self.active = false;
    }
}

/// Geometry and kinematics of one contact (§0). For a wall, `j` is the wall: `l_j = 0`,
/// `ω_j = 0`, `v_rel = v_i − v_wall`, infinite mass and inertia.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub n: Vec3,
    pub delta: f64,
    pub r_star: f64,
    pub m_star: f64,
    pub l_i: f64,
    pub l_j: f64,
    /// `v_i − v_j` (centre velocities).
    pub v_rel: Vec3,
    pub omega_i: Vec3,
    pub omega_j: Vec3,
    pub inertia_i: f64,
    /// `f64::INFINITY` for a wall.
    pub inertia_j: f64,
    /// `I + m R²` of each side (for the rolling inertia `I_r` of §2.2); infinite for a wall.
    pub roll_i: f64,
    pub roll_j: f64,
}

impl Geometry {
    /// `I_r = [1/(I_i + m_iR_i²) + 1/(I_j + m_jR_j²)]⁻¹` (§2.2); `I_i + m_iR_i²` for a wall.
    #[inline]
    fn inertia_roll(&self) -> f64 {
        if self.roll_j.is_infinite() {
            self.roll_i
        } else {
            self.roll_i * self.roll_j / (self.roll_i + self.roll_j)
        }
    }
}

/// Force on i (j gets −force), torques on i and j, and the pure couple on i (for wall reactions).
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactForce {
    pub force: Vec3,
    pub torque_i: Vec3,
    pub torque_j: Vec3,
    pub couple_i: Vec3,
}

/// Evaluate one contact and advance its history by `dt` (`inv_dt` = `1/dt`, hoisted out of the
/// pair loop by the caller). Returns `None` (history ended) when the pair is out of range: δ ≤ 0
/// without cohesion, δ < δ_c with JKR.
#[inline(always)]
pub fn evaluate(
    law: &PairLaw,
    g: &Geometry,
    h: &mut ContactHistory,
    dt: f64,
    inv_dt: f64,
) -> Option<ContactForce> {
    let delta = g.delta;
    // Normal elastic part (§1.2 Hertz or §3.1 JKR V1), the load the Coulomb cap and the rolling
    // law see under JKR (`adhesive`, §3.1: never the net F_JKR), and √(R*δ) (for the stiffnesses
    // S_n, S_t). The root is taken in each branch: a shared `if` after them was compiled into two
    // roots and a select.
    let (f_e, adhesive, sqrt_rd) = if law.gamma > 0.0 {
        // The hysteretic form forms only at touch (§3.2).
        if law.jkr_hysteretic && !h.active && delta <= 0.0 {
            h.end();
            return None;
        }
        // δ < δ_c(R*) ⇔ (δ/δ_c(1))³ > R* for δ < 0 (δ_c(1) < 0); δ_po likewise (§3.2).
        if delta < 0.0 {
            let q = delta / law.jkr_cutoff_unit;
            if q * q * q > g.r_star {
                h.end();
                return None;
            }
        }
        let x = jkr::root(law.jkr_c_per_r * g.r_star, g.r_star * delta, h.jkr_x);
        h.jkr_x = x;
        let a = x * x;
        // F_JKR = 4E*a³/(3R*) − 4√(πγE*) a^{3/2}, with a^{3/2} = x³.
        let f_hertz = 4.0 * law.e_star * a * a * a / (3.0 * g.r_star);
        let f_jkr = f_hertz - law.jkr_attract * a * x;
        let load = match law.adhesive_load {
            AdhesiveLoad::Repulsive => f_hertz,
            AdhesiveLoad::Thornton => (f_jkr + law.jkr_two_fc_per_r * g.r_star).abs(),
        };
        // EPSD's secant k_n of the Hertz part, (4/3)E*·a: positive whenever a > 0, in the gap too.
        let k_n = 4.0 / 3.0 * law.e_star * a;
        // V1: NaN in the attractive gap (δ < 0), where it is not used; hysteretic: a (§3.2).
        let srd = if law.jkr_hysteretic {
            a
        } else {
            (g.r_star * delta).sqrt()
        };
        (f_jkr, AdhesiveContact { load, k_n }, srd)
    } else {
        if delta <= 0.0 {
            h.end();
            return None;
        }
        // F = 4/3 E* √R* δ^{3/2} = (2/3)·S_n·δ with S_n = 2E*√(R*δ): one root, shared below.
        let srd = (g.r_star * delta).sqrt();
        let f_e = 2.0 / 3.0 * (2.0 * law.e_star * srd) * delta;
        (f_e, AdhesiveContact::default(), srd)
    };
    h.active = true;
    if delta <= 0.0 && !law.jkr_hysteretic {
        // JKR in the gap: no dashpot, no tangential spring (§3.1, UNVERIFIED choice), but the
        // rolling law still sees the repulsive load (§3.1, §8 B12).
        h.xi = Vec3::zeros();
        let mut out = ContactForce {
            force: f_e * g.n,
            ..Default::default()
        };
        if law.rolling == RollingModel::Sds {
            sds(
                law,
                g,
                h,
                (f_e + law.jkr_two_fc_per_r * g.r_star).abs(),
                dt,
                &mut out,
            );
        } else if law.rolling != RollingModel::None && adhesive.load > 0.0 {
            rolling(law, g, h, adhesive.load, adhesive.k_n, dt, inv_dt, &mut out);
        } else {
            h.roll = Vec3::zeros();
        }
        return Some(out);
    }
    let n = g.n;
    let v_c = g.v_rel - (g.l_i * g.omega_i + g.l_j * g.omega_j).cross(&n);
    let v_n = v_c.dot(&n);
    let v_t = v_c - v_n * n;

    let s_n = 2.0 * law.e_star * sqrt_rd;
    let gamma_n = law.damping * (s_n * g.m_star).sqrt();
    let mut f_n = f_e - gamma_n * v_n;
    if law.limit_force {
        f_n = f_n.max(f_e.min(0.0));
    }

    // Tangential, §1.3 steps 1–5.
    let s_t = 8.0 * law.g_star * sqrt_rd;
    let old = h.xi;
    let mut xi = old - old.dot(&n) * n;
    if law.rescale {
        let (m_old, m_new) = (old.norm(), xi.norm());
        if m_new > 0.0 {
            xi *= m_old / m_new;
        }
    }
    xi += v_t * dt;
    let f_te = -s_t * xi;
    let cap_normal = if law.gamma > 0.0 {
        adhesive.load
    } else {
        match law.friction_cap {
            FrictionCap::PositiveNormal => f_n.max(0.0),
            FrictionCap::AbsNormal => f_n.abs(),
        }
    };
    let f_lim = law.mu_s * cap_normal;
    let f_te2 = f_te.norm_squared();
    let f_t = if f_te2 > f_lim * f_lim {
        let f_t = f_te * (f_lim / f_te2.sqrt());
        xi = -f_t / s_t;
        f_t
    } else {
        f_te - (gamma_n * law.sqrt_t_over_n) * v_t
    };
    h.xi = xi;

    let force = f_n * n + f_t;
    let nxft = n.cross(&f_t);
    let mut out = ContactForce {
        force,
        torque_i: -g.l_i * nxft,
        torque_j: -g.l_j * nxft,
        couple_i: Vec3::zeros(),
    };
    if law.rolling == RollingModel::Sds {
        // LAMMPS's critical normal force (§2.4).
        let f_crit = if law.gamma > 0.0 {
            (f_e + law.jkr_two_fc_per_r * g.r_star).abs()
        } else {
            f_n.abs()
        };
        sds(law, g, h, f_crit, dt, &mut out);
    } else if law.rolling != RollingModel::None {
        if law.gamma > 0.0 {
            if adhesive.load > 0.0 {
                rolling(law, g, h, adhesive.load, adhesive.k_n, dt, inv_dt, &mut out);
            }
        } else if f_e > 0.0 {
            rolling(law, g, h, f_e, f_e / delta, dt, inv_dt, &mut out);
        }
    }
    Some(out)
}

/// The load and the EPSD normal stiffness a JKR contact hands to the Coulomb cap and the rolling
/// law (§3.1); unused (zero) for Hertz contacts.
#[derive(Debug, Clone, Copy, Default)]
struct AdhesiveContact {
    load: f64,
    k_n: f64,
}

/// Rolling resistance (§2.1 CDT, §2.2 EPSD) under the normal load `f_roll` (the elastic Hertz
/// force, or under JKR the load of §3.1) with EPSD secant stiffness `k_n`; adds couples to `out`.
/// Inlined: a call here made the contact's output round-trip through memory (a profile showed
/// ~7 % of the step there).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rolling(
    law: &PairLaw,
    g: &Geometry,
    h: &mut ContactHistory,
    f_roll: f64,
    k_n: f64,
    dt: f64,
    inv_dt: f64,
    out: &mut ContactForce,
) {
    let n = g.n;
    match law.rolling {
        RollingModel::None | RollingModel::Sds => {}
        RollingModel::Cdt => match law.cdt_form {
            CdtForm::Edem => {
                // τ_i = −μ_r F_n^e l_i ω̂_i, limited so it cannot reverse the spin in one step.
                let ci = cdt_couple(law.mu_r * f_roll * g.l_i, g.omega_i, g.inertia_i, inv_dt);
                let cj = cdt_couple(law.mu_r * f_roll * g.l_j, g.omega_j, g.inertia_j, inv_dt);
                out.torque_i += ci;
                out.torque_j += cj;
                out.couple_i += ci;
            }
            CdtForm::Relative => {
                let w = g.omega_i - g.omega_j;
                let w_t = w - w.dot(&n) * n;
                let c = cdt_couple(law.mu_r * f_roll * g.r_star, w_t, g.inertia_roll(), inv_dt);
                out.torque_i += c;
                out.torque_j -= c;
                out.couple_i += c;
            }
        },
        RollingModel::Epsd => {
            let w = g.omega_i - g.omega_j;
            let w_t = w - w.dot(&n) * n;
            let k_r = 2.25 * k_n * law.mu_r * law.mu_r * g.r_star * g.r_star;
            // rot⊥: project the stored torque on the new plane, keep its magnitude.
            let old = h.roll;
            let mut m_k = old - old.dot(&n) * n;
            let m_new = m_k.norm();
            if m_new > 0.0 {
                m_k *= old.norm() / m_new;
            }
            m_k += k_r * dt * w_t;
            let m_m = law.mu_r * g.r_star * f_roll;
            let m_k2 = m_k.norm_squared();
            let m_d = if m_k2 > m_m * m_m {
                m_k *= m_m / m_k2.sqrt();
                Vec3::zeros()
            } else {
                law.eta_r * 2.0 * (g.inertia_roll() * k_r).sqrt() * w_t
            };
            h.roll = m_k;
            let c = -(m_k + m_d);
            out.torque_i += c;
            out.torque_j -= c;
            out.couple_i += c;
        }
    }
}

/// LAMMPS `rolling sds` (§2.4) under the critical normal force `f_crit`: the rolling displacement
/// `ξ_r` (in `h.roll`) is turned into the new contact plane keeping its length (when its normal
/// part matters, `|ξ_r·n| k_roll > 1e−10 F_r,crit`), advanced by `v_rl Δt`, `v_rl = R*(ω_rel × n)`;
/// `F_r = −k_roll ξ_r − γ_roll v_rl`, and above `F_r,crit = μ_roll f_crit` scaled onto it with
/// `ξ_r` reset to match (or zero if `ξ_r = 0`). The couple `R* n × F_r` acts on i, its opposite
/// on j.
#[inline(always)]
fn sds(
    law: &PairLaw,
    g: &Geometry,
    h: &mut ContactHistory,
    f_crit: f64,
    dt: f64,
    out: &mut ContactForce,
) {
    let n = g.n;
    let v_rl = g.r_star * (g.omega_i - g.omega_j).cross(&n);
    let cap = law.mu_r * f_crit;
    let mut xi = h.roll;
    let normal_part = xi.dot(&n);
    if normal_part.abs() * law.k_roll > 1e-10 * cap {
        let length = xi.norm();
        xi -= normal_part * n;
        let projected = xi.norm();
        xi *= if projected > 0.0 {
            length / projected
        } else {
            0.0
        };
    }
    xi += v_rl * dt;
    let mut f_r = -law.k_roll * xi - law.gamma_roll * v_rl;
    let f_r_norm = f_r.norm();
    if f_r_norm > cap {
        if xi.norm() != 0.0 {
            xi = -(cap * f_r / f_r_norm + law.gamma_roll * v_rl) / law.k_roll;
            f_r *= cap / f_r_norm;
        } else {
            f_r = Vec3::zeros();
        }
    }
    h.roll = xi;
    let c = g.r_star * n.cross(&f_r);
    out.torque_i += c;
    out.torque_j -= c;
    out.couple_i += c;
}

/// `−M ω̂`, with |M| reduced so that `|M| dt ≤ I |ω|` (§2.1 moment limiter).
///
/// Written without a root in the limited case: `|M| ≥ I|ω|/dt ⇔ M² ≥ (I/dt)²|ω|²`, and then the
/// couple is `−(I/dt) ω`.
#[inline(always)]
fn cdt_couple(magnitude: f64, omega: Vec3, inertia: f64, inv_dt: f64) -> Vec3 {
    let w2 = omega.norm_squared();
    if w2 == 0.0 {
        return Vec3::zeros();
    }
    let i_dt = inertia * inv_dt;
    if magnitude * magnitude >= i_dt * i_dt * w2 {
        -i_dt * omega
    } else {
        -(magnitude / w2.sqrt()) * omega
    }
}
