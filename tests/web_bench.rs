//! Dashboard page times on a store of 10 000 jobs and 100 campaigns (a benchmark, not a timed
//! test: it reports, it does not assert times). Run:
//!
//!   cargo test --release --test web_bench -- --ignored --nocapture
//!
//! The store is filled through `Store` (as workers would: claim, then complete or fail), one
//! campaign runs for real through the server (so its page has fits, ANOVA, surfaces, optimum and
//! verification), then each page is fetched `DEMCAL_BENCH_ROUNDS` times (default 30) in turn and
//! the server-side time to the last byte is reported per page (p50, p90, max), plus the event
//! feed's poll query on this store.

mod server_common;

use std::time::{Duration, Instant};

use demcal::store::{JobStatus, Lease, NewCampaign, NewJob, Store, StoreOptions};
use serde_json::{Value, json};
use server_common::{TestServer, test_config, test_registry, wait_campaign};

const JOBS: usize = 10_000;
const CAMPAIGNS: usize = 100;
/// Jobs left queued (long sleeps; the server's two workers run two of them).
const QUEUED: usize = 300;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

async fn fill(db: &std::path::Path) -> (Vec<String>, usize) {
    let store = Store::open(&StoreOptions::new(db.display().to_string()))
        .await
        .unwrap();
    let plan_text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/campaign_browser.toml"
    ))
    .unwrap();
    let plan_body: Value =
        serde_json::to_value(toml::from_str::<toml::Table>(&plan_text).unwrap()).unwrap();
    let registry = test_registry();
    let limits = test_config(db).limits;
    let plan = demcal::jobs::campaign::check_plan(&plan_body, &registry, &limits).unwrap();
    let mut campaign_jobs = 0;
    for i in 0..CAMPAIGNS - 1 {
        let (mut c, runs): (NewCampaign, _) =
            demcal::jobs::campaign::new_campaign(&plan, None, format!("bench-{i}")).unwrap();
        c.name = format!("bench-campaign-{i:03}");
        campaign_jobs += runs.len();
        store.create_campaign(&c, &runs).await.unwrap();
    }
    let mut ids = Vec::new();
    for i in 0..JOBS - campaign_jobs - 1 {
        let id = format!("bench-job-{i:05}");
        let spec = json!({"steps": 100000, "step_ms": 1, "value": i});
        store
            .submit_job(&NewJob {
                id: id.clone(),
                kind: "sleep".into(),
                spec,
                input_hash: format!("h{i}"),
                priority: 0,
                idempotency_key: None,
                request_hash: format!("r{i}"),
                campaign_id: None,
            })
            .await
            .unwrap();
        ids.push(id);
    }
    // Claimed oldest first: the campaigns' runs (failed: their campaigns end without new runs),
    // then the standalone jobs, all but the newest QUEUED ones.
    let total_claims = campaign_jobs + ids.len() - QUEUED;
    for n in 0..total_claims {
        let job = store
            .claim_next("bench", 60_000, None)
            .await
            .unwrap()
            .unwrap();
        let lease = Lease {
            id: job.id.clone(),
            owner: "bench".into(),
            attempt: job.attempt,
        };
        if job.campaign_id.is_some() || n % 10 == 0 {
            store
                .finish_job(&lease, JobStatus::Failed, Some("bench: not run"))
                .await
                .unwrap();
        } else {
            let result = json!({"value": 2.0 * n as f64, "steps": 100000, "seed": 0,
                                "input_hash": job.input_hash, "engine_version": "bench"});
            store.complete_job(&lease, &result, 0.1).await.unwrap();
        }
    }
    store.close().await;
    (ids, campaign_jobs)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "benchmark: cargo test --release --test web_bench -- --ignored --nocapture"]
async fn dashboard_pages_on_ten_thousand_jobs() {
    let rounds: usize = std::env::var("DEMCAL_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30);
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("demcal.db");
    let t = Instant::now();
    let (ids, campaign_jobs) = fill(&db).await;
    eprintln!(
        "filled: {} standalone + {campaign_jobs} campaign jobs, {} campaigns in {:.1} s",
        ids.len(),
        CAMPAIGNS - 1,
        t.elapsed().as_secs_f64()
    );
    let s = TestServer::start_with(test_config(&db), test_registry()).await;
    // The 100th campaign, run for real (the synthetic `surface` kind, milliseconds per run).
    let plan = json!({
        "name": "bench-surface",
        "template": {"experiment": "surface", "x": [0.0, 0.0, 0.0]},
        "factors": [{"name": "a", "path": "/x/0"}, {"name": "b", "path": "/x/1"}, {"name": "c", "path": "/x/2"}],
        "responses": [{"name": "y", "target": 45.0}], "sequential": {"enabled": false},
        "steepest": {"start": [0.0, 0.1, 0.0], "step": [0.2, 0.05, 0.1], "points": 5},
        "box_behnken": {"centre_points": 5},
        "verification": {"replicates": 3},
        "seed": 11
    });
    // Its runs queue behind the long sleeps: cancel those first, then let it run.
    let (code, c) = s.post("/api/v1/campaigns", &plan).await;
    assert_eq!(code, 201, "{c}");
    let cid = c["id"].as_str().unwrap().to_string();
    for id in &ids[ids.len() - QUEUED..] {
        s.delete(&format!("/api/v1/jobs/{id}")).await;
    }
    let done = wait_campaign(&s, &cid, Duration::from_secs(300)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let (_, all) = s.get("/api/v1/jobs?limit=1").await;
    let (_, camps) = s.get("/api/v1/campaigns?limit=1").await;
    eprintln!("store: {} jobs, {} campaigns", all["total"], camps["total"]);
    assert!(all["total"].as_i64().unwrap() >= JOBS as i64);
    assert_eq!(camps["total"].as_i64().unwrap(), CAMPAIGNS as i64);
    let succeeded = ids.iter().find(|id| id.ends_with("01")).unwrap();
    let pages = vec![
        "/".to_string(),
        "/jobs".into(),
        "/jobs?page=100".into(),
        "/jobs?page=200".into(),
        "/jobs?status=succeeded&kind=sleep&page=50".into(),
        "/jobs?status=failed".into(),
        format!("/jobs?campaign_id={cid}"),
        format!("/jobs/{succeeded}"),
        "/campaigns".into(),
        "/campaigns?page=2".into(),
        format!("/campaigns/{cid}"),
        format!("/campaigns/{cid}/runs.csv"),
        "/parameter-sets".into(),
        "/gap".into(),
        "/measurements".into(),
    ];
    let client = reqwest::Client::new();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); pages.len()];
    let mut sizes = vec![0usize; pages.len()];
    for _ in 0..rounds {
        for (i, p) in pages.iter().enumerate() {
            let t = Instant::now();
            let r = client.get(s.url(p)).send().await.unwrap();
            assert_eq!(r.status().as_u16(), 200, "{p}");
            let body = r.bytes().await.unwrap();
            times[i].push(t.elapsed().as_secs_f64() * 1000.0);
            sizes[i] = body.len();
        }
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    eprintln!(
        "\n{rounds} rounds, load average {}",
        load.split(' ').next().unwrap_or("?")
    );
    eprintln!("| page | p50 ms | p90 ms | max ms | bytes |");
    eprintln!("|---|---|---|---|---|");
    for (i, p) in pages.iter().enumerate() {
        let mut t = times[i].clone();
        t.sort_by(f64::total_cmp);
        eprintln!(
            "| `{}` | {:.1} | {:.1} | {:.1} | {} |",
            p.replace(&cid, "{id}").replace(succeeded.as_str(), "{job}"),
            percentile(&t, 0.5),
            percentile(&t, 0.9),
            t[t.len() - 1],
            sizes[i]
        );
    }
    // The event feed's poll (every 300 ms while anybody listens) on this store.
    let store = Store::open(&StoreOptions::new(db.display().to_string()))
        .await
        .unwrap();
    let mut poll = Vec::new();
    for _ in 0..50 {
        let t = Instant::now();
        let since = chrono::Utc::now().timestamp_millis() - 5_000;
        let rows = store.job_briefs_changed_since(since, 5_000).await.unwrap();
        let _ = store
            .campaign_briefs(Some(since), &[], 5_000)
            .await
            .unwrap();
        poll.push(t.elapsed().as_secs_f64() * 1000.0);
        std::hint::black_box(rows);
    }
    poll.sort_by(f64::total_cmp);
    eprintln!(
        "event feed poll query: p50 {:.2} ms, p90 {:.2} ms, max {:.2} ms",
        percentile(&poll, 0.5),
        percentile(&poll, 0.9),
        poll[poll.len() - 1]
    );
    store.close().await;
    s.stop().await;
}
