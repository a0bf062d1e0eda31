//! The HTTP/WebSocket API: routes, extractors, the JSON error type, live streaming and
//! the OpenAPI document generated from the handlers' types.
//!
//! Named `http` so it is not confused with the top-level `api/` folder, which holds the
//! committed copy of the generated spec.

pub mod assets;
pub mod auth;
pub mod compare;
pub mod error;
pub mod extract;
pub mod flights;
pub mod foxglove;
pub mod guard;
pub mod live;
pub mod metrics;
pub mod ops;
pub mod plans;
pub mod recordings;
pub mod resources;
pub mod studies;
pub mod worlds;

use crate::service::Service;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::{HeaderValue, Method, StatusCode};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Semaphore;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct AppState {
    /// The application logic, with the store, the worker pool and the limits.
    pub service: Service,
    /// HTTP latency metrics.
    pub http_metrics: Arc<metrics::HttpMetrics>,
    /// Places for WebSocket connections.
    pub ws_limit: Arc<Semaphore>,
    /// Total WebSocket places.
    pub max_ws: usize,
    /// Identifies this process to Foxglove clients (its `serverInfo.sessionId`).
    pub session_id: Arc<str>,
    /// Telemetry shared by the live streams replaying the same finished flight.
    pub replays: Arc<live::ReplayCache>,
}

/// HTTP-layer settings.
#[derive(Clone, Debug)]
pub struct HttpConfig {
    /// Largest request body (bytes).
    pub body_limit: usize,
    /// Time to produce a response (WebSocket streams are not limited by it).
    pub request_timeout: Duration,
    /// Origins allowed by CORS; empty turns CORS off.
    pub cors_origins: Vec<String>,
    /// Origins, besides the served host's own, whose pages may open a WebSocket (`*`:
    /// any); the CORS origins may too.
    pub allowed_origins: Vec<String>,
    /// Most concurrent WebSocket connections.
    pub max_ws_connections: usize,
    /// The optional API token.
    pub auth: auth::TokenAuth,
    /// Most requests being answered at once; beyond it the service answers 503 at once
    /// rather than queueing without bound.
    pub max_concurrent_requests: usize,
}

/// The defaults of [`HttpConfig`], which the `serve` flags refer to.
pub mod defaults {
    use std::time::Duration;
    /// Largest request body (bytes).
    pub const BODY_LIMIT: usize = 2 * 1024 * 1024;
    /// Time to produce a response.
    pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);
    /// Most concurrent WebSocket connections.
    pub const MAX_WS_CONNECTIONS: usize = 10_000;
    /// Most requests being answered at once.
    pub const MAX_CONCURRENT_REQUESTS: usize = 1024;
}

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            body_limit: defaults::BODY_LIMIT,
            request_timeout: defaults::REQUEST_TIMEOUT,
            cors_origins: Vec::new(),
            allowed_origins: Vec::new(),
            max_ws_connections: defaults::MAX_WS_CONNECTIONS,
            auth: auth::TokenAuth::default(),
            max_concurrent_requests: defaults::MAX_CONCURRENT_REQUESTS,
        }
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "quadflight",
        description = "Plans quadrotor trajectories through waypoints (minimum-jerk and other odd-degree \
piecewise polynomials), flies them on a simulated Crazyflie 2.0 under a geometric controller, streams live \
state over WebSocket and keeps every run.\n\nUnits are SI throughout: metres, seconds, radians, newtons; \
positions and velocities are in the world frame with z up, angular velocity in the body frame, quaternions \
[x, y, z, w] body to world. Every error has the body {\"error\": {\"code\", \"message\", \"field\"}}.",
        license(name = "MIT"),
    ),
    tags(
        (name = "plans", description = "Trajectory planning"),
        (name = "flights", description = "Simulated flights, their telemetry and live stream"),
        (name = "worlds", description = "Obstacle maps that plans and flights are made in"),
        (name = "studies", description = "Campaigns of flights: parameter sweeps, Monte Carlo, the trade-off front"),
        (name = "operations", description = "Health, readiness, metrics and this document"),
        (name = "dashboard", description = "The browser dashboard, embedded in the binary"),
    ),
    components(schemas(
        error::ErrorBody,
        error::ErrorDetail,
        crate::flight::Frame,
        resources::TelemetryFormat,
        resources::ListFormat,
        resources::ExportFormatParam,
        crate::export::crazyflie::ExportSummary,
        resources::Status,
        studies::RunsFormat
    ))
)]
struct ApiDoc;

/// The documented routes.
pub fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(plans::create_plan))
        .routes(routes!(plans::export_plan))
        .routes(routes!(plans::get_plan))
        .routes(routes!(plans::plan_samples))
        .routes(routes!(worlds::create_world, worlds::list_worlds))
        .routes(routes!(worlds::get_world, worlds::delete_world))
        .routes(routes!(recordings::create_recording))
        .routes(routes!(recordings::simulate_recording))
        .routes(routes!(studies::create_study, studies::list_studies))
        .routes(routes!(studies::get_study, studies::delete_study))
        .routes(routes!(studies::cancel_study))
        .routes(routes!(studies::study_runs))
        .routes(routes!(studies::study_front))
        .routes(routes!(studies::fly_study_run))
        .routes(routes!(studies::study_points))
        .routes(routes!(studies::study_live))
        .routes(routes!(flights::create_flight, flights::list_flights))
        .routes(routes!(flights::get_flight, flights::delete_flight))
        .routes(routes!(flights::cancel_flight))
        .routes(routes!(flights::telemetry))
        .routes(routes!(compare::compare_flights))
        .routes(routes!(live::live))
        .routes(routes!(foxglove::foxglove))
        .routes(routes!(ops::healthz))
        .routes(routes!(ops::readyz))
        .routes(routes!(ops::metrics))
        .routes(routes!(ops::openapi_doc))
        .routes(routes!(assets::index))
        .routes(routes!(assets::asset))
}

/// The OpenAPI document generated from the handlers, plus the Swagger UI page (served by
/// utoipa-swagger-ui rather than a handler of ours).
pub fn openapi() -> utoipa::openapi::OpenApi {
    use utoipa::openapi::path::{HttpMethod, OperationBuilder};
    use utoipa::openapi::{ContentBuilder, ResponseBuilder};
    let (_, mut api) = api_router().split_for_parts();
    api.info.version = env!("CARGO_PKG_VERSION").to_string();
    let op = OperationBuilder::new()
        .tag("operations")
        .summary(Some("Swagger UI"))
        .description(Some(
            "Interactive documentation of this API (HTML); it reads /openapi.json and its assets live under /docs/.",
        ))
        .response(
            "200",
            ResponseBuilder::new()
                .description("The Swagger UI page")
                .content("text/html", ContentBuilder::new().build())
                .build(),
        )
        .build();
    api.paths
        .add_path_operation("/docs", vec![HttpMethod::Get], op);
    document_token(&mut api);
    document_origin_check(&mut api);
    api
}

/// The 403 a WebSocket route answers a page of another origin, on every route that
/// upgrades (those documenting a 101).
fn document_origin_check(api: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::{RefOr, ResponseBuilder};
    let forbidden = ResponseBuilder::new()
        .description(
            "A browser page of another origin (forbidden_origin): only the served host's \
             own pages and the origins of QUADFLIGHT_ALLOWED_ORIGINS and \
             QUADFLIGHT_CORS_ORIGINS may open a WebSocket; a client that sends no Origin \
             is not a browser and is let through",
        )
        .content(
            "application/json",
            utoipa::openapi::ContentBuilder::new()
                .schema(Some(RefOr::Ref(utoipa::openapi::Ref::from_schema_name(
                    "ErrorBody",
                ))))
                .build(),
        )
        .build();
    for item in api.paths.paths.values_mut() {
        if let Some(op) = item.get.as_mut()
            && op.responses.responses.contains_key("101")
        {
            op.responses
                .responses
                .insert("403".to_string(), RefOr::T(forbidden.clone()));
        }
    }
}

/// The optional API token in the document: a bearer scheme, and on every `/v1` route a
/// requirement that is met either by nothing (no token configured, the default) or by the
/// token, with the 401 that a missing or wrong token gets.
fn document_token(api: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::security::{HttpAuthScheme, SecurityRequirement, SecurityScheme};
    use utoipa::openapi::{RefOr, ResponseBuilder};
    let components = api.components.get_or_insert_with(Default::default);
    components.add_security_scheme(
        "bearerAuth",
        SecurityScheme::Http(
            utoipa::openapi::security::HttpBuilder::new()
                .scheme(HttpAuthScheme::Bearer)
                .description(Some(
                    "The API token, when the service runs with QUADFLIGHT_API_TOKEN set: then \
                     every /v1 route and /foxglove need `Authorization: Bearer TOKEN` (the \
                     scheme in any case; a WebSocket route, and only a WebSocket route, may \
                     take `?token=TOKEN` instead). Without it (the default) no \
                     token is needed and the default address is loopback only.",
                ))
                .build(),
        ),
    );
    let unauthorized = ResponseBuilder::new()
        .description(
            "API token required and missing or not valid (only when QUADFLIGHT_API_TOKEN is set)",
        )
        .content(
            "application/json",
            utoipa::openapi::ContentBuilder::new()
                .schema(Some(RefOr::Ref(utoipa::openapi::Ref::from_schema_name(
                    "ErrorBody",
                ))))
                .build(),
        )
        .build();
    for (path, item) in api.paths.paths.iter_mut() {
        if !(path == "/v1" || path.starts_with("/v1/")) {
            continue;
        }
        for op in [
            &mut item.get,
            &mut item.post,
            &mut item.put,
            &mut item.delete,
            &mut item.patch,
        ]
        .into_iter()
        .flatten()
        {
            op.security = Some(vec![
                SecurityRequirement::default(),
                SecurityRequirement::new("bearerAuth", Vec::<String>::new()),
            ]);
            op.responses
                .responses
                .insert("401".to_string(), RefOr::T(unauthorized.clone()));
        }
    }
}

/// Log the cause of every internal error (the one place errors are logged), and turn
/// any error response that is not already JSON (a timeout's empty 408, a framework
/// rejection) into the API's JSON error shape.
async fn json_errors(
    axum::extract::State(limit): axum::extract::State<extract::BodyLimit>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let resp = next.run(req).await;
    if let Some(e) = resp.extensions().get::<error::InternalDetail>() {
        tracing::error!(error = %e.detail, "{}", e.context);
    }
    let status = resp.status();
    let is_json = resp
        .headers()
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.contains("json"));
    if (status.is_client_error() || status.is_server_error()) && !is_json {
        let code = match status {
            StatusCode::REQUEST_TIMEOUT => "timeout",
            StatusCode::PAYLOAD_TOO_LARGE => "payload_too_large",
            StatusCode::NOT_FOUND => "not_found",
            StatusCode::METHOD_NOT_ALLOWED => "method_not_allowed",
            s if s.is_server_error() => "internal",
            _ => "bad_request",
        };
        let reason = match status {
            StatusCode::PAYLOAD_TOO_LARGE => format!(
                "the request body is larger than the {} bytes the service accepts",
                limit.0
            ),
            _ => status.canonical_reason().unwrap_or("error").to_lowercase(),
        };
        let mut out = error::ApiError::new(status, code, reason).into_response();
        if let Some(ra) = resp.headers().get(axum::http::header::RETRY_AFTER) {
            out.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, ra.clone());
        }
        return out;
    }
    resp
}

/// The OpenAPI document as pretty JSON (what `api/openapi.json` holds).
pub fn openapi_json() -> String {
    openapi()
        .to_pretty_json()
        .unwrap_or_else(|_| "{}".to_string())
}

async fn overloaded(_: tower::BoxError) -> error::ApiError {
    error::ApiError::unavailable(
        "overloaded",
        "the service is answering as many requests as it takes at once; try again shortly",
        1,
    )
}

async fn not_found() -> error::ApiError {
    error::ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route")
}

async fn method_not_allowed() -> error::ApiError {
    error::ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "this route does not take that method",
    )
}

/// What [`guard`] sends a request whose line was too long to: 414 in the API's error
/// shape, and the connection closed (the rest of the line was dropped unread).
async fn request_line_too_long() -> axum::response::Response {
    use axum::response::IntoResponse;
    let e = error::ApiError::new(
        StatusCode::URI_TOO_LONG,
        "uri_too_long",
        format!(
            "the request line (method, path and query) is longer than {} bytes",
            guard::REQUEST_LINE_LIMIT
        ),
    );
    (
        [(
            axum::http::header::CONNECTION,
            HeaderValue::from_static("close"),
        )],
        e,
    )
        .into_response()
}

/// The whole service: documented routes, Swagger UI at `/docs`, layers, JSON fallbacks.
pub fn router(state: AppState, cfg: &HttpConfig) -> Router {
    let (api_routes, api) = api_router().split_for_parts();
    let mut api = api;
    api.info.version = env!("CARGO_PKG_VERSION").to_string();
    let docs: Router<AppState> = utoipa_swagger_ui::SwaggerUi::new("/docs")
        .url("/docs/openapi.json", api)
        .into();
    let metrics = state.http_metrics.clone();
    let routes = api_routes
        .merge(docs)
        .route(
            guard::TOO_LONG_PATH,
            axum::routing::any(request_line_too_long),
        )
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed);
    edge(routes, cfg, metrics).with_state(state)
}

/// The layers every route is served through, innermost first: the token, the origin of
/// a WebSocket, the body limit, metrics, compression, the request timeout (which drops
/// the handler's future, see [`extract::CancelOnDrop`]), the JSON error shape, the
/// concurrency limit, tracing, and CORS when configured.
fn edge<S: Clone + Send + Sync + 'static>(
    routes: Router<S>,
    cfg: &HttpConfig,
    metrics: Arc<metrics::HttpMetrics>,
) -> Router<S> {
    let origins = Arc::new(auth::OriginPolicy::new(
        cfg.allowed_origins
            .iter()
            .chain(&cfg.cors_origins)
            .map(String::as_str),
    ));
    let mut app = routes
        .layer(axum::middleware::from_fn_with_state(
            cfg.auth.clone(),
            auth::require_token,
        ))
        .layer(axum::middleware::from_fn_with_state(
            origins,
            auth::check_origin,
        ))
        .layer(axum::middleware::from_fn_with_state(
            extract::BodyLimit(cfg.body_limit),
            extract::limit_body,
        ))
        .layer(axum::middleware::from_fn_with_state(
            metrics,
            metrics::track,
        ))
        .layer(DefaultBodyLimit::max(cfg.body_limit))
        .layer(axum::Extension(extract::BodyLimit(cfg.body_limit)))
        .layer(CompressionLayer::new())
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            cfg.request_timeout,
        ))
        .layer(axum::middleware::from_fn_with_state(
            extract::BodyLimit(cfg.body_limit),
            json_errors,
        ))
        .layer(
            tower::ServiceBuilder::new()
                .layer(axum::error_handling::HandleErrorLayer::new(overloaded))
                .load_shed()
                .concurrency_limit(cfg.max_concurrent_requests.max(1)),
        )
        // a 5xx the service answers on purpose (a full queue, an unavailable store) is a
        // warning; the causes of internal errors are logged at ERROR by `json_errors`
        .layer(
            TraceLayer::new_for_http()
                .on_failure(tower_http::trace::DefaultOnFailure::new().level(tracing::Level::WARN)),
        );
    if !cfg.cors_origins.is_empty() {
        let origins: Vec<HeaderValue> = cfg
            .cors_origins
            .iter()
            .filter_map(|o| HeaderValue::from_str(o).ok())
            .collect();
        app = app.layer(
            CorsLayer::new()
                .allow_origin(AllowOrigin::list(origins))
                .allow_methods([Method::GET, Method::POST, Method::DELETE])
                .allow_headers([
                    axum::http::header::CONTENT_TYPE,
                    axum::http::header::AUTHORIZATION,
                ]),
        );
    }
    app
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    use tokio::io::AsyncWriteExt;
    use tokio::sync::mpsc;

    /// A route whose handler holds a [`extract::CancelOnDrop`], reports its flag and
    /// then works far longer than any test waits, served through the service's own
    /// layers on port 0.
    async fn slow_server(
        timeout: Duration,
    ) -> (std::net::SocketAddr, mpsc::Receiver<Arc<AtomicBool>>) {
        let (tx, rx) = mpsc::channel::<Arc<AtomicBool>>(4);
        let routes = Router::new()
            .route(
                "/v1/slow",
                axum::routing::get(
                    |axum::extract::State(tx): axum::extract::State<
                        mpsc::Sender<Arc<AtomicBool>>,
                    >,
                     cancel: extract::CancelOnDrop| async move {
                        let _ = tx.send(cancel.flag()).await;
                        tokio::time::sleep(Duration::from_secs(600)).await;
                        "done"
                    },
                ),
            )
            .with_state(tx);
        let cfg = HttpConfig {
            request_timeout: timeout,
            ..HttpConfig::default()
        };
        let app: Router = edge(routes, &cfg, Arc::default());
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(async move {
            let _ = axum::serve(listener, app).await;
        });
        (addr, rx)
    }

    async fn set_within(flag: &AtomicBool, limit: Duration) -> bool {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < limit {
            if flag.load(Ordering::Acquire) {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        flag.load(Ordering::Acquire)
    }

    /// The routes the origin check and the query token treat as WebSockets are exactly
    /// those that document an upgrade, and each documents the 403.
    #[test]
    fn websocket_routes_are_the_documented_upgrades() {
        let api = openapi();
        let mut upgrades = 0;
        for (path, item) in &api.paths.paths {
            let concrete = path.replace("{id}", "x1");
            let upgrade = item
                .get
                .as_ref()
                .is_some_and(|op| op.responses.responses.contains_key("101"));
            assert_eq!(auth::is_websocket_route(&concrete), upgrade, "{path}");
            if upgrade {
                upgrades += 1;
                let op = item.get.as_ref().expect("get");
                assert!(op.responses.responses.contains_key("403"), "{path}");
            }
        }
        assert_eq!(upgrades, 3, "/live of flights and studies, /foxglove");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_request_timeout_answers_408_and_drops_the_handler() {
        let (addr, mut started) = slow_server(Duration::from_millis(300)).await;
        let t0 = std::time::Instant::now();
        let r = reqwest::get(format!("http://{addr}/v1/slow"))
            .await
            .expect("request");
        assert_eq!(r.status(), 408);
        assert!(t0.elapsed() < Duration::from_secs(5));
        let body: serde_json::Value = r.json().await.expect("json");
        assert_eq!(body["error"]["code"], "timeout");
        let flag = started.recv().await.expect("the handler ran");
        assert!(
            set_within(&flag, Duration::from_secs(2)).await,
            "the timeout dropped the handler's future, and the guard with it"
        );
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_client_that_goes_away_drops_the_handler() {
        let (addr, mut started) = slow_server(Duration::from_secs(600)).await;
        let mut tcp = tokio::net::TcpStream::connect(addr).await.expect("connect");
        tcp.write_all(format!("GET /v1/slow HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
            .await
            .expect("request");
        let flag = started.recv().await.expect("the handler ran");
        assert!(
            !flag.load(Ordering::Acquire),
            "working while the client waits"
        );
        drop(tcp);
        assert!(
            set_within(&flag, Duration::from_secs(5)).await,
            "the client's leaving dropped the handler's future"
        );
        // and the guard alone: set when dropped, not before
        let guard = extract::CancelOnDrop::new();
        let f = guard.flag();
        assert!(!f.load(Ordering::Acquire));
        drop(guard);
        assert!(f.load(Ordering::Acquire));
    }
}
