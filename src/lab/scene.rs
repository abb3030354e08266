//! `experiment = "scene"`: a generic scene file (materials, interactions, particles, generators,
//! walls, probes) run for a fixed duration. The format is documented in the README.
//!
//! Invariants: the whole spec is checked (with dotted field paths) before anything runs; particle
//! ids, probe indices and the output `particles` array follow input order — explicit
//! `particles` first, then each generator's spheres in generator order.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value, json};

use super::generate::{self, RadiusDistribution, Region};
use super::{LabError, RunContext};
use crate::dem::{
    self, Control, Interaction, InteractionTable, Material, ParticleInit, StopReason, TimeStepRule,
    Vec3, Wall, WallShape, World, WorldConfig,
};
use crate::provenance;

/// Default largest initial overlap of two particles, as a fraction of the smaller radius
/// (`max_initial_overlap`). Why 5 %: a packing settled under gravity in another code carries its
/// equilibrium overlaps — the LAMMPS bench column (G 10 MPa, radii 1.8–2.2 mm, 80 mm deep) has
/// contacts at up to 1.8 %, and softer or deeper beds more — while a broken input (a particle
/// placed inside another) overlaps by tens of percent.
pub const DEFAULT_MAX_INITIAL_OVERLAP: f64 = 0.05;

/// Range a scene may set `max_initial_overlap` to: above 15 % the stored elastic energy of one
/// contact launches its particles, so the input is refused whatever the setting.
pub const MAX_INITIAL_OVERLAP_RANGE: std::ops::RangeInclusive<f64> = 0.0..=0.15;

const TOP_LEVEL: [&str; 16] = [
    "experiment",
    "seed",
    "duration_s",
    "gravity_m_s2",
    "time_step_fraction",
    "time_step_s",
    "skin_m",
    "max_speed_m_s",
    "materials",
    "interactions",
    "particles",
    "generators",
    "walls",
    "probes",
    "threads",
    "max_initial_overlap",
];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParticleSpec {
    material: String,
    radius_m: f64,
    position_m: [f64; 3],
    #[serde(default)]
    velocity_m_s: [f64; 3],
    #[serde(default)]
    angular_velocity_rad_s: [f64; 3],
    #[serde(default)]
    kinematic: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GeneratorSpec {
    material: String,
    count: usize,
    region: Region,
    radius: RadiusDistribution,
    /// Default: the scene seed plus the generator's index.
    seed: Option<u64>,
    #[serde(default)]
    velocity_m_s: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ProbeKind {
    Particle,
    Wall,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProbeSpec {
    kind: ProbeKind,
    index: usize,
    every_s: f64,
}

/// A checked scene, ready to build.
pub struct Scene {
    pub seed: u64,
    pub duration_s: f64,
    pub input_hash: String,
    world: World,
    probes: Vec<(ProbeSpec, u64)>,
    probe_names: Vec<String>,
}

fn parse<T: DeserializeOwned>(v: &Value, field: &str) -> Result<T, LabError> {
    serde_json::from_value(v.clone()).map_err(|e| LabError::invalid(field, e.to_string()))
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn engine_err(e: dem::DemError) -> LabError {
    match e {
        dem::DemError::Invalid { field, message } => LabError::Invalid { field, message },
        other => LabError::Engine(other),
    }
}

fn finite_number(obj: &Map<String, Value>, key: &str) -> Result<Option<f64>, LabError> {
    match obj.get(key) {
        None => Ok(None),
        Some(v) => match v.as_f64() {
            Some(x) if x.is_finite() => Ok(Some(x)),
            _ => Err(LabError::invalid(key, "must be a finite number")),
        },
    }
}

/// Parse and check a scene spec and build its world (nothing runs).
pub fn build(spec: &Value, threads: usize) -> Result<Scene, LabError> {
    let obj = spec
        .as_object()
        .ok_or_else(|| LabError::invalid("", "a scene must be an object"))?;
    for k in obj.keys() {
        if !TOP_LEVEL.contains(&k.as_str()) {
            return Err(LabError::invalid(
                k,
                format!("unknown field; expected one of {}", TOP_LEVEL.join(", ")),
            ));
        }
    }
    let seed = match obj.get("seed") {
        None => 0,
        Some(v) => v
            .as_u64()
            .ok_or_else(|| LabError::invalid("seed", "must be a non-negative integer"))?,
    };
    let duration_s = finite_number(obj, "duration_s")?
        .ok_or_else(|| LabError::invalid("duration_s", "required"))?;
    if duration_s <= 0.0 {
        return Err(LabError::invalid(
            "duration_s",
            format!("must be > 0, got {duration_s}"),
        ));
    }
    let max_initial_overlap =
        finite_number(obj, "max_initial_overlap")?.unwrap_or(DEFAULT_MAX_INITIAL_OVERLAP);
    if !MAX_INITIAL_OVERLAP_RANGE.contains(&max_initial_overlap) {
        return Err(LabError::invalid(
            "max_initial_overlap",
            format!(
                "{max_initial_overlap} outside [{}, {}] (a fraction of the smaller radius)",
                MAX_INITIAL_OVERLAP_RANGE.start(),
                MAX_INITIAL_OVERLAP_RANGE.end()
            ),
        ));
    }
    let gravity: [f64; 3] = match obj.get("gravity_m_s2") {
        None => [0.0, 0.0, -9.81],
        Some(v) => parse(v, "gravity_m_s2")?,
    };
    let time_step = match (
        finite_number(obj, "time_step_fraction")?,
        finite_number(obj, "time_step_s")?,
    ) {
        (Some(_), Some(_)) => {
            return Err(LabError::invalid(
                "time_step_s",
                "give either time_step_fraction or time_step_s, not both",
            ));
        }
        (Some(f), None) => TimeStepRule::Fraction(f),
        (None, Some(dt)) => TimeStepRule::Fixed(dt),
        (None, None) => TimeStepRule::Fraction(0.2),
    };
    let config = WorldConfig {
        gravity_m_s2: v3(gravity),
        time_step,
        skin_m: finite_number(obj, "skin_m")?,
        max_speed_m_s: finite_number(obj, "max_speed_m_s")?
            .unwrap_or(WorldConfig::default().max_speed_m_s),
        threads: threads.max(1),
    };

    // Materials, by name (sorted: ids are the BTreeMap order).
    let mats: BTreeMap<String, Value> = match obj.get("materials") {
        Some(v) => parse(v, "materials")?,
        None => return Err(LabError::invalid("materials", "required")),
    };
    let mut names: Vec<String> = Vec::new();
    let mut materials: Vec<Material> = Vec::new();
    for (name, v) in &mats {
        let m: Material = parse(v, &format!("materials.{name}"))?;
        m.validate(&format!("materials.{name}"))
            .map_err(engine_err)?;
        names.push(name.clone());
        materials.push(m);
    }
    let id_of = |name: &str, field: &str| -> Result<usize, LabError> {
        names.iter().position(|n| n == name).ok_or_else(|| {
            LabError::invalid(
                field,
                format!("unknown material {name:?}; defined: {}", names.join(", ")),
            )
        })
    };

    let mut table = InteractionTable::new(materials.len());
    let mut seen = vec![false; materials.len() * materials.len()];
    let empty = Vec::new();
    let interactions = match obj.get("interactions") {
        Some(Value::Array(a)) => a,
        Some(_) => return Err(LabError::invalid("interactions", "must be an array")),
        None => &empty,
    };
    for (k, v) in interactions.iter().enumerate() {
        let field = format!("interactions[{k}]");
        let mut o = v
            .as_object()
            .cloned()
            .ok_or_else(|| LabError::invalid(&field, "must be an object"))?;
        let pair: [String; 2] = parse(
            &o.remove("pair")
                .ok_or_else(|| LabError::invalid(format!("{field}.pair"), "required"))?,
            &format!("{field}.pair"),
        )?;
        let (a, b) = (
            id_of(&pair[0], &format!("{field}.pair[0]"))?,
            id_of(&pair[1], &format!("{field}.pair[1]"))?,
        );
        let it: Interaction = parse(&Value::Object(o), &field)?;
        it.validate(&field).map_err(engine_err)?;
        if seen[a * materials.len() + b] {
            return Err(LabError::invalid(
                format!("{field}.pair"),
                format!("pair ({}, {}) given twice", pair[0], pair[1]),
            ));
        }
        seen[a * materials.len() + b] = true;
        seen[b * materials.len() + a] = true;
        table.set(a, b, it.law(&field).map_err(engine_err)?);
    }

    let mut world = World::new(materials, table, config).map_err(engine_err)?;
    let missing = |e: dem::DemError| match e {
        dem::DemError::Invalid { field, message } if field == "interactions" => {
            let named = names.iter().enumerate().fold(message, |m, (k, n)| {
                m.replace(&format!("({k},"), &format!("({n},"))
                    .replace(&format!(" {k})"), &format!(" {n})"))
            });
            LabError::Invalid {
                field,
                message: named,
            }
        }
        other => engine_err(other),
    };
    // Explicit particles.
    let particles: Vec<Value> = match obj.get("particles") {
        Some(v) => parse(v, "particles")?,
        None => vec![],
    };
    let mut spheres: Vec<(Vec3, f64)> = Vec::new();
    for (k, v) in particles.iter().enumerate() {
        let field = format!("particles[{k}]");
        let p: ParticleSpec = parse(v, &field)?;
        let material = id_of(&p.material, &format!("{field}.material"))?;
        world
            .add_particle(ParticleInit {
                material,
                radius_m: p.radius_m,
                position_m: v3(p.position_m),
                velocity_m_s: v3(p.velocity_m_s),
                angular_velocity_rad_s: v3(p.angular_velocity_rad_s),
                kinematic: p.kinematic,
            })
            .map_err(missing)?;
        spheres.push((v3(p.position_m), p.radius_m));
    }
    let explicit = particles.len();

    // Generators.
    let gens: Vec<Value> = match obj.get("generators") {
        Some(v) => parse(v, "generators")?,
        None => vec![],
    };
    for (k, v) in gens.iter().enumerate() {
        let field = format!("generators[{k}]");
        let g: GeneratorSpec = parse(v, &field)?;
        let material = id_of(&g.material, &format!("{field}.material"))?;
        let placed = generate::fill(
            &g.region,
            &g.radius,
            g.count,
            g.seed.unwrap_or(seed.wrapping_add(k as u64)),
            &spheres,
            &field,
        )?;
        for &(c, r) in &placed {
            world
                .add_particle(ParticleInit {
                    material,
                    radius_m: r,
                    position_m: c,
                    velocity_m_s: v3(g.velocity_m_s),
                    angular_velocity_rad_s: Vec3::zeros(),
                    kinematic: false,
                })
                .map_err(missing)?;
        }
        spheres.extend(placed);
    }

    // Walls.
    let walls: Vec<Value> = match obj.get("walls") {
        Some(v) => parse(v, "walls")?,
        None => vec![],
    };
    for (k, v) in walls.iter().enumerate() {
        let field = format!("walls[{k}]");
        let mut o = v
            .as_object()
            .cloned()
            .ok_or_else(|| LabError::invalid(&field, "must be an object"))?;
        let mname: String = parse(
            &o.remove("material")
                .ok_or_else(|| LabError::invalid(format!("{field}.material"), "required"))?,
            &format!("{field}.material"),
        )?;
        let material = id_of(&mname, &format!("{field}.material"))?;
        let velocity: [f64; 3] = match o.remove("velocity_m_s") {
            Some(v) => parse(&v, &format!("{field}.velocity_m_s"))?,
            None => [0.0; 3],
        };
        let shape: WallShape = parse(&Value::Object(o), &field)?;
        world
            .add_wall(Wall {
                shape,
                material,
                velocity_m_s: v3(velocity),
            })
            .map_err(missing)?;
    }

    // Probes.
    let probes_in: Vec<Value> = match obj.get("probes") {
        Some(v) => parse(v, "probes")?,
        None => vec![],
    };
    world.prepare().map_err(engine_err)?;
    let dt = world.time_step_s().unwrap_or(1.0);
    let mut probes = Vec::new();
    let mut probe_names = Vec::new();
    for (k, v) in probes_in.iter().enumerate() {
        let field = format!("probes[{k}]");
        let p: ProbeSpec = parse(v, &field)?;
        let limit = match p.kind {
            ProbeKind::Particle => world.particle_count(),
            ProbeKind::Wall => world.wall_count(),
        };
        if p.index >= limit {
            return Err(LabError::invalid(
                format!("{field}.index"),
                format!("must be < {limit} (the number of {:?}s)", p.kind).to_lowercase(),
            ));
        }
        if !(p.every_s.is_finite() && p.every_s > 0.0) {
            return Err(LabError::invalid(
                format!("{field}.every_s"),
                format!("must be > 0, got {}", p.every_s),
            ));
        }
        let every = ((p.every_s / dt).round() as u64).max(1);
        probe_names.push(field);
        probes.push((p, every));
    }
    world
        .check_overlaps(max_initial_overlap, |id| {
            if id < explicit {
                format!("particles[{id}]")
            } else {
                format!("particle {id} (generated)")
            }
        })
        .map_err(engine_err)?;
    Ok(Scene {
        seed,
        duration_s,
        input_hash: provenance::input_hash(spec),
        world,
        probes,
        probe_names,
    })
}

pub fn validate(spec: &Value) -> Result<(), LabError> {
    build(spec, 1).map(|_| ())
}

fn arr(v: Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

#[derive(Default)]
struct ProbeSeries {
    t: Vec<f64>,
    x: Vec<Value>,
    v: Vec<Value>,
    w: Vec<Value>,
    f: Vec<Value>,
    torque: Vec<Value>,
}

fn sample(world: &World, p: &ProbeSpec, s: &mut ProbeSeries) {
    s.t.push(world.time_s());
    match p.kind {
        ProbeKind::Particle => {
            s.x.push(arr(world.position(p.index)));
            s.v.push(arr(world.velocity(p.index)));
            s.w.push(arr(world.angular_velocity(p.index)));
            s.f.push(arr(world.contact_force(p.index)));
        }
        ProbeKind::Wall => {
            s.x.push(arr(world.wall_reference_m(p.index)));
            s.v.push(arr(world.wall_velocity_m_s(p.index)));
            s.w.push(arr(Vec3::zeros()));
            s.f.push(arr(world.wall_force(p.index)));
            s.torque.push(arr(world.wall_torque(p.index)));
        }
    }
}

/// Run a scene and return its result JSON.
pub fn run(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    let Scene {
        seed,
        duration_s,
        input_hash,
        mut world,
        probes,
        probe_names,
    } = build(spec, ctx.threads)?;
    let started = Instant::now();
    let mut series: Vec<ProbeSeries> = probes.iter().map(|_| ProbeSeries::default()).collect();
    for ((p, _), s) in probes.iter().zip(series.iter_mut()) {
        sample(&world, p, s);
    }
    let dt = world.time_step_s().unwrap_or(1.0);
    let total = ((duration_s / dt).round() as u64).max(1);
    let mut last_report = Instant::now();
    let mut cancelled = false;
    let stop = world
        .run_for(duration_s, 1, |w| {
            let k = w.step_count();
            for ((p, every), s) in probes.iter().zip(series.iter_mut()) {
                if k % every == 0 {
                    sample(w, p, s);
                }
            }
            if k % 64 == 0 && last_report.elapsed().as_secs_f64() > 0.5 {
                last_report = Instant::now();
                ctx.progress(k as f64 / total as f64);
                if ctx.cancelled() {
                    cancelled = true;
                    return Control::Stop;
                }
            }
            Control::Continue
        })
        .map_err(engine_err)?;
    match stop {
        StopReason::Completed => {}
        StopReason::Cancelled => {
            if cancelled {
                return Err(LabError::Cancelled);
            }
        }
        StopReason::Diverged { error, .. } => return Err(LabError::Engine(error)),
    }
    ctx.progress(1.0);
    let particles: Vec<Value> = (0..world.particle_count())
        .map(|id| {
            json!({
                "position_m": arr(world.position(id)),
                "velocity_m_s": arr(world.velocity(id)),
                "angular_velocity_rad_s": arr(world.angular_velocity(id)),
                "radius_m": world.radius(id),
            })
        })
        .collect();
    let probes_out: Vec<Value> = probes
        .iter()
        .zip(series)
        .zip(probe_names)
        .map(|(((p, _), s), name)| {
            let mut o = json!({
                "probe": name,
                "kind": match p.kind { ProbeKind::Particle => "particle", ProbeKind::Wall => "wall" },
                "index": p.index,
                "t_s": s.t,
                "position_m": s.x,
                "velocity_m_s": s.v,
                "angular_velocity_rad_s": s.w,
                "force_n": s.f,
            });
            if p.kind == ProbeKind::Wall {
                o["torque_n_m"] = Value::Array(s.torque);
            }
            o
        })
        .collect();
    let walls: Vec<Value> = (0..world.wall_count())
        .map(|w| json!({ "force_n": arr(world.wall_force(w)), "torque_n_m": arr(world.wall_torque(w)), "reference_m": arr(world.wall_reference_m(w)) }))
        .collect();
    Ok(json!({
        "experiment": "scene",
        "particles": particles,
        "probes": probes_out,
        "walls": walls,
        "time_step_s": dt,
        "steps": world.step_count(),
        "time_s": world.time_s(),
        "contacts": world.contact_count(),
        "kinetic_energy_j": world.kinetic_energy(),
        "neighbour_rebuilds": world.rebuild_count(),
        "threads": world.threads(),
        "wall_time_s": started.elapsed().as_secs_f64(),
        "seed": seed,
        "input_hash": input_hash,
        "engine_version": provenance::ENGINE_VERSION,
    }))
}

/// SVG of the probe traces (force magnitude against time), when there are probes.
pub fn plot_svg(_result: &Value) -> Option<String> {
    None
}

/// What a scene costs ([`super::budget`]), read from the spec without building anything (building
/// is where a scene's memory goes): its explicit particles plus every generator's `count`
/// (saturating), `duration_s`, and with a fixed `time_step_s` the steps. Fields that do not
/// parse count as zero here; [`validate`] rejects them with their own message.
pub fn budget(spec: &Value) -> Result<super::budget::Budget, LabError> {
    use super::budget::saturating_count;
    let obj = spec
        .as_object()
        .ok_or_else(|| LabError::invalid("", "a scene must be an object"))?;
    let count = |v: Option<&Value>| -> u64 {
        match v {
            Some(Value::Number(n)) => n
                .as_u64()
                .unwrap_or_else(|| saturating_count(n.as_f64().unwrap_or(0.0))),
            _ => 0,
        }
    };
    let mut parts: Vec<(String, u64)> = Vec::new();
    if let Some(Value::Array(a)) = obj.get("particles") {
        parts.push(("particles".into(), a.len() as u64));
    }
    if let Some(Value::Array(gens)) = obj.get("generators") {
        for (k, g) in gens.iter().enumerate() {
            parts.push((format!("generators[{k}].count"), count(g.get("count"))));
        }
    }
    let particles = parts.iter().fold(0u64, |n, (_, k)| n.saturating_add(*k));
    let particles_field = parts
        .iter()
        .max_by_key(|(_, k)| *k)
        .map(|(f, _)| f.clone())
        .unwrap_or_else(|| "particles".into());
    let positive = |key: &str| {
        obj.get(key)
            .and_then(Value::as_f64)
            .filter(|x| x.is_finite() && *x > 0.0)
    };
    let simulated_s = positive("duration_s").unwrap_or(0.0);
    let steps = positive("time_step_s").map(|dt| saturating_count(simulated_s / dt));
    Ok(super::budget::Budget {
        particles,
        particles_field,
        simulated_s,
        simulated_field: "duration_s".into(),
        steps,
    })
}
