//! Particle scaling (coarse graining) by a factor h, docs/physics.md §6 (Feng & Owen 2014 similarity,
//! the paper's eqs. 1–2 with λ_L = h, λ_T = h, λ_ρ = 1).
//!
//! One transform shared by every experiment, and the only place in the lab where the scaling
//! factor multiplies anything: [`ParticleScaling::factor`] gives the factor of any [`Quantity`],
//! [`ParticleScaling::apply`] scales one value (radii, γ) and [`ParticleScaling::bond`] a bond
//! parameter set. The factor's range is [`super::range::SCALING_FACTOR`]. Invariants:
//! - h = 1 is the identity, bit for bit (every factor is exactly 1.0).
//! - Hertz with unchanged E, restitution damping, Coulomb and rolling friction need no change;
//!   JKR needs γ × h; bonds need S_n, S_t × 1/h, R_B × h, σ_c, τ_c unchanged.
//! - Gravity breaks exact similarity (accelerations would have to scale by 1/h); callers keep g.
//! - Bond viscosity η is left unchanged: coarse-graining a body of fixed size keeps its strain
//!   rate, and a bond's strain rate `v_n/L₀` equals it at every h (under full pair similarity with
//!   λ_T = h one would multiply η by h instead). Plasticity (a strain) and anisotropy are invariant.

use serde::Serialize;

use crate::dem::bond::BondParams;
use crate::lab::LabError;

use super::range::SCALING_FACTOR;

/// A physical quantity whose value changes under particle scaling (§6 table).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// length, radius, overlap, bond radius R_B: h
    Length,
    /// time, time step: h
    Time,
    /// velocity: 1
    Velocity,
    /// acceleration: 1/h
    Acceleration,
    /// mass, energy: h³
    Mass,
    Energy,
    /// force, area: h²
    Force,
    Area,
    /// torque / moment: h³
    Moment,
    /// moment of inertia: h⁵
    Inertia,
    /// stress, E, G, σ_c, τ_c, cohesion energy density k_c: 1
    Stress,
    /// contact stiffness K (N/m): h
    ContactStiffness,
    /// bond stiffness per area S_n, S_t (N/m³): 1/h
    BondStiffnessPerArea,
    /// damping coefficient γ_n (N·s/m): h²
    DampingCoefficient,
    /// JKR surface energy γ (J/m²): h
    SurfaceEnergy,
    /// restitution, friction coefficients, Poisson ratio: 1
    Dimensionless,
}

/// The scaling h = model particle size / reference particle size (h > 1 coarsens). Serializes
/// as the number h (the `scaling_factor` of a result's settings).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ParticleScaling {
    h: f64,
}

impl ParticleScaling {
    /// `field` names the spec field for the error message; h must lie in
    /// [`SCALING_FACTOR`].
    pub fn new(h: f64, field: &str) -> Result<Self, LabError> {
        SCALING_FACTOR
            .check(field, h)
            .map(|h| ParticleScaling { h })
    }

    pub fn identity() -> Self {
        ParticleScaling { h: 1.0 }
    }

    pub fn h(&self) -> f64 {
        self.h
    }

    /// The factor by which a quantity of this kind is multiplied (§6 table).
    pub fn factor(&self, q: Quantity) -> f64 {
        let h = self.h;
        match q {
            Quantity::Length
            | Quantity::Time
            | Quantity::ContactStiffness
            | Quantity::SurfaceEnergy => h,
            Quantity::Velocity | Quantity::Stress | Quantity::Dimensionless => 1.0,
            Quantity::Acceleration | Quantity::BondStiffnessPerArea => 1.0 / h,
            Quantity::Force | Quantity::Area | Quantity::DampingCoefficient => h * h,
            Quantity::Mass | Quantity::Energy | Quantity::Moment => h * h * h,
            Quantity::Inertia => h.powi(5),
        }
    }

    /// Scale one value of a quantity.
    pub fn apply(&self, q: Quantity, value: f64) -> f64 {
        value * self.factor(q)
    }

    /// A length (radius, spacing) at model size: `h · x`.
    pub fn length(&self, reference_m: f64) -> f64 {
        self.apply(Quantity::Length, reference_m)
    }

    /// The JKR surface energy at model size: `h · γ` (JKR is similar only with γ scaled, §6).
    pub fn surface_energy(&self, reference_j_m2: f64) -> f64 {
        self.apply(Quantity::SurfaceEnergy, reference_j_m2)
    }

    /// A bond parameter set for particles h times larger: `S → S/h`, `R_B → h R_B`, stresses,
    /// the contact-radius factor and all mechanism parameters unchanged.
    pub fn bond(&self, p: &BondParams) -> BondParams {
        BondParams {
            normal_stiffness_n_m3: self
                .apply(Quantity::BondStiffnessPerArea, p.normal_stiffness_n_m3),
            shear_stiffness_n_m3: self
                .apply(Quantity::BondStiffnessPerArea, p.shear_stiffness_n_m3),
            radius_m: self.apply(Quantity::Length, p.radius_m),
            ..p.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Vec3;
    use crate::dem::bond::{self, PairKinematics};

    /// A free bonded pair released with a relative velocity (velocity Verlet on two spheres).
    /// Returns the bond normal force over time.
    fn free_pair(radius_m: f64, density: f64, p: &BondParams, dt: f64, steps: usize) -> Vec<f64> {
        let m = 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3) * density;
        let mut x = [Vec3::new(2.0 * radius_m, 0.0, 0.0), Vec3::zeros()];
        let mut v = [Vec3::new(0.3, 0.05, 0.0), Vec3::new(-0.1, 0.0, 0.02)];
        let mut w = [Vec3::new(0.0, 0.0, 40.0 / radius_m * 1e-4), Vec3::zeros()];
        let inertia = 0.4 * m * radius_m * radius_m;
        let kin = |x: &[Vec3; 2], v: &[Vec3; 2], w: &[Vec3; 2]| {
            let d = x[0] - x[1];
            PairKinematics {
                normal: d / d.norm(),
                distance_m: d.norm(),
                radius_i_m: radius_m,
                radius_j_m: radius_m,
                velocity_i_m_s: v[0],
                velocity_j_m_s: v[1],
                angular_velocity_i_rad_s: w[0],
                angular_velocity_j_rad_s: w[1],
                mass_i_kg: m,
                mass_j_kg: m,
                id_i: 0,
                id_j: 1,
            }
        };
        let mut state = bond::form(p, &kin(&x, &v, &w)).expect("touching pair bonds");
        let mut out = Vec::with_capacity(steps);
        for _ in 0..steps {
            let o = bond::apply(p, &mut state, &kin(&x, &v, &w), dt);
            assert!(!o.broken);
            let a = [o.force_i / m, -o.force_i / m];
            let al = [o.torque_i / inertia, o.torque_j / inertia];
            for k in 0..2 {
                v[k] += a[k] * dt;
                w[k] += al[k] * dt;
                x[k] += v[k] * dt;
            }
            out.push(state.normal_force_n);
        }
        out
    }

    #[test]
    fn scaled_bonded_pair_reproduces_force_time_curve() {
        let base = BondParams {
            critical_normal_stress_pa: 1e9,
            critical_shear_stress_pa: 1e9,
            ..crate::lab::film::paper_bond()
        };
        let r = 2e-4;
        let dt = 2e-7;
        let reference = free_pair(r, 910.0, &base, dt, 4000);
        for h in [2.0, 4.0] {
            let s = ParticleScaling::new(h, "h").unwrap();
            let scaled = free_pair(
                s.apply(Quantity::Length, r),
                910.0,
                &s.bond(&base),
                s.apply(Quantity::Time, dt),
                4000,
            );
            let peak = reference.iter().fold(0.0f64, |a, f| a.max(f.abs()));
            for (f0, f1) in reference.iter().zip(&scaled) {
                assert!(
                    (f1 / s.factor(Quantity::Force) - f0).abs() < 1e-9 * peak,
                    "h = {h}: {f0} vs {f1}"
                );
            }
        }
    }

    #[test]
    fn identity_and_table() {
        let one = ParticleScaling::identity();
        let p = crate::lab::film::paper_bond();
        assert_eq!(one.bond(&p), p);
        let s = ParticleScaling::new(2.0, "h").unwrap();
        assert_eq!(s.factor(Quantity::Inertia), 32.0);
        assert_eq!(s.factor(Quantity::Moment), 8.0);
        assert_eq!(s.factor(Quantity::BondStiffnessPerArea), 0.5);
        assert_eq!(s.factor(Quantity::SurfaceEnergy), 2.0);
        // Bond stiffness K = S A scales like a contact stiffness (h), i.e. the paper's
        // "stiffness scales by h" is K, not S (§6).
        let k0 = p.section().normal_n_m;
        let k1 = s.bond(&p).section().normal_n_m;
        assert!((k1 / k0 - s.factor(Quantity::ContactStiffness)).abs() < 1e-12);
        let e = ParticleScaling::new(0.0, "tensile.h").unwrap_err();
        assert!(e.to_string().contains("tensile.h"));
    }
}
