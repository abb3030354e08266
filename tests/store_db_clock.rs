//! Leases on the database's clock (issue 29, defect 4). A fleet's machines disagree about the
//! time; every lease is therefore granted, renewed and reaped on the database's clock, and a
//! process whose own clock is off by more than a lease neither reaps a live job nor keeps a dead
//! one. The skew is injected into this test process's clock (`skew_local_clock_for_tests`), the
//! database's clock stays true; before the fix the lease of a claim here ran 10 minutes long and
//! the reaper took back a live job.
//!
//! One test in its own binary: the skew is process-wide.

use demcal::store::{HeartbeatOutcome, Lease, NewJob, Store, StoreOptions};
use serde_json::json;

fn job(n: u64) -> NewJob {
    NewJob {
        id: format!("job-{n}"),
        kind: "k".into(),
        spec: json!({"n": n}),
        input_hash: format!("h{n}"),
        priority: 0,
        idempotency_key: None,
        request_hash: format!("r{n}"),
        campaign_id: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn leases_are_granted_renewed_and_reaped_on_the_database_clock() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&StoreOptions::new(
        dir.path().join("c.db").display().to_string(),
    ))
    .await
    .unwrap();
    let lease_ms = 5_000;
    let skew_ms = 600_000;

    // This machine's clock runs 10 minutes ahead of the database's.
    demcal::store::skew_local_clock_for_tests(skew_ms);
    store.submit_job(&job(1)).await.unwrap();
    let claimed = store
        .claim_next("ahead", lease_ms, None)
        .await
        .unwrap()
        .unwrap();
    let db_now = store.db_now_ms().await.unwrap();
    let left = claimed.lease_expires_at.unwrap() - db_now;
    assert!(
        (lease_ms - 1_000..=lease_ms).contains(&left),
        "the lease runs {left} ms on the database's clock, not {lease_ms}"
    );
    let lease = Lease {
        id: claimed.id.clone(),
        owner: "ahead".into(),
        attempt: claimed.attempt,
    };
    assert_eq!(
        store.heartbeat(&lease, 0.5, lease_ms).await.unwrap(),
        HeartbeatOutcome::Held {
            cancel_requested: false
        }
    );
    let renewed = store.job(&claimed.id).await.unwrap().unwrap();
    let left = renewed.lease_expires_at.unwrap() - store.db_now_ms().await.unwrap();
    assert!(
        (lease_ms - 1_000..=lease_ms).contains(&left),
        "renewed to {left} ms"
    );
    // Its reaper leaves the live lease alone although its own clock is past it.
    let r = store.recover_expired(3).await.unwrap();
    assert_eq!(r.requeued + r.failed + r.cancelled, 0, "{r:?}");
    assert_eq!(
        store
            .job(&claimed.id)
            .await
            .unwrap()
            .unwrap()
            .status
            .as_str(),
        "running"
    );

    // A machine whose clock is 10 minutes behind: a lease that expired by the database's clock
    // is taken back at once.
    demcal::store::skew_local_clock_for_tests(-skew_ms);
    store.submit_job(&job(2)).await.unwrap();
    let short = store
        .claim_next("behind", 100, None)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(short.id, "job-2");
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    let r = store.recover_expired(3).await.unwrap();
    assert_eq!(r.requeued, 1, "{r:?}");
    assert_eq!(
        store.job("job-2").await.unwrap().unwrap().status.as_str(),
        "queued"
    );
    assert_eq!(
        store
            .job(&claimed.id)
            .await
            .unwrap()
            .unwrap()
            .status
            .as_str(),
        "running",
        "the live lease of job 1 is still live"
    );

    // Role leases (the campaign driver) too.
    demcal::store::skew_local_clock_for_tests(skew_ms);
    assert!(store.hold_role("driver", "A", lease_ms).await.unwrap());
    let (_, expires) = store.role_holder("driver").await.unwrap().unwrap();
    let left = expires - store.db_now_ms().await.unwrap();
    assert!(
        (lease_ms - 1_000..=lease_ms).contains(&left),
        "role lease {left} ms"
    );
    demcal::store::skew_local_clock_for_tests(-skew_ms);
    assert!(
        !store.hold_role("driver", "B", lease_ms).await.unwrap(),
        "a slow clock does not take a live role"
    );
    demcal::store::skew_local_clock_for_tests(0);
    store.close().await;
}
