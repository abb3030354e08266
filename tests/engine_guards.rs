//! Guards: divergence names the particle and time; invalid input names the field.

mod engine_support;

use demcal::dem::{
    ContactLaw, DemError, InteractionTable, Material, ParticleInit, StopReason, TimeStepRule, Vec3,
    World, WorldConfig,
};
use engine_support::*;

#[test]
fn a_particle_faster_than_the_bound_stops_the_run_naming_it() {
    let mut w = one_material_world(
        b1_material(),
        ContactLaw::hertz_mindlin(0.5, 0.0),
        Vec3::zeros(),
        TimeStepRule::Fraction(0.2),
    );
    w.add_particle(ParticleInit::new(0, 1e-3, Vec3::new(0.0, 0.0, 0.0)))
        .unwrap();
    let fast = w
        .add_particle(ParticleInit {
            velocity_m_s: Vec3::new(0.0, 150.0, 0.0),
            ..ParticleInit::new(0, 1e-3, Vec3::new(0.01, 0.0, 0.0))
        })
        .unwrap();
    let stop = w
        .run_for(1e-3, 10, |_| demcal::dem::Control::Continue)
        .unwrap();
    match stop {
        StopReason::Diverged {
            particle,
            time_s,
            error,
        } => {
            assert_eq!(particle, fast);
            assert!(
                time_s > 0.0 && time_s < 1e-4,
                "stopped at the first step, t = {time_s}"
            );
            assert!(error.to_string().contains("particle 1"), "{error}");
        }
        other => panic!("expected divergence, got {other:?}"),
    }
}

#[test]
fn an_explicit_step_above_the_stable_limit_is_rejected() {
    let m = b1_material();
    let t_r = m.rayleigh_time_step_s(1e-3);
    let mut w = one_material_world(
        m,
        ContactLaw::hertz_mindlin(0.5, 0.0),
        Vec3::zeros(),
        TimeStepRule::Fixed(0.45 * t_r),
    );
    w.add_particle(ParticleInit::new(0, 1e-3, Vec3::zeros()))
        .unwrap();
    match w.prepare() {
        Err(DemError::Invalid { field, .. }) => assert_eq!(field, "time_step_s"),
        other => panic!("expected rejection, got {other:?}"),
    }
}

#[test]
fn invalid_parameters_name_their_field() {
    let bad_poisson = Material {
        poisson: 0.5,
        ..b1_material()
    };
    let err = World::new(
        vec![bad_poisson],
        InteractionTable::new(1),
        WorldConfig::default(),
    )
    .err()
    .unwrap();
    assert!(
        matches!(&err, DemError::Invalid { field, .. } if field == "materials[0].poisson"),
        "{err}"
    );
    let mut table = InteractionTable::new(1);
    table.set(0, 0, ContactLaw::hertz_mindlin(0.0, 0.0));
    let err = World::new(vec![b1_material()], table, WorldConfig::default())
        .err()
        .unwrap();
    assert!(
        matches!(&err, DemError::Invalid { field, .. } if field.ends_with(".restitution")),
        "{err}"
    );
    let mut w = one_material_world(
        b1_material(),
        ContactLaw::hertz_mindlin(0.5, 0.0),
        Vec3::zeros(),
        TimeStepRule::Fraction(0.2),
    );
    let err = w
        .add_particle(ParticleInit::new(0, 0.0, Vec3::zeros()))
        .err()
        .unwrap();
    assert!(
        matches!(&err, DemError::Invalid { field, .. } if field == "particles[0].radius_m"),
        "{err}"
    );
    let err = w
        .add_particle(ParticleInit::new(3, 1e-3, Vec3::zeros()))
        .err()
        .unwrap();
    assert!(
        matches!(&err, DemError::Invalid { field, .. } if field == "particles[0].material"),
        "{err}"
    );
}

#[test]
fn a_missing_pair_interaction_is_rejected() {
    let mut table = InteractionTable::new(2);
    table.set(0, 0, ContactLaw::hertz_mindlin(0.5, 0.0));
    let mut w = World::new(
        vec![b1_material(), b1_material()],
        table,
        WorldConfig::default(),
    )
    .unwrap();
    w.add_particle(ParticleInit::new(0, 1e-3, Vec3::zeros()))
        .unwrap();
    let err = w
        .add_particle(ParticleInit::new(1, 1e-3, Vec3::new(0.01, 0.0, 0.0)))
        .err()
        .unwrap();
    assert!(
        matches!(&err, DemError::Invalid { field, message } if field == "interactions" && message.contains("(1, 0)")),
        "{err}"
    );
}
