//! Sliding, rolling and the integrator (docs/physics.md §8 B4): a sphere launched sliding on a plane.

mod engine_support;

use demcal::dem::{CdtForm, ContactLaw, ParticleInit, Rolling, RollingLoad, TimeStepRule, Vec3};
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
    let it = ContactLaw::hertz_mindlin(0.5, mu);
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

/// A kinematic pair at fixed overlap, one sphere dragged tangentially at constant speed
/// (e = 1: no dashpot). Returns (x displacement, tangential force, normal force) samples.
fn drag(path: &[(f64, f64)], mu: f64) -> (Vec<(f64, f64, f64)>, f64) {
    let m = b1_material();
    let it = ContactLaw::hertz_mindlin(1.0, mu);
    let mut w = one_material_world(m.clone(), it, Vec3::zeros(), TimeStepRule::Fraction(0.2));
    let (r, delta) = (1e-3, 2e-6);
    let a = w
        .add_particle(ParticleInit {
            kinematic: true,
            ..ParticleInit::new(0, r, Vec3::zeros())
        })
        .unwrap();
    let b = w
        .add_particle(ParticleInit {
            kinematic: true,
            ..ParticleInit::new(0, r, Vec3::new(0.0, 0.0, 2.0 * r - delta))
        })
        .unwrap();
    w.prepare().unwrap();
    let dt = w.time_step_s().unwrap();
    let mut out = vec![];
    for &(vx, duration) in path {
        w.set_velocity(b, Vec3::new(vx, 0.0, 0.0));
        for _ in 0..(duration / dt).round() as usize {
            w.step().unwrap();
            let f = w.contact_force(b);
            let n = (w.position(b) - w.position(a)).normalize();
            let f_t = f - f.dot(&n) * n;
            out.push((w.position(b).x, f_t.x, f.dot(&n)));
        }
    }
    // Mindlin stiffness at this overlap: S_t = 8 G* √(R* δ).
    let g_star = 1.0 / (2.0 * (2.0 - m.poisson) / m.shear_modulus_pa);
    (out, 8.0 * g_star * (0.5 * r * delta).sqrt())
}

#[test]
fn tangential_force_is_capped_at_mu_fn_while_sliding() {
    let mu = 0.3;
    let (samples, s_t) = drag(&[(1e-4, 0.02)], mu);
    let (_, _, f_n) = samples[0];
    let slip_start = mu * f_n / s_t;
    for &(x, f_t, fz) in &samples {
        assert!(rel(fz, f_n) < 1e-3, "normal force constant");
        if x < 0.9 * slip_start {
            assert!(
                rel(-f_t, s_t * x) < 1e-4,
                "elastic branch: F_t = {f_t}, S_t x = {}",
                s_t * x
            );
        }
        assert!(-f_t <= mu * f_n * (1.0 + 1e-12), "above the Coulomb limit");
    }
    let (x_end, f_end, fz_end) = *samples.last().unwrap();
    assert!(x_end > 3.0 * slip_start);
    assert!(
        rel(-f_end, mu * fz_end) < 1e-6,
        "sliding force {f_end} vs μF_n {}",
        mu * fz_end
    );
    // Stiffness ratio for identical materials: S_t/S_n = 2(1−ν)/(2−ν) (§1.1).
    let m = b1_material();
    let s_n = 2.0 * e_star(&m) * (0.5e-3f64 * 2e-6).sqrt();
    assert!(rel(s_t / s_n, 2.0 * (1.0 - m.poisson) / (2.0 - m.poisson)) < 1e-12);
}

#[test]
fn an_elastic_reversal_below_the_limit_returns_along_the_spring_line() {
    let (samples, s_t) = drag(&[(3e-5, 0.01), (-3e-5, 0.01)], 0.3);
    let (_, _, f_n) = samples[0];
    assert!(s_t * 3e-7 < 0.3 * f_n, "the test stays below the limit");
    for &(x, f_t, _) in &samples {
        assert!(
            (f_t + s_t * x).abs() < 1e-4 * s_t * 3e-7,
            "F_t = {f_t} off the line at x = {x}"
        );
    }
    let (x_end, f_end, _) = *samples.last().unwrap();
    assert!(x_end.abs() < 1e-12 && f_end.abs() < 1e-9 * f_n);
}

/// Sphere on an incline (gravity tilted by θ) with μ_s; returns the speed history.
fn incline(
    theta_deg: f64,
    it: ContactLaw,
    duration_s: f64,
    rolling_start: bool,
) -> (Vec<(f64, f64)>, Vec<f64>) {
    let m = b1_material();
    let (r, g) = (1e-3, 9.81);
    let th = theta_deg.to_radians();
    let mass = sphere_mass(&m, r);
    let es = e_star(&m);
    let mut w = one_material_world(
        m,
        it,
        Vec3::new(g * th.sin(), 0.0, -g * th.cos()),
        TimeStepRule::Fraction(0.2),
    );
    w.add_wall(floor(0)).unwrap();
    let z0 = r - (mass * g * th.cos() / (4.0 / 3.0 * es * r.sqrt())).powf(2.0 / 3.0);
    let v0 = if rolling_start { 0.1 } else { 0.0 };
    let id = w
        .add_particle(ParticleInit {
            velocity_m_s: Vec3::new(v0, 0.0, 0.0),
            angular_velocity_rad_s: Vec3::new(0.0, v0 / r, 0.0),
            ..ParticleInit::new(0, r, Vec3::new(0.0, 0.0, z0))
        })
        .unwrap();
    let mut t = vec![];
    let mut slip = vec![];
    while w.time_s() < duration_s {
        w.step().unwrap();
        t.push((w.time_s(), w.velocity(id).x));
        // Contact-point slip with the lever l = R − δ/2 (§0).
        let lever = r - 0.5 * (r - w.position(id).z);
        slip.push(w.velocity(id).x - lever * w.angular_velocity(id).y);
    }
    (t, slip)
}

fn acceleration(v: &[(f64, f64)]) -> f64 {
    let n = v.len();
    let (t0, v0) = v[n / 2];
    let (t1, v1) = v[n - 1];
    (v1 - v0) / (t1 - t0)
}

#[test]
fn b5b_incline_without_rolling_friction_rolls_or_slides() {
    let g = 9.81f64;
    let th = 10f64;
    let (v, slip) = incline(th, ContactLaw::hertz_mindlin(0.5, 0.5), 0.1, false);
    let a = acceleration(&v);
    assert!(
        rel(a, 5.0 / 7.0 * g * th.to_radians().sin()) < 0.01,
        "rolling a = {a}"
    );
    let v_end = v.last().unwrap().1;
    assert!(
        slip.last().unwrap().abs() < 1e-4 * v_end,
        "rolls without slip: slip {} at v {v_end}",
        slip.last().unwrap()
    );
    let (th, mu) = (30f64, 0.1);
    let (v, _) = incline(th, ContactLaw::hertz_mindlin(0.5, mu), 0.1, false);
    let a = acceleration(&v);
    let t = th.to_radians();
    assert!(
        rel(a, g * (t.sin() - mu * t.cos())) < 0.01,
        "sliding a = {a}"
    );
}

#[test]
fn b5_epsd_holds_below_the_rolling_limit_and_rolls_above() {
    // tan⁻¹(0.1) = 5.71°.
    let it = ContactLaw::hertz_mindlin(0.5, 0.5).with_rolling(Rolling::ElasticPlastic {
        coefficient: 0.1,
        damping_ratio: 0.3,
        load: RollingLoad::Elastic,
    });
    let (hold, _) = incline(5.2, it.clone(), 0.3, false);
    let v_end = hold.last().unwrap().1.abs();
    assert!(v_end < 1e-10, "EPSD at 5.2°: |v| = {v_end}");
    let (roll, _) = incline(6.2, it, 0.3, false);
    assert!(
        roll.last().unwrap().1 > 5e-3,
        "EPSD at 6.2° rolls away: v = {}",
        roll.last().unwrap().1
    );
}

#[test]
fn b5_cdt_creeps_at_most_below_the_limit_and_rolls_above() {
    let it = ContactLaw::hertz_mindlin(0.5, 0.5).with_rolling(Rolling::ConstantTorque {
        coefficient: 0.1,
        form: CdtForm::Edem,
        load: RollingLoad::Elastic,
    });
    let (hold, _) = incline(5.2, it.clone(), 0.3, false);
    let creep = hold[hold.len() / 2..]
        .iter()
        .map(|p| p.1.abs())
        .fold(0.0, f64::max);
    assert!(creep < 1e-4, "CDT at 5.2°: creep {creep} m/s");
    let (roll, _) = incline(6.2, it, 0.3, false);
    assert!(roll.last().unwrap().1 > 5e-3, "CDT at 6.2° rolls away");
}

#[test]
fn b6_cdt_rolling_sphere_decelerates_at_five_sevenths_mu_r_g() {
    let mu_r = 0.05;
    let it = ContactLaw::hertz_mindlin(0.5, 0.5).with_rolling(Rolling::ConstantTorque {
        coefficient: mu_r,
        form: CdtForm::Edem,
        load: RollingLoad::Elastic,
    });
    let (v, _) = incline(0.0, it, 0.1, true);
    let a = acceleration(&v);
    assert!(
        rel(-a, 5.0 / 7.0 * mu_r * 9.81) < 0.01,
        "deceleration {} vs {}",
        -a,
        5.0 / 7.0 * mu_r * 9.81
    );
}
