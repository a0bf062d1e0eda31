//! The replica's side of the store's shared queue: claim flights while a worker is
//! free, renew the leases held, reap what other replicas left behind, and wake on the
//! store's notifications (polling as well, so a lost one costs at most the poll
//! interval).
//!
//! A replica claims a flight only when one of its workers has nothing to fly: the
//! claimer holds one slot per worker, and a claimed flight keeps its slot until its
//! result is stored. A replica flying a study still claims flights for its free slots,
//! and its workers take a queued flight before the study's next run, so single flights
//! wait for at most one run whichever replica holds the study.

use super::Service;
use crate::flight::FlightDocument;
use crate::jobs::Claim;
use crate::store::{Finish, FlightQueue, Lease};
use std::collections::HashMap;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use time::OffsetDateTime;
use tokio::sync::{Notify, Semaphore, watch};

/// How a replica takes part in the shared queue.
#[derive(Clone, Debug)]
pub struct QueueSettings {
    /// This replica's identity, recorded on every flight it claims.
    pub replica: String,
    /// How long a claim holds without renewal.
    pub lease: Duration,
    /// How often the queue is looked at when no notification comes.
    pub poll: Duration,
    /// Flights this replica flies at once (its workers); 0 claims nothing.
    pub slots: usize,
    /// A flight whose lease lapsed this many times fails instead of going back.
    pub max_attempts: i64,
}

impl QueueSettings {
    /// Default lease.
    pub const LEASE: Duration = Duration::from_secs(10);
    /// Default poll interval.
    pub const POLL: Duration = Duration::from_secs(1);
    /// Default attempts before a flight is abandoned.
    pub const MAX_ATTEMPTS: i64 = 5;

    /// How often held leases are renewed: three renewals fit in a lease, so one late or
    /// failed renewal loses nothing.
    pub fn renew_every(&self) -> Duration {
        (self.lease / 3).max(Duration::from_millis(50))
    }

    /// How often the reaper looks for lapsed leases.
    pub fn reap_every(&self) -> Duration {
        (self.lease / 2).max(Duration::from_millis(50))
    }
}

/// Counters of the shared queue, for `/metrics`.
#[derive(Default)]
pub struct QueueStats {
    /// Flights claimed.
    pub claims: AtomicU64,
    /// Claim statements that found nothing.
    pub empty_claims: AtomicU64,
    /// Time spent in claim statements that found a flight (µs).
    pub claim_micros: AtomicU64,
    /// Time from a flight's acceptance to its claim (µs), summed over claims.
    pub wait_micros: AtomicU64,
    /// Leases that ran out (flights taken back by this replica's reaper).
    pub lease_expiries: AtomicU64,
    /// Leases this replica held and lost (its result was or will be refused).
    pub leases_lost: AtomicU64,
    /// Renewals that failed (the store did not answer).
    pub renew_failures: AtomicU64,
    /// Notifications received.
    pub notifications: AtomicU64,
    /// Flights queued in the store, as last counted.
    pub depth: AtomicI64,
}

/// The replica's part in the shared queue (see the module docs).
pub struct SharedQueue {
    queue: Arc<dyn FlightQueue>,
    settings: QueueSettings,
    /// Leases held: flight id → attempt.
    held: Mutex<HashMap<String, i64>>,
    slots: Arc<Semaphore>,
    /// Wakes the claimer (a notification, a flight accepted here, a flight reaped).
    wake: Notify,
    /// Asks the notifier to tell the other replicas.
    announce: Notify,
    stats: QueueStats,
}

impl SharedQueue {
    /// The replica's part in `queue`.
    pub fn new(queue: Arc<dyn FlightQueue>, settings: QueueSettings) -> Arc<Self> {
        Arc::new(SharedQueue {
            queue,
            slots: Arc::new(Semaphore::new(settings.slots)),
            settings,
            held: Mutex::default(),
            wake: Notify::new(),
            announce: Notify::new(),
            stats: QueueStats::default(),
        })
    }

    /// This replica's identity.
    pub fn replica(&self) -> &str {
        &self.settings.replica
    }

    /// Its settings.
    pub fn settings(&self) -> &QueueSettings {
        &self.settings
    }

    /// Its counters.
    pub fn stats(&self) -> &QueueStats {
        &self.stats
    }

    /// The store's queue.
    pub fn queue(&self) -> &Arc<dyn FlightQueue> {
        &self.queue
    }

    /// Flights this replica holds now.
    pub fn held(&self) -> usize {
        self.held_map().len()
    }

    fn held_map(&self) -> std::sync::MutexGuard<'_, HashMap<String, i64>> {
        self.held.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A flight was accepted here: wake this replica's claimer and tell the others.
    pub fn accepted(&self) {
        self.wake.notify_one();
        self.announce.notify_one();
    }
}

/// What a claimed flight holds until it is done with.
struct Held {
    shared: Arc<SharedQueue>,
    id: String,
    _slot: tokio::sync::OwnedSemaphorePermit,
}

impl Drop for Held {
    fn drop(&mut self) {
        self.shared.held_map().remove(&self.id);
    }
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

impl Service {
    /// Take part in the shared queue: claim, renew, reap and listen, until the pool
    /// shuts down.
    pub fn start_shared_queue(&self) {
        let Some(shared) = self.shared_queue().cloned() else {
            return;
        };
        use tracing::Instrument as _;
        let stop = self.pool.shutting_down();
        let span = tracing::info_span!("queue", replica = %shared.settings.replica);
        tokio::spawn(claimer(self.clone(), shared.clone(), stop.clone()).instrument(span.clone()));
        tokio::spawn(renewer(self.clone(), shared.clone(), stop.clone()).instrument(span.clone()));
        tokio::spawn(reaper(self.clone(), shared.clone(), stop.clone()).instrument(span.clone()));
        tokio::spawn(listener(shared.clone(), stop.clone()).instrument(span.clone()));
        tokio::spawn(notifier(shared, stop).instrument(span));
    }

    /// Plan a claimed flight and hand it to the pool; one that no longer validates
    /// fails (under its lease).
    async fn fly_claimed(
        &self,
        shared: Arc<SharedQueue>,
        rec: crate::store::FlightRecord,
        lease: Lease,
        slot: tokio::sync::OwnedSemaphorePermit,
    ) {
        let id = rec.id.clone();
        let held = Held {
            shared: shared.clone(),
            id: id.clone(),
            _slot: slot,
        };
        let prepared = match serde_json::from_value::<FlightDocument>(rec.request.clone()) {
            Ok(doc) => self
                .prepare_job(id.clone(), &doc)
                .await
                .map_err(|e| e.to_string()),
            Err(e) => Err(format!("stored request unreadable: {e}")),
        };
        match prepared {
            Ok(mut job) => {
                job.claim = Some(Claim {
                    lease: lease.clone(),
                    queue: shared.queue.clone(),
                    release: Box::new(held),
                });
                if !self.pool.enqueue_waiting(job).await {
                    // shutting down: the flight goes back for another replica
                    let _ = shared.queue.requeue(&id, &lease).await;
                }
            }
            Err(msg) => {
                let failed = shared
                    .queue
                    .finish_leased(
                        &id,
                        &lease,
                        Finish::Failed {
                            error: format!("could not be flown: {msg}"),
                        },
                        OffsetDateTime::now_utc(),
                    )
                    .await;
                if let Err(e) = failed {
                    tracing::warn!(flight = %id, error = %e, "could not mark an unflyable flight failed");
                }
                drop(held);
            }
        }
    }
}

/// Sleep `d`, or less if the pool stops; true if it stopped.
async fn pause(stop: &mut watch::Receiver<bool>, d: Duration) -> bool {
    let stopped = tokio::select! {
        _ = tokio::time::sleep(d) => false,
        _ = stop.wait_for(|s| *s) => true,
    };
    stopped || *stop.borrow()
}

async fn claimer(service: Service, shared: Arc<SharedQueue>, mut stop: watch::Receiver<bool>) {
    let mut backoff = Duration::from_millis(100);
    loop {
        let slot = tokio::select! {
            s = shared.slots.clone().acquire_owned() => match s {
                Ok(s) => s,
                Err(_) => return,
            },
            _ = stop.wait_for(|s| *s) => return,
        };
        if *stop.borrow() {
            return;
        }
        let t0 = Instant::now();
        let now = OffsetDateTime::now_utc();
        match shared
            .queue
            .claim(&shared.settings.replica, shared.settings.lease, now)
            .await
        {
            Ok(Some((rec, lease))) => {
                backoff = Duration::from_millis(100);
                let s = &shared.stats;
                s.claims.fetch_add(1, Ordering::Relaxed);
                // one fewer waiting, until the reaper counts again
                let _ = s
                    .depth
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |d| {
                        Some((d - 1).max(0))
                    });
                s.claim_micros
                    .fetch_add(micros(t0.elapsed()), Ordering::Relaxed);
                let waited = (now - rec.created_at).max(time::Duration::ZERO);
                s.wait_micros.fetch_add(
                    u64::try_from(waited.whole_microseconds()).unwrap_or(0),
                    Ordering::Relaxed,
                );
                tracing::debug!(flight = %rec.id, replica = %lease.replica, attempt = lease.attempt, "claimed");
                shared.held_map().insert(rec.id.clone(), lease.attempt);
                let (service, shared) = (service.clone(), shared.clone());
                tokio::spawn(async move { service.fly_claimed(shared, rec, lease, slot).await });
            }
            Ok(None) => {
                shared.stats.empty_claims.fetch_add(1, Ordering::Relaxed);
                drop(slot);
                tokio::select! {
                    _ = shared.wake.notified() => {}
                    _ = tokio::time::sleep(shared.settings.poll) => {}
                    _ = stop.wait_for(|s| *s) => return,
                }
            }
            Err(e) => {
                drop(slot);
                tracing::warn!(error = %e, "claiming from the shared queue failed; retrying");
                if pause(&mut stop, backoff).await {
                    return;
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
            }
        }
    }
}

async fn renewer(service: Service, shared: Arc<SharedQueue>, mut stop: watch::Receiver<bool>) {
    loop {
        if pause(&mut stop, shared.settings.renew_every()).await {
            return;
        }
        let studies = service.studies.ids();
        if !studies.is_empty() {
            match shared
                .queue
                .renew_studies(&shared.settings.replica, &studies, shared.settings.lease)
                .await
            {
                Ok(kept) => {
                    for id in studies.iter().filter(|id| !kept.contains(id)) {
                        // finished, cancelled elsewhere, or taken up by another replica
                        tracing::info!(study = %id, "study lease ended; stopping it here");
                        service.studies.stop(id);
                    }
                }
                Err(e) => tracing::warn!(error = %e, "renewing study leases failed"),
            }
        }
        let ids: Vec<String> = shared.held_map().keys().cloned().collect();
        if ids.is_empty() {
            continue;
        }
        let renewed = shared
            .queue
            .renew(&shared.settings.replica, &ids, shared.settings.lease)
            .await;
        match renewed {
            Ok(renewed) => {
                for r in renewed.iter().filter(|r| r.cancel_requested) {
                    service.pool.cancel_running(&r.id);
                }
                let kept: std::collections::HashSet<&str> =
                    renewed.iter().map(|r| r.id.as_str()).collect();
                for id in ids.iter().filter(|id| !kept.contains(id.as_str())) {
                    // still ours by our books: the lease was lost (the store was out of
                    // reach for longer than a lease, say); stop flying it
                    if shared.held_map().contains_key(id) {
                        shared.stats.leases_lost.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(flight = %id, "lease lost; stopping the flight");
                        service.pool.cancel_running(id);
                    }
                }
            }
            Err(e) => {
                shared.stats.renew_failures.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(error = %e, held = ids.len(), "renewing leases failed");
            }
        }
    }
}

async fn reaper(service: Service, shared: Arc<SharedQueue>, mut stop: watch::Receiver<bool>) {
    loop {
        // studies whose replica stopped renewing are taken up here
        match shared.queue.lapsed_studies().await {
            Ok(ids) if !ids.is_empty() => {
                if let Err(e) = service.resume_studies().await {
                    tracing::warn!(error = %e, "taking up lapsed studies failed");
                }
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "looking for lapsed studies failed"),
        }
        match shared
            .queue
            .reap(shared.settings.max_attempts, OffsetDateTime::now_utc())
            .await
        {
            Ok(r) => {
                let n = r.requeued.len() + r.cancelled.len() + r.abandoned.len();
                if n > 0 {
                    shared
                        .stats
                        .lease_expiries
                        .fetch_add(n as u64, Ordering::Relaxed);
                    tracing::warn!(
                        requeued = r.requeued.len(),
                        cancelled = r.cancelled.len(),
                        abandoned = r.abandoned.len(),
                        "took back flights whose lease ran out"
                    );
                }
                if !r.requeued.is_empty() {
                    shared.accepted();
                }
            }
            Err(e) => tracing::warn!(error = %e, "reaping lapsed leases failed"),
        }
        match shared.queue.queued().await {
            Ok(n) => shared.stats.depth.store(n, Ordering::Relaxed),
            Err(e) => tracing::debug!(error = %e, "counting the queue failed"),
        }
        if pause(&mut stop, shared.settings.reap_every()).await {
            return;
        }
    }
}

async fn listener(shared: Arc<SharedQueue>, mut stop: watch::Receiver<bool>) {
    loop {
        let mut listening = match shared.queue.listen().await {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for queue notifications; polling only for now");
                if pause(&mut stop, Duration::from_secs(2)).await {
                    return;
                }
                continue;
            }
        };
        loop {
            let next = tokio::select! {
                n = listening.next() => n,
                _ = stop.wait_for(|s| *s) => return,
            };
            match next {
                Ok(()) => {
                    shared.stats.notifications.fetch_add(1, Ordering::Relaxed);
                    shared.wake.notify_one();
                }
                Err(e) => {
                    tracing::warn!(error = %e, "queue notifications interrupted; reconnecting");
                    // a notification may have been lost with the connection
                    shared.wake.notify_one();
                    if pause(&mut stop, Duration::from_millis(500)).await {
                        return;
                    }
                }
            }
        }
    }
}

/// Sends one notification per burst of acceptances: while one is being sent, further
/// acceptances leave a single permit behind, which sends one more.
async fn notifier(shared: Arc<SharedQueue>, mut stop: watch::Receiver<bool>) {
    loop {
        tokio::select! {
            _ = shared.announce.notified() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        if let Err(e) = shared.queue.notify().await {
            tracing::debug!(error = %e, "queue notification not sent; the others poll");
        }
    }
}
