//! The store's invariants (src/store/mod.rs), one suite run against both back ends: an embedded
//! SQLite file and a fresh PostgreSQL database. Each test is written once, as a function of an
//! open [`Store`]; `both!` instantiates it per back end.

mod pg_common;

use std::collections::BTreeSet;
use std::time::Duration;

use demcal::store::{
    CancelOutcome, HeartbeatOutcome, JobStatus, Lease, NewJob, Store, StoreError, StoreOptions,
};
use serde_json::json;

/// What keeps a test's database alive (a temporary directory, or a database dropped afterwards).
#[allow(dead_code)]
enum Guard {
    Sqlite(tempfile::TempDir),
    Postgres(pg_common::TestDb),
}

async fn sqlite() -> (Store, Guard) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("demcal.db").display().to_string();
    let store = Store::open(&StoreOptions::new(path))
        .await
        .expect("open sqlite");
    (store, Guard::Sqlite(dir))
}

async fn postgres() -> (Store, Guard) {
    let db = pg_common::TestDb::create().await;
    let store = Store::open(&StoreOptions::new(db.url.clone()))
        .await
        .expect("open postgres");
    (store, Guard::Postgres(db))
}

macro_rules! both {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let (store, guard) = super::sqlite().await;
                    super::$name(&store).await;
                    store.close().await;
                    drop(guard);
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 4)]
                async fn $name() {
                    let (store, guard) = super::postgres().await;
                    super::$name(&store).await;
                    store.close().await;
                    drop(guard);
                }
            )*
        }
    };
}

both!(
    a_repeated_idempotency_key_returns_the_first_job,
    racing_submissions_with_one_key_create_one_job,
    every_write_after_the_claim_is_fenced_on_the_lease,
    a_result_is_stored_with_the_completion_and_never_recomputed,
    a_job_that_keeps_crashing_fails_at_the_cap_with_the_reason,
    cancel_stops_queued_jobs_and_flags_running_ones,
    a_claim_can_be_restricted_to_kinds,
    concurrent_claimers_take_each_job_exactly_once,
    a_role_has_one_holder_until_its_lease_expires,
);

fn job(kind: &str, n: u64, key: Option<&str>) -> NewJob {
    let spec = json!({"n": n, "value": 0.1 * n as f64});
    NewJob {
        id: uuid::Uuid::new_v4().to_string(),
        kind: kind.to_string(),
        input_hash: format!("h{n}"),
        request_hash: format!("r{n}"),
        spec,
        priority: 0,
        idempotency_key: key.map(str::to_string),
        campaign_id: None,
    }
}

fn lease_of(j: &demcal::store::JobRow, owner: &str) -> Lease {
    Lease {
        id: j.id.clone(),
        owner: owner.to_string(),
        attempt: j.attempt,
    }
}

/// A time after every lease granted so far (so `recover_orphans` treats them as expired).
fn after_leases() -> Option<i64> {
    Some(demcal::store::now_ms() + 3_600_000)
}

async fn a_repeated_idempotency_key_returns_the_first_job(store: &Store) {
    let (first, created) = store.submit_job(&job("k", 1, Some("key-1"))).await.unwrap();
    assert!(created);
    let (again, created) = store.submit_job(&job("k", 1, Some("key-1"))).await.unwrap();
    assert!(!created, "a repeated key creates nothing");
    assert_eq!(again.id, first.id);
    let other = store.submit_job(&job("k", 2, Some("key-1"))).await;
    assert!(
        matches!(other, Err(StoreError::IdempotencyConflict)),
        "{other:?}"
    );
    assert_eq!(store.job_total().await.unwrap(), 1);
}

async fn racing_submissions_with_one_key_create_one_job(store: &Store) {
    let tasks: Vec<_> = (0..8)
        .map(|_| {
            let s = store.clone();
            tokio::spawn(async move { s.submit_job(&job("k", 7, Some("race"))).await })
        })
        .collect();
    let mut ids = BTreeSet::new();
    let mut created = 0;
    for t in tasks {
        let (row, c) = t.await.unwrap().expect("every racer gets the job");
        ids.insert(row.id);
        created += c as usize;
    }
    assert_eq!(created, 1, "exactly one racer created the job");
    assert_eq!(ids.len(), 1, "all racers see the same job");
    assert_eq!(store.job_total().await.unwrap(), 1);
}

async fn every_write_after_the_claim_is_fenced_on_the_lease(store: &Store) {
    store.submit_job(&job("k", 1, None)).await.unwrap();
    let a = store
        .claim_next("A", 60_000, None)
        .await
        .unwrap()
        .expect("claim");
    assert_eq!(a.attempt, 1);
    let la = lease_of(&a, "A");
    assert_eq!(
        store.heartbeat(&la, 0.5, 60_000).await.unwrap(),
        HeartbeatOutcome::Held {
            cancel_requested: false
        }
    );
    // A's lease runs out; the job goes back to the queue and B claims it.
    let r = store.recover_orphans(3, after_leases()).await.unwrap();
    assert_eq!(r.requeued, 1);
    let b = store
        .claim_next("B", 60_000, None)
        .await
        .unwrap()
        .expect("reclaim");
    assert_eq!((b.id.as_str(), b.attempt), (a.id.as_str(), 2));
    let lb = lease_of(&b, "B");
    // Every write of the stale attempt changes nothing.
    assert_eq!(
        store.heartbeat(&la, 0.9, 60_000).await.unwrap(),
        HeartbeatOutcome::Lost
    );
    assert!(
        !store
            .complete_job(&la, &json!({"by": "A"}), 1.0)
            .await
            .unwrap()
    );
    assert!(
        !store
            .finish_job(&la, JobStatus::Failed, Some("stale"))
            .await
            .unwrap()
    );
    assert!(!store.release_job(&la).await.unwrap());
    // The same owner name with the old attempt is fenced too.
    let stale_b = Lease {
        attempt: 1,
        ..lb.clone()
    };
    assert!(
        !store
            .complete_job(&stale_b, &json!({"by": "B1"}), 1.0)
            .await
            .unwrap()
    );
    assert!(
        store
            .complete_job(&lb, &json!({"by": "B"}), 2.0)
            .await
            .unwrap()
    );
    let run = store.run(&a.id).await.unwrap().expect("run row");
    assert_eq!(run.result, json!({"by": "B"}));
    let j = store.job(&a.id).await.unwrap().unwrap();
    assert_eq!(
        (j.status, j.attempt, j.crash_count),
        (JobStatus::Succeeded, 2, 1)
    );
}

async fn a_result_is_stored_with_the_completion_and_never_recomputed(store: &Store) {
    let (j, _) = store.submit_job(&job("k", 1, None)).await.unwrap();
    let c = store.claim_next("A", 60_000, None).await.unwrap().unwrap();
    // Bit-exact round trip of the result JSON (float_roundtrip), as both back ends store text.
    let result = json!({"x": 0.1 + 0.2, "tiny": 5e-324, "big": 1.7976931348623157e308, "seed": 42});
    assert!(
        store
            .complete_job(&lease_of(&c, "A"), &result, 0.25)
            .await
            .unwrap()
    );
    let run = store
        .run(&j.id)
        .await
        .unwrap()
        .expect("result stored with the completion");
    assert_eq!(run.result, result);
    assert_eq!(
        run.result["x"].as_f64().unwrap().to_bits(),
        (0.1f64 + 0.2).to_bits()
    );
    assert_eq!(run.seed, Some(42));
    assert_eq!(run.wall_time_s, 0.25);
    assert!(store.claim_next("B", 60_000, None).await.unwrap().is_none());
    // Recovery never touches a succeeded job.
    let r = store.recover_orphans(3, after_leases()).await.unwrap();
    assert_eq!(r, Default::default());
    assert_eq!(
        store.job(&j.id).await.unwrap().unwrap().status,
        JobStatus::Succeeded
    );
}

async fn a_job_that_keeps_crashing_fails_at_the_cap_with_the_reason(store: &Store) {
    let (j, _) = store.submit_job(&job("k", 1, None)).await.unwrap();
    store.claim_next("A", 10, None).await.unwrap().unwrap();
    let r = store.recover_orphans(2, after_leases()).await.unwrap();
    assert_eq!((r.requeued, r.failed), (1, 0));
    store.claim_next("B", 10, None).await.unwrap().unwrap();
    let r = store.recover_orphans(2, after_leases()).await.unwrap();
    assert_eq!((r.requeued, r.failed), (0, 1));
    let j = store.job(&j.id).await.unwrap().unwrap();
    assert_eq!(j.status, JobStatus::Failed);
    assert_eq!(j.crash_count, 2);
    let err = j.error.unwrap_or_default();
    assert!(err.contains("crashed 2 times (cap 2)"), "{err}");
    assert!(store.claim_next("C", 10, None).await.unwrap().is_none());
}

async fn cancel_stops_queued_jobs_and_flags_running_ones(store: &Store) {
    let (q, _) = store.submit_job(&job("k", 1, None)).await.unwrap();
    match store.cancel_job(&q.id).await.unwrap() {
        Some(CancelOutcome::Cancelled(row)) => assert_eq!(row.status, JobStatus::Cancelled),
        other => panic!("{other:?}"),
    }
    store.submit_job(&job("k", 2, None)).await.unwrap();
    let r = store.claim_next("A", 60_000, None).await.unwrap().unwrap();
    assert!(matches!(
        store.cancel_job(&r.id).await.unwrap(),
        Some(CancelOutcome::Requested(_))
    ));
    assert_eq!(
        store
            .heartbeat(&lease_of(&r, "A"), 0.1, 60_000)
            .await
            .unwrap(),
        HeartbeatOutcome::Held {
            cancel_requested: true
        }
    );
    assert!(store.cancel_job("no-such-job").await.unwrap().is_none());
}

async fn a_claim_can_be_restricted_to_kinds(store: &Store) {
    store.submit_job(&job("alpha", 1, None)).await.unwrap();
    store.submit_job(&job("beta", 2, None)).await.unwrap();
    store.submit_job(&job("gamma", 3, None)).await.unwrap();
    let kinds = ["gamma".to_string(), "beta".to_string()];
    let a = store
        .claim_next("A", 60_000, Some(&kinds))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(a.kind, "beta", "oldest job of an allowed kind");
    let b = store
        .claim_next("A", 60_000, Some(&kinds))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(b.kind, "gamma");
    assert!(
        store
            .claim_next("A", 60_000, Some(&kinds))
            .await
            .unwrap()
            .is_none()
    );
    let c = store.claim_next("A", 60_000, None).await.unwrap().unwrap();
    assert_eq!(c.kind, "alpha");
}

async fn concurrent_claimers_take_each_job_exactly_once(store: &Store) {
    const N: u64 = 200;
    for n in 0..N {
        store.submit_job(&job("k", n, None)).await.unwrap();
    }
    let tasks: Vec<_> = (0..6)
        .map(|w| {
            let s = store.clone();
            tokio::spawn(async move {
                let owner = format!("w{w}");
                let mut mine = Vec::new();
                while let Some(j) = s.claim_next(&owner, 60_000, None).await.unwrap() {
                    assert!(
                        s.complete_job(&lease_of(&j, &owner), &json!({"n": j.spec["n"]}), 0.0)
                            .await
                            .unwrap()
                    );
                    mine.push(j.id);
                }
                mine
            })
        })
        .collect();
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.unwrap());
    }
    let unique: BTreeSet<_> = all.iter().collect();
    assert_eq!(all.len() as u64, N, "every job claimed once");
    assert_eq!(unique.len() as u64, N);
    let (rows, total) = store.list_jobs(&Default::default(), 500, 0).await.unwrap();
    assert_eq!(total as u64, N);
    assert!(
        rows.iter()
            .all(|j| j.status == JobStatus::Succeeded && j.attempt == 1)
    );
}

async fn a_role_has_one_holder_until_its_lease_expires(store: &Store) {
    assert!(store.hold_role("driver", "A", 300).await.unwrap());
    assert!(!store.hold_role("driver", "B", 300).await.unwrap());
    assert!(
        store.hold_role("driver", "A", 300).await.unwrap(),
        "renewal"
    );
    assert_eq!(store.role_holder("driver").await.unwrap().unwrap().0, "A");
    tokio::time::sleep(Duration::from_millis(400)).await;
    assert!(
        store.hold_role("driver", "B", 300).await.unwrap(),
        "an expired lease is taken over"
    );
    assert!(!store.hold_role("driver", "A", 300).await.unwrap());
    assert!(!store.release_role("driver", "A").await.unwrap());
    assert!(store.release_role("driver", "B").await.unwrap());
    assert!(store.hold_role("driver", "A", 300).await.unwrap());
}
