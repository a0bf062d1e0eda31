//! The flight and plan documents: the JSON that the CLI reads and the HTTP API takes,
//! their validation, and their translation into the numerical types.
//!
//! Every field is optional except the waypoints (or a stored plan's id); what is left out
//! takes the seed's defaults. Unknown fields are rejected, and every error names the field.

use crate::control::Gains;
use crate::math::Vec3;
use crate::model::{RotorDrag, VehicleParams, plus_layout, x_layout};
use crate::planner::{Continuity, PlanError, PlannerOptions, TimeAllocation, Waypoint};
use crate::sim::{Bounds, Limits, NoiseSpec};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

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

/// Service-wide ceilings on what one request may ask for, so that no request can
/// allocate or compute without bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Caps {
    /// Most waypoints in one request.
    pub max_waypoints: usize,
    /// Largest absolute coordinate (m).
    pub max_coordinate_m: f64,
    /// Longest planned trajectory (s).
    pub max_duration_s: f64,
    /// Longest simulated flight, trajectory plus settle (s).
    pub max_sim_time_s: f64,
}

impl Caps {
    /// The ceilings the service runs with unless configured otherwise.
    pub const DEFAULT: Caps = Caps {
        max_waypoints: 10_000,
        max_coordinate_m: 10_000.0,
        max_duration_s: 3_600.0,
        max_sim_time_s: 600.0,
    };
}

impl Default for Caps {
    fn default() -> Self {
        Caps::DEFAULT
    }
}

/// A waypoint row: `[x, y, z]` or `[x, y, z, yaw]` (m, m, m, rad).
pub type WaypointRow = Vec<f64>;

/// Largest absolute yaw of a waypoint or of the initial state (rad).
const MAX_YAW_RAD: f64 = 1e3;

/// Schemas of bounded values for the OpenAPI document. Each type here stands for one kind
/// of value in a field's `value_type`, with the bounds that the validation below enforces
/// (the ranges are the defaults of [`Caps`] where a cap applies; `tests/http_api.rs`
/// checks that the document and the server agree).
pub(crate) mod schema {
    use super::{MAX_YAW_RAD, MIN_REALTIME_FACTOR};
    use crate::model::VehicleParams;
    use utoipa::openapi::schema::{
        ArrayBuilder, ArrayItems, ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type,
    };
    use utoipa::openapi::{KnownFormat, RefOr, SchemaFormat};

    /// Largest absolute coordinate, the default of [`super::Caps::max_coordinate_m`] (m).
    const MAX_COORDINATE_M: f64 = 10_000.0;

    /// A double in `[lo, hi]`, or in `(lo, hi]` when `lo_open`.
    fn number(lo: f64, hi: f64, lo_open: bool) -> ObjectBuilder {
        let b = ObjectBuilder::new()
            .schema_type(Type::Number)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
            .maximum(Some(hi));
        if lo_open {
            b.exclusive_minimum(Some(lo))
        } else {
            b.minimum(Some(lo))
        }
    }

    macro_rules! schema_type {
        ($(#[doc = $doc:literal])* $name:ident = $schema:expr) => {
            $(#[doc = $doc])*
            pub(super) struct $name;
            impl utoipa::PartialSchema for $name {
                fn schema() -> RefOr<Schema> {
                    $schema.into()
                }
            }
            impl utoipa::ToSchema for $name {}
        };
    }

    schema_type!(
        /// A coordinate (m).
        Coordinate = number(-MAX_COORDINATE_M, MAX_COORDINATE_M, false).build()
    );
    schema_type!(
        /// A coordinate (m), or null for an open bound.
        OptionalCoordinate = number(-MAX_COORDINATE_M, MAX_COORDINATE_M, false)
            .schema_type(SchemaType::from_iter([Type::Number, Type::Null]))
            .build()
    );
    schema_type!(
        /// An initial velocity component (m/s).
        Velocity = number(-100.0, 100.0, false).build()
    );
    schema_type!(
        /// A position, velocity or rate gain.
        Gain = number(0.0, 1e4, false).build()
    );
    schema_type!(
        /// An attitude gain.
        AttitudeGain = number(0.0, 1e5, false).build()
    );
    schema_type!(
        /// A principal moment of inertia (kg·m²).
        Inertia = number(0.0, 1e3, true).build()
    );
    schema_type!(
        /// A segment duration (s).
        SegmentTime = number(0.0, 3600.0, true).build()
    );
    schema_type!(
        /// 0 (unpaced), or a pacing factor.
        RealtimeFactor = Schema::OneOf(
            OneOfBuilder::new()
            .item(
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .enum_values(Some([0])),
            )
            .item(number(MIN_REALTIME_FACTOR, 1000.0, false))
            .build()
        )
    );
    schema_type!(
        /// An odd polynomial degree.
        Degree = ObjectBuilder::new()
            .schema_type(Type::Integer)
            .enum_values(Some([3, 5, 7, 9, 11]))
            .build()
    );
    schema_type!(
        /// A vehicle preset.
        Preset = ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(VehicleParams::PRESETS))
            .build()
    );

    /// `[x, y, z, yaw]` in a plan (m, rad).
    pub(crate) struct Vector4;
    impl utoipa::PartialSchema for Vector4 {
        fn schema() -> RefOr<Schema> {
            ArrayBuilder::new()
                .items(
                    ObjectBuilder::new()
                        .schema_type(Type::Number)
                        .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double))),
                )
                .min_items(Some(4))
                .max_items(Some(4))
                .build()
                .into()
        }
    }
    impl utoipa::ToSchema for Vector4 {}

    /// `[x, y, z]` or `[x, y, z, yaw]`.
    pub(super) struct WaypointRow;
    impl utoipa::PartialSchema for WaypointRow {
        fn schema() -> RefOr<Schema> {
            let c = MAX_COORDINATE_M;
            let axis = |d: &str| number(-c, c, false).description(Some(d)).build();
            ArrayBuilder::new()
                .description(Some(
                    "A waypoint: `[x, y, z]` or `[x, y, z, yaw]`, coordinates in metres \
                     (world frame, z up), yaw in radians.",
                ))
                .prefix_items([
                    axis("x (m)"),
                    axis("y (m)"),
                    axis("z (m)"),
                    number(-MAX_YAW_RAD, MAX_YAW_RAD, false)
                        .description(Some("yaw (rad); default 0"))
                        .build(),
                ])
                .items(ArrayItems::False)
                .min_items(Some(3))
                .max_items(Some(4))
                .build()
                .into()
        }
    }
    impl utoipa::ToSchema for WaypointRow {}
}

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
    /// Mass (kg), at most 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub mass_kg: Option<f64>,
    /// Principal inertia [Ixx, Iyy, Izz] (kg·m²), each at most 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Inertia; 3]>, inline, min_items = 3, max_items = 3)]
    pub inertia: Option<[f64; 3]>,
    /// Arm length (m), at most 10.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub arm_length_m: Option<f64>,
    /// Thrust coefficient (N/(rad/s)²).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub k_f: Option<f64>,
    /// Yaw-moment coefficient (N·m/(rad/s)²).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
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
    /// Motor time constant (s), at most 10; implies `motor_lag` unless it is false.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub motor_time_constant_s: Option<f64>,
    /// Model rotor drag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_drag: Option<bool>,
    /// In-plane rotor drag coefficient.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub k_d: Option<f64>,
    /// Axial rotor drag coefficient.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub k_z: Option<f64>,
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
    /// K_p diagonal (1/s²). Default [10, 10, 15]. Each 0–10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kp: Option<[f64; 3]>,
    /// K_d diagonal (1/s). Default 0.7·K_p (eq. 24), also when only `kp` is given. Each 0–10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kd: Option<[f64; 3]>,
    /// K_R diagonal (1/s²). Default [180, 180, 180]. Each 0–100 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::AttitudeGain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kr: Option<[f64; 3]>,
    /// K_ω diagonal (1/s). Default [10, 10, 10]. Each 0–10 000.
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
    /// Measurement noise on the state the controller sees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseDoc>,
    /// Initial state; default at rest at the first waypoint, hovering.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<InitialStateDoc>,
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
    #[schema(minimum = -1000.0, maximum = 1000.0)]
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
    /// stated here).
    #[schema(value_type = Vec<schema::WaypointRow>, min_items = 2, max_items = 10000)]
    pub waypoints: Vec<WaypointRow>,
    /// Planner options.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerDoc>,
    /// Vehicle for the feasibility check.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleDoc>,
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
    /// stated here). Required unless `plan_id` is given.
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
            bounds: None,
            noise: None,
            initial_position: None,
            initial_velocity: Vec3::zeros(),
            initial_yaw: None,
        }
    }
}

fn finite_in(field: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<f64, SpecError> {
    let low_ok = if lo_open { v > lo } else { v >= lo };
    if v.is_finite() && low_ok && v <= hi {
        Ok(v)
    } else {
        let op = if lo_open { ">" } else { ">=" };
        Err(SpecError::new(
            field,
            format!("must be a finite number {op} {lo} and <= {hi}, got {v}"),
        ))
    }
}

fn vec3_in(field: &str, v: [f64; 3], lo: f64, hi: f64, lo_open: bool) -> Result<Vec3, SpecError> {
    for (i, x) in v.iter().enumerate() {
        finite_in(&format!("{field}[{i}]"), *x, lo, hi, lo_open)?;
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// Parse waypoint rows into waypoints, checking shape, finiteness and the caps.
pub fn waypoints_from_rows(rows: &[WaypointRow], caps: &Caps) -> Result<Vec<Waypoint>, SpecError> {
    if rows.len() < 2 {
        return Err(SpecError::new(
            "waypoints",
            format!("at least 2 waypoints are needed, got {}", rows.len()),
        ));
    }
    if rows.len() > caps.max_waypoints {
        return Err(SpecError::new(
            "waypoints",
            format!(
                "at most {} waypoints are allowed, got {}",
                caps.max_waypoints,
                rows.len()
            ),
        ));
    }
    let lim = caps.max_coordinate_m;
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            if r.len() != 3 && r.len() != 4 {
                return Err(SpecError::new(
                    format!("waypoints[{i}]"),
                    format!(
                        "must be [x, y, z] or [x, y, z, yaw], got {} numbers",
                        r.len()
                    ),
                ));
            }
            for (j, v) in r.iter().enumerate().take(3) {
                if !(v.is_finite() && v.abs() <= lim) {
                    return Err(SpecError::new(
                        format!("waypoints[{i}][{j}]"),
                        format!("must be a finite coordinate within ±{lim} m, got {v}"),
                    ));
                }
            }
            let yaw = r.get(3).copied().unwrap_or(0.0);
            if !(yaw.is_finite() && yaw.abs() <= MAX_YAW_RAD) {
                return Err(SpecError::new(
                    format!("waypoints[{i}][3]"),
                    format!("yaw must be a finite angle within ±{MAX_YAW_RAD} rad, got {yaw}"),
                ));
            }
            Ok(Waypoint {
                position: Vec3::new(r[0], r[1], r[2]),
                yaw,
            })
        })
        .collect()
}

/// Parse a plain-text waypoint list: one `x y z [yaw]` row per line, separated by spaces,
/// tabs or commas; `#` starts a comment; blank lines are skipped.
pub fn parse_waypoint_text(text: &str) -> Result<Vec<WaypointRow>, SpecError> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let row: Result<Vec<f64>, _> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(str::parse::<f64>)
            .collect();
        match row {
            Ok(r) => rows.push(r),
            Err(e) => {
                return Err(SpecError::new(
                    format!("waypoints[{}]", rows.len()),
                    format!("line {}: {e}: {line:?}", n + 1),
                ));
            }
        }
    }
    Ok(rows)
}

impl PlannerDoc {
    /// Translate into planner options.
    pub fn to_options(&self) -> Result<PlannerOptions, SpecError> {
        let mut o = PlannerOptions::default();
        if let Some(d) = self.degree {
            if !(3..=11).contains(&d) || d % 2 == 0 {
                return Err(SpecError::new(
                    "planner.degree",
                    format!("must be an odd number from 3 to 11, got {d}"),
                ));
            }
            o.degree = d;
        }
        if let Some(c) = self.continuity {
            o.continuity = match c {
                ContinuityDoc::Smooth => Continuity::Smooth,
                ContinuityDoc::Stop => Continuity::Stop,
            };
        }
        // every value given is checked, also those the chosen rule does not use
        let k_t = finite_in("planner.k_t", self.k_t.unwrap_or(0.6), 0.0, 100.0, true)?;
        let speed = self
            .speed_mps
            .map(|v| finite_in("planner.speed_mps", v, 0.0, 100.0, true))
            .transpose()?;
        if let Some(ts) = &self.segment_times {
            for (i, t) in ts.iter().enumerate() {
                finite_in(
                    &format!("planner.segment_times[{i}]"),
                    *t,
                    0.0,
                    3600.0,
                    true,
                )?;
            }
        }
        let rule = self
            .time_allocation
            .unwrap_or(if self.segment_times.is_some() {
                TimeAllocationDoc::Explicit
            } else if self.speed_mps.is_some() {
                TimeAllocationDoc::ConstantSpeed
            } else {
                TimeAllocationDoc::Log
            });
        o.time_allocation = match rule {
            TimeAllocationDoc::Log => TimeAllocation::Log { k_t },
            TimeAllocationDoc::ConstantSpeed => TimeAllocation::ConstantSpeed {
                speed_mps: speed.ok_or_else(|| {
                    SpecError::combination("planner.speed_mps", "is required for constant_speed")
                })?,
            },
            TimeAllocationDoc::Explicit => {
                TimeAllocation::Explicit(self.segment_times.clone().ok_or_else(|| {
                    SpecError::combination("planner.segment_times", "is required for explicit")
                })?)
            }
        };
        if let Some(s) = self.time_scale {
            o.time_scale = finite_in("planner.time_scale", s, 0.0, 1000.0, true)?;
        }
        if let Some(r) = self.remove_redundant {
            o.remove_redundant = r;
        }
        if let Some(m) = self.thrust_margin {
            o.thrust_margin = Some(finite_in("planner.thrust_margin", m, 0.0, 1.0, true)?);
        }
        Ok(o)
    }
}

impl VehicleDoc {
    /// The preset with the overrides applied, validated.
    pub fn to_params(&self) -> Result<VehicleParams, SpecError> {
        let name = self.preset.as_deref().unwrap_or("crazyflie");
        let mut p = VehicleParams::preset(name).ok_or_else(|| {
            SpecError::new(
                "vehicle.preset",
                format!(
                    "unknown preset {name:?}; expected one of {}",
                    VehicleParams::PRESETS.join(", ")
                ),
            )
        })?;
        // Every override is checked against its range, also those that a flag turns off
        // (`motor_time_constant_s` without `motor_lag`, `k_d` and `k_z` without `rotor_drag`).
        let check = |field: &str, v: Option<f64>, lo: f64, hi: f64, lo_open: bool| {
            v.map(|x| finite_in(&format!("vehicle.{field}"), x, lo, hi, lo_open))
                .transpose()
        };
        let mass_kg = check("mass_kg", self.mass_kg, 0.0, 1e3, true)?;
        let arm_length_m = check("arm_length_m", self.arm_length_m, 0.0, 10.0, true)?;
        let k_f = check("k_f", self.k_f, 0.0, f64::MAX, true)?;
        let k_m = check("k_m", self.k_m, 0.0, f64::MAX, true)?;
        let speed_min = check("rotor_speed_min", self.rotor_speed_min, 0.0, 1e5, false)?;
        let speed_max = check("rotor_speed_max", self.rotor_speed_max, 0.0, 1e5, true)?;
        let gravity = check("gravity", self.gravity, 0.0, 100.0, true)?;
        let tau = check(
            "motor_time_constant_s",
            self.motor_time_constant_s,
            0.0,
            10.0,
            true,
        )?;
        let k_d = check("k_d", self.k_d, 0.0, f64::MAX, false)?;
        let k_z = check("k_z", self.k_z, 0.0, f64::MAX, false)?;
        let set = |v: Option<f64>, slot: &mut f64| {
            if let Some(x) = v {
                *slot = x;
            }
        };
        set(mass_kg, &mut p.mass_kg);
        set(k_f, &mut p.k_f);
        set(k_m, &mut p.k_m);
        set(speed_min, &mut p.rotor_speed_min);
        set(speed_max, &mut p.rotor_speed_max);
        set(gravity, &mut p.gravity);
        if let Some(i) = self.inertia {
            p.inertia = vec3_in("vehicle.inertia", i, 0.0, 1e3, true)?;
        }
        let was_x = p.rotors == x_layout(p.arm_length_m);
        set(arm_length_m, &mut p.arm_length_m);
        let layout = self
            .layout
            .unwrap_or(if was_x { LayoutDoc::X } else { LayoutDoc::Plus });
        p.rotors = match layout {
            LayoutDoc::Plus => plus_layout(p.arm_length_m),
            LayoutDoc::X => x_layout(p.arm_length_m),
        };
        let lag = self
            .motor_lag
            .unwrap_or(tau.is_some() || p.motor_time_constant_s.is_some());
        p.motor_time_constant_s = if lag {
            Some(tau.or(p.motor_time_constant_s).unwrap_or(0.072))
        } else {
            None
        };
        let drag = self
            .rotor_drag
            .unwrap_or(k_d.is_some() || k_z.is_some() || p.rotor_drag.is_some());
        p.rotor_drag = if drag {
            let base = p.rotor_drag.unwrap_or(RotorDrag {
                k_d: 1.02506e-6,
                k_z: 7.553e-7,
            });
            Some(RotorDrag {
                k_d: k_d.unwrap_or(base.k_d),
                k_z: k_z.unwrap_or(base.k_z),
            })
        } else {
            None
        };
        // every value is in range by now: what is left are rules across fields
        // (rotor_speed_min below rotor_speed_max, a layout that can be mixed)
        p.validate()
            .map_err(|(f, m)| SpecError::combination(f, m))?;
        Ok(p)
    }
}

impl ControllerDoc {
    /// The gains, with eq. (24)'s K_d = 0.7 K_p when only K_p is given.
    pub fn to_gains(&self) -> Result<Gains, SpecError> {
        let mut g = Gains::default();
        if let Some(kp) = self.kp {
            g.kp = vec3_in("controller.kp", kp, 0.0, 1e4, false)?;
            g.kd = g.kp * 0.7;
        }
        if let Some(kd) = self.kd {
            g.kd = vec3_in("controller.kd", kd, 0.0, 1e4, false)?;
        }
        if let Some(kr) = self.kr {
            g.kr = vec3_in("controller.kr", kr, 0.0, 1e5, false)?;
        }
        if let Some(kw) = self.kw {
            g.kw = vec3_in("controller.kw", kw, 0.0, 1e4, false)?;
        }
        if let Some(f) = self.gravity_factor {
            g.gravity_factor = finite_in("controller.gravity_factor", f, 0.0, 10.0, false)?;
        }
        g.gyroscopic = self.gyroscopic.unwrap_or(false);
        g.feedforward = self.feedforward.unwrap_or(false);
        Ok(g)
    }
}

/// Slowest pacing the service accepts (other than 0, unpaced): a flight of the longest
/// simulated time then takes at most 100 times as long on the wall clock.
pub const MIN_REALTIME_FACTOR: f64 = 0.01;

fn steps_per(field: &str, physics_hz: f64, rate_hz: f64) -> Result<u32, SpecError> {
    let ratio = physics_hz / rate_hz;
    let n = ratio.round();
    if n < 1.0 || (ratio - n).abs() > 1e-9 * ratio {
        return Err(SpecError::combination(
            field,
            format!(
                "the physics rate ({physics_hz} Hz) must be a whole multiple of it, got {rate_hz} Hz"
            ),
        ));
    }
    Ok(n as u32)
}

impl SimDoc {
    /// Validated simulation settings.
    pub fn to_settings(&self, caps: &Caps) -> Result<SimSettings, SpecError> {
        let mut s = SimSettings::default();
        let phys = finite_in(
            "sim.physics_rate_hz",
            self.physics_rate_hz.unwrap_or(1000.0),
            50.0,
            20000.0,
            false,
        )?;
        s.physics_dt = 1.0 / phys;
        let ctrl = finite_in(
            "sim.control_rate_hz",
            self.control_rate_hz.unwrap_or(500.0f64.min(phys)),
            10.0,
            20000.0,
            false,
        )?;
        s.control_every = steps_per("sim.control_rate_hz", phys, ctrl)?;
        let tel = finite_in(
            "sim.telemetry_rate_hz",
            self.telemetry_rate_hz.unwrap_or(100.0f64.min(phys)),
            0.0,
            1000.0,
            false,
        )?;
        s.telemetry_every = if tel == 0.0 {
            0
        } else {
            steps_per("sim.telemetry_rate_hz", phys, tel)?
        };
        if let Some(t) = self.settle_time_s {
            s.settle_time_s = finite_in("sim.settle_time_s", t, 0.0, 600.0, false)?;
        }
        if let Some(t) = self.max_time_s {
            s.max_time_s = Some(finite_in(
                "sim.max_time_s",
                t,
                0.0,
                caps.max_sim_time_s,
                true,
            )?);
        }
        if let Some(r) = self.realtime_factor {
            let r = finite_in("sim.realtime_factor", r, 0.0, 1000.0, false)?;
            // the service sleeps until t / r: a tiny factor would overflow the wall-clock
            // arithmetic (a panic) or hold a worker for years
            if r > 0.0 && r < MIN_REALTIME_FACTOR {
                return Err(SpecError::new(
                    "sim.realtime_factor",
                    format!("must be 0 (unpaced) or from {MIN_REALTIME_FACTOR} to 1000, got {r}"),
                ));
            }
            s.realtime_factor = r;
        }
        if let Some(v) = self.max_speed_mps {
            s.limits.max_speed_mps = finite_in("sim.max_speed_mps", v, 0.0, 1000.0, true)?;
        }
        if let Some(v) = self.max_body_rate_radps {
            s.limits.max_body_rate_radps =
                finite_in("sim.max_body_rate_radps", v, 0.0, 10000.0, true)?;
        }
        if let Some(b) = &self.bounds {
            s.bounds = Some(b.to_bounds()?);
        }
        if let Some(n) = &self.noise {
            let std = |f: &str, v: Option<f64>, hi: f64| {
                finite_in(&format!("sim.noise.{f}"), v.unwrap_or(0.0), 0.0, hi, false)
            };
            s.noise = Some(NoiseSpec {
                position_std_m: std("position_std_m", n.position_std_m, 10.0)?,
                velocity_std_mps: std("velocity_std_mps", n.velocity_std_mps, 10.0)?,
                attitude_std_rad: std("attitude_std_rad", n.attitude_std_rad, 1.0)?,
                rate_std_radps: std("rate_std_radps", n.rate_std_radps, 10.0)?,
                seed: n.seed.unwrap_or(0),
            });
        }
        if let Some(i) = &self.initial_state {
            let lim = caps.max_coordinate_m;
            if let Some(p) = i.position {
                s.initial_position =
                    Some(vec3_in("sim.initial_state.position", p, -lim, lim, false)?);
            }
            if let Some(v) = i.velocity {
                s.initial_velocity =
                    vec3_in("sim.initial_state.velocity", v, -100.0, 100.0, false)?;
            }
            if let Some(y) = i.yaw {
                s.initial_yaw = Some(finite_in(
                    "sim.initial_state.yaw",
                    y,
                    -MAX_YAW_RAD,
                    MAX_YAW_RAD,
                    false,
                )?);
            }
        }
        Ok(s)
    }
}

impl BoundsDoc {
    /// The world box, open where a bound is null.
    pub fn to_bounds(&self) -> Result<Bounds, SpecError> {
        let mut min = Vec3::repeat(f64::NEG_INFINITY);
        let mut max = Vec3::repeat(f64::INFINITY);
        for (name, src, dst) in [("min", &self.min, &mut min), ("max", &self.max, &mut max)] {
            if let Some(arr) = src {
                for (i, v) in arr.iter().enumerate() {
                    if let Some(v) = v {
                        dst[i] =
                            finite_in(&format!("sim.bounds.{name}[{i}]"), *v, -1e4, 1e4, false)?;
                    }
                }
            }
        }
        if let Some(f) = self.floor {
            min.z = finite_in("sim.bounds.floor", f, -1e4, 1e4, false)?;
        }
        if let Some(c) = self.ceiling {
            max.z = finite_in("sim.bounds.ceiling", c, -1e4, 1e4, false)?;
        }
        for i in 0..3 {
            if min[i] >= max[i] {
                return Err(SpecError::combination(
                    "sim.bounds",
                    format!(
                        "lower bound {} must be below upper bound {} on axis {i}",
                        min[i], max[i]
                    ),
                ));
            }
        }
        Ok(Bounds { min, max })
    }
}

impl PlanDocument {
    /// Waypoints, planner options and vehicle, validated.
    pub fn to_parts(
        &self,
        caps: &Caps,
    ) -> Result<(Vec<Waypoint>, PlannerOptions, VehicleParams), SpecError> {
        let wps = waypoints_from_rows(&self.waypoints, caps)?;
        let opts = self.planner.clone().unwrap_or_default().to_options()?;
        let vehicle = self.vehicle.clone().unwrap_or_default().to_params()?;
        Ok((wps, opts, vehicle))
    }
}

impl FlightDocument {
    /// Validate into a flight spec. `plan_id` must already have been resolved into
    /// `waypoints` (and `planner`) by the caller; here it is an error.
    pub fn to_spec(&self, caps: &Caps) -> Result<FlightSpec, SpecError> {
        if self.plan_id.is_some() && self.waypoints.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "give either waypoints or plan_id, not both",
            ));
        }
        let rows = match (&self.waypoints, &self.plan_id) {
            (Some(w), _) => w,
            (None, Some(_)) => {
                return Err(SpecError::combination(
                    "plan_id",
                    "stored plans can only be flown through the service",
                ));
            }
            (None, None) => {
                return Err(SpecError::combination(
                    "waypoints",
                    "is required (or plan_id)",
                ));
            }
        };
        let waypoints = waypoints_from_rows(rows, caps)?;
        Ok(FlightSpec {
            waypoints,
            planner: self.planner.clone().unwrap_or_default().to_options()?,
            vehicle: self.vehicle.clone().unwrap_or_default().to_params()?,
            gains: self.controller.clone().unwrap_or_default().to_gains()?,
            sim: self.sim.clone().unwrap_or_default().to_settings(caps)?,
        })
    }
}

/// Parse a JSON document, naming the field of any type error or unknown field.
pub fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, SpecError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { String::new() } else { path };
        SpecError::new(field, e.into_inner().to_string())
    })
}

/// Read a flight document from text: JSON if it starts with `{`, else a plain waypoint list.
pub fn flight_document_from_text(text: &str) -> Result<FlightDocument, SpecError> {
    if text.trim_start().starts_with('{') {
        from_json(text)
    } else {
        Ok(FlightDocument {
            waypoints: Some(parse_waypoint_text(text)?),
            ..FlightDocument::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_seeds() {
        let doc: FlightDocument =
            from_json(r#"{"waypoints": [[0,0,0],[1,0,0,0.5]]}"#).expect("valid");
        let spec = doc.to_spec(&Caps::default()).expect("valid");
        assert_eq!(spec.gains, Gains::default());
        assert_eq!(spec.vehicle, VehicleParams::crazyflie());
        assert_eq!(spec.sim.control_every, 2);
        assert_eq!(spec.sim.telemetry_every, 10);
        assert_eq!(spec.waypoints[1].yaw, 0.5);
        assert_eq!(spec.planner.degree, 5);
    }

    #[test]
    fn errors_name_the_field() {
        let cases = [
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degree": 4}}"#,
                "planner.degree",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"k_t": 0}}"#,
                "planner.k_t",
            ),
            (r#"{"waypoints": [[0,0,0],[1,0]]}"#, "waypoints[1]"),
            (r#"{"waypoints": [[0,0,0]]}"#, "waypoints"),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "vehicle": {"preset": "bee"}}"#,
                "vehicle.preset",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "sim": {"control_rate_hz": 300}}"#,
                "sim.control_rate_hz",
            ),
            (r#"{"waypoints": [[0,0,0],[1e9,0,0]]}"#, "waypoints[1][0]"),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "sim": {"bounds": {"floor": 2, "ceiling": 1}}}"#,
                "sim.bounds",
            ),
        ];
        for (text, field) in cases {
            let err = from_json::<FlightDocument>(text)
                .and_then(|d| d.to_spec(&Caps::default()))
                .expect_err(text);
            assert_eq!(err.field, field, "{text}: {err}");
        }
        let err = from_json::<FlightDocument>(
            r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"degre": 5}}"#,
        )
        .expect_err("unknown field");
        assert_eq!(err.field, "planner.degre");
        assert!(err.message.contains("unknown field"), "{err}");
        let err =
            from_json::<FlightDocument>(r#"{"waypoints": [[0,0,0],[1,0,"a"]]}"#).expect_err("type");
        assert_eq!(err.field, "waypoints[1][2]");
    }

    #[test]
    fn every_value_given_is_checked_even_where_unused() {
        // values that a flag or the chosen rule leaves unused are still range-checked, so
        // that what the OpenAPI document states holds for every document
        let cases = [
            (
                r#"{"motor_lag": false, "motor_time_constant_s": -1}"#,
                "vehicle.motor_time_constant_s",
            ),
            (r#"{"rotor_drag": false, "k_d": -1}"#, "vehicle.k_d"),
            (r#"{"rotor_drag": false, "k_z": -1}"#, "vehicle.k_z"),
            (r#"{"mass_kg": 1001}"#, "vehicle.mass_kg"),
            (r#"{"arm_length_m": 11}"#, "vehicle.arm_length_m"),
            (r#"{"gravity": 101}"#, "vehicle.gravity"),
            (r#"{"rotor_speed_max": 100001}"#, "vehicle.rotor_speed_max"),
        ];
        for (text, field) in cases {
            let err = from_json::<VehicleDoc>(text)
                .and_then(|d| d.to_params())
                .expect_err(text);
            assert_eq!(
                (err.field.as_str(), err.kind),
                (field, SpecErrorKind::Value)
            );
        }
        let cases = [
            (
                r#"{"time_allocation": "explicit", "segment_times": [1], "k_t": 0}"#,
                "planner.k_t",
            ),
            (
                r#"{"time_allocation": "log", "segment_times": [-1]}"#,
                "planner.segment_times[0]",
            ),
            (
                r#"{"time_allocation": "log", "speed_mps": 1000}"#,
                "planner.speed_mps",
            ),
        ];
        for (text, field) in cases {
            let err = from_json::<PlannerDoc>(text)
                .and_then(|d| d.to_options())
                .expect_err(text);
            assert_eq!(
                (err.field.as_str(), err.kind),
                (field, SpecErrorKind::Value)
            );
        }
    }

    #[test]
    fn rules_across_fields_are_their_own_kind() {
        let caps = Caps::default();
        let cases = [
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "sim": {"control_rate_hz": 300}}"#,
                "sim.control_rate_hz",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "sim": {"bounds": {"floor": 2, "ceiling": 1}}}"#,
                "sim.bounds",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "planner": {"time_allocation": "constant_speed"}}"#,
                "planner.speed_mps",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "vehicle": {"rotor_speed_min": 3000}}"#,
                "vehicle.rotor_speed_min",
            ),
            (
                r#"{"waypoints": [[0,0,0],[1,0,0]], "plan_id": "p"}"#,
                "plan_id",
            ),
            (r#"{}"#, "waypoints"),
        ];
        for (text, field) in cases {
            let err = from_json::<FlightDocument>(text)
                .and_then(|d| d.to_spec(&caps))
                .expect_err(text);
            assert_eq!(
                (err.field.as_str(), err.kind),
                (field, SpecErrorKind::Combination),
                "{text}: {err}"
            );
        }
        let too_few = SpecError::from(PlanError::TooFewWaypoints { distinct: 1 });
        assert_eq!(too_few.kind, SpecErrorKind::Combination);
        let degree = SpecError::from(PlanError::InvalidDegree { degree: 4 });
        assert_eq!(degree.kind, SpecErrorKind::Value);
        // a thrust limit that underflows: k_f and rotor_speed_max are each in range
        let limit = SpecError::from(PlanError::InvalidOption {
            field: "vehicle.max_thrust_n",
            reason: "must be a positive finite number, got 0".into(),
        });
        assert_eq!(limit.kind, SpecErrorKind::Combination);
    }

    #[test]
    fn kd_follows_kp_and_presets_override() {
        let doc: FlightDocument = from_json(
            r#"{"waypoints": [[0,0,0],[1,0,0]], "controller": {"kp": [2,2,4]},
                "vehicle": {"preset": "crazyflie-x", "mass_kg": 0.032}}"#,
        )
        .expect("valid");
        let spec = doc.to_spec(&Caps::default()).expect("valid");
        assert_eq!(spec.gains.kd, Vec3::new(1.4, 1.4, 2.8));
        assert_eq!(spec.vehicle.mass_kg, 0.032);
        assert_eq!(spec.vehicle.motor_time_constant_s, Some(0.072));
        assert_eq!(spec.vehicle.rotors, x_layout(0.043));
        let plain: VehicleDoc = from_json(r#"{"motor_lag": true}"#).expect("valid");
        assert_eq!(
            plain.to_params().expect("valid").motor_time_constant_s,
            Some(0.072)
        );
    }

    #[test]
    fn realtime_factor_is_zero_or_bounded_below() {
        // a tiny positive factor used to reach the service's pacing as t / factor seconds,
        // which overflowed `Duration` (the flight failed with a panic) or slept for ages
        let sim = |r: f64| SimDoc {
            realtime_factor: Some(r),
            ..SimDoc::default()
        };
        for bad in [1e-300, 5e-324, 1e-12, 0.009_999] {
            let err = sim(bad).to_settings(&Caps::default()).expect_err("tiny");
            assert_eq!(err.field, "sim.realtime_factor", "{bad}: {err}");
        }
        for good in [0.0, MIN_REALTIME_FACTOR, 1.0, 1000.0] {
            let s = sim(good).to_settings(&Caps::default()).expect("valid");
            assert_eq!(s.realtime_factor, good);
            // the pacing target of the longest flight stays a representable duration
            if good > 0.0 {
                let wall = Caps::default().max_sim_time_s / good;
                assert!(std::time::Duration::try_from_secs_f64(wall).is_ok());
            }
        }
    }

    #[test]
    fn plain_text_rows() {
        let rows =
            parse_waypoint_text("# path\n0 0 0\n1, 2, 3, 0.5\n\n  4 5 6 # end\n").expect("valid");
        assert_eq!(
            rows,
            vec![
                vec![0.0, 0.0, 0.0],
                vec![1.0, 2.0, 3.0, 0.5],
                vec![4.0, 5.0, 6.0]
            ]
        );
        let err = parse_waypoint_text("0 0 0\n1 x 0\n").expect_err("bad");
        assert_eq!(err.field, "waypoints[1]");
    }
}
