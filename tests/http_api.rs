//! The service end to end: a real server on port 0 with a temporary database, driven with
//! reqwest and a WebSocket client.

mod common;
mod openapi_probe;

use common::*;
use futures_util::StreamExt;
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    (dir, s)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_create_read_and_sample() {
    let (_d, s) = fresh().await;
    let r = s
        .client
        .post(s.url("/v1/plans"))
        .json(&square())
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 201);
    let loc = r.headers()["location"].to_str().expect("ascii").to_string();
    let plan: Value = r.json().await.expect("json");
    let id = plan["id"].as_str().expect("id");
    assert_eq!(loc, format!("/v1/plans/{id}"));
    assert_eq!(plan["degree"], 5);
    assert_eq!(plan["kept_indices"].as_array().map(Vec::len), Some(6));
    assert_eq!(plan["segment_times"].as_array().map(Vec::len), Some(5));
    // eq. (28): the first segment is 2 m long
    let t0 = plan["segment_times"][0].as_f64().expect("number");
    assert!((t0 - (3f64).ln() / 0.6).abs() < 1e-12);
    assert_eq!(plan["coefficients"][0].as_array().map(Vec::len), Some(4));
    assert_eq!(plan["coefficients"][0][0].as_array().map(Vec::len), Some(6));
    assert_eq!(plan["feasibility"]["feasible"], true);

    let (code, again) = s.get(&loc).await;
    assert_eq!(code, 200);
    assert_eq!(again, plan);

    let (code, samples) = s.get(&format!("{loc}/samples?rate_hz=10")).await;
    assert_eq!(code, 200, "{samples}");
    let duration = plan["duration_s"].as_f64().expect("duration");
    let n = samples["t"].as_array().map(Vec::len).expect("t");
    // every 0.1 s from 0, and the final instant when the grid misses it
    let grid = (duration * 10.0).floor() as usize + 1;
    let ends_on_grid = ((grid - 1) as f64 / 10.0) >= duration;
    assert_eq!(n, grid + usize::from(!ends_on_grid));
    assert_eq!(samples["position"][0], json!([0.0, 0.0, 0.0]));
    for key in ["velocity", "acceleration", "jerk", "yaw"] {
        assert_eq!(samples[key].as_array().map(Vec::len), Some(n), "{key}");
    }
    let (code, body) = s.get(&format!("{loc}/samples?rate_hz=0")).await;
    assert_eq!(code, 400);
    assert_eq!(error_shape(&body).1.as_deref(), Some("rate_hz"));
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fly_to_completion_with_report_and_telemetry() {
    let (_d, s) = fresh().await;
    let r = s
        .client
        .post(s.url("/v1/flights"))
        .json(&square())
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 202);
    let loc = r.headers()["location"].to_str().expect("ascii").to_string();
    let body: Value = r.json().await.expect("json");
    assert_eq!(body["status"], "queued");
    let id = body["id"].as_str().expect("id").to_string();
    assert_eq!(loc, format!("/v1/flights/{id}"));

    let done = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let rep = &done["report"];
    assert_eq!(rep["outcome"], "completed");
    for k in TABLE_I_METRICS {
        assert!(rep[k].is_number(), "{k} missing");
    }
    assert!(rep["position_rms_error_m"].as_f64().expect("rms") < 0.03);
    assert!(done["started_at"].is_string() && done["finished_at"].is_string());
    let sent: Vec<Vec<f64>> = serde_json::from_value(square()["waypoints"].clone()).expect("rows");
    let echoed: Vec<Vec<f64>> =
        serde_json::from_value(done["request"]["waypoints"].clone()).expect("rows");
    assert_eq!(echoed, sent);
    assert!(
        done["request"].get("planner").is_none(),
        "absent options stay absent"
    );
    assert!(done["telemetry_bytes"].as_i64().expect("bytes") > 1000);

    let (code, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    assert_eq!(code, 200);
    let frames = tel["frames"].as_array().expect("frames");
    assert_eq!(tel["count"].as_u64(), Some(frames.len() as u64));
    assert_eq!(frames.len() as u64, rep["frames"].as_u64().expect("frames"));
    let f0 = &frames[0];
    for k in [
        "t",
        "position",
        "velocity",
        "acceleration",
        "orientation",
        "euler",
        "angular_velocity",
        "desired",
        "rotor_speeds",
        "thrust",
        "saturated",
    ] {
        assert!(!f0[k].is_null(), "frame field {k}");
    }
    assert_eq!(f0["orientation"].as_array().map(Vec::len), Some(4));

    let csv = s
        .client
        .get(s.url(&format!("/v1/flights/{id}/telemetry?format=csv")))
        .send()
        .await
        .expect("request");
    assert!(
        csv.headers()["content-type"]
            .to_str()
            .expect("ascii")
            .starts_with("text/csv")
    );
    let text = csv.text().await.expect("text");
    assert_eq!(text.lines().count(), frames.len() + 1);
    assert!(text.starts_with("t,x,y,z,"));
    let csv2 = s
        .client
        .get(s.url(&format!("/v1/flights/{id}/telemetry")))
        .header("accept", "text/csv")
        .send()
        .await
        .expect("request")
        .text()
        .await
        .expect("text");
    assert_eq!(csv2, text);

    // listed newest first, and deletable once finished
    let second = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&second, &["completed"], Duration::from_secs(30))
        .await;
    let (_, page) = s.get("/v1/flights?limit=1").await;
    assert_eq!(page["items"][0]["id"], second.as_str());
    assert!(page["items"][0].get("request").is_none());
    let cursor = page["next_cursor"].as_str().expect("cursor").to_string();
    let (_, page2) = s.get(&format!("/v1/flights?limit=1&cursor={cursor}")).await;
    assert_eq!(page2["items"][0]["id"], id.as_str());
    let (_, filtered) = s.get("/v1/flights?status=running").await;
    assert_eq!(filtered["items"].as_array().map(Vec::len), Some(0));
    let del = s.client.delete(s.url(&loc)).send().await.expect("request");
    assert_eq!(del.status(), 204);
    let (code, body) = s.get(&loc).await;
    assert_eq!(code, 404);
    assert_eq!(error_shape(&body).0, "not_found");
    s.server.shutdown().await;
}

async fn read_ws(url: &str, limit: Duration) -> Vec<Value> {
    let (mut ws, _) = tokio_tungstenite::connect_async(url)
        .await
        .expect("ws connect");
    let mut out = Vec::new();
    let t0 = Instant::now();
    while let Ok(Some(msg)) =
        tokio::time::timeout(limit.saturating_sub(t0.elapsed()), ws.next()).await
    {
        match msg.expect("ws message") {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).expect("json message");
                let last = v["type"] == "done";
                out.push(v);
                if last {
                    break;
                }
            }
            Message::Close(_) => break,
            _ => {}
        }
    }
    let _ = ws.close(None).await;
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_stream_of_a_paced_flight_then_replay() {
    let (_d, s) = fresh().await;
    let id = s.submit(&short(2.0, 0.4)).await;
    let msgs = read_ws(
        &s.ws_url(&format!("/v1/flights/{id}/live")),
        Duration::from_secs(30),
    )
    .await;
    let last = msgs.last().expect("messages");
    assert_eq!(last["type"], "done", "done comes last");
    assert_eq!(last["flight"]["status"], "completed");
    let frames: Vec<&Value> = msgs.iter().filter(|m| m["type"] == "frame").collect();
    let expected = last["flight"]["report"]["frames"].as_u64().expect("frames");
    assert_eq!(frames.len() as u64, expected, "every frame arrives");
    let ts: Vec<f64> = frames.iter().map(|f| f["t"].as_f64().expect("t")).collect();
    assert!(ts.windows(2).all(|w| w[1] > w[0]), "frames in order");
    assert!(
        msgs.iter()
            .any(|m| m["type"] == "status" && m["status"] == "running")
    );
    assert!(msgs.iter().all(|m| m["type"] != "lagged"));

    // replay of the finished flight: the stored frames, then done; downsampled on request
    let replay = read_ws(
        &s.ws_url(&format!("/v1/flights/{id}/live")),
        Duration::from_secs(10),
    )
    .await;
    let rframes: Vec<&Value> = replay.iter().filter(|m| m["type"] == "frame").collect();
    assert_eq!(rframes.len(), frames.len());
    assert_eq!(rframes[0]["position"], frames[0]["position"]);
    assert_eq!(replay.last().expect("done")["type"], "done");
    let slow = read_ws(
        &s.ws_url(&format!("/v1/flights/{id}/live?rate_hz=10")),
        Duration::from_secs(10),
    )
    .await;
    let n = slow.iter().filter(|m| m["type"] == "frame").count();
    assert!(n * 8 < frames.len() && n >= 5, "{n} of {}", frames.len());

    // unknown flight: 404 before the upgrade
    let err = tokio_tungstenite::connect_async(s.ws_url("/v1/flights/nope/live")).await;
    assert!(err.is_err());
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancel_running_and_queued_flights() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.workers = Some(1);
    let s = serve(a).await;
    let running = s
        .submit(&json!({"waypoints": [[0,0,0],[3,0,0]], "sim": {"realtime_factor": 1.0}}))
        .await;
    let queued = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&running, &["running"], Duration::from_secs(10))
        .await;
    let (code, body) = s
        .post(&format!("/v1/flights/{queued}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(body["status"], "cancelled");
    let (code, body) = s
        .post(&format!("/v1/flights/{running}/cancel"), &json!({}))
        .await;
    assert!(code == 202 || code == 200, "{code} {body}");
    let done = s
        .wait_status(&running, &["cancelled"], Duration::from_secs(10))
        .await;
    assert_eq!(done["report"]["outcome"], "cancelled");
    assert!(done["report"]["sim_time_s"].as_f64().expect("t") < 2.0);
    // a finished flight cannot be cancelled again, nor a running one deleted
    let (code, body) = s
        .post(&format!("/v1/flights/{running}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 409);
    assert_eq!(error_shape(&body).0, "conflict");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_queue_answers_503_and_accepts_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.workers = Some(1);
    a.queue_capacity = 1;
    let s = serve(a).await;
    let paced = json!({"waypoints": [[0,0,0],[2,0,0]], "sim": {"realtime_factor": 1.0}});
    let first = s.submit(&paced).await;
    s.wait_status(&first, &["running"], Duration::from_secs(10))
        .await;
    let _second = s.submit(&paced).await; // waits in the one queue place
    let r = s
        .client
        .post(s.url("/v1/flights"))
        .json(&paced)
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 503);
    assert!(r.headers().get("retry-after").is_some());
    let body: Value = r.json().await.expect("json");
    assert_eq!(error_shape(&body).0, "queue_full");
    let (_, page) = s.get("/v1/flights").await;
    assert_eq!(
        page["items"].as_array().map(Vec::len),
        Some(2),
        "nothing half-accepted"
    );
    // DELETE of a running flight is a conflict
    let del = s
        .client
        .delete(s.url(&format!("/v1/flights/{first}")))
        .send()
        .await
        .expect("request");
    assert_eq!(del.status(), 409);
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_completes_flights_accepted_before_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let db = dir.path().join("runs.db");
    let mut a = args(&db);
    a.workers = Some(1);
    a.shutdown_grace_s = 0;
    let s = serve(a.clone()).await;
    let running = s
        .submit(&json!({"waypoints": [[0,0,0],[2,0,0]], "sim": {"realtime_factor": 1.0}}))
        .await;
    s.wait_status(&running, &["running"], Duration::from_secs(10))
        .await;
    let queued = s.submit(&short(0.0, 0.1)).await;
    s.server.shutdown().await; // no grace: the running flight is interrupted
    let s2 = serve(a).await;
    for id in [&running, &queued] {
        let f = s2
            .wait_status(id, &["completed"], Duration::from_secs(30))
            .await;
        assert_eq!(f["report"]["outcome"], "completed");
    }
    let (_, f) = s2.get(&format!("/v1/flights/{running}")).await;
    assert_eq!(f["attempts"], 2, "re-run once after the restart");
    let (_, page) = s2.get("/v1/flights").await;
    assert_eq!(
        page["items"].as_array().map(Vec::len),
        Some(2),
        "none duplicated"
    );
    s2.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_have_one_json_shape() {
    let (_d, s) = fresh().await;
    let post_raw = |body: &'static str, ct: &'static str| {
        let c = s.client.clone();
        let url = s.url("/v1/flights");
        async move {
            let r = c
                .post(url)
                .header("content-type", ct)
                .body(body)
                .send()
                .await
                .expect("request");
            let code = r.status().as_u16();
            let ctype = r.headers()["content-type"]
                .to_str()
                .expect("ascii")
                .to_string();
            (code, ctype, r.json::<Value>().await.expect("json body"))
        }
    };
    let cases: Vec<(&str, &str, u16, &str, Option<&str>)> = vec![
        ("{not json", "application/json", 400, "malformed_json", None),
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]]}",
            "text/plain",
            415,
            "unsupported_media_type",
            Some("Content-Type"),
        ),
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"wings\": 2}",
            "application/json",
            422,
            "invalid_field",
            None,
        ),
        (
            "{\"waypoints\": [[0,0,0],[1,0,\"z\"]]}",
            "application/json",
            422,
            "invalid_field",
            Some("waypoints[1][2]"),
        ),
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"planner\": {\"degree\": 6}}",
            "application/json",
            422,
            "invalid_value",
            Some("planner.degree"),
        ),
        // a value out of its documented range, values that do not work together, and a
        // reference to nothing are told apart by the code
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"vehicle\": {\"mass_kg\": 1001}}",
            "application/json",
            422,
            "invalid_value",
            Some("vehicle.mass_kg"),
        ),
        (
            "{\"waypoints\": [[1,1,1],[1,1,1]]}",
            "application/json",
            422,
            "invalid_combination",
            Some("waypoints"),
        ),
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"sim\": {\"control_rate_hz\": 300}}",
            "application/json",
            422,
            "invalid_combination",
            Some("sim.control_rate_hz"),
        ),
        (
            "{\"plan_id\": \"missing\"}",
            "application/json",
            422,
            "not_found",
            Some("plan_id"),
        ),
        // each value in range, but the thrust limit k_f·ω_max² is subnormal: the plan's
        // thrust ratio would be infinite (found by schemathesis: it was served as null)
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"vehicle\": {\"k_f\": 1e-12, \"rotor_speed_max\": 1e-154}}",
            "application/json",
            422,
            "invalid_combination",
            Some("vehicle"),
        ),
        (
            "{\"waypoints\": [[0,0,0],[1,0,0]], \"vehicle\": {\"inertia\": [1e-5, 1e-5, 2e-5, 7]}}",
            "application/json",
            422,
            "invalid_field",
            Some("vehicle.inertia"),
        ),
    ];
    for (body, ct, code, want, field) in cases {
        let (got, ctype, json) = post_raw(body, ct).await;
        assert_eq!(got, code, "{body}: {json}");
        assert!(ctype.starts_with("application/json"), "{ctype}");
        let (c, f) = error_shape(&json);
        assert_eq!(c, want, "{body}: {json}");
        if let Some(field) = field {
            assert_eq!(f.as_deref(), Some(field), "{body}: {json}");
        }
    }
    // unknown fields are named in the message
    let (_, _, json) = post_raw(
        "{\"waypoints\": [[0,0,0],[1,0,0]], \"wings\": 2}",
        "application/json",
    )
    .await;
    assert!(
        json["error"]["message"]
            .as_str()
            .expect("message")
            .contains("wings")
    );
    for (path, code, want) in [
        ("/v1/flights/none", 404, "not_found"),
        ("/v1/plans/none", 404, "not_found"),
        ("/nowhere", 404, "not_found"),
        ("/v1/flights?limit=0", 400, "invalid_parameter"),
        ("/v1/flights?limit=x", 400, "invalid_parameter"),
        ("/v1/flights?status=flying", 400, "invalid_parameter"),
        ("/v1/flights?cursor=zzz", 400, "invalid_cursor"),
        ("/v1/flights?colour=red", 400, "invalid_parameter"),
    ] {
        let (got, json) = s.get(path).await;
        assert_eq!(got, code, "{path}: {json}");
        assert_eq!(error_shape(&json).0, want, "{path}");
    }
    let r = s
        .client
        .put(s.url("/v1/flights"))
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 405);
    assert_eq!(
        error_shape(&r.json().await.expect("json")).0,
        "method_not_allowed"
    );
    // a body over the limit is 413
    let big = format!(
        "{{\"waypoints\": [{}[0,0,0]]}}",
        "[0.123456789,0.123456789,0.123456789],".repeat(80_000)
    );
    let r = s
        .client
        .post(s.url("/v1/flights"))
        .header("content-type", "application/json")
        .body(big)
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 413);
    assert_eq!(
        error_shape(&r.json().await.expect("json")).0,
        "payload_too_large"
    );
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fly_a_stored_plan_by_id() {
    let (_d, s) = fresh().await;
    let (code, plan) = s
        .post(
            "/v1/plans",
            &json!({"waypoints": [[0,0,1],[1,0,1],[1,1,1]], "planner": {"degree": 7}}),
        )
        .await;
    assert_eq!(code, 201);
    let id = s.submit(&json!({"plan_id": plan["id"]})).await;
    let f = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    assert_eq!(
        f["report"]["planned_distance_m"],
        plan["planned_distance_m"]
    );
    let (code, body) = s
        .post(
            "/v1/flights",
            &json!({"plan_id": plan["id"], "planner": {"degree": 5}}),
        )
        .await;
    assert_eq!(code, 422);
    assert_eq!(error_shape(&body).1.as_deref(), Some("planner"));
    s.server.shutdown().await;
}

/// Ids are UUID v7: they sort in the order the service made them, so each new row's key
/// lands at the end of the store's primary-key index instead of on a random page.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ids_are_time_ordered_uuids() {
    let (_d, s) = fresh().await;
    let mut plans = Vec::new();
    for _ in 0..5 {
        let (code, plan) = s.post("/v1/plans", &square()).await;
        assert_eq!(code, 201, "{plan}");
        plans.push(plan["id"].as_str().expect("id").to_string());
    }
    let mut flights = Vec::new();
    for _ in 0..3 {
        flights.push(s.submit(&square()).await);
    }
    for ids in [&plans, &flights] {
        for id in ids.iter() {
            let u = uuid::Uuid::parse_str(id).expect("a UUID");
            assert_eq!(u.get_version_num(), 7, "{id}");
            assert_eq!(u.to_string(), *id, "canonical lower-case form");
        }
        let mut sorted = ids.clone();
        sorted.sort();
        assert_eq!(&sorted, ids, "ids sort in creation order");
    }
    s.server.shutdown().await;
}

/// Small plans are made on the async thread and large ones on a blocking thread: both
/// answer the same way, the created plan reads back as it was answered, and a flight
/// of the large one flies it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn small_and_large_plans_answer_alike() {
    let (_d, s) = fresh().await;
    let ring = |n: usize| -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let a = i as f64 * 0.7;
                [2.0 * a.cos(), 2.0 * a.sin(), 1.0 + 0.05 * i as f64]
            })
            .collect()
    };
    for n in [3usize, 16, 17, 40] {
        let (code, plan) = s.post("/v1/plans", &json!({"waypoints": ring(n)})).await;
        assert_eq!(code, 201, "{n} waypoints: {plan}");
        assert_eq!(
            plan["kept_indices"].as_array().map(Vec::len),
            Some(n),
            "{n}"
        );
        assert_eq!(plan["segment_times"].as_array().map(Vec::len), Some(n - 1));
        let (code, again) = s
            .get(&format!("/v1/plans/{}", plan["id"].as_str().expect("id")))
            .await;
        assert_eq!((code, &again), (200, &plan), "{n} waypoints read back");
        let (code, bad) = s
            .post(
                "/v1/plans",
                &json!({"waypoints": ring(n), "planner": {"degree": 6}}),
            )
            .await;
        assert_eq!(code, 422, "{n}: {bad}");
        assert_eq!(error_shape(&bad).1.as_deref(), Some("planner.degree"));
        if n == 40 {
            let id = s
                .submit(&json!({"plan_id": plan["id"], "sim": {"max_time_s": 2.0}}))
                .await;
            let f = s
                .wait_status(&id, &["completed"], Duration::from_secs(60))
                .await;
            assert_eq!(
                f["report"]["planned_distance_m"],
                plan["planned_distance_m"]
            );
        }
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_readiness_metrics_and_docs() {
    let (_d, s) = fresh().await;
    let (code, h) = s.get("/healthz").await;
    assert_eq!((code, h["status"].as_str()), (200, Some("ok")));
    let (code, r) = s.get("/readyz").await;
    assert_eq!((code, r["status"].as_str()), (200, Some("ready")), "{r}");
    // a single replica on SQLite: no shared queue, no NATS, and it says so
    assert_eq!(r["database"]["backend"], "sqlite", "{r}");
    assert_eq!(r["database"]["shared_queue"], false, "{r}");
    assert_eq!(r["nats"]["status"], "not_configured", "{r}");
    assert!(
        r["replica"].as_str().is_some_and(|id| !id.is_empty()),
        "{r}"
    );
    let id = s.submit(&short(0.0, 0.1)).await;
    s.wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let m = s.get_text("/metrics").await;
    assert!(
        m.contains("quadflight_flights{status=\"completed\"} 1"),
        "{m}"
    );
    assert!(m.contains("quadflight_queue_depth 0"));
    assert!(m.contains("quadflight_simulated_seconds_total"));
    assert!(m.contains(
        "quadflight_http_request_duration_seconds_bucket{method=\"POST\",route=\"/v1/flights\""
    ));
    let docs = s.client.get(s.url("/docs/")).send().await.expect("request");
    assert_eq!(docs.status(), 200);
    assert!(docs.text().await.expect("text").contains("swagger"));
    let (code, spec) = s.get("/openapi.json").await;
    assert_eq!(code, 200);
    assert!(spec["paths"]["/v1/flights"].is_object());
    s.server.shutdown().await;
}

#[test]
fn committed_openapi_is_current() {
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json"))
            .expect("api/openapi.json exists");
    let generated = quadflight::http::openapi_json();
    assert!(
        committed.trim_end() == generated.trim_end(),
        "api/openapi.json is stale: run `cargo run -- openapi > api/openapi.json`"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_served_route_is_in_the_spec() {
    let (_d, s) = fresh().await;
    let spec = quadflight::http::openapi();
    let spec: Value = serde_json::to_value(&spec).expect("json");
    let paths = spec["paths"].as_object().expect("paths");
    // every documented operation is routed (never the JSON fallback's "no such route")
    for (path, item) in paths {
        let concrete = path.replace("{id}", "some-id");
        for method in item.as_object().expect("item").keys() {
            let m = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).expect("method");
            let r = s
                .client
                .request(m, s.url(&concrete))
                .send()
                .await
                .expect("request");
            let code = r.status().as_u16();
            let body: Value = r.json().await.unwrap_or(Value::Null);
            assert!(
                !(code == 404 && body["error"]["message"] == "no such route") && code != 405,
                "{method} {path} is documented but not routed ({code})"
            );
        }
    }
    // and routes that exist answer; a sample of undocumented paths falls through to 404
    for extra in ["/v1", "/v1/flight", "/v1/flights/x/y", "/api"] {
        let (code, body) = s.get(extra).await;
        assert_eq!(code, 404, "{extra} should not be routed");
        assert_eq!(body["error"]["message"], "no such route");
    }
    s.server.shutdown().await;
}

#[test]
fn every_schema_reference_resolves() {
    let spec: Value = serde_json::from_str(&quadflight::http::openapi_json()).expect("json");
    let schemas = spec["components"]["schemas"].as_object().expect("schemas");
    let text = spec.to_string();
    let prefix = "#/components/schemas/";
    for piece in text.split(prefix).skip(1) {
        let name: String = piece
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        assert!(schemas.contains_key(&name), "dangling reference to {name}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn api_token_guards_v1_and_the_websocket() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.api_token = Some("s3cret-token".into());
    let s = serve(a).await;
    // without or with a wrong token: 401 with the JSON error shape
    for auth in [None, Some("Bearer nope"), Some("s3cret-token")] {
        let mut req = s.client.get(s.url("/v1/flights"));
        if let Some(h) = auth {
            req = req.header("authorization", h);
        }
        let r = req.send().await.expect("request");
        assert_eq!(r.status(), 401, "{auth:?}");
        assert_eq!(r.headers()["www-authenticate"], "Bearer");
        assert_eq!(
            error_shape(&r.json().await.expect("json")).0,
            "unauthorized"
        );
    }
    let ok = s
        .client
        .get(s.url("/v1/flights"))
        .bearer_auth("s3cret-token")
        .send()
        .await
        .expect("request");
    assert_eq!(ok.status(), 200);
    // health, the dashboard and the spec stay open; metrics too unless asked
    for open in ["/healthz", "/readyz", "/", "/openapi.json", "/metrics"] {
        let (code, _) = s.get(open).await;
        assert_eq!(code, 200, "{open}");
    }
    // the WebSocket takes the token as a query parameter
    let r = s
        .client
        .post(s.url("/v1/flights"))
        .bearer_auth("s3cret-token")
        .json(&short(0.0, 0.1))
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.expect("json")["id"]
        .as_str()
        .expect("id")
        .to_string();
    assert!(
        tokio_tungstenite::connect_async(s.ws_url(&format!("/v1/flights/{id}/live")))
            .await
            .is_err()
    );
    let msgs = read_ws(
        &s.ws_url(&format!("/v1/flights/{id}/live?token=s3cret-token")),
        Duration::from_secs(20),
    )
    .await;
    assert_eq!(msgs.last().expect("messages")["type"], "done");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_connections_are_limited() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.max_live_connections = 1;
    let s = serve(a).await;
    let id = s
        .submit(&json!({"waypoints": [[0,0,0],[1,0,0]], "sim": {"realtime_factor": 1.0}}))
        .await;
    let url = s.ws_url(&format!("/v1/flights/{id}/live"));
    let (first, _) = tokio_tungstenite::connect_async(&url)
        .await
        .expect("first connects");
    let second = tokio_tungstenite::connect_async(&url).await;
    match second {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 503),
        other => panic!("the second connection should get 503, got {other:?}"),
    }
    drop(first);
    // the place is given back when the first client goes
    let t0 = Instant::now();
    loop {
        if tokio_tungstenite::connect_async(&url).await.is_ok() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the place was never released"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    s.server.shutdown().await;
}

/// Every range, length and enum that the OpenAPI document states for the two request
/// documents is what the server enforces: a value the document allows is never rejected as
/// out of range or of the wrong shape (it may still break a rule across fields, such as
/// a control rate the physics rate is not a multiple of), and one it does not allow is
/// rejected naming the field.
#[test]
fn the_documented_ranges_are_the_enforced_ones() {
    use openapi_probe::{document, field_name, probes};
    use quadflight::flight::{Caps, FlightDocument, PlanDocument};
    use quadflight::http::error::ApiError;
    use quadflight::http::extract::parse_json;
    let spec: Value = serde_json::from_str(&quadflight::http::openapi_json()).expect("json");
    let caps = Caps::default();
    let judge_flight = |text: &str| {
        parse_json::<FlightDocument>(text.as_bytes())
            .and_then(|d| d.to_spec(&caps).map(|_| ()).map_err(ApiError::from))
    };
    let judge_plan = |text: &str| {
        parse_json::<PlanDocument>(text.as_bytes())
            .and_then(|d| d.to_parts(&caps).map(|_| ()).map_err(ApiError::from))
    };
    // with a world, so that the world's fields are probed inside a whole one
    let base = json!({
        "waypoints": [[0, 0, 0], [1, 0, 0]],
        "world": {
            "bounds": {"extents": [-10000, 10000, -10000, 10000, -10000, 10000]},
            "blocks": [{"extents": [5, 6, 5, 6, 5, 6], "color": [0.5, 0.5, 0.5]}]
        }
    });
    let mut checked = 0;
    let mut wrong = Vec::new();
    for (schema, judge) in [
        (
            "FlightDocument",
            &judge_flight as &dyn Fn(&str) -> Result<(), ApiError>,
        ),
        ("PlanDocument", &judge_plan),
    ] {
        let mut all = Vec::new();
        probes(
            &spec,
            &spec["components"]["schemas"][schema],
            Vec::new(),
            &mut all,
        );
        for p in &all {
            let text = document(&base, p);
            let field = field_name(&p.path);
            let value: String = p.value.chars().take(40).collect();
            checked += 1;
            match (judge(&text), p.allowed) {
                (Err(e), false) => {
                    let named = e.field.as_deref().unwrap_or("");
                    let value_error = e.code == "invalid_value" || e.code == "invalid_field";
                    if !(value_error && named.starts_with(&field)) {
                        wrong.push(format!(
                            "{schema} {field} = {}: rejected as {} naming {named:?}",
                            value, e.code
                        ));
                    }
                }
                (Ok(()), false) => wrong.push(format!("{schema} {field} = {value}: accepted")),
                (Err(e), true) => {
                    if e.code != "invalid_combination" {
                        wrong.push(format!(
                            "{schema} {field} = {}: rejected as {} ({:?}: {})",
                            value, e.code, e.field, e.message
                        ));
                    }
                }
                (Ok(()), true) => {}
            }
        }
    }
    assert!(
        checked > 150,
        "only {checked} probes: is the walk still finding the fields?"
    );
    assert!(
        wrong.is_empty(),
        "document and server disagree:\n{}",
        wrong.join("\n")
    );
}

/// A live client's messages are read and ignored: one of 5 000 bytes (more than the
/// read buffer) leaves the stream running to its `done`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_large_client_message_does_not_cut_the_stream() {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let id = s
        .submit(&json!({"waypoints": [[0,0,0],[1,0,0]], "sim": {"realtime_factor": 2.0, "settle_time_s": 0.5}}))
        .await;
    s.wait_status(&id, &["running"], Duration::from_secs(10))
        .await;
    let (mut ws, _) = tokio_tungstenite::connect_async(s.ws_url(&format!("/v1/flights/{id}/live")))
        .await
        .expect("connects");
    assert!(matches!(ws.next().await, Some(Ok(Message::Text(_)))));
    ws.send(Message::Text("x".repeat(5000).into()))
        .await
        .expect("send");
    let mut frames_after = 0;
    loop {
        match tokio::time::timeout(Duration::from_secs(20), ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => {
                let v: Value = serde_json::from_str(&t).expect("json");
                if v["type"] == "done" {
                    break;
                }
                frames_after += usize::from(v["type"] == "frame");
            }
            Ok(Some(Ok(_))) => {}
            other => panic!("the stream ended before done: {other:?}"),
        }
    }
    assert!(frames_after > 10, "{frames_after} frames after the message");
    s.server.shutdown().await;
}
