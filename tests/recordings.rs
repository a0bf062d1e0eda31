//! Recorded flights over HTTP: a simulated flight's own telemetry posted back as a
//! recording reads as the same flight; a log with a time offset is aligned; bad logs
//! name the column and the row.

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    (dir, s)
}

async fn post(s: &TestServer, path: &str, ct: &str, body: String) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(path))
        .header("content-type", ct)
        .body(body)
        .send()
        .await
        .expect("request");
    let code = r.status().as_u16();
    (code, r.json().await.unwrap_or(Value::Null))
}

fn doc() -> Value {
    json!({
        "waypoints": [[0, 0, 1], [2, 0, 1], [2, 2, 1.5], [0, 2, 1]],
        "sim": {"telemetry_rate_hz": 200, "settle_time_s": 1}
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flights_own_telemetry_posted_back_is_the_same_flight() {
    let (_d, s) = fresh().await;
    let id = s.submit(&doc()).await;
    let sim = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let csv = s
        .get_text(&format!("/v1/flights/{id}/telemetry?format=csv"))
        .await;
    let (code, rec) = post(
        &s,
        &format!("/v1/recordings?flight_id={id}"),
        "text/csv",
        csv,
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    assert_eq!(rec["source"], "recorded");
    assert_eq!(rec["status"], "completed");
    assert_eq!(rec["align_offset_s"], 0.0);
    let (r, m) = (&rec["report"], &sim["report"]);
    for (k, tol) in [
        ("distance_flown_m", 2e-3),
        ("position_rms_error_m", 1e-3),
        ("position_max_error_m", 1e-3),
        ("waypoint_max_miss_m", 5e-3),
        ("final_position_error_m", 1e-9),
        ("flight_time_s", 1e-12),
    ] {
        let (a, b) = (r[k].as_f64().expect(k), m[k].as_f64().expect(k));
        assert!((a - b).abs() <= tol, "{k}: recorded {a}, simulated {b}");
    }
    // a flight like any other: read, listed with its source, its telemetry and plan
    let rid = rec["id"].as_str().expect("id");
    let (code, again) = s.get(&format!("/v1/flights/{rid}")).await;
    assert_eq!((code, &again["source"]), (200, &json!("recorded")));
    let (_, sim_again) = s.get(&format!("/v1/flights/{id}")).await;
    assert_eq!(sim_again["source"], "simulated");
    let (code, tel) = s.get(&format!("/v1/flights/{rid}/telemetry")).await;
    assert_eq!(code, 200);
    assert_eq!(
        tel["frames"].as_array().map(Vec::len),
        sim["report"]["frames"].as_u64().map(|n| n as usize)
    );
    let r = s
        .client
        .get(s.url(&format!("/v1/flights/{rid}/telemetry?format=mcap")))
        .send()
        .await
        .expect("mcap");
    assert_eq!(r.status(), 200);
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_log_that_starts_before_take_off_is_aligned_to_the_plan() {
    let (_d, s) = fresh().await;
    let (code, plan) = s
        .post("/v1/plans", &json!({"waypoints": doc()["waypoints"]}))
        .await;
    assert_eq!(code, 201, "{plan}");
    let id = s.submit(&doc()).await;
    s.wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let (_, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    let frames = tel["frames"].as_array().expect("frames");
    let offset = 4.321;
    let mut cols = json!({"t": [], "x": [], "y": [], "z": []});
    let first = &frames[0]["position"];
    // a second and a half on the ground before the trajectory starts
    for k in 0..300 {
        for (c, v) in [
            ("t", json!(offset - 1.5 + k as f64 * 0.005)),
            ("x", first[0].clone()),
            ("y", first[1].clone()),
            ("z", first[2].clone()),
        ] {
            cols[c].as_array_mut().expect("column").push(v);
        }
    }
    for f in frames {
        let t = f["t"].as_f64().expect("t");
        for (c, v) in [
            ("t", json!(offset + t)),
            ("x", f["position"][0].clone()),
            ("y", f["position"][1].clone()),
            ("z", f["position"][2].clone()),
        ] {
            cols[c].as_array_mut().expect("column").push(v);
        }
    }
    let body = json!({"plan_id": plan["id"], "columns": cols, "align": "auto"});
    let (code, rec) = s.post("/v1/recordings", &body).await;
    assert_eq!(code, 201, "{rec}");
    let found = rec["align_offset_s"].as_f64().expect("offset");
    assert!(
        (found - offset).abs() <= 0.005,
        "found {found}, want {offset}"
    );
    assert!(rec["report"]["position_rms_error_m"].as_f64() < Some(0.02));
    // without alignment the same log misses the plan badly
    let mut unaligned = body.clone();
    unaligned["align"] = json!("none");
    let (code, rec) = s.post("/v1/recordings", &unaligned).await;
    assert_eq!(code, 201, "{rec}");
    assert!(
        rec["report"]["position_rms_error_m"].as_f64() > Some(0.2),
        "{rec}"
    );
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_recordings_name_the_column_and_the_row() {
    let (_d, s) = fresh().await;
    let (_, plan) = s
        .post("/v1/plans", &json!({"waypoints": doc()["waypoints"]}))
        .await;
    let pid = plan["id"].as_str().expect("id");
    let path = format!("/v1/recordings?plan_id={pid}");
    let (code, e) = post(&s, &path, "text/csv", "t,x,y\n0,0,0\n1,0,0\n".into()).await;
    assert_eq!((code, &e["error"]["field"]), (422, &json!("z")), "{e}");
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.5,0,0,1\n0.4,0,0,1\n".into(),
    )
    .await;
    assert_eq!(
        (code, &e["error"]["field"]),
        (422, &json!("rows[2].t")),
        "{e}"
    );
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.5,x,0,1\n".into(),
    )
    .await;
    assert_eq!(
        (code, &e["error"]["field"]),
        (422, &json!("rows[1].x")),
        "{e}"
    );
    // shorter than the plan
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.5,0,0,1\n".into(),
    )
    .await;
    assert_eq!(code, 422, "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .expect("m")
            .contains("shorter than the plan")
    );
    let (code, e) = post(
        &s,
        "/v1/recordings?plan_id=nope",
        "text/csv",
        "t,x,y,z\n0,0,0,1\n100,0,0,1\n".into(),
    )
    .await;
    assert_eq!(
        (code, &e["error"]["code"]),
        (422, &json!("not_found")),
        "{e}"
    );
    let (code, e) = post(&s, &path, "text/plain", "t,x,y,z\n".into()).await;
    assert_eq!(code, 415, "{e}");
    let (code, e) = s
        .post(
            "/v1/recordings",
            &json!({"columns": {"t": [0, 1], "x": [0, 0], "y": [0, 0], "z": [1, 1]}}),
        )
        .await;
    assert_eq!(
        (code, &e["error"]["code"]),
        (422, &json!("invalid_combination")),
        "{e}"
    );
    let (code, e) = s
        .post(
            "/v1/recordings",
            &json!({"plan_id": pid, "columns": {"t": [0, 1], "x": [0, 0], "y": [0], "z": [1, 1]}}),
        )
        .await;
    assert_eq!(
        (code, &e["error"]["field"]),
        (422, &json!("columns.y")),
        "{e}"
    );
    s.server.shutdown().await;
}
