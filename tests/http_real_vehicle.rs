//! The real vehicle over HTTP, against a server on port 0: a flight of a setpoint stream
//! under the firmware's PID, its errors, and a real log's twin (`reference_from_log`,
//! `POST /v1/recordings/{id}/simulate`) compared with the recording.

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    (dir, s)
}

async fn post_text(s: &TestServer, path: &str, ct: &str, body: &str) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(path))
        .header("content-type", ct)
        .body(body.to_string())
        .send()
        .await
        .expect("request");
    let code = r.status().as_u16();
    (code, r.json().await.unwrap_or(Value::Null))
}

fn stream_doc() -> Value {
    let t: Vec<f64> = (0..=300).map(|k| f64::from(k) / 100.0).collect();
    let p: Vec<[f64; 3]> = t
        .iter()
        .map(|&tk| {
            if tk < 1.0 {
                [0.0, 0.0, 1.0]
            } else {
                [0.3, 0.0, 1.0]
            }
        })
        .collect();
    json!({
        "vehicle": {"preset": "crazyflie-2.1"},
        "controller": {"kind": "pid", "params": {"posCtlPid.xKp": 2.5}},
        "reference": {"kind": "setpoints", "t": t, "position": p},
        "sim": {"initial_state": {"position": [0, 0, 1]}, "settle_time_s": 1, "realtime_factor": 0}
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_setpoint_stream_flies_under_the_firmware_pid() {
    let (_d, s) = fresh().await;
    let id = s.submit(&stream_doc()).await;
    let done = s
        .wait_status(&id, &["completed"], Duration::from_secs(60))
        .await;
    let r = &done["report"];
    assert_eq!(r["outcome"], "completed", "{r}");
    // no waypoints: their metrics are null, not 0
    assert!(r["waypoint_max_miss_m"].is_null(), "{r}");
    assert!(r["plan_feasible"].is_null(), "{r}");
    assert!(r["final_position_error_m"].as_f64() < Some(0.05), "{r}");
    // the telemetry carries the setpoint as desired
    let csv = s
        .get_text(&format!("/v1/flights/{id}/telemetry?format=csv"))
        .await;
    let last = csv.lines().last().expect("rows");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = header.iter().position(|h| *h == "x_des").expect("x_des");
    let x_des: f64 = last
        .split(',')
        .nth(col)
        .expect("cell")
        .parse()
        .expect("num");
    assert!((x_des - 0.3).abs() < 1e-9, "{x_des}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_references_and_parameters_are_422_naming_them() {
    let (_d, s) = fresh().await;
    let mut doc = stream_doc();
    doc["controller"]["params"] = json!({"posCtlPid.noSuchGain": 1.0});
    let (code, e) = s.post("/v1/flights", &doc).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(
        error_shape(&e).1.as_deref(),
        Some("controller.params.posCtlPid.noSuchGain")
    );
    let mut doc = stream_doc();
    doc["reference"]["t"][5] = json!(0.0);
    let (code, e) = s.post("/v1/flights", &doc).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(error_shape(&e).1.as_deref(), Some("reference.t[5]"));
    let mut doc = stream_doc();
    doc["reference"] = json!({"kind": "poly4d", "base64": "AAAA"});
    let (code, e) = s.post("/v1/flights", &doc).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(error_shape(&e).1.as_deref(), Some("reference.base64"));
    let mut doc = stream_doc();
    doc["reference"]["kind"] = json!("waypoints");
    let (code, e) = s.post("/v1/flights", &doc).await;
    assert_eq!(code, 422, "{e}");
    s.server.shutdown().await;
}

/// The first 6 s of a real Crazyflie 2.1 flight under PID (NanoBench, BSD-3; see
/// tests/data/nanobench/README.md).
const NANOBENCH: &str = include_str!("data/nanobench/B3_figure8_medium_rep2_pid_first6s.csv");
const MAP: &str = include_str!("../examples/real/nanobench-map.json");

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_logs_twin_is_flown_and_compared() {
    let (_d, s) = fresh().await;
    let map: Value = serde_json::from_str(MAP).expect("map");
    let pairs: Vec<String> = map
        .as_object()
        .expect("object")
        .iter()
        .map(|(k, v)| format!("{k}:{}", v.as_str().expect("name")))
        .collect();
    let path = format!(
        "/v1/recordings?reference_from_log=true&map={}",
        pairs.join(",")
    );
    let (code, rec) = post_text(&s, &path, "text/csv", NANOBENCH).await;
    // without a controller the twin is the geometric one: the recording stands, the
    // twin is queued
    assert_eq!(code, 201, "{rec}");
    let recording = rec["id"].as_str().expect("id").to_string();
    assert!(rec["report"]["waypoint_max_miss_m"].is_null(), "{rec}");
    let twin = &rec["twin"];
    let geometric = twin["flight_id"].as_str().expect("twin").to_string();
    assert_eq!(
        twin["compare"],
        format!("/v1/flights/{recording}/compare?with={geometric}")
    );
    // its own twin under the firmware's PID, the controller the real vehicle ran
    let (code, sim) = s
        .post(
            &format!("/v1/recordings/{recording}/simulate"),
            &json!({"vehicle": {"preset": "crazyflie-2.1"}, "controller": {"kind": "pid"}}),
        )
        .await;
    assert_eq!(code, 202, "{sim}");
    let pid = sim["id"].as_str().expect("id").to_string();
    assert_eq!(sim["name"], format!("twin of {recording}"));
    for id in [&geometric, &pid] {
        s.wait_status(id, &["completed"], Duration::from_secs(120))
            .await;
    }
    let (code, cmp) = s
        .get(&format!("/v1/flights/{recording}/compare?with={pid}"))
        .await;
    assert_eq!(code, 200, "{cmp}");
    let (_, cmp_geo) = s
        .get(&format!("/v1/flights/{recording}/compare?with={geometric}"))
        .await;
    let rms = cmp["position_rms_m"].as_f64().expect("rms");
    assert!(cmp_geo["position_rms_m"].as_f64().is_some(), "{cmp_geo}");
    // the twin predicts the real flight better than its setpoint does (the recording's
    // own error from the setpoints it was given)
    let setpoint_rms = rec["report"]["position_rms_error_m"].as_f64().expect("rms");
    assert!(
        rms < 0.75 * setpoint_rms,
        "twin {rms} m, setpoint {setpoint_rms} m"
    );
    // a recording read against a plan has no setpoints of its own to fly
    let plain = json!({"waypoints": [[0, 0, 1], [1, 0, 1]], "sim": {"settle_time_s": 0.5}});
    let csv = "t,x,y,z\n0,0,0,1\n0.5,0.5,0,1\n1.0,1,0,1\n";
    let (code, rec2) = post_text(
        &s,
        "/v1/recordings",
        "application/json",
        &json!({"flight": plain, "columns": {"t": [0, 0.5, 1.0], "x": [0, 0.5, 1], "y": [0, 0, 0], "z": [1, 1, 1]}}).to_string(),
    )
    .await;
    assert_eq!(code, 201, "{rec2} {csv}");
    let (code, e) = s
        .post(
            &format!(
                "/v1/recordings/{}/simulate",
                rec2["id"].as_str().expect("id")
            ),
            &json!({"controller": {"kind": "pid"}}),
        )
        .await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(error_shape(&e).1.as_deref(), Some("id"));
    // a simulated flight is not a recording
    let (code, e) = s
        .post(&format!("/v1/recordings/{pid}/simulate"), &json!({}))
        .await;
    assert_eq!(code, 422, "{e}");
    // a log without setpoints cannot be read against them
    let (code, e) = post_text(
        &s,
        "/v1/recordings?reference_from_log=true",
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.01,0,0,1\n",
    )
    .await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(error_shape(&e).1.as_deref(), Some("sp_x"));
    let (code, _) = s
        .post("/v1/recordings/no-such-flight/simulate", &json!({}))
        .await;
    assert_eq!(code, 404);
    s.server.shutdown().await;
}
