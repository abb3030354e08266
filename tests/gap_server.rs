//! The `gap` job kind over real HTTP (docs/gap.md, "Server: the gap job kind"):
//! a gap job is submitted, polled and fetched; its result is the report, `plot.svg` is the report
//! SVG, `GET /jobs/{id}/report` is the HTML report page, and when a cause is named the baseline
//! and the extended parameter set are stored with lineage baseline → extended
//! (`GET /parameter-sets/{id}` shows the chain). Bad specs are refused with the field named (422).
//!
//! In CI the job runs the real gap pipeline (`jobs::GapKind::with_simulator`: spec parsing,
//! analysis, lineage storage in the kind's `on_success`, report page) on the closed-form
//! simulator of tests/gap_common
//! (seconds), with the four-condition tensile plan of tests/gap_statistics.rs: bond plasticity
//! hidden at ε_p = 0.2 must be named and recovered within 15 %, and data from the baseline itself
//! must name no cause and store no parameter set. The same over the real lab simulator
//! (configs/gap_tensile_tiny.toml on the three-condition plan configs/gap_tensile_plan.toml,
//! a few hundred strip simulations) is `#[ignore]`d:
//!
//! ```text
//! cargo test --release --test gap_server -- --ignored --nocapture
//! ```

mod gap_common;
mod server_common;

use std::time::Duration;

use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::gap::{LabSimulator, Model, Simulator};
use demcal::jobs::GapKind;
use gap_common::{Toy, toy_model};
use serde_json::{Value, json};
use server_common::{TestServer, test_config, test_registry};

fn synth_json(truth: &Model, plan: &str, seed: u64, sim: &dyn Simulator) -> Value {
    let plan = Plan::parse(plan).expect("plan");
    let noise = parse_noise(gap_common::TENSILE_NOISE).expect("noise");
    serde_json::to_value(synthesize(truth, &plan, &noise, seed, sim).expect("synth")).expect("json")
}

fn with(base: &Model, mech: &str, value: f64) -> Model {
    let mut t = base.clone();
    t.mechanism_values.insert(mech.into(), value);
    t
}

/// The standard server kinds with `gap` running on the closed-form simulator.
async fn toy_server() -> (TestServer, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("tempdir");
    let registry = test_registry().with(GapKind::with_simulator(std::sync::Arc::new(Toy)));
    let s = TestServer::start_with(test_config(&dir.path().join("demcal.db")), registry).await;
    (s, dir)
}

/// [`Toy`] at 30 ms per simulation, so that an analysis lasts long enough to be cancelled.
struct SlowToy;

impl Simulator for SlowToy {
    fn simulate(
        &self,
        case: &demcal::gap::SimCase,
        seed: u64,
    ) -> Result<demcal::gap::SimOutput, demcal::gap::GapError> {
        std::thread::sleep(Duration::from_millis(30));
        Toy.simulate(case, seed)
    }
}

async fn html(s: &TestServer, path: &str) -> (u16, String, String) {
    let r = s.client.get(s.url(path)).send().await.expect("get");
    let code = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    (code, ct, r.text().await.expect("body"))
}

/// Submit a gap job, wait for it, return (id, result).
async fn run_gap(
    s: &TestServer,
    model: Value,
    measurements: Value,
    timeout: Duration,
) -> (String, Value) {
    let (code, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "gap", "spec": {"model": model, "measurements": measurements}}),
        )
        .await;
    assert_eq!(code, 201, "{job}");
    assert_eq!(
        job["links"]["report"],
        format!("/api/v1/jobs/{}/report", job["id"].as_str().unwrap())
    );
    let id = job["id"].as_str().expect("id").to_string();
    let done = s.wait_job(&id, timeout).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let (code, r) = s.get(&format!("/api/v1/jobs/{id}/result")).await;
    assert_eq!(code, 200, "{r}");
    (id, r)
}

/// The stored lineage of a named cause: the extended set's parent is the baseline, its
/// mechanism value is the reported one, and the baseline carries no mechanism.
async fn assert_lineage(s: &TestServer, r: &Value, mech: &str, baseline_name: &str) -> (i64, i64) {
    let value = r["cause"]["value"].as_f64().expect("cause value");
    let (bid, eid) = (
        r["parameter_sets"]["baseline_id"]
            .as_i64()
            .expect("baseline id"),
        r["parameter_sets"]["extended_id"]
            .as_i64()
            .expect("extended id"),
    );
    assert_ne!(bid, eid);
    let (code, ext) = s.get(&format!("/api/v1/parameter-sets/{eid}")).await;
    assert_eq!(code, 200, "{ext}");
    assert_eq!(ext["parent_id"], bid);
    assert_eq!(ext["source"], "gap");
    let stored = ext["params"]["mechanism_values"][mech]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!(
        (stored - value).abs() < 1e-12,
        "stored {mech} = {stored} vs reported {value}"
    );
    let chain: Vec<i64> = ext["lineage"]
        .as_array()
        .expect("lineage")
        .iter()
        .filter_map(|x| x["id"].as_i64())
        .collect();
    assert_eq!(chain, vec![eid, bid], "lineage extended → baseline");
    let (code, b) = s.get(&format!("/api/v1/parameter-sets/{bid}")).await;
    assert_eq!(code, 200, "{b}");
    assert_eq!(b["name"], baseline_name);
    assert!(b["parent_id"].is_null());
    assert!(
        b["params"]["mechanism_values"]
            .as_object()
            .is_none_or(|m| m.values().all(|v| v.as_f64() == Some(0.0))),
        "the baseline has no mechanism switched on: {}",
        b["params"]["mechanism_values"]
    );
    (bid, eid)
}

/// The report page names the cause, carries the tables and the inline SVG, and links the sets.
async fn assert_report_page(s: &TestServer, id: &str, r: &Value, eid: i64) {
    let (code, ct, page) = html(s, &format!("/api/v1/jobs/{id}/report")).await;
    assert_eq!(code, 200, "{page}");
    if let Ok(path) = std::env::var("DEMCAL_GAP_REPORT_OUT") {
        std::fs::write(&path, &page).expect("write the report page");
    }
    assert!(ct.starts_with("text/html"), "content type {ct}");
    let mech = r["cause"]["mechanism"].as_str().expect("mechanism");
    assert!(
        page.contains(&format!("Named cause: <b>{mech}</b>")),
        "the page does not name {mech}"
    );
    for id_attr in [
        "discrepancy",
        "candidates",
        "gain",
        "extended",
        "cause",
        "verdict",
        "parameters",
        "remaining",
    ] {
        assert!(
            page.contains(&format!("id=\"{id_attr}\"")),
            "section {id_attr} missing"
        );
    }
    // Every ranked candidate appears, with its explained share as a percentage.
    for c in r["candidates"].as_array().expect("candidates") {
        let name = c["mechanism"].as_str().unwrap();
        // A mechanism read through a covariate shows its label first: `label (name)`.
        assert!(
            page.contains(&format!("<td>{name}</td>")) || page.contains(&format!("({name})</td>")),
            "candidate {name} missing"
        );
        let share = format!("{:.1} %", 100.0 * c["explained_fraction"].as_f64().unwrap());
        assert!(page.contains(&share), "share {share} of {name} missing");
    }
    // A single hidden mechanism is the whole cause, and the page says what remains is noise;
    // every fitted parameter is listed with its profile interval.
    assert_eq!(r["cause"]["complete"], true, "{}", r["verdict"]);
    assert!(page.contains("The remaining misfit is consistent with noise"));
    for q in r["cause"]["parameters"]
        .as_array()
        .expect("cause.parameters")
    {
        let name = q["name"].as_str().expect("parameter name");
        assert!(
            page.contains(&format!("<td>{name}</td>")),
            "parameter {name} missing from the report"
        );
    }
    assert!(page.contains(&format!("/api/v1/parameter-sets/{eid}")));
    // The gain table shows the held-out phase's seeds and what a correct model would show.
    let seeds = r["gain"]["heldout_seeds"].as_u64().expect("heldout_seeds");
    assert!(
        page.contains(&format!("{seeds} seeds per prediction"))
            && page.contains("re-simulated on the held-out seeds")
            && page.contains("expected of a correct model"),
        "gain table incomplete"
    );
    assert!(
        page.contains("<svg") && page.contains("</svg>"),
        "inline SVG missing"
    );
    assert!(page.trim_end().ends_with("</html>"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn gap_job_over_http_names_the_cause_stores_lineage_and_serves_the_report() {
    let base = toy_model("");
    let model = serde_json::to_value(&base).expect("model json");
    let truth = 0.2;
    let data = synth_json(
        &with(&base, "bond_plasticity", truth),
        gap_common::TENSILE_PLAN,
        7,
        &Toy,
    );
    let (s, _dir) = toy_server().await;

    // Refused before queueing, with the field named.
    let (code, err) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "gap", "spec": {"model": model, "measurements": {"measurements": []}}}),
        )
        .await;
    assert_eq!(code, 422, "{err}");
    assert!(err.to_string().contains("measurements"), "{err}");
    let (code, err) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "gap", "spec": {"model": "seeds = 0", "measurements": data}}),
        )
        .await;
    assert_eq!(code, 422, "{err}");
    assert!(err.to_string().contains("model.seeds"), "{err}");

    let (id, r) = run_gap(&s, model, data, Duration::from_secs(120)).await;
    assert_eq!(
        r["discrepancy"]["significant"], true,
        "{}",
        r["discrepancy"]["summary"]
    );
    assert_eq!(
        r["cause"]["mechanism"], "bond_plasticity",
        "{}",
        r["verdict"]
    );
    let v = r["cause"]["value"].as_f64().expect("value");
    assert!(
        (v - truth).abs() <= 0.15 * truth,
        "ε_p = {v} vs truth {truth}"
    );
    let g = &r["gain"];
    assert!(
        g["heldout_rmse_after"].as_f64().unwrap()
            <= 0.5 * g["heldout_rmse_before"].as_f64().unwrap(),
        "held-out gain: {g}"
    );
    assert!(
        r["seed"].is_number() && r["input_hash"].is_string() && r["engine_version"].is_string()
    );
    let (_, eid) = assert_lineage(&s, &r, "bond_plasticity", "toy baseline").await;
    assert_report_page(&s, &id, &r, eid).await;

    let (code, ct, svg) = html(&s, &format!("/api/v1/jobs/{id}/plot.svg")).await;
    assert_eq!(code, 200);
    assert_eq!(ct, "image/svg+xml");
    assert!(svg.contains("<svg") && svg.contains("bond_plasticity"));

    // Negative control: data from the baseline itself — no cause, nothing stored, and the page
    // says so.
    let data0 = synth_json(&base, gap_common::TENSILE_PLAN, 3, &Toy);
    let (id0, r0) = run_gap(
        &s,
        serde_json::to_value(&base).unwrap(),
        data0,
        Duration::from_secs(120),
    )
    .await;
    assert!(r0["cause"].is_null(), "false alarm: {}", r0["verdict"]);
    assert!(
        r0.get("parameter_sets").is_none(),
        "{}",
        r0["parameter_sets"]
    );
    let (code, _, page0) = html(&s, &format!("/api/v1/jobs/{id0}/report")).await;
    assert_eq!(code, 200);
    assert!(page0.contains("No cause named."));
    let (_, sets) = s.get("/api/v1/parameter-sets").await;
    let n_sets = sets
        .as_array()
        .or_else(|| sets["items"].as_array())
        .map(Vec::len)
        .expect("parameter set list");
    assert_eq!(
        n_sets, 2,
        "only the first job's baseline and extension are stored: {sets}"
    );

    // Report pages exist only for gap jobs.
    let (code, j) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 1}}),
        )
        .await;
    assert_eq!(code, 201, "{j}");
    let sid = j["id"].as_str().unwrap().to_string();
    s.wait_job(&sid, Duration::from_secs(30)).await;
    let (code, _, body) = html(&s, &format!("/api/v1/jobs/{sid}/report")).await;
    assert_eq!(code, 404, "{body}");
    assert!(body.contains("gap"), "{body}");
    let (code, _, _) = html(&s, "/api/v1/jobs/no-such-job/report").await;
    assert_eq!(code, 404);
    s.stop().await;
}

/// The tiny real film model with only the plasticity candidate (keeps the job to a few hundred
/// strip simulations).
fn real_model_text() -> String {
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/gap_tensile_tiny.toml"
    ))
    .expect("config");
    format!("{base}\n[analysis]\ncandidates = [\"bond_plasticity\"]\n")
}

/// Synthetic data from `truth` on the real lab simulator, plan `configs/gap_tensile_plan.toml`.
fn real_lab_data(truth: &Model, seed: u64) -> Value {
    let plan_text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/gap_tensile_plan.toml"
    ))
    .expect("plan");
    let plan = Plan::parse(&plan_text).expect("plan");
    let sim = LabSimulator::for_plan(truth, &plan).expect("simulator for the plan");
    synth_json(truth, &plan_text, seed, &sim)
}

// Ignored: the real lab simulator on three tensile conditions is a few hundred strip simulations;
// the CI test above covers the same server path on the closed-form simulator. Measured
// 2026-12-16 18:05 UTC on main 17ecc52 (load average 4.7-6.2, 2 workers): passed in 80 s wall,
// 345 simulations, bond_plasticity named with ε_p = 0.3004 vs truth 0.3 (95 % interval
// 0.2972-0.3036), held-out RMSE 6.13 → 0.30 (noise 0.31), nested-model p = 7.4e-21; lineage and
// report page as asserted. Set DEMCAL_GAP_REPORT_OUT=FILE
// to keep the report page.
#[ignore = "real-lab gap job: cargo test --release --test gap_server -- --ignored --nocapture"]
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn real_lab_gap_job_names_plasticity_and_stores_the_extended_set() {
    let text = real_model_text();
    let model = Model::parse(&text).expect("model");
    let truth_value = 0.3;
    let truth = with(&model, "bond_plasticity", truth_value);
    let data = real_lab_data(&truth, 5);
    let s = TestServer::start().await;
    let started = std::time::Instant::now();
    let (id, r) = run_gap(&s, json!(text), data, Duration::from_secs(1800)).await;
    println!(
        "real-lab gap job: {:.0} s, {} simulations; cause {}; verdict: {}; gain {}",
        started.elapsed().as_secs_f64(),
        r["simulations"],
        r["cause"],
        r["verdict"],
        r["gain"]
    );
    assert_eq!(
        r["cause"]["mechanism"], "bond_plasticity",
        "{}",
        r["verdict"]
    );
    let v = r["cause"]["value"].as_f64().expect("value");
    assert!((v - truth_value).abs() <= 0.15 * truth_value, "ε_p = {v}");
    assert_eq!(r["extended_model"]["parent"], model.name.as_str());
    let (_, eid) = assert_lineage(&s, &r, "bond_plasticity", model.name.as_str()).await;
    assert_report_page(&s, &id, &r, eid).await;
    s.stop().await;
}

/// With `server.sim_cache_dir` set, a `gap` job keeps every lab simulation it finished there and
/// a second job on the same input reads them back: the cache gains no entry and the report's
/// numbers are the same. Data from the tiny real film model itself (no misfit, so no refits).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn gap_jobs_reuse_the_server_simulation_cache() {
    let text = real_model_text();
    let model = Model::parse(&text).expect("model");
    let data = real_lab_data(&model, 1);
    let dir = tempfile::tempdir().expect("tempdir");
    let cache_dir = dir.path().join("simcache");
    let mut config = test_config(&dir.path().join("demcal.db"));
    config.server.sim_cache_dir = cache_dir.display().to_string();
    let registry = demcal::api::server::standard_registry(&config).expect("registry");
    let s = TestServer::start_with(config, registry).await;
    let entries = || std::fs::read_dir(&cache_dir).map_or(0, |d| d.count());
    let (_, r1) = run_gap(&s, json!(text), data.clone(), Duration::from_secs(300)).await;
    let n1 = entries();
    assert!(r1["cause"].is_null(), "{}", r1["verdict"]);
    eprintln!(
        "first job: {} simulations, {n1} cache entries",
        r1["simulations"]
    );
    let sims = r1["simulations"].as_u64().expect("simulations") as usize;
    assert!(
        n1 >= 1 && n1 <= sims,
        "{n1} cache entries for {sims} simulations"
    );
    let (_, r2) = run_gap(&s, json!(text), data, Duration::from_secs(300)).await;
    assert_eq!(entries(), n1, "the second job simulated again");
    assert_eq!(r1["discrepancy"], r2["discrepancy"]);
    s.stop().await;
}

/// The analysis observes the job's own run context: a running gap job reports progress, and a
/// cancel stops it at its next simulation (no flag copied by a polling thread), storing nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_running_gap_job_reports_progress_and_stops_when_cancelled() {
    let base = toy_model("");
    let model = serde_json::to_value(&base).expect("model json");
    let data = synth_json(
        &with(&base, "bond_plasticity", 0.2),
        gap_common::TENSILE_PLAN,
        7,
        &Toy,
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let registry = test_registry().with(GapKind::with_simulator(std::sync::Arc::new(SlowToy)));
    let s = TestServer::start_with(test_config(&dir.path().join("demcal.db")), registry).await;
    let (code, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "gap", "spec": {"model": model, "measurements": data}}),
        )
        .await;
    assert_eq!(code, 201, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    let started = std::time::Instant::now();
    loop {
        let (_, j) = s.get(&format!("/api/v1/jobs/{id}")).await;
        if j["status"] == "running" && j["progress"].as_f64().is_some_and(|p| p > 0.0) {
            break;
        }
        assert_ne!(
            j["status"], "succeeded",
            "finished before it could be cancelled: {j}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no progress: {j}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (code, c) = s.delete(&format!("/api/v1/jobs/{id}")).await;
    assert_eq!(code, 202, "{c}");
    let cancelled_at = std::time::Instant::now();
    let done = s.wait_job(&id, Duration::from_secs(30)).await;
    assert_eq!(done["status"], "cancelled", "{done}");
    assert!(
        cancelled_at.elapsed() < Duration::from_secs(5),
        "took {:?} to stop",
        cancelled_at.elapsed()
    );
    let (code, sets) = s.get("/api/v1/parameter-sets").await;
    assert_eq!(code, 200, "{sets}");
    assert_eq!(sets["items"].as_array().map(Vec::len), Some(0), "{sets}");
    s.stop().await;
}
