//! In-memory implementation of [`RunStore`] for tests.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use time::OffsetDateTime;

use super::{
    DeleteOutcome, Finish, FlightPage, FlightRecord, FlightStatus, NewFlight, PlanRecord, RunStore,
    StoreError, UnavailableReason, blob_len, clamp_limit, decode_cursor, encode_cursor, format_ts,
    to_utc,
};

/// The data behind the lock.
#[derive(Debug, Default)]
struct Inner {
    plans: BTreeMap<String, PlanRecord>,
    /// Flights keyed by `seq`, so iteration order is insertion order.
    flights: BTreeMap<i64, FlightRecord>,
    /// Flight id to `seq`.
    by_id: BTreeMap<String, i64>,
    /// Telemetry blobs by flight id.
    telemetry: BTreeMap<String, Vec<u8>>,
    /// Last `seq` handed out; never decreases, so values are never reused.
    last_seq: i64,
}

impl Inner {
    fn flight_mut(&mut self, id: &str) -> Option<&mut FlightRecord> {
        let seq = *self.by_id.get(id)?;
        self.flights.get_mut(&seq)
    }

    fn flight(&self, id: &str) -> Option<&FlightRecord> {
        let seq = *self.by_id.get(id)?;
        self.flights.get(&seq)
    }
}

/// Run store kept in process memory, with the same semantics as
/// [`SqliteStore`](super::SqliteStore) (including UTC normalisation of
/// timestamps), for tests.
///
/// Clones share the same data and the same fault switch. The lock is never
/// held across an `.await`.
#[derive(Clone, Debug, Default)]
pub struct MemoryStore {
    inner: Arc<Mutex<Inner>>,
    unavailable: Arc<AtomicBool>,
}

impl MemoryStore {
    /// Creates an empty store.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fault switch: while `true`, every call fails with
    /// [`StoreError::Unavailable`] and changes nothing.
    pub fn set_unavailable(&self, unavailable: bool) {
        self.unavailable.store(unavailable, Ordering::SeqCst);
    }

    /// Takes the lock after checking the fault switch. A poisoned lock is
    /// recovered: every mutation below completes before it can panic.
    fn lock(&self) -> Result<MutexGuard<'_, Inner>, StoreError> {
        if self.unavailable.load(Ordering::SeqCst) {
            return Err(StoreError::unavailable(UnavailableReason::SwitchedOff));
        }
        Ok(self
            .inner
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner()))
    }
}

#[async_trait::async_trait]
impl RunStore for MemoryStore {
    async fn ping(&self) -> Result<(), StoreError> {
        self.lock().map(|_| ())
    }

    async fn insert_plan(&self, plan: &PlanRecord) -> Result<(), StoreError> {
        format_ts(plan.created_at)?;
        let mut inner = self.lock()?;
        if inner.plans.contains_key(&plan.id) {
            return Err(StoreError::Duplicate {
                kind: "plan",
                id: plan.id.clone(),
            });
        }
        let mut stored = plan.clone();
        stored.created_at = to_utc(plan.created_at);
        inner.plans.insert(plan.id.clone(), stored);
        Ok(())
    }

    async fn get_plan(&self, id: &str) -> Result<Option<PlanRecord>, StoreError> {
        Ok(self.lock()?.plans.get(id).cloned())
    }

    async fn insert_flight(&self, flight: &NewFlight) -> Result<FlightRecord, StoreError> {
        format_ts(flight.created_at)?;
        let mut inner = self.lock()?;
        if inner.by_id.contains_key(&flight.id) {
            return Err(StoreError::Duplicate {
                kind: "flight",
                id: flight.id.clone(),
            });
        }
        let seq = inner.last_seq + 1;
        inner.last_seq = seq;
        let record = FlightRecord {
            id: flight.id.clone(),
            seq,
            status: FlightStatus::Queued,
            created_at: to_utc(flight.created_at),
            started_at: None,
            finished_at: None,
            request: flight.request.clone(),
            report: None,
            error: None,
            attempts: 0,
            telemetry_bytes: None,
        };
        inner.by_id.insert(flight.id.clone(), seq);
        inner.flights.insert(seq, record.clone());
        Ok(record)
    }

    async fn get_flight(&self, id: &str) -> Result<Option<FlightRecord>, StoreError> {
        Ok(self.lock()?.flight(id).cloned())
    }

    async fn list_flights(
        &self,
        status: Option<FlightStatus>,
        limit: u32,
        cursor: Option<&str>,
    ) -> Result<FlightPage, StoreError> {
        let before = match cursor {
            Some(c) => decode_cursor(c)?,
            None => i64::MAX,
        };
        let limit = clamp_limit(limit);
        let inner = self.lock()?;
        let mut items: Vec<FlightRecord> = inner
            .flights
            .range(..before)
            .rev()
            .map(|(_, f)| f)
            .filter(|f| status.is_none_or(|s| f.status == s))
            .take(limit + 1)
            .cloned()
            .collect();
        drop(inner);
        let next_cursor = if items.len() > limit {
            items.truncate(limit);
            items.last().map(|f| encode_cursor(f.seq))
        } else {
            None
        };
        Ok(FlightPage { items, next_cursor })
    }

    async fn mark_running(&self, id: &str, at: OffsetDateTime) -> Result<bool, StoreError> {
        format_ts(at)?;
        let mut inner = self.lock()?;
        match inner.flight_mut(id) {
            Some(f) if !f.status.is_finished() => {
                f.status = FlightStatus::Running;
                f.started_at = Some(to_utc(at));
                f.attempts += 1;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    async fn finish_flight(
        &self,
        id: &str,
        finish: Finish,
        at: OffsetDateTime,
    ) -> Result<bool, StoreError> {
        format_ts(at)?;
        let status = finish.status();
        let (report, error, telemetry) = match finish {
            Finish::Completed { report, telemetry } => (Some(report), None, Some(telemetry)),
            Finish::Failed { error } => (None, Some(error), None),
            Finish::Cancelled { report, telemetry } => (report, None, telemetry),
        };
        let telemetry_bytes = telemetry.as_deref().map(blob_len).transpose()?;
        let mut inner = self.lock()?;
        match inner.flight_mut(id) {
            Some(f) if !f.status.is_finished() => {
                f.status = status;
                f.finished_at = Some(to_utc(at));
                f.report = report;
                f.error = error;
                f.telemetry_bytes = telemetry_bytes;
            }
            _ => return Ok(false),
        }
        if let Some(data) = telemetry {
            inner.telemetry.insert(id.to_string(), data);
        }
        Ok(true)
    }

    async fn cancel_queued(&self, id: &str, at: OffsetDateTime) -> Result<bool, StoreError> {
        format_ts(at)?;
        let mut inner = self.lock()?;
        match inner.flight_mut(id) {
            Some(f) if f.status == FlightStatus::Queued => {
                f.status = FlightStatus::Cancelled;
                f.finished_at = Some(to_utc(at));
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    async fn get_telemetry(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.lock()?.telemetry.get(id).cloned())
    }

    async fn delete_flight(&self, id: &str) -> Result<DeleteOutcome, StoreError> {
        let mut inner = self.lock()?;
        let Some(&seq) = inner.by_id.get(id) else {
            return Ok(DeleteOutcome::NotFound);
        };
        match inner.flights.get(&seq) {
            None => return Ok(DeleteOutcome::NotFound),
            Some(f) if !f.status.is_finished() => return Ok(DeleteOutcome::NotFinished),
            Some(_) => {}
        }
        inner.flights.remove(&seq);
        inner.by_id.remove(id);
        inner.telemetry.remove(id);
        Ok(DeleteOutcome::Deleted)
    }

    async fn unfinished_flights(&self) -> Result<Vec<FlightRecord>, StoreError> {
        let inner = self.lock()?;
        Ok(inner
            .flights
            .values()
            .filter(|f| !f.status.is_finished())
            .cloned()
            .collect())
    }

    async fn count_by_status(&self) -> Result<Vec<(FlightStatus, i64)>, StoreError> {
        let inner = self.lock()?;
        let mut counts: Vec<(FlightStatus, i64)> =
            FlightStatus::ALL.iter().map(|s| (*s, 0)).collect();
        for f in inner.flights.values() {
            if let Some(entry) = counts.iter_mut().find(|(s, _)| *s == f.status) {
                entry.1 += 1;
            }
        }
        Ok(counts)
    }
}
