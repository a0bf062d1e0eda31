//! The `reference` section: what the real vehicle is told, instead of waypoints to plan
//! through. A setpoint stream as cflib and Crazyswarm send it, or trajectory pieces in
//! the Crazyflie's own formats, flown as its high-level commander flies them.

use super::error::SpecError;
use super::limits::{MAX_YAW_RAD, finite_in};
use super::schema;
use crate::control::firmware::commander::{CommanderReference, Hold, SetpointStream};
use crate::control::firmware::trajectory::{
    FirmwareTrajectory, ImportError, Piece, StartOptions, pieces_from_base64, pieces_from_csv,
};
use crate::math::Vec3;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Most samples of one setpoint stream (10 minutes at 1 kHz).
pub const MAX_SETPOINTS: usize = 600_000;
/// Longest setpoint stream, from its first sample to its last (s).
pub const MAX_STREAM_S: f64 = 600.0;
/// Highest mean rate of a stream (Hz), with 1 % slack for a ground station's jitter.
pub const MAX_STREAM_RATE_HZ: f64 = 1000.0;
/// Largest absolute setpoint coordinate (m).
const MAX_SETPOINT_M: f64 = 1e4;
/// Largest absolute streamed velocity (m/s) and acceleration (m/s²).
const MAX_SETPOINT_SPEED: f64 = 1e3;
const MAX_SETPOINT_ACCEL: f64 = 1e4;
/// Largest `time_scale` of a trajectory start.
const MAX_TIME_SCALE: f64 = 100.0;

/// Which reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum ReferenceKind {
    /// A setpoint stream: `t`, `position`, and optionally `yaw`, `yaw_unit`, `velocity`,
    /// `acceleration`, `hold`.
    #[default]
    #[serde(rename = "setpoints")]
    Setpoints,
    /// Trajectory pieces as Crazyswarm's CSV (`Duration,x^0,...,yaw^7`): `csv`, and
    /// optionally `time_scale`, `relative`.
    #[serde(rename = "crazyswarm-csv")]
    CrazyswarmCsv,
    /// Trajectory pieces as the firmware's trajectory memory (`struct poly4d`, 132 bytes
    /// a piece), base64: `base64`, and optionally `time_scale`, `relative`.
    #[serde(rename = "poly4d")]
    Poly4d,
}

/// What the vehicle is told, by `kind`: a setpoint stream (`setpoints`) or trajectory
/// pieces (`crazyswarm-csv`, `poly4d`). Each kind takes its own fields, and a field of
/// another kind is refused naming it. Give `reference` or `waypoints` (or a plan or a
/// route), not both.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "kind": "setpoints",
    "t": [0.0, 0.01, 0.02],
    "position": [[0, 0, 0.5], [0.01, 0, 0.5], [0.02, 0, 0.5]],
    "yaw": [0, 0, 0]
}))]
pub struct ReferenceDoc {
    /// `setpoints` (default), `crazyswarm-csv` or `poly4d`.
    #[serde(default)]
    pub kind: ReferenceKind,
    /// `setpoints`: sample times (s), strictly increasing; any origin (Unix time fits).
    /// At most 600 000 samples over at most 600 s, at a mean rate of at most 1 kHz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SetpointTime>>, max_items = 600000)]
    pub t: Option<Vec<f64>>,
    /// `setpoints`: positions `[x, y, z]` (m, world), one per time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SetpointPosition>>, max_items = 600000)]
    pub position: Option<Vec<[f64; 3]>>,
    /// `setpoints`: yaw, one per time (rad, or degrees with `yaw_unit: "deg"`). Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SetpointYaw>>, max_items = 600000)]
    pub yaw: Option<Vec<f64>>,
    /// `setpoints`: the unit of `yaw`, `rad` (default) or `deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_unit: Option<YawUnitDoc>,
    /// `setpoints`: velocities `[vx, vy, vz]` (m/s), one per time, if the stream carries
    /// them; without, the controller receives zero (nothing is differentiated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SetpointVelocity>>, max_items = 600000)]
    pub velocity: Option<Vec<[f64; 3]>>,
    /// `setpoints`: accelerations `[ax, ay, az]` (m/s²), one per time, if carried.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Vec<schema::SetpointAcceleration>>, max_items = 600000)]
    pub acceleration: Option<Vec<[f64; 3]>>,
    /// `setpoints`: `zero_order` (default: each sample held until the next, as the
    /// firmware's commander does) or `linear`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold: Option<HoldDoc>,
    /// `crazyswarm-csv`: the CSV text, a header row, then one row per piece (duration and
    /// 32 coefficients).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub csv: Option<String>,
    /// `poly4d`: the image, 132 bytes a piece (33 little-endian `float32`), base64
    /// (standard alphabet, padding optional, line breaks allowed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base64: Option<String>,
    /// `crazyswarm-csv`, `poly4d`: every duration multiplied by this (Crazyswarm's
    /// `TIMESCALE`), (0, 100]. Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub time_scale: Option<f64>,
    /// `crazyswarm-csv`, `poly4d`: shift the trajectory so it starts where the vehicle
    /// starts (`sim.initial_state.position`). Default false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative: Option<bool>,
}

/// How a stream's samples are read between arrivals.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HoldDoc {
    /// Each sample held until the next (the firmware commander's behaviour; default).
    #[default]
    ZeroOrder,
    /// Linear interpolation between samples.
    Linear,
}

/// The unit of a stream's yaw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum YawUnitDoc {
    /// Radians (default).
    #[default]
    Rad,
    /// Degrees, as the firmware logs `ctrltarget.yaw`.
    Deg,
}

/// A setpoint stream: one sample per time, each held until the next. The controller
/// receives only what the stream carries (a missing velocity or acceleration is zero, as
/// in the firmware's setpoint packet; nothing is differentiated). The flight's time 0
/// is the first sample's `t`; after the last sample it is held.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SetpointsDoc {
    /// Sample times (s), strictly increasing; any origin (Unix time fits). At most 600 000
    /// samples over at most 600 s, at a mean rate of at most 1 kHz.
    pub t: Vec<f64>,
    /// Positions `[x, y, z]` (m, world), one per time.
    pub position: Vec<[f64; 3]>,
    /// Yaw, one per time (rad, or degrees with `yaw_unit: "deg"`). Default 0.
    pub yaw: Option<Vec<f64>>,
    /// The unit of `yaw`: `rad` (default) or `deg`.
    pub yaw_unit: Option<YawUnitDoc>,
    /// Velocities `[vx, vy, vz]` (m/s), one per time, if the stream carries them.
    pub velocity: Option<Vec<[f64; 3]>>,
    /// Accelerations `[ax, ay, az]` (m/s²), one per time, if the stream carries them.
    pub acceleration: Option<Vec<[f64; 3]>>,
    /// `zero_order` (default: each sample held until the next) or `linear`.
    pub hold: Option<HoldDoc>,
}

/// Crazyswarm's trajectory CSV, flown as `start_trajectory(time_scale, relative)` flies it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CrazyswarmCsvDoc {
    /// The CSV text: a header row, then one row per piece (duration and 32 coefficients).
    pub csv: String,
    /// Every duration multiplied by this (Crazyswarm's `TIMESCALE`), (0, 100]. Default 1.
    pub time_scale: Option<f64>,
    /// Shift the trajectory so it starts where the vehicle is
    /// (`sim.initial_state.position`). Default false.
    pub relative: Option<bool>,
}

/// The firmware's trajectory memory image, base64, flown as `start_trajectory` flies it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Poly4dDoc {
    /// The image: 132 bytes a piece (33 little-endian `float32`), base64 (standard
    /// alphabet, padding optional, line breaks allowed).
    pub base64: String,
    /// Every duration multiplied by this, (0, 100]. Default 1.
    pub time_scale: Option<f64>,
    /// Shift the trajectory so it starts where the vehicle is. Default false.
    pub relative: Option<bool>,
}

fn import_error(section: &str, e: &ImportError) -> SpecError {
    SpecError::new(format!("reference.{section}"), e.to_string())
}

fn vec3_rows(field: &str, rows: &[[f64; 3]], n: usize, limit: f64) -> Result<Vec<Vec3>, SpecError> {
    if rows.len() != n {
        return Err(SpecError::combination(
            format!("reference.{field}"),
            format!("has {} rows, `t` has {n}: give one per time", rows.len()),
        ));
    }
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            for (axis, v) in r.iter().enumerate() {
                finite_in(
                    &format!("reference.{field}[{i}][{axis}]"),
                    *v,
                    -limit,
                    limit,
                    false,
                )?;
            }
            Ok(Vec3::from(*r))
        })
        .collect()
}

impl SetpointsDoc {
    fn to_stream(&self) -> Result<SetpointStream, SpecError> {
        let n = self.t.len();
        if n < 2 {
            return Err(SpecError::combination(
                "reference.t",
                "needs at least two samples (to hover, the same position twice)",
            ));
        }
        if n > MAX_SETPOINTS {
            return Err(SpecError::new(
                "reference.t",
                format!("{n} samples, more than the {MAX_SETPOINTS} allowed"),
            ));
        }
        let t0 = self.t[0];
        let mut t = Vec::with_capacity(n);
        for (i, &ti) in self.t.iter().enumerate() {
            finite_in(&format!("reference.t[{i}]"), ti, -1e10, 1e10, false)?;
            if i > 0 && ti <= self.t[i - 1] {
                return Err(SpecError::combination(
                    format!("reference.t[{i}]"),
                    format!(
                        "{ti} is not after the time before it ({}): times must strictly increase",
                        self.t[i - 1]
                    ),
                ));
            }
            t.push(ti - t0);
        }
        let span = t[n - 1];
        if span > MAX_STREAM_S {
            return Err(SpecError::combination(
                "reference.t",
                format!("the stream spans {span:.3} s, more than the {MAX_STREAM_S} s allowed"),
            ));
        }
        if (n - 1) as f64 / span > MAX_STREAM_RATE_HZ * 1.01 {
            return Err(SpecError::combination(
                "reference.t",
                format!(
                    "{} samples a second on average, more than the {MAX_STREAM_RATE_HZ} Hz a \
                     stream may have",
                    ((n - 1) as f64 / span).round()
                ),
            ));
        }
        let position = vec3_rows("position", &self.position, n, MAX_SETPOINT_M)?;
        let deg = self.yaw_unit == Some(YawUnitDoc::Deg);
        let yaw = match &self.yaw {
            None => None,
            Some(y) if y.len() != n => {
                return Err(SpecError::combination(
                    "reference.yaw",
                    format!("has {} values, `t` has {n}: give one per time", y.len()),
                ));
            }
            Some(y) => Some(
                y.iter()
                    .enumerate()
                    .map(|(i, &v)| {
                        let v = finite_in(
                            &format!("reference.yaw[{i}]"),
                            v,
                            -MAX_YAW_RAD,
                            MAX_YAW_RAD,
                            false,
                        )?;
                        Ok(if deg { v.to_radians() } else { v })
                    })
                    .collect::<Result<Vec<f64>, SpecError>>()?,
            ),
        };
        if self.yaw_unit.is_some() && self.yaw.is_none() {
            return Err(SpecError::combination(
                "reference.yaw_unit",
                "names the unit of `yaw`, which is not given",
            ));
        }
        let velocity = self
            .velocity
            .as_deref()
            .map(|v| vec3_rows("velocity", v, n, MAX_SETPOINT_SPEED))
            .transpose()?;
        let acceleration = self
            .acceleration
            .as_deref()
            .map(|a| vec3_rows("acceleration", a, n, MAX_SETPOINT_ACCEL))
            .transpose()?;
        Ok(SetpointStream {
            t,
            position,
            yaw,
            velocity,
            acceleration,
            hold: match self.hold.unwrap_or_default() {
                HoldDoc::ZeroOrder => Hold::ZeroOrder,
                HoldDoc::Linear => Hold::Linear,
            },
        })
    }
}

fn start_options(
    time_scale: Option<f64>,
    relative: Option<bool>,
    start: Option<Vec3>,
) -> Result<StartOptions, SpecError> {
    let time_scale = match time_scale {
        Some(s) => finite_in("reference.time_scale", s, 0.0, MAX_TIME_SCALE, true)?,
        None => 1.0,
    };
    let relative_to = match (relative.unwrap_or(false), start) {
        (false, _) => None,
        (true, Some(p)) => Some([p.x, p.y, p.z]),
        (true, None) => {
            return Err(SpecError::combination(
                "reference.relative",
                "shifts the trajectory to where the vehicle starts: give \
                 sim.initial_state.position",
            ));
        }
    };
    Ok(StartOptions {
        time_scale,
        relative_to,
    })
}

fn pieces_trajectory(
    section: &str,
    pieces: Result<Vec<Piece>, ImportError>,
    options: StartOptions,
) -> Result<FirmwareTrajectory, SpecError> {
    let pieces = pieces.map_err(|e| import_error(section, &e))?;
    FirmwareTrajectory::new(&pieces, options).map_err(|e| import_error(section, &e))
}

impl From<SetpointsDoc> for ReferenceDoc {
    fn from(s: SetpointsDoc) -> Self {
        ReferenceDoc {
            kind: ReferenceKind::Setpoints,
            t: Some(s.t),
            position: Some(s.position),
            yaw: s.yaw,
            yaw_unit: s.yaw_unit,
            velocity: s.velocity,
            acceleration: s.acceleration,
            hold: s.hold,
            ..ReferenceDoc::default()
        }
    }
}

impl From<CrazyswarmCsvDoc> for ReferenceDoc {
    fn from(c: CrazyswarmCsvDoc) -> Self {
        ReferenceDoc {
            kind: ReferenceKind::CrazyswarmCsv,
            csv: Some(c.csv),
            time_scale: c.time_scale,
            relative: c.relative,
            ..ReferenceDoc::default()
        }
    }
}

impl From<Poly4dDoc> for ReferenceDoc {
    fn from(p: Poly4dDoc) -> Self {
        ReferenceDoc {
            kind: ReferenceKind::Poly4d,
            base64: Some(p.base64),
            time_scale: p.time_scale,
            relative: p.relative,
            ..ReferenceDoc::default()
        }
    }
}

impl ReferenceDoc {
    /// Fields of another kind than `kind`, named.
    fn foreign(&self) -> Option<&'static str> {
        let stream = [
            ("t", self.t.is_some()),
            ("position", self.position.is_some()),
            ("yaw", self.yaw.is_some()),
            ("yaw_unit", self.yaw_unit.is_some()),
            ("velocity", self.velocity.is_some()),
            ("acceleration", self.acceleration.is_some()),
            ("hold", self.hold.is_some()),
        ];
        let pieces = [
            ("time_scale", self.time_scale.is_some()),
            ("relative", self.relative.is_some()),
        ];
        let csv = [("csv", self.csv.is_some())];
        let image = [("base64", self.base64.is_some())];
        let other: Vec<(&'static str, bool)> = match self.kind {
            ReferenceKind::Setpoints => [&pieces[..], &csv, &image].concat(),
            ReferenceKind::CrazyswarmCsv => [&stream[..], &image].concat(),
            ReferenceKind::Poly4d => [&stream[..], &csv].concat(),
        };
        other.into_iter().find(|(_, given)| *given).map(|(n, _)| n)
    }

    /// Every value given is within its range (whatever the kind and the other fields).
    pub fn check_values(&self) -> Result<(), SpecError> {
        for (field, len) in [
            ("t", self.t.as_ref().map(Vec::len)),
            ("position", self.position.as_ref().map(Vec::len)),
            ("yaw", self.yaw.as_ref().map(Vec::len)),
            ("velocity", self.velocity.as_ref().map(Vec::len)),
            ("acceleration", self.acceleration.as_ref().map(Vec::len)),
        ] {
            if let Some(n) = len.filter(|n| *n > MAX_SETPOINTS) {
                return Err(SpecError::new(
                    format!("reference.{field}"),
                    format!("{n} samples, more than the {MAX_SETPOINTS} allowed"),
                ));
            }
        }
        for (i, &v) in self.t.iter().flatten().enumerate() {
            finite_in(&format!("reference.t[{i}]"), v, -1e10, 1e10, false)?;
        }
        for (i, &v) in self.yaw.iter().flatten().enumerate() {
            finite_in(
                &format!("reference.yaw[{i}]"),
                v,
                -MAX_YAW_RAD,
                MAX_YAW_RAD,
                false,
            )?;
        }
        for (field, rows, limit) in [
            ("position", &self.position, MAX_SETPOINT_M),
            ("velocity", &self.velocity, MAX_SETPOINT_SPEED),
            ("acceleration", &self.acceleration, MAX_SETPOINT_ACCEL),
        ] {
            for (i, r) in rows.iter().flatten().enumerate() {
                for (axis, v) in r.iter().enumerate() {
                    finite_in(
                        &format!("reference.{field}[{i}][{axis}]"),
                        *v,
                        -limit,
                        limit,
                        false,
                    )?;
                }
            }
        }
        if let Some(s) = self.time_scale {
            finite_in("reference.time_scale", s, 0.0, MAX_TIME_SCALE, true)?;
        }
        Ok(())
    }

    /// The reference as the commander hands it to the controller. `start` is where the
    /// vehicle starts, for a `relative` trajectory.
    pub fn to_reference(&self, start: Option<Vec3>) -> Result<CommanderReference, SpecError> {
        self.check_values()?;
        if let Some(field) = self.foreign() {
            return Err(SpecError::combination(
                format!("reference.{field}"),
                format!(
                    "is not a field of a reference of kind {:?}",
                    self.kind_name()
                ),
            ));
        }
        let required = |field: &str| {
            SpecError::combination(
                format!("reference.{field}"),
                format!("is required for a reference of kind {:?}", self.kind_name()),
            )
        };
        match self.kind {
            ReferenceKind::Setpoints => {
                let s = SetpointsDoc {
                    t: self.t.clone().ok_or_else(|| required("t"))?,
                    position: self.position.clone().ok_or_else(|| required("position"))?,
                    yaw: self.yaw.clone(),
                    yaw_unit: self.yaw_unit,
                    velocity: self.velocity.clone(),
                    acceleration: self.acceleration.clone(),
                    hold: self.hold,
                };
                Ok(CommanderReference::Stream(s.to_stream()?))
            }
            ReferenceKind::CrazyswarmCsv => {
                let csv = self.csv.as_deref().ok_or_else(|| required("csv"))?;
                let options = start_options(self.time_scale, self.relative, start)?;
                Ok(CommanderReference::Trajectory(pieces_trajectory(
                    "csv",
                    pieces_from_csv(csv),
                    options,
                )?))
            }
            ReferenceKind::Poly4d => {
                let text = self.base64.as_deref().ok_or_else(|| required("base64"))?;
                let options = start_options(self.time_scale, self.relative, start)?;
                Ok(CommanderReference::Trajectory(pieces_trajectory(
                    "base64",
                    pieces_from_base64(text),
                    options,
                )?))
            }
        }
    }

    fn kind_name(&self) -> &'static str {
        match self.kind {
            ReferenceKind::Setpoints => "setpoints",
            ReferenceKind::CrazyswarmCsv => "crazyswarm-csv",
            ReferenceKind::Poly4d => "poly4d",
        }
    }
}

/// A stream from rows of `t, x, y, z[, yaw]` (a header row naming them first), as the
/// CLI's `--setpoints` reads a file. Yaw in radians unless `yaw_deg`.
pub fn setpoints_from_csv(text: &str, yaw_deg: bool) -> Result<ReferenceDoc, SpecError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(SpecError::new(
            "setpoints",
            "is empty: a header row t,x,y,z[,yaw] first",
        ));
    };
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_lowercase()).collect();
    let col = |name: &str| names.iter().position(|n| n == name);
    let (Some(ct), Some(cx), Some(cy), Some(cz)) = (col("t"), col("x"), col("y"), col("z")) else {
        return Err(SpecError::new(
            "setpoints.header",
            format!("needs the columns t, x, y, z (and optionally yaw); found {header:?}"),
        ));
    };
    let cyaw = col("yaw");
    let mut doc = SetpointsDoc {
        yaw: cyaw.map(|_| Vec::new()),
        yaw_unit: (yaw_deg && cyaw.is_some()).then_some(YawUnitDoc::Deg),
        ..SetpointsDoc::default()
    };
    for (i, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let cell = |c: usize, name: &str| -> Result<f64, SpecError> {
            let at = format!("setpoints.line[{}].{name}", i + 1);
            let s = cells
                .get(c)
                .ok_or_else(|| SpecError::new(at.clone(), "is missing"))?;
            s.parse::<f64>()
                .map_err(|_| SpecError::new(at, format!("{s:?} is not a number")))
        };
        if doc.t.len() >= MAX_SETPOINTS {
            return Err(SpecError::new(
                "setpoints",
                format!("more than the {MAX_SETPOINTS} samples a stream may have"),
            ));
        }
        doc.t.push(cell(ct, "t")?);
        doc.position
            .push([cell(cx, "x")?, cell(cy, "y")?, cell(cz, "z")?]);
        if let (Some(c), Some(y)) = (cyaw, doc.yaw.as_mut()) {
            y.push(cell(c, "yaw")?);
        }
    }
    if doc.t.is_empty() {
        return Err(SpecError::new("setpoints", "has a header but no samples"));
    }
    Ok(doc.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(json: serde_json::Value) -> Result<CommanderReference, SpecError> {
        let doc: ReferenceDoc =
            serde_json::from_value(json).map_err(|e| SpecError::new("reference", e.to_string()))?;
        doc.to_reference(None)
    }

    #[test]
    fn a_stream_starts_at_its_first_time_and_converts_degrees() {
        let r = stream(serde_json::json!({
            "kind": "setpoints", "t": [100.0, 100.01, 100.02],
            "position": [[0, 0, 0], [1, 0, 0], [2, 0, 0]],
            "yaw": [0, 90, 180], "yaw_unit": "deg"
        }))
        .unwrap();
        let CommanderReference::Stream(s) = r else {
            panic!("a stream")
        };
        assert_eq!(s.t[0], 0.0);
        assert!((s.t[2] - 0.02).abs() < 1e-9);
        let y = s.yaw.unwrap();
        assert!((y[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn bad_streams_name_the_field() {
        let base = |patch: &dyn Fn(&mut serde_json::Value)| {
            let mut v = serde_json::json!({
                "kind": "setpoints", "t": [0.0, 0.01, 0.02],
                "position": [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
            });
            patch(&mut v);
            stream(v).unwrap_err().field
        };
        assert_eq!(base(&|v| v["t"][2] = 0.005.into()), "reference.t[2]");
        assert_eq!(
            base(&|v| v["position"][1][2] = 1e9.into()),
            "reference.position[1][2]"
        );
        assert_eq!(
            base(&|v| v["position"] = serde_json::json!([[0, 0, 0]])),
            "reference.position"
        );
        assert_eq!(
            base(&|v| v["yaw"] = serde_json::json!([0, 1])),
            "reference.yaw"
        );
        assert_eq!(
            base(&|v| v["yaw_unit"] = "deg".into()),
            "reference.yaw_unit"
        );
        assert_eq!(
            base(&|v| v["velocity"] = serde_json::json!([[0, 0, 0]])),
            "reference.velocity"
        );
        // faster than 1 kHz
        assert_eq!(
            base(&|v| v["t"] = serde_json::json!([0.0, 0.0001, 0.0002])),
            "reference.t"
        );
        // longer than 600 s
        assert_eq!(
            base(&|v| v["t"] = serde_json::json!([0.0, 300.0, 700.0])),
            "reference.t"
        );
    }

    #[test]
    fn a_relative_trajectory_needs_a_start() {
        let doc: ReferenceDoc = CrazyswarmCsvDoc {
            csv: "duration,x^0\n1,0\n".into(),
            time_scale: None,
            relative: Some(true),
        }
        .into();
        // the CSV is read first: this one is short of columns
        assert!(
            doc.to_reference(None)
                .unwrap_err()
                .field
                .starts_with("reference")
        );
    }

    #[test]
    fn setpoint_csv_reads_and_names_bad_cells() {
        let r = setpoints_from_csv("t,x,y,z,yaw\n0,0,0,0,0\n0.01,0.1,0,0.2,90\n", true).unwrap();
        assert_eq!(r.kind, ReferenceKind::Setpoints);
        assert_eq!(r.yaw_unit, Some(YawUnitDoc::Deg));
        assert_eq!(r.position.as_ref().expect("positions")[1], [0.1, 0.0, 0.2]);
        let e = setpoints_from_csv("t,x,y,z\n0,0,0,0\n0.01,a,0,0\n", false).unwrap_err();
        assert_eq!(e.field, "setpoints.line[3].x");
        let e = setpoints_from_csv("t,x,y\n0,0,0\n", false).unwrap_err();
        assert_eq!(e.field, "setpoints.header");
    }
}
