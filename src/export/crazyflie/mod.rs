//! A plan in the Crazyflie's own trajectory formats.
//!
//! The Crazyflie firmware's high-level commander flies piecewise polynomials of degree at
//! most 7 from its trajectory memory; Crazyswarm keeps the same pieces as CSV. Both are
//! written here from a [`PiecewisePolynomial`], as pure functions (bytes and text in
//! memory; the caller writes them to a file or a response).
//!
//! ## What the pieces mean
//!
//! - **Pieces**: one per plan segment, in order. The firmware flies piece `j` for its
//!   duration `d_j`, then piece `j + 1`: the file holds no start times, only durations.
//! - **Time origin**: each piece has its own local time `τ`, from 0 at the start of the
//!   piece to `d_j` at its end, in seconds. `τ = t − segment_starts[j]`, where `t = 0` is
//!   the moment the plan leaves its first waypoint (on the vehicle: the moment
//!   `start_trajectory` is received). Coefficient `i` multiplies `τ^i`
//!   (ascending powers), exactly the plan's own
//!   [`COEFFICIENT_CONVENTION`](crate::flight::COEFFICIENT_CONVENTION); no normalised time.
//! - **Units**: x, y, z in metres in the plan's world frame (z up, as in the Crazyflie's
//!   world frame); yaw in radians, counter-clockwise about +z; durations in seconds;
//!   coefficient `i` in m/sⁱ (rad/sⁱ for yaw).
//! - **Yaw** is continuous: the planner unwraps the waypoints' yaw (each within π of the
//!   previous one), so the polynomial may leave `[−π, π)` on a long turn and never jumps
//!   by 2π between pieces. It is exported as it is.
//! - **Degree**: 3, 5 and 7 are padded with zero coefficients up to 8 per axis; plans of
//!   degree 9 and above have no exact representation and are refused
//!   ([`ExportError::UnsupportedDegree`]).
//!
//! ## Formats
//!
//! - [`firmware_bytes`]: the firmware's `struct poly4d` (`float p[4][8]; float
//!   duration;`) per piece, packed: 33 little-endian IEEE-754 `float32` values, x
//!   coefficients 0..7, y 0..7, z 0..7, yaw 0..7, then the duration, 132 bytes a piece.
//!   The same bytes cflib's `Poly4D.pack` writes into the trajectory memory (checked by
//!   `tests/crazyflie/run.sh` against cflib itself). The firmware's memory holds
//!   [`TRAJECTORY_MEMORY_BYTES`] (31 pieces); a longer plan is still exported, and
//!   [`Export::fits`] says so.
//! - [`crazyswarm_csv`]: [`CRAZYSWARM_CSV_HEADER`] and one row per piece, the duration and
//!   the 32 coefficients in full `f64` precision (shortest text that reads back to the
//!   same `f64`).
//! - [`export_summary`]: pieces, bytes, whether they fit, and how far rounding the
//!   coefficients to `float32` moves the path when evaluated as the firmware does (see
//!   [`ExportSummary`]).
//!
//! [`import`] reads both formats back ([`pieces_from_csv`], [`pieces_from_base64`]) and
//! evaluates the pieces as the firmware's high-level commander does
//! ([`FirmwareTrajectory`], with `start_trajectory`'s time scale and relative start).
//!
//! The layouts follow the Crazyflie firmware's `pptraj.h`, cflib's trajectory memory and
//! Crazyswarm's `uav_trajectory.py` (Preiss, Hönig et al.); the code is this project's own.

mod accuracy;
/// The import, which the flight's `reference` uses: it lives with the firmware's controllers.
pub use crate::control::firmware::trajectory as import;
#[cfg(test)]
mod import_tests;
#[cfg(test)]
mod tests;

pub use import::{
    FirmwareSample, FirmwareTrajectory, ImportError, Piece, StartOptions, pieces_from_base64,
    pieces_from_csv,
};

use crate::flight::SpecError;
use crate::planner::PiecewisePolynomial;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use utoipa::ToSchema;

pub use crate::control::firmware::trajectory::{
    COEFFICIENTS_PER_AXIS, CRAZYSWARM_CSV_HEADER, MAX_DEGREE, MAX_PIECES_IN_MEMORY, PIECE_BYTES,
    Poly4d, TRAJECTORY_MEMORY_BYTES, VALUES_PER_PIECE,
};

/// The export formats, as the `format` query parameter and the CLI's `--export` name them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// `crazyflie`: the firmware's binary trajectory memory image.
    Crazyflie,
    /// `crazyswarm-csv`: the Crazyswarm CSV.
    CrazyswarmCsv,
    /// `summary`: [`ExportSummary`] as JSON.
    Summary,
}

impl ExportFormat {
    /// Every format, in the order the names are listed in messages.
    pub const ALL: [ExportFormat; 3] = [
        ExportFormat::Crazyflie,
        ExportFormat::CrazyswarmCsv,
        ExportFormat::Summary,
    ];

    /// The format called `name` (`crazyflie`, `crazyswarm-csv` or `summary`).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.as_str() == name)
    }

    /// The format's name.
    pub fn as_str(self) -> &'static str {
        match self {
            ExportFormat::Crazyflie => "crazyflie",
            ExportFormat::CrazyswarmCsv => "crazyswarm-csv",
            ExportFormat::Summary => "summary",
        }
    }

    /// The media type of the exported body.
    pub fn content_type(self) -> &'static str {
        match self {
            ExportFormat::Crazyflie => "application/octet-stream",
            ExportFormat::CrazyswarmCsv => "text/csv; charset=utf-8",
            ExportFormat::Summary => "application/json",
        }
    }

    /// The usual file name extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Crazyflie => "bin",
            ExportFormat::CrazyswarmCsv => "csv",
            ExportFormat::Summary => "json",
        }
    }
}

impl std::str::FromStr for ExportFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|f| f.as_str()).collect();
            format!(
                "unknown export format {s:?}; expected one of {}",
                names.join(", ")
            )
        })
    }
}

/// Why a plan cannot be exported in the Crazyflie formats.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// The plan's degree is above [`MAX_DEGREE`].
    #[error(
        "the Crazyflie formats hold polynomials of degree at most 7 (8 coefficients per \
         axis), but this plan has degree {degree}; plan it with planner.degree 3, 5 or 7"
    )]
    UnsupportedDegree {
        /// The plan's degree.
        degree: usize,
    },
    /// A coefficient or a duration is outside what a `float32` holds (a duration too
    /// short to be told from 0, or coefficients beyond 3.4e38 from tiny segment times).
    #[error(
        "piece {piece}'s {quantity} is {value}, which a 32-bit float cannot hold; \
         lengthen the segment times"
    )]
    NotRepresentable {
        /// Index of the piece (segment).
        piece: usize,
        /// Which value: `duration` or e.g. `x coefficient 5`.
        quantity: String,
        /// The value in the plan.
        value: f64,
    },
}

impl ExportError {
    /// The error code for the API: `unsupported_degree` or `not_representable`.
    pub fn code(&self) -> &'static str {
        match self {
            ExportError::UnsupportedDegree { .. } => "unsupported_degree",
            ExportError::NotRepresentable { .. } => "not_representable",
        }
    }

    /// JSON path of the input to change: `planner.degree`, or `planner` for values that
    /// come from the segment times.
    pub fn field(&self) -> &'static str {
        match self {
            ExportError::UnsupportedDegree { .. } => "planner.degree",
            ExportError::NotRepresentable { .. } => "planner",
        }
    }
}

impl From<ExportError> for SpecError {
    /// Each planner input was valid; only the export cannot use the result.
    fn from(e: ExportError) -> Self {
        SpecError::combination(e.field(), e.to_string())
    }
}

const AXIS_NAMES: [&str; 4] = ["x", "y", "z", "yaw"];

fn check_degree(trajectory: &PiecewisePolynomial) -> Result<(), ExportError> {
    let degree = trajectory.degree();
    if degree > MAX_DEGREE {
        return Err(ExportError::UnsupportedDegree { degree });
    }
    Ok(())
}

/// The plan's coefficients of `piece`, padded with zeros to 8 per axis.
fn padded(trajectory: &PiecewisePolynomial, piece: usize) -> [[f64; COEFFICIENTS_PER_AXIS]; 4] {
    std::array::from_fn(|axis| {
        let mut row = [0.0; COEFFICIENTS_PER_AXIS];
        for (slot, &c) in row.iter_mut().zip(trajectory.coefficients(piece, axis)) {
            *slot = c;
        }
        row
    })
}

/// `v` rounded to the nearest `float32`, if that is finite.
fn to_f32(v: f64, piece: usize, quantity: impl FnOnce() -> String) -> Result<f32, ExportError> {
    let r = v as f32;
    if r.is_finite() {
        Ok(r)
    } else {
        Err(ExportError::NotRepresentable {
            piece,
            quantity: quantity(),
            value: v,
        })
    }
}

/// The plan's pieces rounded to `float32` (round to nearest, ties to even), as the
/// firmware stores them.
pub fn firmware_pieces(trajectory: &PiecewisePolynomial) -> Result<Vec<Poly4d>, ExportError> {
    check_degree(trajectory)?;
    let durations = trajectory.segment_durations();
    let mut pieces = Vec::with_capacity(durations.len());
    for (piece, &d) in durations.iter().enumerate() {
        let duration = to_f32(d, piece, || "duration".to_string())?;
        if duration <= 0.0 {
            return Err(ExportError::NotRepresentable {
                piece,
                quantity: "duration".to_string(),
                value: d,
            });
        }
        let c = padded(trajectory, piece);
        let mut coefficients = [[0.0f32; COEFFICIENTS_PER_AXIS]; 4];
        for (axis, row) in coefficients.iter_mut().enumerate() {
            for (i, slot) in row.iter_mut().enumerate() {
                *slot = to_f32(c[axis][i], piece, || {
                    format!("{} coefficient {i}", AXIS_NAMES[axis])
                })?;
            }
        }
        pieces.push(Poly4d {
            coefficients,
            duration,
        });
    }
    Ok(pieces)
}

/// The firmware's trajectory memory image: [`PIECE_BYTES`] per piece, pieces in order.
pub fn firmware_bytes(trajectory: &PiecewisePolynomial) -> Result<Vec<u8>, ExportError> {
    let pieces = firmware_pieces(trajectory)?;
    let mut out = Vec::with_capacity(pieces.len() * PIECE_BYTES);
    for p in &pieces {
        out.extend_from_slice(&p.to_le_bytes());
    }
    Ok(out)
}

/// Appends `v` as the shortest decimal that reads back as the same `f64`: plain for
/// moderate magnitudes, with an exponent for very small or large ones (both read by
/// Python, NumPy and Rust).
fn push_number(out: &mut String, v: f64) {
    let a = v.abs();
    // writing to a String cannot fail
    let _ = if v == 0.0 {
        out.write_str("0")
    } else if (1e-5..1e16).contains(&a) {
        write!(out, "{v}")
    } else {
        write!(out, "{v:e}")
    };
}

/// The Crazyswarm CSV: [`CRAZYSWARM_CSV_HEADER`], then per piece its duration and the x,
/// y, z and yaw coefficients 0..7 in full `f64` precision, each line ending in `\n`.
pub fn crazyswarm_csv(trajectory: &PiecewisePolynomial) -> Result<String, ExportError> {
    check_degree(trajectory)?;
    let durations = trajectory.segment_durations();
    let mut out = String::with_capacity(CRAZYSWARM_CSV_HEADER.len() + 1 + durations.len() * 400);
    out.push_str(CRAZYSWARM_CSV_HEADER);
    out.push('\n');
    for (piece, &d) in durations.iter().enumerate() {
        push_number(&mut out, d);
        for row in padded(trajectory, piece) {
            for c in row {
                out.push(',');
                push_number(&mut out, c);
            }
        }
        out.push('\n');
    }
    Ok(out)
}

/// What an export holds and how well `float32` keeps the plan
/// (`GET /v1/plans/{id}/export?format=summary`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExportSummary {
    /// Number of pieces (the plan's segments).
    pub pieces: usize,
    /// Size of the binary export: 132 bytes per piece.
    pub bytes: usize,
    /// Whether the binary export fits in the firmware's trajectory memory.
    pub fits: bool,
    /// Size of the firmware's trajectory memory (4096 bytes).
    pub memory_bytes: usize,
    /// Most pieces the trajectory memory holds (31).
    pub max_pieces: usize,
    /// The plan's polynomial degree (padded to 7 in the export).
    pub degree: usize,
    /// Sum of the pieces' durations (s).
    pub duration_s: f64,
    /// Largest distance (m) between the plan's position and the position the firmware
    /// computes from the `float32` pieces: per axis, Horner's rule in `float32` on the
    /// piece's local time (rounded to `float32`), with and without fused multiply-add,
    /// against the plan in `f64`, sampled at 1 kHz on the plan's clock and at both ends
    /// of every piece.
    pub max_position_error_m: f64,
    /// Plan time (s) of the sample with the largest position error.
    pub max_position_error_time_s: f64,
    /// Largest yaw difference (rad) over the same samples.
    pub max_yaw_error_rad: f64,
    /// An upper bound (m) of the same position error at any time of the plan, not only
    /// at the samples: the coefficient and local-time rounding and a bound on Horner's
    /// rounding in `float32`.
    pub position_error_bound_m: f64,
    /// Number of samples behind `max_position_error_m`.
    pub samples: usize,
}

/// Sample rate of [`ExportSummary::max_position_error_m`] (Hz).
pub const ERROR_SAMPLE_RATE_HZ: f64 = 1000.0;

/// The summary of exporting `trajectory`. Its cost is linear in the plan's duration:
/// about `duration × 1000` samples of four polynomials in three precisions.
pub fn export_summary(trajectory: &PiecewisePolynomial) -> Result<ExportSummary, ExportError> {
    let pieces = firmware_pieces(trajectory)?;
    let a = accuracy::assess(trajectory, &pieces, ERROR_SAMPLE_RATE_HZ);
    if let Some(piece) = a.non_finite_piece {
        return Err(ExportError::NotRepresentable {
            piece,
            quantity: "position, evaluated in 32-bit floats,".to_string(),
            value: f64::INFINITY,
        });
    }
    let bytes = pieces.len() * PIECE_BYTES;
    Ok(ExportSummary {
        pieces: pieces.len(),
        bytes,
        fits: bytes <= TRAJECTORY_MEMORY_BYTES,
        memory_bytes: TRAJECTORY_MEMORY_BYTES,
        max_pieces: MAX_PIECES_IN_MEMORY,
        degree: trajectory.degree(),
        duration_s: trajectory.duration(),
        max_position_error_m: a.max_position_error_m,
        max_position_error_time_s: a.max_position_error_time_s,
        max_yaw_error_rad: a.max_yaw_error_rad,
        position_error_bound_m: a.position_error_bound_m,
        samples: a.samples,
    })
}

/// An exported plan: the body and what a response or the CLI says about it.
#[derive(Clone, Debug, PartialEq)]
pub struct Export {
    /// The format of `body`.
    pub format: ExportFormat,
    /// The exported bytes (the binary image, the CSV text or the summary's JSON).
    pub body: Vec<u8>,
    /// Number of pieces.
    pub pieces: usize,
    /// Size of the binary image (132 bytes per piece), whatever `format` is.
    pub firmware_bytes: usize,
    /// Whether the binary image fits in the firmware's trajectory memory.
    pub fits: bool,
}

impl Export {
    /// Response headers that describe the export, the same for every format:
    /// `Crazyflie-Pieces`, `Crazyflie-Bytes` (the binary image's size) and
    /// `Crazyflie-Fits` (`true`, or `false` when the image is larger than the
    /// firmware's 4096-byte trajectory memory).
    pub fn headers(&self) -> [(&'static str, String); 3] {
        [
            ("Crazyflie-Pieces", self.pieces.to_string()),
            ("Crazyflie-Bytes", self.firmware_bytes.to_string()),
            ("Crazyflie-Fits", self.fits.to_string()),
        ]
    }

    /// A sentence for a plan that does not fit, for logs and the CLI's standard error.
    pub fn warning(&self) -> Option<String> {
        (!self.fits).then(|| {
            format!(
                "the trajectory has {} pieces ({} bytes); the Crazyflie's trajectory memory \
                 holds {} bytes ({} pieces)",
                self.pieces, self.firmware_bytes, TRAJECTORY_MEMORY_BYTES, MAX_PIECES_IN_MEMORY
            )
        })
    }
}

/// Export `trajectory` in `format`: what `GET /v1/plans/{id}/export?format=...` and
/// `quadflight plan --export ...` send. For [`ExportFormat::Summary`] this costs what
/// [`export_summary`] costs; the others are linear in the number of pieces.
pub fn export(
    trajectory: &PiecewisePolynomial,
    format: ExportFormat,
) -> Result<Export, ExportError> {
    let pieces = trajectory.segment_count();
    let body = match format {
        ExportFormat::Crazyflie => firmware_bytes(trajectory)?,
        ExportFormat::CrazyswarmCsv => {
            // the same pieces must be storable by the firmware for the CSV to be flyable
            firmware_pieces(trajectory)?;
            crazyswarm_csv(trajectory)?.into_bytes()
        }
        ExportFormat::Summary => {
            let summary = export_summary(trajectory)?;
            // every field is a finite number or an integer, so encoding cannot fail
            serde_json::to_vec_pretty(&summary).unwrap_or_default()
        }
    };
    let firmware_bytes = pieces * PIECE_BYTES;
    Ok(Export {
        format,
        body,
        pieces,
        firmware_bytes,
        fits: firmware_bytes <= TRAJECTORY_MEMORY_BYTES,
    })
}
