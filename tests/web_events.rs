//! `GET /api/v1/events` over HTTP: job and campaign changes arrive as Server-Sent Events while
//! they happen, `?since=` replays what changed after a page was read, a job written by another
//! process (straight into the database file) is seen too, bad parameters are 400, auth applies,
//! and an open stream does not hold up the server's shutdown.

mod server_common;

use std::time::{Duration, Instant};

use demcal::jobs::FnKind;
use demcal::lab::{LabError, RunContext};
use serde_json::{Value, json};
use server_common::{TestServer, surface_truth, test_config, test_registry};

/// The `surface` experiment of the other server tests, taking 150 ms per run, so that a
/// campaign lasts several polls of the feed and its stages can be seen one by one.
fn slow_surface_kind() -> FnKind {
    FnKind::new(
        "slow_surface",
        |spec: &Value| match spec.get("x").and_then(Value::as_array) {
            Some(a) if a.len() == 3 && a.iter().all(|v| v.as_f64().is_some()) => Ok(()),
            _ => Err(LabError::invalid("x", "must be an array of 3 numbers")),
        },
        |spec: &Value, ctx: &RunContext| {
            let x: Vec<f64> = spec["x"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(Value::as_f64)
                .collect();
            let seed = spec.get("seed").and_then(Value::as_u64).unwrap_or(0);
            std::thread::sleep(Duration::from_millis(150));
            ctx.progress(1.0);
            Ok(
                json!({"y": surface_truth(&x) + 1e-4 * (seed % 7) as f64, "seed": seed,
                      "input_hash": demcal::provenance::input_hash(spec),
                      "engine_version": demcal::provenance::ENGINE_VERSION}),
            )
        },
        |_| None,
    )
    .with_experiment_field()
}

/// Reads `event:`/`data:` pairs from an open SSE response.
struct Events {
    resp: reqwest::Response,
    buf: String,
}

impl Events {
    async fn open(s: &TestServer, query: &str) -> Events {
        let resp = s
            .client
            .get(s.url(&format!("/api/v1/events{query}")))
            .send()
            .await
            .expect("events");
        assert_eq!(resp.status().as_u16(), 200);
        assert_eq!(
            resp.headers()["content-type"].to_str().unwrap(),
            "text/event-stream"
        );
        Events {
            resp,
            buf: String::new(),
        }
    }

    /// The next event (name, data), or `None` after `timeout`.
    async fn next(&mut self, timeout: Duration) -> Option<(String, Value)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(end) = self.buf.find("\n\n") {
                let block: String = self.buf.drain(..end + 2).collect();
                let mut name = String::from("message");
                let mut data = String::new();
                for line in block.lines() {
                    if let Some(v) = line.strip_prefix("event:") {
                        name = v.trim().to_string();
                    } else if let Some(v) = line.strip_prefix("data:") {
                        data.push_str(v.trim_start());
                    }
                }
                if data.is_empty() {
                    continue; // a keep-alive comment
                }
                let v = serde_json::from_str(&data).unwrap_or(Value::String(data));
                return Some((name, v));
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            match tokio::time::timeout(left, self.resp.chunk()).await {
                Ok(Ok(Some(bytes))) => self.buf.push_str(&String::from_utf8_lossy(&bytes)),
                _ => return None,
            }
        }
    }

    /// Events until `pred` holds for one (which is returned), within `timeout`.
    async fn until(
        &mut self,
        timeout: Duration,
        pred: impl Fn(&str, &Value) -> bool,
    ) -> (String, Value) {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline
                .checked_duration_since(Instant::now())
                .expect("timed out waiting for an event");
            let (name, v) = self
                .next(left)
                .await
                .expect("timed out waiting for an event");
            if pred(&name, &v) {
                return (name, v);
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn job_changes_stream_while_they_happen() {
    let s = TestServer::start().await;
    let mut ev = Events::open(&s, "").await;
    let (code, j) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 40, "step_ms": 25}}),
        )
        .await;
    assert_eq!(code, 201);
    let id = j["id"].as_str().unwrap().to_string();
    let is = |status: &'static str| {
        let id = id.clone();
        move |name: &str, v: &Value| {
            name == "job" && v["id"] == id.as_str() && v["status"] == status
        }
    };
    let (_, queued_or_running) = ev
        .until(Duration::from_secs(10), {
            let id = id.clone();
            move |n, v| n == "job" && v["id"] == id.as_str()
        })
        .await;
    assert!(matches!(
        queued_or_running["status"].as_str(),
        Some("queued" | "running")
    ));
    assert_eq!(queued_or_running["kind"], "sleep");
    // Progress between 0 and 1 while running, then the end.
    let (_, partial) = ev
        .until(Duration::from_secs(10), {
            let id = id.clone();
            move |n, v| {
                n == "job"
                    && v["id"] == id.as_str()
                    && v["status"] == "running"
                    && v["progress"].as_f64().is_some_and(|p| p > 0.0 && p < 1.0)
            }
        })
        .await;
    assert!(partial["progress"].as_f64().unwrap() < 1.0);
    let (_, done) = ev.until(Duration::from_secs(20), is("succeeded")).await;
    assert_eq!(done["progress"], 1.0);
    assert!(done["updated_at"].as_i64().unwrap() > 0);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn since_replays_changes_after_a_page_was_read() {
    let s = TestServer::start().await;
    let t0 = chrono::Utc::now().timestamp_millis();
    let (_, j) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "sleep", "spec": {"steps": 1}}),
        )
        .await;
    let id = j["id"].as_str().unwrap().to_string();
    s.wait_job(&id, Duration::from_secs(20)).await;
    // Connected after the job finished: the replay still has it.
    let mut ev = Events::open(&s, &format!("?since={t0}")).await;
    let (_, v) = ev
        .until(Duration::from_secs(5), |n, v| {
            n == "job" && v["id"] == id.as_str()
        })
        .await;
    assert_eq!(v["status"], "succeeded");
    // From later on, nothing of it is replayed.
    let later = chrono::Utc::now().timestamp_millis() + 1;
    let mut quiet = Events::open(&s, &format!("?since={later}")).await;
    assert!(quiet.next(Duration::from_millis(800)).await.is_none());
    for bad in ["?since=-1", "?since=abc", "?nope=1"] {
        let r = s
            .client
            .get(s.url(&format!("/api/v1/events{bad}")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 400, "{bad}");
        let e: Value = r.json().await.unwrap();
        assert_eq!(e["error"]["code"], "bad_parameter");
    }
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn campaign_progress_and_stage_changes_are_sent() {
    let dir = tempfile::tempdir().unwrap();
    let s = TestServer::start_with(
        test_config(&dir.path().join("demcal.db")),
        test_registry().with(slow_surface_kind()),
    )
    .await;
    let mut ev = Events::open(&s, "").await;
    let plan = json!({
        "name": "events-surface",
        "template": {"experiment": "slow_surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "a", "path": "/x/0"}, {"name": "b", "path": "/x/1"}, {"name": "c", "path": "/x/2"}],
        "responses": [{"name": "y", "target": 45.0}], "sequential": {"enabled": false},
        "steepest": {"start": [0.0, 0.1, 0.0], "step": [0.2, 0.05, 0.1], "points": 3},
        "box_behnken": {"centre_points": 3},
        "verification": {"replicates": 2},
        "seed": 3
    });
    let (code, c) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 201, "{c}");
    let id = c["id"].as_str().unwrap().to_string();
    let mut stages = Vec::new();
    let mut succeeded_counts = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let left = deadline
            .checked_duration_since(Instant::now())
            .expect("campaign events");
        let (name, v) = ev.next(left).await.expect("campaign events");
        if name != "campaign" || v["id"] != id.as_str() {
            continue;
        }
        let stage = v["stage"].as_str().unwrap().to_string();
        if stages.last() != Some(&stage) {
            stages.push(stage);
        }
        succeeded_counts.push(v["runs_succeeded"].as_i64().unwrap());
        if v["status"] == "succeeded" {
            assert_eq!(v["runs_total"], v["runs_succeeded"]);
            break;
        }
    }
    assert_eq!(
        stages.first().map(String::as_str),
        Some("steepest"),
        "{stages:?}"
    );
    assert!(stages.contains(&"box_behnken".to_string()), "{stages:?}");
    assert_eq!(
        stages.last().map(String::as_str),
        Some("done"),
        "{stages:?}"
    );
    assert!(
        succeeded_counts.windows(2).all(|w| w[0] <= w[1]),
        "run counts only grow: {succeeded_counts:?}"
    );
    assert!(succeeded_counts.len() >= 3, "{succeeded_counts:?}");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_change_written_by_another_process_is_seen() {
    let s = TestServer::start().await;
    let mut ev = Events::open(&s, "").await;
    // Another writer on the same database file (as a worker of the fleet would be): the feed
    // reads the store, so it sees this job without any in-process notification.
    let other = demcal::store::Store::open(&demcal::store::StoreOptions::new(
        s.db_path.display().to_string(),
    ))
    .await
    .unwrap();
    let job = demcal::store::NewJob {
        id: "from-another-process".into(),
        kind: "sleep".into(),
        spec: json!({"steps": 100000}),
        input_hash: "x".into(),
        priority: -1000,
        idempotency_key: None,
        request_hash: "x".into(),
        campaign_id: None,
    };
    other.submit_job(&job).await.unwrap();
    let (_, v) = ev
        .until(Duration::from_secs(10), |n, v| {
            n == "job" && v["id"] == "from-another-process"
        })
        .await;
    assert!(matches!(v["status"].as_str(), Some("queued" | "running")));
    other.cancel_job("from-another-process").await.unwrap();
    let (_, v) = ev
        .until(Duration::from_secs(10), |n, v| {
            n == "job"
                && v["id"] == "from-another-process"
                && v["status"] != "queued"
                && v["status"] != "running"
                || (n == "job"
                    && v["id"] == "from-another-process"
                    && v["cancel_requested"] == true)
        })
        .await;
    assert!(
        v["status"] == "cancelled" || v["cancel_requested"] == true,
        "{v}"
    );
    other.close().await;
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn events_need_a_read_token_when_tokens_are_on_and_shutdown_ends_streams() {
    let s = TestServer::start().await;
    let token = s.create_token("a", demcal::store::Role::Admin).await;
    // The session the login form starts (the cookie is its id, not the token).
    let store = demcal::store::Store::open(&demcal::store::StoreOptions::new(
        s.db_path.display().to_string(),
    ))
    .await
    .unwrap();
    let (session, _) = store.create_session(&token, 60_000).await.unwrap().unwrap();
    store.close().await;
    let r = s.client.get(s.url("/api/v1/events")).send().await.unwrap();
    assert_eq!(r.status().as_u16(), 401);
    let by_cookie = s
        .client
        .get(s.url("/api/v1/events"))
        .header("cookie", format!("demcal_session={session}"))
        .send()
        .await
        .unwrap();
    assert_eq!(
        by_cookie.status().as_u16(),
        200,
        "the dashboard's login cookie"
    );
    let mut open = s
        .client
        .get(s.url("/api/v1/events"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap();
    assert_eq!(open.status().as_u16(), 200);
    // Two streams open: the graceful shutdown still completes, and they end.
    let started = Instant::now();
    tokio::time::timeout(Duration::from_secs(10), s.stop())
        .await
        .expect("shutdown with open event streams");
    assert!(started.elapsed() < Duration::from_secs(10));
    let end = tokio::time::timeout(Duration::from_secs(5), async {
        while let Ok(Some(_)) = open.chunk().await {}
    })
    .await;
    assert!(end.is_ok(), "the stream ended");
    drop(by_cookie);
}
