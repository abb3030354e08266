//! The simulator abstraction the analysis runs on: (measured condition, parameter values,
//! mechanism values, seed) → responses and an optional curve. [`LabSimulator`] runs the real
//! virtual experiments through [`crate::lab::run_experiment`]; tests of the statistics use cheap
//! closed-form implementations of the same trait.
//!
//! Invariant every implementation keeps: the same case and seed give the same numbers, and an
//! empty mechanism map is the baseline exactly.

use std::collections::BTreeMap;

use serde_json::{Map, Value};

use super::mechanism::{Mapping, MechanismValues, Registry};
use super::model::ParamDef;
use super::sim_cache::SimCache;
use super::synth::Plan;
use super::{GapError, Model, spec_path};
use crate::lab::RunContext;

/// One condition to simulate.
pub struct SimCase<'a> {
    pub id: &'a str,
    pub experiment: &'a str,
    pub conditions: &'a Map<String, Value>,
    /// Resolved calibrated-parameter values (after covariate shifts).
    pub parameters: &'a BTreeMap<String, f64>,
    /// Spec-mapped mechanisms switched on (nonzero θ only).
    pub mechanisms: &'a MechanismValues,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimOutput {
    pub responses: BTreeMap<String, f64>,
    /// `(x, y)` points, x increasing (jaw displacement mm, force N for tensile).
    pub curve: Option<Vec<[f64; 2]>>,
    /// Seeds poured before this output's that formed no heap and were replaced
    /// ([`replacement_seed`]); empty for a first-time success.
    pub no_heap_seeds: Vec<u64>,
}

/// Offset between a seed and its replacements: the `k`-th replacement of `seed` is
/// `seed + k · 2³²`, far from every seed an analysis numbers `seed0, seed0 + 1, …`, so a
/// replacement never repeats another case's pour.
pub const NO_HEAP_SEED_STRIDE: u64 = 1 << 32;

/// The `k`-th replacement of `seed` (`None` past `u64::MAX`).
pub fn replacement_seed(seed: u64, k: u64) -> Option<u64> {
    k.checked_mul(NO_HEAP_SEED_STRIDE)
        .and_then(|d| seed.checked_add(d))
}

pub trait Simulator: Sync {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError>;
}

/// Runs the lab experiments: the model's template for the experiment, with the non-covariate
/// conditions, the parameter values and the mechanism values written to their spec paths.
pub struct LabSimulator {
    templates: BTreeMap<String, Value>,
    covariates: Vec<String>,
    parameters: BTreeMap<String, ParamDef>,
    mechanism_paths: BTreeMap<String, Vec<String>>,
    cache: Option<SimCache>,
    no_heap_retries: usize,
}

impl LabSimulator {
    /// The simulator a plan runs on before anything is measured (`demcal synth`): the mechanism
    /// registry built for the plan's measurement skeleton.
    pub fn for_plan(model: &Model, plan: &Plan) -> Result<LabSimulator, GapError> {
        let registry = Registry::for_model(model, &plan.skeleton())?;
        Ok(LabSimulator::new(model, &registry))
    }

    pub fn new(model: &Model, registry: &Registry) -> LabSimulator {
        LabSimulator {
            templates: model.templates.clone(),
            covariates: model.covariates.clone(),
            parameters: model.parameters.clone(),
            mechanism_paths: registry
                .mechanisms
                .iter()
                .filter_map(|m| match &m.mapping {
                    Mapping::Spec { paths } => Some((m.name.clone(), paths.clone())),
                    Mapping::ParameterShift { .. } => None,
                })
                .collect(),
            cache: None,
            no_heap_retries: model.analysis.no_heap_retries,
        }
    }

    /// Reads finished cases from, and stores new ones in, `cache` ([`SimCache`]).
    pub fn with_cache(mut self, cache: SimCache) -> LabSimulator {
        self.cache = Some(cache);
        self
    }

    /// The full spec of one case (what `demcal run` would be given).
    pub fn spec(&self, case: &SimCase, seed: u64) -> Result<Value, GapError> {
        let mut spec = self
            .templates
            .get(case.experiment)
            .cloned()
            .ok_or_else(|| {
                GapError::invalid(
                    format!("templates.{}", case.experiment),
                    "missing: the model has no template for this experiment",
                )
            })?;
        if !spec.is_object() {
            return Err(GapError::invalid(
                format!("templates.{}", case.experiment),
                "must be a table/object",
            ));
        }
        spec["experiment"] = Value::String(case.experiment.to_string());
        for (k, v) in case.conditions {
            if self.covariates.contains(k) {
                continue;
            }
            spec_path::set(
                &mut spec,
                k,
                v.clone(),
                &format!("measurements.{}.conditions.{k}", case.id),
            )?;
        }
        for (name, v) in case.parameters {
            let paths = self
                .parameters
                .get(name)
                .map(|p| p.paths_for(case.experiment));
            for path in paths.into_iter().flatten() {
                spec_path::set(
                    &mut spec,
                    path,
                    Value::from(*v),
                    &format!("parameters.{name}.paths"),
                )?;
            }
        }
        for (name, v) in case.mechanisms {
            for path in self.mechanism_paths.get(name).into_iter().flatten() {
                spec_path::set(
                    &mut spec,
                    path,
                    Value::from(*v),
                    &format!("mechanisms.{name}.paths"),
                )?;
            }
        }
        spec["seed"] = Value::from(seed);
        if let Some(o) = spec.as_object_mut() {
            o.remove("replicates");
        }
        Ok(spec)
    }
}

impl LabSimulator {
    /// One run of a full spec (from the cache when it holds the spec).
    fn run_once(&self, spec: &Value) -> Result<Value, crate::lab::LabError> {
        if let Some(hit) = self.cache.as_ref().and_then(|c| c.get(spec)) {
            return Ok(hit);
        }
        let result = crate::lab::run_experiment(spec, &RunContext::serial())?;
        if let Some(c) = &self.cache {
            c.put(spec, &result);
        }
        Ok(result)
    }
}

impl Simulator for LabSimulator {
    /// A pour that forms no heap is repeated on [`replacement_seed`]s, at most
    /// `analysis.no_heap_retries` times; the output lists the seeds it replaced.
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let mut spec = self.spec(case, seed)?;
        let mut no_heap_seeds = Vec::new();
        let mut tried = seed;
        let mut k = 0;
        loop {
            match self.run_once(&spec) {
                Ok(result) => {
                    let mut out = output_from_result(&result);
                    out.no_heap_seeds = no_heap_seeds;
                    return Ok(out);
                }
                Err(crate::lab::LabError::NoHeap { .. }) if k < self.no_heap_retries => {
                    no_heap_seeds.push(tried);
                    k += 1;
                    tried = replacement_seed(seed, k as u64).ok_or_else(|| {
                        GapError::invalid(
                            "seed0",
                            format!("{seed} leaves no room for a no-heap replacement seed"),
                        )
                    })?;
                    spec["seed"] = Value::from(tried);
                }
                Err(crate::lab::LabError::Invalid { field, message }) => {
                    return Err(GapError::Invalid {
                        field: format!(
                            "templates.{} (after overrides of {}): {field}",
                            case.experiment, case.id
                        ),
                        message,
                    });
                }
                Err(other) => {
                    return Err(GapError::Simulation {
                        measurement: case.id.to_string(),
                        seed: tried,
                        source: other,
                    });
                }
            }
        }
    }
}

/// Responses (top-level numbers but the seed and the wall clock, or `{mean: …}` summaries) and
/// the curve of a lab result.
pub fn output_from_result(result: &Value) -> SimOutput {
    let mut out = SimOutput::default();
    if let Some(obj) = result.as_object() {
        for (k, v) in obj {
            let num = v.as_f64().or_else(|| v.get("mean").and_then(Value::as_f64));
            // The wall clock is not a function of the spec, so never a response.
            if let Some(x) = num
                && k != "seed"
                && k != "wall_time_s"
            {
                out.responses.insert(k.clone(), x);
            }
        }
    }
    out.curve = result.get("curve").and_then(parse_curve);
    out
}

/// Accepts `[[x, y], …]`, `[{x_name: x, y_name: y}, …]` (first two numeric fields) or
/// `{x_name: [..], y_name: [..]}` (first two numeric arrays, x first as listed).
fn parse_curve(v: &Value) -> Option<Vec<[f64; 2]>> {
    let pts: Vec<[f64; 2]> = match v {
        Value::Array(items) => items
            .iter()
            .filter_map(|p| match p {
                Value::Array(a) if a.len() >= 2 => Some([a[0].as_f64()?, a[1].as_f64()?]),
                Value::Object(o) => {
                    let nums: Vec<f64> = o.values().filter_map(Value::as_f64).collect();
                    let x = o
                        .get("displacement_mm")
                        .and_then(Value::as_f64)
                        .or(nums.first().copied())?;
                    let y = o
                        .get("force_n")
                        .and_then(Value::as_f64)
                        .or(nums.get(1).copied())?;
                    Some([x, y])
                }
                _ => None,
            })
            .collect(),
        Value::Object(o) => {
            let xs = o.get("displacement_mm").and_then(Value::as_array)?;
            let ys = o.get("force_n").and_then(Value::as_array)?;
            xs.iter()
                .zip(ys)
                .filter_map(|(x, y)| Some([x.as_f64()?, y.as_f64()?]))
                .collect()
        }
        _ => return None,
    };
    (pts.len() >= 2).then_some(pts)
}

/// Linear interpolation of a curve at x (clamped to its end values outside its range).
pub fn interpolate(curve: &[[f64; 2]], x: f64) -> f64 {
    if curve.is_empty() {
        return f64::NAN;
    }
    if x <= curve[0][0] {
        return curve[0][1];
    }
    let last = curve[curve.len() - 1];
    if x >= last[0] {
        return last[1];
    }
    let i = curve.partition_point(|p| p[0] <= x).max(1);
    let (a, b) = (curve[i - 1], curve[i]);
    if b[0] == a[0] {
        return b[1];
    }
    a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])
}

/// Mean of the piecewise-linear interpolant of `curve` over `[a, b]` (exact integral, ends
/// extended flat). Bin means are continuous in where a fracture drop falls, point values are not.
pub fn bin_mean(curve: &[[f64; 2]], a: f64, b: f64) -> f64 {
    if curve.is_empty() || b <= a {
        return interpolate(curve, a);
    }
    let mut xs: Vec<f64> = vec![a];
    xs.extend(curve.iter().map(|p| p[0]).filter(|&x| x > a && x < b));
    xs.push(b);
    let area: f64 = xs
        .windows(2)
        .map(|w| 0.5 * (w[1] - w[0]) * (interpolate(curve, w[0]) + interpolate(curve, w[1])))
        .sum();
    area / (b - a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gap::measurements::Measurement;
    use crate::gap::params::Layout;
    use serde_json::json;

    /// The Korla model's surface energy lands where each template keeps it
    /// (`experiment_paths`), and nowhere else.
    #[test]
    fn korla_model_writes_gamma_into_each_template() {
        let model = Model::parse(include_str!("../../configs/gap_korla.toml")).unwrap();
        let sim = LabSimulator::new(&model, &Registry::for_model(&model, &[]).unwrap());
        let conditions = Map::new();
        let parameters = [("surface_energy".to_string(), 0.4)].into_iter().collect();
        let mechanisms = MechanismValues::new();
        let spec = |experiment| {
            let case = SimCase {
                id: "m",
                experiment,
                conditions: &conditions,
                parameters: &parameters,
                mechanisms: &mechanisms,
            };
            sim.spec(&case, 1).unwrap()
        };
        let mixture = spec("mixture_repose");
        assert_eq!(
            mixture.pointer("/layers/0/soil/surface_energy_j_m2"),
            Some(&Value::from(0.4))
        );
        assert!(mixture.get("soil").is_none(), "{mixture}");
        let repose = spec("repose");
        assert_eq!(
            repose.pointer("/soil/surface_energy_j_m2"),
            Some(&Value::from(0.4))
        );
        assert!(repose.get("layers").is_none(), "{repose}");
    }

    #[test]
    fn lab_spec_carries_conditions_parameters_and_mechanisms() {
        let model = Model::parse(
            r#"
name = "t"
[templates.tensile]
experiment = "tensile"
replicates = 3
bond = { normal_stiffness_n_m3 = 7.49e7 }
[parameters.sn]
path = "bond.normal_stiffness_n_m3"
value = 8.0e7
lower = 1.0e7
upper = 2.0e8
"#,
        )
        .unwrap();
        let m: Measurement = serde_json::from_value(json!({
            "id": "a", "experiment": "tensile",
            "conditions": {"speed_mm_s": 50, "moisture": 0.1},
            "responses": {"peak_force_n": [1.0]}
        }))
        .unwrap();
        let reg = Registry::for_model(&model, std::slice::from_ref(&m)).unwrap();
        let layout = Layout::new(&model, std::slice::from_ref(&m));
        let sim = LabSimulator::new(&model, &reg);
        let base = layout.baseline(&model);
        let (params, mechs) = layout.resolve(&model, &reg, &base, &m);
        let case = SimCase {
            id: "a",
            experiment: "tensile",
            conditions: &m.conditions,
            parameters: &params,
            mechanisms: &mechs,
        };
        let s0 = sim.spec(&case, 5).unwrap();
        assert_eq!(s0["speed_mm_s"], json!(50));
        assert!(
            s0.get("moisture").is_none(),
            "covariates stay out of the spec"
        );
        assert!(s0.get("replicates").is_none());
        assert_eq!(s0["seed"], json!(5));
        assert_eq!(s0["bond"]["normal_stiffness_n_m3"], json!(8.0e7));
        assert!(
            s0["bond"].get("plasticity").is_none(),
            "θ = 0 leaves the spec untouched"
        );
        let on = base.with_mechanism("bond_plasticity", 0.3);
        let (params, mechs) = layout.resolve(&model, &reg, &on, &m);
        let case = SimCase {
            id: "a",
            experiment: "tensile",
            conditions: &m.conditions,
            parameters: &params,
            mechanisms: &mechs,
        };
        assert_eq!(
            sim.spec(&case, 5).unwrap()["bond"]["plasticity"],
            json!(0.3)
        );

        // A cached case is read back, not run.
        let dir = tempfile::tempdir().unwrap();
        let cache = SimCache::open(dir.path()).unwrap();
        let on_spec = sim.spec(&case, 5).unwrap();
        cache.put(&on_spec, &json!({"peak_force_n": 1.25, "seed": 5}));
        let cached = LabSimulator::new(&model, &reg).with_cache(cache);
        let out = cached.simulate(&case, 5).unwrap();
        assert_eq!(out.responses.get("peak_force_n"), Some(&1.25));
    }

    #[test]
    fn bin_mean_is_the_exact_average() {
        let c = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]];
        assert!((bin_mean(&c, 0.0, 2.0) - 0.5).abs() < 1e-12);
        assert!((bin_mean(&c, 0.5, 1.0) - 0.75).abs() < 1e-12);
        assert!((interpolate(&c, 1.5) - 0.5).abs() < 1e-12);
    }
}
