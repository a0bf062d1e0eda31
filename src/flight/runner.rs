//! The flight loop: plan, then fly the plan under the controller at fixed steps,
//! emitting frames and accumulating the report's metrics.

use super::doc::{FlightSpec, SpecError};
use super::report::FlightReport;
use super::telemetry::{Desired, Frame, TelemetrySink};
use crate::control::{Controller, Reference};
use crate::math::lanes::{Lanes, Scalar};
use crate::math::{Vec3, euler_rpy};
use crate::model::State;
use crate::planner::{
    FlatOutput, KinematicsCursor, Plan, PlannerOptions, ThrustLimit, Waypoint, plan,
};
use crate::sim::{Divergence, Dynamics, Outcome, Sensor, check, squares};
use std::ops::ControlFlow;

/// The thrust limit of a vehicle for the planner's feasibility check.
pub fn thrust_limit(v: &crate::model::VehicleParams) -> ThrustLimit {
    ThrustLimit {
        mass_kg: v.mass_kg,
        gravity_mps2: v.gravity,
        max_thrust_n: v.max_collective_thrust(),
    }
}

/// Plan the trajectory for a set of waypoints and a vehicle.
pub fn plan_waypoints(
    waypoints: &[Waypoint],
    options: &PlannerOptions,
    vehicle: &crate::model::VehicleParams,
) -> Result<Plan, SpecError> {
    Ok(plan(waypoints, options, &thrust_limit(vehicle))?)
}

/// Plan the trajectory of a flight spec.
pub fn plan_flight(spec: &FlightSpec) -> Result<Plan, SpecError> {
    plan_waypoints(&spec.waypoints, &spec.planner, &spec.vehicle)
}

fn reference(f: &FlatOutput) -> Reference {
    Reference {
        position: f.position,
        velocity: f.velocity,
        acceleration: f.acceleration,
        jerk: f.jerk,
        snap: f.snap,
        yaw: f.yaw,
        yaw_rate: f.yaw_rate,
        yaw_acceleration: f.yaw_acceleration,
    }
}

fn a3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn frame(t: f64, s: &State, acc: &Vec3, r: &Reference, thrust: f64, saturated: bool) -> Frame {
    let q = s.attitude.coords;
    Frame {
        t,
        position: a3(&s.position),
        velocity: a3(&s.velocity),
        acceleration: a3(acc),
        orientation: [q.x, q.y, q.z, q.w],
        euler: a3(&euler_rpy(&s.attitude)),
        angular_velocity: a3(&s.angular_velocity),
        desired: Desired {
            position: a3(&r.position),
            velocity: a3(&r.velocity),
            acceleration: a3(&r.acceleration),
            yaw: r.yaw,
        },
        rotor_speeds: [
            s.rotor_speeds[0],
            s.rotor_speeds[1],
            s.rotor_speeds[2],
            s.rotor_speeds[3],
        ],
        thrust,
        saturated,
    }
}

/// Fly `plan` as `spec` says, sending frames to `sink`. Never panics on a bad flight:
/// divergence, leaving the box, running out of time and cancellation are outcomes.
///
/// The only error is a rotor layout that cannot be mixed, which
/// [`VehicleParams::validate`](crate::model::VehicleParams::validate) already rejects.
pub fn fly(
    spec: &FlightSpec,
    plan: &Plan,
    sink: &mut dyn TelemetrySink,
) -> Result<FlightReport, SpecError> {
    #[cfg(target_arch = "x86_64")]
    if crate::math::lanes::avx_available() {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { fly_avx2(spec, plan, sink) };
    }
    fly_portable(spec, plan, sink)
}

/// The flight loop compiled for AVX2, with the physics on 256-bit registers. Rust never
/// fuses a multiply and an add on its own, and the lanes compute the same expressions,
/// so this gives bit for bit what [`fly_portable`] gives (tested).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(crate) fn fly_avx2(
    spec: &FlightSpec,
    plan: &Plan,
    sink: &mut dyn TelemetrySink,
) -> Result<FlightReport, SpecError> {
    fly_impl::<crate::math::lanes::Avx>(spec, plan, sink)
}

/// The flight loop for any CPU.
pub(crate) fn fly_portable(
    spec: &FlightSpec,
    plan: &Plan,
    sink: &mut dyn TelemetrySink,
) -> Result<FlightReport, SpecError> {
    fly_impl::<Scalar>(spec, plan, sink)
}

#[inline(always)]
fn fly_impl<L: Lanes>(
    spec: &FlightSpec,
    plan: &Plan,
    sink: &mut dyn TelemetrySink,
) -> Result<FlightReport, SpecError> {
    let v = &spec.vehicle;
    let sim = &spec.sim;
    let dynamics = Dynamics::new(v);
    let controller = Controller::new(v, spec.gains)
        .ok_or_else(|| SpecError::new("vehicle.rotors", "the rotor layout cannot be mixed"))?;
    let traj = &plan.trajectory;
    let duration = traj.duration();
    let dt = sim.physics_dt;
    let first = plan.waypoints.first().copied().unwrap_or(Waypoint {
        position: Vec3::zeros(),
        yaw: 0.0,
    });
    let last = plan.waypoints.last().copied().unwrap_or(first);
    let mut state = State::at_rest(
        sim.initial_position.unwrap_or(first.position),
        sim.initial_yaw.unwrap_or(first.yaw),
        v.hover_rotor_speed()
            .clamp(v.rotor_speed_min, v.rotor_speed_max),
    );
    state.velocity = sim.initial_velocity;
    let mut sensor = sim.noise.map(Sensor::new);

    let wanted = duration + sim.settle_time_s;
    let budget = sim.max_time_s.unwrap_or(f64::INFINITY);
    let end_time = wanted.min(budget);
    let steps = (end_time / dt - 1e-9).ceil().max(0.0) as u64;
    let control_every = u64::from(sim.control_every.max(1));
    let tel_every = u64::from(sim.telemetry_every);
    let cancel_every = ((0.01 / dt).round() as u64).max(1);

    // waypoint closest approach, each over [t_{j-1}, t_{j+1}]
    let n_wp = plan.waypoints.len();
    let mut miss = vec![f64::INFINITY; n_wp];

    let mut cursor = 0usize;
    let mut kinematics = KinematicsCursor::<L>::default();
    // jerk and snap feed only the flatness feed-forward
    let needs_snap = spec.gains.feedforward;
    let mut r = Reference::default();
    let mut rotor_cmd = state.rotor_speeds;
    let mut drive = [0.0; 4];
    let mut saturated = false;
    let mut outcome = Outcome::Completed;
    let (mut err2_sum, mut err_max) = (0.0f64, 0.0f64);
    let (mut control_steps, mut saturated_steps, mut frames) = (0u64, 0u64, 0u64);
    let (mut dist, mut max_speed, mut min_cos_tilt, mut peak_thrust) =
        (0.0f64, 0.0f64, 1.0f64, 0.0f64);
    let mut t_flown_traj = 0.0;
    let mut k = 0u64;
    let mut last_frame_k = None;
    // the same sum, in the same order, as Σ k_f ω²
    let thrust_of = |s: &State| {
        let w = &s.rotor_speeds;
        0.0 + v.k_f * w[0] * w[0] + v.k_f * w[1] * w[1] + v.k_f * w[2] * w[2] + v.k_f * w[3] * w[3]
    };
    let lagged = v.motor_time_constant_s.is_some();
    let mut thrust_now = thrust_of(&state);

    // countdowns instead of a division per step
    let (mut to_control, mut to_cancel, mut to_frame) = (0u64, 0u64, 0u64);
    let mut v0 = state.velocity.norm();
    while k < steps {
        // k < 2⁵³, so the signed conversion (one instruction) is exact
        let t = k as i64 as f64 * dt;
        let control_now = to_control == 0;
        if control_now {
            to_control = control_every;
        }
        to_control -= 1;
        if control_now {
            r = reference(&if needs_snap {
                traj.eval_from(t, &mut cursor)
            } else {
                let o = kinematics.eval(traj, t);
                cursor = kinematics.segment();
                o
            });
            let noisy;
            let measured = match sensor.as_mut() {
                Some(sn) => {
                    noisy = sn.measure(&state);
                    &noisy
                }
                None => &state,
            };
            let c = controller.update(measured, &r);
            let (clamped, n) = dynamics.clamp_command(&c.mix.rotor_speeds);
            rotor_cmd = clamped;
            // The seed model's drive [u2/I, u1/m] for the steps to the next update.
            // Unsaturated, the rotors produce exactly the commanded wrench (A·A⁻¹ = I),
            // so it is taken from the wrench and the mixer's square roots stay off the
            // chain from one step to the next; otherwise from ω² of the clamped rotors
            // (the mixer's F/k_f, or the square of a speed the limits changed).
            drive = if c.mix.clamped == 0 && n == 0 {
                dynamics.drive_of_wrench(c.thrust, &c.moment)
            } else {
                let sq = if n == 0 {
                    c.mix.rotor_speeds_sq.into()
                } else {
                    squares(&clamped)
                };
                dynamics.drive_of_squares::<L>(&sq)
            };
            saturated = c.mix.clamped > 0 || n > 0;
            saturated_steps += u64::from(saturated);
            control_steps += 1;
            let e = (state.position - r.position).norm();
            err2_sum += e * e;
            err_max = err_max.max(e);
            // closest approach to the waypoints around the current segment
            if n_wp > 0 {
                let seg = cursor.min(n_wp.saturating_sub(2));
                let (lo, hi) = if t >= duration {
                    (n_wp - 1, n_wp - 1)
                } else {
                    (seg, seg + 1)
                };
                // at most two waypoints: a plain index loop, not an iterator chain
                #[allow(clippy::needless_range_loop)]
                for j in lo..=hi {
                    let d = (state.position - plan.waypoints[j].position).norm();
                    if d < miss[j] {
                        miss[j] = d;
                    }
                }
            }
        }
        if to_cancel == 0 {
            to_cancel = cancel_every;
            if sink.cancelled() {
                outcome = Outcome::Cancelled;
                break;
            }
        }
        to_cancel -= 1;
        let frame_now = to_frame == 0 && (k == 0 || tel_every > 0);
        if to_frame == 0 {
            to_frame = tel_every.max(1);
        }
        to_frame -= 1;
        if frame_now {
            let acc = dynamics.acceleration(&state);
            let f = frame(t, &state, &acc, &r, thrust_of(&state), saturated);
            frames += 1;
            last_frame_k = Some(k);
            if let ControlFlow::Break(()) = sink.frame(&f) {
                outcome = Outcome::Cancelled;
                break;
            }
        }
        dynamics.step_with_drive::<L>(&mut state, &rotor_cmd, &drive, dt);
        k += 1;
        let v1 = state.velocity.norm();
        // a step that made the state non-finite ends the flight (`check` below) and
        // counts for neither distance nor time: NaN would reach the report, which JSON
        // cannot carry
        if t < duration && v1.is_finite() {
            let h = dt.min(duration - t);
            dist += 0.5 * (v0 + v1) * h;
            t_flown_traj = (t + dt).min(duration);
        }
        v0 = v1;
        max_speed = max_speed.max(v1);
        // cos of the tilt is the z component of b3; the angle is taken once at the end
        let q = state.attitude.coords;
        let cos_tilt = 1.0 - 2.0 * (q.x * q.x + q.y * q.y);
        min_cos_tilt = min_cos_tilt.min(cos_tilt);
        // rotor speeds change at every step only with motor lag; otherwise they take
        // the command, which changes at control updates
        if lagged || control_now {
            thrust_now = thrust_of(&state);
        }
        peak_thrust = peak_thrust.max(thrust_now);
        if let Some(o) = check(&state, &sim.limits, sim.bounds.as_ref()) {
            outcome = o;
            break;
        }
    }
    let t_end = k as f64 * dt;
    if outcome == Outcome::Completed && budget < wanted {
        outcome = Outcome::Timeout;
    }
    // a last frame at the end time, unless the sink stopped the flight
    if outcome != Outcome::Cancelled && state.is_finite() && last_frame_k != Some(k) {
        r = reference(&traj.eval_from(t_end, &mut cursor));
        let acc = dynamics.acceleration(&state);
        let f = frame(t_end, &state, &acc, &r, thrust_of(&state), saturated);
        frames += 1;
        let _ = sink.frame(&f);
    }

    let final_err = (state.position - last.position).norm();
    let miss_max = miss
        .iter()
        .filter(|m| m.is_finite())
        .fold(0.0f64, |a, b| a.max(*b));
    let all_reached = miss.iter().all(|m| m.is_finite());
    Ok(FlightReport {
        outcome: outcome.as_str().to_string(),
        divergence: match outcome {
            Outcome::Diverged(d) => Some(divergence_name(d).to_string()),
            _ => None,
        },
        distance_flown_m: dist,
        planned_distance_m: plan.planned_distance_m,
        flight_time_s: t_flown_traj,
        average_speed_mps: if t_flown_traj > 0.0 {
            dist / t_flown_traj
        } else {
            0.0
        },
        position_rms_error_m: if control_steps > 0 {
            (err2_sum / control_steps as f64).sqrt()
        } else {
            0.0
        },
        position_max_error_m: err_max,
        waypoint_max_miss_m: if all_reached {
            miss_max
        } else {
            finite_or_max(&miss, &state, plan)
        },
        final_position_error_m: finite(final_err),
        saturated_fraction: if control_steps > 0 {
            saturated_steps as f64 / control_steps as f64
        } else {
            0.0
        },
        envelope_excess_m: plan.envelope.excess_m,
        sim_time_s: t_end,
        trajectory_duration_s: duration,
        physics_steps: k,
        control_steps,
        saturated_steps,
        frames,
        waypoints_kept: n_wp,
        max_speed_mps: finite(max_speed),
        max_tilt_deg: finite(min_cos_tilt.clamp(-1.0, 1.0).acos().to_degrees()),
        peak_thrust_n: finite(peak_thrust),
        planned_peak_thrust_n: plan.feasibility.peak_thrust_n,
        plan_feasible: plan.feasibility.feasible,
    })
}

/// JSON cannot carry NaN or ∞; a diverged flight reports the largest finite value.
fn finite(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::MAX }
}

/// Waypoints never approached (the flight ended before their window) count as missed by
/// their distance from where the vehicle ended.
fn finite_or_max(miss: &[f64], state: &State, plan: &Plan) -> f64 {
    miss.iter()
        .zip(&plan.waypoints)
        .map(|(m, w)| {
            if m.is_finite() {
                *m
            } else {
                finite((state.position - w.position).norm())
            }
        })
        .fold(0.0, f64::max)
}

fn divergence_name(d: Divergence) -> &'static str {
    match d {
        Divergence::NonFinite => "non_finite",
        Divergence::Speed => "speed",
        Divergence::BodyRate => "body_rate",
    }
}
