//! The reference performance scenario (docs/perf/engine.md): a settled bed of spheres in
//! an open box, Hertz–Mindlin + CDT rolling (`hm`), optionally with JKR between particles (`jkr`),
//! Δt = 2e-5 s, skin 1 mm, untimed warm-up then timed steps. Shared by `demcal bench` and
//! `cargo bench`, so both time exactly the same thing.

use std::io::Read;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{
    AdhesiveLoad, CdtForm, ContactLaw, DemError, InteractionTable, Material, ParticleInit, Rolling,
    RollingLoad, TimeStepRule, Vec3, Wall, WallShape, World, WorldConfig,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Hm,
    Jkr,
}

impl Variant {
    pub fn as_str(self) -> &'static str {
        match self {
            Variant::Hm => "hm",
            Variant::Jkr => "jkr",
        }
    }
}

#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub variant: Variant,
    /// Sphere centres and radii (m).
    pub packing: Vec<(Vec3, f64)>,
    /// Box side L (m); walls at x = 0, L and y = 0, L, floor z = 0.
    pub box_side_m: f64,
    pub threads: usize,
    pub warmup_steps: u64,
    pub timed_steps: u64,
}

/// What `demcal bench` prints (scripts read these names).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    pub variant: Variant,
    pub particles: usize,
    pub threads: usize,
    pub warmup_steps: u64,
    pub timed_steps: u64,
    pub time_step_s: f64,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    /// CPU time of the whole process (all threads) during the timed phase, from
    /// `/proc/self/stat` (10 ms resolution; `null` where unavailable). On a shared machine
    /// `N × steps / cpu_s` of a serial run is less sensitive to other load than the wall figure.
    pub cpu_s: Option<f64>,
    /// Particle–particle contacts per particle at the end, counted on both sides (LIGGGHTS
    /// `compute contact/atom` mean).
    pub contacts_per_particle: f64,
    pub wall_contacts: usize,
    /// Neighbour-list rebuilds during the timed phase.
    pub rebuilds_timed: u64,
    /// [`state_hash`] of the final state: equal hashes mean bit-identical physics.
    pub state_hash: String,
    pub engine_version: String,
}

/// SHA-256 (hex) over every particle's position, velocity and angular velocity as f64 bits
/// (little-endian), in particle-id order: a change of any bit of the dynamics changes it.
pub fn state_hash(world: &World) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for id in 0..world.particle_count() {
        for v in [
            world.position(id),
            world.velocity(id),
            world.angular_velocity(id),
        ] {
            for c in v.iter() {
                h.update(c.to_bits().to_le_bytes());
            }
        }
    }
    hex::encode(h.finalize())
}

/// Parse a packing CSV (`id,x,y,z,radius`, `#` comments, optional header line); `.gz` is
/// decompressed when `gz` is set.
pub fn read_packing(bytes: &[u8], gz: bool) -> Result<Vec<(Vec3, f64)>, DemError> {
    let mut text = String::new();
    if gz {
        flate2::read::GzDecoder::new(bytes)
            .read_to_string(&mut text)
            .map_err(|e| DemError::invalid("packing", format!("not gzip text: {e}")))?;
    } else {
        text = String::from_utf8(bytes.to_vec())
            .map_err(|e| DemError::invalid("packing", e.to_string()))?;
    }
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("id") {
            continue;
        }
        let cols: Vec<f64> = line
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| DemError::invalid(format!("packing line {}", k + 1), e.to_string()))?;
        if cols.len() != 5 {
            return Err(DemError::invalid(
                format!("packing line {}", k + 1),
                "expected id,x,y,z,radius",
            ));
        }
        out.push((Vec3::new(cols[1], cols[2], cols[3]), cols[4]));
    }
    if out.is_empty() {
        return Err(DemError::invalid("packing", "no spheres"));
    }
    Ok(out)
}

/// The box side docs/perf/engine.md pairs with a packing: its x–y extent rounded to whole centimetres
/// (0.08 m for 10k, 0.18 m for 50k; settled spheres overlap the walls slightly).
pub fn box_side_for(packing: &[(Vec3, f64)]) -> f64 {
    let extent = packing
        .iter()
        .map(|(c, r)| (c.x + r).max(c.y + r))
        .fold(0.0, f64::max);
    (extent / 0.01).round() * 0.01
}

/// Build the scenario's world (not yet stepped).
pub fn build(config: &BenchConfig) -> Result<World, DemError> {
    let material = Material {
        density_kg_m3: 2600.0,
        shear_modulus_pa: 1e7,
        poisson: 0.3,
    };
    let rolling = |load| Rolling::ConstantTorque {
        coefficient: 0.1,
        form: CdtForm::Edem,
        load,
    };
    let base = ContactLaw::hertz_mindlin(0.4, 0.5).with_rolling(rolling(RollingLoad::Elastic));
    let bed = match config.variant {
        Variant::Hm => base.clone(),
        Variant::Jkr => ContactLaw::jkr_mindlin(0.4, 0.5, 0.5, AdhesiveLoad::Repulsive)
            .with_rolling(rolling(RollingLoad::Adhesive)),
    };
    // Material 0: particles; material 1: walls (same properties, never cohesive).
    let mut table = InteractionTable::new(2);
    table.set(0, 0, bed);
    table.set(0, 1, base);
    let mut world = World::new(
        vec![material.clone(), material],
        table,
        WorldConfig {
            gravity_m_s2: Vec3::new(0.0, 0.0, -9.81),
            time_step: TimeStepRule::Fixed(2.0e-5),
            skin_m: Some(1e-3),
            max_speed_m_s: 100.0,
            threads: config.threads,
        },
    )?;
    let l = config.box_side_m;
    for (p, n) in [
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ([l, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, l, 0.0], [0.0, -1.0, 0.0]),
    ] {
        world.add_wall(Wall {
            shape: WallShape::Plane {
                point_m: p,
                normal: n,
            },
            material: 1,
            velocity_m_s: Vec3::zeros(),
        })?;
    }
    for &(c, r) in &config.packing {
        world.add_particle(ParticleInit::new(0, r, c))?;
    }
    Ok(world)
}

/// Run warm-up and timed phases and report the throughput of the timed phase.
pub fn run(config: &BenchConfig) -> Result<BenchReport, DemError> {
    let mut world = build(config)?;
    world.prepare()?;
    world.step_n(config.warmup_steps)?;
    let rebuilds0 = world.rebuild_count();
    let cpu0 = process_cpu_s();
    let started = Instant::now();
    world.step_n(config.timed_steps)?;
    let wall_s = started.elapsed().as_secs_f64();
    let cpu_s = process_cpu_s().zip(cpu0).map(|(b, a)| b - a);
    let n = world.particle_count();
    Ok(BenchReport {
        variant: config.variant,
        particles: n,
        threads: config.threads,
        warmup_steps: config.warmup_steps,
        timed_steps: config.timed_steps,
        time_step_s: world.time_step_s().unwrap_or(0.0),
        wall_s,
        particle_steps_per_s: n as f64 * config.timed_steps as f64 / wall_s,
        cpu_s,
        contacts_per_particle: 2.0 * world.pair_contact_count() as f64 / n as f64,
        wall_contacts: world.wall_contact_count(),
        rebuilds_timed: world.rebuild_count() - rebuilds0,
        state_hash: state_hash(&world),
        engine_version: crate::provenance::ENGINE_VERSION.to_string(),
    })
}

/// User + system CPU time of this process (s), from fields 14–15 of `/proc/self/stat` in clock
/// ticks (100 per second on Linux).
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) is parenthesised and may hold spaces: split after it.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
