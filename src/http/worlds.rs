//! `/v1/worlds`: store an obstacle map, list them, read one, delete one.

use super::AppState;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{ApiJson, ApiQuery};
use super::resources::rfc3339;
use crate::flight::WorldDocument;
use crate::store::{WorldHeader, WorldRecord};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::IntoResponse;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// What a listing shows of a world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WorldSummary {
    /// `[xmin, xmax, ymin, ymax, zmin, zmax]` of its bounds (m).
    #[schema(min_items = 6, max_items = 6)]
    pub bounds: [f64; 6],
    /// How many blocks it has.
    pub blocks: usize,
    /// Its own start, if it gives one.
    #[schema(min_items = 3, max_items = 3)]
    pub start: Option<[f64; 3]>,
    /// Its own goal, if it gives one.
    #[schema(min_items = 3, max_items = 3)]
    pub goal: Option<[f64; 3]>,
}

/// A stored world without its document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WorldListItem {
    /// The world's id; plan and flight documents refer to it as `world_id`.
    pub id: String,
    /// When it was stored (RFC 3339).
    pub created_at: String,
    /// Its name, if it was given one.
    pub name: Option<String>,
    /// Bounds, block count, start and goal.
    pub summary: WorldSummary,
}

/// A stored world with its document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WorldResource {
    /// The world's id.
    pub id: String,
    /// When it was stored (RFC 3339).
    pub created_at: String,
    /// Its name, if it was given one.
    pub name: Option<String>,
    /// Bounds, block count, start and goal.
    pub summary: WorldSummary,
    /// The world document as stored (keys quadflight ignores are left out).
    pub world: WorldDocument,
}

/// One page of worlds, newest first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WorldPageResource {
    /// The worlds.
    pub items: Vec<WorldListItem>,
    /// Pass as `cursor` for the next page; absent on the last page.
    pub next_cursor: Option<String>,
}

/// Query of `POST /v1/worlds`.
#[derive(Clone, Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CreateWorldQuery {
    /// A name for the world, 1–100 characters, no control characters.
    #[param(
        min_length = 1,
        max_length = 100,
        pattern = r"^[^\u0000-\u001F\u007F-\u009F]+$"
    )]
    pub name: Option<String>,
    /// The API token, for clients that cannot send an Authorization header.
    pub token: Option<String>,
}

/// Query of `GET /v1/worlds`.
#[derive(Clone, Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct WorldListQuery {
    /// Page size, 1–500, default 20.
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page (opaque).
    #[param(pattern = r"^c1\.([1-9a-f][0-9a-f]{0,14}|[1-7][0-9a-f]{15})$")]
    pub cursor: Option<String>,
    /// The API token, for clients that cannot send an Authorization header.
    pub token: Option<String>,
}

fn summary_of(text: &str) -> ApiResult<WorldSummary> {
    serde_json::from_str(text)
        .map_err(|e| ApiError::internal("stored world summary unreadable", e.to_string()))
}

fn item(h: &WorldHeader) -> ApiResult<WorldListItem> {
    Ok(WorldListItem {
        id: h.id.clone(),
        created_at: rfc3339(h.created_at),
        name: h.name.clone(),
        summary: summary_of(&h.summary)?,
    })
}

fn resource(rec: &WorldRecord, world: WorldDocument) -> ApiResult<WorldResource> {
    Ok(WorldResource {
        id: rec.id.clone(),
        created_at: rfc3339(rec.created_at),
        name: rec.name.clone(),
        summary: summary_of(&rec.summary)?,
        world,
    })
}

/// Store a world: a map in the MEAM 620 / RotorPy format (`bounds`, `blocks`, and
/// optionally `start`, `goal`, `resolution`, `margin`; other keys are ignored), as a
/// course's map file is.
#[utoipa::path(
    post,
    path = "/v1/worlds",
    tag = "worlds",
    params(CreateWorldQuery),
    request_body = WorldDocument,
    responses(
        (status = 201, description = "The stored world", body = WorldResource,
            headers(("Location" = String, description = "URL of the stored world"))),
        (status = 400, description = "Malformed JSON or query", body = ErrorBody),
        (status = 413, description = "Body too large", body = ErrorBody),
        (status = 415, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Invalid field", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn create_world(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<CreateWorldQuery>,
    ApiJson(doc): ApiJson<WorldDocument>,
) -> ApiResult<impl IntoResponse> {
    let (rec, doc) = state.service.create_world(doc, q.name).await?;
    let mut headers = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/worlds/{}", rec.id)) {
        headers.insert(header::LOCATION, v);
    }
    Ok((
        StatusCode::CREATED,
        headers,
        axum::Json(resource(&rec, doc)?),
    ))
}

/// List stored worlds, newest first, without their documents.
#[utoipa::path(
    get,
    path = "/v1/worlds",
    tag = "worlds",
    params(WorldListQuery),
    responses(
        (status = 200, description = "A page of worlds", body = WorldPageResource),
        (status = 400, description = "Bad query", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn list_worlds(
    State(state): State<AppState>,
    ApiQuery(q): ApiQuery<WorldListQuery>,
) -> ApiResult<axum::Json<WorldPageResource>> {
    let limit = super::resources::page_limit(q.limit)?;
    let page = state
        .service
        .list_worlds(limit, q.cursor.as_deref())
        .await?;
    Ok(axum::Json(WorldPageResource {
        items: page.items.iter().map(item).collect::<ApiResult<_>>()?,
        next_cursor: page.next_cursor,
    }))
}

/// Read a stored world with its document.
#[utoipa::path(
    get,
    path = "/v1/worlds/{id}",
    tag = "worlds",
    params(("id" = String, Path, description = "World id")),
    responses(
        (status = 200, description = "The world", body = WorldResource),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn get_world(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<axum::Json<WorldResource>> {
    let (rec, doc) = state.service.world(&id).await?;
    Ok(axum::Json(resource(&rec, doc)?))
}

/// Delete a stored world. Finished flights keep its id; a queued or running flight
/// that uses it keeps it from being deleted.
#[utoipa::path(
    delete,
    path = "/v1/worlds/{id}",
    tag = "worlds",
    params(("id" = String, Path, description = "World id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 409, description = "A queued or running flight uses it", body = ErrorBody),
        (status = 503, description = "Store unavailable", body = ErrorBody),
    )
)]
pub async fn delete_world(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    state.service.delete_world(&id).await?;
    Ok(StatusCode::NO_CONTENT)
}
