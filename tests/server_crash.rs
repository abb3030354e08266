//! Crash safety of the real binary: `demcal serve` on a temporary SQLite file runs a small
//! campaign on a real experiment, is killed with SIGKILL in the middle of it, and is started again
//! on the same file. The campaign must finish; every run stored before the kill must be kept
//! unchanged (same job ids, attempt, start and finish times, result, run-row timestamp) and not run
//! again; jobs the kill interrupted are counted as crashes and rerun.

mod server_common;

use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

struct Server {
    child: Child,
    base: String,
    client: reqwest::blocking::Client,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn start(db: &std::path::Path, config: &std::path::Path) -> Server {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_demcal"))
        .args([
            "serve",
            "--bind",
            &format!("127.0.0.1:{port}"),
            "--db",
            &db.display().to_string(),
            "--workers",
            "2",
        ])
        .arg("--config")
        .arg(config)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn demcal serve");
    let s = Server {
        child,
        base: format!("http://127.0.0.1:{port}"),
        client: reqwest::blocking::Client::new(),
    };
    let t0 = Instant::now();
    while s.client.get(format!("{}/health", s.base)).send().is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "server did not come up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    s
}

impl Server {
    fn get(&self, path: &str) -> Value {
        let r = self
            .client
            .get(format!("{}{path}", self.base))
            .send()
            .expect("get");
        assert!(r.status().is_success(), "{path}: {}", r.status());
        r.json().expect("json")
    }
}

/// Every job of the campaign by id: (status, attempt, crash_count, started_at, finished_at).
fn jobs(s: &Server, campaign: &str) -> BTreeMap<String, Value> {
    let page = s.get(&format!("/api/v1/jobs?campaign_id={campaign}&limit=500"));
    page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| (j["id"].as_str().unwrap().to_string(), j.clone()))
        .collect()
}

fn run_created_at(db: &std::path::Path) -> BTreeMap<String, (i64, f64)> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let store =
            demcal::store::Store::open(&demcal::store::StoreOptions::new(db.display().to_string()))
                .await
                .unwrap();
        let (all, _) = store.list_jobs(&Default::default(), 500, 0).await.unwrap();
        let mut out = BTreeMap::new();
        for j in all {
            if let Some(run) = store.run(&j.id).await.unwrap() {
                out.insert(j.id.clone(), (run.created_at, run.wall_time_s));
            }
        }
        store.close().await;
        out
    })
}

#[test]
fn sigkill_mid_campaign_then_restart_finishes_it_without_rerunning_stored_runs() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("demcal.db");
    let config = dir.path().join("serve.toml");
    std::fs::write(&config, "[server]\ncampaign_poll_ms = 100\n[queue]\nheartbeat_ms = 100\nlease_ms = 3000\npoll_ms = 50\n").unwrap();

    // 4 path points + 15 Box–Behnken runs + 2 verification runs of a 40-sphere drop.
    let mut scene = server_common::tiny_scene();
    scene["duration_s"] = json!(0.6);
    scene["generators"][0]["count"] = json!(40);
    let plan = json!({
        "name": "crash-check", "template": scene,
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
    });

    let mut s = start(&db, &config);
    let r = s
        .client
        .post(format!("{}/api/v1/campaigns", s.base))
        .json(&plan)
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 201);
    let c: Value = r.json().unwrap();
    let id = c["id"].as_str().unwrap().to_string();
    assert_eq!(c["runs_planned"], 21);

    // Kill once the path is done and the Box–Behnken stage is under way, with jobs running.
    let t0 = Instant::now();
    let before = loop {
        let js = jobs(&s, &id);
        let done = js.values().filter(|j| j["status"] == "succeeded").count();
        let running = js.values().filter(|j| j["status"] == "running").count();
        if done >= 7 && running >= 1 {
            break js;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "campaign too slow to reach the kill point"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    s.child.kill().expect("SIGKILL"); // std's kill() is SIGKILL on Unix
    s.child.wait().unwrap();
    let results_before: BTreeMap<String, Value> = before
        .iter()
        .filter(|(_, j)| j["status"] == "succeeded")
        .map(|(id, _)| (id.clone(), Value::Null))
        .collect();
    // What the file holds after the kill: the succeeded runs at least as many as we saw.
    let runs_at_kill = run_created_at(&db);
    for jid in results_before.keys() {
        assert!(
            runs_at_kill.contains_key(jid),
            "succeeded job {jid} has no stored run after the kill"
        );
    }

    let s = start(&db, &config);
    // Results of the runs stored before the kill, read after the restart, before they could change.
    let kept: BTreeMap<String, Value> = runs_at_kill
        .keys()
        .map(|jid| (jid.clone(), s.get(&format!("/api/v1/jobs/{jid}/result"))))
        .collect();
    let t1 = Instant::now();
    let c = loop {
        let c = s.get(&format!("/api/v1/campaigns/{id}"));
        if c["status"] != "running" {
            break c;
        }
        assert!(
            t1.elapsed() < Duration::from_secs(300),
            "campaign not finished after restart (stage {})",
            c["stage"]
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    assert_eq!(c["stage"], "done");
    let runs = c["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 21);
    assert!(runs.iter().all(|r| r["job_status"] == "succeeded"));

    let after = jobs(&s, &id);
    let runs_after = run_created_at(&db);
    assert_eq!(runs_after.len(), 21, "one stored run per design point");
    let mut interrupted = 0;
    for (jid, j0) in &before {
        let j1 = &after[jid];
        if j0["status"] == "succeeded" {
            for key in [
                "attempt",
                "crash_count",
                "started_at",
                "finished_at",
                "input_hash",
                "status",
            ] {
                assert_eq!(
                    j0[key], j1[key],
                    "job {jid}: {key} changed across the crash"
                );
            }
        }
        if j0["status"] == "running" && !runs_at_kill.contains_key(jid) {
            interrupted += 1;
            assert_eq!(
                j1["crash_count"], 1,
                "job {jid} was running at the kill: {j1}"
            );
            assert_eq!(
                j1["attempt"],
                j0["attempt"].as_i64().unwrap() + 1,
                "job {jid} reran once: {j1}"
            );
        }
    }
    assert!(interrupted >= 1, "no job was interrupted by the kill");
    for (jid, (created, wall)) in &runs_at_kill {
        assert_eq!(
            runs_after[jid],
            (*created, *wall),
            "run of job {jid} rewritten after the restart"
        );
        assert_eq!(
            s.get(&format!("/api/v1/jobs/{jid}/result")),
            kept[jid],
            "result of job {jid} changed"
        );
        assert_eq!(after[jid]["status"], "succeeded");
    }
    // Runs stored before the kill were not started again: their start is before the kill's restart.
    let restart_ms = chrono::Utc::now().timestamp_millis() - t1.elapsed().as_millis() as i64;
    for jid in runs_at_kill.keys() {
        let started =
            chrono::DateTime::parse_from_rfc3339(after[jid]["started_at"].as_str().unwrap())
                .unwrap()
                .timestamp_millis();
        assert!(started < restart_ms, "job {jid} started after the restart");
    }
    assert!(c["fits"]["kinetic_energy_j"]["r2"].is_number());
    assert_eq!(c["verification"][0]["n"], 2);
    let mut seeds: Vec<u64> = runs.iter().map(|r| r["seed"].as_u64().unwrap()).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(seeds.len(), 21);
    drop(s); // Server::drop kills the second process
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
