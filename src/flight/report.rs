//! Serializable views of a plan and of a flight's result.

use crate::planner::{Continuity, Plan, Removal};
use crate::sim;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A removed input waypoint and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RemovedWaypoint {
    /// Index in the input list.
    pub index: usize,
    /// `duplicate` (same point as the previous one) or `redundant` (equally spaced on a line).
    pub reason: String,
    /// For duplicates, the kept input index it repeats.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duplicate_of: Option<usize>,
}

/// Thrust feasibility of a plan (differential flatness: thrust = m‖a + g e₃‖).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FeasibilityView {
    /// Largest collective thrust the plan needs (N).
    pub peak_thrust_n: f64,
    /// When it is needed (s).
    pub peak_thrust_time_s: f64,
    /// The vehicle's largest collective thrust (N).
    pub max_thrust_n: f64,
    /// peak / max.
    pub thrust_ratio: f64,
    /// True when the peak is within the limit (and margin, if one was asked for).
    pub feasible: bool,
    /// Factor by which segment times were stretched to meet `thrust_margin` (1 if none).
    pub time_scale_applied: f64,
    /// Largest planned speed (m/s).
    pub peak_speed_mps: f64,
    /// Largest planned acceleration (m/s²).
    pub peak_acceleration_mps2: f64,
}

/// How far the plan leaves the bounding box of its waypoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EnvelopeView {
    /// Lower corner of the waypoints' box (m).
    #[schema(min_items = 3, max_items = 3)]
    pub min: [f64; 3],
    /// Upper corner (m).
    #[schema(min_items = 3, max_items = 3)]
    pub max: [f64; 3],
    /// Largest distance of the planned path outside the box (m).
    pub excess_m: f64,
    /// Largest excess above `max`, per axis (m).
    #[schema(min_items = 3, max_items = 3)]
    pub excess_above: [f64; 3],
    /// Largest excess below `min`, per axis (m).
    #[schema(min_items = 3, max_items = 3)]
    pub excess_below: [f64; 3],
}

/// A trajectory plan as JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanView {
    /// Polynomial degree.
    pub degree: usize,
    /// `smooth` or `stop`.
    pub continuity: String,
    /// Number of input waypoints.
    pub input_count: usize,
    /// Indices of the kept input waypoints.
    pub kept_indices: Vec<usize>,
    /// Kept waypoints as `[x, y, z, yaw]` (yaw unwrapped).
    #[schema(value_type = Vec<super::doc::schema::Vector4>, inline)]
    pub waypoints: Vec<[f64; 4]>,
    /// Removed input waypoints.
    pub removed: Vec<RemovedWaypoint>,
    /// Duration of each segment (s).
    pub segment_times: Vec<f64>,
    /// Start time of each segment (s).
    pub segment_starts: Vec<f64>,
    /// Total duration (s).
    pub duration_s: f64,
    /// Arc length of the planned path (m).
    pub planned_distance_m: f64,
    /// How to read `coefficients`.
    pub coefficient_convention: String,
    /// `coefficients[segment][axis][j]`: axes x, y, z, yaw; coefficient of τʲ with
    /// τ = t − segment start (ascending powers of local time).
    pub coefficients: Vec<Vec<Vec<f64>>>,
    /// Thrust feasibility.
    pub feasibility: FeasibilityView,
    /// Envelope excess.
    pub envelope: EnvelopeView,
    /// For a plan from `start` to `goal` in a world: the route searched.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteView>,
    /// In a world: the smallest clearance of the trajectory from any block or the
    /// bounds (m), certified to within 1 mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_clearance_m: Option<f64>,
    /// In a world: the margin the trajectory was held to (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_m: Option<f64>,
    /// In a world: true when every point of the trajectory keeps the margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safe: Option<bool>,
    /// In a world: waypoints added to make the trajectory safe.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repairs: Option<usize>,
    /// In a world, when not safe (`route.allow_unsafe`): the first segment that breaks
    /// the margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unsafe_segment: Option<UnsafeSegmentView>,
}

/// The text of [`PlanView::coefficient_convention`].
pub const COEFFICIENT_CONVENTION: &str = "coefficients[segment][axis][j] multiplies tau^j, \
tau = t - segment_starts[segment] in seconds; axes are x, y, z (m) and yaw (rad)";

fn arr3(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl PlanView {
    /// The JSON view of a plan made with `continuity`. `with_coefficients` false leaves the coefficient table
    /// empty (for very large plans in summaries).
    pub fn new(plan: &Plan, continuity: Continuity, with_coefficients: bool) -> Self {
        let tr = &plan.trajectory;
        let coefficients = if with_coefficients {
            (0..tr.segment_count())
                .map(|s| (0..4).map(|a| tr.coefficients(s, a).to_vec()).collect())
                .collect()
        } else {
            Vec::new()
        };
        let f = &plan.feasibility;
        let e = &plan.envelope;
        PlanView {
            degree: tr.degree(),
            continuity: match continuity {
                Continuity::Smooth => "smooth".into(),
                Continuity::Stop => "stop".into(),
            },
            input_count: plan.input_count,
            kept_indices: plan.kept.clone(),
            waypoints: plan
                .waypoints
                .iter()
                .map(|w| [w.position.x, w.position.y, w.position.z, w.yaw])
                .collect(),
            removed: plan
                .removed
                .iter()
                .map(|(i, r)| match r {
                    Removal::Duplicate { of } => RemovedWaypoint {
                        index: *i,
                        reason: "duplicate".into(),
                        duplicate_of: Some(*of),
                    },
                    Removal::Redundant => RemovedWaypoint {
                        index: *i,
                        reason: "redundant".into(),
                        duplicate_of: None,
                    },
                })
                .collect(),
            segment_times: tr.segment_durations().to_vec(),
            segment_starts: tr.segment_starts().to_vec(),
            duration_s: tr.duration(),
            planned_distance_m: plan.planned_distance_m,
            coefficient_convention: COEFFICIENT_CONVENTION.into(),
            coefficients,
            feasibility: FeasibilityView {
                peak_thrust_n: f.peak_thrust_n,
                peak_thrust_time_s: f.peak_thrust_time_s,
                max_thrust_n: f.max_thrust_n,
                thrust_ratio: f.thrust_ratio,
                feasible: f.feasible,
                time_scale_applied: f.time_scale_applied,
                peak_speed_mps: f.peak_speed_mps,
                peak_acceleration_mps2: f.peak_acceleration_mps2,
            },
            envelope: EnvelopeView {
                min: arr3(&e.min),
                max: arr3(&e.max),
                excess_m: e.excess_m,
                excess_above: arr3(&e.excess_above),
                excess_below: arr3(&e.excess_below),
            },
            route: None,
            min_clearance_m: None,
            margin_m: None,
            safe: None,
            repairs: None,
            unsafe_segment: None,
        }
    }

    /// The view of a plan made in a world: [`PlanView::new`] with the route, clearance
    /// and repairs.
    pub fn of_planned(planned: &Planned, continuity: Continuity, with_coefficients: bool) -> Self {
        let mut v = PlanView::new(&planned.plan, continuity, with_coefficients);
        if let Some(w) = &planned.world {
            v.route = w.route.clone();
            v.min_clearance_m = Some(w.min_clearance_m);
            v.margin_m = Some(w.margin_m);
            v.safe = Some(w.safe);
            v.repairs = Some(w.repairs);
            v.unsafe_segment = w.unsafe_segment.clone();
        }
        v
    }
}

/// How a flight ended: [`sim::Outcome`] at the boundary, serialised as its lower-case
/// name. The cause of a divergence is the report's own `divergence` field, so that the
/// JSON keeps one plain string per field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The trajectory and the settle time were flown.
    Completed,
    /// The state left the physically plausible region; see [`FlightReport::divergence`].
    Diverged,
    /// The vehicle left the world box.
    LeftBounds,
    /// The simulated-time budget ran out first.
    Timeout,
    /// The caller stopped the flight.
    Cancelled,
    /// The vehicle stopped flying the trajectory (see [`FlightReport::reason`]); the
    /// flight ended there.
    LostControl,
    /// The vehicle's collision sphere touched a block or left the world's bounds (see
    /// [`FlightReport::collision`]), or the vehicle hit the floor hard (`block` and the
    /// world null); the flight ended there.
    Collided,
    /// With `sim.ground`: the reference and the settle time were flown and the vehicle
    /// ended standing on the floor.
    Landed,
}

/// Why a flight lost control ([`sim::LossOfControl`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossReason {
    /// The body z axis pointed below the horizon for longer than a short grace period.
    Flipped,
    /// The position error exceeded `sim.max_position_error_m`.
    Tracking,
}

/// Which plausibility limit a diverged flight crossed ([`sim::Divergence`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// A state component became NaN or infinite.
    NonFinite,
    /// The speed exceeded its limit.
    Speed,
    /// The body rate exceeded its limit.
    BodyRate,
}

impl Outcome {
    /// The report's outcome and, for a divergence, its cause.
    pub fn of(o: sim::Outcome) -> (Outcome, Option<Divergence>) {
        match o {
            sim::Outcome::Completed => (Outcome::Completed, None),
            sim::Outcome::Diverged(d) => (Outcome::Diverged, Some(d.into())),
            sim::Outcome::LeftBounds => (Outcome::LeftBounds, None),
            sim::Outcome::Timeout => (Outcome::Timeout, None),
            sim::Outcome::Cancelled => (Outcome::Cancelled, None),
            sim::Outcome::LostControl(_) => (Outcome::LostControl, None),
            sim::Outcome::Collided => (Outcome::Collided, None),
            sim::Outcome::Landed => (Outcome::Landed, None),
        }
    }

    /// For a loss of control, its reason.
    pub fn reason_of(o: sim::Outcome) -> Option<LossReason> {
        match o {
            sim::Outcome::LostControl(sim::LossOfControl::Flipped) => Some(LossReason::Flipped),
            sim::Outcome::LostControl(sim::LossOfControl::Tracking) => Some(LossReason::Tracking),
            _ => None,
        }
    }

    /// The name it is serialised as, the same as [`sim::Outcome::as_str`].
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Diverged => "diverged",
            Outcome::LeftBounds => "left_bounds",
            Outcome::Timeout => "timeout",
            Outcome::Cancelled => "cancelled",
            Outcome::LostControl => "lost_control",
            Outcome::Collided => "collided",
            Outcome::Landed => "landed",
        }
    }
}

impl From<sim::Divergence> for Divergence {
    fn from(d: sim::Divergence) -> Self {
        match d {
            sim::Divergence::NonFinite => Divergence::NonFinite,
            sim::Divergence::Speed => Divergence::Speed,
            sim::Divergence::BodyRate => Divergence::BodyRate,
        }
    }
}

/// The result of a flight: the seed's Table I and more.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FlightReport {
    /// `completed` (the vehicle flew the trajectory and the settle time under control),
    /// `landed` (the same, ending on the floor of `sim.ground`), `lost_control`,
    /// `collided`, `diverged`, `left_bounds`, `timeout` or `cancelled`.
    #[schema(value_type = String)]
    pub outcome: Outcome,
    /// For `diverged`: `non_finite`, `speed` or `body_rate`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<String>)]
    pub divergence: Option<Divergence>,
    /// For `lost_control`: `flipped` (the body z axis pointed below the horizon for
    /// longer than 0.25 s) or `tracking` (the position error exceeded
    /// `sim.max_position_error_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<String>)]
    pub reason: Option<LossReason>,
    /// The one-word verdict: `completed`, and every kept waypoint passed within
    /// `sim.waypoint_tolerance_m` (default 0.1 m).
    #[serde(default)]
    pub tracked: bool,
    /// Path length flown during the trajectory, `[0, flight_time_s]` (m). Table I "Distance".
    pub distance_flown_m: f64,
    /// Arc length of the plan (m). Table I "Planned distance".
    pub planned_distance_m: f64,
    /// Time spent flying the trajectory: its duration, or less if the flight ended early (s).
    /// Table I "Time".
    pub flight_time_s: f64,
    /// distance_flown_m / flight_time_s (m/s). Table I "Velocity".
    pub average_speed_mps: f64,
    /// RMS of ‖r − r_T‖ over all control updates, settle time included (m).
    pub position_rms_error_m: f64,
    /// Largest ‖r − r_T‖ (m).
    pub position_max_error_m: f64,
    /// Largest, over the kept waypoints, of the closest approach to that waypoint (m),
    /// each searched between the neighbouring waypoints' planned times.
    /// Null for a flight with a `reference` (it has no waypoints).
    pub waypoint_max_miss_m: Option<f64>,
    /// Distance from the last waypoint at the end (m).
    pub final_position_error_m: f64,
    /// Fraction of control updates at which at least one rotor was clamped.
    pub saturated_fraction: f64,
    /// How far the plan leaves its waypoints' bounding box (m); null for a flight with a
    /// `reference`.
    pub envelope_excess_m: Option<f64>,
    /// Simulated time, settle included (s).
    pub sim_time_s: f64,
    /// Planned trajectory duration (s).
    pub trajectory_duration_s: f64,
    /// Number of RK4 steps; null for a recorded flight.
    pub physics_steps: Option<u64>,
    /// Number of control updates.
    pub control_steps: u64,
    /// Control updates with a clamped rotor.
    pub saturated_steps: u64,
    /// Telemetry frames emitted.
    pub frames: u64,
    /// Kept waypoints.
    pub waypoints_kept: usize,
    /// Largest speed flown (m/s).
    pub max_speed_mps: f64,
    /// Largest tilt of b₃ from vertical (degrees); null for a recorded flight whose log
    /// has no attitude.
    pub max_tilt_deg: Option<f64>,
    /// Largest collective rotor thrust (N); null for a recorded flight whose log has
    /// neither thrust, rotor speeds nor motor commands.
    pub peak_thrust_n: Option<f64>,
    /// Peak thrust the plan needed (N); for trajectory pieces, what they need as the
    /// firmware evaluates them; null for a setpoint stream (it carries no acceleration).
    pub planned_peak_thrust_n: Option<f64>,
    /// Whether the plan was within the thrust limit; null for a setpoint stream.
    pub plan_feasible: Option<bool>,
    /// In a world: whether the vehicle's collision sphere touched a block or left the
    /// bounds (the flight then ended `collided`). False without a world.
    #[serde(default)]
    pub collided: bool,
    /// The first contact, or null.
    #[serde(default)]
    pub collision: Option<Collision>,
    /// In a world: the smallest distance from the vehicle's centre to any block or to
    /// the bounds over the flown path (m), to within 5 mm above the true one; null
    /// without a world.
    #[serde(default)]
    pub min_clearance_m: Option<f64>,
    /// The vehicle ended within 0.05 m of the last planned waypoint (the goal) at under
    /// 0.1 m/s.
    #[serde(default)]
    pub stopped_at_goal: bool,
    /// With `vehicle.battery`: the state of charge at the end, 0–1; absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_soc_end: Option<f64>,
    /// With `vehicle.battery`: the lowest loaded voltage (V); absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_min_voltage_v: Option<f64>,
    /// With `vehicle.battery`: energy taken from the cell, internal losses included (J);
    /// absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy_used_j: Option<f64>,
    /// With `sim.wind`: the mean of the wind's speed at the vehicle over the flight's
    /// physics steps, gusts and turbulence included (m/s); absent without. Turbulence
    /// adds speed in every direction, so this exceeds the speed of the mean wind
    /// (`wind_mean_velocity_mps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_mean_mps: Option<f64>,
    /// With `sim.wind`: the mean of the wind's velocity at the vehicle over the flight
    /// `[x, y, z]` (m/s, world); its norm is the speed of the mean wind. Absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<super::doc::schema::Vector3>)]
    pub wind_mean_velocity_mps: Option<[f64; 3]>,
    /// With `controller.time_scaling`: flown trajectory time over planned, the real time
    /// the reference took to reach the plan's end over the plan's duration (≥ 1); absent
    /// without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_stretch: Option<f64>,
    /// With `controller.time_scaling`: the fraction of control updates at which the
    /// reference was slowed (s < 1); absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_scaling_active_fraction: Option<f64>,
    /// With `controller.replan`: how many times the rest of a segment was re-planned from
    /// the vehicle's state; 0 without.
    #[serde(default)]
    pub replans: u64,
    /// A recorded flight whose log ends before the plan does: its metrics cover what was
    /// recorded. Absent otherwise.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub truncated: bool,
}

/// Where and when a flight first touched something.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Collision {
    /// Simulated time of the contact (s).
    pub time_s: f64,
    /// The vehicle's centre then `[x, y, z]` (m).
    #[schema(value_type = super::doc::schema::Vector3)]
    pub point: [f64; 3],
    /// Index of the block touched (into the world's `blocks`), or null for the bounds.
    pub block: Option<usize>,
}

/// The searched route of a plan made from a start and a goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RouteView {
    /// The searched path before simplification: the start, voxel centres, the goal
    /// `[x, y, z]` (m); just the two ends when the straight line keeps the margin.
    #[schema(value_type = Vec<super::doc::schema::Vector3>)]
    pub points: Vec<[f64; 3]>,
    /// Its length (m).
    pub length_m: f64,
    /// The points kept by line-of-sight shortening, which the planner was given
    /// (before any repair).
    #[schema(value_type = Vec<super::doc::schema::Vector3>)]
    pub waypoints: Vec<[f64; 3]>,
    /// Length of the shortened path (m), never more than `length_m`.
    pub shortened_length_m: f64,
    /// Voxels the search expanded (0 when the straight line was clear).
    pub expanded: usize,
    /// Voxels of the occupancy grid (0 when none was needed).
    pub voxels: usize,
}

/// A trajectory segment that does not keep the margin.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct UnsafeSegmentView {
    /// Index of the segment in the plan.
    pub segment: usize,
    /// Trajectory time of its closest approach (s).
    pub time_s: f64,
    /// Where that is `[x, y, z]` (m).
    #[schema(value_type = super::doc::schema::Vector3)]
    pub point: [f64; 3],
    /// Its clearance there (m).
    pub clearance_m: f64,
    /// Index of the block it comes near, or null for the bounds.
    pub block: Option<usize>,
}

/// What planning in a world adds to a plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WorldPlanView {
    /// The route searched, for a plan from start to goal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteView>,
    /// Smallest clearance of the trajectory from any block or the bounds (m), certified
    /// to within 1 mm.
    pub min_clearance_m: f64,
    /// The margin the trajectory was held to (m).
    pub margin_m: f64,
    /// True when every point of the trajectory keeps the margin (less 1 mm, the
    /// certification's slack).
    pub safe: bool,
    /// Waypoints added to make it safe.
    pub repairs: usize,
    /// When not safe, the first segment that breaks the margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unsafe_segment: Option<UnsafeSegmentView>,
}

/// A plan, and what planning it in a world found.
#[derive(Clone, Debug)]
pub struct Planned {
    /// The plan.
    pub plan: Plan,
    /// With a world: route, clearance and repairs.
    pub world: Option<WorldPlanView>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_stored_before_the_optional_models_still_read_and_write_as_they_were() {
        let doc: crate::flight::FlightDocument =
            serde_json::from_value(serde_json::json!({"waypoints": [[0, 0, 0], [1, 0, 0]]}))
                .expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        let plan = crate::flight::plan_flight(&spec).expect("plan");
        let report = crate::flight::fly(&spec, &plan, &mut crate::flight::Discard).expect("flies");
        let mut stored = serde_json::to_value(&report).expect("json");
        let keys = [
            "battery_soc_end",
            "battery_min_voltage_v",
            "energy_used_j",
            "wind_mean_mps",
            "time_stretch",
            "time_scaling_active_fraction",
        ];
        for k in keys {
            assert!(stored.get(k).is_none(), "{k} written for a plain flight");
        }
        let back: FlightReport = serde_json::from_value(stored.clone()).expect("reads");
        assert_eq!(back, report);
        // and with them
        let obj = stored.as_object_mut().expect("object");
        for (i, k) in keys.iter().enumerate() {
            obj.insert((*k).to_string(), serde_json::json!(i as f64 + 0.5));
        }
        let with: FlightReport = serde_json::from_value(stored).expect("reads");
        assert_eq!(with.battery_soc_end, Some(0.5));
        assert_eq!(with.time_scaling_active_fraction, Some(5.5));
    }
}
