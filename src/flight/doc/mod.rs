//! The flight and plan documents: the JSON that the CLI reads and the HTTP API takes,
//! their validation, and their translation into the numerical types.
//!
//! Every field is optional except the waypoints (or a stored plan's id); what is left out
//! takes the seed's defaults. Unknown fields are rejected, and every error names the field.

//!
//! One file per section of the document, each section's type beside its check:
//! `planner`, `reference` (setpoint streams and the Crazyflie's trajectory formats),
//! `vehicle`, `controller`, `sim`, `world` (the obstacle map and the route
//! options), `waypoints`; `document` holds the whole flight and plan documents and the
//! validated [`FlightSpec`]; `limits` the ranges and the service's [`Caps`]; `error` the
//! [`SpecError`] they all return; [`schema`] the OpenAPI schemas of bounded values.

mod controller;
mod document;
mod error;
mod limits;
mod planner;
mod reference;
pub(crate) mod schema;
mod sim;
mod vehicle;
mod waypoints;
mod world;

pub use controller::{
    ControllerDoc, ControllerKindDoc, ControllerSpec, ReplanDoc, TimeScalingDoc, TimeScalingSpec,
};
pub use document::{
    FlightDocument, FlightSpec, FlightWorld, PlanDocument, PlanParts, flight_document_from_text,
    flight_document_from_value, from_json, plan_document_from_value,
};
pub use error::{SpecError, SpecErrorKind};
pub use limits::{Caps, DEFAULT_COLLISION_RADIUS_M, DEFAULT_MARGIN_M, DEFAULT_RESOLUTION_M};
pub use planner::{ContinuityDoc, PlannerDoc, TimeAllocationDoc};
pub use reference::{
    CrazyswarmCsvDoc, HoldDoc, MAX_SETPOINTS, Poly4dDoc, ReferenceDoc, ReferenceKind, SetpointsDoc,
    YawUnitDoc, setpoints_from_csv,
};
pub use sim::{
    BoundsDoc, GustDoc, InitialStateDoc, NoiseDoc, SimDoc, SimSettings, TurbulenceDoc, WindDoc,
};
pub use vehicle::{BatteryDoc, BodyDragDoc, LayoutDoc, VehicleDoc};
pub use waypoints::{PlanInput, WaypointRow, parse_waypoint_text, waypoints_from_rows};
pub use world::{
    AlgorithmDoc, BlockDoc, ResolutionDoc, RouteDoc, WorldBoundsDoc, WorldDocument, WorldSpec,
    world_spec,
};

#[cfg(test)]
mod tests;
