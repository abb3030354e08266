//! Shared set-ups for the engine tests (docs/physics.md §8).
#![allow(dead_code)]

use demcal::dem::{
    ContactLaw, InteractionTable, Material, ParticleInit, TimeStepRule, Vec3, Wall, WallShape,
    World, WorldConfig,
};

/// §8 B1/B2 material: R = 1 mm spheres, ρ = 2500, E = 10 MPa, ν = 0.3.
pub fn b1_material() -> Material {
    let e = 10e6;
    let nu = 0.3;
    Material {
        density_kg_m3: 2500.0,
        shear_modulus_pa: e / (2.0 * (1.0 + nu)),
        poisson: nu,
    }
}

pub fn one_material_world(m: Material, it: ContactLaw, gravity: Vec3, step: TimeStepRule) -> World {
    let mut table = InteractionTable::new(1);
    table.set(0, 0, it);
    World::new(
        vec![m],
        table,
        WorldConfig {
            gravity_m_s2: gravity,
            time_step: step,
            ..Default::default()
        },
    )
    .expect("valid world")
}

/// `E*` for two identical materials.
pub fn e_star(m: &Material) -> f64 {
    m.youngs_modulus_pa() / (2.0 * (1.0 - m.poisson * m.poisson))
}

/// Hertz contact time `2.87 (m*²/(R* E*² v))^{1/5}` (§5.3).
pub fn hertz_time(m_star: f64, r_star: f64, e_star: f64, v: f64) -> f64 {
    2.87 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2)
}

pub fn sphere_mass(m: &Material, r: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * m.density_kg_m3
}

pub fn floor(material: usize) -> Wall {
    Wall {
        shape: WallShape::Plane {
            point_m: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
        },
        material,
        velocity_m_s: Vec3::zeros(),
    }
}

/// Result of a head-on collision run.
pub struct Collision {
    pub v_out_over_in: f64,
    pub contact_time_s: f64,
    pub max_overlap_m: f64,
}

/// Head-on pair (`wall = false`) or sphere onto a floor (`wall = true`) at relative speed `v`,
/// with `dt = t_c / steps_per_contact`.
pub fn collide(
    m: Material,
    it: ContactLaw,
    v: f64,
    steps_per_contact: f64,
    wall: bool,
) -> Collision {
    let r = 1e-3;
    let mass = sphere_mass(&m, r);
    // The wall has the particle's material, so E* is the same as for the pair.
    let (m_star, r_star, es) = if wall {
        (mass, r, e_star(&m))
    } else {
        (0.5 * mass, 0.5 * r, e_star(&m))
    };
    let tc = hertz_time(m_star, r_star, es, v);
    let dt = tc / steps_per_contact;
    let mut w = one_material_world(m, it, Vec3::zeros(), TimeStepRule::Fixed(dt));
    let gap = 0.01 * r;
    let (a, b);
    if wall {
        w.add_wall(floor(0)).unwrap();
        a = w
            .add_particle(ParticleInit {
                velocity_m_s: Vec3::new(0.0, 0.0, -v),
                ..ParticleInit::new(0, r, Vec3::new(0.0, 0.0, r + gap))
            })
            .unwrap();
        b = a;
    } else {
        a = w
            .add_particle(ParticleInit {
                velocity_m_s: Vec3::new(0.5 * v, 0.0, 0.0),
                ..ParticleInit::new(0, r, Vec3::new(-r - 0.5 * gap, 0.0, 0.0))
            })
            .unwrap();
        b = w
            .add_particle(ParticleInit {
                velocity_m_s: Vec3::new(-0.5 * v, 0.0, 0.0),
                ..ParticleInit::new(0, r, Vec3::new(r + 0.5 * gap, 0.0, 0.0))
            })
            .unwrap();
    }
    let mut contact_steps = 0u64;
    let mut max_overlap: f64 = 0.0;
    let mut started = false;
    for _ in 0..(20.0 * steps_per_contact) as usize {
        w.step().unwrap();
        let overlap = if wall {
            r - w.position(a).z
        } else {
            2.0 * r - (w.position(a) - w.position(b)).norm()
        };
        if w.contact_count() > 0 {
            started = true;
            contact_steps += 1;
            max_overlap = max_overlap.max(overlap);
        } else if started {
            break;
        }
    }
    let v_out = if wall {
        w.velocity(a).z
    } else {
        w.velocity(b).x - w.velocity(a).x
    };
    Collision {
        v_out_over_in: v_out / v,
        contact_time_s: contact_steps as f64 * dt,
        max_overlap_m: max_overlap,
    }
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
