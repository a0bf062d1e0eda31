//! The application logic that HTTP, the command line and start-up recovery share:
//! validate a document, resolve a `plan_id`, plan (inline or on the blocking pool),
//! reserve a queue place, store and submit a flight, cancel and delete it, read its
//! frames and plan back, store the worlds plans and flights fly in, and re-queue what a
//! previous process left unfinished.
//!
//! A [`Service`] owns the store, the worker pool and the request ceilings. Its errors
//! ([`ServiceError`]) say what went wrong in the application's terms; mapping them to
//! HTTP statuses is the `http` module's job.

mod error;
mod flights;
mod plans;
mod recordings;
mod recover;
mod studies;
mod worlds;

pub use error::ServiceError;
pub use flights::{Cancelled, SubmittedFlight};
pub use plans::{INLINE_WAYPOINTS, MAX_SAMPLES, plan_document};
pub use recordings::{ImportedRecording, RecordedPlan};
pub use recover::Recovered;
pub use studies::{
    MAX_KEPT_RUNS, MAX_STUDY_NAME_CHARS, StudyProgress, StudyResults, StudyView, SubmittedStudy,
    WINDOW as STUDY_WINDOW, fly_study_run,
};
pub use worlds::MAX_WORLD_NAME_CHARS;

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
        }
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
