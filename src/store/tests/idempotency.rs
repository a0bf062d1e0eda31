//! Contract tests of idempotency keys and of the idempotent insert of a flight.

use time::{Duration, UtcOffset};

use super::{Store, add, completed, get, new_flight, ts};
use crate::store::{
    DeleteOutcome, FlightFilter, IdemOutcome, IdemRecord, InsertOutcome, NewFlight, SCOPE_FLIGHTS,
    SCOPE_STUDIES, StoreError,
};

fn key(scope: &str, key: &str, hash: &str, target: &str, secs: i64) -> IdemRecord {
    IdemRecord {
        scope: scope.to_string(),
        key: key.to_string(),
        body_sha256_hex: hash.to_string(),
        target_id: target.to_string(),
        created_at: ts(secs),
    }
}

const HASH_A: &str = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08";
const HASH_B: &str = "60303ae22b998861bce3b28f33eec1be758a213c86c93c076dbe9f558c11c752";

async fn idempotency_put_get_purge(store: Store) {
    let first = key(SCOPE_STUDIES, "k-1", HASH_A, "study-1", 0);
    assert_eq!(
        store.idempotency_put(&first).await.expect("put"),
        IdemOutcome::Stored
    );
    let got = store
        .idempotency_get(SCOPE_STUDIES, "k-1")
        .await
        .expect("get")
        .expect("stored");
    assert_eq!(got, first);
    assert_eq!(got.created_at.offset(), UtcOffset::UTC);
    assert_eq!(got.created_at.nanosecond(), first.created_at.nanosecond());

    // taken: nothing changes, the first entry is handed back
    let again = key(SCOPE_STUDIES, "k-1", HASH_B, "study-2", 9);
    assert_eq!(
        store.idempotency_put(&again).await.expect("put again"),
        IdemOutcome::Existing(first.clone())
    );
    // the same key in another scope is another key
    let other = key(SCOPE_FLIGHTS, "k-1", HASH_B, "flight-1", 1);
    assert_eq!(
        store.idempotency_put(&other).await.expect("put"),
        IdemOutcome::Stored
    );
    assert_eq!(
        store
            .idempotency_get(SCOPE_STUDIES, "k-1")
            .await
            .expect("get"),
        Some(first.clone())
    );
    assert_eq!(
        store
            .idempotency_get(SCOPE_FLIGHTS, "k-1")
            .await
            .expect("get"),
        Some(other.clone())
    );
    assert_eq!(
        store
            .idempotency_get(SCOPE_STUDIES, "k-2")
            .await
            .expect("get"),
        None
    );
    assert_eq!(
        store
            .idempotency_get(SCOPE_STUDIES, "K-1")
            .await
            .expect("get"),
        None
    );

    // the purge goes by time to the nanosecond, across a second boundary
    let base = ts(100).replace_nanosecond(0).expect("whole second");
    let mut just_before = key(SCOPE_STUDIES, "old", HASH_A, "s-old", 0);
    just_before.created_at = base - Duration::nanoseconds(1);
    let mut at_cut = key(SCOPE_STUDIES, "cut", HASH_A, "s-cut", 0);
    at_cut.created_at = base;
    let mut later = key(SCOPE_STUDIES, "new", HASH_A, "s-new", 0);
    later.created_at = base + Duration::milliseconds(500);
    for k in [&just_before, &at_cut, &later] {
        assert_eq!(
            store.idempotency_put(k).await.expect("put"),
            IdemOutcome::Stored
        );
    }
    assert_eq!(store.purge_idempotency(base).await.expect("purge"), 3);
    for (scope, k, kept) in [
        (SCOPE_STUDIES, "k-1", false),
        (SCOPE_FLIGHTS, "k-1", false),
        (SCOPE_STUDIES, "old", false),
        (SCOPE_STUDIES, "cut", true),
        (SCOPE_STUDIES, "new", true),
    ] {
        let got = store.idempotency_get(scope, k).await.expect("get");
        assert_eq!(got.is_some(), kept, "{scope}/{k}");
    }
    assert_eq!(store.purge_idempotency(base).await.expect("purge again"), 0);
    // a purged key is free again
    assert_eq!(
        store.idempotency_put(&again).await.expect("put"),
        IdemOutcome::Stored
    );
}

async fn idempotent_flight_insert(store: Store) {
    let first = new_flight("f-1", 0);
    let rec = match store
        .insert_flight_idempotent(&first, "key-1", HASH_A)
        .await
        .expect("first insert")
    {
        InsertOutcome::Inserted(rec) => rec,
        other => panic!("{other:?}"),
    };
    assert_eq!(get(&store, "f-1").await, rec);
    let stored_key = store
        .idempotency_get(SCOPE_FLIGHTS, "key-1")
        .await
        .expect("get")
        .expect("key stored");
    assert_eq!(
        (
            stored_key.body_sha256_hex.as_str(),
            stored_key.target_id.as_str()
        ),
        (HASH_A, "f-1")
    );
    assert_eq!(stored_key.created_at, first.created_at);

    // a retry, with its own fresh id and either body: nothing written, the first flight
    for hash in [HASH_A, HASH_B] {
        let retry = store
            .insert_flight_idempotent(&new_flight("f-2", 5), "key-1", hash)
            .await
            .expect("retry");
        assert_eq!(
            retry,
            InsertOutcome::Existing {
                body_sha256_hex: HASH_A.to_string(),
                flight_id: "f-1".to_string(),
                flight: Some(rec.clone()),
            }
        );
        assert_eq!(store.get_flight("f-2").await.expect("get"), None);
    }
    // the flight as it is now
    assert!(store.mark_running("f-1", ts(6)).await.expect("run"));
    let InsertOutcome::Existing {
        flight: Some(now), ..
    } = store
        .insert_flight_idempotent(&new_flight("f-2", 7), "key-1", HASH_A)
        .await
        .expect("retry")
    else {
        panic!("the key is taken");
    };
    assert_eq!(now, get(&store, "f-1").await);

    // a flight that cannot go in takes no key with it
    let dup = store
        .insert_flight_idempotent(&new_flight("f-1", 8), "key-2", HASH_A)
        .await;
    assert!(
        matches!(dup, Err(StoreError::Duplicate { kind: "flight", .. })),
        "{dup:?}"
    );
    let orphan = NewFlight {
        world_id: Some("no-such-world".into()),
        ..new_flight("f-3", 8)
    };
    let missing = store
        .insert_flight_idempotent(&orphan, "key-2", HASH_A)
        .await;
    assert!(
        matches!(missing, Err(StoreError::Missing { kind: "world", .. })),
        "{missing:?}"
    );
    assert_eq!(
        store
            .idempotency_get(SCOPE_FLIGHTS, "key-2")
            .await
            .expect("get"),
        None
    );
    assert_eq!(store.get_flight("f-3").await.expect("get"), None);
    let next = store
        .insert_flight_idempotent(&new_flight("f-4", 9), "key-2", HASH_B)
        .await
        .expect("the key is free");
    let InsertOutcome::Inserted(f4) = next else {
        panic!("{next:?}");
    };
    assert_eq!(f4.seq, rec.seq + 1, "failed inserts consumed no seq");

    // the key outlives a deleted flight, and says so
    assert!(
        store
            .finish_flight("f-1", completed(1), ts(10))
            .await
            .expect("finish")
    );
    assert_eq!(
        store.delete_flight("f-1").await.expect("delete"),
        DeleteOutcome::Deleted
    );
    assert_eq!(
        store
            .insert_flight_idempotent(&new_flight("f-5", 11), "key-1", HASH_A)
            .await
            .expect("retry"),
        InsertOutcome::Existing {
            body_sha256_hex: HASH_A.to_string(),
            flight_id: "f-1".to_string(),
            flight: None,
        }
    );
    // plain inserts take no key; a key of another scope is another key
    add(&store, "plain", 12).await;
    assert_eq!(
        store
            .idempotency_get(SCOPE_FLIGHTS, "plain")
            .await
            .expect("get"),
        None
    );
    let study_key = key(SCOPE_STUDIES, "key-3", HASH_A, "s", 0);
    assert_eq!(
        store.idempotency_put(&study_key).await.expect("put"),
        IdemOutcome::Stored
    );
    let InsertOutcome::Inserted(_) = store
        .insert_flight_idempotent(&new_flight("f-6", 13), "key-3", HASH_A)
        .await
        .expect("insert")
    else {
        panic!("scopes are apart");
    };
}

/// Requests racing with one key: exactly one flight goes in, and every other request
/// is told that flight.
async fn idempotent_flight_race(store: Store) {
    for round in 0..6 {
        let k = format!("race-{round}");
        let mut tasks = tokio::task::JoinSet::new();
        for i in 0..12 {
            let (store, k) = (store.clone(), k.clone());
            tasks.spawn(async move {
                let flight = new_flight(&format!("{k}-{i}"), i);
                store.insert_flight_idempotent(&flight, &k, HASH_A).await
            });
        }
        let (mut winners, mut told) = (Vec::new(), Vec::new());
        while let Some(res) = tasks.join_next().await {
            match res.expect("task").expect("insert") {
                InsertOutcome::Inserted(rec) => winners.push(rec),
                InsertOutcome::Existing {
                    flight_id, flight, ..
                } => {
                    let flight = flight.expect("the winner's flight is committed");
                    assert_eq!(flight.id, flight_id);
                    told.push(flight_id);
                }
            }
        }
        assert_eq!(winners.len(), 1, "round {round}");
        assert_eq!(told.len(), 11, "round {round}");
        assert!(told.iter().all(|id| *id == winners[0].id), "round {round}");
        let page = store
            .list_flights(&FlightFilter::default(), 500, None)
            .await
            .expect("list");
        let of_round = page.items.iter().filter(|f| f.id.starts_with(&k)).count();
        assert_eq!(of_round, 1, "round {round}: one flight stored");
    }
}

suite!(
    idempotency_put_get_purge,
    idempotent_flight_insert,
    idempotent_flight_race,
);
