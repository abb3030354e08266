//! The fleet benchmark (not a timed test; `#[ignore]`d, run by hand):
//!
//! ```text
//! cargo test --release --test fleet_bench -- --ignored --nocapture
//! ```
//!
//! For PostgreSQL (`serve --no-local-workers` + k `demcal worker --threads 1`) and for SQLite
//! (`serve --workers k`), k = 1, 2, 4, on loopback:
//! - **claims/s**: a queue pre-filled with 500 near-empty jobs (a one-sphere scene of 1 ms) is
//!   drained; rate = jobs / (last finish − first start), from the stored timestamps;
//! - **claim-to-start latency**: 100 jobs submitted one at a time (`POST /jobs`, 25 ms apart) into
//!   an idle fleet; latency = `started_at − created_at` (the wake-up: NOTIFY or in-process
//!   notify, then the claim), p50 and p99;
//!
//! and a campaign's wall time (21 scene runs) with 1 and 2 worker processes on PostgreSQL.

mod fleet_common;
mod pg_common;
mod server_common;

use std::path::Path;
use std::time::{Duration, Instant};

use demcal::store::{JobStatus, NewJob, Store, StoreOptions};
use fleet_common::{Api, Proc, rt, scene, snapshot, worker, write_config};
use pg_common::{TestDb, wait_for};
use serde_json::{Value, json};

fn trivial(seed: u64) -> Value {
    scene(seed, 1, 0.001)
}

fn prefill(url: &str, n: u64) {
    rt().block_on(async {
        let store = Store::open(&StoreOptions::new(url.to_string()))
            .await
            .unwrap();
        for i in 0..n {
            let spec = trivial(i);
            let hash = demcal::provenance::input_hash(&spec);
            store
                .submit_job(&NewJob {
                    id: uuid::Uuid::new_v4().to_string(),
                    kind: "scene".into(),
                    spec,
                    input_hash: hash.clone(),
                    priority: 0,
                    idempotency_key: None,
                    request_hash: hash,
                    campaign_id: None,
                })
                .await
                .unwrap();
        }
        store.close().await;
    });
}

fn percentile(sorted: &[i64], p: f64) -> i64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i]
}

/// Every job once all `n` have succeeded (polled once a second, so the polling itself costs the
/// fleet little).
fn all_done(url: &str, n: usize) -> Vec<demcal::store::JobRow> {
    let t0 = Instant::now();
    loop {
        let snap = snapshot(url);
        if snap.len() == n && snap.iter().all(|(j, _)| j.status == JobStatus::Succeeded) {
            return snap.into_iter().map(|(j, _)| j).collect();
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "jobs did not finish"
        );
        std::thread::sleep(Duration::from_secs(1));
    }
}

fn measure(label: &str, url: &str, k: usize, dir: &Path) {
    let config = write_config(dir, 30_000, 3);
    const PREFILL: u64 = 500;
    prefill(url, PREFILL);
    // PostgreSQL: an API-only server and k worker processes; SQLite: the server's own k slots.
    let (api, _workers): (Api, Vec<Proc>) = if url.starts_with("postgres") {
        let api = Api::start_with(url, &config, None);
        (api, (0..k).map(|_| worker(url, &config, &[])).collect())
    } else {
        (Api::start_with(url, &config, Some(k)), Vec::new())
    };
    let jobs = all_done(url, PREFILL as usize);
    let first = jobs.iter().filter_map(|j| j.started_at).min().unwrap();
    let last = jobs.iter().filter_map(|j| j.finished_at).max().unwrap();
    let rate = PREFILL as f64 / ((last - first) as f64 / 1000.0);
    // Latency into an idle fleet.
    std::thread::sleep(Duration::from_millis(500));
    let mut ids = Vec::new();
    for i in 0..100 {
        ids.push(api.submit(&trivial(10_000 + i)));
        std::thread::sleep(Duration::from_millis(25));
    }
    let jobs = all_done(url, PREFILL as usize + 100);
    let mut lat: Vec<i64> = jobs
        .iter()
        .filter(|j| ids.contains(&j.id))
        .map(|j| j.started_at.unwrap() - j.created_at)
        .collect();
    lat.sort();
    println!(
        "{label:>10} k={k}: {rate:7.0} jobs/s claimed+completed; claim-to-start p50 {} ms, p99 {} ms, max {} ms",
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().unwrap()
    );
}

#[test]
#[ignore = "benchmark: run by hand with --ignored --nocapture"]
fn claim_rate_and_latency() {
    for k in [1, 2, 4] {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("bench.db").display().to_string();
        measure("sqlite", &db, k, dir.path());
        let pg = rt().block_on(TestDb::create());
        measure("postgres", &pg.url, k, dir.path());
    }
}

/// The campaign of fleet_pg with a heavier scene, so simulation dominates.
fn campaign(count: u64) -> Value {
    let mut s = server_common::tiny_scene();
    s["duration_s"] = json!(1.0);
    s["generators"][0]["count"] = json!(count);
    json!({
        "name": "bench", "template": s,
        "factors": [
            {"name": "restitution", "path": "/interactions/0/restitution"},
            {"name": "static_friction", "path": "/interactions/0/static_friction"},
            {"name": "rolling_friction", "path": "/interactions/0/rolling_friction"}
        ],
        "responses": [{"name": "kinetic_energy_j", "target": 1e-6}], "sequential": {"enabled": false},
        "steepest": {"start": [0.3, 0.3, 0.05], "step": [0.1, 0.1, 0.02], "points": 4},
        "box_behnken": {"centre_points": 3},
        "verification": {"replicates": 2},
        "seed": 5
    })
}

#[test]
#[ignore = "benchmark: run by hand with --ignored --nocapture"]
fn campaign_wall_time_one_vs_two_workers() {
    let count: u64 = std::env::var("DEMCAL_BENCH_SPHERES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    for k in [1, 2] {
        let dir = tempfile::tempdir().unwrap();
        let db = rt().block_on(TestDb::create());
        let config = write_config(dir.path(), 30_000, 3);
        let api = Api::start(&db.url, &config, false);
        let _ws: Vec<Proc> = (0..k).map(|_| worker(&db.url, &config, &[])).collect();
        std::thread::sleep(Duration::from_millis(500));
        let t0 = Instant::now();
        let c = api.post("/api/v1/campaigns", &campaign(count));
        let id = c["id"].as_str().unwrap().to_string();
        let c = wait_for(Duration::from_secs(1800), "campaign", || {
            api.try_get(&format!("/api/v1/campaigns/{id}"))
                .filter(|c| c["status"] != "running")
        });
        assert_eq!(c["status"], "succeeded", "{}", c["error"]);
        println!(
            "campaign (21 runs, {count} spheres, 1 s): {k} worker process(es): {:.1} s",
            t0.elapsed().as_secs_f64()
        );
    }
}
