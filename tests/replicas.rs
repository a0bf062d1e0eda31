//! Several replicas as separate processes on one PostgreSQL database (the shared queue)
//! and one NATS server (live telemetry across replicas), against the real servers of
//! this machine: `QUADFLIGHT_TEST_POSTGRES_URL` (default
//! `postgres://postgres@127.0.0.1:5432/test`) and `QUADFLIGHT_TEST_NATS_URL` (default
//! `nats://127.0.0.1:4222`).
//!
//! Each test makes a database of its own (dropped at the end, pass or fail) and a NATS
//! subject prefix of its own. A server that cannot be reached fails the test saying so,
//! unless `QUADFLIGHT_SKIP_POSTGRES=1` (or `QUADFLIGHT_SKIP_NATS=1`), which prints
//! `SKIPPED` and returns.

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use sqlx::{Connection, Executor, PgConnection};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn admin_url() -> String {
    std::env::var("QUADFLIGHT_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
}

fn nats_url() -> String {
    std::env::var("QUADFLIGHT_TEST_NATS_URL")
        .unwrap_or_else(|_| "nats://127.0.0.1:4222".to_string())
}

/// A database of its own, dropped when the value is.
struct TestDb {
    name: String,
}

impl TestDb {
    async fn new(test: &str) -> Option<TestDb> {
        let admin = admin_url();
        let mut conn = match PgConnection::connect(&admin).await {
            Ok(c) => c,
            Err(e) => {
                if std::env::var("QUADFLIGHT_SKIP_POSTGRES").as_deref() == Ok("1") {
                    eprintln!("SKIPPED: {test}: cannot connect to {admin} ({e})");
                    return None;
                }
                panic!(
                    "{test} needs PostgreSQL: cannot connect to {admin} ({e}); start it, point \
                     QUADFLIGHT_TEST_POSTGRES_URL at one, or set QUADFLIGHT_SKIP_POSTGRES=1"
                );
            }
        };
        let name = format!("qf_replicas_{}", uuid::Uuid::new_v4().simple());
        conn.execute(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .await
            .expect("create the test database");
        let _ = conn.close().await;
        Some(TestDb { name })
    }

    fn url(&self) -> String {
        let admin = admin_url();
        match admin.rsplit_once('/') {
            Some((server, _)) => format!("{server}/{}", self.name),
            None => panic!("QUADFLIGHT_TEST_POSTGRES_URL has no database: {admin}"),
        }
    }

    async fn connect(&self) -> PgConnection {
        PgConnection::connect(&self.url())
            .await
            .expect("connect to the test database")
    }
}

impl Drop for TestDb {
    fn drop(&mut self) {
        let (admin, name) = (admin_url(), self.name.clone());
        let _ = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async {
                if let Ok(mut c) = PgConnection::connect(&admin).await {
                    let _ = c
                        .execute(sqlx::AssertSqlSafe(format!(
                            "DROP DATABASE IF EXISTS {name} WITH (FORCE)"
                        )))
                        .await;
                }
            })
        })
        .join();
    }
}

/// Whether NATS answers; `false` (after saying so) only when skipping is allowed.
async fn nats_or_skip(test: &str) -> bool {
    let url = nats_url();
    let addr = url.trim_start_matches("nats://").to_string();
    match tokio::net::TcpStream::connect(&addr).await {
        Ok(_) => true,
        Err(e) => {
            if std::env::var("QUADFLIGHT_SKIP_NATS").as_deref() == Ok("1") {
                eprintln!("SKIPPED: {test}: cannot connect to NATS at {url} ({e})");
                return false;
            }
            panic!(
                "{test} needs NATS: cannot connect to {url} ({e}); start it, point \
                 QUADFLIGHT_TEST_NATS_URL at one, or set QUADFLIGHT_SKIP_NATS=1"
            );
        }
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// One replica process, killed (SIGKILL) when dropped.
struct Replica {
    child: Child,
    id: String,
    base: String,
    port: u16,
}

impl Drop for Replica {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Settings<'a> {
    db: &'a TestDb,
    nats: Option<String>,
    prefix: &'a str,
    workers: u16,
    lease_ms: u32,
}

/// Where a replica's log goes: nowhere, unless `QUADFLIGHT_TEST_REPLICA_LOG` sets its
/// `RUST_LOG` (then to this process's output).
fn log_to() -> Stdio {
    if std::env::var_os("QUADFLIGHT_TEST_REPLICA_LOG").is_some() {
        Stdio::inherit()
    } else {
        Stdio::null()
    }
}

fn spawn_replica(s: &Settings<'_>, id: &str) -> Replica {
    let port = free_port();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_quadflight"));
    cmd.arg("serve")
        .env("QUADFLIGHT_ADDR", format!("127.0.0.1:{port}"))
        .env("QUADFLIGHT_DATABASE_URL", s.db.url())
        .env("QUADFLIGHT_WORKERS", s.workers.to_string())
        .env("QUADFLIGHT_REPLICA_ID", id)
        .env("QUADFLIGHT_LEASE_MS", s.lease_ms.to_string())
        .env("QUADFLIGHT_QUEUE_POLL_MS", "500")
        .env("QUADFLIGHT_QUEUE_CAPACITY", "10000")
        .env("QUADFLIGHT_NATS_PREFIX", s.prefix)
        .env(
            "RUST_LOG",
            std::env::var("QUADFLIGHT_TEST_REPLICA_LOG").unwrap_or_else(|_| "warn".into()),
        )
        .env("QUADFLIGHT_LOG_FORMAT", "text")
        .stdout(log_to())
        .stderr(log_to());
    match &s.nats {
        Some(u) => cmd.env("QUADFLIGHT_NATS_URL", u),
        None => cmd.env_remove("QUADFLIGHT_NATS_URL"),
    };
    Replica {
        child: cmd.spawn().expect("replica starts"),
        id: id.to_string(),
        base: format!("http://127.0.0.1:{port}"),
        port,
    }
}

async fn wait_ready(client: &reqwest::Client, r: &Replica) -> Value {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        if let Ok(resp) = client.get(format!("{}/readyz", r.base)).send().await
            && resp.status().is_success()
        {
            return resp.json().await.expect("readyz json");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("replica {} did not become ready", r.id);
}

async fn submit(client: &reqwest::Client, r: &Replica, doc: &Value) -> String {
    let resp = client
        .post(format!("{}/v1/flights", r.base))
        .json(doc)
        .send()
        .await
        .expect("submit");
    assert_eq!(resp.status().as_u16(), 202, "submit to {}", r.id);
    let v: Value = resp.json().await.expect("json");
    v["id"].as_str().expect("id").to_string()
}

async fn get_json(client: &reqwest::Client, url: &str) -> Value {
    client
        .get(url)
        .send()
        .await
        .expect("get")
        .json()
        .await
        .expect("json")
}

async fn flight(client: &reqwest::Client, r: &Replica, id: &str) -> Value {
    get_json(client, &format!("{}/v1/flights/{id}", r.base)).await
}

/// Wait until flight `id` is running (20 s at most); its record then.
async fn wait_running(client: &reqwest::Client, r: &Replica, id: &str) -> Value {
    let t0 = Instant::now();
    loop {
        let f = flight(client, r, id).await;
        if f["status"] == "running" {
            return f;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "never started: {f}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

async fn submit_study(client: &reqwest::Client, r: &Replica, doc: &Value) -> String {
    let v: Value = client
        .post(format!("{}/v1/studies", r.base))
        .json(doc)
        .send()
        .await
        .expect("submit")
        .json()
        .await
        .expect("json");
    v["id"].as_str().expect("id").to_string()
}

async fn study(client: &reqwest::Client, r: &Replica, id: &str) -> Value {
    get_json(client, &format!("{}/v1/studies/{id}", r.base)).await
}

/// The replica holding study `id`'s lease.
async fn study_holder(conn: &mut PgConnection, id: &str) -> Option<String> {
    sqlx::query_scalar("SELECT replica FROM studies WHERE id = $1")
        .bind(id)
        .fetch_one(conn)
        .await
        .expect("holder")
}

async fn wait_finished(client: &reqwest::Client, r: &Replica, id: &str, limit: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let f = flight(client, r, id).await;
        if matches!(
            f["status"].as_str(),
            Some("completed" | "failed" | "cancelled")
        ) {
            return f;
        }
        assert!(t0.elapsed() < limit, "flight {id} not finished: {f}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A flight of about 1.2 s of trajectory, paced at `factor` times real time.
fn paced(factor: f64) -> Value {
    json!({
        "waypoints": [[0,0,1],[0.5,0,1]],
        "sim": {"realtime_factor": factor, "settle_time_s": 0.2}
    })
}

async fn scalar(conn: &mut PgConnection, sql: &'static str) -> i64 {
    sqlx::query_scalar::<_, i64>(sql)
        .fetch_one(conn)
        .await
        .expect("query")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_fly_every_flight_once_through_a_sigkill() {
    let test = "three_replicas_fly_every_flight_once_through_a_sigkill";
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let lease_ms = 1500;
    let settings = Settings {
        db: &db,
        nats: None,
        prefix: "unused",
        workers: 2,
        lease_ms,
    };
    let client = reqwest::Client::new();
    // the first replica applies the migrations alone; the others find them applied
    let mut replicas = vec![spawn_replica(&settings, "r0")];
    wait_ready(&client, &replicas[0]).await;
    replicas.push(spawn_replica(&settings, "r1"));
    replicas.push(spawn_replica(&settings, "r2"));
    for r in &replicas {
        let ready = wait_ready(&client, r).await;
        assert_eq!(ready["replica"], r.id.as_str(), "{ready}");
        assert_eq!(ready["database"]["backend"], "postgresql");
        assert_eq!(ready["database"]["shared_queue"], true);
        assert_eq!(ready["nats"]["status"], "not_configured");
    }
    // 300 flights, round-robin over the replicas; each takes about 0.1 s of wall time
    let mut ids = Vec::new();
    for i in 0..300 {
        ids.push(submit(&client, &replicas[i % 3], &paced(14.0)).await);
    }
    let mut conn = db.connect().await;
    // kill r1 while it flies
    let t0 = Instant::now();
    loop {
        let held = scalar(
            &mut conn,
            "SELECT COUNT(*) FROM flights WHERE replica = 'r1' AND status = 'running'",
        )
        .await;
        let done = scalar(
            &mut conn,
            "SELECT COUNT(*) FROM flights WHERE status = 'completed'",
        )
        .await;
        if held > 0 && done >= 60 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "r1 never flew");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    replicas[1].child.kill().expect("SIGKILL");
    let killed_at = Instant::now();
    let _ = replicas[1].child.wait();
    // a statement the dead replica sent just before may still be committing
    tokio::time::sleep(Duration::from_millis(300)).await;
    let orphans: Vec<String> =
        sqlx::query_scalar("SELECT id FROM flights WHERE replica = 'r1' AND status = 'running'")
            .fetch_all(&mut conn)
            .await
            .expect("orphans");
    assert!(!orphans.is_empty(), "r1 held flights when it was killed");
    // the orphans go back to the queue once their lease runs out, and are flown by the others
    let taken_over = loop {
        let still: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM flights WHERE id = ANY($1) AND replica = 'r1'",
        )
        .bind(&orphans)
        .fetch_one(&mut conn)
        .await
        .expect("count");
        if still == 0 {
            break killed_at.elapsed();
        }
        assert!(
            killed_at.elapsed() < Duration::from_millis(u64::from(lease_ms) * 3 + 5000),
            "the killed replica's flights were not taken back"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let t_all = Instant::now();
    loop {
        let done = scalar(
            &mut conn,
            "SELECT COUNT(*) FROM flights WHERE status IN ('completed', 'failed', 'cancelled')",
        )
        .await;
        if done == 300 {
            break;
        }
        assert!(
            t_all.elapsed() < Duration::from_secs(120),
            "only {done} of 300 flights finished"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    eprintln!(
        "a killed replica's {} flights were taken back {:.2} s after the kill (lease {} ms)",
        orphans.len(),
        taken_over.as_secs_f64(),
        lease_ms
    );
    // every flight once: 300 rows, all completed, each with one result
    assert_eq!(scalar(&mut conn, "SELECT COUNT(*) FROM flights").await, 300);
    assert_eq!(
        scalar(
            &mut conn,
            "SELECT COUNT(*) FROM flights WHERE status = 'completed'"
        )
        .await,
        300
    );
    assert_eq!(
        scalar(&mut conn, "SELECT COUNT(*) FROM flight_telemetry").await,
        300
    );
    assert_eq!(
        scalar(
            &mut conn,
            "SELECT COUNT(*) FROM flights WHERE lease_until IS NOT NULL OR report IS NULL"
        )
        .await,
        0
    );
    // only the orphans were flown twice, and they were finished by a live replica
    let retried: Vec<String> =
        sqlx::query_scalar("SELECT id FROM flights WHERE attempts > 1 ORDER BY id")
            .fetch_all(&mut conn)
            .await
            .expect("retried");
    let mut orphans_sorted = orphans.clone();
    orphans_sorted.sort();
    assert_eq!(
        retried, orphans_sorted,
        "only the killed replica's flights ran twice"
    );
    for id in &orphans {
        let f = flight(&client, &replicas[0], id).await;
        assert_eq!(f["status"], "completed", "{f}");
        assert!(
            matches!(f["replica"].as_str(), Some("r0" | "r2")),
            "finished by a live replica: {f}"
        );
        assert_eq!(f["attempts"], 2, "{f}");
    }
    // each flight's report is the one its document gives (the flights are identical)
    let reports: Vec<String> = sqlx::query_scalar("SELECT DISTINCT report FROM flights")
        .fetch_all(&mut conn)
        .await
        .expect("reports");
    let distances: std::collections::BTreeSet<String> = reports
        .iter()
        .map(|r| {
            let v: Value = serde_json::from_str(r).expect("report json");
            v["distance_flown_m"].to_string()
        })
        .collect();
    assert_eq!(distances.len(), 1, "one flight, one result: {distances:?}");
    let per_replica: Vec<(String, i64)> =
        sqlx::query_as("SELECT replica, COUNT(*) FROM flights GROUP BY replica ORDER BY replica")
            .fetch_all(&mut conn)
            .await
            .expect("per replica");
    eprintln!("flights per replica: {per_replica:?}");
    assert!(
        per_replica.iter().all(|(_, n)| *n > 0),
        "every replica flew: {per_replica:?}"
    );

    // a restarted replica rejoins and claims its share
    replicas[1] = spawn_replica(&settings, "r1");
    wait_ready(&client, &replicas[1]).await;
    let mut more = Vec::new();
    for i in 0..30 {
        more.push(submit(&client, &replicas[i % 3], &paced(4.0)).await);
    }
    for id in &more {
        wait_finished(&client, &replicas[0], id, Duration::from_secs(60)).await;
    }
    let rejoined: i64 = sqlx::query_scalar(
        "SELECT COUNT(*) FROM flights WHERE id = ANY($1) AND replica = 'r1' AND status = 'completed'",
    )
    .bind(&more)
    .fetch_one(&mut conn)
    .await
    .expect("count");
    assert!(
        rejoined > 0,
        "the restarted replica flew none of 30 flights"
    );
    let metrics = client
        .get(format!("{}/metrics", replicas[0].base))
        .send()
        .await
        .expect("metrics")
        .text()
        .await
        .expect("text");
    assert!(
        metrics.contains("quadflight_replica_info{replica=\"r0\"} 1"),
        "{metrics}"
    );
    assert!(
        metrics.contains("quadflight_queue_claims_total"),
        "{metrics}"
    );
}

/// A WebSocket client of `/live`.
async fn live(r: &Replica, id: &str) -> Ws {
    let url = format!("ws://127.0.0.1:{}/v1/flights/{id}/live", r.port);
    tokio_tungstenite::connect_async(url)
        .await
        .expect("live connect")
        .0
}

/// What a `/live` client received until the stream ended.
#[derive(Default, Debug)]
struct Heard {
    frames: Vec<f64>,
    lagged: u64,
    errors: Vec<Value>,
    last: Option<Value>,
}

async fn listen_live(mut ws: Ws, limit: Duration) -> Heard {
    let mut h = Heard::default();
    let t0 = Instant::now();
    loop {
        let left = limit.saturating_sub(t0.elapsed());
        assert!(!left.is_zero(), "the live stream hung: {h:?}");
        let msg = match tokio::time::timeout(left, ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => t,
            Ok(Some(Ok(Message::Close(_)))) | Ok(None) => return h,
            Ok(Some(Ok(_))) => continue,
            Ok(Some(Err(_))) => return h,
            Err(_) => panic!("the live stream hung: {h:?}"),
        };
        let v: Value = serde_json::from_str(&msg).expect("json");
        match v["type"].as_str() {
            Some("frame") => h.frames.push(v["t"].as_f64().expect("t")),
            Some("lagged") => h.lagged += v["skipped"].as_u64().unwrap_or(0),
            Some("error") => h.errors.push(v.clone()),
            _ => {}
        }
        h.last = Some(v);
    }
}

fn foxglove_request(url: &str) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    let mut req = url.into_client_request().expect("request");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    req
}

/// Follow flight `id` over Foxglove on `r`: subscribe to its telemetry channel when it
/// is advertised, and return the frame times received until it is unadvertised.
async fn foxglove_frames(mut ws: Ws, id: String, limit: Duration) -> Vec<f64> {
    let topic = format!("/flights/{id}/telemetry");
    let mut channel: Option<u64> = None;
    let mut times = Vec::new();
    let t0 = Instant::now();
    loop {
        let left = limit.saturating_sub(t0.elapsed());
        let msg = match tokio::time::timeout(left, ws.next()).await {
            Ok(Some(Ok(m))) => m,
            other => panic!(
                "foxglove stream ended or hung: {other:?}; {} frames",
                times.len()
            ),
        };
        match msg {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).expect("json");
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().expect("channels") {
                        if c["topic"] == topic.as_str() {
                            channel = c["id"].as_u64();
                            let sub = json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel}]});
                            ws.send(Message::Text(sub.to_string().into()))
                                .await
                                .expect("subscribe");
                        }
                    }
                } else if v["op"] == "unadvertise"
                    && channel.is_some_and(|c| {
                        v["channelIds"]
                            .as_array()
                            .is_some_and(|ids| ids.iter().any(|x| x.as_u64() == Some(c)))
                    })
                {
                    return times;
                }
            }
            Message::Binary(b) => {
                assert_eq!(b[0], 0x01, "message data");
                let payload: Value = serde_json::from_slice(&b[13..]).expect("payload");
                times.push(payload["t"].as_f64().expect("t"));
            }
            _ => {}
        }
    }
}

/// The frame times a finished flight stored.
async fn stored_times(client: &reqwest::Client, r: &Replica, id: &str) -> Vec<f64> {
    let v: Value = client
        .get(format!("{}/v1/flights/{id}/telemetry", r.base))
        .send()
        .await
        .expect("telemetry")
        .json()
        .await
        .expect("json");
    let frames = v["frames"]
        .as_array()
        .or_else(|| v.as_array())
        .expect("frames");
    frames.iter().map(|f| f["t"].as_f64().expect("t")).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flight_flown_on_one_replica_streams_live_from_the_others() {
    let test = "a_flight_flown_on_one_replica_streams_live_from_the_others";
    if !nats_or_skip(test).await {
        return;
    }
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let prefix = format!("qftest_{}", uuid::Uuid::new_v4().simple());
    let flies = Settings {
        db: &db,
        nats: Some(nats_url()),
        prefix: &prefix,
        workers: 1,
        lease_ms: 5000,
    };
    let client = reqwest::Client::new();
    let a = spawn_replica(&flies, "ra");
    wait_ready(&client, &a).await;
    // B and C fly nothing: every flight is A's
    let serves = Settings {
        workers: 0,
        ..flies
    };
    let b = spawn_replica(&serves, "rb");
    let c = spawn_replica(&serves, "rc");
    for r in [&b, &c] {
        let ready = wait_ready(&client, r).await;
        assert_eq!(ready["nats"]["status"], "connected", "{ready}");
    }
    // C's Foxglove client is connected before the flight starts
    let (fox, _) = tokio_tungstenite::connect_async(foxglove_request(&format!(
        "ws://127.0.0.1:{}/foxglove",
        c.port
    )))
    .await
    .expect("foxglove connect");
    let doc = json!({
        "waypoints": [[0,0,1],[0.5,0,1]],
        "sim": {"realtime_factor": 1.0, "settle_time_s": 1.5}
    });
    let id = submit(&client, &b, &doc).await;
    let foxglove = tokio::spawn(foxglove_frames(fox, id.clone(), Duration::from_secs(30)));
    // B's client joins once A flies it, and gets the backlog, then the rest
    let f = wait_running(&client, &b, &id).await;
    assert_eq!(f["replica"], "ra", "{f}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let heard = listen_live(live(&b, &id).await, Duration::from_secs(30)).await;
    let done = heard.last.clone().expect("messages");
    assert_eq!(done["type"], "done", "done last: {heard:?}");
    assert_eq!(done["flight"]["status"], "completed");
    let stored = stored_times(&client, &a, &id).await;
    assert!(stored.len() > 100, "{} frames", stored.len());
    assert_eq!(heard.lagged, 0);
    assert_eq!(heard.frames, stored, "every frame, in order, on B");
    let fox = foxglove.await.expect("foxglove task");
    assert!(fox.len() > 50, "foxglove on C got {} frames", fox.len());
    // from its subscription on, C's client got every frame, in order, to the last
    let first = stored
        .iter()
        .position(|t| *t == fox[0])
        .expect("C's first frame is a stored frame");
    assert_eq!(fox, stored[first..].to_vec(), "every frame, in order, on C");
    // a replica asked about a flight it cannot stream has nothing to hide behind: the
    // stored flight replays on C too
    let replay = listen_live(live(&c, &id).await, Duration::from_secs(10)).await;
    assert_eq!(replay.frames, stored);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_nats_a_flight_flown_elsewhere_is_a_clear_error() {
    let test = "without_nats_a_flight_flown_elsewhere_is_a_clear_error";
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let flies = Settings {
        db: &db,
        nats: None,
        prefix: "unused",
        workers: 1,
        lease_ms: 5000,
    };
    let client = reqwest::Client::new();
    let a = spawn_replica(&flies, "ra");
    wait_ready(&client, &a).await;
    let b = spawn_replica(
        &Settings {
            workers: 0,
            ..flies
        },
        "rb",
    );
    wait_ready(&client, &b).await;
    let id = submit(&client, &b, &paced(1.0)).await;
    wait_running(&client, &b, &id).await;
    let url = format!("ws://127.0.0.1:{}/v1/flights/{id}/live", b.port);
    match tokio_tungstenite::connect_async(url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status().as_u16(), 503);
            let body: Value =
                serde_json::from_slice(resp.body().as_deref().unwrap_or_default()).expect("json");
            assert_eq!(body["error"]["code"], "live_unavailable", "{body}");
            let msg = body["error"]["message"].as_str().unwrap_or("");
            assert!(msg.contains("ra") && msg.contains("NATS"), "{msg}");
        }
        other => panic!("expected 503 before the upgrade, got {other:?}"),
    }
    // the flight's own replica streams it
    let heard = listen_live(live(&a, &id).await, Duration::from_secs(30)).await;
    assert_eq!(heard.last.expect("done")["type"], "done");
    // a flight flown by A is cancelled through B: A reads the request when it renews
    let long = json!({
        "waypoints": [[0,0,1],[0.5,0,1]],
        "sim": {"realtime_factor": 1.0, "settle_time_s": 20.0}
    });
    let id = submit(&client, &b, &long).await;
    wait_running(&client, &b, &id).await;
    let resp = client
        .post(format!("{}/v1/flights/{id}/cancel", b.base))
        .send()
        .await
        .expect("cancel");
    assert!(resp.status().is_success(), "{}", resp.status());
    let asked = Instant::now();
    let f = wait_finished(&client, &b, &id, Duration::from_secs(10)).await;
    assert_eq!(f["status"], "cancelled", "{f}");
    assert_eq!(f["replica"], "ra", "{f}");
    // within a renewal (a third of the 5-s lease) and the flight's next step
    assert!(
        asked.elapsed() < Duration::from_secs(4),
        "{:?}",
        asked.elapsed()
    );
}

/// A TCP proxy to NATS that can cut every connection and refuse new ones, then let
/// them in again.
struct Proxy {
    port: u16,
    open: Arc<AtomicBool>,
    cut: Arc<tokio::sync::Notify>,
}

impl Proxy {
    async fn start(upstream: String) -> Proxy {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let open = Arc::new(AtomicBool::new(true));
        let cut = Arc::new(tokio::sync::Notify::new());
        let (o, c) = (open.clone(), cut.clone());
        tokio::spawn(async move {
            loop {
                let Ok((mut inbound, _)) = listener.accept().await else {
                    return;
                };
                if !o.load(Ordering::SeqCst) {
                    drop(inbound);
                    continue;
                }
                let (up, cut) = (upstream.clone(), c.clone());
                tokio::spawn(async move {
                    let Ok(mut outbound) = tokio::net::TcpStream::connect(&up).await else {
                        return;
                    };
                    tokio::select! {
                        _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound) => {}
                        _ = cut.notified() => {}
                    }
                });
            }
        });
        Proxy { port, open, cut }
    }

    fn cut(&self) {
        self.open.store(false, Ordering::SeqCst);
        self.cut.notify_waiters();
    }

    fn restore(&self) {
        self.open.store(true, Ordering::SeqCst);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_nats_outage_mid_flight_loses_no_flight_and_hangs_no_client() {
    let test = "a_nats_outage_mid_flight_loses_no_flight_and_hangs_no_client";
    if !nats_or_skip(test).await {
        return;
    }
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let proxy = Proxy::start(nats_url().trim_start_matches("nats://").to_string()).await;
    let prefix = format!("qftest_{}", uuid::Uuid::new_v4().simple());
    let flies = Settings {
        db: &db,
        nats: Some(format!("nats://127.0.0.1:{}", proxy.port)),
        prefix: &prefix,
        workers: 1,
        lease_ms: 5000,
    };
    let client = reqwest::Client::new();
    let a = spawn_replica(&flies, "ra");
    wait_ready(&client, &a).await;
    let b = spawn_replica(
        &Settings {
            workers: 0,
            ..flies
        },
        "rb",
    );
    wait_ready(&client, &b).await;
    // a flight of about 8 s, watched from B
    let long = json!({
        "waypoints": [[0,0,1],[0.5,0,1]],
        "sim": {"realtime_factor": 1.0, "settle_time_s": 6.5}
    });
    let id = submit(&client, &b, &long).await;
    wait_running(&client, &b, &id).await;
    let watcher = tokio::spawn(listen_live(live(&b, &id).await, Duration::from_secs(40)));
    tokio::time::sleep(Duration::from_millis(1000)).await;
    proxy.cut();
    tokio::time::sleep(Duration::from_secs(6)).await;
    proxy.restore();
    let heard = watcher.await.expect("watcher");
    // the client was told: frames were skipped, or the stream was lost; never a hang
    assert!(
        heard.lagged > 0 || !heard.errors.is_empty(),
        "the client was not told of the outage: {heard:?}"
    );
    if let Some(e) = heard.errors.first() {
        assert_eq!(e["code"], "live_unavailable", "{e}");
    }
    // the flight completed and is stored
    let f = wait_finished(&client, &b, &id, Duration::from_secs(30)).await;
    assert_eq!(f["status"], "completed", "{f}");
    // both replicas recover without a restart: the next flight streams whole
    let t0 = Instant::now();
    loop {
        let ready = get_json(&client, &format!("{}/readyz", b.base)).await;
        let ra = get_json(&client, &format!("{}/readyz", a.base)).await;
        if ready["nats"]["status"] == "connected" && ra["nats"]["status"] == "connected" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "NATS never reconnected: {ready}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let next = submit(&client, &b, &paced(2.0)).await;
    wait_running(&client, &b, &next).await;
    let heard = listen_live(live(&b, &next).await, Duration::from_secs(30)).await;
    assert_eq!(
        heard.last.as_ref().expect("done")["type"],
        "done",
        "{heard:?}"
    );
    assert_eq!(heard.frames, stored_times(&client, &a, &next).await);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_whose_replica_is_killed_is_finished_by_another_once() {
    let test = "a_study_whose_replica_is_killed_is_finished_by_another_once";
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let settings = Settings {
        db: &db,
        nats: None,
        prefix: "unused",
        workers: 1,
        lease_ms: 1500,
    };
    let client = reqwest::Client::new();
    let a = spawn_replica(&settings, "ra");
    wait_ready(&client, &a).await;
    let b = spawn_replica(&settings, "rb");
    wait_ready(&client, &b).await;
    let doc = json!({
        "base": {
            "waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1]],
            "sim": {"settle_time_s": 0.2, "noise": {"position_std_m": 0.02}}
        },
        "parameters": [
            {"path": "planner.k_t", "values": [0.5, 1.0]},
            {"path": "sim.noise.seed", "seeds": 150}
        ],
        "objectives": ["flight_time_s", "position_rms_error_m"]
    });
    let id = submit_study(&client, &a, &doc).await;
    let mut conn = db.connect().await;
    let holder = study_holder(&mut conn, &id).await;
    assert_eq!(
        holder.as_deref(),
        Some("ra"),
        "the accepting replica holds it"
    );
    let t0 = Instant::now();
    loop {
        let st = study(&client, &b, &id).await;
        let done = st["runs_done"].as_u64().unwrap_or(0);
        if done >= 20 {
            assert!(done < 300, "the study ran too fast to interrupt: {st}");
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{st}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let mut a = a;
    a.child.kill().expect("SIGKILL");
    let _ = a.child.wait();
    let t0 = Instant::now();
    let done = loop {
        let st = study(&client, &b, &id).await;
        if st["status"] == "completed" {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "not finished by B: {st}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(done["runs_done"], 300, "{done}");
    let outcomes: u64 = done["aggregate"]["outcomes"]
        .as_object()
        .expect("outcomes")
        .values()
        .map(|v| v.as_u64().expect("count"))
        .sum();
    assert_eq!(outcomes, 300, "the aggregate counts each run once: {done}");
    let rows: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM study_runs WHERE study_id = $1")
        .bind(&id)
        .fetch_one(&mut conn)
        .await
        .expect("rows");
    assert_eq!(rows, 300, "each run stored once");
    let holder = study_holder(&mut conn, &id).await;
    assert_eq!(
        holder.as_deref(),
        Some("rb"),
        "taken up by the live replica"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flight_waits_for_no_study_on_another_replica() {
    let test = "a_flight_waits_for_no_study_on_another_replica";
    let Some(db) = TestDb::new(test).await else {
        return;
    };
    let flies = Settings {
        db: &db,
        nats: None,
        prefix: "unused",
        workers: 1,
        lease_ms: 1000,
    };
    let client = reqwest::Client::new();
    let a = spawn_replica(&flies, "ra");
    wait_ready(&client, &a).await;
    // B flies nothing, so the study it accepts is taken up by A, and so is the flight
    let b = spawn_replica(
        &Settings {
            workers: 0,
            ..flies
        },
        "rb",
    );
    wait_ready(&client, &b).await;
    let doc = json!({
        "base": {"waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1]], "sim": {"settle_time_s": 0.2}},
        "parameters": [{"path": "planner.k_t", "range": [0.5, 1.0], "steps": 3000}],
        "objectives": ["flight_time_s"]
    });
    let id = submit_study(&client, &b, &doc).await;
    let t0 = Instant::now();
    while study(&client, &b, &id).await["runs_done"]
        .as_u64()
        .unwrap_or(0)
        < 5
    {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "A never took the study up"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut conn = db.connect().await;
    let holder = study_holder(&mut conn, &id).await;
    assert_eq!(holder.as_deref(), Some("ra"));
    // a flight submitted now runs on A after at most the run in hand
    let submitted = Instant::now();
    let flight_id = submit(&client, &b, &paced(1.0)).await;
    loop {
        let f = flight(&client, &b, &flight_id).await;
        if f["status"] == "running" || f["status"] == "completed" {
            break;
        }
        assert!(
            submitted.elapsed() < Duration::from_secs(3),
            "the flight waited for the study: {f}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let waited = submitted.elapsed();
    let st = study(&client, &b, &id).await;
    assert_eq!(st["status"], "running", "the study was still running: {st}");
    eprintln!(
        "a flight submitted during a study on another replica ran after {:.0} ms",
        waited.as_secs_f64() * 1e3
    );
}
