//! Shared by the `server_*` tests: a real server on an ephemeral port with a temporary SQLite
//! file, an HTTP client, and a tiny `sleep` job kind (steps of a few milliseconds with progress
//! and cancellation checks) for testing queue semantics without simulation cost.
#![allow(dead_code)]

use std::time::Duration;

use demcal::api::ServerConfig;
use demcal::jobs::{FnKind, Registry};
use demcal::lab::{LabError, RunContext};
use serde_json::{Value, json};

pub struct TestServer {
    pub base: String,
    pub db_path: std::path::PathBuf,
    pub client: reqwest::Client,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    handle: Option<tokio::task::JoinHandle<()>>,
    _dir: Option<tempfile::TempDir>,
}

pub fn test_config(db: &std::path::Path) -> ServerConfig {
    let mut c = ServerConfig::defaults();
    c.server.database_url = db.display().to_string();
    c.server.campaign_poll_ms = 100;
    c.queue.workers = 2;
    c.queue.heartbeat_ms = 50;
    c.queue.lease_ms = 5_000;
    c.queue.poll_ms = 50;
    c.limits.max_particles = 5_000;
    c.limits.max_body_bytes = 64 * 1024;
    c
}

/// `{"steps": n, "step_ms": m, "value": x, "panic": bool}` → `{"value": 2x, "steps": n}`.
pub fn sleep_kind() -> FnKind {
    FnKind::new(
        "sleep",
        |spec: &Value| {
            let steps = spec
                .get("steps")
                .ok_or_else(|| LabError::invalid("steps", "required: an integer in [1, 100000]"))?;
            match steps.as_u64() {
                Some(1..=100_000) => {}
                _ => {
                    return Err(LabError::invalid(
                        "steps",
                        "must be an integer in [1, 100000]",
                    ));
                }
            }
            if let Some(v) = spec.get("value")
                && !v.is_number()
            {
                return Err(LabError::invalid("value", "must be a number"));
            }
            Ok(())
        },
        |spec: &Value, ctx: &RunContext| {
            let steps = spec["steps"].as_u64().unwrap_or(1);
            let step =
                Duration::from_millis(spec.get("step_ms").and_then(Value::as_u64).unwrap_or(1));
            for i in 0..steps {
                if ctx.cancelled() {
                    return Err(LabError::Cancelled);
                }
                if spec.get("panic").and_then(Value::as_bool) == Some(true) && i == steps / 2 {
                    panic!("deliberate panic at step {i}");
                }
                std::thread::sleep(step);
                ctx.progress((i + 1) as f64 / steps as f64);
            }
            let value = spec.get("value").and_then(Value::as_f64).unwrap_or(0.0);
            Ok(
                json!({"value": 2.0 * value, "steps": steps, "seed": spec.get("seed").cloned().unwrap_or(json!(0)),
                      "input_hash": demcal::provenance::input_hash(spec), "engine_version": demcal::provenance::ENGINE_VERSION}),
            )
        },
        |result: &Value| {
            Some(format!(
                "<svg xmlns=\"http://www.w3.org/2000/svg\"><text>{}</text></svg>",
                result["value"]
            ))
        },
    )
}

/// The response surface the `surface` kind evaluates (actual units), before its noise.
pub fn surface_truth(x: &[f64]) -> f64 {
    40.0 + 3.0 * x[0] + 10.0 * x[1] - 20.0 * x[1] * x[1] + 50.0 * x[0] * x[2] + x[2]
}

/// Noise of amplitude 1e-4 that depends only on the seed (distinct seeds, distinct replicates).
pub fn surface_noise(seed: u64) -> f64 {
    let h = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
    1e-4 * ((h as f64 / (1u64 << 53) as f64) * 2.0 - 1.0)
}

/// `{"experiment": "surface", "x": [a, b, c], "seed": s}` → `{"y": surface_truth(x) + noise(s)}`:
/// a campaign on it must recover the known quadratic.
pub fn surface_kind() -> FnKind {
    FnKind::new(
        "surface",
        |spec: &Value| match spec.get("x").and_then(Value::as_array) {
            Some(a) if a.len() == 3 && a.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)) => {
                Ok(())
            }
            _ => Err(LabError::invalid(
                "x",
                "must be an array of 3 finite numbers",
            )),
        },
        |spec: &Value, ctx: &RunContext| {
            let x: Vec<f64> = spec["x"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let seed = spec.get("seed").and_then(Value::as_u64).unwrap_or(0);
            ctx.progress(1.0);
            Ok(
                json!({"y": surface_truth(&x) + surface_noise(seed), "seed": seed,
                      "input_hash": demcal::provenance::input_hash(spec), "engine_version": demcal::provenance::ENGINE_VERSION}),
            )
        },
        |_| None,
    )
    .with_experiment_field()
}

pub fn test_registry() -> Registry {
    Registry::standard().with(sleep_kind()).with(surface_kind())
}

/// A 20-sphere drop into a cylinder (a few ms of wall time per run).
pub fn tiny_scene() -> Value {
    json!({"experiment": "scene", "seed": 3, "duration_s": 0.1, "gravity_m_s2": [0.0, 0.0, -9.81], "time_step_fraction": 0.2,
        "materials": {"soil": {"density_kg_m3": 2600.0, "shear_modulus_pa": 1e7, "poisson": 0.3}},
        "interactions": [{"pair": ["soil", "soil"], "restitution": 0.4, "static_friction": 0.5, "rolling_friction": 0.1}],
        "generators": [{"material": "soil", "count": 20,
            "region": {"shape": "cylinder", "center_m": [0.0, 0.0, 0.02], "radius_m": 0.01, "height_m": 0.02},
            "radius": {"distribution": "uniform", "min_m": 0.0015, "max_m": 0.002}}],
        "walls": [{"shape": "plane", "material": "soil", "point_m": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                  {"shape": "cylinder", "material": "soil", "center_m": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "radius_m": 0.012, "height_m": 0.05}]})
}

/// Poll a campaign until it leaves `running`.
pub async fn wait_campaign(s: &TestServer, id: &str, timeout: Duration) -> Value {
    let start = std::time::Instant::now();
    loop {
        let (code, c) = s.get(&format!("/api/v1/campaigns/{id}")).await;
        assert_eq!(code, 200, "{c}");
        if c["status"] != "running" {
            return c;
        }
        assert!(
            start.elapsed() < timeout,
            "campaign {id} still at stage {} after {timeout:?}",
            c["stage"]
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

impl TestServer {
    pub async fn start() -> TestServer {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = dir.path().join("demcal.db");
        let mut s = TestServer::start_with(test_config(&db), test_registry()).await;
        s._dir = Some(dir);
        s
    }

    pub async fn start_with(config: ServerConfig, registry: Registry) -> TestServer {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let db_path = std::path::PathBuf::from(&config.server.database_url);
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let handle = tokio::spawn(async move {
            demcal::api::server::run_with(config, registry, listener, async {
                let _ = rx.await;
            })
            .await
            .expect("server run");
        });
        let s = TestServer {
            base: format!("http://{addr}"),
            db_path,
            client: reqwest::Client::new(),
            shutdown: Some(tx),
            handle: Some(handle),
            _dir: None,
        };
        for _ in 0..200 {
            if s.client.get(s.url("/health")).send().await.is_ok() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        s
    }

    /// A token made as `demcal token create` makes it, in the server's database (the first
    /// token cannot be created over HTTP without the bootstrap secret).
    pub async fn create_token(&self, name: &str, role: demcal::store::Role) -> String {
        let store = demcal::store::Store::open(&demcal::store::StoreOptions::new(
            self.db_path.display().to_string(),
        ))
        .await
        .expect("store");
        let (token, _) = store.create_token(name, role).await.expect("token");
        store.close().await;
        token
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("post");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self.client.get(self.url(path)).send().await.expect("get");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn delete(&self, path: &str) -> (u16, Value) {
        let r = self
            .client
            .delete(self.url(path))
            .send()
            .await
            .expect("delete");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// Poll a job until it reaches a terminal state (or panic after `timeout`).
    pub async fn wait_job(&self, id: &str, timeout: Duration) -> Value {
        let start = std::time::Instant::now();
        loop {
            let (code, job) = self.get(&format!("/api/v1/jobs/{id}")).await;
            assert_eq!(code, 200, "{job}");
            if matches!(
                job["status"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            ) {
                return job;
            }
            assert!(
                start.elapsed() < timeout,
                "job {id} still {} after {timeout:?}",
                job["status"]
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Poll until the job is running.
    pub async fn wait_running(&self, id: &str) {
        for _ in 0..500 {
            let (_, job) = self.get(&format!("/api/v1/jobs/{id}")).await;
            if job["status"] == "running" {
                return;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!("job {id} never started");
    }

    /// Rows in the jobs table, read straight from the SQLite file.
    pub async fn job_rows(&self) -> i64 {
        let store = demcal::store::Store::open(&demcal::store::StoreOptions::new(
            self.db_path.display().to_string(),
        ))
        .await
        .expect("open store");
        let n = store.job_total().await.expect("count");
        store.close().await;
        n
    }

    pub async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.handle.take() {
            let _ = h.await;
        }
    }
}
