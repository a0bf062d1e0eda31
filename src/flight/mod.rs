//! The boundary between the numerical core and everything else.
//!
//! A [`FlightDocument`] (JSON, as the CLI reads it and the HTTP API takes it) is validated
//! into a [`FlightSpec`]; [`plan_flight`] plans it and [`fly`] flies the plan, sending
//! [`Frame`]s to a caller-supplied [`TelemetrySink`] (which can also cancel) and returning
//! a [`FlightReport`]. The serde types of the project live here and in `http`, not in the
//! numerical modules.

mod codec;
pub mod crazyflie;
mod doc;
pub mod foxglove;
mod json;
mod metrics;
mod report;
mod runner;
mod telemetry;

pub use codec::{TelemetryDecodeError, decode_frames, encode_frames};
pub use doc::{
    BoundsDoc, Caps, ContinuityDoc, ControllerDoc, FlightDocument, FlightSpec, InitialStateDoc,
    LayoutDoc, NoiseDoc, PlanDocument, PlannerDoc, SimDoc, SimSettings, SpecError, SpecErrorKind,
    TimeAllocationDoc, VehicleDoc, WaypointRow, flight_document_from_text, from_json,
    parse_waypoint_text, waypoints_from_rows,
};
pub use json::duplicate_key;
pub use report::{
    COEFFICIENT_CONVENTION, Divergence, EnvelopeView, FeasibilityView, FlightReport, LossReason,
    Outcome, PlanView, RemovedWaypoint,
};
pub use runner::{fly, plan_flight, plan_waypoints, thrust_limit};
pub use telemetry::{
    CSV_HEADER, Desired, Discard, FRAME_VALUES, Frame, TelemetrySink, frames_to_csv,
};

#[cfg(test)]
mod tests;
