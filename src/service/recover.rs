//! Start-up recovery: flights a previous process accepted but did not finish are
//! planned and queued again. Simulations are deterministic, so re-running one gives the
//! result it would have had.

use super::Service;
use super::error::ServiceResult;
use crate::flight::FlightDocument;
use crate::store::Finish;

/// What recovery found.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    /// Flights queued again.
    pub requeued: usize,
    /// Flights that could not be planned again and were marked `failed`.
    pub failed: usize,
}

impl Service {
    /// Re-queue every unfinished flight of a previous process. One whose stored request
    /// no longer validates is marked `failed` with the reason; the others wait for queue
    /// places in the background, oldest first.
    ///
    /// With a shared queue there is nothing to do: unfinished flights wait in the
    /// store's queue, or hold a lease that runs out when their replica is gone.
    pub async fn recover(&self) -> ServiceResult<Recovered> {
        if self.shared.is_some() {
            return Ok(Recovered::default());
        }
        let unfinished = self.store.unfinished_flights().await?;
        let mut out = Recovered::default();
        if unfinished.is_empty() {
            return Ok(out);
        }
        tracing::info!(count = unfinished.len(), "re-queueing unfinished flights");
        let mut jobs = Vec::new();
        for rec in unfinished {
            let prepared = match serde_json::from_value::<FlightDocument>(rec.request.clone()) {
                Ok(doc) => self
                    .prepare_job(rec.id.clone(), &doc)
                    .await
                    .map_err(|e| e.to_string()),
                Err(e) => Err(format!("stored request unreadable: {e}")),
            };
            match prepared {
                Ok(job) => jobs.push(job),
                Err(msg) => {
                    out.failed += 1;
                    let finished = self
                        .store
                        .finish_flight(
                            &rec.id,
                            Finish::Failed {
                                error: format!("could not be re-queued after a restart: {msg}"),
                            },
                            time::OffsetDateTime::now_utc(),
                        )
                        .await;
                    if let Err(e) = finished {
                        tracing::warn!(flight = %rec.id, error = %e, "could not mark an unrecoverable flight failed");
                    }
                }
            }
        }
        out.requeued = jobs.len();
        let pool = self.pool.clone();
        tokio::spawn(async move {
            for job in jobs {
                if !pool.enqueue_waiting(job).await {
                    break;
                }
            }
        });
        Ok(out)
    }
}
