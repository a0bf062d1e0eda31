//! Shared helpers of the integration tests: a real server on port 0 with a temporary
//! database, and small HTTP helpers.

#![allow(dead_code)]

use quadflight::app::{Extras, ServeArgs, Server, start};
use serde_json::Value;
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};

pub struct TestServer {
    pub server: Server,
    pub base: String,
    pub client: reqwest::Client,
}

pub fn args(db: &Path) -> ServeArgs {
    ServeArgs {
        addr: SocketAddr::from(([127, 0, 0, 1], 0)),
        database_url: format!("sqlite://{}", db.display()),
        workers: Some(2),
        shutdown_grace_s: 5,
        ..ServeArgs::default()
    }
}

pub async fn serve(args: ServeArgs) -> TestServer {
    serve_with(args, Extras::default()).await
}

pub async fn serve_with(args: ServeArgs, extras: Extras) -> TestServer {
    let server = start(&args, extras).await.expect("server starts");
    let base = format!("http://{}", server.addr);
    TestServer {
        server,
        base,
        client: reqwest::Client::new(),
    }
}

impl TestServer {
    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    pub fn ws_url(&self, path: &str) -> String {
        format!("ws://{}{}", self.server.addr, path)
    }

    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self
            .client
            .get(self.url(path))
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// GET a text body (e.g. `/metrics`).
    pub async fn get_text(&self, path: &str) -> String {
        self.client
            .get(self.url(path))
            .send()
            .await
            .expect("request")
            .text()
            .await
            .expect("text")
    }

    /// Submit a flight and return its id.
    pub async fn submit(&self, doc: &Value) -> String {
        let (status, body) = self.post("/v1/flights", doc).await;
        assert_eq!(status, 202, "{body}");
        body["id"].as_str().expect("id").to_string()
    }

    /// Poll until the flight's status is one of `want`; bounded by `limit`.
    pub async fn wait_status(&self, id: &str, want: &[&str], limit: Duration) -> Value {
        let t0 = Instant::now();
        loop {
            let (code, body) = self.get(&format!("/v1/flights/{id}")).await;
            assert_eq!(code, 200, "{body}");
            if want.contains(&body["status"].as_str().unwrap_or("")) {
                return body;
            }
            assert!(
                t0.elapsed() < limit,
                "flight {id} still {} after {limit:?}",
                body["status"]
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }
}

/// The report's Table I metrics (and the rest the issue names), all numbers.
pub const TABLE_I_METRICS: [&str; 10] = [
    "distance_flown_m",
    "planned_distance_m",
    "flight_time_s",
    "average_speed_mps",
    "position_rms_error_m",
    "position_max_error_m",
    "waypoint_max_miss_m",
    "final_position_error_m",
    "saturated_fraction",
    "envelope_excess_m",
];

pub fn square() -> Value {
    serde_json::json!({"waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]]})
}

/// A short flight: about 1.2 s of trajectory plus `settle` seconds.
pub fn short(realtime: f64, settle: f64) -> Value {
    serde_json::json!({
        "waypoints": [[0,0,1],[0.5,0,1]],
        "sim": {"realtime_factor": realtime, "settle_time_s": settle}
    })
}

/// Check an error body has the documented shape and return its code and field.
pub fn error_shape(body: &Value) -> (String, Option<String>) {
    let e = body.get("error").expect("error object");
    let obj = e.as_object().expect("error is an object");
    for k in obj.keys() {
        assert!(
            ["code", "message", "field"].contains(&k.as_str()),
            "unexpected key {k}"
        );
    }
    let code = e["code"].as_str().expect("code").to_string();
    assert!(!e["message"].as_str().expect("message").is_empty());
    (
        code,
        e.get("field").and_then(|f| f.as_str()).map(str::to_string),
    )
}
