//! `GET /v1/flights/{id}/compare?with=`: two flights' paths against each other.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::ApiQuery;
use super::resources::Status;
use crate::flight::{AxisDifference, PathComparison};
use crate::service::{ComparedFlights, ServiceError};
use axum::extract::{Path, State};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Query of the compare endpoint.
#[derive(Clone, Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CompareQuery {
    /// Id of the other flight (B). Required: without it, or empty, the answer is 422
    /// naming `with`.
    #[param(required = true, min_length = 1)]
    pub with: Option<String>,
}

/// The difference along one axis, A − B, at zero shift.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, ToSchema)]
pub struct AxisFigures {
    /// Root mean square of the difference (m).
    #[schema(minimum = 0.0)]
    pub rms_m: f64,
    /// Largest absolute difference (m).
    #[schema(minimum = 0.0)]
    pub max_m: f64,
}

impl From<AxisDifference> for AxisFigures {
    fn from(d: AxisDifference) -> Self {
        AxisFigures {
            rms_m: d.rms_m,
            max_m: d.max_m,
        }
    }
}

/// The differences along x, y and z.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, ToSchema)]
pub struct PerAxisFigures {
    /// Along x (m).
    pub x: AxisFigures,
    /// Along y (m).
    pub y: AxisFigures,
    /// Along z (m, up).
    pub z: AxisFigures,
}

/// Two flights' positions against each other over the time both have telemetry.
///
/// Both paths are read on one grid, every `grid_step_s` (10 ms) from the start of their
/// common span `span_s`, each linearly interpolated between its own frames. The RMS and
/// largest distance are at zero shift; the delay that best aligns the paths is reported
/// beside them, with the RMS left after it, and never taken out of them.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct FlightComparison {
    /// Flight A: the `{id}` of the URL.
    pub flight_id: String,
    /// Flight B, the `with` parameter.
    pub with: String,
    /// A's status when read: a running flight is compared over its frames so far.
    pub flight_status: Status,
    /// B's status when read.
    pub with_status: Status,
    /// The common span `[t0, t1]` (s, flight time): from the later first frame to the
    /// earlier last one.
    #[schema(min_items = 2, max_items = 2)]
    pub span_s: [f64; 2],
    /// The span of A's frames `[first, last]` (s).
    #[schema(min_items = 2, max_items = 2)]
    pub flight_span_s: [f64; 2],
    /// The span of B's frames `[first, last]` (s).
    #[schema(min_items = 2, max_items = 2)]
    pub with_span_s: [f64; 2],
    /// Grid samples compared: `t0`, `t0 + grid_step_s`, … up to `t1`; at least 2.
    #[schema(minimum = 2)]
    pub samples: usize,
    /// Spacing of the grid (s).
    pub grid_step_s: f64,
    /// RMS of the distance |A(t) − B(t)| over the grid (m).
    #[schema(minimum = 0.0)]
    pub position_rms_m: f64,
    /// Largest distance |A(t) − B(t)| on the grid (m).
    #[schema(minimum = 0.0)]
    pub position_max_m: f64,
    /// Grid time of that largest distance (s); the first, when it is reached more than once.
    pub max_at_s: f64,
    /// RMS and largest absolute difference along each axis, at zero shift.
    pub per_axis: PerAxisFigures,
    /// The shift d (s) at which B at t − d best matches A at t (least mean square
    /// distance): positive when B reaches A's positions d earlier (B runs ahead),
    /// negative when B lags. Searched within ±`max_delay_s` at every grid step, refined
    /// to a tenth of a step around the best, then placed between those by a parabola;
    /// 0 when no shift does better than none. A shift counts only when it leaves at
    /// least half of `samples` (and 2) in common. Swapping the flights negates it.
    pub delay_s: f64,
    /// RMS of the distance between A at t and B at t − `delay_s` (m), over the grid
    /// samples both cover at that shift; equals `position_rms_m` when `delay_s` is 0.
    #[schema(minimum = 0.0)]
    pub rms_after_delay_m: f64,
    /// Grid samples both flights cover at `delay_s`.
    pub samples_after_delay: usize,
    /// The delay was searched within ± this (s).
    pub max_delay_s: f64,
}

impl FlightComparison {
    fn new(flight_id: String, with: String, c: &ComparedFlights) -> Self {
        let r: &PathComparison = &c.comparison;
        let [x, y, z] = r.per_axis;
        FlightComparison {
            flight_id,
            with,
            flight_status: c.status.into(),
            with_status: c.with_status.into(),
            span_s: r.span_s,
            flight_span_s: r.span_a_s,
            with_span_s: r.span_b_s,
            samples: r.samples,
            grid_step_s: r.grid_step_s,
            position_rms_m: r.position_rms_m,
            position_max_m: r.position_max_m,
            max_at_s: r.max_at_s,
            per_axis: PerAxisFigures {
                x: x.into(),
                y: y.into(),
                z: z.into(),
            },
            delay_s: r.delay_s,
            rms_after_delay_m: r.rms_after_delay_m,
            samples_after_delay: r.samples_after_delay,
            max_delay_s: r.max_delay_s,
        }
    }
}

/// Compare a flight's path with another's: position RMS and largest difference, in all
/// and per axis, over the time both have telemetry, and the delay that best aligns them.
/// A recorded flight compares as a simulated one does, by its frames.
#[utoipa::path(
    get,
    path = "/v1/flights/{id}/compare",
    tag = "flights",
    params(("id" = String, Path, description = "Flight A"), CompareQuery),
    responses(
        (status = 200, description = "The comparison", body = FlightComparison),
        (status = 400, description = "Unknown query parameter", body = ErrorBody),
        (status = 404, description = "Unknown flight: `field` is `id` for A, `with` for B", body = ErrorBody),
        (status = 409, description = "A flight has no telemetry to compare (queued, running before its first frame, or finished without frames)", body = ErrorBody),
        (status = 422, description = "`with` missing or empty (invalid_value), or the two flights share fewer than two grid samples of time (invalid_combination, the message giving both spans); `field` is `with`", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn compare_flights(
    State(state): State<AppState>,
    Path(id): Path<String>,
    ApiQuery(q): ApiQuery<CompareQuery>,
) -> ApiResult<axum::Json<FlightComparison>> {
    let Some(with) = q.with.filter(|w| !w.is_empty()) else {
        return Err(crate::flight::SpecError::new(
            "with",
            "with is required: the id of the flight to compare this one with",
        )
        .into());
    };
    let compared = state
        .service
        .compare_flights(&id, &with)
        .await
        .map_err(|e| match e {
            // the first lookup is of `id`: an unknown id that is not it is `with`'s
            ServiceError::NotFound { what, id: unknown } if unknown != id => {
                ApiError::not_found(what, &unknown).field("with")
            }
            other => other.into(),
        })?;
    Ok(axum::Json(FlightComparison::new(id, with, &compared)))
}
