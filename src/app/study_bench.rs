//! The study figure of `quadflight bench`: a study of the built-in 12-s flight run by a
//! real service (SQLite in a temporary directory, HTTP on a loopback port, every core a
//! worker) against the all-core rate of the same flight flown bare, measured in the
//! same minute, with the process's resident memory sampled as the study goes.

use super::{Extras, ServeArgs, start};
use anyhow::Context as _;
use serde::Serialize;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// What the study figure measured.
#[derive(Debug, Serialize)]
pub struct StudyFigure {
    /// Runs of the study.
    pub runs: usize,
    /// Workers of the service (every core).
    pub workers: usize,
    /// Seconds from acceptance to the last run stored.
    pub seconds: f64,
    /// Runs stored per second.
    pub runs_per_s: f64,
    /// The same flight flown bare on every core, frames recorded, just before (per s).
    pub flights_per_s_all_cores: f64,
    /// runs_per_s / flights_per_s_all_cores (the target: at least 0.8).
    pub ratio: f64,
    /// Resident memory (MB) when a tenth of the runs were stored.
    pub rss_at_10_percent_mb: f64,
    /// Resident memory (MB) at half.
    pub rss_at_50_percent_mb: f64,
    /// Resident memory (MB) at the end.
    pub rss_at_end_mb: f64,
}

/// The process's resident set size (MB), from /proc (0 elsewhere).
fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|k| k.parse::<f64>().ok())
            })
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// All-core flights per second of the built-in flight, as `bench`'s own figure flies
/// them (frames recorded), over about `secs` seconds.
fn bare_rate(threads: usize, secs: f64) -> f64 {
    use crate::flight::{Frame, fly, plan_flight};
    let spec = crate::bench::ten_second_flight();
    let Ok(plan) = plan_flight(&spec) else {
        return 0.0;
    };
    let one = {
        let t0 = Instant::now();
        let mut frames: Vec<Frame> = Vec::with_capacity(1300);
        let _ = fly(&spec, &plan, &mut frames);
        t0.elapsed().as_secs_f64().max(1e-6)
    };
    let per_thread = ((secs / one).ceil() as usize).clamp(5, 5_000);
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                for _ in 0..per_thread {
                    let mut frames: Vec<Frame> = Vec::with_capacity(1300);
                    let r = fly(&spec, &plan, &mut frames);
                    std::hint::black_box((&r, &frames));
                }
            });
        }
    });
    (threads * per_thread) as f64 / t0.elapsed().as_secs_f64().max(1e-9)
}

/// Run the figure with a study of `runs` runs.
pub async fn study_figure(runs: usize) -> anyhow::Result<StudyFigure> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let dir = tempfile_dir()?;
    let args = ServeArgs {
        addr: SocketAddr::from(([127, 0, 0, 1], 0)),
        database_url: format!("sqlite://{}", dir.join("bench.db").display()),
        workers: u16::try_from(workers).ok(),
        ..ServeArgs::default()
    };
    let baseline = tokio::task::spawn_blocking(move || bare_rate(workers, 3.0))
        .await
        .context("the bare flights")?;
    let server = start(&args, Extras::default()).await?;
    let base = format!("http://{}", server.addr);
    let client = reqwest::Client::new();
    let doc = serde_json::json!({
        "base": {
            "waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]],
            "planner": {"segment_times": [2.0, 2.0, 2.0, 2.0, 2.0]}
        },
        // the built-in flight itself in every run: without noise the seed changes
        // nothing, so each run costs what the bare flight does
        "parameters": [{"path": "sim.noise.seed", "seeds": runs}],
        "objectives": ["flight_time_s", "position_rms_error_m"],
        "keep_telemetry": "none"
    });
    let t0 = Instant::now();
    let accepted: serde_json::Value = client
        .post(format!("{base}/v1/studies"))
        .json(&doc)
        .send()
        .await
        .context("submitting the study")?
        .json()
        .await
        .context("the study's answer")?;
    let id = accepted["id"]
        .as_str()
        .context("the study was not accepted")?
        .to_string();
    let (mut at10, mut at50) = (None, None);
    let done = loop {
        tokio::time::sleep(Duration::from_millis(20)).await;
        let st: serde_json::Value = client
            .get(format!("{base}/v1/studies/{id}"))
            .send()
            .await
            .context("reading the study")?
            .json()
            .await
            .context("the study's state")?;
        let n = st["runs_done"].as_u64().unwrap_or(0) as usize;
        if at10.is_none() && n * 10 >= runs {
            at10 = Some(rss_mb());
        }
        if at50.is_none() && n * 2 >= runs {
            at50 = Some(rss_mb());
        }
        if st["status"] == "completed" {
            break t0.elapsed().as_secs_f64();
        }
        anyhow::ensure!(
            st["status"] == "running" || st["status"] == "queued",
            "the study ended {}",
            st["status"]
        );
    };
    let end = rss_mb();
    server.shutdown().await;
    let _ = std::fs::remove_dir_all(&dir);
    let rate = runs as f64 / done.max(1e-9);
    Ok(StudyFigure {
        runs,
        workers,
        seconds: done,
        runs_per_s: rate,
        flights_per_s_all_cores: baseline,
        ratio: rate / baseline.max(1e-9),
        rss_at_10_percent_mb: at10.unwrap_or(end),
        rss_at_50_percent_mb: at50.unwrap_or(end),
        rss_at_end_mb: end,
    })
}

/// A fresh directory under the system's temporary directory.
fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("quadflight-bench-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// The figure as the bench table's lines.
pub fn render(f: &StudyFigure) -> String {
    format!(
        "\nstudy ({} runs of the 12-s flight, keep_telemetry none, {} workers, SQLite, over HTTP)\n  \
         {:.0} runs/s in {:.1} s; bare flights on every core {:.0}/s just before: ratio {:.2}\n  \
         resident memory {:.0} MB at 10 %, {:.0} MB at 50 %, {:.0} MB at the end\n",
        f.runs,
        f.workers,
        f.runs_per_s,
        f.seconds,
        f.flights_per_s_all_cores,
        f.ratio,
        f.rss_at_10_percent_mb,
        f.rss_at_50_percent_mb,
        f.rss_at_end_mb
    )
}
