//! The analysis problem: measurements turned into residual entries (one per scalar response and
//! per sampled curve point), their noise scales, and a cached, parallel predictor that simulates
//! any parameter point on any subset of measurements with the model's seeds.
//!
//! Invariants: the weights (`sd` of every entry: measurement noise of the mean plus simulation
//! noise of the seed mean) are fixed once from the baseline prediction, so sums of squares of
//! different parameter points are comparable (nested tests); the same seeds are used for every
//! point (common random numbers), so finite differences are not swamped by seed noise.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use rayon::prelude::*;

use super::measurements::{Measurement, MeasurementsFile};
use super::mechanism::Registry;
use super::observer::Observer;
use super::params::{Layout, Point};
use super::simulator::{SimCase, SimOutput, Simulator, bin_mean, interpolate};
use super::{GapError, Model};

#[derive(Debug, Clone, PartialEq)]
pub enum EntryKind {
    Response(String),
    /// Mean of the curve over the bin `[lo, hi]` centred on `x`.
    CurvePoint {
        x: f64,
        lo: f64,
        hi: f64,
    },
}

/// One scalar residual of the analysis.
#[derive(Debug, Clone)]
pub struct Entry {
    pub measurement: usize,
    pub kind: EntryKind,
    /// Measured mean (or the measured curve interpolated at x).
    pub y: f64,
    pub n: usize,
    /// Measurement sd of one replicate (the unit residuals are expressed in).
    pub scale: f64,
    /// Variance of a curve bin's mean from where the measured samples fall on the curve's
    /// jumps ([`sampling_variance`]); 0 for scalar responses.
    pub sampling_var: f64,
}

impl Entry {
    pub fn label(&self) -> String {
        match &self.kind {
            EntryKind::Response(r) => r.clone(),
            EntryKind::CurvePoint { x, .. } => format!("curve@{x:.4}"),
        }
    }
    pub fn response_name<'a>(&'a self, data: &'a MeasurementsFile) -> &'a str {
        match &self.kind {
            EntryKind::Response(r) => r,
            EntryKind::CurvePoint { .. } => data.measurements[self.measurement]
                .curve
                .as_ref()
                .map_or("curve", |c| c.y.as_str()),
        }
    }
}

fn seed_run(first: u64, n: usize) -> Vec<u64> {
    (0..n as u64).map(|k| first + k).collect()
}

/// Level of the seed-effect test below which seed noise counts as shared between conditions.
const SHARED_SEED_LEVEL: f64 = 0.05;

/// A prediction's per-seed values as one row per measurement, the mean of its standardised
/// entries (entries of one simulation, such as the points of a curve, are correlated by
/// construction and must not count as conditions): the table of the seed-effect test.
fn seed_rows(entries: &[Entry], pred: &Prediction) -> Vec<Vec<f64>> {
    let mut rows: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    let mut counts: BTreeMap<usize, usize> = BTreeMap::new();
    for (i, e) in entries.iter().enumerate() {
        let vals = &pred.per_seed[i];
        let sd = pred.var[i].sqrt();
        if vals.len() < 3 || !(sd.is_finite() && sd > 0.0) {
            continue;
        }
        let row = rows
            .entry(e.measurement)
            .or_insert_with(|| vec![0.0; vals.len()]);
        for (r, v) in row.iter_mut().zip(vals) {
            *r += (v - pred.mean[i]) / sd;
        }
        *counts.entry(e.measurement).or_default() += 1;
    }
    rows.into_iter()
        .map(|(m, r)| r.into_iter().map(|v| v / counts[&m] as f64).collect())
        .collect()
}

/// The seed-effect test ([`super::stats::seed_effect_p`]) on [`seed_rows`].
fn seed_sharing(entries: &[Entry], pred: &Prediction) -> Option<f64> {
    super::stats::seed_effect_p(&seed_rows(entries, pred))
}

/// Correlation of two conditions' seed noise ([`super::stats::seed_intraclass`]) where the
/// seed-effect test on the same [`seed_rows`] finds it shared, else 0.
fn seed_correlation(entries: &[Entry], pred: &Prediction) -> f64 {
    let rows = seed_rows(entries, pred);
    match super::stats::seed_effect_p(&rows) {
        Some(p) if p < SHARED_SEED_LEVEL => super::stats::seed_intraclass(&rows).unwrap_or(0.0),
        _ => 0.0,
    }
}

/// Seed-mean prediction of every entry (NaN where the measurement was not simulated).
#[derive(Debug, Clone)]
pub struct Prediction {
    pub mean: Vec<f64>,
    /// Sample variance over seeds (0 with one seed).
    pub var: Vec<f64>,
    /// The per-seed values behind `mean` (seed order of `Problem::seeds`; empty where not
    /// simulated): differences of two predictions on the same seeds are paired, and their noise
    /// is what decides whether a finite-difference slope is real (`refit::jacobian`).
    pub per_seed: Vec<Vec<f64>>,
    /// Seed-mean simulated curve per measurement (for plots and curve residuals).
    pub curves: BTreeMap<usize, Vec<[f64; 2]>>,
}

type CacheKey = (usize, u64, Vec<u64>);

pub struct Problem<'a> {
    pub model: &'a Model,
    pub data: &'a MeasurementsFile,
    pub registry: Registry,
    pub layout: Layout,
    pub entries: Vec<Entry>,
    /// Pure-error degrees of freedom of the estimated noise (None = all noise declared).
    pub noise_df: Option<usize>,
    /// Total sd of every entry's residual, in the entry's units (fixed, see module header).
    pub sd: Vec<f64>,
    /// p-value that the baseline's seed noise is shared between conditions ([`seed_sharing`]);
    /// decides the default seeds of held-out predictions ([`Problem::heldout_seeds`]).
    pub seed_noise_shared_p: Option<f64>,
    /// Seeds every prediction runs on (`seed0, seed0 + 1, …`; see [`Problem::on_seeds`]).
    seeds: Vec<u64>,
    sim: &'a dyn Simulator,
    cache: Arc<Mutex<HashMap<CacheKey, Arc<SimOutput>>>>,
    pub simulations: Arc<AtomicUsize>,
    /// Pours replaced because they formed no heap, by measurement index
    /// ([`super::simulator::SimOutput::no_heap_seeds`]).
    no_heap: Arc<Mutex<BTreeMap<usize, usize>>>,
    observer: &'a dyn Observer,
}

impl<'a> Problem<'a> {
    pub fn new(
        model: &'a Model,
        data: &'a MeasurementsFile,
        sim: &'a dyn Simulator,
        observer: &'a dyn Observer,
    ) -> Result<Problem<'a>, GapError> {
        model.check_against(data)?;
        for (i, m) in data.measurements.iter().enumerate() {
            if !model.templates.is_empty() && !model.templates.contains_key(&m.experiment) {
                return Err(GapError::invalid(
                    format!("templates.{}", m.experiment),
                    format!(
                        "missing: measurements[{i}] uses experiment {}",
                        m.experiment
                    ),
                ));
            }
        }
        let registry = Registry::for_model(model, &data.measurements)?;
        let layout = Layout::new(model, &data.measurements);
        let (entries, noise_df) = build_entries(model, data)?;
        let mut p = Problem {
            model,
            data,
            registry,
            layout,
            sd: vec![0.0; entries.len()],
            seed_noise_shared_p: None,
            entries,
            noise_df,
            seeds: seed_run(model.seed0, model.seeds),
            sim,
            cache: Arc::new(Mutex::new(HashMap::new())),
            simulations: Arc::new(AtomicUsize::new(0)),
            no_heap: Arc::default(),
            observer,
        };
        let base = p.layout.baseline(model);
        let pred = p.predict(&base, &p.all())?;
        p.sd = p.fixed_sd(&pred);
        p.seed_noise_shared_p = seed_sharing(&p.entries, &pred);
        Ok(p)
    }

    pub fn all(&self) -> Vec<usize> {
        (0..self.data.measurements.len()).collect()
    }

    pub fn seeds(&self) -> Vec<u64> {
        self.seeds.clone()
    }

    /// The same problem (entries, fixed weights, simulation cache and counter) predicting on
    /// other seeds.
    pub fn on_seeds(&self, seeds: Vec<u64>) -> Problem<'a> {
        Problem {
            model: self.model,
            data: self.data,
            registry: self.registry.clone(),
            layout: self.layout.clone(),
            entries: self.entries.clone(),
            noise_df: self.noise_df,
            sd: self.sd.clone(),
            seed_noise_shared_p: self.seed_noise_shared_p,
            seeds,
            sim: self.sim,
            cache: self.cache.clone(),
            simulations: self.simulations.clone(),
            no_heap: self.no_heap.clone(),
            observer: self.observer,
        }
    }

    /// The same problem (entries, fixed weights, seeds, simulation cache and counter) for
    /// another model and registry: the open-world laws and the per-condition free parameters
    /// (`gap::open_world`) are tested on exactly the residuals and weights of the registered
    /// candidates, so their sums of squares are comparable, and a point they share with a fit
    /// already made is not simulated again (the cache is keyed by resolved values).
    pub fn with_model<'b>(&self, model: &'b Model, registry: Registry) -> Problem<'b>
    where
        'a: 'b,
    {
        Problem {
            model,
            data: self.data,
            registry,
            layout: Layout::new(model, &self.data.measurements),
            entries: self.entries.clone(),
            noise_df: self.noise_df,
            sd: self.sd.clone(),
            seed_noise_shared_p: self.seed_noise_shared_p,
            seeds: self.seeds.clone(),
            sim: self.sim,
            cache: self.cache.clone(),
            simulations: self.simulations.clone(),
            no_heap: self.no_heap.clone(),
            observer: self.observer,
        }
    }

    /// Seeds of the held-out phase, `seed0, seed0 + 1, …` (the fitting seeds and more):
    /// `analysis.heldout_seeds` when given; otherwise 4 × the fitting seeds when the baseline's
    /// seed noise is independent between conditions, and the fitting seeds themselves when it is
    /// shared (or cannot be tested).
    ///
    /// Why: a fold's parameters are fitted on the fitting seeds. Where a seed pushes every
    /// condition the same way (a strip's strength draw), the fit absorbs that push and the same
    /// seeds carry it to the held-out condition, so fresh seeds would only add their own noise.
    /// Where conditions scatter independently (a heap of grains, whose seed mean decorrelates
    /// for any change of the input), nothing carries over, and the prediction's own seed noise
    /// is the part more seeds remove.
    pub fn heldout_seeds(&self) -> Vec<u64> {
        let independent = self
            .seed_noise_shared_p
            .is_some_and(|p| p >= SHARED_SEED_LEVEL);
        let n = match self.model.analysis.heldout_seeds {
            Some(n) => n,
            None if independent => 4 * self.model.seeds,
            None => self.model.seeds,
        };
        seed_run(self.model.seed0, n)
    }

    /// Simulation variance of one seed per entry: pooled per response name; curve points keep
    /// their own (the spread between seeds is concentrated near the break, pooling would blur
    /// the elastic part).
    fn seed_var(&self, pred: &Prediction) -> Vec<f64> {
        let mut pool: BTreeMap<String, (f64, usize)> = BTreeMap::new();
        for (i, e) in self.entries.iter().enumerate() {
            let key = pool_key(e, self.data);
            let p = pool.entry(key).or_insert((0.0, 0));
            p.0 += pred.var[i];
            p.1 += 1;
        }
        self.entries
            .iter()
            .enumerate()
            .map(|(i, e)| match e.kind {
                EntryKind::Response(_) => {
                    let (sum, n) = pool[&pool_key(e, self.data)];
                    sum / n.max(1) as f64
                }
                EntryKind::CurvePoint { .. } => pred.var[i],
            })
            .collect()
    }

    fn fixed_sd(&self, pred: &Prediction) -> Vec<f64> {
        let s = self.model.seeds as f64;
        self.entries
            .iter()
            .zip(self.seed_var(pred))
            .map(|(e, v)| {
                // A measured curve is one strip: its shape varies between strips as much as
                // between two simulation seeds, on top of the instrument noise of its points.
                let sim_var = match e.kind {
                    EntryKind::Response(_) => v / s,
                    EntryKind::CurvePoint { .. } => v * (1.0 + 1.0 / s),
                };
                (e.scale * e.scale / e.n as f64 + e.sampling_var + sim_var).sqrt()
            })
            .collect()
    }

    /// Lack-of-fit sum of squares of the standardised residuals `z` of prediction `pred`, and
    /// the correlation ρ between conditions' seed noise it allowed for: `Σ z²` where the
    /// prediction's seed noise is independent between conditions, and `zᵀ R⁻¹ z` with the shared
    /// seed draw counted once where the seed-effect test finds it shared
    /// ([`super::stats::chi2_shared`]; the draw enters residual i with weight √ρ · (simulation
    /// sd of the seed mean) / sd, curve points keep independent weights). Without this,
    /// conditions that share the seeds of one prediction (identical conditions, a strip's
    /// strength draw) count its seed error once per condition, and a negative control reads as
    /// a misfit. ρ is the assessed prediction's own: a baseline with one surface energy for
    /// every condition moves with the seed as one heap, an extension that gives each condition
    /// its own does not.
    pub fn chi2(&self, z: &[f64], pred: &Prediction) -> (f64, f64) {
        let rho = seed_correlation(&self.entries, pred);
        let s = self.model.seeds as f64;
        let w: Vec<f64> = self
            .entries
            .iter()
            .zip(self.seed_var(pred))
            .zip(&self.sd)
            .map(|((e, v), sd)| match e.kind {
                EntryKind::Response(_) if *sd > 0.0 => (rho * v / s).sqrt() / sd,
                _ => 0.0,
            })
            .collect();
        (super::stats::chi2_shared(z, &w), rho)
    }

    fn check_cancel(&self) -> Result<(), GapError> {
        if self.observer.cancelled() {
            return Err(GapError::Cancelled);
        }
        Ok(())
    }

    /// Pours replaced because they formed no heap so far, by measurement id.
    pub fn no_heap_replaced(&self) -> BTreeMap<String, usize> {
        self.no_heap
            .lock()
            .map(|m| {
                m.iter()
                    .map(|(&i, &n)| (self.data.measurements[i].id.clone(), n))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Simulate one measurement at one point and seed (cached).
    pub fn simulate_one(
        &self,
        point: &Point,
        mi: usize,
        seed: u64,
    ) -> Result<Arc<SimOutput>, GapError> {
        let m = &self.data.measurements[mi];
        let (params, mechs) = self.layout.resolve(self.model, &self.registry, point, m);
        let key = (mi, seed, resolved_key(&params, &mechs));
        if let Some(hit) = self.cache.lock().map_err(|_| poisoned())?.get(&key) {
            return Ok(hit.clone());
        }
        self.check_cancel()?;
        let out = self.simulate_case(m, &params, &mechs, seed)?;
        if !out.no_heap_seeds.is_empty() {
            *self
                .no_heap
                .lock()
                .map_err(|_| poisoned())?
                .entry(mi)
                .or_default() += out.no_heap_seeds.len();
        }
        let out = Arc::new(out);
        self.simulations.fetch_add(1, Ordering::Relaxed);
        self.cache
            .lock()
            .map_err(|_| poisoned())?
            .insert(key, out.clone());
        Ok(out)
    }

    pub fn simulate_case(
        &self,
        m: &Measurement,
        params: &BTreeMap<String, f64>,
        mechs: &BTreeMap<String, f64>,
        seed: u64,
    ) -> Result<SimOutput, GapError> {
        let case = SimCase {
            id: &m.id,
            experiment: &m.experiment,
            conditions: &m.conditions,
            parameters: params,
            mechanisms: mechs,
        };
        self.sim.simulate(&case, seed)
    }

    /// Seed-mean predictions of the entries of `which` measurements (others NaN).
    pub fn predict(&self, point: &Point, which: &[usize]) -> Result<Prediction, GapError> {
        let seeds = &self.seeds;
        let jobs: Vec<(usize, u64)> = which
            .iter()
            .flat_map(|&m| seeds.iter().map(move |&s| (m, s)))
            .collect();
        let outs: Vec<Arc<SimOutput>> = jobs
            .par_iter()
            .map(|&(m, s)| self.simulate_one(point, m, s))
            .collect::<Result<_, _>>()?;
        let mut by_m: BTreeMap<usize, Vec<&SimOutput>> = BTreeMap::new();
        for ((m, _), o) in jobs.iter().zip(&outs) {
            by_m.entry(*m).or_default().push(o);
        }
        let mut mean = vec![f64::NAN; self.entries.len()];
        let mut var = vec![f64::NAN; self.entries.len()];
        let mut per_seed = vec![Vec::new(); self.entries.len()];
        for (i, e) in self.entries.iter().enumerate() {
            let Some(runs) = by_m.get(&e.measurement) else {
                continue;
            };
            let vals: Vec<f64> = runs
                .iter()
                .map(|o| match &e.kind {
                    EntryKind::Response(r) => o.responses.get(r).copied().unwrap_or(f64::NAN),
                    EntryKind::CurvePoint { lo, hi, .. } => o
                        .curve
                        .as_deref()
                        .map_or(f64::NAN, |c| bin_mean(c, *lo, *hi)),
                })
                .collect();
            if vals.iter().any(|v| !v.is_finite()) {
                return Err(GapError::MissingResponse {
                    measurement: self.data.measurements[e.measurement].id.clone(),
                    response: e.label(),
                });
            }
            let (mu, v) = mean_var(&vals);
            mean[i] = mu;
            var[i] = v;
            per_seed[i] = vals;
        }
        let mut curves = BTreeMap::new();
        for (m, runs) in &by_m {
            if self.data.measurements[*m].curve.is_some()
                && let Some(c) = mean_curve(runs)
            {
                curves.insert(*m, c);
            }
        }
        Ok(Prediction {
            mean,
            var,
            per_seed,
            curves,
        })
    }

    /// Measurements a change of `slot` (a calibrated parameter) acts on.
    pub fn slot_measurements(&self, slot: usize) -> Vec<usize> {
        let s = &self.layout.slots[slot];
        let p = &self.model.parameters[&s.param];
        self.all()
            .into_iter()
            .filter(|&i| {
                let m = &self.data.measurements[i];
                p.applies_to(&m.experiment)
                    && match (&s.group, &p.by) {
                        (Some(g), Some(by)) => {
                            m.conditions
                                .get(by)
                                .map(super::model::group_name)
                                .as_deref()
                                == Some(g)
                        }
                        _ => true,
                    }
            })
            .collect()
    }

    /// Measurements a mechanism acts on.
    pub fn mechanism_measurements(&self, name: &str) -> Vec<usize> {
        match self.registry.get(name) {
            Some(mech) => self
                .all()
                .into_iter()
                .filter(|&i| mech.acts_on(&self.data.measurements[i]))
                .collect(),
            None => Vec::new(),
        }
    }

    /// Standardised residuals `(y − μ)/sd` (entries not simulated are 0).
    pub fn z(&self, pred: &Prediction) -> Vec<f64> {
        self.entries
            .iter()
            .enumerate()
            .map(|(i, e)| {
                if pred.mean[i].is_finite() {
                    (e.y - pred.mean[i]) / self.sd[i]
                } else {
                    0.0
                }
            })
            .collect()
    }
}

fn poisoned() -> GapError {
    GapError::invalid(
        "internal",
        "simulation cache lock poisoned by a panicking simulation",
    )
}

fn resolved_key(params: &BTreeMap<String, f64>, mechs: &BTreeMap<String, f64>) -> Vec<u64> {
    let mut k = Vec::with_capacity(params.len() + mechs.len() + 1);
    for v in params.values() {
        k.push(v.to_bits());
    }
    k.push(u64::MAX);
    for (name, v) in mechs {
        k.push(name.bytes().fold(0xcbf29ce484222325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x100000001b3)
        }));
        k.push(v.to_bits());
    }
    k
}

fn pool_key(e: &Entry, data: &MeasurementsFile) -> String {
    match &e.kind {
        EntryKind::Response(r) => format!("r:{r}"),
        EntryKind::CurvePoint { .. } => format!("c:{}", e.response_name(data)),
    }
}

pub fn mean_var(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var)
}

/// Seed-mean curve on the union x grid of the first run (others interpolated onto it).
fn mean_curve(runs: &[&SimOutput]) -> Option<Vec<[f64; 2]>> {
    let curves: Vec<&Vec<[f64; 2]>> = runs.iter().filter_map(|o| o.curve.as_ref()).collect();
    let first = curves.first()?;
    let xmax = curves
        .iter()
        .filter_map(|c| c.last().map(|p| p[0]))
        .fold(f64::NEG_INFINITY, f64::max);
    let x0 = first[0][0];
    let k = first.len().clamp(20, 400);
    Some(
        (0..k)
            .map(|j| {
                let x = x0 + (xmax - x0) * j as f64 / (k - 1) as f64;
                [
                    x,
                    curves.iter().map(|c| interpolate(c, x)).sum::<f64>() / curves.len() as f64,
                ]
            })
            .collect(),
    )
}

/// Residual entries and the pure-error degrees of freedom of the estimated noise.
/// E\[J²\] / σ² of the second difference of [`sampling_variance`] on pure point noise of sd σ: the
/// smaller-magnitude of `d_j − d_(j−1)` and `d_j − d_(j+1)` (each of variance 6σ²), measured by
/// Monte Carlo (2 × 10⁵ draws: 3.155).
pub const NOISE_JUMP2: f64 = 3.155;

/// Variance of the bin mean of a sampled curve over `[lo, hi]` from the unknown position of its
/// jumps between samples.
///
/// Why: a measured curve is known only at its samples, and its bin mean is taken over their
/// linear interpolation. Where the strip breaks, the force drops by `J` somewhere between two
/// samples `Δ` apart; the interpolant spreads the drop over the whole spacing, so the bin's area
/// is off by `J Δ (½ − u)`, `u` the unknown phase of the drop within the spacing. Over `u`
/// uniform that error has mean 0 (linear interpolation of a sampled step is unbiased) and
/// variance `(J Δ)² / 12`, i.e. `(J Δ / w)² / 12` for the mean of a bin `w` wide. Left out, a
/// bin holding the drop looks `w / Δ` times more precise about the break than the samples are,
/// and it pins the break (and every parameter that moves it) to a fraction of one spacing:
/// intervals far too narrow, and a true model whose drop bin still misfits.
/// `J` of a segment is its change beyond the slope of the neighbouring segment closest to its own
/// (a second difference), so a smooth rise contributes almost nothing and a step is counted once,
/// not again in its flat neighbours; the point noise `point_sd` alone puts
/// [`NOISE_JUMP2`]` × point_sd²` into `J²` on average, which is taken off so that a noisy smooth
/// curve gets no sampling variance.
pub fn sampling_variance(points: &[[f64; 2]], lo: f64, hi: f64, point_sd: f64) -> f64 {
    let w = hi - lo;
    if points.len() < 2 || w <= 0.0 {
        return 0.0;
    }
    let dy = |j: usize| points[j + 1][1] - points[j][1];
    let dx = |j: usize| points[j + 1][0] - points[j][0];
    let mut var = 0.0;
    for j in 0..points.len() - 1 {
        let (a, b) = (points[j][0], points[j + 1][0]);
        let overlap = (b.min(hi) - a.max(lo)).max(0.0);
        if overlap <= 0.0 || dx(j) <= 0.0 {
            continue;
        }
        // The neighbour slope closest to this segment's own: a step's neighbours are flat, and a
        // segment beside a step keeps its own flat neighbour instead of half the step.
        let own = dy(j) / dx(j);
        let slope = [
            j.checked_sub(1),
            Some(j + 1).filter(|&k| k + 1 < points.len()),
        ]
        .into_iter()
        .flatten()
        .filter(|&k| dx(k) > 0.0)
        .map(|k| dy(k) / dx(k))
        .min_by(|a, b| (a - own).abs().total_cmp(&(b - own).abs()))
        .unwrap_or(0.0);
        let jump = dy(j) - slope * dx(j);
        let jump2 = (jump * jump - NOISE_JUMP2 * point_sd * point_sd).max(0.0);
        // The part of the spacing inside this bin carries that share of the area error.
        let share = overlap / dx(j);
        var += jump2 * (dx(j) * share / w).powi(2) / 12.0;
    }
    var
}

fn build_entries(
    model: &Model,
    data: &MeasurementsFile,
) -> Result<(Vec<Entry>, Option<usize>), GapError> {
    // Pooled replicate sd per response name.
    let mut pe: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
    for m in &data.measurements {
        for (name, r) in &m.responses {
            if let Some((ss, df)) = r.pure_error() {
                let e = pe.entry(name).or_insert((0.0, 0));
                e.0 += ss;
                e.1 += df;
            }
        }
    }
    let mut entries = Vec::new();
    let mut df_total = 0usize;
    let mut any_estimated = false;
    for (mi, m) in data.measurements.iter().enumerate() {
        for (name, r) in &m.responses {
            let y = r.mean();
            let scale = match (pe.get(name.as_str()), model.noise.get(name)) {
                (Some(&(ss, df)), _) if df > 0 && ss > 0.0 => {
                    any_estimated = true;
                    (ss / df as f64).sqrt()
                }
                (_, Some(n)) => n.sd_at(y),
                _ => {
                    return Err(GapError::invalid(
                        format!("noise.{name}"),
                        format!(
                            "required: measurement {} has no replicates to estimate the noise of `{name}` from (give an sd, or a percentage such as \"2%\")",
                            m.id
                        ),
                    ));
                }
            };
            if !(scale.is_finite() && scale > 0.0) {
                return Err(GapError::invalid(
                    format!("noise.{name}"),
                    "gives a zero or invalid sd for this measurement",
                ));
            }
            entries.push(Entry {
                measurement: mi,
                kind: EntryKind::Response(name.clone()),
                y,
                n: r.n(),
                scale,
                sampling_var: 0.0,
            });
        }
        if let Some(c) = &m.curve {
            let noise = model.noise.get("curve").or_else(|| model.noise.get(&c.y)).ok_or_else(|| {
                GapError::invalid("noise.curve", format!("required: measurement {} has a curve (sd of one curve point, e.g. \"3%\" of the curve's peak)", m.id))
            })?;
            let peak = c.points.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
            let point_sd = noise.sd_at(peak);
            if !(point_sd.is_finite() && point_sd > 0.0) {
                return Err(GapError::invalid(
                    "noise.curve",
                    "gives a zero or invalid sd for this curve",
                ));
            }
            let k = model.analysis.curve_points;
            let (x0, x1) = (c.points[0][0], c.points[c.points.len() - 1][0]);
            for j in 0..k {
                let lo = x0 + (x1 - x0) * j as f64 / k as f64;
                let hi = x0 + (x1 - x0) * (j + 1) as f64 / k as f64;
                let inside = c
                    .points
                    .iter()
                    .filter(|p| p[0] >= lo && p[0] < hi)
                    .count()
                    .max(1);
                entries.push(Entry {
                    measurement: mi,
                    kind: EntryKind::CurvePoint {
                        x: 0.5 * (lo + hi),
                        lo,
                        hi,
                    },
                    y: bin_mean(&c.points, lo, hi),
                    n: inside,
                    scale: point_sd,
                    sampling_var: sampling_variance(&c.points, lo, hi, point_sd),
                });
            }
        }
    }
    for (_, (_, df)) in pe {
        df_total += df;
    }
    Ok((entries, any_estimated.then_some(df_total)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit step at `x_b`, sampled every `dx` from `x0`.
    fn sampled_step(x0: f64, dx: f64, n: usize, x_b: f64) -> Vec<[f64; 2]> {
        (0..n)
            .map(|j| {
                let x = x0 + dx * j as f64;
                [x, if x < x_b { 1.0 } else { 0.0 }]
            })
            .collect()
    }

    #[test]
    fn sampling_variance_of_a_step_is_the_uniform_phase_variance() {
        // Closed form (J Δ / w)² / 12 for J = 1, Δ = 0.1, w = 1.
        let c = sampled_step(0.0, 0.1, 31, 1.43);
        let v = sampling_variance(&c, 1.0, 2.0, 0.0);
        let want = (0.1f64 / 1.0).powi(2) / 12.0;
        assert!((v - want).abs() < 1e-3 * want, "{v} vs {want}");
        // Independent check: the bin-mean error of the interpolated samples over many phases.
        let errs: Vec<f64> = (0..1000)
            .map(|k| {
                let x0 = -0.1 * (k as f64 + 0.5) / 1000.0;
                let c = sampled_step(x0, 0.1, 32, 1.43);
                crate::gap::simulator::bin_mean(&c, 1.0, 2.0) - 0.43
            })
            .collect();
        let (m, var) = mean_var(&errs);
        assert!(
            m.abs() < 1e-3,
            "interpolated step is unbiased over phase: {m}"
        );
        assert!((var - want).abs() < 0.02 * want, "{var} vs {want}");
        // A straight line has no jump; noise alone is taken off.
        let line: Vec<[f64; 2]> = (0..31).map(|j| [0.1 * j as f64, 0.3 * j as f64]).collect();
        assert!(sampling_variance(&line, 1.0, 2.0, 0.0) < 1e-20);
    }

    /// A fixed, well-mixed pseudo-random sequence (splitmix64 → uniform − ½).
    fn noise(k: u64) -> f64 {
        let mut x = k.wrapping_add(0x9E3779B97F4A7C15);
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D049BB133111EB);
        (x ^ (x >> 31)) as f64 / u64::MAX as f64 - 0.5
    }

    /// Three conditions of 16 seeds, with noise `own` per (condition, seed) and `shared` per seed.
    fn baseline(shared: f64, own: f64) -> (Vec<Entry>, Prediction) {
        let entries: Vec<Entry> = (0..3)
            .map(|m| Entry {
                measurement: m,
                kind: EntryKind::Response("angle_deg".into()),
                y: 30.0,
                n: 16,
                scale: 1.0,
                sampling_var: 0.0,
            })
            .collect();
        let per_seed: Vec<Vec<f64>> = (0..3u64)
            .map(|m| {
                (0..16u64)
                    .map(|s| 30.0 + shared * noise(s) + own * noise(1000 + 16 * m + s))
                    .collect()
            })
            .collect();
        let (mean, var) = per_seed.iter().map(|v| mean_var(v)).unzip();
        let pred = Prediction {
            mean,
            var,
            per_seed,
            curves: BTreeMap::new(),
        };
        (entries, pred)
    }

    #[test]
    fn seed_noise_of_its_own_per_condition_is_not_shared() {
        let (e, p) = baseline(0.0, 1.0);
        let pv = seed_sharing(&e, &p).expect("testable");
        assert!(pv >= SHARED_SEED_LEVEL, "p = {pv}");
    }

    #[test]
    fn a_draw_per_seed_common_to_all_conditions_is_shared() {
        let (e, p) = baseline(1.0, 0.2);
        let pv = seed_sharing(&e, &p).expect("testable");
        assert!(pv < 1e-6, "p = {pv}");
    }

    #[test]
    fn identical_conditions_on_common_seeds_are_fully_correlated() {
        let (e, p) = baseline(1.0, 0.0);
        assert_eq!(seed_correlation(&e, &p), 1.0);
        let (e, p) = baseline(0.0, 1.0);
        assert_eq!(seed_correlation(&e, &p), 0.0);
        // A shared draw of sd 1 next to an own one of sd 0.5: ρ = 1 / 1.25 = 0.8 in
        // expectation (16 seeds, 3 conditions: loose bounds).
        let (e, p) = baseline(1.0, 0.5);
        let rho = seed_correlation(&e, &p);
        assert!((0.5..=1.0).contains(&rho), "ρ = {rho}");
    }

    #[test]
    fn fewer_than_three_seeds_cannot_be_tested() {
        let (e, mut p) = baseline(1.0, 0.2);
        for v in &mut p.per_seed {
            v.truncate(2);
        }
        assert_eq!(seed_sharing(&e, &p), None);
    }
}
