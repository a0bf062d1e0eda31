//! The boundary between the numerical core and everything else.
//!
//! A [`FlightDocument`] (JSON, as the CLI reads it and the HTTP API takes it) is validated
//! into a [`FlightSpec`]; [`plan_flight`] plans it and [`fly`] flies the plan, sending
//! [`Frame`]s to a caller-supplied [`TelemetrySink`] (which can also cancel) and returning
//! a [`FlightReport`]. The serde types of the project live here and in `http`, not in the
//! numerical modules.

mod compare;
mod doc;
mod json;
mod plan;
mod report;
mod run;
mod telemetry;

pub use compare::{
    AxisDifference, COMPARE_GRID_STEP_S, COMPARE_MAX_DELAY_S, CompareError, CompareSettings,
    MAX_COMPARE_SAMPLES, PathComparison, PathSample, PathSide, compare_frames, compare_paths,
    usable_samples,
};
pub use doc::{
    AlgorithmDoc, BatteryDoc, BlockDoc, BodyDragDoc, BoundsDoc, Caps, ContinuityDoc, ControllerDoc,
    ControllerKindDoc, ControllerSpec, CrazyswarmCsvDoc, DEFAULT_COLLISION_RADIUS_M,
    DEFAULT_MARGIN_M, DEFAULT_RESOLUTION_M, FlightDocument, FlightSpec, FlightWorld, GustDoc,
    HoldDoc, InitialStateDoc, LayoutDoc, MAX_SETPOINTS, NoiseDoc, PlanDocument, PlanInput,
    PlanParts, PlannerDoc, Poly4dDoc, ReferenceDoc, ReferenceKind, ReplanDoc, ResolutionDoc,
    RouteDoc, SetpointsDoc, SimDoc, SimSettings, SpecError, SpecErrorKind, TimeAllocationDoc,
    TimeScalingDoc, TimeScalingSpec, TurbulenceDoc, VehicleDoc, WaypointRow, WindDoc,
    WorldBoundsDoc, WorldDocument, WorldSpec, YawUnitDoc, flight_document_from_text,
    flight_document_from_value, from_json, parse_waypoint_text, plan_document_from_value,
    setpoints_from_csv, waypoints_from_rows, world_spec,
};
pub use json::duplicate_key;
pub use plan::{
    MAX_STREAM_VIEW_SEGMENTS, plan_document, plan_flight, plan_parts, plan_reference,
    plan_waypoints, thrust_limit,
};
pub use report::{
    COEFFICIENT_CONVENTION, Collision, Divergence, EnvelopeView, FeasibilityView, FlightReport,
    LossReason, Outcome, PlanView, Planned, RemovedWaypoint, RouteView, UnsafeSegmentView,
    WorldPlanView,
};
pub use run::{FLIP_GRACE_S, GOAL_SPEED_MPS, GOAL_TOLERANCE_M, fly};
pub use telemetry::{
    CSV_HEADER, Desired, Discard, EXTRA_VALUES, FRAME_VALUES, Frame, TelemetrySink, frames_to_csv,
};

#[cfg(test)]
mod tests;
