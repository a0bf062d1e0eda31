//! `/v1/recordings`: import a real vehicle's log as a flight of source `recorded`.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiQuery, MAX_RECORDING_BYTES, parse_json};
use super::resources::FlightResource;
use crate::flight::FlightDocument;
use crate::recording::{
    Align, AngleUnit, ColumnMap, Layout, ReadOptions, RecordingError, UsdOptions, parse_csv,
    read_usd,
};
use crate::service::RecordedPlan;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

/// A JSON object read into a map, refusing a key given twice (a map would keep the
/// last one silently; the body's parser then names the repeated key).
fn unique_keys<'de, D, V>(d: D) -> Result<BTreeMap<String, V>, D::Error>
where
    D: Deserializer<'de>,
    V: Deserialize<'de>,
{
    struct Unique<V>(std::marker::PhantomData<V>);
    impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for Unique<V> {
        type Value = BTreeMap<String, V>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut m: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some((k, v)) = m.next_entry::<String, V>()? {
                if out.contains_key(&k) {
                    return Err(serde::de::Error::custom(format!(
                        "the key {k:?} is given more than once"
                    )));
                }
                out.insert(k, v);
            }
            Ok(out)
        }
    }
    d.deserialize_map(Unique(std::marker::PhantomData))
}

/// [`unique_keys`] of an optional object: `null` is no map, as the schema states.
fn unique_map<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<Option<BTreeMap<String, String>>, D::Error> {
    #[derive(Deserialize)]
    struct Unique(#[serde(deserialize_with = "unique_keys")] BTreeMap<String, String>);
    Ok(Option::<Unique>::deserialize(d)?.map(|u| u.0))
}

/// A recording as JSON: the plan it flew (one of `plan_id`, `flight_id` or `flight`) and
/// its columns.
#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "plan_id": "0193d7a2-5c1e-7b3a-9f00-000000000000",
    "columns": {"t": [0, 0.01, 0.02], "x": [0, 0, 0.001], "y": [0, 0, 0], "z": [1, 1, 1]},
    "align": "none"
}))]
pub struct RecordingDocument {
    /// A stored plan the vehicle flew.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_id: Option<String>,
    /// A stored flight whose plan the vehicle flew.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight_id: Option<String>,
    /// A flight document whose plan the vehicle flew; with `reference_from_log`, the
    /// vehicle, controller and sim of the twin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<FlightDocument>,
    /// Read the log against its own setpoints (`sp_x, sp_y, sp_z`, optionally `sp_yaw`
    /// in degrees) instead of a plan, its time from its first non-zero setpoint, and fly
    /// its twin: those setpoints from the log's first state, with `flight`'s vehicle,
    /// controller and sim (docs/REAL.md). Not with `plan_id` or `flight_id`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_from_log: Option<bool>,
    /// Named columns of numbers, all of one length: `t` (s), `x`, `y`, `z` (m) at least;
    /// optionally `vx, vy, vz`, `ax, ay, az`, `qw, qx, qy, qz` or `roll, pitch, yaw`,
    /// `p, q, r`, rotor speeds `w1`..`w4`, `thrust` (N), motor commands `m1`..`m4`
    /// (PWM), `battery_voltage_v`; named as in the log when `map` says so. Up to
    /// 600 000 samples, 10 minutes, 1 kHz.
    #[serde(deserialize_with = "unique_keys")]
    pub columns: BTreeMap<String, Vec<f64>>,
    /// Which column holds each quantity when the log names it otherwise:
    /// `{"x": "px", "yaw": "att_yaw"}`.
    #[serde(
        default,
        deserialize_with = "unique_map",
        skip_serializing_if = "Option::is_none"
    )]
    pub map: Option<BTreeMap<String, String>>,
    /// `rad` (default) or `deg`: the unit of `roll, pitch, yaw` and of `p, q, r` (per
    /// second).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<String>, pattern = "^(rad|deg)$")]
    pub angle_unit: Option<AngleUnit>,
    /// `none` (default): `t` is trajectory time; `auto`: find the offset that best
    /// matches the plan.
    #[serde(default)]
    #[schema(value_type = Option<String>, pattern = "^(none|auto)$")]
    pub align: Option<Align>,
}

/// A Crazyflie SD-card log as the firmware's micro SD card deck writes it: the header
/// byte 0xBC, version 1 or 2, the event types and their variables, the events, a CRC-32.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct SdCardLog(pub Vec<u8>);

/// Query of `POST /v1/recordings` (a CSV body or an SD-card log names its plan here; a
/// JSON body may too).
#[derive(Clone, Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RecordingQuery {
    /// A stored plan the vehicle flew.
    pub plan_id: Option<String>,
    /// A stored flight whose plan the vehicle flew.
    pub flight_id: Option<String>,
    /// `none` (default) or `auto`.
    #[param(pattern = "^(none|auto)$")]
    pub align: Option<String>,
    /// Which column holds each quantity: a JSON object (`{"x":"px","y":"py"}`) or
    /// pairs `x:px,y:py`.
    pub map: Option<String>,
    /// `rad` or `deg`: the unit of angles and body rates (default `rad`; `deg` for an
    /// SD-card log, as the firmware logs them).
    #[param(pattern = "^(rad|deg)$")]
    pub angle_unit: Option<String>,
    /// An SD-card log only: the event type whose samples are read (`fixedFrequency`, or
    /// an event trigger's name). By default the one with the most samples among those
    /// that log a position.
    pub event: Option<String>,
    /// `true`: read the log against its own setpoints and fly its twin (see
    /// `RecordingDocument.reference_from_log`).
    pub reference_from_log: Option<bool>,
    /// The API token, for clients that cannot send an Authorization header.
    pub token: Option<String>,
}

/// The answer: the stored flight, and the time offset applied.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct RecordedFlight {
    /// The flight, `completed`, source `recorded`; its report's outcome is the one a
    /// simulated flight of that path would have had.
    #[serde(flatten)]
    pub flight: FlightResource,
    /// The offset subtracted from the log's time to get trajectory time (s).
    pub align_offset_s: f64,
    /// With `reference_from_log`: the twin flight submitted (queued), and where to
    /// compare it with the recording once it has flown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub twin: Option<TwinLinks>,
}

/// A twin flight of a recording, and its comparison.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct TwinLinks {
    /// The twin's flight id.
    pub flight_id: String,
    /// `GET` this for the twin against the recording (`/v1/flights/{recording}/compare?with={twin}`).
    pub compare: String,
}

impl TwinLinks {
    fn new(recording: &str, twin: &str) -> Self {
        TwinLinks {
            flight_id: twin.to_string(),
            compare: format!("/v1/flights/{recording}/compare?with={twin}"),
        }
    }
}

/// A recording's problems are rules across its values: 422 naming the column.
fn invalid(e: RecordingError) -> ApiError {
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        "invalid_combination",
        e.message,
    )
    .field(e.field)
}

fn plan_of(
    plan_id: Option<String>,
    flight_id: Option<String>,
    flight: Option<FlightDocument>,
    from_log: bool,
) -> ApiResult<RecordedPlan> {
    if from_log {
        let named = if plan_id.is_some() {
            Some("plan_id")
        } else if flight_id.is_some() {
            Some("flight_id")
        } else {
            None
        };
        if let Some(field) = named {
            return Err(ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "invalid_combination",
                "reference_from_log reads the log against its own setpoints: give no plan",
            )
            .field(field));
        }
        return Ok(RecordedPlan::OwnSetpoints(flight.map(Box::new)));
    }
    match (plan_id, flight_id, flight) {
        (Some(p), None, None) => Ok(RecordedPlan::Plan(p)),
        (None, Some(f), None) => Ok(RecordedPlan::Flight(f)),
        (None, None, Some(d)) => Ok(RecordedPlan::Document(Box::new(d))),
        (None, None, None) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_combination",
            "name the plan the vehicle flew: plan_id, flight_id or flight",
        )
        .field("plan_id")),
        _ => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_combination",
            "give one of plan_id, flight_id or flight",
        )
        .field("plan_id")),
    }
}

/// Import a recorded flight (a CSV with a header row, JSON columns, or a Crazyflie
/// SD-card log) against the plan the vehicle flew. The answer is a flight like any other,
/// of source `recorded`: its report has the simulated flights' metrics and its telemetry
/// is served and replayed by the same routes. A CSV that `GET
/// /v1/flights/{id}/telemetry?format=csv` produced is accepted as it is; an SD-card log
/// is read through a default map of the firmware's variables (`stateEstimate.x` and so
/// on), which `map` overrides quantity by quantity.
#[utoipa::path(
    post,
    path = "/v1/recordings",
    tag = "flights",
    params(RecordingQuery),
    request_body(
        description = "A CSV log (text/csv, a header row naming the columns), a RecordingDocument (application/json), or a Crazyflie SD-card log as its micro SD card deck writes it (application/octet-stream)",
        content(
            (RecordingDocument = "application/json"),
            (String = "text/csv"),
            (SdCardLog = "application/octet-stream"),
        )
    ),
    responses(
        (status = 201, description = "The recorded flight", body = RecordedFlight,
            headers(("Location" = String, description = "URL of the flight"))),
        (status = 400, description = "Malformed JSON or query", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Neither JSON, CSV nor an SD-card log", body = ErrorBody),
        (status = 422, description = "A bad recording, naming the column and row (an SD-card log's structure: the byte, `bytes[1234]`), or an unknown plan", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn create_recording(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<RecordingQuery>,
    headers: HeaderMap,
    req: axum::extract::Request,
) -> ApiResult<impl IntoResponse> {
    // a log of 10 minutes at 1 kHz is tens of megabytes: recordings have their own limit
    let body: Bytes = axum::body::to_bytes(req.into_body(), MAX_RECORDING_BYTES)
        .await
        .map_err(|_| {
            ApiError::new(
                StatusCode::PAYLOAD_TOO_LARGE,
                "payload_too_large",
                format!("a recording may be at most {MAX_RECORDING_BYTES} bytes"),
            )
        })?;
    let (ct, mime) = super::extract::content_type(&headers);
    let align = match q.align.as_deref() {
        None | Some("none") => None,
        Some("auto") => Some(Align::Auto),
        Some(other) => {
            return Err(ApiError::bad_request(
                "invalid_parameter",
                format!("align must be none or auto, got {other:?}"),
            )
            .field("align"));
        }
    };
    let angle_unit = match q.angle_unit.as_deref() {
        None => None,
        Some("rad") => Some(AngleUnit::Rad),
        Some("deg") => Some(AngleUnit::Deg),
        Some(other) => {
            return Err(ApiError::bad_request(
                "invalid_parameter",
                format!("angle_unit must be rad or deg, got {other:?}"),
            )
            .field("angle_unit"));
        }
    };
    let query_map = q
        .map
        .as_deref()
        .map(ColumnMap::parse)
        .transpose()
        .map_err(invalid)?;
    let usd = mime == "application/octet-stream";
    let from_log = q.reference_from_log.unwrap_or(false);
    let mut twin_requested = from_log;
    let mut twin_base: Option<FlightDocument> = None;
    if q.event.is_some() && !usd {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_combination",
            "event names an event type of an SD-card log (application/octet-stream)",
        )
        .field("event"));
    }
    let (plan, columns, layout, opts, align) = if usd {
        let read = read_usd(
            &body,
            &UsdOptions {
                event: q.event,
                map: query_map,
                angles: angle_unit,
            },
        )
        .map_err(invalid)?;
        drop(body);
        (
            plan_of(q.plan_id, q.flight_id, None, from_log)?,
            read.columns,
            Layout::Usd,
            read.opts,
            align.unwrap_or_default(),
        )
    } else if mime == "text/csv" {
        let text = std::str::from_utf8(&body)
            .map_err(|_| ApiError::bad_request("unreadable_body", "the CSV is not UTF-8 text"))?;
        let map = query_map.unwrap_or_default();
        let columns = parse_csv(text, &map).map_err(invalid)?;
        let opts = ReadOptions {
            map,
            angles: angle_unit.unwrap_or_default(),
        };
        (
            plan_of(q.plan_id, q.flight_id, None, from_log)?,
            columns,
            Layout::Csv,
            opts,
            align.unwrap_or_default(),
        )
    } else if mime == "application/json" || mime.ends_with("+json") {
        let doc: RecordingDocument = parse_json(&body)?;
        drop(body);
        let from_log = from_log || doc.reference_from_log.unwrap_or(false);
        twin_base = doc.flight.clone().filter(|_| from_log);
        let plan = plan_of(
            doc.plan_id.or(q.plan_id),
            doc.flight_id.or(q.flight_id),
            doc.flight,
            from_log,
        )?;
        twin_requested = from_log;
        let map = match (query_map, doc.map) {
            (Some(_), Some(_)) => {
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "invalid_combination",
                    "give the column map once: in the body's map or in ?map=",
                )
                .field("map"));
            }
            (Some(m), None) => m,
            (None, Some(m)) => ColumnMap::new(m).map_err(invalid)?,
            (None, None) => ColumnMap::default(),
        };
        let opts = ReadOptions {
            map,
            angles: angle_unit.or(doc.angle_unit).unwrap_or_default(),
        };
        (
            plan,
            doc.columns,
            Layout::Json,
            opts,
            align.or(doc.align).unwrap_or_default(),
        )
    } else {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!(
                "expected Content-Type: text/csv, application/json or \
                 application/octet-stream, got {ct:?}"
            ),
        )
        .field("Content-Type"));
    };
    if twin_requested && align == Align::Auto {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_combination",
            "reference_from_log counts the log's time from its first setpoint: no alignment",
        )
        .field("align"));
    }
    let imported = state
        .service
        .import_recording(plan, columns, layout, opts, align)
        .await?;
    let twin = if twin_requested {
        let with = twin_base.unwrap_or_default();
        let submitted = state
            .service
            .simulate_recording(&imported.record.id, &with)
            .await?;
        Some(TwinLinks::new(&imported.record.id, &submitted.record.id))
    } else {
        None
    };
    let mut out = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/flights/{}", imported.record.id)) {
        out.insert(header::LOCATION, v);
    }
    Ok((
        StatusCode::CREATED,
        out,
        axum::Json(RecordedFlight {
            flight: FlightResource::from_record(
                &imported.record,
                super::resources::RequestDocument::Included,
            ),
            align_offset_s: imported.offset_s,
            twin,
        }),
    ))
}

/// Fly the twin of a recording read against its own setpoints (`reference_from_log`):
/// the log's setpoints from the log's first state, with the body's vehicle, controller
/// and sim over the stored ones (the log's initial state and floor stay unless the body
/// gives them). The twin is a simulated flight like any other (named `twin of {id}`,
/// tagged `twin`); the answer says where to compare it with the recording.
#[utoipa::path(
    post,
    path = "/v1/recordings/{id}/simulate",
    tag = "flights",
    params(("id" = String, Path, description = "The recording (a flight of source `recorded`)")),
    request_body(content = FlightDocument, description = "The twin's vehicle, controller and sim (optional each), name and tags", content_type = "application/json"),
    responses(
        (status = 202, description = "The twin, queued", body = SimulatedTwin,
            headers(("Location" = String, description = "URL of the twin flight"))),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 404, description = "No such flight", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Not a recording of its own setpoints (invalid_combination naming `id`), or a bad field", body = ErrorBody),
        (status = 503, description = "Queue full or store unavailable", body = ErrorBody),
    )
)]
pub async fn simulate_recording(
    State(state): State<AppState>,
    axum::extract::Path(id): axum::extract::Path<String>,
    super::extract::ApiJsonTree(body): super::extract::ApiJsonTree,
) -> ApiResult<impl IntoResponse> {
    let with = crate::flight::flight_document_from_value(body)?;
    let submitted = state.service.simulate_recording(&id, &with).await?;
    let rec = submitted.record;
    let mut out = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/flights/{}", rec.id)) {
        out.insert(header::LOCATION, v);
    }
    let links = TwinLinks::new(&id, &rec.id);
    Ok((
        StatusCode::ACCEPTED,
        out,
        axum::Json(SimulatedTwin {
            flight: FlightResource::from_record(&rec, super::resources::RequestDocument::Included),
            compare: links.compare,
        }),
    ))
}

/// The answer of `POST /v1/recordings/{id}/simulate`.
#[derive(Clone, Debug, Serialize, Deserialize, ToSchema)]
pub struct SimulatedTwin {
    /// The twin flight, queued.
    #[serde(flatten)]
    pub flight: FlightResource,
    /// `GET` this for the twin against the recording once it has flown.
    pub compare: String,
}
