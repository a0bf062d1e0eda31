//! Foxglove messages of a flight: the channels quadflight publishes, their JSON Schemas,
//! the JSON payloads built from telemetry frames and plans, and MCAP export.
//!
//! The same channels, schemas and payloads serve the live Foxglove WebSocket endpoint
//! (`http::foxglove`) and the MCAP file of a finished flight, so a recording and a live
//! view look the same in Foxglove. Message encoding is `json`, schema encoding
//! `jsonschema`. The message shapes follow Foxglove's published schemas
//! (`foxglove.PoseInFrame`, `foxglove.FrameTransform`, `foxglove.PosesInFrame`,
//! `foxglove.SceneUpdate`); the schema texts here are written for quadflight and describe
//! exactly the fields it sends.
//!
//! Frames: positions are in `world` (z up, metres); the vehicle's body frame is
//! `flight-{id}` so several flights can share one 3D panel.
//!
//! A flight in a world also shows that world on its scene channel (entity
//! `{id}/world`: a translucent cube per block and the bounds as a wireframe), and an
//! MCAP of a flight that collided marks the contact with a red sphere (entity
//! `{id}/collision`); see [`SceneExtras`].

use super::Collision;
use super::Frame;
use crate::planner::Plan;
use crate::world::{Aabb, World};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The world frame every position is expressed in.
pub const WORLD_FRAME: &str = "world";
/// Most poses in the planned path (the plan is sampled evenly in time).
pub const MAX_PATH_POSES: usize = 2000;
/// Rate at which the plan is sampled for the path, before the cap (Hz).
pub const PATH_RATE_HZ: f64 = 20.0;
/// Colour of a block that gives none (RGB, 0 to 1).
pub const DEFAULT_BLOCK_RGB: [f64; 3] = [0.6, 0.6, 0.6];
/// Opacity of the blocks, so the vehicle and path stay visible behind them.
pub const BLOCK_ALPHA: f64 = 0.6;
/// Diameter of the collision marker when the vehicle's collision radius is not known (m).
pub const DEFAULT_COLLISION_MARK_M: f64 = 0.1;

/// What the scene channel shows besides the waypoints and planned path.
/// `SceneExtras::default()` adds nothing: the scene of a flight without a world.
#[derive(Clone, Copy, Debug, Default)]
pub struct SceneExtras<'a> {
    /// The world the flight flies in: its blocks as cubes (each block's colour at
    /// [`BLOCK_ALPHA`], [`DEFAULT_BLOCK_RGB`] when it has none) and its bounds as a
    /// wireframe, in the entity `{id}/world`.
    pub world: Option<&'a World>,
    /// Where the vehicle touched the world: a red sphere at the contact point, in the
    /// entity `{id}/collision`.
    pub collision: Option<&'a Collision>,
    /// The vehicle's collision radius (m): the marker's radius, else
    /// [`DEFAULT_COLLISION_MARK_M`] across.
    pub collision_radius_m: Option<f64>,
}

impl<'a> SceneExtras<'a> {
    /// The world of a validated spec and, when given, the collision of its report.
    pub fn of_flight(spec: &'a super::FlightSpec, report: Option<&'a super::FlightReport>) -> Self {
        SceneExtras {
            world: spec.world.as_ref().map(|w| &w.world),
            collision: report.and_then(|r| r.collision.as_ref()),
            collision_radius_m: spec.world.as_ref().map(|w| w.collision_radius_m),
        }
    }

    /// Only a world (the live stream: a collision is not known before the end).
    pub fn of_world(world: Option<&'a World>) -> Self {
        SceneExtras {
            world,
            ..SceneExtras::default()
        }
    }
}

/// The channels of one flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ChannelKind {
    /// Vehicle pose in `world`, one message per frame.
    Pose,
    /// Transform `world` → `flight-{id}`, one per frame.
    Tf,
    /// The planned path as poses, once.
    PlannedPath,
    /// Waypoints (spheres) and the planned path (line strip), once.
    Scene,
    /// Scalar telemetry for the Plot panel, one per frame.
    Telemetry,
}

impl ChannelKind {
    /// Every channel, in advertising order.
    pub const ALL: [ChannelKind; 5] = [
        ChannelKind::Pose,
        ChannelKind::Tf,
        ChannelKind::PlannedPath,
        ChannelKind::Scene,
        ChannelKind::Telemetry,
    ];

    /// Last part of the topic name.
    pub fn suffix(self) -> &'static str {
        match self {
            ChannelKind::Pose => "pose",
            ChannelKind::Tf => "tf",
            ChannelKind::PlannedPath => "planned_path",
            ChannelKind::Scene => "scene",
            ChannelKind::Telemetry => "telemetry",
        }
    }

    /// Topic of this channel for a flight: `/flights/{id}/{suffix}`.
    pub fn topic(self, flight_id: &str) -> String {
        format!("/flights/{flight_id}/{}", self.suffix())
    }

    /// Schema name, as Foxglove's panels recognise it.
    pub fn schema_name(self) -> &'static str {
        match self {
            ChannelKind::Pose => "foxglove.PoseInFrame",
            ChannelKind::Tf => "foxglove.FrameTransform",
            ChannelKind::PlannedPath => "foxglove.PosesInFrame",
            ChannelKind::Scene => "foxglove.SceneUpdate",
            ChannelKind::Telemetry => "quadflight.Telemetry",
        }
    }

    /// True for the channels that carry one message per telemetry frame.
    pub fn per_frame(self) -> bool {
        matches!(
            self,
            ChannelKind::Pose | ChannelKind::Tf | ChannelKind::Telemetry
        )
    }

    /// The JSON Schema (draft 2020-12) of this channel's messages.
    pub fn schema(self) -> Value {
        let mut s = match self {
            ChannelKind::Pose => object(
                &[
                    ("timestamp", time_schema()),
                    ("frame_id", string()),
                    ("pose", pose_schema()),
                ],
                "A timestamped pose in a named frame",
            ),
            ChannelKind::Tf => object(
                &[
                    ("timestamp", time_schema()),
                    ("parent_frame_id", string()),
                    ("child_frame_id", string()),
                    ("translation", xyz_schema()),
                    ("rotation", quaternion_schema()),
                ],
                "The pose of the child frame in the parent frame",
            ),
            ChannelKind::PlannedPath => object(
                &[
                    ("timestamp", time_schema()),
                    ("frame_id", string()),
                    ("poses", array(pose_schema())),
                ],
                "An array of timestamped poses in a named frame",
            ),
            ChannelKind::Scene => scene_schema(),
            ChannelKind::Telemetry => telemetry_schema(),
        };
        if let Value::Object(m) = &mut s {
            m.insert(
                "$schema".into(),
                "https://json-schema.org/draft/2020-12/schema".into(),
            );
            m.insert("title".into(), self.schema_name().into());
        }
        s
    }

    /// The schema as the text that goes on the wire.
    pub fn schema_text(self) -> String {
        self.schema().to_string()
    }
}

fn number() -> Value {
    json!({"type": "number"})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn boolean() -> Value {
    json!({"type": "boolean"})
}

fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

fn object(props: &[(&str, Value)], description: &str) -> Value {
    let mut p = serde_json::Map::new();
    let mut required = Vec::new();
    for (k, v) in props {
        p.insert((*k).to_string(), v.clone());
        required.push(Value::from(*k));
    }
    json!({"type": "object", "description": description, "properties": p, "required": required})
}

fn time_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        },
        "required": ["sec", "nsec"]
    })
}

fn xyz_schema() -> Value {
    object(
        &[("x", number()), ("y", number()), ("z", number())],
        "x, y, z (m, m/s or m/s², by field)",
    )
}

fn quaternion_schema() -> Value {
    object(
        &[
            ("x", number()),
            ("y", number()),
            ("z", number()),
            ("w", number()),
        ],
        "Unit quaternion, scalar last",
    )
}

fn pose_schema() -> Value {
    object(
        &[
            ("position", xyz_schema()),
            ("orientation", quaternion_schema()),
        ],
        "Position (m) and orientation",
    )
}

fn color_schema() -> Value {
    object(
        &[
            ("r", number()),
            ("g", number()),
            ("b", number()),
            ("a", number()),
        ],
        "RGBA, each 0 to 1",
    )
}

fn duration_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        },
        "required": ["sec", "nsec"]
    })
}

fn scene_schema() -> Value {
    let cube = object(
        &[
            ("pose", pose_schema()),
            ("size", xyz_schema()),
            ("color", color_schema()),
        ],
        "A box centred on its pose (size is its full extent per axis, m)",
    );
    let sphere = object(
        &[
            ("pose", pose_schema()),
            ("size", xyz_schema()),
            ("color", color_schema()),
        ],
        "A sphere (size is its diameter per axis, m)",
    );
    let line = object(
        &[
            (
                "type",
                json!({"type": "integer", "enum": [0, 1, 2], "description": "0 line strip, 1 line loop, 2 line list"}),
            ),
            ("pose", pose_schema()),
            ("thickness", number()),
            ("scale_invariant", boolean()),
            ("points", array(xyz_schema())),
            ("color", color_schema()),
            ("colors", array(color_schema())),
            ("indices", array(json!({"type": "integer", "minimum": 0}))),
        ],
        "Points joined by lines",
    );
    let kv = object(&[("key", string()), ("value", string())], "Metadata entry");
    let entity = object(
        &[
            ("timestamp", time_schema()),
            ("frame_id", string()),
            ("id", string()),
            ("lifetime", duration_schema()),
            ("frame_locked", boolean()),
            ("metadata", array(kv)),
            ("arrows", array(json!({"type": "object"}))),
            ("cubes", array(cube)),
            ("spheres", array(sphere)),
            ("cylinders", array(json!({"type": "object"}))),
            ("lines", array(line)),
            ("triangles", array(json!({"type": "object"}))),
            ("texts", array(json!({"type": "object"}))),
            ("models", array(json!({"type": "object"}))),
        ],
        "A visual element of the 3D scene",
    );
    let deletion = object(
        &[
            ("timestamp", time_schema()),
            ("type", json!({"type": "integer", "enum": [0, 1]})),
            ("id", string()),
        ],
        "Removal of an entity (0 by id, 1 all)",
    );
    object(
        &[("deletions", array(deletion)), ("entities", array(entity))],
        "Entities to add or replace in the 3D scene",
    )
}

fn telemetry_schema() -> Value {
    let desired = object(
        &[
            ("position", xyz_schema()),
            ("velocity", xyz_schema()),
            ("acceleration", xyz_schema()),
            ("yaw", number()),
        ],
        "The reference the controller tracked",
    );
    let euler = object(
        &[("roll", number()), ("pitch", number()), ("yaw", number())],
        "Z-Y-X Euler angles (rad)",
    );
    let mut schema = object(
        &[
            ("timestamp", time_schema()),
            ("t", number()),
            ("position", xyz_schema()),
            ("velocity", xyz_schema()),
            ("acceleration", xyz_schema()),
            ("euler", euler),
            ("angular_velocity", xyz_schema()),
            ("desired", desired),
            ("position_error", number()),
            (
                "rotor_speeds",
                json!({"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}),
            ),
            ("thrust", number()),
            ("saturated", boolean()),
        ],
        "Scalar telemetry of one frame: t in s since the start, SI units, world frame except angular_velocity (body)",
    );
    // present only in flights with a battery, wind or time scaling, so not required
    let optional = [
        ("battery_voltage_v", number()),
        ("battery_current_a", number()),
        ("battery_soc", number()),
        ("wind", xyz_schema()),
        ("time_scale", number()),
        ("trajectory_time_s", number()),
    ];
    if let Some(props) = schema["properties"].as_object_mut() {
        for (k, v) in optional {
            props.insert(k.to_string(), v);
        }
    }
    schema
}

/// A Foxglove time from nanoseconds since the Unix epoch.
pub fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// Nanoseconds of a frame at simulated time `t` for a flight that started at `start_ns`.
pub fn frame_ns(start_ns: u64, t: f64) -> u64 {
    let dt = if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    };
    start_ns.saturating_add(dt)
}

fn xyz(v: &[f64; 3]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn quat(q: &[f64; 4]) -> Value {
    json!({"x": q[0], "y": q[1], "z": q[2], "w": q[3]})
}

fn yaw_quat(yaw: f64) -> [f64; 4] {
    let h = 0.5 * yaw;
    [0.0, 0.0, h.sin(), h.cos()]
}

/// The body frame's name for a flight.
pub fn body_frame(flight_id: &str) -> String {
    format!("flight-{flight_id}")
}

/// The payload of a per-frame channel, or `None` for the others.
pub fn frame_payload(
    kind: ChannelKind,
    flight_id: &str,
    f: &Frame,
    start_ns: u64,
) -> Option<Vec<u8>> {
    let ts = stamp(frame_ns(start_ns, f.t));
    let v = match kind {
        ChannelKind::Pose => json!({
            "timestamp": ts,
            "frame_id": WORLD_FRAME,
            "pose": {"position": xyz(&f.position), "orientation": quat(&f.orientation)},
        }),
        ChannelKind::Tf => json!({
            "timestamp": ts,
            "parent_frame_id": WORLD_FRAME,
            "child_frame_id": body_frame(flight_id),
            "translation": xyz(&f.position),
            "rotation": quat(&f.orientation),
        }),
        ChannelKind::Telemetry => {
            let d = &f.desired;
            let err = (0..3)
                .map(|i| (f.position[i] - d.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let mut v = json!({
                "timestamp": ts,
                "t": f.t,
                "position": xyz(&f.position),
                "velocity": xyz(&f.velocity),
                "acceleration": xyz(&f.acceleration),
                "euler": {"roll": f.euler[0], "pitch": f.euler[1], "yaw": f.euler[2]},
                "angular_velocity": xyz(&f.angular_velocity),
                "desired": {
                    "position": xyz(&d.position),
                    "velocity": xyz(&d.velocity),
                    "acceleration": xyz(&d.acceleration),
                    "yaw": d.yaw,
                },
                "position_error": err,
                "rotor_speeds": f.rotor_speeds,
                "thrust": f.thrust,
                "saturated": f.saturated,
            });
            if let Some(m) = v.as_object_mut() {
                let fields = [
                    ("battery_voltage_v", f.battery_voltage_v.map(Value::from)),
                    ("battery_current_a", f.battery_current_a.map(Value::from)),
                    ("battery_soc", f.battery_soc.map(Value::from)),
                    ("wind", f.wind.as_ref().map(xyz)),
                    ("time_scale", f.time_scale.map(Value::from)),
                    ("trajectory_time_s", f.trajectory_time_s.map(Value::from)),
                ];
                for (k, x) in fields {
                    if let Some(x) = x {
                        m.insert(k.to_string(), x);
                    }
                }
            }
            v
        }
        ChannelKind::PlannedPath | ChannelKind::Scene => return None,
    };
    Some(v.to_string().into_bytes())
}

/// Times at which the plan is sampled for the path: `PATH_RATE_HZ`, at most
/// `MAX_PATH_POSES`, both ends included.
fn path_times(plan: &Plan) -> Vec<f64> {
    let dur = plan.trajectory.duration();
    if !(dur.is_finite() && dur > 0.0) {
        return vec![0.0];
    }
    let n = ((dur * PATH_RATE_HZ).ceil() as usize + 1).clamp(2, MAX_PATH_POSES);
    (0..n).map(|i| dur * i as f64 / (n - 1) as f64).collect()
}

fn path_points(plan: &Plan) -> Vec<([f64; 3], f64)> {
    let mut cursor = 0;
    path_times(plan)
        .into_iter()
        .map(|t| {
            let o = plan.trajectory.eval_from(t, &mut cursor);
            ([o.position.x, o.position.y, o.position.z], o.yaw)
        })
        .collect()
}

/// The payload of a once-per-flight channel (planned path, scene), or `None` for the
/// per-frame ones. `extras` adds a world and a collision to the scene.
pub fn plan_payload(
    kind: ChannelKind,
    flight_id: &str,
    plan: &Plan,
    start_ns: u64,
    extras: &SceneExtras<'_>,
) -> Option<Vec<u8>> {
    let ts = stamp(start_ns);
    let v = match kind {
        ChannelKind::PlannedPath => {
            let poses: Vec<Value> = path_points(plan)
                .iter()
                .map(|(p, yaw)| json!({"position": xyz(p), "orientation": quat(&yaw_quat(*yaw))}))
                .collect();
            json!({"timestamp": ts, "frame_id": WORLD_FRAME, "poses": poses})
        }
        ChannelKind::Scene => {
            let spheres: Vec<Value> = plan
                .waypoints
                .iter()
                .map(|w| {
                    let p = [w.position.x, w.position.y, w.position.z];
                    json!({
                        "pose": {"position": xyz(&p), "orientation": quat(&yaw_quat(w.yaw))},
                        "size": {"x": 0.05, "y": 0.05, "z": 0.05},
                        "color": {"r": 0.95, "g": 0.55, "b": 0.1, "a": 1.0},
                    })
                })
                .collect();
            let points: Vec<Value> = path_points(plan).iter().map(|(p, _)| xyz(p)).collect();
            let entity = Entity { ts: &ts, flight_id };
            let line = json!({
                "type": 0,
                "pose": identity_pose(),
                "thickness": 0.01,
                "scale_invariant": false,
                "points": points,
                "color": {"r": 0.2, "g": 0.6, "b": 1.0, "a": 1.0},
                "colors": [],
                "indices": [],
            });
            let mut entities = vec![
                entity.make("waypoints", vec![], spheres, vec![]),
                entity.make("path", vec![], vec![], vec![line]),
            ];
            if let Some(world) = extras.world {
                let cubes = world
                    .blocks
                    .iter()
                    .map(|b| cube(&b.aabb, b.color))
                    .collect();
                entities.push(entity.make("world", cubes, vec![], vec![wireframe(&world.bounds)]));
            }
            if let Some(c) = extras.collision {
                let d = extras
                    .collision_radius_m
                    .filter(|r| r.is_finite() && *r > 0.0)
                    .map_or(DEFAULT_COLLISION_MARK_M, |r| 2.0 * r);
                let sphere = json!({
                    "pose": {"position": xyz(&c.point), "orientation": quat(&[0.0, 0.0, 0.0, 1.0])},
                    "size": {"x": d, "y": d, "z": d},
                    "color": {"r": 1.0, "g": 0.1, "b": 0.1, "a": 0.8},
                });
                entities.push(entity.make("collision", vec![], vec![sphere], vec![]));
            }
            json!({"deletions": [], "entities": entities})
        }
        _ => return None,
    };
    Some(v.to_string().into_bytes())
}

fn identity_pose() -> Value {
    json!({"position": {"x": 0.0, "y": 0.0, "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
}

/// Builds the scene entities of one flight: `{flight_id}/{name}` in `world`, forever.
struct Entity<'a> {
    ts: &'a Value,
    flight_id: &'a str,
}

impl Entity<'_> {
    fn make(&self, name: &str, cubes: Vec<Value>, spheres: Vec<Value>, lines: Vec<Value>) -> Value {
        json!({
            "timestamp": self.ts,
            "frame_id": WORLD_FRAME,
            "id": format!("{}/{name}", self.flight_id),
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": false,
            "metadata": [{"key": "flight_id", "value": self.flight_id}],
            "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": [],
            "lines": lines, "triangles": [], "texts": [], "models": [],
        })
    }
}

fn vec3(v: &crate::math::Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A block as a `CubePrimitive`: centred, axis-aligned, its colour at [`BLOCK_ALPHA`].
fn cube(b: &Aabb, color: Option<[f64; 3]>) -> Value {
    let [r, g, bl] = color.unwrap_or(DEFAULT_BLOCK_RGB);
    json!({
        "pose": {"position": xyz(&vec3(&b.centre())), "orientation": quat(&[0.0, 0.0, 0.0, 1.0])},
        "size": xyz(&vec3(&b.size())),
        "color": {"r": r, "g": g, "b": bl, "a": BLOCK_ALPHA},
    })
}

/// A box's 12 edges as a line list (24 points, two per edge).
fn wireframe(b: &Aabb) -> Value {
    let (lo, hi) = (vec3(&b.min), vec3(&b.max));
    let corner = |i: usize| {
        [
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]
    };
    // corners that differ in exactly one bit share an edge
    let points: Vec<Value> = (0..8usize)
        .flat_map(|i| {
            [1usize, 2, 4]
                .into_iter()
                .filter(move |bit| i & bit == 0)
                .flat_map(move |bit| [xyz(&corner(i)), xyz(&corner(i | bit))])
        })
        .collect();
    json!({
        "type": 2,
        "pose": identity_pose(),
        "thickness": 0.01,
        "scale_invariant": false,
        "points": points,
        "color": {"r": 0.8, "g": 0.8, "b": 0.8, "a": 1.0},
        "colors": [],
        "indices": [],
    })
}

/// Errors of MCAP export: the MCAP writer refused a record (the cause).
#[derive(Debug, thiserror::Error)]
#[error("MCAP export failed: {0}")]
pub struct McapExportError(#[from] mcap::McapError);

/// Write a flight as an MCAP file (zstd-compressed chunks, indexed): the five channels
/// with their schemas, the planned path and scene once at the start, pose, transform and
/// telemetry for every frame. `start_ns` is the flight's start (ns since the Unix epoch;
/// 0 puts the recording on simulated time). `metadata` goes into a `quadflight`
/// metadata record. The scene holds the waypoints and path only; see [`to_mcap_with`]
/// for a flight in a world.
pub fn to_mcap(
    flight_id: &str,
    plan: &Plan,
    frames: &[Frame],
    start_ns: u64,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>, McapExportError> {
    to_mcap_with(
        flight_id,
        plan,
        frames,
        start_ns,
        metadata,
        &SceneExtras::default(),
    )
}

/// [`to_mcap`] with a world and a collision on the scene channel (see [`SceneExtras`]).
pub fn to_mcap_with(
    flight_id: &str,
    plan: &Plan,
    frames: &[Frame],
    start_ns: u64,
    metadata: &BTreeMap<String, String>,
    extras: &SceneExtras<'_>,
) -> Result<Vec<u8>, McapExportError> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("quadflight ", env!("CARGO_PKG_VERSION")));
    let mut w = opts.create(std::io::Cursor::new(Vec::new()))?;
    let mut channels = Vec::new();
    for kind in ChannelKind::ALL {
        let schema = w.add_schema(
            kind.schema_name(),
            SCHEMA_ENCODING,
            kind.schema_text().as_bytes(),
        )?;
        let ch = w.add_channel(
            schema,
            &kind.topic(flight_id),
            MESSAGE_ENCODING,
            &BTreeMap::new(),
        )?;
        channels.push((kind, ch, 0u32));
    }
    let mut put = |w: &mut mcap::Writer<_>, idx: usize, ns: u64, data: &[u8]| {
        let (_, ch, seq) = &mut channels[idx];
        *seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: *ch,
                sequence: *seq,
                log_time: ns,
                publish_time: ns,
            },
            data,
        )
    };
    for (i, kind) in ChannelKind::ALL.iter().enumerate() {
        if let Some(p) = plan_payload(*kind, flight_id, plan, start_ns, extras) {
            put(&mut w, i, start_ns, &p)?;
        }
    }
    for f in frames {
        let ns = frame_ns(start_ns, f.t);
        for (i, kind) in ChannelKind::ALL.iter().enumerate() {
            if let Some(p) = frame_payload(*kind, flight_id, f, start_ns) {
                put(&mut w, i, ns, &p)?;
            }
        }
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "quadflight".into(),
        metadata: metadata.clone(),
    })?;
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::{Desired, FlightDocument, from_json, plan_flight};

    fn plan() -> Plan {
        let doc: FlightDocument =
            from_json(r#"{"waypoints": [[0,0,0],[1,0,1],[1,1,1]]}"#).expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        plan_flight(&spec).expect("plan")
    }

    fn frame(t: f64) -> Frame {
        Frame {
            t,
            position: [1.0, 2.0, 3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
            desired: Desired {
                position: [1.0, 2.0, 3.5],
                ..Desired::default()
            },
            ..Frame::default()
        }
    }

    #[test]
    fn timestamps_split_into_sec_and_nsec() {
        assert_eq!(stamp(1_500_000_001), json!({"sec": 1, "nsec": 500_000_001}));
        assert_eq!(frame_ns(10, 0.25), 250_000_010);
        assert_eq!(frame_ns(10, f64::NAN), 10);
        assert_eq!(frame_ns(u64::MAX, 1.0), u64::MAX);
    }

    #[test]
    fn per_frame_payloads_carry_the_frame() {
        let f = frame(0.5);
        let pose: Value =
            serde_json::from_slice(&frame_payload(ChannelKind::Pose, "a", &f, 0).unwrap()).unwrap();
        assert_eq!(pose["pose"]["position"]["z"], 3.0);
        assert_eq!(pose["timestamp"]["nsec"], 500_000_000);
        assert_eq!(pose["frame_id"], WORLD_FRAME);
        let tf: Value =
            serde_json::from_slice(&frame_payload(ChannelKind::Tf, "a", &f, 0).unwrap()).unwrap();
        assert_eq!(tf["child_frame_id"], "flight-a");
        assert_eq!(tf["rotation"]["w"], 1.0);
        let tel: Value =
            serde_json::from_slice(&frame_payload(ChannelKind::Telemetry, "a", &f, 0).unwrap())
                .unwrap();
        assert!((tel["position_error"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert!(frame_payload(ChannelKind::Scene, "a", &f, 0).is_none());
    }

    #[test]
    fn telemetry_carries_the_optional_models_only_when_a_frame_has_them() {
        let plain: Value = serde_json::from_slice(
            &frame_payload(ChannelKind::Telemetry, "a", &frame(0.5), 0).expect("payload"),
        )
        .expect("json");
        let schema = ChannelKind::Telemetry.schema();
        for k in [
            "battery_voltage_v",
            "battery_current_a",
            "battery_soc",
            "wind",
            "time_scale",
            "trajectory_time_s",
        ] {
            assert!(plain.get(k).is_none(), "{k}");
            assert!(
                schema["properties"].get(k).is_some(),
                "{k} not in the schema"
            );
            assert!(
                !schema["required"]
                    .as_array()
                    .expect("required")
                    .iter()
                    .any(|r| r == k),
                "{k} required"
            );
        }
        let f = Frame {
            battery_voltage_v: Some(3.7),
            battery_current_a: Some(2.1),
            battery_soc: Some(0.4),
            wind: Some([0.0, 3.0, 0.5]),
            time_scale: Some(0.6),
            trajectory_time_s: Some(1.25),
            ..frame(0.5)
        };
        let tel: Value = serde_json::from_slice(
            &frame_payload(ChannelKind::Telemetry, "a", &f, 0).expect("payload"),
        )
        .expect("json");
        assert_eq!(tel["battery_voltage_v"], 3.7);
        assert_eq!(tel["battery_soc"], 0.4);
        assert_eq!(tel["wind"]["y"], 3.0);
        assert_eq!(tel["time_scale"], 0.6);
        assert_eq!(tel["trajectory_time_s"], 1.25);
    }

    #[test]
    fn a_flown_flight_with_every_model_sends_every_new_field_as_its_schema_types_it() {
        let doc: FlightDocument = from_json(
            r#"{"waypoints": [[0, 0, 1], [1, 0, 1]],
                "vehicle": {"battery": {}, "rotor_drag": true},
                "sim": {"wind": {"mean": [0, 2, 0], "turbulence": "light", "seed": 3}},
                "controller": {"time_scaling": {"enabled": true}}}"#,
        )
        .expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        let plan = plan_flight(&spec).expect("plan");
        let mut frames: Vec<Frame> = Vec::new();
        crate::flight::fly(&spec, &plan, &mut frames).expect("flies");
        let schema = ChannelKind::Telemetry.schema();
        let props = &schema["properties"];
        let new = [
            "battery_voltage_v",
            "battery_current_a",
            "battery_soc",
            "wind",
            "time_scale",
            "trajectory_time_s",
        ];
        assert!(frames.len() > 10);
        for f in &frames {
            let tel: Value = serde_json::from_slice(
                &frame_payload(ChannelKind::Telemetry, "a", f, 0).expect("payload"),
            )
            .expect("json");
            for k in new {
                let v = &tel[k];
                match props[k]["type"].as_str() {
                    Some("number") => assert!(v.as_f64().is_some_and(f64::is_finite), "{k}"),
                    Some("object") => {
                        for axis in ["x", "y", "z"] {
                            assert!(props[k]["properties"].get(axis).is_some(), "{k}.{axis}");
                            assert!(v[axis].as_f64().is_some_and(f64::is_finite), "{k}.{axis}");
                        }
                    }
                    other => panic!("{k}: schema type {other:?}"),
                }
            }
            // and every property of the payload is one the schema names
            for key in tel.as_object().expect("object").keys() {
                assert!(props.get(key).is_some(), "{key} not in the schema");
            }
        }
    }

    #[test]
    fn every_payload_has_every_required_field_of_its_schema() {
        fn check(schema: &Value, v: &Value, path: &str) {
            if let Some(req) = schema["required"].as_array() {
                for k in req {
                    let k = k.as_str().unwrap();
                    assert!(v.get(k).is_some(), "{path}.{k} missing");
                    check(&schema["properties"][k], &v[k], &format!("{path}.{k}"));
                }
            }
            if schema["type"] == "array" {
                for (i, item) in v.as_array().expect("array").iter().enumerate() {
                    check(&schema["items"], item, &format!("{path}[{i}]"));
                }
            }
            match schema["type"].as_str() {
                Some("number") => assert!(v.as_f64().is_some_and(f64::is_finite), "{path}"),
                Some("integer") => assert!(v.as_u64().is_some(), "{path}"),
                Some("string") => assert!(v.is_string(), "{path}"),
                Some("boolean") => assert!(v.is_boolean(), "{path}"),
                _ => {}
            }
        }
        let p = plan();
        for kind in ChannelKind::ALL {
            let payload = frame_payload(kind, "id", &frame(1.0), 7)
                .or_else(|| plan_payload(kind, "id", &p, 7, &SceneExtras::default()))
                .expect("a payload for every channel");
            let v: Value = serde_json::from_slice(&payload).unwrap();
            check(&kind.schema(), &v, kind.suffix());
        }
    }

    #[test]
    fn planned_path_runs_from_first_to_last_waypoint_within_the_cap() {
        let p = plan();
        let v: Value = serde_json::from_slice(
            &plan_payload(
                ChannelKind::PlannedPath,
                "id",
                &p,
                0,
                &SceneExtras::default(),
            )
            .unwrap(),
        )
        .unwrap();
        let poses = v["poses"].as_array().unwrap();
        assert!(poses.len() >= 2 && poses.len() <= MAX_PATH_POSES);
        let last = &poses[poses.len() - 1]["position"];
        assert!((last["x"].as_f64().unwrap() - 1.0).abs() < 1e-9);
        assert!((last["y"].as_f64().unwrap() - 1.0).abs() < 1e-9);
        let scene: Value = serde_json::from_slice(
            &plan_payload(ChannelKind::Scene, "id", &p, 0, &SceneExtras::default()).unwrap(),
        )
        .unwrap();
        assert_eq!(
            scene["entities"][0]["spheres"].as_array().unwrap().len(),
            p.waypoints.len()
        );
    }

    #[test]
    fn an_mcap_export_error_keeps_the_writer_error_as_its_cause() {
        use std::error::Error as _;
        let e = McapExportError::from(mcap::McapError::BadMagic);
        let cause = e.source().expect("a cause");
        assert!(cause.downcast_ref::<mcap::McapError>().is_some(), "{cause}");
        assert!(e.to_string().starts_with("MCAP export failed: "), "{e}");
    }

    #[test]
    fn mcap_holds_every_channel_and_message() {
        let p = plan();
        let frames: Vec<Frame> = (0..50).map(|i| frame(i as f64 * 0.01)).collect();
        let bytes = to_mcap("id", &p, &frames, 1_000, &BTreeMap::new()).unwrap();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut last = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().expect("schema");
            assert_eq!(schema.encoding, SCHEMA_ENCODING);
            assert_eq!(m.channel.message_encoding, MESSAGE_ENCODING);
            assert!(m.log_time >= last, "log times ascend");
            last = m.log_time;
            let _: Value = serde_json::from_slice(&m.data).expect("JSON payload");
            *counts.entry(m.channel.topic.clone()).or_default() += 1;
        }
        assert_eq!(counts["/flights/id/pose"], 50);
        assert_eq!(counts["/flights/id/tf"], 50);
        assert_eq!(counts["/flights/id/telemetry"], 50);
        assert_eq!(counts["/flights/id/planned_path"], 1);
        assert_eq!(counts["/flights/id/scene"], 1);
        assert_eq!(last, 1_000 + 490_000_000);
    }

    fn world() -> World {
        use crate::math::Vec3;
        use crate::world::Block;
        let aabb = |min: [f64; 3], max: [f64; 3]| Aabb {
            min: Vec3::from(min),
            max: Vec3::from(max),
        };
        World {
            bounds: aabb([-1.0, -2.0, 0.0], [3.0, 4.0, 2.5]),
            blocks: vec![
                Block {
                    aabb: aabb([0.5, 0.5, 0.0], [1.0, 1.5, 2.0]),
                    color: Some([1.0, 0.0, 0.0]),
                },
                Block {
                    aabb: aabb([-0.5, 2.0, 1.0], [0.5, 3.0, 1.2]),
                    color: Some([0.0, 0.5, 1.0]),
                },
                Block {
                    aabb: aabb([2.0, -1.0, 0.0], [2.5, -0.5, 0.5]),
                    color: None,
                },
            ],
        }
    }

    /// The one scene message of an MCAP.
    fn mcap_scene(bytes: &[u8]) -> Value {
        let mut scenes = Vec::new();
        for m in mcap::MessageStream::new(bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic.ends_with("/scene") {
                assert_eq!(
                    m.channel.schema.as_ref().unwrap().name,
                    "foxglove.SceneUpdate"
                );
                scenes.push(serde_json::from_slice::<Value>(&m.data).unwrap());
            }
        }
        assert_eq!(scenes.len(), 1, "one scene message");
        scenes.pop().unwrap()
    }

    fn entity<'v>(scene: &'v Value, id: &str) -> &'v Value {
        scene["entities"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["id"] == id)
            .unwrap_or_else(|| panic!("no entity {id} in {scene}"))
    }

    fn assert_xyz(v: &Value, want: [f64; 3]) {
        for (k, w) in ["x", "y", "z"].iter().zip(want) {
            let got = v[k].as_f64().unwrap();
            assert!((got - w).abs() < 1e-12, "{k}: {got} != {w} in {v}");
        }
    }

    #[test]
    fn mcap_of_a_flight_in_a_world_shows_its_blocks_as_cubes() {
        let mut w = world();
        w.blocks.pop();
        let extras = SceneExtras::of_world(Some(&w));
        let bytes =
            to_mcap_with("id", &plan(), &[frame(0.0)], 0, &BTreeMap::new(), &extras).unwrap();
        let scene = mcap_scene(&bytes);
        // the waypoints and path keep their places
        assert_eq!(scene["entities"][0]["id"], "id/waypoints");
        assert_eq!(scene["entities"][1]["id"], "id/path");
        let world = entity(&scene, "id/world");
        assert_eq!(world["frame_id"], WORLD_FRAME);
        let cubes = world["cubes"].as_array().unwrap();
        assert_eq!(cubes.len(), 2);
        assert_xyz(&cubes[0]["pose"]["position"], [0.75, 1.0, 1.0]);
        assert_xyz(&cubes[0]["size"], [0.5, 1.0, 2.0]);
        assert_eq!(
            cubes[0]["color"],
            json!({"r": 1.0, "g": 0.0, "b": 0.0, "a": BLOCK_ALPHA})
        );
        assert_xyz(&cubes[1]["pose"]["position"], [0.0, 2.5, 1.1]);
        assert_xyz(&cubes[1]["size"], [1.0, 1.0, 0.2]);
        assert_eq!(
            cubes[1]["color"],
            json!({"r": 0.0, "g": 0.5, "b": 1.0, "a": BLOCK_ALPHA})
        );
        assert_eq!(cubes[0]["pose"]["orientation"]["w"], 1.0);
        // no collision, no marker
        assert!(
            !scene["entities"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e["id"] == "id/collision")
        );
    }

    #[test]
    fn the_bounds_are_the_twelve_edges_of_their_box() {
        let w = world();
        let p = plan_payload(
            ChannelKind::Scene,
            "id",
            &plan(),
            0,
            &SceneExtras::of_world(Some(&w)),
        )
        .unwrap();
        let scene: Value = serde_json::from_slice(&p).unwrap();
        let world = entity(&scene, "id/world");
        // a block without a colour is grey
        let [r, g, b] = DEFAULT_BLOCK_RGB;
        assert_eq!(
            world["cubes"][2]["color"],
            json!({"r": r, "g": g, "b": b, "a": BLOCK_ALPHA})
        );
        let lines = world["lines"].as_array().unwrap();
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0]["type"], 2, "a line list");
        let pts: Vec<[f64; 3]> = lines[0]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [0, 1, 2].map(|i| p[["x", "y", "z"][i]].as_f64().unwrap()))
            .collect();
        assert_eq!(pts.len(), 24);
        let (lo, hi) = ([-1.0, -2.0, 0.0], [3.0, 4.0, 2.5]);
        let mut edges = std::collections::BTreeSet::new();
        for e in pts.chunks(2) {
            for p in e {
                for a in 0..3 {
                    assert!(p[a] == lo[a] || p[a] == hi[a], "{p:?} is a corner");
                }
            }
            let differ = (0..3).filter(|&a| e[0][a] != e[1][a]).count();
            assert_eq!(differ, 1, "{e:?} runs along one axis");
            let key = |p: &[f64; 3]| {
                (0..3)
                    .map(|a| usize::from(p[a] == hi[a]) << a)
                    .sum::<usize>()
            };
            edges.insert((key(&e[0]).min(key(&e[1])), key(&e[0]).max(key(&e[1]))));
        }
        assert_eq!(edges.len(), 12, "every edge once");
        // the scene still satisfies its schema with cubes in it
        let v: Value = serde_json::from_slice(&p).unwrap();
        let schema = ChannelKind::Scene.schema();
        let cube_schema =
            &schema["properties"]["entities"]["items"]["properties"]["cubes"]["items"];
        for k in cube_schema["required"].as_array().unwrap() {
            assert!(
                v["entities"][2]["cubes"][0]
                    .get(k.as_str().unwrap())
                    .is_some()
            );
        }
    }

    #[test]
    fn a_collision_is_a_red_sphere_the_size_of_the_vehicle() {
        let doc: FlightDocument = from_json(
            r#"{"waypoints": [[0,0,0.5],[1,0,0.5]],
                "world": {"bounds": {"extents": [-1, 2, -1, 1, 0, 2]},
                          "blocks": [{"extents": [0.4, 0.6, -0.5, 0.5, 0, 1], "color": [0, 1, 0]}]},
                "vehicle": {"collision_radius_m": 0.15}}"#,
        )
        .expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        let collision = Collision {
            time_s: 1.0,
            point: [0.3, 0.0, 0.5],
            block: Some(0),
        };
        let extras = SceneExtras {
            collision: Some(&collision),
            ..SceneExtras::of_flight(&spec, None)
        };
        let radius = spec.world.as_ref().expect("a world").collision_radius_m;
        assert_eq!(radius, 0.15);
        let bytes = to_mcap_with("id", &plan(), &[], 0, &BTreeMap::new(), &extras).unwrap();
        let scene = mcap_scene(&bytes);
        let cubes = entity(&scene, "id/world")["cubes"]
            .as_array()
            .unwrap()
            .clone();
        assert_eq!(cubes.len(), 1);
        assert_xyz(&cubes[0]["pose"]["position"], [0.5, 0.0, 0.5]);
        assert_xyz(&cubes[0]["size"], [0.2, 1.0, 1.0]);
        let mark = &entity(&scene, "id/collision")["spheres"][0];
        assert_xyz(&mark["pose"]["position"], [0.3, 0.0, 0.5]);
        assert_xyz(&mark["size"], [2.0 * radius; 3]);
        assert_eq!(mark["color"]["r"], 1.0);
        // the plain export has neither
        let plain = mcap_scene(&to_mcap("id", &plan(), &[], 0, &BTreeMap::new()).unwrap());
        assert_eq!(plain["entities"].as_array().unwrap().len(), 2);
    }
}
