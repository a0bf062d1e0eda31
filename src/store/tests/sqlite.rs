//! Tests of what only the SQLite store does: its file, pragmas, WAL, durability
//! across a kill -9, recovery from a read-only or full disk, and its group commit.

use std::collections::BTreeSet;
use std::sync::Arc;

use serde_json::json;
use time::{Duration, OffsetDateTime};

use super::{Store, TempDb, add, completed, get, ids_with_duplicates, new_flight, plan_record, ts};
use crate::store::{
    DeleteOutcome, Finish, FlightFilter, FlightStatus, MemoryStore, NewFlight, PlanRecord,
    RunStore, SqliteStore, StoreError, UnavailableReason,
};

async fn raw_count(store: &SqliteStore, sql: &'static str) -> i64 {
    sqlx::query_scalar::<_, i64>(sql)
        .fetch_one(store.pool())
        .await
        .expect("raw count")
}

#[tokio::test]
async fn sqlite_restart_keeps_flights() {
    let db = TempDb::new().await;
    let url = db.url();
    {
        let store: Store = Arc::new(db.store.clone());
        add(&store, "queued", 0).await;
        add(&store, "running", 1).await;
        add(&store, "done", 2).await;
        assert!(store.mark_running("running", ts(5)).await.expect("run"));
        assert!(
            store
                .finish_flight("done", completed(3), ts(6))
                .await
                .expect("finish")
        );
        store
            .insert_plan(&PlanRecord {
                id: "p".into(),
                created_at: ts(0),
                request: json!({}).to_string(),
                plan: json!([1, 2]).to_string(),
            })
            .await
            .expect("plan");
    }
    // Simulate a restart: drop every handle, then reconnect to the same file.
    let TempDb { dir, store } = db;
    store.close().await;
    drop(store);

    let store: Store = Arc::new(SqliteStore::connect(&url).await.expect("reconnect"));
    let unfinished = store.unfinished_flights().await.expect("unfinished");
    let ids: Vec<_> = unfinished.iter().map(|f| f.id.as_str()).collect();
    assert_eq!(ids, vec!["queued", "running"]);
    assert_eq!(unfinished[1].attempts, 1);
    assert_eq!(unfinished[1].started_at, Some(ts(5)));
    assert_eq!(get(&store, "done").await.status, FlightStatus::Completed);
    assert_eq!(
        store.get_telemetry("done").await.expect("telemetry"),
        Some(vec![0, 1, 2, 3, 0, 255])
    );
    assert!(store.get_plan("p").await.expect("plan").is_some());
    // Sequence numbers continue after a restart.
    assert_eq!(add(&store, "after", 9).await.seq, 4);
    drop(dir);
}

#[tokio::test]
async fn sqlite_migrations_idempotent() {
    let db = TempDb::new().await;
    let url = db.url();
    let applied = sqlx::migrate!("migrations/sqlite").iter().count() as i64;
    assert!(applied >= 1);
    add(&(Arc::new(db.store.clone()) as Store), "a", 0).await;
    db.store.close().await;

    for _ in 0..3 {
        let store = SqliteStore::connect(&url).await.expect("reconnect");
        assert_eq!(
            raw_count(
                &store,
                "SELECT COUNT(*) FROM _sqlx_migrations WHERE success"
            )
            .await,
            applied
        );
        assert_eq!(raw_count(&store, "SELECT COUNT(*) FROM flights").await, 1);
        assert_eq!(
            raw_count(&store, "SELECT COUNT(*) FROM store_counters").await,
            3,
            "flight_seq, world_seq and study_seq"
        );
        store.close().await;
    }
}

#[tokio::test]
async fn sqlite_pragmas_applied() {
    let db = TempDb::new().await;
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(db.store.pool())
        .await
        .expect("journal_mode");
    assert_eq!(mode, "wal");
    let sync: i64 = sqlx::query_scalar("PRAGMA synchronous")
        .fetch_one(db.store.pool())
        .await
        .expect("synchronous");
    assert_eq!(sync, 2, "synchronous=FULL");
    let fk: i64 = sqlx::query_scalar("PRAGMA foreign_keys")
        .fetch_one(db.store.pool())
        .await
        .expect("foreign_keys");
    assert_eq!(fk, 1);
    let page: i64 = sqlx::query_scalar("PRAGMA page_size")
        .fetch_one(db.store.pool())
        .await
        .expect("page_size");
    assert_eq!(page, 16_384);
}

/// A database file made with SQLite's default 4 KiB pages (an older store) opens and
/// works as it is: the page size of an existing file does not change.
#[tokio::test]
async fn sqlite_existing_file_keeps_its_page_size() {
    use sqlx::{ConnectOptions, Executor};
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("old.db");
    let mut conn = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(&path)
        .create_if_missing(true)
        .page_size(4096)
        .connect()
        .await
        .expect("create old file");
    conn.execute("CREATE TABLE before_store (x INTEGER)")
        .await
        .expect("write a page");
    drop(conn);
    let store = SqliteStore::connect(&format!("sqlite://{}", path.display()))
        .await
        .expect("open old file");
    let page: i64 = sqlx::query_scalar("PRAGMA page_size")
        .fetch_one(store.pool())
        .await
        .expect("page_size");
    assert_eq!(page, 4096);
    let shared: Store = Arc::new(store.clone());
    add(&shared, "old-1", 0).await;
    assert_eq!(get(&shared, "old-1").await.status, FlightStatus::Queued);
    store.close().await;
}

#[tokio::test]
async fn sqlite_delete_cascades_telemetry() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    add(&store, "b", 1).await;
    assert!(
        store
            .finish_flight("a", completed(1), ts(2))
            .await
            .expect("finish a")
    );
    assert!(
        store
            .finish_flight("b", completed(2), ts(2))
            .await
            .expect("finish b")
    );
    assert_eq!(
        raw_count(&db.store, "SELECT COUNT(*) FROM flight_telemetry").await,
        2
    );
    assert_eq!(
        store.delete_flight("a").await.expect("delete"),
        DeleteOutcome::Deleted
    );
    assert_eq!(
        raw_count(&db.store, "SELECT COUNT(*) FROM flight_telemetry").await,
        1
    );
    assert_eq!(
        raw_count(
            &db.store,
            "SELECT COUNT(*) FROM flight_telemetry WHERE flight_id = 'b'"
        )
        .await,
        1
    );
}

#[tokio::test]
async fn sqlite_url_forms() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("plain.db");
    let plain = path.to_str().expect("utf-8 path").to_string();

    let store: Store = Arc::new(SqliteStore::connect(&plain).await.expect("plain path"));
    add(&store, "a", 0).await;
    drop(store);
    assert!(path.exists());

    // The same file through the absolute URL form.
    let url = format!("sqlite://{plain}");
    assert!(url.starts_with("sqlite:///"));
    let store: Store = Arc::new(SqliteStore::connect(&url).await.expect("absolute url"));
    assert!(store.get_flight("a").await.expect("get").is_some());

    // In-memory databases are private to each store.
    let m1: Store = Arc::new(
        SqliteStore::connect("sqlite::memory:")
            .await
            .expect("mem 1"),
    );
    let m2: Store = Arc::new(SqliteStore::connect(":memory:").await.expect("mem 2"));
    add(&m1, "only-in-m1", 0).await;
    assert!(m2.get_flight("only-in-m1").await.expect("get").is_none());

    for bad in ["", "sqlite://", "sqlite://x.db?mode=bogus"] {
        let res = SqliteStore::connect(bad).await;
        assert!(
            matches!(res, Err(StoreError::InvalidUrl { .. })),
            "{bad:?}: {res:?}"
        );
    }
}

#[tokio::test]
async fn sqlite_cannot_open_is_unavailable() {
    let dir = tempfile::tempdir().expect("temp dir");
    let url = format!(
        "sqlite://{}",
        dir.path().join("missing-dir").join("runs.db").display()
    );
    let res = SqliteStore::connect(&url).await;
    assert!(
        res.as_ref().err().and_then(StoreError::unavailable_reason)
            == Some(UnavailableReason::CannotOpen),
        "{res:?}"
    );
}

#[tokio::test]
async fn sqlite_read_only_then_recovers() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    store.ping().await.expect("writable");

    // Root ignores file permissions, so make every pooled connection
    // read-only instead; writes then fail with SQLITE_READONLY.
    db.store
        .exec_on_every_connection("PRAGMA query_only = ON")
        .await
        .expect("set query_only");

    let ping = store.ping().await;
    assert!(
        ping.as_ref().err().and_then(StoreError::unavailable_reason)
            == Some(UnavailableReason::ReadOnly),
        "{ping:?}"
    );
    // the driver's error stays attached as the source
    let report = ping
        .as_ref()
        .map_err(StoreError::report)
        .err()
        .map(|r| r.to_string());
    assert!(
        report.as_deref().is_some_and(|r| r.contains("readonly")),
        "{report:?}"
    );
    let res = store.insert_flight(&new_flight("b", 1)).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let res = store.mark_running("a", ts(2)).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let res = store.finish_flight("a", completed(1), ts(2)).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let res = store.delete_flight("a").await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    // a group of plan inserts fails as a whole, and none of it is kept
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..20 {
        let store = store.clone();
        tasks.spawn(async move { store.insert_plan(&plan_record(&format!("ro-{i}"))).await });
    }
    while let Some(res) = tasks.join_next().await {
        let res = res.expect("task");
        assert!(
            res.as_ref().is_err_and(StoreError::is_unavailable),
            "{res:?}"
        );
    }
    // Reads keep working.
    assert_eq!(get(&store, "a").await.status, FlightStatus::Queued);
    assert_eq!(store.get_plan("ro-0").await.expect("read"), None);

    db.store
        .exec_on_every_connection("PRAGMA query_only = OFF")
        .await
        .expect("clear query_only");
    store.ping().await.expect("writable again");
    add(&store, "b", 1).await;
    assert!(store.mark_running("a", ts(3)).await.expect("run"));
    assert_eq!(get(&store, "a").await.attempts, 1);
    store
        .insert_plan(&plan_record("ro-0"))
        .await
        .expect("plans writable again");
}

#[tokio::test]
async fn sqlite_opened_read_only_is_unavailable_for_writes() {
    let db = TempDb::new().await;
    add(&(Arc::new(db.store.clone()) as Store), "a", 0).await;
    let ro_url = format!("{}?mode=ro", db.url());
    let ro: Store = Arc::new(SqliteStore::connect(&ro_url).await.expect("read-only open"));
    assert_eq!(get(&ro, "a").await.id, "a");
    let res = ro.ping().await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let res = ro.insert_flight(&new_flight("b", 1)).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
}

#[tokio::test]
async fn sqlite_disk_full_then_recovers() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    add(&store, "small", 0).await;
    assert!(store.mark_running("small", ts(1)).await.expect("run"));

    // Cap the file at its current size: any write needing a new page fails
    // with SQLITE_FULL, like a full disk.
    db.store
        .exec_on_every_connection("PRAGMA max_page_count = 1")
        .await
        .expect("cap size");

    let big = NewFlight::new(
        "big".to_string(),
        ts(2),
        json!({ "payload": "x".repeat(256 * 1024) }),
    );
    let res = store.insert_flight(&big).await;
    assert!(
        res.as_ref().err().and_then(StoreError::unavailable_reason)
            == Some(UnavailableReason::Full),
        "{res:?}"
    );
    let finish = Finish::Completed {
        report: json!({ "ok": true }),
        telemetry: vec![7; 256 * 1024],
    };
    let res = store.finish_flight("small", finish.clone(), ts(3)).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    // The failed finish was rolled back as a whole.
    let small = get(&store, "small").await;
    assert_eq!(
        (small.status, small.telemetry_bytes),
        (FlightStatus::Running, None)
    );
    assert_eq!(store.get_telemetry("small").await.expect("telemetry"), None);
    assert_eq!(store.get_flight("big").await.expect("get"), None);

    db.store
        .exec_on_every_connection("PRAGMA max_page_count = 1073741823")
        .await
        .expect("lift cap");
    let rec = store
        .insert_flight(&big)
        .await
        .expect("insert after recovery");
    assert_eq!(rec.request, big.request);
    assert!(
        store
            .finish_flight("small", finish, ts(4))
            .await
            .expect("finish")
    );
    assert_eq!(
        store.get_telemetry("small").await.expect("telemetry"),
        Some(vec![7; 256 * 1024])
    );
}

#[tokio::test]
async fn sqlite_busy_is_unavailable_then_recovers() {
    use sqlx::{Connection, Executor};

    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;

    // Another process-like connection holds the write lock past the busy
    // timeout.
    let path = db.dir.path().join("runs.db");
    let mut other = sqlx::SqliteConnection::connect(&format!("sqlite://{}", path.display()))
        .await
        .expect("second connection");
    other
        .execute("BEGIN IMMEDIATE")
        .await
        .expect("take write lock");

    let started = std::time::Instant::now();
    let res = store.insert_flight(&new_flight("b", 1)).await;
    assert!(
        res.as_ref().err().and_then(StoreError::unavailable_reason)
            == Some(UnavailableReason::Locked),
        "{res:?}"
    );
    assert!(started.elapsed() >= std::time::Duration::from_secs(4));
    // Readers are not blocked by a writer under WAL.
    assert_eq!(get(&store, "a").await.id, "a");

    other.execute("ROLLBACK").await.expect("release lock");
    add(&store, "b", 1).await;
    store.ping().await.expect("ping after lock released");
}

#[tokio::test]
async fn sqlite_corrupt_rows_are_reported() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    add(&store, "b", 1).await;

    sqlx::query("UPDATE flights SET request = 'not json' WHERE id = 'a'")
        .execute(db.store.pool())
        .await
        .expect("corrupt request");
    sqlx::query("UPDATE flights SET created_at = 'yesterday' WHERE id = 'b'")
        .execute(db.store.pool())
        .await
        .expect("corrupt timestamp");

    for id in ["a", "b"] {
        let res = store.get_flight(id).await;
        assert!(
            matches!(
                res,
                Err(StoreError::Corrupt {
                    source: Some(_),
                    ..
                })
            ),
            "{id}: {res:?}"
        );
    }
    let res = store.list_flights(&FlightFilter::default(), 10, None).await;
    assert!(matches!(res, Err(StoreError::Corrupt { .. })), "{res:?}");
}

#[tokio::test]
async fn sqlite_closed_store_is_unavailable() {
    let db = TempDb::new().await;
    db.store.close().await;
    let res = db.store.ping().await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let res = db.store.get_flight("a").await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
}

/// Closing while writes are queued answers every one of them, committed or "unavailable",
/// and what was committed is there when the file is opened again; the WAL is folded into
/// the database on close.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_close_answers_every_queued_write() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    let writes: Vec<_> = (0..200)
        .map(|i| {
            let store = store.clone();
            tokio::spawn(async move { store.insert_plan(&plan_record(&format!("c-{i}"))).await })
        })
        .collect();
    tokio::task::yield_now().await;
    db.store.close().await;
    let mut committed = Vec::new();
    for (i, w) in writes.into_iter().enumerate() {
        let res = tokio::time::timeout(std::time::Duration::from_secs(20), w)
            .await
            .expect("a queued write was never answered")
            .expect("writer task");
        match res {
            Ok(()) => committed.push(format!("c-{i}")),
            Err(e) => assert!(e.is_unavailable(), "{e:?}"),
        }
    }
    let res = store.insert_plan(&plan_record("after")).await;
    assert!(
        res.as_ref().is_err_and(StoreError::is_unavailable),
        "{res:?}"
    );
    let wal = db.dir.path().join("runs.db-wal");
    let wal_len = std::fs::metadata(&wal).map_or(0, |m| m.len());
    assert_eq!(wal_len, 0, "the WAL was not checkpointed on close");

    let again: Store = Arc::new(SqliteStore::connect(&db.url()).await.expect("reopen"));
    for id in &committed {
        let got = again.get_plan(id).await.expect("read");
        assert_eq!(got.map(|p| p.id).as_deref(), Some(id.as_str()));
    }
}

/// Checkpoints come every few megabytes of log rather than SQLite's default 16 MB (at
/// these pages), which bounds the stall a commit can take: the WAL file, which SQLite
/// reuses from its start after each checkpoint, stays near that size while far more
/// than it is written.
#[tokio::test]
async fn sqlite_checkpoints_keep_the_wal_small() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    let page = u64::from(crate::store::sqlite::PAGE_SIZE);
    let limit = u64::from(crate::store::sqlite::WAL_AUTOCHECKPOINT_PAGES) * page;
    // about 24 MB of plans, in groups as the service writes them
    let body = "x".repeat(20_000);
    let mut written = 0u64;
    for round in 0..20 {
        let mut tasks = tokio::task::JoinSet::new();
        for i in 0..60 {
            let store = store.clone();
            let mut plan = plan_record(&format!("w-{round}-{i}"));
            plan.plan = body.clone();
            tasks.spawn(async move { store.insert_plan(&plan).await });
        }
        while let Some(res) = tasks.join_next().await {
            res.expect("task").expect("insert");
            written += body.len() as u64;
        }
    }
    let wal = db.dir.path().join("runs.db-wal");
    let wal_len = std::fs::metadata(&wal).map_or(0, |m| m.len());
    assert!(written > 4 * limit, "{written} bytes written");
    // one group may run past the mark before its commit checkpoints
    assert!(
        wal_len < limit + 60 * 2 * page,
        "WAL {wal_len} bytes after {written} written (mark {limit})"
    );
}

#[tokio::test]
async fn sqlite_unrepresentable_timestamp_is_rejected() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    let mut flight = new_flight("a", 0);
    flight.created_at = OffsetDateTime::UNIX_EPOCH - Duration::days(365 * 3000);
    let res = store.insert_flight(&flight).await;
    assert!(matches!(res, Err(StoreError::Timestamp { .. })), "{res:?}");
    let mem: Store = Arc::new(MemoryStore::new());
    let res = mem.insert_flight(&flight).await;
    assert!(matches!(res, Err(StoreError::Timestamp { .. })), "{res:?}");
}

/// Environment variable through which [`sqlite_accepted_flight_survives_kill_9`]
/// hands the database directory to its child process.
const KILL9_ENV: &str = "QUADFLIGHT_STORE_KILL9_DIR";

/// Child half of the kill -9 test, not a test of its own: started by
/// `sqlite_accepted_flight_survives_kill_9` with the environment variable set, it
/// inserts a flight, creates a marker file and waits to be killed. In a normal run
/// (variable unset) it returns at once.
#[tokio::test]
async fn kill9_child() {
    let Some(dir) = std::env::var_os(KILL9_ENV) else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    let url = format!("sqlite://{}", dir.join("runs.db").display());
    let store: Store = Arc::new(SqliteStore::connect(&url).await.expect("child connect"));
    add(&store, "accepted", 0).await;
    assert!(
        store
            .mark_running("accepted", ts(1))
            .await
            .expect("child run")
    );
    std::fs::write(dir.join("inserted"), b"1").expect("marker file");
    loop {
        tokio::time::sleep(std::time::Duration::from_secs(60)).await;
    }
}

/// Kills (SIGKILL) and reaps the child process when dropped.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test]
async fn sqlite_accepted_flight_survives_kill_9() {
    use std::process::{Command, Stdio};

    let dir = tempfile::tempdir().expect("temp dir");
    // Test names omit the crate name: drop the first path segment.
    let module = module_path!()
        .split_once("::")
        .map_or(module_path!(), |(_, rest)| rest);
    let child = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            &format!("{module}::kill9_child"),
            "--test-threads=1",
        ])
        .env(KILL9_ENV, dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn child");
    let mut child = KillOnDrop(child);

    let marker = dir.path().join("inserted");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !marker.exists() {
        if let Some(status) = child.0.try_wait().expect("poll child") {
            panic!("child exited early: {status}");
        }
        assert!(std::time::Instant::now() < deadline, "child never inserted");
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    // SIGKILL: no destructors, no pool shutdown, no WAL checkpoint.
    drop(child);

    let url = TempDb::url_in(&dir);
    let store: Store = Arc::new(SqliteStore::connect(&url).await.expect("reconnect"));
    let unfinished = store.unfinished_flights().await.expect("unfinished");
    assert_eq!(unfinished.len(), 1);
    assert_eq!(unfinished[0].id, "accepted");
    assert_eq!(unfinished[0].status, FlightStatus::Running);
    assert_eq!(unfinished[0].attempts, 1);
}

/// In a group commit each write runs in a savepoint: a duplicate flight id fails alone,
/// and its counter increment is undone with it, so the others' `seq` stay contiguous.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sqlite_group_commit_undoes_a_failed_write_alone() {
    let db = TempDb::new().await;
    let store: Store = Arc::new(db.store.clone());
    let first = add(&store, "g-dup", 0).await;
    let mut tasks = tokio::task::JoinSet::new();
    for (i, id) in ids_with_duplicates("g", 50, 10, 3).into_iter().enumerate() {
        let store = store.clone();
        tasks.spawn(async move { store.insert_flight(&new_flight(&id, i as i64)).await });
    }
    let (mut seqs, mut dups) = (BTreeSet::new(), 0);
    while let Some(res) = tasks.join_next().await {
        match res.expect("task") {
            Ok(rec) => assert!(seqs.insert(rec.seq)),
            Err(StoreError::Duplicate { kind: "flight", .. }) => dups += 1,
            Err(e) => panic!("{e:?}"),
        }
    }
    assert_eq!(dups, 5);
    let expected: BTreeSet<i64> = (first.seq + 1..=first.seq + 45).collect();
    assert_eq!(seqs, expected);
    assert_eq!(get(&store, "g-dup").await.created_at, first.created_at);
    db.store.close().await;
}

/// The group-commit writer runs on a thread of its own: a write commits while the runtime
/// that opened the store is not running at all (with the writer as a task of that runtime,
/// this write would wait forever).
#[test]
fn sqlite_writer_does_not_need_the_opening_runtime() {
    let current = || {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime")
    };
    let opener = current();
    let db = opener.block_on(TempDb::new());
    let store: Store = Arc::new(db.store.clone());
    // `opener` is idle from here on: nothing drives its tasks
    let writer = std::thread::spawn(move || {
        current().block_on(async move {
            tokio::time::timeout(
                std::time::Duration::from_secs(20),
                store.insert_plan(&plan_record("elsewhere")),
            )
            .await
        })
    });
    let written = writer.join().expect("the writing thread");
    assert!(
        matches!(written, Ok(Ok(()))),
        "the write did not commit: {written:?}"
    );
    let store: Store = Arc::new(db.store.clone());
    let got = current().block_on(store.get_plan("elsewhere"));
    assert_eq!(got.expect("read").map(|p| p.id), Some("elsewhere".into()));
    drop(opener);
}
