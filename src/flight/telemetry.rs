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
        }
    }
}

/// Render frames as CSV with a header row.
pub fn frames_to_csv(frames: &[Frame]) -> String {
    let mut out = String::with_capacity(64 + frames.len() * 400);
    out.push_str(CSV_HEADER);
    out.push('\n');
    for f in frames {
        f.write_csv_row(&mut out);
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
}
