//! WebSocket clients that stop reading or vanish: the simulation keeps its pace, readers
//! get every frame (or `lagged` notices), the server drops what it cannot deliver, the
//! live-connection count returns to zero and memory stays bounded.
//!
//! The server runs in this process, so its memory is this process's resident set
//! (`VmRSS` in /proc/self/status). The tests run one at a time so that each measures only
//! itself.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// The tests of this file measure the process's memory: one at a time.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Resident memory of this process (bytes).
fn rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS");
    kb * 1024
}

/// The soft limit on open files of this process.
fn open_files_limit() -> u64 {
    let limits = std::fs::read_to_string("/proc/self/limits").expect("/proc/self/limits");
    limits
        .lines()
        .find(|l| l.starts_with("Max open files"))
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|v| v.parse().ok())
        .unwrap_or(1024)
}

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

/// `quadflight_live_connections` from /metrics.
async fn live_connections(s: &TestServer) -> u64 {
    let text = s.get_text("/metrics").await;
    text.lines()
        .find_map(|l| l.strip_prefix("quadflight_live_connections "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no quadflight_live_connections in {text}"))
}

/// Poll the live-connection count until it is `want`; the last count seen otherwise.
async fn wait_connections(s: &TestServer, want: u64, limit: Duration) -> Result<(), u64> {
    let t0 = Instant::now();
    loop {
        let n = live_connections(s).await;
        if n == want {
            return Ok(());
        }
        if t0.elapsed() > limit {
            return Err(n);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The largest resident set seen while it runs, sampled every 50 ms.
struct PeakRss {
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<u64>,
}

impl PeakRss {
    fn start() -> Self {
        let (stop, mut rx) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(async move {
            let mut peak = rss();
            loop {
                tokio::select! {
                    _ = rx.changed() => return peak.max(rss()),
                    _ = tokio::time::sleep(Duration::from_millis(50)) => peak = peak.max(rss()),
                }
            }
        });
        PeakRss { stop, task }
    }

    async fn finish(self) -> u64 {
        let _ = self.stop.send(true);
        self.task.await.expect("sampler")
    }
}

/// A WebSocket connection over a TCP stream the test controls.
async fn connect(addr: SocketAddr, path: &str, reset_on_drop: bool) -> Ws {
    let tcp = TcpStream::connect(addr).await.expect("tcp connect");
    if reset_on_drop {
        // dropping the socket then sends RST, not FIN: a client that vanishes abruptly
        tcp.set_zero_linger().expect("SO_LINGER 0");
    }
    let url = format!("ws://{addr}{path}");
    // small client buffers, so that this process's memory is mostly the server's
    let config = WebSocketConfig::default().read_buffer_size(16 * 1024);
    let (ws, resp) =
        tokio_tungstenite::client_async_with_config(url, MaybeTlsStream::Plain(tcp), Some(config))
            .await
            .expect("websocket upgrade");
    assert_eq!(resp.status(), 101);
    ws
}

/// What a reading client saw.
#[derive(Debug, Default)]
struct Seen {
    frames: u64,
    skipped: u64,
    lagged: u64,
    out_of_order: u64,
    done: Option<Value>,
}

/// Read a live stream to its `done` message (or `limit`).
async fn read_all(mut ws: Ws, limit: Duration) -> Seen {
    let mut seen = Seen::default();
    let t0 = Instant::now();
    let mut last_t = f64::NEG_INFINITY;
    while let Ok(Some(msg)) =
        tokio::time::timeout(limit.saturating_sub(t0.elapsed()), ws.next()).await
    {
        let text = match msg.expect("a reader's stream stays healthy") {
            Message::Text(t) => t,
            Message::Close(_) => break,
            _ => continue,
        };
        let v: Value = serde_json::from_str(&text).expect("json message");
        match v["type"].as_str() {
            Some("frame") => {
                seen.frames += 1;
                let t = v["t"].as_f64().expect("t");
                if t <= last_t {
                    seen.out_of_order += 1;
                }
                last_t = t;
            }
            Some("lagged") => {
                seen.lagged += 1;
                seen.skipped += v["skipped"].as_u64().expect("skipped");
            }
            Some("done") => {
                seen.done = Some(v["flight"].clone());
                break;
            }
            Some("status") => {}
            other => panic!("unknown message type {other:?}: {v}"),
        }
    }
    let _ = ws.close(None).await;
    seen
}

fn timestamp(v: &Value) -> OffsetDateTime {
    OffsetDateTime::parse(v.as_str().expect("timestamp"), &Rfc3339).expect("RFC 3339")
}

/// Wall-clock seconds from a flight's start to its end, as the service recorded them.
fn wall_s(f: &Value) -> f64 {
    (timestamp(&f["finished_at"]) - timestamp(&f["started_at"])).as_seconds_f64()
}

/// A paced flight of about `sim_s` simulated seconds, telemetry at `rate_hz`.
fn paced(sim_s: f64, rate_hz: f64) -> Value {
    // the 0.5 m hop plans to ln(1.5)/0.6 ≈ 0.68 s; the rest is settle time
    json!({
        "waypoints": [[0, 0, 1], [0.5, 0, 1]],
        "sim": {
            "realtime_factor": 1.0,
            "settle_time_s": (sim_s - 0.68f64).max(0.0),
            "telemetry_rate_hz": rate_hz,
        }
    })
}

/// Fly and watch one flight (allocator arenas, store, one live stream), then return the
/// resident set as the baseline of a measurement.
async fn warm_up(s: &TestServer, doc: Value) -> u64 {
    let warm = s.submit(&doc).await;
    read_all(
        connect(s.server.addr, &format!("/v1/flights/{warm}/live"), false).await,
        Duration::from_secs(20),
    )
    .await;
    s.wait_status(&warm, &["completed"], Duration::from_secs(20))
        .await;
    rss()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_that_never_read_slow_nothing_and_are_dropped() {
    let _serial = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let addr = s.server.addr;

    let baseline = warm_up(&s, paced(0.5, 1000.0)).await;

    // Two equal flights at once (two workers), 6 s at real time with a frame every
    // millisecond: about 6 000 frames, some 5 MB of JSON per client, far more than the
    // socket buffers of a client that never reads can absorb.
    let doc = paced(6.0, 1000.0);
    let control = s.submit(&doc).await;
    let watched = s.submit(&doc).await;
    let peak = PeakRss::start();
    let path = format!("/v1/flights/{watched}/live");
    let mut stuck = Vec::new();
    for _ in 0..20 {
        stuck.push(connect(addr, &path, false).await);
    }
    let readers: Vec<_> = {
        let mut v = Vec::new();
        for _ in 0..3 {
            let ws = connect(addr, &path, false).await;
            v.push(tokio::spawn(read_all(ws, Duration::from_secs(40))));
        }
        v
    };
    let control_reader = tokio::spawn(read_all(
        connect(addr, &format!("/v1/flights/{control}/live"), false).await,
        Duration::from_secs(40),
    ));

    let a = s
        .wait_status(&control, &["completed"], Duration::from_secs(30))
        .await;
    let b = s
        .wait_status(&watched, &["completed"], Duration::from_secs(30))
        .await;
    let finished = Instant::now();
    let sim_a = a["report"]["sim_time_s"].as_f64().expect("sim time");
    let sim_b = b["report"]["sim_time_s"].as_f64().expect("sim time");
    assert_eq!(sim_a, sim_b);
    let (wall_a, wall_b) = (wall_s(&a), wall_s(&b));
    eprintln!("paced flight: {sim_a} s simulated; wall {wall_a:.2} s alone, {wall_b:.2} s watched");
    // paced at real time: never faster, and the stuck clients add nothing
    assert!(wall_b >= 0.95 * sim_b, "{wall_b} s for {sim_b} s simulated");
    assert!(
        (wall_b - wall_a).abs() < 1.0f64.max(0.25 * wall_a),
        "with clients that never read the flight took {wall_b:.2} s, without {wall_a:.2} s"
    );

    // the readers of the watched flight got every frame, or were told what they missed
    let frames = b["report"]["frames"].as_u64().expect("frames");
    for r in readers {
        let seen = r.await.expect("reader");
        eprintln!(
            "reader: {seen:?}",
            seen = (seen.frames, seen.lagged, seen.skipped)
        );
        assert!(seen.done.is_some(), "a reader got done: {seen:?}");
        assert_eq!(seen.out_of_order, 0);
        assert!(seen.frames <= frames);
        assert!(
            seen.frames + seen.skipped >= frames,
            "{} frames + {} skipped of {frames}",
            seen.frames,
            seen.skipped
        );
    }
    let seen = control_reader.await.expect("reader");
    assert!(seen.done.is_some());
    assert!(seen.frames + seen.skipped >= a["report"]["frames"].as_u64().expect("frames"));

    // The stuck clients are still open on our side, but the server gives up on them: a
    // blocked send times out and the connection is dropped, so the count returns to zero.
    let gone = wait_connections(&s, 0, Duration::from_secs(25)).await;
    eprintln!(
        "stuck connections dropped {:.1} s after the flight ended",
        finished.elapsed().as_secs_f64()
    );
    assert_eq!(gone, Ok(()), "live connections left open by the server");
    let peak = peak.finish().await;
    drop(stuck);
    let after = rss();
    eprintln!(
        "RSS: baseline {:.1} MB, peak {:.1} MB, after {:.1} MB",
        mb(baseline),
        mb(peak),
        mb(after)
    );
    assert!(
        peak < baseline + 150_000_000,
        "peak RSS {:.1} MB over a baseline of {:.1} MB",
        mb(peak),
        mb(baseline)
    );
    assert!(
        after < baseline + 80_000_000,
        "RSS {:.1} MB after, baseline {:.1} MB",
        mb(after),
        mb(baseline)
    );
    // and the service is fine
    let (code, _) = s.get("/healthz").await;
    assert_eq!(code, 200);
    s.server.shutdown().await;
}

/// How a vanishing client leaves.
#[derive(Clone, Copy, Debug)]
enum Vanish {
    /// Drops the TCP stream (FIN) without a WebSocket close.
    Drop,
    /// Reads one message first, then drops.
    ReadOneThenDrop,
    /// Resets the connection (RST).
    Reset,
}

/// Connect `clients` WebSocket clients to `flights` (64 at a time, gentle on the listen
/// backlog), all open at once; return the resident set with all of them open, then let
/// them vanish without a close and wait until the server has let go of every one.
async fn churn(s: &TestServer, flights: &[String], clients: usize) -> u64 {
    let addr = s.server.addr;
    let t0 = Instant::now();
    let mut open: Vec<(Ws, Vanish)> = Vec::with_capacity(clients);
    let kinds = [Vanish::Drop, Vanish::ReadOneThenDrop, Vanish::Reset];
    let mut i = 0;
    while i < clients {
        let batch: Vec<_> = (i..clients.min(i + 64))
            .map(|k| {
                let kind = kinds[k % kinds.len()];
                let path = format!("/v1/flights/{}/live", flights[k % flights.len()]);
                let reset = matches!(kind, Vanish::Reset);
                tokio::spawn(async move { (connect(addr, &path, reset).await, kind) })
            })
            .collect();
        for t in batch {
            open.push(t.await.expect("connect task"));
        }
        i += 64;
    }
    let connected_s = t0.elapsed().as_secs_f64();
    assert_eq!(
        live_connections(s).await,
        clients as u64,
        "every client holds a place"
    );
    let with_all_open = rss();
    // vanish: nobody sends a WebSocket close
    for (mut ws, kind) in open {
        if let Vanish::ReadOneThenDrop = kind {
            let first = tokio::time::timeout(Duration::from_secs(5), ws.next()).await;
            assert!(matches!(first, Ok(Some(Ok(_)))), "{first:?}");
        }
        drop(ws);
    }
    let gone = wait_connections(s, 0, Duration::from_secs(20)).await;
    eprintln!(
        "{clients} clients: connected in {connected_s:.1} s, all gone after {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert_eq!(
        gone,
        Ok(()),
        "live connections left after every client vanished"
    );
    with_all_open
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thousands_of_clients_that_vanish_leave_nothing_behind() {
    let _serial = SERIAL.lock().await;
    // each connection is two descriptors in this process (client and server side)
    let budget = open_files_limit().saturating_sub(256) / 2;
    let clients = 2000.min(budget) as usize;
    assert!(
        clients >= 200,
        "too few file descriptors ({budget}) for this test"
    );
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let addr = s.server.addr;

    let baseline = warm_up(&s, paced(0.3, 100.0)).await;

    // two live flights, long enough to outlast the churn; few frames, so that clients
    // that never read do not fill their socket buffers (and get dropped for it) meanwhile
    let flights = [
        s.submit(&paced(40.0, 2.0)).await,
        s.submit(&paced(40.0, 2.0)).await,
    ];
    for id in &flights {
        s.wait_status(id, &["running"], Duration::from_secs(10))
            .await;
    }
    let peak = PeakRss::start();
    let open1 = churn(&s, &flights, clients).await;
    let after1 = rss();
    let open2 = churn(&s, &flights, clients).await;
    let after2 = rss();
    for id in &flights {
        let (_, f) = s.get(&format!("/v1/flights/{id}")).await;
        assert_eq!(f["status"], "running", "the flights outlasted the churn");
    }

    // the service still answers, plans, and streams to a new client
    let (code, _) = s.get("/healthz").await;
    assert_eq!(code, 200);
    let (code, body) = s.post("/v1/plans", &square()).await;
    assert_eq!(code, 201, "{body}");
    let mut ws = connect(addr, &format!("/v1/flights/{}/live", flights[0]), false).await;
    let mut frames = 0;
    while frames < 3 {
        let msg = tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("a new client is served")
            .expect("open")
            .expect("message");
        if let Message::Text(t) = msg
            && t.contains("\"type\":\"frame\"")
        {
            frames += 1;
        }
    }
    ws.close(None).await.expect("close");
    drop(ws);
    assert_eq!(
        wait_connections(&s, 0, Duration::from_secs(10)).await,
        Ok(())
    );

    // a client that sends more than a live stream reads (64 KiB a message) is disconnected
    let mut ws = connect(addr, &format!("/v1/flights/{}/live", flights[1]), false).await;
    ws.send(Message::Text("x".repeat(64 * 1024 + 1).into()))
        .await
        .expect("send");
    let ended = tokio::time::timeout(Duration::from_secs(10), async {
        while let Some(Ok(_)) = ws.next().await {}
    })
    .await;
    assert!(
        ended.is_ok(),
        "the server ends a connection that sends over 64 KiB"
    );
    drop(ws);
    assert_eq!(
        wait_connections(&s, 0, Duration::from_secs(10)).await,
        Ok(())
    );

    let peak = peak.finish().await;
    let per_client = |open: u64| open.saturating_sub(baseline) / clients as u64;
    eprintln!(
        "RSS: baseline {:.1} MB; {clients} open {:.1} MB ({} KB each), after {:.1} MB; \
         again {:.1} MB ({} KB each), after {:.1} MB; peak {:.1} MB",
        mb(baseline),
        mb(open1),
        per_client(open1) / 1000,
        mb(after1),
        mb(open2),
        per_client(open2) / 1000,
        mb(after2),
        mb(peak)
    );
    // An open live connection costs this process (server and client side) tens of KB;
    // it was about 150 KB when the server kept tungstenite's 128 KiB read buffer each.
    assert!(
        per_client(open1) < 64_000 && per_client(open2) < 64_000,
        "{} and {} bytes per open connection",
        per_client(open1),
        per_client(open2)
    );
    // what the clients leave behind does not add up from one round to the next
    assert!(
        after2 < after1 + 30_000_000,
        "RSS grew from {:.1} MB to {:.1} MB in a second round",
        mb(after1),
        mb(after2)
    );
    assert!(
        after2 < baseline + 120_000_000,
        "RSS {:.1} MB after the clients left, baseline {:.1} MB",
        mb(after2),
        mb(baseline)
    );
    assert!(peak < baseline + 250_000_000, "peak RSS {:.1} MB", mb(peak));
    for id in &flights {
        let (code, _) = s
            .post(&format!("/v1/flights/{id}/cancel"), &json!({}))
            .await;
        assert!(code == 200 || code == 202);
    }
    s.server.shutdown().await;
}

/// A client that completes the WebSocket upgrade by hand and then never reads: nothing
/// of it is buffered in this process, so the resident set measures the server.
async fn upgrade_and_stop_reading(addr: SocketAddr, path: &str) -> TcpStream {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut tcp = TcpStream::connect(addr).await.expect("tcp connect");
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    );
    tcp.write_all(req.as_bytes())
        .await
        .expect("upgrade request");
    // read the response head byte by byte, so nothing after it is consumed
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        tokio::time::timeout(Duration::from_secs(10), tcp.read_exact(&mut b))
            .await
            .expect("response in time")
            .expect("response byte");
        head.push(b[0]);
    }
    let head = String::from_utf8_lossy(&head);
    assert!(head.starts_with("HTTP/1.1 101"), "{head}");
    tcp
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn late_joiners_that_never_read_do_not_each_copy_the_flight() {
    let _serial = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let addr = s.server.addr;
    // 1000 frames a second for 6 s; join after 4 s, when the backlog is ~4000 frames
    // (~1.2 MB as frames, several MB as JSON): a per-client copy would cost 100 clients
    // well over 100 MB
    let id = s.submit(&paced(6.0, 1000.0)).await;
    s.wait_status(&id, &["running"], Duration::from_secs(10))
        .await;
    tokio::time::sleep(Duration::from_secs(4)).await;
    let before = rss();
    let peak = PeakRss::start();
    let mut stuck = Vec::new();
    for _ in 0..100 {
        stuck.push(upgrade_and_stop_reading(addr, &format!("/v1/flights/{id}/live")).await);
    }
    let reader = tokio::spawn(read_all(
        connect(addr, &format!("/v1/flights/{id}/live"), false).await,
        Duration::from_secs(30),
    ));
    let seen = reader.await.expect("reader");
    let peak = peak.finish().await;
    let f = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    assert!(seen.done.is_some(), "{seen:?}");
    assert_eq!(
        seen.frames + seen.skipped,
        f["report"]["frames"].as_u64().expect("frames"),
        "a late reader gets the whole backlog, then the rest or word of what it missed"
    );
    let grown = peak.saturating_sub(before);
    assert!(
        grown < 60_000_000,
        "100 stuck late joiners grew the process by {:.1} MB",
        mb(grown)
    );
    drop(stuck);
    s.server.shutdown().await;
}
