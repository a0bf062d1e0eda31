use super::*;
use crate::flight::{
    Caps, FlightDocument, FlightReport, FlightWorld, Frame, LossReason, Outcome, fly,
    frames_to_csv, plan_flight,
};
use crate::planner::Plan;
use crate::world::{Aabb, Block, World};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde_json::json;

fn flown_at(rate_hz: f64) -> (Plan, Vec<Frame>, FlightReport, Judge) {
    let doc: FlightDocument = serde_json::from_value(json!({
        "waypoints": [[0, 0, 1], [2, 0, 1], [2, 2, 1.5], [0, 2, 1]],
        "sim": {"telemetry_rate_hz": rate_hz, "settle_time_s": 1}
    }))
    .unwrap();
    let spec = doc.to_spec(&Caps::default()).unwrap();
    let plan = plan_flight(&spec).unwrap();
    let mut frames = Vec::new();
    let report = fly(&spec, &plan, &mut frames).unwrap();
    (plan, frames, report, Judge::of(&spec))
}

fn flown() -> (Plan, Vec<Frame>, FlightReport, Judge) {
    flown_at(200.0)
}

fn csv_opts() -> ReadOptions {
    ReadOptions::default()
}

fn read_csv(text: &str) -> Recording {
    let opts = csv_opts();
    Recording::new(&parse_csv(text, &opts.map).unwrap(), Layout::Csv, &opts).unwrap()
}

/// Columns `t, x, y, z` of `frames`, each position moved by `f(t, p)`.
fn positions(frames: &[Frame], mut f: impl FnMut(f64, [f64; 3]) -> [f64; 3]) -> Columns {
    let mut cols: Columns = ["t", "x", "y", "z"]
        .iter()
        .map(|c| (c.to_string(), Vec::new()))
        .collect();
    for fr in frames {
        let p = f(fr.t, fr.position);
        cols.get_mut("t").unwrap().push(fr.t);
        for (k, c) in ["x", "y", "z"].iter().enumerate() {
            cols.get_mut(*c).unwrap().push(p[k]);
        }
    }
    cols
}

fn json_recording(cols: &Columns) -> Result<Recording, RecordingError> {
    Recording::new(cols, Layout::Json, &ReadOptions::default())
}

#[test]
fn a_simulated_flights_own_csv_reads_back_as_the_same_flight() {
    let (plan, frames, sim, judge) = flown();
    let rec = read_csv(&frames_to_csv(&frames));
    let Replayed {
        frames: back,
        report,
    } = rec.replay(&plan, 0.0, &judge).unwrap();
    assert_eq!(back.len(), frames.len());
    // the same metrics, within what 200 Hz samples of a 1 kHz flight can resolve
    let close = |a: f64, b: f64, tol: f64, what: &str| {
        assert!((a - b).abs() <= tol, "{what}: recorded {a}, simulated {b}");
    };
    close(
        report.distance_flown_m,
        sim.distance_flown_m,
        2e-3,
        "distance",
    );
    close(
        report.position_rms_error_m,
        sim.position_rms_error_m,
        1e-3,
        "rms",
    );
    close(
        report.position_max_error_m,
        sim.position_max_error_m,
        1e-3,
        "max",
    );
    close(
        report.waypoint_max_miss_m.expect("waypoints"),
        sim.waypoint_max_miss_m.expect("waypoints"),
        5e-3,
        "miss",
    );
    close(
        report.final_position_error_m,
        sim.final_position_error_m,
        1e-9,
        "final",
    );
    close(
        report.max_tilt_deg.unwrap(),
        sim.max_tilt_deg.unwrap(),
        0.5,
        "tilt",
    );
    // the telemetry's thrust column is the rotors' thrust at each frame
    let (peak, sim_peak) = (report.peak_thrust_n.unwrap(), sim.peak_thrust_n.unwrap());
    assert!(
        peak <= sim_peak + 1e-9 && peak >= 0.98 * sim_peak,
        "peak thrust: recorded {peak}, simulated {sim_peak}"
    );
    assert_eq!(report.physics_steps, None);
    assert_eq!(sim.physics_steps.map(|n| n > 0), Some(true));
    assert_eq!(report.tracked, sim.tracked);
    assert_eq!(report.outcome, Outcome::Completed);
    assert_eq!(report.stopped_at_goal, sim.stopped_at_goal);
    assert_eq!(report.flight_time_s, sim.flight_time_s);
    assert!(!report.truncated);
}

#[test]
fn what_a_log_cannot_give_is_null_and_thrust_comes_from_whatever_column_has_it() {
    let (plan, frames, _, judge) = flown();
    let rec = json_recording(&positions(&frames, |_, p| p)).unwrap();
    let report = rec.replay(&plan, 0.0, &judge).unwrap().report;
    let v = serde_json::to_value(&report).unwrap();
    for k in ["physics_steps", "max_tilt_deg", "peak_thrust_n"] {
        assert_eq!(v[k], serde_json::Value::Null, "{k}: {v}");
    }
    assert!(v.get("truncated").is_none(), "{v}");
    // rotor speeds through the vehicle's k_f, a thrust column as it is, PWM through the map
    let with = |extra: &[(&str, f64)]| {
        let mut cols = positions(&frames, |_, p| p);
        for (c, x) in extra {
            cols.insert(c.to_string(), vec![*x; frames.len()]);
        }
        let rep = json_recording(&cols)
            .unwrap()
            .replay(&plan, 0.0, &judge)
            .unwrap()
            .report;
        rep.peak_thrust_n.unwrap()
    };
    let w = 1800.0;
    let by_rotors = with(&[("w1", w), ("w2", w), ("w3", w), ("w4", w)]);
    assert!((by_rotors - 4.0 * judge.k_f * w * w).abs() < 1e-12);
    assert_eq!(with(&[("thrust", 0.31)]), 0.31);
    let pwm = 40000.0;
    let by_pwm = with(&[("m1", pwm), ("m2", pwm), ("m3", pwm), ("m4", pwm)]);
    assert!((by_pwm - 4.0 * pwm_thrust_n(pwm)).abs() < 1e-12);
    // the PWM map: stopped at 0, about a Crazyflie 2.0's hover (0.265 N) near 38 000
    // counts, about 60 g at full command
    assert_eq!(pwm_thrust_n(0.0), 0.0);
    assert!((4.0 * pwm_thrust_n(38_000.0) - 0.265).abs() < 0.02);
    assert!((4.0 * pwm_thrust_n(65_535.0) / 9.81 - 0.065).abs() < 0.005);
    // a group given in part is an error naming what is missing
    let mut cols = positions(&frames, |_, p| p);
    cols.insert("vx".into(), vec![0.0; frames.len()]);
    let e = json_recording(&cols).unwrap_err();
    assert_eq!(e.field, "columns.vy", "{e}");
}

/// Positions with white noise of `sigma` per axis, seeded.
fn noisy(frames: &[Frame], sigma: f64, seed: u64) -> Columns {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gauss = move || {
        // Box–Muller from two uniforms in (0, 1]
        let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
        let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let noise: Vec<[f64; 3]> = frames.iter().map(|_| [gauss(), gauss(), gauss()]).collect();
    let mut k = 0;
    positions(frames, |_, p| {
        let n = noise[k];
        k += 1;
        [
            p[0] + sigma * n[0],
            p[1] + sigma * n[1],
            p[2] + sigma * n[2],
        ]
    })
}

#[test]
fn distance_from_a_noisy_log_is_measured_on_a_smoothed_path() {
    for rate in [100.0, 200.0] {
        let (plan, frames, sim, judge) = flown_at(rate);
        let truth = sim.distance_flown_m;
        for seed in 0..3 {
            let cols = noisy(&frames, 0.02, seed);
            let rec = json_recording(&cols).unwrap();
            // summed sample to sample, the noise alone would add several times the path
            let raw: f64 = rec
                .samples
                .windows(2)
                .filter(|w| w[1].t <= plan.trajectory.duration())
                .map(|w| (w[1].p - w[0].p).norm())
                .sum();
            assert!(raw > 2.0 * truth, "raw {raw} vs {truth}");
            let noise = path::noise_m(&rec.samples);
            assert!((noise - 0.02).abs() < 0.003, "estimated noise {noise}");
            let d = rec
                .replay(&plan, 0.0, &judge)
                .unwrap()
                .report
                .distance_flown_m;
            assert!(
                (d - truth).abs() <= 0.03 * truth,
                "{rate} Hz, seed {seed}: {d} m read, {truth} m flown"
            );
        }
        // a clean log is not smoothed: it reads as the simulated flight
        let clean = json_recording(&positions(&frames, |_, p| p)).unwrap();
        assert!(path::noise_m(&clean.samples) < NOISE_FLOOR_M);
        let d = clean
            .replay(&plan, 0.0, &judge)
            .unwrap()
            .report
            .distance_flown_m;
        assert!((d - truth).abs() < 3e-3 * truth.max(1.0), "{d} vs {truth}");
    }
}

#[test]
fn a_log_is_judged_by_a_simulated_flights_rules() {
    let (plan, frames, _, judge) = flown();
    let duration = plan.trajectory.duration();
    // 1.5 m off for a second: within the 2 m a flight is held to, but not tracked
    let off = |d: f64| {
        move |t: f64, p: [f64; 3]| {
            if (2.0..3.0).contains(&t) {
                [p[0], p[1], p[2] + d]
            } else {
                p
            }
        }
    };
    let rep = json_recording(&positions(&frames, off(1.5)))
        .unwrap()
        .replay(&plan, 0.0, &judge)
        .unwrap()
        .report;
    assert_eq!(rep.outcome, Outcome::Completed);
    assert!(rep.position_max_error_m > 1.4);
    // 3.4 m off: control lost where it happened, as in a simulated flight
    let Replayed { frames: f, report } = json_recording(&positions(&frames, off(3.4)))
        .unwrap()
        .replay(&plan, 0.0, &judge)
        .unwrap();
    assert_eq!(report.outcome, Outcome::LostControl);
    assert_eq!(report.reason, Some(LossReason::Tracking));
    assert!(!report.tracked);
    assert!((2.0..2.01).contains(&report.flight_time_s), "{report:?}");
    assert_eq!(f.len() as u64, report.frames);
    // a log that ends halfway: accepted, truncated, its metrics over what was recorded
    let half: Vec<Frame> = frames
        .iter()
        .filter(|f| f.t <= 0.5 * duration)
        .cloned()
        .collect();
    let rep = json_recording(&positions(&half, |_, p| p))
        .unwrap()
        .replay(&plan, 0.0, &judge)
        .unwrap()
        .report;
    assert!(rep.truncated);
    assert_eq!(rep.outcome, Outcome::Completed);
    assert!(!rep.tracked, "waypoints never reached are missed");
    assert!((rep.flight_time_s - half[half.len() - 1].t).abs() < 1e-12);
    assert!(rep.distance_flown_m < 0.7 * plan.planned_distance_m);
    let v = serde_json::to_value(&rep).unwrap();
    assert_eq!(v["truncated"], true);
}

#[test]
fn a_log_through_a_wall_collides_with_it() {
    let (plan, frames, _, mut judge) = flown();
    // a thin wall across the first leg, (0,0,1) → (2,0,1), at x = 1
    let wall = Block {
        aabb: Aabb::new(
            crate::math::Vec3::new(0.98, -0.5, 0.0),
            crate::math::Vec3::new(1.02, 0.5, 2.0),
        ),
        color: None,
    };
    let bounds = Aabb::new(
        crate::math::Vec3::new(-1.0, -1.0, 0.0),
        crate::math::Vec3::new(3.0, 3.0, 3.0),
    );
    judge.world = Some(FlightWorld {
        world: World::new(bounds, vec![wall]).unwrap(),
        collision_radius_m: 0.1,
    });
    // samples 0.5 m apart, either side of the wall: the path between them is checked
    let sparse: Vec<Frame> = frames.iter().step_by(50).cloned().collect();
    for log in [&frames, &sparse] {
        let Replayed { frames: f, report } = json_recording(&positions(log, |_, p| p))
            .unwrap()
            .replay(&plan, 0.0, &judge)
            .unwrap();
        assert_eq!(report.outcome, Outcome::Collided, "{report:?}");
        assert!(report.collided);
        let c = report.collision.expect("contact");
        assert_eq!(c.block, Some(0));
        assert!((c.point[0] - 0.88).abs() < 0.03, "{c:?}");
        assert!(report.min_clearance_m.unwrap() < 0.1);
        assert_eq!(f.len() as u64, report.frames);
    }
    // without the wall the same log keeps clear, and its clearance is reported
    judge.world.as_mut().unwrap().world = World::new(bounds, vec![]).unwrap();
    let report = json_recording(&positions(&frames, |_, p| p))
        .unwrap()
        .replay(&plan, 0.0, &judge)
        .unwrap()
        .report;
    assert_eq!(report.outcome, Outcome::Completed);
    // the clearance is the centre's distance to the nearest wall, at the closest sample
    let walls = frames
        .iter()
        .map(|f| {
            let [x, y, z] = f.position;
            [x + 1.0, 3.0 - x, y + 1.0, 3.0 - y, z, 3.0 - z]
                .into_iter()
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    let c = report.min_clearance_m.unwrap();
    assert!(c > 0.1 && (c - walls).abs() < 1e-3, "{c} vs {walls}");
}

#[test]
fn a_known_offset_is_found_to_within_one_sample() {
    let (plan, frames, _, judge) = flown();
    let offset = 3.217;
    // the log starts 2 s before take-off, at rest on the first waypoint
    let dt = 0.005;
    let mut cols: Columns = ["t", "x", "y", "z"]
        .iter()
        .map(|c| (c.to_string(), Vec::new()))
        .collect();
    let mut push = |t: f64, p: [f64; 3]| {
        cols.get_mut("t").unwrap().push(t);
        cols.get_mut("x").unwrap().push(p[0]);
        cols.get_mut("y").unwrap().push(p[1]);
        cols.get_mut("z").unwrap().push(p[2]);
    };
    let before = (2.0 / dt) as usize;
    for k in 0..before {
        push(offset - 2.0 + k as f64 * dt, frames[0].position);
    }
    for f in &frames {
        push(offset + f.t, f.position);
    }
    let rec = json_recording(&cols).unwrap();
    let found = rec.auto_offset(&plan).unwrap();
    assert!((found - offset).abs() <= dt, "found {found}, want {offset}");
    let report = rec.replay(&plan, found, &judge).unwrap().report;
    assert!(report.position_rms_error_m < 0.02, "{report:?}");
}

#[test]
fn automatic_alignment_refuses_noise() {
    let (plan, _, _, _) = flown();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut uniform = move |lo: f64, hi: f64| {
        lo + (hi - lo) * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    };
    // a minute at 1 kHz of positions drawn in the plan's own box
    let n = 60_000;
    let mut cols = Columns::new();
    cols.insert("t".into(), (0..n).map(|i| i as f64 * 1e-3).collect());
    for (c, (lo, hi)) in [("x", (0.0, 2.0)), ("y", (0.0, 2.0)), ("z", (1.0, 1.5))] {
        let v: Vec<f64> = (0..n).map(|_| uniform(lo, hi)).collect();
        cols.insert(c.into(), v);
    }
    let e = json_recording(&cols)
        .unwrap()
        .auto_offset(&plan)
        .unwrap_err();
    assert_eq!(e.field, "align", "{e}");
    // noise of a few millimetres about a hover at the start matches no part of the plan
    let first = plan.waypoints[0].position;
    let mut hover = Columns::new();
    hover.insert("t".into(), (0..n).map(|i| i as f64 * 1e-3).collect());
    for (k, c) in ["x", "y", "z"].iter().enumerate() {
        let v: Vec<f64> = (0..n).map(|_| first[k] + uniform(-0.005, 0.005)).collect();
        hover.insert(c.to_string(), v);
    }
    let e = json_recording(&hover)
        .unwrap()
        .auto_offset(&plan)
        .unwrap_err();
    assert_eq!(e.field, "align", "{e}");
}

#[test]
fn logs_outside_the_plans_time_are_refused_in_words() {
    let (plan, frames, _, judge) = flown();
    let duration = plan.trajectory.duration();
    let shifted = |by: f64| {
        let mut cols = positions(&frames, |_, p| p);
        for t in cols.get_mut("t").unwrap() {
            *t += by;
        }
        json_recording(&cols).unwrap()
    };
    // wholly after the plan
    let e = shifted(duration + 5.0)
        .replay(&plan, 0.0, &judge)
        .unwrap_err();
    assert!(e.message.contains("after the plan's end"), "{e}");
    // wholly before, at negative times: a finite time in the message
    let e = shifted(-(duration + 20.0))
        .replay(&plan, 0.0, &judge)
        .unwrap_err();
    assert!(e.message.contains("before the trajectory starts"), "{e}");
    assert!(!e.message.contains("inf"), "{e}");
    // negative times before a log that covers the plan are the ground before take-off
    let mut cols = positions(&frames, |_, p| p);
    cols.get_mut("t").unwrap()[0] = -1.0;
    let rep = json_recording(&cols)
        .unwrap()
        .replay(&plan, 0.0, &judge)
        .unwrap()
        .report;
    assert_eq!(rep.outcome, Outcome::Completed);
}

#[test]
fn bad_recordings_name_the_column_and_the_row() {
    let map = ColumnMap::default();
    let e = parse_csv("t,x,y,z\n0,0,0,1\n0.1,0,zero,1\n", &map).unwrap_err();
    assert_eq!(e.field, "rows[1].y");
    let cols = parse_csv("t,x,y\n0,0,0\n0.1,0,0\n", &map).unwrap();
    let opts = ReadOptions::default();
    assert_eq!(
        Recording::new(&cols, Layout::Csv, &opts).unwrap_err().field,
        "z"
    );
    let cols = parse_csv("t,x,y,z\n0,0,0,1\n0.1,0,0,1\n0.1,0,0,1\n", &map).unwrap();
    let e = Recording::new(&cols, Layout::Csv, &opts).unwrap_err();
    assert_eq!(e.field, "rows[2].t");
    assert!(e.message.contains("duplicate"), "{e}");
    let cols: Columns = [
        ("t".to_string(), vec![0.0, 0.1]),
        ("x".to_string(), vec![0.0, f64::NAN]),
        ("y".to_string(), vec![0.0, 0.0]),
        ("z".to_string(), vec![1.0, 1.0]),
    ]
    .into_iter()
    .collect();
    assert_eq!(json_recording(&cols).unwrap_err().field, "columns.x[1]");
    // huge but finite positions name their cell, not the time
    let cols = parse_csv("t,x,y,z\n0,0,0,1\n0.1,1e200,0,1\n", &map).unwrap();
    let e = Recording::new(&cols, Layout::Csv, &opts).unwrap_err();
    assert_eq!(e.field, "rows[1].x", "{e}");
    // an all-zero quaternion is no attitude
    let cols = parse_csv(
        "t,x,y,z,qx,qy,qz,qw\n0,0,0,1,0,0,0,1\n0.1,0,0,1,0,0,0,0\n",
        &map,
    )
    .unwrap();
    let e = Recording::new(&cols, Layout::Csv, &opts).unwrap_err();
    assert_eq!(e.field, "rows[1].qw", "{e}");
    // a column named twice
    let e = parse_csv("t,x,y,z,x\n0,0,0,1,0\n", &map).unwrap_err();
    assert_eq!(e.field, "header.x", "{e}");
    // a log shorter than the plan is accepted and truncated
    let (plan, frames, _, judge) = flown();
    let short: Vec<Frame> = frames.iter().take(frames.len() / 3).cloned().collect();
    let rec = read_csv(&frames_to_csv(&short));
    assert!(rec.replay(&plan, 0.0, &judge).unwrap().report.truncated);
}

#[test]
fn a_spreadsheets_byte_order_mark_and_line_ends_are_accepted() {
    let text = "\u{feff}t,x,y,z\r\n0,0,0,1\r\n0.1,0,0,1\r\n";
    let cols = parse_csv(text, &ColumnMap::default()).unwrap();
    assert_eq!(cols["t"], vec![0.0, 0.1]);
    assert_eq!(cols["z"], vec![1.0, 1.0]);
}

#[test]
fn the_header_is_bounded_before_it_is_read() {
    let map = ColumnMap::default();
    // one endless header line: refused on its length, whatever follows
    let long = format!("t,x,y,z,{}\n0,0,0,1\n", "c,".repeat(2_000_000));
    let e = parse_csv(&long, &map).unwrap_err();
    assert_eq!(e.field, "header", "{e}");
    assert!(e.message.contains("bytes"), "{e}");
    // many short names within the byte bound: refused on their number
    let names: Vec<String> = (0..MAX_COLUMNS + 1).map(|i| format!("c{i}")).collect();
    let many = format!("t,x,y,z,{}\n", names.join(","));
    assert!(many.len() < MAX_HEADER_BYTES);
    let e = parse_csv(&many, &map).unwrap_err();
    assert!(e.message.contains("columns"), "{e}");
    // only the columns read are kept
    let cols = parse_csv("t,x,y,z,junk,more\n0,0,0,1,a,b\n", &map).unwrap();
    assert_eq!(cols.keys().collect::<Vec<_>>(), ["t", "x", "y", "z"]);
}

#[test]
fn a_column_map_and_degrees_read_a_firmware_log() {
    let map = ColumnMap::parse("x:px, y:py ,z:pz,t:time,yaw:att_yaw").unwrap();
    let same = ColumnMap::parse(r#"{"x":"px","y":"py","z":"pz","t":"time","yaw":"att_yaw"}"#);
    assert_eq!(same.unwrap(), map);
    let text = "time,px,py,pz,roll,pitch,att_yaw,x\n0,0,0,1,0,0,90,7\n0.1,0,0,1,0,0,90,7\n";
    let cols = parse_csv(text, &map).unwrap();
    // the log's own "x" is not read: x is px
    assert!(!cols.contains_key("x"));
    let opts = ReadOptions {
        map,
        angles: AngleUnit::Deg,
    };
    let rec = Recording::new(&cols, Layout::Csv, &opts).unwrap();
    let yaw = rec.samples[0].rpy.unwrap()[2];
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // errors name the log's column
    let e = Recording::new(
        &parse_csv("time,px,py\n0,0,0\n", &opts.map).unwrap(),
        Layout::Csv,
        &opts,
    )
    .unwrap_err();
    assert_eq!(e.field, "pz");
    // a map naming what a recording does not read, or one column twice
    assert_eq!(
        ColumnMap::parse("height:pz").unwrap_err().field,
        "map.height"
    );
    assert_eq!(ColumnMap::parse("x:px,y:px").unwrap_err().field, "map.y");
    assert_eq!(
        ColumnMap::parse(r#"{"x":"a","x":"b"}"#).unwrap_err().field,
        "map.x"
    );
}

#[test]
fn euler_angles_and_quaternions_agree() {
    for rpy in [[0.1, -0.2, 0.3], [0.0, 0.0, 2.5], [-0.4, 0.3, -1.0]] {
        let back = rpy_of_quat(quat_of_rpy(rpy));
        for k in 0..3 {
            assert!((back[k] - rpy[k]).abs() < 1e-12, "{rpy:?} -> {back:?}");
        }
    }
}
