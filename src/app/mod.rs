//! Start-up: configuration, the store, the worker pool, recovery of unfinished flights,
//! the HTTP server and graceful shutdown. The only module that uses `anyhow`.

pub mod replica_bench;
pub mod study_bench;

pub use crate::config::{LogFormat, ServeArgs};
use crate::http::{self, AppState};
use crate::jobs::{FaultHook, JobPool, PoolConfig};
use crate::service::{QueueSettings, Service, SharedQueue};
use crate::store::{FlightQueue, RunStore};
use anyhow::Context as _;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Semaphore, watch};

/// How long an idempotency key is remembered.
pub const IDEMPOTENCY_KEEP: Duration = Duration::from_secs(24 * 3600);
/// How often forgotten keys are purged.
pub const IDEMPOTENCY_PURGE_EVERY: Duration = Duration::from_secs(3600);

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
        self.state.service.pool().shutdown(self.grace).await;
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
    /// The shared queue of `store`, when it has one.
    pub queue: Option<Arc<dyn FlightQueue>>,
}

/// Open the store, start the pool, re-queue unfinished flights, bind and serve.
pub async fn start(args: &ServeArgs, extras: Extras) -> anyhow::Result<Server> {
    let config = args.config();
    let (store, queue): (Arc<dyn RunStore>, _) = match extras.store {
        Some(s) => (s, extras.queue),
        None => {
            let opened = crate::store::open(&config.database_url)
                .await
                .with_context(|| {
                    format!(
                        "opening the run store {}",
                        crate::config::redacted_url(&config.database_url)
                    )
                })?;
            (opened.store, opened.queue)
        }
    };
    if config.pool.workers == 0 && queue.is_none() {
        anyhow::bail!(
            "QUADFLIGHT_WORKERS=0 makes a replica that flies nothing, which only works beside \
             others on a shared queue (a postgres:// QUADFLIGHT_DATABASE_URL)"
        );
    }
    let pool = JobPool::start(
        PoolConfig {
            workers: config.pool.workers,
            queue_capacity: config.pool.queue_capacity,
            fault_hook: extras.fault_hook,
        },
        store.clone(),
    )
    .context("starting the simulation threads")?;
    let mut service = Service::new(store, pool, config.caps)
        .with_max_study_runs(config.max_study_runs)
        .with_replica(&config.replica);
    if let Some(queue) = queue {
        service = service.with_shared_queue(SharedQueue::new(
            queue,
            QueueSettings {
                replica: config.replica.clone(),
                lease: config.lease,
                poll: config.queue_poll,
                slots: config.pool.workers,
                max_attempts: QueueSettings::MAX_ATTEMPTS,
            },
        ));
    }
    if let Some(url) = &config.nats_url {
        let bus = crate::bus::LiveBus::connect(
            url,
            &config.nats_prefix,
            &config.replica,
            service.pool().hub().clone(),
            service.store().clone(),
        )
        .await
        .with_context(|| format!("connecting to NATS at {url}"))?;
        bus.start();
        service = service.with_bus(bus);
    }
    let state = AppState {
        service: service.clone(),
        http_metrics: Arc::default(),
        ws_limit: Arc::new(Semaphore::new(config.http.max_ws_connections)),
        max_ws: config.http.max_ws_connections,
        session_id: Arc::from(uuid::Uuid::new_v4().to_string()),
        replays: Arc::default(),
    };
    service
        .recover()
        .await
        .context("re-queueing unfinished flights")?;
    service
        .resume_studies()
        .await
        .context("resuming unfinished studies")?;
    service.start_shared_queue();
    // idempotency keys are kept a day, checked hourly
    let purging = service.clone();
    tokio::spawn(async move {
        let mut every = tokio::time::interval(IDEMPOTENCY_PURGE_EVERY);
        loop {
            every.tick().await;
            match purging.purge_idempotency_keys(IDEMPOTENCY_KEEP).await {
                Ok(n) if n > 0 => tracing::info!(keys = n, "forgot old idempotency keys"),
                Ok(_) => {}
                Err(e) => tracing::warn!(error = %e, "purging idempotency keys failed"),
            }
        }
    });
    let listener = tokio::net::TcpListener::bind(config.addr)
        .await
        .with_context(|| format!("binding {}", config.addr))?;
    let addr = listener.local_addr()?;
    let app = http::router(state.clone(), &config.http);
    let (stop, mut stopped) = watch::channel(false);
    let task = tokio::spawn(async move {
        axum::serve(http::guard::GuardedListener(listener), app)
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
        grace: config.shutdown_grace,
    })
}

fn init_logging(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("info,tower_http=info,sqlx=warn"));
    // colour only for a person at a terminal: escape codes in a log file are noise
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stdout())
        && std::env::var_os("NO_COLOR").is_none();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi);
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
        database = %crate::config::redacted_url(&args.database_url),
        replica = %server.state.service.replica(),
        shared_queue = server.state.service.shared_queue().is_some(),
        workers = server.state.service.pool().workers(),
        queue_capacity = server.state.service.pool().queue_capacity(),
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
/// them back to the system soon after they are freed, so each flight would pay for its
/// pages again (page faults and zeroing). Kept in the heap, the pages are reused, for a
/// resident size that stays near its peak instead of shrinking between bursts
/// (`docs/PERFORMANCE.md` has the figures). Settings the operator gave through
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
