//! Operational endpoints: liveness, readiness, metrics, the OpenAPI document.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::resources::{DatabaseHealth, Health, NatsHealth};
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
        replica: None,
        database: None,
        nats: None,
    })
}

/// Readiness: the store answers a write probe and the workers are up; the answer
/// also says which database this is and how the NATS connection is.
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
    let service = &state.service;
    let shared = service.shared_queue();
    let queue_depth = match shared {
        Some(q) => usize::try_from(q.stats().depth.load(Ordering::Relaxed)).unwrap_or(0),
        None => service.pool().queue_depth(),
    };
    Ok(axum::Json(Health {
        status: "ready".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        workers: Some(service.pool().workers()),
        queue_depth: Some(queue_depth),
        replica: Some(service.replica().to_string()),
        database: Some(DatabaseHealth {
            backend: service.store().backend().to_string(),
            status: "up".into(),
            shared_queue: shared.is_some(),
        }),
        nats: Some(NatsHealth {
            status: service
                .bus()
                .map_or("not_configured", |b| b.state())
                .to_string(),
        }),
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
    render_replica(&state, &mut out);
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

/// The replica's identity, its part in the shared queue and its NATS side.
fn render_replica(state: &AppState, out: &mut String) {
    let service = &state.service;
    let replica = service.replica().replace(['\\', '"', '\n'], "_");
    let _ = write!(
        out,
        "# HELP quadflight_replica_info This replica's identity (QUADFLIGHT_REPLICA_ID).\n# TYPE quadflight_replica_info gauge\nquadflight_replica_info{{replica=\"{replica}\"}} 1\n"
    );
    if let Some(q) = service.shared_queue() {
        let s = q.stats();
        let claims = s.claims.load(Ordering::Relaxed);
        let _ = write!(
            out,
            "# HELP quadflight_shared_queue_depth Flights waiting in the shared queue (as last counted).\n# TYPE quadflight_shared_queue_depth gauge\nquadflight_shared_queue_depth {}\n\
# HELP quadflight_queue_leases_held Flights this replica holds a lease on.\n# TYPE quadflight_queue_leases_held gauge\nquadflight_queue_leases_held {}\n\
# HELP quadflight_queue_claims_total Flights this replica claimed.\n# TYPE quadflight_queue_claims_total counter\nquadflight_queue_claims_total {claims}\n\
# HELP quadflight_queue_empty_claims_total Claims that found the queue empty.\n# TYPE quadflight_queue_empty_claims_total counter\nquadflight_queue_empty_claims_total {}\n\
# HELP quadflight_queue_claim_seconds_total Time in claim statements that found a flight.\n# TYPE quadflight_queue_claim_seconds_total counter\nquadflight_queue_claim_seconds_total {}\n\
# HELP quadflight_queue_wait_seconds_total Time claimed flights waited in the queue, summed.\n# TYPE quadflight_queue_wait_seconds_total counter\nquadflight_queue_wait_seconds_total {}\n\
# HELP quadflight_queue_lease_expiries_total Flights this replica's reaper took back after their lease ran out.\n# TYPE quadflight_queue_lease_expiries_total counter\nquadflight_queue_lease_expiries_total {}\n\
# HELP quadflight_queue_leases_lost_total Leases this replica held and lost.\n# TYPE quadflight_queue_leases_lost_total counter\nquadflight_queue_leases_lost_total {}\n\
# HELP quadflight_queue_renew_failures_total Lease renewals the store did not answer.\n# TYPE quadflight_queue_renew_failures_total counter\nquadflight_queue_renew_failures_total {}\n\
# HELP quadflight_queue_notifications_total Queue notifications received.\n# TYPE quadflight_queue_notifications_total counter\nquadflight_queue_notifications_total {}\n",
            s.depth.load(Ordering::Relaxed),
            q.held(),
            s.empty_claims.load(Ordering::Relaxed),
            s.claim_micros.load(Ordering::Relaxed) as f64 / 1e6,
            s.wait_micros.load(Ordering::Relaxed) as f64 / 1e6,
            s.lease_expiries.load(Ordering::Relaxed),
            s.leases_lost.load(Ordering::Relaxed),
            s.renew_failures.load(Ordering::Relaxed),
            s.notifications.load(Ordering::Relaxed),
        );
    }
    if let Some(bus) = service.bus() {
        let s = bus.stats();
        let _ = write!(
            out,
            "# HELP quadflight_nats_up 1 while the NATS connection is up.\n# TYPE quadflight_nats_up gauge\nquadflight_nats_up {}\n\
# HELP quadflight_nats_published_total Live-stream messages published.\n# TYPE quadflight_nats_published_total counter\nquadflight_nats_published_total {}\n\
# HELP quadflight_nats_publish_failures_total Publishes that failed (their stream was given up).\n# TYPE quadflight_nats_publish_failures_total counter\nquadflight_nats_publish_failures_total {}\n\
# HELP quadflight_nats_streams_served_total Streams of this replica's flights served to others.\n# TYPE quadflight_nats_streams_served_total counter\nquadflight_nats_streams_served_total {}\n\
# HELP quadflight_nats_mirrors_total Flights of other replicas mirrored here.\n# TYPE quadflight_nats_mirrors_total counter\nquadflight_nats_mirrors_total {}\n\
# HELP quadflight_nats_mirrors Mirrors live now.\n# TYPE quadflight_nats_mirrors gauge\nquadflight_nats_mirrors {}\n\
# HELP quadflight_nats_gaps_total Messages missing from mirrored streams.\n# TYPE quadflight_nats_gaps_total counter\nquadflight_nats_gaps_total {}\n\
# HELP quadflight_nats_streams_lost_total Mirrored streams lost.\n# TYPE quadflight_nats_streams_lost_total counter\nquadflight_nats_streams_lost_total {}\n\
# HELP quadflight_nats_lag_seconds_total How long mirrored frames took to arrive, summed (NATS lag).\n# TYPE quadflight_nats_lag_seconds_total counter\nquadflight_nats_lag_seconds_total {}\n\
# HELP quadflight_nats_lag_samples_total Messages whose lag was measured.\n# TYPE quadflight_nats_lag_samples_total counter\nquadflight_nats_lag_samples_total {}\n",
            u8::from(bus.connected()),
            s.published.load(Ordering::Relaxed),
            s.publish_failures.load(Ordering::Relaxed),
            s.streams_served.load(Ordering::Relaxed),
            s.mirrors.load(Ordering::Relaxed),
            s.mirrors_live.load(Ordering::Relaxed),
            s.gaps.load(Ordering::Relaxed),
            s.lost.load(Ordering::Relaxed),
            s.lag_micros.load(Ordering::Relaxed) as f64 / 1e6,
            s.lag_samples.load(Ordering::Relaxed),
        );
    }
}
