//! Settling: 2 000 frictional spheres poured into a box come to rest at a random
//! packing fraction, and a run is bit-for-bit reproducible serially and with 2 threads.
//! Kept cheap: soft material (G = 1 MPa), a short fall, and the run stops once at rest.

use demcal::dem::{
    ContactLaw, Control, InteractionTable, Material, ParticleInit, Rolling, RollingLoad,
    TimeStepRule, Vec3, Wall, WallShape, World, WorldConfig,
};
use demcal::lab::generate::{self, RadiusDistribution, Region};

const SIDE: f64 = 0.03;

fn poured_box(threads: usize) -> World {
    let soil = Material {
        density_kg_m3: 2500.0,
        shear_modulus_pa: 1e6,
        poisson: 0.3,
    };
    let mut table = InteractionTable::new(1);
    table.set(
        0,
        0,
        ContactLaw::hertz_mindlin(0.3, 0.5).with_rolling(Rolling::ElasticPlastic {
            coefficient: 0.1,
            damping_ratio: 0.3,
            load: RollingLoad::Elastic,
        }),
    );
    let config = WorldConfig {
        time_step: TimeStepRule::Fraction(0.2),
        threads,
        ..Default::default()
    };
    let mut w = World::new(vec![soil], table, config).unwrap();
    let plane = |p: [f64; 3], n: [f64; 3]| Wall {
        shape: WallShape::Plane {
            point_m: p,
            normal: n,
        },
        material: 0,
        velocity_m_s: Vec3::zeros(),
    };
    w.add_wall(plane([0.0; 3], [0.0, 0.0, 1.0])).unwrap();
    w.add_wall(plane([0.0; 3], [1.0, 0.0, 0.0])).unwrap();
    w.add_wall(plane([SIDE, 0.0, 0.0], [-1.0, 0.0, 0.0]))
        .unwrap();
    w.add_wall(plane([0.0; 3], [0.0, 1.0, 0.0])).unwrap();
    w.add_wall(plane([0.0, SIDE, 0.0], [0.0, -1.0, 0.0]))
        .unwrap();
    let region = Region::Box {
        min_m: [0.0; 3],
        max_m: [SIDE, SIDE, 0.038],
    };
    let spheres = generate::fill(
        &region,
        &RadiusDistribution::Uniform {
            min_m: 0.9e-3,
            max_m: 1.1e-3,
        },
        2000,
        42,
        &[],
        "generators[0]",
    )
    .unwrap();
    for (c, r) in spheres {
        w.add_particle(ParticleInit::new(0, r, c)).unwrap();
    }
    w
}

fn potential(w: &World) -> f64 {
    (0..w.particle_count())
        .map(|k| w.mass(k) * 9.81 * w.position(k).z)
        .sum()
}

/// Solid fraction of the interior (two diameters from every wall, the floor and the top),
/// by counting points of a regular lattice inside spheres.
fn interior_packing_fraction(w: &World) -> f64 {
    let pos = w.positions();
    let rad = w.radii();
    let top = pos
        .iter()
        .zip(&rad)
        .map(|(p, r)| p.z + r)
        .fold(0.0, f64::max);
    let (lo, hi) = (4e-3, SIDE - 4e-3);
    let (zlo, zhi) = (4e-3, top - 4e-3);
    assert!(zhi > zlo + 2e-3, "bed too shallow: top {top}");
    let n = 60;
    let (mut inside, mut total) = (0usize, 0usize);
    for a in 0..n {
        for b in 0..n {
            for c in 0..n {
                let p = Vec3::new(
                    lo + (hi - lo) * (a as f64 + 0.5) / n as f64,
                    lo + (hi - lo) * (b as f64 + 0.5) / n as f64,
                    zlo + (zhi - zlo) * (c as f64 + 0.5) / n as f64,
                );
                total += 1;
                if pos
                    .iter()
                    .zip(&rad)
                    .any(|(q, r)| (p - q).norm_squared() < r * r)
                {
                    inside += 1;
                }
            }
        }
    }
    inside as f64 / total as f64
}

#[test]
fn two_thousand_spheres_settle_at_random_packing() {
    let mut w = poured_box(2);
    let pe0 = potential(&w);
    let mut rest = None;
    let stop = w
        .run_for(1.0, 200, |w| {
            let drop = pe0 - potential(w);
            if w.time_s() > 0.1 && w.kinetic_energy() < 1e-6 * drop {
                rest = Some(w.time_s());
                return Control::Stop;
            }
            Control::Continue
        })
        .unwrap();
    let drop = pe0 - potential(&w);
    let t = rest.unwrap_or_else(|| {
        panic!(
            "not at rest after {} s: KE {} vs drop {drop} ({stop:?})",
            w.time_s(),
            w.kinetic_energy()
        )
    });
    let phi = interior_packing_fraction(&w);
    eprintln!(
        "at rest after {t:.3} s ({} steps), KE/drop = {:.2e}, interior packing {phi:.3}",
        w.step_count(),
        w.kinetic_energy() / drop
    );
    assert!((0.55..=0.64).contains(&phi), "packing fraction {phi}");
}

fn state(w: &World) -> Vec<u64> {
    let mut bits = vec![];
    for k in 0..w.particle_count() {
        for v in [w.position(k), w.velocity(k), w.angular_velocity(k)] {
            bits.extend(v.iter().map(|x| x.to_bits()));
        }
    }
    bits
}

fn short_pour(threads: usize) -> Vec<u64> {
    let mut w = poured_box(threads);
    w.run_for(0.08, 1000, |_| Control::Continue)
        .unwrap()
        .into_result()
        .unwrap();
    assert!(
        w.contact_count() > 1000,
        "the short pour reaches the dense regime: {} contacts",
        w.contact_count()
    );
    state(&w)
}

#[test]
fn same_seed_same_bits_serially_and_with_two_threads() {
    let serial = short_pour(1);
    assert_eq!(serial, short_pour(1), "serial runs differ");
    let two = short_pour(2);
    assert_eq!(two, short_pour(2), "2-thread runs differ");
    // Pair forces go to per-pair buffers and are summed in a fixed order, so the thread count
    // does not change the bits either.
    assert_eq!(serial, two, "serial and 2-thread runs differ");
}
