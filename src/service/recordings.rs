//! Recorded flights: read a real vehicle's log against the plan it flew and store it as
//! a flight of source `recorded`, with the same report and telemetry a simulated flight
//! of that plan has.

use super::error::{ServiceError, ServiceResult};
use super::{Service, new_id};
use crate::export::encode_frames;
use crate::flight::{FlightDocument, PlanDocument, SpecError};
use crate::recording::twin::twin_of;
use crate::recording::{Align, Columns, Judge, Layout, ReadOptions, Recording, RecordingError};
use crate::store::{Finish, FlightRecord, FlightSource, NewFlight};
use std::sync::Arc;
use time::OffsetDateTime;

/// Which plan a recording is read against.
#[derive(Clone, Debug)]
pub enum RecordedPlan {
    /// A stored plan.
    Plan(String),
    /// A stored flight's plan.
    Flight(String),
    /// A flight document, planned as a flight of it would be.
    Document(Box<FlightDocument>),
    /// The log's own setpoints (`sp_x, sp_y, sp_z`, `sp_yaw`), flown from the log's first
    /// state: the recording is stored with its twin's document (the setpoints as its
    /// `reference`), with the vehicle, controller and sim of the document given, if any.
    OwnSetpoints(Option<Box<FlightDocument>>),
}

/// A recording stored as a flight.
#[derive(Debug)]
pub struct ImportedRecording {
    /// The stored flight (`completed`, source `recorded`).
    pub record: FlightRecord,
    /// The offset subtracted from the log's time (s): 0 unless aligned automatically.
    pub offset_s: f64,
}

/// A recording's problems are rules across its values (times that must increase,
/// columns of one length, a log as long as the plan): no schema states them.
fn invalid(e: RecordingError) -> ServiceError {
    SpecError::combination(e.field, e.message).into()
}

impl Service {
    /// The flight document a recording of `plan` is stored with: what a flight of that
    /// plan would have been submitted as.
    async fn recorded_document(&self, plan: &RecordedPlan) -> ServiceResult<FlightDocument> {
        Ok(match plan {
            RecordedPlan::Plan(id) => {
                let rec = self.store.get_plan(id).await?.ok_or_else(|| {
                    ServiceError::from(SpecError::not_found(
                        "plan_id",
                        format!("no plan with id {id:?}"),
                    ))
                })?;
                let pd: PlanDocument = serde_json::from_str(&rec.request)
                    .map_err(|e| ServiceError::internal("stored plan request unreadable", e))?;
                pd.into_flight_document()
            }
            RecordedPlan::Flight(id) => {
                let rec = self.store.get_flight(id).await?.ok_or_else(|| {
                    ServiceError::from(SpecError::not_found(
                        "flight_id",
                        format!("no flight with id {id:?}"),
                    ))
                })?;
                let doc: FlightDocument = serde_json::from_value(rec.request)
                    .map_err(|e| ServiceError::internal("stored flight request unreadable", e))?;
                self.resolve_document(&doc).await?
            }
            RecordedPlan::Document(doc) => self.resolve_document(doc).await?,
            RecordedPlan::OwnSetpoints(_) => {
                return Err(ServiceError::internal(
                    "a recording of its own setpoints has no plan to look up",
                    std::io::Error::other("OwnSetpoints"),
                ));
            }
        })
    }

    /// A log read against its own setpoints: stored with its twin's document, its time
    /// counted from its first setpoint.
    async fn import_own_setpoints(
        &self,
        recording: Recording,
        base: Option<Box<FlightDocument>>,
    ) -> ServiceResult<ImportedRecording> {
        let base = base.map(|b| *b).unwrap_or_default();
        let caps = self.caps;
        // the twin's document, its plan and the replay are a log's worth of work each:
        // on the compute pool, not the executor
        let (doc, offset, telemetry, report) = self
            .compute(false, move || {
                // the window is the twin comparison's, not the recording's: it spans the log
                let twin = twin_of(&recording, &base, Some([0.0, f64::MAX])).map_err(invalid)?;
                let spec = twin.document.to_spec(&caps)?;
                let judge = Judge::of(&spec);
                let plan = crate::flight::plan_flight(&spec)?;
                let offset = twin.log_t0;
                let replayed = recording.replay(&plan, offset, &judge).map_err(invalid)?;
                Ok((
                    twin.document,
                    offset,
                    encode_frames(&replayed.frames),
                    replayed.report,
                ))
            })
            .await?;
        self.store_recorded(&doc, telemetry, &report, offset).await
    }

    /// Fly the twin of a recording read against its own setpoints: its stored document
    /// with `with`'s vehicle, controller and sim over it (the sim's initial state and
    /// floor stay the log's unless `with` gives them), submitted as a simulated flight
    /// named after the recording and tagged `twin`.
    pub async fn simulate_recording(
        &self,
        id: &str,
        with: &FlightDocument,
    ) -> ServiceResult<super::SubmittedFlight> {
        let rec = self.flight(id).await?;
        if rec.source != FlightSource::Recorded {
            return Err(SpecError::combination(
                "id",
                format!("flight {id:?} is a simulated flight, not a recording"),
            )
            .into());
        }
        let mut doc: FlightDocument = serde_json::from_value(rec.request.clone())
            .map_err(|e| ServiceError::internal("stored flight request unreadable", e))?;
        if doc.reference.is_none() {
            return Err(SpecError::combination(
                "id",
                "this recording was read against a plan, so it holds no setpoints of its own: \
                 post the log with reference_from_log=true and its setpoint columns (sp_x, \
                 sp_y, sp_z, sp_yaw)",
            )
            .into());
        }
        for (field, given) in [
            ("waypoints", with.waypoints.is_some()),
            ("plan_id", with.plan_id.is_some()),
            ("reference", with.reference.is_some()),
            ("world_id", with.world_id.is_some()),
        ] {
            if given {
                return Err(SpecError::combination(
                    field,
                    "a twin flies the recording's own setpoints: give vehicle, controller, sim, \
                     name or tags",
                )
                .into());
            }
        }
        if with.vehicle.is_some() {
            doc.vehicle = with.vehicle.clone();
        }
        if with.controller.is_some() {
            doc.controller = with.controller.clone();
        }
        if let Some(sim) = &with.sim {
            let logged = doc.sim.take().unwrap_or_default();
            let mut merged = sim.clone();
            merged.initial_state = merged.initial_state.or(logged.initial_state);
            if merged.ground.is_none() {
                merged.ground = logged.ground;
                merged.ground_height_m = merged.ground_height_m.or(logged.ground_height_m);
            }
            merged.settle_time_s = merged.settle_time_s.or(logged.settle_time_s);
            doc.sim = Some(merged);
        }
        doc.name = with.name.clone().or_else(|| Some(format!("twin of {id}")));
        doc.tags = with.tags.clone().or_else(|| Some(vec!["twin".to_string()]));
        self.submit_flight(&doc, None).await
    }

    /// Read `columns` (as they arrived, `layout`, through `opts`) against the plan, align
    /// them, judge them by the rules a simulated flight of the document would be held to
    /// (its world included), and store the result as a flight of source `recorded`.
    pub async fn import_recording(
        &self,
        plan: RecordedPlan,
        columns: Columns,
        layout: Layout,
        opts: ReadOptions,
        align: Align,
    ) -> ServiceResult<ImportedRecording> {
        let recording = Recording::new(&columns, layout, &opts).map_err(invalid)?;
        drop(columns);
        if let RecordedPlan::OwnSetpoints(base) = plan {
            return self.import_own_setpoints(recording, base).await;
        }
        let mut doc = self.recorded_document(&plan).await?;
        // judged as a flight of the document as given, its tolerances and world included
        let judge = Judge::of(&doc.to_spec(&self.caps)?);
        // the stored document is plannable on its own: the flight's plan, replay and
        // export read it again
        doc.plan_id = None;
        doc.sim = None;
        doc.controller = None;
        doc.to_spec(&self.caps)?;
        let (planned, _) = self.plan(doc.plan_document()).await?;
        let plan = Arc::new(planned.plan);
        let replayed = {
            let plan = plan.clone();
            self.compute(false, move || {
                let offset = match align {
                    Align::None => 0.0,
                    Align::Auto => recording.auto_offset(&plan).map_err(invalid)?,
                };
                let replayed = recording.replay(&plan, offset, &judge).map_err(invalid)?;
                Ok((offset, encode_frames(&replayed.frames), replayed.report))
            })
            .await?
        };
        let (offset_s, telemetry, report) = replayed;
        self.store_recorded(&doc, telemetry, &report, offset_s)
            .await
    }

    /// Store a replayed recording as a flight of source `recorded`, with `doc` as its
    /// request.
    async fn store_recorded(
        &self,
        doc: &FlightDocument,
        telemetry: Vec<u8>,
        report: &crate::flight::FlightReport,
        offset_s: f64,
    ) -> ServiceResult<ImportedRecording> {
        let encoding = |e| ServiceError::internal("encoding the recorded flight", e);
        let now = OffsetDateTime::now_utc();
        let new = NewFlight {
            source: FlightSource::Recorded,
            ..NewFlight::new(new_id(), now, serde_json::to_value(doc).map_err(encoding)?)
        };
        let id = new.id.clone();
        self.store.insert_flight(&new).await?;
        self.store.mark_running(&id, now).await?;
        let finish = Finish::Completed {
            report: serde_json::to_value(report).map_err(encoding)?,
            telemetry,
        };
        self.store.finish_flight(&id, finish, now).await?;
        let record = self.flight(&id).await?;
        Ok(ImportedRecording { record, offset_s })
    }
}
