//! The report's three flaws (issue #20): the crash at low charge reproduced and
//! prevented by time scaling, a gusty crosswind, the battery's sanity figures, and the
//! time scaling's correctness. The examples are flown through the CLI, as a user would.

use quadflight::flight::{
    Caps, FlightDocument, FlightSpec, Frame, TimeScalingSpec, fly, plan_flight,
};
use quadflight::math::Vec4;
use quadflight::model::{BatteryParams, VehicleParams};
use quadflight::sim::Battery;
use serde_json::{Value, json};
use std::process::Command;

/// The report of `quadflight fly examples/flaws/<name>`.
fn fly_example(name: &str) -> Value {
    let path = format!("{}/examples/flaws/{name}", env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_quadflight"))
        .args(["fly", &path])
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("a JSON report")
}

fn f(r: &Value, key: &str) -> f64 {
    r[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {r}"))
}

fn spec_of(doc: Value) -> FlightSpec {
    let doc: FlightDocument = serde_json::from_value(doc).expect("document");
    doc.to_spec(&Caps::default()).expect("valid")
}

fn flight(spec: &FlightSpec) -> (quadflight::flight::FlightReport, Vec<Frame>) {
    let plan = plan_flight(spec).expect("plan");
    let mut frames = Vec::new();
    let report = fly(spec, &plan, &mut frames).expect("flies");
    (report, frames)
}

#[test]
fn the_reports_crash_happens_at_low_charge_and_time_scaling_prevents_it() {
    let full = fly_example("crash_full_battery.json");
    let low = fly_example("crash_low_battery.json");
    let scaled = fly_example("crash_low_battery_time_scaling.json");
    eprintln!(
        "full: {} miss {:.3} m, saturated {:.3}; low: {} miss {:.3} m, saturated {:.3}, \
         min {:.2} V; scaled: {} miss {:.3} m, stretch {:.3}, active {:.3}",
        full["outcome"],
        f(&full, "waypoint_max_miss_m"),
        f(&full, "saturated_fraction"),
        low["outcome"],
        f(&low, "waypoint_max_miss_m"),
        f(&low, "saturated_fraction"),
        f(&low, "battery_min_voltage_v"),
        scaled["outcome"],
        f(&scaled, "waypoint_max_miss_m"),
        f(&scaled, "time_stretch"),
        f(&scaled, "time_scaling_active_fraction"),
    );
    // on a full pack the aggressive plan is flown, every waypoint within 0.1 m
    assert_eq!(full["outcome"], "completed");
    assert_eq!(full["tracked"], true);
    assert!(f(&full, "battery_soc_end") > 0.95);
    // at 8 % charge the same flight saturates and crashes into the floor
    assert_eq!(low["outcome"], "left_bounds");
    assert!(f(&low, "waypoint_max_miss_m") > 0.3);
    assert!(f(&low, "saturated_fraction") > 5.0 * f(&full, "saturated_fraction"));
    assert!(f(&low, "battery_min_voltage_v") < f(&full, "battery_min_voltage_v"));
    // with a reference that waits it completes, every waypoint within 0.1 m, slower
    assert_eq!(scaled["outcome"], "completed");
    assert_eq!(scaled["tracked"], true);
    assert!(f(&scaled, "waypoint_max_miss_m") <= 0.1);
    let stretch = f(&scaled, "time_stretch");
    assert!(stretch > 1.2 && stretch < 5.0, "{stretch}");
    assert!(f(&scaled, "flight_time_s") > f(&full, "flight_time_s"));
    // the seed's behaviour stays the default: no time-scaling figures without it
    assert!(low.get("time_stretch").is_none() && low.get("wind_mean_mps").is_none());
}

#[test]
fn a_gusty_crosswind_pushes_the_open_loop_flight_off_and_time_scaling_recovers_the_waypoints() {
    let open = fly_example("crosswind.json");
    let scaled = fly_example("crosswind_time_scaling.json");
    eprintln!(
        "crosswind open: max error {:.3} m, miss {:.3} m, wind {:.2} m/s; scaled: max error \
         {:.3} m, miss {:.3} m, stretch {:.3}",
        f(&open, "position_max_error_m"),
        f(&open, "waypoint_max_miss_m"),
        f(&open, "wind_mean_mps"),
        f(&scaled, "position_max_error_m"),
        f(&scaled, "waypoint_max_miss_m"),
        f(&scaled, "time_stretch"),
    );
    assert_eq!(open["outcome"], "completed");
    assert!(f(&open, "position_max_error_m") > 0.2);
    assert_eq!(open["tracked"], false);
    assert!(f(&open, "wind_mean_mps") > 3.0);
    // slowing the reference lets the vehicle reach every waypoint within 0.1 m ...
    assert_eq!(scaled["outcome"], "completed");
    assert_eq!(scaled["tracked"], true);
    assert!(f(&scaled, "waypoint_max_miss_m") < 0.1);
    // ... but not the largest error: that is the steady offset of a controller without
    // integral action against the drag (eq. 10's PD term), which waiting cannot remove
    assert!(f(&scaled, "position_max_error_m") > 0.2);
}

#[test]
fn the_features_are_opt_in_and_leave_a_flight_as_it_was() {
    let doc = json!({"waypoints": [[0, 0, 0], [1, 0, 0], [1, 1, 0.5]]});
    let (report, frames) = flight(&spec_of(doc.clone()));
    let text = serde_json::to_value(&report).expect("json");
    for key in [
        "battery_soc_end",
        "battery_min_voltage_v",
        "energy_used_j",
        "wind_mean_mps",
        "time_stretch",
        "time_scaling_active_fraction",
    ] {
        assert!(text.get(key).is_none(), "{key}");
    }
    assert!(frames.iter().all(|f| !f.has_extras()));
    // enabled: false is the default
    let mut with = doc.clone();
    with["controller"] = json!({"time_scaling": {"enabled": false, "s_min": 0.5}});
    let (r2, f2) = flight(&spec_of(with.clone()));
    assert_eq!(
        r2.position_max_error_m.to_bits(),
        report.position_max_error_m.to_bits()
    );
    assert_eq!(r2.time_stretch, None);
    for (a, b) in frames.iter().zip(&f2) {
        assert_eq!(a.position, b.position);
        assert!(b.time_scale.is_none());
    }
    // wind on a vehicle without drag would move nothing: refused, naming the field and
    // the drag to set
    with["sim"] = json!({"wind": {"mean": [0, 5, 0], "turbulence": "severe", "seed": 3}});
    let doc: FlightDocument = serde_json::from_value(with.clone()).expect("document");
    let e = doc.to_spec(&Caps::default()).expect_err("no drag");
    assert_eq!(e.field, "sim.wind");
    assert!(e.message.contains("rotor_drag") && e.message.contains("body_drag"));
    with["vehicle"] = json!({"rotor_drag": true});
    let (r3, _) = flight(&spec_of(with));
    assert!(r3.wind_mean_mps.is_some_and(|w| w > 3.0));
    // the mean of the speed is at least the speed of the mean (the triangle inequality),
    // and turbulence makes it more
    let mean = r3.wind_mean_velocity_mps.expect("mean wind");
    let speed_of_mean = mean.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed_of_mean > 1.0, "{speed_of_mean}");
    assert!(
        r3.wind_mean_mps.is_some_and(|w| w > speed_of_mean),
        "{:?} vs {speed_of_mean}",
        r3.wind_mean_mps
    );
    assert_ne!(
        r3.position_max_error_m.to_bits(),
        report.position_max_error_m.to_bits(),
        "with drag, the wind moves the vehicle"
    );
}

#[test]
fn hover_draws_about_two_amps_at_about_three_point_seven_volts_for_five_to_eight_minutes() {
    let v = VehicleParams::crazyflie();
    let hover = Vec4::repeat(v.hover_rotor_speed());
    let mid = Battery::new(
        &v,
        &BatteryParams {
            initial_soc: 0.5,
            ..BatteryParams::default()
        },
    )
    .step(&hover, 1e-3);
    eprintln!(
        "hover at half charge: {:.3} A at {:.3} V",
        mid.current_a, mid.voltage_v
    );
    assert!((1.8..2.3).contains(&mid.current_a));
    assert!((3.5..3.9).contains(&mid.voltage_v));
    // the battery model alone at hover power, 0.05 s steps: cheap
    let mut b = Battery::new(&v, &BatteryParams::default());
    let dt = 0.05;
    let mut t = 0.0;
    while !b.depleted() && t < 3600.0 {
        b.step(&hover, dt);
        t += dt;
    }
    let minutes = t / 60.0;
    eprintln!(
        "a full pack hovers {minutes:.2} min, {:.0} J, ending at {:.3} V",
        b.energy_used_j(),
        b.voltage()
    );
    assert!((5.0..8.0).contains(&minutes), "{minutes}");
}

#[test]
fn a_flight_at_low_charge_saturates_earlier_than_on_a_full_pack() {
    let first_saturation = |soc: f64| {
        let (_, frames) = flight(&spec_of(json!({
            "waypoints": [[0, 0, 1], [1.5, 0, 1], [1.5, 1.2, 1], [0, 1.2, 1.3], [0, 0, 1]],
            "planner": {"k_t": 1.3},
            "vehicle": {"battery": {"soc": soc}},
            "sim": {"telemetry_rate_hz": 1000}
        })));
        frames
            .iter()
            .find(|f| f.saturated)
            .map_or(f64::INFINITY, |f| f.t)
    };
    let (full, low) = (first_saturation(1.0), first_saturation(0.08));
    eprintln!("first saturation: full {full:.3} s, low charge {low:.3} s");
    assert!(low < full, "{low} {full}");
}

/// The aggressive plan with explicit segment times, scaled by `factor`.
fn timed(factor: f64, scaling: Option<TimeScalingSpec>) -> FlightSpec {
    let times: Vec<f64> = [1.2, 1.0, 1.4].iter().map(|t| t * factor).collect();
    let mut spec = spec_of(json!({
        "waypoints": [[0, 0, 1], [1.5, 0, 1], [1.5, 1.2, 1], [0, 1.2, 1.3]],
        "planner": {"segment_times": times},
        "sim": {"telemetry_rate_hz": 100, "settle_time_s": 1}
    }));
    spec.time_scaling = scaling;
    spec
}

#[test]
fn a_rate_forced_to_a_constant_is_the_plan_with_its_segment_times_divided_by_it() {
    for c in [0.5, 0.8] {
        let forced = TimeScalingSpec {
            params: Default::default(),
            forced: Some(c),
        };
        let (rf, ff) = flight(&timed(1.0, Some(forced)));
        let (rs, fs) = flight(&timed(1.0 / c, None));
        assert_eq!(rf.outcome, rs.outcome);
        let n = ff.len().min(fs.len());
        assert!(n + 2 >= fs.len(), "{} {}", ff.len(), fs.len());
        let mut worst = 0.0f64;
        for (a, b) in ff[..n].iter().zip(&fs[..n]) {
            assert_eq!(a.t, b.t);
            for i in 0..3 {
                worst = worst
                    .max((a.position[i] - b.position[i]).abs())
                    .max((a.desired.position[i] - b.desired.position[i]).abs())
                    .max((a.desired.velocity[i] - b.desired.velocity[i]).abs());
            }
            assert_eq!(a.time_scale, Some(c));
        }
        eprintln!("forced s = {c}: largest difference {worst:.2e}");
        assert!(worst < 1e-6, "{worst}");
        assert!((rf.time_stretch.expect("stretch") - 1.0 / c).abs() < 0.01);
        assert_eq!(rf.time_scaling_active_fraction, Some(1.0));
    }
}

#[test]
fn the_rate_stays_within_its_bounds_and_trajectory_time_is_monotone_to_the_plans_end() {
    let mut doc: Value = serde_json::from_str(
        &std::fs::read_to_string(format!(
            "{}/examples/flaws/crash_low_battery_time_scaling.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("example"),
    )
    .expect("json");
    doc["sim"]["telemetry_rate_hz"] = json!(1000);
    doc["controller"]["time_scaling"]["s_min"] = json!(0.3);
    let spec = spec_of(doc);
    let duration = plan_flight(&spec).expect("plan").trajectory.duration();
    let (report, frames) = flight(&spec);
    assert_eq!(report.outcome, quadflight::flight::Outcome::Completed);
    let mut last_tau = 0.0;
    let mut lowest = 1.0f64;
    for f in &frames {
        let s = f.time_scale.expect("s in every frame");
        let tau = f.trajectory_time_s.expect("τ in every frame");
        assert!((0.3..=1.0).contains(&s), "s = {s} at {}", f.t);
        assert!(tau >= last_tau, "τ fell at {}", f.t);
        assert!(tau <= duration);
        lowest = lowest.min(s);
        last_tau = tau;
    }
    eprintln!("lowest s {lowest:.3}, τ end {last_tau} of {duration}");
    assert!(lowest < 0.9, "the governor never acted");
    assert_eq!(last_tau, duration);
}

/// An example's document with `controller.replan` on, and `patch` applied to it.
fn with_replan(name: &str, patch: impl FnOnce(&mut Value)) -> FlightSpec {
    let path = format!("{}/examples/flaws/{name}", env!("CARGO_MANIFEST_DIR"));
    let mut doc: Value =
        serde_json::from_str(&std::fs::read_to_string(path).expect("example")).expect("json");
    doc["controller"]["replan"] = json!({"enabled": true});
    patch(&mut doc);
    spec_of(doc)
}

#[test]
fn replanning_behind_time_scaling_brings_the_crosswind_flight_closer_to_its_reference() {
    let scaled = fly_example("crosswind_time_scaling.json");
    let spec = with_replan("crosswind_time_scaling.json", |_| {});
    let duration = plan_flight(&spec).expect("plan").trajectory.duration();
    let (both, frames) = flight(&spec);
    eprintln!(
        "crosswind, time scaling: miss {:.3} m, max error {:.3} m, stretch {:.3}; with \
         re-planning: miss {:.3} m, max error {:.3} m, stretch {:.3}, {} replans",
        f(&scaled, "waypoint_max_miss_m"),
        f(&scaled, "position_max_error_m"),
        f(&scaled, "time_stretch"),
        both.waypoint_max_miss_m.unwrap_or(f64::NAN),
        both.position_max_error_m,
        both.time_stretch.unwrap_or(0.0),
        both.replans,
    );
    assert_eq!(scaled["replans"], 0, "off by default, and reported as 0");
    assert!(both.replans > 0);
    assert_eq!(both.outcome, quadflight::flight::Outcome::Completed);
    assert!(
        both.tracked && both.waypoint_max_miss_m.is_some_and(|m| m <= 0.1),
        "{both:?}"
    );
    // the vehicle stays closer to what it is asked to fly, and waits less for it
    assert!(both.position_max_error_m < 0.8 * f(&scaled, "position_max_error_m"));
    assert!(both.time_stretch.expect("stretch") < f(&scaled, "time_stretch"));
    // s within its bounds, τ monotone to the plan's end
    let mut last_tau = 0.0;
    for fr in &frames {
        let (s, tau) = (fr.time_scale.expect("s"), fr.trajectory_time_s.expect("τ"));
        assert!((0.2..=1.0).contains(&s) && tau >= last_tau && tau <= duration);
        last_tau = tau;
    }
    assert_eq!(last_tau, duration);
}

#[test]
fn the_replanned_reference_starts_at_the_vehicles_state_and_rejoins_the_plan_continuously() {
    use quadflight::control::replan::Replacement;
    use quadflight::math::Vec3;
    // every physics step a frame; no sensor noise, so the controller sees the true state
    // a draw of the turbulence this flight completes in with re-planning alone
    let spec = with_replan("crosswind.json", |d| {
        d["sim"]["telemetry_rate_hz"] = json!(1000);
        d["sim"]["wind"]["seed"] = json!(2);
    });
    let plan = plan_flight(&spec).expect("plan");
    let traj = &plan.trajectory;
    let (report, frames) = flight(&spec);
    let v3 = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
    // a re-plan puts the reference exactly on the vehicle: position, velocity and
    // acceleration (no time scaling here, so τ = t and s = 1)
    let switches: Vec<usize> = (1..frames.len())
        .filter(|&i| frames[i].desired.position == frames[i].position)
        .collect();
    assert_eq!(switches.len() as u64, report.replans, "{switches:?}");
    let mut rejoined = 0;
    for (n, &i) in switches.iter().enumerate() {
        let fr = &frames[i];
        assert_eq!(fr.desired.velocity, fr.velocity, "velocity at {}", fr.t);
        assert_eq!(
            fr.desired.acceleration, fr.acceleration,
            "acceleration at {}",
            fr.t
        );
        // the rest of the segment is the closed-form quintic from that state to the
        // plan's next waypoint, which it meets with the plan's velocity and acceleration
        let starts = traj.segment_starts();
        let seg = starts.partition_point(|s| *s <= fr.t) - 1;
        let end = starts[seg] + traj.segment_durations()[seg];
        let at_end = traj.eval(end);
        let rep = Replacement::new(
            fr.t,
            end,
            [v3(fr.position), v3(fr.velocity), v3(fr.acceleration)],
            [at_end.position, at_end.velocity, at_end.acceleration],
        );
        let [p, v, a, _, _] = rep.eval(end);
        assert!(
            (p - at_end.position).norm() < 1e-9,
            "position at the waypoint"
        );
        assert!(
            (v - at_end.velocity).norm() < 1e-9,
            "velocity at the waypoint"
        );
        assert!(
            (a - at_end.acceleration).norm() < 1e-8,
            "acceleration at the waypoint"
        );
        // and it is what the controller was given until then (control updates are every
        // other physics step, the even frames)
        let until = switches.get(n + 1).map_or(end, |&j| frames[j].t.min(end));
        let mut checked = 0;
        for g in frames.iter().skip(i).step_by(2).take_while(|g| g.t < until) {
            let [p, v, a, _, _] = rep.eval(g.t);
            let d = &g.desired;
            assert!((p - v3(d.position)).norm() < 1e-12, "position at {}", g.t);
            assert!((v - v3(d.velocity)).norm() < 1e-12, "velocity at {}", g.t);
            assert!(
                (a - v3(d.acceleration)).norm() < 1e-12,
                "acceleration at {}",
                g.t
            );
            checked += 1;
        }
        assert!(checked > 10, "{checked}");
        // after the waypoint the plan is back, and the reference did not jump there
        if until == end
            && let Some(after) = frames.iter().skip(i).step_by(2).find(|g| g.t >= end)
        {
            let plan_now = traj.eval(after.t);
            assert!((plan_now.position - v3(after.desired.position)).norm() < 1e-9);
            let [p, v, a, _, _] = rep.eval(end);
            let dt = after.t - end;
            assert!((v3(after.desired.position) - p).norm() <= 2.0 * v.norm() * dt + 1e-9);
            assert!((v3(after.desired.velocity) - v).norm() <= 2.0 * a.norm() * dt + 0.01);
            rejoined += 1;
        }
    }
    assert!(rejoined > 0);
}

#[test]
fn replanning_is_off_by_default_validated_and_changes_nothing_when_off() {
    let doc = json!({
        "waypoints": [[0, 0, 1], [1.5, 0, 1], [1.5, 1.2, 1]],
        "vehicle": {"rotor_drag": true},
        "sim": {"wind": {"mean": [0, 3, 0], "turbulence": "moderate", "seed": 5}},
        "controller": {"time_scaling": {"enabled": true}}
    });
    let (plain, plain_frames) = flight(&spec_of(doc.clone()));
    let mut off = doc.clone();
    off["controller"]["replan"] = json!({"enabled": false, "error_threshold_m": 0.01});
    let (r_off, f_off) = flight(&spec_of(off));
    assert_eq!(r_off, plain);
    assert_eq!(plain.replans, 0);
    assert_eq!(f_off, plain_frames);
    // each option is checked, enabled or not, naming its field
    for (field, value) in [
        ("error_threshold_m", json!(0)),
        ("min_interval_s", json!(-1)),
        ("min_remaining_s", json!(1e9)),
    ] {
        let mut bad = doc.clone();
        bad["controller"]["replan"] = json!({ field: value });
        let doc: FlightDocument = serde_json::from_value(bad).expect("document");
        let e = doc.to_spec(&Caps::default()).expect_err("rejected");
        assert_eq!(e.field, format!("controller.replan.{field}"));
    }
    let mut unknown = doc;
    unknown["controller"]["replan"] = json!({"threshold": 0.2});
    assert!(serde_json::from_value::<FlightDocument>(unknown).is_err());
}
