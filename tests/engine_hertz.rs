//! Closed-form checks of the Hertz–Mindlin contact (docs/physics.md §8 B1–B3, B10).

mod engine_support;

use demcal::dem::{ContactLaw, Damping, Material};
use engine_support::*;

fn elastic() -> ContactLaw {
    ContactLaw::hertz_mindlin(1.0, 0.0)
}

#[test]
fn b1_elastic_pair_contact_time_peak_overlap_and_exit_speed() {
    let m = b1_material();
    let v = 1.0;
    let c = collide(m.clone(), elastic(), v, 1000.0, false);
    let (r, mass) = (1e-3, sphere_mass(&m, 1e-3));
    let (m_star, r_star, es) = (0.5 * mass, 0.5 * r, e_star(&m));
    let tc = hertz_time(m_star, r_star, es, v);
    let dmax = (15.0 * m_star * v * v / (16.0 * es * r_star.sqrt())).powf(0.4);
    assert!(
        rel(c.contact_time_s, tc) < 0.01,
        "contact time {} vs {}",
        c.contact_time_s,
        tc
    );
    assert!(
        rel(c.max_overlap_m, dmax) < 0.01,
        "peak overlap {} vs {}",
        c.max_overlap_m,
        dmax
    );
    assert!(
        (c.v_out_over_in - 1.0).abs() < 1e-4,
        "exit/entry {}",
        c.v_out_over_in
    );
    // Velocity Verlet at Δt = t_c/50: still 1e-4 (docs/physics.md quotes 3e-6).
    let coarse = collide(m, elastic(), v, 50.0, false);
    assert!(
        (coarse.v_out_over_in - 1.0).abs() < 1e-4,
        "exit/entry at t_c/50: {}",
        coarse.v_out_over_in
    );
}

/// §1.2 table, e out without clamping and contact time / t_Hertz, at Δt = t_c/1000.
#[test]
fn b2_restitution_is_reproduced_and_contact_time_matches_table() {
    let table = [
        (0.1, 1.51),
        (0.3, 1.19),
        (0.5, 1.09),
        (0.7, 1.04),
        (0.9, 1.01),
    ];
    let m = b1_material();
    let mass = sphere_mass(&m, 1e-3);
    let tc = hertz_time(0.5 * mass, 0.5e-3, e_star(&m), 1.0);
    for (e, ratio) in table {
        let c = collide(
            m.clone(),
            ContactLaw::hertz_mindlin(e, 0.0),
            1.0,
            1000.0,
            false,
        );
        assert!(
            rel(c.v_out_over_in, e) < 0.005,
            "e = {e}: out {}",
            c.v_out_over_in
        );
        assert!(
            rel(c.contact_time_s / tc, ratio) < 0.01,
            "e = {e}: t/t_H = {}",
            c.contact_time_s / tc
        );
    }
    // Coarser step: 1 % for e ≥ 0.3 at t_c/100 (§8 B2).
    for e in [0.3, 0.5, 0.7, 0.9] {
        let c = collide(
            m.clone(),
            ContactLaw::hertz_mindlin(e, 0.0),
            1.0,
            100.0,
            false,
        );
        assert!(
            rel(c.v_out_over_in, e) < 0.01,
            "e = {e} at t_c/100: out {}",
            c.v_out_over_in
        );
    }
}

#[test]
fn b2b_limit_force_raises_restitution_as_tabulated() {
    let table = [
        (0.1, 0.253),
        (0.3, 0.397),
        (0.5, 0.550),
        (0.7, 0.718),
        (0.9, 0.902),
    ];
    for (e, out) in table {
        let c = collide(
            b1_material(),
            ContactLaw {
                damping: Damping {
                    restitution: e,
                    limit_force: true,
                    model: Default::default(),
                },
                ..ContactLaw::hertz_mindlin(e, 0.0)
            },
            1.0,
            1000.0,
            false,
        );
        assert!(
            rel(c.v_out_over_in, out) < 0.02,
            "e = {e}: clamped out {} vs {out}",
            c.v_out_over_in
        );
    }
}

#[test]
fn b3_sphere_on_wall_uses_m_star_m_and_r_star_r() {
    let m = b1_material();
    let mass = sphere_mass(&m, 1e-3);
    let es = m.youngs_modulus_pa() / (2.0 * (1.0 - m.poisson * m.poisson));
    let tc = hertz_time(mass, 1e-3, es, 1.0);
    let dmax = (15.0 * mass / (16.0 * es * 1e-3f64.sqrt())).powf(0.4);
    let c = collide(m.clone(), elastic(), 1.0, 1000.0, true);
    assert!(
        rel(c.contact_time_s, tc) < 0.01,
        "wall contact time {} vs {}",
        c.contact_time_s,
        tc
    );
    assert!(
        rel(c.max_overlap_m, dmax) < 0.01,
        "wall peak overlap {} vs {}",
        c.max_overlap_m,
        dmax
    );
    assert!((c.v_out_over_in - 1.0).abs() < 1e-4);
    for e in [0.1, 0.5, 0.9] {
        let c = collide(
            m.clone(),
            ContactLaw::hertz_mindlin(e, 0.0),
            1.0,
            1000.0,
            true,
        );
        assert!(
            rel(c.v_out_over_in, e) < 0.005,
            "wall e = {e}: out {}",
            c.v_out_over_in
        );
    }
}

#[test]
fn b10_rayleigh_step_of_the_film() {
    let film = Material {
        density_kg_m3: 910.0,
        shear_modulus_pa: 8.3e8,
        poisson: 0.42,
    };
    assert!(
        rel(film.rayleigh_time_step_s(0.2e-3), 6.961e-7) < 1e-4,
        "{}",
        film.rayleigh_time_step_s(0.2e-3)
    );
}
