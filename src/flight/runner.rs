//! The flight loop: plan, then fly the plan under the controller at fixed steps,
//! emitting frames and accumulating the report's metrics.

use super::doc::{FlightSpec, SpecError};
use super::metrics::{Metrics, collective_thrust};
use super::report::FlightReport;
use super::telemetry::{Desired, Frame, TelemetrySink};
use crate::control::replan::{Replacement, Replanner, tau_derivatives};
use crate::control::time_scaling::{Governor, Scale, Tracking, scaled_reference, thrust_ratio};
use crate::control::{Controller, Reference};
use crate::math::lanes::{Lanes, Scalar};
use crate::math::{Vec3, Vec4, euler_rpy};
use crate::model::State;
use crate::planner::{
    FlatOutput, KinematicsCursor, PiecewisePolynomial as Trajectory, Plan, PlannerOptions,
    ThrustLimit, Waypoint, plan,
};
use crate::sim::{Battery, Dynamics, LossOfControl, Outcome, Sensor, Wind, check, squares};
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

/// What a frame carries besides the state: the values of the optional models, `None`
/// for those a flight does not have.
#[derive(Clone, Copy, Default)]
struct FrameExtras {
    /// Loaded voltage (V), current (A), state of charge.
    battery: Option<(f64, f64, f64)>,
    /// Wind at the vehicle (m/s, world).
    wind: Option<Vec3>,
    /// s and τ.
    scale: Option<(f64, f64)>,
}

fn frame(
    t: f64,
    s: &State,
    acc: &Vec3,
    r: &Reference,
    thrust: f64,
    saturated: bool,
    extras: &FrameExtras,
) -> Frame {
    let q = s.attitude.coords;
    Frame {
        battery_voltage_v: extras.battery.map(|b| b.0),
        battery_current_a: extras.battery.map(|b| b.1),
        battery_soc: extras.battery.map(|b| b.2),
        wind: extras.wind.as_ref().map(a3),
        time_scale: extras.scale.map(|s| s.0),
        trajectory_time_s: extras.scale.map(|s| s.1),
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

/// The rotor command of one control update, held for the physics steps until the next.
#[derive(Clone, Copy)]
struct RotorCommand {
    /// Clamped rotor speeds (rad/s).
    speeds: Vec4,
    /// The seed model's drive `[u2/I, u1/m]` of those speeds (eqs. 5–8).
    drive: [f64; 4],
    /// Whether the mixer or the rotor limits changed what the controller asked for.
    saturated: bool,
    /// The controller's thrust u1 (N) and moment u2 (N·m), for the governor's demand.
    u1: f64,
    u2: Vec3,
}

/// The reference r_T(t) and its derivatives, read from the trajectory. Without the
/// flatness feed-forward, jerk and snap are not needed, and a cursor that evaluates
/// position to acceleration only is cheaper.
struct ReferenceSource<L: Lanes> {
    needs_snap: bool,
    segment: usize,
    kinematics: KinematicsCursor<L>,
}

impl<L: Lanes> ReferenceSource<L> {
    #[inline(always)]
    fn at(&mut self, traj: &Trajectory, t: f64) -> Reference {
        reference(&if self.needs_snap {
            traj.eval_from(t, &mut self.segment)
        } else {
            let o = self.kinematics.eval(traj, t);
            self.segment = self.kinematics.segment();
            o
        })
    }

    /// Every derivative, for the last frame.
    fn full_at(&mut self, traj: &Trajectory, t: f64) -> Reference {
        reference(&traj.eval_from(t, &mut self.segment))
    }
}

/// Controller eqs. (9)–(22) on the measured state, the mixer, and the rotor limits.
#[inline(always)]
fn control<L: Lanes>(
    controller: &Controller,
    dynamics: &Dynamics,
    measured: &State,
    r: &Reference,
) -> RotorCommand {
    let c = controller.update(measured, r);
    let (speeds, n) = dynamics.clamp_command(&c.mix.rotor_speeds);
    // Unsaturated, the rotors produce exactly the commanded wrench (A·A⁻¹ = I), so the
    // drive is taken from the wrench and the mixer's square roots stay off the chain from
    // one step to the next; otherwise from ω² of the clamped rotors (the mixer's F/k_f,
    // or the square of a speed the limits changed).
    let drive = if c.mix.clamped == 0 && n == 0 {
        dynamics.drive_of_wrench(c.thrust, &c.moment)
    } else {
        let sq = if n == 0 {
            c.mix.rotor_speeds_sq.into()
        } else {
            squares(&speeds)
        };
        dynamics.drive_of_squares::<L>(&sq)
    };
    RotorCommand {
        speeds,
        drive,
        saturated: c.mix.clamped > 0 || n > 0,
        u1: c.thrust,
        u2: c.moment,
    }
}

/// A countdown of physics steps to an event that comes every `every` steps, starting
/// with the first: cheaper than a division at every step.
struct Every {
    every: u64,
    left: u64,
}

impl Every {
    fn new(every: u64) -> Self {
        Every { every, left: 0 }
    }

    /// Whether the event is due at this step; counts the step.
    #[inline(always)]
    fn tick(&mut self) -> bool {
        let due = self.left == 0;
        if due {
            self.left = self.every;
        }
        self.left -= 1;
        due
    }
}

/// The frames sent to the sink.
struct Recorder<'a> {
    sink: &'a mut dyn TelemetrySink,
    /// Every `telemetry_every` steps; with 0, only the first and last frames.
    due: Every,
    only_ends: bool,
    frames: u64,
    last_step: Option<u64>,
}

impl Recorder<'_> {
    /// Send the frame of step `k` at `t`; `Break` when the sink stops the flight.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn frame(
        &mut self,
        k: u64,
        t: f64,
        state: &State,
        dynamics: &Dynamics,
        r: &Reference,
        saturated: bool,
        extras: &FrameExtras,
    ) -> ControlFlow<()> {
        // in still air (and without drag) the same as `acceleration`, bit for bit
        let acc = dynamics.acceleration_in_wind(state, &extras.wind.unwrap_or_default());
        let thrust = collective_thrust(dynamics.params().k_f, state);
        self.frames += 1;
        self.last_step = Some(k);
        self.sink
            .frame(&frame(t, state, &acc, r, thrust, saturated, extras))
    }
}

/// The flight: the reference at t, the controller at control updates, RK4 on the
/// dynamics at every physics step, then the checks and the telemetry, accumulating the
/// report's metrics as it goes.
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
    let mut state = initial_state(spec, plan);
    let mut sensor = sim.noise.map(Sensor::new);

    // optional models: a draining battery, wind, a reference that waits
    let mut battery = v.battery.as_ref().map(|b| Battery::new(v, b));
    let mut wind = sim.wind.as_ref().map(|w| Wind::new(w, dt));
    let mut governor = spec.time_scaling.map(|ts| match ts.forced {
        Some(c) => Governor::forced(c, duration),
        None => Governor::new(ts.params, duration),
    });
    let mut replanner = spec.replan.map(Replanner::new);
    let control_dt = dt * f64::from(sim.control_every.max(1));

    let budget = sim.max_time_s.unwrap_or(f64::INFINITY);
    // with time scaling, τ reaches the plan's end within duration / s_min (s ≥ s_min),
    // and the flight then settles for settle_time_s more
    let wanted = match &governor {
        Some(g) => duration / g.params().s_min + control_dt + sim.settle_time_s,
        None => duration + sim.settle_time_s,
    };
    let mut steps = (wanted.min(budget) / dt - 1e-9).ceil().max(0.0) as u64;
    let settle_steps = (sim.settle_time_s / dt - 1e-9).ceil().max(0.0) as u64;
    let mut control_due = Every::new(u64::from(sim.control_every.max(1)));
    // the sink is asked about every 10 ms of simulated time
    let mut cancel_due = Every::new(((0.01 / dt).round() as u64).max(1));
    let mut recorder = Recorder {
        sink,
        due: Every::new(u64::from(sim.telemetry_every.max(1))),
        only_ends: sim.telemetry_every == 0,
        frames: 0,
        last_step: None,
    };
    let mut references = ReferenceSource::<L> {
        needs_snap: spec.gains.feedforward,
        segment: 0,
        kinematics: KinematicsCursor::default(),
    };
    // with a battery the rotor speeds follow the voltage at every step, as with motor lag
    let per_step_rotors = v.motor_time_constant_s.is_some() || battery.is_some();
    let mut metrics = Metrics::new(plan, &state, dt, v.k_f, per_step_rotors);
    if governor.is_some() {
        metrics.stretch_trajectory();
    }

    let mut r = Reference::default();
    let mut command = RotorCommand {
        speeds: state.rotor_speeds,
        drive: [0.0; 4],
        saturated: false,
        u1: 0.0,
        u2: Vec3::zeros(),
    };
    let mut extras = FrameExtras::default();
    // highest rotor speed the supply allows now (rad/s)
    let mut available_speed = battery
        .as_ref()
        .map_or(v.rotor_speed_max, |b| b.max_rotor_speed(b.voltage()));
    let mut wind_now = Vec3::zeros();
    let mut scale = governor
        .as_ref()
        .map_or(Scale::identity(0.0), |g| g.scale());
    let mut tracking = Tracking {
        position_error: Vec3::zeros(),
        path_tangent: Vec3::zeros(),
        thrust_ratio: 0.0,
    };
    let mut features = FeatureMetrics::default();
    let mut outcome = Outcome::Completed;
    let mut watch = ControlWatch::new(sim.max_position_error_m);
    let mut world = spec.world.as_ref().map(WorldWatch::new);
    let mut k = 0u64;
    while k < steps {
        // k < 2⁵³, so the signed conversion (one instruction) is exact
        let t = k as i64 as f64 * dt;
        // the wind of this step, sampled once per physics step in order (a function of t
        // and the seed alone), before the control update so that a re-plan sees the
        // vehicle's acceleration in the air it is about to fly in
        if let Some(w) = wind.as_mut() {
            wind_now = w.sample(t);
        }
        let commanded = control_due.tick();
        if commanded {
            let mut tau = t;
            let mut tangent = Vec3::zeros();
            let mut r_tau = if let Some(g) = governor.as_mut() {
                // the first update is at τ = 0, s = 1 (or the forced rate)
                if k > 0 {
                    scale = g.update(&tracking, control_dt);
                }
                if features.finished_step.is_none() && g.finished() {
                    features.finished_step = Some(k);
                    steps = steps.min(k + settle_steps);
                    metrics.trajectory_ended_at(t);
                }
                tau = scale.tau;
                features.scaled_updates += u64::from(scale.s < 1.0);
                extras.scale = Some((scale.s, scale.tau));
                references.at(traj, tau)
            } else {
                references.at(traj, t)
            };
            let noisy;
            let measured = match sensor.as_mut() {
                Some(sn) => {
                    noisy = sn.measure(&state);
                    &noisy
                }
                None => &state,
            };
            if let Some(rp) = replanner.as_mut() {
                let at = ReplanAt {
                    t,
                    tau,
                    segment: references.segment,
                };
                let vehicle = (measured, &dynamics, &wind_now);
                let g = governor.as_mut();
                r_tau = replanned(rp, &at, &r_tau, traj, vehicle, g, &scale);
            }
            if governor.is_some() {
                tangent = r_tau.velocity;
                r = scaled_reference(&r_tau, &scale);
            } else {
                r = r_tau;
            }
            command = control::<L>(&controller, &dynamics, measured, &r);
            if battery.is_some() {
                command.saturated |= command.speeds.max() > available_speed;
            }
            if governor.is_some() {
                let demand = controller.mixer().demand(command.u1, &command.u2);
                tracking = Tracking {
                    position_error: measured.position - r.position,
                    path_tangent: tangent,
                    thrust_ratio: thrust_ratio(&demand, v.k_f * available_speed * available_speed),
                };
            }
            metrics.observe_control(tau, &state, &r, command.saturated, references.segment, plan);
            if let Some(lost) = watch.check(t, &state, &r) {
                outcome = Outcome::LostControl(lost);
                break;
            }
        }
        if cancel_due.tick() && recorder.sink.cancelled() {
            outcome = Outcome::Cancelled;
            break;
        }
        if wind.is_some() {
            features.wind_speed_sum += wind_now.norm();
            extras.wind = Some(wind_now);
        }
        if let Some(b) = &battery {
            extras.battery = Some((b.voltage(), b.current(), b.soc()));
        }
        let frame_due = recorder.due.tick();
        if frame_due
            && (k == 0 || !recorder.only_ends)
            && recorder
                .frame(k, t, &state, &dynamics, &r, command.saturated, &extras)
                .is_break()
        {
            outcome = Outcome::Cancelled;
            break;
        }
        // the supply: the rotor speeds the loaded voltage lets the motors reach
        let (speeds, drive) = match battery.as_mut() {
            Some(b) => {
                let bs = b.step(&command.speeds, dt);
                available_speed = bs.max_rotor_speed;
                if bs.rotor_speeds == command.speeds {
                    (command.speeds, command.drive)
                } else {
                    let sq = squares(&bs.rotor_speeds);
                    (bs.rotor_speeds, dynamics.drive_of_squares::<L>(&sq))
                }
            }
            None => (command.speeds, command.drive),
        };
        // eqs. (2)–(8), one RK4 step holding the command, in the air's frame
        dynamics.step_with_drive_in_wind::<L>(&mut state, &speeds, &drive, &wind_now, dt);
        k += 1;
        metrics.observe_step(t, &state, commanded);
        if let Some(o) = check(&state, &sim.limits, sim.bounds.as_ref()) {
            outcome = o;
            break;
        }
        if let Some(w) = world.as_mut()
            && w.touches(k as i64 as f64 * dt, &state.position)
        {
            outcome = Outcome::Collided;
            break;
        }
    }
    let t_end = k as f64 * dt;
    if outcome == Outcome::Completed {
        let short = match &governor {
            // the plan's end and the settle time reached, or the budget ran out first
            Some(_) => features.finished_step.is_none_or(|f| k < f + settle_steps),
            None => budget < wanted,
        };
        if short {
            outcome = Outcome::Timeout;
        }
    }
    // a last frame at the end time, unless the sink stopped the flight
    if outcome != Outcome::Cancelled && state.is_finite() && recorder.last_step != Some(k) {
        let tau_end = if governor.is_some() { scale.tau } else { t_end };
        let mut r_tau = references.full_at(traj, tau_end);
        if let Some(rep) = replanner.as_mut().and_then(|rp| rp.current(tau_end)) {
            r_tau = rep.apply(&r_tau, tau_end);
        }
        r = match &governor {
            Some(_) => scaled_reference(&r_tau, &scale),
            None => r_tau,
        };
        if let Some(b) = &battery {
            extras.battery = Some((b.voltage(), b.current(), b.soc()));
        }
        let _ = recorder.frame(k, t_end, &state, &dynamics, &r, command.saturated, &extras);
    }
    let mut report = metrics.finish(
        outcome,
        &state,
        plan,
        k,
        t_end,
        recorder.frames,
        sim.waypoint_tolerance_m,
    );
    if let Some(b) = &battery {
        report.battery_soc_end = Some(b.soc());
        report.battery_min_voltage_v = Some(finite_or_zero(b.min_voltage()));
        report.energy_used_j = Some(finite_or_zero(b.energy_used_j()));
    }
    if wind.is_some() {
        report.wind_mean_mps = Some(if k > 0 {
            finite_or_zero(features.wind_speed_sum / k as f64)
        } else {
            0.0
        });
    }
    if governor.is_some() {
        let flown = match features.finished_step {
            Some(f) => f as f64 * dt,
            None => t_end,
        };
        // flown trajectory time over planned: real time to the plan's end over its
        // duration (a flight cut short: real time over the τ it reached)
        let planned = if features.finished_step.is_some() {
            duration
        } else {
            scale.tau
        };
        report.time_stretch = Some(if planned > 0.0 {
            finite_or_zero(flown / planned)
        } else {
            1.0
        });
        report.time_scaling_active_fraction = Some(if report.control_steps > 0 {
            features.scaled_updates as f64 / report.control_steps as f64
        } else {
            0.0
        });
    }
    report.replans = replanner.as_ref().map_or(0, Replanner::count);
    if let Some(w) = world {
        report.collided = w.contact.is_some();
        report.collision = w.contact;
        report.min_clearance_m = w.min_clearance.is_finite().then_some(w.min_clearance);
    }
    Ok(report)
}

/// Where a control update is, for the re-planner.
struct ReplanAt {
    /// Real time (s).
    t: f64,
    /// Trajectory time (s).
    tau: f64,
    /// The plan's segment at τ.
    segment: usize,
}

/// The reference in τ at a control update with re-planning on: the plan's `r_tau`, or
/// the replacement in force; and when the vehicle is too far from it, first a new
/// replacement from the vehicle's state (`vehicle`: the measured state, the dynamics
/// for its acceleration, the wind) to the end of the current segment, read at the
/// present scaling `scale`; while it is flown the `governor` (with time scaling) may
/// slow the reference further but not speed it up.
#[inline(never)]
fn replanned(
    rp: &mut Replanner,
    at: &ReplanAt,
    r_tau: &Reference,
    traj: &Trajectory,
    vehicle: (&State, &Dynamics, &Vec3),
    mut governor: Option<&mut Governor>,
    scale: &Scale,
) -> Reference {
    let (measured, dynamics, wind) = vehicle;
    let tau = at.tau;
    let current = match rp.current(tau) {
        Some(rep) => rep.apply(r_tau, tau),
        None => {
            if let Some(g) = governor.as_deref_mut() {
                g.set_ceiling(1.0);
            }
            *r_tau
        }
    };
    let (starts, durations) = (traj.segment_starts(), traj.segment_durations());
    let (Some(start), Some(length)) = (starts.get(at.segment), durations.get(at.segment)) else {
        return current;
    };
    let end = start + length;
    let error = (measured.position - current.position).norm();
    if !rp.due(at.t, tau, error, end) {
        return current;
    }
    if let Some(g) = governor {
        g.set_ceiling(scale.s);
    }
    let accel = dynamics.acceleration_in_wind(measured, wind);
    let (v_tau, a_tau) = tau_derivatives(&measured.velocity, &accel, scale);
    let target = traj.eval(end);
    let rep = Replacement::new(
        tau,
        end,
        [measured.position, v_tau, a_tau],
        [target.position, target.velocity, target.acceleration],
    );
    rp.replace(at.t, rep);
    rep.apply(r_tau, tau)
}

/// JSON cannot carry NaN or ∞.
fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// Sums of the optional models over a flight, for the report.
#[derive(Default)]
struct FeatureMetrics {
    /// Σ ‖wind‖ over physics steps (m/s).
    wind_speed_sum: f64,
    /// Control updates at which the reference was slowed (s < 1).
    scaled_updates: u64,
    /// The step at whose control update τ reached the plan's end.
    finished_step: Option<u64>,
}

/// The flown path's clearance is reported to within this much above the true minimum
/// (m); contacts are found exactly, at every physics step.
pub const CLEARANCE_TOLERANCE_M: f64 = 0.005;

/// Checks the vehicle against a world after every physics step.
///
/// Distance to the obstacles changes by at most the distance moved, so after an exact
/// query at `p₀` with clearance `c₀`, any later point `p` has clearance at least
/// `c₀ − ‖p − p₀‖`. While that bound shows neither a contact nor a new minimum (within
/// [`CLEARANCE_TOLERANCE_M`]), no query is needed: in open space one query covers many
/// steps.
struct WorldWatch {
    obstacles: crate::world::Obstacles,
    radius: f64,
    min_clearance: f64,
    last_point: Vec3,
    last_clearance: f64,
    contact: Option<super::report::Collision>,
}

impl WorldWatch {
    fn new(w: &super::doc::FlightWorld) -> Self {
        WorldWatch {
            obstacles: crate::world::Obstacles::new(&w.world),
            radius: w.collision_radius_m,
            min_clearance: f64::INFINITY,
            last_point: Vec3::zeros(),
            last_clearance: f64::NEG_INFINITY,
            contact: None,
        }
    }

    /// Whether the vehicle at `p` at time `t` touches anything (recorded as the contact).
    #[inline(always)]
    fn touches(&mut self, t: f64, p: &Vec3) -> bool {
        let lower = self.last_clearance - (p - self.last_point).norm();
        if lower >= self.radius && lower >= self.min_clearance - CLEARANCE_TOLERANCE_M {
            return false;
        }
        self.query(t, p)
    }

    #[inline(never)]
    fn query(&mut self, t: f64, p: &Vec3) -> bool {
        if !p.iter().all(|v| v.is_finite()) {
            return false;
        }
        let (c, obstacle) = self.obstacles.point_clearance(p);
        self.last_point = *p;
        self.last_clearance = c;
        self.min_clearance = self.min_clearance.min(c);
        if c < self.radius {
            self.contact = Some(super::report::Collision {
                time_s: t,
                point: [p.x, p.y, p.z],
                block: match obstacle {
                    crate::world::Obstacle::Block(i) => Some(i),
                    crate::world::Obstacle::Bounds => None,
                },
            });
            return true;
        }
        false
    }
}

/// How long the body z axis may point below the horizon before the vehicle counts as
/// turned over (s): long enough for a recovering flip to come back, short enough that a
/// falling vehicle is caught within a few centimetres of its fall.
pub const FLIP_GRACE_S: f64 = 0.25;

/// Watches, at each control update, whether the vehicle still flies the trajectory.
struct ControlWatch {
    max_error_sq: f64,
    upside_down_since: Option<f64>,
}

impl ControlWatch {
    fn new(max_error_m: f64) -> Self {
        ControlWatch {
            max_error_sq: max_error_m * max_error_m,
            upside_down_since: None,
        }
    }

    #[inline(always)]
    fn check(&mut self, t: f64, state: &State, r: &Reference) -> Option<LossOfControl> {
        if (state.position - r.position).norm_squared() > self.max_error_sq {
            return Some(LossOfControl::Tracking);
        }
        // the z component of the body z axis, from the attitude quaternion
        let q = state.attitude.coords;
        let cos_tilt = 1.0 - 2.0 * (q.x * q.x + q.y * q.y);
        if cos_tilt < 0.0 {
            let since = *self.upside_down_since.get_or_insert(t);
            if t - since >= FLIP_GRACE_S {
                return Some(LossOfControl::Flipped);
            }
        } else {
            self.upside_down_since = None;
        }
        None
    }
}

/// At rest at the first waypoint (or where the spec says), rotors at hover speed.
fn initial_state(spec: &FlightSpec, plan: &Plan) -> State {
    let v = &spec.vehicle;
    let sim = &spec.sim;
    let first = plan.waypoints.first().copied().unwrap_or(Waypoint {
        position: Vec3::zeros(),
        yaw: 0.0,
    });
    let mut state = State::at_rest(
        sim.initial_position.unwrap_or(first.position),
        sim.initial_yaw.unwrap_or(first.yaw),
        v.hover_rotor_speed()
            .clamp(v.rotor_speed_min, v.rotor_speed_max),
    );
    state.velocity = sim.initial_velocity;
    state
}
