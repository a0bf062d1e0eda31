//! The job queue several replicas share: flights wait in the store as `queued`, and a
//! replica takes one by claiming it under a lease (see [`FlightQueue`]). Only the
//! PostgreSQL store has one; a single replica on SQLite queues in memory instead.
//!
//! The lease is what makes the queue safe without any coordinator of our own:
//!
//! - a claim moves the oldest queued flight to `running` for one replica, in one
//!   statement that skips rows other claimers hold locked, so two replicas never get
//!   the same flight;
//! - the holder renews the lease while it flies; a replica that dies stops renewing,
//!   and any replica's reaper puts the flight back in the queue once the lease has run
//!   out;
//! - the result is written only by the holder of the current attempt (replica and
//!   attempt number), so a flight taken over after its lease lapsed is stored once,
//!   by whichever attempt still holds it.

use std::time::Duration;

use time::OffsetDateTime;

use super::{Finish, FlightRecord, StoreError};

/// The claim a replica holds on a flight: who, and which attempt.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Lease {
    /// The replica's identity.
    pub replica: String,
    /// The flight's attempt number this claim made (its `attempts` after the claim).
    pub attempt: i64,
}

/// A flight's lease as a renewal found it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Renewed {
    /// The flight.
    pub id: String,
    /// Whether someone asked for it to be cancelled.
    pub cancel_requested: bool,
}

/// What one pass of the reaper did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Reaped {
    /// Flights whose lease ran out, queued again.
    pub requeued: Vec<String>,
    /// Flights whose lease ran out after a cancel was asked for: cancelled.
    pub cancelled: Vec<String>,
    /// Flights whose lease ran out too many times: failed.
    pub abandoned: Vec<String>,
}

/// Waits for the store's "a job was queued" notifications.
#[async_trait::async_trait]
pub trait QueueListener: Send {
    /// The next notification, or an error when the connection is lost (the next call
    /// reconnects). Notifications sent while disconnected are lost: poll as well.
    async fn next(&mut self) -> Result<(), StoreError>;
}

/// The queue operations of a store shared by replicas.
#[async_trait::async_trait]
pub trait FlightQueue: Send + Sync + 'static {
    /// Claims the oldest queued flight for `replica` under a lease of `lease`: status
    /// `running`, `started_at` = `at`, one more attempt. `None` when nothing is queued
    /// (or every queued flight is being claimed by someone else).
    async fn claim(
        &self,
        replica: &str,
        lease: Duration,
        at: OffsetDateTime,
    ) -> Result<Option<(FlightRecord, Lease)>, StoreError>;

    /// Extends the leases `replica` holds on `ids` to `lease` from now; the flights it
    /// still holds, with their cancel flag. A flight missing from the answer is no
    /// longer this replica's (its lease ran out and it was taken back, or it finished).
    async fn renew(
        &self,
        replica: &str,
        ids: &[String],
        lease: Duration,
    ) -> Result<Vec<Renewed>, StoreError>;

    /// [`super::RunStore::finish_flight`], only while `lease` still holds the flight.
    /// False, changing nothing, when it does not.
    async fn finish_leased(
        &self,
        id: &str,
        lease: &Lease,
        finish: Finish,
        at: OffsetDateTime,
    ) -> Result<bool, StoreError>;

    /// Hands a flight `lease` holds back to the queue (its replica is shutting down).
    /// False when the lease no longer holds it.
    async fn requeue(&self, id: &str, lease: &Lease) -> Result<bool, StoreError>;

    /// Puts running flights whose lease ran out back in the queue; one that was asked
    /// to cancel is cancelled instead, and one already tried `max_attempts` times fails.
    async fn reap(&self, max_attempts: i64, at: OffsetDateTime) -> Result<Reaped, StoreError>;

    /// Asks the holder of a running flight to cancel it. False if the flight is not
    /// running.
    async fn request_cancel(&self, id: &str) -> Result<bool, StoreError>;

    /// Claims an unfinished study for `replica` under a lease of `lease`, unless
    /// another replica holds a lease on it that has not run out. True if `replica`
    /// holds it now.
    async fn claim_study(
        &self,
        id: &str,
        replica: &str,
        lease: Duration,
    ) -> Result<bool, StoreError>;

    /// Extends the leases `replica` holds on the unfinished studies `ids`; the ones it
    /// still holds.
    async fn renew_studies(
        &self,
        replica: &str,
        ids: &[String],
        lease: Duration,
    ) -> Result<Vec<String>, StoreError>;

    /// Unfinished studies no replica holds a live lease on, oldest first.
    async fn lapsed_studies(&self) -> Result<Vec<String>, StoreError>;

    /// Tells listening replicas that a job was queued.
    async fn notify(&self) -> Result<(), StoreError>;

    /// A listener for [`FlightQueue::notify`].
    async fn listen(&self) -> Result<Box<dyn QueueListener>, StoreError>;

    /// Flights waiting in the queue.
    async fn queued(&self) -> Result<i64, StoreError>;
}
