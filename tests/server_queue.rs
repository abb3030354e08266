//! Queue semantics over real HTTP: submit → poll → result, cancel (queued and running), a panicking
//! job, idempotency keys, and 200 concurrent submissions.

mod server_common;

use std::time::{Duration, Instant};

use serde_json::json;
use server_common::TestServer;

const LONG: Duration = Duration::from_secs(60);

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn submit_poll_result_and_plot() {
    let s = TestServer::start().await;
    let (code, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 20, "value": 21.5}}),
        )
        .await;
    assert_eq!(code, 201, "{job}");
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap().to_string();
    let done = s.wait_job(&id, LONG).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["attempt"], 1);
    let (code, result) = s.get(&format!("/api/v1/jobs/{id}/result")).await;
    assert_eq!(code, 200);
    assert_eq!(result["value"], 43.0);
    assert_eq!(result["steps"], 20);
    let svg = s
        .client
        .get(s.url(&format!("/api/v1/jobs/{id}/plot.svg")))
        .send()
        .await
        .unwrap();
    assert_eq!(svg.headers()["content-type"], "image/svg+xml");
    assert!(svg.text().await.unwrap().contains("43"));
    let (code, list) = s.get("/api/v1/jobs?status=succeeded&kind=sleep").await;
    assert_eq!(code, 200);
    assert_eq!(list["total"], 1);
    assert_eq!(list["items"][0]["id"], id.as_str());
    let (code, _) = s.get("/api/v1/jobs/does-not-exist").await;
    assert_eq!(code, 404);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn cancel_queued_job_never_starts_and_running_job_stops() {
    let s = TestServer::start().await;
    // Two workers: two long jobs occupy them, the third waits in the queue.
    let long = json!({"kind": "sleep", "spec": {"steps": 5000, "step_ms": 2}});
    let (_, a) = s.post("/api/v1/jobs", &long).await;
    let (_, b) = s.post("/api/v1/jobs", &long).await;
    let (a, b) = (
        a["id"].as_str().unwrap().to_string(),
        b["id"].as_str().unwrap().to_string(),
    );
    s.wait_running(&a).await;
    s.wait_running(&b).await;
    let (_, c) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 3}}),
        )
        .await;
    let c = c["id"].as_str().unwrap().to_string();

    let (code, cancelled) = s.delete(&format!("/api/v1/jobs/{c}")).await;
    assert_eq!(code, 200, "{cancelled}");
    assert_eq!(cancelled["status"], "cancelled");

    let asked = Instant::now();
    let (code, running) = s.delete(&format!("/api/v1/jobs/{a}")).await;
    assert_eq!(code, 202, "{running}");
    assert_eq!(running["cancel_requested"], true);
    let stopped = s.wait_job(&a, LONG).await;
    let latency = asked.elapsed();
    assert_eq!(stopped["status"], "cancelled");
    // The job would run 10 s; it stops at its next progress check (every 2 ms here).
    assert!(latency < Duration::from_secs(5), "cancel took {latency:?}");
    assert!(stopped["progress"].as_f64().unwrap() < 1.0);

    // The freed worker picks up nothing: the cancelled queued job stays unstarted.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, c_now) = s.get(&format!("/api/v1/jobs/{c}")).await;
    assert_eq!(c_now["status"], "cancelled");
    assert_eq!(c_now["attempt"], 0);
    assert!(c_now["started_at"].is_null());
    let (code, _) = s.get(&format!("/api/v1/jobs/{c}/result")).await;
    assert_eq!(code, 409);
    let (code, _) = s.delete(&format!("/api/v1/jobs/{c}")).await;
    assert_eq!(code, 409, "cancelling a finished job conflicts");
    let _ = s.delete(&format!("/api/v1/jobs/{b}")).await;
    s.wait_job(&b, LONG).await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn panicking_simulation_fails_its_job_not_the_server() {
    let s = TestServer::start().await;
    let (_, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 10, "panic": true}}),
        )
        .await;
    let done = s.wait_job(job["id"].as_str().unwrap(), LONG).await;
    assert_eq!(done["status"], "failed");
    let err = done["error"].as_str().unwrap();
    assert!(
        err.contains("panicked") && err.contains("deliberate panic at step 5"),
        "{err}"
    );
    // The pool still runs jobs afterwards.
    let (_, ok) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 2, "value": 1}}),
        )
        .await;
    assert_eq!(
        s.wait_job(ok["id"].as_str().unwrap(), LONG).await["status"],
        "succeeded"
    );
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn idempotency_key_returns_the_first_job() {
    let s = TestServer::start().await;
    let body = json!({"kind": "sleep", "spec": {"steps": 1, "value": 3}});
    let send = |key: &'static str, body: serde_json::Value| {
        let req = s
            .client
            .post(s.url("/api/v1/jobs"))
            .header("Idempotency-Key", key)
            .json(&body);
        async move {
            let r = req.send().await.unwrap();
            (
                r.status().as_u16(),
                r.json::<serde_json::Value>().await.unwrap(),
            )
        }
    };
    let (c1, j1) = send("run-42", body.clone()).await;
    let (c2, j2) = send("run-42", body.clone()).await;
    assert_eq!((c1, c2), (201, 200));
    assert_eq!(j1["id"], j2["id"]);
    let (c3, e) = send("run-42", json!({"kind": "sleep", "spec": {"steps": 2}})).await;
    assert_eq!(c3, 409, "{e}");
    assert_eq!(s.job_rows().await, 1);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_hundred_concurrent_submissions_each_accepted_once() {
    let s = TestServer::start().await;
    let mut tasks = Vec::new();
    for i in 0..200 {
        let client = s.client.clone();
        let url = s.url("/api/v1/jobs");
        tasks.push(tokio::spawn(async move {
            let r = client
                .post(url)
                .json(&json!({"kind": "sleep", "spec": {"steps": 1, "value": i}}))
                .send()
                .await
                .unwrap();
            (
                r.status().as_u16(),
                r.json::<serde_json::Value>().await.unwrap(),
            )
        }));
    }
    let mut ids = std::collections::HashSet::new();
    for t in tasks {
        let (code, job) = t.await.unwrap();
        assert_eq!(code, 201, "{job}");
        assert!(ids.insert(job["id"].as_str().unwrap().to_string()));
    }
    assert_eq!(ids.len(), 200);
    assert_eq!(s.job_rows().await, 200);

    // 50 keys, each sent 4 times at once: 50 jobs, every repeat answered with its key's job.
    let mut tasks = Vec::new();
    for i in 0..200 {
        let client = s.client.clone();
        let url = s.url("/api/v1/jobs");
        let key = format!("batch-{}", i % 50);
        tasks.push(tokio::spawn(async move {
            let r = client
                .post(url)
                .header("Idempotency-Key", key.clone())
                .json(&json!({"kind": "sleep", "spec": {"steps": 1, "value": i % 50}}))
                .send()
                .await
                .unwrap();
            (
                key,
                r.status().as_u16(),
                r.json::<serde_json::Value>().await.unwrap(),
            )
        }));
    }
    let mut by_key: std::collections::HashMap<String, std::collections::HashSet<String>> =
        Default::default();
    let mut created = 0;
    for t in tasks {
        let (key, code, job) = t.await.unwrap();
        assert!(code == 201 || code == 200, "{code} {job}");
        created += usize::from(code == 201);
        by_key
            .entry(key)
            .or_default()
            .insert(job["id"].as_str().unwrap().to_string());
    }
    assert_eq!(created, 50);
    assert_eq!(by_key.len(), 50);
    assert!(by_key.values().all(|ids| ids.len() == 1));
    assert_eq!(s.job_rows().await, 250);
    s.stop().await;
}
