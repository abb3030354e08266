//! Submission throughput and latency while every worker is busy with real simulations (issue 6,
//! "Speed"; target ≥ 500 submissions/s, p99 < 20 ms on 2 cores). A benchmark, not a CI test:
//!
//! ```text
//! cargo test --release --test server_bench -- --ignored --nocapture
//! DEMCAL_BENCH_SUBMISSIONS=5000 DEMCAL_BENCH_CLIENTS=16 cargo test --release --test server_bench -- --ignored --nocapture
//! DEMCAL_BENCH_SIM_NICE=0 cargo test --release --test server_bench -- --ignored --nocapture   # simulations at server priority
//! DEMCAL_BENCH_DATABASE_URL=postgres://postgres@127.0.0.1:5432/test cargo test --release --test server_bench -- --ignored --nocapture
//! ```
//!
//! Setup: a server on an ephemeral port with a temporary SQLite file and 2 workers, both running
//! repose simulations (long lifted-cylinder runs) for the whole measurement; `CLIENTS` concurrent
//! HTTP/1.1 clients (keep-alive) each POST valid scene jobs back to back (every one validated,
//! hashed and committed to SQLite, then left queued behind the busy workers). Reported: accepted
//! submissions per second of wall time, and p50/p90/p99/max of the per-request latency.

mod server_common;

use std::time::{Duration, Instant};

use serde_json::json;
use server_common::{TestServer, test_config, test_registry, tiny_scene};

fn env_usize(key: &str, default: usize) -> usize {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[tokio::test(flavor = "multi_thread")]
#[ignore = "benchmark: cargo test --release --test server_bench -- --ignored --nocapture"]
async fn submission_throughput_and_latency_with_busy_workers() {
    let total = env_usize("DEMCAL_BENCH_SUBMISSIONS", 3000);
    let clients = env_usize("DEMCAL_BENCH_CLIENTS", 8);
    let dir = tempfile::tempdir().unwrap();
    let mut config = test_config(&dir.path().join("demcal.db"));
    // PostgreSQL instead of the temporary SQLite file, when given.
    if let Ok(url) = std::env::var("DEMCAL_BENCH_DATABASE_URL") {
        config.server.database_url = url;
    }
    let store = config.server.database_url.clone();
    config.queue.sim_nice = env_usize("DEMCAL_BENCH_SIM_NICE", 10) as i32;
    let nice = config.queue.sim_nice;
    let s = TestServer::start_with(config, test_registry()).await;

    // Occupy both workers with real simulations for longer than the measurement.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/repose_tiny.toml"
    ))
    .unwrap();
    let mut busy = serde_json::to_value(toml::from_str::<toml::Table>(&text).unwrap()).unwrap();
    busy["cylinder"]["lift_speed_m_s"] = json!(0.002);
    busy["rest"]["max_time_s"] = json!(60.0);
    let mut busy_ids = Vec::new();
    for seed in 0..2 {
        busy["seed"] = json!(seed);
        let (code, j) = s
            .post(
                "/api/v1/jobs",
                &json!({"kind": "repose", "spec": busy.clone()}),
            )
            .await;
        assert_eq!(code, 201, "{j}");
        busy_ids.push(j["id"].as_str().unwrap().to_string());
    }
    for id in &busy_ids {
        s.wait_running(id).await;
    }

    // Jobs already queued in the store (a PostgreSQL database may hold earlier ones).
    let (_, before) = s.get("/api/v1/jobs?status=queued&limit=1").await;
    let queued_before = before["total"].as_u64().unwrap_or(0) as usize;
    // Warm-up (connections, SQLite page cache), not measured.
    for i in 0..50 {
        let mut spec = tiny_scene();
        spec["seed"] = json!(1_000_000 + i);
        let (code, _) = s
            .post("/api/v1/jobs", &json!({"kind": "scene", "spec": spec}))
            .await;
        assert_eq!(code, 201);
    }

    let per_client = total.div_ceil(clients);
    let started = Instant::now();
    let mut tasks = Vec::new();
    for c in 0..clients {
        let client = reqwest::Client::new();
        let url = s.url("/api/v1/jobs");
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::with_capacity(per_client);
            for i in 0..per_client {
                let mut spec = tiny_scene();
                spec["seed"] = json!(c * per_client + i);
                let body = json!({"kind": "scene", "spec": spec});
                let t = Instant::now();
                let r = client.post(&url).json(&body).send().await.expect("post");
                let code = r.status().as_u16();
                let _ = r.bytes().await;
                lat.push(t.elapsed().as_secs_f64() * 1e3);
                assert_eq!(code, 201);
            }
            lat
        }));
    }
    let mut lat = Vec::new();
    for t in tasks {
        lat.extend(t.await.unwrap());
    }
    let wall = started.elapsed().as_secs_f64();
    lat.sort_by(f64::total_cmp);
    let n = lat.len();
    let rate = n as f64 / wall;
    let (p50, p90, p99, max) = (
        quantile(&lat, 0.5),
        quantile(&lat, 0.9),
        quantile(&lat, 0.99),
        lat[n - 1],
    );

    println!(
        "server_bench ({}): {n} submissions from {clients} clients in {wall:.3} s = {rate:.0} submissions/s; \
         latency ms p50 {p50:.2} p90 {p90:.2} p99 {p99:.2} max {max:.2}; workers busy: 2 of 2 (repose, nice {nice}); load average {}",
        if store.starts_with("postgres") {
            "PostgreSQL"
        } else {
            "SQLite"
        },
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    // The workers were busy throughout.
    let (_, running) = s.get("/api/v1/jobs?status=running").await;
    assert_eq!(running["total"], 2, "both workers must still be simulating");
    let (_, queued) = s.get("/api/v1/jobs?status=queued&limit=1").await;
    assert_eq!(
        queued["total"].as_u64().unwrap() as usize,
        queued_before + n + 50
    );
    for id in &busy_ids {
        let _ = s.delete(&format!("/api/v1/jobs/{id}")).await;
    }
    tokio::time::timeout(Duration::from_secs(10), async {
        for id in &busy_ids {
            s.wait_job(id, Duration::from_secs(10)).await;
        }
    })
    .await
    .ok();
    s.stop().await;
    assert!(
        rate >= 500.0,
        "throughput {rate:.0}/s below the 500/s target"
    );
    assert!(p99 < 20.0, "p99 {p99:.2} ms above the 20 ms target");
}
