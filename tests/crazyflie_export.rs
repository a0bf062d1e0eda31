//! The Crazyflie export over HTTP and the CLI: the same bytes from both, the headers
//! that say whether the plan fits, and `unsupported_degree` for degrees the firmware
//! cannot store.

mod common;

use common::*;
use serde_json::{Value, json};
use std::process::Command;

fn doc(degree: u32) -> Value {
    json!({"waypoints": [[0,0,0.5],[1,0,1],[1,1,1],[0,1,0.5]], "planner": {"degree": degree}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_exports_as_the_cli_writes_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    let (code, plan) = s.post("/v1/plans", &doc(7)).await;
    assert_eq!(code, 201, "{plan}");
    let id = plan["id"].as_str().expect("id");
    let pieces = plan["segment_times"].as_array().expect("segments").len();

    let r = s
        .client
        .get(s.url(&format!("/v1/plans/{id}/export?format=crazyflie")))
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/octet-stream");
    assert_eq!(r.headers()["crazyflie-pieces"], pieces.to_string().as_str());
    assert_eq!(r.headers()["crazyflie-fits"], "true");
    let bytes = r.bytes().await.expect("body").to_vec();
    assert_eq!(bytes.len(), 132 * pieces);
    // the first piece's duration is its 33rd float
    let d = f32::from_le_bytes(bytes[128..132].try_into().expect("four bytes"));
    let t0 = plan["segment_times"][0].as_f64().expect("time") as f32;
    assert_eq!(d, t0);
    // its x^0 coefficient is the first waypoint's x
    let x0 = f32::from_le_bytes(bytes[0..4].try_into().expect("four bytes"));
    assert_eq!(x0, 0.0);

    let csv = s
        .get_text(&format!("/v1/plans/{id}/export?format=crazyswarm-csv"))
        .await;
    let mut lines = csv.lines();
    let header = lines.next().expect("header");
    assert!(header.starts_with("duration,x^0,x^1"), "{header}");
    assert!(header.ends_with("yaw^6,yaw^7"), "{header}");
    assert_eq!(lines.count(), pieces);

    let (code, summary) = s
        .get(&format!("/v1/plans/{id}/export?format=summary"))
        .await;
    assert_eq!(code, 200, "{summary}");
    assert_eq!(summary["pieces"], pieces);
    assert_eq!(summary["fits"], true);
    assert!(summary["max_position_error_m"].as_f64().expect("error") < 1e-4);

    // the CLI writes the same image for the same document
    let file = dir.path().join("plan.bin");
    let input = dir.path().join("plan.json");
    std::fs::write(&input, doc(7).to_string()).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args([
            "plan",
            input.to_str().expect("utf-8"),
            "--export",
            "crazyflie",
            "--out",
        ])
        .arg(&file)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read(&file).expect("read"), bytes);

    // degree 9 cannot be stored by the firmware
    let (code, plan9) = s.post("/v1/plans", &doc(9)).await;
    assert_eq!(code, 201);
    let id9 = plan9["id"].as_str().expect("id");
    let (code, err) = s
        .get(&format!("/v1/plans/{id9}/export?format=crazyflie"))
        .await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["code"], "unsupported_degree");
    assert_eq!(err["error"]["field"], "planner.degree");
    std::fs::write(&input, doc(9).to_string()).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args([
            "plan",
            input.to_str().expect("utf-8"),
            "--export",
            "crazyswarm-csv",
            "--out",
        ])
        .arg(dir.path().join("x.csv"))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("planner.degree"));

    // an unknown format is a bad parameter; an unknown plan is 404
    let (code, _) = s.get(&format!("/v1/plans/{id}/export?format=pdf")).await;
    assert_eq!(code, 400);
    let (code, _) = s.get("/v1/plans/nope/export?format=crazyflie").await;
    assert_eq!(code, 404);
    s.server.shutdown().await;
}
