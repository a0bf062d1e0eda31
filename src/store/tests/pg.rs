//! The PostgreSQL test database, and tests of what only the PostgreSQL store does.
//!
//! Every test gets a schema of its own in the test database (a random name, chosen
//! through `search_path`), so tests run in parallel and never see each other's rows;
//! the schema is dropped when the test's [`PgTestDb`] is, pass or fail.
//!
//! The server is `QUADFLIGHT_TEST_POSTGRES_URL` (default
//! `postgres://postgres@127.0.0.1:5432/test`). When it cannot be reached the test
//! fails and says why, unless `QUADFLIGHT_SKIP_POSTGRES=1`, in which case it prints
//! `SKIPPED` and returns.

use std::collections::BTreeSet;
use std::sync::Arc;

use sqlx::{Connection, Executor, PgConnection};

use super::{Store, add, completed, get, new_flight, plan_record, ts};
use crate::store::{
    Backend, DeleteOutcome, FlightFilter, FlightStatus, PostgresStore, StoreError,
    UnavailableReason, UrlProblem,
};

/// The server and database the tests create their schemas in.
fn admin_url() -> String {
    std::env::var("QUADFLIGHT_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
}

/// `url` with `search_path` set to `schema` for every connection.
fn url_with_schema(url: &str, schema: &str) -> String {
    let sep = if url.contains('?') { '&' } else { '?' };
    format!("{url}{sep}options[search_path]={schema}")
}

/// A fresh schema of the test database and a store opened on it.
pub(super) struct PgTestDb {
    pub(super) store: PostgresStore,
    /// Declared after the store, so dropped after it.
    schema: Schema,
}

impl PgTestDb {
    /// Creates the schema and opens a store on it. `None` only when PostgreSQL is
    /// unreachable and `QUADFLIGHT_SKIP_POSTGRES=1`; unreachable otherwise panics.
    pub(super) async fn new(test: &str) -> Option<PgTestDb> {
        let admin = admin_url();
        let mut conn = match PgConnection::connect(&admin).await {
            Ok(c) => c,
            Err(e) => {
                if std::env::var("QUADFLIGHT_SKIP_POSTGRES").as_deref() == Ok("1") {
                    eprintln!(
                        "SKIPPED: {test} on PostgreSQL: cannot connect to {admin} ({e}), \
                         and QUADFLIGHT_SKIP_POSTGRES=1"
                    );
                    return None;
                }
                panic!(
                    "PostgreSQL store tests need a server: cannot connect to {admin} ({e}). \
                     Start it (pg_ctlcluster --skip-systemctl-redirect <version> main start), \
                     point QUADFLIGHT_TEST_POSTGRES_URL at one, or set \
                     QUADFLIGHT_SKIP_POSTGRES=1 to skip these tests"
                );
            }
        };
        let name = format!("qf_test_{}", uuid::Uuid::new_v4().simple());
        conn.execute(sqlx::AssertSqlSafe(format!("CREATE SCHEMA {name}")))
            .await
            .expect("create the test schema");
        let _ = conn.close().await;
        // from here on the schema is dropped with the guard, whatever happens
        let schema = Schema(name);
        let store = PostgresStore::connect(&schema.url())
            .await
            .unwrap_or_else(|e| panic!("open the store on {}: {}", schema.0, e.report()));
        Some(PgTestDb { store, schema })
    }

    /// The store's URL: the test database with this test's schema.
    pub(super) fn url(&self) -> String {
        self.schema.url()
    }
}

/// A test schema, dropped (with everything in it) when the value is.
struct Schema(String);

impl Schema {
    fn url(&self) -> String {
        url_with_schema(&admin_url(), &self.0)
    }
}

impl Drop for Schema {
    fn drop(&mut self) {
        let (admin, schema) = (admin_url(), self.0.clone());
        // Drop may run on a runtime's thread, or while a failed test unwinds: the
        // cleanup gets a thread and a runtime of its own.
        let dropped = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            rt.block_on(async {
                let mut conn = PgConnection::connect(&admin).await?;
                conn.execute(sqlx::AssertSqlSafe(format!(
                    "DROP SCHEMA IF EXISTS {schema} CASCADE"
                )))
                .await?;
                conn.close().await?;
                Ok::<_, sqlx::Error>(())
            })
            .map_err(std::io::Error::other)
        })
        .join();
        if !matches!(dropped, Ok(Ok(()))) {
            eprintln!("could not drop the test schema {}: {dropped:?}", self.0);
        }
    }
}

/// Opens the schema again, as a second replica (or a restart) would.
pub(super) async fn reopen(db: &PgTestDb) -> PostgresStore {
    PostgresStore::connect(&db.url())
        .await
        .unwrap_or_else(|e| panic!("reopen: {}", e.report()))
}

async fn raw_count(store: &PostgresStore, sql: &'static str) -> i64 {
    sqlx::query_scalar::<_, i64>(sql)
        .fetch_one(store.pool())
        .await
        .expect("raw count")
}

#[tokio::test]
async fn postgres_restart_keeps_flights() {
    let Some(db) = PgTestDb::new("postgres_restart_keeps_flights").await else {
        return;
    };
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
        store.insert_plan(&plan_record("p")).await.expect("plan");
    }
    db.store.close().await;

    let store: Store = Arc::new(reopen(&db).await);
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
    assert_eq!(
        store.get_plan("p").await.expect("plan"),
        Some(plan_record("p"))
    );
    // sequence numbers continue after a restart
    assert_eq!(add(&store, "after", 9).await.seq, 4);
}

/// Migrations apply once however often the store opens, and the schema has what the
/// contract does not show: telemetry as `bytea`, and the room for a shared queue
/// (`replica`, `lease_until`), nullable and left empty.
#[tokio::test]
async fn postgres_migrations_idempotent_and_schema() {
    let Some(db) = PgTestDb::new("postgres_migrations_idempotent_and_schema").await else {
        return;
    };
    let applied = sqlx::migrate!("migrations/postgres").iter().count() as i64;
    assert!(applied >= 1);
    add(&(Arc::new(db.store.clone()) as Store), "a", 0).await;
    for _ in 0..3 {
        let store = reopen(&db).await;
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

    let column = |table: &'static str, name: &'static str| {
        sqlx::query_as::<_, (String, String)>(
            "SELECT data_type::text, is_nullable::text FROM information_schema.columns \
             WHERE table_schema = current_schema() AND table_name = $1 AND column_name = $2",
        )
        .bind(table)
        .bind(name)
        .fetch_one(db.store.pool())
    };
    let kind = |t: &str, n: &str| (t.to_string(), n.to_string());
    assert_eq!(
        column("flight_telemetry", "data").await.expect("data"),
        kind("bytea", "NO")
    );
    assert_eq!(
        column("flights", "replica").await.expect("replica"),
        kind("text", "YES")
    );
    assert_eq!(
        column("flights", "lease_until").await.expect("lease_until"),
        kind("timestamp with time zone", "YES")
    );
    assert_eq!(
        raw_count(
            &db.store,
            "SELECT COUNT(*) FROM flights WHERE replica IS NULL AND lease_until IS NULL"
        )
        .await,
        1
    );
    // the purge of idempotency keys compares their timestamps as bytes
    let collation: Option<String> = sqlx::query_scalar(
        "SELECT collation_name::text FROM information_schema.columns \
         WHERE table_schema = current_schema() AND table_name = 'idempotency_keys' \
         AND column_name = 'created_at'",
    )
    .fetch_one(db.store.pool())
    .await
    .expect("collation");
    assert_eq!(collation.as_deref(), Some("C"));
}

#[tokio::test]
async fn postgres_delete_cascades_telemetry() {
    let Some(db) = PgTestDb::new("postgres_delete_cascades_telemetry").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    add(&store, "b", 1).await;
    for (id, n) in [("a", 1), ("b", 2)] {
        assert!(
            store
                .finish_flight(id, completed(n), ts(2))
                .await
                .expect("finish")
        );
    }
    let blobs = "SELECT COUNT(*) FROM flight_telemetry";
    assert_eq!(raw_count(&db.store, blobs).await, 2);
    assert_eq!(
        store.delete_flight("a").await.expect("delete"),
        DeleteOutcome::Deleted
    );
    assert_eq!(raw_count(&db.store, blobs).await, 1);
    assert_eq!(
        raw_count(
            &db.store,
            "SELECT COUNT(*) FROM flight_telemetry WHERE flight_id = 'b'"
        )
        .await,
        1
    );
}

/// A server that is not there is a transient condition, not a configuration error.
#[tokio::test]
async fn postgres_unreachable_is_unavailable() {
    let res = PostgresStore::connect("postgres://postgres@127.0.0.1:1/test").await;
    let e = res.expect_err("nothing listens on port 1");
    assert!(e.is_unavailable(), "{}", e.report());
}

/// A database that accepts no writes (a standby, or read-only by configuration) is
/// unavailable for writes and still answers reads; once writable again, writes resume.
#[tokio::test]
async fn postgres_read_only_then_recovers() {
    let Some(db) = PgTestDb::new("postgres_read_only_then_recovers").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    db.store
        .exec_on_every_connection("SET SESSION CHARACTERISTICS AS TRANSACTION READ ONLY")
        .await
        .expect("make the sessions read-only");

    let ping = store.ping().await;
    assert_eq!(
        ping.as_ref().err().and_then(StoreError::unavailable_reason),
        Some(UnavailableReason::ReadOnly),
        "{ping:?}"
    );
    let report = ping
        .as_ref()
        .map_err(StoreError::report)
        .err()
        .map(|r| r.to_string());
    assert!(
        report
            .as_deref()
            .is_some_and(|r| r.contains("read-only transaction")),
        "the server's message is kept as the source: {report:?}"
    );
    let writes = [
        store.insert_flight(&new_flight("b", 1)).await.err(),
        store.insert_plan(&plan_record("p")).await.err(),
        store.mark_running("a", ts(1)).await.err(),
        store.finish_flight("a", completed(1), ts(1)).await.err(),
        store.delete_flight("a").await.err(),
    ];
    for (i, e) in writes.iter().enumerate() {
        assert!(
            e.as_ref().is_some_and(StoreError::is_unavailable),
            "write {i}: {e:?}"
        );
    }
    assert_eq!(get(&store, "a").await.attempts, 0, "reads keep working");

    db.store
        .exec_on_every_connection("SET SESSION CHARACTERISTICS AS TRANSACTION READ WRITE")
        .await
        .expect("make the sessions writable");
    store.ping().await.expect("writable again");
    assert!(store.mark_running("a", ts(1)).await.expect("run"));
    store.insert_plan(&plan_record("p")).await.expect("plan");
    assert_eq!(
        add(&store, "b", 1).await.seq,
        2,
        "the failed insert took no seq"
    );
}

#[tokio::test]
async fn postgres_corrupt_rows_are_reported() {
    let Some(db) = PgTestDb::new("postgres_corrupt_rows_are_reported").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    add(&store, "a", 0).await;
    add(&store, "b", 1).await;
    for sql in [
        "UPDATE flights SET request = 'not json' WHERE id = 'a'",
        "UPDATE flights SET created_at = 'yesterday' WHERE id = 'b'",
    ] {
        sqlx::query(sql)
            .execute(db.store.pool())
            .await
            .expect("corrupt a row");
    }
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
async fn postgres_closed_store_is_unavailable() {
    let Some(db) = PgTestDb::new("postgres_closed_store_is_unavailable").await else {
        return;
    };
    db.store.close().await;
    let store: Store = Arc::new(db.store.clone());
    for res in [
        store.ping().await.err(),
        store.get_flight("a").await.err(),
        store.insert_plan(&plan_record("p")).await.err(),
    ] {
        assert!(
            res.as_ref().is_some_and(StoreError::is_unavailable),
            "{res:?}"
        );
    }
}

#[tokio::test]
async fn postgres_unrepresentable_timestamp_is_rejected() {
    let Some(db) = PgTestDb::new("postgres_unrepresentable_timestamp_is_rejected").await else {
        return;
    };
    let store: Store = Arc::new(db.store.clone());
    let mut flight = new_flight("a", 0);
    flight.created_at = time::OffsetDateTime::UNIX_EPOCH - time::Duration::days(365 * 3000);
    let res = store.insert_flight(&flight).await;
    assert!(matches!(res, Err(StoreError::Timestamp { .. })), "{res:?}");
    assert_eq!(store.get_flight("a").await.expect("get"), None);
}

/// Two stores on one database, as two replicas: inserts from both get distinct,
/// contiguous `seq`, each sees the other's flights, and of finishers racing from both
/// exactly one wins.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn postgres_two_stores_share_one_database() {
    let Some(db) = PgTestDb::new("postgres_two_stores_share_one_database").await else {
        return;
    };
    let a: Store = Arc::new(db.store.clone());
    let b: Store = Arc::new(reopen(&db).await);
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..60 {
        let store = if i % 2 == 0 { a.clone() } else { b.clone() };
        tasks.spawn(async move { store.insert_flight(&new_flight(&format!("r-{i}"), i)).await });
    }
    let mut seqs = BTreeSet::new();
    while let Some(res) = tasks.join_next().await {
        let rec = res.expect("task").expect("insert");
        assert!(seqs.insert(rec.seq), "seq {} twice", rec.seq);
    }
    assert_eq!(seqs, (1..=60).collect::<BTreeSet<i64>>());
    let page = b
        .list_flights(&FlightFilter::default(), 100, None)
        .await
        .expect("list");
    assert_eq!(page.items.len(), 60);

    assert!(a.mark_running("r-0", ts(1)).await.expect("run"));
    let mut tasks = tokio::task::JoinSet::new();
    for n in 0..8u8 {
        let store = if n % 2 == 0 { a.clone() } else { b.clone() };
        tasks.spawn(async move { store.finish_flight("r-0", completed(n), ts(2)).await });
    }
    let mut wins = 0;
    while let Some(res) = tasks.join_next().await {
        wins += usize::from(res.expect("task").expect("finish"));
    }
    assert_eq!(wins, 1);
    let done = get(&b, "r-0").await;
    assert_eq!(done.status, FlightStatus::Completed);
    let n = done.report.as_ref().and_then(|r| r["n"].as_u64());
    let blob = a.get_telemetry("r-0").await.expect("telemetry");
    assert_eq!(
        blob.as_ref().map(|d| u64::from(d[3])),
        n,
        "the stored blob belongs to the stored report"
    );
}

#[test]
fn backend_by_scheme() {
    for (url, backend) in [
        ("sqlite://runs.db", Backend::Sqlite),
        ("sqlite::memory:", Backend::Sqlite),
        (":memory:", Backend::Sqlite),
        ("/var/lib/quadflight/runs.db", Backend::Sqlite),
        ("runs.db", Backend::Sqlite),
        ("postgres://u@h/db", Backend::Postgres),
        (
            "postgresql://u@h:5432/db?sslmode=disable",
            Backend::Postgres,
        ),
    ] {
        assert_eq!(Backend::of(url).ok(), Some(backend), "{url}");
    }
    for (url, scheme) in [("mysql://u@h/db", "mysql"), ("nats://h:4222", "nats")] {
        assert!(
            matches!(
                Backend::of(url),
                Err(StoreError::InvalidUrl { problem: UrlProblem::UnsupportedScheme(s), .. })
                    if s == scheme
            ),
            "{url}"
        );
    }
    assert!(matches!(
        Backend::of(" "),
        Err(StoreError::InvalidUrl {
            problem: UrlProblem::Empty,
            ..
        })
    ));
}

/// [`crate::store::connect`] opens the backend the scheme names, and refuses others.
#[tokio::test]
async fn connect_opens_the_backend_the_scheme_names() {
    let res = crate::store::connect("mysql://u@127.0.0.1/db").await;
    assert!(
        matches!(
            res,
            Err(StoreError::InvalidUrl {
                problem: UrlProblem::UnsupportedScheme(_),
                ..
            })
        ),
        "{:?}",
        res.err()
    );
    let mem = crate::store::connect("sqlite::memory:")
        .await
        .expect("sqlite");
    add(&mem, "m", 0).await;

    let Some(db) = PgTestDb::new("connect_opens_the_backend_the_scheme_names").await else {
        return;
    };
    let pg = crate::store::connect(&db.url()).await.expect("postgres");
    add(&pg, "p", 0).await;
    // the row is in the PostgreSQL schema, seen through the other store
    assert_eq!(
        get(&(Arc::new(db.store.clone()) as Store), "p").await.id,
        "p"
    );
    let url = db.url().replacen("postgres://", "postgresql://", 1);
    let pg2 = crate::store::connect(&url)
        .await
        .expect("postgresql scheme");
    assert!(pg2.get_flight("p").await.expect("get").is_some());
    assert!(pg2.get_flight("m").await.expect("get").is_none());
}
