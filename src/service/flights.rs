//! Flights: resolve and validate a document into a job, reserve a queue place, store it
//! as `queued`, hand it to the pool; read, list, cancel and delete; the frames and the
//! plan of a flight, live or stored.

use super::error::{ServiceError, ServiceResult};
use super::{Service, new_id};
use crate::flight::{FlightDocument, Frame, PlanDocument, SpecError};
use crate::jobs::{Job, decode_telemetry};
use crate::planner::Plan;
use crate::store::{
    DeleteOutcome, FlightFilter, FlightPage, FlightRecord, FlightSource, FlightStatus,
    InsertOutcome, NewFlight, SCOPE_FLIGHTS, StoreError,
};
use crate::world::World;
use std::sync::Arc;
use time::OffsetDateTime;

/// What cancelling a flight did.
#[derive(Debug)]
pub enum Cancelled {
    /// The flight is cancelled (it was queued, or stopped before this answered).
    Done(FlightRecord),
    /// The running flight was asked to stop and will end `cancelled` shortly.
    Stopping(FlightRecord),
}

/// A flight accepted and queued.
#[derive(Debug)]
pub struct SubmittedFlight {
    /// Its stored record (status `queued`, or whatever it is now when `replayed`).
    pub record: FlightRecord,
    /// Whether this answers a repeated idempotency key with the first submission's flight.
    pub replayed: bool,
}

/// SHA-256 of the document as stored (its canonical JSON), hex.
fn body_hash(request: &serde_json::Value) -> ServiceResult<String> {
    let bytes = serde_json::to_vec(request).map_err(|e| ServiceError::internal("encoding", e))?;
    Ok(sha256_hex(&bytes))
}

/// SHA-256 of `bytes`, hex (idempotency keys and bodies are stored by it).
pub(super) fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Service {
    /// Resolve `plan_id` into the stored plan's waypoints, planner options and world,
    /// and `world_id` into the stored world (unless the document already carries it
    /// inline, as a stored flight's request does).
    pub async fn resolve_document(&self, doc: &FlightDocument) -> ServiceResult<FlightDocument> {
        let mut resolved = self.resolve_plan_id(doc).await?;
        // a stored flight's request carries its world inline beside the id (see
        // `submit_flight`), so that it replays after the world is deleted
        if let Some(id) = resolved.world_id.take()
            && resolved.world.is_none()
        {
            resolved.world = Some(self.world_document(&id, "world_id").await?);
        }
        Ok(resolved)
    }

    async fn resolve_plan_id(&self, doc: &FlightDocument) -> ServiceResult<FlightDocument> {
        let Some(plan_id) = &doc.plan_id else {
            return Ok(doc.clone());
        };
        if doc.waypoints.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "give either waypoints or plan_id, not both",
            )
            .into());
        }
        if doc.planner.is_some() {
            return Err(SpecError::combination(
                "planner",
                "a flight of a stored plan uses that plan's planner options; leave planner out",
            )
            .into());
        }
        let rec = self.store.get_plan(plan_id).await?.ok_or_else(|| {
            ServiceError::from(SpecError::not_found(
                "plan_id",
                format!("no plan with id {plan_id:?}"),
            ))
        })?;
        let pd: PlanDocument = serde_json::from_str(&rec.request)
            .map_err(|e| ServiceError::internal("stored plan request unreadable", e))?;
        for (field, given) in [
            ("world", doc.world.is_some()),
            ("world_id", doc.world_id.is_some()),
            ("start", doc.start.is_some()),
            ("goal", doc.goal.is_some()),
            ("route", doc.route.is_some()),
        ] {
            if given {
                return Err(SpecError::combination(
                    field,
                    "a flight of a stored plan flies in that plan's world; leave it out",
                )
                .into());
            }
        }
        let planned = pd.into_flight_document();
        Ok(FlightDocument {
            vehicle: doc.vehicle.clone().or(planned.vehicle.clone()),
            controller: doc.controller.clone(),
            sim: doc.sim.clone(),
            name: doc.name.clone(),
            tags: doc.tags.clone(),
            ..planned
        })
    }

    /// Validate and plan a flight document into a job for flight `id`.
    pub async fn prepare_job(&self, id: String, doc: &FlightDocument) -> ServiceResult<Job> {
        Ok(self.prepare(id, doc).await?.0)
    }

    /// [`Service::prepare_job`], and the document as resolved.
    async fn prepare(
        &self,
        id: String,
        doc: &FlightDocument,
    ) -> ServiceResult<(Job, FlightDocument)> {
        let resolved = self.resolve_document(doc).await?;
        let spec = resolved.to_spec(&self.caps)?;
        let wanted = spec.sim.settle_time_s;
        let plan = self.plan_of_document(&resolved).await?;
        let total = plan.trajectory.duration() + wanted;
        let budget = spec.sim.max_time_s.unwrap_or(f64::INFINITY);
        if total.min(budget) > self.caps.max_sim_time_s {
            return Err(SpecError::combination(
                "sim",
                format!(
                    "the flight would simulate {total:.1} s, more than the {} s allowed; set sim.max_time_s or shorten the path",
                    self.caps.max_sim_time_s
                ),
            )
            .into());
        }
        let job = Job {
            id,
            spec,
            plan: Arc::new(plan),
            claim: None,
        };
        Ok((job, resolved))
    }

    /// Submit a flight: validate and plan it, take a queue place, store it as `queued`
    /// and hand it to the pool. Nothing is stored when any step before fails, and the
    /// flight is stored before this returns.
    ///
    /// With an idempotency key, the same key and document again answer the flight the
    /// first submission made (nothing new is queued), and the same key with another
    /// document is an error: a client that lost an answer can retry safely.
    pub async fn submit_flight(
        &self,
        doc: &FlightDocument,
        idempotency_key: Option<&str>,
    ) -> ServiceResult<SubmittedFlight> {
        let request =
            serde_json::to_value(doc).map_err(|e| ServiceError::internal("encoding", e))?;
        // keys are stored by their hash: any key a client sends is fine, at one length
        let key = match idempotency_key.filter(|k| !k.is_empty()) {
            Some(k) => Some((sha256_hex(k.as_bytes()), body_hash(&request)?)),
            None => None,
        };
        if let Some((k, hash)) = &key
            && let Some(existing) = self.store.idempotency_get(SCOPE_FLIGHTS, k).await?
        {
            return self
                .replayed(hash, &existing.body_sha256_hex, &existing.target_id, None)
                .await;
        }
        if doc.world.is_some() && doc.world_id.is_some() {
            return Err(SpecError::combination(
                "world_id",
                "give either world or world_id, not both",
            )
            .into());
        }
        let id = new_id();
        let (job, resolved) = self.prepare(id.clone(), doc).await?;
        // the stored request keeps a stored world's document beside its id: the flight's
        // plan, telemetry export and replay must outlive the world
        let request = match (&doc.world_id, &resolved.world) {
            (Some(_), Some(world)) => {
                let mut stored = request;
                if let Some(obj) = stored.as_object_mut() {
                    obj.insert(
                        "world".to_string(),
                        serde_json::to_value(world)
                            .map_err(|e| ServiceError::internal("encoding", e))?,
                    );
                }
                stored
            }
            _ => request,
        };
        let full = || ServiceError::QueueFull {
            capacity: self.pool.queue_capacity(),
        };
        // with a shared queue the flight waits in the store, and the queue's depth (as
        // last counted, plus what was accepted here since) is what is held to the cap
        let reservation = match &self.shared {
            None => Some(self.pool.try_reserve().map_err(|_| full())?),
            Some(shared) => {
                let depth = shared
                    .stats()
                    .depth
                    .load(std::sync::atomic::Ordering::Relaxed);
                if usize::try_from(depth).unwrap_or(0) >= self.pool.queue_capacity() {
                    return Err(full());
                }
                None
            }
        };
        let new = NewFlight {
            id,
            created_at: OffsetDateTime::now_utc(),
            request,
            world_id: doc.world_id.clone(),
            name: doc.name.clone(),
            tags: doc.tags.clone().unwrap_or_default(),
            source: FlightSource::Simulated,
        };
        // a world deleted between resolving it and storing the flight
        let gone = |e: StoreError| match e {
            StoreError::Missing { id, .. } => ServiceError::from(SpecError::not_found(
                "world_id",
                format!("no world with id {id:?}"),
            )),
            other => other.into(),
        };
        let record = match &key {
            None => self.store.insert_flight(&new).await.map_err(gone)?,
            Some((k, hash)) => match self
                .store
                .insert_flight_idempotent(&new, k, hash)
                .await
                .map_err(gone)?
            {
                InsertOutcome::Inserted(record) => record,
                InsertOutcome::Existing {
                    body_sha256_hex,
                    flight_id,
                    flight,
                } => {
                    // another request with the key won the race: answer its flight, and
                    // the reservation goes back unused
                    drop(reservation);
                    return self
                        .replayed(hash, &body_sha256_hex, &flight_id, flight)
                        .await;
                }
            },
        };
        match (reservation, &self.shared) {
            (Some(r), _) => r.send(job),
            (None, Some(shared)) => {
                shared
                    .stats()
                    .depth
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                shared.accepted();
            }
            (None, None) => {}
        }
        Ok(SubmittedFlight {
            record,
            replayed: false,
        })
    }

    /// Forgets idempotency keys stored more than `keep` ago (of flights and studies);
    /// returns how many. A retry with a forgotten key makes a new flight.
    pub async fn purge_idempotency_keys(&self, keep: std::time::Duration) -> ServiceResult<u64> {
        let cutoff = OffsetDateTime::now_utc() - keep;
        Ok(self.store.purge_idempotency(cutoff).await?)
    }

    /// The answer to a repeated idempotency key.
    async fn replayed(
        &self,
        hash: &str,
        stored_hash: &str,
        flight_id: &str,
        flight: Option<FlightRecord>,
    ) -> ServiceResult<SubmittedFlight> {
        if hash != stored_hash {
            return Err(SpecError::combination(
                "Idempotency-Key",
                "this key was used with another document; use a new key for a new flight",
            )
            .into());
        }
        let record = match flight {
            Some(r) => Some(r),
            None => self.store.get_flight(flight_id).await?,
        };
        match record {
            Some(record) => Ok(SubmittedFlight {
                record,
                replayed: true,
            }),
            None => Err(ServiceError::Conflict(format!(
                "the flight {flight_id} made with this idempotency key was deleted"
            ))),
        }
    }

    /// A flight's record.
    pub async fn flight(&self, id: &str) -> ServiceResult<FlightRecord> {
        self.store
            .get_flight(id)
            .await?
            .ok_or_else(|| ServiceError::NotFound {
                what: "flight",
                id: id.to_string(),
            })
    }

    /// A page of flights, newest first.
    pub async fn list_flights(
        &self,
        filter: &FlightFilter,
        limit: u32,
        cursor: Option<&str>,
    ) -> ServiceResult<FlightPage> {
        Ok(self.store.list_flights(filter, limit, cursor).await?)
    }

    /// Cancel a queued flight at once, or ask a running one to stop.
    pub async fn cancel_flight(&self, id: &str) -> ServiceResult<Cancelled> {
        let rec = self.flight(id).await?;
        if rec.status.is_finished() {
            return Err(ServiceError::Conflict(format!(
                "flight {id} is already {}",
                rec.status.as_str()
            )));
        }
        let now = OffsetDateTime::now_utc();
        if rec.status == FlightStatus::Queued && self.store.cancel_queued(id, now).await? {
            return Ok(Cancelled::Done(self.flight(id).await?));
        }
        // running (or started in the meantime), here or on another replica, which
        // learns of it when it next renews the flight's lease
        if !self.pool.cancel_running(id)
            && let Some(shared) = &self.shared
        {
            shared.queue().request_cancel(id).await?;
        }
        let rec = self.flight(id).await?;
        Ok(if rec.status.is_finished() {
            Cancelled::Done(rec)
        } else {
            Cancelled::Stopping(rec)
        })
    }

    /// Delete a finished flight and its telemetry.
    pub async fn delete_flight(&self, id: &str) -> ServiceResult<()> {
        match self.store.delete_flight(id).await? {
            DeleteOutcome::Deleted => Ok(()),
            DeleteOutcome::NotFound => Err(ServiceError::NotFound {
                what: "flight",
                id: id.to_string(),
            }),
            DeleteOutcome::NotFinished => Err(ServiceError::Conflict(format!(
                "flight {id} is still queued or running; cancel it first"
            ))),
        }
    }

    /// The frames of a flight: the stored ones when it is finished, the ones so far
    /// while it runs.
    pub async fn frames_of(&self, rec: &FlightRecord) -> ServiceResult<Vec<Frame>> {
        if !rec.status.is_finished() {
            return Ok(self
                .pool
                .hub()
                .get(&rec.id)
                .map(|l| l.frames())
                .unwrap_or_default());
        }
        match self.store.get_telemetry(&rec.id).await? {
            Some(blob) => {
                self.compute(false, move || {
                    decode_telemetry(&blob)
                        .map_err(|e| ServiceError::internal("stored telemetry unreadable", e))
                })
                .await
            }
            None => Ok(Vec::new()),
        }
    }

    /// The plan and world of a flight, for a mirror of it (see [`crate::bus`]): its
    /// stored request resolved once, planned again.
    pub async fn live_plan_of(
        &self,
        rec: &FlightRecord,
    ) -> ServiceResult<(Arc<Plan>, Option<Arc<World>>)> {
        let resolved = self.resolve_document(&stored_request(rec)?).await?;
        let world = world_in(&resolved)?;
        Ok((Arc::new(self.plan_of_document(&resolved).await?), world))
    }

    /// The world a flight flies in: the live one while it is queued or running here,
    /// otherwise resolved from its stored request (`world`, `world_id`, or the world of
    /// its `plan_id`).
    pub async fn world_of(&self, rec: &FlightRecord) -> ServiceResult<Option<Arc<World>>> {
        if let Some(live) = self.pool.hub().get(&rec.id) {
            return Ok(live.world().cloned());
        }
        world_in(&self.resolve_document(&stored_request(rec)?).await?)
    }

    /// The live side of a flight another replica flies, mirrored here; `Ok(None)` when
    /// it is not flown elsewhere (queued, finished, or flown here).
    pub async fn mirror(
        &self,
        rec: &FlightRecord,
    ) -> ServiceResult<Option<Arc<crate::jobs::LiveFlight>>> {
        let Some(replica) = rec
            .replica
            .as_deref()
            .filter(|r| rec.status == FlightStatus::Running && *r != self.replica())
        else {
            return Ok(None);
        };
        let Some(bus) = &self.bus else {
            return Err(ServiceError::LiveElsewhere(format!(
                "flight {} is flown by replica {replica}; live streams from other replicas need NATS (set QUADFLIGHT_NATS_URL)",
                rec.id
            )));
        };
        let (plan, world) = self.live_plan_of(rec).await?;
        bus.mirror(&rec.id, replica, plan, world)
            .await
            .map(Some)
            .map_err(|e| ServiceError::LiveElsewhere(e.to_string()))
    }

    /// The plan a flight flies: the live one while it is queued or running, otherwise
    /// planned again from its stored request (planning is deterministic).
    pub async fn plan_of(&self, rec: &FlightRecord) -> ServiceResult<Arc<Plan>> {
        if let Some(live) = self.pool.hub().get(&rec.id) {
            return Ok(live.plan().clone());
        }
        let resolved = self.resolve_document(&stored_request(rec)?).await?;
        Ok(Arc::new(self.plan_of_document(&resolved).await?))
    }

    /// The plan a resolved flight document flies: planned as a plan request is, or for
    /// a flight with a `reference`, the reference seen as a plan (planning is
    /// deterministic either way).
    async fn plan_of_document(&self, resolved: &FlightDocument) -> ServiceResult<Plan> {
        if resolved.reference.is_none() {
            return Ok(self.plan(resolved.plan_document()).await?.0.plan);
        }
        let doc = resolved.clone();
        let caps = self.caps;
        self.compute(false, move || {
            let spec = doc.to_spec(&caps)?;
            Ok(crate::flight::plan_flight(&spec)?)
        })
        .await
    }
}

/// A stored flight's request, as a document.
fn stored_request(rec: &FlightRecord) -> ServiceResult<FlightDocument> {
    serde_json::from_value(rec.request.clone())
        .map_err(|e| ServiceError::internal("stored flight request unreadable", e))
}

/// The world of a resolved document.
fn world_in(resolved: &FlightDocument) -> ServiceResult<Option<Arc<World>>> {
    resolved
        .world
        .as_ref()
        .map(|w| w.to_world("world."))
        .transpose()
        .map_err(|e| ServiceError::internal("stored flight world unreadable", e))
        .map(|w| w.map(Arc::new))
}
