//! Rolling and sliding resistance under JKR adhesion (docs/physics.md §3.1, §8 B12): an adhesive grain
//! must stay where it stuck, on an incline, on a vertical wall and on another grain.
//!
//! Why these exist: the rolling law used to see the *net* JKR force, which is ≈ 0 at rest and < 0
//! in tension, so a sphere glued to a vertical wall by 9× its weight rolled down it at 5/7 g. The
//! cases without adhesion check the closed-form rolling rates, so a law that simply froze every
//! contact would fail them.

mod engine_support;

use demcal::dem::{
    AdhesiveLoad, ContactLaw, Interaction, Material, ParticleInit, Rolling, RollingModel,
    TimeStepRule, Vec3, Wall, WallShape,
};
use engine_support::*;

const G: f64 = 9.81;
/// 4 mm grains (radius 2 mm) of demcal's default soil material.
const R: f64 = 2e-3;

fn soil() -> Material {
    Material {
        density_kg_m3: 2600.0,
        shear_modulus_pa: 5e6,
        poisson: 0.3,
    }
}

/// γ whose peak pull-off `3πγR*` is `times` the grain's weight (R* = R against a wall).
fn gamma_for_pull_off(times: f64, r_star: f64) -> f64 {
    times * sphere_mass(&soil(), R) * G / (3.0 * std::f64::consts::PI * r_star)
}

/// The law of these cases as an EDEM sheet: γ = 0 is Hertz–Mindlin, γ > 0 JKR.
fn law(model: RollingModel, gamma: f64, load: AdhesiveLoad) -> ContactLaw {
    Interaction {
        restitution: 0.3,
        static_friction: 0.5,
        rolling_friction: 0.1,
        rolling_model: model,
        rolling_damping_ratio: if model == RollingModel::Epsd {
            0.3
        } else {
            0.0
        },
        surface_energy_j_m2: gamma,
        adhesive_load: load,
        ..Default::default()
    }
    .law("law")
    .expect("valid law")
}

/// JKR overlap at which the net force is zero, `δ₀ = a₀²/(3R*)`, `a₀ = (9πγR*²/E*)^{1/3}`.
fn zero_load_overlap(gamma: f64, e_star: f64, r_star: f64) -> f64 {
    let a0 = (9.0 * std::f64::consts::PI * gamma * r_star * r_star / e_star).cbrt();
    a0 * a0 / (3.0 * r_star)
}

/// One sphere on a plane wall whose normal makes `theta_deg` with the vertical (0 = floor,
/// 90 = vertical wall), started at rest at the zero-load overlap (Hertz: touching). Returns the
/// displacement history (time, displacement along the downhill direction).
fn on_plane(theta_deg: f64, it: ContactLaw, duration_s: f64) -> Vec<(f64, f64)> {
    let th = theta_deg.to_radians();
    let normal = Vec3::new(th.sin(), 0.0, th.cos());
    let downhill = Vec3::new(th.cos(), 0.0, -th.sin());
    let gamma = it.surface_energy_j_m2();
    let step = step_for(match it.rolling {
        Rolling::ElasticPlastic { .. } => RollingModel::Epsd,
        _ => RollingModel::Cdt,
    });
    let mut w = one_material_world(soil(), it, Vec3::new(0.0, 0.0, -G), step);
    w.add_wall(Wall {
        shape: WallShape::Plane {
            point_m: [0.0; 3],
            normal: [normal.x, normal.y, normal.z],
        },
        material: 0,
        velocity_m_s: Vec3::zeros(),
    })
    .unwrap();
    let es = e_star(&soil());
    let delta = if gamma > 0.0 {
        zero_load_overlap(gamma, es, R)
    } else {
        0.0
    };
    let x0 = (R - delta) * normal;
    let id = w.add_particle(ParticleInit::new(0, R, x0)).unwrap();
    let mut out = vec![];
    while w.time_s() < duration_s {
        w.step().unwrap();
        out.push((w.time_s(), (w.position(id) - x0).dot(&downhill)));
    }
    out
}

/// Time-step fraction of the Rayleigh step for a model. Type A's couple only cancels the spin it
/// finds at the start of a step (the one-step moment limiter, §2.1), so a held sphere creeps at
/// `v ≈ R α Δt`, α the angular acceleration gravity's moment would give (§2.3): on the vertical
/// wall 7.6e−4 m/s at 0.2 T_R, which crosses 0.05 R in 0.13 s. At 0.05 T_R the creep stays 4×
/// smaller; Type C holds at any step.
fn step_for(model: RollingModel) -> TimeStepRule {
    match model {
        RollingModel::Cdt => TimeStepRule::Fraction(0.05),
        _ => TimeStepRule::Fraction(0.2),
    }
}

/// Largest |displacement| over the history.
fn max_travel(h: &[(f64, f64)]) -> f64 {
    h.iter().map(|p| p.1.abs()).fold(0.0, f64::max)
}

/// Constant acceleration fitted to the second half of a displacement history (`s = s₀ + v₀t +
/// a t²/2`, by least squares on the three coefficients).
fn fitted_acceleration(h: &[(f64, f64)]) -> f64 {
    let half = &h[h.len() / 2..];
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(t, s) in half {
        let row = nalgebra::Vector3::new(1.0, t, 0.5 * t * t);
        ata += row * row.transpose();
        atb += row * s;
    }
    ata.lu().solve(&atb).expect("well-posed fit")[2]
}

fn b12_holds(theta_deg: f64, model: RollingModel, load: AdhesiveLoad) {
    let it = law(model, gamma_for_pull_off(9.0, R), load);
    let h = on_plane(theta_deg, it, 0.3);
    let travel = max_travel(&h);
    assert!(
        travel < 0.05 * R,
        "{model:?}/{load:?} adhesive sphere at {theta_deg}°: moved {travel:.3e} m (limit {:.1e})",
        0.05 * R
    );
}

#[test]
fn b12_adhesive_sphere_holds_on_a_30_degree_incline_cdt() {
    b12_holds(30.0, RollingModel::Cdt, AdhesiveLoad::Repulsive);
}

#[test]
fn b12_adhesive_sphere_holds_on_a_30_degree_incline_epsd() {
    b12_holds(30.0, RollingModel::Epsd, AdhesiveLoad::Repulsive);
}

#[test]
fn b12_adhesive_sphere_holds_on_a_vertical_wall_cdt() {
    b12_holds(90.0, RollingModel::Cdt, AdhesiveLoad::Repulsive);
}

#[test]
fn b12_adhesive_sphere_holds_on_a_vertical_wall_epsd() {
    b12_holds(90.0, RollingModel::Epsd, AdhesiveLoad::Repulsive);
}

#[test]
fn b12_holds_with_the_lammps_thornton_load_too() {
    b12_holds(90.0, RollingModel::Cdt, AdhesiveLoad::Thornton);
    b12_holds(90.0, RollingModel::Epsd, AdhesiveLoad::Thornton);
}

/// Without adhesion the same sphere rolls down 30° at `a = 5/7 g (sinθ − μ_r cosθ)` (Type A
/// torque and fully mobilised Type C both give `μ_r R N` for a sphere on a wall, §2).
#[test]
fn b12_without_adhesion_rolls_down_30_degrees_at_the_closed_form_rate() {
    let th = 30f64.to_radians();
    let expected = 5.0 / 7.0 * G * (th.sin() - 0.1 * th.cos());
    for model in [RollingModel::Cdt, RollingModel::Epsd] {
        let h = on_plane(30.0, law(model, 0.0, AdhesiveLoad::Repulsive), 0.1);
        let a = fitted_acceleration(&h);
        assert!(
            rel(a, expected) < 0.01,
            "{model:?}: a = {a:.4} m/s² vs 5/7 g (sinθ − μ_r cosθ) = {expected:.4}"
        );
    }
}

/// Without adhesion nothing holds a sphere to a vertical wall: it falls at g.
#[test]
fn b12_without_adhesion_falls_off_a_vertical_wall_at_g() {
    let h = on_plane(
        90.0,
        law(RollingModel::Epsd, 0.0, AdhesiveLoad::Repulsive),
        0.05,
    );
    let a = fitted_acceleration(&h);
    assert!(rel(a, G) < 1e-3, "a = {a} vs g");
}

/// A weak adhesion (peak pull-off 0.05× the weight) cannot hold the sphere on 30°: rolling
/// resistance grows with adhesion, it does not switch on.
#[test]
fn b12_weak_adhesion_still_rolls_down_30_degrees() {
    let h = on_plane(
        30.0,
        law(
            RollingModel::Epsd,
            gamma_for_pull_off(0.05, R),
            AdhesiveLoad::Repulsive,
        ),
        0.1,
    );
    let a = fitted_acceleration(&h);
    let th = 30f64.to_radians();
    let bare = 5.0 / 7.0 * G * (th.sin() - 0.1 * th.cos());
    assert!(
        a > 0.5 * bare && a < bare,
        "a = {a:.3} m/s², between half and all of the cohesionless {bare:.3}"
    );
}

/// Pair version: an adhesive sphere resting 40° off the top of a fixed sphere holds (it ends within
/// 0.05 R of where it started, after the elastic give of its rolling and tangential springs);
/// without adhesion it rolls off.
#[test]
fn b12_adhesive_sphere_holds_off_axis_on_a_fixed_sphere() {
    let off_axis = 40f64.to_radians();
    let dir = Vec3::new(off_axis.sin(), 0.0, off_axis.cos());
    let r_star = 0.5 * R;
    let run = |gamma: f64, model: RollingModel| {
        let mut w = one_material_world(
            soil(),
            law(model, gamma, AdhesiveLoad::Repulsive),
            Vec3::new(0.0, 0.0, -G),
            step_for(model),
        );
        let base = w
            .add_particle(ParticleInit {
                kinematic: true,
                ..ParticleInit::new(0, R, Vec3::zeros())
            })
            .unwrap();
        let delta = if gamma > 0.0 {
            zero_load_overlap(gamma, e_star(&soil()), r_star)
        } else {
            0.0
        };
        let x0 = (2.0 * R - delta) * dir;
        let id = w.add_particle(ParticleInit::new(0, R, x0)).unwrap();
        let mut travel: f64 = 0.0;
        let mut half = Vec3::zeros();
        while w.time_s() < 0.3 {
            w.step().unwrap();
            travel = travel.max((w.position(id) - x0).norm());
            if w.time_s() < 0.15 {
                half = w.position(id);
            }
        }
        assert_eq!(w.position(base), Vec3::zeros());
        (
            travel,
            (w.position(id) - x0).norm(),
            (w.position(id) - half).norm(),
        )
    };
    for model in [RollingModel::Cdt, RollingModel::Epsd] {
        let (_, end, second_half) = run(gamma_for_pull_off(9.0, r_star), model);
        assert!(
            end < 0.05 * R,
            "{model:?}: adhesive sphere ended {end:.3e} m from its start"
        );
        // Type C comes to rest on its rolling spring (measured 1.6e−8 m over the last 0.15 s);
        // Type A creeps (§2.3; measured 1.8e−5 m).
        let rest_limit = if model == RollingModel::Epsd {
            1e-3 * R
        } else {
            0.02 * R
        };
        assert!(
            second_half < rest_limit,
            "{model:?}: still moving, {second_half:.3e} m over the last 0.15 s"
        );
        let (free, _, _) = run(0.0, model);
        assert!(
            free > R,
            "{model:?}: without adhesion it rolls off (moved {free:.3e} m)"
        );
    }
}
