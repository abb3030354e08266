//! JKR V1 cohesion (docs/physics.md §3.1, §8 B7–B7c).

mod engine_support;

use demcal::dem::{AdhesiveLoad, ContactLaw, ParticleInit, TimeStepRule, Vec3, jkr};
use engine_support::*;

const GAMMA: f64 = 0.855;

fn b7_law() -> (f64, f64) {
    let m = b1_material();
    (e_star(&m), 0.5e-3)
}

#[test]
fn b7b_characteristic_points() {
    let (es, rs) = b7_law();
    assert!(rel(es, 5.495e6) < 1e-3, "E* = {es}");
    let p = jkr::points(GAMMA, es, rs);
    let fc = p.pull_off_force_n;
    assert!(rel(p.a0_m, 1.032e-4) < 1e-3, "a0 = {}", p.a0_m);
    assert!(rel(p.delta0_m, 7.10e-6) < 1e-3, "δ0 = {}", p.delta0_m);
    assert!(rel(fc, 4.029e-3) < 1e-3, "F_c = {fc}");
    assert!(
        rel(p.delta_peak_m, -2.82e-6) < 2e-3,
        "δ at peak = {}",
        p.delta_peak_m
    );
    assert!(
        rel(p.delta_min_m, -5.864e-6) < 1e-3,
        "δ_min = {}",
        p.delta_min_m
    );
    assert!(
        rel(p.delta_cutoff_m, -5.844e-6) < 1e-3,
        "δ_c = {}",
        p.delta_cutoff_m
    );
    let a_c = jkr::cutoff_radius(GAMMA, es, rs);
    assert!(rel(jkr::force(a_c, GAMMA, es, rs), -2.015e-3) < 1e-3);
    // F(δ = 0) on the stable branch = −8/9 F_c = −3.581e-3 N.
    let x0 = jkr::contact_radius_sqrt(0.0, GAMMA, es, rs, 0.0);
    let f0 = jkr::force(x0 * x0, GAMMA, es, rs);
    assert!(
        rel(f0, -3.581e-3) < 1e-3 && rel(f0, -8.0 / 9.0 * fc) < 1e-9,
        "F(0) = {f0}"
    );
    // The root is the stable branch and satisfies δ(a) = δ, warm-started or not.
    for d in [1e-5, 7.1e-6, 1e-6, 0.0, -2e-6, -5.8e-6] {
        let cold = jkr::contact_radius_sqrt(d, GAMMA, es, rs, 0.0);
        let warm = jkr::contact_radius_sqrt(d, GAMMA, es, rs, cold * 0.97);
        let a = cold * cold;
        assert!(
            (jkr::overlap(a, GAMMA, es, rs) - d).abs() < 1e-15,
            "δ({a}) ≠ {d}"
        );
        assert!(rel(warm, cold) < 1e-11);
        assert!(
            a >= (std::f64::consts::PI * GAMMA * rs * rs / (4.0 * es)).cbrt() * (1.0 - 1e-9),
            "unstable branch at δ = {d}"
        );
    }
}

/// B7: two kinematic spheres pulled apart slowly from δ₀: the force follows F_JKR(a(δ)), equals
/// −8/9 F_c at touching, reaches −F_c at its most tensile and vanishes beyond δ_c.
#[test]
fn b7_slow_separation_follows_the_curve_and_releases_at_the_cutoff() {
    let m = b1_material();
    let (es, rs) = b7_law();
    let p = jkr::points(GAMMA, es, rs);
    let fc = p.pull_off_force_n;
    let it = ContactLaw::jkr_mindlin(0.5, 0.3, GAMMA, AdhesiveLoad::Repulsive);
    let mut w = one_material_world(m, it, Vec3::zeros(), TimeStepRule::Fraction(0.2));
    let r = 1e-3;
    let speed = 1e-5;
    let a = w
        .add_particle(ParticleInit {
            kinematic: true,
            ..ParticleInit::new(0, r, Vec3::new(-r + 0.5 * p.delta0_m, 0.0, 0.0))
        })
        .unwrap();
    let b = w
        .add_particle(ParticleInit {
            kinematic: true,
            velocity_m_s: Vec3::new(speed, 0.0, 0.0),
            ..ParticleInit::new(0, r, Vec3::new(r - 0.5 * p.delta0_m, 0.0, 0.0))
        })
        .unwrap();
    let mut min_f = f64::INFINITY;
    let mut f_at_touch = None;
    let mut last_inside = None;
    let mut first_outside = None;
    let mut worst: f64 = 0.0;
    while first_outside.is_none() {
        w.step().unwrap();
        let delta = 2.0 * r - (w.position(b) - w.position(a)).norm();
        // Force on b along +x is the repulsive normal force (n points from a to b).
        let f = w.contact_force(b).x;
        if delta >= p.delta_cutoff_m {
            let x = jkr::contact_radius_sqrt(delta, GAMMA, es, rs, 0.0);
            let expected = jkr::force(x * x, GAMMA, es, rs);
            worst = worst.max((f - expected).abs() / fc);
            min_f = min_f.min(f);
            if f_at_touch.is_none() && delta <= 0.0 {
                f_at_touch = Some(f);
            }
            last_inside = Some(f);
        } else {
            first_outside = Some(f);
        }
        assert!(w.time_s() < 2.0, "never separated");
    }
    assert!(
        worst < 5e-3,
        "deviation from the analytic curve: {worst} F_c"
    );
    assert!(
        rel(f_at_touch.unwrap(), -8.0 / 9.0 * fc) < 5e-3,
        "F(0) = {:?}",
        f_at_touch
    );
    assert!(rel(min_f, -fc) < 5e-3, "min F = {min_f} vs {}", -fc);
    assert!(
        last_inside.unwrap() < -0.5 * fc,
        "just inside the cut-off the pair still attracts"
    );
    assert_eq!(first_outside.unwrap(), 0.0, "zero force beyond δ_c");
    assert_eq!(w.contact_count(), 0);
}

/// B7c: a free pair released at rest at δ₀ stays there.
#[test]
fn b7c_free_pair_rests_at_zero_load_overlap() {
    let (es, rs) = b7_law();
    let p = jkr::points(GAMMA, es, rs);
    let it = ContactLaw::jkr_mindlin(0.5, 0.3, GAMMA, AdhesiveLoad::Repulsive);
    let mut w = one_material_world(
        b1_material(),
        it,
        Vec3::zeros(),
        TimeStepRule::Fraction(0.2),
    );
    let r = 1e-3;
    let a = w
        .add_particle(ParticleInit::new(
            0,
            r,
            Vec3::new(-r + 0.5 * p.delta0_m, 0.0, 0.0),
        ))
        .unwrap();
    let b = w
        .add_particle(ParticleInit::new(
            0,
            r,
            Vec3::new(r - 0.5 * p.delta0_m, 0.0, 0.0),
        ))
        .unwrap();
    for _ in 0..5000 {
        w.step().unwrap();
        let delta = 2.0 * r - (w.position(b) - w.position(a)).norm();
        assert!(
            (delta - p.delta0_m).abs() < 1e-3 * p.delta0_m,
            "δ = {delta} vs δ0 = {}",
            p.delta0_m
        );
    }
}

/// A cohesive pair approaching from a gap is captured once within |δ_c| (attraction before contact).
#[test]
fn jkr_attracts_across_the_gap_within_the_cutoff() {
    let (es, rs) = b7_law();
    let p = jkr::points(GAMMA, es, rs);
    let it = ContactLaw::jkr_mindlin(0.5, 0.0, GAMMA, AdhesiveLoad::Repulsive);
    let mut w = one_material_world(
        b1_material(),
        it,
        Vec3::zeros(),
        TimeStepRule::Fraction(0.2),
    );
    let r = 1e-3;
    let gap = 0.5 * p.delta_cutoff_m.abs();
    let a = w
        .add_particle(ParticleInit::new(0, r, Vec3::new(-r - 0.5 * gap, 0.0, 0.0)))
        .unwrap();
    let b = w
        .add_particle(ParticleInit::new(0, r, Vec3::new(r + 0.5 * gap, 0.0, 0.0)))
        .unwrap();
    w.step().unwrap();
    assert!(
        w.contact_force(b).x < 0.0 && w.contact_force(a).x > 0.0,
        "attraction in the gap"
    );
    assert_eq!(w.contact_count(), 1);
}
