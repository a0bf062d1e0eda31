//! The shared job queue on PostgreSQL: claims are exclusive, leases are renewed only by
//! their holder, the reaper takes back what lapsed, and a result is stored only under
//! the lease that holds the flight.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::Duration;

use super::pg::PgTestDb;
use super::{Store, add, completed, get, ts};
use crate::store::{FlightQueue, FlightStatus, Lease, PostgresStore};

const LONG: Duration = Duration::from_secs(60);

async fn claim(q: &PostgresStore, replica: &str, lease: Duration) -> Option<(String, Lease)> {
    q.claim(replica, lease, ts(100))
        .await
        .expect("claim")
        .map(|(rec, lease)| {
            assert_eq!(rec.status, FlightStatus::Running);
            assert_eq!(rec.replica.as_deref(), Some(replica));
            assert_eq!(rec.attempts, lease.attempt);
            (rec.id, lease)
        })
}

#[tokio::test]
async fn concurrent_claimers_take_every_flight_once_oldest_first() {
    let Some(db) = PgTestDb::new("concurrent_claimers").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    let ids: Vec<String> = (0..60).map(|i| format!("q{i:02}")).collect();
    for (i, id) in ids.iter().enumerate() {
        add(&store, id, i as i64).await;
    }
    assert_eq!(db.store.queued().await.expect("queued"), 60);
    let mut tasks = Vec::new();
    for r in 0..4 {
        let q = db.store.clone();
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            while let Some((id, _)) = claim(&q, &format!("r{r}"), LONG).await {
                got.push(id);
            }
            got
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        let got = t.await.expect("claimer");
        // each claimer sees the queue's order
        assert!(got.windows(2).all(|w| w[0] < w[1]), "{got:?}");
        all.extend(got);
    }
    assert_eq!(all.len(), 60, "no flight twice");
    let distinct: BTreeSet<_> = all.iter().cloned().collect();
    assert_eq!(distinct, ids.iter().cloned().collect(), "none lost");
    assert_eq!(db.store.queued().await.expect("queued"), 0);
    let rec = get(&store, "q00").await;
    assert_eq!(rec.attempts, 1);
    assert!(rec.started_at.is_some());
}

#[tokio::test]
async fn only_the_current_lease_renews_and_stores_the_result() {
    let Some(db) = PgTestDb::new("lease_holder_only").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 1).await;
    // a lease that has already run out: the reaper takes it back
    let (id, first) = claim(&db.store, "r1", Duration::ZERO)
        .await
        .expect("claimed");
    assert_eq!(id, "a");
    assert!(
        db.store
            .renew("r2", std::slice::from_ref(&id), LONG)
            .await
            .expect("renew")
            .is_empty(),
        "another replica cannot renew it"
    );
    tokio::time::sleep(Duration::from_millis(20)).await;
    let reaped = db.store.reap(5, ts(101)).await.expect("reap");
    assert_eq!(reaped.requeued, vec!["a".to_string()]);
    assert_eq!(get(&store, "a").await.status, FlightStatus::Queued);
    assert_eq!(get(&store, "a").await.replica, None);
    // taken over by another replica
    let (_, second) = claim(&db.store, "r2", LONG).await.expect("claimed again");
    assert_eq!(second.attempt, 2);
    assert!(
        db.store
            .renew("r1", std::slice::from_ref(&id), LONG)
            .await
            .expect("renew")
            .is_empty(),
        "the first holder lost it"
    );
    let renewed = db
        .store
        .renew("r2", &[id.clone(), "nope".into()], LONG)
        .await
        .expect("renew");
    assert_eq!(renewed.len(), 1);
    assert!(!renewed[0].cancel_requested);
    // the first attempt's result is refused; the holder's is stored, once
    assert!(
        !db.store
            .finish_leased("a", &first, completed(1), ts(102))
            .await
            .expect("finish")
    );
    assert_eq!(get(&store, "a").await.status, FlightStatus::Running);
    assert!(
        db.store
            .finish_leased("a", &second, completed(2), ts(103))
            .await
            .expect("finish")
    );
    assert!(
        !db.store
            .finish_leased("a", &second, completed(3), ts(104))
            .await
            .expect("finish")
    );
    let done = get(&store, "a").await;
    assert_eq!(done.status, FlightStatus::Completed);
    assert_eq!(
        done.report,
        Some(serde_json::json!({"rmse_m": 0.012, "n": 2}))
    );
    assert_eq!(
        store.get_telemetry("a").await.expect("blob"),
        Some(vec![0, 1, 2, 2, 0, 255])
    );
    // a finished flight is neither renewed nor reaped
    assert!(
        db.store
            .renew("r2", &[id], LONG)
            .await
            .expect("renew")
            .is_empty()
    );
    assert_eq!(
        db.store
            .reap(5, ts(105))
            .await
            .expect("reap")
            .requeued
            .len(),
        0
    );
}

#[tokio::test]
async fn the_reaper_cancels_what_was_cancelled_and_gives_up_on_poison() {
    let Some(db) = PgTestDb::new("reaper_cancel_poison").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "c", 1).await;
    add(&store, "p", 2).await;
    claim(&db.store, "r1", Duration::ZERO).await.expect("c");
    assert!(db.store.request_cancel("c").await.expect("cancel"));
    assert!(!db.store.request_cancel("p").await.expect("p is queued"));
    let renewed = db
        .store
        .renew("r1", &["c".into()], Duration::ZERO)
        .await
        .expect("renew");
    assert!(
        renewed[0].cancel_requested,
        "the holder learns of the cancel"
    );
    // p crashes its replica three times
    for attempt in 1..=3 {
        let (id, lease) = claim(&db.store, "r1", Duration::ZERO).await.expect("p");
        assert_eq!((id.as_str(), lease.attempt), ("p", attempt));
        tokio::time::sleep(Duration::from_millis(20)).await;
        let reaped = db.store.reap(3, ts(200)).await.expect("reap");
        if attempt == 1 {
            assert_eq!(reaped.cancelled, vec!["c".to_string()]);
        }
        if attempt < 3 {
            assert_eq!(reaped.requeued, vec!["p".to_string()]);
        } else {
            assert_eq!(reaped.abandoned, vec!["p".to_string()]);
        }
    }
    assert_eq!(get(&store, "c").await.status, FlightStatus::Cancelled);
    let p = get(&store, "p").await;
    assert_eq!(p.status, FlightStatus::Failed);
    assert!(
        p.error.as_deref().unwrap_or("").contains("3 times"),
        "{p:?}"
    );
    assert!(p.finished_at.is_some());
}

#[tokio::test]
async fn a_notification_wakes_a_listener() {
    let Some(db) = PgTestDb::new("queue_notify").await else {
        return;
    };
    let mut listener = db.store.listen().await.expect("listen");
    let other = super::pg::reopen(&db).await;
    other.notify().await.expect("notify");
    tokio::time::timeout(Duration::from_secs(5), listener.next())
        .await
        .expect("woken within 5 s")
        .expect("notification");
}

#[tokio::test]
async fn a_flight_handed_back_is_queued_again_for_anyone() {
    let Some(db) = PgTestDb::new("queue_requeue").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "h", 1).await;
    let (_, lease) = claim(&db.store, "r1", LONG).await.expect("claimed");
    let stale = Lease {
        attempt: lease.attempt + 1,
        ..lease.clone()
    };
    assert!(
        !db.store.requeue("h", &stale).await.expect("requeue"),
        "not its lease"
    );
    assert!(db.store.requeue("h", &lease).await.expect("requeue"));
    let rec = get(&store, "h").await;
    assert_eq!((rec.status, rec.replica), (FlightStatus::Queued, None));
    let (_, again) = claim(&db.store, "r2", LONG).await.expect("claimed again");
    assert_eq!(again.attempt, 2);
    assert!(
        !db.store.requeue("h", &lease).await.expect("requeue"),
        "r1's is gone"
    );
}

#[tokio::test]
async fn a_study_is_held_by_one_replica_until_its_lease_lapses() {
    use crate::store::{StudyRecord, StudyStatus};
    let Some(db) = PgTestDb::new("study_leases").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    for id in ["s1", "s2"] {
        store
            .insert_study(&StudyRecord::new(id.into(), ts(1), None, 4, "{}".into()))
            .await
            .expect("insert");
    }
    assert_eq!(
        db.store.lapsed_studies().await.expect("lapsed"),
        vec!["s1".to_string(), "s2".to_string()],
        "new studies are nobody's"
    );
    assert!(db.store.claim_study("s1", "r1", LONG).await.expect("claim"));
    assert!(
        db.store.claim_study("s1", "r1", LONG).await.expect("again"),
        "its own"
    );
    assert!(
        !db.store.claim_study("s1", "r2", LONG).await.expect("claim"),
        "held"
    );
    assert!(
        db.store
            .claim_study("s2", "r2", Duration::ZERO)
            .await
            .expect("claim")
    );
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(
        db.store.lapsed_studies().await.expect("lapsed"),
        vec!["s2".to_string()]
    );
    assert!(
        db.store
            .renew_studies("r2", &["s1".into()], LONG)
            .await
            .expect("renew")
            .is_empty(),
        "only the holder renews"
    );
    assert!(
        db.store
            .claim_study("s2", "r1", LONG)
            .await
            .expect("take over")
    );
    assert_eq!(
        db.store
            .renew_studies("r2", &["s2".into()], LONG)
            .await
            .expect("renew"),
        Vec::<String>::new(),
        "the old holder lost it"
    );
    assert!(
        store
            .set_study_status("s1", StudyStatus::Cancelled, ts(2), None)
            .await
            .expect("cancel")
    );
    assert!(
        db.store
            .renew_studies("r1", &["s1".into(), "s2".into()], LONG)
            .await
            .expect("renew")
            == vec!["s2".to_string()],
        "a finished study is no one's to renew"
    );
    assert!(!db.store.claim_study("s1", "r2", LONG).await.expect("claim"));
}
