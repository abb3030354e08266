//! `experiment = "scene"`: a generic scene file (materials, interactions, particles, generators,
//! walls, probes) run for a fixed duration. The format is documented in docs/scene.md.
//!
//! Invariants: the whole spec is checked (with dotted field paths) before anything runs; particle
//! ids, probe indices and the output `particles` array follow input order — explicit
//! `particles` first, then each generator's spheres in generator order.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::{Map, Value, json};

use super::budget::{Budget, saturating_count};
use super::generate::{self, RadiusDistribution, Region};
use super::kernel::range::{self, check_count};
use super::kernel::runner::{Progress, Span, engine_err, run_phase};
use super::kernel::spec::parse_over;
use super::{LabError, RunContext};
use crate::dem::{
    self, Control, Interaction, InteractionTable, Material, ParticleInit, TimeStepRule, Vec3, Wall,
    WallShape, World, WorldConfig,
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    pub material: String,
    pub radius_m: f64,
    pub position_m: [f64; 3],
    #[serde(default)]
    pub velocity_m_s: [f64; 3],
    #[serde(default)]
    pub angular_velocity_rad_s: [f64; 3],
    #[serde(default)]
    pub kinematic: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorSpec {
    pub material: String,
    pub count: usize,
    pub region: Region,
    pub radius: RadiusDistribution,
    /// Default: the scene seed plus the generator's index.
    pub seed: Option<u64>,
    #[serde(default)]
    pub velocity_m_s: [f64; 3],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeKind {
    Particle,
    Wall,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    pub kind: ProbeKind,
    pub index: usize,
    pub every_s: f64,
}

/// One `[[interactions]]` entry: `pair = [a, b]` and the pair's [`Interaction`] fields beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionEntry {
    pub pair: [String; 2],
    pub interaction: Interaction,
}

/// One `[[walls]]` entry: `material`, `velocity_m_s` and the [`WallShape`] fields beside them.
#[derive(Debug, Clone, PartialEq)]
pub struct WallEntry {
    pub material: String,
    pub velocity_m_s: [f64; 3],
    pub shape: WallShape,
}

/// Take `key` out of an entry's table (the rest is the flattened part).
fn take<'de, D: Deserializer<'de>, T: serde::de::DeserializeOwned>(
    map: &mut Map<String, Value>,
    key: &str,
) -> Result<Option<T>, D::Error> {
    map.remove(key)
        .map(|v| serde_json::from_value(v).map_err(|e| D::Error::custom(format!("{key}: {e}"))))
        .transpose()
}

fn rest<'de, D: Deserializer<'de>, T: serde::de::DeserializeOwned>(
    map: Map<String, Value>,
) -> Result<T, D::Error> {
    serde_json::from_value(Value::Object(map)).map_err(D::Error::custom)
}

impl<'de> Deserialize<'de> for InteractionEntry {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut map = Map::deserialize(d)?;
        let pair = take::<D, _>(&mut map, "pair")?
            .ok_or_else(|| D::Error::custom("missing field `pair`"))?;
        Ok(InteractionEntry {
            pair,
            interaction: rest::<D, _>(map)?,
        })
    }
}

impl Serialize for InteractionEntry {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut v = serde_json::to_value(&self.interaction).map_err(serde::ser::Error::custom)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("pair".into(), json!(self.pair));
        }
        v.serialize(s)
    }
}

impl<'de> Deserialize<'de> for WallEntry {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut map = Map::deserialize(d)?;
        let material = take::<D, _>(&mut map, "material")?
            .ok_or_else(|| D::Error::custom("missing field `material`"))?;
        let velocity_m_s = take::<D, _>(&mut map, "velocity_m_s")?.unwrap_or([0.0; 3]);
        Ok(WallEntry {
            material,
            velocity_m_s,
            shape: rest::<D, _>(map)?,
        })
    }
}

impl Serialize for WallEntry {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut v = serde_json::to_value(&self.shape).map_err(serde::ser::Error::custom)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("material".into(), json!(self.material));
            o.insert("velocity_m_s".into(), json!(self.velocity_m_s));
        }
        v.serialize(s)
    }
}

/// The scene spec as written (`deny_unknown_fields`; `duration_s` and `materials` required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// `"scene"` or absent.
    pub experiment: Option<String>,
    pub seed: u64,
    pub duration_s: Option<f64>,
    pub gravity_m_s2: [f64; 3],
    pub time_step_fraction: Option<f64>,
    pub time_step_s: Option<f64>,
    pub skin_m: Option<f64>,
    pub max_speed_m_s: Option<f64>,
    /// Materials by name (ids are the names' sorted order).
    pub materials: Option<BTreeMap<String, Material>>,
    pub interactions: Vec<InteractionEntry>,
    pub particles: Vec<ParticleSpec>,
    pub generators: Vec<GeneratorSpec>,
    pub walls: Vec<WallEntry>,
    pub probes: Vec<ProbeSpec>,
    /// Engine threads (default: the caller's).
    pub threads: Option<usize>,
    pub max_initial_overlap: Option<f64>,
}

impl Default for SceneSpec {
    fn default() -> Self {
        SceneSpec {
            experiment: None,
            seed: 0,
            duration_s: None,
            gravity_m_s2: [0.0, 0.0, -9.81],
            time_step_fraction: None,
            time_step_s: None,
            skin_m: None,
            max_speed_m_s: None,
            materials: None,
            interactions: Vec::new(),
            particles: Vec::new(),
            generators: Vec::new(),
            walls: Vec::new(),
            probes: Vec::new(),
            threads: None,
            max_initial_overlap: None,
        }
    }
}

/// A checked scene, ready to build ([`SceneConfig::build`]).
#[derive(Debug, Clone)]
pub struct SceneConfig {
    pub seed: u64,
    pub duration_s: f64,
    pub max_initial_overlap: f64,
    pub time_step: TimeStepRule,
    pub gravity_m_s2: [f64; 3],
    pub skin_m: Option<f64>,
    pub max_speed_m_s: f64,
    pub threads: Option<usize>,
    /// Material names in id order, and the materials.
    pub names: Vec<String>,
    pub materials: Vec<Material>,
    pub interactions: Vec<InteractionEntry>,
    pub particles: Vec<ParticleSpec>,
    pub generators: Vec<GeneratorSpec>,
    pub walls: Vec<WallEntry>,
    pub probes: Vec<ProbeSpec>,
    pub input_hash: String,
}

fn finite(field: &str, v: Option<f64>) -> Result<Option<f64>, LabError> {
    match v {
        Some(x) if !x.is_finite() => Err(LabError::invalid(field, "must be a finite number")),
        other => Ok(other),
    }
}

/// A scene's world, built, with its probes.
pub struct Scene {
    pub world: World,
    probes: Vec<(ProbeSpec, u64)>,
    probe_names: Vec<String>,
}

impl SceneConfig {
    /// Read and check a scene spec without building it: types, ranges, material names, pairs
    /// given twice, probe indices. Errors name the dotted field.
    pub fn from_spec(spec: &Value) -> Result<SceneConfig, LabError> {
        let s = parse_over(spec, &SceneSpec::default(), &[])?.value;
        let duration_s = finite("duration_s", s.duration_s)?
            .ok_or_else(|| LabError::invalid("duration_s", "required"))?;
        if duration_s <= 0.0 {
            return Err(LabError::invalid(
                "duration_s",
                format!("must be > 0, got {duration_s}"),
            ));
        }
        let max_initial_overlap = finite("max_initial_overlap", s.max_initial_overlap)?
            .unwrap_or(DEFAULT_MAX_INITIAL_OVERLAP);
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
        let time_step = match (
            finite("time_step_fraction", s.time_step_fraction)?,
            finite("time_step_s", s.time_step_s)?,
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
        let skin_m = finite("skin_m", s.skin_m)?;
        let max_speed_m_s = finite("max_speed_m_s", s.max_speed_m_s)?
            .unwrap_or(WorldConfig::default().max_speed_m_s);
        let threads = s
            .threads
            .map(|t| check_count("threads", t, range::THREADS))
            .transpose()?;
        let mats = s
            .materials
            .ok_or_else(|| LabError::invalid("materials", "required"))?;
        let mut names = Vec::new();
        let mut materials = Vec::new();
        for (name, m) in mats {
            m.validate(&format!("materials.{name}"))
                .map_err(engine_err)?;
            names.push(name);
            materials.push(m);
        }
        let cfg = SceneConfig {
            seed: s.seed,
            duration_s,
            max_initial_overlap,
            time_step,
            gravity_m_s2: s.gravity_m_s2,
            skin_m,
            max_speed_m_s,
            threads,
            names,
            materials,
            interactions: s.interactions,
            particles: s.particles,
            generators: s.generators,
            walls: s.walls,
            probes: s.probes,
            input_hash: provenance::input_hash(spec),
        };
        cfg.check_names()?;
        Ok(cfg)
    }

    fn id_of(&self, name: &str, field: &str) -> Result<usize, LabError> {
        self.names.iter().position(|n| n == name).ok_or_else(|| {
            LabError::invalid(
                field,
                format!(
                    "unknown material {name:?}; defined: {}",
                    self.names.join(", ")
                ),
            )
        })
    }

    /// Material names, pairs given twice, probe indices and intervals.
    fn check_names(&self) -> Result<(), LabError> {
        let n = self.materials.len();
        let mut seen = vec![false; n * n];
        for (k, e) in self.interactions.iter().enumerate() {
            let field = format!("interactions[{k}]");
            let a = self.id_of(&e.pair[0], &format!("{field}.pair[0]"))?;
            let b = self.id_of(&e.pair[1], &format!("{field}.pair[1]"))?;
            e.interaction.validate(&field).map_err(engine_err)?;
            if seen[a * n + b] {
                return Err(LabError::invalid(
                    format!("{field}.pair"),
                    format!("pair ({}, {}) given twice", e.pair[0], e.pair[1]),
                ));
            }
            seen[a * n + b] = true;
            seen[b * n + a] = true;
        }
        for (k, p) in self.particles.iter().enumerate() {
            self.id_of(&p.material, &format!("particles[{k}].material"))?;
        }
        for (k, g) in self.generators.iter().enumerate() {
            self.id_of(&g.material, &format!("generators[{k}].material"))?;
        }
        for (k, w) in self.walls.iter().enumerate() {
            self.id_of(&w.material, &format!("walls[{k}].material"))?;
        }
        let particles = self
            .generators
            .iter()
            .fold(self.particles.len(), |n, g| n.saturating_add(g.count));
        for (k, p) in self.probes.iter().enumerate() {
            let field = format!("probes[{k}]");
            let limit = match p.kind {
                ProbeKind::Particle => particles,
                ProbeKind::Wall => self.walls.len(),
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
        }
        Ok(())
    }

    /// What a scene costs ([`super::budget`]), from the config without building anything
    /// (building is where a scene's memory goes): its explicit particles plus every generator's
    /// `count` (saturating), `duration_s`, and with a fixed `time_step_s` the steps.
    pub fn budget(&self) -> Budget {
        let mut parts: Vec<(String, u64)> = Vec::new();
        if !self.particles.is_empty() {
            parts.push(("particles".into(), self.particles.len() as u64));
        }
        for (k, g) in self.generators.iter().enumerate() {
            parts.push((format!("generators[{k}].count"), g.count as u64));
        }
        let particles = parts.iter().fold(0u64, |n, (_, k)| n.saturating_add(*k));
        let particles_field = parts
            .iter()
            .max_by_key(|(_, k)| *k)
            .map(|(f, _)| f.clone())
            .unwrap_or_else(|| "particles".into());
        let steps = match self.time_step {
            TimeStepRule::Fixed(dt) if dt.is_finite() && dt > 0.0 => {
                Some(saturating_count(self.duration_s / dt))
            }
            _ => None,
        };
        Budget {
            particles,
            particles_field,
            simulated_s: self.duration_s,
            simulated_field: "duration_s".into(),
            steps,
        }
    }

    /// Build the world (particles, generators, walls, probes) and check initial overlaps.
    pub fn build(&self, threads: usize) -> Result<Scene, LabError> {
        let config = WorldConfig {
            gravity_m_s2: v3(self.gravity_m_s2),
            time_step: self.time_step,
            skin_m: self.skin_m,
            max_speed_m_s: self.max_speed_m_s,
            threads: threads.max(1),
        };
        let mut table = InteractionTable::new(self.materials.len());
        for (k, e) in self.interactions.iter().enumerate() {
            let field = format!("interactions[{k}]");
            let a = self.id_of(&e.pair[0], &format!("{field}.pair[0]"))?;
            let b = self.id_of(&e.pair[1], &format!("{field}.pair[1]"))?;
            table.set(a, b, e.interaction.law(&field).map_err(engine_err)?);
        }
        let mut world = World::new(self.materials.clone(), table, config).map_err(engine_err)?;
        let names = &self.names;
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
        let mut spheres: Vec<(Vec3, f64)> = Vec::new();
        for (k, p) in self.particles.iter().enumerate() {
            let material = self.id_of(&p.material, &format!("particles[{k}].material"))?;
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
        let explicit = self.particles.len();
        for (k, g) in self.generators.iter().enumerate() {
            let field = format!("generators[{k}]");
            let material = self.id_of(&g.material, &format!("{field}.material"))?;
            let placed = generate::fill(
                &g.region,
                &g.radius,
                g.count,
                g.seed.unwrap_or(self.seed.wrapping_add(k as u64)),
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
        for (k, w) in self.walls.iter().enumerate() {
            let material = self.id_of(&w.material, &format!("walls[{k}].material"))?;
            world
                .add_wall(Wall {
                    shape: w.shape.clone(),
                    material,
                    velocity_m_s: v3(w.velocity_m_s),
                })
                .map_err(missing)?;
        }
        world.prepare().map_err(engine_err)?;
        let dt = world.time_step_s().unwrap_or(1.0);
        let mut probes = Vec::new();
        let mut probe_names = Vec::new();
        for (k, p) in self.probes.iter().enumerate() {
            let every = ((p.every_s / dt).round() as u64).max(1);
            probe_names.push(format!("probes[{k}]"));
            probes.push((p.clone(), every));
        }
        world
            .check_overlaps(self.max_initial_overlap, |id| {
                if id < explicit {
                    format!("particles[{id}]")
                } else {
                    format!("particle {id} (generated)")
                }
            })
            .map_err(engine_err)?;
        Ok(Scene {
            world,
            probes,
            probe_names,
        })
    }
}

/// Parse and build a scene spec (nothing runs).
pub fn build(spec: &Value, threads: usize) -> Result<Scene, LabError> {
    SceneConfig::from_spec(spec)?.build(threads)
}

pub fn validate(spec: &Value) -> Result<(), LabError> {
    build(spec, 1).map(|_| ())
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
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

/// Run a scene spec (parsed here, once).
pub fn run(spec: &Value, ctx: &RunContext) -> Result<Value, LabError> {
    run_config(&SceneConfig::from_spec(spec)?, ctx)
}

/// Build and run a checked scene and return its result JSON.
pub fn run_config(cfg: &SceneConfig, ctx: &RunContext) -> Result<Value, LabError> {
    let Scene {
        mut world,
        probes,
        probe_names,
    } = cfg.build(cfg.threads.unwrap_or(ctx.threads))?;
    let started = Instant::now();
    let mut series: Vec<ProbeSeries> = probes.iter().map(|_| ProbeSeries::default()).collect();
    for ((p, _), s) in probes.iter().zip(series.iter_mut()) {
        sample(&world, p, s);
    }
    let dt = world.time_step_s().unwrap_or(1.0);
    run_phase(
        &mut world,
        Span::Exactly {
            duration_s: cfg.duration_s,
            every_steps: 1,
        },
        ctx,
        Progress::Range(0.0, 1.0),
        |w| {
            let k = w.step_count();
            for ((p, every), s) in probes.iter().zip(series.iter_mut()) {
                if k % every == 0 {
                    sample(w, p, s);
                }
            }
            Control::Continue
        },
    )?;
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
        "seed": cfg.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
    }))
}

/// SVG of the probe traces: none yet.
pub fn plot_svg(_result: &Value) -> Option<String> {
    None
}
