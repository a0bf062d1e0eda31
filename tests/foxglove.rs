//! The Foxglove WebSocket endpoint and MCAP export, against a real server on port 0.

mod common;

use common::{args, error_shape, serve, short};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// An upgrade request that offers the Foxglove subprotocol.
fn foxglove_request(url: &str) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    let mut req = url.into_client_request().expect("request");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    req
}

async fn connect(url: &str) -> Ws {
    let (ws, resp) = tokio_tungstenite::connect_async(foxglove_request(url))
        .await
        .expect("ws connect");
    assert_eq!(
        resp.headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.websocket.v1"),
        "the server selects the subprotocol"
    );
    ws
}

/// Next message within `limit`: JSON text as `Ok`, binary as `Err`.
async fn next(ws: &mut Ws, limit: Duration) -> Option<Result<Value, Vec<u8>>> {
    loop {
        match tokio::time::timeout(limit, ws.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => {
                return Some(Ok(serde_json::from_str(&t).expect("JSON text")));
            }
            Ok(Some(Ok(Message::Binary(b)))) => return Some(Err(b.to_vec())),
            Ok(Some(Ok(Message::Close(_)))) | Ok(None) | Err(_) => return None,
            Ok(Some(Ok(_))) => {}
            Ok(Some(Err(e))) => panic!("ws error: {e}"),
        }
    }
}

async fn next_json(ws: &mut Ws) -> Value {
    match next(ws, Duration::from_secs(10)).await {
        Some(Ok(v)) => v,
        other => panic!("expected a JSON message, got {other:?}"),
    }
}

fn parse_data(b: &[u8]) -> (u32, u64, Value) {
    assert_eq!(b[0], 0x01, "message-data opcode");
    let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
    let ts = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
    (
        sub,
        ts,
        serde_json::from_slice(&b[13..]).expect("JSON payload"),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refuses_clients_without_the_subprotocol_or_upgrade() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let (code, body) = s.get("/foxglove").await;
    assert_eq!(code, 400);
    assert_eq!(error_shape(&body).0, "websocket_required");
    match tokio_tungstenite::connect_async(s.ws_url("/foxglove")).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 400);
            let body: Value =
                serde_json::from_slice(resp.body().as_deref().unwrap_or_default()).expect("json");
            let (code, field) = error_shape(&body);
            assert_eq!(code, "subprotocol_required");
            assert_eq!(field.as_deref(), Some("Sec-WebSocket-Protocol"));
        }
        other => panic!("expected a 400 refusal, got {other:?}"),
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn advertises_streams_and_unadvertises_a_running_flight() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let mut ws = connect(&s.ws_url("/foxglove")).await;
    let info = next_json(&mut ws).await;
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "quadflight");
    assert!(info["capabilities"].is_array());
    assert!(info["sessionId"].as_str().is_some_and(|x| !x.is_empty()));
    let first = next_json(&mut ws).await;
    assert_eq!(first["op"], "advertise");
    assert_eq!(first["channels"], json!([]), "nothing flies yet");

    // a paced flight of about 2 s, so the subscription starts well before it ends
    let id = s.submit(&short(1.0, 0.8)).await;
    let adv = next_json(&mut ws).await;
    assert_eq!(adv["op"], "advertise");
    let channels = adv["channels"].as_array().expect("channels").clone();
    let topics: Vec<&str> = channels
        .iter()
        .map(|c| c["topic"].as_str().expect("topic"))
        .collect();
    for suffix in ["pose", "tf", "planned_path", "scene", "telemetry"] {
        assert!(
            topics.contains(&format!("/flights/{id}/{suffix}").as_str()),
            "{suffix} advertised: {topics:?}"
        );
    }
    let by_topic = |suffix: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == format!("/flights/{id}/{suffix}"))
            .expect("channel")
            .clone()
    };
    let pose = by_topic("pose");
    assert_eq!(pose["schemaName"], "foxglove.PoseInFrame");
    assert_eq!(pose["encoding"], "json");
    assert_eq!(pose["schemaEncoding"], "jsonschema");
    let schema: Value =
        serde_json::from_str(pose["schema"].as_str().expect("schema text")).expect("JSON Schema");
    assert_eq!(schema["properties"]["pose"]["type"], "object");
    assert_eq!(by_topic("tf")["schemaName"], "foxglove.FrameTransform");
    assert_eq!(
        by_topic("planned_path")["schemaName"],
        "foxglove.PosesInFrame"
    );
    assert_eq!(by_topic("scene")["schemaName"], "foxglove.SceneUpdate");

    let sub = json!({"op": "subscribe", "subscriptions": [
        {"id": 7, "channelId": pose["id"]},
        {"id": 8, "channelId": by_topic("scene")["id"]},
        {"id": 9, "channelId": by_topic("telemetry")["id"]},
    ]});
    ws.send(Message::Text(sub.to_string().into()))
        .await
        .expect("send");

    let mut poses = Vec::new();
    let mut scenes = 0;
    let mut telemetry = 0;
    let t0 = Instant::now();
    let unadvertised = loop {
        assert!(t0.elapsed() < Duration::from_secs(30), "flight never ended");
        match next(&mut ws, Duration::from_secs(10)).await {
            Some(Err(bin)) => {
                let (sub, ts, payload) = parse_data(&bin);
                match sub {
                    7 => {
                        assert_eq!(payload["frame_id"], "world");
                        let stamp = payload["timestamp"]["sec"].as_u64().expect("sec")
                            * 1_000_000_000
                            + payload["timestamp"]["nsec"].as_u64().expect("nsec");
                        assert_eq!(stamp, ts, "the frame's timestamp is the message's");
                        poses.push((ts, payload));
                    }
                    8 => {
                        scenes += 1;
                        let entities = payload["entities"].as_array().expect("entities");
                        assert_eq!(entities[0]["spheres"].as_array().map(Vec::len), Some(2));
                        assert!(
                            entities[1]["lines"][0]["points"]
                                .as_array()
                                .expect("points")
                                .len()
                                >= 2
                        );
                    }
                    9 => {
                        telemetry += 1;
                        assert!(payload["position_error"].as_f64().is_some());
                    }
                    other => panic!("unknown subscription {other}"),
                }
            }
            Some(Ok(v)) if v["op"] == "unadvertise" => break v,
            Some(Ok(v)) => assert_ne!(v["op"], "status", "no complaint expected: {v}"),
            None => panic!("connection ended before the flight did"),
        }
    };
    let ids: Vec<u64> = unadvertised["channelIds"]
        .as_array()
        .expect("ids")
        .iter()
        .map(|v| v.as_u64().expect("id"))
        .collect();
    let mut want: Vec<u64> = channels
        .iter()
        .map(|c| c["id"].as_u64().expect("id"))
        .collect();
    want.sort_unstable();
    let mut got = ids.clone();
    got.sort_unstable();
    assert_eq!(got, want, "every channel of the flight is unadvertised");
    assert_eq!(scenes, 1, "the scene is sent once");
    // ~2 s at 100 frames/s; the subscription starts a little after the flight
    assert!(poses.len() > 100, "{} poses", poses.len());
    assert_eq!(telemetry, poses.len());
    assert!(
        poses.windows(2).all(|w| w[0].0 < w[1].0),
        "timestamps increase"
    );
    let flight = s
        .wait_status(&id, &["completed"], Duration::from_secs(10))
        .await;
    // the last pose is where the flight ended
    let (_, last) = poses.last().expect("a pose");
    let (_, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    let frames = tel["frames"].as_array().expect("frames");
    let end = &frames[frames.len() - 1]["position"];
    assert_eq!(last["pose"]["position"]["x"], end[0]);
    assert_eq!(last["pose"]["position"]["z"], end[2]);
    assert_eq!(flight["report"]["outcome"], "completed");
    ws.close(None).await.ok();
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_client_messages_get_status_answers_not_a_dropped_connection() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let mut ws = connect(&s.ws_url("/foxglove")).await;
    next_json(&mut ws).await;
    next_json(&mut ws).await;
    for (msg, level) in [
        ("not json", 2),
        (r#"{"no_op": 1}"#, 2),
        (r#"{"op": "getParameters", "parameterNames": []}"#, 1),
        (
            r#"{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999}]}"#,
            1,
        ),
        (r#"{"op": "subscribe", "subscriptions": [{"id": "x"}]}"#, 2),
    ] {
        ws.send(Message::Text(msg.into())).await.expect("send");
        let v = next_json(&mut ws).await;
        assert_eq!(v["op"], "status", "{msg}: {v}");
        assert_eq!(v["level"], level, "{msg}: {v}");
        assert!(v["message"].as_str().is_some_and(|m| !m.is_empty()));
    }
    ws.send(Message::Text(
        r#"{"op": "unsubscribe", "subscriptionIds": [1, 2]}"#.into(),
    ))
    .await
    .expect("send");
    ws.send(Message::Ping(vec![1].into())).await.expect("ping");
    let pong = tokio::time::timeout(Duration::from_secs(5), ws.next()).await;
    assert!(
        matches!(pong, Ok(Some(Ok(Message::Pong(_))))),
        "still connected: {pong:?}"
    );
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_token_guards_foxglove() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("db"));
    a.api_token = Some("sesame".into());
    let s = serve(a).await;
    match tokio_tungstenite::connect_async(foxglove_request(&s.ws_url("/foxglove"))).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 401)
        }
        other => panic!("expected 401, got {other:?}"),
    }
    let mut ws = connect(&s.ws_url("/foxglove?token=sesame")).await;
    assert_eq!(next_json(&mut ws).await["op"], "serverInfo");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mcap_export_holds_the_flight() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let id = s.submit(&short(0.0, 0.5)).await;
    let flight = s
        .wait_status(&id, &["completed"], Duration::from_secs(30))
        .await;
    let resp = s
        .client
        .get(s.url(&format!("/v1/flights/{id}/telemetry?format=mcap")))
        .send()
        .await
        .expect("request");
    assert_eq!(resp.status(), 200);
    assert_eq!(
        resp.headers()["content-type"].to_str().ok(),
        Some("application/octet-stream")
    );
    assert!(
        resp.headers()["content-disposition"]
            .to_str()
            .expect("text")
            .contains(".mcap")
    );
    let bytes = resp.bytes().await.expect("body");
    let (_, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    let frames = tel["frames"].as_array().expect("frames");
    let started = time::OffsetDateTime::parse(
        flight["started_at"].as_str().expect("started_at"),
        &time::format_description::well_known::Rfc3339,
    )
    .expect("RFC 3339");
    let start_ns = started.unix_timestamp_nanos() as u64;

    let mut poses = Vec::new();
    let mut topics = std::collections::BTreeMap::<String, (String, usize)>::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("schema");
        let e = topics
            .entry(m.channel.topic.clone())
            .or_insert((schema.name.clone(), 0));
        e.1 += 1;
        if m.channel.topic.ends_with("/pose") {
            poses.push((
                m.log_time,
                serde_json::from_slice::<Value>(&m.data).expect("json"),
            ));
        }
    }
    assert_eq!(topics.len(), 5, "{topics:?}");
    assert_eq!(
        topics[&format!("/flights/{id}/pose")].0,
        "foxglove.PoseInFrame"
    );
    assert_eq!(topics[&format!("/flights/{id}/pose")].1, frames.len());
    assert_eq!(topics[&format!("/flights/{id}/tf")].1, frames.len());
    assert_eq!(topics[&format!("/flights/{id}/telemetry")].1, frames.len());
    assert_eq!(topics[&format!("/flights/{id}/planned_path")].1, 1);
    assert_eq!(topics[&format!("/flights/{id}/scene")].1, 1);
    assert_eq!(
        poses[0].0, start_ns,
        "the recording starts when the flight did"
    );
    for (i, idx) in [(0, 0), (poses.len() - 1, frames.len() - 1)] {
        let p = &poses[i].1["pose"]["position"];
        let f = &frames[idx]["position"];
        assert_eq!(p["x"], f[0]);
        assert_eq!(p["y"], f[1]);
        assert_eq!(p["z"], f[2]);
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("indexed");
    assert_eq!(summary.channels.len(), 5);
    assert!(!summary.chunk_indexes.is_empty(), "indexed chunks");

    let (code, body) = s.get("/v1/flights/nope/telemetry?format=mcap").await;
    assert_eq!(code, 404, "{body}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_live_scene_of_a_flight_in_a_world_shows_the_world() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let mut ws = connect(&s.ws_url("/foxglove")).await;
    assert_eq!(next_json(&mut ws).await["op"], "serverInfo");
    assert_eq!(next_json(&mut ws).await["op"], "advertise");
    let mut doc = short(1.0, 0.8);
    doc["world"] = json!({
        "bounds": {"extents": [-1, 2, -1, 1, 0, 2]},
        "blocks": [
            {"extents": [0.1, 0.3, 0.4, 0.6, 0, 0.5], "color": [0, 1, 0]},
            {"extents": [-0.5, -0.3, -0.8, -0.6, 1.5, 2]}
        ]
    });
    let id = s.submit(&doc).await;
    let adv = next_json(&mut ws).await;
    assert_eq!(adv["op"], "advertise", "{adv}");
    let scene = adv["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .find(|c| c["topic"] == format!("/flights/{id}/scene"))
        .expect("scene channel")
        .clone();
    let sub = json!({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": scene["id"]}]});
    ws.send(Message::Text(sub.to_string().into()))
        .await
        .expect("send");
    let payload = loop {
        match next(&mut ws, Duration::from_secs(10)).await {
            Some(Err(bin)) => break parse_data(&bin).2,
            Some(Ok(v)) => assert_ne!(v["op"], "status", "no complaint expected: {v}"),
            None => panic!("no scene before the connection ended"),
        }
    };
    let entities = payload["entities"].as_array().expect("entities");
    let world = entities
        .iter()
        .find(|e| e["id"] == format!("{id}/world"))
        .unwrap_or_else(|| panic!("a world entity in {payload}"));
    let cubes = world["cubes"].as_array().expect("cubes");
    assert_eq!(cubes.len(), 2);
    let c = &cubes[0]["pose"]["position"];
    for (k, want) in [("x", 0.2), ("y", 0.5), ("z", 0.25)] {
        assert!((c[k].as_f64().expect("number") - want).abs() < 1e-9, "{c}");
    }
    assert_eq!(cubes[0]["color"]["g"], 1.0);
    assert!(cubes[0]["color"]["a"].as_f64().expect("alpha") < 1.0);
    assert_eq!(
        world["lines"][0]["points"].as_array().map(Vec::len),
        Some(24),
        "the bounds' 12 edges"
    );
    ws.close(None).await.ok();
    s.server.shutdown().await;
}

#[test]
fn the_cli_mcap_of_a_flight_in_a_world_shows_the_world() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("flight.mcap");
    let flight = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/worlds/ceiling_flight.json"
    );
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args(["fly", flight, "--telemetry"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()
        .expect("run quadflight");
    assert!(status.success(), "{status}");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(flight).expect("example")).expect("JSON");
    let blocks = doc["world"]["blocks"].as_array().expect("blocks");
    let bytes = std::fs::read(&out).expect("the MCAP file");
    let scene = mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("message"))
        .find(|m| m.channel.topic == "/flights/local/scene")
        .expect("a scene message");
    let scene: Value = serde_json::from_slice(&scene.data).expect("JSON");
    let world = scene["entities"]
        .as_array()
        .expect("entities")
        .iter()
        .find(|e| e["id"] == "local/world")
        .unwrap_or_else(|| panic!("a world entity in {scene}"));
    let cubes = world["cubes"].as_array().expect("cubes");
    assert_eq!(cubes.len(), blocks.len());
    for (cube, block) in cubes.iter().zip(blocks) {
        let e: Vec<f64> = block["extents"]
            .as_array()
            .expect("extents")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect();
        for (axis, k) in ["x", "y", "z"].iter().enumerate() {
            let (lo, hi) = (e[2 * axis], e[2 * axis + 1]);
            let centre = cube["pose"]["position"][k].as_f64().expect("centre");
            let size = cube["size"][k].as_f64().expect("size");
            assert!((centre - (lo + hi) / 2.0).abs() < 1e-9, "{cube} vs {block}");
            assert!((size - (hi - lo)).abs() < 1e-9, "{cube} vs {block}");
        }
    }
    assert_eq!(
        world["lines"][0]["points"].as_array().map(Vec::len),
        Some(24)
    );
}

/// The scene entities of an MCAP file's first scene message.
fn scene_entities(bytes: &[u8], topic: &str) -> Vec<Value> {
    let scene = mcap::MessageStream::new(bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("message"))
        .find(|m| m.channel.topic == topic)
        .unwrap_or_else(|| panic!("a message on {topic}"));
    let scene: Value = serde_json::from_slice(&scene.data).expect("JSON");
    scene["entities"].as_array().expect("entities").clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_downloaded_mcap_of_a_stored_world_flight_shows_the_world_and_the_contact() {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("db"))).await;
    let world = json!({
        "bounds": {"extents": [-1, 4, -1, 2, 0, 3]},
        "blocks": [{"extents": [1.5, 1.7, -1, 2, 0, 3], "color": [0.9, 0.2, 0.1]}]
    });
    let (code, stored) = s.post("/v1/worlds", &world).await;
    assert_eq!(code, 201, "{stored}");
    // straight through the wall
    let id = s
        .submit(&json!({
            "world_id": stored["id"],
            "waypoints": [[0, 0.5, 1], [3, 0.5, 1]],
            "route": {"allow_unsafe": true}
        }))
        .await;
    let flight = s
        .wait_status(&id, &["completed"], Duration::from_secs(60))
        .await;
    assert_eq!(flight["report"]["outcome"], "collided", "{flight}");
    let bytes = s
        .client
        .get(s.url(&format!("/v1/flights/{id}/telemetry?format=mcap")))
        .send()
        .await
        .expect("request")
        .bytes()
        .await
        .expect("body");
    let entities = scene_entities(&bytes, &format!("/flights/{id}/scene"));
    let world = entities
        .iter()
        .find(|e| e["id"] == format!("{id}/world"))
        .expect("a world entity");
    assert_eq!(world["cubes"].as_array().map(Vec::len), Some(1), "{world}");
    assert!((world["cubes"][0]["color"]["r"].as_f64().expect("r") - 0.9).abs() < 1e-9);
    let contact = entities
        .iter()
        .find(|e| e["id"] == format!("{id}/collision"))
        .expect("a collision entity");
    let x = contact["spheres"][0]["pose"]["position"]["x"]
        .as_f64()
        .expect("x");
    let want = flight["report"]["collision"]["point"][0]
        .as_f64()
        .expect("x");
    assert!((x - want).abs() < 1e-9, "{contact} vs {want}");
    s.server.shutdown().await;
}
