//! Sliding, rolling and the integrator (physics.md §8 B4): a sphere launched sliding on a plane.

mod engine_support;

use demcal::dem::{Interaction, ParticleInit, TimeStepRule, Vec3};
use engine_support::*;

/// Equilibrium overlap of a sphere resting on a plane: `m g = 4/3 E* √R δ^{3/2}`.
fn rest_overlap(mass: f64, r: f64, es: f64) -> f64 {
    (mass * 9.81 / (4.0 / 3.0 * es * r.sqrt())).powf(2.0 / 3.0)
}

/// B4: slides, then rolls at `v = 5/7 v₀` from `t* = 2v₀/(7μg)` on, with `ωR = v`. A first-order
/// or mis-staged integrator shifts t* and v_final beyond these tolerances.
#[test]
fn b4_sliding_sphere_starts_rolling_at_coulomb_time_and_speed() {
    let m = b1_material();
    let (r, v0, mu, g) = (1e-3, 0.1, 0.3, 9.81);
    let mass = sphere_mass(&m, r);
    let es = e_star(&m);
    let it = Interaction {
        restitution: 0.5,
        static_friction: mu,
        ..Default::default()
    };
    let mut w = one_material_world(m, it, Vec3::new(0.0, 0.0, -g), TimeStepRule::Fraction(0.2));
    w.add_wall(floor(0)).unwrap();
    let z0 = r - rest_overlap(mass, r, es);
    let id = w
        .add_particle(ParticleInit {
            velocity_m_s: Vec3::new(v0, 0.0, 0.0),
            ..ParticleInit::new(0, r, Vec3::new(0.0, 0.0, z0))
        })
        .unwrap();
    w.prepare().unwrap();
    let dt = w.time_step_s().unwrap();
    let t_star = 2.0 * v0 / (7.0 * mu * g);
    let mut onset = None;
    let mut prev_slip = v0;
    let mut prev_t = 0.0;
    while w.time_s() < 3.0 * t_star {
        w.step().unwrap();
        let slip = w.velocity(id).x - r * w.angular_velocity(id).y;
        if onset.is_none() && slip < 1e-3 * v0 {
            // Interpolate the zero crossing of the slip velocity.
            let t = w.time_s();
            onset = Some(prev_t + (t - prev_t) * prev_slip / (prev_slip - slip));
        }
        prev_slip = slip;
        prev_t = w.time_s();
    }
    let onset = onset.expect("the sphere never started rolling");
    assert!(
        rel(onset, t_star) < 0.02,
        "onset {onset} vs {t_star} (dt = {dt})"
    );
    let v = w.velocity(id).x;
    assert!(
        rel(v, 5.0 / 7.0 * v0) < 0.005,
        "v_final {v} vs {}",
        5.0 / 7.0 * v0
    );
    assert!(
        rel(r * w.angular_velocity(id).y, v) < 0.005,
        "ωR = {} vs v = {v}",
        r * w.angular_velocity(id).y
    );
    assert!(w.velocity(id).y.abs() < 1e-12 && w.angular_velocity(id).x.abs() < 1e-9);
}
