//! Every experiment kind of this build (scene, repose, tensile, mixture_repose) through the server:
//! submit → poll → result over HTTP, the stored result equal to running the same spec directly
//! in-process (the engine is deterministic for a thread count, so the numbers must match exactly),
//! the plot served; and cancellation of real simulations — a queued one never starts, a running one
//! stops within 1 s.

mod server_common;

use std::time::{Duration, Instant};

use demcal::lab::{RunContext, run_experiment};
use serde_json::{Value, json};
use server_common::{TestServer, tiny_scene};

const LONG: Duration = Duration::from_secs(300);

fn config(name: &str) -> Value {
    let text =
        std::fs::read_to_string(format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let t: toml::Table = toml::from_str(&text).unwrap();
    serde_json::to_value(t).unwrap()
}

/// Result fields that measure the machine, not the physics.
fn strip_timing(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|k, _| {
                !k.contains("wall_time")
                    && !k.contains("elapsed")
                    && k != "steps_per_s"
                    && k != "particle_steps_per_s"
                    // Whether a mixture block came from the cache: bookkeeping, not a result
                    // (the server's run made the block the direct run then reuses).
                    && k != "reused"
            });
            m.values_mut().for_each(strip_timing);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timing),
        _ => {}
    }
}

/// Equal JSON, numbers to 1e-14 relative: the simulation is bit-identical, but serde_json (without
/// its `float_roundtrip` feature) may parse the stored text back 1 ulp off.
fn close(a: &Value, b: &Value, path: &str, diffs: &mut Vec<String>) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() > 1e-14 * x.abs().max(y.abs()) {
                diffs.push(format!("{path}: {x} vs {y}"));
            }
        }
        (Value::Object(m), Value::Object(n)) => {
            if m.len() != n.len() || m.keys().any(|k| !n.contains_key(k)) {
                diffs.push(format!(
                    "{path}: keys {:?} vs {:?}",
                    m.keys().collect::<Vec<_>>(),
                    n.keys().collect::<Vec<_>>()
                ));
                return;
            }
            for (k, v) in m {
                close(v, &n[k], &format!("{path}.{k}"), diffs);
            }
        }
        (Value::Array(u), Value::Array(v)) if u.len() == v.len() => {
            for (i, (x, y)) in u.iter().zip(v).enumerate() {
                close(x, y, &format!("{path}[{i}]"), diffs);
            }
        }
        (x, y) if x == y => {}
        (x, y) => diffs.push(format!("{path}: {x} vs {y}")),
    }
}

async fn submit_and_compare(
    s: &TestServer,
    kind: &str,
    spec: Value,
    keys: &[&str],
    plots: bool,
) -> Value {
    let (code, job) = s
        .post("/api/v1/jobs", &json!({"kind": kind, "spec": spec}))
        .await;
    assert_eq!(code, 201, "{kind}: {job}");
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap().to_string();
    let done = s.wait_job(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{kind}: {}", done["error"]);
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["kind"], kind);
    let (code, mut result) = s.get(&format!("/api/v1/jobs/{id}/result")).await;
    assert_eq!(code, 200);
    // The same spec run directly (serial, as the server's threads_per_job = 1).
    let mut spec = spec;
    spec["experiment"] = json!(kind);
    let mut direct = run_experiment(&spec, &RunContext::serial()).expect("direct run");
    assert_eq!(
        result["input_hash"],
        json!(demcal::provenance::input_hash(&spec)),
        "{kind}: input_hash"
    );
    assert_eq!(result["engine_version"], demcal::provenance::ENGINE_VERSION);
    // The queue stamps the engine's source fingerprint on every stored result.
    assert_eq!(
        result
            .as_object_mut()
            .and_then(|o| o.remove("engine_source")),
        Some(json!(demcal::provenance::ENGINE_SOURCE)),
        "{kind}: engine_source"
    );
    assert_eq!(result["seed"], spec["seed"]);
    for k in keys {
        assert!(
            result[k].is_number(),
            "{kind}: result has no number {k}: {result}"
        );
    }
    strip_timing(&mut result);
    strip_timing(&mut direct);
    let mut diffs = Vec::new();
    close(&result, &direct, "", &mut diffs);
    assert!(
        diffs.is_empty(),
        "{kind}: the stored result differs from the direct run: {diffs:?}"
    );
    let svg = s
        .client
        .get(s.url(&format!("/api/v1/jobs/{id}/plot.svg")))
        .send()
        .await
        .unwrap();
    if plots {
        assert_eq!(svg.status().as_u16(), 200, "{kind}: plot");
        assert_eq!(svg.headers()["content-type"], "image/svg+xml");
        assert!(svg.text().await.unwrap().contains("<svg"));
    } else {
        assert_eq!(svg.status().as_u16(), 404, "{kind} draws no plot");
    }
    result
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn scene_repose_and_tensile_submit_poll_result() {
    let s = TestServer::start().await;
    let scene = submit_and_compare(&s, "scene", tiny_scene(), &["kinetic_energy_j"], false).await;
    assert!(scene["kinetic_energy_j"].as_f64().unwrap() >= 0.0);
    let repose = submit_and_compare(
        &s,
        "repose",
        config("repose_tiny.toml"),
        &["angle_deg", "heap_height_mm"],
        true,
    )
    .await;
    let angle = repose["angle_deg"].as_f64().unwrap();
    assert!((0.0..90.0).contains(&angle), "angle {angle}");
    let tensile = submit_and_compare(
        &s,
        "tensile",
        config("tensile_tiny.toml"),
        &["peak_force_n"],
        true,
    )
    .await;
    assert!(tensile["peak_force_n"].as_f64().unwrap() > 0.0);
    let (_, list) = s.get("/api/v1/jobs?status=succeeded").await;
    assert_eq!(list["total"], 3);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn cancelling_real_simulations_queued_and_running() {
    let s = TestServer::start().await;
    // A repose run that takes well over a minute: a 600 g pour (~3 500 grains, batch by batch;
    // the test server allows 5 000) with a long rest budget. The tiny 50 g pour finishes in under a second, which once let a
    // job succeed between its first progress report and the cancel request.
    let mut long = config("repose_tiny.toml");
    long["sample_mass_g"] = json!(600.0);
    long["rest"]["max_time_s"] = json!(30.0);
    let mut ids = Vec::new();
    for seed in 0..3 {
        long["seed"] = json!(seed);
        let (code, j) = s
            .post(
                "/api/v1/jobs",
                &json!({"kind": "repose", "spec": long.clone()}),
            )
            .await;
        assert_eq!(code, 201, "{j}");
        ids.push(j["id"].as_str().unwrap().to_string());
    }
    // Two workers: the first two run, the third waits.
    s.wait_running(&ids[0]).await;
    s.wait_running(&ids[1]).await;
    let (code, q) = s.delete(&format!("/api/v1/jobs/{}", ids[2])).await;
    assert_eq!(code, 200, "{q}");
    assert_eq!(q["status"], "cancelled");

    for id in &ids[..2] {
        // Let it get going (progress written by the heartbeat), then cancel.
        let t0 = Instant::now();
        loop {
            let (_, j) = s.get(&format!("/api/v1/jobs/{id}")).await;
            if j["progress"].as_f64().unwrap_or(0.0) > 0.0 {
                break;
            }
            assert!(t0.elapsed() < LONG, "no progress reported");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let asked = Instant::now();
        let (code, r) = s.delete(&format!("/api/v1/jobs/{id}")).await;
        assert_eq!(code, 202, "{r}");
        let stopped = s.wait_job(id, LONG).await;
        let latency = asked.elapsed();
        assert_eq!(stopped["status"], "cancelled", "{stopped}");
        assert!(
            latency < Duration::from_secs(1),
            "running repose took {latency:?} to stop"
        );
        assert!(stopped["progress"].as_f64().unwrap() < 1.0);
        let (code, _) = s.get(&format!("/api/v1/jobs/{id}/result")).await;
        assert_eq!(code, 409);
    }
    // The queued one never started, even after the workers freed up.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, q) = s.get(&format!("/api/v1/jobs/{}", ids[2])).await;
    assert_eq!(q["status"], "cancelled");
    assert_eq!(q["attempt"], 0);
    assert!(q["started_at"].is_null());
    let (_, running) = s.get("/api/v1/jobs?status=running").await;
    assert_eq!(running["total"], 0);
    s.stop().await;
}

/// `configs/mixture_tiny.toml` cut to its first layer block (25 g of 5 mm grains with two small
/// film pieces, ~4 s of wall time per run on one core), with
/// cohesionless soil in a 40 mm cylinder: one block this small in the 60 mm cylinder is a layer
/// three grains deep that spreads only 2.6 mm past the wall when lifted, which is no heap
/// (docs/repose.md, "Heaps that did not form").
fn mixture_one_layer() -> Value {
    let mut spec = config("mixture_tiny.toml");
    let mut first = spec["layers"][0].clone();
    first["soil"]["surface_energy_j_m2"] = json!(0.0);
    first["pieces"]["medium"] = json!(0);
    spec["block"]["diameter_mm"] = json!(40.0);
    spec["layers"] = json!([first]);
    spec
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn mixture_repose_submit_poll_result() {
    let s = TestServer::start().await;
    let spec = mixture_one_layer();
    assert_eq!(spec["layers"].as_array().map(Vec::len), Some(1));
    let r = submit_and_compare(
        &s,
        "mixture_repose",
        spec,
        &[
            "angle_deg",
            "heap_height_mm",
            "soil_particles",
            "film_particles",
        ],
        true,
    )
    .await;
    let angle = r["angle_deg"].as_f64().unwrap();
    assert!((0.0..90.0).contains(&angle), "angle {angle}");
    // Both materials were simulated together: the particle count is the sum of the two.
    let (soil, film) = (
        r["soil_particles"].as_u64().unwrap(),
        r["film_particles"].as_u64().unwrap(),
    );
    assert!(soil > 0 && film > 0, "soil {soil}, film {film}");
    assert_eq!(r["particles"].as_u64(), Some(soil + film));
    let (_, list) = s
        .get("/api/v1/jobs?kind=mixture_repose&status=succeeded")
        .await;
    assert_eq!(list["total"], 1);
    s.stop().await;
}
