//! The simulation threads: each takes the next job from the queue, flies it on its own
//! thread at a lower priority, and hands the result to an async task that stores it.

use super::background::Background;
use super::hub::{LiveEvent, LiveFlight, LiveHub};
use super::{FaultHook, Job, PoolStats};
use crate::flight::{FlightReport, FlightSpec, Frame, Outcome, TelemetrySink, fly};
use crate::planner::Plan;
use crate::store::{Finish, FlightStatus, RunStore, StoreError};
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use tokio::sync::{Semaphore, mpsc, watch};

/// How much lower than the service's own threads the simulation threads are scheduled
/// (a nice increment; Linux only). At equal priority the store's writer and the HTTP
/// threads queue behind the simulations for their time slices; every result passes
/// through the writer, so a starved writer becomes the limit and leaves the workers idle
/// waiting for it. Lower down, those threads run the moment they are ready and the
/// simulations still get every cycle they leave.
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

/// One simulation thread's share of the pool.
pub(super) struct Worker {
    pub(super) rx: Arc<tokio::sync::Mutex<mpsc::Receiver<Job>>>,
    pub(super) store: Arc<dyn RunStore>,
    pub(super) hub: Arc<LiveHub>,
    pub(super) stats: Arc<PoolStats>,
    pub(super) shutdown: watch::Receiver<bool>,
    pub(super) abort: Arc<AtomicBool>,
    pub(super) fault: Option<FaultHook>,
    pub(super) storing: Arc<Semaphore>,
    /// The runtime the worker's async work (store writes, waiting for a job) runs on.
    pub(super) rt: tokio::runtime::Handle,
    /// Work to do when no flight waits.
    pub(super) background: Arc<Background>,
}

/// What a worker takes next.
enum Next {
    Flight(Box<Job>),
    Task(super::background::Task),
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

impl Worker {
    /// The worker thread: take a job (a queued one is taken at once, with no hand-off
    /// between threads), fly it, pass its result on, repeat until shutdown. With no
    /// flight waiting it takes a background task (a study's run) instead, so a flight
    /// waits for at most the task in hand.
    pub(super) fn run(mut self) {
        lower_priority();
        loop {
            let (rx, shutdown, background) =
                (self.rx.clone(), &mut self.shutdown, &self.background);
            let next = self.rt.block_on(async move {
                loop {
                    // registered before looking, so a wake between the look and the wait
                    // is not lost
                    let woken = background.notified();
                    tokio::pin!(woken);
                    woken.as_mut().enable();
                    if *shutdown.borrow() {
                        return None;
                    }
                    if let Ok(mut rx) = rx.try_lock()
                        && let Ok(job) = rx.try_recv()
                    {
                        return Some(Next::Flight(Box::new(job)));
                    }
                    if let Some(task) = background.take() {
                        return Some(Next::Task(task));
                    }
                    tokio::select! {
                        biased;
                        _ = shutdown.wait_for(|s| *s) => return None,
                        j = async { rx.lock().await.recv().await } => return j.map(|j| Next::Flight(Box::new(j))),
                        _ = &mut woken => continue,
                    }
                }
            });
            match next {
                None => break,
                Some(Next::Flight(job)) => self.run_job(*job),
                Some(Next::Task(task)) => {
                    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(task)).is_err() {
                        tracing::error!("a background task panicked");
                    }
                }
            }
        }
    }

    fn run_job(&self, mut job: Job) {
        let id = job.id.clone();
        let claim = job.claim.take();
        let Some(live) = self.hub.get(&id) else {
            return;
        };
        let started = now();
        self.hub.set_running(&id, &live, started);
        self.stats.running.fetch_add(1, Ordering::SeqCst);
        // The worker only simulates. Recording the start runs alongside (waiting for the
        // write would leave the core idle), and a start the store refuses (cancelled
        // while queued) stops the simulation. Storing the result is a task of its own
        // that first waits for the start to be recorded, so the two land in order.
        let mark = {
            let (store, live, id) = (self.store.clone(), live.clone(), id.clone());
            let claimed = claim.is_some();
            self.rt.spawn(async move {
                // a claimed flight became running in the claim
                if claimed {
                    return Ok(true);
                }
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
                .unwrap_or_else(|e| Err(StoreError::interrupted(e)));
            let finish = match (marked, finish) {
                (_, None) => {
                    // shutting down: a claimed flight goes back to the queue at once
                    // rather than when its lease runs out
                    if let Some(c) = &claim
                        && let Err(e) = c.queue.requeue(&id, &c.lease).await
                    {
                        tracing::warn!(flight = %id, error = %e, "could not hand a flight back to the queue; it returns when its lease runs out");
                    }
                    return end(None);
                }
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
                let stored = match &claim {
                    Some(c) => c.queue.finish_leased(&id, &c.lease, finish.clone(), now()).await,
                    None => store.finish_flight(&id, finish.clone(), now()).await,
                };
                match stored {
                    Ok(false) if claim.is_some() => {
                        // the lease ran out and the flight went back to the queue: the
                        // attempt that holds it now stores its result
                        tracing::warn!(flight = %id, "lease lost before the result was stored; the result is dropped");
                        drop(claim);
                        drop(permit);
                        return end(None);
                    }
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
            drop(claim);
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
    use crate::jobs::{JobPool, PoolConfig};
    use std::sync::Mutex;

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
                .insert_flight(&NewFlight::new(id.clone(), now(), serde_json::json!({})))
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
                claim: None,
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
}
