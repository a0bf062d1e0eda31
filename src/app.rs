//! Start-up: configuration, the store, the worker pool, recovery of unfinished flights,
//! the HTTP server and graceful shutdown. The only module that uses `anyhow`.

use crate::flight::{Caps, FlightDocument};
use crate::http::{self, AppState, HttpConfig};
use crate::jobs::{FaultHook, JobPool, PoolConfig};
use crate::store::{Finish, RunStore};
use anyhow::Context as _;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Semaphore, watch};

/// Log output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `quadflight serve` options. Each flag falls back to its environment variable.
#[derive(Clone, Debug, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "QUADFLIGHT_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Run store: `sqlite://FILE` (created if missing) or `sqlite::memory:`.
    #[arg(
        long,
        env = "QUADFLIGHT_DATABASE_URL",
        default_value = "sqlite://quadflight.db"
    )]
    pub database_url: String,
    /// Simulations that run at once (default: one per core).
    #[arg(long, env = "QUADFLIGHT_WORKERS", value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub workers: Option<u16>,
    /// Accepted flights that may wait for a worker; beyond it POST /v1/flights answers 503.
    #[arg(long, env = "QUADFLIGHT_QUEUE_CAPACITY", default_value_t = 256,
          value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub queue_capacity: u32,
    /// Log format.
    #[arg(long, env = "QUADFLIGHT_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Seconds that running flights get to finish after SIGTERM or Ctrl-C.
    #[arg(long, env = "QUADFLIGHT_SHUTDOWN_GRACE_S", default_value_t = 7,
          value_parser = clap::value_parser!(u32).range(0..=3600))]
    pub shutdown_grace_s: u32,
    /// Most waypoints in one request.
    #[arg(long, env = "QUADFLIGHT_MAX_WAYPOINTS", default_value_t = 10_000,
          value_parser = clap::value_parser!(u32).range(2..=1_000_000))]
    pub max_waypoints: u32,
    /// Longest simulated flight (s), trajectory plus settle.
    #[arg(long, env = "QUADFLIGHT_MAX_SIM_TIME_S", default_value_t = 600,
          value_parser = clap::value_parser!(u32).range(1..=86_400))]
    pub max_sim_time_s: u32,
    /// Largest request body (bytes).
    #[arg(long, env = "QUADFLIGHT_BODY_LIMIT_BYTES", default_value_t = 2 * 1024 * 1024,
          value_parser = clap::value_parser!(u64).range(1024..=1_073_741_824))]
    pub body_limit_bytes: u64,
    /// Origins allowed by CORS, comma-separated; empty (default) turns CORS off.
    #[arg(long, env = "QUADFLIGHT_CORS_ORIGINS", value_delimiter = ',')]
    pub cors_origins: Vec<String>,
    /// API token; when set, every /v1 route and the WebSocket need it. Unset (default): no
    /// token, and the default address is loopback only.
    #[arg(long, env = "QUADFLIGHT_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,
    /// Make /metrics need the API token too.
    #[arg(long, env = "QUADFLIGHT_METRICS_AUTH", default_value_t = false)]
    pub metrics_auth: bool,
    /// Most HTTP requests answered at once; more get 503 at once.
    #[arg(long, env = "QUADFLIGHT_MAX_CONCURRENT_REQUESTS", default_value_t = 1024,
          value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_concurrent_requests: u32,
    /// Most WebSocket connections open at once; more get 503.
    #[arg(long, env = "QUADFLIGHT_MAX_LIVE_CONNECTIONS", default_value_t = 10_000,
          value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_live_connections: u32,
}

impl Default for ServeArgs {
    fn default() -> Self {
        ServeArgs {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            database_url: "sqlite://quadflight.db".into(),
            workers: None,
            queue_capacity: 256,
            log_format: LogFormat::Text,
            shutdown_grace_s: 7,
            max_waypoints: 10_000,
            max_sim_time_s: 600,
            body_limit_bytes: 2 * 1024 * 1024,
            cors_origins: Vec::new(),
            api_token: None,
            metrics_auth: false,
            max_concurrent_requests: 1024,
            max_live_connections: 10_000,
        }
    }
}

/// A running server (used by `serve` and by tests, which bind port 0).
pub struct Server {
    /// The address actually bound.
    pub addr: SocketAddr,
    /// Shared state, for tests that look inside.
    pub state: AppState,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
    grace: Duration,
}

impl Server {
    /// Stop accepting, let running flights finish within the grace period, then stop.
    pub async fn shutdown(self) {
        let _ = self.stop.send(true);
        self.state.pool.shutdown(self.grace).await;
        let _ = tokio::time::timeout(Duration::from_secs(2), self.task).await;
    }
}

/// Start-up options that tests may set beyond the command line.
#[derive(Clone, Default)]
pub struct Extras {
    /// A store to use instead of opening `database_url`.
    pub store: Option<Arc<dyn RunStore>>,
    /// Test-only fault hook for the workers.
    pub fault_hook: Option<FaultHook>,
}

/// Open the store, start the pool, re-queue unfinished flights, bind and serve.
pub async fn start(args: &ServeArgs, extras: Extras) -> anyhow::Result<Server> {
    let store: Arc<dyn RunStore> = match extras.store {
        Some(s) => s,
        None => crate::store::connect(&args.database_url)
            .await
            .with_context(|| format!("opening the run store {}", args.database_url))?,
    };
    let workers = args.workers.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    );
    let pool = JobPool::start(
        PoolConfig {
            workers,
            queue_capacity: args.queue_capacity as usize,
            fault_hook: extras.fault_hook,
        },
        store.clone(),
    )
    .context("starting the simulation threads")?;
    let caps = Caps {
        max_waypoints: args.max_waypoints as usize,
        max_sim_time_s: f64::from(args.max_sim_time_s),
        ..Caps::default()
    };
    let http_cfg = HttpConfig {
        body_limit: usize::try_from(args.body_limit_bytes).unwrap_or(usize::MAX),
        cors_origins: args
            .cors_origins
            .iter()
            .filter(|o| !o.is_empty())
            .cloned()
            .collect(),
        auth: crate::http::auth::TokenAuth {
            token: args
                .api_token
                .as_deref()
                .filter(|t| !t.is_empty())
                .map(std::sync::Arc::from),
            protect_metrics: args.metrics_auth,
        },
        max_concurrent_requests: args.max_concurrent_requests as usize,
        max_ws_connections: args.max_live_connections as usize,
        ..HttpConfig::default()
    };
    let state = AppState {
        store: store.clone(),
        pool: pool.clone(),
        caps,
        http_metrics: Arc::default(),
        ws_limit: Arc::new(Semaphore::new(http_cfg.max_ws_connections)),
        max_ws: http_cfg.max_ws_connections,
        session_id: Arc::from(uuid::Uuid::new_v4().to_string()),
        replays: Arc::default(),
    };
    recover(&state)
        .await
        .context("re-queueing unfinished flights")?;
    let listener = tokio::net::TcpListener::bind(args.addr)
        .await
        .with_context(|| format!("binding {}", args.addr))?;
    let addr = listener.local_addr()?;
    let app = http::router(state.clone(), &http_cfg);
    let (stop, mut stopped) = watch::channel(false);
    let task = tokio::spawn(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                let _ = stopped.wait_for(|s| *s).await;
            })
            .await
    });
    Ok(Server {
        addr,
        state,
        stop,
        task,
        grace: Duration::from_secs(u64::from(args.shutdown_grace_s)),
    })
}

/// Re-queue flights a previous process accepted but did not finish. Simulations are
/// deterministic, so re-running one gives the result it would have had.
async fn recover(state: &AppState) -> anyhow::Result<()> {
    let unfinished = state.store.unfinished_flights().await?;
    if unfinished.is_empty() {
        return Ok(());
    }
    tracing::info!(count = unfinished.len(), "re-queueing unfinished flights");
    let mut jobs = Vec::new();
    for rec in unfinished {
        let doc: Result<FlightDocument, _> = serde_json::from_value(rec.request.clone());
        let prepared = match doc {
            Ok(doc) => http::flights::prepare_job(state, rec.id.clone(), &doc)
                .await
                .map_err(|e| e.message),
            Err(e) => Err(format!("stored request unreadable: {e}")),
        };
        match prepared {
            Ok(job) => jobs.push(job),
            Err(msg) => {
                let _ = state
                    .store
                    .finish_flight(
                        &rec.id,
                        Finish::Failed {
                            error: format!("could not be re-queued after a restart: {msg}"),
                        },
                        time::OffsetDateTime::now_utc(),
                    )
                    .await;
            }
        }
    }
    let pool = state.pool.clone();
    tokio::spawn(async move {
        for job in jobs {
            if !pool.enqueue_waiting(job).await {
                break;
            }
        }
    });
    Ok(())
}

fn init_logging(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("info,tower_http=info,sqlx=warn"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    let _ = match format {
        LogFormat::Json => builder.json().try_init(),
        LogFormat::Text => builder.try_init(),
    };
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// `quadflight serve`: run until SIGTERM or Ctrl-C.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    init_logging(args.log_format);
    let server = start(&args, Extras::default()).await?;
    let loopback = server.addr.ip().is_loopback();
    let token = args.api_token.as_deref().is_some_and(|t| !t.is_empty());
    if token {
        tracing::info!("an API token is required on /v1 routes");
    } else if !loopback {
        tracing::warn!(
            "no API token is set and the service accepts other hosts: anyone who can reach it can use it"
        );
    }
    tracing::info!(
        addr = %server.addr,
        database = %args.database_url,
        workers = server.state.pool.workers(),
        queue_capacity = server.state.pool.queue_capacity(),
        "quadflight listening{}",
        if loopback { " (loopback only; set QUADFLIGHT_ADDR=0.0.0.0:8080 to accept other hosts)" } else { "" }
    );
    shutdown_signal().await;
    tracing::info!(
        grace_s = args.shutdown_grace_s,
        "shutting down: draining running flights"
    );
    server.shutdown().await;
    tracing::info!("stopped");
    Ok(())
}

/// Build a runtime and run [`serve`].
pub fn serve_blocking(args: ServeArgs) -> anyhow::Result<()> {
    tune_allocator();
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?
        .block_on(serve(args))
}

/// Keep flight-sized buffers in the allocator's heap (glibc on Linux only). Every flight
/// allocates and frees a few buffers of a few hundred kilobytes (its frames, its blob,
/// SQLite's copy of the blob). By default glibc serves those with fresh `mmap`s, or trims
/// them back to the system soon after they are freed, so each flight paid for its pages
/// again: page faults and zeroing were about 8 % of the service's CPU. Measured on two
/// cores: 8–10 % less CPU per flight with these settings, for a resident size that stays
/// near its peak instead of shrinking between bursts. Settings the operator gave through
/// glibc's own `MALLOC_MMAP_THRESHOLD_` / `MALLOC_TRIM_THRESHOLD_` win.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        /// Allocations below this come from the heap, not their own mapping.
        const MMAP_THRESHOLD: libc::c_int = 16 << 20;
        /// Free memory at the top of the heap kept for reuse before it is returned.
        const TRIM_THRESHOLD: libc::c_int = 64 << 20;
        for (var, param, value) in [
            (
                "MALLOC_MMAP_THRESHOLD_",
                libc::M_MMAP_THRESHOLD,
                MMAP_THRESHOLD,
            ),
            (
                "MALLOC_TRIM_THRESHOLD_",
                libc::M_TRIM_THRESHOLD,
                TRIM_THRESHOLD,
            ),
        ] {
            if std::env::var_os(var).is_none() {
                // SAFETY: mallopt only changes allocator tunables; it is called before the
                // runtime starts its threads.
                let ok = unsafe { libc::mallopt(param, value) };
                if ok != 1 {
                    tracing::debug!(parameter = var, "mallopt refused a setting");
                }
            }
        }
    }
}

/// `quadflight healthcheck`: GET `{url}/healthz`, succeed on 200.
pub fn healthcheck(url: &str) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async {
        let client = reqwest::Client::builder()
            .timeout(Duration::from_secs(3))
            .build()?;
        let resp = client
            .get(format!("{}/healthz", url.trim_end_matches('/')))
            .send()
            .await?;
        anyhow::ensure!(resp.status().is_success(), "status {}", resp.status());
        Ok(())
    })
}
