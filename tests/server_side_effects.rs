//! A job kind's side effects are committed in the fenced completion transaction (issue 29,
//! defect 3). The `gap` kind stores a baseline and an extended parameter set when it names a
//! cause; a database failure while storing them (injected: a SQLite trigger that aborts the
//! insert of the extended set, after the baseline was inserted) must leave no set behind, must
//! not store the job as succeeded, and must fail the attempt, which is retried; once the store
//! works again the job succeeds with exactly one pair of sets.

mod gap_common;
mod server_common;

use std::time::{Duration, Instant};

use demcal::gap::synth::{Plan, parse_noise, synthesize};
use demcal::jobs::GapKind;
use gap_common::{Toy, toy_model};
use serde_json::json;
use server_common::{TestServer, test_config, test_registry};
use sqlx::Connection;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gap_side_effects_commit_with_the_result_or_not_at_all() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("demcal.db");
    let registry = test_registry().with(GapKind::with_simulator(std::sync::Arc::new(Toy)));
    let s = TestServer::start_with(test_config(&db), registry).await;

    let base = toy_model("");
    let mut truth = base.clone();
    truth.mechanism_values.insert("bond_plasticity".into(), 0.2);
    let plan = Plan::parse(gap_common::TENSILE_PLAN).unwrap();
    let noise = parse_noise(gap_common::TENSILE_NOISE).unwrap();
    let data = serde_json::to_value(synthesize(&truth, &plan, &noise, 7, &Toy).unwrap()).unwrap();

    let mut conn = sqlx::SqliteConnection::connect(&format!("sqlite://{}", db.display()))
        .await
        .unwrap();
    sqlx::query(
        "CREATE TRIGGER fail_extended BEFORE INSERT ON parameter_sets \
         WHEN NEW.parent_id IS NOT NULL BEGIN SELECT RAISE(ABORT, 'injected failure'); END",
    )
    .execute(&mut conn)
    .await
    .unwrap();

    let model = serde_json::to_value(&base).unwrap();
    let (code, job) = s
        .post(
            "/api/v1/jobs",
            &json!({"kind": "gap", "spec": {"model": model, "measurements": data}}),
        )
        .await;
    assert_eq!(code, 201, "{job}");
    let id = job["id"].as_str().unwrap().to_string();

    // The first attempt's completion fails: the job goes back to the queue with the reason.
    let start = Instant::now();
    let failed_once = loop {
        let (_, j) = s.get(&format!("/api/v1/jobs/{id}")).await;
        assert_ne!(
            j["status"], "succeeded",
            "stored as succeeded while its sets failed: {j}"
        );
        if j["error"]
            .as_str()
            .is_some_and(|e| e.contains("could not be stored"))
        {
            break j;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "no retry: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(
        failed_once["error"]
            .as_str()
            .unwrap()
            .contains("injected failure"),
        "{failed_once}"
    );
    let (_, sets) = s.get("/api/v1/parameter-sets").await;
    assert_eq!(
        sets["items"].as_array().unwrap().len(),
        0,
        "the baseline inserted before the failure was rolled back: {sets}"
    );

    // The store works again: the retried attempt succeeds with one pair of sets.
    sqlx::query("DROP TRIGGER fail_extended")
        .execute(&mut conn)
        .await
        .unwrap();
    conn.close().await.unwrap();
    let done = s.wait_job(&id, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(done["attempt"].as_i64().unwrap() >= 2, "{done}");
    let (_, r) = s.get(&format!("/api/v1/jobs/{id}/result")).await;
    let ids = &r["parameter_sets"];
    assert!(ids.get("error").is_none(), "{ids}");
    let (bid, eid) = (
        ids["baseline_id"].as_i64().unwrap(),
        ids["extended_id"].as_i64().unwrap(),
    );
    let (_, sets) = s.get("/api/v1/parameter-sets").await;
    let stored: Vec<i64> = sets["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_i64().unwrap())
        .collect();
    assert_eq!(stored.len(), 2, "exactly one pair: {sets}");
    assert!(
        stored.contains(&bid) && stored.contains(&eid),
        "{stored:?} vs {ids}"
    );
    s.stop().await;
}
