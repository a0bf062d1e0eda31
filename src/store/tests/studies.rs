//! Contract tests of stored studies: their lifecycle, and the rule that a run is
//! stored at most once, with the counters always equal to the runs stored.

use serde_json::json;
use time::UtcOffset;

use super::{Store, ts};
use crate::store::{StoreError, StudyRecord, StudyRunRecord, StudyStatus};

fn study(id: &str, secs: i64, total: i64) -> StudyRecord {
    StudyRecord::new(
        id.to_string(),
        ts(secs),
        Some(format!("sweep {id} é")),
        total,
        format!("{{\"base\": {{}},  \"parameters\":[], \"id\":\"{id}\"}}"),
    )
}

fn run(index: i64, failed: bool) -> StudyRunRecord {
    StudyRunRecord {
        index,
        failed,
        row: json!({ "index": index, "outcome": if failed { "diverged" } else { "completed" } })
            .to_string(),
        flight_id: None,
    }
}

async fn study_lifecycle(store: Store) {
    let s = study("s-1", 0, 10);
    store.insert_study(&s).await.expect("insert");
    let got = store.get_study("s-1").await.expect("get").expect("exists");
    assert_eq!(got.document, s.document, "document kept as written");
    assert_eq!(got.header.status, StudyStatus::Queued);
    assert_eq!(got.header.created_at, s.header.created_at);
    assert_eq!(got.header.created_at.offset(), UtcOffset::UTC);
    assert_eq!(got.header.name, s.header.name);
    assert_eq!((got.header.runs_total, got.header.runs_done), (10, 0));
    assert!(
        store
            .get_study("nope")
            .await
            .expect("get missing")
            .is_none()
    );
    let dup = store.insert_study(&study("s-1", 3, 1)).await;
    assert!(
        matches!(&dup, Err(StoreError::Duplicate { kind: "study", id }) if id == "s-1"),
        "{dup:?}"
    );

    // queued → running → completed, and never back
    assert!(
        !store
            .set_study_status("s-1", StudyStatus::Queued, ts(1), None)
            .await
            .expect("move")
    );
    assert!(
        store
            .set_study_status("s-1", StudyStatus::Running, ts(1), None)
            .await
            .expect("run")
    );
    assert!(
        !store
            .set_study_status("s-1", StudyStatus::Running, ts(2), None)
            .await
            .expect("again"),
        "running only from queued"
    );
    let unfinished = store.unfinished_studies().await.expect("unfinished");
    assert_eq!(unfinished.len(), 1);
    assert_eq!(unfinished[0].header.started_at, Some(ts(1)));
    assert!(
        store
            .set_study_status("s-1", StudyStatus::Failed, ts(5), Some("disk full"))
            .await
            .expect("fail")
    );
    assert!(
        !store
            .set_study_status("s-1", StudyStatus::Completed, ts(6), None)
            .await
            .expect("final stays")
    );
    let got = store.get_study("s-1").await.expect("get").expect("exists");
    assert_eq!(got.header.status, StudyStatus::Failed);
    assert_eq!(got.header.error.as_deref(), Some("disk full"));
    assert_eq!(got.header.finished_at, Some(ts(5)));
    assert!(store.unfinished_studies().await.expect("none").is_empty());
    assert!(
        !store
            .set_study_status("nope", StudyStatus::Running, ts(1), None)
            .await
            .expect("missing")
    );
}

async fn study_runs_are_stored_once(store: Store) {
    store
        .insert_study(&study("s-2", 0, 1200))
        .await
        .expect("insert");
    // a batch larger than one insert statement, every third run failed
    let batch: Vec<StudyRunRecord> = (0..700).map(|i| run(i, i % 3 == 0)).collect();
    assert_eq!(
        store
            .add_study_runs("s-2", &batch, None)
            .await
            .expect("add"),
        700
    );
    // again, overlapping: only the new ones count, and the first rows stay
    let mut again: Vec<StudyRunRecord> = (650..900).map(|i| run(i, true)).collect();
    again[0].row = "{\"changed\": true}".into();
    assert_eq!(
        store
            .add_study_runs("s-2", &again, None)
            .await
            .expect("add"),
        200
    );
    assert_eq!(
        store.add_study_runs("s-2", &[], None).await.expect("empty"),
        0
    );
    assert_eq!(
        store
            .add_study_runs("s-2", &[], Some("{\"front\": []}"))
            .await
            .expect("results"),
        0
    );
    assert_eq!(
        store
            .add_study_runs("s-2", &[run(0, false)], None)
            .await
            .expect("again"),
        0,
        "results are kept when a batch has none"
    );
    let h = store
        .get_study("s-2")
        .await
        .expect("get")
        .expect("exists")
        .header;
    let failed_first = (0..700).filter(|i| i % 3 == 0).count() as i64;
    assert_eq!(h.runs_done, 900);
    assert_eq!(h.runs_failed, failed_first + 200);
    let r = store
        .get_study_run("s-2", 650)
        .await
        .expect("get")
        .expect("run");
    assert_eq!(r, run(650, 650 % 3 == 0), "the first copy of run 650 stays");
    assert!(
        store
            .get_study_run("s-2", 900)
            .await
            .expect("get")
            .is_none()
    );

    // pages in index order, without gaps or repeats
    let mut seen = Vec::new();
    let mut cursor = None;
    loop {
        let page = store
            .list_study_runs("s-2", 128, cursor.as_deref())
            .await
            .expect("page");
        assert!(page.items.len() <= 128);
        seen.extend(page.items.iter().map(|r| r.index));
        match page.next_cursor {
            Some(c) => cursor = Some(c),
            None => break,
        }
    }
    assert_eq!(seen, (0..900).collect::<Vec<_>>());
    let bad = store.list_study_runs("s-2", 10, Some("garbage")).await;
    assert!(matches!(bad, Err(StoreError::InvalidCursor)), "{bad:?}");

    assert!(
        store
            .set_study_run_flight("s-2", 3, "f-9")
            .await
            .expect("set")
    );
    assert!(
        !store
            .set_study_run_flight("s-2", 5000, "f-9")
            .await
            .expect("missing")
    );
    let r = store
        .get_study_run("s-2", 3)
        .await
        .expect("get")
        .expect("run");
    assert_eq!(r.flight_id.as_deref(), Some("f-9"));

    let missing = store.add_study_runs("nope", &[run(0, false)], None).await;
    assert!(
        matches!(&missing, Err(StoreError::Missing { kind: "study", id }) if id == "nope"),
        "{missing:?}"
    );
    // deleting a study takes its runs with it
    assert!(store.delete_study("s-2").await.expect("delete"));
    assert!(!store.delete_study("s-2").await.expect("again"));
    assert!(store.get_study_run("s-2", 3).await.expect("get").is_none());
    store
        .insert_study(&study("s-2b", 1, 2))
        .await
        .expect("insert");
    let page = store.list_study_runs("s-2", 10, None).await.expect("page");
    assert!(page.items.is_empty());
}

async fn concurrent_batches_count_each_run_once(store: Store) {
    store
        .insert_study(&study("s-3", 0, 400))
        .await
        .expect("insert");
    let mut tasks = Vec::new();
    for k in 0..4 {
        let store = store.clone();
        // every task stores 0..300, each from its own start: 300 distinct runs in all
        tasks.push(tokio::spawn(async move {
            let mut n = 0;
            for chunk in (0..300)
                .map(|i| run((i + k * 75) % 300, false))
                .collect::<Vec<_>>()
                .chunks(50)
            {
                n += store.add_study_runs("s-3", chunk, None).await.expect("add");
            }
            n
        }));
    }
    let mut total = 0;
    for t in tasks {
        total += t.await.expect("task");
    }
    assert_eq!(total, 300, "each run stored by exactly one batch");
    let h = store
        .get_study("s-3")
        .await
        .expect("get")
        .expect("exists")
        .header;
    assert_eq!(h.runs_done, 300);
}

async fn study_listing(store: Store) {
    for i in 0..7 {
        store
            .insert_study(&study(&format!("l-{i}"), i, i + 1))
            .await
            .expect("insert");
    }
    let mut ids = Vec::new();
    let mut cursor = None;
    loop {
        let page = store
            .list_studies(3, cursor.as_deref())
            .await
            .expect("page");
        ids.extend(page.items.iter().map(|h| h.id.clone()));
        match page.next_cursor {
            Some(c) => cursor = Some(c),
            None => break,
        }
    }
    let want: Vec<String> = (0..7).rev().map(|i| format!("l-{i}")).collect();
    assert_eq!(ids, want, "newest first, every study once");
}

suite!(
    study_lifecycle,
    study_runs_are_stored_once,
    concurrent_batches_count_each_run_once,
    study_listing,
);
