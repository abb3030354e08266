//! The gap analysis on the real lab simulator (`LabSimulator` → `lab::run_experiment`): an effect
//! is hidden in synthetic data made with `synth` from a truth model (baseline + one mechanism,
//! plus measurement noise), the analysis gets only the baseline, and must find it (docs/gap.md, "Tests").
//!
//! Tensile tests use `configs/gap_tensile_tiny.toml` (20 × 8 mm strip at h = 4, 60 particles,
//! ~0.1–0.2 s per simulation, deterministic strip; see that file for why) and the plan
//! `configs/gap_tensile_plan.toml` (machine and transverse direction at 5 mm/s, machine direction
//! at 50 mm/s): plasticity found, negative control at three seeds, a confounded case. Sized for
//! CI (a few hundred simulations of ~0.1–0.2 s each). Measured on the shared 2-core machine (load
//! 5–6, 2026-12-16): plasticity named with ε_p = 0.2990 vs truth 0.3, held-out rmse 7.97 → 0.31
//! (noise 0.31), 150 s; negative control at seeds 1–3 adequate (lack-of-fit p = 0.138, 0.141,
//! 0.048), no cause, 73–106 s each; confounded case: viscosity and anisotropy reported confounded,
//! no cause, the 50 mm/s pull suggested (separates them by 196 sd), 129 s. Two fixes made these
//! pass: every refit also starts from the calibrated baseline (from the recalibrated one alone
//! Levenberg–Marquardt stalled in the stiffness compensation at ε_p = 0.243), and refitted
//! candidates with parallel projected signatures count as confounded.
//! Each test prints its named cause, recovered value, held-out errors and wall time
//! (`cargo test --release --test gap_lab -- --nocapture`).
//!
//! The mixture test (`soil_film_adhesion` at three film contents) is `#[ignore]`d: see its doc for
//! what it measured.

mod gap_common;

use demcal::gap::{Model, Report};
use gap_common::lab::{gap, read, synth};

const NOISE: &str = "peak_force_n=2%,tensile_distance_mm=2%,curve=2%";

fn tiny_model() -> Model {
    Model::parse(&read("configs/gap_tensile_tiny.toml"))
        .expect("configs/gap_tensile_tiny.toml parses")
}

/// The synthetic data set's seed: `default`, or `GAP_SYNTH_SEED` to repeat a study on other
/// data (how often a criterion holds across data sets, not on one draw).
fn synth_seed(default: u64) -> u64 {
    std::env::var("GAP_SYNTH_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn with(base: &Model, mech: &str, value: f64) -> Model {
    let mut t = base.clone();
    t.mechanism_values.insert(mech.into(), value);
    t
}

fn summary(name: &str, r: &Report, truth: Option<f64>, secs: f64) {
    let g = r.gain.as_ref();
    eprintln!(
        "[{name}] cause = {:?}, value = {:?} (truth {truth:?}), interval = {:?}, held-out rmse {:?} → {:?} (noise {:?}), \
         confounded_with = {:?}, simulations = {}, wall time {secs:.1} s\n  verdict: {}",
        r.cause.as_ref().map(|c| c.mechanism.as_str()),
        r.cause.as_ref().map(|c| c.value),
        r.cause.as_ref().map(|c| c.interval),
        g.map(|g| g.heldout_rmse_before),
        g.map(|g| g.heldout_rmse_after),
        g.map(|g| g.noise_sd),
        r.confounded_with,
        r.simulations,
        r.verdict
    );
    if std::env::var("GAP_DEBUG").is_ok() {
        let j = serde_json::json!({"d": r.discrepancy, "c": r.candidates, "refits": r.refits, "gain": r.gain});
        eprintln!("{}", serde_json::to_string_pretty(&j).unwrap_or_default());
    }
}

/// Plastic flow hidden in tensile curves: the truth film's bonds yield and flow up to a plastic
/// strain of 0.3 before breaking (peak force unchanged, strip stretches ~3.4 mm further on a
/// plateau). The brittle baseline is recalibrated (bond strength and stiffness) and still cannot
/// follow; the analysis must name `bond_plasticity` out of the five candidates, recover ε_p to
/// 15 %, and predict each held-out condition within 1.5× noise and ≥ 50 % better than the
/// recalibrated baseline.
#[test]
fn bond_plasticity_hidden_in_real_tensile_curves_is_found() {
    let base = tiny_model();
    let truth = 0.3;
    let data = synth(
        &with(&base, "bond_plasticity", truth),
        &read("configs/gap_tensile_plan.toml"),
        NOISE,
        7,
    );
    let (r, secs) = gap(&base, &data);
    summary("bond_plasticity", &r, Some(truth), secs);
    assert!(
        r.discrepancy.significant,
        "misfit not flagged: {}",
        r.discrepancy.summary
    );
    assert_eq!(
        r.candidates.len(),
        5,
        "all registered candidates are ranked"
    );
    let cause = r
        .cause
        .as_ref()
        .unwrap_or_else(|| panic!("no cause named: {}", r.verdict));
    assert_eq!(cause.mechanism, "bond_plasticity", "{}", r.verdict);
    assert!(
        (cause.value - truth).abs() <= 0.15 * truth,
        "ε_p = {} vs truth {truth}",
        cause.value
    );
    assert!(
        cause.interval[0] <= truth && truth <= cause.interval[1],
        "95 % interval {:?} misses {truth}",
        cause.interval
    );
    let g = r.gain.as_ref().expect("gain");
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
    let ext = r.extended_model.as_ref().expect("extended model");
    assert_eq!(ext["parent"], base.name.as_str());
    assert!(
        (ext["mechanism_values"]["bond_plasticity"]
            .as_f64()
            .unwrap_or(f64::NAN)
            - cause.value)
            .abs()
            < 1e-12
    );
    // The curve residual says where: the measured strip still carries force past the brittle break.
    let finding = r.discrepancy.by_measurement[0]
        .curve
        .as_ref()
        .and_then(|c| c.finding.clone())
        .unwrap_or_default();
    assert!(
        finding.contains("force_n") && finding.contains(" low "),
        "curve finding: {finding:?}"
    );
}

/// Data from the baseline itself (three synth seeds, i.e. three independent noise draws): no
/// cause may be named in any of them.
#[test]
fn negative_control_on_real_tensile_names_no_cause() {
    let base = tiny_model();
    let plan = read("configs/gap_tensile_plan.toml");
    for seed in [1, 2, 3] {
        let data = synth(&base, &plan, NOISE, seed);
        let (r, secs) = gap(&base, &data);
        summary(&format!("negative control seed {seed}"), &r, None, secs);
        assert!(
            r.cause.is_none(),
            "false alarm at seed {seed}: {}",
            r.verdict
        );
        assert!(r.extended_model.is_none());
    }
}

/// One condition (machine direction, 5 mm/s), peak force and tensile distance only, bond strength
/// not recalibrated: a film 15 % stronger along the machine direction (`film_anisotropy` hidden)
/// and a rate-dependent bond stress (`bond_viscosity`) both just raise the one peak force
/// measured — their signatures are parallel once the recalibrated stiffness takes up the
/// distance. The report must say confounded, name no cause, and suggest the measurement that
/// separates them (the transverse direction or the faster pull, offered as probes).
#[test]
fn confounded_mechanisms_on_real_tensile_are_reported_with_a_discriminating_measurement() {
    let mut base = tiny_model();
    base.parameters
        .get_mut("bond_strength")
        .expect("bond_strength")
        .calibrated = false;
    base.analysis.probe_conditions = vec![
        serde_json::from_value(serde_json::json!({"experiment": "tensile", "conditions": {"speed_mm_s": 5.0, "direction": "transverse"}}))
            .expect("probe"),
        serde_json::from_value(
            serde_json::json!({"experiment": "tensile", "conditions": {"speed_mm_s": 50.0, "speedup": 20.0, "direction": "machine"}}),
        )
        .expect("probe"),
    ];
    let plan = r#"
[[measurements]]
id = "md-5"
experiment = "tensile"
conditions = { speed_mm_s = 5.0, direction = "machine" }
replicates = 5
responses = ["peak_force_n", "tensile_distance_mm"]
"#;
    let data = synth(&with(&base, "film_anisotropy", 0.15), plan, NOISE, 9);
    let (r, secs) = gap(&base, &data);
    summary("confounded", &r, Some(0.15), secs);
    assert!(r.discrepancy.significant, "{}", r.discrepancy.summary);
    assert!(r.cause.is_none(), "{}", r.verdict);
    let mut named = vec![r.candidates[0].mechanism.clone()];
    named.extend(r.confounded_with.iter().cloned());
    assert!(
        named.iter().any(|m| m == "film_anisotropy") && named.iter().any(|m| m == "bond_viscosity"),
        "confounded set {named:?}: {}",
        r.verdict
    );
    let dm = r
        .discriminating_measurement
        .as_ref()
        .expect("a discriminating measurement");
    assert!(
        dm.conditions.get("direction") == Some(&serde_json::json!("transverse"))
            || dm.conditions.get("speed_mm_s") == Some(&serde_json::json!(50.0)),
        "{dm:?}"
    );
    assert!(dm.separation_sigma > 3.0, "{dm:?}");
}

/// `soil_film_adhesion` hidden in mixture angles at three film contents: none, 12 and 24 small
/// (10 × 20 mm) pieces in the one block of `configs/mixture_gap_tiny.toml`. The film-free heap is
/// the control that pins the soil's own parameter (its rolling friction, recalibrated), so only
/// an effect that grows with the film content is left to explain. Truth: soil–film JKR surface
/// energy 0.5 J/m² (baseline none); response: the heap's geometric angle (see the config); 256
/// measured replicates per condition, 8 analysis seeds, held-out phase on 128 seeds.
/// Run: `GAP_DEBUG=1 cargo test --release --test gap_lab -- --ignored soil_film_adhesion --nocapture`
/// (`GAP_CACHE=DIR` keeps and reuses the simulations, `GAP_SYNTH_SEED=N` draws other data).
///
/// Why this size: the fold that predicts the 24-piece heap from film-0 and film-12 extrapolates
/// (the 24-piece heap responds ~3 × as steeply to the adhesion), so it multiplies the noise of
/// the kept conditions' held-out residuals. A correct model's held-out rmse over the noise level
/// is ≈ √((M + S_h)/(M + S) · (1 + L̄)) (M the measured mean's variance, S and S_h the simulated
/// means' on the fitting and held-out seeds, L̄ the folds' mean leverage); a Monte Carlo of the
/// folds' expected errors puts a correct model's chance of failing the 1.5 × noise clause at 17 %
/// with 64 replicates and 64 held-out seeds (the previous design, which failed it by 5 % on this
/// data seed), 2.6 % with 256 and 128. `docs/gap.md` (Tests) has the response curves and every
/// earlier design's result.
///
/// Latest run (2026-12-17 14:21–16:37 UTC, synth seed 3, 11 284 simulations, 8 128 s on 2 cores):
/// passed. Misfit χ² 260 over 3 (p 3e-48), `soil_film_adhesion` 99.0 % of the misfit (others
/// 0 %), named **0.513 J/m²** vs truth 0.5, nested p 2.8e-30; held-out rmse 2.32 → **0.246**
/// (required ≤ 0.354 = 1.5 × noise; expected of a correct model 0.172). Per fold, measured /
/// predicted (expected sd): film-0 33.17 / 32.95° (0.29), film-12 40.34 / 40.37° (0.30), film-24
/// 42.05 / 40.63° (0.92). Not in CI.
#[test]
#[ignore = "mixture_repose study: hundreds of mixture simulations; run with -- --ignored soil_film_adhesion"]
fn soil_film_adhesion_hidden_in_real_mixture_angles_is_found() {
    let template: toml::Value =
        toml::from_str(&read("configs/mixture_gap_tiny.toml")).expect("mixture_gap_tiny parses");
    let mut model = Model::parse(
        r#"
name = "tiny mixture, no soil-film adhesion"
seeds = 8
[parameters.soil_rolling_friction]
paths = ["layers[0].soil.rolling_friction"]
value = 0.13
lower = 0.0
upper = 0.5
step = 0.02
[mechanisms.soil_film_adhesion]
paths = ["interactions.soil_film.surface_energy_j_m2"]
step = 0.25
upper = 4.0
[analysis]
heldout_seeds = 128
"#,
    )
    .expect("model parses");
    model.templates.insert(
        "mixture_repose".into(),
        serde_json::to_value(template).expect("json"),
    );
    let pieces = |s: u32, m: u32| serde_json::json!({"layers[0].pieces": {"small": s, "medium": m, "large": 0}});
    let plan = serde_json::json!({"measurements": [
        {"id": "film-0", "experiment": "mixture_repose", "conditions": pieces(0, 0), "replicates": 256, "responses": ["geometric_angle_deg"]},
        {"id": "film-12", "experiment": "mixture_repose", "conditions": pieces(12, 0), "replicates": 256, "responses": ["geometric_angle_deg"]},
        {"id": "film-24", "experiment": "mixture_repose", "conditions": pieces(24, 0), "replicates": 256, "responses": ["geometric_angle_deg"]},
    ]})
    .to_string();
    let truth = 0.5;
    let data = synth(
        &with(&model, "soil_film_adhesion", truth),
        &plan,
        "geometric_angle_deg=0.5",
        synth_seed(3),
    );
    let (r, secs) = gap(&model, &data);
    summary("soil_film_adhesion", &r, Some(truth), secs);
    assert!(r.discrepancy.significant, "{}", r.discrepancy.summary);
    let cause = r
        .cause
        .as_ref()
        .unwrap_or_else(|| panic!("no cause named: {}", r.verdict));
    assert_eq!(cause.mechanism, "soil_film_adhesion");
    assert!(
        (cause.value - truth).abs() <= 0.15 * truth,
        "γ_sf = {} vs truth {truth}",
        cause.value
    );
    let g = r.gain.as_ref().expect("gain");
    assert!(
        g.heldout_rmse_after <= 1.5 * g.noise_sd
            && g.heldout_rmse_after <= 0.5 * g.heldout_rmse_before,
        "{g:?}"
    );
}
