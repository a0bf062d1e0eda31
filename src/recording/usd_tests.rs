//! The SD-card log reader, on logs built byte by byte: by Python's `struct` and `zlib`
//! (a fixture), and by a small encoder written here from the format's description.

use super::usd::*;
use super::{AngleUnit, ColumnMap, Columns, Layout, MAX_SAMPLES, Recording, quat_of_rpy};
use proptest::prelude::*;

/// A log of two event types written with Python's `struct.pack('<...')` and
/// `zlib.crc32`: a fixed-frequency event (three position floats, `pm.vbat` float,
/// `motor.m1` u16, `radio.rssi` u8) at 1.000 s and 1.010 s, and an event trigger
/// `estTDOA` (u8, float16, i16) at 1.004 s, version 2.
const PYTHON_LOG: &str = concat!(
    "bc02000200ffff66697865644672657175656e63790006007374617465457374",
    "696d6174652e78286629007374617465457374696d6174652e79286629007374",
    "617465457374696d6174652e7a28662900706d2e76626174286629006d6f746f",
    "722e6d3128482900726164696f2e7273736928422900070065737454444f4100",
    "03006964412842290064697374616e6365446966662865290073746444657628",
    "682900ffff40420f00000000000000003f0000a0bf0000803f00007040409cc8",
    "0700e0510f0000000000030036f4ffffff50690f00000000000000003f000080",
    "bf0000c03f0000604028a0c72c711588",
);

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The bits of a float16 holding `v` (a value it holds exactly).
fn half_bits(v: f64) -> u16 {
    let sign = if v.is_sign_negative() { 0x8000 } else { 0 };
    let a = v.abs();
    if a == 0.0 {
        return sign;
    }
    if a.is_infinite() {
        return sign | 0x7c00;
    }
    if a < 2f64.powi(-14) {
        return sign | (a / 2f64.powi(-24)) as u16;
    }
    let e = a.log2().floor() as i32;
    let m = ((a / 2f64.powi(e) - 1.0) * 1024.0).round() as u16;
    sign | (((e + 15) as u16) << 10) | m
}

/// A value as the firmware packs a variable of type `code`.
fn pack(code: u8, v: f64, out: &mut Vec<u8>) {
    match code {
        b'B' => out.push(v as u8),
        b'b' => out.push((v as i8) as u8),
        b'H' => out.extend((v as u16).to_le_bytes()),
        b'h' => out.extend((v as i16).to_le_bytes()),
        b'I' => out.extend((v as u32).to_le_bytes()),
        b'i' => out.extend((v as i32).to_le_bytes()),
        b'f' => out.extend((v as f32).to_le_bytes()),
        b'e' => out.extend(half_bits(v).to_le_bytes()),
        _ => panic!("no such code"),
    }
}

/// An event type as the encoder is given it: id, name, variables with their type codes.
type Declaration<'a> = (u16, &'a str, &'a [(&'a str, u8)]);

/// An SD-card log being written: its header from the event types, then events.
struct Log {
    version: u16,
    /// Each event type's id and its variables' type codes.
    types: Vec<(u16, Vec<u8>)>,
    bytes: Vec<u8>,
}

impl Log {
    /// A log of `types`: (id, name, [variable, type code]).
    fn new(version: u16, types: &[Declaration]) -> Log {
        let mut bytes = vec![USD_MAGIC];
        bytes.extend(version.to_le_bytes());
        bytes.extend((types.len() as u16).to_le_bytes());
        for (id, name, vars) in types {
            bytes.extend(id.to_le_bytes());
            bytes.extend(name.as_bytes());
            bytes.push(0);
            bytes.extend((vars.len() as u16).to_le_bytes());
            for (v, c) in *vars {
                bytes.extend(v.as_bytes());
                bytes.extend([b'(', *c, b')', 0]);
            }
        }
        Log {
            version,
            types: types
                .iter()
                .map(|(id, _, vs)| (*id, vs.iter().map(|v| v.1).collect()))
                .collect(),
            bytes,
        }
    }

    /// The fixed-frequency event alone, of `vars`.
    fn fixed(version: u16, vars: &[(&str, u8)]) -> Log {
        Log::new(version, &[(0xFFFF, FIXED_FREQUENCY_EVENT, vars)])
    }

    /// Appends an event of type `id` at `stamp` (ms in version 1, µs in version 2) and
    /// returns the byte it starts at.
    fn event(&mut self, id: u16, stamp: u64, values: &[f64]) -> usize {
        let at = self.bytes.len();
        let codes: Vec<u8> = self
            .types
            .iter()
            .find(|t| t.0 == id)
            .map(|t| t.1.clone())
            .unwrap_or_default();
        self.bytes.extend(id.to_le_bytes());
        if self.version == 1 {
            self.bytes.extend((stamp as u32).to_le_bytes());
        } else {
            self.bytes.extend(stamp.to_le_bytes());
        }
        for (c, v) in codes.iter().zip(values) {
            pack(*c, *v, &mut self.bytes);
        }
        at
    }

    /// The log as the firmware closes it: its bytes and their CRC.
    fn finish(&self) -> Vec<u8> {
        with_crc(self.bytes.clone())
    }
}

fn with_crc(mut b: Vec<u8>) -> Vec<u8> {
    let c = crc32(&b);
    b.extend(c.to_le_bytes());
    b
}

/// Where `needle` first starts in `hay`.
fn find(hay: &[u8], needle: &[u8]) -> usize {
    hay.windows(needle.len())
        .position(|w| w == needle)
        .expect("present")
}

fn parse_err(bytes: &[u8]) -> (String, String) {
    let e = UsdLog::parse(bytes).unwrap_err();
    (e.field, e.message)
}

fn read(bytes: &[u8]) -> UsdRecording {
    read_usd(bytes, &UsdOptions::default()).unwrap()
}

const POSITION: [(&str, u8); 3] = [
    ("stateEstimate.x", b'f'),
    ("stateEstimate.y", b'f'),
    ("stateEstimate.z", b'f'),
];

#[test]
fn the_crc_is_zlibs() {
    assert_eq!(crc32(b""), 0);
    // the CRC-32 check value of the catalogue of parametrised CRCs
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    assert_eq!(
        crc32(b"The quick brown fox jumps over the lazy dog"),
        0x414F_A339
    );
}

#[test]
fn a_log_packed_by_python_struct_and_zlib_decodes_to_its_values() {
    let bytes = unhex(PYTHON_LOG);
    let log = UsdLog::parse(&bytes).unwrap();
    assert_eq!(log.version, 2);
    let names: Vec<&str> = log.events.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names, ["fixedFrequency", "estTDOA"]);
    assert_eq!(
        log.events
            .iter()
            .map(|e| (e.id, e.samples))
            .collect::<Vec<_>>(),
        [(0xFFFF, 2), (7, 1)]
    );
    assert_eq!(
        log.events[1].variables,
        [
            Variable {
                name: "idA".into(),
                kind: VarType::U8
            },
            Variable {
                name: "distanceDiff".into(),
                kind: VarType::F16
            },
            Variable {
                name: "stdDev".into(),
                kind: VarType::I16
            },
        ]
    );
    let ff = log.columns(&log.events[0], |_| true).unwrap();
    let want: Columns = [
        ("t", vec![1.0, 1.01]),
        ("stateEstimate.x", vec![0.5, 0.5]),
        ("stateEstimate.y", vec![-1.25, -1.0]),
        ("stateEstimate.z", vec![1.0, 1.5]),
        ("pm.vbat", vec![3.75, 3.5]),
        ("motor.m1", vec![40000.0, 41000.0]),
        ("radio.rssi", vec![200.0, 199.0]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    assert_eq!(ff, want);
    let tdoa = log.columns(&log.events[1], |_| true).unwrap();
    assert_eq!(tdoa["t"], [1.004]);
    assert_eq!(tdoa["idA"], [3.0]);
    assert_eq!(tdoa["distanceDiff"], [0.375]);
    assert_eq!(tdoa["stdDev"], [-12.0]);
    // only the variables asked for are kept
    let some = log.columns(&log.events[0], |v| v == "pm.vbat").unwrap();
    assert_eq!(some.keys().collect::<Vec<_>>(), ["pm.vbat", "t"]);
    // read for a recording: the fixed-frequency event has the position
    let r = read(&bytes);
    assert_eq!(r.event, "fixedFrequency");
    assert_eq!(r.opts.map.source("battery_voltage_v"), "pm.vbat");
    assert!(!r.columns.contains_key("radio.rssi"));
}

#[test]
fn every_type_code_and_both_versions_round_trip() {
    let vars: [(&str, u8); 8] = [
        ("a.u8", b'B'),
        ("a.i8", b'b'),
        ("a.u16", b'H'),
        ("a.i16", b'h'),
        ("a.u32", b'I'),
        ("a.i32", b'i'),
        ("a.f32", b'f'),
        ("a.f16", b'e'),
    ];
    let rows: [[f64; 8]; 4] = [
        [0.0, -128.0, 0.0, -32768.0, 0.0, -2147483648.0, 0.0, 0.0],
        [
            255.0,
            127.0,
            65535.0,
            32767.0,
            4294967295.0,
            2147483647.0,
            -1.5,
            65504.0,
        ],
        [
            7.0,
            -1.0,
            1234.0,
            -1234.0,
            123456789.0,
            -123456789.0,
            0.1,
            -(2f64.powi(-14)),
        ],
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0e38, 2f64.powi(-24)],
    ];
    for version in [1u16, 2] {
        let mut log = Log::fixed(version, &vars);
        let scale = if version == 1 { 1_000 } else { 1_000_000 };
        for (i, row) in rows.iter().enumerate() {
            log.event(0xFFFF, (i as u64 + 1) * scale / 100, row);
        }
        let bytes = log.finish();
        let parsed = UsdLog::parse(&bytes).unwrap();
        assert_eq!(parsed.version, version);
        let cols = parsed.columns(&parsed.events[0], |_| true).unwrap();
        assert_eq!(cols["t"], [0.01, 0.02, 0.03, 0.04], "version {version}");
        for (k, (name, code)) in vars.iter().enumerate() {
            let want: Vec<f64> = rows
                .iter()
                .map(|r| {
                    if *code == b'f' {
                        f64::from(r[k] as f32)
                    } else {
                        r[k]
                    }
                })
                .collect();
            assert_eq!(cols[*name], want, "{name}, version {version}");
        }
    }
    // a float16's infinities and NaN
    let mut log = Log::fixed(2, &[("a.h", b'e')]);
    for bits in [0x7c00u16, 0xfc00, 0x7e00] {
        let at = log.event(0xFFFF, 0, &[0.0]);
        log.bytes[at + 10..at + 12].copy_from_slice(&bits.to_le_bytes());
    }
    let bytes = log.finish();
    let parsed = UsdLog::parse(&bytes).unwrap();
    let h = &parsed.columns(&parsed.events[0], |_| true).unwrap()["a.h"];
    assert_eq!(h[..2], [f64::INFINITY, f64::NEG_INFINITY]);
    assert!(h[2].is_nan());
}

/// A fixed-frequency log of the attitude `rpy` (rad) as the firmware logs it: either the
/// quaternion or roll, pitch, yaw in degrees with the legacy pitch.
fn attitude_log(quaternion: bool, rpy: &[[f64; 3]]) -> Vec<u8> {
    let mut vars: Vec<(&str, u8)> = POSITION.to_vec();
    if quaternion {
        vars.extend([
            ("stateEstimate.qx", b'f'),
            ("stateEstimate.qy", b'f'),
            ("stateEstimate.qz", b'f'),
            ("stateEstimate.qw", b'f'),
        ]);
    } else {
        vars.extend([
            ("stabilizer.roll", b'f'),
            ("stabilizer.pitch", b'f'),
            ("stabilizer.yaw", b'f'),
        ]);
    }
    let mut log = Log::fixed(2, &vars);
    for (i, a) in rpy.iter().enumerate() {
        let mut row = vec![0.1 * i as f64, 0.0, 1.0];
        if quaternion {
            row.extend(quat_of_rpy(*a));
        } else {
            let d = a.map(f64::to_degrees);
            row.extend([d[0], -d[1], d[2]]);
        }
        log.event(0xFFFF, 5_000_000 + 10_000 * i as u64, &row);
    }
    log.finish()
}

#[test]
fn the_legacy_pitch_is_inverted_and_degrees_are_read_as_degrees() {
    // nose down (positive Z-Y-X pitch), rolled right, turned left
    let rpy = [[0.2, 0.3, 0.5], [-0.1, 0.25, -1.0], [0.0, -0.4, 2.0]];
    let from_q = read(&attitude_log(true, &rpy));
    let from_e = read(&attitude_log(false, &rpy));
    assert_eq!(from_q.opts.map.source("qw"), "stateEstimate.qw");
    assert_eq!(from_e.opts.map.source("pitch"), "stabilizer.pitch");
    assert_eq!(from_e.opts.angles, AngleUnit::Deg);
    let a = Recording::new(&from_q.columns, Layout::Usd, &from_q.opts).unwrap();
    let b = Recording::new(&from_e.columns, Layout::Usd, &from_e.opts).unwrap();
    for ((sa, sb), want) in a.samples.iter().zip(&b.samples).zip(&rpy) {
        let q = sa.q.unwrap();
        let e = sb.rpy.unwrap();
        for k in 0..3 {
            assert!((e[k] - want[k]).abs() < 1e-6, "{e:?} vs {want:?}");
        }
        // the same attitude either way, up to the quaternion's sign
        let qe = quat_of_rpy(e);
        let dot: f64 = (0..4).map(|k| q[k] * qe[k]).sum();
        assert!((dot.abs() - 1.0).abs() < 1e-6, "{q:?} vs {qe:?}");
    }
    // the times are the firmware's clock in seconds
    assert_eq!(a.samples[0].t, 5.0);
    assert!((a.samples[2].t - 5.02).abs() < 1e-12);
}

#[test]
fn the_default_map_reads_the_firmwares_variables() {
    let vars: Vec<(&str, u8)> = [
        ("stateEstimate.x", b'f'),
        ("stateEstimate.y", b'f'),
        ("stateEstimate.z", b'f'),
        ("stateEstimate.vx", b'f'),
        ("stateEstimate.vy", b'f'),
        ("stateEstimate.vz", b'f'),
        ("stateEstimate.ax", b'f'),
        ("locSrv.x", b'f'),
        ("locSrv.y", b'f'),
        ("locSrv.z", b'f'),
        ("stabilizer.roll", b'f'),
        ("stabilizer.pitch", b'f'),
        ("stabilizer.yaw", b'f'),
        ("pm.vbat", b'f'),
        ("motor.m1", b'I'),
        ("motor.m2", b'I'),
        ("motor.m3", b'I'),
        ("motor.m4", b'I'),
        ("ctrltarget.x", b'f'),
        ("ctrltarget.y", b'f'),
        ("ctrltarget.z", b'f'),
        ("ctrltarget.yaw", b'f'),
        ("ctrltarget.pitch", b'f'),
        ("gyro.x", b'f'),
    ]
    .to_vec();
    let mut log = Log::fixed(2, &vars);
    for i in 0..3 {
        let f = i as f64;
        log.event(
            0xFFFF,
            1_000_000 + 10_000 * i,
            &[
                f,
                2.0,
                1.0,
                0.5,
                0.0,
                0.0,
                9.0,
                -f,
                -2.0,
                0.9,
                1.0,
                2.0,
                3.0,
                4.0 - 0.1 * f,
                30000.0,
                31000.0,
                32000.0,
                33000.0,
                1.5,
                2.5,
                1.25,
                45.0,
                7.0,
                100.0,
            ],
        );
    }
    let r = read(&log.finish());
    let m = &r.opts.map;
    for (q, v) in [
        ("x", "stateEstimate.x"),
        ("vz", "stateEstimate.vz"),
        ("roll", "stabilizer.roll"),
        ("pitch", "stabilizer.pitch"),
        ("battery_voltage_v", "pm.vbat"),
        ("m1", "motor.m1"),
        ("m4", "motor.m4"),
        // the estimate's acceleration is in g, without gravity: not read by default
        ("ax", "ax"),
        ("p", "p"),
    ] {
        assert_eq!(m.source(q), v, "{q}");
    }
    // kept: the t column, what the map reads, the controller's target, raw
    let keys: Vec<&str> = r.columns.keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        [
            "ctrltarget.pitch",
            "ctrltarget.x",
            "ctrltarget.y",
            "ctrltarget.yaw",
            "ctrltarget.z",
            "motor.m1",
            "motor.m2",
            "motor.m3",
            "motor.m4",
            "pm.vbat",
            "stabilizer.pitch",
            "stabilizer.roll",
            "stabilizer.yaw",
            "stateEstimate.vx",
            "stateEstimate.vy",
            "stateEstimate.vz",
            "stateEstimate.x",
            "stateEstimate.y",
            "stateEstimate.z",
            "t",
        ]
    );
    assert_eq!(r.columns["ctrltarget.x"], [1.5; 3]);
    assert_eq!(r.columns["ctrltarget.yaw"], [45.0; 3]);
    assert_eq!(r.columns["ctrltarget.pitch"], [7.0; 3]);
    assert_eq!(r.columns["stabilizer.pitch"], [-2.0; 3]);
    let rec = Recording::new(&r.columns, Layout::Usd, &r.opts).unwrap();
    let s = &rec.samples[2];
    assert_eq!(s.p.x, 2.0);
    assert!((s.vbat.unwrap() - f64::from(3.8f32)).abs() < 1e-12);
    let thrust = s.motor_thrust.unwrap();
    assert_eq!(thrust[0], super::pwm_thrust_n(30000.0));
    assert!(s.v.is_some() && s.a.is_none() && s.q.is_none());

    // the user's map over the default one, quantity by quantity
    let user = ColumnMap::parse("x:locSrv.x,y:locSrv.y,z:locSrv.z").unwrap();
    let r2 = read_usd(
        &log.finish(),
        &UsdOptions {
            map: Some(user),
            angles: Some(AngleUnit::Rad),
            ..UsdOptions::default()
        },
    )
    .unwrap();
    assert_eq!(r2.opts.map.source("x"), "locSrv.x");
    assert_eq!(r2.opts.map.source("vx"), "stateEstimate.vx");
    assert_eq!(r2.opts.angles, AngleUnit::Rad);
    assert_eq!(r2.columns["locSrv.z"], [f64::from(0.9f32); 3]);
    // a column read twice is refused as any map's
    let twice = ColumnMap::parse("yaw:stateEstimate.x").unwrap();
    let e = read_usd(
        &log.finish(),
        &UsdOptions {
            map: Some(twice),
            ..UsdOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.field.starts_with("map."), "{e}");
}

#[test]
fn a_position_from_the_positioning_service_when_the_estimate_is_not_logged() {
    let mut log = Log::fixed(
        1,
        &[("locSrv.x", b'f'), ("locSrv.y", b'f'), ("locSrv.z", b'f')],
    );
    log.event(0xFFFF, 100, &[1.0, 2.0, 3.0]);
    log.event(0xFFFF, 110, &[1.0, 2.0, 3.5]);
    let r = read(&log.finish());
    assert_eq!(r.opts.map.source("z"), "locSrv.z");
    assert_eq!(r.columns["t"], [0.1, 0.11]);
    assert_eq!(r.columns["locSrv.z"], [3.0, 3.5]);
    // a user who names the Euler angles gets no default quaternion
    let mut vars = POSITION.to_vec();
    vars.extend([
        ("stateEstimate.qx", b'f'),
        ("stateEstimate.qy", b'f'),
        ("stateEstimate.qz", b'f'),
        ("stateEstimate.qw", b'f'),
        ("stateEstimate.roll", b'f'),
        ("stateEstimate.pitch", b'f'),
        ("stateEstimate.yaw", b'f'),
    ]);
    let mut log = Log::fixed(2, &vars);
    log.event(
        0xFFFF,
        0,
        &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 10.0, 0.0],
    );
    let user =
        ColumnMap::parse("roll:stateEstimate.roll,pitch:stateEstimate.pitch,yaw:stateEstimate.yaw")
            .unwrap();
    let r = read_usd(
        &log.finish(),
        &UsdOptions {
            map: Some(user),
            ..UsdOptions::default()
        },
    )
    .unwrap();
    assert_eq!(r.opts.map.source("qw"), "qw");
    assert!(!r.columns.contains_key("stateEstimate.qw"));
    // the legacy pitch is negated when read as pitch, through any map
    assert_eq!(r.columns["stateEstimate.pitch"], [-10.0]);
}

#[test]
fn the_event_read_is_the_busiest_with_a_position_or_the_one_named() {
    let pos: &[(&str, u8)] = &POSITION;
    let mut log = Log::new(
        2,
        &[
            (3, "estPosition", pos),
            (0xFFFF, FIXED_FREQUENCY_EVENT, pos),
            (9, "estTDOA", &[("distanceDiff", b'f')]),
        ],
    );
    for i in 0..20u64 {
        log.event(9, 1_000 * i, &[0.5]);
        if i % 2 == 0 {
            log.event(0xFFFF, 1_000 * i, &[0.0, 0.0, 1.0]);
        }
        if i % 4 == 0 {
            log.event(3, 1_000 * i, &[0.0, 0.0, 2.0]);
        }
    }
    let bytes = log.finish();
    // estTDOA has the most samples but no position
    let r = read(&bytes);
    assert_eq!(r.event, FIXED_FREQUENCY_EVENT);
    assert_eq!(r.columns["t"].len(), 10);
    let named = |event: &str| {
        read_usd(
            &bytes,
            &UsdOptions {
                event: Some(event.into()),
                ..UsdOptions::default()
            },
        )
    };
    let r = named("estPosition").unwrap();
    assert_eq!((r.event.as_str(), r.columns["t"].len()), ("estPosition", 5));
    assert_eq!(r.columns["stateEstimate.z"], [2.0; 5]);
    let e = named("nope").unwrap_err();
    assert_eq!(e.field, "event");
    assert!(e.message.contains("\"estTDOA\" (20 samples)"), "{e}");
    // named, but without a position: the position is what is missing
    let e = named("estTDOA").unwrap_err();
    assert_eq!(e.field, "x");
    assert!(e.message.contains("distanceDiff"), "{e}");
    // a log where no event has one
    let mut log = Log::fixed(2, &[("pm.vbat", b'f')]);
    log.event(0xFFFF, 0, &[4.0]);
    let e = read_usd(&log.finish(), &UsdOptions::default()).unwrap_err();
    assert_eq!(e.field, "event");
}

#[test]
fn a_bad_value_is_named_by_its_sample_and_variable() {
    let mut log = Log::fixed(2, &POSITION);
    log.event(0xFFFF, 0, &[0.0, 0.0, 1.0]);
    log.event(0xFFFF, 10_000, &[f64::NAN, 0.0, 1.0]);
    let r = read(&log.finish());
    let e = Recording::new(&r.columns, Layout::Usd, &r.opts).unwrap_err();
    assert_eq!(e.field, "samples[1].stateEstimate.x");
    // times that do not increase
    let mut log = Log::fixed(2, &POSITION);
    log.event(0xFFFF, 10_000, &[0.0, 0.0, 1.0]);
    log.event(0xFFFF, 10_000, &[0.0, 0.0, 1.0]);
    let r = read(&log.finish());
    let e = Recording::new(&r.columns, Layout::Usd, &r.opts).unwrap_err();
    assert_eq!(e.field, "samples[1].t");
}

#[test]
fn every_structural_error_names_its_byte() {
    let mut good = Log::fixed(2, &POSITION);
    good.event(0xFFFF, 0, &[0.0, 0.0, 1.0]);
    let second = good.event(0xFFFF, 10_000, &[0.0, 0.0, 1.0]);
    let bytes = good.finish();
    assert!(UsdLog::parse(&bytes).is_ok());
    let n = bytes.len();

    // empty, wrong header byte, too short for a header
    assert_eq!(parse_err(&[]).0, "bytes[0]");
    let mut csv = b"t,x,y,z\n".to_vec();
    csv.extend(&bytes[8..]);
    let (f, m) = parse_err(&csv);
    assert_eq!(f, "bytes[0]");
    assert!(m.contains("0x74"), "{m}");
    assert_eq!(parse_err(&[0xBC, 2, 0, 1]).0, "bytes[4]");

    // an unknown version
    let mut v3 = bytes.clone();
    v3[1] = 3;
    let (f, m) = parse_err(&with_crc(v3[..n - 4].to_vec()));
    assert_eq!(f, "bytes[1]");
    assert!(m.contains("version 3"), "{m}");

    // no event types
    let mut none = vec![0xBC, 2, 0, 0, 0];
    none.extend(&bytes[5..n - 4]);
    assert_eq!(parse_err(&with_crc(none)).0, "bytes[3]");

    // a damaged byte, or a file cut short without its CRC
    let mut flipped = bytes.clone();
    flipped[second + 12] ^= 0x40;
    let (f, m) = parse_err(&flipped);
    assert_eq!(f, format!("bytes[{}]", n - 4));
    assert!(m.contains("CRC"), "{m}");
    assert_eq!(parse_err(&bytes[..n - 7]).0, format!("bytes[{}]", n - 11));

    // an event cut short (the CRC of what is left written after it)
    let cut = with_crc(bytes[..n - 4 - 3].to_vec());
    let (f, m) = parse_err(&cut);
    assert_eq!(f, format!("bytes[{second}]"));
    assert!(m.contains("cut short"), "{m}");
    // a lone byte of an event's id
    let cut = with_crc(bytes[..second + 1].to_vec());
    assert_eq!(parse_err(&cut).0, format!("bytes[{second}]"));

    // an event of an id the header does not declare
    let mut stray = good.bytes.clone();
    stray.extend(7u16.to_le_bytes());
    stray.extend(20_000u64.to_le_bytes());
    let (f, m) = parse_err(&with_crc(stray));
    assert_eq!(f, format!("bytes[{}]", good.bytes.len()));
    assert!(m.contains("event id 7"), "{m}");

    // the header cut inside a variable's name
    let y = find(&bytes, b"stateEstimate.y");
    let (f, m) = parse_err(&with_crc(bytes[..y + 4].to_vec()));
    assert_eq!(f, format!("bytes[{y}]"));
    assert!(m.contains("ends inside its header"), "{m}");

    // an unknown type code, and a variable not written name(type)
    let mut d = Log::fixed(2, &[("stateEstimate.x", b'd')]).bytes;
    let x = find(&d, b"stateEstimate.x");
    let (f, m) = parse_err(&with_crc(d.clone()));
    assert_eq!(f, format!("bytes[{}]", x + "stateEstimate.x(".len()));
    assert!(m.contains("'d'"), "{m}");
    d[x + 15] = b'[';
    d[x + 16] = b'f';
    assert_eq!(parse_err(&with_crc(d)).0, format!("bytes[{x}]"));

    // a variable declared twice, one named t, an id declared twice
    let twice = Log::fixed(2, &[("a.b", b'f'), ("a.b", b'f')]).bytes;
    let (f, _) = parse_err(&with_crc(twice.clone()));
    assert_eq!(f, format!("bytes[{}]", find(&twice[25..], b"a.b") + 25));
    let t = Log::fixed(2, &[("t", b'f')]).bytes;
    assert_eq!(
        parse_err(&with_crc(t.clone())).0,
        format!("bytes[{}]", find(&t, b"t(f)"))
    );
    let ids = Log::new(2, &[(4, "a", &[]), (4, "b", &[])]).bytes;
    assert_eq!(
        parse_err(&with_crc(ids.clone())).0,
        format!("bytes[{}]", find(&ids, b"b\0") - 2)
    );
}

#[test]
fn more_samples_or_a_longer_span_than_a_recording_holds_is_refused_at_the_sample() {
    // an event of no variables: 6 bytes a sample in version 1, one every millisecond
    let mut log = Log::fixed(1, &[]);
    let mut past = 0;
    for i in 0..=MAX_SAMPLES as u64 {
        let at = log.event(0xFFFF, i, &[]);
        if i == MAX_SAMPLES as u64 {
            past = at;
        }
    }
    let bytes = log.finish();
    let parsed = UsdLog::parse(&bytes).unwrap();
    assert_eq!(parsed.events[0].samples, MAX_SAMPLES + 1);
    let e = parsed.columns(&parsed.events[0], |_| true).unwrap_err();
    assert_eq!(e.field, format!("bytes[{past}]"));
    assert!(e.message.contains("600000"), "{e}");

    let mut log = Log::fixed(2, &POSITION);
    log.event(0xFFFF, 0, &[0.0, 0.0, 1.0]);
    log.event(0xFFFF, 300_000_000, &[0.0, 0.0, 1.0]);
    let late = log.event(0xFFFF, 600_000_001, &[0.0, 0.0, 1.0]);
    let e = read_usd(&log.finish(), &UsdOptions::default()).unwrap_err();
    assert_eq!(e.field, format!("bytes[{late}]"));
    assert!(e.message.contains("600.0 s after"), "{e}");
}

/// The byte an error names, when it names one.
fn offset(field: &str) -> Option<usize> {
    field
        .strip_prefix("bytes[")?
        .strip_suffix(']')?
        .parse()
        .ok()
}

fn sample_log() -> Vec<u8> {
    let mut vars = POSITION.to_vec();
    vars.extend([("pm.vbat", b'e'), ("motor.m1", b'H'), ("radio.rssi", b'b')]);
    let mut log = Log::new(
        2,
        &[
            (0xFFFF, FIXED_FREQUENCY_EVENT, &vars),
            (5, "estTDOA", &[("idA", b'B'), ("stdDev", b'h')]),
        ],
    );
    for i in 0..6u64 {
        log.event(
            0xFFFF,
            10_000 * i,
            &[0.1 * i as f64, 0.0, 1.0, 3.75, 1000.0, -40.0],
        );
        log.event(5, 10_000 * i + 5, &[2.0, -3.0]);
    }
    log.finish()
}

/// Reading `bytes` never panics: it decodes, or it is refused naming a byte within the
/// log (or, once the structure is sound, the event, map or quantity at fault).
fn reads_or_refuses(bytes: &[u8]) {
    match UsdLog::parse(bytes) {
        Ok(log) => {
            for e in &log.events {
                let _ = log.columns(e, |_| true);
            }
        }
        Err(e) => {
            let k = offset(&e.field).unwrap_or_else(|| panic!("{e}"));
            assert!(k <= bytes.len(), "{e}");
        }
    }
    if let Err(e) = read_usd(bytes, &UsdOptions::default()) {
        assert!(!e.field.is_empty() && !e.message.is_empty());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_never_panic(
        head in prop::sample::select(vec![vec![], vec![0xBC], vec![0xBC, 1, 0], vec![0xBC, 2, 0]]),
        tail in prop::collection::vec(any::<u8>(), 0..200),
        crc in any::<bool>(),
    ) {
        let mut b = head;
        b.extend(tail);
        reads_or_refuses(&b);
        if crc {
            reads_or_refuses(&with_crc(b));
        }
    }

    #[test]
    fn truncated_or_altered_logs_never_panic(
        cut in 0usize..1000,
        at in 0usize..1000,
        byte in any::<u8>(),
    ) {
        let good = sample_log();
        let n = good.len();
        // cut short as a failing card leaves it, and cut with a CRC written after
        let cut = cut % n;
        reads_or_refuses(&good[..cut]);
        reads_or_refuses(&with_crc(good[..cut.min(n - 4)].to_vec()));
        // one byte changed, the CRC then made right, so the structure itself is tried
        let mut altered = good[..n - 4].to_vec();
        let at = at % altered.len();
        altered[at] = byte;
        reads_or_refuses(&with_crc(altered));
    }
}
