//! The worker pool: a bounded queue of accepted flights, a fixed number of workers, and
//! the live hub that fans frames out to WebSocket subscribers.
//!
//! Simulations are CPU-bound, so the workers are threads of their own (named
//! `quadflight-sim-N`, one per worker), never the async executor's threads, and HTTP stays
//! responsive with every worker busy. They run at a lower scheduling priority (nice +10 on
//! Linux): the async threads and the store's writer, which a flight's progress also waits
//! for, take a core the moment they need one, and the simulations use every cycle that is
//! left. A worker takes the next job from the queue itself, flies it and encodes the
//! result; recording the start (alongside the flight) and storing the result (afterwards,
//! a bounded number per worker) are async tasks it spawns, so a worker never waits for
//! the store or for an async thread to pass it work. At most `workers` simulations run at
//! once.

use crate::flight::{FlightReport, FlightSpec, Frame, Outcome, TelemetrySink, fly};
use crate::planner::Plan;
use crate::store::{Finish, FlightStatus, RunStore, StoreError};
use std::collections::HashMap;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use tokio::sync::{Semaphore, broadcast, mpsc, watch};

/// One accepted flight, ready to fly.
pub struct Job {
    /// Flight id.
    pub id: String,
    /// Validated spec.
    pub spec: FlightSpec,
    /// Its plan (shared with the live hub, which serves it to Foxglove clients).
    pub plan: Arc<Plan>,
}

/// What the live hub broadcasts about one flight.
#[derive(Clone, Debug)]
pub enum LiveEvent {
    /// A telemetry frame, shared by every subscriber.
    Frame(Arc<LiveFrame>),
    /// The flight's status changed.
    Status(FlightStatus),
    /// The flight is finished and its final state is in the store.
    Done,
}

/// Capacity of each flight's broadcast channel; a subscriber further behind than this is
/// told how many messages it skipped.
pub const LIVE_CHANNEL_CAPACITY: usize = 512;

/// One frame as the hub broadcasts it: the frame, and its JSON WebSocket message encoded
/// once for all subscribers that want it.
#[derive(Debug)]
pub struct LiveFrame {
    /// The frame.
    pub frame: Frame,
    json: OnceLock<Arc<str>>,
}

impl LiveFrame {
    /// Wrap a frame.
    pub fn new(frame: Frame) -> Self {
        LiveFrame {
            frame,
            json: OnceLock::new(),
        }
    }

    /// The `{"type":"frame",...}` message, encoded on first use.
    pub fn json(&self) -> &Arc<str> {
        self.json.get_or_init(|| frame_message(&self.frame))
    }
}

/// What the hub broadcasts about the set of flights.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HubEvent {
    /// The flight with this id started flying.
    Running(String),
    /// The flight with this id left the hub (finished, cancelled or given up).
    Ended(String),
}

/// The live side of one queued or running flight.
pub struct LiveFlight {
    frames: Mutex<LiveFrames>,
    tx: broadcast::Sender<LiveEvent>,
    cancel: AtomicBool,
    plan: Arc<Plan>,
    started_ns: AtomicU64,
}

struct LiveFrames {
    frames: Vec<Frame>,
    status: FlightStatus,
}

/// How many frames came before a subscription, and the subscription that continues
/// exactly after them. The backlog is not copied: read it in batches with
/// [`LiveFlight::frames_between`], so a late joiner costs a batch, not a flight.
pub struct Attachment {
    /// Status at the moment of attaching.
    pub status: FlightStatus,
    /// Number of frames recorded before attaching (indices `0..backlog`).
    pub backlog: usize,
    /// Everything after.
    pub rx: broadcast::Receiver<LiveEvent>,
}

impl LiveFlight {
    fn new(plan: Arc<Plan>) -> Self {
        let (tx, _) = broadcast::channel(LIVE_CHANNEL_CAPACITY);
        LiveFlight {
            frames: Mutex::new(LiveFrames {
                frames: Vec::new(),
                status: FlightStatus::Queued,
            }),
            tx,
            cancel: AtomicBool::new(false),
            plan,
            started_ns: AtomicU64::new(0),
        }
    }

    /// The flight's plan.
    pub fn plan(&self) -> &Arc<Plan> {
        &self.plan
    }

    /// When it started flying (ns since the Unix epoch; 0 while queued).
    pub fn started_ns(&self) -> u64 {
        self.started_ns.load(Ordering::SeqCst)
    }

    /// Current status.
    pub fn status(&self) -> FlightStatus {
        self.lock().status
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, LiveFrames> {
        // a panic while holding the lock only ever interrupts a push; the data stays usable
        self.frames.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn push(&self, f: &Frame) {
        let mut g = self.lock();
        g.frames.push(*f);
        if self.tx.receiver_count() > 0 {
            let lf = LiveFrame::new(*f);
            // encode here, on the simulation thread, rather than on an async thread
            lf.json();
            let _ = self.tx.send(LiveEvent::Frame(Arc::new(lf)));
        }
    }

    fn set_status(&self, s: FlightStatus) {
        let mut g = self.lock();
        g.status = s;
        let _ = self.tx.send(LiveEvent::Status(s));
    }

    /// Frames so far (for the telemetry endpoint while a flight runs).
    pub fn frames(&self) -> Vec<Frame> {
        self.lock().frames.clone()
    }

    /// Make room for `n` frames at once rather than growing step by step.
    fn reserve(&self, n: usize) {
        let mut g = self.lock();
        let more = n.saturating_sub(g.frames.len());
        g.frames.reserve(more);
    }

    /// The stored form of the frames so far, encoded in place: no copy of the flight,
    /// and late subscribers still find the frames until the store has the result.
    fn encode(&self) -> Vec<u8> {
        encode_telemetry(&self.lock().frames)
    }

    /// Follow what happens from now on, without the backlog.
    pub fn subscribe(&self) -> broadcast::Receiver<LiveEvent> {
        self.tx.subscribe()
    }

    /// Attach a subscriber: the size of the backlog and the stream that follows it,
    /// with no gap.
    pub fn attach(&self) -> Attachment {
        let g = self.lock();
        Attachment {
            status: g.status,
            backlog: g.frames.len(),
            rx: self.tx.subscribe(),
        }
    }

    /// A copy of the recorded frames with indices in `from..to` (clamped to what exists).
    pub fn frames_between(&self, from: usize, to: usize) -> Vec<Frame> {
        let g = self.lock();
        let to = to.min(g.frames.len());
        g.frames[from.min(to)..to].to_vec()
    }
}

/// Encode a frame as the WebSocket message `{"type":"frame", ...frame fields}`.
pub fn frame_message(f: &Frame) -> Arc<str> {
    let mut v = serde_json::to_value(f).unwrap_or(serde_json::Value::Null);
    if let serde_json::Value::Object(m) = &mut v {
        m.insert("type".into(), "frame".into());
    }
    Arc::from(v.to_string())
}

/// Capacity of the hub's channel of [`HubEvent`]s.
pub const HUB_CHANNEL_CAPACITY: usize = 1024;

/// Live flights of this process by id.
pub struct LiveHub {
    flights: Mutex<HashMap<String, Arc<LiveFlight>>>,
    events: broadcast::Sender<HubEvent>,
}

impl Default for LiveHub {
    fn default() -> Self {
        LiveHub {
            flights: Mutex::new(HashMap::new()),
            events: broadcast::channel(HUB_CHANNEL_CAPACITY).0,
        }
    }
}

impl LiveHub {
    fn map(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<LiveFlight>>> {
        self.flights.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn register(&self, job: &Job) -> Arc<LiveFlight> {
        self.map()
            .entry(job.id.clone())
            .or_insert_with(|| Arc::new(LiveFlight::new(job.plan.clone())))
            .clone()
    }

    fn remove(&self, id: &str) {
        if self.map().remove(id).is_some() {
            let _ = self.events.send(HubEvent::Ended(id.to_string()));
        }
    }

    fn set_running(&self, id: &str, live: &LiveFlight, started: OffsetDateTime) {
        let ns = u64::try_from(started.unix_timestamp_nanos()).unwrap_or(0);
        live.started_ns.store(ns, Ordering::SeqCst);
        live.set_status(FlightStatus::Running);
        let _ = self.events.send(HubEvent::Running(id.to_string()));
    }

    /// Follow flights starting and ending. Subscribe before reading [`Self::running`] so
    /// nothing falls between the two.
    pub fn subscribe(&self) -> broadcast::Receiver<HubEvent> {
        self.events.subscribe()
    }

    /// The flights flying now, by id.
    pub fn running(&self) -> Vec<(String, Arc<LiveFlight>)> {
        let mut v: Vec<_> = self
            .map()
            .iter()
            .filter(|(_, l)| l.status() == FlightStatus::Running)
            .map(|(k, l)| (k.clone(), l.clone()))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// The live flight with this id, if it is queued or running here.
    pub fn get(&self, id: &str) -> Option<Arc<LiveFlight>> {
        self.map().get(id).cloned()
    }

    /// Number of live flights.
    pub fn len(&self) -> usize {
        self.map().len()
    }

    /// True when no flight is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How much lower than the service's own threads the simulation threads are scheduled
/// (a nice increment; Linux only). Measured on two cores with both workers busy: with
/// equal priority the store's writer and the HTTP threads queued behind the simulations
/// for their time slices, the writer became the limit and the workers sat idle 40 % of
/// the time waiting for it; at +10 they simulate 99 % of the time.
pub const SIM_NICE_INCREMENT: i32 = 10;

/// Lower the calling thread's scheduling priority by [`SIM_NICE_INCREMENT`]. On Linux the
/// nice value belongs to the thread, so only the simulation threads are affected. Failure
/// (a seccomp filter, say) only costs the benefit, so it is logged and ignored.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: `nice` has no memory-safety preconditions (it only changes the calling
        // thread's nice value), and `__errno_location` points at this thread's errno.
        // (-1 is also a valid new nice value, so errno is what tells failure apart)
        let failed = unsafe {
            *libc::__errno_location() = 0;
            libc::nice(SIM_NICE_INCREMENT) == -1 && *libc::__errno_location() != 0
        };
        if failed {
            let e = std::io::Error::last_os_error();
            tracing::debug!(error = %e, "could not lower a simulation thread's priority");
        }
    }
}

/// A test-only hook run on the simulation thread before a flight flies (used to inject
/// panics). `None` in production.
pub type FaultHook = Arc<dyn Fn(&str) + Send + Sync>;

/// Pool settings.
#[derive(Clone)]
pub struct PoolConfig {
    /// Simulations that may run at once.
    pub workers: usize,
    /// Accepted flights that may wait for a worker.
    pub queue_capacity: usize,
    /// Test hook; keep `None`.
    pub fault_hook: Option<FaultHook>,
}

/// Counters for `/metrics`.
#[derive(Default)]
pub struct PoolStats {
    /// Flights that ran to the end (any outcome).
    pub flown: AtomicU64,
    /// Flights that failed (service error or panic).
    pub failed: AtomicU64,
    /// Simulated time, in microseconds.
    pub sim_micros: AtomicU64,
    /// Wall time spent simulating, in microseconds.
    pub wall_micros: AtomicU64,
    /// Simulations running now.
    pub running: AtomicUsize,
}

/// The queue was full; nothing was accepted.
#[derive(Debug, thiserror::Error)]
#[error("the flight queue is full")]
pub struct QueueFull;

/// A reserved place in the queue: accepting a flight is reserve, persist, then send, so a
/// full queue rejects before anything is written and a write failure releases the place.
pub struct Reservation {
    permit: mpsc::OwnedPermit<Job>,
    hub: Arc<LiveHub>,
}

impl Reservation {
    /// Enqueue the job in the reserved place.
    pub fn send(self, job: Job) {
        self.hub.register(&job);
        self.permit.send(job);
    }
}

/// The running pool.
pub struct JobPool {
    tx: mpsc::Sender<Job>,
    hub: Arc<LiveHub>,
    stats: Arc<PoolStats>,
    capacity: usize,
    workers: usize,
    shutdown: watch::Sender<bool>,
    abort: Arc<AtomicBool>,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// Finished flights whose result is being stored (see `Worker::run_job`), at most
    /// [`storing_permits`] of the workers.
    storing: Arc<Semaphore>,
}

/// Finished flights per worker that may wait for the store. Each holds its frames and
/// blob (about 0.5 MB for a 12-s flight). The store's writer stalls now and then (a slow
/// fsync, a WAL checkpoint inside a commit): the workers go on simulating through a
/// stall as long as permits last, and sit idle once they run out. Measured on two cores
/// with two workers, alternately, 3 000 unpaced flights each: with 8 per worker the
/// cores were 8–28 % idle or waiting for the disk and the service did 337–474 flights/s;
/// with 16, 4–7 % and 451–526; with 32, 1–3 % and 425–570.
const STORING_PER_WORKER: usize = 32;
/// At most this many in all, whatever the number of workers (about 64 MB): with many
/// workers the writer, not the buffer, sets the pace.
const STORING_MAX: usize = 128;

/// Finished flights that may wait for the store with `workers` workers.
fn storing_permits(workers: usize) -> usize {
    workers
        .saturating_mul(STORING_PER_WORKER)
        .clamp(1, STORING_MAX)
}

impl JobPool {
    /// Start `config.workers` worker threads, which hand their async work (store writes)
    /// to the current tokio runtime. Fails only if the operating system refuses a thread.
    pub fn start(config: PoolConfig, store: Arc<dyn RunStore>) -> std::io::Result<Arc<Self>> {
        let capacity = config.queue_capacity.max(1);
        let (tx, rx) = mpsc::channel::<Job>(capacity);
        let rx = Arc::new(tokio::sync::Mutex::new(rx));
        let (shutdown, _) = watch::channel(false);
        let workers = config.workers.max(1);
        let pool = Arc::new(JobPool {
            tx,
            hub: Arc::new(LiveHub::default()),
            stats: Arc::new(PoolStats::default()),
            capacity,
            workers,
            shutdown,
            abort: Arc::new(AtomicBool::new(false)),
            threads: Mutex::new(Vec::new()),
            storing: Arc::new(Semaphore::new(storing_permits(workers))),
        });
        let rt = tokio::runtime::Handle::current();
        let mut threads = Vec::new();
        for i in 0..workers {
            let w = Worker {
                rx: rx.clone(),
                store: store.clone(),
                hub: pool.hub.clone(),
                stats: pool.stats.clone(),
                shutdown: pool.shutdown.subscribe(),
                abort: pool.abort.clone(),
                fault: config.fault_hook.clone(),
                storing: pool.storing.clone(),
                rt: rt.clone(),
            };
            let spawned = std::thread::Builder::new()
                .name(format!("quadflight-sim-{i}"))
                .spawn(move || w.run());
            match spawned {
                Ok(t) => threads.push(t),
                Err(e) => {
                    // the threads already started end when they see the shutdown
                    let _ = pool.shutdown.send(true);
                    return Err(e);
                }
            }
        }
        *pool.threads.lock().unwrap_or_else(|p| p.into_inner()) = threads;
        Ok(pool)
    }

    /// Reserve a place in the queue, or fail at once if it is full or shutting down.
    pub fn try_reserve(&self) -> Result<Reservation, QueueFull> {
        if *self.shutdown.borrow() {
            return Err(QueueFull);
        }
        let permit = self.tx.clone().try_reserve_owned().map_err(|_| QueueFull)?;
        Ok(Reservation {
            permit,
            hub: self.hub.clone(),
        })
    }

    /// Enqueue, waiting for a place (used when re-queueing flights at start).
    pub async fn enqueue_waiting(&self, job: Job) -> bool {
        self.hub.register(&job);
        let id = job.id.clone();
        if self.tx.send(job).await.is_err() {
            self.hub.remove(&id);
            return false;
        }
        true
    }

    /// Flights waiting for a worker.
    pub fn queue_depth(&self) -> usize {
        self.capacity - self.tx.capacity()
    }

    /// Queue capacity.
    pub fn queue_capacity(&self) -> usize {
        self.capacity
    }

    /// Number of workers.
    pub fn workers(&self) -> usize {
        self.workers
    }

    /// True while every worker thread is alive and no shutdown was asked for.
    pub fn healthy(&self) -> bool {
        !*self.shutdown.borrow()
            && self
                .threads
                .lock()
                .map(|t| t.iter().all(|h| !h.is_finished()))
                .unwrap_or(false)
    }

    /// The live hub.
    pub fn hub(&self) -> &Arc<LiveHub> {
        &self.hub
    }

    /// Counters.
    pub fn stats(&self) -> &PoolStats {
        &self.stats
    }

    /// Ask a running flight to stop; it ends `cancelled`. False if it is not running here.
    pub fn cancel_running(&self, id: &str) -> bool {
        match self.hub.get(id) {
            Some(f) => {
                f.cancel.store(true, Ordering::SeqCst);
                true
            }
            None => false,
        }
    }

    /// Stop taking jobs, give running flights `grace` to finish, then abort the rest
    /// (they stay `running` in the store and are re-run at the next start).
    pub async fn shutdown(&self, grace: Duration) {
        let _ = self.shutdown.send(true);
        let deadline = Instant::now() + grace;
        while self.stats.running.load(Ordering::SeqCst) > 0 && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        self.abort.store(true, Ordering::SeqCst);
        // the workers stop within a physics step of the abort; wait for them, bounded
        let threads = std::mem::take(&mut *self.threads.lock().unwrap_or_else(|p| p.into_inner()));
        let deadline = Instant::now() + Duration::from_secs(2);
        while threads.iter().any(|t| !t.is_finished()) && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        // results still on their way to the store
        let all = u32::try_from(storing_permits(self.workers)).unwrap_or(u32::MAX);
        let _ = tokio::time::timeout(Duration::from_secs(2), self.storing.acquire_many(all)).await;
    }
}

struct Worker {
    rx: Arc<tokio::sync::Mutex<mpsc::Receiver<Job>>>,
    store: Arc<dyn RunStore>,
    hub: Arc<LiveHub>,
    stats: Arc<PoolStats>,
    shutdown: watch::Receiver<bool>,
    abort: Arc<AtomicBool>,
    fault: Option<FaultHook>,
    storing: Arc<Semaphore>,
    /// The runtime the worker's async work (store writes, waiting for a job) runs on.
    rt: tokio::runtime::Handle,
}

/// How a simulation ended.
enum Ran {
    /// The report, its JSON and the encoded telemetry, all made on the worker thread.
    Flew(Box<FlightReport>, serde_json::Value, Vec<u8>),
    Aborted,
    Panicked(String),
    Error(String),
}

struct LiveSink<'a> {
    live: &'a LiveFlight,
    abort: &'a AtomicBool,
    start: Instant,
    factor: f64,
}

impl TelemetrySink for LiveSink<'_> {
    fn frame(&mut self, f: &Frame) -> ControlFlow<()> {
        self.live.push(f);
        if self.factor > 0.0 {
            let target = self.start + Duration::from_secs_f64(f.t / self.factor);
            // sleep in short slices so cancellation stays prompt
            loop {
                let now = Instant::now();
                if now >= target || self.cancelled() {
                    break;
                }
                std::thread::sleep((target - now).min(Duration::from_millis(50)));
            }
        }
        ControlFlow::Continue(())
    }

    fn cancelled(&mut self) -> bool {
        self.live.cancel.load(Ordering::Relaxed) || self.abort.load(Ordering::Relaxed)
    }
}

fn now() -> OffsetDateTime {
    OffsetDateTime::now_utc()
}

/// Encode frames for storage (see [`crate::flight::encode_frames`]).
pub fn encode_telemetry(frames: &[Frame]) -> Vec<u8> {
    crate::flight::encode_frames(frames)
}

/// Decode what [`encode_telemetry`] wrote.
pub fn decode_telemetry(blob: &[u8]) -> Result<Vec<Frame>, String> {
    crate::flight::decode_frames(blob)
}

impl Worker {
    /// The worker thread: take a job (a queued one is taken at once, with no hand-off
    /// between threads), fly it, pass its result on, repeat until shutdown.
    fn run(mut self) {
        lower_priority();
        loop {
            let (rx, shutdown) = (self.rx.clone(), &mut self.shutdown);
            let job = self.rt.block_on(async move {
                let mut rx = rx.lock().await;
                tokio::select! {
                    biased;
                    _ = shutdown.wait_for(|s| *s) => None,
                    j = rx.recv() => j,
                }
            });
            let Some(job) = job else { break };
            self.run_job(job);
        }
    }

    fn run_job(&self, job: Job) {
        let id = job.id.clone();
        let Some(live) = self.hub.get(&id) else {
            return;
        };
        let started = now();
        self.hub.set_running(&id, &live, started);
        self.stats.running.fetch_add(1, Ordering::SeqCst);
        // The worker only simulates. Recording the start runs alongside (a worker that
        // waited for the write sat idle for it), and a start the store refuses (cancelled
        // while queued) stops the simulation. Storing the result is a task of its own
        // that first waits for the start to be recorded, so the two land in order.
        let mark = {
            let (store, live, id) = (self.store.clone(), live.clone(), id.clone());
            self.rt.spawn(async move {
                let marked = store.mark_running(&id, started).await;
                if !matches!(marked, Ok(true)) {
                    live.cancel.store(true, Ordering::SeqCst);
                }
                marked
            })
        };
        let t0 = Instant::now();
        let ran = self.simulate(job, &live);
        self.stats
            .wall_micros
            .fetch_add(t0.elapsed().as_micros() as u64, Ordering::Relaxed);
        let finish = match ran {
            Ran::Aborted => None,
            Ran::Flew(report, value, telemetry) => {
                self.stats
                    .sim_micros
                    .fetch_add((report.sim_time_s * 1e6) as u64, Ordering::Relaxed);
                self.stats.flown.fetch_add(1, Ordering::Relaxed);
                Some(if report.outcome == Outcome::Cancelled {
                    Finish::Cancelled {
                        report: Some(value),
                        telemetry: Some(telemetry),
                    }
                } else {
                    Finish::Completed {
                        report: value,
                        telemetry,
                    }
                })
            }
            Ran::Panicked(msg) => {
                self.stats.failed.fetch_add(1, Ordering::Relaxed);
                tracing::error!(flight = %id, panic = %msg, "simulation panicked");
                Some(Finish::Failed {
                    error: format!("internal error: the simulation panicked: {msg}"),
                })
            }
            Ran::Error(msg) => {
                self.stats.failed.fetch_add(1, Ordering::Relaxed);
                Some(Finish::Failed { error: msg })
            }
        };
        // the permits bound how many finished flights (frames and blob) wait in memory;
        // the semaphore is never closed, so this only waits
        let permit = self.rt.block_on(self.storing.clone().acquire_owned());
        let (store, hub, stats, abort) = (
            self.store.clone(),
            self.hub.clone(),
            self.stats.clone(),
            self.abort.clone(),
        );
        self.rt.spawn(async move {
            let end = |status: Option<FlightStatus>| {
                stats.running.fetch_sub(1, Ordering::SeqCst);
                if let Some(s) = status {
                    live.set_status(s);
                    let _ = live.tx.send(LiveEvent::Done);
                }
                hub.remove(&id);
            };
            let marked = mark
                .await
                .unwrap_or_else(|e| Err(StoreError::Other(e.to_string())));
            let finish = match (marked, finish) {
                (_, None) => return end(None),
                (Ok(true), Some(f)) => f,
                // cancelled or finished while queued
                (Ok(false), _) => return end(Some(FlightStatus::Cancelled)),
                (Err(e), _) => {
                    // cannot record the start: leave it queued for the next start
                    tracing::warn!(flight = %id, error = %e, "could not mark flight running");
                    return end(None);
                }
            };
            let status = finish.status();
            // the result must reach the store; retry while it is unavailable
            let mut delay = Duration::from_millis(50);
            loop {
                match store.finish_flight(&id, finish.clone(), now()).await {
                    Ok(_) => break,
                    Err(e) if e.is_unavailable() && !abort.load(Ordering::SeqCst) => {
                        tracing::warn!(flight = %id, error = %e, "store unavailable; retrying");
                        tokio::time::sleep(delay).await;
                        delay = (delay * 2).min(Duration::from_secs(2));
                    }
                    Err(e) => {
                        tracing::error!(flight = %id, error = %e, "could not store the result; it will be re-run at the next start");
                        break;
                    }
                }
            }
            end(Some(status));
            drop(permit);
        });
    }

    /// Fly `job`, recording into `live`, and encode the result: all of it CPU work, on
    /// this worker thread.
    fn simulate(&self, job: Job, live: &LiveFlight) -> Ran {
        let abort = &*self.abort;
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            if let Some(hook) = &self.fault {
                hook(&job.id);
            }
            live.reserve(expected_frames(&job.spec, &job.plan));
            let mut sink = LiveSink {
                live,
                abort,
                start: Instant::now(),
                factor: job.spec.sim.realtime_factor,
            };
            fly(&job.spec, &job.plan, &mut sink)
        }));
        match result {
            Ok(Ok(report)) => {
                if abort.load(Ordering::SeqCst) && report.outcome == Outcome::Cancelled {
                    Ran::Aborted
                } else {
                    let telemetry = live.encode();
                    let value = serde_json::to_value(&report).unwrap_or(serde_json::Value::Null);
                    Ran::Flew(Box::new(report), value, telemetry)
                }
            }
            Ok(Err(e)) => Ran::Error(e.to_string()),
            Err(p) => Ran::Panicked(panic_message(&p)),
        }
    }
}

/// Most frames reserved up front (about 29 MB); a longer record grows as it goes.
const MAX_RESERVED_FRAMES: usize = 100_000;

/// Frames a flight will record if it runs to its end, capped.
fn expected_frames(spec: &FlightSpec, plan: &Plan) -> usize {
    let s = &spec.sim;
    let mut t = plan.trajectory.duration() + s.settle_time_s;
    if let Some(m) = s.max_time_s {
        t = t.min(m);
    }
    let per_frame = s.physics_dt * f64::from(s.telemetry_every.max(1));
    let n = (t / per_frame).ceil();
    if n.is_finite() && n >= 0.0 {
        (n as usize).saturating_add(2).min(MAX_RESERVED_FRAMES)
    } else {
        2
    }
}

fn panic_message(p: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Arc<Plan> {
        let doc: crate::flight::FlightDocument =
            crate::flight::from_json(r#"{"waypoints": [[0,0,0],[1,0,1]]}"#).expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        Arc::new(crate::flight::plan_flight(&spec).expect("plan"))
    }

    #[test]
    fn the_store_buffer_grows_with_the_workers_up_to_its_cap() {
        assert_eq!(
            storing_permits(0),
            1,
            "never zero: a worker must be able to finish"
        );
        assert_eq!(storing_permits(1), STORING_PER_WORKER);
        assert_eq!(storing_permits(2), 2 * STORING_PER_WORKER);
        assert_eq!(storing_permits(1_000), STORING_MAX);
        assert_eq!(storing_permits(usize::MAX), STORING_MAX);
    }

    /// Submit `n` short flights to a pool whose fault hook records, on the thread that
    /// flies each one, that thread's name and nice value; the first flight panics.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn workers_are_named_low_priority_threads_that_survive_panics() {
        use crate::store::{MemoryStore, NewFlight};
        let seen: Arc<Mutex<Vec<(String, i32)>>> = Arc::default();
        let hook: FaultHook = {
            let seen = seen.clone();
            Arc::new(move |id: &str| {
                let name = std::thread::current().name().unwrap_or("").to_string();
                #[cfg(target_os = "linux")]
                // SAFETY: getpriority only reads the calling thread's nice value.
                let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
                #[cfg(not(target_os = "linux"))]
                let nice = 0;
                seen.lock().expect("lock").push((name, nice));
                assert!(id != "f0", "injected panic");
            })
        };
        let store: Arc<dyn RunStore> = Arc::new(MemoryStore::new());
        let pool = JobPool::start(
            PoolConfig {
                workers: 2,
                queue_capacity: 8,
                fault_hook: Some(hook),
            },
            store.clone(),
        )
        .expect("pool");
        let ids: Vec<String> = (0..4).map(|i| format!("f{i}")).collect();
        for id in &ids {
            store
                .insert_flight(&NewFlight {
                    id: id.clone(),
                    created_at: now(),
                    request: serde_json::json!({}),
                })
                .await
                .expect("insert");
            let doc: crate::flight::FlightDocument =
                crate::flight::from_json(r#"{"waypoints": [[0,0,0],[0.5,0,0]]}"#)
                    .expect("document");
            let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
            let plan = Arc::new(crate::flight::plan_flight(&spec).expect("plan"));
            let job = Job {
                id: id.clone(),
                spec,
                plan,
            };
            pool.try_reserve().expect("room").send(job);
        }
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let mut done = 0;
            for id in &ids {
                let f = store.get_flight(id).await.expect("get").expect("exists");
                done += usize::from(f.status.is_finished());
            }
            if done == ids.len() {
                break;
            }
            assert!(Instant::now() < deadline, "flights did not finish");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let first = store.get_flight("f0").await.expect("get").expect("exists");
        assert_eq!(
            first.status,
            FlightStatus::Failed,
            "the panic is a failed flight"
        );
        for id in &ids[1..] {
            let f = store.get_flight(id).await.expect("get").expect("exists");
            assert_eq!(f.status, FlightStatus::Completed, "{id} after the panic");
        }
        assert!(pool.healthy(), "a panic does not take a worker down");
        let seen = seen.lock().expect("lock").clone();
        assert_eq!(seen.len(), ids.len());
        #[cfg(target_os = "linux")]
        // SAFETY: as above.
        let own = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
        for (name, nice) in seen {
            assert!(name.starts_with("quadflight-sim-"), "flown on {name:?}");
            #[cfg(target_os = "linux")]
            assert_eq!(nice, (own + SIM_NICE_INCREMENT).min(19), "nice value");
            let _ = nice;
        }
        pool.shutdown(Duration::from_secs(1)).await;
        assert!(!pool.healthy());
    }

    #[test]
    fn the_reservation_covers_the_frames_a_flight_records() {
        let spec = crate::bench::ten_second_flight();
        let plan = crate::flight::plan_flight(&spec).expect("plan");
        let mut frames: Vec<Frame> = Vec::new();
        let report = fly(&spec, &plan, &mut frames).expect("flight");
        let n = expected_frames(&spec, &plan);
        assert!(
            n >= frames.len() && n <= frames.len() + 2,
            "{n} for {}",
            frames.len()
        );
        assert_eq!(report.frames as usize, frames.len());
        let mut capped = spec.clone();
        capped.sim.telemetry_every = 1;
        capped.sim.settle_time_s = 1e6;
        assert_eq!(expected_frames(&capped, &plan), MAX_RESERVED_FRAMES);
    }

    #[test]
    fn attach_sees_backlog_then_stream_without_gap() {
        let live = LiveFlight::new(plan());
        let f = |t: f64| Frame {
            t,
            ..Frame::default()
        };
        live.push(&f(0.0));
        live.push(&f(0.01));
        let mut a = live.attach();
        assert_eq!(a.backlog, 2);
        live.push(&f(0.02));
        assert_eq!(
            live.frames_between(0, a.backlog).len(),
            2,
            "the backlog stays put"
        );
        assert_eq!(live.frames_between(1, 99)[1].t, 0.02);
        assert!(live.frames_between(5, 9).is_empty());
        match a.rx.try_recv() {
            Ok(LiveEvent::Frame(lf)) => {
                assert_eq!(lf.frame.t, 0.02);
                assert!(lf.json().contains("\"type\":\"frame\""));
            }
            other => panic!("expected a frame, got {other:?}"),
        }
    }
}
