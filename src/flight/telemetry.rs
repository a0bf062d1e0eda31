//! Telemetry frames: what the vehicle did and what it was asked to do at one instant.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::ops::ControlFlow;
use utoipa::ToSchema;

/// The reference the controller tracked at a frame's time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Desired {
    /// Desired position r_T (m, world).
    #[schema(min_items = 3, max_items = 3)]
    pub position: [f64; 3],
    /// Desired velocity (m/s, world).
    #[schema(min_items = 3, max_items = 3)]
    pub velocity: [f64; 3],
    /// Desired acceleration (m/s², world).
    #[schema(min_items = 3, max_items = 3)]
    pub acceleration: [f64; 3],
    /// Desired yaw (rad).
    pub yaw: f64,
}

/// One telemetry sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Frame {
    /// Simulated time since the start (s).
    pub t: f64,
    /// Position (m, world frame, z up).
    #[schema(min_items = 3, max_items = 3)]
    pub position: [f64; 3],
    /// Velocity (m/s, world).
    #[schema(min_items = 3, max_items = 3)]
    pub velocity: [f64; 3],
    /// Acceleration (m/s², world).
    #[schema(min_items = 3, max_items = 3)]
    pub acceleration: [f64; 3],
    /// Attitude body → world as a quaternion `[x, y, z, w]` (scalar last, as ROS and Foxglove).
    #[schema(min_items = 4, max_items = 4)]
    pub orientation: [f64; 4],
    /// Roll, pitch, yaw (rad), Z-Y-X convention.
    #[schema(min_items = 3, max_items = 3)]
    pub euler: [f64; 3],
    /// Body angular velocity (p, q, r) (rad/s).
    #[schema(min_items = 3, max_items = 3)]
    pub angular_velocity: [f64; 3],
    /// The reference at this time.
    pub desired: Desired,
    /// Rotor speeds (rad/s), seed numbering.
    #[schema(min_items = 4, max_items = 4)]
    pub rotor_speeds: [f64; 4],
    /// Collective thrust the rotors produce (N).
    pub thrust: f64,
    /// True when the mixer clamped at least one rotor at this control update.
    pub saturated: bool,
    /// Loaded battery voltage (V); absent without `vehicle.battery`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_voltage_v: Option<f64>,
    /// Battery current (A); absent without `vehicle.battery`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_current_a: Option<f64>,
    /// Battery state of charge, 0–1; absent without `vehicle.battery`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_soc: Option<f64>,
    /// Wind at the vehicle (m/s, world); absent without `sim.wind`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_items = 3, max_items = 3)]
    pub wind: Option<[f64; 3]>,
    /// Rate s(t) = dτ/dt of the reference's trajectory time, in [s_min, 1]; absent
    /// without `controller.time_scaling`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_scale: Option<f64>,
    /// Trajectory time τ the reference was read at (s); absent without
    /// `controller.time_scaling` (τ = t).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory_time_s: Option<f64>,
}

/// Column names of the optional columns, in order, appended to [`CSV_HEADER`] when any
/// frame of a flight has them (an empty cell where a frame has not).
pub const CSV_EXTRA_HEADER: [&str; EXTRA_VALUES] = [
    "battery_voltage_v",
    "battery_current_a",
    "battery_soc",
    "wind_x",
    "wind_y",
    "wind_z",
    "time_scale",
    "trajectory_time_s",
];

/// Number of optional numbers in a frame ([`Frame::extras`]).
pub const EXTRA_VALUES: usize = 8;

impl Frame {
    /// The optional values in `CSV_EXTRA_HEADER` order, `None` where absent.
    pub fn extras(&self) -> [Option<f64>; EXTRA_VALUES] {
        let w = self.wind;
        [
            self.battery_voltage_v,
            self.battery_current_a,
            self.battery_soc,
            w.map(|w| w[0]),
            w.map(|w| w[1]),
            w.map(|w| w[2]),
            self.time_scale,
            self.trajectory_time_s,
        ]
    }

    /// Set the optional values from [`Frame::extras`]' form (the wind only when all
    /// three components are present).
    pub fn set_extras(&mut self, e: &[Option<f64>; EXTRA_VALUES]) {
        self.battery_voltage_v = e[0];
        self.battery_current_a = e[1];
        self.battery_soc = e[2];
        self.wind = match (e[3], e[4], e[5]) {
            (Some(x), Some(y), Some(z)) => Some([x, y, z]),
            _ => None,
        };
        self.time_scale = e[6];
        self.trajectory_time_s = e[7];
    }

    /// Whether any optional value is present.
    pub fn has_extras(&self) -> bool {
        self.extras().iter().any(Option::is_some)
    }
}

/// Column names of the CSV form, in order.
pub const CSV_HEADER: &str = "t,x,y,z,vx,vy,vz,ax,ay,az,qx,qy,qz,qw,roll,pitch,yaw,p,q,r,\
x_des,y_des,z_des,vx_des,vy_des,vz_des,ax_des,ay_des,az_des,yaw_des,w1,w2,w3,w4,thrust,saturated";

impl Frame {
    /// Append this frame as one CSV row (with newline).
    pub fn write_csv_row(&self, out: &mut String) {
        let v = self.to_values();
        for x in &v[..FRAME_VALUES - 1] {
            let _ = write!(out, "{x},");
        }
        out.push_str(if self.saturated { "1\n" } else { "0\n" });
    }
}

/// Number of numbers in one frame (the CSV columns, `saturated` as 0 or 1).
pub const FRAME_VALUES: usize = 36;

impl Frame {
    /// The frame as its 36 numbers, in CSV column order.
    pub fn to_values(&self) -> [f64; FRAME_VALUES] {
        let d = &self.desired;
        let mut v = [0.0; FRAME_VALUES];
        let parts: [&[f64]; 14] = [
            &[self.t],
            &self.position,
            &self.velocity,
            &self.acceleration,
            &self.orientation,
            &self.euler,
            &self.angular_velocity,
            &d.position,
            &d.velocity,
            &d.acceleration,
            &[d.yaw],
            &self.rotor_speeds,
            &[self.thrust],
            &[if self.saturated { 1.0 } else { 0.0 }],
        ];
        let mut i = 0;
        for p in parts {
            v[i..i + p.len()].copy_from_slice(p);
            i += p.len();
        }
        v
    }

    /// The inverse of [`Frame::to_values`].
    pub fn from_values(v: &[f64; FRAME_VALUES]) -> Self {
        let a3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
        Frame {
            t: v[0],
            position: a3(1),
            velocity: a3(4),
            acceleration: a3(7),
            orientation: [v[10], v[11], v[12], v[13]],
            euler: a3(14),
            angular_velocity: a3(17),
            desired: Desired {
                position: a3(20),
                velocity: a3(23),
                acceleration: a3(26),
                yaw: v[29],
            },
            rotor_speeds: [v[30], v[31], v[32], v[33]],
            thrust: v[34],
            saturated: v[35] != 0.0,
            ..Frame::default()
        }
    }
}

/// Render frames as CSV with a header row. The optional columns
/// (`CSV_EXTRA_HEADER`) follow only when some frame has one of them, so a flight
/// without battery, wind or time scaling has the 36 columns it always had.
pub fn frames_to_csv(frames: &[Frame]) -> String {
    let mut out = String::with_capacity(64 + frames.len() * 400);
    out.push_str(CSV_HEADER);
    let mut used = [false; EXTRA_VALUES];
    for f in frames {
        for (u, e) in used.iter_mut().zip(f.extras()) {
            *u |= e.is_some();
        }
    }
    for (name, _) in CSV_EXTRA_HEADER.iter().zip(&used).filter(|(_, u)| **u) {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    for f in frames {
        f.write_csv_row(&mut out);
        if used.iter().any(|u| *u) {
            // replace the row's newline by the optional cells
            out.pop();
            for (e, _) in f.extras().iter().zip(&used).filter(|(_, u)| **u) {
                out.push(',');
                if let Some(x) = e {
                    let _ = write!(out, "{x}");
                }
            }
            out.push('\n');
        }
    }
    out
}

/// Where a flight sends its frames. The sink can also stop the flight.
pub trait TelemetrySink {
    /// Receive one frame; `Break` stops the flight with outcome `cancelled`.
    fn frame(&mut self, frame: &Frame) -> ControlFlow<()>;

    /// Polled about every 10 ms of simulated time; `true` stops the flight with outcome
    /// `cancelled`. Default: never.
    fn cancelled(&mut self) -> bool {
        false
    }
}

/// A sink that keeps every frame.
impl TelemetrySink for Vec<Frame> {
    fn frame(&mut self, frame: &Frame) -> ControlFlow<()> {
        self.push(*frame);
        ControlFlow::Continue(())
    }
}

/// A sink that drops every frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct Discard;

impl TelemetrySink for Discard {
    fn frame(&mut self, _frame: &Frame) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_one_value_per_column() {
        let f = Frame {
            t: 0.5,
            saturated: true,
            ..Frame::default()
        };
        let csv = frames_to_csv(&[f, f]);
        let mut lines = csv.lines();
        let header = lines.next().expect("header");
        let cols = header.split(',').count();
        assert_eq!(cols, 36);
        for line in lines {
            assert_eq!(line.split(',').count(), cols);
            assert!(line.starts_with("0.5,"));
            assert!(line.ends_with(",1"));
        }
    }

    #[test]
    fn csv_gains_only_the_optional_columns_a_flight_has() {
        let plain = Frame::default();
        let with = Frame {
            battery_voltage_v: Some(3.9),
            battery_current_a: Some(2.0),
            battery_soc: Some(0.5),
            time_scale: Some(0.75),
            ..Frame::default()
        };
        let csv = frames_to_csv(&[with, plain]);
        let mut lines = csv.lines();
        let header = lines.next().expect("header");
        assert!(
            header
                .ends_with(",saturated,battery_voltage_v,battery_current_a,battery_soc,time_scale")
        );
        assert_eq!(lines.next().expect("row").split(',').count(), 40);
        assert!(
            csv.lines()
                .nth(1)
                .expect("row")
                .ends_with(",0,3.9,2,0.5,0.75")
        );
        assert!(csv.lines().nth(2).expect("row").ends_with(",0,,,,"));
        assert_eq!(frames_to_csv(&[plain]).lines().next(), Some(CSV_HEADER));
        // JSON leaves absent values out and reads frames without them
        let json = serde_json::to_string(&plain).expect("json");
        assert!(
            !json.contains("battery") && !json.contains("wind") && !json.contains("time_scale")
        );
        let back: Frame = serde_json::from_str(&json).expect("frame");
        assert_eq!(back, plain);
        let json = serde_json::to_string(&with).expect("json");
        assert_eq!(serde_json::from_str::<Frame>(&json).expect("frame"), with);
    }
}
