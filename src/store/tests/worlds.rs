//! Contract tests of stored worlds and of the rule that a world in use stays.

use serde_json::json;
use time::UtcOffset;

use super::{Store, add, completed, get, new_flight, ts};
use crate::store::{
    DeleteWorldOutcome, Finish, NewFlight, StoreError, WorldHeader, WorldRecord, encode_cursor,
};

/// A world whose document is written with odd spacing and key order, to show it comes
/// back as the text it was.
fn world(id: &str, secs: i64) -> WorldRecord {
    WorldRecord {
        id: id.to_string(),
        created_at: ts(secs),
        name: Some(format!("maze {id} é")),
        document: format!(
            "{{\"blocks\": [{{\"extents\":[0,1, 0,1,0,1]}}],  \"bounds\":{{\"extents\":[0,5,0,5,0,5]}}, \"id\":\"{id}\"}}"
        ),
        summary: json!({ "blocks": 1, "id": id }).to_string(),
    }
}

fn flying_in(id: &str, secs: i64, world: &str) -> NewFlight {
    NewFlight {
        world_id: Some(world.to_string()),
        ..new_flight(id, secs)
    }
}

async fn world_round_trip(store: Store) {
    let w = world("w-1", 0);
    store.insert_world(&w).await.expect("insert world");
    let got = store
        .get_world("w-1")
        .await
        .expect("get world")
        .expect("world exists");
    assert_eq!(got, w);
    assert_eq!(got.document, w.document, "document kept as written");
    assert_eq!(got.created_at.offset(), UtcOffset::UTC, "stored in UTC");
    assert_eq!(got.created_at.nanosecond(), w.created_at.nanosecond());
    assert_eq!(store.get_world("nope").await.expect("get missing"), None);

    let unnamed = WorldRecord {
        name: None,
        ..world("w-2", 1)
    };
    store.insert_world(&unnamed).await.expect("insert unnamed");
    assert_eq!(
        store.get_world("w-2").await.expect("get").expect("exists"),
        unnamed
    );

    let dup = store.insert_world(&world("w-1", 5)).await;
    assert!(
        matches!(&dup, Err(StoreError::Duplicate { kind: "world", id }) if id == "w-1"),
        "{dup:?}"
    );
    assert_eq!(
        store.get_world("w-1").await.expect("get").expect("exists"),
        w,
        "a duplicate changes nothing"
    );
}

async fn walk_worlds(store: &Store, limit: u32) -> Vec<Vec<WorldHeader>> {
    let mut pages = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let page = store
            .list_worlds(limit, cursor.as_deref())
            .await
            .expect("list worlds");
        assert!(page.items.len() <= limit.max(1) as usize);
        pages.push(page.items);
        match page.next_cursor {
            Some(c) => cursor = Some(c),
            None => break,
        }
        assert!(pages.len() <= 100, "pagination does not terminate");
    }
    pages
}

async fn world_pagination(store: Store) {
    assert_eq!(
        walk_worlds(&store, 5).await,
        vec![Vec::new()],
        "empty store"
    );
    // stored out of time order: the listing follows the order of storing
    let worlds: Vec<WorldRecord> = (0..12)
        .map(|i| world(&format!("w-{i:02}"), 100 - i))
        .collect();
    for w in &worlds {
        store.insert_world(w).await.expect("insert");
    }
    // a failed insert takes no place in the order
    assert!(store.insert_world(&worlds[3]).await.is_err());
    let newest_first: Vec<WorldHeader> = worlds.iter().rev().map(WorldHeader::from).collect();

    let pages = walk_worlds(&store, 5).await;
    assert_eq!(
        pages.iter().map(Vec::len).collect::<Vec<_>>(),
        vec![5, 5, 2]
    );
    assert_eq!(pages.concat(), newest_first);
    assert_eq!(
        walk_worlds(&store, 4).await.len(),
        3,
        "no trailing empty page"
    );
    assert_eq!(walk_worlds(&store, 1000).await, vec![newest_first.clone()]);
    let one = store.list_worlds(0, None).await.expect("limit 0");
    assert_eq!(one.items, vec![newest_first[0].clone()]);

    // deleting a world already listed does not disturb the walk
    let first = store.list_worlds(5, None).await.expect("page 1");
    assert_eq!(
        store.delete_world("w-10").await.expect("delete"),
        DeleteWorldOutcome::Deleted
    );
    store.insert_world(&world("late", 0)).await.expect("insert");
    let cursor = first.next_cursor.expect("more pages");
    let second = store.list_worlds(5, Some(&cursor)).await.expect("page 2");
    assert_eq!(second.items, newest_first[5..10].to_vec());

    for bad in ["", "c1.", "c1.0", "c1.A", "c2.a", "x"] {
        let res = store.list_worlds(5, Some(bad)).await;
        assert!(
            matches!(res, Err(StoreError::InvalidCursor)),
            "{bad:?}: {res:?}"
        );
    }
    let past = store
        .list_worlds(5, Some(&encode_cursor(1)))
        .await
        .expect("cursor at the start");
    assert_eq!((past.items.len(), past.next_cursor), (0, None));
}

async fn world_in_use_until_its_flights_finish(store: Store) {
    store.insert_world(&world("w", 0)).await.expect("insert");
    let use_outcome = |s: &Store| {
        let s = s.clone();
        async move { s.delete_world("w").await.expect("delete world") }
    };

    let q = store
        .insert_flight(&flying_in("q", 1, "w"))
        .await
        .expect("flight in w");
    assert_eq!(q.world_id.as_deref(), Some("w"));
    assert_eq!(get(&store, "q").await, q);
    add(&store, "elsewhere", 2).await;
    assert_eq!(
        use_outcome(&store).await,
        DeleteWorldOutcome::InUse,
        "queued"
    );
    assert!(store.mark_running("q", ts(3)).await.expect("run"));
    assert_eq!(
        use_outcome(&store).await,
        DeleteWorldOutcome::InUse,
        "running"
    );

    // a second flight: the world is held until both are done, whichever way
    store
        .insert_flight(&flying_in("r", 4, "w"))
        .await
        .expect("second flight in w");
    assert!(
        store
            .finish_flight("q", completed(1), ts(5))
            .await
            .expect("finish")
    );
    assert_eq!(
        use_outcome(&store).await,
        DeleteWorldOutcome::InUse,
        "r queued"
    );
    assert!(store.cancel_queued("r", ts(6)).await.expect("cancel"));

    assert_eq!(use_outcome(&store).await, DeleteWorldOutcome::Deleted);
    assert_eq!(store.get_world("w").await.expect("get"), None);
    assert_eq!(use_outcome(&store).await, DeleteWorldOutcome::NotFound);
    assert_eq!(
        store.delete_world("never").await.expect("delete unknown"),
        DeleteWorldOutcome::NotFound
    );
    // finished flights keep the id of the world they flew in
    assert_eq!(get(&store, "q").await.world_id.as_deref(), Some("w"));
    assert_eq!(get(&store, "r").await.world_id.as_deref(), Some("w"));

    // failed and cancelled-while-running flights let go too
    for (i, finish) in [
        Finish::Failed {
            error: "boom".into(),
        },
        Finish::Cancelled {
            report: None,
            telemetry: None,
        },
    ]
    .into_iter()
    .enumerate()
    {
        let (wid, fid) = (format!("w{i}"), format!("f{i}"));
        store.insert_world(&world(&wid, 10)).await.expect("insert");
        store
            .insert_flight(&flying_in(&fid, 11, &wid))
            .await
            .expect("flight");
        assert!(store.mark_running(&fid, ts(12)).await.expect("run"));
        assert_eq!(
            store.delete_world(&wid).await.expect("delete"),
            DeleteWorldOutcome::InUse
        );
        assert!(
            store
                .finish_flight(&fid, finish, ts(13))
                .await
                .expect("end")
        );
        assert_eq!(
            store.delete_world(&wid).await.expect("delete"),
            DeleteWorldOutcome::Deleted
        );
    }
}

async fn flight_needs_its_world(store: Store) {
    let before = add(&store, "before", 0).await;
    for missing in ["never-stored", "gone"] {
        if missing == "gone" {
            store.insert_world(&world("gone", 0)).await.expect("insert");
            assert_eq!(
                store.delete_world("gone").await.expect("delete"),
                DeleteWorldOutcome::Deleted
            );
        }
        let res = store.insert_flight(&flying_in("orphan", 1, missing)).await;
        assert!(
            matches!(&res, Err(StoreError::Missing { kind: "world", id }) if id == missing),
            "{res:?}"
        );
        assert_eq!(store.get_flight("orphan").await.expect("get"), None);
    }
    let after = add(&store, "after", 2).await;
    assert_eq!(after.seq, before.seq + 1, "failed inserts consumed no seq");
}

/// What a task of [`world_delete_races_flight_inserts`] saw.
#[derive(Debug, PartialEq)]
enum Seen {
    Inserted,
    Refused,
    Deleted,
    Kept,
}

/// Flights inserted while the world is deleted: a delete either finds a flight and
/// refuses, or wins and every later flight is refused. Never both a deleted world and
/// a queued flight in it.
async fn world_delete_races_flight_inserts(store: Store) {
    for round in 0..12 {
        let wid = format!("race-{round}");
        store.insert_world(&world(&wid, 0)).await.expect("insert");
        let mut tasks = tokio::task::JoinSet::new();
        for i in 0..8 {
            let (s, w) = (store.clone(), wid.clone());
            tasks.spawn(async move {
                let id = format!("{w}-f{i}");
                match s.insert_flight(&flying_in(&id, i, &w)).await {
                    Ok(_) => Seen::Inserted,
                    Err(StoreError::Missing { kind: "world", .. }) => Seen::Refused,
                    Err(e) => panic!("insert: {e:?}"),
                }
            });
            if i == round % 8 {
                let (s, w) = (store.clone(), wid.clone());
                tasks.spawn(async move {
                    match s.delete_world(&w).await.expect("delete") {
                        DeleteWorldOutcome::Deleted => Seen::Deleted,
                        DeleteWorldOutcome::InUse => Seen::Kept,
                        DeleteWorldOutcome::NotFound => panic!("the world was there"),
                    }
                });
            }
        }
        let mut seen = Vec::new();
        while let Some(res) = tasks.join_next().await {
            seen.push(res.expect("task"));
        }
        let count = |what: Seen| seen.iter().filter(|s| **s == what).count();
        let exists = store.get_world(&wid).await.expect("get").is_some();
        let queued_in_it = store
            .unfinished_flights()
            .await
            .expect("unfinished")
            .into_iter()
            .filter(|f| f.world_id.as_deref() == Some(wid.as_str()))
            .count();
        let counts = (count(Seen::Inserted), count(Seen::Refused), queued_in_it);
        if count(Seen::Deleted) == 1 {
            assert!(!exists, "round {round}");
            assert_eq!(counts, (0, 8, 0), "round {round}: {seen:?}");
        } else {
            assert_eq!(count(Seen::Kept), 1, "round {round}: {seen:?}");
            assert!(exists, "round {round}");
            assert_eq!(counts, (8, 0, 8), "round {round}: {seen:?}");
        }
    }
}

suite!(
    world_round_trip,
    world_pagination,
    world_in_use_until_its_flights_finish,
    flight_needs_its_world,
    world_delete_races_flight_inserts,
);
