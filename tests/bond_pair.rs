//! A single bonded pair driven kinematically through the engine (docs/physics.md §8 B8, B8b):
//! stiffness and breakage in tension, bending, twisting and shear; compression never breaks;
//! broken bonds stay broken; the gap-analysis mechanisms (plasticity, viscosity, anisotropy) do
//! what their definitions say and are bit-for-bit absent at zero.

use demcal::dem::bond::BondParams;
use demcal::dem::{ContactLaw, InteractionTable, Material, ParticleInit, Vec3, World, WorldConfig};

const R: f64 = 0.2e-3;

fn film() -> Material {
    Material {
        density_kg_m3: 910.0,
        shear_modulus_pa: 8.3e8,
        poisson: 0.42,
    }
}

fn bond() -> BondParams {
    BondParams {
        critical_normal_stress_pa: 2e3,
        critical_shear_stress_pa: 2e3,
        ..demcal::lab::film::paper_bond()
    }
}

/// Two touching kinematic spheres along x (id 0 at the origin, id 1 at +2R), bonded.
/// Particle 1 gets `v1`, `w1`; particle 0 gets `w0`.
fn pair(b: BondParams, v1: Vec3, w0: Vec3, w1: Vec3) -> World {
    let mut table = InteractionTable::new(1);
    table.set(0, 0, ContactLaw::hertz_mindlin(0.5, 0.5).with_bond(b));
    let cfg = WorldConfig {
        gravity_m_s2: Vec3::zeros(),
        ..WorldConfig::default()
    };
    let mut w = World::new(vec![film()], table, cfg).unwrap();
    let mut a = ParticleInit::new(0, R, Vec3::zeros());
    a.kinematic = true;
    a.angular_velocity_rad_s = w0;
    let mut c = ParticleInit::new(0, R, Vec3::new(2.0 * R, 0.0, 0.0));
    c.kinematic = true;
    c.velocity_m_s = v1;
    c.angular_velocity_rad_s = w1;
    w.add_particle(a).unwrap();
    w.add_particle(c).unwrap();
    assert_eq!(w.form_bonds().unwrap(), 1);
    w
}

/// Step until the bond breaks; returns the last intact values of `measure` and `drive` (the
/// imposed displacement or rotation, read from the world).
fn run_to_break(
    w: &mut World,
    max_steps: usize,
    drive: impl Fn(&World) -> f64,
    measure: impl Fn(&World) -> f64,
) -> (f64, f64) {
    let mut last = (0.0, 0.0);
    for _ in 0..max_steps {
        w.step().unwrap();
        if w.bond_count() == 0 {
            return last;
        }
        last = (measure(w), drive(w));
    }
    panic!("bond did not break within {max_steps} steps");
}

/// Centre distance minus touching distance (m).
fn separation(w: &World) -> f64 {
    (w.position(1) - w.position(0)).norm() - 2.0 * R
}

#[test]
fn b8_tension_stiffness_and_breakage() {
    let b = bond();
    let s = b.section();
    let v = 0.01;
    let mut w = pair(
        b.clone(),
        Vec3::new(v, 0.0, 0.0),
        Vec3::zeros(),
        Vec3::zeros(),
    );
    for _ in 0..2000 {
        w.step().unwrap();
    }
    let dl = separation(&w);
    let f = w.contact_force(1);
    assert!(
        (f.x + s.normal_n_m * dl).abs() < 5e-3 * s.normal_n_m * dl,
        "F = {f:?}, K ΔL = {}",
        s.normal_n_m * dl
    );
    assert!(f.y.abs() + f.z.abs() < 1e-12 * f.x.abs());
    assert!((w.contact_force(0) + f).norm() < 1e-15);
    let v = 0.1;
    w.set_velocity(1, Vec3::new(v, 0.0, 0.0));
    let (force, stretch) = run_to_break(&mut w, 10_000_000, separation, |w| -w.contact_force(1).x);
    let f_c = b.critical_normal_stress_pa * s.area_m2;
    let step = v * w.time_step_s().unwrap();
    assert!(
        force <= f_c && force > f_c - s.normal_n_m * step * 1.001,
        "break at {force} N, σ_c A = {f_c} N"
    );
    assert!(
        (stretch - b.critical_normal_stress_pa / b.normal_stiffness_n_m3).abs() < 5e-3 * stretch
    );
}

#[test]
fn b8b_bending_stiffness_and_breakage() {
    let b = bond();
    let s = b.section();
    let om = 20.0;
    let mut w = pair(
        b.clone(),
        Vec3::zeros(),
        Vec3::new(0.0, 0.0, -om / 2.0),
        Vec3::new(0.0, 0.0, om / 2.0),
    );
    for _ in 0..2000 {
        w.step().unwrap();
    }
    let theta = om * w.time_s();
    let m = w.contact_torque(1).z;
    assert!(
        (m + s.bend_nm_rad * theta).abs() < 5e-3 * s.bend_nm_rad * theta,
        "M = {m}, S_n J/2 Δθ = {}",
        s.bend_nm_rad * theta
    );
    assert!(
        w.contact_force(1).norm() < 1e-9 * s.normal_n_m * R,
        "pure bending carries no force"
    );
    let (moment, angle) = run_to_break(
        &mut w,
        10_000_000,
        |w| om * w.time_s(),
        |w| -w.contact_torque(1).z,
    );
    let m_c = b.critical_normal_stress_pa * s.polar_m4 / (2.0 * b.radius_m);
    assert!(
        (m_c - std::f64::consts::PI * b.critical_normal_stress_pa * b.radius_m.powi(3) / 4.0).abs()
            < 1e-12 * m_c
    );
    assert!(
        (moment - m_c).abs() < 5e-3 * m_c,
        "break at {moment} N·m, σ_c J/(2R_B) = {m_c}"
    );
    assert!(
        (angle - b.critical_normal_stress_pa / (b.normal_stiffness_n_m3 * b.radius_m)).abs()
            < 5e-3 * angle
    );
}

#[test]
fn b8b_twisting_stiffness_and_breakage() {
    let b = bond();
    let s = b.section();
    let om = 20.0;
    let mut w = pair(
        b.clone(),
        Vec3::zeros(),
        Vec3::new(-om / 2.0, 0.0, 0.0),
        Vec3::new(om / 2.0, 0.0, 0.0),
    );
    for _ in 0..2000 {
        w.step().unwrap();
    }
    let phi = om * w.time_s();
    let m = w.contact_torque(1).x;
    assert!(
        (m + s.twist_nm_rad * phi).abs() < 5e-3 * s.twist_nm_rad * phi,
        "M_n = {m}, S_t J Δφ = {}",
        s.twist_nm_rad * phi
    );
    let (moment, _) = run_to_break(
        &mut w,
        10_000_000,
        |w| om * w.time_s(),
        |w| -w.contact_torque(1).x,
    );
    let m_c = b.critical_shear_stress_pa * s.polar_m4 / b.radius_m;
    assert!(
        (moment - m_c).abs() < 5e-3 * m_c,
        "break at {moment} N·m, τ_c J/R_B = {m_c}"
    );
}

#[test]
fn shear_breaks_at_critical_shear_stress() {
    // τ_c small enough that the slip at break turns the bond axis by < 1° (small-angle shear).
    let b = BondParams {
        critical_normal_stress_pa: 1e9,
        critical_shear_stress_pa: 5e2,
        ..bond()
    };
    let s = b.section();
    let mut w = pair(
        b.clone(),
        Vec3::new(0.0, 0.002, 0.0),
        Vec3::zeros(),
        Vec3::zeros(),
    );
    for _ in 0..2000 {
        w.step().unwrap();
    }
    let ds = w.position(1).y;
    let fy = w.contact_force(1).y;
    assert!(
        (fy + s.shear_n_m * ds).abs() < 5e-3 * s.shear_n_m * ds,
        "F_t = {fy}, K_t Δs = {}",
        s.shear_n_m * ds
    );
    w.set_velocity(1, Vec3::new(0.0, 0.02, 0.0));
    let (force, slip) = run_to_break(
        &mut w,
        10_000_000,
        |w| w.position(1).y,
        |w| {
            let n = (w.position(1) - w.position(0)).normalize();
            let f = w.contact_force(1);
            (f - n * f.dot(&n)).norm()
        },
    );
    let f_c = b.critical_shear_stress_pa * s.area_m2;
    assert!(
        (force - f_c).abs() < 5e-3 * f_c,
        "break at {force} N, τ_c A = {f_c} N"
    );
    assert!((slip - b.critical_shear_stress_pa / b.shear_stiffness_n_m3).abs() < 5e-3 * slip);
}

#[test]
fn compression_never_breaks_and_broken_bonds_stay_broken() {
    // σ_c = 1 Pa: any tension breaks it at once, but compressing to |F_n|/A ≫ σ_c must not.
    let b = BondParams {
        critical_normal_stress_pa: 1.0,
        ..bond()
    };
    let s = b.section();
    let v = 1.0;
    let mut w = pair(b, Vec3::new(-v, 0.0, 0.0), Vec3::zeros(), Vec3::zeros());
    for _ in 0..500 {
        w.step().unwrap();
    }
    assert_eq!(w.bond_count(), 1, "compression broke the bond");
    let bond_force = s.normal_n_m * v * w.time_s();
    assert!(
        bond_force / s.area_m2 > 1e3,
        "compressive stress {} Pa",
        bond_force / s.area_m2
    );
    // Now pull apart: the bond breaks as soon as it is in tension, and never re-forms.
    w.set_velocity(1, Vec3::new(v, 0.0, 0.0));
    for _ in 0..2000 {
        w.step().unwrap();
    }
    assert_eq!(w.bond_count(), 0);
    assert_eq!(w.broken_bonds().collect::<Vec<_>>(), vec![(0, 1)]);
    w.set_velocity(1, Vec3::new(-v, 0.0, 0.0));
    for _ in 0..1500 {
        w.step().unwrap();
    }
    assert_eq!(w.form_bonds().unwrap(), 0, "a broken bond re-formed");
}

#[test]
fn plasticity_flows_at_critical_stress_then_breaks() {
    let eps_p = 0.1;
    let b = BondParams {
        plasticity: eps_p,
        ..bond()
    };
    let s = b.section();
    let v = 0.1;
    let mut w = pair(
        b.clone(),
        Vec3::new(v, 0.0, 0.0),
        Vec3::zeros(),
        Vec3::zeros(),
    );
    let f_c = b.critical_normal_stress_pa * s.area_m2;
    let elastic = b.critical_normal_stress_pa / b.normal_stiffness_n_m3;
    let mut plateau = Vec::new();
    let (_, stretch) = run_to_break(&mut w, 10_000_000, separation, |w| -w.contact_force(1).x);
    // Re-run to sample the plateau force halfway through the plastic range.
    let mut w2 = pair(
        b.clone(),
        Vec3::new(v, 0.0, 0.0),
        Vec3::zeros(),
        Vec3::zeros(),
    );
    while v * w2.time_s() < elastic + 0.5 * eps_p * 2.0 * R {
        w2.step().unwrap();
        if v * w2.time_s() > elastic * 1.01 {
            plateau.push(-w2.contact_force(1).x);
        }
    }
    assert!(!plateau.is_empty());
    for f in &plateau {
        assert!(
            (f - f_c).abs() < 1e-9 * f_c,
            "plateau force {f} vs σ_c A = {f_c}"
        );
    }
    let expected = elastic + eps_p * 2.0 * R;
    assert!(
        (stretch - expected).abs() < 5e-3 * expected,
        "broke at {stretch} m, expected {expected}"
    );
}

#[test]
fn viscosity_adds_rate_stress_that_does_not_break() {
    let eta = 20.0;
    let v = 0.01;
    let b = BondParams {
        viscosity_pa_s: eta,
        ..bond()
    };
    let s = b.section();
    let mut w = pair(
        b.clone(),
        Vec3::new(v, 0.0, 0.0),
        Vec3::zeros(),
        Vec3::zeros(),
    );
    for _ in 0..2000 {
        w.step().unwrap();
    }
    let viscous = eta * (v / (2.0 * R)) * s.area_m2;
    let expected = s.normal_n_m * v * w.time_s() + viscous;
    assert!((-w.contact_force(1).x - expected).abs() < 5e-3 * expected);
    let (_, stretch) = run_to_break(&mut w, 10_000_000, separation, |w| -w.contact_force(1).x);
    let elastic = b.critical_normal_stress_pa / b.normal_stiffness_n_m3;
    assert!(
        (stretch - elastic).abs() < 5e-3 * elastic,
        "the viscous stress must not count toward breakage"
    );
}

#[test]
fn anisotropy_strengthens_machine_direction_and_weakens_transverse() {
    let a = 0.25;
    let v = 0.1;
    let elastic = bond().critical_normal_stress_pa / bond().normal_stiffness_n_m3;
    for (md, factor) in [([1.0, 0.0, 0.0], 1.0 + a), ([0.0, 1.0, 0.0], 1.0 - a)] {
        // The pair lies along x; its bond is along the machine direction in the first case.
        let b = BondParams {
            anisotropy: a,
            machine_direction: md,
            ..bond()
        };
        let mut w = pair(b, Vec3::new(v, 0.0, 0.0), Vec3::zeros(), Vec3::zeros());
        let (_, stretch) = run_to_break(&mut w, 10_000_000, separation, |w| w.contact_force(1).x);
        assert!(
            (stretch - factor * elastic).abs() < 5e-3 * factor * elastic,
            "md {md:?}: {stretch} vs {}",
            factor * elastic
        );
    }
}

#[test]
fn zero_mechanism_parameters_reproduce_the_baseline_bit_for_bit() {
    let v = Vec3::new(0.1, 0.04, -0.02);
    let w0 = Vec3::new(0.3, -1.0, 0.5);
    let w1 = Vec3::new(-0.2, 0.7, 1.1);
    let explicit = BondParams {
        plasticity: 0.0,
        viscosity_pa_s: 0.0,
        anisotropy: 0.0,
        damping_ratio: 0.0,
        strength_cv: 0.0,
        ..bond()
    };
    let mut a = pair(bond(), v, w0, w1);
    let mut b = pair(explicit, v, w0, w1);
    let mut c = pair(
        BondParams {
            plasticity: 0.5,
            ..bond()
        },
        v,
        w0,
        w1,
    );
    let mut differs = false;
    for _ in 0..3000 {
        a.step().unwrap();
        b.step().unwrap();
        c.step().unwrap();
        assert_eq!(a.contact_force(1), b.contact_force(1));
        assert_eq!(a.contact_torque(0), b.contact_torque(0));
        differs |= a.contact_force(1) != c.contact_force(1);
    }
    assert!(
        differs,
        "a non-zero plasticity must change the run once the bond yields"
    );
}
