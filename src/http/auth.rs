//! The optional API token. When set, every `/v1` route and `/foxglove` (the WebSockets
//! included) need it,
//! as `Authorization: Bearer TOKEN` or, for browsers' WebSockets, a `token` query
//! parameter. Health endpoints, the dashboard's files and the spec stay open; `/metrics`
//! follows a flag. The comparison takes the same time wherever the tokens differ.

use super::error::ApiError;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// Token settings.
#[derive(Clone, Debug, Default)]
pub struct TokenAuth {
    /// The token; `None` turns the check off.
    pub token: Option<Arc<str>>,
    /// Whether `/metrics` needs the token too.
    pub protect_metrics: bool,
}

/// Compare two byte strings in time that depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut diff = 0u8;
    for (x, y) in a.iter().zip(b) {
        diff |= x ^ y;
    }
    std::hint::black_box(diff) == 0
}

fn presented(req: &Request) -> Option<String> {
    if let Some(v) = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        && let Some(t) = v.strip_prefix("Bearer ")
    {
        return Some(t.trim().to_string());
    }
    let q = req.uri().query()?;
    form_urlencoded::parse(q.as_bytes())
        .find(|(k, _)| k == "token")
        .map(|(_, v)| v.into_owned())
}

fn guarded(path: &str, auth: &TokenAuth) -> bool {
    path == "/v1"
        || path.starts_with("/v1/")
        || path == "/foxglove"
        || (auth.protect_metrics && path == "/metrics")
}

/// Middleware enforcing the token on the guarded routes.
pub async fn require_token(State(auth): State<TokenAuth>, req: Request, next: Next) -> Response {
    let Some(token) = auth.token.as_deref() else {
        return next.run(req).await;
    };
    if !guarded(req.uri().path(), &auth) {
        return next.run(req).await;
    }
    match presented(&req) {
        Some(t) if constant_time_eq(t.as_bytes(), token.as_bytes()) => next.run(req).await,
        found => {
            let message = if found.is_some() {
                "the API token is not valid"
            } else {
                "this service needs an API token: send Authorization: Bearer TOKEN (or ?token= on WebSockets)"
            };
            let mut resp = ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", message)
                .field("Authorization")
                .into_response();
            resp.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            resp
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_time_comparison_is_equality() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secret2"));
        assert!(constant_time_eq(b"", b""));
    }

    #[test]
    fn only_v1_and_optionally_metrics_are_guarded() {
        let mut a = TokenAuth {
            token: Some(Arc::from("t")),
            protect_metrics: false,
        };
        assert!(guarded("/v1/flights", &a));
        assert!(!guarded("/healthz", &a));
        assert!(!guarded("/metrics", &a));
        assert!(!guarded("/v10", &a));
        assert!(guarded("/foxglove", &a));
        a.protect_metrics = true;
        assert!(guarded("/metrics", &a));
    }
}
