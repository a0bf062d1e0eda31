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

const BLOB_MAGIC: &[u8; 4] = b"QFT1";

/// Encode frames for storage, exactly (every f64 kept bit for bit) and compactly: the 36
/// columns one after another, each value XORed with the previous one in its column (smooth
/// signals then have zero leading bytes, an idea from time-series stores such as
/// Facebook's Gorilla), split into byte planes (all first bytes, then all second bytes, …)
/// so the zeros sit together, then LZ4. Fast enough to run after every flight.
pub fn encode_frames(frames: &[Frame]) -> Vec<u8> {
    let n = frames.len();
    // one pass over the frames, writing each value's eight bytes into its column's planes
    // (288 output streams, which fit in L1), with no intermediate copy of the values
    let mut raw = vec![0u8; n * FRAME_VALUES * 8];
    let mut prev = [0u64; FRAME_VALUES];
    for (row, f) in frames.iter().enumerate() {
        for (col, v) in f.to_values().iter().enumerate() {
            let bits = v.to_bits();
            let bytes = (bits ^ prev[col]).to_le_bytes();
            prev[col] = bits;
            let base = col * n * 8 + row;
            for (plane, b) in bytes.iter().enumerate() {
                raw[base + plane * n] = *b;
            }
        }
    }
    // the layout of `lz4_flex::compress_prepend_size` (u32 LE size, then the block),
    // compressed straight into the blob instead of into a buffer copied afterwards
    let head = BLOB_MAGIC.len() + 8 + 4;
    let mut out = vec![0u8; head + lz4_flex::block::get_maximum_output_size(raw.len())];
    out[..4].copy_from_slice(BLOB_MAGIC);
    out[4..12].copy_from_slice(&(n as u64).to_le_bytes());
    out[12..16].copy_from_slice(&(raw.len() as u32).to_le_bytes());
    match lz4_flex::block::compress_into(&raw, &mut out[head..]) {
        Ok(len) => out.truncate(head + len),
        // the output is sized for the worst case, so this does not happen; stay correct
        Err(_) => {
            out.truncate(12);
            out.extend_from_slice(&lz4_flex::compress_prepend_size(&raw));
        }
    }
    out
}

/// Decode what [`encode_frames`] wrote.
pub fn decode_frames(blob: &[u8]) -> Result<Vec<Frame>, String> {
    if blob.len() < 12 || &blob[..4] != BLOB_MAGIC {
        return Err("not a telemetry blob".into());
    }
    let mut count = [0u8; 8];
    count.copy_from_slice(&blob[4..12]);
    let n = usize::try_from(u64::from_le_bytes(count)).map_err(|_| "frame count too large")?;
    let raw = lz4_flex::decompress_size_prepended(&blob[12..])
        .map_err(|e| format!("telemetry blob is damaged: {e}"))?;
    if raw.len() != n * FRAME_VALUES * 8 {
        return Err(format!(
            "telemetry blob holds {} bytes, expected {} for {n} frames",
            raw.len(),
            n * FRAME_VALUES * 8
        ));
    }
    let mut values = vec![[0.0f64; FRAME_VALUES]; n];
    for col in 0..FRAME_VALUES {
        let base = col * n * 8;
        let mut prev = 0u64;
        for (row, v) in values.iter_mut().enumerate() {
            let mut bytes = [0u8; 8];
            for (plane, b) in bytes.iter_mut().enumerate() {
                *b = raw[base + plane * n + row];
            }
            prev ^= u64::from_le_bytes(bytes);
            v[col] = f64::from_bits(prev);
        }
    }
    Ok(values.iter().map(Frame::from_values).collect())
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
    fn storage_encoding_is_exact_and_compact() {
        let frames: Vec<Frame> = (0..1200)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                Frame {
                    t,
                    position: [t.sin(), (0.3 * t).cos(), 0.1 * t],
                    velocity: [t.cos(), -0.3 * (0.3 * t).sin(), 0.1],
                    orientation: [0.01 * t.sin(), 0.0, 0.0, 1.0],
                    rotor_speeds: [1790.0 + t, 1790.0 - t, 1790.0, 1791.5],
                    thrust: 0.2943 + 1e-3 * t.sin(),
                    saturated: i % 7 == 0,
                    ..Frame::default()
                }
            })
            .collect();
        let blob = encode_frames(&frames);
        let back = decode_frames(&blob).expect("decodes");
        assert_eq!(back, frames, "bit-exact round trip");
        assert!(
            blob.len() < frames.len() * FRAME_VALUES * 8 * 2 / 3,
            "{} bytes",
            blob.len()
        );
        assert!(decode_frames(b"QFT1").is_err());
        assert!(decode_frames(&blob[..blob.len() - 3]).is_err());
        assert_eq!(
            decode_frames(&encode_frames(&[])).expect("empty"),
            Vec::<Frame>::new()
        );
        for f in &frames[..3] {
            assert_eq!(Frame::from_values(&f.to_values()), *f);
        }
    }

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
