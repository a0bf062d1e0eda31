//! Schemas of bounded values for the OpenAPI document. Each type here stands for one kind
//! of value in a field's `value_type`, with the bounds that [`super::validate`] enforces
//! (the ranges are the defaults of [`super::Caps`] where a cap applies; `tests/http_api.rs`
//! checks that the document and the server agree).

use super::limits::{MAX_YAW_RAD, MIN_INERTIA, MIN_REALTIME_FACTOR};
use crate::model::VehicleParams;
use utoipa::openapi::schema::{
    ArrayBuilder, ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type,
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
    /// An initial body rate component (rad/s).
    BodyRate = number(-100.0, 100.0, false).build()
);
schema_type!(
    /// A component of an attitude quaternion (its norm is checked to be 1 ± 0.1).
    QuaternionComponent = number(-2.0, 2.0, false).build()
);
schema_type!(
    /// A position, velocity or rate gain.
    Gain = number(0.0, 1e4, true).build()
);
schema_type!(
    /// An attitude gain.
    AttitudeGain = number(0.0, 1e5, true).build()
);
schema_type!(
    /// A principal moment of inertia (kg·m²).
    Inertia = number(MIN_INERTIA, 1e3, false).build()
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

/// `[x, y, z]` in a plan or report (m).
pub(crate) struct Vector3;
impl utoipa::PartialSchema for Vector3 {
    fn schema() -> RefOr<Schema> {
        ArrayBuilder::new()
            .items(
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double))),
            )
            .min_items(Some(3))
            .max_items(Some(3))
            .build()
            .into()
    }
}
impl utoipa::ToSchema for Vector3 {}

/// `[x, y, z]`, each component within ±`bound`.
fn bounded_vector3(bound: f64) -> Schema {
    ArrayBuilder::new()
        .items(number(-bound, bound, false))
        .min_items(Some(3))
        .max_items(Some(3))
        .build()
        .into()
}

schema_type!(
    /// A setpoint's position `[x, y, z]` (m).
    SetpointPosition = bounded_vector3(MAX_COORDINATE_M)
);
schema_type!(
    /// A setpoint's velocity `[vx, vy, vz]` (m/s).
    SetpointVelocity = bounded_vector3(1e3)
);
schema_type!(
    /// A setpoint's acceleration `[ax, ay, az]` (m/s²).
    SetpointAcceleration = bounded_vector3(1e4)
);
schema_type!(
    /// A setpoint's time (s): Unix time fits.
    SetpointTime = number(-1e10, 1e10, false).build()
);
schema_type!(
    /// A setpoint's yaw, in the stream's `yaw_unit`.
    SetpointYaw = number(-MAX_YAW_RAD, MAX_YAW_RAD, false).build()
);

// a waypoint row's one element schema bounds its coordinates and its yaw alike
const _: () = assert!(MAX_YAW_RAD == MAX_COORDINATE_M);

/// `[x, y, z]` or `[x, y, z, yaw]`.
pub(super) struct WaypointRow;
impl utoipa::PartialSchema for WaypointRow {
    fn schema() -> RefOr<Schema> {
        // one schema for every element, not a 3.1 tuple (`prefixItems`), which many
        // client generators cannot read; coordinates and yaw share their bound
        ArrayBuilder::new()
            .description(Some(
                "A waypoint: `[x, y, z]` or `[x, y, z, yaw]`, coordinates in metres \
                 (world frame, z up), yaw in radians (default 0).",
            ))
            .items(number(-MAX_COORDINATE_M, MAX_COORDINATE_M, false).build())
            .min_items(Some(3))
            .max_items(Some(4))
            .build()
            .into()
    }
}
impl utoipa::ToSchema for WaypointRow {}

/// One tag of a flight, 1–50 characters.
#[derive(utoipa::ToSchema)]
#[schema(
    min_length = 1,
    max_length = 50,
    pattern = r"^[^\u0000-\u001F\u007F-\u009F]+$"
)]
#[allow(dead_code)]
pub struct Tag(String);
schema_type!(
    /// A colour component, 0–1.
    Unit = number(0.0, 1.0, false).build()
);
schema_type!(
    /// A route resolution: one voxel size (m), or `[dx, dy, dz]`.
    ResolutionValue = Schema::OneOf(
        OneOfBuilder::new()
            .item(number(
                super::limits::MIN_RESOLUTION_M,
                super::limits::MAX_RESOLUTION_M,
                false
            ))
            .item(
                ArrayBuilder::new()
                    .items(number(
                        super::limits::MIN_RESOLUTION_M,
                        super::limits::MAX_RESOLUTION_M,
                        false
                    ))
                    .min_items(Some(3))
                    .max_items(Some(3))
            )
            .build()
    )
);
schema_type!(
    /// A wind component (m/s).
    WindComponent = number(-100.0, 100.0, false).build()
);
schema_type!(
    /// A body drag coefficient per body axis (linear N·s/m, quadratic N·s²/m²).
    DragCoefficient = number(0.0, 100.0, false).build()
);
schema_type!(
    /// A turbulence intensity σ (m/s).
    TurbulenceIntensity = number(0.0, 100.0, false).build()
);
schema_type!(
    /// A turbulence length scale (m).
    LengthScale = number(0.0, 10_000.0, true).build()
);
