//! A closed-form stand-in for the lab experiments, for tests of the gap statistics only: same
//! parameter and mechanism names as the real experiments, seed-dependent "simulation noise", and
//! curves with the shape of a brittle (or, with plasticity, yielding) strip.
#![allow(dead_code)]

pub mod lab;

use demcal::gap::measurements::numeric_covariate;
use demcal::gap::{GapError, SimCase, SimOutput, Simulator};

pub struct Toy;

pub fn gauss(seed: u64, salt: u64) -> f64 {
    // SplitMix64 → two uniforms → Box–Muller.
    let mut x = seed.wrapping_mul(0x9E3779B97F4A7C15) ^ salt.wrapping_mul(0xBF58476D1CE4E5B9);
    let mut next = || {
        x = x.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = x;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (u1, u2) = (next().max(1e-300), next());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Simulator for Toy {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let p = |k: &str, d: f64| case.parameters.get(k).copied().unwrap_or(d);
        let th = |k: &str| case.mechanisms.get(k).copied().unwrap_or(0.0);
        let c = |k: &str| case.conditions.get(k).and_then(numeric_covariate);
        let mut out = SimOutput::default();
        match case.experiment {
            "tensile" => {
                let speed = c("speed_mm_s").unwrap_or(5.0);
                let md = case.conditions.get("direction").and_then(|v| v.as_str()) == Some("md");
                let k = p("stiffness", 0.1);
                let sigma = p("bond_strength", 2.0)
                    * (1.0 + th("bond_viscosity") * speed)
                    * (1.0 + if md { th("film_anisotropy") } else { 0.0 })
                    * (1.0 + 0.01 * gauss(seed, 1));
                let u_b = sigma / k;
                let u_end = u_b + 50.0 * th("bond_plasticity");
                let curve: Vec<[f64; 2]> = (0..=80)
                    .map(|j| {
                        let u = 1.2 * u_end * j as f64 / 80.0;
                        let f = if u <= u_b {
                            k * u
                        } else if u <= u_end {
                            sigma
                        } else {
                            0.0
                        };
                        [u, f]
                    })
                    .collect();
                out.responses.insert("peak_force_n".into(), sigma);
                out.responses.insert("tensile_distance_mm".into(), u_end);
                out.curve = Some(curve);
            }
            "repose" | "mixture_repose" => {
                let gamma = p("surface_energy", 1.0);
                let film = c("film_pieces").unwrap_or(0.0);
                let mut angle =
                    25.0 + 10.0 * gamma + 40.0 * p("rolling_friction", 0.1) + 0.3 * gauss(seed, 2);
                if case.experiment == "mixture_repose" {
                    angle +=
                        0.05 * film + 0.2 * th("soil_film_adhesion") * film * (1.0 - film / 200.0);
                }
                out.responses.insert("angle_deg".into(), angle);
            }
            other => {
                return Err(GapError::invalid(
                    "experiment",
                    format!("toy has no {other}"),
                ));
            }
        }
        Ok(out)
    }
}

/// The toy baseline model (TOML) plus extra lines.
pub fn toy_model(extra: &str) -> demcal::gap::Model {
    let text = format!(
        r#"
name = "toy baseline"
seeds = 3
[parameters.bond_strength]
value = 2.0
lower = 0.5
upper = 5.0
step = 0.05
experiments = ["tensile"]
[parameters.stiffness]
value = 0.1
lower = 0.02
upper = 0.5
step = 0.002
experiments = ["tensile"]
[parameters.surface_energy]
value = 1.0
lower = 0.0
upper = 4.0
step = 0.05
experiments = ["repose", "mixture_repose"]
[parameters.rolling_friction]
value = 0.1
lower = 0.0
upper = 0.5
calibrated = false
experiments = ["repose", "mixture_repose"]
[noise]
curve = "2%"
[mechanisms.bond_viscosity]
step = 0.002
[mechanisms.bond_plasticity]
step = 0.02
[mechanisms.film_anisotropy]
step = 0.05
[mechanisms.soil_film_adhesion]
step = 0.1
[mechanisms.moisture_cohesion]
step = 1.0
{extra}
"#
    );
    demcal::gap::Model::parse(&text).expect("toy model parses")
}

/// Four tensile conditions for the toy simulator: two speeds × two directions, 40-point curves.
pub const TENSILE_PLAN: &str = r#"
[[measurements]]
experiment = "tensile"
conditions = { speed_mm_s = 5, direction = "md" }
responses = ["peak_force_n", "tensile_distance_mm"]
curve_points = 40
[[measurements]]
experiment = "tensile"
conditions = { speed_mm_s = 5, direction = "td" }
responses = ["peak_force_n", "tensile_distance_mm"]
curve_points = 40
[[measurements]]
experiment = "tensile"
conditions = { speed_mm_s = 50, direction = "md" }
responses = ["peak_force_n", "tensile_distance_mm"]
curve_points = 40
[[measurements]]
experiment = "tensile"
conditions = { speed_mm_s = 50, direction = "td" }
responses = ["peak_force_n", "tensile_distance_mm"]
curve_points = 40
"#;

/// Measurement noise of the toy tensile data.
pub const TENSILE_NOISE: &str = "peak_force_n=2%,tensile_distance_mm=2%,curve=2%";
