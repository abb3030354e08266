//! Measuring a tensile test: the curve samples, the responses extracted from a curve (see
//! [`super`] for their definitions), clamp connectivity, and the result objects of one run and of
//! a replicate set.

use serde::Serialize;
use serde_json::{Value, json};

use crate::lab::kernel::replicates::{SeedRun, run_entry, seed_warnings, summarize_by};
use crate::plot::{Chart, Plot};
use crate::provenance;

use super::settle::SettleReport;
use super::spec::TensileConfig;

/// One curve sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub displacement_mm: f64,
    pub force_n: f64,
    /// Force on the lower jaw (N, positive in tension); equals `force_n` when quasi-static.
    pub lower_force_n: f64,
    pub broken_bonds: usize,
    pub connected: bool,
    pub kinetic_energy_j: f64,
    pub bond_energy_j: f64,
}

/// Responses extracted from a curve (see the module header for the definitions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveAnalysis {
    pub peak_force_n: f64,
    pub displacement_at_peak_mm: f64,
    pub tensile_distance_mm: Option<f64>,
    pub force_drop_distance_mm: Option<f64>,
    /// Least-squares slope of F(u) over the samples before the peak with F ≤ 50 % of it (N/mm).
    pub initial_stiffness_n_mm: f64,
    /// Median |F| over the second half of the samples recorded after fracture, divided by the peak
    /// force (the median ignores the short collision spikes of the retracting fragment).
    pub post_fracture_force_ratio: Option<f64>,
    pub kinetic_to_strain_energy_ratio: f64,
}

/// Extract the responses from a sampled curve.
pub fn analyze(curve: &[Sample]) -> CurveAnalysis {
    let (k_peak, peak) = curve
        .iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(k, m), (i, s)| {
            if s.force_n > m {
                (i, s.force_n)
            } else {
                (k, m)
            }
        });
    let at_peak = curve.get(k_peak);
    let break_at = curve.iter().position(|s| !s.connected);
    let drop = curve
        .iter()
        .skip(k_peak)
        .find(|s| s.force_n < 0.1 * peak)
        .map(|s| s.displacement_mm);
    let rising: Vec<(f64, f64)> = curve[..k_peak.min(curve.len())]
        .iter()
        .take_while(|s| s.force_n <= 0.5 * peak)
        .map(|s| (s.displacement_mm, s.force_n))
        .collect();
    let post = break_at
        .map(|k| &curve[k + (curve.len() - k) / 2..])
        .filter(|c| !c.is_empty());
    CurveAnalysis {
        peak_force_n: peak,
        displacement_at_peak_mm: at_peak.map_or(f64::NAN, |s| s.displacement_mm),
        tensile_distance_mm: break_at.map(|k| curve[k].displacement_mm),
        force_drop_distance_mm: drop,
        initial_stiffness_n_mm: slope(&rising),
        post_fracture_force_ratio: post
            .map(|c| median(c.iter().map(|s| s.force_n.abs()).collect()) / peak),
        kinetic_to_strain_energy_ratio: energy_check_sample(curve).map_or(f64::NAN, |s| {
            if s.bond_energy_j > 0.0 {
                s.kinetic_energy_j / s.bond_energy_j
            } else {
                f64::INFINITY
            }
        }),
    }
}

/// The sample at which the quasi-static energy check is made: the highest force among the samples
/// before the first bond breaks (breakage itself releases kinetic energy, whatever the speed).
fn energy_check_sample(curve: &[Sample]) -> Option<&Sample> {
    curve
        .iter()
        .take_while(|s| s.broken_bonds == 0)
        .max_by(|a, b| a.force_n.total_cmp(&b.force_n))
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Ordinary least-squares slope of y on x (NaN with fewer than two distinct x).
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    if sxx > 0.0 { sxy / sxx } else { f64::NAN }
}

/// Union–find over particle ids.
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    pub fn find(&mut self, mut a: usize) -> usize {
        while self.parent[a] as usize != a {
            let p = self.parent[a] as usize;
            self.parent[a] = self.parent[p];
            a = p;
        }
        a
    }

    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.parent[ra.max(rb)] = ra.min(rb) as u32;
        }
    }
}

/// Whether the `bonds` (pairs of particle ids < n) connect any particle of `lower` to any of `upper`.
pub fn clamps_connected(
    n: usize,
    bonds: impl Iterator<Item = (usize, usize)>,
    lower: &[usize],
    upper: &[usize],
) -> bool {
    let mut uf = UnionFind::new(n);
    for (a, b) in bonds {
        uf.union(a, b);
    }
    let mut roots: Vec<usize> = lower.iter().map(|&i| uf.find(i)).collect();
    roots.sort_unstable();
    roots.dedup();
    upper
        .iter()
        .any(|&j| roots.binary_search(&uf.find(j)).is_ok())
}

/// Everything one seed produced.
#[derive(Debug, Clone, Serialize)]
pub struct TensileRun {
    pub seed: u64,
    pub analysis: CurveAnalysis,
    pub curve: Vec<Sample>,
    pub particles: usize,
    pub bonds_formed: usize,
    pub clamped_particles: [usize; 2],
    pub gauge_length_mm: f64,
    pub section_factor: f64,
    pub time_step_s: f64,
    pub steps: u64,
    pub wall_time_s: f64,
    /// The settling hold after fracture (`post_fracture = "settle"` and a fracture), else `None`.
    pub settle: Option<SettleReport>,
    pub warnings: Vec<String>,
}

impl SeedRun for TensileRun {
    fn seed(&self) -> u64 {
        self.seed
    }
    fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// JSON of one run (the object `demcal run` prints for `replicates = 1`).
pub fn run_json(cfg: &TensileConfig, r: &TensileRun) -> Value {
    let a = &r.analysis;
    json!({
        "experiment": "tensile",
        "seed": r.seed,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "peak_force_n": a.peak_force_n,
        "tensile_distance_mm": a.tensile_distance_mm,
        "displacement_at_peak_mm": a.displacement_at_peak_mm,
        "force_drop_distance_mm": a.force_drop_distance_mm,
        "initial_stiffness_n_mm": a.initial_stiffness_n_mm,
        "post_fracture_force_ratio": a.post_fracture_force_ratio,
        "kinetic_to_strain_energy_ratio": a.kinetic_to_strain_energy_ratio,
        "quasi_static": a.kinetic_to_strain_energy_ratio <= cfg.quasi_static_limit,
        "post_fracture": {
            "mode": cfg.post_fracture,
            "settle": r.settle,
        },
        "warnings": r.warnings,
        "curve": {
            "displacement_mm": r.curve.iter().map(|s| s.displacement_mm).collect::<Vec<_>>(),
            "force_n": r.curve.iter().map(|s| s.force_n).collect::<Vec<_>>(),
            "lower_force_n": r.curve.iter().map(|s| s.lower_force_n).collect::<Vec<_>>(),
            "broken_bonds": r.curve.iter().map(|s| s.broken_bonds).collect::<Vec<_>>(),
            "kinetic_energy_j": r.curve.iter().map(|s| s.kinetic_energy_j).collect::<Vec<_>>(),
            "bond_energy_j": r.curve.iter().map(|s| s.bond_energy_j).collect::<Vec<_>>(),
            "t_s": r.curve.iter().map(|s| s.displacement_mm * 1e-3 / cfg.simulated_speed_m_s()).collect::<Vec<_>>(),
        },
        "model": {
            "h": cfg.scaling.h(),
            "particles": r.particles,
            "bonds_formed": r.bonds_formed,
            "clamped_particles": r.clamped_particles,
            "gauge_length_mm": r.gauge_length_mm,
            "section_factor": r.section_factor,
            "time_step_s": r.time_step_s,
            "steps": r.steps,
            "simulated_speed_mm_s": cfg.simulated_speed_m_s() * 1e3,
            "speed_mm_s": cfg.speed_mm_s,
            "direction": cfg.direction,
        },
        "wall_time_s": r.wall_time_s,
    })
}

/// The fields a replicate result states once, left out of its `runs` entries.
const SHARED_FIELDS: [&str; 4] = ["model", "input_hash", "engine_version", "experiment"];

/// JSON of a replicate set: the responses summarized over the seeds, the first seed's curve.
pub(super) fn replicates_json(cfg: &TensileConfig, runs: &[TensileRun], wall_time_s: f64) -> Value {
    let peak = summarize_by(runs, |r| Some(r.analysis.peak_force_n));
    let dist = summarize_by(runs, |r| r.analysis.tensile_distance_mm);
    let at_peak = summarize_by(runs, |r| Some(r.analysis.displacement_at_peak_mm));
    let stiff = summarize_by(runs, |r| Some(r.analysis.initial_stiffness_n_mm));
    let ratio = runs
        .iter()
        .map(|r| r.analysis.kinetic_to_strain_energy_ratio)
        .fold(0.0, f64::max);
    let mut first = run_json(cfg, &runs[0]);
    let curve = first
        .get_mut("curve")
        .map(Value::take)
        .unwrap_or(Value::Null);
    json!({
        "experiment": "tensile",
        "seed": cfg.plan.seed,
        "replicates": cfg.plan.replicates,
        "input_hash": cfg.input_hash,
        "engine_version": provenance::ENGINE_VERSION,
        "peak_force_n": peak.mean,
        "tensile_distance_mm": if dist.n > 0 { json!(dist.mean) } else { Value::Null },
        "displacement_at_peak_mm": at_peak.mean,
        "initial_stiffness_n_mm": stiff.mean,
        "kinetic_to_strain_energy_ratio": ratio,
        "quasi_static": ratio <= cfg.quasi_static_limit,
        "summary": {
            "peak_force_n": peak,
            "tensile_distance_mm": dist,
            "displacement_at_peak_mm": at_peak,
            "initial_stiffness_n_mm": stiff,
        },
        "warnings": seed_warnings(runs),
        "curve": curve,
        "model": first.get("model").cloned().unwrap_or(Value::Null),
        "runs": runs.iter().map(|r| run_entry(run_json(cfg, r), &SHARED_FIELDS)).collect::<Vec<_>>(),
        "wall_time_s": wall_time_s,
    })
}

/// Force–displacement curve (first replicate) with the peak and fracture marked.
pub fn plot_svg(result: &Value) -> Option<String> {
    let curve = result.get("curve")?;
    let xs = curve.get("displacement_mm")?.as_array()?;
    let fs = curve.get("force_n")?.as_array()?;
    let pts: Vec<(f64, f64)> = xs
        .iter()
        .zip(fs)
        .filter_map(|(x, f)| Some((x.as_f64()?, f.as_f64()?)))
        .collect();
    let mut chart = Chart::new("Film tensile test")
        .x_label("jaw displacement (mm)")
        .y_label("force (N)")
        .line("simulated", &pts);
    if let Some(p) = result.get("peak_force_n").and_then(Value::as_f64) {
        chart = chart.hline(&format!("peak {p:.3} N"), p);
    }
    if let Some(d) = result.get("tensile_distance_mm").and_then(Value::as_f64) {
        chart = chart.vline(&format!("fracture {d:.2} mm"), d);
    }
    Some(chart.to_svg())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(u: f64, f: f64, connected: bool) -> Sample {
        Sample {
            displacement_mm: u,
            force_n: f,
            lower_force_n: f,
            broken_bonds: 0,
            connected,
            kinetic_energy_j: 1e-6,
            bond_energy_j: 1e-3,
        }
    }

    #[test]
    fn analysis_of_a_triangle_curve() {
        let mut c: Vec<Sample> = (0..=100)
            .map(|k| s(k as f64 * 0.1, k as f64 * 0.02, true))
            .collect();
        c.push(s(10.1, 1.0, true));
        c.push(s(10.2, 0.5, true));
        c.push(s(10.3, 0.05, false));
        c.push(s(10.4, 0.0, false));
        let a = analyze(&c);
        assert!((a.peak_force_n - 2.0).abs() < 1e-12);
        assert!((a.displacement_at_peak_mm - 10.0).abs() < 1e-12);
        assert_eq!(a.tensile_distance_mm, Some(10.3));
        assert_eq!(a.force_drop_distance_mm, Some(10.3));
        assert!((a.initial_stiffness_n_mm - 0.2).abs() < 1e-9);
        assert!((a.post_fracture_force_ratio.unwrap() - 0.0).abs() < 1e-12);
        assert!((a.kinetic_to_strain_energy_ratio - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn union_find_connectivity() {
        let chain = [(0, 1), (1, 2), (2, 3)];
        assert!(clamps_connected(5, chain.iter().copied(), &[0], &[3]));
        assert!(!clamps_connected(5, chain.iter().copied(), &[0], &[4]));
        let cut = [(0, 1), (2, 3)];
        assert!(!clamps_connected(4, cut.iter().copied(), &[0, 1], &[3]));
    }
}
