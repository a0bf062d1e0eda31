//! Regression tests of rough edges a new user hit: duplicate keys, error messages that
//! echo huge input, the 413 message, and plan samples that end at the plan's end.

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::Duration;

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let s = serve(args(&dir.path().join("runs.db"))).await;
    (dir, s)
}

async fn post_text(s: &TestServer, path: &str, body: String) -> (u16, Value) {
    let r = s
        .client
        .post(s.url(path))
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .expect("request");
    let code = r.status().as_u16();
    (code, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_given_twice_is_422_naming_it() {
    let (_d, s) = fresh().await;
    for path in ["/v1/plans", "/v1/flights"] {
        let (code, body) = post_text(
            &s,
            path,
            r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degree": 5, "degree": 7}}"#.into(),
        )
        .await;
        assert_eq!(code, 422, "{path}: {body}");
        assert_eq!(body["error"]["code"], "invalid_field", "{body}");
        assert_eq!(body["error"]["field"], "planner.degree", "{body}");
    }
    // the same key in two objects is fine
    let (code, body) = post_text(
        &s,
        "/v1/plans",
        r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degree": 5}, "vehicle": {"preset": "crazyflie"}}"#.into(),
    )
    .await;
    assert_eq!(code, 201, "{body}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_do_not_echo_huge_input() {
    let (_d, s) = fresh().await;
    let huge = "x".repeat(1_500_000);
    let doc = json!({"waypoints": [[0,0,0],[1,0,0]], "vehicle": {"preset": huge}});
    let (code, body) = post_text(&s, "/v1/flights", doc.to_string()).await;
    assert_eq!(code, 422, "{}", body.to_string().len());
    let message = body["error"]["message"].as_str().expect("message");
    assert!(
        message.chars().count() < 400,
        "{} characters",
        message.len()
    );
    assert!(message.contains("more characters"), "{message}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_over_the_limit_is_413_stating_the_limit() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut a = args(&dir.path().join("runs.db"));
    a.body_limit_bytes = 4096;
    let s = serve(a).await;
    let body = format!(
        r#"{{"waypoints": [[0,0,0],[1,0,0]], "pad": "{}"}}"#,
        "x".repeat(8192)
    );
    let (code, err) = post_text(&s, "/v1/plans", body).await;
    assert_eq!(code, 413, "{err}");
    assert_eq!(err["error"]["code"], "payload_too_large");
    let message = err["error"]["message"].as_str().expect("message");
    assert!(message.contains("4096 bytes"), "{message}");
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_include_the_final_instant() {
    let (_d, s) = fresh().await;
    let (code, plan) = s
        .post(
            "/v1/plans",
            &json!({"waypoints": [[0,0,0],[1,0,0],[1,1,0]]}),
        )
        .await;
    assert_eq!(code, 201, "{plan}");
    let id = plan["id"].as_str().expect("id");
    let duration: f64 = plan["segment_times"]
        .as_array()
        .expect("segment times")
        .iter()
        .map(|t| t.as_f64().expect("number"))
        .sum();
    for rate in [2.0, 7.0, 50.0] {
        let (code, samples) = s
            .get(&format!("/v1/plans/{id}/samples?rate_hz={rate}"))
            .await;
        assert_eq!(code, 200, "{samples}");
        let t: Vec<f64> = samples["t"]
            .as_array()
            .expect("t")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        let last = *t.last().expect("samples");
        assert!(
            (last - duration).abs() < 1e-9,
            "rate {rate}: last {last} of {duration}"
        );
        assert!(t.windows(2).all(|w| w[1] > w[0]), "strictly increasing");
        assert_eq!(t[0], 0.0);
        let n = samples["position"].as_array().expect("positions").len();
        assert_eq!(n, t.len());
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flights_list_as_a_table_of_report_metrics() {
    let (_d, s) = fresh().await;
    let mut ids = Vec::new();
    for k in [0.4, 0.6, 0.8] {
        ids.push(
            s.submit(&json!({"waypoints": [[0,0,0],[1,0,0],[1,1,0]], "planner": {"k_t": k}}))
                .await,
        );
    }
    for id in &ids {
        s.wait_status(id, &["completed"], std::time::Duration::from_secs(60))
            .await;
    }
    let r = s
        .client
        .get(s.url("/v1/flights?format=csv&limit=2"))
        .send()
        .await
        .expect("request");
    assert_eq!(r.status(), 200);
    assert!(
        r.headers()["content-type"]
            .to_str()
            .expect("type")
            .starts_with("text/csv")
    );
    let next = r
        .headers()
        .get("x-next-cursor")
        .map(|v| v.to_str().expect("ascii").to_string());
    let text = r.text().await.expect("text");
    let rows: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows[0][0], "id");
    assert!(rows[0].contains(&"position_rms_error_m"));
    assert_eq!(rows.len(), 3, "a header and a page of two:\n{text}");
    let rms = rows[0]
        .iter()
        .position(|c| *c == "position_rms_error_m")
        .expect("column");
    for row in &rows[1..] {
        assert_eq!(row.len(), rows[0].len());
        let v: f64 = row[rms].parse().expect("a number");
        assert!(v > 0.0 && v < 1.0, "{v}");
    }
    // newest first: the last submitted leads
    assert_eq!(rows[1][0], ids[2]);
    let next = next.expect("a next page");
    let (code, page) = s.get(&format!("/v1/flights?cursor={next}")).await;
    assert_eq!(code, 200);
    assert_eq!(page["items"][0]["id"], ids[0].as_str());
    s.server.shutdown().await;
}

/// The optional bearer token is in the document: its scheme, and on every /v1 operation
/// both modes (no token, or the token) and the 401 a missing token gets.
#[test]
fn the_api_token_is_documented() {
    let spec: Value = serde_json::from_str(&quadflight::http::openapi_json()).expect("json");
    assert_eq!(
        spec["components"]["securitySchemes"]["bearerAuth"]["scheme"],
        "bearer"
    );
    let mut ops = 0;
    for (path, item) in spec["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("item") {
            if !path.starts_with("/v1/") {
                assert!(op.get("security").is_none(), "{method} {path}");
                continue;
            }
            ops += 1;
            assert_eq!(
                op["security"],
                json!([{}, {"bearerAuth": []}]),
                "{method} {path}"
            );
            assert!(op["responses"]["401"].is_object(), "{method} {path}");
        }
    }
    assert!(ops >= 10, "{ops} operations");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flights_carry_a_name_and_tags_to_filter_by() {
    let (_d, s) = fresh().await;
    let wps = json!([[0, 0, 0], [1, 0, 0]]);
    let a = s
        .submit(&json!({"waypoints": wps, "name": "sweep k_t", "tags": ["lab", "k_t=0.6"]}))
        .await;
    let b = s.submit(&json!({"waypoints": wps, "tags": ["lab"]})).await;
    let c = s.submit(&json!({"waypoints": wps})).await;
    let (code, one) = s.get(&format!("/v1/flights/{a}")).await;
    assert_eq!(code, 200);
    assert_eq!(one["name"], "sweep k_t");
    assert_eq!(one["tags"], json!(["lab", "k_t=0.6"]));
    let ids = |page: &Value| -> Vec<String> {
        page["items"]
            .as_array()
            .expect("items")
            .iter()
            .map(|f| f["id"].as_str().expect("id").to_string())
            .collect()
    };
    let (_, lab) = s.get("/v1/flights?tag=lab").await;
    assert_eq!(ids(&lab), vec![b.clone(), a.clone()]);
    let (_, named) = s.get("/v1/flights?name=sweep%20k_t").await;
    assert_eq!(ids(&named), vec![a.clone()]);
    let (_, all) = s.get("/v1/flights").await;
    assert_eq!(ids(&all), vec![c, b, a]);
    for (doc, field) in [
        (json!({"waypoints": wps, "name": ""}), "name"),
        (json!({"waypoints": wps, "name": "x".repeat(101)}), "name"),
        (json!({"waypoints": wps, "tags": ["ok", "a\nb"]}), "tags[1]"),
        (json!({"waypoints": wps, "tags": vec!["t"; 21]}), "tags"),
    ] {
        let (code, err) = s.post("/v1/flights", &doc).await;
        assert_eq!(code, 422, "{err}");
        assert_eq!(err["error"]["field"], field, "{err}");
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idempotency_key_makes_a_retry_safe() {
    let (_d, s) = fresh().await;
    let doc = json!({"waypoints": [[0,0,0],[1,0,0],[1,1,0]]});
    let post = |body: Value, key: &'static str| {
        let req = s
            .client
            .post(s.url("/v1/flights"))
            .header("idempotency-key", key)
            .json(&body);
        async move {
            let r = req.send().await.expect("request");
            let code = r.status().as_u16();
            (code, r.json::<Value>().await.expect("json"))
        }
    };
    let (c1, first) = post(doc.clone(), "retry-1").await;
    assert_eq!(c1, 202, "{first}");
    let (c2, again) = post(doc.clone(), "retry-1").await;
    assert_eq!(c2, 202, "{again}");
    assert_eq!(again["id"], first["id"], "the first flight, not a new one");
    let (c3, other) = post(json!({"waypoints": [[0,0,0],[2,0,0]]}), "retry-1").await;
    assert_eq!(c3, 422, "{other}");
    assert_eq!(other["error"]["field"], "Idempotency-Key");
    let (c4, fresh_key) = post(doc.clone(), "retry-2").await;
    assert_eq!(c4, 202);
    assert_ne!(fresh_key["id"], first["id"]);
    // racing retries with one new key make one flight
    let racers: Vec<_> = (0..8).map(|_| post(doc.clone(), "race")).collect();
    let answers = futures_util::future::join_all(racers).await;
    let mut ids: Vec<String> = answers
        .iter()
        .map(|(code, b)| {
            assert_eq!(*code, 202, "{b}");
            b["id"].as_str().expect("id").to_string()
        })
        .collect();
    ids.dedup();
    assert_eq!(ids.len(), 1, "{ids:?}");
    let (_, all) = s.get("/v1/flights?limit=50").await;
    assert_eq!(all["items"].as_array().expect("items").len(), 3);
    // keys are forgotten after their time: the same key then makes a new flight
    let service = &s.server.state.service;
    assert_eq!(
        service
            .purge_idempotency_keys(Duration::from_secs(3600))
            .await
            .expect("purge"),
        0
    );
    assert_eq!(
        service
            .purge_idempotency_keys(Duration::ZERO)
            .await
            .expect("purge"),
        3
    );
    let (c5, after) = post(json!({"waypoints": [[0,0,0],[2,0,0]]}), "retry-1").await;
    assert_eq!(c5, 202, "{after}");
    assert_ne!(after["id"], first["id"]);
    s.server.shutdown().await;
}

/// Send raw bytes on one connection and read the whole answer (the server closes it).
async fn raw(s: &TestServer, request: &[u8]) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut c = tokio::net::TcpStream::connect(s.server.addr)
        .await
        .expect("connect");
    c.write_all(request).await.expect("write");
    let mut out = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), c.read_to_end(&mut out)).await;
    String::from_utf8_lossy(&out).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_line_too_long_is_414_in_the_error_shape() {
    let (_d, s) = fresh().await;
    // just past the service's 16 KiB, and near hyper's own 64 KiB limit (a client's
    // URI type holds no more; the raw request below goes past it)
    for len in [quadflight::http::guard::REQUEST_LINE_LIMIT, 60_000] {
        let query = "a".repeat(len);
        let r = s
            .client
            .get(s.url(&format!("/v1/flights?q={query}")))
            .send()
            .await
            .expect("request");
        assert_eq!(r.status().as_u16(), 414, "a {len}-byte query");
        assert_eq!(r.headers()["connection"], "close");
        let body: Value = r.json().await.expect("a JSON body");
        let (code, _) = error_shape(&body);
        assert_eq!(code, "uri_too_long");
        assert!(
            body["error"]["message"]
                .as_str()
                .expect("message")
                .contains("16384"),
            "{body}"
        );
    }
    // past hyper's 64 KiB, where it would answer a bare 414
    let mut req = b"GET /".to_vec();
    req.extend(std::iter::repeat_n(b'p', 100_000));
    req.extend_from_slice(b" HTTP/1.1\r\nHost: localhost\r\n\r\n");
    let answer = raw(&s, &req).await;
    assert!(answer.starts_with("HTTP/1.1 414"), "{answer}");
    assert!(answer.contains("\"uri_too_long\""), "{answer}");
    // a long line that fits is served as before, on a connection that stays usable
    let query = "a".repeat(10_000);
    let (code, body) = s.get(&format!("/v1/flights?limit=5&q={query}")).await;
    assert_eq!(code, 400, "an unknown parameter, read: {body}");
    let (code, _) = s.get("/v1/flights?limit=5").await;
    assert_eq!(code, 200);
    s.server.shutdown().await;
}
