//! Faults: a panicking simulation, and the process killed with SIGKILL mid-flight.

mod common;

use common::*;
use quadflight::app::Extras;
use serde_json::{Value, json};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panicking_simulation_fails_that_flight_only() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.workers = Some(1);
    // the hook panics on the simulation thread for the flight ids listed in `marker`
    let marker = Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let seen = marker.clone();
    let hook: quadflight::jobs::FaultHook = Arc::new(move |id: &str| {
        if seen
            .lock()
            .map(|v| v.iter().any(|x| x == id))
            .unwrap_or(false)
        {
            panic!("injected fault for {id}");
        }
    });
    let s = serve_with(
        a,
        Extras {
            fault_hook: Some(hook),
            ..Extras::default()
        },
    )
    .await;
    // a paced flight first keeps the one worker busy, so the doomed one waits in the queue
    let blocker = s.submit(&short(1.0, 0.3)).await;
    let doomed = s.submit(&short(0.0, 0.1)).await;
    marker.lock().expect("lock").push(doomed.clone());
    let f = s
        .wait_status(&doomed, &["failed", "completed"], Duration::from_secs(30))
        .await;
    assert_eq!(f["status"], "failed", "{f}");
    assert!(
        f["error"].as_str().expect("error").contains("panicked"),
        "{f}"
    );
    // the worker and the server live on
    s.wait_status(&blocker, &["completed"], Duration::from_secs(30))
        .await;
    let after = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&after, &["completed"], Duration::from_secs(30))
        .await;
    let (code, _) = s.get("/readyz").await;
    assert_eq!(code, 200);
    let m = s.get_text("/metrics").await;
    assert!(m.contains("quadflight_flights_failed_total 1"), "{m}");
    s.server.shutdown().await;
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn_server(db: &std::path::Path, port: u16) -> Killed {
    Killed(
        Command::new(env!("CARGO_BIN_EXE_quadflight"))
            .args([
                "serve",
                "--addr",
                &format!("127.0.0.1:{port}"),
                "--database-url",
                &format!("sqlite://{}", db.display()),
                "--workers",
                "1",
            ])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("server starts"),
    )
}

async fn wait_healthy(client: &reqwest::Client, base: &str) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(30) {
        if let Ok(r) = client.get(format!("{base}/healthz")).send().await
            && r.status().is_success()
        {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("server at {base} did not become healthy");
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

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_loses_and_duplicates_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("runs.db");
    let client = reqwest::Client::new();
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut server = spawn_server(&db, port);
    wait_healthy(&client, &base).await;
    let mut ids = Vec::new();
    for doc in [
        json!({"waypoints": [[0,0,0],[2,0,0]], "sim": {"realtime_factor": 1.0}}),
        short(0.0, 0.1),
        short(0.0, 0.2),
    ] {
        let r: Value = client
            .post(format!("{base}/v1/flights"))
            .json(&doc)
            .send()
            .await
            .expect("submit")
            .json()
            .await
            .expect("json");
        ids.push(r["id"].as_str().expect("id").to_string());
    }
    // wait until the first (paced) flight is running, then SIGKILL the process
    let t0 = Instant::now();
    loop {
        let f = get_json(&client, &format!("{base}/v1/flights/{}", ids[0])).await;
        if f["status"] == "running" {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "never started: {f}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    server.0.kill().expect("SIGKILL");
    let _ = server.0.wait();
    drop(server);

    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let _server = spawn_server(&db, port);
    wait_healthy(&client, &base).await;
    for id in &ids {
        let t0 = Instant::now();
        loop {
            let f = get_json(&client, &format!("{base}/v1/flights/{id}")).await;
            if f["status"] == "completed" {
                assert_eq!(f["report"]["outcome"], "completed");
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(40),
                "flight {id} not finished after the restart: {f}"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    let page = get_json(&client, &format!("{base}/v1/flights?limit=50")).await;
    let listed: Vec<&str> = page["items"]
        .as_array()
        .expect("items")
        .iter()
        .filter_map(|f| f["id"].as_str())
        .collect();
    assert_eq!(
        listed.len(),
        ids.len(),
        "none lost, none duplicated: {listed:?}"
    );
    for id in &ids {
        assert!(listed.contains(&id.as_str()));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unusable_store_is_503_and_the_service_recovers() {
    let store = quadflight::store::MemoryStore::new();
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve_with(
        args(&dir.path().join("unused.db")),
        Extras {
            store: Some(Arc::new(store.clone())),
            ..Extras::default()
        },
    )
    .await;
    let first = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&first, &["completed"], Duration::from_secs(30))
        .await;

    store.set_unavailable(true);
    let (code, body) = s.post("/v1/flights", &short(0.0, 0.1)).await;
    assert_eq!(code, 503, "{body}");
    assert_eq!(error_shape(&body).0, "store_unavailable");
    let (code, body) = s.get("/readyz").await;
    assert_eq!(code, 503, "{body}");
    assert_eq!(error_shape(&body).0, "store_unavailable");
    let (code, _) = s.get("/healthz").await;
    assert_eq!(code, 200, "alive even when not ready");
    let (code, _) = s.get(&format!("/v1/flights/{first}")).await;
    assert_eq!(code, 503);

    store.set_unavailable(false);
    let (code, _) = s.get("/readyz").await;
    assert_eq!(code, 200);
    let again = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&again, &["completed"], Duration::from_secs(30))
        .await;
    let (_, page) = s.get("/v1/flights").await;
    assert_eq!(
        page["items"].as_array().map(Vec::len),
        Some(2),
        "nothing half-accepted while down"
    );
    s.server.shutdown().await;
}

/// A study's rows read back through the API, every page.
async fn study_rows(client: &reqwest::Client, base: &str, id: &str) -> Vec<Value> {
    let mut rows = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let url = match &cursor {
            Some(c) => format!("{base}/v1/studies/{id}/runs?limit=500&cursor={c}"),
            None => format!("{base}/v1/studies/{id}/runs?limit=500"),
        };
        let page = get_json(client, &url).await;
        rows.extend(page["items"].as_array().expect("items").iter().cloned());
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => return rows,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_killed_with_sigkill_resumes_and_stores_each_run_once() {
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("runs.db");
    let client = reqwest::Client::new();
    let doc = json!({
        "base": {
            "waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1]],
            "sim": {"settle_time_s": 0.2, "noise": {"position_std_m": 0.02}}
        },
        "parameters": [
            {"path": "planner.k_t", "values": [0.5, 1.0]},
            {"path": "sim.noise.seed", "seeds": 200}
        ],
        "objectives": ["flight_time_s", "position_rms_error_m"]
    });
    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let mut server = spawn_server(&db, port);
    wait_healthy(&client, &base).await;
    let r: Value = client
        .post(format!("{base}/v1/studies"))
        .json(&doc)
        .send()
        .await
        .expect("submit")
        .json()
        .await
        .expect("json");
    let id = r["id"].as_str().expect("id").to_string();
    // SIGKILL once some runs are stored and many are not
    let t0 = Instant::now();
    loop {
        let st = get_json(&client, &format!("{base}/v1/studies/{id}")).await;
        let done = st["runs_done"].as_u64().unwrap_or(0);
        if done >= 30 {
            assert!(done < 400, "the study ran too fast to interrupt: {st}");
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{st}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    server.0.kill().expect("SIGKILL");
    let _ = server.0.wait();
    drop(server);

    let port = free_port();
    let base = format!("http://127.0.0.1:{port}");
    let _server = spawn_server(&db, port);
    wait_healthy(&client, &base).await;
    let t0 = Instant::now();
    let done = loop {
        let st = get_json(&client, &format!("{base}/v1/studies/{id}")).await;
        if st["status"] == "completed" {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "not finished after the restart: {st}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(done["runs_done"], 400, "{done}");
    let outcomes: u64 = done["aggregate"]["outcomes"]
        .as_object()
        .expect("outcomes")
        .values()
        .map(|v| v.as_u64().expect("count"))
        .sum();
    assert_eq!(outcomes, 400, "the aggregate counts each run once: {done}");
    let rows = study_rows(&client, &base, &id).await;
    let indices: Vec<u64> = rows
        .iter()
        .map(|r| r["index"].as_u64().expect("index"))
        .collect();
    assert_eq!(
        indices,
        (0..400).collect::<Vec<_>>(),
        "each run once, none lost"
    );

    // the same rows as a study flown without interruption
    let port = free_port();
    let other = dir.path().join("other.db");
    let fresh_base = format!("http://127.0.0.1:{port}");
    let _fresh = spawn_server(&other, port);
    wait_healthy(&client, &fresh_base).await;
    let r: Value = client
        .post(format!("{fresh_base}/v1/studies"))
        .json(&doc)
        .send()
        .await
        .expect("submit")
        .json()
        .await
        .expect("json");
    let fresh_id = r["id"].as_str().expect("id").to_string();
    let t0 = Instant::now();
    loop {
        let st = get_json(&client, &format!("{fresh_base}/v1/studies/{fresh_id}")).await;
        if st["status"] == "completed" {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "{st}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let uninterrupted = study_rows(&client, &fresh_base, &fresh_id).await;
    assert_eq!(rows, uninterrupted, "a restart changes no row");
}
