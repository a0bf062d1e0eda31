//! Tests of what only the in-memory store does: its fault switch.

use std::sync::Arc;

use super::{Store, add, completed, get, new_flight, ts};
use crate::store::{FlightFilter, FlightStatus, IdemRecord, MemoryStore, StoreError, WorldRecord};

#[tokio::test]
async fn memory_fault_switch() {
    let store = MemoryStore::new();
    let handle = store.clone();
    let store: Store = Arc::new(store);
    add(&store, "a", 0).await;

    let world = WorldRecord {
        id: "w".into(),
        created_at: ts(0),
        name: None,
        document: "{}".into(),
        summary: "{}".into(),
    };
    let key = IdemRecord {
        scope: "studies".into(),
        key: "k".into(),
        body_sha256_hex: "00".into(),
        target_id: "s".into(),
        created_at: ts(0),
    };
    handle.set_unavailable(true);
    let errs = vec![
        store.ping().await.err(),
        store.insert_flight(&new_flight("b", 1)).await.err(),
        store.get_flight("a").await.err(),
        store
            .list_flights(&FlightFilter::default(), 10, None)
            .await
            .err(),
        store.mark_running("a", ts(1)).await.err(),
        store.finish_flight("a", completed(1), ts(1)).await.err(),
        store.cancel_queued("a", ts(1)).await.err(),
        store.get_telemetry("a").await.err(),
        store.delete_flight("a").await.err(),
        store.unfinished_flights().await.err(),
        store.count_by_status().await.err(),
        store.get_plan("p").await.err(),
        store
            .insert_flight_idempotent(&new_flight("c", 1), "k", "h")
            .await
            .err(),
        store.insert_world(&world).await.err(),
        store.get_world("w").await.err(),
        store.list_worlds(10, None).await.err(),
        store.delete_world("w").await.err(),
        store.idempotency_put(&key).await.err(),
        store.idempotency_get("flights", "k").await.err(),
        store.purge_idempotency(ts(0)).await.err(),
    ];
    for (i, e) in errs.iter().enumerate() {
        assert!(
            e.as_ref().is_some_and(StoreError::is_unavailable),
            "call {i}: {e:?}"
        );
    }

    handle.set_unavailable(false);
    store.ping().await.expect("recovered");
    let a = get(&store, "a").await;
    assert_eq!(
        (a.status, a.attempts),
        (FlightStatus::Queued, 0),
        "nothing changed"
    );
    assert_eq!(store.get_flight("b").await.expect("get"), None);
    assert_eq!(store.get_flight("c").await.expect("get"), None);
    assert_eq!(store.get_world("w").await.expect("get"), None);
    assert_eq!(
        store.idempotency_get("studies", "k").await.expect("get"),
        None
    );
}
