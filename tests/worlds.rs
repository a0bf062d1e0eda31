//! Worlds end to end: every example world flown from its start to its goal over HTTP and
//! through the CLI, stored worlds and their lifecycle, flights that hit something, and
//! the errors a map or a route can give.

mod common;

use common::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The collision sphere's default radius (m).
const RADIUS: f64 = 0.1;
/// The plan's certification slack (m): "safe" keeps the margin less this.
const SLACK: f64 = 1e-3;

fn example(name: &str) -> (PathBuf, Value) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/worlds")
        .join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path).expect("example world");
    (path, serde_json::from_str(&text).expect("json"))
}

const EXAMPLES: [&str; 4] = ["maze", "forest", "window", "ceiling"];

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    (dir, s)
}

fn margin_of(world: &Value) -> f64 {
    world["margin"].as_f64().unwrap_or(0.25)
}

fn dist(a: &Value, b: &Value) -> f64 {
    (0..3)
        .map(|i| a[i].as_f64().expect("x") - b[i].as_f64().expect("x"))
        .map(|d| d * d)
        .sum::<f64>()
        .sqrt()
}

/// A flight's report checked as a safe flight to the goal.
fn assert_reached(name: &str, report: &Value) {
    assert_eq!(report["outcome"], "completed", "{name}: {report}");
    assert_eq!(report["collided"], false, "{name}: {report}");
    assert!(report["collision"].is_null(), "{name}: {report}");
    assert_eq!(report["stopped_at_goal"], true, "{name}: {report}");
    let c = report["min_clearance_m"].as_f64().expect("clearance");
    assert!(c >= RADIUS, "{name}: flown clearance {c}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_example_world_flies_from_start_to_goal_over_http() {
    let (_d, s) = fresh().await;
    for name in EXAMPLES {
        let (_, world) = example(name);
        let margin = margin_of(&world);
        let (code, plan) = s.post("/v1/plans", &json!({"world": world})).await;
        assert_eq!(code, 201, "{name}: {plan}");
        assert_eq!(plan["safe"], true, "{name}");
        let clearance = plan["min_clearance_m"].as_f64().expect("clearance");
        assert!(
            clearance >= margin - SLACK,
            "{name}: {clearance} < {margin}"
        );
        let route = &plan["route"];
        let points = route["points"].as_array().expect("route points");
        assert!(dist(&points[0], &world["start"]) < 1e-9, "{name}");
        assert!(
            dist(&points[points.len() - 1], &world["goal"]) < 1e-9,
            "{name}"
        );
        assert!(
            route["shortened_length_m"].as_f64() <= route["length_m"].as_f64(),
            "{name}: {route}"
        );
        // the straight line is blocked in every example but the ceiling
        if name != "ceiling" {
            assert!(route["expanded"].as_u64() > Some(0), "{name}: {route}");
        }
        let id = s
            .submit(&json!({"plan_id": plan["id"], "name": name}))
            .await;
        let done = s
            .wait_status(&id, &["completed", "failed"], Duration::from_secs(120))
            .await;
        assert_reached(name, &done["report"]);
        let goal = &world["goal"];
        let last = plan["waypoints"]
            .as_array()
            .expect("waypoints")
            .last()
            .cloned();
        assert!(dist(&last.expect("last"), goal) < 1e-9, "{name}");
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stored_world_is_flown_by_id_and_kept_while_in_use() {
    let (_d, s) = fresh().await;
    let (_, maze) = example("maze");
    // a course's file with keys quadflight ignores is stored as it is, less those keys
    let mut course = maze.clone();
    course["expected_path_length"] = json!(17.8);
    course["algorithms"] = json!(["astar", "dijkstra"]);
    let r = s
        .client
        .post(s.url("/v1/worlds?name=maze"))
        .json(&course)
        .send()
        .await
        .expect("post");
    assert_eq!(r.status(), 201);
    let location = r.headers()["location"]
        .to_str()
        .expect("location")
        .to_string();
    let stored: Value = r.json().await.expect("json");
    let id = stored["id"].as_str().expect("id").to_string();
    assert_eq!(location, format!("/v1/worlds/{id}"));
    assert_eq!(stored["name"], "maze");
    assert_eq!(stored["summary"]["blocks"], 4);
    assert!(stored["world"].get("expected_path_length").is_none());
    let (code, list) = s.get("/v1/worlds").await;
    assert_eq!(code, 200);
    assert_eq!(list["items"][0]["id"], id.as_str());
    assert!(
        list["items"][0].get("world").is_none(),
        "listings leave documents out"
    );
    let (code, one) = s.get(&format!("/v1/worlds/{id}")).await;
    assert_eq!(code, 200);
    let extents = |w: &Value| -> Vec<Vec<f64>> {
        w["blocks"]
            .as_array()
            .expect("blocks")
            .iter()
            .map(|b| {
                b["extents"]
                    .as_array()
                    .expect("extents")
                    .iter()
                    .filter_map(Value::as_f64)
                    .collect()
            })
            .collect()
    };
    assert_eq!(extents(&one["world"]), extents(&maze));

    // a paced flight in it holds the world
    let flight = json!({"world_id": id, "sim": {"realtime_factor": 1.0}});
    let fid = s.submit(&flight).await;
    let r = s
        .client
        .delete(s.url(&format!("/v1/worlds/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 409);
    let (_, cancelled) = s
        .post(&format!("/v1/flights/{fid}/cancel"), &json!({}))
        .await;
    assert!(cancelled["status"].is_string(), "{cancelled}");
    s.wait_status(
        &fid,
        &["cancelled", "completed", "failed"],
        Duration::from_secs(30),
    )
    .await;
    // an unpaced one flies to the goal
    let fid = s.submit(&json!({"world_id": id})).await;
    let done = s
        .wait_status(&fid, &["completed", "failed"], Duration::from_secs(120))
        .await;
    assert_reached("maze by id", &done["report"]);
    let r = s
        .client
        .delete(s.url(&format!("/v1/worlds/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(r.status(), 204);
    let (code, _) = s.get(&format!("/v1/worlds/{id}")).await;
    assert_eq!(code, 404);
    // the finished flight keeps its world id, and a copy of the world: its plan and
    // telemetry export outlive the world
    let (_, rec) = s.get(&format!("/v1/flights/{fid}")).await;
    assert_eq!(rec["request"]["world_id"], id.as_str(), "{rec}");
    assert_eq!(extents(&rec["request"]["world"]), extents(&maze));
    let r = s
        .client
        .get(s.url(&format!("/v1/flights/{fid}/telemetry?format=mcap")))
        .send()
        .await
        .expect("mcap");
    assert_eq!(r.status(), 200, "{:?}", r.text().await);
    let (code, err) = s.post("/v1/flights", &json!({"world_id": id})).await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["code"], "not_found");
    assert_eq!(err["error"]["field"], "world_id");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn waypoints_through_a_wall_collide_with_that_wall() {
    let (_d, s) = fresh().await;
    let (_, window) = example("window");
    // straight through the frame's lower-left post, blocks[0]
    let doc = json!({
        "world": window,
        "waypoints": [[0.8, 0.6, 1.5], [5.2, 0.6, 1.5]],
        "route": {"allow_unsafe": true},
    });
    let (code, plan) = s.post("/v1/plans", &doc).await;
    assert_eq!(code, 201, "{plan}");
    assert_eq!(plan["safe"], false);
    assert_eq!(plan["unsafe_segment"]["block"], 0, "{plan}");
    let id = s.submit(&doc).await;
    let done = s
        .wait_status(&id, &["completed", "failed"], Duration::from_secs(60))
        .await;
    let r = &done["report"];
    assert_eq!(r["outcome"], "collided", "{r}");
    assert_eq!(r["collided"], true);
    assert_eq!(r["collision"]["block"], 0, "{r}");
    let x = r["collision"]["point"][0].as_f64().expect("x");
    // the post's face is at x = 2.9: contact when the sphere's edge reaches it
    assert!((x - (2.9 - RADIUS)).abs() < 0.01, "contact at x = {x}");
    let t = r["collision"]["time_s"].as_f64().expect("t");
    assert!(
        (r["sim_time_s"].as_f64().expect("t") - t).abs() < 1e-9,
        "ends there"
    );
    assert!(r["min_clearance_m"].as_f64() < Some(RADIUS), "{r}");
    // without allow_unsafe the same waypoints are refused before flying
    let mut strict = doc.clone();
    strict.as_object_mut().expect("object").remove("route");
    let (code, err) = s.post("/v1/flights", &strict).await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["code"], "unsafe_trajectory", "{err}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn maps_and_routes_that_cannot_work_say_why() {
    let (_d, s) = fresh().await;
    let (_, maze) = example("maze");
    // the goal inside a block
    let mut inside = maze.clone();
    inside["goal"] = json!([2.15, 1.0, 1.0]);
    let (code, err) = s.post("/v1/plans", &json!({"world": inside})).await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["code"], "no_route");
    assert_eq!(err["error"]["field"], "goal");
    assert!(
        err["error"]["message"]
            .as_str()
            .expect("m")
            .contains("blocks[0]"),
        "{err}"
    );
    // the start outside the bounds
    let (code, err) = s
        .post("/v1/plans", &json!({"world": maze, "start": [-1, 1, 1]}))
        .await;
    assert_eq!(
        (code, err["error"]["code"].as_str()),
        (422, Some("no_route"))
    );
    assert_eq!(err["error"]["field"], "start");
    // a goal walled in: no path at this margin
    let mut walled = maze.clone();
    let boxes = walled["blocks"].as_array_mut().expect("blocks");
    boxes.push(json!({"extents": [8.6, 8.8, 0, 2.5, 0, 3]}));
    boxes.push(json!({"extents": [8.6, 10, 2.2, 2.5, 0, 3]}));
    let (code, err) = s.post("/v1/plans", &json!({"world": walled})).await;
    assert_eq!(
        (code, err["error"]["code"].as_str()),
        (422, Some("no_route")),
        "{err}"
    );
    assert_eq!(err["error"]["field"], "route");
    // an inverted block is named, not guessed
    let mut inverted = maze.clone();
    inverted["blocks"][1]["extents"] = json!([4.8, 4.5, 1.8, 6, 0, 3]);
    for path in ["/v1/plans", "/v1/worlds"] {
        let body = if path == "/v1/worlds" {
            inverted.clone()
        } else {
            json!({"world": inverted})
        };
        let (code, err) = s.post(path, &body).await;
        assert_eq!(code, 422, "{path}: {err}");
        assert_eq!(err["error"]["code"], "invalid_combination", "{path}");
        let want = if path == "/v1/worlds" {
            "blocks[1].extents"
        } else {
            "world.blocks[1].extents"
        };
        assert_eq!(err["error"]["field"], want, "{path}");
    }
    // too fine a grid for the bounds
    let (code, err) = s
        .post(
            "/v1/plans",
            &json!({"world": maze, "route": {"resolution": 0.005}}),
        )
        .await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["field"], "route.resolution");
    // start and goal without a world
    let (code, err) = s
        .post("/v1/plans", &json!({"start": [0, 0, 1], "goal": [1, 0, 1]}))
        .await;
    assert_eq!(code, 422, "{err}");
    assert_eq!(err["error"]["field"], "start");
    s.server.shutdown().await;
}

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args(args)
        .output()
        .expect("run quadflight")
}

#[test]
fn the_cli_flies_a_map_file_as_it_is_and_beside_waypoints() {
    for name in EXAMPLES {
        let (path, world) = example(name);
        let path = path.to_str().expect("path");
        let out = cli(&["plan", path, "--no-coefficients"]);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let plan: Value = serde_json::from_slice(&out.stdout).expect("plan json");
        assert_eq!(plan["safe"], true, "{name}");
        assert!(plan["min_clearance_m"].as_f64() >= Some(margin_of(&world) - SLACK));
        let out = cli(&["fly", path]);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let report: Value = serde_json::from_slice(&out.stdout).expect("report json");
        assert_reached(name, &report);
    }
    // --world beside a waypoint file
    let dir = tempfile::tempdir().expect("dir");
    let rows = dir.path().join("rows.txt");
    std::fs::write(&rows, "0 0 0.3\n0.6 0 0.9\n3 0 0.9\n3.6 0 0.3\n4 4 0.9\n").expect("write");
    let (ceiling, _) = example("ceiling");
    let out = cli(&[
        "fly",
        rows.to_str().expect("path"),
        "--world",
        ceiling.to_str().expect("path"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("report");
    assert_reached("ceiling waypoints", &report);
    // the flight document of the same, and its plan's repairs under the ceiling
    let flight = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/worlds/ceiling_flight.json");
    let out = cli(&["plan", flight.to_str().expect("path"), "--no-coefficients"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let plan: Value = serde_json::from_slice(&out.stdout).expect("plan");
    assert!(plan["repairs"].as_u64() > Some(0), "{plan}");
    assert_eq!(plan["safe"], true);
    // a map with a goal in a wall is an input error naming the goal (exit 2)
    let (_, mut maze) = example("maze");
    maze["goal"] = json!([2.15, 1.0, 1.0]);
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, maze.to_string()).expect("write");
    let out = cli(&["plan", bad.to_str().expect("path")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("goal"));
}
