//! Combination rules: what a contact of two bodies uses, formed from the two bodies' own values
//! (docs/physics.md §1.1, §1.5), and the pair values of two materials that have each their own
//! interaction (the soil layers of a mixture, docs/physics.md §7.3). The pair kernels and the lab
//! call these; no other place combines two bodies or two materials.

use std::ops::{Add, Div, Mul};

use super::material::{Interaction, Material};

/// `1/E* = (1 − ν_a²)/E_a + (1 − ν_b²)/E_b` (docs/physics.md §1.1).
pub fn effective_youngs_modulus_pa(a: &Material, b: &Material) -> f64 {
    let (ea, eb) = (a.youngs_modulus_pa(), b.youngs_modulus_pa());
    1.0 / ((1.0 - a.poisson * a.poisson) / ea + (1.0 - b.poisson * b.poisson) / eb)
}

/// `1/G* = (2 − ν_a)/G_a + (2 − ν_b)/G_b` (docs/physics.md §1.1).
pub fn effective_shear_modulus_pa(a: &Material, b: &Material) -> f64 {
    1.0 / ((2.0 - a.poisson) / a.shear_modulus_pa + (2.0 - b.poisson) / b.shear_modulus_pa)
}

/// `1/x* = 1/x_a + 1/x_b`, written `x_a x_b/(x_a + x_b)`: the effective radius R* and mass m* of
/// two spheres (docs/physics.md §1.1). Generic so that the two-lane kernel forms it with the
/// same operations. A wall is the limit of infinite radius and mass: `R* = R_i`, `m* = m_i`
/// (docs/physics.md §1.5).
#[inline(always)]
pub fn effective<T: Copy + Add<Output = T> + Mul<Output = T> + Div<Output = T>>(a: T, b: T) -> T {
    a * b / (a + b)
}

/// The interaction between two materials that each have their own (two soil layers): the
/// arithmetic mean of restitution, sliding friction, rolling friction and surface energy; the
/// model choices and every other value are `a`'s.
pub fn mean_interaction(a: &Interaction, b: &Interaction) -> Interaction {
    Interaction {
        restitution: 0.5 * (a.restitution + b.restitution),
        static_friction: 0.5 * (a.static_friction + b.static_friction),
        rolling_friction: 0.5 * (a.rolling_friction + b.rolling_friction),
        surface_energy_j_m2: 0.5 * (a.surface_energy_j_m2 + b.surface_energy_j_m2),
        ..a.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/physics.md §1.1: two identical materials give `S_t/S_n = 4G*/E* = 2(1−ν)/(2−ν)`.
    #[test]
    fn stiffness_ratio_of_identical_materials() {
        let m = Material {
            density_kg_m3: 2600.0,
            shear_modulus_pa: 1e7,
            poisson: 0.3,
        };
        let ratio = 4.0 * effective_shear_modulus_pa(&m, &m) / effective_youngs_modulus_pa(&m, &m);
        assert!((ratio - 2.0 * 0.7 / 1.7).abs() < 1e-12, "{ratio}");
        assert_eq!(effective(2.0, 2.0), 1.0);
    }
}
