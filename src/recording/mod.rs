//! Recorded flights: a real vehicle's log (CSV, JSON columns, or a Crazyflie SD-card
//! log) read against the plan it flew, aligned in time, and turned into the frames and
//! the report a simulated flight of that plan has, so both read alike and compare side
//! by side.
//!
//! A log is judged by a simulated flight's rules: the same waypoint windows and
//! `tracked` verdict, the same loss of control (a position error beyond
//! `sim.max_position_error_m`, a vehicle upside down for longer than
//! [`FLIP_GRACE_S`]), the same contact with the plan's world. What a log cannot give
//! (physics steps; thrust and tilt without the columns) is null, not 0.
//!
//! Pure like `flight`: text, bytes and numbers in, frames and a report out.

mod align;
mod csv;
mod path;
mod replay;
#[cfg(test)]
mod tests;
pub mod twin;
mod usd;
#[cfg(test)]
mod usd_tests;

pub use csv::{MAX_COLUMNS, MAX_HEADER_BYTES, parse_csv};
pub use path::{NOISE_FLOOR_M, SMOOTHING_WINDOW_S};
pub use replay::{Judge, Replayed};
pub use usd::{
    EventType, FIXED_FREQUENCY_EVENT, LEGACY_PITCH_VARIABLES, MAX_USD_HEADER_BYTES,
    MAX_USD_VARIABLES, SETPOINT_VARIABLES, USD_MAGIC, UsdLog, UsdOptions, UsdRecording, VarType,
    Variable, crc32, read_usd, usd_map,
};

use crate::flight::FLIP_GRACE_S;
use crate::math::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Most samples of one recording (10 minutes at 1 kHz).
pub const MAX_SAMPLES: usize = 600_000;
/// Longest recording (s).
pub const MAX_DURATION_S: f64 = 600.0;
/// Highest mean sample rate (Hz), with 1 % slack for clock jitter.
pub const MAX_RATE_HZ: f64 = 1000.0;
/// How far from a unit quaternion a logged attitude may be (its norm within 1 ± this):
/// rounding in a log is far smaller, a column of zeros or of another quantity is not.
pub const QUATERNION_NORM_TOLERANCE: f64 = 0.1;

/// How the log's time is matched to the plan's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Align {
    /// The log's `t` is trajectory time (default).
    #[default]
    None,
    /// Find the offset that best matches the plan (a log that starts before take-off).
    Auto,
}

/// The unit of the angle columns (`roll`, `pitch`, `yaw`) and of the body rates (`p`,
/// `q`, `r`, per second).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    /// Radians (default).
    #[default]
    Rad,
    /// Degrees, as the Crazyflie firmware logs them.
    Deg,
}

/// How a recording's columns arrived, which decides how an error names a cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// A CSV body: cells are `rows[17].x`, columns their header name.
    Csv,
    /// JSON columns: cells are `columns.x[17]`, columns `columns.x`.
    Json,
    /// A Crazyflie SD-card log: cells are `samples[17].stateEstimate.x` (the 17th sample
    /// of the event read), columns the firmware's variable names.
    Usd,
}

impl Layout {
    fn name(self, column: &str, row: Option<usize>) -> String {
        match (self, row) {
            (Layout::Csv, Some(r)) => format!("rows[{r}].{column}"),
            (Layout::Csv, None) => column.to_string(),
            (Layout::Json, Some(r)) => format!("columns.{column}[{r}]"),
            (Layout::Json, None) => format!("columns.{column}"),
            (Layout::Usd, Some(r)) => format!("samples[{r}].{column}"),
            (Layout::Usd, None) => column.to_string(),
        }
    }
}

/// What is wrong with a recording, naming the column and the row.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct RecordingError {
    /// The column or cell (`t`, `columns.x`, `rows[17].t`, `map.x`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

pub(crate) fn err(field: impl Into<String>, message: impl Into<String>) -> RecordingError {
    RecordingError {
        field: field.into(),
        message: message.into(),
    }
}

/// Named columns of numbers, all of one length, under their names in the log.
pub type Columns = BTreeMap<String, Vec<f64>>;

/// The columns a recording reads (others are ignored), by the names quadflight gives
/// them: time (s); position (m); velocity (m/s); acceleration (m/s²); attitude as a
/// quaternion or roll, pitch, yaw; body rates; rotor speeds (rad/s); collective thrust
/// (N); motor commands `m1..m4` (PWM, 0–65535); battery voltage (V); the setpoint the
/// vehicle's controller was given `sp_x, sp_y, sp_z` (m) and `sp_yaw` (degrees, as the
/// firmware logs `ctrltarget.yaw`, whatever the other angles' unit), as a twin flies it.
pub const USED_COLUMNS: &[&str] = &[
    "t",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "ax",
    "ay",
    "az",
    "qx",
    "qy",
    "qz",
    "qw",
    "roll",
    "pitch",
    "yaw",
    "p",
    "q",
    "r",
    "w1",
    "w2",
    "w3",
    "w4",
    "thrust",
    "m1",
    "m2",
    "m3",
    "m4",
    "battery_voltage_v",
    "sp_x",
    "sp_y",
    "sp_z",
    "sp_yaw",
];

/// Other names of the setpoint's columns, read when the log has no column of the
/// quantity's own name and the map does not name one: the firmware's log variables
/// (`ctrltarget.x`, as cfclient and the SD card write them) and their names in
/// NanoBench-style CSVs (`sp_ctrltarget_x`).
pub const SETPOINT_ALIASES: &[(&str, &[&str])] = &[
    ("sp_x", &["ctrltarget.x", "sp_ctrltarget_x"]),
    ("sp_y", &["ctrltarget.y", "sp_ctrltarget_y"]),
    ("sp_z", &["ctrltarget.z", "sp_ctrltarget_z"]),
    ("sp_yaw", &["ctrltarget.yaw", "sp_ctrltarget_yaw"]),
];

/// Which log column holds each quantity: `{"x": "px", "yaw": "att_yaw"}`. A quantity the
/// map does not name is read from the column of its own name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ColumnMap {
    to_log: BTreeMap<String, String>,
    sources: BTreeSet<String>,
}

impl ColumnMap {
    /// Checks a map: every key one of [`USED_COLUMNS`], every value a non-empty column
    /// name, no log column read for two quantities.
    pub fn new(to_log: BTreeMap<String, String>) -> Result<ColumnMap, RecordingError> {
        for (k, v) in &to_log {
            if !USED_COLUMNS.contains(&k.as_str()) {
                return Err(err(
                    format!("map.{k}"),
                    format!(
                        "is not a quantity a recording reads; one of {}",
                        USED_COLUMNS.join(", ")
                    ),
                ));
            }
            if v.trim().is_empty() {
                return Err(err(format!("map.{k}"), "names no column"));
            }
        }
        let mut sources = BTreeSet::new();
        let mut by_source: BTreeMap<&str, &str> = BTreeMap::new();
        for c in USED_COLUMNS {
            let s = to_log.get(*c).map_or(*c, String::as_str);
            if let Some(other) = by_source.insert(s, c) {
                return Err(err(
                    format!("map.{c}"),
                    format!("the column {s:?} is already read as {other}"),
                ));
            }
            sources.insert(s.to_string());
        }
        // the setpoint under the names the firmware and its tools log it by, unless the
        // map names it
        for (q, names) in SETPOINT_ALIASES {
            if !to_log.contains_key(*q) {
                for n in *names {
                    if !by_source.contains_key(n) {
                        sources.insert((*n).to_string());
                    }
                }
            }
        }
        Ok(ColumnMap { to_log, sources })
    }

    /// The log column holding quantity `c` in `cols`: the mapped or own name, else for a
    /// setpoint quantity the map does not name, the first of its
    /// [`SETPOINT_ALIASES`] the log has.
    pub fn find<'a>(&self, c: &str, cols: &'a Columns) -> Option<&'a Vec<f64>> {
        if let Some(v) = cols.get(self.source(c)) {
            return Some(v);
        }
        if self.to_log.contains_key(c) {
            return None;
        }
        SETPOINT_ALIASES
            .iter()
            .find(|(q, _)| *q == c)
            .and_then(|(_, names)| names.iter().find_map(|n| cols.get(*n)))
    }

    /// The log column holding quantity `c`.
    pub fn source<'a>(&'a self, c: &'a str) -> &'a str {
        self.to_log.get(c).map_or(c, String::as_str)
    }

    /// The pairs the map was given, quantity to log column.
    pub fn pairs(&self) -> &BTreeMap<String, String> {
        &self.to_log
    }

    /// Whether the log column `name` is read.
    pub fn reads(&self, name: &str) -> bool {
        self.sources.contains(name)
    }

    /// Parses `?map=`: a JSON object (`{"x":"px"}`) or pairs `x:px,y:py`.
    pub fn parse(text: &str) -> Result<ColumnMap, RecordingError> {
        let text = text.trim();
        let pairs: BTreeMap<String, String> = if text.starts_with('{') {
            if let Some(k) = crate::flight::duplicate_key(text.as_bytes()) {
                return Err(err(format!("map.{k}"), "is given more than once"));
            }
            serde_json::from_str(text)
                .map_err(|e| err("map", format!("is not an object of column names: {e}")))?
        } else {
            let mut out = BTreeMap::new();
            for pair in text.split(',').filter(|p| !p.trim().is_empty()) {
                let Some((k, v)) = pair.split_once(':') else {
                    return Err(err(
                        "map",
                        format!("{pair:?} is not name:column (for example x:px)"),
                    ));
                };
                if out
                    .insert(k.trim().to_string(), v.trim().to_string())
                    .is_some()
                {
                    return Err(err(format!("map.{}", k.trim()), "is given more than once"));
                }
            }
            out
        };
        ColumnMap::new(pairs)
    }
}

impl Default for ColumnMap {
    /// Every quantity read from the column of its own name.
    fn default() -> Self {
        ColumnMap {
            to_log: BTreeMap::new(),
            sources: USED_COLUMNS
                .iter()
                .copied()
                .chain(
                    SETPOINT_ALIASES
                        .iter()
                        .flat_map(|(_, names)| names.iter().copied()),
                )
                .map(str::to_string)
                .collect(),
        }
    }
}

/// How a log is read: which column holds what, and in which angle unit.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Which log column holds each quantity.
    pub map: ColumnMap,
    /// The unit of angles and body rates.
    pub angles: AngleUnit,
}

/// Thrust of one Crazyflie 2.0 motor and propeller (N) at a PWM command (0–65535): the
/// quadratic fit of Förster's system identification of the Crazyflie 2.0 (ETH Zürich,
/// 2015), the default vehicle's. A command of 0 is a stopped motor.
pub fn pwm_thrust_n(pwm: f64) -> f64 {
    if pwm <= 0.0 {
        return 0.0;
    }
    (2.130_295e-11 * pwm * pwm + 1.032_633e-6 * pwm + 5.484_560e-4).max(0.0)
}

/// One recorded sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Sample {
    pub(crate) t: f64,
    pub(crate) p: Vec3,
    pub(crate) v: Option<Vec3>,
    pub(crate) a: Option<Vec3>,
    /// `[x, y, z, w]`, normalised.
    pub(crate) q: Option<[f64; 4]>,
    /// Radians.
    pub(crate) rpy: Option<[f64; 3]>,
    /// Radians per second.
    pub(crate) rates: Option<[f64; 3]>,
    /// Rotor speeds (rad/s).
    pub(crate) rotors: Option<[f64; 4]>,
    /// Thrust of each rotor (N), from motor commands.
    pub(crate) motor_thrust: Option<[f64; 4]>,
    /// Collective thrust (N).
    pub(crate) thrust: Option<f64>,
    /// Battery voltage (V).
    pub(crate) vbat: Option<f64>,
    /// The setpoint the vehicle's controller was given (m), and its yaw (rad) if logged.
    pub(crate) sp: Option<(Vec3, Option<f64>)>,
}

/// A recording, checked: times strictly increasing, every value finite and within
/// physical bounds, quaternions of unit norm.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    pub(crate) samples: Vec<Sample>,
}

/// The largest magnitude a column of each kind may hold: far beyond any flight, small
/// enough that differences and squares stay finite.
fn bound_of(c: &str) -> (f64, f64) {
    match c {
        "t" => (-1e10, 1e10),
        "x" | "y" | "z" => (-1e4, 1e4),
        "vx" | "vy" | "vz" => (-1e3, 1e3),
        "ax" | "ay" | "az" => (-1e4, 1e4),
        "qx" | "qy" | "qz" | "qw" => (-2.0, 2.0),
        "roll" | "pitch" | "yaw" => (-1e3, 1e3),
        "p" | "q" | "r" => (-1e4, 1e4),
        "w1" | "w2" | "w3" | "w4" => (0.0, 1e5),
        "thrust" => (0.0, 1e4),
        "m1" | "m2" | "m3" | "m4" => (0.0, 65535.0),
        "battery_voltage_v" => (0.0, 100.0),
        "sp_x" | "sp_y" | "sp_z" => (-1e4, 1e4),
        "sp_yaw" => (-1e5, 1e5),
        _ => (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// The named quantities of one group, when the log has all of them; a group given in
/// part is an error naming the first missing column.
fn group<'a, const N: usize>(
    cols: &'a BTreeMap<&'static str, &'a [f64]>,
    names: [&'static str; N],
    layout: Layout,
    map: &ColumnMap,
) -> Result<Option<[&'a [f64]; N]>, RecordingError> {
    let present = names.iter().filter(|n| cols.contains_key(*n)).count();
    if present == 0 {
        return Ok(None);
    }
    if let Some(missing) = names.iter().find(|n| !cols.contains_key(*n)) {
        let given = names.iter().find(|n| cols.contains_key(*n)).copied();
        return Err(err(
            layout.name(map.source(missing), None),
            format!(
                "is missing: the log has {} but not all of {}",
                given.map_or(String::new(), |g| map.source(g).to_string()),
                names.map(|n| map.source(n)).join(", ")
            ),
        ));
    }
    Ok(Some(names.map(|n| cols[n])))
}

impl Recording {
    /// Checks the log's columns (`t`, `x`, `y`, `z` at least; the groups `vx, vy, vz`,
    /// `ax, ay, az`, `qw, qx, qy, qz` or `roll, pitch, yaw`, `p, q, r`, `w1`..`w4`,
    /// `m1`..`m4`, and `thrust` and `battery_voltage_v`, each whole when present, found
    /// through `opts.map`) and builds the recording.
    pub fn new(
        cols: &Columns,
        layout: Layout,
        opts: &ReadOptions,
    ) -> Result<Recording, RecordingError> {
        let map = &opts.map;
        let name = |c: &str, row: Option<usize>| layout.name(map.source(c), row);
        let mut by_name: BTreeMap<&'static str, &[f64]> = BTreeMap::new();
        for c in USED_COLUMNS {
            if let Some(v) = map.find(c, cols) {
                by_name.insert(c, v);
            }
        }
        for c in ["t", "x", "y", "z"] {
            if !by_name.contains_key(c) {
                return Err(err(
                    name(c, None),
                    "is required: a recording has t, x, y and z at least",
                ));
            }
        }
        let n = by_name["t"].len();
        for (c, v) in &by_name {
            if v.len() != n {
                return Err(err(
                    name(c, None),
                    format!("has {} values, {} has {n}", v.len(), map.source("t")),
                ));
            }
            let (lo, hi) = bound_of(c);
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(err(name(c, Some(i)), "is not a finite number"));
            }
            if let Some(i) = v.iter().position(|x| !(lo..=hi).contains(x)) {
                return Err(err(
                    name(c, Some(i)),
                    format!("{} is outside [{lo:e}, {hi:e}]", v[i]),
                ));
            }
        }
        if n < 2 {
            return Err(err(name("t", None), "a recording needs at least 2 samples"));
        }
        if n > MAX_SAMPLES {
            return Err(err(
                name("t", None),
                format!("more than {MAX_SAMPLES} samples"),
            ));
        }
        let t = by_name["t"];
        if let Some(i) = (1..n).find(|&i| t[i] <= t[i - 1]) {
            return Err(err(
                name("t", Some(i)),
                format!(
                    "times must increase: {} follows {}{}",
                    t[i],
                    t[i - 1],
                    if t[i] == t[i - 1] {
                        " (a duplicate)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let span = t[n - 1] - t[0];
        if span > MAX_DURATION_S {
            return Err(err(
                name("t", None),
                format!("the recording spans {span:.1} s, more than {MAX_DURATION_S} s"),
            ));
        }
        if (n - 1) as f64 / span > MAX_RATE_HZ * 1.01 {
            return Err(err(
                name("t", None),
                format!(
                    "{n} samples in {span:.3} s is more than {MAX_RATE_HZ} Hz; downsample the log"
                ),
            ));
        }
        let angle = match opts.angles {
            AngleUnit::Rad => 1.0,
            AngleUnit::Deg => std::f64::consts::PI / 180.0,
        };
        let one = |c: &'static str| by_name.get(c).copied();
        let pos = [by_name["x"], by_name["y"], by_name["z"]];
        let vel = group(&by_name, ["vx", "vy", "vz"], layout, map)?;
        let acc = group(&by_name, ["ax", "ay", "az"], layout, map)?;
        let quat = group(&by_name, ["qx", "qy", "qz", "qw"], layout, map)?;
        let rpy = group(&by_name, ["roll", "pitch", "yaw"], layout, map)?;
        let rates = group(&by_name, ["p", "q", "r"], layout, map)?;
        let rotors = group(&by_name, ["w1", "w2", "w3", "w4"], layout, map)?;
        let motors = group(&by_name, ["m1", "m2", "m3", "m4"], layout, map)?;
        let (thrust, vbat) = (one("thrust"), one("battery_voltage_v"));
        let setpoint = group(&by_name, ["sp_x", "sp_y", "sp_z"], layout, map)?;
        let sp_yaw = one("sp_yaw");
        if sp_yaw.is_some() && setpoint.is_none() {
            return Err(err(
                name("sp_x", None),
                "is missing: the log has the setpoint's yaw but not its position \
                 (sp_x, sp_y, sp_z)",
            ));
        }
        let v3 = |g: &[&[f64]; 3], i: usize| Vec3::new(g[0][i], g[1][i], g[2][i]);
        let mut samples = Vec::with_capacity(n);
        for i in 0..n {
            let q = match &quat {
                Some(g) => {
                    let q = [g[0][i], g[1][i], g[2][i], g[3][i]];
                    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
                    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                        return Err(err(
                            name("qw", Some(i)),
                            format!(
                                "the quaternion ({}, {}, {}, {}) has norm {norm}, not 1",
                                q[3], q[0], q[1], q[2]
                            ),
                        ));
                    }
                    Some(q.map(|c| c / norm))
                }
                None => None,
            };
            samples.push(Sample {
                t: t[i],
                p: v3(&pos, i),
                v: vel.as_ref().map(|g| v3(g, i)),
                a: acc.as_ref().map(|g| v3(g, i)),
                q,
                rpy: rpy
                    .as_ref()
                    .map(|g| [g[0][i] * angle, g[1][i] * angle, g[2][i] * angle]),
                rates: rates
                    .as_ref()
                    .map(|g| [g[0][i] * angle, g[1][i] * angle, g[2][i] * angle]),
                rotors: rotors
                    .as_ref()
                    .map(|g| [g[0][i], g[1][i], g[2][i], g[3][i]]),
                motor_thrust: motors.as_ref().map(|g| {
                    [
                        pwm_thrust_n(g[0][i]),
                        pwm_thrust_n(g[1][i]),
                        pwm_thrust_n(g[2][i]),
                        pwm_thrust_n(g[3][i]),
                    ]
                }),
                thrust: thrust.map(|c| c[i]),
                vbat: vbat.map(|c| c[i]),
                sp: setpoint
                    .as_ref()
                    .map(|g| (v3(g, i), sp_yaw.map(|y| y[i].to_radians()))),
            });
        }
        Ok(Recording { samples })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the log holds the setpoint its vehicle was given (`sp_x, sp_y, sp_z`).
    pub fn has_setpoints(&self) -> bool {
        self.samples.iter().any(|s| s.sp.is_some())
    }

    /// Always false: a recording has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// `[x, y, z, w]` of roll, pitch, yaw (Z-Y-X).
pub(crate) fn quat_of_rpy([r, p, y]: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * r).sin_cos();
    let (sp, cp) = (0.5 * p).sin_cos();
    let (sy, cy) = (0.5 * y).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

/// Roll, pitch, yaw (Z-Y-X) of `[x, y, z, w]`.
pub(crate) fn rpy_of_quat([x, y, z, w]: [f64; 4]) -> [f64; 3] {
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}
