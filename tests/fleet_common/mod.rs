//! Shared by the `fleet_*` tests: the real `demcal serve` and `demcal worker` binaries as child
//! processes (killed on drop), an HTTP client for the server, and direct reads of the store.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use demcal::store::{JobRow, RunRow, Store, StoreOptions};
use serde_json::{Value, json};

use crate::pg_common::wait_for;

/// The fleet tests start several processes each and time leases in seconds; on a small machine
/// they run one at a time (each test holds this for its duration).
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime")
}

/// A child process killed on drop.
pub struct Proc {
    pub child: Child,
}

impl Proc {
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        assert_eq!(unsafe { libc::kill(self.pid(), sig) }, 0, "kill({sig})");
    }
    /// Wait for the process to exit by itself; its exit status.
    pub fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        wait_for(timeout, "process to exit", || {
            self.child.try_wait().expect("try_wait")
        })
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A config overlay with short leases so faults resolve in seconds.
pub fn write_config(dir: &Path, lease_ms: u64, max_crashes: i64) -> PathBuf {
    let path = dir.join(format!("fleet-{lease_ms}-{max_crashes}.toml"));
    std::fs::write(
        &path,
        format!(
            "[server]\ncampaign_poll_ms = 100\n[queue]\nheartbeat_ms = 100\nlease_ms = {lease_ms}\n\
             poll_ms = 200\nmax_crashes = {max_crashes}\n"
        ),
    )
    .unwrap();
    path
}

pub struct Api {
    pub base: String,
    pub client: reqwest::blocking::Client,
    _proc: Proc,
}

impl Api {
    /// `demcal serve` on `db`; `local` = with its own workers (the SQLite reference), else API only.
    pub fn start(db: &str, config: &Path, local: bool) -> Api {
        Self::start_with(db, config, local.then_some(2))
    }

    /// `demcal serve` with `local` worker slots (`--workers`), or none (`--no-local-workers`).
    pub fn start_with(db: &str, config: &Path, local: Option<usize>) -> Api {
        let port = free_port();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_demcal"));
        cmd.args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--db", db])
            .arg("--config")
            .arg(config)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        if let Some(n) = local {
            cmd.args(["--workers", &n.to_string()]);
        } else {
            cmd.arg("--no-local-workers");
        }
        let api = Api {
            base: format!("http://127.0.0.1:{port}"),
            client: reqwest::blocking::Client::builder()
                .timeout(Duration::from_secs(10))
                .build()
                .unwrap(),
            _proc: Proc {
                child: cmd.spawn().expect("spawn demcal serve"),
            },
        };
        wait_for(Duration::from_secs(30), "server to come up", || {
            api.client
                .get(format!("{}/health", api.base))
                .send()
                .ok()
                .filter(|r| r.status().is_success())
        });
        api
    }

    /// GET, `None` on a transport error or a non-2xx answer (the database may be restarting).
    pub fn try_get(&self, path: &str) -> Option<Value> {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .ok()?;
        r.status().is_success().then(|| r.json().ok()).flatten()
    }

    pub fn get(&self, path: &str) -> Value {
        self.try_get(path)
            .unwrap_or_else(|| panic!("GET {path} failed"))
    }

    pub fn post(&self, path: &str, body: &Value) -> Value {
        let r = self
            .client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .expect("post");
        assert!(r.status().is_success(), "POST {path}: {}", r.status());
        r.json().expect("json")
    }

    pub fn submit(&self, spec: &Value) -> String {
        let j = self.post("/api/v1/jobs", &json!({"kind": "scene", "spec": spec}));
        j["id"].as_str().expect("job id").to_string()
    }

    pub fn job(&self, id: &str) -> Value {
        self.get(&format!("/api/v1/jobs/{id}"))
    }

    pub fn wait_job(&self, id: &str, timeout: Duration, pred: impl Fn(&Value) -> bool) -> Value {
        wait_for(timeout, &format!("job {id}"), || {
            self.try_get(&format!("/api/v1/jobs/{id}")).filter(&pred)
        })
    }
}

pub fn worker(db: &str, config: &Path, extra: &[&str]) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args(["worker", "--db", db, "--threads", "1"])
        .arg("--config")
        .arg(config)
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn demcal worker");
    Proc { child }
}

/// Every job with its stored run, read straight from the database.
pub fn snapshot(url: &str) -> Vec<(JobRow, Option<RunRow>)> {
    rt().block_on(async {
        let store = Store::open(&StoreOptions::new(url.to_string()))
            .await
            .expect("open store");
        let (jobs, _) = store.list_jobs(&Default::default(), 5000, 0).await.unwrap();
        let mut out = Vec::new();
        for j in jobs {
            let run = store.run(&j.id).await.unwrap();
            out.push((j, run));
        }
        store.close().await;
        out
    })
}

/// A drop of `count` spheres for `duration_s` simulated seconds.
pub fn scene(seed: u64, count: u64, duration_s: f64) -> Value {
    let mut s = crate::server_common::tiny_scene();
    s["seed"] = json!(seed);
    s["generators"][0]["count"] = json!(count);
    s["duration_s"] = json!(duration_s);
    s
}

/// A job of a few seconds of wall time, with progress reports along the way.
pub fn long_scene() -> Value {
    scene(11, 60, 6.0)
}
