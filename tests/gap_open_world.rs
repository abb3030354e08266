//! Open-world extensions and the naming rules on the closed-form simulator (tests/gap_common):
//! twins whose truth no registered mechanism models, which the analysis must describe as a law
//! of a calibrated parameter in a measured covariate (of the right shape), and false-attribution
//! checks: nothing whose interval includes zero, or whose refit did not converge, is named
//! (docs/gap.md, "Naming" and "Open-world extensions").

mod gap_common;

use demcal::gap::naming::{MIN_HELDOUT_GAIN, MIN_SHARE};
use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{
    GapError, MeasurementsFile, Model, Report, SimCase, SimOutput, Simulator, Unobserved, analyze,
};
use gap_common::{Toy, toy_model};

/// The toy with the soil's surface energy 0.4 J/m² higher below 50 mm depth: the dry top
/// layer is the odd one out, as in the paper's per-layer calibration of the Korla soil.
struct DepthStep;

impl Simulator for DepthStep {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let depth = case
            .conditions
            .get("depth_mm")
            .and_then(demcal::gap::measurements::numeric_covariate)
            .unwrap_or(0.0);
        let mut params = case.parameters.clone();
        if depth > 50.0
            && let Some(g) = params.get_mut("surface_energy")
        {
            *g += 0.4;
        }
        Toy.simulate(
            &SimCase {
                parameters: &params,
                ..*case
            },
            seed,
        )
    }
}

/// The toy strip with a strength that rises with the pull speed, σ(v) = σ (1 + 0.1 ln(v / 5 mm/s)):
/// a rate-dependent strength, which no registered mechanism of this analysis models (the toy's
/// `bond_viscosity` is left out of the candidates).
struct RateStrength;

impl Simulator for RateStrength {
    fn simulate(&self, case: &SimCase, seed: u64) -> Result<SimOutput, GapError> {
        let speed = case
            .conditions
            .get("speed_mm_s")
            .and_then(demcal::gap::measurements::numeric_covariate)
            .unwrap_or(5.0);
        let mut params = case.parameters.clone();
        if let Some(s) = params.get_mut("bond_strength") {
            *s *= 1.0 + 0.1 * (speed / 5.0).ln();
        }
        Toy.simulate(
            &SimCase {
                parameters: &params,
                ..*case
            },
            seed,
        )
    }
}

/// Four plough layers, each with its depth and its layer name (the same covariate twice: the
/// laws must use it once).
const FOUR_LAYERS: &str = r#"
[[measurements]]
experiment = "repose"
conditions = { layer = "0-50", depth_mm = 25 }
replicates = 4
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { layer = "50-100", depth_mm = 75 }
replicates = 4
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { layer = "100-150", depth_mm = 125 }
replicates = 4
responses = ["angle_deg"]
[[measurements]]
experiment = "repose"
conditions = { layer = "150-200", depth_mm = 175 }
replicates = 4
responses = ["angle_deg"]
"#;

/// Three speeds × two directions, 40-point curves.
fn three_speeds() -> String {
    let mut s = String::new();
    for v in [1, 5, 50] {
        for d in ["md", "td"] {
            s.push_str(&format!(
                "[[measurements]]\nexperiment = \"tensile\"\nconditions = {{ speed_mm_s = {v}, direction = \"{d}\" }}\n\
                 responses = [\"peak_force_n\", \"tensile_distance_mm\"]\ncurve_points = 40\n"
            ));
        }
    }
    s
}

fn synth(
    truth: &Model,
    plan: &str,
    noise: &str,
    seed: u64,
    sim: &dyn Simulator,
) -> MeasurementsFile {
    synthesize(
        truth,
        &Plan::parse(plan).expect("plan parses"),
        &parse_noise(noise).expect("noise parses"),
        seed,
        sim,
    )
    .expect("synth runs")
}

/// Every naming rule, on whatever the report names: a named cause's interval excludes 0, it
/// explains at least [`MIN_SHARE`] of the misfit, its held-out rmse falls by at least
/// [`MIN_HELDOUT_GAIN`] × the noise level, its refit converged; and no candidate whose refit
/// interval includes 0 or whose refit did not converge is the cause. Likewise for the laws.
fn assert_no_false_attribution(r: &Report) {
    if let Some(c) = &r.cause {
        assert!(
            c.interval[0] > 0.0 || c.interval[1] < 0.0,
            "named with an interval on zero: {}",
            r.verdict
        );
        assert!(c.explained_fraction >= MIN_SHARE, "{}", r.verdict);
        let g = r.gain.as_ref().expect("a cause has a gain");
        assert!(
            g.heldout_rmse_before - g.heldout_rmse_after >= MIN_HELDOUT_GAIN * g.noise_sd,
            "{}",
            r.verdict
        );
        for cand in &r.candidates {
            if let Some(f) = &cand.refit
                && cand.mechanism == c.mechanism
            {
                assert!(f.converged, "named a refit that did not converge");
            }
        }
    }
    if let Some(ow) = &r.open_world {
        for l in &ow.laws {
            if l.standing.named() {
                assert!(
                    l.converged && (l.interval[0] > 0.0 || l.interval[1] < 0.0),
                    "{l:?}"
                );
                assert!(l.explained_fraction >= MIN_SHARE, "{l:?}");
            }
        }
    }
}

fn debug(r: &Report) {
    if std::env::var("GAP_DEBUG").is_ok() {
        eprintln!("{}", r.verdict);
        if let Some(ow) = &r.open_world {
            for l in &ow.laws {
                eprintln!(
                    "  {:<48} θ {:>9.4} [{:>9.4}, {:>9.4}] share {:>5.1} % p {:.1e} held-out {:.3} (exp {:.3}) {:?} {:?}",
                    l.label,
                    l.value,
                    l.interval[0],
                    l.interval[1],
                    100.0 * l.explained_fraction,
                    l.p_value,
                    l.heldout_rmse,
                    l.heldout_expected_rmse,
                    l.standing,
                    l.unmet
                );
            }
            for f in &ow.free {
                eprintln!(
                    "  free {} per {}: share {:.1} % held-out {:.3}",
                    f.parameter,
                    f.covariate,
                    100.0 * f.explained_fraction,
                    f.heldout_rmse
                );
            }
        }
    }
}

/// A hidden step of the surface energy at 50 mm depth, which no registered mechanism matches
/// (the data carry no moisture, so `moisture_cohesion` acts on nothing): the analysis names no
/// registered cause and describes the misfit as a step of `surface_energy` at depth_mm > 50,
/// with an interval that holds the truth, 0.4 J/m², and that the data tell apart from a
/// linear law.
#[test]
fn a_hidden_depth_step_is_described_as_a_step() {
    let base = toy_model("");
    let d = synth(&base, FOUR_LAYERS, "angle_deg=0.3", 21, &DepthStep);
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    debug(&r);
    assert_no_false_attribution(&r);
    assert!(r.discrepancy.significant, "{}", r.discrepancy.summary);
    assert!(r.cause.is_none(), "{}", r.verdict);
    let ow = r.open_world.as_ref().expect("open-world laws are tested");
    let best = ow
        .laws
        .iter()
        .find(|l| Some(&l.label) == ow.best.as_ref())
        .unwrap_or_else(|| panic!("no law named: {}", ow.verdict));
    assert_eq!(best.parameter, "surface_energy");
    assert_eq!(
        best.covariate, "depth_mm",
        "the layer name repeats the depth"
    );
    assert_eq!(
        best.label, "surface_energy step at depth_mm > 50",
        "{}",
        ow.verdict
    );
    assert!(
        best.interval[0] <= 0.4 && 0.4 <= best.interval[1] && best.interval[0] > 0.0,
        "θ = {} [{}, {}] vs truth 0.4",
        best.value,
        best.interval[0],
        best.interval[1]
    );
    assert!((best.value - 0.4).abs() < 0.06, "θ = {}", best.value);
    assert!(
        !ow.indistinguishable.iter().any(|l| l.contains("linear")),
        "a step and a line are separable here: {:?}",
        ow.indistinguishable
    );
    let linear = ow.laws.iter().find(|l| l.law.shape() == "linear").unwrap();
    assert!(
        linear.sse > best.sse + 3.84,
        "{} vs {}",
        linear.sse,
        best.sse
    );
    // The upper bound: a free surface energy per depth fits at least as well as any law.
    let free = ow
        .free
        .iter()
        .find(|f| f.parameter == "surface_energy" && f.covariate == "depth_mm")
        .expect("a per-depth free surface energy");
    assert_eq!(free.values.len(), 4);
    assert!(
        free.sse <= best.sse + 1e-6 * best.sse.max(1.0),
        "{} vs {}",
        free.sse,
        best.sse
    );
    assert!(r.verdict.contains("Open world"), "{}", r.verdict);
    // "moisture" is not what these data measure: the verdict proposes measuring it.
    assert!(
        ow.verdict.contains("moisture at each depth_mm value"),
        "{}",
        ow.verdict
    );
}

/// A strength that rises with the pull speed, no registered mechanism modelling it: plasticity
/// (the issue's false cause on such a twin) is not named, and the open-world search finds a law
/// of `bond_strength` in `speed_mm_s`, log-linear (or a shape the data cannot tell from it),
/// with the truth's θ = 0.2 N per unit ln(speed) in its interval.
#[test]
fn a_speed_dependent_strength_is_found_as_a_law_in_speed() {
    let mut base = toy_model("");
    base.analysis.candidates = vec![
        "bond_plasticity".into(),
        "film_anisotropy".into(),
        "soil_film_adhesion".into(),
        "moisture_cohesion".into(),
    ];
    let plan = three_speeds();
    let d = synth(&base, &plan, gap_common::TENSILE_NOISE, 13, &RateStrength);
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    debug(&r);
    assert_no_false_attribution(&r);
    assert!(r.discrepancy.significant, "{}", r.discrepancy.summary);
    assert!(
        r.cause
            .as_ref()
            .is_none_or(|c| c.mechanism != "bond_plasticity"),
        "plasticity named: {}",
        r.verdict
    );
    let ow = r.open_world.as_ref().expect("open-world laws are tested");
    let best = ow
        .laws
        .iter()
        .find(|l| Some(&l.label) == ow.best.as_ref())
        .unwrap_or_else(|| panic!("no law named: {}", ow.verdict));
    assert_eq!(
        (best.parameter.as_str(), best.covariate.as_str()),
        ("bond_strength", "speed_mm_s"),
        "{}",
        ow.verdict
    );
    let log = ow
        .laws
        .iter()
        .find(|l| l.label == "bond_strength log-linear in speed_mm_s")
        .expect("a log-linear law in speed");
    assert!(
        best.label == log.label || ow.indistinguishable.contains(&log.label),
        "best {} and the log law not among its equals {:?}",
        best.label,
        ow.indistinguishable
    );
    assert!(
        log.interval[0] <= 0.2 && 0.2 <= log.interval[1],
        "log law θ = {} [{}, {}] vs truth 0.2",
        log.value,
        log.interval[0],
        log.interval[1]
    );
}

/// The negative controls of the registered analysis with the open world on: data from the
/// baseline itself name nothing, registered or generic, on four synthetic draws of each plan.
#[test]
fn negative_controls_name_no_law() {
    let base = toy_model("");
    let plan = three_speeds();
    for seed in 1..=4 {
        for (plan, noise) in [
            (FOUR_LAYERS, "angle_deg=0.3"),
            (plan.as_str(), gap_common::TENSILE_NOISE),
        ] {
            let d = synth(&base, plan, noise, seed, &Toy);
            let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
            assert_no_false_attribution(&r);
            assert!(r.cause.is_none(), "seed {seed}: {}", r.verdict);
            assert!(
                r.open_world.as_ref().is_none_or(|o| o.best.is_none()),
                "seed {seed}: {}",
                r.verdict
            );
        }
    }
}

/// A refit cut off after one iteration, far from the truth: it is flagged as not converged,
/// never named (neither complete nor partial), and the verdict says so.
#[test]
fn a_refit_that_did_not_converge_is_flagged_and_not_named() {
    let mut base = toy_model("");
    base.analysis.refit_iterations = 1;
    base.analysis.open_world = false;
    let mut truth = base.clone();
    truth.mechanism_values.insert("bond_plasticity".into(), 0.2);
    let d = synth(
        &truth,
        gap_common::TENSILE_PLAN,
        gap_common::TENSILE_NOISE,
        7,
        &Toy,
    );
    let r = analyze(&base, &d, &Toy, &Unobserved).unwrap();
    debug(&r);
    assert_no_false_attribution(&r);
    let unconverged = r.refits.iter().any(|f| !f.converged);
    assert!(
        unconverged,
        "every one-iteration refit converged: {:?}",
        r.refits
            .iter()
            .map(|f| (f.sse, f.predicted_decrease))
            .collect::<Vec<_>>()
    );
    // Measured: χ² 1823.8 over 48 with a Gauss–Newton promise of 1218.2.
    assert!(r.cause.is_none(), "{}", r.verdict);
    assert!(r.verdict.contains("did not converge"), "{}", r.verdict);
}
