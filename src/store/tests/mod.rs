//! Tests of the run store. The generic contract suite runs against a fresh temp-file
//! SQLite database, an in-memory SQLite database, [`MemoryStore`](super::MemoryStore)
//! and a fresh schema of the PostgreSQL test database (see [`pg`] and [`suite`]): the
//! plans and flights here, worlds, names and tags, and idempotency keys in files of
//! their own. Each backend's specifics are in a file of its own too.

#[macro_use]
mod suite;

mod idempotency;
mod memory_store;
mod pg;
mod queue;
mod sqlite;
mod studies;
mod tags;
mod worlds;

use std::collections::BTreeSet;
use std::sync::Arc;

use serde_json::json;
use time::{Duration, OffsetDateTime, UtcOffset};

use super::{
    DeleteOutcome, Finish, FlightFilter, FlightRecord, FlightSource, FlightStatus, NewFlight,
    PlanRecord, RunStore, SqliteStore, StoreError, UnavailableReason, decode_cursor, encode_cursor,
};

type Store = Arc<dyn RunStore>;

/// A fixed, non-UTC timestamp with sub-second precision, plus `secs`.
fn ts(secs: i64) -> OffsetDateTime {
    let base = OffsetDateTime::from_unix_timestamp_nanos(1_767_225_600_123_456_789)
        .expect("valid base timestamp");
    let offset = UtcOffset::from_hms(2, 30, 0).expect("valid offset");
    (base + Duration::seconds(secs)).to_offset(offset)
}

/// The filter that lists every flight.
fn every() -> FlightFilter {
    FlightFilter::default()
}

fn new_flight(id: &str, secs: i64) -> NewFlight {
    NewFlight::new(
        id.to_string(),
        ts(secs),
        json!({ "flight": id, "duration_s": 12.5, "waypoints": [[0, 0, 1], [1, 2, 3]] }),
    )
}

async fn add(store: &Store, id: &str, secs: i64) -> FlightRecord {
    store
        .insert_flight(&new_flight(id, secs))
        .await
        .expect("insert flight")
}

async fn get(store: &Store, id: &str) -> FlightRecord {
    store
        .get_flight(id)
        .await
        .expect("get flight")
        .expect("flight exists")
}

fn completed(n: u8) -> Finish {
    Finish::Completed {
        report: json!({ "rmse_m": 0.012, "n": n }),
        telemetry: vec![0, 1, 2, n, 0, 255],
    }
}

/// A temp-file SQLite store; the directory lives as long as the value.
struct TempDb {
    dir: tempfile::TempDir,
    store: SqliteStore,
}

impl TempDb {
    async fn new() -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let store = SqliteStore::connect(&Self::url_in(&dir))
            .await
            .expect("connect to temp db");
        TempDb { dir, store }
    }

    fn url_in(dir: &tempfile::TempDir) -> String {
        format!("sqlite://{}", dir.path().join("runs.db").display())
    }

    fn url(&self) -> String {
        Self::url_in(&self.dir)
    }
}

// ---------------------------------------------------------------------------
// Generic suite (the contract every backend keeps)
// ---------------------------------------------------------------------------

async fn plan_round_trip(store: Store) {
    let plan = PlanRecord {
        id: "plan-1".to_string(),
        created_at: ts(0),
        request: json!({ "waypoints": [[0.0, 0.0, 1.0], [2.0, 0.5, 1.5]], "name": "héllo" })
            .to_string(),
        plan: json!({ "segments": [{ "t": 1.25, "coeffs": [1, 2, 3] }], "cost": 3.5e-3 })
            .to_string(),
    };
    store.insert_plan(&plan).await.expect("insert plan");
    let got = store
        .get_plan("plan-1")
        .await
        .expect("get plan")
        .expect("plan exists");
    assert_eq!(got, plan);
    assert_eq!(got.created_at.offset(), UtcOffset::UTC, "stored in UTC");
    assert_eq!(got.created_at.nanosecond(), plan.created_at.nanosecond());
    assert_eq!(store.get_plan("nope").await.expect("get missing"), None);

    let dup = store.insert_plan(&plan).await;
    assert!(matches!(dup, Err(StoreError::Duplicate { .. })), "{dup:?}");
}

async fn flight_round_trip(store: Store) {
    let created = add(&store, "f-1", 0).await;
    assert_eq!(created.id, "f-1");
    assert_eq!(created.status, FlightStatus::Queued);
    assert_eq!(created.attempts, 0);
    assert!(created.seq > 0);
    assert_eq!(created.created_at, ts(0));
    assert_eq!(created.request, new_flight("f-1", 0).request);
    assert_eq!(
        (
            created.started_at,
            created.finished_at,
            &created.report,
            &created.error
        ),
        (None, None, &None, &None)
    );
    assert_eq!(created.telemetry_bytes, None);
    assert_eq!(get(&store, "f-1").await, created);
    assert_eq!(store.get_flight("f-2").await.expect("get missing"), None);

    let dup = store.insert_flight(&new_flight("f-1", 5)).await;
    assert!(matches!(dup, Err(StoreError::Duplicate { .. })), "{dup:?}");
    assert_eq!(
        get(&store, "f-1").await,
        created,
        "duplicate changed nothing"
    );

    let second = add(&store, "f-2", 1).await;
    assert_eq!(second.seq, created.seq + 1, "failed insert consumed no seq");
    assert_eq!(second.source, FlightSource::Simulated);

    // a recorded flight keeps its source through every read
    let recorded = NewFlight {
        source: FlightSource::Recorded,
        ..new_flight("f-3", 2)
    };
    let stored = store.insert_flight(&recorded).await.expect("insert");
    assert_eq!(stored.source, FlightSource::Recorded);
    assert_eq!(get(&store, "f-3").await.source, FlightSource::Recorded);
    let page = store
        .list_flights(&FlightFilter::default(), 10, None)
        .await
        .expect("list");
    assert_eq!(page.items[0].source, FlightSource::Recorded);
}

async fn status_transitions(store: Store) {
    add(&store, "f", 0).await;
    assert!(store.mark_running("f", ts(10)).await.expect("mark running"));
    let f = get(&store, "f").await;
    assert_eq!(f.status, FlightStatus::Running);
    assert_eq!(f.attempts, 1);
    assert_eq!(f.started_at, Some(ts(10)));

    // A re-queued running flight can be marked running again (new attempt).
    assert!(store.mark_running("f", ts(20)).await.expect("re-run"));
    let f = get(&store, "f").await;
    assert_eq!((f.attempts, f.started_at), (2, Some(ts(20))));

    assert!(
        store
            .finish_flight("f", completed(7), ts(30))
            .await
            .expect("finish")
    );
    let done = get(&store, "f").await;
    assert_eq!(done.status, FlightStatus::Completed);
    assert_eq!(done.finished_at, Some(ts(30)));
    assert_eq!(done.report, Some(json!({ "rmse_m": 0.012, "n": 7 })));
    assert_eq!(done.error, None);
    assert_eq!(done.telemetry_bytes, Some(6));

    // Finished is final: no second finish, no running, no cancel.
    let again = Finish::Failed {
        error: "late".to_string(),
    };
    assert!(
        !store
            .finish_flight("f", again, ts(40))
            .await
            .expect("refinish")
    );
    assert!(
        !store
            .finish_flight("f", completed(9), ts(40))
            .await
            .expect("refinish")
    );
    assert!(!store.mark_running("f", ts(40)).await.expect("run finished"));
    assert!(
        !store
            .cancel_queued("f", ts(40))
            .await
            .expect("cancel finished")
    );
    assert_eq!(get(&store, "f").await, done, "finished flight untouched");
    assert_eq!(
        store.get_telemetry("f").await.expect("telemetry"),
        Some(vec![0, 1, 2, 7, 0, 255])
    );

    // Failure straight from queued.
    add(&store, "g", 1).await;
    let fail = Finish::Failed {
        error: "solver diverged".to_string(),
    };
    assert!(store.finish_flight("g", fail, ts(50)).await.expect("fail"));
    let g = get(&store, "g").await;
    assert_eq!(g.status, FlightStatus::Failed);
    assert_eq!(g.error.as_deref(), Some("solver diverged"));
    assert_eq!(
        (g.report, g.telemetry_bytes, g.started_at),
        (None, None, None)
    );
    assert_eq!(store.get_telemetry("g").await.expect("telemetry"), None);

    // Cancelled while running, with partial results.
    add(&store, "h", 2).await;
    assert!(store.mark_running("h", ts(60)).await.expect("run"));
    let cancel = Finish::Cancelled {
        report: Some(json!({ "partial": true })),
        telemetry: Some(vec![9; 1000]),
    };
    assert!(
        store
            .finish_flight("h", cancel, ts(70))
            .await
            .expect("cancel")
    );
    let h = get(&store, "h").await;
    assert_eq!(h.status, FlightStatus::Cancelled);
    assert_eq!(h.report, Some(json!({ "partial": true })));
    assert_eq!(h.telemetry_bytes, Some(1000));
    assert_eq!(
        store.get_telemetry("h").await.expect("telemetry"),
        Some(vec![9; 1000])
    );

    // Cancelled without partial results.
    add(&store, "i", 3).await;
    let cancel = Finish::Cancelled {
        report: None,
        telemetry: None,
    };
    assert!(
        store
            .finish_flight("i", cancel, ts(80))
            .await
            .expect("cancel")
    );
    let i = get(&store, "i").await;
    assert_eq!(
        (i.status, i.report, i.telemetry_bytes),
        (FlightStatus::Cancelled, None, None)
    );

    // Unknown ids.
    assert!(!store.mark_running("zz", ts(0)).await.expect("run unknown"));
    assert!(
        !store
            .finish_flight("zz", completed(1), ts(0))
            .await
            .expect("finish unknown")
    );
    assert!(
        !store
            .cancel_queued("zz", ts(0))
            .await
            .expect("cancel unknown")
    );
}

async fn cancel_only_queued(store: Store) {
    add(&store, "q", 0).await;
    add(&store, "r", 1).await;
    assert!(store.mark_running("r", ts(5)).await.expect("run"));

    assert!(
        !store
            .cancel_queued("r", ts(6))
            .await
            .expect("cancel running")
    );
    assert_eq!(get(&store, "r").await.status, FlightStatus::Running);

    assert!(
        store
            .cancel_queued("q", ts(7))
            .await
            .expect("cancel queued")
    );
    let q = get(&store, "q").await;
    assert_eq!(
        (q.status, q.finished_at),
        (FlightStatus::Cancelled, Some(ts(7)))
    );
    assert!(!store.cancel_queued("q", ts(8)).await.expect("cancel twice"));
    assert!(!store.mark_running("q", ts(9)).await.expect("run cancelled"));
    assert_eq!(get(&store, "q").await, q);
}

/// 25 flights; every third completed, every fifth (not completed) running.
async fn seed_25(store: &Store) -> Vec<FlightRecord> {
    for i in 0..25 {
        let id = format!("f-{i:02}");
        add(store, &id, i).await;
        if i % 3 == 0 {
            assert!(
                store
                    .finish_flight(&id, completed(1), ts(100))
                    .await
                    .expect("finish")
            );
        } else if i % 5 == 0 {
            assert!(store.mark_running(&id, ts(100)).await.expect("run"));
        }
    }
    let mut all = Vec::new();
    for i in 0..25 {
        all.push(get(store, &format!("f-{i:02}")).await);
    }
    all
}

async fn walk(store: &Store, status: Option<FlightStatus>, limit: u32) -> Vec<Vec<FlightRecord>> {
    let mut pages = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let page = store
            .list_flights(&FlightFilter::status(status), limit, cursor.as_deref())
            .await
            .expect("list page");
        assert!(page.items.len() <= limit.max(1) as usize);
        let next = page.next_cursor.clone();
        pages.push(page.items);
        match next {
            Some(c) => cursor = Some(c),
            None => break,
        }
        assert!(pages.len() <= 100, "pagination does not terminate");
    }
    pages
}

async fn pagination(store: Store) {
    let all = seed_25(&store).await;
    let newest_first: Vec<FlightRecord> = all.iter().rev().cloned().collect();

    let pages = walk(&store, None, 10).await;
    assert_eq!(
        pages.iter().map(Vec::len).collect::<Vec<_>>(),
        vec![10, 10, 5]
    );
    assert_eq!(pages.concat(), newest_first);

    // Exactly divisible: no trailing empty page.
    let pages = walk(&store, None, 5).await;
    assert_eq!(pages.len(), 5);
    assert_eq!(pages.concat(), newest_first);

    // One page holding everything.
    let pages = walk(&store, None, 1000).await;
    assert_eq!(pages, vec![newest_first.clone()]);

    // Limit 0 is clamped to 1.
    let page = store
        .list_flights(&every(), 0, None)
        .await
        .expect("limit 0");
    assert_eq!(page.items, vec![newest_first[0].clone()]);
    assert!(page.next_cursor.is_some());

    // Status filters, walked in small pages.
    for status in FlightStatus::ALL {
        let expected: Vec<FlightRecord> = newest_first
            .iter()
            .filter(|f| f.status == status)
            .cloned()
            .collect();
        let pages = walk(&store, Some(status), 3).await;
        assert_eq!(pages.concat(), expected, "filter {status}");
    }
    let completed: Vec<_> = newest_first
        .iter()
        .filter(|f| f.status == FlightStatus::Completed)
        .collect();
    assert_eq!(completed.len(), 9);

    // Newer inserts do not disturb a walk in progress.
    let first = store
        .list_flights(&every(), 10, None)
        .await
        .expect("page 1");
    add(&store, "late", 500).await;
    let cursor = first.next_cursor.expect("more pages");
    let second = store
        .list_flights(&every(), 10, Some(&cursor))
        .await
        .expect("page 2");
    assert_eq!(second.items, newest_first[10..20].to_vec());
}

async fn bad_cursor(store: Store) {
    seed_25(&store).await;
    for bad in [
        "",
        "garbage",
        "c1.",
        "c1.zz",
        "c1.-1",
        "c1.0",
        "c1.00a",
        "c1.A",
        "c2.a",
        " c1.a",
        "c1.ffffffffffffffff",
        "c1.11111111111111111",
    ] {
        let res = store.list_flights(&every(), 10, Some(bad)).await;
        assert!(
            matches!(res, Err(StoreError::InvalidCursor)),
            "{bad:?}: {res:?}"
        );
        let res = store
            .list_flights(
                &FlightFilter::status(Some(FlightStatus::Queued)),
                10,
                Some(bad),
            )
            .await;
        assert!(
            matches!(res, Err(StoreError::InvalidCursor)),
            "{bad:?}: {res:?}"
        );
    }
    // A well-formed cursor past the oldest flight gives an empty last page.
    let page = store
        .list_flights(&every(), 10, Some(&encode_cursor(1)))
        .await
        .expect("cursor at the start");
    assert!(page.items.is_empty());
    assert_eq!(page.next_cursor, None);
}

async fn telemetry_and_delete(store: Store) {
    add(&store, "t", 0).await;
    assert_eq!(store.get_telemetry("t").await.expect("none yet"), None);
    let blob: Vec<u8> = (0..70_000u32).map(|i| (i % 251) as u8).collect();
    let finish = Finish::Completed {
        report: json!({ "ok": true }),
        telemetry: blob.clone(),
    };
    assert!(
        store
            .finish_flight("t", finish, ts(1))
            .await
            .expect("finish")
    );
    assert_eq!(get(&store, "t").await.telemetry_bytes, Some(70_000));
    assert_eq!(
        store.get_telemetry("t").await.expect("telemetry"),
        Some(blob)
    );

    add(&store, "keep", 1).await;
    assert_eq!(
        store.delete_flight("t").await.expect("delete"),
        DeleteOutcome::Deleted
    );
    assert_eq!(store.get_flight("t").await.expect("get deleted"), None);
    assert_eq!(
        store.get_telemetry("t").await.expect("telemetry deleted"),
        None
    );
    assert_eq!(
        store.delete_flight("t").await.expect("delete again"),
        DeleteOutcome::NotFound
    );
    assert_eq!(
        store.delete_flight("never").await.expect("delete unknown"),
        DeleteOutcome::NotFound
    );
    assert!(
        store
            .get_flight("keep")
            .await
            .expect("other flight")
            .is_some()
    );

    // The id can be reused after deletion; seq keeps increasing.
    let keep_seq = get(&store, "keep").await.seq;
    let again = add(&store, "t", 2).await;
    assert!(again.seq > keep_seq);
    assert_eq!(store.get_telemetry("t").await.expect("fresh flight"), None);
}

async fn delete_unfinished(store: Store) {
    add(&store, "queued", 0).await;
    add(&store, "running", 1).await;
    assert!(store.mark_running("running", ts(2)).await.expect("run"));
    for id in ["queued", "running"] {
        assert_eq!(
            store.delete_flight(id).await.expect("delete unfinished"),
            DeleteOutcome::NotFinished
        );
        assert!(store.get_flight(id).await.expect("still there").is_some());
    }
    assert!(store.cancel_queued("queued", ts(3)).await.expect("cancel"));
    assert_eq!(
        store.delete_flight("queued").await.expect("delete"),
        DeleteOutcome::Deleted
    );
}

async fn unfinished_oldest_first(store: Store) {
    let all = seed_25(&store).await;
    let expected: Vec<FlightRecord> = all
        .into_iter()
        .filter(|f| !f.status.is_finished())
        .collect();
    let got = store.unfinished_flights().await.expect("unfinished");
    assert_eq!(got, expected);
    assert!(got.windows(2).all(|w| w[0].seq < w[1].seq));
    assert!(got.iter().any(|f| f.status == FlightStatus::Running));
    assert!(got.iter().any(|f| f.status == FlightStatus::Queued));
}

async fn count_by_status(store: Store) {
    let zeros: Vec<(FlightStatus, i64)> = FlightStatus::ALL.iter().map(|s| (*s, 0)).collect();
    assert_eq!(store.count_by_status().await.expect("empty counts"), zeros);

    seed_25(&store).await;
    add(&store, "x", 30).await;
    assert!(store.cancel_queued("x", ts(31)).await.expect("cancel"));
    add(&store, "y", 32).await;
    let fail = Finish::Failed {
        error: "boom".to_string(),
    };
    assert!(store.finish_flight("y", fail, ts(33)).await.expect("fail"));
    // 0..25: completed = multiples of 3 (9); running = 5, 10, 20 (3); 13 queued.
    assert_eq!(
        store.count_by_status().await.expect("counts"),
        vec![
            (FlightStatus::Queued, 13),
            (FlightStatus::Running, 3),
            (FlightStatus::Completed, 9),
            (FlightStatus::Failed, 1),
            (FlightStatus::Cancelled, 1),
        ]
    );
}

async fn ping_ok(store: Store) {
    store.ping().await.expect("ping");
    store.ping().await.expect("ping twice");
}

async fn concurrent_writers(store: Store) {
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..40 {
        let store = store.clone();
        tasks.spawn(async move { store.insert_flight(&new_flight(&format!("c-{i}"), i)).await });
    }
    let mut seqs = BTreeSet::new();
    while let Some(res) = tasks.join_next().await {
        let rec = res.expect("task").expect("concurrent insert");
        assert!(seqs.insert(rec.seq), "duplicate seq {}", rec.seq);
    }
    assert_eq!(seqs.len(), 40);

    // Racing finishers: exactly one wins, no duplicate results.
    assert!(store.mark_running("c-0", ts(1)).await.expect("run"));
    let mut tasks = tokio::task::JoinSet::new();
    for n in 0..8u8 {
        let store = store.clone();
        tasks.spawn(async move { store.finish_flight("c-0", completed(n), ts(2)).await });
    }
    let mut wins = 0;
    while let Some(res) = tasks.join_next().await {
        if res.expect("task").expect("finish") {
            wins += 1;
        }
    }
    assert_eq!(wins, 1);

    // Racing cancel and start on a queued flight: exactly one takes effect.
    let (a, b) = tokio::join!(
        store.cancel_queued("c-1", ts(3)),
        store.mark_running("c-1", ts(3))
    );
    let (cancelled, started) = (a.expect("cancel"), b.expect("run"));
    assert_ne!(
        cancelled, started,
        "exactly one of cancel/start takes effect"
    );
    let expected = if cancelled {
        FlightStatus::Cancelled
    } else {
        FlightStatus::Running
    };
    assert_eq!(get(&store, "c-1").await.status, expected);
}

/// `n` ids `{prefix}-{i}`, except that every `every`-th one from `at` on is the
/// already-stored `{prefix}-dup`.
fn ids_with_duplicates(prefix: &str, n: usize, every: usize, at: usize) -> Vec<String> {
    (0..n)
        .map(|i| {
            if i % every == at {
                format!("{prefix}-dup")
            } else {
                format!("{prefix}-{i}")
            }
        })
        .collect()
}

fn plan_record(id: &str) -> PlanRecord {
    PlanRecord {
        id: id.to_string(),
        created_at: ts(0),
        request: json!({ "waypoints": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]] }).to_string(),
        plan: json!({ "id_echo": id }).to_string(),
    }
}

/// Many plans at once (the SQLite store commits them in groups): every one is durable
/// and readable, and a duplicate id fails alone without taking its group down.
async fn concurrent_plans(store: Store) {
    store
        .insert_plan(&plan_record("p-dup"))
        .await
        .expect("first");
    let mut tasks = tokio::task::JoinSet::new();
    // and a new id twice, most likely in the same group: one of the two goes in
    let mut ids = ids_with_duplicates("p", 300, 50, 7);
    ids.insert(100, "p-twin".to_string());
    ids.insert(101, "p-twin".to_string());
    for id in ids {
        let store = store.clone();
        tasks.spawn(async move { (id.clone(), store.insert_plan(&plan_record(&id)).await) });
    }
    let (mut ok, mut dup) = (BTreeSet::new(), 0);
    while let Some(res) = tasks.join_next().await {
        match res.expect("task") {
            (id, Ok(())) => assert!(ok.insert(id)),
            (
                id,
                Err(StoreError::Duplicate {
                    kind: "plan",
                    id: taken,
                }),
            ) if (id == "p-dup" || id == "p-twin") && taken == id => dup += 1,
            (id, other) => panic!("{id}: {other:?}"),
        }
    }
    assert_eq!((ok.len(), dup), (295, 7));
    for id in &ok {
        let got = store.get_plan(id).await.expect("read").expect("stored");
        let plan: serde_json::Value = serde_json::from_str(&got.plan).expect("JSON");
        assert_eq!(plan, json!({ "id_echo": id }));
    }
    let first = store.get_plan("p-dup").await.expect("read").expect("kept");
    assert_eq!(first, plan_record("p-dup"));
}

/// Stored JSON must come back bit-identical, floats included. With
/// serde_json's default (fast, best-effort) float parser about one value in
/// ten of these comes back one ULP off; the crate needs the
/// `float_roundtrip` feature of serde_json.
async fn json_floats_round_trip_exactly(store: Store) {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let floats: Vec<f64> = (0..2000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 100.0 - 50.0
        })
        .chain([
            -15.167165182513429,
            -14.328327351169847,
            1e-300,
            5e-324,
            f64::MAX,
        ])
        .collect();
    let flight = NewFlight::new("floats".to_string(), ts(0), json!({ "xs": floats }));
    store.insert_flight(&flight).await.expect("insert");
    let got = get(&store, "floats").await.request;
    let back: Vec<f64> = got["xs"]
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number"))
        .collect();
    let off = floats
        .iter()
        .zip(&back)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert_eq!(back.len(), floats.len());
    assert_eq!(off, 0, "{off} floats changed in a store round trip");
}

suite!(
    plan_round_trip,
    flight_round_trip,
    status_transitions,
    cancel_only_queued,
    pagination,
    bad_cursor,
    telemetry_and_delete,
    delete_unfinished,
    unfinished_oldest_first,
    count_by_status,
    ping_ok,
    concurrent_writers,
    concurrent_plans,
    json_floats_round_trip_exactly,
);

// ---------------------------------------------------------------------------
// Pure helpers
// ---------------------------------------------------------------------------

#[test]
fn status_names() {
    for s in FlightStatus::ALL {
        assert_eq!(FlightStatus::parse(s.as_str()), Some(s));
        assert_eq!(s.to_string(), s.as_str());
    }
    assert_eq!(FlightStatus::Queued.as_str(), "queued");
    assert_eq!(FlightStatus::Cancelled.as_str(), "cancelled");
    assert_eq!(FlightStatus::parse("Queued"), None);
    assert_eq!(FlightStatus::parse(""), None);
    let finished: Vec<_> = FlightStatus::ALL
        .into_iter()
        .filter(|s| s.is_finished())
        .collect();
    assert_eq!(
        finished,
        vec![
            FlightStatus::Completed,
            FlightStatus::Failed,
            FlightStatus::Cancelled
        ]
    );
}

#[test]
fn cursor_round_trip() {
    for seq in [1, 2, 15, 16, 255, 1 << 40, i64::MAX] {
        assert_eq!(decode_cursor(&encode_cursor(seq)).ok(), Some(seq));
    }
}

#[test]
fn unavailable_classification() {
    let closed = StoreError::unavailable(UnavailableReason::Closed);
    assert!(closed.is_unavailable());
    assert_eq!(closed.unavailable_reason(), Some(UnavailableReason::Closed));
    assert!(!StoreError::InvalidCursor.is_unavailable());
    let dup = StoreError::Duplicate {
        kind: "flight",
        id: "x".into(),
    };
    assert!(!dup.is_unavailable());
    assert_eq!(dup.unavailable_reason(), None);
    assert_eq!(dup.to_string(), "flight \"x\" already exists");
}
