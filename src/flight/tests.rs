//! End-to-end flights with the seed's gains and defaults.

use super::*;
use crate::flight::doc::Caps;
use std::ops::ControlFlow;

fn spec(json: serde_json::Value) -> FlightSpec {
    let doc: FlightDocument = serde_json::from_value(json).expect("valid document");
    doc.to_spec(&Caps::default()).expect("valid spec")
}

fn run(json: serde_json::Value) -> (FlightReport, Vec<Frame>) {
    let s = spec(json);
    let plan = plan_flight(&s).expect("plannable");
    let mut frames = Vec::new();
    let report = fly(&s, &plan, &mut frames).expect("flyable");
    (report, frames)
}

const SQUARE: &str = "[[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]]";

fn square() -> serde_json::Value {
    serde_json::json!({ "waypoints": serde_json::from_str::<serde_json::Value>(SQUARE).expect("json") })
}

#[test]
fn square_climb_tracks_within_centimetres() {
    let (r, frames) = run(square());
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(
        r.position_rms_error_m < 0.03,
        "rms {}",
        r.position_rms_error_m
    );
    assert!(
        r.position_max_error_m < 0.06,
        "max {}",
        r.position_max_error_m
    );
    assert!(
        r.waypoint_max_miss_m.expect("waypoints") < 0.05,
        "miss {:?}",
        r.waypoint_max_miss_m
    );
    assert!(
        r.final_position_error_m < 0.02,
        "final {}",
        r.final_position_error_m
    );
    assert_eq!(r.saturated_fraction, 0.0);
    // Table I relations
    assert!((r.average_speed_mps - r.distance_flown_m / r.flight_time_s).abs() < 1e-12);
    assert!(r.distance_flown_m > 0.98 * r.planned_distance_m);
    assert!(r.distance_flown_m < 1.05 * r.planned_distance_m);
    assert!(
        r.planned_distance_m > 10.0,
        "the square is 10 m of straight lines"
    );
    // frames at 100 Hz over trajectory + 2 s settle, in time order
    let expect = ((r.trajectory_duration_s + 2.0) * 100.0).round() as usize;
    assert!(
        (frames.len() as i64 - expect as i64).abs() <= 2,
        "{} frames",
        frames.len()
    );
    assert!(frames.windows(2).all(|w| w[1].t > w[0].t));
    let last = frames.last().expect("frames");
    assert!((last.t - r.sim_time_s).abs() < 1e-9);
    // desired follows the plan: ends at the last waypoint at rest
    assert!((last.desired.position[2] - 2.0).abs() < 1e-12);
    assert!(last.desired.velocity.iter().all(|v| v.abs() < 1e-12));
    // the quaternion is a unit quaternion
    for f in &frames {
        let n: f64 = f.orientation.iter().map(|q| q * q).sum();
        assert!((n - 1.0).abs() < 1e-12);
    }
}

#[test]
fn grid_samples_are_cleaned_and_flown() {
    // equally spaced samples along lines, as a grid planner emits
    let mut wps = Vec::new();
    for i in 0..=10 {
        wps.push(vec![f64::from(i) * 0.2, 0.0, 1.0]);
    }
    for j in 1..=10 {
        wps.push(vec![2.0, f64::from(j) * 0.2, 1.0]);
    }
    for k in 1..=5 {
        wps.push(vec![2.0, 2.0, 1.0 + f64::from(k) * 0.2]);
    }
    let (r, _) = run(serde_json::json!({ "waypoints": wps }));
    assert_eq!(r.waypoints_kept, 4, "start, two corners, end");
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(
        r.position_rms_error_m < 0.03,
        "rms {}",
        r.position_rms_error_m
    );
    assert!(
        r.waypoint_max_miss_m.expect("waypoints") < 0.05,
        "miss {:?}",
        r.waypoint_max_miss_m
    );
    assert!(r.final_position_error_m < 0.02);
}

#[test]
fn short_segment_of_five_centimetres() {
    let (r, _) = run(serde_json::json!({
        "waypoints": [[0,0,1],[1,0,1],[1.05,0,1],[1.05,1,1]]
    }));
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(
        r.position_max_error_m < 0.08,
        "max {}",
        r.position_max_error_m
    );
    assert!(
        r.waypoint_max_miss_m.expect("waypoints") < 0.05,
        "miss {:?}",
        r.waypoint_max_miss_m
    );
    assert!(r.final_position_error_m < 0.02);
}

#[test]
fn same_spec_gives_bit_identical_output() {
    let doc = serde_json::json!({
        "waypoints": [[0,0,0],[1,1,1],[2,0,1]],
        "sim": {"noise": {"position_std_m": 0.003, "rate_std_radps": 0.01, "seed": 11}}
    });
    let (a, fa) = run(doc.clone());
    let (b, fb) = run(doc);
    assert_eq!(a, b);
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x, y);
    }
    let (c, _) = run(serde_json::json!({
        "waypoints": [[0,0,0],[1,1,1],[2,0,1]],
        "sim": {"noise": {"position_std_m": 0.003, "rate_std_radps": 0.01, "seed": 12}}
    }));
    assert_ne!(
        a.position_rms_error_m, c.position_rms_error_m,
        "the seed matters"
    );
}

#[test]
fn crazyflie_x_needs_softer_gains_than_the_seeds() {
    // With a 72 ms motor lag the seed's attitude gains (K_R = 180, ω_n ≈ 13 rad/s) are
    // faster than the motors: the loop is unstable, and the vehicle loses control (an
    // outcome) before it would diverge.
    let mut doc = square();
    doc["vehicle"] = serde_json::json!({"preset": "crazyflie-x"});
    let (r, _) = run(doc.clone());
    assert_eq!(r.outcome, Outcome::LostControl, "{r:?}");
    assert!(!r.tracked);
    // softer attitude and position gains fly it
    doc["controller"] = serde_json::json!({
        "kp": [4, 4, 6], "kd": [3.5, 3.5, 5], "kr": [50, 50, 50], "kw": [9, 9, 9], "gyroscopic": true
    });
    let (r, _) = run(doc);
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(
        r.position_rms_error_m < 0.1,
        "rms {}",
        r.position_rms_error_m
    );
    assert!(
        r.final_position_error_m < 0.02,
        "final {}",
        r.final_position_error_m
    );
    // and without the lag the seed's gains do
    let mut doc = square();
    doc["vehicle"] = serde_json::json!({"preset": "crazyflie-x", "motor_lag": false});
    let (r, _) = run(doc);
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(
        r.position_rms_error_m < 0.03,
        "rms {}",
        r.position_rms_error_m
    );
}

#[test]
fn feedforward_does_not_hurt_tracking() {
    let (plain, _) = run(square());
    let mut doc = square();
    doc["controller"] = serde_json::json!({"feedforward": true, "gyroscopic": true});
    let (ff, _) = run(doc);
    assert_eq!(ff.outcome, Outcome::Completed);
    assert!(
        ff.position_rms_error_m <= plain.position_rms_error_m * 1.05,
        "feed-forward {} vs plain {}",
        ff.position_rms_error_m,
        plain.position_rms_error_m
    );
}

#[test]
fn ceiling_ends_the_flight_left_bounds() {
    let mut doc = square();
    doc["sim"] = serde_json::json!({"bounds": {"ceiling": 1.0}});
    let (r, _) = run(doc);
    assert_eq!(r.outcome, Outcome::LeftBounds);
    assert!(r.sim_time_s < r.trajectory_duration_s);
}

#[test]
fn budget_ends_the_flight_timeout() {
    let mut doc = square();
    doc["sim"] = serde_json::json!({"max_time_s": 3.0});
    let (r, frames) = run(doc);
    assert_eq!(r.outcome, Outcome::Timeout);
    assert!((r.sim_time_s - 3.0).abs() < 1e-9);
    assert!((frames.last().expect("frames").t - 3.0).abs() < 1e-9);
}

#[test]
fn absurd_initial_speed_is_diverged_not_a_panic() {
    let mut doc = square();
    doc["sim"] = serde_json::json!({"initial_state": {"velocity": [30, 0, 0]}});
    let (r, _) = run(doc);
    assert_eq!(r.outcome, Outcome::Diverged);
    assert_eq!(r.divergence, Some(Divergence::Speed));
}

#[test]
fn weak_motors_saturate_and_are_reported() {
    let mut doc = square();
    doc["planner"] = serde_json::json!({"k_t": 3.0});
    doc["vehicle"] = serde_json::json!({"rotor_speed_max": 1900});
    let (r, _) = run(doc);
    assert!(r.saturated_fraction > 0.0);
    assert_eq!(r.plan_feasible, Some(false));
}

struct StopAfter(usize, Vec<Frame>);

impl TelemetrySink for StopAfter {
    fn frame(&mut self, f: &Frame) -> ControlFlow<()> {
        self.1.push(*f);
        if self.1.len() >= self.0 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

struct CancelFlag(u32);

impl TelemetrySink for CancelFlag {
    fn frame(&mut self, _f: &Frame) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
    fn cancelled(&mut self) -> bool {
        self.0 += 1;
        self.0 > 50
    }
}

#[test]
fn the_sink_can_stop_the_flight() {
    let s = spec(square());
    let plan = plan_flight(&s).expect("plannable");
    let mut sink = StopAfter(25, Vec::new());
    let r = fly(&s, &plan, &mut sink).expect("flyable");
    assert_eq!(r.outcome, Outcome::Cancelled);
    assert_eq!(sink.1.len(), 25);
    let mut flag = CancelFlag(0);
    let r = fly(&s, &plan, &mut flag).expect("flyable");
    assert_eq!(r.outcome, Outcome::Cancelled);
    assert!((r.sim_time_s - 0.5).abs() < 0.02, "{}", r.sim_time_s);
}

#[test]
fn telemetry_rates_follow_the_settings() {
    let mut doc = square();
    doc["sim"] = serde_json::json!({"telemetry_rate_hz": 20, "settle_time_s": 0.5});
    let (r, frames) = run(doc);
    let expect = ((r.trajectory_duration_s + 0.5) * 20.0).round() as usize;
    assert!((frames.len() as i64 - expect as i64).abs() <= 2);
    let mut doc = square();
    doc["sim"] = serde_json::json!({"telemetry_rate_hz": 0});
    let (_, frames) = run(doc);
    assert_eq!(frames.len(), 2, "first and last only");
}

#[test]
fn gravity_factor_raises_hover_thrust_and_height() {
    let doc = serde_json::json!({
        "waypoints": [[0,0,1],[0.01,0,1]],
        "controller": {"gravity_factor": 1.12},
        "sim": {"settle_time_s": 3.0}
    });
    let (_, frames) = run(doc);
    let last = frames.last().expect("frames");
    // with the factor and an exact model the vehicle settles above the target: the
    // seed's hardware needed it to offset unmodelled losses
    assert!(last.position[2] > 1.0 + 0.05, "z {}", last.position[2]);
    let expect = 0.12 * 9.81 / 15.0; // K_p z Δz = 0.12 g
    assert!(
        (last.position[2] - 1.0 - expect).abs() < 0.01,
        "z {}",
        last.position[2]
    );
}

#[test]
fn a_non_finite_divergence_reports_finite_numbers() {
    // absurd vehicles whose state turns NaN within a few steps (the documents refuse them,
    // the engine must still survive them): the diverging step must not add NaN to the
    // distance flown (and so the average speed), since JSON cannot carry NaN and the
    // stored report would be lost
    let base = spec(serde_json::json!({"waypoints": [[0, 0, 1], [1, 0, 1], [1, 1, 1]]}));
    type Make = fn(&mut crate::model::VehicleParams);
    let absurd: [(&str, Make); 3] = [
        // Euler's gyroscopic coefficient (I_z − I_y)/I_x overflows with the first rates
        ("inertia 1e-300", |v| v.inertia.x = 1e-300),
        ("motor time constant 1e-300", |v| {
            v.motor_time_constant_s = Some(1e-300)
        }),
        ("rotor drag 1e300", |v| {
            v.rotor_drag = Some(crate::model::RotorDrag {
                k_d: 1e300,
                k_z: 1e300,
            })
        }),
    ];
    for (vehicle, make) in absurd {
        let mut s = base.clone();
        make(&mut s.vehicle);
        let plan = plan_flight(&s).expect("plannable");
        let r = fly(&s, &plan, &mut Vec::new()).expect("flyable");
        assert_eq!(r.outcome, Outcome::Diverged, "{vehicle}");
        assert_eq!(r.divergence, Some(Divergence::NonFinite));
        let v = serde_json::to_value(&r).expect("json");
        // null only where it means "none": no world, so no contact and no clearance
        for (k, x) in v.as_object().expect("object") {
            let by_design = ["collision", "min_clearance_m"].contains(&k.as_str());
            assert!(
                by_design || !x.is_null(),
                "{vehicle}: {k} is not finite: {r:?}"
            );
        }
        assert!(r.distance_flown_m.is_finite() && r.average_speed_mps.is_finite());
        assert!(
            r.flight_time_s < r.sim_time_s,
            "the diverging step is not counted"
        );
        let back: FlightReport = serde_json::from_value(v).expect("the report reads back");
        assert_eq!(back.outcome, Outcome::Diverged);
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn avx_and_portable_flights_are_bit_identical() {
    use super::run::{fly_avx2, fly_portable};
    if !crate::math::lanes::avx2_or_skip("avx_and_portable_flights_are_bit_identical") {
        return;
    }
    let docs = [
        square(),
        serde_json::json!({
            "waypoints": [[0,0,0],[1,1,1],[2,0,1]],
            "sim": {"noise": {"position_std_m": 0.003, "rate_std_radps": 0.01, "seed": 11}}
        }),
        serde_json::json!({
            "waypoints": [[0,0,1,0],[1,1,1.5,1.2],[2,0,1,-0.7]],
            "controller": {"feedforward": true, "gyroscopic": true}
        }),
        serde_json::json!({
            "waypoints": [[0,0,0],[3,0,2]],
            "planner": {"segment_times": [0.9]}
        }),
        serde_json::json!({
            "waypoints": [[0,0,0],[1,1,1]],
            "vehicle": {"preset": "crazyflie-x"},
            "controller": {"kp": [4,4,6], "kd": [3,3,4], "kr": [60,60,60], "kw": [5,5,5]}
        }),
    ];
    for doc in docs {
        let s = spec(doc.clone());
        let plan = plan_flight(&s).expect("plannable");
        let (mut fa, mut fp) = (Vec::new(), Vec::new());
        // SAFETY: AVX2 was detected above.
        let a = unsafe { fly_avx2(&s, &plan, &mut fa) }.expect("flyable");
        let p = fly_portable(&s, &plan, &mut fp).expect("flyable");
        // Debug prints the shortest round-trip form, so equal text is equal bits
        assert_eq!(format!("{a:?}"), format!("{p:?}"), "{doc}");
        assert_eq!(fa.len(), fp.len());
        for (x, y) in fa.iter().zip(&fp) {
            assert_eq!(format!("{x:?}"), format!("{y:?}"), "{doc}");
        }
    }
}

#[test]
fn the_telemetry_rate_does_not_change_the_flight() {
    // frames read the vehicle's state and acceleration; they must never feed back into
    // the physics, so the flight comes out the same bits whatever the frame rate
    let with_rate = |hz: f64| {
        let mut doc = square();
        doc["sim"] = serde_json::json!({ "telemetry_rate_hz": hz });
        let (mut r, frames) = run(doc);
        let last = *frames.last().expect("a last frame");
        r.frames = 0;
        (r, last)
    };
    let (a, fa) = with_rate(1000.0);
    for hz in [100.0, 8.0, 1.0] {
        let (b, fb) = with_rate(hz);
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "report at {hz} Hz");
        assert_eq!(
            format!("{fa:?}"),
            format!("{fb:?}"),
            "final frame at {hz} Hz"
        );
    }
}

#[test]
fn unsaturated_mixing_drives_the_vehicle_with_the_commanded_wrench() {
    // the flight loop takes the drive from the wrench when no rotor saturates; that must
    // be what the mixed rotor speeds produce through eqs. (5)–(8)
    use crate::control::Mixer;
    use crate::sim::Dynamics;
    for preset in [crate::model::VehicleParams::crazyflie(), {
        let mut x = crate::model::VehicleParams::crazyflie_x();
        x.motor_time_constant_s = None;
        x.rotor_drag = None;
        x
    }] {
        let dynamics = Dynamics::new(&preset);
        let mixer = Mixer::new(&preset).expect("mixable");
        let hover = preset.mass_kg * preset.gravity;
        let mut checked = 0;
        for i in 0..400 {
            let f = (i as f64 * 0.618_034).fract();
            let g = (i as f64 * 0.414_214).fract() - 0.5;
            let h = (i as f64 * 0.732_051).fract() - 0.5;
            let u1 = hover * (0.3 + 1.2 * f);
            let u2 = crate::math::Vec3::new(2e-4 * g, -2e-4 * h, 2e-6 * (g + h));
            let mix = mixer.mix(u1, &u2);
            if mix.clamped > 0 {
                continue;
            }
            let sq = crate::sim::squares(&mix.rotor_speeds);
            let from_rotors = dynamics.drive_of_squares::<crate::math::lanes::Scalar>(&sq);
            let from_wrench = dynamics.drive_of_wrench(u1, &u2);
            for k in 0..4 {
                // the yaw moment is a difference of four k_m ω² terms, each much larger
                // than the result: allow for that cancellation
                let scale = from_rotors[k].abs().max(if k == 3 { 1.0 } else { 1e-3 });
                assert!(
                    (from_rotors[k] - from_wrench[k]).abs() <= 1e-10 * scale,
                    "{k}: {} vs {}",
                    from_rotors[k],
                    from_wrench[k]
                );
            }
            checked += 1;
        }
        assert!(checked > 300, "mostly unsaturated: {checked}");
    }
}

#[test]
fn outcomes_serialise_as_the_engines_names() {
    // stored reports and clients read these strings: they are the engine's names, and a
    // divergence's cause is a field of its own
    use crate::sim::{self, Divergence as D};
    let cases = [
        (sim::Outcome::Completed, None),
        (sim::Outcome::Diverged(D::NonFinite), Some("non_finite")),
        (sim::Outcome::Diverged(D::Speed), Some("speed")),
        (sim::Outcome::Diverged(D::BodyRate), Some("body_rate")),
        (sim::Outcome::LeftBounds, None),
        (sim::Outcome::Timeout, None),
        (sim::Outcome::Cancelled, None),
    ];
    for (engine, cause) in cases {
        let (outcome, divergence) = Outcome::of(engine);
        assert_eq!(outcome.as_str(), engine.as_str());
        let json = serde_json::to_value(outcome).expect("json");
        assert_eq!(json, serde_json::json!(engine.as_str()));
        assert_eq!(
            serde_json::from_value::<Outcome>(json).expect("reads back"),
            outcome
        );
        let cause_json = divergence.map(|d| serde_json::to_value(d).expect("json"));
        assert_eq!(
            cause_json,
            cause.map(|c| serde_json::json!(c)),
            "{engine:?}"
        );
    }
}
