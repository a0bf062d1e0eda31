//! `GET /v1/flights/{id}/compare` against a real server on port 0: two flights of one
//! path with different gains, the figures checked against the two telemetries read back
//! and compared here on their own; a flight against itself and against its own recording;
//! and every error the route answers.

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;

async fn fresh(workers: u16) -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.workers = Some(workers);
    let s = serve(a).await;
    (dir, s)
}

fn path_doc(controller: Value) -> Value {
    let mut doc = json!({
        "waypoints": [[0, 0, 1], [1.5, 0, 1], [1.5, 1.5, 1.5], [0, 1.5, 1]],
        "sim": {"realtime_factor": 0, "settle_time_s": 1}
    });
    if !controller.is_null() {
        doc["controller"] = controller;
    }
    doc
}

async fn fly(s: &TestServer, doc: &Value) -> String {
    let id = s.submit(doc).await;
    let done = s
        .wait_status(&id, &["completed"], Duration::from_secs(60))
        .await;
    assert_eq!(done["report"]["outcome"], "completed", "{done}");
    id
}

async fn compare(s: &TestServer, a: &str, b: &str) -> (u16, Value) {
    s.get(&format!("/v1/flights/{a}/compare?with={b}")).await
}

/// A flight's frames as `(t, position)`, from its telemetry.
async fn path_of(s: &TestServer, id: &str) -> Vec<(f64, [f64; 3])> {
    let (code, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    assert_eq!(code, 200, "{tel}");
    tel["frames"]
        .as_array()
        .expect("frames")
        .iter()
        .map(|f| {
            let p = &f["position"];
            (
                f["t"].as_f64().expect("t"),
                std::array::from_fn(|i| p[i].as_f64().expect("position")),
            )
        })
        .collect()
}

/// Linear interpolation of a path at `t`, by bisection.
fn at(path: &[(f64, [f64; 3])], t: f64) -> [f64; 3] {
    let j = path
        .partition_point(|(s, _)| *s <= t)
        .clamp(1, path.len() - 1);
    let ((t0, p), (t1, q)) = (path[j - 1], path[j]);
    let u = (t - t0) / (t1 - t0);
    std::array::from_fn(|i| p[i] + (q[i] - p[i]) * u)
}

/// The zero-shift figures, worked out here from the two telemetries: total RMS, total
/// max, per-axis RMS and max, the grid's sample count and span.
struct Expected {
    rms: f64,
    max: f64,
    axis_rms: [f64; 3],
    axis_max: [f64; 3],
    samples: usize,
    span: [f64; 2],
}

fn expected(a: &[(f64, [f64; 3])], b: &[(f64, [f64; 3])]) -> Expected {
    let t0 = a[0].0.max(b[0].0);
    let t1 = a[a.len() - 1].0.min(b[b.len() - 1].0);
    let (mut n, mut sum, mut max) = (0usize, 0.0, 0.0f64);
    let (mut axis_sum, mut axis_max) = ([0.0; 3], [0.0f64; 3]);
    loop {
        let t = t0 + n as f64 * 0.01;
        if t > t1 {
            break;
        }
        let (p, q) = (at(a, t), at(b, t));
        let e: [f64; 3] = std::array::from_fn(|i| p[i] - q[i]);
        let d2 = e.iter().map(|x| x * x).sum::<f64>();
        sum += d2;
        max = max.max(d2.sqrt());
        for i in 0..3 {
            axis_sum[i] += e[i] * e[i];
            axis_max[i] = axis_max[i].max(e[i].abs());
        }
        n += 1;
    }
    Expected {
        rms: (sum / n as f64).sqrt(),
        max,
        axis_rms: axis_sum.map(|s| (s / n as f64).sqrt()),
        axis_max,
        samples: n,
        span: [t0, t1],
    }
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number: {v}"))
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: answered {a}, worked out {b}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_flights_compare_by_the_figures_of_their_telemetry() {
    let (_d, s) = fresh(2).await;
    let stiff = fly(&s, &path_doc(Value::Null)).await;
    let soft = fly(&s, &path_doc(json!({"kp": [3, 3, 5]}))).await;
    let again = fly(&s, &path_doc(Value::Null)).await;

    // different gains: the paths differ, and the figures are the telemetry's
    let (code, c) = compare(&s, &stiff, &soft).await;
    assert_eq!(code, 200, "{c}");
    assert_eq!(c["flight_id"], stiff.as_str());
    assert_eq!(c["with"], soft.as_str());
    assert_eq!(c["flight_status"], "completed");
    assert_eq!(c["with_status"], "completed");
    let (pa, pb) = (path_of(&s, &stiff).await, path_of(&s, &soft).await);
    let want = expected(&pa, &pb);
    assert_eq!(c["samples"].as_u64(), Some(want.samples as u64), "{c}");
    assert_eq!(c["span_s"], json!(want.span));
    assert_eq!(c["flight_span_s"], json!([pa[0].0, pa[pa.len() - 1].0]));
    assert_eq!(c["with_span_s"], json!([pb[0].0, pb[pb.len() - 1].0]));
    assert_eq!(c["grid_step_s"], 0.01);
    close(num(&c, "position_rms_m"), want.rms, "position_rms_m");
    close(num(&c, "position_max_m"), want.max, "position_max_m");
    for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let fig = &c["per_axis"][axis];
        close(
            num(fig, "rms_m"),
            want.axis_rms[i],
            &format!("{axis}.rms_m"),
        );
        close(
            num(fig, "max_m"),
            want.axis_max[i],
            &format!("{axis}.max_m"),
        );
    }
    let rms = num(&c, "position_rms_m");
    assert!(rms > 0.005, "softer gains fly another path: {c}");
    assert!(rms <= num(&c, "position_max_m"));
    let max_at = num(&c, "max_at_s");
    assert!(max_at >= want.span[0] && max_at <= want.span[1], "{c}");
    // the delay is searched and reported beside the figures, which it does not change
    let delay = num(&c, "delay_s");
    assert!(delay.abs() <= 2.0, "{c}");
    let after = num(&c, "rms_after_delay_m");
    assert!(after <= rms, "{c}");
    assert!(c["samples_after_delay"].as_u64().expect("n") * 2 >= want.samples as u64);

    // swapped: the same figures, the delay negated
    let (code, r) = compare(&s, &soft, &stiff).await;
    assert_eq!(code, 200, "{r}");
    assert_eq!(num(&r, "delay_s"), -delay);
    assert_eq!(num(&r, "position_rms_m"), rms);
    assert_eq!(num(&r, "rms_after_delay_m"), after);
    assert_eq!(r["per_axis"], c["per_axis"]);

    // the same document flies the same path: nothing between them, and no delay
    let (code, same) = compare(&s, &stiff, &again).await;
    assert_eq!(code, 200, "{same}");
    for key in [
        "position_rms_m",
        "position_max_m",
        "delay_s",
        "rms_after_delay_m",
    ] {
        assert_eq!(num(&same, key), 0.0, "{key}: {same}");
    }
    let (code, itself) = compare(&s, &stiff, &stiff).await;
    assert_eq!(code, 200, "{itself}");
    assert_eq!(num(&itself, "position_max_m"), 0.0);
}

async fn import_csv(s: &TestServer, query: &str, csv: String) -> String {
    let r = s
        .client
        .post(s.url(&format!("/v1/recordings?{query}")))
        .header("content-type", "text/csv")
        .body(csv)
        .send()
        .await
        .expect("request");
    let code = r.status().as_u16();
    let body: Value = r.json().await.expect("json");
    assert_eq!(code, 201, "{body}");
    assert_eq!(body["source"], "recorded");
    body["id"].as_str().expect("id").to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_flight_compares_by_its_frames() {
    let (_d, s) = fresh(2).await;
    let flown = fly(&s, &path_doc(Value::Null)).await;
    let csv = s
        .get_text(&format!("/v1/flights/{flown}/telemetry?format=csv"))
        .await;
    // its own telemetry posted back: the same positions at the same times
    let recorded = import_csv(&s, &format!("flight_id={flown}"), csv.clone()).await;
    let (code, c) = compare(&s, &flown, &recorded).await;
    assert_eq!(code, 200, "{c}");
    assert!(num(&c, "position_max_m") < 1e-9, "{c}");
    assert_eq!(num(&c, "delay_s"), 0.0, "{c}");

    // the same log 0.3 s late: B lags A, a delay of -0.3 s, and nothing left after it
    let mut lines = csv.lines();
    let header = lines.next().expect("header");
    let shifted: Vec<String> = lines
        .map(|l| {
            let (t, rest) = l.split_once(',').expect("a row");
            format!("{},{rest}", t.parse::<f64>().expect("t") + 0.3)
        })
        .collect();
    let late = import_csv(
        &s,
        &format!("flight_id={flown}"),
        format!("{header}\n{}\n", shifted.join("\n")),
    )
    .await;
    let (code, c) = compare(&s, &flown, &late).await;
    assert_eq!(code, 200, "{c}");
    let delay = num(&c, "delay_s");
    assert!((delay + 0.3).abs() <= 0.01, "{c}");
    assert!(num(&c, "rms_after_delay_m") < 1e-3, "{c}");
    assert!(
        num(&c, "position_rms_m") > 0.05,
        "the lag is not hidden: {c}"
    );
    let (_, r) = compare(&s, &late, &flown).await;
    assert_eq!(num(&r, "delay_s"), -delay);

    // only the log's second half: compared over the time both cover
    let mut lines = csv.lines();
    let header = lines.next().expect("header");
    let late: Vec<&str> = lines
        .filter(|l| l.split(',').next().and_then(|t| t.parse::<f64>().ok()) >= Some(3.0))
        .collect();
    let late_csv = format!("{header}\n{}\n", late.join("\n"));
    let half = import_csv(&s, &format!("flight_id={flown}"), late_csv).await;
    let (code, c) = compare(&s, &flown, &half).await;
    assert_eq!(code, 200, "{c}");
    let span = &c["span_s"];
    assert!(span[0].as_f64().expect("t0") >= 3.0, "{c}");
    assert_eq!(span[1], c["flight_span_s"][1]);
    assert!(num(&c, "position_max_m") < 1e-9, "{c}");

    // a flight that ends (its time budget) before the recording begins: no common span
    let early = s
        .submit(&json!({
            "waypoints": [[0, 0, 1], [1.5, 0, 1], [1.5, 1.5, 1.5], [0, 1.5, 1]],
            "sim": {"realtime_factor": 0, "max_time_s": 1.0}
        }))
        .await;
    s.wait_status(&early, &["completed"], Duration::from_secs(60))
        .await;
    let (code, e) = compare(&s, &early, &half).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(
        error_shape(&e),
        ("invalid_combination".into(), Some("with".into()))
    );
    let msg = e["error"]["message"].as_str().expect("message");
    assert!(
        msg.contains(&early) && msg.contains(&half) && msg.contains("[0, 1]"),
        "both flights and spans named: {msg}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_route_refuses_what_it_cannot_compare() {
    let (_d, s) = fresh(1).await;
    let a = fly(&s, &path_doc(Value::Null)).await;

    for q in ["", "?with=", "?format=json&with=x"] {
        let (code, e) = s.get(&format!("/v1/flights/{a}/compare{q}")).await;
        let (c, field) = error_shape(&e);
        if q.contains("format") {
            assert_eq!((code, c.as_str()), (400, "invalid_parameter"), "{e}");
            assert_eq!(field.as_deref(), Some("format"));
        } else {
            assert_eq!((code, c.as_str()), (422, "invalid_value"), "{q}: {e}");
            assert_eq!(field.as_deref(), Some("with"), "{q}: {e}");
        }
    }
    let (code, e) = compare(&s, &a, "no-such-flight").await;
    assert_eq!(code, 404, "{e}");
    assert_eq!(error_shape(&e), ("not_found".into(), Some("with".into())));
    let (code, e) = compare(&s, "no-such-flight", &a).await;
    assert_eq!(code, 404, "{e}");
    assert_eq!(error_shape(&e), ("not_found".into(), Some("id".into())));

    // fewer than two common samples: a flight 5 ms long
    let blip = s
        .submit(&json!({
            "waypoints": [[0, 0, 1], [1, 0, 1]],
            "sim": {"realtime_factor": 0, "max_time_s": 0.005}
        }))
        .await;
    s.wait_status(&blip, &["completed"], Duration::from_secs(60))
        .await;
    let (code, e) = compare(&s, &a, &blip).await;
    assert_eq!(code, 422, "{e}");
    assert_eq!(
        error_shape(&e),
        ("invalid_combination".into(), Some("with".into()))
    );

    // the one worker flies a paced flight; the next waits in the queue without frames
    let running = s
        .submit(&json!({
            "waypoints": [[0, 0, 1], [3, 0, 1]],
            "sim": {"realtime_factor": 1.0, "settle_time_s": 5}
        }))
        .await;
    let queued = s.submit(&path_doc(Value::Null)).await;
    s.wait_status(&running, &["running"], Duration::from_secs(10))
        .await;
    let (code, e) = compare(&s, &a, &queued).await;
    assert_eq!(code, 409, "{e}");
    assert_eq!(error_shape(&e).0, "conflict");
    let msg = e["error"]["message"].as_str().expect("message");
    assert!(msg.contains(&queued) && msg.contains("queued"), "{msg}");
    // a running flight compares over its frames so far
    let t0 = std::time::Instant::now();
    loop {
        let (_, tel) = s.get(&format!("/v1/flights/{running}/telemetry")).await;
        if tel["count"].as_u64().unwrap_or(0) >= 30 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "no frames: {tel}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (code, c) = compare(&s, &a, &running).await;
    assert_eq!(code, 200, "{c}");
    assert_eq!(c["with_status"], "running");
    assert!(c["samples"].as_u64().expect("n") >= 2);
    // cancelled before it flew: no telemetry, ever
    let (code, _) = s
        .post(&format!("/v1/flights/{queued}/cancel"), &json!({}))
        .await;
    assert_eq!(code, 200);
    let (code, e) = compare(&s, &queued, &a).await;
    assert_eq!(code, 409, "{e}");
    let msg = e["error"]["message"].as_str().expect("message");
    assert!(
        msg.contains("cancelled") && msg.contains("no telemetry"),
        "{msg}"
    );
    let (code, _) = s
        .post(&format!("/v1/flights/{running}/cancel"), &json!({}))
        .await;
    assert!(code == 200 || code == 202);
    s.wait_status(
        &running,
        &["cancelled", "completed"],
        Duration::from_secs(10),
    )
    .await;
    s.server.shutdown().await;
}
