//! The Crazyflie SD-card log: the binary file the firmware's micro SD card deck
//! (`usddeck.c`) writes, read as the Crazyflie project's own decoder (`cfusdlog.py`)
//! reads it, into named columns of one event type on one time base.
//!
//! The layout, little-endian throughout:
//!
//! - byte 0 is `0xBC`; bytes 1–2 the version (1 or 2); bytes 3–4 the number of event
//!   types;
//! - each event type: its id (u16; the fixed-frequency event's is `0xFFFF`), its name
//!   (NUL-terminated), the number of its variables (u16), then each variable as
//!   `group.name(c)`, NUL-terminated, where `c` is its type code: `B b H h I i` for
//!   unsigned and signed 8-, 16- and 32-bit integers, `f` a float32, `e` a float16;
//! - then events up to the last four bytes, each an id (u16), a timestamp (version 1:
//!   u32 milliseconds; version 2: u64 microseconds) and its variables' values packed in
//!   the order the header declares them;
//! - the last four bytes: the CRC-32 (IEEE 802.3, as zlib computes it) of all before.
//!
//! A log is checked end to end before any value is kept (one pass that stores nothing
//! but a count per event type), then only the chosen event's wanted variables are read.
//! Every structural error names the byte it is found at, as `bytes[1234]`.

use super::{
    AngleUnit, ColumnMap, Columns, MAX_DURATION_S, MAX_SAMPLES, ReadOptions, RecordingError, err,
};
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// The first byte of every SD-card log.
pub const USD_MAGIC: u8 = 0xBC;
/// The name the firmware gives the event it logs at a fixed rate.
pub const FIXED_FREQUENCY_EVENT: &str = "fixedFrequency";
/// Longest header (the bytes before the first event). The firmware declares at most 20
/// event types of at most 20 variables each, a few kilobytes.
pub const MAX_USD_HEADER_BYTES: usize = 64 * 1024;
/// Most variables one event type may declare.
pub const MAX_USD_VARIABLES: usize = 1024;

/// The controller's target, kept in the columns under the firmware's names (not read as
/// any of quadflight's quantities) for the parts that read a setpoint.
pub const SETPOINT_VARIABLES: &[&str] = &[
    "ctrltarget.x",
    "ctrltarget.y",
    "ctrltarget.z",
    "ctrltarget.vx",
    "ctrltarget.vy",
    "ctrltarget.vz",
    "ctrltarget.ax",
    "ctrltarget.ay",
    "ctrltarget.az",
    "ctrltarget.roll",
    "ctrltarget.pitch",
    "ctrltarget.yaw",
];

/// The firmware's pitch variables in its legacy body frame, where pitch is inverted (a
/// nose-up attitude has a positive logged pitch): read as `pitch`, they are negated into
/// the Z-Y-X convention quadflight's angles follow.
pub const LEGACY_PITCH_VARIABLES: &[&str] = &[
    "stabilizer.pitch",
    "stateEstimate.pitch",
    "ctrltarget.pitch",
];

/// The type of a logged variable, by its code in the header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    /// `B`: unsigned 8-bit integer.
    U8,
    /// `b`: signed 8-bit integer.
    I8,
    /// `H`: unsigned 16-bit integer.
    U16,
    /// `h`: signed 16-bit integer.
    I16,
    /// `I`: unsigned 32-bit integer.
    U32,
    /// `i`: signed 32-bit integer.
    I32,
    /// `f`: IEEE 754 single precision.
    F32,
    /// `e`: IEEE 754 half precision (event payloads only).
    F16,
}

impl VarType {
    /// The type of a header's type code, if it is one the firmware writes.
    pub fn from_code(code: u8) -> Option<VarType> {
        Some(match code {
            b'B' => VarType::U8,
            b'b' => VarType::I8,
            b'H' => VarType::U16,
            b'h' => VarType::I16,
            b'I' => VarType::U32,
            b'i' => VarType::I32,
            b'f' => VarType::F32,
            b'e' => VarType::F16,
            _ => return None,
        })
    }

    /// The header's type code.
    pub fn code(self) -> u8 {
        match self {
            VarType::U8 => b'B',
            VarType::I8 => b'b',
            VarType::U16 => b'H',
            VarType::I16 => b'h',
            VarType::U32 => b'I',
            VarType::I32 => b'i',
            VarType::F32 => b'f',
            VarType::F16 => b'e',
        }
    }

    /// Bytes one value takes in an event.
    pub fn size(self) -> usize {
        match self {
            VarType::U8 | VarType::I8 => 1,
            VarType::U16 | VarType::I16 | VarType::F16 => 2,
            VarType::U32 | VarType::I32 | VarType::F32 => 4,
        }
    }

    /// The value of `b` (exactly [`VarType::size`] bytes).
    fn value(self, b: &[u8]) -> f64 {
        let two = || [b[0], b[1]];
        let four = || [b[0], b[1], b[2], b[3]];
        match self {
            VarType::U8 => f64::from(b[0]),
            VarType::I8 => f64::from(b[0] as i8),
            VarType::U16 => f64::from(u16::from_le_bytes(two())),
            VarType::I16 => f64::from(i16::from_le_bytes(two())),
            VarType::F16 => f16_value(u16::from_le_bytes(two())),
            VarType::U32 => f64::from(u32::from_le_bytes(four())),
            VarType::I32 => f64::from(i32::from_le_bytes(four())),
            VarType::F32 => f64::from(f32::from_le_bytes(four())),
        }
    }
}

/// The value of an IEEE 754 half-precision number.
fn f16_value(h: u16) -> f64 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f64::from(h & 0x3ff);
    sign * match exp {
        0 => frac * 2f64.powi(-24),
        31 if frac == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        _ => (1.0 + frac / 1024.0) * 2f64.powi(exp - 15),
    }
}

/// The CRC-32 of IEEE 802.3 (reflected, polynomial 0x04C11DB7), as zlib computes it and
/// the firmware appends it.
pub fn crc32(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    !bytes.iter().fold(!0u32, |c, &b| {
        TABLE[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8)
    })
}

/// An error at byte `offset` of the log.
fn at(offset: usize, message: impl Into<String>) -> RecordingError {
    err(format!("bytes[{offset}]"), message)
}

/// One variable an event type logs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Variable {
    /// Its name, `group.name` as the firmware's log table has it (`stateEstimate.x`).
    pub name: String,
    /// Its type.
    pub kind: VarType,
}

/// One event type of a log, as its header declares it, and how often the log has it.
#[derive(Clone, Debug, PartialEq)]
pub struct EventType {
    /// Its id (`0xFFFF` for the fixed-frequency event).
    pub id: u16,
    /// Its name (`fixedFrequency`, or an event trigger's).
    pub name: String,
    /// Its variables, in the order their values follow each timestamp.
    pub variables: Vec<Variable>,
    /// How many times the log has it.
    pub samples: usize,
    /// The byte its declaration starts at.
    pub declared_at: usize,
    /// Bytes of its values in one event.
    value_bytes: usize,
    /// Where the sample past [`MAX_SAMPLES`] starts.
    over_count_at: Option<usize>,
    /// Where the first sample more than [`MAX_DURATION_S`] after the first starts, and
    /// how long after it is.
    over_duration_at: Option<(usize, f64)>,
}

impl EventType {
    /// Whether it logs the variable `name`.
    pub fn logs(&self, name: &str) -> bool {
        self.variables.iter().any(|v| v.name == name)
    }
}

/// A log whose structure is checked end to end: its header byte, version, CRC, event
/// types and every event, each whole and of a declared type.
#[derive(Clone, Debug)]
pub struct UsdLog<'a> {
    bytes: &'a [u8],
    /// The format's version: 1 (timestamps in milliseconds) or 2 (microseconds).
    pub version: u16,
    /// The event types, in the header's order.
    pub events: Vec<EventType>,
    /// The index in `events` of each id.
    by_id: HashMap<u16, usize>,
    /// The byte the first event starts at.
    body: usize,
}

/// What the checking pass counts of one event type.
#[derive(Clone, Copy, Debug, Default)]
struct Tally {
    samples: usize,
    over_count_at: Option<usize>,
    over_duration_at: Option<(usize, f64)>,
    first_t: Option<f64>,
}

/// Reading the header: every read is bounded by the header's limit and the CRC.
struct Header<'a> {
    bytes: &'a [u8],
    at: usize,
    /// Where reading must stop: the CRC, or the header's limit when that comes first.
    end: usize,
}

impl<'a> Header<'a> {
    fn cut(&self, what: &str) -> RecordingError {
        if self.end < self.bytes.len() - 4 {
            at(
                self.at,
                format!("the header is longer than {MAX_USD_HEADER_BYTES} bytes (at {what})"),
            )
        } else {
            at(
                self.at,
                format!("the log ends inside its header, at {what} (before the CRC)"),
            )
        }
    }

    fn u16(&mut self, what: &str) -> Result<u16, RecordingError> {
        if self.end - self.at < 2 {
            return Err(self.cut(what));
        }
        let v = u16::from_le_bytes([self.bytes[self.at], self.bytes[self.at + 1]]);
        self.at += 2;
        Ok(v)
    }

    /// A NUL-terminated UTF-8 string and the byte it starts at.
    fn text(&mut self, what: &str) -> Result<(&'a str, usize), RecordingError> {
        let start = self.at;
        let Some(len) = self.bytes[start..self.end].iter().position(|&b| b == 0) else {
            return Err(self.cut(what));
        };
        let s = std::str::from_utf8(&self.bytes[start..start + len])
            .map_err(|_| at(start, format!("{what} is not UTF-8 text")))?;
        self.at = start + len + 1;
        Ok((s, start))
    }
}

impl<'a> UsdLog<'a> {
    /// Checks a log: its header byte, version, CRC, header and every event, and counts
    /// each event type's samples. Nothing but the counts is kept.
    pub fn parse(bytes: &'a [u8]) -> Result<UsdLog<'a>, RecordingError> {
        match bytes.first() {
            None => {
                return Err(at(
                    0,
                    "the log is empty; an SD-card log begins with the byte 0xBC",
                ));
            }
            Some(&b) if b != USD_MAGIC => {
                return Err(at(
                    0,
                    format!(
                        "the header byte is 0x{b:02X}, not 0xBC: this is not a Crazyflie \
                         SD-card log"
                    ),
                ));
            }
            Some(_) => {}
        }
        // header byte, version, event count and CRC
        if bytes.len() < 9 {
            return Err(at(
                bytes.len(),
                format!(
                    "the log ends after {} bytes; its header byte, version, number of event \
                     types and CRC take 9",
                    bytes.len()
                ),
            ));
        }
        let version = u16::from_le_bytes([bytes[1], bytes[2]]);
        if version != 1 && version != 2 {
            return Err(at(
                1,
                format!("version {version} is not one this reader knows (1 or 2)"),
            ));
        }
        let count = u16::from_le_bytes([bytes[3], bytes[4]]);
        if count == 0 {
            return Err(at(3, "the log declares no event types"));
        }
        let crc_at = bytes.len() - 4;
        let stored = u32::from_le_bytes([
            bytes[crc_at],
            bytes[crc_at + 1],
            bytes[crc_at + 2],
            bytes[crc_at + 3],
        ]);
        let computed = crc32(&bytes[..crc_at]);
        if stored != computed {
            return Err(at(
                crc_at,
                format!(
                    "the CRC-32 is 0x{stored:08X} but the log's bytes give 0x{computed:08X}: \
                     the file is damaged or was cut short (the firmware writes the CRC when \
                     logging stops)"
                ),
            ));
        }
        let mut h = Header {
            bytes,
            at: 5,
            end: crc_at.min(MAX_USD_HEADER_BYTES),
        };
        let mut events: Vec<EventType> = Vec::new();
        let mut by_id: HashMap<u16, usize> = HashMap::new();
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        for _ in 0..count {
            let declared_at = h.at;
            let id = h.u16("an event type's id")?;
            if let Some(&first) = by_id.get(&id) {
                return Err(at(
                    declared_at,
                    format!(
                        "the event id {id} is declared twice (first at byte {})",
                        events[first].declared_at
                    ),
                ));
            }
            let (name, name_at) = h.text("an event type's name")?;
            if name.is_empty() {
                return Err(at(name_at, "an event type's name is empty"));
            }
            if let Some(&first) = by_name.get(name) {
                return Err(at(
                    name_at,
                    format!(
                        "the event name {name:?} is declared twice (first at byte {})",
                        events[first].declared_at
                    ),
                ));
            }
            let n_at = h.at;
            let n = usize::from(h.u16("an event type's number of variables")?);
            if n > MAX_USD_VARIABLES {
                return Err(at(
                    n_at,
                    format!(
                        "the event {name:?} declares {n} variables, more than \
                         {MAX_USD_VARIABLES}"
                    ),
                ));
            }
            let mut variables: Vec<Variable> = Vec::with_capacity(n);
            let mut seen: BTreeSet<&str> = BTreeSet::new();
            for _ in 0..n {
                let (desc, desc_at) = h.text("a variable")?;
                let b = desc.as_bytes();
                let k = b.len();
                if k < 4 || b[k - 3] != b'(' || b[k - 1] != b')' {
                    return Err(at(
                        desc_at,
                        format!(
                            "the variable {desc:?} of the event {name:?} is not written \
                             name(type), as stateEstimate.x(f)"
                        ),
                    ));
                }
                let var = &desc[..k - 3];
                let Some(kind) = VarType::from_code(b[k - 2]) else {
                    return Err(at(
                        desc_at + k - 2,
                        format!(
                            "unknown type code {:?} of the variable {var:?}; the firmware \
                             writes B, b, H, h, I, i, f or e",
                            char::from(b[k - 2])
                        ),
                    ));
                };
                if var == "t" {
                    return Err(at(
                        desc_at,
                        "a variable named t would hide the timestamps, which are read as t",
                    ));
                }
                if !seen.insert(var) {
                    return Err(at(
                        desc_at,
                        format!("the event {name:?} declares the variable {var:?} twice"),
                    ));
                }
                variables.push(Variable {
                    name: var.to_string(),
                    kind,
                });
            }
            by_id.insert(id, events.len());
            by_name.insert(name, events.len());
            events.push(EventType {
                id,
                name: name.to_string(),
                value_bytes: variables.iter().map(|v| v.kind.size()).sum(),
                variables,
                samples: 0,
                declared_at,
                over_count_at: None,
                over_duration_at: None,
            });
        }
        let mut log = UsdLog {
            bytes,
            version,
            events,
            by_id,
            body: h.at,
        };
        let mut tallies = vec![Tally::default(); log.events.len()];
        for r in log.records() {
            let (offset, k, t, _) = r?;
            let tally = &mut tallies[k];
            tally.samples += 1;
            if tally.samples == MAX_SAMPLES + 1 {
                tally.over_count_at = Some(offset);
            }
            let t0 = *tally.first_t.get_or_insert(t);
            if tally.over_duration_at.is_none() && t - t0 > MAX_DURATION_S {
                tally.over_duration_at = Some((offset, t - t0));
            }
        }
        for (e, tally) in log.events.iter_mut().zip(tallies) {
            e.samples = tally.samples;
            e.over_count_at = tally.over_count_at;
            e.over_duration_at = tally.over_duration_at;
        }
        Ok(log)
    }

    /// Every event of the body in order: the byte it starts at, the index of its type,
    /// its time (s) and its values' bytes.
    fn records(
        &self,
    ) -> impl Iterator<Item = Result<(usize, usize, f64, &'a [u8]), RecordingError>> {
        let bytes = self.bytes;
        let end = bytes.len() - 4;
        let stamp = if self.version == 1 { 4 } else { 8 };
        let mut offset = self.body;
        std::iter::from_fn(move || {
            if offset >= end {
                return None;
            }
            let start = offset;
            if end - start < 2 {
                offset = end;
                return Some(Err(at(
                    start,
                    "an event is cut short: 1 byte remains before the CRC, an event's id \
                     takes 2",
                )));
            }
            let id = u16::from_le_bytes([bytes[start], bytes[start + 1]]);
            let Some(&k) = self.by_id.get(&id) else {
                offset = end;
                let declared: Vec<String> = self
                    .events
                    .iter()
                    .map(|e| format!("{} ({:?})", e.id, e.name))
                    .collect();
                return Some(Err(at(
                    start,
                    format!(
                        "the event id {id} is not declared in the header (it declares {})",
                        declared.join(", ")
                    ),
                )));
            };
            let ev = &self.events[k];
            let need = 2 + stamp + ev.value_bytes;
            if end - start < need {
                offset = end;
                return Some(Err(at(
                    start,
                    format!(
                        "the event {:?} starting here is cut short: it takes {need} bytes, \
                         {} remain before the CRC",
                        ev.name,
                        end - start
                    ),
                )));
            }
            let s = &bytes[start + 2..start + 2 + stamp];
            let t = if stamp == 4 {
                f64::from(u32::from_le_bytes([s[0], s[1], s[2], s[3]])) / 1e3
            } else {
                u64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]) as f64 / 1e6
            };
            offset = start + need;
            Some(Ok((start, k, t, &bytes[start + 2 + stamp..offset])))
        })
    }

    /// The event type named `name`.
    pub fn event(&self, name: &str) -> Result<&EventType, RecordingError> {
        self.events.iter().find(|e| e.name == name).ok_or_else(|| {
            err(
                "event",
                format!(
                    "the log has no event type {name:?}; it has {}",
                    self.summary()
                ),
            )
        })
    }

    /// The event types with their sample counts, for messages.
    fn summary(&self) -> String {
        self.events
            .iter()
            .map(|e| format!("{:?} ({} samples)", e.name, e.samples))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The samples of `event` as columns: `t` (s) and each variable `keep` accepts,
    /// under its name. Refuses an event of more than [`MAX_SAMPLES`] samples or spanning
    /// more than [`MAX_DURATION_S`], naming the byte of the first sample past the limit.
    pub fn columns(
        &self,
        event: &EventType,
        keep: impl Fn(&str) -> bool,
    ) -> Result<Columns, RecordingError> {
        if let Some(offset) = event.over_count_at {
            return Err(at(
                offset,
                format!(
                    "the event {:?} has {} samples, more than {MAX_SAMPLES}; this is the \
                     first past the limit",
                    event.name, event.samples
                ),
            ));
        }
        if let Some((offset, dt)) = event.over_duration_at {
            return Err(at(
                offset,
                format!(
                    "this sample of the event {:?} is {dt:.1} s after its first, more than \
                     {MAX_DURATION_S} s",
                    event.name
                ),
            ));
        }
        let k = self
            .events
            .iter()
            .position(|e| e.id == event.id)
            .ok_or_else(|| err("event", format!("{:?} is not this log's", event.name)))?;
        // each kept variable: its column's index, where its value lies in an event, its type
        let mut kept: Vec<(usize, usize, VarType)> = Vec::new();
        let mut names: Vec<String> = vec!["t".to_string()];
        let mut pos = 0usize;
        for v in &event.variables {
            if keep(&v.name) {
                kept.push((names.len(), pos, v.kind));
                names.push(v.name.clone());
            }
            pos += v.kind.size();
        }
        let mut cols: Vec<Vec<f64>> = vec![Vec::with_capacity(event.samples); names.len()];
        for r in self.records() {
            let (_, j, t, values) = r?;
            if j != k {
                continue;
            }
            cols[0].push(t);
            for &(c, p, kind) in &kept {
                cols[c].push(kind.value(&values[p..p + kind.size()]));
            }
        }
        Ok(names.into_iter().zip(cols).collect())
    }
}

/// Where the firmware logs each of quadflight's quantities: for each group, its
/// alternatives in order of preference, each whole or not at all.
const DEFAULT_SOURCES: &[(&[&str], &[&[&str]])] = &[
    (
        &["x", "y", "z"],
        &[
            &["stateEstimate.x", "stateEstimate.y", "stateEstimate.z"],
            &["locSrv.x", "locSrv.y", "locSrv.z"],
        ],
    ),
    (
        &["vx", "vy", "vz"],
        &[&["stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz"]],
    ),
    (
        &["qx", "qy", "qz", "qw"],
        &[&[
            "stateEstimate.qx",
            "stateEstimate.qy",
            "stateEstimate.qz",
            "stateEstimate.qw",
        ]],
    ),
    (
        &["roll", "pitch", "yaw"],
        &[
            &["stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw"],
            &[
                "stateEstimate.roll",
                "stateEstimate.pitch",
                "stateEstimate.yaw",
            ],
        ],
    ),
    (
        &["m1", "m2", "m3", "m4"],
        &[&["motor.m1", "motor.m2", "motor.m3", "motor.m4"]],
    ),
    (&["battery_voltage_v"], &[&["pm.vbat"]]),
    (
        &["sp_x", "sp_y", "sp_z"],
        &[&["ctrltarget.x", "ctrltarget.y", "ctrltarget.z"]],
    ),
    (&["sp_yaw"], &[&["ctrltarget.yaw"]]),
];

/// The column map of an event of the SD-card log: each group read from the first of its
/// firmware variables the event logs whole, attitude from the quaternion when there is
/// one, else from roll, pitch, yaw; then `user`'s pairs over those, quantity by
/// quantity. A user who names any of `roll, pitch, yaw` gets no default quaternion, and
/// one who names any of `qx..qw` no default angles, so the attitude is read as named.
pub fn usd_map(event: &EventType, user: Option<&ColumnMap>) -> Result<ColumnMap, RecordingError> {
    let named = |q: &str| user.is_some_and(|m| m.pairs().contains_key(q));
    let user_rpy = ["roll", "pitch", "yaw"].iter().any(|q| named(q));
    let user_quat = ["qx", "qy", "qz", "qw"].iter().any(|q| named(q));
    let mut pairs: BTreeMap<String, String> = BTreeMap::new();
    let mut quaternion = false;
    for (quantities, alternatives) in DEFAULT_SOURCES {
        let is_quat = quantities[0] == "qx";
        let is_rpy = quantities[0] == "roll";
        if (is_quat && user_rpy) || (is_rpy && (user_quat || quaternion)) {
            continue;
        }
        if let Some(alt) = alternatives
            .iter()
            .find(|alt| alt.iter().all(|v| event.logs(v)))
        {
            for (q, v) in quantities.iter().zip(alt.iter()) {
                pairs.insert(q.to_string(), v.to_string());
            }
            quaternion |= is_quat;
        }
    }
    if let Some(m) = user {
        // a variable the user reads as another quantity is no longer the setpoint's
        // default (the target read as the position, say); other defaults stay, so a
        // variable read twice is still refused
        let taken: BTreeSet<&String> = m.pairs().values().collect();
        pairs.retain(|q, v| !q.starts_with("sp_") || !taken.contains(v));
        // the setpoint is read whole or not at all
        if !["sp_x", "sp_y", "sp_z"]
            .iter()
            .all(|q| pairs.contains_key(*q))
        {
            pairs.retain(|q, _| !q.starts_with("sp_") || m.pairs().contains_key(q));
        }
        for (q, v) in m.pairs() {
            pairs.insert(q.clone(), v.clone());
        }
    }
    ColumnMap::new(pairs)
}

/// Whether `event` logs a position under `map`.
fn has_position(event: &EventType, map: &ColumnMap) -> bool {
    ["x", "y", "z"].iter().all(|q| event.logs(map.source(q)))
}

/// How an SD-card log is read for a recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UsdOptions {
    /// The event type whose samples are read. Without it, the one with the most samples
    /// among those that log a position (the first in the header on a tie).
    pub event: Option<String>,
    /// The user's column map, over the default one ([`usd_map`]).
    pub map: Option<ColumnMap>,
    /// The unit of angles and body rates; degrees, the firmware's, by default.
    pub angles: Option<AngleUnit>,
}

/// An SD-card log read for a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct UsdRecording {
    /// The format's version.
    pub version: u16,
    /// The event type read.
    pub event: String,
    /// `t` (s, the firmware's clock since start-up), the variables the map reads and
    /// the controller's target ([`SETPOINT_VARIABLES`]), under their names in the log.
    pub columns: Columns,
    /// How a recording reads the columns.
    pub opts: ReadOptions,
}

/// Reads an SD-card log for a recording: checks it, picks the event type, maps
/// quadflight's quantities to its variables and decodes the samples. A pitch read from
/// one of [`LEGACY_PITCH_VARIABLES`] is negated into the Z-Y-X convention.
pub fn read_usd(bytes: &[u8], opts: &UsdOptions) -> Result<UsdRecording, RecordingError> {
    let log = UsdLog::parse(bytes)?;
    let user = opts.map.as_ref();
    let (event, map) = match &opts.event {
        Some(name) => {
            let e = log.event(name)?;
            (e, usd_map(e, user)?)
        }
        None => {
            let mut best: Option<(&EventType, ColumnMap)> = None;
            for e in &log.events {
                let map = usd_map(e, user)?;
                if has_position(e, &map) && best.as_ref().is_none_or(|(b, _)| e.samples > b.samples)
                {
                    best = Some((e, map));
                }
            }
            best.ok_or_else(|| {
                err(
                    "event",
                    format!(
                        "no event type logs a position (stateEstimate.x, y, z or locSrv.x, \
                         y, z, or the columns ?map= names): the log has {}; name the event \
                         with ?event= and its position with ?map=x:...,y:...,z:...",
                        log.summary()
                    ),
                )
            })?
        }
    };
    for q in ["x", "y", "z"] {
        let v = map.source(q);
        if !event.logs(v) {
            let listed: Vec<&str> = event
                .variables
                .iter()
                .take(24)
                .map(|v| v.name.as_str())
                .collect();
            return Err(err(
                q,
                format!(
                    "is required: the event {:?} logs no {v} (it logs {}{}); log \
                     stateEstimate.x, y, z or locSrv.x, y, z, or name its position with \
                     ?map=x:...,y:...,z:...",
                    event.name,
                    if listed.is_empty() {
                        "nothing but its timestamps".to_string()
                    } else {
                        listed.join(", ")
                    },
                    if event.variables.len() > listed.len() {
                        ", …"
                    } else {
                        ""
                    }
                ),
            ));
        }
    }
    let mut columns = log.columns(event, |v| map.reads(v) || SETPOINT_VARIABLES.contains(&v))?;
    let pitch = map.source("pitch");
    if LEGACY_PITCH_VARIABLES.contains(&pitch)
        && let Some(c) = columns.get_mut(pitch)
    {
        for v in c.iter_mut() {
            *v = -*v;
        }
    }
    Ok(UsdRecording {
        version: log.version,
        event: event.name.clone(),
        columns,
        opts: ReadOptions {
            map,
            angles: opts.angles.unwrap_or(AngleUnit::Deg),
        },
    })
}
