//! Load generator for a running quadflight service: the figures of `docs/LOAD.md`.
//!
//! Start a release server first, then run one subcommand at a time:
//!
//! ```sh
//! cargo run --release -- serve --addr 127.0.0.1:8080 --database-url sqlite:///tmp/qf-load/runs.db
//! cargo run --release --example loadgen -- flights --base http://127.0.0.1:8080 --count 200 --concurrency 8
//! cargo run --release --example loadgen -- plans --base http://127.0.0.1:8080 --clients 64 --seconds 10
//! cargo run --release --example loadgen -- ws --base http://127.0.0.1:8080 --clients 500
//! cargo run --release --example loadgen -- soak --base http://127.0.0.1:8080 --server-pid $PID --seconds 300
//! ```
//!
//! - `flights` submits `count` copies of the 10-s flight of `quadflight bench` (unpaced,
//!   `realtime_factor` 0) from `concurrency` submitters, retrying a 503 after its
//!   `Retry-After`, waits until every one is finished and reports flights/s from the first
//!   submit to the last completion, plus the mean stored `telemetry_bytes`.
//! - `plans` runs `clients` clients that post a 10-waypoint plan in a loop for `seconds`
//!   and reports requests/s and the p50/p90/p99/max latency of every request. By default
//!   each client sends its next request as soon as it has the answer (a closed loop, as
//!   `oha -c` does); `--rate R` offers R requests/s instead, each client on a fixed
//!   schedule, with latency counted from the scheduled time (so waiting behind a slow
//!   answer counts). `--baseline` first runs the same load against `GET /healthz`.
//! - `ws` submits one paced flight (`realtime_factor` 1.0), connects `clients` WebSocket
//!   clients to its live stream at once and counts, per client, the frame, lagged and done
//!   messages. A client that attaches after the flight started receives the frames so far
//!   (the backlog) before the live ones, so every client is expected to receive every frame:
//!   the figure to compare with the report's `frames` is the per-client minimum.
//! - `soak` runs mixed traffic for `seconds`: plan clients (a few plan shapes, degrees and
//!   continuities, with a pause between requests), flight clients that each submit a flight
//!   and follow it to its end (every `paced_every`-th one paced at `realtime_factor` 5 so
//!   that there is something to watch), WebSocket subscribers on the newest paced flight
//!   (every fourth session vanishes after a few messages without closing), and a
//!   `/healthz` probe every second. It reports throughput and latency percentiles per kind,
//!   the server's resident memory over the run (`VmRSS` and `VmHWM` of `--server-pid` from
//!   /proc; the server is not started by loadgen, so any build or flag set can be soaked),
//!   and then checks in the store that every accepted flight reached a finished status:
//!   `lost` counts the ones that did not (or vanished), `complete` is false if any did.
//!
//! Every run is bounded in count and in time, talks only to `127.0.0.1` (any other base URL
//! is refused, and proxies from the environment are ignored) and prints its result as one
//! JSON line on standard output; progress and errors go to standard error.

use clap::{Parser, Subcommand};
use futures_util::StreamExt;
use reqwest::header::{CONTENT_TYPE, RETRY_AFTER};
use reqwest::{Client, StatusCode, Url};
use serde::Deserialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;
use tokio::sync::Mutex;
use tokio_tungstenite::tungstenite::Message;

type Res<T> = Result<T, String>;

#[derive(Parser)]
#[command(about = "Measure a running quadflight service (loopback only)")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Submit unpaced 10-s flights and time them end to end.
    Flights {
        /// Base URL of the service (must be http://127.0.0.1:PORT).
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        base: String,
        /// Flights to submit.
        #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        count: u32,
        /// Concurrent submitters.
        #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=1024))]
        concurrency: u32,
        /// Most flights accepted and not yet seen finished; 0 = no limit. Below the
        /// service's queue capacity (256 by default) the queue never fills, so no
        /// submitter sleeps out a 503's Retry-After while the workers run dry.
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=100_000))]
        window: u32,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=3600))]
        timeout_s: u64,
    },
    /// Post 10-waypoint plans from concurrent clients for a fixed time.
    Plans {
        /// Base URL of the service (must be http://127.0.0.1:PORT).
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        base: String,
        /// Concurrent clients.
        #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=1024))]
        clients: u32,
        /// Duration of the run.
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=600))]
        seconds: u64,
        /// First run the same clients for the same time against `GET /healthz`, the
        /// cheapest route: the floor this machine, client and HTTP stack set.
        #[arg(long)]
        baseline: bool,
        /// Offered load in requests/s over all clients (0: closed loop, each client sends
        /// its next request as soon as it has the answer). With a rate each client sends
        /// on a fixed schedule, and latency counts from the scheduled time, so a client
        /// that falls behind reports the wait too.
        #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
        rate: u32,
    },
    /// Watch one paced flight from many WebSocket clients.
    Ws {
        /// Base URL of the service (must be http://127.0.0.1:PORT).
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        base: String,
        /// Concurrent WebSocket clients.
        #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(1..=5000))]
        clients: u32,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u64).range(1..=3600))]
        timeout_s: u64,
    },
    /// Mixed plans, flights and live subscribers for a fixed time; memory and lost flights.
    Soak(SoakArgs),
}

#[derive(clap::Args, Clone)]
struct SoakArgs {
    /// Base URL of the service (must be http://127.0.0.1:PORT).
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    base: String,
    /// Process id of the server, for its resident memory (/proc/PID/status); without it
    /// no memory figures are reported.
    #[arg(long)]
    server_pid: Option<u32>,
    /// How long to send traffic (s); afterwards the accepted flights are waited for.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    seconds: u64,
    /// Concurrent plan clients.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(0..=256))]
    plan_clients: u32,
    /// Pause of each plan client between two requests (ms).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    plan_pause_ms: u64,
    /// Concurrent flight clients (each submits a flight and follows it to its end).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(0..=256))]
    flight_clients: u32,
    /// Every n-th flight is paced (realtime_factor 5, 2.4 s of wall time) for the subscribers.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    paced_every: u32,
    /// Concurrent WebSocket subscribers.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(0..=5000))]
    ws_clients: u32,
    /// Most plans to post in the whole run.
    #[arg(long, default_value_t = 2_000_000, value_parser = clap::value_parser!(u64).range(0..=100_000_000))]
    max_plans: u64,
    /// Most flights to submit in the whole run.
    #[arg(long, default_value_t = 200_000, value_parser = clap::value_parser!(u64).range(0..=10_000_000))]
    max_flights: u64,
    /// After the traffic stops, how long to wait for the accepted flights to finish (s).
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(1..=3600))]
    drain_timeout_s: u64,
    /// Interval of the server memory samples (s).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
    sample_s: u64,
}

fn main() {
    let cli = Cli::parse();
    // `flights` drives at most a few hundred requests a second: one thread does it, with
    // no wake-ups across threads, and leaves more of the shared cores to the service
    // (its CPU per flight 0.19 → 0.14 ms). The others need more clients than one thread
    // keeps busy.
    let runtime = match cli.cmd {
        Cmd::Flights { .. } => tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build(),
        _ => tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build(),
    };
    let runtime = match runtime {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("loadgen: cannot start the async runtime: {e}");
            std::process::exit(1);
        }
    };
    runtime.block_on(run(cli));
}

async fn run(cli: Cli) {
    let result = match cli.cmd {
        Cmd::Flights {
            base,
            count,
            concurrency,
            window,
            timeout_s,
        } => match loopback_base(&base) {
            Ok(b) => {
                let shape = Shape {
                    count: count as usize,
                    concurrency: concurrency as usize,
                    window: window as usize,
                };
                flights(b, shape, timeout_s).await
            }
            Err(e) => Err(e),
        },
        Cmd::Plans {
            base,
            clients,
            seconds,
            baseline,
            rate,
        } => match loopback_base(&base) {
            Ok(b) => {
                let load = Load {
                    clients: clients as usize,
                    seconds,
                    rate: f64::from(rate),
                };
                plans(b, load, baseline).await
            }
            Err(e) => Err(e),
        },
        Cmd::Ws {
            base,
            clients,
            timeout_s,
        } => match loopback_base(&base) {
            Ok(b) => ws(b, clients as usize, timeout_s).await,
            Err(e) => Err(e),
        },
        Cmd::Soak(args) => match loopback_base(&args.base) {
            Ok(b) => soak(b, args).await,
            Err(e) => Err(e),
        },
    };
    match result {
        Ok(v) => {
            println!("{v}");
            if v["complete"] != true {
                eprintln!("loadgen: the run was incomplete or saw errors; see the JSON line");
                std::process::exit(1);
            }
        }
        Err(e) => {
            eprintln!("loadgen: {e}");
            std::process::exit(1);
        }
    }
}

/// Parse the base URL and refuse anything but plain HTTP to 127.0.0.1.
fn loopback_base(base: &str) -> Res<Url> {
    let url = Url::parse(base).map_err(|e| format!("--base {base:?}: {e}"))?;
    if url.scheme() != "http" || url.host_str() != Some("127.0.0.1") {
        return Err(format!(
            "--base {base:?}: only http://127.0.0.1:PORT is allowed"
        ));
    }
    Ok(url)
}

fn endpoint(base: &Url, path: &str) -> Res<Url> {
    base.join(path)
        .map_err(|e| format!("cannot join {path:?} to {base}: {e}"))
}

fn client(pool: usize) -> Res<Client> {
    Client::builder()
        .no_proxy()
        .pool_max_idle_per_host(pool)
        .timeout(Duration::from_secs(60))
        .build()
        .map_err(|e| format!("building the HTTP client: {e}"))
}

/// The 10-s flight of `quadflight bench` (10 s trajectory + 2 s settle).
fn ten_second_flight(realtime_factor: f64) -> Value {
    json!({
        "waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]],
        "planner": {"segment_times": [2,2,2,2,2]},
        "sim": {"realtime_factor": realtime_factor}
    })
}

/// Ten waypoints on a rising loop, none of which the planner's clean-up removes.
fn ten_waypoint_plan() -> Value {
    json!({"waypoints": [
        [0,0,0],[1,0,0.5],[1.5,1,1],[1,2,1.5],[0,2.5,1.5],
        [-1,2,1.2],[-1.5,1,1],[-1,0,1.4],[0,-0.5,1.8],[1,0,2]
    ]})
}

/// Nearest-rank percentile of sorted values.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

fn parse_ts(v: Option<&str>) -> Option<OffsetDateTime> {
    OffsetDateTime::parse(v?, &Rfc3339).ok()
}

/// Counters of one submitter.
#[derive(Default)]
struct SubmitStats {
    ids: Vec<String>,
    last_accept: Option<Instant>,
    rejected_503: u64,
    errors: Vec<String>,
}

/// The part of a 202 answer the load generator reads.
#[derive(Deserialize)]
struct Accepted {
    id: String,
}

/// The parts of a flight the `flights` measurement reads; serde skips the rest of the
/// body without building it, so the client spends little of the shared CPU on it.
#[derive(Deserialize)]
struct Seen {
    status: String,
    created_at: Option<String>,
    finished_at: Option<String>,
    telemetry_bytes: Option<i64>,
    report: Option<SeenReport>,
}

#[derive(Deserialize)]
struct SeenReport {
    frames: Option<u64>,
    outcome: Option<String>,
}

/// POST one flight; on 503 wait `Retry-After` seconds and try again until `deadline`.
async fn submit(
    http: &Client,
    url: &Url,
    doc: &[u8],
    deadline: Instant,
    stats: &mut SubmitStats,
) -> Res<String> {
    loop {
        let resp = http
            .post(url.clone())
            .header(CONTENT_TYPE, "application/json")
            .body(doc.to_vec())
            .send()
            .await
            .map_err(|e| format!("POST {url}: {e}"))?;
        let status = resp.status();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            stats.rejected_503 += 1;
            let wait = resp
                .headers()
                .get(RETRY_AFTER)
                .and_then(|v| v.to_str().ok())
                .and_then(|s| s.trim().parse::<u64>().ok())
                .unwrap_or(1);
            let wait = Duration::from_secs(wait.clamp(1, 30));
            if Instant::now() + wait > deadline {
                return Err(format!("POST {url}: still 503 at the deadline"));
            }
            tokio::time::sleep(wait).await;
            continue;
        }
        let body = resp
            .bytes()
            .await
            .map_err(|e| format!("POST {url} ({status}): unreadable body: {e}"))?;
        if status != StatusCode::ACCEPTED {
            let text = String::from_utf8_lossy(&body);
            return Err(format!("POST {url} answered {status}: {text}"));
        }
        return serde_json::from_slice::<Accepted>(&body)
            .map(|a| a.id)
            .map_err(|e| {
                let text = String::from_utf8_lossy(&body);
                format!("POST {url} answered 202 without an id ({e}): {text}")
            });
    }
}

/// `flights`: N unpaced 10-s flights from C submitters, end to end.
/// How the `flights` measurement submits.
struct Shape {
    count: usize,
    concurrency: usize,
    /// Most accepted flights not yet seen finished (0: no limit).
    window: usize,
}

async fn flights(base: Url, shape: Shape, timeout_s: u64) -> Res<Value> {
    let Shape {
        count,
        concurrency,
        window,
    } = shape;
    // one permit per flight that may be outstanding; the completion walker returns them
    let outstanding = Arc::new(tokio::sync::Semaphore::new(if window == 0 {
        tokio::sync::Semaphore::MAX_PERMITS
    } else {
        window
    }));
    let http = client(concurrency + 1)?;
    let url = endpoint(&base, "/v1/flights")?;
    let doc = Arc::new(ten_second_flight(0.0).to_string().into_bytes());
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    let next = Arc::new(AtomicUsize::new(0));
    // accepted ids in the order the service accepted them, for the completion walker
    let accepted = Arc::new(Mutex::new(Vec::<String>::with_capacity(count)));
    let submitting = Arc::new(AtomicUsize::new(concurrency));

    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..concurrency {
        let (http, url, doc, next, accepted, submitting, outstanding) = (
            http.clone(),
            url.clone(),
            doc.clone(),
            next.clone(),
            accepted.clone(),
            submitting.clone(),
            outstanding.clone(),
        );
        tasks.push(tokio::spawn(async move {
            let mut stats = SubmitStats::default();
            while next.fetch_add(1, Ordering::SeqCst) < count && Instant::now() < deadline {
                let Ok(permit) = outstanding.acquire().await else {
                    break;
                };
                match submit(&http, &url, &doc, deadline, &mut stats).await {
                    Ok(id) => {
                        permit.forget(); // returned by the walker when it sees this finish
                        accepted.lock().await.push(id.clone());
                        stats.last_accept = Some(Instant::now());
                        stats.ids.push(id);
                    }
                    Err(e) => stats.errors.push(e),
                }
            }
            submitting.fetch_sub(1, Ordering::SeqCst);
            stats
        }));
    }

    // Walk the accepted flights in order (the queue is FIFO), one GET at a time, so the
    // polling adds little load: at most one request per 10 ms while waiting.
    let mut finished: Vec<Seen> = Vec::with_capacity(count);
    let mut poll_errors: Vec<String> = Vec::new();
    let mut last_completion = t0;
    let mut idx = 0;
    loop {
        if Instant::now() > deadline {
            break;
        }
        let id = accepted.lock().await.get(idx).cloned();
        let Some(id) = id else {
            if submitting.load(Ordering::SeqCst) == 0 && idx == accepted.lock().await.len() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
            continue;
        };
        let furl = endpoint(&base, &format!("/v1/flights/{id}"))?;
        let got = match http.get(furl.clone()).send().await {
            Ok(r) if r.status() == StatusCode::OK => r
                .bytes()
                .await
                .map_err(|e| format!("GET {furl}: unreadable body: {e}"))
                .and_then(|b| {
                    serde_json::from_slice::<Seen>(&b)
                        .map_err(|e| format!("GET {furl}: unexpected body: {e}"))
                }),
            Ok(r) => Err(format!("GET {furl} answered {}", r.status())),
            Err(e) => Err(format!("GET {furl}: {e}")),
        };
        match got {
            Ok(v) if matches!(v.status.as_str(), "queued" | "running") => {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            Ok(v) => {
                last_completion = Instant::now();
                finished.push(v);
                idx += 1;
                outstanding.add_permits(1);
            }
            Err(e) => {
                if poll_errors.len() < 20 {
                    poll_errors.push(e);
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }

    let mut rejected_503 = 0;
    let mut submit_errors = Vec::new();
    let mut submitted = 0;
    let mut last_accept: Option<Instant> = None;
    for t in tasks {
        let s = t
            .await
            .map_err(|e| format!("a submitter task failed: {e}"))?;
        last_accept = last_accept.max(s.last_accept);
        rejected_503 += s.rejected_503;
        submitted += s.ids.len();
        submit_errors.extend(s.errors);
    }
    let last_accepted_s = last_accept.map(|t| (t - t0).as_secs_f64());
    let mut by_status: BTreeMap<String, usize> = BTreeMap::new();
    let mut by_outcome: BTreeMap<String, usize> = BTreeMap::new();
    let mut bytes = Vec::new();
    let mut frames = Vec::new();
    for f in &finished {
        let st = f.status.clone();
        if st == "completed" {
            if let Some(b) = f.telemetry_bytes {
                bytes.push(b as f64);
            }
            if let Some(n) = f.report.as_ref().and_then(|r| r.frames) {
                frames.push(n);
            }
        }
        *by_status.entry(st).or_default() += 1;
        let outcome = f
            .report
            .as_ref()
            .and_then(|r| r.outcome.clone())
            .unwrap_or_else(|| "none".to_string());
        *by_outcome.entry(outcome).or_default() += 1;
    }
    let created = finished
        .iter()
        .filter_map(|f| parse_ts(f.created_at.as_deref()))
        .min();
    let done = finished
        .iter()
        .filter_map(|f| parse_ts(f.finished_at.as_deref()))
        .max();
    let server_span_s = match (created, done) {
        (Some(a), Some(b)) => Some(round3((b - a).as_seconds_f64())),
        _ => None,
    };
    let mut turnaround: Vec<f64> = finished
        .iter()
        .filter_map(|f| {
            let (end, start) = (f.finished_at.as_deref(), f.created_at.as_deref());
            Some((parse_ts(end)? - parse_ts(start)?).as_seconds_f64())
        })
        .collect();
    turnaround.sort_by(f64::total_cmp);
    let wall_s = (last_completion - t0).as_secs_f64();
    let completed = by_status.get("completed").copied().unwrap_or(0);
    let complete = completed == count && submit_errors.is_empty();
    let mean_bytes =
        (!bytes.is_empty()).then(|| (bytes.iter().sum::<f64>() / bytes.len() as f64).round());
    Ok(json!({
        "measurement": "flights",
        "complete": complete,
        "count": count,
        "concurrency": concurrency,
        "window": window,
        "submitted": submitted,
        "finished": finished.len(),
        "by_status": by_status,
        "by_outcome": by_outcome,
        "rejected_503": rejected_503,
        "submit_errors": submit_errors.len(),
        "first_submit_errors": submit_errors.iter().take(5).collect::<Vec<_>>(),
        "poll_errors": poll_errors,
        "wall_s": round3(wall_s),
        "flights_per_s": round3(completed as f64 / wall_s.max(1e-9)),
        "last_accepted_after_s": last_accepted_s.map(round3),
        "server_span_s": server_span_s,
        "turnaround_s": {
            "p50": round3(percentile(&turnaround, 0.5)),
            "max": round3(percentile(&turnaround, 1.0)),
        },
        "frames_per_flight": frames.first(),
        "mean_telemetry_bytes": mean_bytes,
    }))
}

/// `plans`: `clients` clients posting a 10-waypoint plan in a loop for `seconds`.
async fn plans(base: Url, load: Load, baseline: bool) -> Res<Value> {
    let Load {
        clients,
        seconds,
        rate,
    } = load;
    let http = client(clients)?;
    let url = endpoint(&base, "/v1/plans")?;
    let doc = Arc::new(ten_waypoint_plan());
    // one request first: the plan must keep all ten waypoints, and the service must answer
    let probe = http
        .post(url.clone())
        .json(&*doc)
        .send()
        .await
        .map_err(|e| format!("POST {url}: {e}"))?;
    let probe_status = probe.status();
    let probe: Value = probe
        .json()
        .await
        .map_err(|e| format!("POST {url}: unreadable body: {e}"))?;
    if probe_status != StatusCode::CREATED {
        return Err(format!("POST {url} answered {probe_status}: {probe}"));
    }
    let kept = probe["kept_indices"].as_array().map_or(0, Vec::len);

    // the floor: the same clients on the cheapest route, in the same process and minute
    let baseline = if baseline {
        let (http, health) = (http.clone(), endpoint(&base, "/healthz")?);
        let run = run_load(load, move || http.get(health.clone())).await?;
        Some(run.summary(200))
    } else {
        None
    };
    let run = run_load(load, move || http.post(url.clone()).json(&*doc)).await?;
    let ok = run.codes.get(&201).copied().unwrap_or(0);
    let mut out = run.summary(201);
    // a failed baseline makes the whole run incomplete
    let baseline_ok = baseline.as_ref().is_none_or(|b| b["complete"] == true);
    out["complete"] = json!(out["complete"] == true && baseline_ok);
    for (key, value) in [
        ("measurement", json!("plans")),
        ("clients", json!(clients)),
        ("seconds", json!(seconds)),
        ("offered_per_s", json!((rate > 0.0).then_some(rate))),
        ("waypoints_kept", json!(kept)),
        ("elapsed_s", json!(round3(run.elapsed))),
        ("by_status", json!(run.codes)),
        ("transport_errors", json!(run.errors.len())),
        (
            "first_transport_errors",
            json!(run.errors.iter().take(5).collect::<Vec<_>>()),
        ),
        ("created_per_s", json!(round3(ok as f64 / run.elapsed))),
        ("baseline_healthz", json!(baseline)),
    ] {
        out[key] = value;
    }
    Ok(out)
}

/// Every request of a load run (see [`run_load`]).
struct LoadRun {
    /// Latencies (s), sorted.
    lat: Vec<f64>,
    codes: BTreeMap<u16, u64>,
    errors: Vec<String>,
    elapsed: f64,
}

impl LoadRun {
    /// Throughput and percentiles, `complete` if every answer had status `expect`.
    fn summary(&self, expect: u16) -> Value {
        let ms = |p: f64| round3(percentile(&self.lat, p) * 1e3);
        let ok = self.codes.get(&expect).copied().unwrap_or(0);
        json!({
            "complete": self.errors.is_empty() && ok == self.lat.len() as u64,
            "requests": self.lat.len(),
            "requests_per_s": round3(self.lat.len() as f64 / self.elapsed),
            "latency_ms": {"p50": ms(0.5), "p90": ms(0.9), "p99": ms(0.99), "max": ms(1.0)},
        })
    }
}

/// How the `plans` measurement loads the service.
#[derive(Clone, Copy)]
struct Load {
    clients: usize,
    seconds: u64,
    /// Requests/s over all clients; 0 for a closed loop.
    rate: f64,
}

/// `clients` clients sending `request()` in a loop for `seconds`: back to back, or each
/// on a fixed schedule when a rate is given (client `i` of `n` at `start + (k + i/n) * n /
/// rate`), its latency counted from the scheduled time.
async fn run_load<F>(load: Load, request: F) -> Res<LoadRun>
where
    F: Fn() -> reqwest::RequestBuilder + Clone + Send + 'static,
{
    let Load {
        clients,
        seconds,
        rate,
    } = load;
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_secs(seconds);
    let interval = (rate > 0.0).then(|| Duration::from_secs_f64(clients as f64 / rate));
    let mut tasks = Vec::new();
    for i in 0..clients {
        let request = request.clone();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut codes: BTreeMap<u16, u64> = BTreeMap::new();
            let mut errors: Vec<String> = Vec::new();
            let mut next = interval.map(|d| t0 + d.mul_f64(i as f64 / clients as f64));
            while Instant::now() < deadline {
                let t = match (next, interval) {
                    (Some(at), Some(d)) => {
                        tokio::time::sleep_until(at.into()).await;
                        next = Some(at + d);
                        if at >= deadline {
                            break;
                        }
                        at
                    }
                    _ => Instant::now(),
                };
                let r = match request().send().await {
                    Ok(resp) => {
                        let code = resp.status().as_u16();
                        resp.bytes().await.map(|_| code)
                    }
                    Err(e) => Err(e),
                };
                match r {
                    Ok(code) => {
                        lat.push(t.elapsed().as_secs_f64());
                        *codes.entry(code).or_default() += 1;
                    }
                    Err(e) => errors.push(e.to_string()),
                }
            }
            (lat, codes, errors)
        }));
    }
    let mut lat = Vec::new();
    let mut codes: BTreeMap<u16, u64> = BTreeMap::new();
    let mut errors = Vec::new();
    for t in tasks {
        let (l, c, e) = t.await.map_err(|e| format!("a client task failed: {e}"))?;
        lat.extend(l);
        add_counts(&mut codes, c);
        errors.extend(e);
    }
    let elapsed = t0.elapsed().as_secs_f64();
    lat.sort_by(f64::total_cmp);
    Ok(LoadRun {
        lat,
        codes,
        errors,
        elapsed,
    })
}

/// What the live stream says; fields not needed here are skipped.
#[derive(Deserialize)]
struct LiveMsg {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    t: Option<f64>,
    #[serde(default)]
    skipped: Option<u64>,
    #[serde(default)]
    status: Option<String>,
    #[serde(default)]
    flight: Option<Value>,
}

/// What one WebSocket client saw.
#[derive(Default)]
struct Watch {
    connect_s: f64,
    first_status: Option<String>,
    frames: u64,
    first_t: Option<f64>,
    out_of_order: u64,
    lagged_msgs: u64,
    skipped: u64,
    done: bool,
    report_frames: Option<u64>,
    finished_after_s: Option<f64>,
    error: Option<String>,
}

async fn watch(url: String, t0: Instant, deadline: Instant) -> Watch {
    let mut w = Watch::default();
    let budget = deadline.saturating_duration_since(Instant::now());
    let mut socket =
        match tokio::time::timeout(budget, tokio_tungstenite::connect_async(&url)).await {
            Ok(Ok((s, _))) => s,
            Ok(Err(e)) => {
                w.error = Some(format!("connect {url}: {e}"));
                return w;
            }
            Err(_) => {
                w.error = Some(format!("connect {url}: timed out"));
                return w;
            }
        };
    w.connect_s = t0.elapsed().as_secs_f64();
    let mut last_t = f64::NEG_INFINITY;
    loop {
        let budget = deadline.saturating_duration_since(Instant::now());
        let msg = match tokio::time::timeout(budget, socket.next()).await {
            Err(_) => {
                w.error = Some("no done message before the deadline".into());
                break;
            }
            Ok(None) => break,
            Ok(Some(Err(e))) => {
                w.error = Some(format!("reading {url}: {e}"));
                break;
            }
            Ok(Some(Ok(m))) => m,
        };
        let text = match msg {
            Message::Text(t) => t,
            Message::Close(_) => break,
            _ => continue,
        };
        let m: LiveMsg = match serde_json::from_str(&text) {
            Ok(m) => m,
            Err(e) => {
                w.error = Some(format!("not a live message ({e}): {text}"));
                break;
            }
        };
        match m.kind.as_str() {
            "frame" => {
                w.frames += 1;
                let t = m.t.unwrap_or(f64::NAN);
                w.first_t.get_or_insert(t);
                if t.is_nan() || t <= last_t {
                    w.out_of_order += 1;
                }
                last_t = t;
            }
            "status" => {
                if w.first_status.is_none() {
                    w.first_status = m.status;
                }
            }
            "lagged" => {
                w.lagged_msgs += 1;
                w.skipped += m.skipped.unwrap_or(0);
            }
            "done" => {
                w.done = true;
                w.finished_after_s = Some(t0.elapsed().as_secs_f64());
                w.report_frames = m
                    .flight
                    .as_ref()
                    .and_then(|f| f["report"]["frames"].as_u64());
                break;
            }
            other => {
                w.error = Some(format!("unknown message type {other:?}"));
            }
        }
    }
    let _ = socket.close(None).await;
    // drain the close handshake briefly so the server sees a clean close
    let _ = tokio::time::timeout(Duration::from_millis(500), async {
        while let Some(Ok(_)) = socket.next().await {}
    })
    .await;
    w
}

/// `ws`: one paced flight, `clients` WebSocket clients on its live stream.
async fn ws(base: Url, clients: usize, timeout_s: u64) -> Res<Value> {
    let http = client(2)?;
    let port = base
        .port_or_known_default()
        .ok_or_else(|| format!("{base} has no port"))?;
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    let mut stats = SubmitStats::default();
    let t0 = Instant::now();
    let id = submit(
        &http,
        &endpoint(&base, "/v1/flights")?,
        ten_second_flight(1.0).to_string().as_bytes(),
        deadline,
        &mut stats,
    )
    .await?;
    let submitted_s = t0.elapsed().as_secs_f64();
    let url = format!("ws://127.0.0.1:{port}/v1/flights/{id}/live");
    let tasks: Vec<_> = (0..clients)
        .map(|_| tokio::spawn(watch(url.clone(), t0, deadline)))
        .collect();
    let mut watches = Vec::with_capacity(clients);
    for t in tasks {
        watches.push(
            t.await
                .map_err(|e| format!("a WebSocket task failed: {e}"))?,
        );
    }
    let wall_s = t0.elapsed().as_secs_f64();

    let furl = endpoint(&base, &format!("/v1/flights/{id}"))?;
    let flight: Value = http
        .get(furl.clone())
        .send()
        .await
        .map_err(|e| format!("GET {furl}: {e}"))?
        .json()
        .await
        .map_err(|e| format!("GET {furl}: unreadable body: {e}"))?;
    let report_frames = flight["report"]["frames"].as_u64();

    let connected: Vec<&Watch> = watches.iter().filter(|w| w.connect_s > 0.0).collect();
    let frames: Vec<u64> = connected.iter().map(|w| w.frames).collect();
    let mut connect: Vec<f64> = connected.iter().map(|w| w.connect_s).collect();
    connect.sort_by(f64::total_cmp);
    let mut first_status: BTreeMap<String, usize> = BTreeMap::new();
    for w in &connected {
        let s = w.first_status.clone().unwrap_or_else(|| "none".into());
        *first_status.entry(s).or_default() += 1;
    }
    let all_frames = connected
        .iter()
        .filter(|w| Some(w.frames) == report_frames)
        .count();
    let from_start = connected.iter().filter(|w| w.first_t == Some(0.0)).count();
    let mut errors: BTreeMap<String, usize> = BTreeMap::new();
    for e in watches.iter().filter_map(|w| w.error.clone()) {
        *errors.entry(e).or_default() += 1;
    }
    let last_done = watches
        .iter()
        .filter_map(|w| w.finished_after_s)
        .fold(f64::NAN, f64::max);
    let complete = errors.is_empty() && watches.iter().all(|w| w.done);
    Ok(json!({
        "measurement": "ws",
        "complete": complete,
        "clients": clients,
        "flight_id": id,
        "flight_status": flight["status"],
        "submitted_after_s": round3(submitted_s),
        "connected": connected.len(),
        "connect_s": {"p50": round3(percentile(&connect, 0.5)), "max": round3(percentile(&connect, 1.0))},
        "first_status": first_status,
        "report_frames": report_frames,
        "done_reports_agree": watches.iter().filter(|w| w.done).all(|w| w.report_frames == report_frames),
        "frames_min": frames.iter().min(),
        "frames_max": frames.iter().max(),
        "clients_with_every_frame": all_frames,
        "clients_first_frame_t0": from_start,
        "out_of_order_frames": watches.iter().map(|w| w.out_of_order).sum::<u64>(),
        "done": watches.iter().filter(|w| w.done).count(),
        "lagged_messages": watches.iter().map(|w| w.lagged_msgs).sum::<u64>(),
        "lagged_clients": watches.iter().filter(|w| w.lagged_msgs > 0).count(),
        "skipped_frames": watches.iter().map(|w| w.skipped).sum::<u64>(),
        "errors": errors,
        "last_done_after_s": round3(last_done),
        "wall_s": round3(wall_s),
    }))
}

/// Take one unit from a budget; false once it is spent.
fn take(budget: &AtomicUsize) -> bool {
    budget
        .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1))
        .is_ok()
}

/// Latency figures of sorted seconds, in milliseconds.
fn latency_ms(sorted: &[f64]) -> Value {
    let ms = |p: f64| round3(percentile(sorted, p) * 1e3);
    json!({"p50": ms(0.5), "p90": ms(0.9), "p99": ms(0.99), "max": ms(1.0)})
}

/// `VmRSS` and `VmHWM` of a process, in MB.
fn server_memory(pid: u32) -> Option<(f64, f64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<f64> {
        let kb: f64 = status
            .lines()
            .find_map(|l| l.strip_prefix(name))?
            .split_whitespace()
            .next()?
            .parse()
            .ok()?;
        Some(round3(kb * 1024.0 / 1e6))
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// A gauge or counter from the Prometheus text of /metrics.
async fn metric(http: &Client, base: &Url, name: &str) -> Option<f64> {
    let url = endpoint(base, "/metrics").ok()?;
    let text = http.get(url).send().await.ok()?.text().await.ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .and_then(|v| v.trim().parse().ok())
}

/// Plan shapes for the soak: the ten-waypoint loop, moved and varied so that the plans
/// are not all alike.
fn soak_plan(i: usize) -> Value {
    let mut doc = ten_waypoint_plan();
    let shift = (i % 17) as f64 * 0.1;
    if let Some(rows) = doc["waypoints"].as_array_mut() {
        for row in rows.iter_mut() {
            row[0] = json!(row[0].as_f64().unwrap_or(0.0) + shift);
        }
    }
    let degree = [5, 7, 3, 5][i % 4];
    let continuity = if i.is_multiple_of(3) {
        "stop"
    } else {
        "smooth"
    };
    doc["planner"] = json!({"degree": degree, "continuity": continuity});
    doc
}

/// What the soak's tasks share.
struct SoakShared {
    /// No new work is started after this.
    stop_at: Instant,
    /// Nothing is waited for after this.
    hard_deadline: Instant,
    plans_left: AtomicUsize,
    flights_left: AtomicUsize,
    flights_started: AtomicUsize,
    /// The newest paced flight, for the subscribers.
    paced: std::sync::Mutex<Option<String>>,
    /// Every flight the service accepted.
    accepted: Mutex<Vec<String>>,
    stopped: AtomicBool,
}

impl SoakShared {
    fn running(&self) -> bool {
        !self.stopped.load(Ordering::SeqCst) && Instant::now() < self.stop_at
    }
}

#[derive(Default)]
struct SoakPlans {
    latency: Vec<f64>,
    codes: BTreeMap<u16, u64>,
    errors: Vec<String>,
}

async fn soak_plans(http: Client, base: Url, sh: Arc<SoakShared>, pause: Duration) -> SoakPlans {
    let mut out = SoakPlans::default();
    let Ok(url) = endpoint(&base, "/v1/plans") else {
        return out;
    };
    let mut i = 0usize;
    while sh.running() && take(&sh.plans_left) {
        let doc = soak_plan(i);
        i += 1;
        let t = Instant::now();
        let r = match http.post(url.clone()).json(&doc).send().await {
            Ok(resp) => {
                let code = resp.status().as_u16();
                resp.bytes().await.map(|_| code)
            }
            Err(e) => Err(e),
        };
        match r {
            Ok(code) => {
                out.latency.push(t.elapsed().as_secs_f64());
                *out.codes.entry(code).or_default() += 1;
            }
            Err(e) => out.errors.push(e.to_string()),
        }
        if !pause.is_zero() {
            tokio::time::sleep(pause).await;
        }
    }
    out
}

#[derive(Default)]
struct SoakFlights {
    /// POST /v1/flights until accepted (503 retries included).
    submit_latency: Vec<f64>,
    /// Accepted to finished, as this client saw it.
    turnaround: Vec<f64>,
    rejected_503: u64,
    by_status: BTreeMap<String, u64>,
    by_outcome: BTreeMap<String, u64>,
    paced: u64,
    errors: Vec<String>,
}

async fn soak_flights(
    http: Client,
    base: Url,
    sh: Arc<SoakShared>,
    paced_every: usize,
) -> SoakFlights {
    let mut out = SoakFlights::default();
    let Ok(url) = endpoint(&base, "/v1/flights") else {
        return out;
    };
    let unpaced = ten_second_flight(0.0).to_string().into_bytes();
    let paced = ten_second_flight(5.0).to_string().into_bytes();
    while sh.running() && take(&sh.flights_left) {
        let n = sh.flights_started.fetch_add(1, Ordering::SeqCst);
        let is_paced = n.is_multiple_of(paced_every);
        let mut stats = SubmitStats::default();
        let t = Instant::now();
        let doc = if is_paced { &paced } else { &unpaced };
        let got = submit(&http, &url, doc, sh.hard_deadline, &mut stats).await;
        out.rejected_503 += stats.rejected_503;
        let id = match got {
            Ok(id) => id,
            Err(e) => {
                out.errors.push(e);
                continue;
            }
        };
        out.submit_latency.push(t.elapsed().as_secs_f64());
        sh.accepted.lock().await.push(id.clone());
        if is_paced {
            out.paced += 1;
            *sh.paced.lock().unwrap_or_else(|p| p.into_inner()) = Some(id.clone());
        }
        // follow it to its end
        let Ok(furl) = endpoint(&base, &format!("/v1/flights/{id}")) else {
            continue;
        };
        loop {
            if Instant::now() > sh.hard_deadline {
                out.errors
                    .push(format!("flight {id} not finished at the deadline"));
                break;
            }
            let v = match http.get(furl.clone()).send().await {
                Ok(r) if r.status() == StatusCode::OK => r.json::<Value>().await.ok(),
                Ok(r) => {
                    out.errors
                        .push(format!("GET {furl} answered {}", r.status()));
                    None
                }
                Err(e) => {
                    out.errors.push(format!("GET {furl}: {e}"));
                    None
                }
            };
            match v {
                Some(v) if !matches!(v["status"].as_str(), Some("queued" | "running")) => {
                    out.turnaround.push(t.elapsed().as_secs_f64());
                    let st = v["status"].as_str().unwrap_or("?").to_string();
                    *out.by_status.entry(st).or_default() += 1;
                    let oc = v["report"]["outcome"]
                        .as_str()
                        .unwrap_or("none")
                        .to_string();
                    *out.by_outcome.entry(oc).or_default() += 1;
                    break;
                }
                Some(_) => tokio::time::sleep(Duration::from_millis(25)).await,
                None => break,
            }
        }
    }
    out
}

#[derive(Default)]
struct SoakWs {
    sessions: u64,
    completed: u64,
    vanished: u64,
    frames: u64,
    lagged_messages: u64,
    skipped: u64,
    out_of_order: u64,
    connect: Vec<f64>,
    errors: Vec<String>,
}

/// Connect, read a few messages and vanish: drop the connection without a close.
async fn vanish(url: &str, deadline: Instant) -> Result<(), String> {
    let budget = deadline.saturating_duration_since(Instant::now());
    let (mut socket, _) = tokio::time::timeout(budget, tokio_tungstenite::connect_async(url))
        .await
        .map_err(|_| format!("connect {url}: timed out"))?
        .map_err(|e| format!("connect {url}: {e}"))?;
    for _ in 0..5 {
        match tokio::time::timeout(Duration::from_secs(5), socket.next()).await {
            Ok(Some(Ok(_))) => {}
            Ok(Some(Err(e))) => return Err(format!("reading {url}: {e}")),
            Ok(None) | Err(_) => break,
        }
    }
    drop(socket);
    Ok(())
}

async fn soak_ws(base: Url, sh: Arc<SoakShared>, who: usize) -> SoakWs {
    let mut out = SoakWs::default();
    let port = base.port_or_known_default().unwrap_or(80);
    let mut session = who;
    while sh.running() {
        let id = sh.paced.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let Some(id) = id else {
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        let url = format!("ws://127.0.0.1:{port}/v1/flights/{id}/live");
        out.sessions += 1;
        session += 1;
        // a paced flight lasts 2.4 s of wall time; a replay of a finished one less
        let deadline = (Instant::now() + Duration::from_secs(60)).min(sh.hard_deadline);
        if session.is_multiple_of(4) {
            match vanish(&url, deadline).await {
                Ok(()) => out.vanished += 1,
                Err(e) => out.errors.push(e),
            }
            continue;
        }
        let t0 = Instant::now();
        let w = watch(url, t0, deadline).await;
        if w.connect_s > 0.0 {
            out.connect.push(w.connect_s);
        }
        out.frames += w.frames;
        out.lagged_messages += w.lagged_msgs;
        out.skipped += w.skipped;
        out.out_of_order += w.out_of_order;
        match w.error {
            Some(e) => out.errors.push(e),
            None if w.done => out.completed += 1,
            None => out.errors.push("the stream ended without done".into()),
        }
    }
    out
}

/// Count errors by message, for the report.
fn tally(errors: &[String]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for e in errors {
        *m.entry(e.clone()).or_default() += 1;
    }
    m
}

/// `soak`: mixed traffic for a fixed time, then the accepted flights are checked.
async fn soak(base: Url, a: SoakArgs) -> Res<Value> {
    let t0 = Instant::now();
    let stop_at = t0 + Duration::from_secs(a.seconds);
    let sh = Arc::new(SoakShared {
        stop_at,
        hard_deadline: stop_at + Duration::from_secs(a.drain_timeout_s),
        plans_left: AtomicUsize::new(a.max_plans as usize),
        flights_left: AtomicUsize::new(a.max_flights as usize),
        flights_started: AtomicUsize::new(0),
        paced: std::sync::Mutex::new(None),
        accepted: Mutex::new(Vec::new()),
        stopped: AtomicBool::new(false),
    });
    let clients = (a.plan_clients + a.flight_clients) as usize + 4;
    let http = client(clients)?;
    // the service must answer before the clock starts mattering
    let health = endpoint(&base, "/healthz")?;
    http.get(health.clone())
        .send()
        .await
        .map_err(|e| format!("GET {health}: {e}"))?;
    let mem_start = a.server_pid.and_then(server_memory);
    if a.server_pid.is_some() && mem_start.is_none() {
        return Err(format!(
            "cannot read /proc/{}/status",
            a.server_pid.unwrap_or(0)
        ));
    }
    eprintln!("loadgen: soak for {} s", a.seconds);

    // memory sampler and health probe run until the traffic stops
    let sampler = {
        let (sh, pid, every) = (sh.clone(), a.server_pid, Duration::from_secs(a.sample_s));
        tokio::spawn(async move {
            let mut samples = Vec::new();
            let Some(pid) = pid else { return samples };
            while sh.running() {
                tokio::time::sleep(every.min(sh.stop_at.saturating_duration_since(Instant::now())))
                    .await;
                if let Some((rss, _)) = server_memory(pid) {
                    samples.push(json!([round3(t0.elapsed().as_secs_f64()), rss]));
                }
            }
            samples
        })
    };
    let prober = {
        let (sh, http, health) = (sh.clone(), http.clone(), health.clone());
        tokio::spawn(async move {
            let (mut lat, mut bad) = (Vec::new(), 0u64);
            while sh.running() {
                let t = Instant::now();
                match http.get(health.clone()).send().await {
                    Ok(r) if r.status() == StatusCode::OK => lat.push(t.elapsed().as_secs_f64()),
                    _ => bad += 1,
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
            (lat, bad)
        })
    };
    let plan_tasks: Vec<_> = (0..a.plan_clients)
        .map(|_| {
            tokio::spawn(soak_plans(
                http.clone(),
                base.clone(),
                sh.clone(),
                Duration::from_millis(a.plan_pause_ms),
            ))
        })
        .collect();
    let flight_tasks: Vec<_> = (0..a.flight_clients)
        .map(|_| {
            tokio::spawn(soak_flights(
                http.clone(),
                base.clone(),
                sh.clone(),
                a.paced_every as usize,
            ))
        })
        .collect();
    let ws_tasks: Vec<_> = (0..a.ws_clients as usize)
        .map(|i| tokio::spawn(soak_ws(base.clone(), sh.clone(), i)))
        .collect();
    // progress on standard error, once a minute
    {
        let sh = sh.clone();
        tokio::spawn(async move {
            while sh.running() {
                tokio::time::sleep(Duration::from_secs(60)).await;
                eprintln!(
                    "loadgen: {:.0} s, {} flights accepted",
                    t0.elapsed().as_secs_f64(),
                    sh.accepted.lock().await.len()
                );
            }
        });
    }

    let mut plans = SoakPlans::default();
    for t in plan_tasks {
        let p = t.await.map_err(|e| format!("a plan client failed: {e}"))?;
        plans.latency.extend(p.latency);
        add_counts(&mut plans.codes, p.codes);
        plans.errors.extend(p.errors);
    }
    let mut fl = SoakFlights::default();
    for t in flight_tasks {
        let f = t
            .await
            .map_err(|e| format!("a flight client failed: {e}"))?;
        fl.submit_latency.extend(f.submit_latency);
        fl.turnaround.extend(f.turnaround);
        fl.rejected_503 += f.rejected_503;
        fl.paced += f.paced;
        add_counts(&mut fl.by_status, f.by_status);
        add_counts(&mut fl.by_outcome, f.by_outcome);
        fl.errors.extend(f.errors);
    }
    let mut ws = SoakWs::default();
    for t in ws_tasks {
        let w = t
            .await
            .map_err(|e| format!("a WebSocket client failed: {e}"))?;
        ws.sessions += w.sessions;
        ws.completed += w.completed;
        ws.vanished += w.vanished;
        ws.frames += w.frames;
        ws.lagged_messages += w.lagged_messages;
        ws.skipped += w.skipped;
        ws.out_of_order += w.out_of_order;
        ws.connect.extend(w.connect);
        ws.errors.extend(w.errors);
    }
    sh.stopped.store(true, Ordering::SeqCst);
    let traffic_s = t0.elapsed().as_secs_f64();
    let samples = sampler.await.unwrap_or_default();
    let (mut health_lat, health_bad) = prober.await.unwrap_or_default();

    // every accepted flight must be in the store, finished
    let accepted = sh.accepted.lock().await.clone();
    let mut stored: BTreeMap<String, u64> = BTreeMap::new();
    let mut lost = Vec::new();
    for id in &accepted {
        let furl = endpoint(&base, &format!("/v1/flights/{id}"))?;
        let status = loop {
            let got = match http.get(furl.clone()).send().await {
                Ok(r) if r.status() == StatusCode::OK => r
                    .json::<Value>()
                    .await
                    .ok()
                    .and_then(|v| v["status"].as_str().map(str::to_string)),
                Ok(r) if r.status() == StatusCode::NOT_FOUND => Some("missing".to_string()),
                _ => None,
            };
            match got.as_deref() {
                Some("queued" | "running") | None if Instant::now() < sh.hard_deadline => {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                Some(s) => break s.to_string(),
                None => break "unreachable".to_string(),
            }
        };
        if !matches!(status.as_str(), "completed" | "failed" | "cancelled") {
            lost.push(format!("{id}: {status}"));
        }
        *stored.entry(status).or_default() += 1;
    }
    let checked_s = t0.elapsed().as_secs_f64();
    // live connections drain once the subscribers are gone
    let mut live_end = None;
    for _ in 0..50 {
        live_end = metric(&http, &base, "quadflight_live_connections").await;
        if live_end == Some(0.0) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let failed_total = metric(&http, &base, "quadflight_flights_failed_total").await;
    let mem_end = a.server_pid.and_then(server_memory);

    plans.latency.sort_by(f64::total_cmp);
    fl.submit_latency.sort_by(f64::total_cmp);
    fl.turnaround.sort_by(f64::total_cmp);
    ws.connect.sort_by(f64::total_cmp);
    health_lat.sort_by(f64::total_cmp);
    let per_s = |n: usize| round3(n as f64 / traffic_s.max(1e-9));
    let plan_5xx: u64 = plans
        .codes
        .iter()
        .filter(|(c, _)| **c >= 500)
        .map(|(_, n)| n)
        .sum();
    let plans_ok = plans.codes.get(&201).copied().unwrap_or(0);
    let failed = stored.get("failed").copied().unwrap_or(0);
    let complete = lost.is_empty()
        && failed == 0
        && plans.errors.is_empty()
        && plans_ok == plans.latency.len() as u64
        && fl.errors.is_empty()
        && ws.errors.is_empty()
        && ws.out_of_order == 0
        && health_bad == 0
        && live_end == Some(0.0);
    let rss = |m: Option<(f64, f64)>| m.map(|(rss, _)| rss);
    Ok(json!({
        "measurement": "soak",
        "complete": complete,
        "seconds": a.seconds,
        "traffic_s": round3(traffic_s),
        "checked_after_s": round3(checked_s),
        "clients": {"plans": a.plan_clients, "flights": a.flight_clients, "ws": a.ws_clients},
        "plans": {
            "requests": plans.latency.len(),
            "per_s": per_s(plans.latency.len()),
            "by_status": plans.codes,
            "server_errors": plan_5xx,
            "transport_errors": plans.errors.len(),
            "errors": tally(&plans.errors),
            "latency_ms": latency_ms(&plans.latency),
        },
        "flights": {
            "accepted": accepted.len(),
            "per_s": per_s(accepted.len()),
            "paced": fl.paced,
            "rejected_503": fl.rejected_503,
            "followed_by_status": fl.by_status,
            "by_outcome": fl.by_outcome,
            "stored_by_status": stored,
            "lost": lost.len(),
            "first_lost": lost.iter().take(10).collect::<Vec<_>>(),
            "failed_total_metric": failed_total,
            "errors": tally(&fl.errors),
            "submit_latency_ms": latency_ms(&fl.submit_latency),
            "turnaround_ms": latency_ms(&fl.turnaround),
        },
        "ws": {
            "sessions": ws.sessions,
            "per_s": per_s(ws.sessions as usize),
            "completed": ws.completed,
            "vanished": ws.vanished,
            "frames": ws.frames,
            "frames_per_s": per_s(ws.frames as usize),
            "lagged_messages": ws.lagged_messages,
            "skipped_frames": ws.skipped,
            "out_of_order_frames": ws.out_of_order,
            "errors": tally(&ws.errors),
            "connect_ms": latency_ms(&ws.connect),
            "live_connections_at_end": live_end,
        },
        "healthz": {"probes": health_lat.len(), "failed": health_bad, "latency_ms": latency_ms(&health_lat)},
        "server_memory_mb": {
            "pid": a.server_pid,
            "rss_start": rss(mem_start),
            "rss_end": rss(mem_end),
            "hwm_end": mem_end.map(|(_, hwm)| hwm),
            "rss_samples": samples,
        },
    }))
}

/// Add one client's counts into the totals.
fn add_counts<K: Ord>(into: &mut BTreeMap<K, u64>, from: BTreeMap<K, u64>) {
    for (k, v) in from {
        *into.entry(k).or_default() += v;
    }
}
