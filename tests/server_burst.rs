//! Back-pressure under a burst of heavy submissions (issue 29, defect 2). A benchmark, not a CI
//! test:
//!
//! ```text
//! nice -n 10 cargo test --release --test server_burst -- --ignored --nocapture
//! DEMCAL_BURST_CLIENTS=50 DEMCAL_BURST_PARTICLES=190000 nice -n 10 cargo test --release --test server_burst -- --ignored --nocapture
//! ```
//!
//! Setup: a server on an ephemeral port with a temporary SQLite file, 2 workers and the shipped
//! `[admission]` defaults; `CLIENTS` (40) concurrent clients each POST one scene of `PARTICLES`
//! (190 000) spheres — valid, within `limits.max_particles`, so every accepted one was fully built
//! by its check — while a prober GETs `/health` and `/api/v1/jobs` every 50 ms. Targets
//! (docs/perf/submission.md, "Burst"): `/health` p99 ≤ 250 ms and max ≤ 1 s; every submission
//! answered 201, 429 or 503 within 30 s; peak RSS of the process (server and clients) ≤ 1.5 GB.
//!
//! The default suite's check of the same machinery on a small scale is
//! `tests/api_oneshot.rs::back_pressure_answers_429_and_503_with_retry_after`.

mod server_common;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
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

/// The process's peak resident set (VmHWM), in MB.
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// A scene of `n` spheres of 2 mm radius in a cylinder that holds them loosely.
pub fn big_scene(n: u64) -> Value {
    let mut s = tiny_scene();
    // Sphere volume × n at a 20 % fill fraction, in a cylinder as high as it is wide.
    let volume = n as f64 * 4.0 / 3.0 * std::f64::consts::PI * 0.002f64.powi(3) / 0.2;
    let radius = (volume / (2.0 * std::f64::consts::PI)).cbrt();
    s["generators"][0]["count"] = json!(n);
    s["generators"][0]["region"] = json!({"shape": "cylinder", "center_m": [0.0, 0.0, radius + 0.01],
        "radius_m": radius, "height_m": 2.0 * radius});
    s["walls"][1]["radius_m"] = json!(radius * 1.05);
    s["walls"][1]["height_m"] = json!(2.0 * radius + 0.05);
    s["duration_s"] = json!(0.001);
    s
}

#[tokio::test(flavor = "multi_thread")]
#[ignore = "benchmark: cargo test --release --test server_burst -- --ignored --nocapture"]
async fn a_burst_of_heavy_submissions_is_bounded() {
    let clients = env_usize("DEMCAL_BURST_CLIENTS", 40);
    let particles = env_usize("DEMCAL_BURST_PARTICLES", 190_000) as u64;
    let dir = tempfile::tempdir().unwrap();
    let mut config = test_config(&dir.path().join("demcal.db"));
    config.limits.max_particles = 200_000;
    config.limits.max_body_bytes = 1 << 20;
    config.admission = demcal::api::ServerConfig::defaults().admission;
    let s = TestServer::start_with(config, test_registry()).await;
    let rss_before = peak_rss_mb();

    let body = json!({"kind": "scene", "spec": big_scene(particles)});
    // One alone first: how long one check of this scene takes on an idle server.
    let t = Instant::now();
    let (code, one) = s.post("/api/v1/jobs", &body).await;
    assert_eq!(code, 201, "{one}");
    let single_s = t.elapsed().as_secs_f64();
    s.delete(&format!("/api/v1/jobs/{}", one["id"].as_str().unwrap()))
        .await;

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let probe = {
        let (client, health, list, stop) = (
            s.client.clone(),
            s.url("/health"),
            s.url("/api/v1/jobs?limit=50"),
            stop.clone(),
        );
        tokio::spawn(async move {
            let (mut h, mut l) = (Vec::new(), Vec::new());
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let t = Instant::now();
                let ok = client
                    .get(&health)
                    .send()
                    .await
                    .is_ok_and(|r| r.status() == 200);
                h.push((t.elapsed().as_secs_f64() * 1e3, ok));
                let t = Instant::now();
                let _ = client.get(&list).send().await;
                l.push(t.elapsed().as_secs_f64() * 1e3);
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            (h, l)
        })
    };
    let started = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (client, url, body) = (reqwest::Client::new(), s.url("/api/v1/jobs"), body.clone());
        tasks.push(tokio::spawn(async move {
            let t = Instant::now();
            let r = client
                .post(url)
                .json(&body)
                .timeout(Duration::from_secs(120))
                .send()
                .await;
            let code = r.as_ref().map_or(0, |r| r.status().as_u16());
            let retry_after = r
                .as_ref()
                .ok()
                .and_then(|r| r.headers().get("retry-after").cloned());
            (code, t.elapsed().as_secs_f64(), retry_after.is_some())
        }));
    }
    let mut answers = Vec::new();
    for t in tasks {
        answers.push(t.await.unwrap());
    }
    let burst_s = started.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_millis(500)).await;
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (health, list) = probe.await.unwrap();
    let peak = peak_rss_mb();

    let count = |c: u16| answers.iter().filter(|a| a.0 == c).count();
    let slowest = answers.iter().map(|a| a.1).fold(0.0, f64::max);
    let mut h: Vec<f64> = health.iter().map(|x| x.0).collect();
    h.sort_by(f64::total_cmp);
    let mut l = list.clone();
    l.sort_by(f64::total_cmp);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "burst: {clients} × {particles} particles; one check alone {single_s:.2} s; burst {burst_s:.1} s; \
         201 {} / 429 {} / 503 {} / other {}; slowest answer {slowest:.2} s",
        count(201),
        count(429),
        count(503),
        answers.len() - count(201) - count(429) - count(503)
    );
    println!(
        "/health ({} probes, {} not 200): p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; jobs list p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        h.len(),
        health.iter().filter(|x| !x.1).count(),
        quantile(&h, 0.5),
        quantile(&h, 0.99),
        h[h.len() - 1],
        quantile(&l, 0.5),
        quantile(&l, 0.99),
        l[l.len() - 1]
    );
    println!(
        "peak RSS {peak:.0} MB (before the burst {rss_before:.0} MB); load {}",
        load.split_whitespace().next().unwrap_or("?")
    );
    for (code, secs, retry) in &answers {
        assert!(
            matches!(code, 201 | 429 | 503),
            "a submission answered {code} after {secs:.1} s"
        );
        assert!(*secs <= 30.0, "a submission took {secs:.1} s");
        if *code != 201 {
            assert!(retry, "{code} without Retry-After");
        }
    }
    assert!(
        health.iter().all(|x| x.1),
        "/health failed during the burst"
    );
    assert!(
        quantile(&h, 0.99) <= 250.0,
        "/health p99 {:.1} ms",
        quantile(&h, 0.99)
    );
    assert!(
        h[h.len() - 1] <= 1_000.0,
        "/health max {:.1} ms",
        h[h.len() - 1]
    );
    assert!(peak <= 1_536.0, "peak RSS {peak:.0} MB");
    s.stop().await;
}
