//! A recording flown against its plan: its frames, and a report judged by a simulated
//! flight's rules.

use super::path::path_length;
use super::{FLIP_GRACE_S, Recording, RecordingError, Sample, err, quat_of_rpy, rpy_of_quat};
use crate::flight::{
    Collision, Desired, FlightReport, FlightSpec, FlightWorld, Frame, GOAL_SPEED_MPS,
    GOAL_TOLERANCE_M, LossReason, Outcome,
};
use crate::math::Vec3;
use crate::planner::Plan;
use crate::world::{Obstacle, Obstacles};

/// The rules a recording is judged by: a simulated flight's of the same document.
#[derive(Clone, Debug)]
pub struct Judge {
    /// `sim.waypoint_tolerance_m`: how close every kept waypoint must be passed for
    /// `tracked` (m).
    pub waypoint_tolerance_m: f64,
    /// `sim.max_position_error_m`: beyond this distance from the reference the vehicle
    /// has lost control (m).
    pub max_position_error_m: f64,
    /// The plan's world and the vehicle's collision radius, if it flew in one.
    pub world: Option<FlightWorld>,
    /// The vehicle's thrust coefficient (N/(rad/s)²), for thrust from rotor speeds.
    pub k_f: f64,
}

impl Judge {
    /// The rules of a flight of `spec`.
    pub fn of(spec: &FlightSpec) -> Judge {
        Judge {
            waypoint_tolerance_m: spec.sim.waypoint_tolerance_m,
            max_position_error_m: spec.sim.max_position_error_m,
            world: spec.world.clone(),
            k_f: spec.vehicle.k_f,
        }
    }
}

/// A recording's frames and report.
#[derive(Clone, Debug, PartialEq)]
pub struct Replayed {
    /// One frame per sample from the trajectory's start to the flight's end.
    pub frames: Vec<Frame>,
    /// The report.
    pub report: FlightReport,
}

/// Contact with the world along the recorded path, checked at points no farther apart
/// than a quarter of the collision radius, so a wall is not stepped over between samples.
struct Contact {
    obstacles: Obstacles,
    radius: f64,
    min_clearance: f64,
}

impl Contact {
    fn new(w: &FlightWorld) -> Contact {
        Contact {
            obstacles: Obstacles::new(&w.world),
            radius: w.collision_radius_m,
            min_clearance: f64::INFINITY,
        }
    }

    /// The first contact on the way from `a` (at `ta`, already checked) to `b` (at `tb`).
    fn along(&mut self, ta: f64, a: Vec3, tb: f64, b: Vec3) -> Option<Collision> {
        let pieces = ((b - a).norm() / (0.25 * self.radius))
            .ceil()
            .clamp(1.0, 1e6) as usize;
        for k in 1..=pieces {
            let f = k as f64 / pieces as f64;
            if let Some(c) = self.at(ta + f * (tb - ta), a + f * (b - a)) {
                return Some(c);
            }
        }
        None
    }

    fn at(&mut self, t: f64, p: Vec3) -> Option<Collision> {
        let (c, obstacle) = self.obstacles.point_clearance(&p);
        self.min_clearance = self.min_clearance.min(c);
        (c < self.radius).then_some(Collision {
            time_s: t,
            point: [p.x, p.y, p.z],
            block: match obstacle {
                Obstacle::Block(i) => Some(i),
                Obstacle::Bounds => None,
            },
        })
    }
}

fn arr(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl Recording {
    /// The frames and report of this recording flown against `plan` under `judge`'s
    /// rules, its time shifted by `offset` (trajectory time = log time − offset).
    /// Samples before the trajectory starts are left out. A log that ends before the
    /// plan is `truncated`, its metrics over what was recorded; one that begins after
    /// the plan's end, or ends before its start, is refused.
    pub fn replay(
        &self,
        plan: &Plan,
        offset: f64,
        judge: &Judge,
    ) -> Result<Replayed, RecordingError> {
        let duration = plan.trajectory.duration();
        let s: Vec<Sample> = self
            .samples
            .iter()
            .filter(|x| x.t - offset >= 0.0)
            .map(|x| Sample {
                t: x.t - offset,
                ..*x
            })
            .collect();
        let Some(first) = s.first() else {
            let end = self.samples[self.samples.len() - 1].t - offset;
            return Err(err(
                "t",
                format!(
                    "the recording ends at trajectory time {end:.3} s, before the trajectory \
                     starts at 0 s"
                ),
            ));
        };
        if first.t > duration {
            return Err(err(
                "t",
                format!(
                    "the recording starts at trajectory time {:.3} s, after the plan's end at \
                     {duration:.3} s",
                    first.t
                ),
            ));
        }
        if s.len() < 2 {
            return Err(err(
                "t",
                "the recording has fewer than 2 samples from the trajectory's start",
            ));
        }
        let n = s.len();
        // derivatives by differences where the log has none
        let diff = |i: usize, f: &dyn Fn(usize) -> Vec3| -> Vec3 {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (f(b) - f(a)) / (s[b].t - s[a].t)
        };
        let vel: Vec<Vec3> = (0..n)
            .map(|i| s[i].v.unwrap_or_else(|| diff(i, &|j| s[j].p)))
            .collect();
        let acc: Vec<Vec3> = (0..n)
            .map(|i| s[i].a.unwrap_or_else(|| diff(i, &|j| vel[j])))
            .collect();

        let wps = &plan.waypoints;
        let n_wp = wps.len();
        let mut miss = vec![f64::INFINITY; n_wp];
        let mut contact = judge.world.as_ref().map(Contact::new);
        let max_err_sq = judge.max_position_error_m * judge.max_position_error_m;
        let mut frames = Vec::with_capacity(n);
        let mut seg = 0;
        let (mut err2, mut err_max, mut max_speed) = (0.0, 0.0f64, 0.0f64);
        let mut min_cos_tilt: Option<f64> = None;
        let mut peak_thrust: Option<f64> = None;
        let mut min_vbat: Option<f64> = None;
        let mut upside_down_since: Option<f64> = None;
        let (mut outcome, mut reason, mut collision) = (Outcome::Completed, None, None);
        for i in 0..n {
            let x = &s[i];
            let r = plan.trajectory.eval_from(x.t, &mut seg);
            let attitude = x.q.or_else(|| x.rpy.map(quat_of_rpy));
            let q = attitude.unwrap_or([0.0, 0.0, 0.0, 1.0]);
            let e2 = (x.p - r.position).norm_squared();
            err2 += e2;
            err_max = err_max.max(e2.sqrt());
            max_speed = max_speed.max(vel[i].norm());
            // the closest approach to the waypoints around the current segment, each
            // searched between its neighbours' planned times, as a simulated flight does
            if n_wp > 0 {
                let (lo, hi) = if x.t >= duration {
                    (n_wp - 1, n_wp - 1)
                } else {
                    let j = seg.min(n_wp.saturating_sub(2));
                    (j, (j + 1).min(n_wp - 1))
                };
                for j in lo..=hi {
                    miss[j] = miss[j].min((x.p - wps[j].position).norm());
                }
            }
            let cos_tilt = 1.0 - 2.0 * (q[0] * q[0] + q[1] * q[1]);
            if attitude.is_some() {
                min_cos_tilt = Some(min_cos_tilt.map_or(cos_tilt, |m| m.min(cos_tilt)));
            }
            let rotors = x.rotors.unwrap_or_else(|| {
                x.motor_thrust
                    .map_or([0.0; 4], |f| f.map(|fi| (fi / judge.k_f).sqrt()))
            });
            let thrust = x
                .thrust
                .or_else(|| {
                    x.rotors
                        .map(|w| w.iter().map(|wi| judge.k_f * wi * wi).sum::<f64>())
                })
                .or_else(|| x.motor_thrust.map(|f| f.iter().sum::<f64>()));
            if let Some(th) = thrust {
                peak_thrust = Some(peak_thrust.map_or(th, |p| p.max(th)));
            }
            if let Some(v) = x.vbat {
                min_vbat = Some(min_vbat.map_or(v, |m| m.min(v)));
            }
            frames.push(Frame {
                t: x.t,
                position: arr(&x.p),
                velocity: arr(&vel[i]),
                acceleration: arr(&acc[i]),
                orientation: q,
                euler: x.rpy.unwrap_or_else(|| rpy_of_quat(q)),
                angular_velocity: x.rates.unwrap_or([0.0; 3]),
                desired: Desired {
                    position: arr(&r.position),
                    velocity: arr(&r.velocity),
                    acceleration: arr(&r.acceleration),
                    yaw: r.yaw,
                },
                rotor_speeds: rotors,
                thrust: thrust.unwrap_or(0.0),
                saturated: false,
                battery_voltage_v: x.vbat,
                ..Frame::default()
            });
            // the checks of a simulated flight: tracking, turning over, contact
            if e2 > max_err_sq {
                (outcome, reason) = (Outcome::LostControl, Some(LossReason::Tracking));
                break;
            }
            if attitude.is_some() && cos_tilt < 0.0 {
                let since = *upside_down_since.get_or_insert(x.t);
                if x.t - since >= FLIP_GRACE_S {
                    (outcome, reason) = (Outcome::LostControl, Some(LossReason::Flipped));
                    break;
                }
            } else {
                upside_down_since = None;
            }
            if let Some(c) = contact.as_mut() {
                let hit = if i == 0 {
                    c.at(x.t, x.p)
                } else {
                    c.along(s[i - 1].t, s[i - 1].p, x.t, x.p)
                };
                if hit.is_some() {
                    outcome = Outcome::Collided;
                    collision = hit;
                    break;
                }
            }
        }
        let kept = frames.len();
        let s = &s[..kept];
        let last = &s[kept - 1];
        let t_end = last.t;
        let truncated = outcome == Outcome::Completed && t_end < duration - 1e-9;
        let flight_time = t_end.min(duration);
        // the path flown during the trajectory: up to the first sample at its end
        let within = s
            .iter()
            .position(|x| x.t >= duration - 1e-12)
            .map_or(kept, |k| k + 1);
        let distance = path_length(&s[..within]);
        // a plan of a reference has no waypoints: its goal is where the reference ends
        let planned = !wps.is_empty();
        let goal = wps.last().map_or_else(
            || Vec3::from(plan.trajectory.eval(duration).position),
            |w| w.position,
        );
        let final_err = (last.p - goal).norm();
        let all_reached = miss.iter().all(|m| m.is_finite());
        // waypoints never approached count as missed by their distance from the end
        let waypoint_max_miss_m = miss
            .iter()
            .zip(wps)
            .map(|(m, w)| {
                if m.is_finite() {
                    *m
                } else {
                    (last.p - w.position).norm()
                }
            })
            .fold(0.0, f64::max);
        let f = &plan.feasibility;
        let report = FlightReport {
            outcome,
            divergence: None,
            reason,
            tracked: outcome == Outcome::Completed
                && all_reached
                && if planned {
                    waypoint_max_miss_m <= judge.waypoint_tolerance_m
                } else {
                    final_err <= judge.waypoint_tolerance_m
                },
            distance_flown_m: distance,
            planned_distance_m: plan.planned_distance_m,
            flight_time_s: flight_time,
            average_speed_mps: if flight_time > 0.0 {
                distance / flight_time
            } else {
                0.0
            },
            position_rms_error_m: (err2 / kept as f64).sqrt(),
            position_max_error_m: err_max,
            waypoint_max_miss_m: planned.then_some(waypoint_max_miss_m),
            final_position_error_m: final_err,
            saturated_fraction: 0.0,
            envelope_excess_m: planned.then_some(plan.envelope.excess_m),
            sim_time_s: t_end,
            trajectory_duration_s: duration,
            physics_steps: None,
            control_steps: 0,
            saturated_steps: 0,
            frames: kept as u64,
            waypoints_kept: n_wp,
            max_speed_mps: max_speed,
            max_tilt_deg: min_cos_tilt.map(|c| c.clamp(-1.0, 1.0).acos().to_degrees()),
            peak_thrust_n: peak_thrust,
            planned_peak_thrust_n: planned.then_some(f.peak_thrust_n),
            plan_feasible: planned.then_some(f.feasible),
            collided: collision.is_some(),
            collision,
            min_clearance_m: contact.map(|c| c.min_clearance),
            stopped_at_goal: final_err <= GOAL_TOLERANCE_M && vel[kept - 1].norm() < GOAL_SPEED_MPS,
            battery_soc_end: None,
            battery_min_voltage_v: min_vbat,
            energy_used_j: None,
            wind_mean_mps: None,
            wind_mean_velocity_mps: None,
            time_stretch: None,
            time_scaling_active_fraction: None,
            replans: 0,
            truncated,
        };
        Ok(Replayed { frames, report })
    }
}
