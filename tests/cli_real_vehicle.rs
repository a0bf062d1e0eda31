//! `quadflight fly --setpoints` / `--crazyswarm-csv` and `quadflight twin` on the committed
//! NanoBench excerpt, and their clean failures.

use std::process::{Command, Output};

fn quadflight(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn data(path: &str) -> String {
    format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))
}

fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("json")
}

#[test]
fn fly_takes_a_setpoint_file_and_a_crazyswarm_csv() {
    let dir = tempfile::tempdir().expect("dir");
    let doc = dir.path().join("doc.json");
    std::fs::write(
        &doc,
        r#"{"vehicle": {"preset": "crazyflie-2.1"}, "controller": {"kind": "mellinger"},
            "sim": {"initial_state": {"position": [0, 0, 1]}, "settle_time_s": 1}}"#,
    )
    .expect("write");
    let sp = dir.path().join("sp.csv");
    let mut text = String::from("t,x,y,z,yaw\n");
    for k in 0..=200 {
        let t = f64::from(k) / 100.0;
        let x = if t < 0.5 { 0.0 } else { 0.2 };
        text.push_str(&format!("{t},{x},0,1,{}\n", if t < 0.5 { 0 } else { 10 }));
    }
    std::fs::write(&sp, text).expect("write");
    let doc_s = doc.to_str().expect("path");
    let sp_s = sp.to_str().expect("path");
    let r = json(&quadflight(&[
        "fly",
        doc_s,
        "--setpoints",
        sp_s,
        "--yaw-unit",
        "deg",
    ]));
    assert_eq!(r["outcome"], "completed", "{r}");
    assert!(r["waypoint_max_miss_m"].is_null(), "{r}");
    assert!(r["final_position_error_m"].as_f64() < Some(0.05), "{r}");
    // a plan exported as Crazyswarm CSV flies back
    let plan_doc = dir.path().join("plan.json");
    std::fs::write(
        &plan_doc,
        r#"{"waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1.2]], "planner": {"degree": 7}}"#,
    )
    .expect("write");
    let csv = dir.path().join("traj.csv");
    let out = quadflight(&[
        "plan",
        plan_doc.to_str().expect("path"),
        "--export",
        "crazyswarm-csv",
        "--out",
        csv.to_str().expect("path"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, "{}").expect("write");
    let r = json(&quadflight(&[
        "fly",
        empty.to_str().expect("path"),
        "--crazyswarm-csv",
        csv.to_str().expect("path"),
        "--time-scale",
        "1.5",
    ]));
    assert_eq!(r["outcome"], "completed", "{r}");
    assert!(r["planned_peak_thrust_n"].as_f64().is_some(), "{r}");
    // a bad setpoint file exits 2 naming the cell
    std::fs::write(&sp, "t,x,y,z\n0,0,0,1\n0.01,zero,0,1\n").expect("write");
    let out = quadflight(&["fly", doc_s, "--setpoints", sp_s]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("setpoints.line[3].x"), "{err}");
}

#[test]
fn twin_flies_a_real_logs_setpoints_and_prints_the_gap() {
    let log = data("tests/data/nanobench/B3_figure8_medium_rep2_pid_first6s.csv");
    let map = data("examples/real/nanobench-map.json");
    let dir = tempfile::tempdir().expect("dir");
    let tel = dir.path().join("twin.csv");
    let out = quadflight(&[
        "twin",
        &log,
        "--controller",
        "pid",
        "--map",
        &map,
        "--window",
        "0.5,5.5",
        "--telemetry",
        tel.to_str().expect("path"),
    ]);
    let r = json(&out);
    let c = &r["comparison"];
    let twin = c["position_rms_m"].as_f64().expect("rms");
    let setpoint = c["real_vs_setpoint_rms_m"].as_f64().expect("rms");
    assert!(twin < 0.75 * setpoint, "{c}");
    assert_eq!(c["window_s"][0], 0.5);
    assert!(
        r["document"]["reference"].is_null(),
        "the stream is left out"
    );
    assert_eq!(
        r["document"]["sim"]["ground"], true,
        "the log starts on the floor"
    );
    let frames = std::fs::read_to_string(&tel).expect("telemetry");
    assert!(frames.lines().count() > 300);
    // a log without setpoints is input that is wrong: exit 2, naming the column
    let out = quadflight(&["twin", &log, "--controller", "pid"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("x"), "{err}");
}
