//! Recorded flights over HTTP: a simulated flight's own telemetry posted back as a
//! recording reads as the same flight; a log with a time offset is aligned; a log is
//! judged by a simulated flight's rules (its world included); a real Crazyflie log is read
//! through a column map; a Crazyflie SD-card log is read through the firmware's variable
//! names; bad and hostile logs are refused naming the column and the row (or the byte).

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
    // shorter than the plan: accepted, truncated
    let (code, rec) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.5,0,0,1\n".into(),
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    assert_eq!(rec["report"]["truncated"], true, "{rec}");
    assert_eq!(rec["report"]["flight_time_s"], 0.5, "{rec}");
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

/// The CSV of `frames` (from `GET .../telemetry`) with `t, x, y, z` only, each position
/// moved by `f`.
fn position_csv(frames: &[Value], f: impl Fn([f64; 3]) -> [f64; 3]) -> String {
    let mut out = String::from("t,x,y,z\n");
    for fr in frames {
        let p = f([0, 1, 2].map(|k| fr["position"][k].as_f64().expect("position")));
        let t = fr["t"].as_f64().expect("t");
        out.push_str(&format!("{t},{},{},{}\n", p[0], p[1], p[2]));
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_flight_is_judged_as_a_simulated_one_in_its_world() {
    let (_d, s) = fresh().await;
    // a wall at x = 3 with a window at y 1.4..2.6; the plan flies through the window
    let flight = json!({
        "waypoints": [[1, 2, 1], [5, 2, 1]],
        "world": {
            "bounds": {"extents": [0, 6, 0, 4, 0, 3]},
            "blocks": [
                {"extents": [2.9, 3.1, 0, 1.4, 0, 3]},
                {"extents": [2.9, 3.1, 2.6, 4, 0, 3]}
            ]
        },
        "sim": {"telemetry_rate_hz": 100, "settle_time_s": 0.5}
    });
    let id = s.submit(&flight).await;
    let sim = s
        .wait_status(&id, &["completed"], Duration::from_secs(60))
        .await;
    assert_eq!(sim["report"]["outcome"], "completed", "{sim}");
    let (_, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    let frames = tel["frames"].as_array().expect("frames").clone();
    let path = format!("/v1/recordings?flight_id={id}");
    // the same path a metre to the side goes through the wall's lower block
    let (code, rec) = post(
        &s,
        &path,
        "text/csv",
        position_csv(&frames, |p| [p[0], p[1] - 1.0, p[2]]),
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    let r = &rec["report"];
    assert_eq!(r["outcome"], "collided", "{r}");
    assert_eq!(r["collided"], true);
    assert_eq!(r["collision"]["block"], 0, "{r}");
    assert!(r["min_clearance_m"].as_f64() < Some(0.1), "{r}");
    // the path as flown keeps clear, and says by how much
    let (code, rec) = post(&s, &path, "text/csv", position_csv(&frames, |p| p)).await;
    assert_eq!(code, 201, "{rec}");
    assert_eq!(rec["report"]["outcome"], "completed", "{rec}");
    assert!(
        rec["report"]["min_clearance_m"].as_f64() > Some(0.4),
        "{rec}"
    );
    for k in ["physics_steps", "max_tilt_deg", "peak_thrust_n"] {
        assert_eq!(rec["report"][k], Value::Null, "{k}");
    }
    // 3.4 m above the plan: beyond the 2 m a simulated flight is held to
    let (code, rec) = post(
        &s,
        &path,
        "text/csv",
        position_csv(&frames, |p| [p[0], p[1], p[2] + 3.4]),
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    assert_eq!(rec["report"]["outcome"], "lost_control", "{rec}");
    assert_eq!(rec["report"]["reason"], "tracking", "{rec}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_and_odd_logs_are_refused_or_read_as_they_should() {
    let (_d, s) = fresh().await;
    let (_, plan) = s
        .post("/v1/plans", &json!({"waypoints": doc()["waypoints"]}))
        .await;
    let pid = plan["id"].as_str().expect("id");
    let path = format!("/v1/recordings?plan_id={pid}");
    let field = |e: &Value| e["error"]["field"].as_str().unwrap_or("").to_string();
    // a header of several megabytes: refused at once, on its length
    let started = std::time::Instant::now();
    let huge = format!("t,x,y,z,{}\n0,0,0,1,0\n", "col,".repeat(1_500_000));
    let (code, e) = post(&s, &path, "text/csv", huge).await;
    assert_eq!((code, field(&e).as_str()), (422, "header"), "{e}");
    assert!(started.elapsed() < Duration::from_secs(5));
    // a column named twice, in the header or as a JSON key
    let (code, e) = post(&s, &path, "text/csv", "t,x,y,z,y\n0,0,0,1,0\n".into()).await;
    assert_eq!((code, field(&e).as_str()), (422, "header.y"), "{e}");
    let body = format!(
        r#"{{"plan_id": "{pid}", "columns": {{"t": [0, 1], "x": [0, 0], "y": [0, 0], "z": [1, 1], "x": [5, 5]}}}}"#
    );
    let (code, e) = post(&s, "/v1/recordings", "application/json", body).await;
    assert_eq!((code, field(&e).as_str()), (422, "columns.x"), "{e}");
    // huge positions name their cell
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n0,0,0,1\n0.5,1e200,0,1\n".into(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (422, "rows[1].x"), "{e}");
    // an all-zero quaternion
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z,qx,qy,qz,qw\n0,0,0,1,0,0,0,0\n0.5,0,0,1,0,0,0,1\n".into(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (422, "rows[0].qw"), "{e}");
    // a log wholly after the plan, and one wholly before at negative times
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n1000,0,0,1\n1001,0,0,1\n".into(),
    )
    .await;
    assert_eq!(code, 422, "{e}");
    assert!(e["error"]["message"].as_str().expect("m").contains("after"));
    let (code, e) = post(
        &s,
        &path,
        "text/csv",
        "t,x,y,z\n-30,0,0,1\n-29,0,0,1\n".into(),
    )
    .await;
    assert_eq!(code, 422, "{e}");
    let m = e["error"]["message"].as_str().expect("m");
    assert!(!m.contains("inf"), "{m}");
    assert!(m.contains("-29.000"), "{m}");
    // a spreadsheet's byte-order mark and CRLF line ends
    let (code, rec) = post(
        &s,
        &path,
        "text/csv",
        "\u{feff}t,x,y,z\r\n0,0,0,1\r\n0.5,0.1,0,1\r\n".into(),
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    // noise is not aligned to anything
    let mut noise = String::from("t,x,y,z\n");
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..30_000 {
        let (x, y, z) = (2.0 * next(), 2.0 * next(), 1.0 + 0.5 * next());
        noise.push_str(&format!("{},{x},{y},{z}\n", i as f64 * 2e-3));
    }
    let (code, e) = post(&s, &format!("{path}&align=auto"), "text/csv", noise).await;
    assert_eq!((code, field(&e).as_str()), (422, "align"), "{e}");
    // a bad map or angle unit
    let (code, e) = post(
        &s,
        &format!("{path}&map=height:pz"),
        "text/csv",
        "t\n".into(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (422, "map.height"), "{e}");
    let (code, e) = post(
        &s,
        &format!("{path}&angle_unit=grad"),
        "text/csv",
        "t\n".into(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (400, "angle_unit"), "{e}");
    s.server.shutdown().await;
}

/// The first 6 s of a real Crazyflie 2.1 flight (NanoBench, BSD-3; see
/// tests/data/nanobench/README.md): on the floor, a take-off to 1 m, the start of a
/// figure-8.
const NANOBENCH: &str = include_str!("data/nanobench/B3_figure8_medium_rep2_pid_first6s.csv");

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_real_crazyflie_log_is_read_through_a_column_map() {
    let (_d, s) = fresh().await;
    // the take-off the log's own setpoints describe: from the floor to 1 m
    let take_off = json!({"waypoints": [[0.0148, 0.0062, 0.0545], [0.0148, 0.0062, 1.0]]});
    let (code, plan) = s.post("/v1/plans", &take_off).await;
    assert_eq!(code, 201, "{plan}");
    let pid = plan["id"].as_str().expect("id");
    let map = "x:px,y:py,z:pz,m1:motor_motor_m1,m2:motor_motor_m2,m3:motor_motor_m3,\
               m4:motor_motor_m4,battery_voltage_v:pwr_pm_vbat";
    let path = format!("/v1/recordings?plan_id={pid}&align=auto&angle_unit=deg&map={map}");
    let (code, rec) = post(&s, &path, "text/csv", NANOBENCH.into()).await;
    assert_eq!(code, 201, "{rec}");
    let r = &rec["report"];
    assert_eq!(r["physics_steps"], Value::Null);
    // the log's Unix time is aligned to the take-off, which starts about 2 s in
    let t0: f64 = NANOBENCH
        .lines()
        .nth(1)
        .expect("row")
        .split(',')
        .next()
        .expect("t")
        .parse()
        .expect("t");
    let offset = rec["align_offset_s"].as_f64().expect("offset") - t0;
    assert!(
        (1.5..4.0).contains(&offset),
        "take-off found {offset} s into the log"
    );
    // the real vehicle lags its setpoint and overshoots, but flies the take-off
    assert!(r["position_rms_error_m"].as_f64() < Some(0.25), "{r}");
    assert_eq!(r["outcome"], "completed", "{r}");
    // thrust through the PWM map: about the vehicle's weight, tens of grams
    let thrust = r["peak_thrust_n"].as_f64().expect("thrust");
    assert!((0.3..0.7).contains(&thrust), "{thrust} N");
    // the battery column: its lowest voltage under the take-off's load
    let vmin = r["battery_min_voltage_v"].as_f64().expect("battery");
    assert!((2.8..3.4).contains(&vmin), "{vmin} V");
    assert!(r["max_tilt_deg"].as_f64() < Some(20.0), "{r}");
    // the same log as JSON columns, the map in the body
    let header: Vec<&str> = NANOBENCH
        .lines()
        .next()
        .expect("header")
        .split(',')
        .collect();
    let mut cols = serde_json::Map::new();
    for name in ["t", "px", "py", "pz"] {
        let k = header.iter().position(|h| *h == name).expect("column");
        let v: Vec<f64> = NANOBENCH
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(k).expect("cell").parse().expect("number"))
            .collect();
        cols.insert(name.to_string(), json!(v));
    }
    let body = json!({
        "plan_id": pid,
        "columns": cols,
        "map": {"x": "px", "y": "py", "z": "pz"},
        "align": "auto"
    });
    let (code, again) = s.post("/v1/recordings", &body).await;
    assert_eq!(code, 201, "{again}");
    assert_eq!(again["align_offset_s"], rec["align_offset_s"]);
    // `map` is optional, so null is no map, as the schema says: the columns are then
    // read by their own names, and px is not x
    let mut unmapped = body.clone();
    unmapped["map"] = Value::Null;
    let (code, e) = s.post("/v1/recordings", &unmapped).await;
    assert_eq!(code, 422, "{e}");
    assert_ne!(e["error"]["field"], "map", "{e}");
    assert_eq!(again["report"]["peak_thrust_n"], Value::Null);
    // without alignment the log's Unix time lies wholly after the plan
    let (code, e) = post(
        &s,
        &format!("/v1/recordings?plan_id={pid}&map=x:px,y:py,z:pz"),
        "text/csv",
        NANOBENCH.into(),
    )
    .await;
    assert_eq!(code, 422, "{e}");
    assert!(
        e["error"]["message"]
            .as_str()
            .expect("m")
            .contains("after the plan's end")
    );
    s.server.shutdown().await;
}

/// The CRC-32 of IEEE 802.3, bit by bit, as zlib computes it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// `frames` (from `GET .../telemetry`) as the Crazyflie's SD-card deck would log them,
/// version 2: a `fixedFrequency` event of the state estimate's position and velocity,
/// the stabilizer's attitude in degrees with the firmware's inverted (legacy) pitch, a
/// battery voltage, the controller's target and a radio variable; and an `estTDOA`
/// event trigger between them. Timestamps are microseconds since start-up, `boot_s`
/// before the trajectory's 0.
fn sd_card_log(frames: &[Value], boot_s: f64) -> Vec<u8> {
    let ff: &[&str] = &[
        "stateEstimate.x(f)",
        "stateEstimate.y(f)",
        "stateEstimate.z(f)",
        "stateEstimate.vx(f)",
        "stateEstimate.vy(f)",
        "stateEstimate.vz(f)",
        "stabilizer.roll(f)",
        "stabilizer.pitch(f)",
        "stabilizer.yaw(f)",
        "pm.vbat(f)",
        "ctrltarget.x(f)",
        "ctrltarget.y(f)",
        "ctrltarget.z(f)",
        "ctrltarget.yaw(f)",
        "radio.rssi(B)",
    ];
    let mut b = vec![0xBC];
    b.extend(2u16.to_le_bytes());
    b.extend(2u16.to_le_bytes());
    for (id, name, vars) in [
        (0xFFFFu16, "fixedFrequency", ff),
        (4, "estTDOA", &["idA(B)", "distanceDiff(f)"][..]),
    ] {
        b.extend(id.to_le_bytes());
        b.extend(name.as_bytes());
        b.push(0);
        b.extend((vars.len() as u16).to_le_bytes());
        for v in vars {
            b.extend(v.as_bytes());
            b.push(0);
        }
    }
    let num = |v: &Value| v.as_f64().expect("number");
    for (k, f) in frames.iter().enumerate() {
        let t = num(&f["t"]);
        let stamp = ((t + boot_s) * 1e6).round() as u64;
        let e = [0, 1, 2].map(|i| num(&f["euler"][i]).to_degrees());
        let mut values: Vec<f64> = Vec::new();
        values.extend([0, 1, 2].map(|i| num(&f["position"][i])));
        values.extend([0, 1, 2].map(|i| num(&f["velocity"][i])));
        values.extend([e[0], -e[1], e[2]]);
        values.push(4.1 - 0.01 * t);
        values.extend([0, 1, 2].map(|i| num(&f["desired"]["position"][i])));
        values.push(num(&f["desired"]["yaw"]).to_degrees());
        b.extend(0xFFFFu16.to_le_bytes());
        b.extend(stamp.to_le_bytes());
        for v in values {
            b.extend((v as f32).to_le_bytes());
        }
        b.push(200);
        if k % 7 == 3 {
            b.extend(4u16.to_le_bytes());
            b.extend((stamp + 1).to_le_bytes());
            b.push(2);
            b.extend(0.25f32.to_le_bytes());
        }
    }
    let crc = crc32(&b);
    b.extend(crc.to_le_bytes());
    b
}

async fn post_bytes(s: &TestServer, path: &str, body: Vec<u8>) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(path))
        .header("content-type", "application/octet-stream")
        .body(body)
        .send()
        .await
        .expect("request");
    let code = r.status().as_u16();
    (code, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crazyflie_sd_card_log_is_read_as_the_flight_it_logged() {
    let (_d, s) = fresh().await;
    let field = |e: &Value| e["error"]["field"].as_str().unwrap_or("").to_string();
    let id = s.submit(&doc()).await;
    let sim = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let (_, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    let frames = tel["frames"].as_array().expect("frames");
    let log = sd_card_log(frames, 0.0);
    let (code, rec) = post_bytes(&s, &format!("/v1/recordings?flight_id={id}"), log.clone()).await;
    assert_eq!(code, 201, "{rec}");
    assert_eq!(rec["source"], "recorded");
    let (r, m) = (&rec["report"], &sim["report"]);
    for (k, tol) in [
        ("distance_flown_m", 2e-3),
        ("position_rms_error_m", 1e-3),
        ("position_max_error_m", 1e-3),
        ("waypoint_max_miss_m", 5e-3),
        ("max_tilt_deg", 1e-3),
        ("flight_time_s", 1e-6),
    ] {
        let (a, b) = (r[k].as_f64().expect(k), m[k].as_f64().expect(k));
        assert!((a - b).abs() <= tol, "{k}: recorded {a}, simulated {b}");
    }
    assert_eq!(r["outcome"], m["outcome"]);
    // the battery variable, 4.1 V falling 10 mV a second
    let last_t = frames.last().expect("frame")["t"].as_f64().expect("t");
    let vmin = r["battery_min_voltage_v"].as_f64().expect("battery");
    assert!((vmin - (4.1 - 0.01 * last_t)).abs() < 1e-5, "{vmin}");
    // the stored flight reads back with the attitude flown: the pitch the firmware logs
    // inverted is the simulated flight's pitch again
    let rid = rec["id"].as_str().expect("id");
    let (code, again) = s.get(&format!("/v1/flights/{rid}")).await;
    assert_eq!((code, &again["source"]), (200, &json!("recorded")));
    let (code, rtel) = s.get(&format!("/v1/flights/{rid}/telemetry")).await;
    assert_eq!(code, 200);
    let rframes = rtel["frames"].as_array().expect("frames");
    assert_eq!(rframes.len(), frames.len());
    let mut steepest = 0.0f64;
    for (a, b) in rframes.iter().zip(frames) {
        // the log's clock counts microseconds
        let (ta, tb) = (a["t"].as_f64().expect("t"), b["t"].as_f64().expect("t"));
        assert!((ta - tb).abs() < 1e-9, "{ta} vs {tb}");
        for k in 0..3 {
            let (x, y) = (
                a["euler"][k].as_f64().expect("euler"),
                b["euler"][k].as_f64().expect("euler"),
            );
            assert!(
                (x - y).abs() < 1e-5,
                "euler[{k}] at t={}: {x} vs {y}",
                a["t"]
            );
        }
        steepest = steepest.max(b["euler"][1].as_f64().expect("pitch").abs());
    }
    assert!(steepest > 0.02, "the flight pitches ({steepest} rad)");

    // the firmware's clock starts at power-on: aligned to the plan automatically
    let booted = sd_card_log(frames, 12.5);
    let (code, rec) = post_bytes(
        &s,
        &format!("/v1/recordings?flight_id={id}&align=auto"),
        booted.clone(),
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    let found = rec["align_offset_s"].as_f64().expect("offset");
    assert!((found - 12.5).abs() <= 0.005, "offset {found}");
    // the event trigger is read when named, and has no position
    let (code, e) = post_bytes(
        &s,
        &format!("/v1/recordings?flight_id={id}&event=estTDOA"),
        booted.clone(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (422, "x"), "{e}");
    // a map names other variables: the controller's target as the position
    let (code, rec) = post_bytes(
        &s,
        &format!("/v1/recordings?flight_id={id}&map=x:ctrltarget.x,y:ctrltarget.y,z:ctrltarget.z"),
        log,
    )
    .await;
    assert_eq!(code, 201, "{rec}");
    // the target is the reference (sampled at the control updates): far closer to it
    // than the flight
    let (target, flown) = (
        rec["report"]["position_rms_error_m"].as_f64().expect("rms"),
        sim["report"]["position_rms_error_m"].as_f64().expect("rms"),
    );
    assert!(target < 2e-3 && target < flown / 4.0, "{target} vs {flown}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_sd_card_log_is_refused_naming_its_byte() {
    let (_d, s) = fresh().await;
    let field = |e: &Value| e["error"]["field"].as_str().unwrap_or("").to_string();
    let (_, plan) = s
        .post("/v1/plans", &json!({"waypoints": doc()["waypoints"]}))
        .await;
    let pid = plan["id"].as_str().expect("id");
    let path = format!("/v1/recordings?plan_id={pid}");
    let frames: Vec<Value> = (0..50)
        .map(|k| {
            let t = k as f64 * 0.01;
            json!({
                "t": t, "position": [0, 0, 1], "velocity": [0, 0, 0], "euler": [0, 0, 0],
                "desired": {"position": [0, 0, 1], "yaw": 0}
            })
        })
        .collect();
    let good = sd_card_log(&frames, 0.0);
    let n = good.len();
    let (code, rec) = post_bytes(&s, &path, good.clone()).await;
    assert_eq!(code, 201, "{rec}");
    // one bit flipped in a sample: the CRC no longer matches
    let mut damaged = good.clone();
    damaged[n / 2] ^= 0x01;
    let (code, e) = post_bytes(&s, &path, damaged).await;
    assert_eq!(
        (code, field(&e).as_str()),
        (422, format!("bytes[{}]", n - 4).as_str()),
        "{e}"
    );
    assert_eq!(e["error"]["code"], "invalid_combination");
    assert!(
        e["error"]["message"].as_str().expect("m").contains("CRC"),
        "{e}"
    );
    // a CSV sent as a binary log, and a log cut short as a dying battery leaves it
    let (code, e) = post_bytes(&s, &path, b"t,x,y,z\n0,0,0,1\n".to_vec()).await;
    assert_eq!((code, field(&e).as_str()), (422, "bytes[0]"), "{e}");
    let (code, e) = post_bytes(&s, &path, good[..n - 100].to_vec()).await;
    assert_eq!(
        (code, field(&e).as_str()),
        (422, format!("bytes[{}]", n - 104).as_str()),
        "{e}"
    );
    // an unknown event, and an event named for a body that has none
    let (code, e) = post_bytes(&s, &format!("{path}&event=nope"), good).await;
    assert_eq!((code, field(&e).as_str()), (422, "event"), "{e}");
    let (code, e) = post(
        &s,
        &format!("{path}&event=fixedFrequency"),
        "text/csv",
        "t,x,y,z\n0,0,0,1\n1,0,0,1\n".into(),
    )
    .await;
    assert_eq!((code, field(&e).as_str()), (422, "event"), "{e}");
    s.server.shutdown().await;
}
