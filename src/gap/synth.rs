//! Synthetic measurements for planning and testing: simulate a plan of conditions with any model
//! (mechanisms switched on through `mechanism_values`), one independent simulation seed per
//! replicate, plus Gaussian measurement noise of a given sd. The answer to "would this set of
//! tests detect that effect?" is then `demcal gap` on the result.
//!
//! Replicate seeds are drawn from the synth seed and never coincide with the analysis seeds
//! (`seed0 …`), so the analysis cannot fit the synthetic seed noise.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::measurements::{MeasuredCurve, Measurement, MeasurementsFile, ResponseData};
use super::mechanism::Registry;
use super::model::NoiseSpec;
use super::params::Layout;
use super::simulator::{SimCase, Simulator, interpolate};
use super::{GapError, Model};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub measurements: Vec<PlanItem>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanItem {
    #[serde(default)]
    pub id: String,
    pub experiment: String,
    #[serde(default)]
    pub conditions: Map<String, Value>,
    #[serde(default = "three")]
    pub replicates: usize,
    #[serde(default)]
    pub responses: Vec<String>,
    /// Record the force–displacement curve of the first replicate with this many points (0 = no).
    #[serde(default)]
    pub curve_points: usize,
}

/// Most replicates one planned measurement may ask for. Planning a held-out check on few
/// conditions can need hundreds (the mixture study in `tests/gap_lab.rs` uses 256 per film
/// content); a thousand bounds a typo's cost.
pub const MAX_REPLICATES: usize = 1000;

fn three() -> usize {
    3
}

impl Plan {
    /// The planned measurements without responses (ids default to `m0, m1, …`): what a mechanism
    /// registry or a simulator needs before anything is measured.
    pub fn skeleton(&self) -> Vec<Measurement> {
        self.measurements
            .iter()
            .enumerate()
            .map(|(i, it)| Measurement {
                id: if it.id.is_empty() {
                    format!("m{i}")
                } else {
                    it.id.clone()
                },
                experiment: it.experiment.clone(),
                conditions: it.conditions.clone(),
                responses: BTreeMap::new(),
                curve: None,
            })
            .collect()
    }

    pub fn parse(text: &str) -> Result<Plan, GapError> {
        let plan: Plan = if text.trim_start().starts_with('{') {
            serde_json::from_str(text)
                .map_err(|e| GapError::invalid("plan", format!("not valid JSON: {e}")))?
        } else {
            toml::from_str(text)
                .map_err(|e| GapError::invalid("plan", format!("not valid TOML: {e}")))?
        };
        if plan.measurements.is_empty() {
            return Err(GapError::invalid(
                "plan.measurements",
                "at least one item is required",
            ));
        }
        for (i, m) in plan.measurements.iter().enumerate() {
            let f = format!("plan.measurements[{i}]");
            if !super::measurements::EXPERIMENTS.contains(&m.experiment.as_str()) {
                return Err(GapError::invalid(
                    format!("{f}.experiment"),
                    format!("{:?} is not a known experiment", m.experiment),
                ));
            }
            if !(1..=MAX_REPLICATES).contains(&m.replicates) {
                return Err(GapError::invalid(
                    format!("{f}.replicates"),
                    format!("{} is not in 1..={MAX_REPLICATES}", m.replicates),
                ));
            }
            if m.responses.is_empty() && m.curve_points == 0 {
                return Err(GapError::invalid(
                    format!("{f}.responses"),
                    "name at least one response or set curve_points",
                ));
            }
            if m.curve_points == 1 || m.curve_points > 2000 {
                return Err(GapError::invalid(
                    format!("{f}.curve_points"),
                    "must be 0 or in 2..=2000",
                ));
            }
        }
        Ok(plan)
    }
}

/// Parse `angle_deg=0.5,peak_force_n=2%,curve=3%`.
pub fn parse_noise(text: &str) -> Result<BTreeMap<String, NoiseSpec>, GapError> {
    let mut out = BTreeMap::new();
    for part in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (k, v) = part.split_once('=').ok_or_else(|| {
            GapError::invalid("noise", format!("{part:?}: expected NAME=SD or NAME=PCT%"))
        })?;
        out.insert(
            k.trim().to_string(),
            NoiseSpec::parse_text(v, &format!("noise.{}", k.trim()))?,
        );
    }
    Ok(out)
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.r#gen::<f64>().max(1e-300);
    let u2: f64 = rng.r#gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

pub fn synthesize(
    model: &Model,
    plan: &Plan,
    noise: &BTreeMap<String, NoiseSpec>,
    seed: u64,
    sim: &dyn Simulator,
) -> Result<MeasurementsFile, GapError> {
    let items = plan.skeleton();
    for it in &plan.measurements {
        for r in &it.responses {
            if !noise.contains_key(r) {
                return Err(GapError::invalid(
                    format!("noise.{r}"),
                    "required for every planned response (sd or percentage)",
                ));
            }
        }
        if it.curve_points > 0 && !noise.contains_key("curve") {
            return Err(GapError::invalid(
                "noise.curve",
                "required when a curve is planned",
            ));
        }
    }
    let registry = Registry::for_model(model, &items)?;
    let layout = Layout::new(model, &items);
    let point = layout.baseline(model);
    let jobs: Vec<(usize, usize)> = plan
        .measurements
        .iter()
        .enumerate()
        .flat_map(|(i, it)| (0..it.replicates).map(move |k| (i, k)))
        .collect();
    let outs: Vec<_> = jobs
        .par_iter()
        .map(|&(i, k)| {
            let m = &items[i];
            let (params, mechs) = layout.resolve(model, &registry, &point, m);
            let case = SimCase {
                id: &m.id,
                experiment: &m.experiment,
                conditions: &m.conditions,
                parameters: &params,
                mechanisms: &mechs,
            };
            let s = 1_000_000 + seed.wrapping_mul(7919).wrapping_add((i * 101 + k) as u64);
            sim.simulate(&case, s)
        })
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = items;
    for ((i, k), o) in jobs.iter().zip(&outs) {
        let it = &plan.measurements[*i];
        for r in &it.responses {
            let v = *o
                .responses
                .get(r)
                .ok_or_else(|| GapError::MissingResponse {
                    measurement: out[*i].id.clone(),
                    response: r.clone(),
                })?;
            let y = v + noise[r].sd_at(v) * normal(&mut rng);
            match out[*i]
                .responses
                .entry(r.clone())
                .or_insert_with(|| ResponseData::Replicates(Vec::new()))
            {
                ResponseData::Replicates(vals) => vals.push(y),
                ResponseData::Summary { .. } => {}
            }
        }
        if *k == 0 && it.curve_points > 0 {
            let c = o.curve.as_ref().ok_or_else(|| GapError::MissingResponse {
                measurement: out[*i].id.clone(),
                response: "curve".into(),
            })?;
            let peak = c.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
            let sd = noise["curve"].sd_at(peak);
            let (x0, x1) = (c[0][0], c[c.len() - 1][0]);
            let n = it.curve_points;
            let points = (0..n)
                .map(|j| {
                    let x = x0 + (x1 - x0) * j as f64 / (n - 1) as f64;
                    [x, interpolate(c, x) + sd * normal(&mut rng)]
                })
                .collect();
            out[*i].curve = Some(MeasuredCurve {
                x: "displacement_mm".into(),
                y: "force_n".into(),
                points,
            });
        }
    }
    let mut file = MeasurementsFile {
        name: Some(format!("synthetic from {} (seed {seed})", model.name)),
        measurements: out,
    };
    file.validate()?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan_with(replicates: usize) -> Result<Plan, GapError> {
        Plan::parse(&format!(
            r#"{{"measurements": [{{"experiment": "repose", "replicates": {replicates}, "responses": ["angle_deg"]}}]}}"#
        ))
    }

    #[test]
    fn replicates_are_bounded_naming_the_field_and_range() {
        assert_eq!(
            plan_with(MAX_REPLICATES)
                .expect("at the limit")
                .measurements[0]
                .replicates,
            1000
        );
        for bad in [0, MAX_REPLICATES + 1] {
            let e = plan_with(bad).expect_err("outside the range").to_string();
            assert!(e.contains("plan.measurements[0].replicates"), "{e}");
            assert!(e.contains("1..=1000"), "{e}");
        }
    }
}
