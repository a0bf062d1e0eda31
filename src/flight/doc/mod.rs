//! The flight and plan documents: the JSON that the CLI reads and the HTTP API takes,
//! their validation, and their translation into the numerical types.
//!
//! Every field is optional except the waypoints (or a stored plan's id); what is left out
//! takes the seed's defaults. Unknown fields are rejected, and every error names the field.

//!
//! The document types and the validated [`FlightSpec`] live here; [`schema`] holds the
//! OpenAPI schemas of their bounded values and `validate` their checks and translation.

use crate::control::Gains;
use crate::math::Vec3;
use crate::model::VehicleParams;
use crate::planner::{PlanError, PlannerOptions, Waypoint};
use crate::sim::{Bounds, Limits, NoiseSpec};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

pub(crate) mod schema;
mod validate;
mod world;

pub use validate::{
    Caps, PlanInput, PlanParts, flight_document_from_text, from_json, parse_waypoint_text,
    waypoints_from_rows,
};
pub use world::{
    AlgorithmDoc, BlockDoc, DEFAULT_COLLISION_RADIUS_M, DEFAULT_MARGIN_M, DEFAULT_RESOLUTION_M,
    ResolutionDoc, RouteDoc, WorldBoundsDoc, WorldDocument, WorldSpec, world_spec,
};

/// A problem with an input document, naming the field as a JSON path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SpecError {
    /// JSON path of the offending field, e.g. `planner.degree` or `waypoints[3]`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
    /// Whether the field alone is wrong, or only together with others.
    pub kind: SpecErrorKind,
}

/// What kind of problem a [`SpecError`] is. The OpenAPI document states every field's
/// range, so a document that follows it never gets a [`SpecErrorKind::Value`] error; the
/// other kinds are rules a schema cannot state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecErrorKind {
    /// The value is outside its documented range, or missing where it is required.
    Value,
    /// Values each valid on their own that do not work together, or not within the
    /// service's caps (e.g. fewer than two distinct waypoints, a control rate the physics
    /// rate is not a multiple of, a plan longer than allowed).
    Combination,
    /// A reference to something that does not exist (a `plan_id` no plan has).
    NotFound,
    /// No route joins the start to the goal in the world (the field says `start`,
    /// `goal` or `route`).
    NoRoute,
    /// The trajectory could not be made to keep the margin (the field names the
    /// segment or the waypoint).
    UnsafeTrajectory,
}

impl SpecError {
    /// A new error for `field`: its value is out of range.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        SpecError {
            field: field.into(),
            message: message.into(),
            kind: SpecErrorKind::Value,
        }
    }

    /// A new error for `field`: it does not work together with other fields.
    pub fn combination(field: impl Into<String>, message: impl Into<String>) -> Self {
        SpecError {
            kind: SpecErrorKind::Combination,
            ..SpecError::new(field, message)
        }
    }

    /// A new error for `field`: it names something that does not exist.
    pub fn not_found(field: impl Into<String>, message: impl Into<String>) -> Self {
        SpecError {
            kind: SpecErrorKind::NotFound,
            ..SpecError::new(field, message)
        }
    }

    /// A new error of another kind.
    pub fn of_kind(
        kind: SpecErrorKind,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        SpecError {
            kind,
            ..SpecError::new(field, message)
        }
    }
}

impl From<PlanError> for SpecError {
    fn from(e: PlanError) -> Self {
        // The document's vehicle fields are checked before planning, so what the planner
        // finds wrong with the vehicle is a derived quantity, such as a thrust limit
        // k_f·ω_max² that underflows to 0: a rule across fields.
        let across_fields = match &e {
            PlanError::TooFewWaypoints { .. }
            | PlanError::ExplicitTimesMismatch { .. }
            | PlanError::InvalidDuration { .. }
            | PlanError::HoverInfeasible { .. }
            | PlanError::NumericalFailure { .. } => true,
            PlanError::InvalidOption { field, .. } => field.starts_with("vehicle."),
            PlanError::NonFinite { .. }
            | PlanError::InvalidDegree { .. }
            | PlanError::InvalidSegmentTime { .. } => false,
        };
        if across_fields {
            SpecError::combination(e.field(), e.to_string())
        } else {
            SpecError::new(e.field(), e.to_string())
        }
    }
}

/// A waypoint row: `[x, y, z]` or `[x, y, z, yaw]` (m, m, m, rad).
pub type WaypointRow = Vec<f64>;

/// Planner options (section V of the seed). All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlannerDoc {
    /// Polynomial degree, odd, 3–11. Default 5 (minimum jerk); 7 is minimum snap.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<schema::Degree>, inline)]
    pub degree: Option<usize>,
    /// `smooth` (default): derivatives up to degree−1 continuous at interior waypoints.
    /// `stop`: the vehicle comes to rest at every waypoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub continuity: Option<ContinuityDoc>,
    /// How segment times are chosen. Default `log` (eq. 28); `explicit` when
    /// `segment_times` is given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_allocation: Option<TimeAllocationDoc>,
    /// k_t of eq. (28) (m/s near zero distance). Default 0.6.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub k_t: Option<f64>,
    /// Speed for `constant_speed` (m/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub speed_mps: Option<f64>,
    /// Durations of the input segments (s), each in (0, 3600], one per pair of consecutive
    /// waypoints.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SegmentTime>>, inline)]
    pub segment_times: Option<Vec<f64>>,
    /// Factor on every segment time. Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub time_scale: Option<f64>,
    /// Remove interior points that are equally spaced on a line (the seed's clean-up).
    /// Default true.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub remove_redundant: Option<bool>,
    /// When set (0–1], stretch the plan just enough that its peak thrust stays within
    /// this fraction of the vehicle's maximum.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub thrust_margin: Option<f64>,
}

/// Continuity at interior waypoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContinuityDoc {
    /// Derivatives 1..2k−2 continuous.
    Smooth,
    /// Derivatives 1..k−1 zero at every waypoint.
    Stop,
}

/// Time-allocation rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TimeAllocationDoc {
    /// Eq. (28): t = ln(d + 1)/k_t.
    Log,
    /// t = d / speed_mps.
    ConstantSpeed,
    /// `segment_times` as given.
    Explicit,
}

/// Vehicle selection and overrides. All optional; the preset supplies the rest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleDoc {
    /// `crazyflie` (default, the seed's "+" model) or `crazyflie-x` (RotorPy's parameters).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<schema::Preset>, inline)]
    pub preset: Option<String>,
    /// Rotor layout, `plus` or `x`; default the preset's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub layout: Option<LayoutDoc>,
    /// Mass (kg), 0.001–1000: a gram to a tonne.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.001, maximum = 1000.0)]
    pub mass_kg: Option<f64>,
    /// Principal inertia [Ixx, Iyy, Izz] (kg·m²), each 1e-9–1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Inertia; 3]>, inline, min_items = 3, max_items = 3)]
    pub inertia: Option<[f64; 3]>,
    /// Arm length (m), 0.005–10.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.005, maximum = 10.0)]
    pub arm_length_m: Option<f64>,
    /// Thrust coefficient (N/(rad/s)²), 1e-12–0.01 (the Crazyflie's is 6.1e-8).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-12, maximum = 0.01)]
    pub k_f: Option<f64>,
    /// Yaw-moment coefficient (N·m/(rad/s)²), 1e-14–0.001 (the Crazyflie's is 1.5e-9).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-14, maximum = 0.001)]
    pub k_m: Option<f64>,
    /// Lowest rotor speed (rad/s), 0–100 000 and below `rotor_speed_max`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100000.0)]
    pub rotor_speed_min: Option<f64>,
    /// Highest rotor speed (rad/s), at most 100 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub rotor_speed_max: Option<f64>,
    /// Gravity (m/s²), at most 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub gravity: Option<f64>,
    /// Model first-order motor lag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_lag: Option<bool>,
    /// Motor time constant (s), 0.0001–10; implies `motor_lag` unless it is false.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0001, maximum = 10.0)]
    pub motor_time_constant_s: Option<f64>,
    /// Model rotor drag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_drag: Option<bool>,
    /// In-plane rotor drag coefficient (N·s/m per rad/s), 0–0.01.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 0.01)]
    pub k_d: Option<f64>,
    /// Axial rotor drag coefficient (N·s/m per rad/s), 0–0.01.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 0.01)]
    pub k_z: Option<f64>,
    /// Radius of the sphere that must not touch a block or leave a world's bounds (m),
    /// at most 10. Default 0.1 (the Crazyflie 2.0 with propellers spans about 0.07 m
    /// from its centre).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub collision_radius_m: Option<f64>,
    /// A draining one-cell LiPo whose loaded voltage caps the rotor speeds. Absent: the
    /// seed's ideal supply.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub battery: Option<BatteryDoc>,
    /// Airframe drag against the air-relative velocity (what wind pushes on besides the
    /// rotor drag). Absent: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub body_drag: Option<BodyDragDoc>,
}

/// The battery (a 1S LiPo; see docs/ENGINE.md). All optional; defaults are the
/// Crazyflie 2.x pack's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BatteryDoc {
    /// Capacity (mAh), at most 100 000. Default 250.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub capacity_mah: Option<f64>,
    /// State of charge at the start, 0 (empty) to 1 (full). Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub soc: Option<f64>,
    /// Internal resistance of cell, protection and wiring (Ω), at most 10. Default 0.12.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub internal_resistance_ohm: Option<f64>,
    /// Firmware battery compensation: the same thrust at any voltage until the available
    /// maximum falls below the command. Default true.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compensation: Option<bool>,
    /// Efficiency from rotor shaft power to battery power, (0, 1]. Default 0.25.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub efficiency: Option<f64>,
    /// Rotor drag-torque coefficient for the power draw (N·m/(rad/s)²), at most 1;
    /// default the vehicle's k_m.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub torque_coefficient: Option<f64>,
    /// Constant draw of the electronics (A), at most 100. Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub electronics_current_a: Option<f64>,
    /// Loaded voltage below which the pack is depleted (V), at most 5. Default 3.0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 5.0)]
    pub cutoff_voltage_v: Option<f64>,
    /// Supply voltage the uncompensated duty is computed for (V), at most 5. Default 4.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 5.0)]
    pub reference_voltage_v: Option<f64>,
}

/// Body drag `F = −linear ∘ v − quadratic ∘ |v| ∘ v` per body axis, v the air-relative
/// velocity in the body frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BodyDragDoc {
    /// Linear coefficients along b₁, b₂, b₃ (N·s/m), each 0–100. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::DragCoefficient; 3]>, inline, min_items = 3, max_items = 3)]
    pub linear: Option<[f64; 3]>,
    /// Quadratic coefficients along b₁, b₂, b₃ (N·s²/m²), each 0–100. Default 0 (about
    /// 6e-4 for a Crazyflie-sized frame).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::DragCoefficient; 3]>, inline, min_items = 3, max_items = 3)]
    pub quadratic: Option<[f64; 3]>,
}

/// Rotor layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LayoutDoc {
    /// Rotors on ±x and ±y (seed eq. 4).
    Plus,
    /// Rotors at 45°.
    X,
}

/// Controller gains and options (section IV). All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ControllerDoc {
    /// K_p diagonal (1/s²). Default [10, 10, 15]. Each above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kp: Option<[f64; 3]>,
    /// K_d diagonal (1/s). Default 0.7·K_p (eq. 24), also when only `kp` is given. Each
    /// above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kd: Option<[f64; 3]>,
    /// K_R diagonal (1/s²). Default [180, 180, 180]. Each above 0, at most 100 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::AttitudeGain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kr: Option<[f64; 3]>,
    /// K_ω diagonal (1/s). Default [10, 10, 10]. Each above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kw: Option<[f64; 3]>,
    /// Factor on mg, eq. (27). Default 1.0 (the seed's hardware used 1.12).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub gravity_factor: Option<f64>,
    /// Add ω × Iω to u2. Default false.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyroscopic: Option<bool>,
    /// Flatness feed-forward of body rates and angular acceleration. Default false.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<bool>,
    /// A reference that waits for the vehicle: trajectory time advances at a rate
    /// s(t) in [s_min, 1] that falls when the vehicle lags or its rotors near saturation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_scaling: Option<TimeScalingDoc>,
    /// The second stage: when the position error still exceeds a threshold, the rest of
    /// the current segment is re-planned as a minimum-jerk polynomial from the vehicle's
    /// state to the next waypoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replan: Option<ReplanDoc>,
}

/// Re-planning the rest of a segment (`control::replan`). Every field is checked even
/// when `enabled` is false.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplanDoc {
    /// Turn it on. Default false (the plan is flown as planned).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Position error above which the rest of the segment is re-planned (m), at most
    /// 100. Default 0.15.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub error_threshold_m: Option<f64>,
    /// Least real time between two re-plans (s), at most 1000. Default 0.5.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub min_interval_s: Option<f64>,
    /// Least trajectory time left in the segment for a re-plan (s), at most 1000.
    /// Default 0.3.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub min_remaining_s: Option<f64>,
}

/// Time scaling of the reference (the governor of `control::time_scaling`). Every field
/// is checked even when `enabled` is false.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TimeScalingDoc {
    /// Turn it on. Default false (the seed's open-loop reference clock).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Tracking error at which s reaches s_min (m), at most 100. Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub max_error_m: Option<f64>,
    /// Tracking error below which the reference is not slowed (m), below `max_error_m`.
    /// Default 0.02.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub error_deadband_m: Option<f64>,
    /// Lowest rate, 0.01–1: the trajectory then takes at most 1/s_min times as long.
    /// Default 0.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.01, maximum = 1.0)]
    pub s_min: Option<f64>,
    /// Slowing starts when the busiest rotor demands more than 1 − this fraction of the
    /// thrust it can give, (0, 0.9]. Default 0.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.9)]
    pub thrust_headroom: Option<f64>,
    /// Time constant with which s follows its target (s), at most 10. Default 0.25.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub response_s: Option<f64>,
    /// Largest |ds/dt| (1/s), at most 100. Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub max_rate: Option<f64>,
    /// Largest |d²s/dt²| (1/s²), at most 10 000. Default 20.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_accel: Option<f64>,
}

/// Simulation options. All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SimDoc {
    /// RK4 physics rate (Hz). Default 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 50.0, maximum = 20000.0)]
    pub physics_rate_hz: Option<f64>,
    /// Controller rate (Hz); the physics rate must be a whole multiple. Default 500.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 10.0, maximum = 20000.0)]
    pub control_rate_hz: Option<f64>,
    /// Telemetry recording rate (Hz); the physics rate must be a whole multiple; 0 records
    /// only the first and last frame. Default 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub telemetry_rate_hz: Option<f64>,
    /// Time simulated after the trajectory ends, holding the last point (s). Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 600.0)]
    pub settle_time_s: Option<f64>,
    /// Simulated-time budget (s); a flight that needs more ends with `timeout`. At most the
    /// service's `QUADFLIGHT_MAX_SIM_TIME_S` (default 600, the maximum stated here).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub max_time_s: Option<f64>,
    /// Pacing against wall-clock time (service only): 0 as fast as possible (default),
    /// 1 real time, 2 twice as fast. 0, or from 0.01 to 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<schema::RealtimeFactor>, inline)]
    pub realtime_factor: Option<f64>,
    /// World box; a flight that leaves it ends with `left_bounds`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<BoundsDoc>,
    /// Speed above which the flight is diverged (m/s). Default 20.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub max_speed_mps: Option<f64>,
    /// Body rate above which the flight is diverged (rad/s). Default 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_body_rate_radps: Option<f64>,
    /// Distance from the reference beyond which the vehicle has lost control (m): the
    /// flight ends `lost_control` (reason `tracking`) at that instant. Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_position_error_m: Option<f64>,
    /// How close every kept waypoint must be passed for the report's `tracked` (m).
    /// Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub waypoint_tolerance_m: Option<f64>,
    /// Measurement noise on the state the controller sees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseDoc>,
    /// Initial state; default at rest at the first waypoint, hovering.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<InitialStateDoc>,
    /// Wind: a mean vector, gusts and Dryden turbulence, acting through the air-relative
    /// velocity on the rotor drag and body drag (a vehicle with neither feels none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wind: Option<WindDoc>,
}

/// Wind at the vehicle (world frame). All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"mean": [0, 3, 0], "turbulence": "moderate", "seed": 11}))]
pub struct WindDoc {
    /// Mean wind [x, y, z] (m/s), each within ±100. Default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::WindComponent; 3]>, inline, min_items = 3, max_items = 3)]
    pub mean: Option<[f64; 3]>,
    /// Discrete gusts (at most 100).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 100)]
    pub gusts: Option<Vec<GustDoc>>,
    /// Dryden turbulence (MIL-F-8785C low altitude): `none` (default), `light`,
    /// `moderate` or `severe` (15, 30, 45 knots at 20 ft).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub turbulence: Option<TurbulenceDoc>,
    /// Explicit turbulence intensities [σ_u, σ_v, σ_w] (m/s), each 0–100; instead of
    /// `turbulence`'s.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::TurbulenceIntensity; 3]>, inline, min_items = 3, max_items = 3)]
    pub intensities_mps: Option<[f64; 3]>,
    /// Altitude the Dryden scales are taken at (m), 0–1000 (clamped to 3.05–305 m).
    /// Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub altitude_m: Option<f64>,
    /// Length scales [L_u, L_v, L_w] (m), each in (0, 10 000], instead of the altitude's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::LengthScale; 3]>, inline, min_items = 3, max_items = 3)]
    pub length_scales_m: Option<[f64; 3]>,
    /// Seed of the turbulence, any unsigned 64-bit integer; default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(format = "uint64", minimum = 0, maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

/// Turbulence level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TurbulenceDoc {
    /// No turbulence.
    None,
    /// 15 knots at 20 ft.
    Light,
    /// 30 knots at 20 ft.
    Moderate,
    /// 45 knots at 20 ft.
    Severe,
}

/// A discrete gust: rises as a half cosine over `rise_s`, holds for `hold_s`, falls
/// the same way.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GustDoc {
    /// Start time (s), 0–3600. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 3600.0)]
    pub start_s: Option<f64>,
    /// Peak wind added [x, y, z] (m/s), each within ±100. Default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::WindComponent; 3]>, inline, min_items = 3, max_items = 3)]
    pub amplitude: Option<[f64; 3]>,
    /// Rise (and fall) time (s), in (0, 600]. Default 0.5.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub rise_s: Option<f64>,
    /// Time at the peak (s), 0–600. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 600.0)]
    pub hold_s: Option<f64>,
}

/// World box; any bound may be null (open). `floor` and `ceiling` are shorthands for
/// the z bounds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BoundsDoc {
    /// Lower corner [x, y, z] (m), entries may be null.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::OptionalCoordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub min: Option<[Option<f64>; 3]>,
    /// Upper corner [x, y, z] (m), entries may be null; each above the lower corner's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::OptionalCoordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub max: Option<[Option<f64>; 3]>,
    /// Lowest allowed z (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub floor: Option<f64>,
    /// Highest allowed z (m); above `floor`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub ceiling: Option<f64>,
}

/// Gaussian measurement noise (standard deviations) and its seed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NoiseDoc {
    /// Position noise (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub position_std_m: Option<f64>,
    /// Velocity noise (m/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub velocity_std_mps: Option<f64>,
    /// Attitude noise (rad).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub attitude_std_rad: Option<f64>,
    /// Body-rate noise (rad/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub rate_std_radps: Option<f64>,
    /// Seed, any unsigned 64-bit integer; default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(format = "uint64", minimum = 0, maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

/// Initial state overrides.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct InitialStateDoc {
    /// Position (m); default the first waypoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub position: Option<[f64; 3]>,
    /// Velocity (m/s), each component within ±100; default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Velocity; 3]>, inline, min_items = 3, max_items = 3)]
    pub velocity: Option<[f64; 3]>,
    /// Yaw (rad); default the first waypoint's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub yaw: Option<f64>,
}

/// The document for planning only: waypoints, planner options, and the vehicle whose
/// thrust limit the feasibility check uses.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "waypoints": [[0, 0, 0], [2, 0, 0], [2, 2, 0], [2, 2, 2]],
    "planner": {"degree": 5, "k_t": 0.6}
}))]
pub struct PlanDocument {
    /// Waypoints as `[x, y, z]` or `[x, y, z, yaw]` rows (m, rad), at least two distinct
    /// ones; at most the service's `QUADFLIGHT_MAX_WAYPOINTS` (default 10 000, the maximum
    /// stated here). Required unless a world gives `start` and `goal`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    #[schema(value_type = Vec<schema::WaypointRow>, min_items = 2, max_items = 10000)]
    pub waypoints: Vec<WaypointRow>,
    /// Planner options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerDoc>,
    /// Vehicle for the feasibility check.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleDoc>,
    /// A world to plan in (inline). Give `world` or `world_id`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world: Option<WorldDocument>,
    /// Id of a world stored with `POST /v1/worlds` (service only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world_id: Option<String>,
    /// With a world and instead of `waypoints`: where the route starts [x, y, z] (m).
    /// Default the world's own `start`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub start: Option<[f64; 3]>,
    /// With a world and instead of `waypoints`: where the route ends [x, y, z] (m).
    /// Default the world's own `goal`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub goal: Option<[f64; 3]>,
    /// Route search and clearance options (with a world).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteDoc>,
}

/// The flight document: what to fly and how. Give `waypoints` or a stored plan's
/// `plan_id` (service only), not both.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "waypoints": [[0, 0, 0], [2, 0, 0], [2, 2, 0, 1.57]],
    "sim": {"settle_time_s": 1}
}))]
pub struct FlightDocument {
    /// Waypoints as `[x, y, z]` or `[x, y, z, yaw]` rows (m, rad), at least two distinct
    /// ones; at most the service's `QUADFLIGHT_MAX_WAYPOINTS` (default 10 000, the maximum
    /// stated here). Required unless `plan_id` is given, or a world with `start` and
    /// `goal`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::WaypointRow>>, min_items = 2, max_items = 10000)]
    pub waypoints: Option<Vec<WaypointRow>>,
    /// Id of a plan created with `POST /v1/plans`; its waypoints and planner options are used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan_id: Option<String>,
    /// Planner options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerDoc>,
    /// Vehicle preset and overrides.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleDoc>,
    /// Controller gains and options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<ControllerDoc>,
    /// Simulation options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sim: Option<SimDoc>,
    /// A name for the flight, shown by the dashboard and usable as a filter of
    /// `GET /v1/flights` (1–100 characters, no control characters).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(
        min_length = 1,
        max_length = 100,
        pattern = r"^[^\u0000-\u001F\u007F-\u009F]+$"
    )]
    pub name: Option<String>,
    /// Labels for the flight, each usable as a filter of `GET /v1/flights` (at most 20,
    /// each 1–50 characters, no control characters).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 20, value_type = Option<Vec<schema::Tag>>)]
    pub tags: Option<Vec<String>>,
    /// A world to plan in (inline). Give `world` or `world_id`, not both.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world: Option<WorldDocument>,
    /// Id of a world stored with `POST /v1/worlds` (service only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world_id: Option<String>,
    /// With a world and instead of `waypoints`: where the route starts [x, y, z] (m).
    /// Default the world's own `start`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub start: Option<[f64; 3]>,
    /// With a world and instead of `waypoints`: where the route ends [x, y, z] (m).
    /// Default the world's own `goal`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub goal: Option<[f64; 3]>,
    /// Route search and clearance options (with a world).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteDoc>,
}

/// Everything the numerical core needs for a flight, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightSpec {
    /// Input waypoints (before clean-up).
    pub waypoints: Vec<Waypoint>,
    /// Planner options.
    pub planner: PlannerOptions,
    /// Vehicle.
    pub vehicle: VehicleParams,
    /// Controller gains.
    pub gains: Gains,
    /// Simulation settings.
    pub sim: SimSettings,
    /// The world the flight is checked against, if it flies in one.
    pub world: Option<FlightWorld>,
    /// The time scaling of the reference, when it is enabled.
    pub time_scaling: Option<TimeScalingSpec>,
    /// Re-planning the rest of a segment, when it is enabled.
    pub replan: Option<crate::control::replan::ReplanParams>,
}

/// How the reference's trajectory time advances in a flight with time scaling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeScalingSpec {
    /// The governor's options.
    pub params: crate::control::time_scaling::TimeScalingParams,
    /// Hold s at this constant instead of governing it (not in the document: for checking
    /// the scaling against a plan whose segment times are divided by it).
    pub forced: Option<f64>,
}

/// What a flight in a world is checked against at every physics step.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightWorld {
    /// The bounds and blocks.
    pub world: crate::world::World,
    /// Radius of the vehicle's collision sphere (m).
    pub collision_radius_m: f64,
}

/// Validated simulation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Physics step (s).
    pub physics_dt: f64,
    /// Physics steps per control update.
    pub control_every: u32,
    /// Physics steps per telemetry frame; 0 for first and last only.
    pub telemetry_every: u32,
    /// Settle time after the trajectory (s).
    pub settle_time_s: f64,
    /// Simulated-time budget (s).
    pub max_time_s: Option<f64>,
    /// Wall-clock pacing factor (0 = unpaced). The engine ignores it; the service paces.
    pub realtime_factor: f64,
    /// Divergence thresholds.
    pub limits: Limits,
    /// Position error beyond which the vehicle has lost control (m).
    pub max_position_error_m: f64,
    /// Closest approach to each kept waypoint for `tracked` (m).
    pub waypoint_tolerance_m: f64,
    /// World box.
    pub bounds: Option<Bounds>,
    /// Sensor noise.
    pub noise: Option<NoiseSpec>,
    /// Initial position override (m).
    pub initial_position: Option<Vec3>,
    /// Initial velocity (m/s).
    pub initial_velocity: Vec3,
    /// Initial yaw override (rad).
    pub initial_yaw: Option<f64>,
    /// Wind; `None` is still air.
    pub wind: Option<crate::sim::WindSpec>,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            physics_dt: 1e-3,
            control_every: 2,
            telemetry_every: 10,
            settle_time_s: 2.0,
            max_time_s: None,
            realtime_factor: 0.0,
            limits: Limits::default(),
            max_position_error_m: 2.0,
            waypoint_tolerance_m: 0.1,
            bounds: None,
            noise: None,
            initial_position: None,
            initial_velocity: Vec3::zeros(),
            initial_yaw: None,
            wind: None,
        }
    }
}

#[cfg(test)]
mod tests;
