//! The whole documents (a flight, a plan), their validation into a [`FlightSpec`] or
//! [`PlanParts`], and reading them from JSON or text.

use super::controller::{ControllerDoc, ControllerSpec, TimeScalingSpec};
use super::error::{SpecError, SpecErrorKind};
use super::limits::{
    Caps, DEFAULT_COLLISION_RADIUS_M, MAX_NAME_CHARS, MAX_TAG_CHARS, MAX_TAGS, finite_in,
};
use super::planner::PlannerDoc;
use super::reference::ReferenceDoc;
use super::schema;
use super::sim::{SimDoc, SimSettings};
use super::vehicle::VehicleDoc;
use super::waypoints::{PlanInput, WaypointRow, parse_waypoint_text};
use super::world::{RouteDoc, WorldDocument, WorldFields, WorldSpec, world_spec};
use crate::control::Gains;
use crate::control::firmware::FirmwareController;
use crate::control::firmware::commander::CommanderReference;
use crate::model::VehicleParams;
use crate::planner::{PlannerOptions, Waypoint};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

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
    /// What the vehicle is told, instead of waypoints to plan through: a setpoint stream
    /// or trajectory pieces in the Crazyflie's formats (docs/REAL.md). Not with
    /// `waypoints`, `plan_id`, `start` or `goal`; a `world` is still checked for contact.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceDoc>,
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
    /// Controller gains (of the geometric controller).
    pub gains: Gains,
    /// Which controller flies.
    pub controller: ControllerSpec,
    /// What the vehicle is told instead of a plan, if the document gives a reference.
    pub reference: Option<CommanderReference>,
    /// Simulation settings.
    pub sim: SimSettings,
    /// The world the flight is checked against, if it flies in one.
    pub world: Option<FlightWorld>,
    /// The time scaling of the reference, when it is enabled.
    pub time_scaling: Option<TimeScalingSpec>,
    /// Re-planning the rest of a segment, when it is enabled.
    pub replan: Option<crate::control::replan::ReplanParams>,
}

/// What a flight in a world is checked against at every physics step.
#[derive(Clone, Debug, PartialEq)]
pub struct FlightWorld {
    /// The bounds and blocks.
    pub world: crate::world::World,
    /// Radius of the vehicle's collision sphere (m).
    pub collision_radius_m: f64,
}

/// A label (a name or a tag) is 1 to `max` characters and none is a control character.
fn check_label(field: String, text: &str, max: usize) -> Result<(), SpecError> {
    let n = text.chars().count();
    if n == 0 || n > max {
        return Err(SpecError::new(
            field,
            format!("must be 1 to {max} characters, got {n}"),
        ));
    }
    if text.chars().any(char::is_control) {
        return Err(SpecError::new(field, "must not contain control characters"));
    }
    Ok(())
}

impl FlightDocument {
    /// The part of the flight document that planning reads: its waypoints, planner
    /// options and vehicle.
    pub fn plan_document(&self) -> PlanDocument {
        PlanDocument {
            waypoints: self.waypoints.clone().unwrap_or_default(),
            planner: self.planner.clone(),
            vehicle: self.vehicle.clone(),
            world: self.world.clone(),
            world_id: self.world_id.clone(),
            start: self.start,
            goal: self.goal,
            route: self.route.clone(),
        }
    }

    /// The flight's `name` and `tags` are within their limits.
    pub fn check_labels(&self) -> Result<(), SpecError> {
        if let Some(name) = &self.name {
            check_label("name".into(), name, MAX_NAME_CHARS)?;
        }
        if let Some(tags) = &self.tags {
            if tags.len() > MAX_TAGS {
                return Err(SpecError::new(
                    "tags",
                    format!("at most {MAX_TAGS} tags, got {}", tags.len()),
                ));
            }
            for (i, t) in tags.iter().enumerate() {
                check_label(format!("tags[{i}]"), t, MAX_TAG_CHARS)?;
            }
        }
        Ok(())
    }
}

/// A plan document, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanParts {
    /// Waypoints, or start and goal.
    pub input: PlanInput,
    /// Planner options.
    pub options: PlannerOptions,
    /// Vehicle for the thrust check.
    pub vehicle: VehicleParams,
    /// The world and route settings, if the plan is made in one.
    pub world: Option<WorldSpec>,
}

impl PlanDocument {
    /// The flight document that flies this plan (the inverse of
    /// [`FlightDocument::plan_document`]); the flight's own fields are left unset.
    pub fn into_flight_document(self) -> FlightDocument {
        FlightDocument {
            waypoints: (!self.waypoints.is_empty()).then_some(self.waypoints),
            planner: self.planner,
            vehicle: self.vehicle,
            world: self.world,
            world_id: self.world_id,
            start: self.start,
            goal: self.goal,
            route: self.route,
            ..FlightDocument::default()
        }
    }

    fn world_fields(&self) -> WorldFields<'_> {
        WorldFields {
            waypoints: &self.waypoints,
            world: self.world.as_ref(),
            world_id: self.world_id.as_deref(),
            start: self.start,
            goal: self.goal,
            route: self.route.as_ref(),
        }
    }

    /// Waypoints (or start and goal), planner options, vehicle and world, validated.
    /// A `world_id` must have been resolved into `world` by the caller.
    pub fn to_parts(&self, caps: &Caps) -> Result<PlanParts, SpecError> {
        let (input, world) = self.world_fields().resolve(caps)?;
        check_margin_covers(world.as_ref(), collision_radius(self.vehicle.as_ref())?)?;
        let options = self.planner.clone().unwrap_or_default().to_options()?;
        let vehicle = self.vehicle.clone().unwrap_or_default().to_params()?;
        Ok(PlanParts {
            input,
            options,
            vehicle,
            world,
        })
    }
}

impl FlightDocument {
    /// Validate into a flight spec. `plan_id` and `world_id` must already have been
    /// resolved into `waypoints` (and `planner`) and `world` by the caller; here they
    /// are errors.
    pub fn to_spec(&self, caps: &Caps) -> Result<FlightSpec, SpecError> {
        self.check_labels()?;
        if let Some(r) = &self.reference {
            // a value out of its range is named before any rule across fields
            r.check_values()?;
            let given = [
                ("waypoints", self.waypoints.is_some()),
                ("plan_id", self.plan_id.is_some()),
                ("start", self.start.is_some()),
                ("goal", self.goal.is_some()),
                ("route", self.route.is_some()),
                ("planner", self.planner.is_some()),
            ];
            if let Some((name, _)) = given.iter().find(|(_, g)| *g) {
                return Err(SpecError::combination(
                    *name,
                    "a flight with a `reference` flies what it is told: give a reference or something to plan, not both",
                ));
            }
        }
        if self.plan_id.is_some() && self.waypoints.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "give either waypoints or plan_id, not both",
            ));
        }
        if self.plan_id.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "stored plans can only be flown through the service",
            ));
        }
        if self.reference.is_none()
            && self.waypoints.is_none()
            && self.world.is_none()
            && self.world_id.is_none()
        {
            return Err(SpecError::combination(
                "waypoints",
                "is required (or plan_id, or a world with start and goal)",
            ));
        }
        let rows = self.waypoints.as_deref().unwrap_or_default();
        if let Some(r) = &self.reference {
            return self.reference_spec(r, caps);
        }
        let fields = WorldFields {
            waypoints: rows,
            world: self.world.as_ref(),
            world_id: self.world_id.as_deref(),
            start: self.start,
            goal: self.goal,
            route: self.route.as_ref(),
        };
        let (input, world) = fields.resolve(caps)?;
        let radius = collision_radius(self.vehicle.as_ref())?;
        check_margin_covers(world.as_ref(), radius)?;
        let vehicle = self.vehicle.clone().unwrap_or_default().to_params()?;
        let controller_doc = self.controller.clone().unwrap_or_default();
        let gains = controller_doc.to_gains()?;
        let controller = controller_doc.to_controller()?;
        check_flies(&controller, &vehicle)?;
        let planner = self.planner.clone().unwrap_or_default().to_options()?;
        let sim = self.sim.clone().unwrap_or_default().to_settings(caps)?;
        check_wind_acts(&sim, &vehicle)?;
        Ok(FlightSpec {
            controller,
            reference: None,
            waypoints: match input {
                PlanInput::Waypoints(w) => w,
                PlanInput::Route { .. } => Vec::new(),
            },
            planner,
            vehicle,
            gains,
            time_scaling: match self
                .controller
                .as_ref()
                .and_then(|c| c.time_scaling.as_ref())
            {
                Some(t) => t.to_params()?,
                None => None,
            },
            replan: match self.controller.as_ref().and_then(|c| c.replan.as_ref()) {
                Some(r) => r.to_params()?,
                None => None,
            },
            sim,
            world: world.map(|w| FlightWorld {
                world: w.world,
                collision_radius_m: radius,
            }),
        })
    }
}

impl FlightDocument {
    /// The spec of a flight that flies `reference` (its exclusions already checked).
    fn reference_spec(&self, r: &ReferenceDoc, caps: &Caps) -> Result<FlightSpec, SpecError> {
        let world = match (&self.world, &self.world_id) {
            (Some(_), Some(_)) => {
                return Err(SpecError::combination(
                    "world_id",
                    "give either world or world_id, not both",
                ));
            }
            (None, Some(_)) => {
                return Err(SpecError::combination(
                    "world_id",
                    "stored worlds can only be used through the service",
                ));
            }
            (Some(w), None) => Some(world_spec(w, None)?),
            (None, None) => None,
        };
        let radius = collision_radius(self.vehicle.as_ref())?;
        let vehicle = self.vehicle.clone().unwrap_or_default().to_params()?;
        let controller_doc = self.controller.clone().unwrap_or_default();
        if controller_doc.time_scaling.is_some() || controller_doc.replan.is_some() {
            let name = if controller_doc.time_scaling.is_some() {
                "controller.time_scaling"
            } else {
                "controller.replan"
            };
            return Err(SpecError::combination(
                name,
                "works on a planned trajectory; a flight with a `reference` flies the \
                 reference as it is given",
            ));
        }
        let gains = controller_doc.to_gains()?;
        let controller = controller_doc.to_controller()?;
        check_flies(&controller, &vehicle)?;
        let sim = self.sim.clone().unwrap_or_default().to_settings(caps)?;
        check_wind_acts(&sim, &vehicle)?;
        let reference = r.to_reference(sim.initial_position)?;
        let duration = reference.duration();
        if duration > caps.max_duration_s {
            return Err(SpecError::new(
                "reference",
                format!(
                    "runs {duration:.1} s, more than the {} s allowed",
                    caps.max_duration_s
                ),
            ));
        }
        Ok(FlightSpec {
            waypoints: Vec::new(),
            planner: PlannerOptions::default(),
            vehicle,
            gains,
            controller,
            reference: Some(reference),
            sim,
            world: world.map(|w| FlightWorld {
                world: w.world,
                collision_radius_m: radius,
            }),
            time_scaling: None,
            replan: None,
        })
    }
}

/// A firmware controller flies a quad-X only.
fn check_flies(controller: &ControllerSpec, vehicle: &VehicleParams) -> Result<(), SpecError> {
    if let ControllerSpec::Firmware { kind, params } = controller {
        FirmwareController::new(*kind, params, vehicle)
            .map_err(|e| SpecError::combination(e.field, e.message))?;
    }
    Ok(())
}

/// Wind acts on a vehicle through its drag only.
fn check_wind_acts(sim: &SimSettings, vehicle: &VehicleParams) -> Result<(), SpecError> {
    if sim.wind.is_some() && vehicle.rotor_drag.is_none() && vehicle.body_drag.is_none() {
        return Err(SpecError::combination(
            "sim.wind",
            "the vehicle has no drag, so wind would not act on it: set vehicle.rotor_drag \
             (blade flapping and induced drag) or vehicle.body_drag (the airframe), or both",
        ));
    }
    Ok(())
}

/// The vehicle's collision radius (m): its own, checked, or the default.
fn collision_radius(vehicle: Option<&VehicleDoc>) -> Result<f64, SpecError> {
    vehicle
        .and_then(|v| v.collision_radius_m)
        .map(|r| finite_in("vehicle.collision_radius_m", r, 0.0, 10.0, true))
        .transpose()
        .map(|r| r.unwrap_or(DEFAULT_COLLISION_RADIUS_M))
}

/// Clearance is measured from the vehicle's centre, so a margin below the vehicle's
/// radius would certify as safe a trajectory on which the vehicle's sphere touches a
/// block. Allowed only where the document says it accepts unsafe trajectories.
fn check_margin_covers(world: Option<&WorldSpec>, radius: f64) -> Result<(), SpecError> {
    match world {
        Some(w) if !w.allow_unsafe && w.margin < radius => Err(SpecError::combination(
            "route.margin",
            format!(
                "{} m is less than the vehicle's collision radius {radius} m \
                 (vehicle.collision_radius_m): clearance is measured from the vehicle's centre, \
                 so the vehicle would touch a block on a trajectory called safe; raise the \
                 margin or set route.allow_unsafe",
                w.margin
            ),
        )),
        _ => Ok(()),
    }
}

/// Parse a JSON document, naming the field of any type error or unknown field.
pub fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, SpecError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| located(e, SpecErrorKind::Value))
}

/// A deserialisation error as a [`SpecError`] of `kind` naming the field at its path.
fn located(e: serde_path_to_error::Error<serde_json::Error>, kind: SpecErrorKind) -> SpecError {
    let path = e.path().to_string();
    let field = if path == "." { String::new() } else { path };
    SpecError::of_kind(kind, field, e.into_inner().to_string())
}

/// The keys of a flight document that a world map file may carry beside its own
/// (`bounds`, `blocks`, `start`, `goal`, `resolution`, `margin`, and whatever else such a
/// file holds).
const FLIGHT_KEYS: &[&str] = &[
    "waypoints",
    "plan_id",
    "reference",
    "planner",
    "vehicle",
    "controller",
    "sim",
    "name",
    "tags",
    "route",
];

/// The keys of a plan document.
const PLAN_KEYS: &[&str] = &[
    "waypoints",
    "planner",
    "vehicle",
    "world",
    "world_id",
    "start",
    "goal",
    "route",
];

/// Deserialise a JSON value, naming the field of any type error or unknown field.
fn from_value<T: serde::de::DeserializeOwned>(v: serde_json::Value) -> Result<T, SpecError> {
    serde_path_to_error::deserialize(v).map_err(|e| located(e, SpecErrorKind::Shape))
}

/// A flight document from JSON: a flight document as it is, or a world map file (the
/// MEAM 620 / RotorPy format, told by its `bounds`), flown from its own start to its own
/// goal, whose flight keys (`planner`, `vehicle`, `controller`, `sim`, `route`, `name`,
/// `tags`, `waypoints`) apply as a flight document's: none of them is dropped.
pub fn flight_document_from_value(v: serde_json::Value) -> Result<FlightDocument, SpecError> {
    let serde_json::Value::Object(mut map) = v else {
        return from_value(v);
    };
    if !map.contains_key("bounds") {
        return from_value(serde_json::Value::Object(map));
    }
    for key in ["world", "world_id"] {
        if map.contains_key(key) {
            return Err(SpecError::combination(
                key,
                "a map file (a document with `bounds`) is itself the world: give a map file, \
                 or a flight document with `world` or `world_id`",
            ));
        }
    }
    let mut flight = serde_json::Map::new();
    for key in FLIGHT_KEYS {
        if let Some(x) = map.remove(*key) {
            flight.insert((*key).to_string(), x);
        }
    }
    let world: WorldDocument = from_value(serde_json::Value::Object(map))?;
    let mut doc: FlightDocument = from_value(serde_json::Value::Object(flight))?;
    doc.world = Some(world);
    Ok(doc)
}

/// A plan document from JSON: a plan document as it is, or a flight document or map file
/// (see [`flight_document_from_value`]) through its planning part. What a plan leaves
/// out cannot change it (the flight's name, tags, controller and sim); a stored plan's
/// `plan_id` would, and is refused.
pub fn plan_document_from_value(v: serde_json::Value) -> Result<PlanDocument, SpecError> {
    let plain = matches!(&v, serde_json::Value::Object(m)
        if !m.contains_key("bounds") && m.keys().all(|k| PLAN_KEYS.contains(&k.as_str())));
    if plain {
        return from_value(v);
    }
    let doc = flight_document_from_value(v)?;
    if doc.plan_id.is_some() {
        return Err(SpecError::combination(
            "plan_id",
            "names a stored plan, which is already planned: a plan request plans waypoints \
             or a world's route",
        ));
    }
    doc.check_labels()?;
    Ok(doc.plan_document())
}

/// Read a flight document from text: JSON (a flight document or a map file) if it starts
/// with `{`, else a plain waypoint list.
pub fn flight_document_from_text(text: &str) -> Result<FlightDocument, SpecError> {
    if text.trim_start().starts_with('{') {
        flight_document_from_value(from_json(text)?)
    } else {
        Ok(FlightDocument {
            waypoints: Some(parse_waypoint_text(text)?),
            ..FlightDocument::default()
        })
    }
}
