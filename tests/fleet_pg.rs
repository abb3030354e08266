//! A fleet on PostgreSQL, with the real binary: `demcal serve --no-local-workers` in front of
//! `demcal worker` processes. Exactly-once draining by three workers, SIGKILL and SIGSTOP of a
//! worker mid-job, the crash cap, cancellation across processes, a PostgreSQL restart in the middle
//! of a campaign, and results bit-identical to the embedded SQLite path.

mod fleet_common;
mod pg_common;
mod server_common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::{Duration, Instant};

use demcal::store::{JobStatus, RunRow};
use fleet_common::{Api, Proc, long_scene, rt, scene, snapshot, worker, write_config};
use pg_common::{PrivatePg, TestDb, wait_for};
use serde_json::{Value, json};

/// A result as text without its one wall-clock field (`wall_time_s`, how long the run took on its
/// machine): everything else must match bit for bit across back ends.
fn physics(result: &Value) -> String {
    let mut r = result.clone();
    if let Some(o) = r.as_object_mut() {
        assert!(
            o.remove("wall_time_s").is_some(),
            "a scene result names its wall time"
        );
    }
    r.to_string()
}

fn results_on_sqlite(specs: &[Value], dir: &Path) -> Vec<Value> {
    let db = dir.join("reference.db").display().to_string();
    let config = write_config(dir, 5_000, 3);
    let api = Api::start(&db, &config, true);
    let ids: Vec<String> = specs.iter().map(|s| api.submit(s)).collect();
    ids.iter()
        .map(|id| {
            let j = api.wait_job(id, Duration::from_secs(120), |j| j["status"] == "succeeded");
            assert_eq!(j["status"], "succeeded");
            api.get(&format!("/api/v1/jobs/{id}/result"))
        })
        .collect()
}

#[test]
fn three_workers_drain_300_jobs_exactly_once_with_the_sqlite_results() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 5_000, 3);
    let api = Api::start(&db.url, &config, false);
    let specs: Vec<Value> = (0..300).map(|i| scene(1000 + i, 8, 0.02)).collect();
    let ids: Vec<String> = specs.iter().map(|s| api.submit(s)).collect();
    // An API-only server runs nothing itself.
    std::thread::sleep(Duration::from_millis(700));
    assert!(
        snapshot(&db.url)
            .iter()
            .all(|(j, _)| j.status == JobStatus::Queued),
        "serve --no-local-workers ran a job"
    );
    let mut workers: Vec<Proc> = (0..3)
        .map(|_| worker(&db.url, &config, &["--exit-when-idle", "2"]))
        .collect();
    for w in &mut workers {
        assert!(
            w.wait_exit(Duration::from_secs(300)).success(),
            "worker exit status"
        );
    }
    let snap = snapshot(&db.url);
    assert_eq!(snap.len(), 300);
    let mut per_worker: BTreeMap<String, usize> = BTreeMap::new();
    for (j, run) in &snap {
        assert_eq!(j.status, JobStatus::Succeeded, "job {} {:?}", j.id, j.error);
        assert_eq!(j.attempt, 1, "job {} claimed more than once", j.id);
        assert!(run.is_some(), "job {} has no stored result", j.id);
        let owner = j.lease_owner.clone().unwrap_or_default();
        *per_worker.entry(owner).or_default() += 1;
    }
    eprintln!("jobs per worker: {per_worker:?}");
    assert_eq!(
        per_worker.len(),
        3,
        "all three workers took jobs: {per_worker:?}"
    );
    // Bit for bit the results of the embedded SQLite server, same specs and seeds.
    let by_id: BTreeMap<&str, &RunRow> = snap
        .iter()
        .map(|(j, r)| (j.id.as_str(), r.as_ref().unwrap()))
        .collect();
    let sample: Vec<usize> = (0..300).step_by(15).collect();
    let reference = results_on_sqlite(
        &sample.iter().map(|&i| specs[i].clone()).collect::<Vec<_>>(),
        dir.path(),
    );
    for (k, &i) in sample.iter().enumerate() {
        let pg = &by_id[ids[i].as_str()].result;
        assert_eq!(
            physics(pg),
            physics(&reference[k]),
            "job {i}: PostgreSQL and SQLite results differ"
        );
    }
}

/// Wait until `id` runs with some progress; the lease owner running it.
fn wait_running(url: &str, id: &str, attempt: i64) -> String {
    wait_for(Duration::from_secs(60), "job to run", || {
        snapshot(url).into_iter().find_map(|(j, _)| {
            (j.id == id
                && j.status == JobStatus::Running
                && j.attempt == attempt
                && j.progress > 0.0)
                .then(|| j.lease_owner.clone().unwrap_or_default())
        })
    })
}

#[test]
fn a_sigkilled_worker_s_job_runs_elsewhere_after_its_lease_expires() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 1_500, 3);
    let api = Api::start(&db.url, &config, false);
    let id = api.submit(&long_scene());
    let a = worker(&db.url, &config, &[]);
    let owner_a = wait_running(&db.url, &id, 1);
    a.signal(libc::SIGKILL);
    drop(a);
    let _b = worker(&db.url, &config, &[]);
    let j = api.wait_job(&id, Duration::from_secs(120), |j| {
        j["status"] == "succeeded"
    });
    assert_eq!(j["attempt"], 2, "{j}");
    assert_eq!(j["crash_count"], 1, "{j}");
    let snap = snapshot(&db.url);
    let (row, run) = &snap[0];
    assert_ne!(row.lease_owner.as_deref(), Some(owner_a.as_str()));
    assert!(run.is_some());
}

#[test]
fn a_worker_paused_past_its_lease_does_not_overwrite_the_rerun() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 1_500, 3);
    let api = Api::start(&db.url, &config, false);
    let id = api.submit(&long_scene());
    let a = worker(&db.url, &config, &[]);
    let owner_a = wait_running(&db.url, &id, 1);
    a.signal(libc::SIGSTOP);
    let _b = worker(&db.url, &config, &[]);
    api.wait_job(&id, Duration::from_secs(120), |j| {
        j["status"] == "succeeded"
    });
    let before = snapshot(&db.url);
    let (row_b, run_b) = &before[0];
    assert_eq!(row_b.attempt, 2);
    assert_ne!(row_b.lease_owner.as_deref(), Some(owner_a.as_str()));
    let run_b = run_b.clone().expect("rerun's result");
    // Wake the paused worker: its heartbeat finds the lease gone and it writes nothing.
    a.signal(libc::SIGCONT);
    std::thread::sleep(Duration::from_secs(4));
    let after = snapshot(&db.url);
    let (row, run) = &after[0];
    let run = run.clone().unwrap();
    assert_eq!(
        (
            row.status,
            row.attempt,
            row.finished_at,
            row.lease_owner.clone()
        ),
        (
            row_b.status,
            2,
            row_b.finished_at,
            row_b.lease_owner.clone()
        )
    );
    assert_eq!(
        (run.created_at, run.wall_time_s, run.result.to_string()),
        (
            run_b.created_at,
            run_b.wall_time_s,
            run_b.result.to_string()
        ),
        "the paused worker overwrote the rerun's result"
    );
}

#[test]
fn a_job_that_keeps_killing_its_workers_stops_at_max_crashes() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 1_000, 2);
    let api = Api::start(&db.url, &config, false);
    let id = api.submit(&long_scene());
    for attempt in 1..=2 {
        let w = worker(&db.url, &config, &[]);
        wait_running(&db.url, &id, attempt);
        w.signal(libc::SIGKILL);
        drop(w);
    }
    let j = api.wait_job(&id, Duration::from_secs(30), |j| j["status"] == "failed");
    assert_eq!(j["crash_count"], 2, "{j}");
    let error = j["error"].as_str().unwrap_or_default();
    assert!(error.contains("crashed 2 times (cap 2)"), "{error}");
}

#[test]
fn cancel_reaches_a_job_running_on_another_process_within_2_s() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 5_000, 3);
    let api = Api::start(&db.url, &config, false);
    let id = api.submit(&long_scene());
    let _w = worker(&db.url, &config, &[]);
    wait_running(&db.url, &id, 1);
    let t0 = Instant::now();
    let r = api
        .client
        .delete(format!("{}/api/v1/jobs/{id}", api.base))
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 202);
    let j = api.wait_job(&id, Duration::from_secs(10), |j| j["status"] != "running");
    let took = t0.elapsed();
    assert_eq!(j["status"], "cancelled", "{j}");
    assert!(took < Duration::from_secs(2), "cancel took {took:?}");
    eprintln!("cancel across processes took {took:?}");
}

/// The campaign of tests/server_crash.rs: 4 path points, 15 Box–Behnken runs, 2 verifications.
fn campaign_plan() -> Value {
    let mut scene = server_common::tiny_scene();
    scene["duration_s"] = json!(0.4);
    scene["generators"][0]["count"] = json!(30);
    json!({
        "name": "fleet-check", "template": scene,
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

fn wait_campaign(api: &Api, id: &str) -> Value {
    wait_for(Duration::from_secs(600), "campaign to finish", || {
        api.try_get(&format!("/api/v1/campaigns/{id}"))
            .filter(|c| c["status"] != "running")
    })
}

/// `(stage, run order) → result` of a finished campaign, via the API.
fn campaign_results(api: &Api, c: &Value) -> BTreeMap<(String, i64), String> {
    c["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .map(|r| {
            let job = r["job_id"].as_str().expect("job_id");
            (
                (
                    r["stage"].as_str().unwrap().to_string(),
                    r["run_order"].as_i64().unwrap(),
                ),
                physics(&api.get(&format!("/api/v1/jobs/{job}/result"))),
            )
        })
        .collect()
}

#[test]
fn a_postgres_restart_mid_campaign_loses_nothing_and_repeats_nothing() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let pg = PrivatePg::start();
    let db = rt().block_on(TestDb::create_on(&pg.admin_url()));
    let config = write_config(dir.path(), 8_000, 3);
    let api = Api::start(&db.url, &config, false);
    let _workers: Vec<Proc> = (0..2).map(|_| worker(&db.url, &config, &[])).collect();
    let c = api.post("/api/v1/campaigns", &campaign_plan());
    let id = c["id"].as_str().unwrap().to_string();
    assert_eq!(c["runs_planned"], 21);
    wait_for(Duration::from_secs(300), "some runs done", || {
        let snap = snapshot(&db.url);
        let done = snap
            .iter()
            .filter(|(j, _)| j.status == JobStatus::Succeeded)
            .count();
        (done >= 6).then_some(())
    });
    pg.restart(Duration::from_secs(2));
    let c = wait_campaign(&api, &id);
    assert_eq!(c["status"], "succeeded", "{}", c["error"]);
    let snap = snapshot(&db.url);
    assert_eq!(snap.len(), 21);
    for (j, run) in &snap {
        assert_eq!(j.status, JobStatus::Succeeded, "{:?}", j.error);
        assert_eq!((j.attempt, j.crash_count), (1, 0), "job {} ran twice", j.id);
        assert!(run.is_some());
    }
    let on_pg = campaign_results(&api, &c);
    let fits_pg = c["fits"].to_string();
    drop(api);

    // The same campaign on the embedded SQLite server: the same numbers, bit for bit.
    let sqlite = dir.path().join("campaign.db").display().to_string();
    let reference = Api::start(&sqlite, &config, true);
    let c2 = reference.post("/api/v1/campaigns", &campaign_plan());
    let c2 = wait_campaign(&reference, c2["id"].as_str().unwrap());
    assert_eq!(c2["status"], "succeeded");
    assert_eq!(campaign_results(&reference, &c2), on_pg);
    assert_eq!(c2["fits"].to_string(), fits_pg);
    let ids: BTreeSet<&str> = snap.iter().map(|(j, _)| j.id.as_str()).collect();
    assert_eq!(ids.len(), 21);
}

#[test]
fn when_the_server_dies_a_worker_takes_over_driving_the_campaign() {
    let _serial = fleet_common::serial();
    let dir = tempfile::tempdir().unwrap();
    let db = rt().block_on(TestDb::create());
    let config = write_config(dir.path(), 2_000, 3);
    let api = Api::start(&db.url, &config, false);
    let store_holder = |url: &str| {
        rt().block_on(async {
            let s = demcal::store::Store::open(&demcal::store::StoreOptions::new(url.to_string()))
                .await
                .unwrap();
            let h = s.role_holder("campaign_driver").await.unwrap();
            s.close().await;
            h.map(|(owner, _)| owner)
        })
    };
    // The server starts first, so it holds the driver role before any worker asks.
    let server_driver = wait_for(Duration::from_secs(10), "the server to drive", || {
        store_holder(&db.url)
    });
    let _workers: Vec<Proc> = (0..2).map(|_| worker(&db.url, &config, &[])).collect();
    let c = api.post("/api/v1/campaigns", &campaign_plan());
    let id = c["id"].as_str().unwrap().to_string();
    // Kill the server once the path stage is done (the server advanced it).
    wait_for(Duration::from_secs(300), "the path stage done", || {
        let snap = snapshot(&db.url);
        (snap.len() > 4).then_some(())
    });
    assert_eq!(
        store_holder(&db.url).as_deref(),
        Some(server_driver.as_str())
    );
    drop(api); // SIGKILL
    // Workers alone finish the campaign: one of them takes the role once the lease expires.
    let status = wait_for(Duration::from_secs(300), "the campaign to finish", || {
        rt().block_on(async {
            let s = demcal::store::Store::open(&demcal::store::StoreOptions::new(db.url.clone()))
                .await
                .unwrap();
            let c = s.campaign(&id).await.unwrap().unwrap();
            s.close().await;
            (c.status != demcal::store::CampaignStatus::Running).then_some(c.status)
        })
    });
    assert_eq!(status, demcal::store::CampaignStatus::Succeeded);
    let holder = store_holder(&db.url).expect("a worker drives");
    assert_ne!(holder, server_driver, "the role moved to a worker");
    let snap = snapshot(&db.url);
    assert_eq!(snap.len(), 21);
    assert!(
        snap.iter()
            .all(|(j, r)| j.status == JobStatus::Succeeded && j.attempt == 1 && r.is_some())
    );
}
