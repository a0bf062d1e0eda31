//! The flight loop: fly a plan under the controller at fixed steps, emitting frames and
//! accumulating the report's metrics. [`FlightLoop`] holds a flight under way; each stage
//! of a physics step (reference, control, telemetry, physics, checks) is one method.

mod commander;
mod metrics;
mod record;
mod replan;
mod watch;

use super::doc::{FlightSpec, SpecError};
use super::report::FlightReport;
use super::telemetry::TelemetrySink;
use crate::control::firmware::commander::CommanderReference;
use crate::control::firmware::{FirmwareController, Setpoint};
use crate::control::replan::Replanner;
use crate::control::time_scaling::{Governor, Scale, Tracking, scaled_reference, thrust_ratio};
use crate::control::{Controller, Reference};
use crate::flight::doc::ControllerSpec;
use crate::flight::report::Collision;
use crate::math::Vec3;
use crate::math::Vec4;
use crate::math::lanes::{Lanes, Scalar};
use crate::model::State;
use crate::planner::{
    FlatOutput, KinematicsCursor, PiecewisePolynomial as Trajectory, Plan, Waypoint,
};
use crate::sim::ground::HARD_IMPACT_MPS;
use crate::sim::{
    Battery, Contact, Dynamics, Ground, LossOfControl, Outcome, Sensor, Wind, check, squares,
};
use commander::setpoint_reference;
use metrics::Metrics;
use record::{Every, FrameExtras, Recorder};
use replan::{ReplanAt, replanned};
use std::ops::ControlFlow;
use watch::{ControlWatch, WorldWatch};

pub use metrics::{GOAL_SPEED_MPS, GOAL_TOLERANCE_M};
pub use watch::FLIP_GRACE_S;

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

/// The flight: the reference at t, the controller at control updates, RK4 on the
/// dynamics at every physics step, then the checks and the telemetry, accumulating the
/// report's metrics as it goes.
#[inline(always)]
fn fly_impl<L: Lanes>(
    spec: &FlightSpec,
    plan: &Plan,
    sink: &mut dyn TelemetrySink,
) -> Result<FlightReport, SpecError> {
    let mut flight = FlightLoop::<L>::new(spec, plan, sink)?;
    flight.warmup();
    let outcome = loop {
        if flight.k >= flight.steps {
            break Outcome::Completed;
        }
        if let ControlFlow::Break(o) = flight.step() {
            break o;
        }
    };
    Ok(flight.finish(outcome))
}

/// One flight under way: its models, the vehicle's state, the command in force and
/// what has been measured so far. Each stage of a physics step is a method, called in
/// the order [`FlightLoop::step`] gives; the order is part of the result (the wind and
/// the sensor draw from their seeds in it), so it never changes.
struct FlightLoop<'a, L: Lanes> {
    spec: &'a FlightSpec,
    plan: &'a Plan,
    duration: f64,
    /// Physics step (s).
    dt: f64,
    /// Time between control updates (s).
    control_dt: f64,
    dynamics: Dynamics,
    controller: Controller,
    /// The firmware controller that flies instead of the geometric one, if any.
    firmware: Option<Box<FirmwareController>>,
    /// What the vehicle is told instead of the plan, if the flight has a reference.
    commander: Option<&'a CommanderReference>,
    commander_cursor: usize,
    /// The commander's setpoint of the latest control update.
    setpoint: Option<Setpoint>,
    ground: Option<Ground>,
    /// A touchdown faster than [`HARD_IMPACT_MPS`], the crash that ends the flight.
    impact: Option<Collision>,
    state: State,
    sensor: Option<Sensor>,
    // optional models: a draining battery, wind, a reference that waits, re-planning
    battery: Option<Battery>,
    wind: Option<Wind>,
    governor: Option<Governor>,
    replanner: Option<Replanner>,
    /// The most simulated time the flight may take (s).
    budget: f64,
    /// The simulated time the flight wants: the plan, stretched at most by time
    /// scaling, and the settle time (s).
    wanted: f64,
    /// Physics steps to fly; time scaling shortens it once the plan's end is reached.
    steps: u64,
    settle_steps: u64,
    control_due: Every,
    /// The sink is asked about every 10 ms of simulated time.
    cancel_due: Every,
    recorder: Recorder<'a>,
    references: ReferenceSource<L>,
    metrics: Metrics,
    /// The reference of the latest control update (scaled, with time scaling).
    r: Reference,
    command: RotorCommand,
    extras: FrameExtras,
    /// Highest rotor speed the supply allows now (rad/s).
    available_speed: f64,
    /// The wind of this step (m/s, world).
    wind_now: Vec3,
    scale: Scale,
    tracking: Tracking,
    features: FeatureMetrics,
    watch: ControlWatch,
    world: Option<WorldWatch>,
    /// Physics steps flown.
    k: u64,
}

impl<'a, L: Lanes> FlightLoop<'a, L> {
    fn new(
        spec: &'a FlightSpec,
        plan: &'a Plan,
        sink: &'a mut dyn TelemetrySink,
    ) -> Result<Self, SpecError> {
        let v = &spec.vehicle;
        let sim = &spec.sim;
        let dynamics = Dynamics::new(v);
        let controller = Controller::new(v, spec.gains)
            .ok_or_else(|| SpecError::new("vehicle.rotors", "the rotor layout cannot be mixed"))?;
        let firmware = match &spec.controller {
            ControllerSpec::Geometric => None,
            ControllerSpec::Firmware { kind, params } => Some(Box::new(
                FirmwareController::new(*kind, params, v)
                    .map_err(|e| SpecError::combination(e.field, e.message))?,
            )),
        };
        let commander = spec.reference.as_ref();
        let duration = commander.map_or(plan.trajectory.duration(), |c| c.duration());
        let dt = sim.physics_dt;
        let state = initial_state(spec, plan);
        let battery = v.battery.as_ref().map(|b| Battery::new(v, b));
        let governor = spec.time_scaling.map(|ts| match ts.forced {
            Some(c) => Governor::forced(c, duration),
            None => Governor::new(ts.params, duration),
        });
        let control_dt = dt * f64::from(sim.control_every.max(1));
        let budget = sim.max_time_s.unwrap_or(f64::INFINITY);
        // with time scaling, τ reaches the plan's end within duration / s_min (s ≥ s_min),
        // and the flight then settles for settle_time_s more
        let wanted = match &governor {
            Some(g) => duration / g.params().s_min + control_dt + sim.settle_time_s,
            None => duration + sim.settle_time_s,
        };
        // with a battery the rotor speeds follow the voltage at every step, as with motor lag
        let per_step_rotors = v.motor_time_constant_s.is_some() || battery.is_some();
        let mut metrics = Metrics::new(plan, &state, dt, v.k_f, per_step_rotors);
        if governor.is_some() {
            metrics.stretch_trajectory();
        }
        let available_speed = battery
            .as_ref()
            .map_or(v.rotor_speed_max, |b| b.max_rotor_speed(b.voltage()));
        let scale = governor
            .as_ref()
            .map_or(Scale::identity(0.0), |g| g.scale());
        Ok(FlightLoop {
            spec,
            plan,
            duration,
            dt,
            control_dt,
            dynamics,
            controller,
            firmware,
            commander,
            commander_cursor: 0,
            setpoint: None,
            ground: sim.ground,
            impact: None,
            command: RotorCommand {
                speeds: state.rotor_speeds,
                drive: [0.0; 4],
                saturated: false,
                u1: 0.0,
                u2: Vec3::zeros(),
            },
            state,
            sensor: sim.noise.map(Sensor::new),
            battery,
            wind: sim.wind.as_ref().map(|w| Wind::new(w, dt)),
            governor,
            replanner: spec.replan.map(Replanner::new),
            budget,
            wanted,
            steps: (wanted.min(budget) / dt - 1e-9).ceil().max(0.0) as u64,
            settle_steps: (sim.settle_time_s / dt - 1e-9).ceil().max(0.0) as u64,
            control_due: Every::new(u64::from(sim.control_every.max(1))),
            cancel_due: Every::new(((0.01 / dt).round() as u64).max(1)),
            recorder: Recorder {
                sink,
                due: Every::new(u64::from(sim.telemetry_every.max(1))),
                only_ends: sim.telemetry_every == 0,
                frames: 0,
                last_step: None,
            },
            references: ReferenceSource::<L> {
                needs_snap: spec.gains.feedforward,
                segment: 0,
                kinematics: KinematicsCursor::default(),
            },
            metrics,
            r: Reference::default(),
            extras: FrameExtras::default(),
            available_speed,
            wind_now: Vec3::zeros(),
            scale,
            tracking: Tracking {
                position_error: Vec3::zeros(),
                path_tangent: Vec3::zeros(),
                thrust_ratio: 0.0,
            },
            features: FeatureMetrics::default(),
            watch: ControlWatch::new(sim.max_position_error_m),
            world: spec.world.as_ref().map(WorldWatch::new),
            k: 0,
        })
    }

    /// One physics step: the wind, a control update when one is due, the sink's word,
    /// the telemetry, the physics, then the checks. `Break` with the outcome that ends
    /// the flight.
    #[inline(always)]
    fn step(&mut self) -> ControlFlow<Outcome> {
        // k < 2⁵³, so the signed conversion (one instruction) is exact
        let t = self.k as i64 as f64 * self.dt;
        // the wind of this step, sampled once per physics step in order (a function of t
        // and the seed alone), before the control update so that a re-plan sees the
        // vehicle's acceleration in the air it is about to fly in
        if let Some(w) = self.wind.as_mut() {
            self.wind_now = w.sample(t);
        }
        let commanded = self.control_due.tick();
        if commanded {
            let (r_tau, tau) = self.reference(t);
            if let Some(lost) = self.control(t, tau, r_tau) {
                return ControlFlow::Break(Outcome::LostControl(lost));
            }
        }
        if self.cancel_due.tick() && self.recorder.sink.cancelled() {
            return ControlFlow::Break(Outcome::Cancelled);
        }
        self.telemetry(t)?;
        self.physics();
        self.k += 1;
        self.metrics.observe_step(t, &self.state, commanded);
        self.checks()
    }

    /// The reference stage: the trajectory time τ (the governor's, or t) and the plan's
    /// reference there, unscaled.
    #[inline(always)]
    fn reference(&mut self, t: f64) -> (Reference, f64) {
        if let Some(c) = self.commander {
            self.setpoint = c.at(t, &mut self.commander_cursor);
            let r = match &self.setpoint {
                Some(s) => setpoint_reference(s),
                None => self.r,
            };
            return (r, t);
        }
        let traj = &self.plan.trajectory;
        let Some(g) = self.governor.as_mut() else {
            return (self.references.at(traj, t), t);
        };
        // the first update is at τ = 0, s = 1 (or the forced rate)
        if self.k > 0 {
            self.scale = g.update(&self.tracking, self.control_dt);
        }
        if self.features.finished_step.is_none() && g.finished() {
            self.features.finished_step = Some(self.k);
            self.steps = self.steps.min(self.k + self.settle_steps);
            self.metrics.trajectory_ended_at(t);
        }
        let tau = self.scale.tau;
        self.features.scaled_updates += u64::from(self.scale.s < 1.0);
        self.extras.scale = Some((self.scale.s, self.scale.tau));
        (self.references.at(traj, tau), tau)
    }

    /// The control stage: the state as measured, the re-planner's word, the reference
    /// scaled, the controller and the mixer, what the governor is told, and the watch;
    /// the loss of control that ends the flight, if any.
    #[inline(always)]
    fn control(&mut self, t: f64, tau: f64, mut r_tau: Reference) -> Option<LossOfControl> {
        let noisy;
        let measured = match self.sensor.as_mut() {
            Some(sn) => {
                noisy = sn.measure(&self.state);
                &noisy
            }
            None => &self.state,
        };
        if let Some(rp) = self.replanner.as_mut() {
            let at = ReplanAt {
                t,
                tau,
                segment: self.references.segment,
            };
            let vehicle = (measured, &self.dynamics, &self.wind_now);
            let g = self.governor.as_mut();
            r_tau = replanned(
                rp,
                &at,
                &r_tau,
                &self.plan.trajectory,
                vehicle,
                g,
                &self.scale,
            );
        }
        let mut tangent = Vec3::zeros();
        if self.governor.is_some() {
            tangent = r_tau.velocity;
            self.r = scaled_reference(&r_tau, &self.scale);
        } else {
            self.r = r_tau;
        }
        let r = &self.r;
        let supply = self.battery.as_ref().map(Battery::voltage);
        self.command = commander::command::<L>(
            self.firmware.as_deref_mut(),
            &self.controller,
            &self.dynamics,
            t,
            measured,
            r,
            self.setpoint.as_ref(),
            supply,
        );
        if self.battery.is_some() {
            self.command.saturated |= self.command.speeds.max() > self.available_speed;
        }
        if self.governor.is_some() {
            let demand = self
                .controller
                .mixer()
                .demand(self.command.u1, &self.command.u2);
            let available = self.available_speed;
            self.tracking = Tracking {
                position_error: measured.position - r.position,
                path_tangent: tangent,
                thrust_ratio: thrust_ratio(&demand, self.spec.vehicle.k_f * available * available),
            };
        }
        let segment = self.references.segment;
        let saturated = self.command.saturated;
        self.metrics
            .observe_control(tau, &self.state, r, saturated, segment, self.plan);
        self.watch.check(t, &self.state, r)
    }

    /// The telemetry stage: the optional models' values, and a frame when one is due.
    /// `Break` when the sink stops the flight.
    #[inline(always)]
    fn telemetry(&mut self, t: f64) -> ControlFlow<Outcome> {
        if self.wind.is_some() {
            self.features.wind_speed_sum += self.wind_now.norm();
            self.features.wind_velocity_sum += self.wind_now;
            self.extras.wind = Some(self.wind_now);
        }
        if let Some(b) = &self.battery {
            self.extras.battery = Some((b.voltage(), b.current(), b.soc()));
        }
        let frame_due = self.recorder.due.tick();
        if frame_due
            && (self.k == 0 || !self.recorder.only_ends)
            && self
                .recorder
                .frame(
                    self.k,
                    t,
                    &self.state,
                    &self.dynamics,
                    &self.r,
                    self.command.saturated,
                    &self.extras,
                )
                .is_break()
        {
            return ControlFlow::Break(Outcome::Cancelled);
        }
        ControlFlow::Continue(())
    }

    /// The physics stage: the rotor speeds the supply lets the motors reach, then one
    /// RK4 step of eqs. (2)–(8) holding the command, in the air's frame.
    #[inline(always)]
    fn physics(&mut self) {
        let command = &self.command;
        let (speeds, drive) = match self.battery.as_mut() {
            Some(b) => {
                let bs = b.step(&command.speeds, self.dt);
                self.available_speed = bs.max_rotor_speed;
                // a firmware controller's motors already follow the supply (its PWM →
                // thrust map at the battery's voltage): the battery only accounts
                if self.firmware.is_some() || bs.rotor_speeds == command.speeds {
                    (command.speeds, command.drive)
                } else {
                    let sq = squares(&bs.rotor_speeds);
                    (bs.rotor_speeds, self.dynamics.drive_of_squares::<L>(&sq))
                }
            }
            None => (command.speeds, command.drive),
        };
        self.dynamics.step_with_drive_in_wind::<L>(
            &mut self.state,
            &speeds,
            &drive,
            &self.wind_now,
            self.dt,
        );
        if let Some(g) = &self.ground {
            let v = &self.spec.vehicle;
            let thrust = metrics::collective_thrust(v.k_f, &self.state);
            let contact = g.apply(&mut self.state, thrust, v.mass_kg, v.gravity, self.dt);
            if let Contact::Floor { impact_speed } = contact
                && impact_speed > HARD_IMPACT_MPS
                && self.impact.is_none()
            {
                let p = self.state.position;
                self.impact = Some(Collision {
                    time_s: (self.k + 1) as f64 * self.dt,
                    point: [p.x, p.y, p.z],
                    block: None,
                });
            }
        }
    }

    /// The checks after a physics step: the limits and bounds, then contact with the
    /// world. `Break` with the outcome that ends the flight.
    #[inline(always)]
    fn checks(&mut self) -> ControlFlow<Outcome> {
        if self.impact.is_some() {
            return ControlFlow::Break(Outcome::Collided);
        }
        let sim = &self.spec.sim;
        if let Some(o) = check(&self.state, &sim.limits, sim.bounds.as_ref()) {
            return ControlFlow::Break(o);
        }
        if let Some(w) = self.world.as_mut()
            && w.touches(self.k as i64 as f64 * self.dt, &self.state.position)
        {
            return ControlFlow::Break(Outcome::Collided);
        }
        ControlFlow::Continue(())
    }

    /// The flight's end: a timeout told apart from completion, a last frame at the end
    /// time, and the report.
    fn finish(mut self, mut outcome: Outcome) -> FlightReport {
        let (k, dt) = (self.k, self.dt);
        let t_end = k as f64 * dt;
        if outcome == Outcome::Completed
            && self
                .ground
                .as_ref()
                .is_some_and(|g| g.supports(&self.state))
        {
            outcome = Outcome::Landed;
        }
        if outcome == Outcome::Completed {
            let short = match &self.governor {
                // the plan's end and the settle time reached, or the budget ran out first
                Some(_) => self
                    .features
                    .finished_step
                    .is_none_or(|f| k < f + self.settle_steps),
                None => self.budget < self.wanted,
            };
            if short {
                outcome = Outcome::Timeout;
            }
        }
        // a last frame at the end time, unless the sink stopped the flight
        if outcome != Outcome::Cancelled
            && self.state.is_finite()
            && self.recorder.last_step != Some(k)
        {
            let tau_end = if self.governor.is_some() {
                self.scale.tau
            } else {
                t_end
            };
            let mut r_tau = match self.commander {
                Some(c) => c
                    .at(tau_end, &mut self.commander_cursor)
                    .map_or(self.r, |s| setpoint_reference(&s)),
                None => self.references.full_at(&self.plan.trajectory, tau_end),
            };
            if let Some(rep) = self.replanner.as_mut().and_then(|rp| rp.current(tau_end)) {
                r_tau = rep.apply(&r_tau, tau_end);
            }
            self.r = match &self.governor {
                Some(_) => scaled_reference(&r_tau, &self.scale),
                None => r_tau,
            };
            if let Some(b) = &self.battery {
                self.extras.battery = Some((b.voltage(), b.current(), b.soc()));
            }
            let _ = self.recorder.frame(
                k,
                t_end,
                &self.state,
                &self.dynamics,
                &self.r,
                self.command.saturated,
                &self.extras,
            );
        }
        let sim = &self.spec.sim;
        let course = match self.commander {
            None => metrics::Course::Plan,
            Some(c) => metrics::Course::Reference {
                end: c.at(f64::INFINITY, &mut 0).unwrap_or_default().position,
                pieces: matches!(c, CommanderReference::Trajectory(_)),
            },
        };
        let mut report = self.metrics.finish(
            outcome,
            &self.state,
            self.plan,
            &course,
            k,
            t_end,
            self.recorder.frames,
            sim.waypoint_tolerance_m,
        );
        if let Some(b) = &self.battery {
            report.battery_soc_end = Some(b.soc());
            report.battery_min_voltage_v = Some(finite_or_zero(b.min_voltage()));
            report.energy_used_j = Some(finite_or_zero(b.energy_used_j()));
        }
        if self.wind.is_some() {
            report.wind_mean_mps = Some(if k > 0 {
                finite_or_zero(self.features.wind_speed_sum / k as f64)
            } else {
                0.0
            });
            let mean = if k > 0 {
                self.features.wind_velocity_sum / k as f64
            } else {
                Vec3::zeros()
            };
            report.wind_mean_velocity_mps = Some(mean.map(finite_or_zero).into());
        }
        if self.governor.is_some() {
            let features = &self.features;
            let flown = match features.finished_step {
                Some(f) => f as f64 * dt,
                None => t_end,
            };
            // flown trajectory time over planned: real time to the plan's end over its
            // duration (a flight cut short: real time over the τ it reached)
            let planned = if features.finished_step.is_some() {
                self.duration
            } else {
                self.scale.tau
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
        report.replans = self.replanner.as_ref().map_or(0, Replanner::count);
        if let Some(w) = self.world {
            report.collided = w.contact.is_some();
            report.collision = w.contact;
            report.min_clearance_m = w.min_clearance.is_finite().then_some(w.min_clearance);
        }
        if let Some(c) = self.impact {
            report.collided = true;
            report.collision = Some(c);
        }
        report
    }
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
    /// Σ wind over physics steps (m/s).
    wind_velocity_sum: Vec3,
    /// Control updates at which the reference was slowed (s < 1).
    scaled_updates: u64,
    /// The step at whose control update τ reached the plan's end.
    finished_step: Option<u64>,
}

/// At rest at the first waypoint or setpoint (or where the spec says), rotors at hover
/// speed; on the floor, with the rotors stopped.
fn initial_state(spec: &FlightSpec, plan: &Plan) -> State {
    let v = &spec.vehicle;
    let sim = &spec.sim;
    let first = match &spec.reference {
        Some(r) => {
            let (position, yaw) = r.start();
            Waypoint { position, yaw }
        }
        None => plan.waypoints.first().copied().unwrap_or(Waypoint {
            position: Vec3::zeros(),
            yaw: 0.0,
        }),
    };
    let mut state = State::at_rest(
        sim.initial_position.unwrap_or(first.position),
        sim.initial_yaw.unwrap_or(first.yaw),
        v.hover_rotor_speed()
            .clamp(v.rotor_speed_min, v.rotor_speed_max),
    );
    state.velocity = sim.initial_velocity;
    if let Some(q) = sim.initial_attitude {
        state.attitude = q;
    }
    state.angular_velocity = sim.initial_angular_velocity;
    if sim.ground.is_some_and(|g| g.supports(&state)) {
        state.rotor_speeds = Vec4::zeros();
    }
    state
}
