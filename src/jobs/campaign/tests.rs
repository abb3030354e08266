//! The campaign state machine on synthetic responses (no DEM, no store): every transition goes
//! through [`next_step`] exactly as the driver applies it, with each new run "measured" by a
//! function of its settings and seed.

use super::*;
use crate::jobs::campaign::state::EndedBy;
use crate::store::{JobFailure, JobStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What a synthetic run gives: an angle, or a pour that formed no heap.
type Outcome = Result<f64, &'static str>;

fn plan_json(extra: Value) -> CampaignPlan {
    let mut v = json!({
        "name": "t",
        "template": {"experiment": "repose",
                     "soil": {"surface_energy_j_m2": 0.0, "restitution": 0.3, "rolling_friction": 0.15}},
        "factors": [{"name": "surface_energy_j_m2", "path": "/soil/surface_energy_j_m2"},
                    {"name": "restitution", "path": "/soil/restitution"},
                    {"name": "rolling_friction", "path": "/soil/rolling_friction"}],
        "responses": [{"name": "angle_deg", "target": 44.42, "tolerance": 1.0}],
        "steepest": {"start": [0.0, 0.15, 0.15], "step": [0.6, 0.12, -0.02], "points": 4},
        "box_behnken": {"centre_points": 3},
    });
    if let (Some(o), Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
    serde_json::from_value(v).expect("plan")
}

fn campaign_row(c: &NewCampaign) -> CampaignRow {
    CampaignRow {
        id: c.id.clone(),
        name: c.name.clone(),
        kind: c.kind.clone(),
        status: CampaignStatus::Running,
        stage: c.stage,
        plan: c.plan.clone(),
        state: c.state.clone(),
        error: None,
        request_hash: String::new(),
        created_at: 0,
        updated_at: 0,
        finished_at: None,
    }
}

fn measure(id: i64, r: &NewDoeRun, f: &dyn Fn(&[f64], u64) -> Outcome) -> DoeRunRow {
    let out = f(&r.actual, r.seed);
    DoeRunRow {
        id,
        stage: r.stage,
        run_order: r.run_order,
        label: r.label.clone(),
        coded: r.coded.clone(),
        actual: r.actual.clone(),
        seed: r.seed,
        job_id: r.job.id.clone(),
        job_status: if out.is_ok() {
            JobStatus::Succeeded
        } else {
            JobStatus::Failed
        },
        job_error: out
            .err()
            .map(|c| format!("no heap formed (seed {}): {c}", r.seed)),
        job_failure: out.err().map(|c| JobFailure::NoHeap {
            seed: r.seed,
            causes: c.into(),
        }),
        responses: None,
        result: out.ok().map(|a| json!({"angle_deg": a, "seed": r.seed})),
    }
}

/// Run a campaign to its end on a synthetic experiment; surface energy below 0 is refused as the
/// real repose spec refuses it.
fn simulate(
    plan: &CampaignPlan,
    f: &dyn Fn(&[f64], u64) -> Outcome,
) -> (CampaignRow, Vec<DoeRunRow>) {
    let check = |spec: &Value| -> Result<(), String> {
        match spec
            .pointer("/soil/surface_energy_j_m2")
            .and_then(Value::as_f64)
        {
            Some(g) if g < 0.0 => Err("soil.surface_energy_j_m2: must be >= 0".into()),
            _ => Ok(()),
        }
    };
    let (c, first) = new_campaign(plan, None, String::new()).expect("campaign");
    let mut row = campaign_row(&c);
    let mut runs: Vec<DoeRunRow> = Vec::new();
    for r in &first {
        runs.push(measure(runs.len() as i64, r, f));
    }
    for _ in 0..500 {
        let Some(a) = next_step(&row, plan, &runs, &check) else {
            panic!(
                "campaign waits with every run finished (stage {:?})",
                row.stage
            );
        };
        for (id, v) in &a.responses {
            if let Some(r) = runs.iter_mut().find(|r| r.id == *id) {
                r.responses = Some(v.clone());
            }
        }
        row.stage = a.to_stage;
        row.status = a.status;
        row.state = a.state.clone();
        row.error = a.error.clone();
        for r in &a.new_runs {
            assert!(
                !runs
                    .iter()
                    .any(|q| q.stage == r.stage && q.run_order == r.run_order),
                "run order {} of {:?} made twice",
                r.run_order,
                r.stage
            );
            runs.push(measure(runs.len() as i64, r, f));
        }
        if a.status != CampaignStatus::Running {
            return (row, runs);
        }
    }
    panic!("campaign did not end in 500 transitions");
}

/// A steep response: a sigmoid in surface energy that climbs 20° over ~0.3 J/m² (the cohesive
/// step of the paper's path, docs/repose.md), weak effects of the other two factors, seed noise
/// of sd 1.5° (the measured seed sd at γ ≤ 0.6).
fn cliff(x: &[f64], seed: u64) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let noise: f64 = (0..12).map(|_| rng.r#gen::<f64>()).sum::<f64>() - 6.0;
    let mean = 35.0 + 20.0 / (1.0 + (-(x[0] - 0.25) / 0.06).exp()) + 4.0 * (x[1] - 0.3)
        - 20.0 * (x[2] - 0.13);
    Ok(mean + 1.5 * noise)
}

fn cliff_mean(x: &[f64]) -> f64 {
    35.0 + 20.0 / (1.0 + (-(x[0] - 0.25) / 0.06).exp()) + 4.0 * (x[1] - 0.3) - 20.0 * (x[2] - 0.13)
}

fn state_of(row: &CampaignRow) -> CampaignState {
    CampaignState::parse(&row.id, &row.state).expect("state")
}

/// The paper's one-shot design misses a cliff; the sequential stage meets the target and
/// verifies it on 10 fresh seeds, for every campaign seed tried.
#[test]
fn the_one_shot_design_misses_a_cliff_and_the_sequential_stage_converges() {
    let mut one_shot_misses = 0;
    for seed in 1..=10u64 {
        let one_shot = plan_json(json!({"seed": seed, "sequential": {"enabled": false}}));
        let (row, _) = simulate(&one_shot, &cliff);
        assert_eq!(row.status, CampaignStatus::Succeeded, "{:?}", row.error);
        let st = state_of(&row);
        let opt = st.optimum.clone().expect("optimum");
        let one_shot_truth = cliff_mean(&opt.actual);
        if (one_shot_truth - 44.42).abs() > 1.0 {
            one_shot_misses += 1;
        }

        let plan = plan_json(json!({"seed": seed}));
        let (row, runs) = simulate(&plan, &cliff);
        assert_eq!(
            row.status,
            CampaignStatus::Succeeded,
            "seed {seed}: {:?}",
            row.error
        );
        let st = state_of(&row);
        let s = &st.sequential[0];
        let o = s.outcome.as_ref().expect("outcome");
        assert_eq!(o.ended_by, EndedBy::Verified, "seed {seed}: {s:?}");
        let v = o.verification.as_ref().expect("verification");
        assert!(v.n >= 10 && v.passed);
        // The verified setting's true mean is within the tolerance of the target.
        let truth = cliff_mean(&o.actual);
        assert!(
            (truth - 44.42).abs() < 1.0,
            "seed {seed}: true mean {truth} at {:?}",
            o.actual
        );
        assert!(o.runs_used <= 40);
        eprintln!(
            "seed {seed}: one-shot optimum true mean {one_shot_truth:.2}; sequential: {} rounds, \
             {} runs, verified mean {:.2} CI [{:.2}, {:.2}], true mean {truth:.2} at γ {:.4}",
            s.rounds.len(),
            o.runs_used,
            v.mean,
            v.ci[0],
            v.ci[1],
            o.actual[0]
        );
        assert!(runs.len() <= 4 + 15 + 40);
        assert_eq!(s.factor, "surface_energy_j_m2");
    }
    assert!(
        one_shot_misses >= 7,
        "the one-shot optimum should miss the cliff by > 1° on most seeds: {one_shot_misses}/10"
    );
}

/// Four targets share the path and the design, and each is verified.
#[test]
fn several_targets_share_one_design_and_each_is_verified() {
    let plan = plan_json(json!({"targets": [
        {"name": "0-50", "value": 44.42}, {"name": "50-100", "value": 45.84},
        {"name": "100-150", "value": 47.90}, {"name": "150-200", "value": 49.72}]}));
    let (row, runs) = simulate(&plan, &cliff);
    assert_eq!(row.status, CampaignStatus::Succeeded, "{:?}", row.error);
    let st = state_of(&row);
    assert_eq!(st.sequential.len(), 4);
    for s in &st.sequential {
        let o = s.outcome.as_ref().expect("outcome");
        assert_eq!(o.ended_by, EndedBy::Verified, "{}: {:?}", s.name, s.rounds);
        assert!((cliff_mean(&o.actual) - s.search.target).abs() < 1.0);
    }
    assert_eq!(
        runs.iter()
            .filter(|r| r.stage == DoeStage::BoxBehnken)
            .count(),
        15
    );
}

/// Columns at high cohesion: a pour that stands is poured again on a new seed; a point where
/// every pour stands is infeasible, recorded with its causes, and the search keeps below it.
#[test]
fn no_heap_pours_are_replaced_and_a_point_where_all_fail_is_infeasible() {
    let columns = |x: &[f64], seed: u64| -> Outcome {
        if x[0] > 1.0 || (x[0] > 0.5 && seed.is_multiple_of(3)) {
            Err("standing column")
        } else {
            cliff(x, seed)
        }
    };
    let plan = plan_json(json!({}));
    let (row, runs) = simulate(&plan, &columns);
    assert_eq!(row.status, CampaignStatus::Succeeded, "{:?}", row.error);
    let st = state_of(&row);
    assert!(!st.replacements.is_empty(), "some pours stood as columns");
    // Path point 3 (γ = 1.2) and the design's γ = 1.2 edge stand on every pour: infeasible.
    assert!(
        st.infeasible
            .iter()
            .any(|p| p.stage == DoeStage::Steepest && p.actual[0] > 1.0 && p.pours == 4),
        "{:?}",
        st.infeasible
    );
    assert!(
        st.infeasible
            .iter()
            .all(|p| p.causes.iter().all(|c| c == "standing column"))
    );
    let replaced: Vec<&DoeRunRow> = runs
        .iter()
        .filter(|r| r.label.contains("replacement pour"))
        .collect();
    assert!(replaced.iter().all(|r| r.seed != 0));
    let o = st.sequential[0].outcome.as_ref().expect("outcome");
    assert_eq!(o.ended_by, EndedBy::Verified, "{:#?}", st.sequential[0]);
    // The default stops nothing; `no_heap = "stop"` fails at the first column, naming it.
    let stop = plan_json(json!({"no_heap": "stop"}));
    let (row, _) = simulate(&stop, &columns);
    assert_eq!(row.status, CampaignStatus::Failed);
    assert!(
        row.error
            .as_deref()
            .is_some_and(|e| e.contains("standing column")),
        "{:?}",
        row.error
    );
}

/// The failure kind decides, not the text: an engine failure whose message happens to contain
/// "no heap formed" still fails the campaign, and a typed no-heap failure is replaced.
#[test]
fn the_typed_failure_reason_decides_what_a_campaign_does() {
    let plan = plan_json(json!({}));
    let (c, first) = new_campaign(&plan, None, String::new()).expect("campaign");
    let row = campaign_row(&c);
    let ok = |_: &Value| Ok(());
    let mut runs: Vec<DoeRunRow> = first
        .iter()
        .enumerate()
        .map(|(i, r)| measure(i as i64, r, &cliff))
        .collect();
    runs[1].job_status = JobStatus::Failed;
    runs[1].result = None;
    runs[1].job_error = Some("simulation diverged at particle 3, step 10 (no heap formed)".into());
    runs[1].job_failure = Some(JobFailure::Engine);
    let a = next_step(&row, &plan, &runs, &ok).expect("advance");
    assert_eq!(a.status, CampaignStatus::Failed);
    runs[1].job_failure = Some(JobFailure::NoHeap {
        seed: 2,
        causes: "lumpy heap".into(),
    });
    let a = next_step(&row, &plan, &runs, &ok).expect("advance");
    assert_eq!(a.status, CampaignStatus::Running);
    assert_eq!(a.new_runs.len(), 1);
    assert_eq!(a.new_runs[0].run_order, 4);
    assert_eq!(a.new_runs[0].actual, runs[1].actual);
    assert_ne!(a.new_runs[0].seed, runs[1].seed);
    let st: CampaignState = serde_json::from_value(a.state).expect("state");
    assert_eq!(st.replacements[0].replaces, 1);
    assert_eq!(st.no_heap_runs[0].causes, "lumpy heap");
}

/// A target no setting within the bounds reaches ends `unreachable` or `budget`, never verified,
/// and stores no parameter set.
#[test]
fn a_target_out_of_reach_ends_without_a_verified_set() {
    let plan =
        plan_json(json!({"responses": [{"name": "angle_deg", "target": 80.0, "tolerance": 1.0}]}));
    let (row, _) = simulate(&plan, &cliff);
    assert_eq!(row.status, CampaignStatus::Succeeded, "{:?}", row.error);
    let st = state_of(&row);
    let o = st.sequential[0].outcome.as_ref().expect("outcome");
    assert!(
        matches!(o.ended_by, EndedBy::Unreachable | EndedBy::Budget),
        "{o:?}"
    );
}

/// The response the Korla campaign met on the real heap (docs/perf/campaign.md, 2026-12-25):
/// along γ with the other factors at the shared optimum it climbs from 38° to 48° within
/// 0.1 J/m², then rises only ~2.5° per J/m² under a seed sd of 1.7°. Three targets sit on the
/// climb, the fourth (49.72°) on the plateau.
fn korla_line(x: &[f64], seed: u64) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6b6f);
    let noise: f64 = (0..12).map(|_| rng.r#gen::<f64>()).sum::<f64>() - 6.0;
    Ok(korla_line_mean(x) + 1.7 * noise)
}

fn korla_line_mean(x: &[f64]) -> f64 {
    38.0 + 10.5 * (1.0 - (-x[0].max(0.0) / 0.035).exp()) + 2.5 * x[0] + 4.0 * (x[1] - 0.27)
        - 20.0 * (x[2] - 0.13)
}

/// A climb and a noisy plateau on one line: every target is verified within the budget. Before
/// the bracket was read from a monotone fit, the plateau's noisy means left two of the four
/// targets without a bracket, probing one setting until the budget ran out (the real run).
#[test]
fn a_climb_then_a_noisy_plateau_verifies_every_target() {
    let mut verified = 0;
    let mut total = 0;
    for seed in [1u64, 2, 3, 4, 5] {
        let plan = plan_json(json!({
            "seed": seed,
            "steepest": {"start": [0.0, 0.15, 0.15], "step": [0.6, 0.12, -0.02], "points": 6},
            "box_behnken": {"centre_points": 5},
            "sequential": {"max_runs": 60},
            "responses": [{"name": "angle_deg", "target": 46.97, "tolerance": 1.0}],
            "targets": [
                {"name": "0-50", "value": 44.42}, {"name": "50-100", "value": 45.84},
                {"name": "100-150", "value": 47.90}, {"name": "150-200", "value": 49.72}]}));
        let (row, _) = simulate(&plan, &korla_line);
        assert_eq!(row.status, CampaignStatus::Succeeded, "{:?}", row.error);
        let st = state_of(&row);
        for s in &st.sequential {
            total += 1;
            let o = s.outcome.as_ref().expect("outcome");
            let truth = korla_line_mean(&o.actual);
            eprintln!(
                "seed {seed} {}: {:?} after {} runs at γ {:.4}, true mean {truth:.2}, verified {:?}",
                s.name,
                o.ended_by,
                o.runs_used,
                o.actual[0],
                o.verification.as_ref().map(|v| (v.mean, v.ci))
            );
            if o.ended_by != EndedBy::Verified {
                for r in &s.rounds {
                    eprintln!(
                        "    {:?} t {:.4} verification {:?}",
                        r.kind,
                        r.t,
                        r.verification.as_ref().map(|v| v.mean)
                    );
                }
                if let Some(p) = &s.proposal {
                    eprintln!(
                        "    proposal next {:.4} bracket {:?} slope {:.1} {:?} hw {:?} ready {}",
                        p.next, p.bracket, p.slope, p.slope_source, p.half_width_at_next, p.ready
                    );
                    for q in &p.probes {
                        eprintln!("      probe t {:.4} n {} mean {:.2}", q.t, q.n, q.mean);
                    }
                }
            }
            if o.ended_by == EndedBy::Verified {
                verified += 1;
                assert!(
                    (truth - s.search.target).abs() < 1.5,
                    "seed {seed} {}: verified where the true mean is {truth}",
                    s.name
                );
            }
        }
    }
    // A verification of 10 seeds at a setting whose true mean is on target passes with
    // probability ~0.9 (both criteria), and a search gets up to two or three of them.
    assert!(verified >= 18, "verified {verified} of {total}");
}
