//! Studies: accept a campaign (validate every run before anything is stored), fly its
//! runs on the worker pool between flights, store their rows in batches, keep the
//! aggregate and the front as the rows come in, re-fly the runs whose telemetry is
//! kept, and resume after a restart with the runs not yet stored.
//!
//! A study's memory does not grow with its runs: at most [`WINDOW`] runs are handed
//! out and not yet stored, the aggregate is a sketch and the front holds only its
//! points. Rows are keyed by run index in the store, so a run flown twice (it was in
//! flight when the process died) is stored once, and since a run's row is a pure
//! function of the study document and its index, the rows are the same whatever the
//! worker count and the restarts.

use super::error::{ServiceError, ServiceResult};
use super::flights::sha256_hex;
use super::{Service, new_id, plan_document};
use crate::flight::{Caps, Discard, FlightDocument, SpecError, fly};
use crate::jobs::{Background, Task, TaskSource};
use crate::store::{
    IdemOutcome, IdemRecord, SCOPE_STUDIES, StoreError, StudyHeader, StudyPage, StudyRecord,
    StudyRunPage, StudyRunRecord, StudyStatus,
};
use crate::study::{
    Aggregate, AggregateBuilder, Front, FrontBuilder, KeepTelemetryDoc, RunRow, Study,
    StudyDocument, StudyError,
};
use serde::Serialize;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use tokio::sync::{mpsc, watch};

/// Runs handed to the workers and not yet stored, per study: enough to keep every
/// worker busy through a slow batch write, few enough that their rows are small.
pub const WINDOW: usize = 1024;
/// Rows stored per batch, at most.
const BATCH: usize = 256;
/// A batch is stored at least this often while rows come in.
const FLUSH_EVERY: Duration = Duration::from_millis(250);
/// The results (aggregate and front, which can hold hundreds of reports) are stored
/// with a batch at most this often, and with the last; readers of a running study get
/// them live from memory.
const RESULTS_EVERY: Duration = Duration::from_secs(2);
/// Most runs a study with `keep_telemetry: all` may have: each is flown again as a
/// stored flight with its telemetry.
pub const MAX_KEPT_RUNS: usize = 1000;
/// Longest study name, in characters.
pub const MAX_STUDY_NAME_CHARS: usize = 100;

/// Fly run `i` of a study: its document, its plan (within `caps`) and its flight,
/// into its row. A run that cannot be planned is a row with outcome `error`.
pub fn fly_study_run(study: &Study, i: usize, caps: &Caps) -> RunRow {
    let row =
        |parameters: Vec<(String, serde_json::Value)>, outcome: String, report, error| RunRow {
            index: i,
            parameters: parameters.into_iter().collect(),
            outcome,
            report,
            error,
        };
    let (parameters, doc, spec) = match study.run_spec(i, caps) {
        Ok(r) => r,
        Err(e) => return row(Vec::new(), "error".into(), None, Some(e.to_string())),
    };
    let flown = plan_document(&doc.plan_document(), caps)
        .and_then(|planned| fly(&spec, &planned.0.plan, &mut Discard));
    match flown {
        Ok(report) => row(
            parameters,
            report.outcome.as_str().to_string(),
            Some(report),
            None,
        ),
        Err(e) => row(parameters, "error".into(), None, Some(e.to_string())),
    }
}

/// What the store keeps of a study's results, and what its resource shows.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct StudyResults {
    /// Outcome counts and objective statistics.
    pub aggregate: Aggregate,
    /// The non-dominated completed runs (points, over seeds).
    pub front: Front,
}

/// A study as the service shows it.
#[derive(Clone, Debug)]
pub struct StudyView {
    /// State and counters as stored.
    pub header: StudyHeader,
    /// The study document.
    pub document: serde_json::Value,
    /// Aggregate and front: live while the study runs here, else as last stored.
    pub results: StudyResults,
    /// Runs stored per second since the study started in this process (running only).
    pub throughput_runs_per_s: Option<f64>,
    /// Seconds to go at that rate (running only).
    pub eta_s: Option<f64>,
}

/// Progress of a running study, as its live channel carries it.
#[derive(Clone, Debug, Serialize)]
pub struct StudyProgress {
    /// Current status.
    pub status: &'static str,
    /// Runs stored.
    pub runs_done: i64,
    /// Of those, not completed.
    pub runs_failed: i64,
    /// Runs in all.
    pub runs_total: i64,
    /// Runs stored per second since the study started in this process.
    pub throughput_runs_per_s: f64,
    /// Seconds to go at that rate.
    pub eta_s: Option<f64>,
    /// The aggregate so far.
    pub aggregate: Aggregate,
    /// The front so far.
    pub front: Front,
}

/// A study accepted.
#[derive(Debug)]
pub struct SubmittedStudy {
    /// Its state as stored.
    pub header: StudyHeader,
    /// Whether this answers a repeated idempotency key with the first submission's study.
    pub replayed: bool,
}

/// A run's row, flown on a worker, on its way to the store.
struct Flown {
    row: RunRow,
    json: String,
}

/// Which runs a study still has to hand out.
struct Dispatch {
    /// The next index to look at.
    next: usize,
    /// Runs stored before this process took the study over (a bit per run), skipped.
    stored: Vec<u64>,
}

impl Dispatch {
    fn is_stored(&self, i: usize) -> bool {
        self.stored
            .get(i / 64)
            .is_some_and(|w| w & (1u64 << (i % 64)) != 0)
    }
}

/// A study being flown in this process: the task source the workers take its runs
/// from, and the state its collector and readers share.
struct Active {
    id: String,
    study: Arc<Study>,
    caps: Caps,
    total: usize,
    dispatch: Mutex<Dispatch>,
    in_flight: AtomicUsize,
    cancelled: AtomicBool,
    rows: mpsc::UnboundedSender<Flown>,
    progress: watch::Sender<Arc<StudyProgress>>,
}

impl TaskSource for Active {
    fn next_task(&self) -> Option<Task> {
        if self.cancelled.load(Ordering::SeqCst) || self.in_flight.load(Ordering::SeqCst) >= WINDOW
        {
            return None;
        }
        let i = {
            let mut d = self.dispatch.lock().unwrap_or_else(|p| p.into_inner());
            while d.next < self.total && d.is_stored(d.next) {
                d.next += 1;
            }
            if d.next >= self.total {
                return None;
            }
            d.next += 1;
            d.next - 1
        };
        self.in_flight.fetch_add(1, Ordering::SeqCst);
        let (study, caps, rows) = (self.study.clone(), self.caps, self.rows.clone());
        Some(Box::new(move || {
            let row = fly_study_run(&study, i, &caps);
            let json = serde_json::to_string(&row).unwrap_or_else(|e| {
                format!("{{\"index\": {i}, \"outcome\": \"error\", \"error\": \"cannot encode the row: {e}\"}}")
            });
            // a closed channel is a study deleted while the run flew
            let _ = rows.send(Flown { row, json });
        }))
    }

    fn exhausted(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
            || self.dispatch.lock().unwrap_or_else(|p| p.into_inner()).next >= self.total
    }
}

/// The studies being flown in this process.
#[derive(Default)]
pub struct StudyRegistry {
    active: Mutex<HashMap<String, Arc<Active>>>,
}

impl StudyRegistry {
    fn get(&self, id: &str) -> Option<Arc<Active>> {
        self.lock().get(id).cloned()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<Active>>> {
        self.active.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Why a study's document is refused, as the document's own error. Every rule of a
/// study is one between its fields (a parameter's values and the base they are written
/// into, a design and its samples), hence `invalid_combination`; what a schema can
/// state of it (an objective's name, at least one parameter) the API's schema states.
fn refused(e: StudyError) -> ServiceError {
    let message = match e.run {
        Some(run) if !e.message.starts_with("run ") => format!("run {run}: {}", e.message),
        _ => e.message,
    };
    SpecError::combination(e.field, message).into()
}

fn now() -> OffsetDateTime {
    OffsetDateTime::now_utc()
}

impl Service {
    /// Accept a study: resolve its base document's stored plan or world, validate
    /// every run's document (on the blocking pool), store it `queued` and start flying
    /// it. Nothing is stored when any run is refused.
    pub async fn submit_study(
        &self,
        mut doc: StudyDocument,
        name: Option<String>,
        idempotency_key: Option<&str>,
    ) -> ServiceResult<SubmittedStudy> {
        let request =
            serde_json::to_vec(&doc).map_err(|e| ServiceError::internal("encoding", e))?;
        let key = idempotency_key
            .filter(|k| !k.is_empty())
            .map(|k| (sha256_hex(k.as_bytes()), sha256_hex(&request)));
        if let Some((k, hash)) = &key
            && let Some(existing) = self.store.idempotency_get(SCOPE_STUDIES, k).await?
        {
            return self
                .replayed_study(hash, &existing.body_sha256_hex, &existing.target_id)
                .await;
        }
        if let Some(n) = &name
            && n.chars().count() > MAX_STUDY_NAME_CHARS
        {
            return Err(SpecError::new(
                "name",
                format!("must be at most {MAX_STUDY_NAME_CHARS} characters"),
            )
            .into());
        }
        // a base that names a stored plan or world flies what they hold, inline, so the
        // study's runs do not change if they are deleted
        let base: FlightDocument = serde_json::from_value(doc.base.clone()).map_err(|e| {
            ServiceError::from(SpecError::new(
                "base",
                format!("not a flight document: {e}"),
            ))
        })?;
        if base.plan_id.is_some() || base.world_id.is_some() {
            let resolved = self.resolve_document(&base).await.map_err(|e| match e {
                ServiceError::Invalid(s) => SpecError {
                    field: format!("base.{}", s.field),
                    ..s
                }
                .into(),
                other => other,
            })?;
            doc.base = serde_json::to_value(&resolved)
                .map_err(|e| ServiceError::internal("encoding", e))?;
        }
        let (caps, max_runs) = (self.caps, self.max_study_runs);
        let checked = doc.clone();
        let study = self
            .compute(false, move || {
                Study::new(&checked, &caps, max_runs).map_err(refused)
            })
            .await?;
        if doc.keep_telemetry == KeepTelemetryDoc::All && study.runs() > MAX_KEPT_RUNS {
            return Err(SpecError::new(
                "keep_telemetry",
                format!(
                    "all keeps every run's telemetry, for studies of at most {MAX_KEPT_RUNS} runs; \
                     this one has {}: keep the front's, or none",
                    study.runs()
                ),
            )
            .into());
        }
        let id = new_id();
        let document =
            serde_json::to_string(&doc).map_err(|e| ServiceError::internal("encoding", e))?;
        let record = StudyRecord::new(id.clone(), now(), name, study.runs() as i64, document);
        self.store.insert_study(&record).await?;
        if let Some((k, hash)) = &key {
            let put = self
                .store
                .idempotency_put(&IdemRecord {
                    scope: SCOPE_STUDIES.to_string(),
                    key: k.clone(),
                    body_sha256_hex: hash.clone(),
                    target_id: id.clone(),
                    created_at: now(),
                })
                .await;
            match put {
                Ok(IdemOutcome::Stored) => {}
                Ok(IdemOutcome::Existing(existing)) => {
                    // another request with the key won the race: its study stands
                    let _ = self.store.delete_study(&id).await;
                    return self
                        .replayed_study(hash, &existing.body_sha256_hex, &existing.target_id)
                        .await;
                }
                Err(e) => {
                    let _ = self.store.delete_study(&id).await;
                    return Err(e.into());
                }
            }
        }
        self.activate(
            &record,
            Arc::new(study),
            Dispatch {
                next: 0,
                stored: Vec::new(),
            },
            None,
            None,
        );
        Ok(SubmittedStudy {
            header: record.header,
            replayed: false,
        })
    }

    async fn replayed_study(
        &self,
        hash: &str,
        stored_hash: &str,
        id: &str,
    ) -> ServiceResult<SubmittedStudy> {
        if hash != stored_hash {
            return Err(SpecError::combination(
                "Idempotency-Key",
                "this key was used with another document; use a new key for a new study",
            )
            .into());
        }
        match self.store.get_study(id).await? {
            Some(rec) => Ok(SubmittedStudy {
                header: rec.header,
                replayed: true,
            }),
            None => Err(ServiceError::Conflict(format!(
                "the study {id} made with this idempotency key was deleted"
            ))),
        }
    }

    /// Start flying a stored study: its collector task, and its runs in the pool's
    /// background work. `aggregate` and `front` hold what earlier runs gave (after a
    /// restart), or are empty.
    fn activate(
        &self,
        record: &StudyRecord,
        study: Arc<Study>,
        dispatch: Dispatch,
        aggregate: Option<AggregateBuilder>,
        front: Option<FrontBuilder>,
    ) {
        let (tx, rx) = mpsc::unbounded_channel();
        let h = &record.header;
        let aggregate = aggregate.unwrap_or_else(|| AggregateBuilder::new(&study.objectives));
        let front = front.unwrap_or_else(|| study.front_builder());
        let progress = StudyProgress {
            status: StudyStatus::Running.as_str(),
            runs_done: h.runs_done,
            runs_failed: h.runs_failed,
            runs_total: h.runs_total,
            throughput_runs_per_s: 0.0,
            eta_s: None,
            aggregate: aggregate.aggregate(),
            front: front.front(),
        };
        let active = Arc::new(Active {
            id: h.id.clone(),
            total: study.runs(),
            study,
            caps: self.caps,
            dispatch: Mutex::new(dispatch),
            in_flight: AtomicUsize::new(0),
            cancelled: AtomicBool::new(false),
            rows: tx,
            progress: watch::channel(Arc::new(progress)).0,
        });
        self.studies.lock().insert(h.id.clone(), active.clone());
        let service = self.clone();
        let keep = serde_json::from_str::<StudyDocument>(&record.document)
            .map(|d| d.keep_telemetry)
            .unwrap_or_default();
        let (done, failed) = (h.runs_done, h.runs_failed);
        tokio::spawn(async move {
            service
                .collect(active, rx, aggregate, front, done, failed, keep)
                .await;
        });
    }

    /// The collector of one study: stores its rows in batches, folds them into the
    /// aggregate and the front, publishes progress, and finishes the study.
    #[allow(clippy::too_many_arguments)]
    async fn collect(
        &self,
        active: Arc<Active>,
        mut rx: mpsc::UnboundedReceiver<Flown>,
        mut aggregate: AggregateBuilder,
        mut front: FrontBuilder,
        mut done: i64,
        mut failed: i64,
        keep: KeepTelemetryDoc,
    ) {
        let id = active.id.clone();
        let background: Arc<Background> = self.pool.background().clone();
        match self
            .store
            .set_study_status(&id, StudyStatus::Running, now(), None)
            .await
        {
            Ok(_) => {}
            Err(e) => tracing::warn!(study = %id, error = %e, "could not mark the study running"),
        }
        background.add(active.clone());
        let (t0, done0) = (Instant::now(), done);
        let total = active.total as i64;
        let mut batch: Vec<Flown> = Vec::with_capacity(BATCH);
        let mut flushed = Instant::now();
        let mut results_saved = Instant::now();
        loop {
            let all_in = done + batch.len() as i64 >= total;
            // cancelled, and every run handed out is in the batch
            let drained = active.cancelled.load(Ordering::SeqCst)
                && active.in_flight.load(Ordering::SeqCst) <= batch.len();
            let due = batch.len() >= BATCH || all_in || drained || flushed.elapsed() >= FLUSH_EVERY;
            if batch.is_empty() || !due {
                if all_in || drained {
                    break;
                }
                match tokio::time::timeout(FLUSH_EVERY, rx.recv()).await {
                    Ok(Some(f)) => batch.push(f),
                    Ok(None) => break,
                    Err(_) => {}
                }
                continue;
            }
            flushed = Instant::now();
            let records: Vec<StudyRunRecord> = batch
                .iter()
                .map(|f| StudyRunRecord {
                    index: f.row.index as i64,
                    failed: f.row.outcome != "completed",
                    row: f.json.clone(),
                    flight_id: None,
                })
                .collect();
            let n = batch.len();
            for f in batch.drain(..) {
                let report = f
                    .row
                    .report
                    .as_ref()
                    .and_then(|r| serde_json::to_value(r).ok());
                aggregate.add(&f.row.outcome, report.as_ref());
                failed += i64::from(f.row.outcome != "completed");
                front.add(f.row);
            }
            done += n as i64;
            let results = StudyResults {
                aggregate: aggregate.aggregate(),
                front: front.front(),
            };
            let text = if results_saved.elapsed() >= RESULTS_EVERY || done >= total {
                results_saved = Instant::now();
                serde_json::to_string(&results).ok()
            } else {
                None
            };
            if !self.store_batch(&id, &records, text.as_deref()).await {
                // the study is gone (deleted) or the store refuses it for good
                active.cancelled.store(true, Ordering::SeqCst);
                break;
            }
            active.in_flight.fetch_sub(n, Ordering::SeqCst);
            background.wake();
            let secs = t0.elapsed().as_secs_f64().max(1e-6);
            let rate = (done - done0) as f64 / secs;
            active.progress.send_replace(Arc::new(StudyProgress {
                status: StudyStatus::Running.as_str(),
                runs_done: done,
                runs_failed: failed,
                runs_total: total,
                throughput_runs_per_s: rate,
                eta_s: (rate > 0.0).then(|| (total - done) as f64 / rate),
                aggregate: results.aggregate,
                front: results.front,
            }));
        }
        let cancelled = active.cancelled.load(Ordering::SeqCst);
        if !cancelled && done >= total {
            self.keep_telemetry(&active, keep, &front.front()).await;
            let final_front = front.finish();
            let results = StudyResults {
                aggregate: aggregate.aggregate(),
                front: final_front.clone(),
            };
            if let Ok(text) = serde_json::to_string(&results) {
                self.store_batch(&id, &[], Some(&text)).await;
            }
            match self
                .store
                .set_study_status(&id, StudyStatus::Completed, now(), None)
                .await
            {
                Ok(_) => {}
                Err(e) => {
                    tracing::warn!(study = %id, error = %e, "could not mark the study completed")
                }
            }
            active.progress.send_replace(Arc::new(StudyProgress {
                status: StudyStatus::Completed.as_str(),
                runs_done: done,
                runs_failed: failed,
                runs_total: total,
                throughput_runs_per_s: (done - done0) as f64 / t0.elapsed().as_secs_f64().max(1e-6),
                eta_s: Some(0.0),
                aggregate: results.aggregate,
                front: final_front,
            }));
        } else {
            // a stopped study is read from the store: leave it the latest results
            let results = StudyResults {
                aggregate: aggregate.aggregate(),
                front: front.front(),
            };
            if let Ok(text) = serde_json::to_string(&results) {
                self.store_batch(&id, &[], Some(&text)).await;
            }
            let last = active.progress.borrow().clone();
            active.progress.send_replace(Arc::new(StudyProgress {
                status: StudyStatus::Cancelled.as_str(),
                ..(*last).clone()
            }));
        }
        self.studies.lock().remove(&id);
        background.wake();
    }

    /// Store a batch, retrying while the store is unavailable. False when the study is
    /// gone or the store refuses the batch for good.
    async fn store_batch(&self, id: &str, runs: &[StudyRunRecord], results: Option<&str>) -> bool {
        let mut delay = Duration::from_millis(50);
        loop {
            match self.store.add_study_runs(id, runs, results).await {
                Ok(_) => return true,
                Err(e) if e.is_unavailable() => {
                    tracing::warn!(study = %id, error = %e, "store unavailable; retrying");
                    tokio::time::sleep(delay).await;
                    delay = (delay * 2).min(Duration::from_secs(2));
                }
                Err(StoreError::Missing { .. }) => return false,
                Err(e) => {
                    tracing::error!(study = %id, error = %e, "could not store a study's runs");
                    return false;
                }
            }
        }
    }

    /// Fly again, as stored flights with their telemetry, the runs the study keeps:
    /// the front's, or all. A run already kept (before a restart) is not flown again.
    async fn keep_telemetry(&self, active: &Active, keep: KeepTelemetryDoc, front: &Front) {
        let indices: Vec<usize> = match keep {
            KeepTelemetryDoc::None => return,
            KeepTelemetryDoc::Front => front.items.iter().map(|p| p.index).collect(),
            KeepTelemetryDoc::All => (0..active.total).collect(),
        };
        for i in indices {
            match self.store.get_study_run(&active.id, i as i64).await {
                Ok(Some(r)) if r.flight_id.is_some() => continue,
                Ok(Some(_)) => {}
                _ => continue,
            }
            if let Err(e) = self.keep_run(&active.id, &active.study, i).await {
                tracing::warn!(study = %active.id, run = i, error = %e, "could not keep a run's telemetry");
            }
        }
    }

    /// Fly run `i` again as an ordinary stored flight and link it to the run.
    async fn keep_run(&self, id: &str, study: &Study, i: usize) -> ServiceResult<String> {
        let (_, mut doc) = study.run(i, &self.caps).map_err(refused)?;
        if doc.name.is_none() {
            doc.name = Some(format!("study {id} run {i}"));
        }
        // the queue may be full of flights: wait for a place rather than lose the run
        let mut delay = Duration::from_millis(20);
        let flight = loop {
            match self.submit_flight(&doc, None).await {
                Ok(f) => break f,
                Err(ServiceError::QueueFull { .. }) => {
                    tokio::time::sleep(delay).await;
                    delay = (delay * 2).min(Duration::from_secs(1));
                }
                Err(e) => return Err(e),
            }
        };
        let flight_id = flight.record.id;
        self.store
            .set_study_run_flight(id, i as i64, &flight_id)
            .await?;
        Ok(flight_id)
    }

    /// Fly run `i` of a study again as an ordinary flight (the dashboard's "fly this
    /// run"), returning the flight.
    pub async fn fly_study_run_again(
        &self,
        id: &str,
        i: u64,
    ) -> ServiceResult<crate::store::FlightRecord> {
        let rec = self.study_record(id).await?;
        let doc: StudyDocument = serde_json::from_str(&rec.document)
            .map_err(|e| ServiceError::internal("stored study unreadable", e))?;
        // validated when it was accepted; each run is checked again as it is built
        let max_runs = (rec.header.runs_total.max(0) as usize).max(1);
        let study = Study::accepted(&doc, max_runs).map_err(refused)?;
        let i = usize::try_from(i)
            .ok()
            .filter(|i| *i < study.runs())
            .ok_or_else(|| ServiceError::NotFound {
                what: "study run",
                id: format!("{id}/{i}"),
            })?;
        let (_, mut doc) = study.run(i, &self.caps).map_err(refused)?;
        if doc.name.is_none() {
            doc.name = Some(format!("study {id} run {i}"));
        }
        Ok(self.submit_flight(&doc, None).await?.record)
    }

    async fn study_record(&self, id: &str) -> ServiceResult<StudyRecord> {
        self.store
            .get_study(id)
            .await?
            .ok_or_else(|| ServiceError::NotFound {
                what: "study",
                id: id.to_string(),
            })
    }

    /// A study: its state, document and results.
    pub async fn study(&self, id: &str) -> ServiceResult<StudyView> {
        let rec = self.study_record(id).await?;
        let document = serde_json::from_str(&rec.document)
            .map_err(|e| ServiceError::internal("stored study unreadable", e))?;
        let live = self.studies.get(id).map(|a| a.progress.borrow().clone());
        let (results, throughput, eta) = match live {
            Some(p) if !rec.header.status.is_finished() => (
                StudyResults {
                    aggregate: p.aggregate.clone(),
                    front: p.front.clone(),
                },
                Some(p.throughput_runs_per_s),
                p.eta_s,
            ),
            _ => (
                rec.results
                    .as_deref()
                    .and_then(|t| serde_json::from_str(t).ok())
                    .unwrap_or_default(),
                None,
                None,
            ),
        };
        let mut header = rec.header;
        if let Some(a) = self.studies.get(id) {
            // the live counters run ahead of the header read a moment ago
            let p = a.progress.borrow();
            header.runs_done = header.runs_done.max(p.runs_done);
            header.runs_failed = header.runs_failed.max(p.runs_failed);
        }
        Ok(StudyView {
            header,
            document,
            results,
            throughput_runs_per_s: throughput,
            eta_s: eta,
        })
    }

    /// A page of studies, newest first.
    pub async fn list_studies(&self, limit: u32, cursor: Option<&str>) -> ServiceResult<StudyPage> {
        Ok(self.store.list_studies(limit, cursor).await?)
    }

    /// A page of a study's runs, by index.
    pub async fn study_runs(
        &self,
        id: &str,
        limit: u32,
        cursor: Option<&str>,
    ) -> ServiceResult<StudyRunPage> {
        self.study_record(id).await?;
        Ok(self.store.list_study_runs(id, limit, cursor).await?)
    }

    /// The live progress of a study flying in this process.
    pub fn study_progress(&self, id: &str) -> Option<watch::Receiver<Arc<StudyProgress>>> {
        self.studies.get(id).map(|a| a.progress.subscribe())
    }

    /// Stop a study: no run starts after this; the runs in flight are stored.
    pub async fn cancel_study(&self, id: &str) -> ServiceResult<StudyView> {
        let rec = self.study_record(id).await?;
        if rec.header.status.is_finished() {
            return Err(ServiceError::Conflict(format!(
                "the study is already {}",
                rec.header.status
            )));
        }
        if let Some(a) = self.studies.get(id) {
            a.cancelled.store(true, Ordering::SeqCst);
        }
        self.store
            .set_study_status(id, StudyStatus::Cancelled, now(), None)
            .await?;
        self.study(id).await
    }

    /// Delete a study and its runs (stopping it first); the flights it kept stay.
    pub async fn delete_study(&self, id: &str) -> ServiceResult<()> {
        if let Some(a) = self.studies.get(id) {
            a.cancelled.store(true, Ordering::SeqCst);
            let _ = self
                .store
                .set_study_status(id, StudyStatus::Cancelled, now(), None)
                .await;
        }
        if self.store.delete_study(id).await? {
            Ok(())
        } else {
            Err(ServiceError::NotFound {
                what: "study",
                id: id.to_string(),
            })
        }
    }

    /// Resume every unfinished study of a previous process: its stored runs are read
    /// back into the aggregate and the front, and the others are flown. Returns how
    /// many were resumed; one whose document no longer validates is marked failed.
    pub async fn resume_studies(&self) -> ServiceResult<usize> {
        let unfinished = self.store.unfinished_studies().await?;
        let mut resumed = 0;
        for rec in unfinished {
            let id = rec.header.id.clone();
            match self.resume(&rec).await {
                Ok(()) => resumed += 1,
                Err(e) => {
                    tracing::warn!(study = %id, error = %e, "could not resume a study");
                    let _ = self
                        .store
                        .set_study_status(
                            &id,
                            StudyStatus::Failed,
                            now(),
                            Some(&format!("could not be resumed after a restart: {e}")),
                        )
                        .await;
                }
            }
        }
        if resumed > 0 {
            tracing::info!(count = resumed, "resumed unfinished studies");
        }
        Ok(resumed)
    }

    async fn resume(&self, rec: &StudyRecord) -> ServiceResult<()> {
        let doc: StudyDocument = serde_json::from_str(&rec.document)
            .map_err(|e| ServiceError::internal("stored study unreadable", e))?;
        let max_runs = (rec.header.runs_total.max(0) as usize).max(1);
        let study = Study::accepted(&doc, max_runs).map_err(refused)?;
        let mut aggregate = AggregateBuilder::new(&study.objectives);
        let mut front = study.front_builder();
        let mut stored = vec![0u64; study.runs().div_ceil(64)];
        let mut cursor: Option<String> = None;
        loop {
            let page = self
                .store
                .list_study_runs(
                    &rec.header.id,
                    crate::store::MAX_PAGE_LIMIT,
                    cursor.as_deref(),
                )
                .await?;
            for r in &page.items {
                let i = r.index as usize;
                if let Some(w) = stored.get_mut(i / 64) {
                    *w |= 1u64 << (i % 64);
                }
                let Ok(row) = serde_json::from_str::<RunRow>(&r.row) else {
                    continue;
                };
                let report = row
                    .report
                    .as_ref()
                    .and_then(|r| serde_json::to_value(r).ok());
                aggregate.add(&row.outcome, report.as_ref());
                front.add(row);
            }
            match page.next_cursor {
                Some(c) => cursor = Some(c),
                None => break,
            }
        }
        self.activate(
            rec,
            Arc::new(study),
            Dispatch { next: 0, stored },
            Some(aggregate),
            Some(front),
        );
        Ok(())
    }
}
