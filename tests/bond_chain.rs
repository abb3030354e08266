//! Bonded chains through the engine: the cantilever of docs/physics.md §8 B9 against an exact linear
//! solve of the discrete chain (itself checked against the closed-form B9 value), and a straight
//! chain in tension against its bonds in series.

use demcal::dem::bond::BondParams;
use demcal::dem::{ContactLaw, InteractionTable, Material, ParticleInit, Vec3, World, WorldConfig};
use nalgebra::{DMatrix, DVector};

const R: f64 = 0.2e-3;

/// Static tip deflection of the linearised discrete chain (N bonds of length L = 2R, node 0
/// clamped) under transverse nodal loads `loads[k]` at nodes k = 1..N (§4.2 kinematics: shear
/// strain `s = w_b − w_a − (L/2)(θ_a + θ_b)`, bending `θ_b − θ_a`).
fn discrete_tip_deflection(b: &BondParams, loads: &[f64]) -> f64 {
    let n = loads.len();
    let sec = b.section();
    let (kt, kb, half) = (sec.shear_n_m, sec.bend_nm_rad, R);
    let mut k = DMatrix::<f64>::zeros(2 * n, 2 * n);
    // DOF 2(k−1) = w_k, 2(k−1)+1 = θ_k; node 0 is fixed.
    for e in 1..=n {
        let (a, bnode) = (e - 1, e);
        let mut gs = vec![(2 * (bnode - 1), 1.0), (2 * (bnode - 1) + 1, -half)];
        let mut gt = vec![(2 * (bnode - 1) + 1, 1.0)];
        if a > 0 {
            gs.push((2 * (a - 1), -1.0));
            gs.push((2 * (a - 1) + 1, -half));
            gt.push((2 * (a - 1) + 1, -1.0));
        }
        for &(p, x) in &gs {
            for &(q, y) in &gs {
                k[(p, q)] += kt * x * y;
            }
        }
        for &(p, x) in &gt {
            for &(q, y) in &gt {
                k[(p, q)] += kb * x * y;
            }
        }
    }
    let mut f = DVector::<f64>::zeros(2 * n);
    for (i, p) in loads.iter().enumerate() {
        f[2 * i] = *p;
    }
    let u = k.lu().solve(&f).expect("chain stiffness is regular");
    u[2 * (n - 1)]
}

#[test]
fn b9_reference_solver_matches_closed_form_check_value() {
    let b = BondParams {
        normal_stiffness_n_m3: 7.5e7,
        shear_stiffness_n_m3: 7.5e7,
        radius_m: 0.243e-3,
        ..demcal::lab::film::paper_bond()
    };
    let n = 20;
    let mut loads = vec![0.0; n];
    loads[n - 1] = 1e-4;
    let w = discrete_tip_deflection(&b, &loads);
    assert!((w - 0.207750).abs() < 1e-6, "w = {w}");
    let (l, ell, p) = (2.0 * R, n as f64 * 2.0 * R, 1e-4);
    let ib = std::f64::consts::PI * b.radius_m.powi(4) / 4.0;
    let sn = b.normal_stiffness_n_m3;
    let a = b.section().area_m2;
    let formula = p * ell.powi(3) / (3.0 * sn * ib * l) - p * ell * l / (12.0 * sn * ib)
        + p * ell / (b.shear_stiffness_n_m3 * a * l);
    assert!((w - formula).abs() < 1e-9 * formula);
}

/// Free nodes of `world` (ids 1..) brought to static equilibrium by kinetic damping (dynamic
/// relaxation: zero all velocities whenever the kinetic energy passes a maximum).
fn relax(world: &mut World, ids: &[usize], max_steps: usize) {
    let mut prev = 0.0;
    for _ in 0..max_steps {
        world.step().unwrap();
        let ke = world.kinetic_energy();
        if ke < prev {
            for &i in ids {
                world.set_velocity(i, Vec3::zeros());
                world.set_angular_velocity(i, Vec3::zeros());
            }
            prev = 0.0;
        } else {
            prev = ke;
        }
    }
}

#[test]
fn b9_cantilever_tip_deflection_matches_the_discrete_chain() {
    let n = 20;
    let b = BondParams {
        normal_stiffness_n_m3: 7.5e9,
        shear_stiffness_n_m3: 7.5e9,
        radius_m: 0.243e-3,
        critical_normal_stress_pa: 1e12,
        critical_shear_stress_pa: 1e12,
        ..demcal::lab::film::paper_bond()
    };
    let node = Material {
        density_kg_m3: 1000.0,
        shear_modulus_pa: 1e7,
        poisson: 0.3,
    };
    let tip = Material {
        density_kg_m3: 10_000.0,
        ..node.clone()
    };
    let mut table = InteractionTable::new(2);
    let it = ContactLaw::hertz_mindlin(0.5, 0.0).with_bond(b.clone());
    for (x, y) in [(0, 0), (0, 1), (1, 1)] {
        table.set(x, y, it.clone());
    }
    let g = 2.0;
    let cfg = WorldConfig {
        gravity_m_s2: Vec3::new(0.0, -g, 0.0),
        ..WorldConfig::default()
    };
    let mut world = World::new(vec![node, tip], table, cfg).unwrap();
    let mut ids = Vec::new();
    for k in 0..=n {
        let mat = if k == n { 1 } else { 0 };
        let mut p = ParticleInit::new(mat, R, Vec3::new(2.0 * R * k as f64, 0.0, 0.0));
        p.kinematic = k == 0;
        let id = world.add_particle(p).unwrap();
        if k > 0 {
            ids.push(id);
        }
    }
    assert_eq!(world.form_bonds().unwrap(), n);
    let loads: Vec<f64> = ids.iter().map(|&i| -world.mass(i) * g).collect();
    let expected = discrete_tip_deflection(&b, &loads);
    let ell = n as f64 * 2.0 * R;
    assert!(
        expected.abs() / ell < 0.01,
        "small deflection: w/ℓ = {}",
        expected.abs() / ell
    );
    relax(&mut world, &ids, 100_000);
    let w = world.position(ids[n - 1]).y;
    assert!(
        (w - expected).abs() < 0.01 * expected.abs(),
        "tip {w} m, discrete chain {expected} m"
    );
    assert!(world.kinetic_energy() < 1e-8 * (world.mass(ids[n - 1]) * g * expected.abs()));
}

#[test]
fn straight_chain_stiffness_is_its_bonds_in_series() {
    let n = 12;
    let b = BondParams {
        critical_normal_stress_pa: 1e9,
        critical_shear_stress_pa: 1e9,
        ..demcal::lab::film::paper_bond()
    };
    let mut table = InteractionTable::new(1);
    table.set(
        0,
        0,
        ContactLaw::hertz_mindlin(0.86, 0.0).with_bond(b.clone()),
    );
    let film = Material {
        density_kg_m3: 910.0,
        shear_modulus_pa: 8.3e8,
        poisson: 0.42,
    };
    let cfg = WorldConfig {
        gravity_m_s2: Vec3::zeros(),
        ..WorldConfig::default()
    };
    let mut world = World::new(vec![film], table, cfg).unwrap();
    let v = 0.05;
    for k in 0..=n {
        let mut p = ParticleInit::new(0, R, Vec3::new(2.0 * R * k as f64, 0.0, 0.0));
        p.kinematic = k == 0 || k == n;
        p.velocity_m_s = Vec3::new(v * k as f64 / n as f64, 0.0, 0.0);
        world.add_particle(p).unwrap();
    }
    assert_eq!(world.form_bonds().unwrap(), n);
    for _ in 0..20_000 {
        world.step().unwrap();
    }
    let u = world.position(n).x - 2.0 * R * n as f64;
    let pull = -world.contact_force(n).x;
    let series = b.section().normal_n_m / n as f64;
    assert!(
        (pull / u - series).abs() < 0.01 * series,
        "F/u = {} N/m, K_n/N = {series} N/m",
        pull / u
    );
    assert!(
        (world.contact_force(0).x - pull).abs() < 0.01 * pull,
        "both ends carry the same force"
    );
}
