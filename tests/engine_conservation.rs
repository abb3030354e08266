//! Bookkeeping (docs/physics.md §8 B11): elastic, frictionless spheres in a closed box without gravity
//! keep their kinetic energy across collisions, and contact forces are equal and opposite.

mod engine_support;

use demcal::dem::{
    ContactLaw, ParticleInit, Rolling, RollingLoad, TimeStepRule, Vec3, Wall, WallShape,
};
use demcal::lab::generate::{self, RadiusDistribution, Region};
use engine_support::*;
use rand::{Rng, SeedableRng};

#[test]
fn b11_energy_per_collision_and_equal_and_opposite_forces() {
    let m = b1_material();
    let r = 1e-3;
    let side = 0.04;
    let v_max = 0.5;
    // Δt = t_c/50 at the largest relative speed, 2 v_max√3.
    let mass = sphere_mass(&m, r);
    let tc = hertz_time(0.5 * mass, 0.5 * r, e_star(&m), 2.0 * v_max * 3f64.sqrt());
    let it = ContactLaw::hertz_mindlin(1.0, 0.0);
    let mut w = one_material_world(m, it, Vec3::zeros(), TimeStepRule::Fixed(tc / 50.0));
    for k in 0..3 {
        for sign in [1.0, -1.0] {
            let mut n = [0.0; 3];
            n[k] = sign;
            let mut p = [0.0; 3];
            p[k] = if sign > 0.0 { 0.0 } else { side };
            w.add_wall(Wall {
                shape: WallShape::Plane {
                    point_m: p,
                    normal: n,
                },
                material: 0,
                velocity_m_s: Vec3::zeros(),
            })
            .unwrap();
        }
    }
    let spheres = generate::fill(
        &Region::Box {
            min_m: [0.0; 3],
            max_m: [side; 3],
        },
        &RadiusDistribution::Constant { radius_m: r },
        200,
        11,
        &[],
        "g",
    )
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for (c, rad) in spheres {
        let v = Vec3::new(
            rng.gen_range(-v_max..v_max),
            rng.gen_range(-v_max..v_max),
            rng.gen_range(-v_max..v_max),
        );
        w.add_particle(ParticleInit {
            velocity_m_s: v,
            ..ParticleInit::new(0, rad, c)
        })
        .unwrap();
    }
    w.prepare().unwrap();
    let ke0 = w.kinetic_energy();
    let mut free_instants = 0;
    let mut collisions_seen = 0usize;
    let mut was_free = true;
    for _ in 0..40_000 {
        w.step().unwrap();
        // Equal and opposite: particle contact forces + wall reactions sum to zero.
        let total: Vec3 = w.contact_forces().iter().sum::<Vec3>()
            + (0..w.wall_count()).map(|k| w.wall_force(k)).sum::<Vec3>();
        let scale: f64 = w.contact_forces().iter().map(|f| f.norm()).sum::<f64>() + 1e-300;
        assert!(
            total.norm() <= 1e-12 * scale,
            "unbalanced contact forces: {total:?}"
        );
        let free = w.contact_count() == 0;
        if !free && was_free {
            collisions_seen += 1;
        }
        if free {
            free_instants += 1;
            let ke = w.kinetic_energy();
            // 1e-4 per collision bounds the accumulated error.
            assert!(
                rel(ke, ke0) < 1e-4 * collisions_seen.max(1) as f64 && rel(ke, ke0) < 1e-4,
                "KE {ke} vs {ke0} after {collisions_seen} collision episodes"
            );
        }
        was_free = free;
    }
    assert!(
        collisions_seen > 50,
        "only {collisions_seen} collision episodes"
    );
    assert!(free_instants > 1000);
}

#[test]
fn linear_momentum_of_an_isolated_cloud_is_conserved_to_round_off() {
    let m = b1_material();
    let r = 1e-3;
    let it = ContactLaw::hertz_mindlin(0.3, 0.5).with_rolling(Rolling::ElasticPlastic {
        coefficient: 0.1,
        damping_ratio: 0.0,
        load: RollingLoad::Elastic,
    });
    let mut w = one_material_world(m, it, Vec3::zeros(), TimeStepRule::Fraction(0.2));
    let spheres = generate::fill(
        &Region::Box {
            min_m: [0.0; 3],
            max_m: [0.012; 3],
        },
        &RadiusDistribution::Uniform {
            min_m: 0.8 * r,
            max_m: r,
        },
        100,
        2,
        &[],
        "g",
    )
    .unwrap();
    let centre = Vec3::repeat(0.006);
    for (c, rad) in spheres {
        // Converging cloud: many frictional collisions.
        w.add_particle(ParticleInit {
            velocity_m_s: 50.0 * (centre - c),
            ..ParticleInit::new(0, rad, c)
        })
        .unwrap();
    }
    let momentum = |w: &demcal::dem::World| {
        (0..w.particle_count())
            .map(|k| w.mass(k) * w.velocity(k))
            .sum::<Vec3>()
    };
    let p0 = momentum(&w);
    let scale: f64 = (0..w.particle_count())
        .map(|k| w.mass(k) * w.velocity(k).norm())
        .sum();
    let mut most = 0;
    for _ in 0..3000 {
        w.step().unwrap();
        most = most.max(w.contact_count());
    }
    assert!(most > 20, "at most {most} contacts at once");
    assert!(
        (momentum(&w) - p0).norm() < 1e-13 * scale,
        "momentum drift {:?}",
        momentum(&w) - p0
    );
}
