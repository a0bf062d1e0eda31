//! Degenerate geometry through the real HTTP API: every answer is a clean 201 plan whose
//! numbers are all finite, or a 422 naming the field; never a 5xx, never a hung request;
//! every accepted flight finishes with finite report numbers.

mod common;

use common::*;
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// No single request may take longer than this (the service's own timeout is 30 s).
const REQUEST_LIMIT: Duration = Duration::from_secs(45);

async fn fresh() -> (tempfile::TempDir, TestServer) {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut s = serve(args(&dir.path().join("runs.db"))).await;
    s.client = reqwest::Client::builder()
        .timeout(REQUEST_LIMIT)
        .build()
        .expect("client");
    (dir, s)
}

/// What the service made of one document.
#[derive(Debug)]
enum Answer {
    /// 201 (plans) or 202 (flights) with the body.
    Accepted(Value),
    /// 422 with the field it named.
    Rejected { field: String, message: String },
}

/// Fields that are null when they do not apply: a flight in no world has no contact
/// and no clearance.
const NULL_MEANS_NONE: [&str; 2] = ["collision", "min_clearance_m"];

/// Every `null` in `v` (serde_json writes NaN and infinity as null), as JSON paths.
fn nulls(v: &Value, path: &str, out: &mut Vec<String>) {
    match v {
        Value::Null
            if NULL_MEANS_NONE
                .iter()
                .any(|k| path.ends_with(&format!(".{k}"))) => {}
        Value::Null => out.push(path.to_string()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                nulls(x, &format!("{path}[{i}]"), out);
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                nulls(x, &format!("{path}.{k}"), out);
            }
        }
        _ => {}
    }
}

fn assert_no_nulls(v: &Value, what: &str) {
    let mut out = Vec::new();
    nulls(v, "", &mut out);
    assert!(
        out.is_empty(),
        "{what}: null (a non-finite number) at {:?}",
        &out[..out.len().min(10)]
    );
}

fn num(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!(x.is_finite(), "{what} = {x}");
    x
}

/// POST a document; the answer must be `ok` (201 or 202) or a 422 naming a field.
async fn post(s: &TestServer, path: &str, doc: &Value, ok: u16) -> Answer {
    let t0 = Instant::now();
    let r = s
        .client
        .post(s.url(path))
        .json(doc)
        .send()
        .await
        .unwrap_or_else(|e| panic!("POST {path} failed or hung ({:?}): {e}", t0.elapsed()));
    let status = r.status().as_u16();
    let body: Value = r
        .json()
        .await
        .unwrap_or_else(|e| panic!("POST {path} ({status}): body is not JSON: {e}"));
    if status == ok {
        return Answer::Accepted(body);
    }
    assert_eq!(status, 422, "POST {path} answered {status}: {body}");
    let (code, field) = error_shape(&body);
    // invalid_field, invalid_value, invalid_combination: the code says which kind
    assert!(code.starts_with("invalid_"), "code {code}: {body}");
    let field = field.unwrap_or_else(|| panic!("a 422 must name the field: {body}"));
    Answer::Rejected {
        field,
        message: body["error"]["message"].as_str().unwrap_or("").to_string(),
    }
}

/// Check a 201 plan: every number finite, the shapes consistent, and its samples finite.
async fn check_plan(s: &TestServer, plan: &Value, input_count: usize, degree: u64) {
    assert_no_nulls(plan, "plan");
    assert_eq!(plan["degree"].as_u64(), Some(degree), "degree");
    assert_eq!(plan["input_count"].as_u64(), Some(input_count as u64));
    let kept = plan["kept_indices"].as_array().expect("kept_indices");
    let removed = plan["removed"].as_array().expect("removed");
    assert_eq!(kept.len() + removed.len(), input_count, "kept + removed");
    assert!(kept.len() >= 2, "a plan keeps at least two waypoints");
    assert_eq!(kept.first().and_then(Value::as_u64), Some(0));
    assert_eq!(
        kept.last().and_then(Value::as_u64),
        Some(input_count as u64 - 1)
    );
    let times = plan["segment_times"].as_array().expect("segment_times");
    let starts = plan["segment_starts"].as_array().expect("segment_starts");
    assert_eq!(times.len(), kept.len() - 1);
    assert_eq!(starts.len(), times.len());
    assert_eq!(plan["waypoints"].as_array().map(Vec::len), Some(kept.len()));
    let mut last_start = -1.0;
    for (i, (t, st)) in times.iter().zip(starts).enumerate() {
        let t = num(t, "segment time");
        let st = num(st, "segment start");
        assert!(t > 0.0, "segment {i} lasts {t} s");
        assert!(st > last_start || (i == 0 && st == 0.0), "starts ascend");
        last_start = st;
    }
    let duration = num(&plan["duration_s"], "duration_s");
    assert!(duration > 0.0 && duration <= 3600.0, "duration {duration}");
    let coeffs = plan["coefficients"].as_array().expect("coefficients");
    assert_eq!(coeffs.len(), times.len());
    for seg in coeffs {
        let axes = seg.as_array().expect("axes");
        assert_eq!(axes.len(), 4);
        for a in axes {
            assert_eq!(a.as_array().map(Vec::len), Some(degree as usize + 1));
        }
    }
    for k in [
        "peak_thrust_n",
        "peak_speed_mps",
        "peak_acceleration_mps2",
        "thrust_ratio",
    ] {
        assert!(num(&plan["feasibility"][k], k) >= 0.0, "{k}");
    }
    assert!(num(&plan["feasibility"]["time_scale_applied"], "alpha") >= 1.0);
    assert!(num(&plan["envelope"]["excess_m"], "excess") >= 0.0);
    assert!(num(&plan["planned_distance_m"], "distance") >= 0.0);

    // the samples, at a rate that keeps them to a few thousand
    let rate = (2000.0 / duration).clamp(1e-3, 1000.0);
    let id = plan["id"].as_str().expect("id");
    let (code, samples) = s
        .get(&format!("/v1/plans/{id}/samples?rate_hz={rate}"))
        .await;
    assert_eq!(code, 200, "samples: {samples}");
    assert_no_nulls(&samples, "samples");
    let n = samples["t"].as_array().map(Vec::len).expect("t");
    assert!(n >= 1);
    for key in ["position", "velocity", "acceleration", "jerk", "yaw"] {
        assert_eq!(samples[key].as_array().map(Vec::len), Some(n), "{key}");
    }
    // the first sample is the first kept waypoint
    let w0 = &plan["waypoints"][0];
    for ax in 0..3 {
        let p = num(&samples["position"][0][ax], "position");
        let w = num(&w0[ax], "waypoint");
        assert!((p - w).abs() <= 1e-9 * (1.0 + w.abs()), "start {p} vs {w}");
    }
}

/// Outcomes a finished flight may report.
const OUTCOMES: [&str; 5] = [
    "completed",
    "lost_control",
    "diverged",
    "left_bounds",
    "timeout",
];

/// Check a finished flight: completed status, finite report, finite telemetry.
async fn check_flight(s: &TestServer, id: &str) -> Value {
    let f = s
        .wait_status(
            id,
            &["completed", "failed", "cancelled"],
            Duration::from_secs(120),
        )
        .await;
    assert_eq!(f["status"], "completed", "flight {id}: {f}");
    let rep = &f["report"];
    assert_no_nulls(rep, "report");
    let outcome = rep["outcome"].as_str().expect("outcome");
    assert!(OUTCOMES.contains(&outcome), "outcome {outcome}");
    for k in TABLE_I_METRICS.into_iter().chain([
        "sim_time_s",
        "trajectory_duration_s",
        "max_speed_mps",
        "max_tilt_deg",
        "peak_thrust_n",
        "planned_peak_thrust_n",
    ]) {
        assert!(num(&rep[k], k) >= 0.0, "{k} negative");
    }
    assert!(rep["frames"].as_u64().expect("frames") >= 1);
    let (code, tel) = s.get(&format!("/v1/flights/{id}/telemetry")).await;
    assert_eq!(code, 200, "telemetry");
    assert_no_nulls(&tel, "telemetry");
    assert_eq!(tel["count"], rep["frames"]);
    f
}

/// Time allocations to try.
#[derive(Clone, Copy, Debug)]
enum Alloc {
    /// Eq. (28), the default.
    Log,
    /// 1 m/s.
    ConstantSpeed,
    /// 1 s per input segment.
    Explicit,
    /// 1 µs per input segment.
    ExplicitTiny,
}

const ALLOCS: [Alloc; 4] = [
    Alloc::Log,
    Alloc::ConstantSpeed,
    Alloc::Explicit,
    Alloc::ExplicitTiny,
];

fn planner(degree: u64, stop: bool, alloc: Alloc, inputs: usize) -> Value {
    let mut p = json!({
        "degree": degree,
        "continuity": if stop { "stop" } else { "smooth" },
    });
    match alloc {
        Alloc::Log => {}
        Alloc::ConstantSpeed => p["speed_mps"] = json!(1.0),
        Alloc::Explicit => p["segment_times"] = json!(vec![1.0; inputs - 1]),
        Alloc::ExplicitTiny => p["segment_times"] = json!(vec![1e-6; inputs - 1]),
    }
    p
}

/// One geometry under every degree, continuity and allocation: plans and (a few) flights.
struct Survey {
    name: &'static str,
    waypoints: Vec<Vec<f64>>,
}

#[derive(Default, Debug)]
struct Tally {
    planned: usize,
    rejected: Vec<(String, String)>,
}

impl Survey {
    fn new(name: &'static str, waypoints: Vec<Vec<f64>>) -> Self {
        Survey { name, waypoints }
    }

    async fn plans(&self, s: &TestServer, allocs: &[Alloc]) -> Tally {
        let mut tally = Tally::default();
        let n = self.waypoints.len();
        for degree in [3, 5, 7] {
            for stop in [false, true] {
                for &alloc in allocs {
                    let doc = json!({
                        "waypoints": self.waypoints,
                        "planner": planner(degree, stop, alloc, n),
                    });
                    let what = format!("{} degree {degree} stop {stop} {alloc:?}", self.name);
                    match post(s, "/v1/plans", &doc, 201).await {
                        Answer::Accepted(plan) => {
                            check_plan(s, &plan, n, degree).await;
                            tally.planned += 1;
                        }
                        Answer::Rejected { field, message } => {
                            eprintln!("{what}: 422 {field}: {message}");
                            tally.rejected.push((field, message));
                        }
                    }
                }
            }
        }
        eprintln!("{}: {tally:?}", self.name);
        tally
    }

    /// Submit flights for a few option sets, all at once, then check each.
    async fn flights(&self, s: &TestServer, sets: &[(u64, bool, Alloc)]) -> Vec<Answer> {
        let n = self.waypoints.len();
        let mut out = Vec::new();
        let mut ids = Vec::new();
        for &(degree, stop, alloc) in sets {
            let doc = json!({
                "waypoints": self.waypoints,
                "planner": planner(degree, stop, alloc, n),
                "sim": {"settle_time_s": 0.5},
            });
            match post(s, "/v1/flights", &doc, 202).await {
                Answer::Accepted(b) => ids.push(b["id"].as_str().expect("id").to_string()),
                r @ Answer::Rejected { .. } => {
                    eprintln!("{} flight {degree} {stop} {alloc:?}: {r:?}", self.name);
                    out.push(r);
                }
            }
        }
        for id in ids {
            let f = check_flight(s, &id).await;
            eprintln!(
                "{} flight: {} {}",
                self.name, f["report"]["outcome"], f["report"]["sim_time_s"]
            );
            out.push(Answer::Accepted(f));
        }
        out
    }
}

/// Flights of one geometry: the default, a high degree with stops and tiny explicit times,
/// and a low degree at constant speed.
const SOME_FLIGHTS: [(u64, bool, Alloc); 3] = [
    (5, false, Alloc::Log),
    (7, true, Alloc::ExplicitTiny),
    (3, false, Alloc::ConstantSpeed),
];

fn removed_of(plan: &Value) -> Vec<(u64, String)> {
    plan["removed"]
        .as_array()
        .expect("removed")
        .iter()
        .map(|r| {
            (
                r["index"].as_u64().expect("index"),
                r["reason"].as_str().expect("reason").to_string(),
            )
        })
        .collect()
}

fn outcome(a: &Answer) -> &str {
    match a {
        Answer::Accepted(f) => f["report"]["outcome"].as_str().expect("outcome"),
        Answer::Rejected { .. } => "rejected",
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn all_equal_waypoints_are_422_naming_waypoints() {
    let (_d, s) = fresh().await;
    let c = Survey::new("all equal", vec![vec![1.0, 2.0, 3.0, 0.5]; 5]);
    let t = c.plans(&s, &ALLOCS).await;
    assert_eq!(t.planned, 0);
    assert_eq!(t.rejected.len(), 24);
    for (field, message) in &t.rejected {
        assert_eq!(field, "waypoints", "{message}");
        assert!(message.contains("distinct"), "{message}");
    }
    for a in c.flights(&s, &SOME_FLIGHTS).await {
        assert!(
            matches!(&a, Answer::Rejected { field, .. } if field == "waypoints"),
            "{a:?}"
        );
    }
    // two rows only, equal: the same answer
    let doc = json!({"waypoints": [[0, 0, 0], [0, 0, 0]]});
    let a = post(&s, "/v1/plans", &doc, 201).await;
    assert!(
        matches!(&a, Answer::Rejected { field, .. } if field == "waypoints"),
        "{a:?}"
    );
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_turn_in_place_and_points_one_micrometre_apart_plan_and_fly() {
    let (_d, s) = fresh().await;
    // the same position three times, only the yaw changes: allocation uses the yaw angle
    let turn = Survey::new(
        "turn in place",
        vec![
            vec![0.0, 0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0, 1.5],
            vec![0.0, 0.0, 1.0, 2.5],
        ],
    );
    let t = turn.plans(&s, &ALLOCS).await;
    assert_eq!((t.planned, t.rejected.len()), (24, 0), "{:?}", t.rejected);
    let doc = json!({"waypoints": turn.waypoints});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("the turn plans");
    };
    assert_eq!(plan["kept_indices"], json!([0, 1, 2]));
    let t0 = num(&plan["segment_times"][0], "t0");
    assert!(
        (t0 - 2.5f64.ln() / 0.6).abs() < 1e-12,
        "eq. 28 on 1.5 rad: {t0}"
    );
    for a in turn.flights(&s, &SOME_FLIGHTS).await {
        assert_eq!(outcome(&a), "completed", "{a:?}");
    }

    let micro = Survey::new("1 um", vec![vec![0.0, 0.0, 1.0], vec![1e-6, 0.0, 1.0]]);
    let t = micro.plans(&s, &ALLOCS).await;
    assert_eq!((t.planned, t.rejected.len()), (24, 0), "{:?}", t.rejected);
    let doc = json!({"waypoints": micro.waypoints, "planner": {"speed_mps": 1.0}});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("1 um plans");
    };
    let t0 = num(&plan["segment_times"][0], "t0");
    assert!((t0 - 1e-6).abs() < 1e-18, "1 um at 1 m/s: {t0}");
    for a in micro.flights(&s, &SOME_FLIGHTS).await {
        assert_eq!(outcome(&a), "completed", "{a:?}");
        let Answer::Accepted(f) = a else {
            unreachable!()
        };
        let err = num(&f["report"]["final_position_error_m"], "final error");
        assert!(err < 0.01, "it hovers where it started: {err} m");
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thousands_of_collinear_points() {
    let (_d, s) = fresh().await;
    let n = 2000;
    let equal = Survey::new(
        "collinear equal",
        (0..n).map(|i| vec![i as f64 * 0.01, 0.0, 1.0]).collect(),
    );
    // a few option sets suffice for the big ones: the plans are megabytes each
    let allocs = [Alloc::Log, Alloc::Explicit, Alloc::ExplicitTiny];
    let t = equal.plans(&s, &allocs).await;
    assert_eq!((t.planned, t.rejected.len()), (18, 0), "{:?}", t.rejected);
    let doc =
        json!({"waypoints": equal.waypoints, "planner": planner(5, false, Alloc::Explicit, n)});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("collinear plans");
    };
    // equally spaced on a line: every interior point is redundant, the times add up
    assert_eq!(plan["kept_indices"], json!([0, n - 1]));
    let removed = removed_of(&plan);
    assert_eq!(removed.len(), n - 2);
    assert!(removed.iter().all(|(_, r)| r == "redundant"));
    assert!((num(&plan["duration_s"], "duration") - (n - 1) as f64).abs() < 1e-9);
    for a in equal.flights(&s, &SOME_FLIGHTS).await {
        assert!(OUTCOMES.contains(&outcome(&a)), "{a:?}");
    }

    // unequally spaced: nothing is redundant
    let unequal = Survey::new(
        "collinear unequal",
        (0..n)
            .map(|i| {
                vec![
                    i as f64 * 0.01 + if i % 2 == 1 { 0.003 } else { 0.0 },
                    0.0,
                    1.0,
                ]
            })
            .collect(),
    );
    let t = unequal.plans(&s, &allocs).await;
    assert_eq!((t.planned, t.rejected.len()), (18, 0), "{:?}", t.rejected);
    let doc = json!({"waypoints": unequal.waypoints, "planner": {"degree": 7}});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("collinear plans");
    };
    assert_eq!(plan["kept_indices"].as_array().map(Vec::len), Some(n));
    // the spline stays on the line: y and z never move
    let envelope = num(&plan["envelope"]["excess_m"], "excess");
    let above = &plan["envelope"]["excess_above"];
    assert!(
        num(&above[1], "y") == 0.0 && num(&above[2], "z") == 0.0,
        "{envelope}"
    );
    let mut sets = SOME_FLIGHTS.to_vec();
    sets.push((5, false, Alloc::Explicit)); // 1999 s: more than a flight may simulate
    let answers = unequal.flights(&s, &sets).await;
    assert!(
        answers
            .iter()
            .any(|a| matches!(a, Answer::Rejected { field, .. } if field == "sim")),
        "{answers:?}"
    );
    for a in &answers {
        assert!(
            OUTCOMES.contains(&outcome(a)) || outcome(a) == "rejected",
            "{a:?}"
        );
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wildly_different_lengths_and_the_coordinate_bounds() {
    let (_d, s) = fresh().await;
    let wild = Survey::new(
        "wild lengths",
        vec![
            vec![0.0, 0.0, 0.0],
            vec![1e-4, 0.0, 0.0],
            vec![5000.0, 0.0, 0.0],
            vec![5000.0, 1e-4, 0.0],
            vec![5000.0, 1e-4, 5000.0],
        ],
    );
    let t = wild.plans(&s, &ALLOCS).await;
    // 10 km at 1 m/s is longer than a plan may last; everything else plans
    assert_eq!(t.planned, 18, "{:?}", t.rejected);
    for (field, message) in &t.rejected {
        assert_eq!(field, "planner", "{message}");
        assert!(message.contains("3600"), "{message}");
    }
    for a in wild.flights(&s, &SOME_FLIGHTS).await {
        let o = outcome(&a);
        assert!(OUTCOMES.contains(&o) || o == "rejected", "{a:?}");
    }

    let corners = Survey::new(
        "bounds",
        vec![
            vec![-1e4, -1e4, -1e4, -1e3],
            vec![1e4, 1e4, 1e4, 1e3],
            vec![1e4, -1e4, 1e4, -1e3],
        ],
    );
    let t = corners.plans(&s, &ALLOCS).await;
    assert_eq!(t.planned, 18, "{:?}", t.rejected);
    assert!(
        t.rejected.iter().all(|(f, _)| f == "planner"),
        "{:?}",
        t.rejected
    );
    for a in corners.flights(&s, &SOME_FLIGHTS).await {
        let o = outcome(&a);
        assert!(OUTCOMES.contains(&o) || o == "rejected", "{a:?}");
    }
    // just beyond the bounds: 422 naming the coordinate
    for (row, field) in [
        (json!([1e4 + 1e-3, 0, 0]), "waypoints[1][0]"),
        (json!([0, -1e4 - 1e-3, 0]), "waypoints[1][1]"),
        (json!([0, 0, 0, 10_000.001]), "waypoints[1][3]"),
    ] {
        let doc = json!({"waypoints": [[0, 0, 0], row]});
        for path in ["/v1/plans", "/v1/flights"] {
            let a = post(&s, path, &doc, if path == "/v1/plans" { 201 } else { 202 }).await;
            assert!(
                matches!(&a, Answer::Rejected { field: f, .. } if f == field),
                "{a:?}"
            );
        }
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn near_duplicates_and_a_zigzag_of_tiny_segments() {
    let (_d, s) = fresh().await;
    let near = Survey::new(
        "near duplicates",
        vec![
            vec![0.0, 0.0, 1.0],
            vec![1e-10, 0.0, 1.0], // a duplicate of 0
            vec![1.0, 0.0, 1.0],
            vec![1.0 + 2e-9, 0.0, 1.0],         // 2 nm on: kept
            vec![1.0 + 2e-9, 1e-12, 1.0],       // a duplicate of 3
            vec![1.0 + 2e-9, 1e-12, 1.0, 2e-9], // turns 2 nrad: kept
            vec![2.0, 0.0, 1.0],
        ],
    );
    let t = near.plans(&s, &ALLOCS).await;
    assert_eq!((t.planned, t.rejected.len()), (24, 0), "{:?}", t.rejected);
    let doc = json!({"waypoints": near.waypoints});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("near duplicates plan");
    };
    assert_eq!(plan["kept_indices"], json!([0, 2, 3, 5, 6]));
    assert_eq!(
        removed_of(&plan),
        vec![(1, "duplicate".to_string()), (4, "duplicate".to_string())]
    );
    for a in near.flights(&s, &SOME_FLIGHTS).await {
        assert!(OUTCOMES.contains(&outcome(&a)), "{a:?}");
    }

    let zigzag = Survey::new(
        "zigzag",
        (0..2000)
            .map(|i| vec![i as f64 * 1e-5, (i % 2) as f64 * 1e-5, 1.0])
            .collect(),
    );
    let allocs = [Alloc::Log, Alloc::ConstantSpeed, Alloc::ExplicitTiny];
    let t = zigzag.plans(&s, &allocs).await;
    assert_eq!((t.planned, t.rejected.len()), (18, 0), "{:?}", t.rejected);
    for a in zigzag.flights(&s, &SOME_FLIGHTS).await {
        assert!(OUTCOMES.contains(&outcome(&a)), "{a:?}");
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tiny_and_extreme_times() {
    let (_d, s) = fresh().await;
    let sq = json!([[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]);
    // accepted: finite plans, however violent
    for planner in [
        json!({"segment_times": [1e-12, 1, 1e-12], "degree": 7}),
        json!({"segment_times": [1e-12, 1, 1e-12], "degree": 11}),
        json!({"segment_times": [1e-20, 100, 1e-20], "degree": 3}),
        json!({"segment_times": [1e-9, 1e-9, 1e-9], "continuity": "stop"}),
    ] {
        let doc = json!({"waypoints": sq, "planner": planner});
        let degree = planner["degree"].as_u64().unwrap_or(5);
        match post(&s, "/v1/plans", &doc, 201).await {
            Answer::Accepted(plan) => check_plan(&s, &plan, 4, degree).await,
            r => panic!("{planner}: {r:?}"),
        }
    }
    // a thrust margin stretches tiny times until the plan is flyable
    let doc = json!({"waypoints": sq, "planner": {"segment_times": [1e-9, 1e-9, 1e-9], "thrust_margin": 0.8}});
    let Answer::Accepted(plan) = post(&s, "/v1/plans", &doc, 201).await else {
        panic!("margin plans");
    };
    check_plan(&s, &plan, 4, 5).await;
    assert!(num(&plan["feasibility"]["time_scale_applied"], "alpha") > 1e6);
    assert!(num(&plan["feasibility"]["thrust_ratio"], "ratio") <= 0.8 + 1e-9);
    // the stretched plan keeps within the thrust margin, but a 1.7-s square is still more
    // than the controller can follow: the vehicle tilts past 90° and falls metres
    // behind, and the flight says so instead of reporting the crash as completed
    let f = s.submit(&doc).await;
    let f = check_flight(&s, &f).await;
    assert_eq!(f["report"]["outcome"], "lost_control", "{f}");
    assert_eq!(f["report"]["tracked"], false);

    // rejected, naming what is wrong
    for (planner, sim, field) in [
        (
            json!({"segment_times": [1e-300, 1e-300, 1e-300]}),
            json!({}),
            "waypoints",
        ),
        (
            json!({"segment_times": [1e-300, 3600, 1e-300]}),
            json!({}),
            "waypoints",
        ),
        (json!({"time_scale": 1e-300}), json!({}), "waypoints"),
        (json!({"time_scale": 5e-324}), json!({}), "waypoints"),
        (
            json!({"segment_times": [0, 1, 1]}),
            json!({}),
            "planner.segment_times[0]",
        ),
        (
            json!({"segment_times": [1, 1]}),
            json!({}),
            "planner.segment_times",
        ),
        (json!({"k_t": 5e-324}), json!({}), "planner.k_t"),
        (json!({"speed_mps": 5e-324}), json!({}), "planner.speed_mps"),
        (
            json!({"segment_times": [1e-6, 1e-6, 1e-6], "thrust_margin": 1e-300}),
            json!({}),
            "vehicle.max_thrust_n",
        ),
        // pacing that would sleep t / factor seconds: it overflowed (a panic) or never ended
        (
            json!({}),
            json!({"realtime_factor": 1e-300}),
            "sim.realtime_factor",
        ),
        (
            json!({}),
            json!({"realtime_factor": 1e-12}),
            "sim.realtime_factor",
        ),
    ] {
        let doc = json!({"waypoints": sq, "planner": planner, "sim": sim});
        let a = post(&s, "/v1/flights", &doc, 202).await;
        assert!(
            matches!(&a, Answer::Rejected { field: f, .. } if f == field),
            "{doc}: {a:?}"
        );
        if sim == json!({}) {
            let doc = json!({"waypoints": sq, "planner": planner});
            let a = post(&s, "/v1/plans", &doc, 201).await;
            assert!(
                matches!(&a, Answer::Rejected { field: f, .. } if f == field),
                "{doc}: {a:?}"
            );
        }
    }
    s.server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn absurd_vehicles_are_refused_naming_the_field() {
    let (_d, s) = fresh().await;
    // vehicles whose state turns NaN within a few steps, and ones that never move: no
    // real multirotor is like them (the engine's survival of NaN is a library test)
    for (vehicle, field) in [
        (
            json!({"inertia": [1e-300, 1.43e-5, 2.89e-5]}),
            "vehicle.inertia[0]",
        ),
        (
            json!({"motor_time_constant_s": 1e-300}),
            "vehicle.motor_time_constant_s",
        ),
        (
            json!({"rotor_drag": true, "k_d": 1e300, "k_z": 1e300}),
            "vehicle.k_d",
        ),
        (json!({"mass_kg": 1e-300}), "vehicle.mass_kg"),
        (json!({"k_f": 1e-300}), "vehicle.k_f"),
    ] {
        let (code, body) = s
            .post(
                "/v1/flights",
                &json!({"waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1]], "vehicle": vehicle}),
            )
            .await;
        assert_eq!(code, 422, "{vehicle}: {body}");
        assert_eq!(body["error"]["code"], "invalid_value", "{body}");
        assert_eq!(body["error"]["field"], field, "{body}");
    }
    // gains of zero fly nowhere: refused too
    let (code, body) = s
        .post(
            "/v1/flights",
            &json!({"waypoints": [[0, 0, 1], [1, 0, 1]], "controller": {"kp": [0, 0, 0]}}),
        )
        .await;
    assert_eq!(
        (code, &body["error"]["field"]),
        (422, &json!("controller.kp[0]")),
        "{body}"
    );
    s.server.shutdown().await;
}
