//! The report's metrics, accumulated while a flight runs and turned into a
//! [`FlightReport`] at its end.
//!
//! The flight loop calls [`Metrics::observe_control`] at every control update and
//! [`Metrics::observe_step`] after every physics step; nothing here allocates after
//! [`Metrics::new`], so the loop stays allocation-free.

use crate::control::Reference;
use crate::flight::report::{FlightReport, Outcome};
use crate::math::Vec3;
use crate::model::State;
use crate::planner::Plan;
use crate::sim;

/// Collective rotor thrust Σ k_f ω² (N), summed in rotor order from 0 so that every
/// caller gets the same bits.
#[inline(always)]
pub(super) fn collective_thrust(k_f: f64, s: &State) -> f64 {
    let w = &s.rotor_speeds;
    0.0 + k_f * w[0] * w[0] + k_f * w[1] * w[1] + k_f * w[2] * w[2] + k_f * w[3] * w[3]
}

/// What a flight flew, for the metrics that depend on it.
pub(super) enum Course {
    /// A plan through waypoints.
    Plan,
    /// A reference: no waypoints; the goal is where it ends. Pieces give the thrust they
    /// need; a stream carries none.
    Reference {
        /// The reference's last position (m).
        end: Vec3,
        /// Trajectory pieces rather than a stream.
        pieces: bool,
    },
}

/// Running sums and extremes over one flight.
pub(super) struct Metrics {
    /// Physics step (s).
    dt: f64,
    /// Planned trajectory duration (s).
    duration: f64,
    /// Real time at which the trajectory ends (s); distance and flight time count only
    /// up to it. The duration, unless time scaling stretches it.
    end_t: f64,
    /// Thrust coefficient, for the collective thrust.
    k_f: f64,
    /// With motor lag the rotor speeds change at every step, not only at control updates.
    lagged: bool,
    /// Closest approach to each kept waypoint (m), ∞ until its window is reached.
    miss: Vec<f64>,
    /// Σ ‖r − r_T‖² over control updates (m²).
    err2_sum: f64,
    /// Largest ‖r − r_T‖ (m).
    err_max: f64,
    control_steps: u64,
    saturated_steps: u64,
    /// Path length flown during the trajectory (m), by the trapezoid rule on the speed.
    distance: f64,
    /// Speed after the previous step (m/s).
    last_speed: f64,
    /// Time flown of the trajectory (s).
    flight_time: f64,
    max_speed: f64,
    /// Smallest z component of b₃; the tilt angle is taken once, in [`Metrics::finish`].
    min_cos_tilt: f64,
    /// Collective thrust of the rotors as they are now (N).
    thrust: f64,
    peak_thrust: f64,
}

impl Metrics {
    /// Metrics of a flight of `plan` starting in `state`, stepped by `dt`.
    pub(super) fn new(plan: &Plan, state: &State, dt: f64, k_f: f64, lagged: bool) -> Self {
        Metrics {
            dt,
            duration: plan.trajectory.duration(),
            end_t: plan.trajectory.duration(),
            k_f,
            lagged,
            miss: vec![f64::INFINITY; plan.waypoints.len()],
            err2_sum: 0.0,
            err_max: 0.0,
            control_steps: 0,
            saturated_steps: 0,
            distance: 0.0,
            last_speed: state.velocity.norm(),
            flight_time: 0.0,
            max_speed: 0.0,
            min_cos_tilt: 1.0,
            thrust: collective_thrust(k_f, state),
            peak_thrust: 0.0,
        }
    }

    /// Start afresh from `state` (after a warm-up that is not reported).
    pub(super) fn restart(&mut self, state: &State) {
        self.last_speed = state.velocity.norm();
        self.thrust = collective_thrust(self.k_f, state);
    }

    /// With time scaling: the trajectory's end in real time is not known in advance;
    /// from now on it is `t`.
    pub(super) fn stretch_trajectory(&mut self) {
        self.end_t = f64::INFINITY;
    }

    /// With time scaling: the reference reached the trajectory's end at `t`.
    pub(super) fn trajectory_ended_at(&mut self, t: f64) {
        self.end_t = t;
    }

    /// A control update in `state` towards `r`, read at trajectory time `tau` (the
    /// update's time without time scaling), on trajectory segment `segment`.
    #[inline(always)]
    pub(super) fn observe_control(
        &mut self,
        tau: f64,
        state: &State,
        r: &Reference,
        saturated: bool,
        segment: usize,
        plan: &Plan,
    ) {
        self.saturated_steps += u64::from(saturated);
        self.control_steps += 1;
        let e = (state.position - r.position).norm();
        self.err2_sum += e * e;
        self.err_max = self.err_max.max(e);
        // closest approach to the waypoints around the current segment: each waypoint is
        // searched between its neighbours' planned times
        let n_wp = self.miss.len();
        if n_wp > 0 {
            let seg = segment.min(n_wp.saturating_sub(2));
            let (lo, hi) = if tau >= self.duration {
                (n_wp - 1, n_wp - 1)
            } else {
                (seg, seg + 1)
            };
            // at most two waypoints: a plain index loop, not an iterator chain
            #[allow(clippy::needless_range_loop)]
            for j in lo..=hi {
                let d = (state.position - plan.waypoints[j].position).norm();
                if d < self.miss[j] {
                    self.miss[j] = d;
                }
            }
        }
    }

    /// The physics step that started at `t` ended in `state`; `commanded` says whether a
    /// control update gave the rotors a new command before it.
    #[inline(always)]
    pub(super) fn observe_step(&mut self, t: f64, state: &State, commanded: bool) {
        let dt = self.dt;
        let speed = state.velocity.norm();
        // a step that made the state non-finite ends the flight (the flight's checks) and
        // counts for neither distance nor time: NaN would reach the report, which JSON
        // cannot carry
        if t < self.end_t && speed.is_finite() {
            let h = dt.min(self.end_t - t);
            self.distance += 0.5 * (self.last_speed + speed) * h;
            self.flight_time = (t + dt).min(self.end_t);
        }
        self.last_speed = speed;
        self.max_speed = self.max_speed.max(speed);
        // cos of the tilt is the z component of b3
        let q = state.attitude.coords;
        let cos_tilt = 1.0 - 2.0 * (q.x * q.x + q.y * q.y);
        self.min_cos_tilt = self.min_cos_tilt.min(cos_tilt);
        // without motor lag the rotors take the command, which changes only at control
        // updates
        if self.lagged || commanded {
            self.thrust = collective_thrust(self.k_f, state);
        }
        self.peak_thrust = self.peak_thrust.max(self.thrust);
    }

    /// The report of a flight of `plan` that ended with `outcome` in `state` after
    /// `physics_steps` steps (at `sim_time_s`), having sent `frames` frames.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn finish(
        self,
        outcome: sim::Outcome,
        state: &State,
        plan: &Plan,
        course: &Course,
        physics_steps: u64,
        sim_time_s: f64,
        frames: u64,
        waypoint_tolerance_m: f64,
    ) -> FlightReport {
        let last = match course {
            Course::Plan => plan.waypoints.last().map_or(Vec3::zeros(), |w| w.position),
            Course::Reference { end, .. } => *end,
        };
        let planned = matches!(course, Course::Plan);
        let thrust_known = match course {
            Course::Plan => true,
            Course::Reference { pieces, .. } => *pieces,
        };
        let final_err = (state.position - last).norm();
        let miss = &self.miss;
        let miss_max = miss
            .iter()
            .filter(|m| m.is_finite())
            .fold(0.0f64, |a, b| a.max(*b));
        let all_reached = miss.iter().all(|m| m.is_finite());
        let reason = Outcome::reason_of(outcome);
        let (outcome, divergence) = Outcome::of(outcome);
        let t_flown = self.flight_time;
        let control_steps = self.control_steps;
        let waypoint_max_miss_m = if all_reached {
            miss_max
        } else {
            finite_or_max(miss, state, plan)
        };
        FlightReport {
            outcome,
            divergence,
            reason,
            tracked: match course {
                Course::Plan => {
                    outcome == Outcome::Completed
                        && all_reached
                        && waypoint_max_miss_m <= waypoint_tolerance_m
                }
                // a reference has no waypoints: it ends where it was told to
                Course::Reference { .. } => {
                    matches!(outcome, Outcome::Completed | Outcome::Landed)
                        && final_err <= waypoint_tolerance_m
                }
            },
            distance_flown_m: self.distance,
            planned_distance_m: plan.planned_distance_m,
            flight_time_s: t_flown,
            average_speed_mps: if t_flown > 0.0 {
                self.distance / t_flown
            } else {
                0.0
            },
            position_rms_error_m: if control_steps > 0 {
                (self.err2_sum / control_steps as f64).sqrt()
            } else {
                0.0
            },
            position_max_error_m: self.err_max,
            waypoint_max_miss_m: planned.then_some(waypoint_max_miss_m),
            final_position_error_m: finite(final_err),
            saturated_fraction: if control_steps > 0 {
                self.saturated_steps as f64 / control_steps as f64
            } else {
                0.0
            },
            envelope_excess_m: planned.then_some(plan.envelope.excess_m),
            sim_time_s,
            trajectory_duration_s: self.duration,
            physics_steps: Some(physics_steps),
            control_steps,
            saturated_steps: self.saturated_steps,
            frames,
            waypoints_kept: miss.len(),
            max_speed_mps: finite(self.max_speed),
            max_tilt_deg: Some(finite(
                self.min_cos_tilt.clamp(-1.0, 1.0).acos().to_degrees(),
            )),
            peak_thrust_n: Some(finite(self.peak_thrust)),
            planned_peak_thrust_n: thrust_known.then_some(plan.feasibility.peak_thrust_n),
            plan_feasible: thrust_known.then_some(plan.feasibility.feasible),
            collided: false,
            collision: None,
            min_clearance_m: None,
            stopped_at_goal: final_err <= GOAL_TOLERANCE_M
                && state.velocity.norm() < GOAL_SPEED_MPS,
            battery_soc_end: None,
            battery_min_voltage_v: None,
            energy_used_j: None,
            wind_mean_mps: None,
            wind_mean_velocity_mps: None,
            time_stretch: None,
            time_scaling_active_fraction: None,
            replans: 0,
            truncated: false,
        }
    }
}

/// How close to the goal (the last planned waypoint) a flight must end for
/// `stopped_at_goal` (m).
pub const GOAL_TOLERANCE_M: f64 = 0.05;
/// How slow it must be then (m/s).
pub const GOAL_SPEED_MPS: f64 = 0.1;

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
