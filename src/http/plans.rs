//! `/v1/plans`: plan a trajectory, read it back, sample it.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiJson, ApiQuery};
use super::resources::{PlanResource, PlanSamples, RateQuery, rfc3339};
use crate::flight::{Caps, PlanDocument, PlanView, SpecError, plan_waypoints};
use crate::planner::Plan;
use crate::store::PlanRecord;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use time::OffsetDateTime;

/// Documents of at most this many waypoints are planned (and a plan's response encoded)
/// on the async thread: that takes tens of microseconds at most (degree 15 included),
/// less than the hand-off to a blocking thread and back. Larger plans take
/// milliseconds and go to a blocking thread.
const INLINE_WAYPOINTS: usize = 16;

/// Whether a document is small enough to plan on the async thread.
fn plan_inline(doc: &PlanDocument) -> bool {
    doc.waypoints.len() <= INLINE_WAYPOINTS
}

/// Plan on a blocking thread, unless the document is small.
pub async fn plan_blocking(
    state: &AppState,
    doc: PlanDocument,
) -> ApiResult<(Plan, crate::planner::Continuity)> {
    let caps = state.caps;
    if plan_inline(&doc) {
        return plan_document(&doc, &caps).map_err(ApiError::from);
    }
    tokio::task::spawn_blocking(move || plan_document(&doc, &caps))
        .await
        .map_err(|e| ApiError::internal("planning failed", e))?
        .map_err(ApiError::from)
}

/// Plan a document within the service's limits.
fn plan_document(
    doc: &PlanDocument,
    caps: &Caps,
) -> Result<(Plan, crate::planner::Continuity), SpecError> {
    let (wps, opts, vehicle) = doc.to_parts(caps)?;
    let plan = plan_waypoints(&wps, &opts, &vehicle)?;
    check_figures(&plan)?;
    if plan.trajectory.duration() > caps.max_duration_s {
        return Err(SpecError::combination(
            "planner",
            format!(
                "the planned trajectory lasts {:.1} s, more than the {} s allowed",
                plan.trajectory.duration(),
                caps.max_duration_s
            ),
        ));
    }
    Ok((plan, opts.continuity))
}

/// A plan's figures must be numbers: JSON has no infinity (serde writes `null`), and the
/// document promises numbers. Each input is within its range, but together they can still
/// overflow: a thrust coefficient and a top rotor speed whose thrust limit k_f·ω_max² is
/// subnormal make the peak-to-limit ratio infinite.
fn check_figures(plan: &Plan) -> Result<(), SpecError> {
    let f = &plan.feasibility;
    let trajectory = [
        f.peak_thrust_n,
        f.peak_thrust_time_s,
        f.time_scale_applied,
        f.peak_speed_mps,
        f.peak_acceleration_mps2,
        plan.planned_distance_m,
        plan.envelope.excess_m,
    ];
    if trajectory.iter().any(|x| !x.is_finite()) {
        return Err(SpecError::combination(
            "planner",
            "the planned trajectory's speed, acceleration or thrust is not a finite number; \
             lengthen the segment times",
        ));
    }
    if !(f.max_thrust_n.is_finite() && f.thrust_ratio.is_finite()) {
        return Err(SpecError::combination(
            "vehicle",
            format!(
                "the vehicle's thrust limit ({} N, from k_f and rotor_speed_max) is too small \
                 or too large to compare the plan's peak thrust ({} N) with",
                f.max_thrust_n, f.peak_thrust_n
            ),
        ));
    }
    Ok(())
}

/// Plan a trajectory through waypoints and store it.
#[utoipa::path(
    post,
    path = "/v1/plans",
    tag = "plans",
    request_body = PlanDocument,
    responses(
        (status = 201, description = "The plan", body = PlanResource,
            headers(("Location" = String, description = "URL of the stored plan"))),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Invalid field", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn create_plan(
    State(state): State<AppState>,
    ApiJson(doc): ApiJson<PlanDocument>,
) -> ApiResult<impl IntoResponse> {
    let caps = state.caps;
    let id = super::new_id();
    let created_at = OffsetDateTime::now_utc();
    // plan, then write the request, the plan and the response body once each; on one
    // trip to a blocking thread unless the plan is small (a plan of thousands of
    // segments is megabytes of JSON)
    let small = plan_inline(&doc);
    let work = move || -> ApiResult<_> {
        let (plan, continuity) = plan_document(&doc, &caps)?;
        let encoding = |e| ApiError::internal("encoding the plan failed", e);
        let request = serde_json::to_string(&doc).map_err(encoding)?;
        let view = PlanView::new(&plan, continuity, true);
        let plan = serde_json::to_string(&view).map_err(encoding)?;
        let body = resource_body(&id, &rfc3339(created_at), &plan).map_err(encoding)?;
        let record = PlanRecord {
            id,
            created_at,
            request,
            plan,
        };
        Ok((record, body))
    };
    let (record, body) = if small {
        work()?
    } else {
        tokio::task::spawn_blocking(work)
            .await
            .map_err(|e| ApiError::internal("planning failed", e))??
    };
    state.store.insert_plan(&record).await?;
    let mut headers = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/plans/{}", record.id)) {
        headers.insert(header::LOCATION, v);
    }
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Ok((StatusCode::CREATED, headers, body))
}

/// The JSON of a [`PlanResource`] from the plan's own JSON object, which is not encoded
/// again: the id and time, then the plan's fields, as `#[serde(flatten)]` writes them.
fn resource_body(id: &str, created_at: &str, plan: &str) -> Result<Vec<u8>, serde_json::Error> {
    use serde::ser::Error;
    let fields = plan
        .strip_prefix('{')
        .ok_or_else(|| serde_json::Error::custom("the plan is not a JSON object"))?;
    let mut out = Vec::with_capacity(fields.len() + 96);
    out.extend_from_slice(b"{\"id\":");
    serde_json::to_writer(&mut out, id)?;
    out.extend_from_slice(b",\"created_at\":");
    serde_json::to_writer(&mut out, created_at)?;
    if !fields.trim_start().starts_with('}') {
        out.push(b',');
    }
    out.extend_from_slice(fields.as_bytes());
    Ok(out)
}

/// Read a stored plan.
#[utoipa::path(
    get,
    path = "/v1/plans/{id}",
    tag = "plans",
    params(("id" = String, Path, description = "Plan id")),
    responses(
        (status = 200, description = "The plan", body = PlanResource),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn get_plan(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<PlanResource>> {
    let rec = state
        .store
        .get_plan(&id)
        .await?
        .ok_or_else(|| ApiError::not_found("plan", &id))?;
    let plan: PlanView = serde_json::from_str(&rec.plan)
        .map_err(|e| ApiError::internal("stored plan unreadable", e))?;
    Ok(axum::Json(PlanResource {
        id: rec.id,
        created_at: rfc3339(rec.created_at),
        plan,
    }))
}

/// Most samples one request may return.
pub const MAX_SAMPLES: f64 = 200_000.0;

/// Sample a stored plan's position, velocity, acceleration, jerk and yaw over time.
#[utoipa::path(
    get,
    path = "/v1/plans/{id}/samples",
    tag = "plans",
    params(("id" = String, Path, description = "Plan id"), RateQuery),
    responses(
        (status = 200, description = "Samples from 0 to the plan's duration", body = PlanSamples),
        (status = 400, description = "Bad rate", body = ErrorBody),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn plan_samples(
    State(state): State<AppState>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<RateQuery>,
) -> ApiResult<axum::Json<PlanSamples>> {
    let rate = q.rate_hz.unwrap_or(50.0);
    if !(rate.is_finite() && rate > 0.0 && rate <= 1000.0) {
        return Err(ApiError::bad_request(
            "invalid_parameter",
            format!("rate_hz must be > 0 and <= 1000, got {rate}"),
        )
        .field("rate_hz"));
    }
    let rec = state
        .store
        .get_plan(&id)
        .await?
        .ok_or_else(|| ApiError::not_found("plan", &id))?;
    let doc: PlanDocument = serde_json::from_str(&rec.request)
        .map_err(|e| ApiError::internal("stored plan request unreadable", e))?;
    let (plan, _) = plan_blocking(&state, doc).await?;
    let duration = plan.trajectory.duration();
    let n = (duration * rate).floor() + 1.0;
    if n > MAX_SAMPLES {
        // rate_hz is in range, but not for a plan this long
        return Err(ApiError::bad_request(
            "invalid_combination",
            format!(
                "{n} samples ({duration:.1} s at {rate} Hz) would exceed the limit of \
                 {MAX_SAMPLES}; lower rate_hz"
            ),
        )
        .field("rate_hz"));
    }
    let samples = tokio::task::spawn_blocking(move || {
        let n = n as usize;
        let mut s = PlanSamples {
            plan_id: id,
            rate_hz: rate,
            t: Vec::with_capacity(n),
            position: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            acceleration: Vec::with_capacity(n),
            jerk: Vec::with_capacity(n),
            yaw: Vec::with_capacity(n),
        };
        let mut cursor = 0;
        for i in 0..n {
            let t = i as f64 / rate;
            let f = plan.trajectory.eval_from(t, &mut cursor);
            let a = |v: nalgebra::Vector3<f64>| [v.x, v.y, v.z];
            s.t.push(t);
            s.position.push(a(f.position));
            s.velocity.push(a(f.velocity));
            s.acceleration.push(a(f.acceleration));
            s.jerk.push(a(f.jerk));
            s.yaw.push(f.yaw);
        }
        s
    })
    .await
    .map_err(|e| ApiError::internal("sampling failed", e))?;
    Ok(axum::Json(samples))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// The body written around the plan's own JSON is byte for byte what serialising the
    /// whole resource gives.
    #[test]
    fn the_created_body_is_the_resource_serialised() {
        let doc: PlanDocument = serde_json::from_value(json!({
            "waypoints": [[0, 0, 0], [1, 0, 1], [2, 1, 1], [1, 2, 0.5]],
            "planner": {"degree": 7}
        }))
        .expect("document");
        let (plan, continuity) = plan_document(&doc, &Caps::default()).expect("plan");
        let view = PlanView::new(&plan, continuity, true);
        let text = serde_json::to_string(&view).expect("plan JSON");
        let (id, at) = ("p-\"1\"", "2026-12-17T00:00:00.5Z");
        let body = resource_body(id, at, &text).expect("body");
        let whole = serde_json::to_vec(&PlanResource {
            id: id.to_string(),
            created_at: at.to_string(),
            plan: view,
        })
        .expect("resource JSON");
        assert_eq!(String::from_utf8(body), String::from_utf8(whole));
    }

    #[test]
    fn the_created_body_of_an_empty_or_odd_plan() {
        let body = resource_body("a", "t", "{}").expect("empty object");
        let v: serde_json::Value = serde_json::from_slice(&body).expect("valid JSON");
        assert_eq!(v, json!({"id": "a", "created_at": "t"}));
        assert!(resource_body("a", "t", "[1]").is_err());
    }
}
