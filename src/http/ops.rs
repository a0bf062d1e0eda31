//! Operational endpoints: liveness, readiness, metrics, the OpenAPI document.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::resources::Health;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use std::fmt::Write as _;
use std::sync::atomic::Ordering;

/// Liveness: the process answers.
#[utoipa::path(
    get,
    path = "/healthz",
    tag = "operations",
    responses((status = 200, description = "Alive", body = Health))
)]
pub async fn healthz() -> axum::Json<Health> {
    axum::Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        workers: None,
        queue_depth: None,
    })
}

/// Readiness: the store answers a write probe and the workers are up.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "operations",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "Not ready; the error says why", body = ErrorBody),
    )
)]
pub async fn readyz(State(state): State<AppState>) -> ApiResult<axum::Json<Health>> {
    state.service.store().ping().await.map_err(|e| {
        ApiError::unavailable(
            "store_unavailable",
            format!("the run store is not usable: {e}"),
            5,
        )
    })?;
    if !state.service.pool().healthy() {
        return Err(ApiError::unavailable(
            "workers_unavailable",
            "the worker pool is stopping or a worker has stopped",
            5,
        ));
    }
    Ok(axum::Json(Health {
        status: "ready".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        workers: Some(state.service.pool().workers()),
        queue_depth: Some(state.service.pool().queue_depth()),
    }))
}

/// Prometheus metrics: flights by status, queue depth, simulation time, HTTP latency.
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses((status = 200, description = "Prometheus text format", body = String, content_type = "text/plain"))
)]
pub async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    let mut out = String::with_capacity(4096);
    out.push_str(
        "# HELP quadflight_flights Stored flights by status.\n# TYPE quadflight_flights gauge\n",
    );
    match state.service.store().count_by_status().await {
        Ok(counts) => {
            for (s, n) in counts {
                let _ = writeln!(out, "quadflight_flights{{status=\"{}\"}} {n}", s.as_str());
            }
            out.push_str("# HELP quadflight_store_up 1 when the store answered.\n# TYPE quadflight_store_up gauge\nquadflight_store_up 1\n");
        }
        Err(_) => {
            out.push_str("# HELP quadflight_store_up 1 when the store answered.\n# TYPE quadflight_store_up gauge\nquadflight_store_up 0\n");
        }
    }
    let p = state.service.pool();
    let st = p.stats();
    let _ = write!(
        out,
        "# HELP quadflight_queue_depth Flights waiting for a worker.\n# TYPE quadflight_queue_depth gauge\nquadflight_queue_depth {}\n\
# HELP quadflight_queue_capacity Places in the queue.\n# TYPE quadflight_queue_capacity gauge\nquadflight_queue_capacity {}\n\
# HELP quadflight_workers Simulation workers.\n# TYPE quadflight_workers gauge\nquadflight_workers {}\n\
# HELP quadflight_simulations_running Simulations running now.\n# TYPE quadflight_simulations_running gauge\nquadflight_simulations_running {}\n\
# HELP quadflight_flights_flown_total Simulations that ran to an outcome.\n# TYPE quadflight_flights_flown_total counter\nquadflight_flights_flown_total {}\n\
# HELP quadflight_flights_failed_total Flights that failed in the service.\n# TYPE quadflight_flights_failed_total counter\nquadflight_flights_failed_total {}\n\
# HELP quadflight_simulated_seconds_total Simulated flight time.\n# TYPE quadflight_simulated_seconds_total counter\nquadflight_simulated_seconds_total {}\n\
# HELP quadflight_simulation_wall_seconds_total Wall time spent in simulations (paced flights included).\n# TYPE quadflight_simulation_wall_seconds_total counter\nquadflight_simulation_wall_seconds_total {}\n\
# HELP quadflight_live_connections Open WebSocket connections.\n# TYPE quadflight_live_connections gauge\nquadflight_live_connections {}\n",
        p.queue_depth(),
        p.queue_capacity(),
        p.workers(),
        st.running.load(Ordering::Relaxed),
        st.flown.load(Ordering::Relaxed),
        st.failed.load(Ordering::Relaxed),
        st.sim_micros.load(Ordering::Relaxed) as f64 / 1e6,
        st.wall_micros.load(Ordering::Relaxed) as f64 / 1e6,
        state.max_ws - state.ws_limit.available_permits(),
    );
    state.http_metrics.render(&mut out);
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        out,
    )
}

/// The OpenAPI document of this service.
#[utoipa::path(
    get,
    path = "/openapi.json",
    tag = "operations",
    responses((status = 200, description = "OpenAPI 3.1 document", body = Object))
)]
pub async fn openapi_doc() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi_json(),
    )
}
