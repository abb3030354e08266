//! The gap statistics on a closed-form simulator (tests/gap_common): each test hides one effect in
//! synthetic data (`synth` with a truth model = baseline + one mechanism, with noise), gives the
//! analysis only the baseline, and checks what docs/gap.md, "Tests" requires — misfit flagged, the hidden
//! mechanism named out of all registered candidates, its value within 15 %, held-out error after
//! the extension within 1.5× the noise and at least 50 % below the baseline's — plus a negative
//! control and a confounded case.

mod gap_common;

use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{
    GapError, MeasurementsFile, Model, Report, SimCase, SimOutput, Simulator, Unobserved, analyze,
};
use gap_common::{Toy, toy_model};

fn data(truth: &Model, plan: &str, noise: &str, seed: u64) -> MeasurementsFile {
    let plan = Plan::parse(plan).expect("plan parses");
    synthesize(truth, &plan, &parse_noise(noise).unwrap(), seed, &Toy).expect("synth runs")
}

fn truth_with(base: &Model, mech: &str, value: f64) -> Model {
    let mut t = base.clone();
    t.mechanism_values.insert(mech.into(), value);
    t
}

fn assert_found(r: &Report, mech: &str, truth: f64) {
    if std::env::var("GAP_DEBUG").is_ok() {
        let j = serde_json::json!({"c": r.candidates, "refits": r.refits, "gain": r.gain, "v": r.verdict});
        eprintln!("{}", serde_json::to_string_pretty(&j).unwrap());
    }
    assert!(
        r.discrepancy.significant,
        "misfit not flagged: {}",
        r.discrepancy.summary
    );
    let cause = r
        .cause
        .as_ref()
        .unwrap_or_else(|| panic!("no cause named: {}", r.verdict));
    assert_eq!(cause.mechanism, mech, "{}", r.verdict);
    assert!(
        (cause.value - truth).abs() <= 0.15 * truth,
        "{mech} = {} vs truth {truth}",
        cause.value
    );
    assert!(cause.interval[0] <= cause.value && cause.value <= cause.interval[1]);
    let g = r.gain.as_ref().unwrap();
    assert!(
        g.heldout_rmse_after <= 1.5 * g.noise_sd,
        "held-out {} vs noise {}",
        g.heldout_rmse_after,
        g.noise_sd
    );
    assert!(
        g.heldout_rmse_after <= 0.5 * g.heldout_rmse_before,
        "held-out {} vs before {}",
        g.heldout_rmse_after,
        g.heldout_rmse_before
    );
    assert!(g.p_value < 0.01 && g.aic_after < g.aic_before);
    assert!(
        cause.complete,
        "a single hidden mechanism explains the whole misfit: {}",
        r.verdict
    );
    let rem = r
        .remaining
        .as_ref()
        .expect("a named cause reports the remaining misfit");
    assert!(
        !rem.significant && rem.fitted_parameters >= 1,
        "{}",
        rem.summary
    );
    let ext = r.extended_model.as_ref().unwrap();
    assert_eq!(ext["parent"], "toy baseline");
    assert!((ext["mechanism_values"][mech].as_f64().unwrap() - cause.value).abs() < 1e-12);
    assert_eq!(
        r.candidates.len(),
        5,
        "all registered candidates are ranked"
    );
}

#[test]
fn bond_plasticity_hidden_in_tensile_curves_is_found() {
    let base = toy_model("");
    let d = data(
        &truth_with(&base, "bond_plasticity", 0.2),
        gap_common::TENSILE_PLAN,
        gap_common::TENSILE_NOISE,
        7,
    );
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert_found(&r, "bond_plasticity", 0.2);
    assert_eq!(r.candidates[0].mechanism, "bond_plasticity");
    // The curve residual says where: the strip carries force beyond the baseline's break.
    let finding = r.discrepancy.by_measurement[0]
        .curve
        .as_ref()
        .unwrap()
        .finding
        .clone()
        .unwrap();
    assert!(
        finding.contains("force_n") && finding.contains(" low "),
        "{finding}"
    );
}

#[test]
fn bond_viscosity_hidden_at_two_speeds_is_found() {
    let base = toy_model("");
    let d = data(
        &truth_with(&base, "bond_viscosity", 0.01),
        gap_common::TENSILE_PLAN,
        gap_common::TENSILE_NOISE,
        11,
    );
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert_found(&r, "bond_viscosity", 0.01);
    let t = r
        .discrepancy
        .trends
        .iter()
        .find(|t| t.covariate == "speed_mm_s" && t.response == "peak_force_n")
        .unwrap();
    assert!(t.significant && t.slope.unwrap() > 0.0, "{t:?}");
}

const MIXTURE_PLAN: &str = r#"
[[measurements]]
experiment = "repose"
replicates = 3
responses = ["angle_deg"]
[[measurements]]
experiment = "mixture_repose"
conditions = { film_pieces = 10 }
responses = ["angle_deg"]
[[measurements]]
experiment = "mixture_repose"
conditions = { film_pieces = 20 }
responses = ["angle_deg"]
[[measurements]]
experiment = "mixture_repose"
conditions = { film_pieces = 40 }
responses = ["angle_deg"]
"#;

/// Soil–film adhesion 0.5 hidden in the mixture plan (synth seed 3, 0.3° replicate noise).
fn hidden_adhesion(base: &Model) -> MeasurementsFile {
    data(
        &truth_with(base, "soil_film_adhesion", 0.5),
        MIXTURE_PLAN,
        "angle_deg=0.3",
        3,
    )
}

#[test]
fn soil_film_adhesion_hidden_in_mixture_angles_is_found() {
    let base = toy_model("");
    let d = hidden_adhesion(&base);
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert_found(&r, "soil_film_adhesion", 0.5);
}

/// The toy's seed noise is one draw per seed shared by every condition, so the seed-effect test
/// finds it and the held-out phase keeps the fitting seeds (the folds' parameters absorb the
/// shared draw). `analysis.heldout_seeds` overrides that: the optimum is then simulated again
/// on 12 seeds (the 3 fitting seeds and 9 more) and every fold (before and after, one per
/// measurement) simulates its left-out condition on them, while nothing fitted changes.
#[test]
fn heldout_phase_runs_on_the_heldout_seeds() {
    let base = toy_model("");
    let d = hidden_adhesion(&base);
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    let g = r.gain.as_ref().unwrap();
    assert!(g.seed_noise_shared_p.is_some_and(|p| p < 0.05), "{g:?}");
    assert_eq!(g.heldout_seeds, base.seeds);
    assert_eq!(g.rmse_after_heldout_seeds, g.rmse_after);
    let mut more = base.clone();
    more.analysis.heldout_seeds = Some(4 * base.seeds);
    let r4 = analyze(&more, &d, &Toy, &Unobserved).unwrap();
    let folds = 2 * d.measurements.len();
    // Each fold: 12 seeds' simulations instead of 3, at a fold point no fit simulated.
    assert!(
        r4.simulations >= r.simulations + folds * 9,
        "{} vs {}",
        r4.simulations,
        r.simulations
    );
    assert_eq!(
        r4.cause.as_ref().map(|c| c.value),
        r.cause.as_ref().map(|c| c.value)
    );
    let g4 = r4.gain.unwrap();
    assert_eq!(g4.heldout_seeds, 4 * base.seeds);
    assert_eq!(g4.rmse_after, g.rmse_after);
    assert_ne!(g4.rmse_after_heldout_seeds, g4.rmse_after);
    assert_ne!(g4.heldout_rmse_after, g.heldout_rmse_after);
}

/// The expected held-out error of a correct model, against closed form: the toy mixture angle is
/// linear in its two fitted variables, ∂/∂γ = 10 for every condition and ∂/∂θ = 0.2 f (1 − f/200)
/// for f film pieces (0 for the soil heap), so each fold's prediction of its left-out condition
/// h is `l · z_kept` with `l = g_h (JᵀJ)⁻¹Jᵀ` (rows in z units), and its expected squared residual
/// is sd_h² (1 + |l|²) — the toy's seed noise is shared, so the held-out phase keeps the fitting
/// seeds and each residual has unit variance in z units.
#[test]
fn expected_heldout_error_follows_the_folds_leverage() {
    let base = toy_model("");
    let d = hidden_adhesion(&base);
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert_eq!(
        r.cause.as_ref().map(|c| c.mechanism.as_str()),
        Some("soil_film_adhesion")
    );
    let sd: Vec<f64> = r
        .discrepancy
        .by_measurement
        .iter()
        .map(|m| m.responses[0].residual / m.responses[0].z)
        .collect();
    let films = [0.0, 10.0, 20.0, 40.0];
    let g: Vec<[f64; 2]> = films
        .iter()
        .map(|&f: &f64| [10.0, 0.2 * f * (1.0 - f / 200.0)])
        .collect();
    let ho = &r.gain.as_ref().unwrap().heldout;
    assert_eq!(ho.len(), 4);
    for h in 0..4 {
        let kept: Vec<usize> = (0..4).filter(|&k| k != h).collect();
        let j = nalgebra::DMatrix::from_fn(3, 2, |a, c| g[kept[a]][c] / sd[kept[a]]);
        let gh = nalgebra::RowDVector::from_fn(2, |_, c| g[h][c] / sd[h]);
        let jtj = j.transpose() * &j;
        let l = gh * jtj.try_inverse().unwrap() * j.transpose();
        let want = sd[h] * (1.0 + l.norm_squared()).sqrt();
        assert!(
            (ho[h].expected_sd - want).abs() < 1e-6 * want,
            "fold {h}: expected sd {} vs closed form {want}",
            ho[h].expected_sd
        );
    }
}

/// Four repose conditions at moistures 0.05–0.20: the toy moisture-cohesion design.
const FOUR_MOISTURES: &str = r#"
[[measurements]]
experiment = "repose"
conditions = { moisture = 0.05 }
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { moisture = 0.10 }
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { moisture = 0.15 }
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { moisture = 0.20 }
responses = ["angle_deg"]
"#;

#[test]
fn moisture_cohesion_hidden_across_moistures_is_found() {
    let plan = FOUR_MOISTURES;
    let base = toy_model("[analysis]\ncandidates = []");
    let d = data(
        &truth_with(&base, "moisture_cohesion", 4.0),
        plan,
        "angle_deg=0.3",
        5,
    );
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert_found(&r, "moisture_cohesion", 4.0);
    let t = r
        .discrepancy
        .trends
        .iter()
        .find(|t| t.covariate == "moisture")
        .unwrap();
    assert!(t.significant && t.slope.unwrap() > 0.0);
}

#[test]
fn negative_control_names_no_cause_for_any_seed() {
    let base = toy_model("");
    for seed in 1..=4 {
        for (plan, noise) in [
            (gap_common::TENSILE_PLAN, gap_common::TENSILE_NOISE),
            (MIXTURE_PLAN, "angle_deg=0.3"),
        ] {
            let d = data(&base, plan, noise, seed);
            let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
            assert!(
                r.cause.is_none(),
                "false alarm at seed {seed}: {}",
                r.verdict
            );
            assert!(r.extended_model.is_none());
        }
    }
}

#[test]
fn confounded_candidates_are_reported_with_a_discriminating_measurement() {
    // One mixture condition at one moisture: soil–film adhesion and moisture-dependent cohesion
    // (reference moisture 0) both just raise the one angle measured.
    let base = toy_model(
        r#"
[mechanisms.moisture_cohesion.reference]
[parameters.surface_energy.calibrated]
"#
        .replace("[mechanisms.moisture_cohesion.reference]\n", "")
        .replace("[parameters.surface_energy.calibrated]\n", "")
        .as_str(),
    );
    let mut base = base;
    base.mechanisms
        .get_mut("moisture_cohesion")
        .unwrap()
        .reference = Some(0.0);
    base.parameters
        .get_mut("surface_energy")
        .unwrap()
        .calibrated = false;
    base.analysis
        .design_space
        .insert("film_pieces".into(), vec![0.into(), 20.into(), 40.into()]);
    let plan = r#"
[[measurements]]
experiment = "mixture_repose"
conditions = { film_pieces = 20, moisture = 0.2 }
replicates = 4
responses = ["angle_deg"]
"#;
    let d = data(
        &truth_with(&base, "soil_film_adhesion", 0.5),
        plan,
        "angle_deg=0.3",
        9,
    );
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    assert!(r.discrepancy.significant);
    assert!(r.cause.is_none(), "{}", r.verdict);
    let mut pair = vec![r.candidates[0].mechanism.clone()];
    pair.extend(r.confounded_with.iter().cloned());
    pair.sort();
    assert!(
        pair.contains(&"soil_film_adhesion".to_string())
            && pair.contains(&"moisture_cohesion".to_string()),
        "{pair:?}"
    );
    let dm = r
        .discriminating_measurement
        .as_ref()
        .expect("a discriminating measurement");
    // Without film (or with twice the film) the two explanations predict different angles.
    assert_ne!(dm.conditions["film_pieces"], serde_json::json!(20));
    assert!(dm.separation_sigma > 3.0, "{dm:?}");
}

#[test]
fn same_input_gives_the_same_report() {
    let base = toy_model("");
    let d = hidden_adhesion(&base);
    let a = serde_json::to_string(&analyze(&base, &d, &Toy, &Unobserved).unwrap()).unwrap();
    let b = serde_json::to_string(&analyze(&base, &d, &Toy, &Unobserved).unwrap()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn bad_inputs_name_the_field() {
    let base = toy_model("");
    let e = Model::parse("[parameters.x]\nvalue = 9.0\nlower = 0.0\nupper = 1.0\npath = \"a.b\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("parameters.x.value"), "{e}");
    let e = Model::parse("[analysis]\nalpha = 0.9")
        .unwrap_err()
        .to_string();
    assert!(e.contains("analysis.alpha"), "{e}");
    let e = Model::parse("[analysis]\nheldout_seeds = 0")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("analysis.heldout_seeds") && e.contains("1..=256"),
        "{e}"
    );
    // A single-valued response without replicates needs a declared noise.
    let d = MeasurementsFile::parse(
        r#"{"measurements": [{"experiment": "repose", "responses": {"angle_deg": [44.0]}}]}"#,
    )
    .unwrap();
    let e = analyze(&base, &d, &Toy, &Unobserved)
        .unwrap_err()
        .to_string();
    assert!(e.contains("noise.angle_deg"), "{e}");
    let e = parse_noise("angle_deg=abc").unwrap_err().to_string();
    assert!(e.contains("noise.angle_deg"), "{e}");
    let mut m = base.clone();
    m.analysis.candidates = vec!["telepathy".into()];
    let d = data(&base, MIXTURE_PLAN, "angle_deg=0.3", 1);
    let e = analyze(&m, &d, &Toy, &Unobserved).unwrap_err().to_string();
    assert!(e.contains("analysis.candidates"), "{e}");
}

/// A mixture heap whose adhesion response saturates: angle = 25 + 10 γ + 12 (1 − e^(−θ f / 8))
/// for f film pieces, deterministic (the synthetic data carry the noise).
struct Saturating;

impl demcal::gap::Simulator for Saturating {
    fn simulate(
        &self,
        case: &demcal::gap::SimCase,
        _seed: u64,
    ) -> Result<demcal::gap::SimOutput, demcal::gap::GapError> {
        let gamma = case
            .parameters
            .get("surface_energy")
            .copied()
            .unwrap_or(1.0);
        let theta = case
            .mechanisms
            .get("soil_film_adhesion")
            .copied()
            .unwrap_or(0.0);
        let f = case
            .conditions
            .get("film_pieces")
            .and_then(demcal::gap::measurements::numeric_covariate)
            .unwrap_or(0.0);
        let mut out = demcal::gap::SimOutput::default();
        out.responses.insert(
            "angle_deg".into(),
            25.0 + 10.0 * gamma + 12.0 * (1.0 - (-theta * f / 8.0).exp()),
        );
        Ok(out)
    }
}

/// On a saturating response one Gauss–Newton step from the full-data optimum misjudges a fold
/// (the forward slope at the optimum is not the slope the fold moves along); with the chord
/// iterations of `analysis.fold_iterations` every linearised fold's held-out prediction lies
/// within 0.01° (1/30 of the replicate noise) of the exact fold's (a full Levenberg–Marquardt
/// refit), while one step alone misses by more on the most extrapolating folds.
#[test]
fn chord_iterations_bring_linearised_folds_to_the_exact_ones() {
    let base = toy_model("");
    let d = hidden_adhesion(&base);
    let run = |heldout: &str, iterations: usize| {
        let mut m = base.clone();
        m.analysis.heldout = heldout.into();
        m.analysis.fold_iterations = iterations;
        let r = analyze(&m, &d, &Saturating, &Unobserved).unwrap();
        assert_eq!(
            r.cause.as_ref().map(|c| c.mechanism.as_str()),
            Some("soil_film_adhesion"),
            "{}",
            r.verdict
        );
        r.gain.unwrap().heldout
    };
    let (one, chord, exact) = (run("linearised", 0), run("linearised", 4), run("exact", 0));
    let miss = |f: &[demcal::gap::gain::HeldOut], h: usize| (f[h].after - exact[h].after).abs();
    let one_missed = (0..exact.len()).filter(|&h| miss(&one, h) > 0.01).count();
    for h in 0..exact.len() {
        assert!(
            miss(&chord, h) < 0.01,
            "fold {h}: chord {} vs exact {} (one step {})",
            chord[h].after,
            exact[h].after,
            one[h].after
        );
    }
    assert!(one_missed >= 1, "one step {one:?}\nexact {exact:?}");
}

/// The toy strip pulled by jaws that slip `slip_mm` before they grip: the whole force curve moves
/// right by the slip and the tensile distance grows by it. No registered mechanism represents a
/// slip — plasticity lengthens only the plateau after yield, and a softer bond changes the
/// elastic slope — so a twin that hides plasticity *and* slip can be explained only in part.
struct SlippingJaws {
    slip_mm: f64,
}

impl Simulator for SlippingJaws {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let mut o = Toy.simulate(case, seed)?;
        if case.experiment == "tensile" {
            if let Some(c) = o.curve.as_mut() {
                let mut shifted = vec![[0.0, 0.0]];
                shifted.extend(c.iter().map(|p| [p[0] + self.slip_mm, p[1]]));
                *c = shifted;
            }
            if let Some(d) = o.responses.get_mut("tensile_distance_mm") {
                *d += self.slip_mm;
            }
        }
        Ok(o)
    }
}

/// Two effects hidden in one data set, plasticity (registered) and jaw slip (not): plasticity
/// is named as a *partial* explanation with its share, the report says a significant misfit
/// remains, and it locates that misfit in the elastic part of the curves, where slip acts and
/// plasticity does not.
#[test]
fn a_registered_and_an_unregistered_effect_give_a_partial_explanation() {
    let base = toy_model("");
    let plan = Plan::parse(gap_common::TENSILE_PLAN).unwrap();
    let truth = truth_with(&base, "bond_plasticity", 0.2);
    let d = synthesize(
        &truth,
        &plan,
        &parse_noise(gap_common::TENSILE_NOISE).unwrap(),
        7,
        &SlippingJaws { slip_mm: 2.0 },
    )
    .unwrap();
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    if std::env::var("GAP_DEBUG").is_ok() {
        eprintln!("{}", r.verdict);
    }
    let cause = r
        .cause
        .as_ref()
        .unwrap_or_else(|| panic!("plasticity not named at all: {}", r.verdict));
    assert_eq!(cause.mechanism, "bond_plasticity", "{}", r.verdict);
    assert!(!cause.complete, "slip is left unexplained: {}", r.verdict);
    assert!(
        cause.explained_fraction > 0.05 && cause.explained_fraction < 0.99,
        "share {}",
        cause.explained_fraction
    );
    let rem = r.remaining.as_ref().unwrap();
    assert!(rem.significant && rem.p_value < 1e-3, "{}", rem.summary);
    assert!(
        r.verdict.starts_with("partial explanation")
            && r.verdict.contains("a significant misfit remains"),
        "{}",
        r.verdict
    );
    // Where: the simulated strip carries force too early, in the elastic part (below the yield).
    let findings: Vec<&str> = rem
        .by_measurement
        .iter()
        .filter_map(|m| m.curve.as_ref()?.finding.as_deref())
        .collect();
    assert!(
        findings.iter().any(|f| f.contains(" high ")),
        "remaining curve findings {findings:?}"
    );
    // The same two-effect data without the slip: plasticity is the whole cause.
    let only = data(
        &truth,
        gap_common::TENSILE_PLAN,
        gap_common::TENSILE_NOISE,
        7,
    );
    let r1 = analyze(&base, &only, &Toy, &Unobserved).unwrap();
    let c1 = r1.cause.as_ref().unwrap();
    assert!(c1.complete, "{}", r1.verdict);
}

/// Heaps that stand as columns (a lab `NoHeap` failure, after every replacement seed) wherever the
/// surface energy a repose run receives exceeds `gamma_max`, as the tiny Korla mixture heap did
/// at γ ≈ 1.33 J/m² while a refit probed it. With `convex` the angle rises as 5γ² instead of the
/// toy's 10γ, so a Gauss–Newton step from below overshoots the optimum.
struct ColumnsAbove {
    gamma_max: f64,
    convex: bool,
    /// Runs that stood as columns: the test asserts the search met some.
    columns: std::sync::atomic::AtomicUsize,
}

impl ColumnsAbove {
    fn new(gamma_max: f64, convex: bool) -> ColumnsAbove {
        ColumnsAbove {
            gamma_max,
            convex,
            columns: Default::default(),
        }
    }
    fn columns(&self) -> usize {
        self.columns.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Simulator for ColumnsAbove {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let gamma = case
            .parameters
            .get("surface_energy")
            .copied()
            .unwrap_or(1.0);
        if case.experiment == "repose" && gamma > self.gamma_max {
            self.columns
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            return Err(GapError::Simulation {
                measurement: case.id.to_string(),
                seed,
                source: demcal::lab::error::LabError::NoHeap {
                    seed,
                    causes: format!("standing column at γ = {gamma}"),
                },
            });
        }
        let mut o = Toy.simulate(case, seed)?;
        if self.convex
            && let Some(a) = o.responses.get_mut("angle_deg")
        {
            *a = 25.0 + 5.0 * gamma * gamma + 0.3 * gap_common::gauss(seed, 2);
        }
        Ok(o)
    }
}

/// A trial point where the heap cannot form is a worse point, not the end of the analysis: the
/// recalibration's first Gauss–Newton step on a convex response lands at γ ≈ 1.62 (closed form:
/// from γ = 1 the slope is 10°/(J/m²) and the target 36.25° is 6.25° up), above the 1.6 where
/// heaps stand; the damped steps below it reach the truth, γ = 1.5.
#[test]
fn a_trial_point_without_a_heap_is_rejected_like_a_worse_one() {
    // The one candidate acts on tensile tests only: the analysis recalibrates γ and stops.
    let base = toy_model("[analysis]\ncandidates = [\"bond_viscosity\"]");
    let sim = ColumnsAbove::new(1.6, true);
    let mut truth = base.clone();
    truth
        .parameters
        .get_mut("surface_energy")
        .expect("toy model has surface_energy")
        .value = Some(1.5);
    let d = synthesize(
        &truth,
        &Plan::parse(FOUR_MOISTURES).unwrap(),
        &parse_noise("angle_deg=0.3").unwrap(),
        3,
        &sim,
    )
    .unwrap();
    let before = sim.columns();
    let r = analyze(&base, &d, &sim, &Unobserved).unwrap_or_else(|e| panic!("{e}"));
    assert!(sim.columns() > before, "the search never proposed γ > 1.6");
    let recal = r.refits.first().expect("recalibrated baseline");
    let k = recal
        .names
        .iter()
        .position(|n| n == "surface_energy")
        .expect("γ refitted");
    assert!(
        (recal.values[k] - 1.5).abs() < 0.03,
        "γ refitted to {} (truth 1.5)",
        recal.values[k]
    );
    // The same search where the failure is not a missing heap still stops, naming it.
    struct Broken;
    impl Simulator for Broken {
        fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
            let gamma = case
                .parameters
                .get("surface_energy")
                .copied()
                .unwrap_or(1.0);
            if gamma > 1.6 {
                return Err(GapError::Simulation {
                    measurement: case.id.to_string(),
                    seed,
                    source: demcal::lab::error::LabError::Invalid {
                        field: "soil.surface_energy_j_m2".into(),
                        message: "out of range".into(),
                    },
                });
            }
            ColumnsAbove::new(f64::INFINITY, true).simulate(case, seed)
        }
    }
    let e = analyze(&base, &d, &Broken, &Unobserved).expect_err("an invalid run stops the search");
    assert!(e.to_string().contains("surface_energy_j_m2"), "{e}");
}

/// The screen of a mechanism at 16 steps (θ = ±16 moves γ by ±1.2 J/m² at the extreme
/// moistures, into the columns above γ = 1.6) measures nothing, and the analysis still finds the
/// hidden moisture cohesion from the signature and the 4-step screens.
#[test]
fn screens_where_no_heap_forms_are_skipped() {
    let base = toy_model("[analysis]\ncandidates = []");
    let sim = ColumnsAbove::new(1.6, false);
    let d = synthesize(
        &truth_with(&base, "moisture_cohesion", 4.0),
        &Plan::parse(FOUR_MOISTURES).unwrap(),
        &parse_noise("angle_deg=0.3").unwrap(),
        5,
        &sim,
    )
    .unwrap();
    let before = sim.columns();
    let r = analyze(&base, &d, &sim, &Unobserved).unwrap_or_else(|e| panic!("{e}"));
    assert!(sim.columns() > before, "no screen reached the columns");
    assert_found(&r, "moisture_cohesion", 4.0);
}
