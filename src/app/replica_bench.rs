//! `quadflight bench-replicas`: flights per second of one and of two replicas on one
//! PostgreSQL database, measured in the same minute on this machine, beside the floor
//! of a single replica on SQLite (its queue in memory: no coordination at all); the
//! claim latency and queue wait the replicas report; and how long a killed replica's
//! flights take to be picked up.
//!
//! The replicas are processes of this binary (`serve`), on loopback ports, in a
//! database made for the run on the server given and dropped after it.

use anyhow::Context as _;
use serde::Serialize;
use serde_json::{Value, json};
use sqlx::{Connection, Executor, PgConnection};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One configuration's figure.
#[derive(Debug, Serialize)]
pub struct Throughput {
    /// What ran.
    pub setup: String,
    /// Replicas.
    pub replicas: usize,
    /// Workers per replica.
    pub workers: usize,
    /// Flights flown.
    pub flights: usize,
    /// Seconds from the first submission to the last flight stored.
    pub seconds: f64,
    /// Flights per second.
    pub flights_per_s: f64,
    /// Mean time of a claim statement that found a flight (ms), over the replicas.
    pub claim_ms: Option<f64>,
    /// Mean time a flight waited in the queue before its claim (ms).
    pub queue_wait_ms: Option<f64>,
}

/// What `bench-replicas` measured.
#[derive(Debug, Serialize)]
pub struct ReplicaFigures {
    /// Each configuration, in the order run.
    pub runs: Vec<Throughput>,
    /// Two replicas (each with every core as workers) over one.
    pub two_over_one: f64,
    /// The lease the takeover ran with (ms).
    pub lease_ms: u64,
    /// Flights the killed replica held.
    pub orphans: usize,
    /// Seconds from the SIGKILL until another replica held every one of them.
    pub takeover_s: f64,
}

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

fn spawn(db_url: &str, id: &str, workers: usize, lease_ms: u64) -> anyhow::Result<(Proc, String)> {
    let port = free_port()?;
    let exe = std::env::current_exe().context("finding this binary")?;
    let child = Command::new(exe)
        .arg("serve")
        .env("QUADFLIGHT_ADDR", format!("127.0.0.1:{port}"))
        .env("QUADFLIGHT_DATABASE_URL", db_url)
        .env("QUADFLIGHT_WORKERS", workers.to_string())
        .env("QUADFLIGHT_REPLICA_ID", id)
        .env("QUADFLIGHT_LEASE_MS", lease_ms.to_string())
        .env("QUADFLIGHT_QUEUE_CAPACITY", "100000")
        .env_remove("QUADFLIGHT_NATS_URL")
        .env("RUST_LOG", "error")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("starting a replica")?;
    Ok((Proc(child), format!("http://127.0.0.1:{port}")))
}

async fn wait_ready(client: &reqwest::Client, base: &str) -> anyhow::Result<()> {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        if let Ok(r) = client.get(format!("{base}/readyz")).send().await
            && r.status().is_success()
        {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    anyhow::bail!("the replica at {base} did not become ready")
}

/// The flight every figure flies: the square of the examples, about 12 s simulated.
fn flight() -> Value {
    json!({"waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]]})
}

async fn submit_all(
    client: &reqwest::Client,
    bases: &[String],
    n: usize,
    doc: &Value,
) -> anyhow::Result<Vec<String>> {
    let mut ids = Vec::with_capacity(n);
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..n {
        let (client, url, doc) = (
            client.clone(),
            format!("{}/v1/flights", bases[i % bases.len()]),
            doc.clone(),
        );
        tasks.spawn(async move {
            let v: Value = client.post(url).json(&doc).send().await?.json().await?;
            Ok::<_, reqwest::Error>(v["id"].as_str().unwrap_or_default().to_string())
        });
        // a few submissions in flight at once, as several clients would
        if tasks.len() >= 8
            && let Some(r) = tasks.join_next().await
        {
            ids.push(r??);
        }
    }
    while let Some(r) = tasks.join_next().await {
        ids.push(r??);
    }
    Ok(ids)
}

async fn wait_all(client: &reqwest::Client, base: &str, ids: &[String]) -> anyhow::Result<()> {
    let t0 = Instant::now();
    for id in ids {
        loop {
            let v: Value = client
                .get(format!("{base}/v1/flights/{id}"))
                .send()
                .await?
                .json()
                .await?;
            if matches!(
                v["status"].as_str(),
                Some("completed" | "failed" | "cancelled")
            ) {
                break;
            }
            anyhow::ensure!(
                t0.elapsed() < Duration::from_secs(600),
                "flights did not finish"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    Ok(())
}

fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find(|l| l.starts_with(name) && l[name.len()..].starts_with(' '))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

async fn queue_latency(
    client: &reqwest::Client,
    bases: &[String],
) -> anyhow::Result<(Option<f64>, Option<f64>)> {
    let (mut claims, mut claim_s, mut wait_s) = (0.0, 0.0, 0.0);
    for b in bases {
        let m = client
            .get(format!("{b}/metrics"))
            .send()
            .await?
            .text()
            .await?;
        claims += metric(&m, "quadflight_queue_claims_total").unwrap_or(0.0);
        claim_s += metric(&m, "quadflight_queue_claim_seconds_total").unwrap_or(0.0);
        wait_s += metric(&m, "quadflight_queue_wait_seconds_total").unwrap_or(0.0);
    }
    Ok(if claims > 0.0 {
        (Some(claim_s / claims * 1e3), Some(wait_s / claims * 1e3))
    } else {
        (None, None)
    })
}

/// A database of its own on the server of `admin`, dropped at the end.
struct Db {
    admin: String,
    name: String,
}

impl Db {
    async fn new(admin: &str) -> anyhow::Result<Db> {
        let name = format!("qf_bench_{}", uuid::Uuid::new_v4().simple());
        let mut c = PgConnection::connect(admin)
            .await
            .with_context(|| format!("connecting to {}", crate::config::redacted_url(admin)))?;
        c.execute(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
            .await?;
        Ok(Db {
            admin: admin.to_string(),
            name,
        })
    }

    fn url(&self) -> String {
        match self.admin.rsplit_once('/') {
            Some((server, _)) => format!("{server}/{}", self.name),
            None => format!("{}/{}", self.admin, self.name),
        }
    }

    async fn drop_it(self) {
        if let Ok(mut c) = PgConnection::connect(&self.admin).await {
            let _ = c
                .execute(sqlx::AssertSqlSafe(format!(
                    "DROP DATABASE IF EXISTS {} WITH (FORCE)",
                    self.name
                )))
                .await;
        }
    }
}

async fn throughput(
    client: &reqwest::Client,
    setup: &str,
    db_url: &str,
    replicas: usize,
    workers: usize,
    flights: usize,
) -> anyhow::Result<Throughput> {
    let mut procs = Vec::new();
    let mut bases = Vec::new();
    for i in 0..replicas {
        let (p, base) = spawn(db_url, &format!("bench-{i}"), workers, 10_000)?;
        wait_ready(client, &base).await?;
        procs.push(p);
        bases.push(base);
    }
    // one flight each first, so every replica has planned and flown once
    let warm = submit_all(client, &bases, replicas, &flight()).await?;
    wait_all(client, &bases[0], &warm).await?;
    let t0 = Instant::now();
    let ids = submit_all(client, &bases, flights, &flight()).await?;
    wait_all(client, &bases[0], &ids).await?;
    let seconds = t0.elapsed().as_secs_f64();
    let (claim_ms, queue_wait_ms) = queue_latency(client, &bases).await?;
    drop(procs);
    Ok(Throughput {
        setup: setup.to_string(),
        replicas,
        workers,
        flights,
        seconds,
        flights_per_s: flights as f64 / seconds.max(1e-9),
        claim_ms,
        queue_wait_ms,
    })
}

async fn takeover(
    client: &reqwest::Client,
    db_url: &str,
    lease_ms: u64,
) -> anyhow::Result<(usize, f64)> {
    let (mut a, base_a) = spawn(db_url, "take-a", 2, lease_ms)?;
    let (_b, base_b) = spawn(db_url, "take-b", 2, lease_ms)?;
    wait_ready(client, &base_a).await?;
    wait_ready(client, &base_b).await?;
    let paced = json!({"waypoints": [[0,0,1],[0.5,0,1]], "sim": {"realtime_factor": 1.0, "settle_time_s": 3.0}});
    let ids = submit_all(client, &[base_a.clone(), base_b.clone()], 8, &paced).await?;
    let mut conn = PgConnection::connect(db_url).await?;
    let t0 = Instant::now();
    let held: Vec<String> = loop {
        let held: Vec<String> = sqlx::query_scalar(
            "SELECT id FROM flights WHERE replica = 'take-a' AND status = 'running'",
        )
        .fetch_all(&mut conn)
        .await?;
        if !held.is_empty() {
            break held;
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(30),
            "replica A never flew"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    a.0.kill()?;
    let killed = Instant::now();
    let _ = a.0.wait();
    loop {
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM flights WHERE id = ANY($1) AND replica = 'take-b'",
        )
        .bind(&held)
        .fetch_one(&mut conn)
        .await?;
        if n as usize == held.len() {
            break;
        }
        anyhow::ensure!(
            killed.elapsed() < Duration::from_secs(120),
            "never taken over"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let took = killed.elapsed().as_secs_f64();
    wait_all(client, &base_b, &ids).await?;
    Ok((held.len(), took))
}

/// Run every figure against the PostgreSQL server of `admin_url` (a database on it
/// that the user may create databases from), with `flights` flights per throughput run.
pub async fn figures(admin_url: &str, flights: usize) -> anyhow::Result<ReplicaFigures> {
    let client = reqwest::Client::new();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut runs = Vec::new();
    // the floor: one replica with its queue in memory
    let dir = tempfile_dir()?;
    let sqlite = format!("sqlite://{}", dir.join("bench.db").display());
    runs.push(
        throughput(
            &client,
            "sqlite, in-memory queue",
            &sqlite,
            1,
            cores,
            flights,
        )
        .await?,
    );
    for (setup, replicas, workers) in [
        ("postgresql, shared queue", 1, cores),
        ("postgresql, shared queue", 2, cores),
        ("postgresql, shared queue", 2, cores.div_ceil(2)),
    ] {
        let db = Db::new(admin_url).await?;
        let r = throughput(&client, setup, &db.url(), replicas, workers, flights).await;
        db.drop_it().await;
        runs.push(r?);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let lease_ms = 2_000;
    let db = Db::new(admin_url).await?;
    let t = takeover(&client, &db.url(), lease_ms).await;
    db.drop_it().await;
    let (orphans, takeover_s) = t?;
    let two_over_one = runs[2].flights_per_s / runs[1].flights_per_s.max(1e-9);
    Ok(ReplicaFigures {
        runs,
        two_over_one,
        lease_ms,
        orphans,
        takeover_s,
    })
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "quadflight-bench-{}",
        uuid::Uuid::new_v4().simple()
    ));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// The figures as a table.
pub fn render(f: &ReplicaFigures) -> String {
    let mut out = String::from(
        "replicas (the square flight, submitted over HTTP round-robin, until every flight is stored)\n",
    );
    for r in &f.runs {
        out.push_str(&format!(
            "  {:<26} {} x {} workers  {:>5} flights  {:>7.1} flights/s  claim {}  queue wait {}\n",
            r.setup,
            r.replicas,
            r.workers,
            r.flights,
            r.flights_per_s,
            r.claim_ms.map_or("-".into(), |v| format!("{v:.2} ms")),
            r.queue_wait_ms.map_or("-".into(), |v| format!("{v:.0} ms")),
        ));
    }
    out.push_str(&format!(
        "  two replicas / one: {:.2}\n  takeover: {} flights of a killed replica held elsewhere {:.2} s after SIGKILL (lease {} ms)\n",
        f.two_over_one, f.orphans, f.takeover_s, f.lease_ms
    ));
    out
}
