//! Tests of what only the in-memory store does: its fault switch.

use std::sync::Arc;

use super::{Store, add, completed, get, new_flight, ts};
use crate::store::{FlightStatus, MemoryStore, StoreError};

#[tokio::test]
async fn memory_fault_switch() {
    let store = MemoryStore::new();
    let handle = store.clone();
    let store: Store = Arc::new(store);
    add(&store, "a", 0).await;

    handle.set_unavailable(true);
    let errs = vec![
        store.ping().await.err(),
        store.insert_flight(&new_flight("b", 1)).await.err(),
        store.get_flight("a").await.err(),
        store.list_flights(None, 10, None).await.err(),
        store.mark_running("a", ts(1)).await.err(),
        store.finish_flight("a", completed(1), ts(1)).await.err(),
        store.cancel_queued("a", ts(1)).await.err(),
        store.get_telemetry("a").await.err(),
        store.delete_flight("a").await.err(),
        store.unfinished_flights().await.err(),
        store.count_by_status().await.err(),
        store.get_plan("p").await.err(),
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
}
