//! Flying what a real Crazyflie is told with the controller it runs: setpoint streams and
//! trajectory pieces as references, the firmware's PID, Mellinger and Lee in the flight
//! loop, the floor, the warm-up, and twins of the committed NanoBench excerpts.

use quadflight::flight::{
    self, Caps, FlightDocument, FlightReport, Frame, Outcome, flight_document_from_value,
};
use quadflight::recording::twin::{compare_twin, twin_of};
use quadflight::recording::{AngleUnit, ColumnMap, Layout, ReadOptions, Recording, parse_csv};
use serde_json::{Value, json};

fn fly_doc(doc: Value) -> (FlightReport, Vec<Frame>) {
    let doc: FlightDocument = flight_document_from_value(doc).expect("document");
    let spec = doc.to_spec(&Caps::default()).expect("spec");
    let plan = flight::plan_flight(&spec).expect("plan");
    let mut frames = Vec::new();
    let report = flight::fly(&spec, &plan, &mut frames).expect("flies");
    (report, frames)
}

fn spec_error(doc: Value) -> flight::SpecError {
    let doc: FlightDocument = flight_document_from_value(doc).expect("document");
    doc.to_spec(&Caps::default()).expect_err("refused")
}

/// A stream at 100 Hz: hover at (0, 0, 1) for `hold` s, then a step to `to`, held for
/// `after` s.
fn step_stream(hold: f64, to: [f64; 3], after: f64) -> Value {
    let n = ((hold + after) * 100.0).round() as usize;
    let mut t = Vec::new();
    let mut p = Vec::new();
    for k in 0..=n {
        let tk = k as f64 / 100.0;
        t.push(tk);
        p.push(if tk < hold { [0.0, 0.0, 1.0] } else { to });
    }
    json!({"kind": "setpoints", "t": t, "position": p})
}

fn crazyflie(kind: &str, reference: Value) -> Value {
    json!({
        "vehicle": {"preset": "crazyflie-2.1"},
        "controller": {"kind": kind},
        "reference": reference,
        "sim": {"initial_state": {"position": [0, 0, 1]}, "settle_time_s": 0}
    })
}

fn at(frames: &[Frame], t: f64) -> [f64; 3] {
    frames
        .iter()
        .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
        .expect("frames")
        .position
}

#[test]
fn each_firmware_controller_hovers_and_follows_a_step() {
    for kind in ["pid", "mellinger", "lee"] {
        let mut doc = crazyflie(kind, step_stream(3.0, [0.5, 0.0, 1.0], 5.0));
        if kind == "lee" {
            // Lee's default mass is 34 g; this vehicle weighs 27 g
            doc["controller"]["params"] = json!({"ctrlLee.mass": 0.027});
        }
        let (r, frames) = fly_doc(doc);
        assert_eq!(r.outcome, Outcome::Completed, "{kind}: {r:?}");
        // the hover holds (the integrators settle a preset's small thrust mismatch)
        let p = at(&frames, 2.9);
        assert!(
            p[0].abs() < 0.02 && (p[2] - 1.0).abs() < 0.06,
            "{kind} hover at {p:?}"
        );
        // the step is taken within the firmware's rise times, with bounded overshoot
        let overshoot = frames
            .iter()
            .filter(|f| f.t > 3.0)
            .map(|f| f.position[0])
            .fold(f64::MIN, f64::max);
        assert!(overshoot < 0.7, "{kind} overshoot to {overshoot}");
        let end = at(&frames, 8.0);
        assert!(
            (end[0] - 0.5).abs() < 0.05 && (end[2] - 1.0).abs() < 0.05,
            "{kind} ends at {end:?}"
        );
        // only the position was streamed: no waypoint metrics, no planned thrust
        assert_eq!(r.waypoint_max_miss_m, None);
        assert_eq!(r.planned_peak_thrust_n, None);
        assert_eq!(r.plan_feasible, None);
        assert_eq!(r.envelope_excess_m, None);
        let json = serde_json::to_value(&r).expect("json");
        assert!(json["waypoint_max_miss_m"].is_null(), "{json}");
    }
}

#[test]
fn the_pid_integrators_remove_a_mass_error_that_mellinger_without_integrals_keeps() {
    // the vehicle is 10 % heavier than either controller believes
    let heavy = |kind: &str, params: Value| {
        let mut doc = crazyflie(kind, step_stream(15.0, [0.0, 0.0, 1.0], 0.0));
        doc["vehicle"]["deck_mass_kg"] = json!(0.0027);
        doc["controller"]["params"] = params;
        let (r, frames) = fly_doc(doc);
        assert_eq!(r.outcome, Outcome::Completed, "{kind}");
        (at(&frames, 15.0)[2] - 1.0).abs()
    };
    let pid = heavy("pid", json!({}));
    let mellinger = heavy(
        "mellinger",
        json!({"ctrlMel.ki_z": 0.0, "ctrlMel.ki_xy": 0.0, "ctrlMel.ki_m_xy": 0.0, "ctrlMel.ki_m_z": 0.0}),
    );
    assert!(pid < 0.01, "PID keeps {pid} m");
    assert!(
        mellinger > 0.02,
        "Mellinger without integrals keeps only {mellinger} m"
    );
}

#[test]
fn the_pid_velocity_limit_clamps_a_long_step() {
    let long = |params: Value| {
        let mut doc = crazyflie("pid", step_stream(0.5, [4.0, 0.0, 1.0], 9.0));
        doc["controller"]["params"] = params;
        doc["sim"]["max_position_error_m"] = json!(10.0);
        let (r, frames) = fly_doc(doc);
        assert_eq!(r.outcome, Outcome::Completed, "{r:?}");
        assert!(
            (at(&frames, 9.5)[0] - 4.0).abs() < 0.1,
            "{:?}",
            at(&frames, 9.5)
        );
        r.max_speed_mps
    };
    let limited = long(json!({"posCtlPid.xVelMax": 0.5}));
    let free = long(json!({}));
    // the velocity setpoint is clamped to xVelMax (default 1 m/s)
    assert!(limited < 0.65, "flew at {limited} m/s");
    assert!(free > limited + 0.3 && free < 1.3, "flew at {free} m/s");
}

#[test]
fn firmware_parameters_are_named_in_errors() {
    let mut doc = crazyflie("pid", step_stream(1.0, [0.0, 0.0, 1.0], 0.0));
    doc["controller"]["params"] = json!({"posCtlPid.xKq": 1.0});
    assert_eq!(
        spec_error(doc.clone()).field,
        "controller.params.posCtlPid.xKq"
    );
    doc["controller"]["params"] = json!({"posCtlPid.thrustBase": 70000.0});
    assert_eq!(
        spec_error(doc.clone()).field,
        "controller.params.posCtlPid.thrustBase"
    );
    doc["controller"] = json!({"params": {"posCtlPid.xKp": 2.0}});
    assert_eq!(spec_error(doc.clone()).field, "controller.params");
    doc["controller"] = json!({"kind": "mellinger", "kp": [1, 1, 1]});
    assert_eq!(spec_error(doc.clone()).field, "controller.kp");
    // a reference flies as it is told: nothing to plan beside it
    let mut both = crazyflie("pid", step_stream(1.0, [0.0, 0.0, 1.0], 0.0));
    both["waypoints"] = json!([[0, 0, 0], [1, 0, 0]]);
    assert_eq!(spec_error(both).field, "waypoints");
    // the firmware's mixers fly a quad-X only
    let mut plus = crazyflie("pid", step_stream(1.0, [0.0, 0.0, 1.0], 0.0));
    plus["vehicle"] = json!({"preset": "crazyflie", "layout": "plus"});
    assert_eq!(spec_error(plus).field, "vehicle.rotors");
}

fn plan_doc() -> Value {
    json!({
        "waypoints": [[0, 0, 1], [1, 0, 1.2], [1, 1, 1], [0, 1, 1.3]],
        "planner": {"degree": 7},
        "sim": {"settle_time_s": 1}
    })
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[test]
fn export_then_import_then_fly_equals_flying_the_plan() {
    let (planned, plan_frames) = fly_doc(plan_doc());
    assert_eq!(planned.outcome, Outcome::Completed);
    let doc: FlightDocument = flight_document_from_value(plan_doc()).expect("doc");
    let spec = doc.to_spec(&Caps::default()).expect("spec");
    let plan = flight::plan_flight(&spec).expect("plan");
    let csv = quadflight::export::crazyflie::crazyswarm_csv(&plan.trajectory).expect("csv");
    let image = quadflight::export::crazyflie::firmware_bytes(&plan.trajectory).expect("image");
    for (name, reference, tolerance) in [
        (
            "crazyswarm-csv",
            json!({"kind": "crazyswarm-csv", "csv": csv}),
            2e-4,
        ),
        (
            "poly4d",
            json!({"kind": "poly4d", "base64": base64(&image)}),
            2e-3,
        ),
    ] {
        let (r, frames) = fly_doc(json!({
            "reference": reference,
            "sim": {"settle_time_s": 1}
        }));
        assert_eq!(r.outcome, Outcome::Completed, "{name}");
        assert!(
            (r.trajectory_duration_s - planned.trajectory_duration_s).abs() < 1e-5,
            "{name}"
        );
        assert!(
            (r.planned_distance_m - planned.planned_distance_m).abs() < 0.01,
            "{name}: {} vs {}",
            r.planned_distance_m,
            planned.planned_distance_m
        );
        assert_eq!(frames.len(), plan_frames.len(), "{name}");
        let worst = frames
            .iter()
            .zip(&plan_frames)
            .map(|(a, b)| {
                let d: f64 = (0..3)
                    .map(|i| (a.position[i] - b.position[i]).powi(2))
                    .sum();
                d.sqrt()
            })
            .fold(0.0, f64::max);
        // the firmware evaluates in float32: the same flight to within its rounding
        assert!(
            worst < tolerance,
            "{name}: {worst} m from the plan's flight"
        );
        assert!(
            r.planned_peak_thrust_n.is_some(),
            "pieces carry acceleration"
        );
    }
}

#[test]
fn time_scale_and_relative_start_as_start_trajectory_does() {
    let doc: FlightDocument = flight_document_from_value(plan_doc()).expect("doc");
    let spec = doc.to_spec(&Caps::default()).expect("spec");
    let plan = flight::plan_flight(&spec).expect("plan");
    let csv = quadflight::export::crazyflie::crazyswarm_csv(&plan.trajectory).expect("csv");
    let (r, frames) = fly_doc(json!({
        "reference": {"kind": "crazyswarm-csv", "csv": csv, "time_scale": 2.0, "relative": true},
        "sim": {"initial_state": {"position": [2, 3, 1]}, "settle_time_s": 1}
    }));
    assert_eq!(r.outcome, Outcome::Completed);
    assert!((r.trajectory_duration_s - 2.0 * plan.trajectory.duration()).abs() < 1e-4);
    // the trajectory is shifted to start at (2, 3, 1) and ends shifted alike
    let last = frames.last().expect("frames").position;
    let goal = plan.waypoints.last().expect("goal").position;
    assert!((last[0] - (goal.x + 2.0)).abs() < 0.05, "{last:?}");
    assert!((last[1] - (goal.y + 3.0)).abs() < 0.05, "{last:?}");
    let e = spec_error(json!({
        "reference": {"kind": "crazyswarm-csv", "csv": "Duration,x^0\n1,0\n"}
    }));
    assert_eq!(e.field, "reference.csv");
}

#[test]
fn a_flight_takes_off_from_the_floor_and_lands_on_it() {
    // up from the floor to 0.5 m, then back down to it
    let mut t = Vec::new();
    let mut p = Vec::new();
    for k in 0..=800 {
        let tk = k as f64 / 100.0;
        t.push(tk);
        let z = if tk < 1.0 {
            0.0
        } else if tk < 5.0 {
            0.5
        } else {
            0.0
        };
        p.push([0.0, 0.0, z]);
    }
    let doc = json!({
        "vehicle": {"preset": "crazyflie-2.1"},
        "controller": {"kind": "pid"},
        "reference": {"kind": "setpoints", "t": t, "position": p},
        "sim": {"ground": true, "initial_state": {"position": [0, 0, 0]}, "settle_time_s": 1}
    });
    let (r, frames) = fly_doc(doc);
    assert_eq!(r.outcome, Outcome::Landed, "{r:?}");
    assert!(!r.collided);
    // never below the floor, up in the air in between
    assert!(frames.iter().all(|f| f.position[2] >= 0.0));
    assert!(at(&frames, 4.5)[2] > 0.4, "{:?}", at(&frames, 4.5));
    assert!(frames.last().expect("frames").position[2] < 1e-6);
}

#[test]
fn a_hard_impact_is_a_collision_with_no_block() {
    let doc = json!({
        "vehicle": {"preset": "crazyflie-2.1"},
        "controller": {"kind": "pid"},
        "reference": {"kind": "setpoints", "t": [0, 1], "position": [[0, 0, 0], [0, 0, 0]]},
        "sim": {"ground": true,
                "initial_state": {"position": [0, 0, 0.3], "velocity": [0, 0, -4]}}
    });
    let (r, _) = fly_doc(doc);
    assert_eq!(r.outcome, Outcome::Collided, "{r:?}");
    let c = r.collision.expect("collision");
    assert_eq!(c.block, None);
    assert!(c.point[2].abs() < 1e-9);
}

#[test]
fn warming_up_settles_the_integrators_before_the_flight() {
    let drop = |warmup: f64| {
        let mut doc = crazyflie("pid", step_stream(3.0, [0.0, 0.0, 1.0], 0.0));
        doc["sim"]["warmup_s"] = json!(warmup);
        let (r, frames) = fly_doc(doc);
        assert_eq!(r.outcome, Outcome::Completed);
        assert_eq!(frames[0].t, 0.0, "the warm-up is not in the telemetry");
        frames
            .iter()
            .map(|f| (f.position[2] - 1.0).abs())
            .fold(0.0, f64::max)
    };
    let cold = drop(0.0);
    let warm = drop(5.0);
    assert!(warm < 0.5 * cold, "warm {warm} m, cold {cold} m");
}

#[test]
fn a_reference_flight_is_deterministic() {
    let a = fly_doc(crazyflie(
        "mellinger",
        step_stream(1.0, [0.3, 0.2, 1.1], 1.0),
    ));
    let b = fly_doc(crazyflie(
        "mellinger",
        step_stream(1.0, [0.3, 0.2, 1.1], 1.0),
    ));
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

fn nanobench(name: &str) -> Recording {
    let text = match name {
        "pid" => include_str!("data/nanobench/B3_figure8_medium_rep2_pid_first6s.csv"),
        _ => include_str!("data/nanobench/B9_trefoil_medium_rep1_mellinger_first6s.csv"),
    };
    let map = ColumnMap::parse(include_str!("../examples/real/nanobench-map.json")).expect("map");
    let columns = parse_csv(text, &map).expect("csv");
    let options = ReadOptions {
        map,
        angles: AngleUnit::Rad,
    };
    Recording::new(&columns, Layout::Csv, &options).expect("recording")
}

fn twin_gap(log: &Recording, kind: &str) -> quadflight::recording::twin::TwinComparison {
    let base: FlightDocument = flight_document_from_value(json!({
        "vehicle": {"preset": "crazyflie-2.1"},
        "controller": {"kind": kind}
    }))
    .expect("base");
    let twin = twin_of(log, &base, Some([0.5, 5.5])).expect("twin");
    let spec = twin.document.to_spec(&Caps::default()).expect("spec");
    let plan = flight::plan_flight(&spec).expect("plan");
    let mut frames = Vec::new();
    let r = flight::fly(&spec, &plan, &mut frames).expect("flies");
    compare_twin(log, &twin, &frames, r.outcome.as_str()).expect("comparison")
}

#[test]
fn twins_of_the_real_take_offs_beat_the_setpoint_as_a_prediction() {
    // the figure-8 log starts on the floor under PID; the trefoil's leaves it under
    // Mellinger
    let pid_log = nanobench("pid");
    let pid = twin_gap(&pid_log, "pid");
    assert_eq!(pid.twin_outcome, "completed");
    assert!(
        pid.position_rms_m < 0.75 * pid.real_vs_setpoint_rms_m,
        "{pid:?}"
    );
    // the firmware's controller predicts the real vehicle better than the report's does
    let geometric = twin_gap(&pid_log, "geometric");
    assert!(
        pid.position_rms_m < geometric.position_rms_m,
        "{geometric:?}"
    );
    let mel = twin_gap(&nanobench("mellinger"), "mellinger");
    assert!(
        mel.position_rms_m < 0.75 * mel.real_vs_setpoint_rms_m,
        "{mel:?}"
    );
    // the real vehicle lags its setpoint; so does its twin
    assert!(pid.lag_real_s > 0.3 && pid.lag_twin_s > 0.3, "{pid:?}");
}

#[test]
fn a_twin_needs_the_logs_setpoints() {
    let text = "t,x,y,z\n0,0,0,1\n0.01,0,0,1\n";
    let columns = parse_csv(text, &ColumnMap::default()).expect("csv");
    let log = Recording::new(&columns, Layout::Csv, &ReadOptions::default()).expect("log");
    let e = twin_of(&log, &FlightDocument::default(), None).expect_err("no setpoints");
    assert_eq!(e.field, "sp_x");
}

#[test]
fn the_benchmark_stream_flies_under_every_controller() {
    for kind in ["geometric", "pid", "mellinger", "lee"] {
        let spec = quadflight::bench::setpoint_stream_flight(kind);
        let plan = flight::plan_flight(&spec).expect("plan");
        let r = flight::fly(&spec, &plan, &mut flight::Discard).expect("flies");
        assert_eq!(r.outcome, Outcome::Completed, "{kind}: {r:?}");
        assert!(r.position_rms_error_m < 0.5, "{kind}: {r:?}");
    }
}

#[test]
fn the_setpoint_is_found_under_the_firmwares_names() {
    let text = include_str!("data/nanobench/B3_figure8_medium_rep2_pid_first6s.csv");
    // the map names the position only; sp_ctrltarget_* is read as the setpoint
    let map = ColumnMap::parse("x:px,y:py,z:pz").expect("map");
    let columns = parse_csv(text, &map).expect("csv");
    let options = ReadOptions {
        map,
        angles: AngleUnit::Rad,
    };
    let log = Recording::new(&columns, Layout::Csv, &options).expect("recording");
    assert!(log.has_setpoints());
    let twin = twin_of(&log, &FlightDocument::default(), Some([0.5, 5.5])).expect("twin");
    assert!(twin.starts_standing);
    // and under the firmware's own variable names
    let csv =
        "t,x,y,z,ctrltarget.x,ctrltarget.y,ctrltarget.z\n0,0,0,0,0,0,0.1\n0.01,0,0,0,0,0,0.2\n";
    let columns = parse_csv(csv, &ColumnMap::default()).expect("csv");
    let log = Recording::new(&columns, Layout::Csv, &ReadOptions::default()).expect("log");
    assert!(log.has_setpoints());
}
