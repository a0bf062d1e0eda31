//! The application logic that HTTP, the command line and start-up recovery share:
//! validate a document, resolve a `plan_id`, plan (inline or on the blocking pool),
//! reserve a queue place, store and submit a flight, cancel and delete it, read its
//! frames and plan back, store the worlds plans and flights fly in, and re-queue what a
//! previous process left unfinished.
//!
//! A [`Service`] owns the store, the worker pool and the request ceilings. Its errors
//! ([`ServiceError`]) say what went wrong in the application's terms; mapping them to
//! HTTP statuses is the `http` module's job.

mod compare;
mod error;
mod flights;
mod plans;
mod queue;
mod recordings;
mod recover;
mod studies;
mod worlds;

pub use compare::ComparedFlights;
pub use error::ServiceError;
pub use flights::{Cancelled, SubmittedFlight};
pub use plans::{INLINE_WAYPOINTS, MAX_SAMPLES, plan_document};
pub use queue::{QueueSettings, QueueStats, SharedQueue};
pub use recordings::{ImportedRecording, RecordedPlan};
pub use recover::Recovered;
pub use studies::{
    MAX_KEPT_RUNS, MAX_STUDY_NAME_CHARS, StudyProgress, StudyResults, StudyView, SubmittedStudy,
    WINDOW as STUDY_WINDOW,
};
pub use worlds::MAX_WORLD_NAME_CHARS;

use crate::bus::LiveBus;
use crate::flight::Caps;
use crate::jobs::JobPool;
use crate::store::RunStore;
use std::sync::Arc;

/// The application: the store, the worker pool, the studies being flown and the limits
/// every request is held to. Cheap to clone (shared handles).
#[derive(Clone)]
pub struct Service {
    store: Arc<dyn RunStore>,
    pool: Arc<JobPool>,
    caps: Caps,
    studies: Arc<studies::StudyRegistry>,
    max_study_runs: usize,
    /// The shared queue this replica takes part in; `None` when it queues in memory.
    shared: Option<Arc<SharedQueue>>,
    /// This replica's identity.
    replica: Arc<str>,
    /// Live telemetry across replicas, when NATS is configured.
    bus: Option<Arc<LiveBus>>,
    /// Places for route searches at once ([`route_search_places`]).
    route_searches: Arc<tokio::sync::Semaphore>,
    /// Planning jobs in a world running now, each holding a place.
    route_searches_running: Arc<std::sync::atomic::AtomicUsize>,
}

/// The memory route searches may hold at once (bytes).
pub const ROUTE_SEARCH_MEMORY_BYTES: usize = 1 << 30;

/// Bytes a route search may hold per voxel of its grid at most: the grid's byte, the
/// search's cost (8) and tag (4), and its share of the open list.
pub const ROUTE_SEARCH_BYTES_PER_VOXEL: usize = 25;

/// How many route searches may run at once: as many as fit in
/// [`ROUTE_SEARCH_MEMORY_BYTES`] at the caps' largest grid, at least one, and no more
/// than the machine's cores (a search is CPU-bound).
pub fn route_search_places(caps: &Caps) -> usize {
    let per_search = caps
        .max_voxels
        .saturating_mul(ROUTE_SEARCH_BYTES_PER_VOXEL)
        .max(1);
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    (ROUTE_SEARCH_MEMORY_BYTES / per_search).clamp(1, cores)
}

impl Service {
    /// A service over a store and a running pool.
    pub fn new(store: Arc<dyn RunStore>, pool: Arc<JobPool>, caps: Caps) -> Self {
        Service {
            store,
            pool,
            caps,
            studies: Arc::default(),
            max_study_runs: crate::study::DEFAULT_MAX_RUNS,
            shared: None,
            replica: Arc::from(default_replica_id()),
            bus: None,
            route_searches: Arc::new(tokio::sync::Semaphore::new(route_search_places(&caps))),
            route_searches_running: Arc::default(),
        }
    }

    /// The same service streaming live telemetry across replicas over `bus`; mirrors
    /// find the plans of flights flown elsewhere through this service.
    pub fn with_bus(mut self, bus: Arc<LiveBus>) -> Self {
        let service = self.clone();
        bus.set_resolver(Arc::new(move |id: String| {
            let service = service.clone();
            Box::pin(async move {
                let rec = service.flight(&id).await.ok()?;
                service.live_plan_of(&rec).await.ok()
            })
        }));
        self.bus = Some(bus);
        self
    }

    /// The NATS side, when configured.
    pub fn bus(&self) -> Option<&Arc<LiveBus>> {
        self.bus.as_ref()
    }

    /// The same service under another replica identity.
    pub fn with_replica(mut self, replica: &str) -> Self {
        self.replica = Arc::from(replica);
        self
    }

    /// This replica's identity (`QUADFLIGHT_REPLICA_ID`).
    pub fn replica(&self) -> &str {
        &self.replica
    }

    /// The same service taking its flights from a queue shared with other replicas:
    /// accepted flights wait in the store, and [`Service::start_shared_queue`] claims them.
    pub fn with_shared_queue(mut self, shared: Arc<SharedQueue>) -> Self {
        self.shared = Some(shared);
        self
    }

    /// The shared queue, when this replica takes part in one.
    pub fn shared_queue(&self) -> Option<&Arc<SharedQueue>> {
        self.shared.as_ref()
    }

    /// The same service with another cap on the runs of one study.
    pub fn with_max_study_runs(mut self, max: usize) -> Self {
        self.max_study_runs = max.max(1);
        self
    }

    /// The run store.
    pub fn store(&self) -> &Arc<dyn RunStore> {
        &self.store
    }

    /// The worker pool.
    pub fn pool(&self) -> &Arc<JobPool> {
        &self.pool
    }

    /// Planning jobs in a world running now (each holds one of the route-search places).
    pub fn route_searches_running(&self) -> usize {
        self.route_searches_running
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The request ceilings.
    pub fn caps(&self) -> &Caps {
        &self.caps
    }
}

/// A new plan or flight id: a UUID v7, time-ordered, so a new row's key goes at the end
/// of the store's primary-key index rather than on a random page of it.
pub fn new_id() -> String {
    uuid::Uuid::now_v7().to_string()
}

/// The host name and process id, `host-1234`: unique among the replicas of one
/// deployment, and new at each start.
pub fn default_replica_id() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: `buf` is writable for its whole length, which is what is passed;
    // gethostname writes at most that many bytes.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let host = if ok {
        let end = buf.iter().position(|b| *b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        String::new()
    };
    let host = if host.is_empty() { "quadflight" } else { &host };
    format!("{host}-{}", std::process::id())
}
