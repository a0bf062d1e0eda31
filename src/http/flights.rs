//! `/v1/flights`: submit, list, read, cancel, delete, telemetry.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiJson, ApiQuery};
use super::plans::plan_blocking;
use super::resources::{
    FlightPageResource, FlightResource, ListQuery, Status, Telemetry, TelemetryFormat,
    TelemetryQuery,
};
use crate::flight::{FlightDocument, PlanDocument, SpecError, frames_to_csv};
use crate::jobs::{Job, decode_telemetry};
use crate::store::{DeleteOutcome, FlightStatus, NewFlight};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use time::OffsetDateTime;

/// Resolve `plan_id` into the stored plan's waypoints and planner options.
pub async fn resolve_document(state: &AppState, doc: &FlightDocument) -> ApiResult<FlightDocument> {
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
    let rec = state.store.get_plan(plan_id).await?.ok_or_else(|| {
        ApiError::from(SpecError::not_found(
            "plan_id",
            format!("no plan with id {plan_id:?}"),
        ))
    })?;
    let pd: PlanDocument = serde_json::from_str(&rec.request)
        .map_err(|e| ApiError::internal("stored plan request unreadable", e))?;
    Ok(FlightDocument {
        waypoints: Some(pd.waypoints),
        plan_id: None,
        planner: pd.planner,
        vehicle: doc.vehicle.clone().or(pd.vehicle),
        controller: doc.controller.clone(),
        sim: doc.sim.clone(),
    })
}

/// Validate and plan a flight document into a job (on a blocking thread).
pub async fn prepare_job(state: &AppState, id: String, doc: &FlightDocument) -> ApiResult<Job> {
    let resolved = resolve_document(state, doc).await?;
    let spec = resolved.to_spec(&state.caps)?;
    let wanted = spec.sim.settle_time_s;
    let pd = PlanDocument {
        waypoints: resolved.waypoints.clone().unwrap_or_default(),
        planner: resolved.planner.clone(),
        vehicle: resolved.vehicle.clone(),
    };
    let (plan, _) = plan_blocking(state, pd).await?;
    let total = plan.trajectory.duration() + wanted;
    let budget = spec.sim.max_time_s.unwrap_or(f64::INFINITY);
    if total.min(budget) > state.caps.max_sim_time_s {
        return Err(SpecError::combination(
            "sim",
            format!(
                "the flight would simulate {total:.1} s, more than the {} s allowed; set sim.max_time_s or shorten the path",
                state.caps.max_sim_time_s
            ),
        )
        .into());
    }
    Ok(Job {
        id,
        spec,
        plan: std::sync::Arc::new(plan),
    })
}

/// Submit a flight. It is stored as `queued` before this returns.
#[utoipa::path(
    post,
    path = "/v1/flights",
    tag = "flights",
    request_body = FlightDocument,
    responses(
        (status = 202, description = "Accepted and queued", body = FlightResource,
            headers(("Location" = String, description = "URL of the flight"))),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Invalid field", body = ErrorBody),
        (status = 503, description = "Queue full or store unavailable; see Retry-After", body = ErrorBody,
            headers(("Retry-After" = u64, description = "Seconds to wait"))),
    )
)]
pub async fn create_flight(
    State(state): State<AppState>,
    ApiJson(doc): ApiJson<FlightDocument>,
) -> ApiResult<Response> {
    let id = super::new_id();
    let job = prepare_job(&state, id.clone(), &doc).await?;
    let reservation = state.pool.try_reserve().map_err(|_| {
        ApiError::unavailable(
            "queue_full",
            format!(
                "all {} queue places are taken; try again shortly",
                state.pool.queue_capacity()
            ),
            1,
        )
    })?;
    let request = serde_json::to_value(&doc).map_err(|e| ApiError::internal("encoding", e))?;
    let rec = state
        .store
        .insert_flight(&NewFlight {
            id: id.clone(),
            created_at: OffsetDateTime::now_utc(),
            request,
        })
        .await?;
    reservation.send(job);
    let mut headers = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/flights/{id}")) {
        headers.insert(header::LOCATION, v);
    }
    Ok((
        StatusCode::ACCEPTED,
        headers,
        axum::Json(FlightResource::from_record(&rec, true)),
    )
        .into_response())
}

/// List flights, newest first.
#[utoipa::path(
    get,
    path = "/v1/flights",
    tag = "flights",
    params(ListQuery),
    responses(
        (status = 200, description = "A page of flights", body = FlightPageResource),
        (status = 400, description = "Bad parameter", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn list_flights(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> ApiResult<axum::Json<FlightPageResource>> {
    let limit = q.limit.unwrap_or(20);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::bad_request(
            "invalid_parameter",
            format!("limit must be from 1 to 500, got {limit}"),
        )
        .field("limit"));
    }
    let page = state
        .store
        .list_flights(q.status.map(Into::into), limit, q.cursor.as_deref())
        .await?;
    Ok(axum::Json(FlightPageResource {
        items: page
            .items
            .iter()
            .map(|r| FlightResource::from_record(r, false))
            .collect(),
        next_cursor: page.next_cursor,
    }))
}

async fn load(state: &AppState, id: &str) -> ApiResult<crate::store::FlightRecord> {
    state
        .store
        .get_flight(id)
        .await?
        .ok_or_else(|| ApiError::not_found("flight", id))
}

/// Read a flight: status, timestamps, the request and, when finished, the report.
#[utoipa::path(
    get,
    path = "/v1/flights/{id}",
    tag = "flights",
    params(("id" = String, Path, description = "Flight id")),
    responses(
        (status = 200, description = "The flight", body = FlightResource),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn get_flight(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<FlightResource>> {
    Ok(axum::Json(FlightResource::from_record(
        &load(&state, &id).await?,
        true,
    )))
}

/// Cancel a queued or running flight. A queued flight is cancelled at once (200); a
/// running one is asked to stop and ends `cancelled` shortly after (202).
#[utoipa::path(
    post,
    path = "/v1/flights/{id}/cancel",
    tag = "flights",
    params(("id" = String, Path, description = "Flight id")),
    responses(
        (status = 200, description = "Cancelled", body = FlightResource),
        (status = 202, description = "Stopping", body = FlightResource),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 409, description = "Already finished", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn cancel_flight(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let rec = load(&state, &id).await?;
    if rec.status.is_finished() {
        return Err(ApiError::conflict(format!(
            "flight {id} is already {}",
            rec.status.as_str()
        )));
    }
    let now = OffsetDateTime::now_utc();
    if rec.status == FlightStatus::Queued && state.store.cancel_queued(&id, now).await? {
        let rec = load(&state, &id).await?;
        return Ok(axum::Json(FlightResource::from_record(&rec, true)).into_response());
    }
    // running (or started in the meantime)
    state.pool.cancel_running(&id);
    let rec = load(&state, &id).await?;
    let code = if rec.status.is_finished() {
        StatusCode::OK
    } else {
        StatusCode::ACCEPTED
    };
    Ok((code, axum::Json(FlightResource::from_record(&rec, true))).into_response())
}

/// Delete a finished flight and its telemetry.
#[utoipa::path(
    delete,
    path = "/v1/flights/{id}",
    tag = "flights",
    params(("id" = String, Path, description = "Flight id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 409, description = "Still queued or running", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn delete_flight(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    match state.store.delete_flight(&id).await? {
        DeleteOutcome::Deleted => Ok(StatusCode::NO_CONTENT),
        DeleteOutcome::NotFound => Err(ApiError::not_found("flight", &id)),
        DeleteOutcome::NotFinished => Err(ApiError::conflict(format!(
            "flight {id} is still queued or running; cancel it first"
        ))),
    }
}

/// The frames of a flight: stored ones when finished, the ones so far while running.
pub async fn frames_of(
    state: &AppState,
    rec: &crate::store::FlightRecord,
) -> ApiResult<Vec<crate::flight::Frame>> {
    if !rec.status.is_finished() {
        return Ok(state
            .pool
            .hub()
            .get(&rec.id)
            .map(|l| l.frames())
            .unwrap_or_default());
    }
    match state.store.get_telemetry(&rec.id).await? {
        Some(blob) => tokio::task::spawn_blocking(move || decode_telemetry(&blob))
            .await
            .map_err(|e| ApiError::internal("telemetry decoding failed", e))?
            .map_err(|e| ApiError::internal("stored telemetry unreadable", e)),
        None => Ok(Vec::new()),
    }
}

/// The plan a flight flies: the live one while it is queued or running, otherwise
/// planned again from its stored request (planning is deterministic).
pub async fn plan_of(
    state: &AppState,
    rec: &crate::store::FlightRecord,
) -> ApiResult<std::sync::Arc<crate::planner::Plan>> {
    if let Some(live) = state.pool.hub().get(&rec.id) {
        return Ok(live.plan().clone());
    }
    let doc: FlightDocument = serde_json::from_value(rec.request.clone())
        .map_err(|e| ApiError::internal("stored flight request unreadable", e))?;
    let resolved = resolve_document(state, &doc).await?;
    let pd = PlanDocument {
        waypoints: resolved.waypoints.unwrap_or_default(),
        planner: resolved.planner,
        vehicle: resolved.vehicle,
    };
    let (plan, _) = plan_blocking(state, pd).await?;
    Ok(std::sync::Arc::new(plan))
}

async fn mcap_response(
    state: &AppState,
    rec: &crate::store::FlightRecord,
    frames: Vec<crate::flight::Frame>,
) -> ApiResult<Response> {
    let plan = plan_of(state, rec).await?;
    let start_ns = rec
        .started_at
        .and_then(|t| u64::try_from(t.unix_timestamp_nanos()).ok())
        .unwrap_or(0);
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("flight_id".to_string(), rec.id.clone());
    meta.insert("status".to_string(), rec.status.as_str().to_string());
    if let Some(outcome) = rec
        .report
        .as_ref()
        .and_then(|r| r.get("outcome"))
        .and_then(|o| o.as_str())
    {
        meta.insert("outcome".to_string(), outcome.to_string());
    }
    meta.insert("request".to_string(), rec.request.to_string());
    let id = rec.id.clone();
    let bytes = tokio::task::spawn_blocking(move || {
        crate::flight::foxglove::to_mcap(&id, &plan, &frames, start_ns, &meta)
    })
    .await
    .map_err(|e| ApiError::internal("rendering MCAP failed", e))?
    .map_err(|e| ApiError::internal("rendering MCAP failed", e))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"flight-{}.mcap\"", rec.id),
            ),
        ],
        bytes,
    )
        .into_response())
}

/// Every recorded frame, as JSON or CSV (`?format=csv` or `Accept: text/csv`), or an
/// MCAP file for Foxglove (`?format=mcap`).
#[utoipa::path(
    get,
    path = "/v1/flights/{id}/telemetry",
    tag = "flights",
    params(("id" = String, Path, description = "Flight id"), TelemetryQuery),
    responses(
        (status = 200, description = "Frames", content(
            (Telemetry = "application/json"),
            (String = "text/csv"),
            (Vec<u8> = "application/octet-stream"),
        )),
        (status = 400, description = "Bad parameter", body = ErrorBody),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn telemetry(
    State(state): State<AppState>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<TelemetryQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let rec = load(&state, &id).await?;
    let frames = frames_of(&state, &rec).await?;
    if q.format == Some(TelemetryFormat::Mcap) {
        return mcap_response(&state, &rec, frames).await;
    }
    let wants_csv = match q.format {
        Some(f) => f == TelemetryFormat::Csv,
        None => headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|a| a.contains("text/csv")),
    };
    // thousands of frames: render them off the async threads
    let status = Status::from(rec.status);
    let flight_id = id.clone();
    let body = tokio::task::spawn_blocking(move || {
        if wants_csv {
            Ok(frames_to_csv(&frames).into_bytes())
        } else {
            serde_json::to_vec(&Telemetry {
                flight_id,
                status,
                count: frames.len(),
                frames,
            })
        }
    })
    .await
    .map_err(|e| ApiError::internal("rendering telemetry failed", e))?
    .map_err(|e| ApiError::internal("rendering telemetry failed", e))?;
    if wants_csv {
        return Ok((
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                (
                    header::CONTENT_DISPOSITION,
                    format!("attachment; filename=\"flight-{id}.csv\""),
                ),
            ],
            body,
        )
            .into_response());
    }
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}
