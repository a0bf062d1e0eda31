//! The Crazyflie's trajectory formats (the firmware's `struct poly4d` pieces and the
//! Crazyswarm CSV) read into pieces, and the pieces evaluated as the firmware's
//! high-level commander evaluates them: what a flight's `reference` of kind
//! `crazyswarm-csv` or `poly4d` flies, and what `export::crazyflie` writes.
//!
//! - [`pieces_from_csv`] reads the CSV Crazyswarm writes and reads (`uav_trajectory.py`):
//!   a header row (`Duration,x^0,...,yaw^7`; the first name in any case), then one row per
//!   piece, the duration and 32 coefficients. Values keep their full `f64` precision, so
//!   a CSV this project exported reads back to the plan's coefficients bit for bit.
//! - [`pieces_from_base64`] reads the trajectory memory image (`struct poly4d` per piece,
//!   [`PIECE_BYTES`] bytes, little-endian `float32`), base64-encoded
//!   (standard alphabet, padding optional, line breaks allowed). Its values are `float32`
//!   widened to `f64`, so the image reads back to exactly the `float32` pieces exported.
//! - [`FirmwareTrajectory`] flies the pieces as the firmware does after
//!   `start_trajectory(time_scale, relative)`: every value rounded to `float32`, the
//!   pieces found by subtracting their stretched durations from `t`, each stretched and
//!   shifted before evaluation, Horner's rule on the polynomial and on its derivatives in
//!   `float32`, and after the end the last piece's end point with zero velocity and
//!   acceleration. The layout and the evaluation follow the firmware's `pptraj.c` and
//!   `crtp_commander_high_level.c` (Preiss, Hönig et al.); the code is this project's own.
//!
//! Bad input is an [`ImportError`] that names the CSV line and column or the byte offset.

/// Coefficients per axis in the firmware's pieces (its `PP_SIZE`).
pub const COEFFICIENTS_PER_AXIS: usize = 8;
/// Highest polynomial degree the formats hold.
pub const MAX_DEGREE: usize = COEFFICIENTS_PER_AXIS - 1;
/// `float32` values per piece: 4 axes × 8 coefficients and the duration.
pub const VALUES_PER_PIECE: usize = 4 * COEFFICIENTS_PER_AXIS + 1;
/// Bytes per piece in the binary format.
pub const PIECE_BYTES: usize = 4 * VALUES_PER_PIECE;
/// Size of the Crazyflie firmware's trajectory memory.
pub const TRAJECTORY_MEMORY_BYTES: usize = 4096;
/// Most pieces that fit in [`TRAJECTORY_MEMORY_BYTES`] (31).
pub const MAX_PIECES_IN_MEMORY: usize = TRAJECTORY_MEMORY_BYTES / PIECE_BYTES;
/// Header row of the Crazyswarm CSV.
pub const CRAZYSWARM_CSV_HEADER: &str = "duration,\
x^0,x^1,x^2,x^3,x^4,x^5,x^6,x^7,\
y^0,y^1,y^2,y^3,y^4,y^5,y^6,y^7,\
z^0,z^1,z^2,z^3,z^4,z^5,z^6,z^7,\
yaw^0,yaw^1,yaw^2,yaw^3,yaw^4,yaw^5,yaw^6,yaw^7";

/// One piece as the firmware stores it (`struct poly4d`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Poly4d {
    /// `coefficients[axis][i]`: axes x, y, z, yaw; coefficient of `τ^i`.
    pub coefficients: [[f32; COEFFICIENTS_PER_AXIS]; 4],
    /// Duration in seconds.
    pub duration: f32,
}

impl Poly4d {
    /// The 132 bytes of the piece: 33 little-endian `float32`.
    pub fn to_le_bytes(&self) -> [u8; PIECE_BYTES] {
        let mut out = [0u8; PIECE_BYTES];
        let values = self.coefficients.iter().flatten().chain([&self.duration]);
        for (chunk, v) in out.chunks_exact_mut(4).zip(values) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// The piece from its 132 bytes.
    pub fn from_le_bytes(bytes: &[u8; PIECE_BYTES]) -> Self {
        let value = |k: usize| {
            let mut b = [0u8; 4];
            b.copy_from_slice(&bytes[4 * k..4 * k + 4]);
            f32::from_le_bytes(b)
        };
        Poly4d {
            coefficients: std::array::from_fn(|axis| {
                std::array::from_fn(|i| value(axis * COEFFICIENTS_PER_AXIS + i))
            }),
            duration: value(VALUES_PER_PIECE - 1),
        }
    }
}

/// Most pieces an import holds. Well above the 31 the firmware's memory takes (a longer
/// plan still exports), and low enough that evaluating a sample, which walks the pieces
/// from the first as the firmware does, stays cheap.
pub const MAX_IMPORT_PIECES: usize = 1024;

/// Columns of a Crazyswarm CSV row: the duration and 8 coefficients for each of x, y, z,
/// yaw.
pub const CSV_COLUMNS: usize = VALUES_PER_PIECE;

const AXES: [&str; 4] = ["x", "y", "z", "yaw"];

/// One piece of an imported trajectory, in the precision its format holds (`f64` from a
/// CSV, `float32` widened to `f64` from an image).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// `coefficients[axis][i]`: axes x, y, z, yaw; coefficient of `τ^i`, `τ` the piece's
    /// local time (s).
    pub coefficients: [[f64; COEFFICIENTS_PER_AXIS]; 4],
    /// Duration in seconds.
    pub duration: f64,
}

impl Piece {
    /// The piece with every value widened from `float32`.
    pub fn from_poly4d(p: &Poly4d) -> Self {
        Piece {
            coefficients: p.coefficients.map(|row| row.map(f64::from)),
            duration: f64::from(p.duration),
        }
    }
}

/// Where in the input a bad value is.
#[derive(Clone, Debug, PartialEq)]
pub enum Location {
    /// A CSV cell: `line` counts from 1 (the header is line 1), `column` from 1.
    Csv {
        /// Line of the text, from 1.
        line: usize,
        /// Column, from 1.
        column: usize,
        /// The column's name in the header (`Duration`, `x^0`, ...).
        name: String,
    },
    /// A value of a piece handed in directly (not read from text or bytes).
    Piece {
        /// Index of the piece, from 0.
        piece: usize,
        /// The value's name (`duration`, `x^0`, ...).
        name: String,
    },
    /// A value of the decoded image: the offset of its first byte.
    Image {
        /// Byte offset in the decoded image.
        offset: usize,
        /// The value's name (`duration`, `x^0`, ...).
        name: String,
    },
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Csv { line, column, name } => {
                write!(f, "line {line}, column {column} ({name})")
            }
            Location::Piece { piece, name } => write!(f, "piece {piece}, {name}"),
            Location::Image { offset, name } => write!(f, "byte offset {offset} ({name})"),
        }
    }
}

/// Why a trajectory could not be imported or started.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ImportError {
    /// No header line (the text is empty or blank).
    #[error("the CSV is empty; its first line must be the header Duration,x^0,...,yaw^7")]
    CsvEmpty,
    /// A header name that is not the one expected in that column.
    #[error("CSV line 1, column {column}: expected {expected:?}, found {found:?}")]
    CsvHeader {
        /// Column, from 1.
        column: usize,
        /// The name expected there.
        expected: String,
        /// The name found (empty when the header is short).
        found: String,
    },
    /// A row (or the header) with another number of columns than 33.
    #[error(
        "CSV line {line}: {found} columns, expected {CSV_COLUMNS} (Duration and 8 coefficients for each of x, y, z, yaw)"
    )]
    CsvColumnCount {
        /// Line of the text, from 1.
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A cell that is not a number.
    #[error("CSV {at}: {text:?} is not a number")]
    CsvNumber {
        /// The cell.
        at: Location,
        /// Its text.
        text: String,
    },
    /// A value that is not finite, or that `float32` (which the vehicle stores) cannot
    /// hold.
    #[error("{at}: {value} is not a finite 32-bit float, which the vehicle stores")]
    NotRepresentable {
        /// The value.
        at: Location,
        /// What was read.
        value: f64,
    },
    /// A piece whose duration is not positive in `float32`.
    #[error("{at}: piece {piece}'s duration {value} s is not positive")]
    BadDuration {
        /// Index of the piece, from 0.
        piece: usize,
        /// The duration's place.
        at: Location,
        /// The duration read.
        value: f64,
    },
    /// No pieces: a header without rows, or an empty image.
    #[error("the trajectory has no pieces")]
    NoPieces,
    /// More pieces than [`MAX_IMPORT_PIECES`].
    #[error("the trajectory has {found} pieces, more than the {MAX_IMPORT_PIECES} an import holds")]
    TooManyPieces {
        /// Pieces in the input.
        found: usize,
    },
    /// A character outside the base64 alphabet, or padding in the middle.
    #[error("base64 offset {offset}: {found:?} is not base64")]
    Base64Character {
        /// Offset of the character in the text, in bytes.
        offset: usize,
        /// The character.
        found: char,
    },
    /// Base64 text whose length no encoding has (one symbol left over, or wrong padding).
    #[error("base64 text of {symbols} symbols is truncated (base64 comes in groups of 4)")]
    Base64Length {
        /// Symbols read, padding included.
        symbols: usize,
    },
    /// An image whose length is not a whole number of pieces.
    #[error("the image's {len} bytes are not whole pieces of {PIECE_BYTES} bytes: {} bytes left over from byte offset {}", len % PIECE_BYTES, len - len % PIECE_BYTES)]
    PartialPiece {
        /// Bytes in the image.
        len: usize,
    },
    /// A `time_scale` that is not a positive finite number.
    #[error("time_scale {value} must be a positive finite number")]
    TimeScale {
        /// The value given.
        value: f64,
    },
    /// A start position (for `relative`) that is not finite.
    #[error("the start position {value:?} is not finite")]
    Start {
        /// The position given.
        value: [f64; 3],
    },
}

impl ImportError {
    /// The error code for the API.
    pub fn code(&self) -> &'static str {
        match self {
            ImportError::CsvEmpty
            | ImportError::CsvHeader { .. }
            | ImportError::CsvColumnCount { .. }
            | ImportError::CsvNumber { .. }
            | ImportError::Base64Character { .. }
            | ImportError::Base64Length { .. }
            | ImportError::PartialPiece { .. } => "invalid_format",
            _ => "invalid_value",
        }
    }

    /// The input to change, relative to the reference that holds it: `csv` or `base64`
    /// for the trajectory, `time_scale`, or `relative` for the start position.
    pub fn field(&self) -> &'static str {
        match self {
            ImportError::TimeScale { .. } => "time_scale",
            ImportError::Start { .. } => "relative",
            ImportError::CsvEmpty
            | ImportError::CsvHeader { .. }
            | ImportError::CsvColumnCount { .. }
            | ImportError::CsvNumber { .. } => "csv",
            ImportError::Base64Character { .. }
            | ImportError::Base64Length { .. }
            | ImportError::PartialPiece { .. } => "base64",
            ImportError::NotRepresentable { at, .. } | ImportError::BadDuration { at, .. } => {
                match at {
                    Location::Csv { .. } => "csv",
                    Location::Image { .. } => "base64",
                    Location::Piece { .. } => "pieces",
                }
            }
            ImportError::NoPieces | ImportError::TooManyPieces { .. } => "pieces",
        }
    }
}

/// The name of value `k` of a piece (0..32 the coefficients by axis, 32 the duration),
/// as the image orders them.
fn image_value_name(k: usize) -> String {
    if k == VALUES_PER_PIECE - 1 {
        "duration".to_string()
    } else {
        let (axis, i) = (k / COEFFICIENTS_PER_AXIS, k % COEFFICIENTS_PER_AXIS);
        format!("{}^{i}", AXES[axis])
    }
}

/// The header names of the CSV's columns, as Crazyswarm writes them.
fn csv_header_names() -> Vec<String> {
    let mut names = vec!["Duration".to_string()];
    for axis in AXES {
        for i in 0..COEFFICIENTS_PER_AXIS {
            names.push(format!("{axis}^{i}"));
        }
    }
    names
}

/// `v` checked as the vehicle will store it: finite in `float32`.
fn check_f32(v: f64, at: impl FnOnce() -> Location) -> Result<f64, ImportError> {
    if v.is_finite() && (v as f32).is_finite() {
        Ok(v)
    } else {
        Err(ImportError::NotRepresentable { at: at(), value: v })
    }
}

/// `d` checked as a piece's duration: finite and positive in `float32`.
fn check_duration(d: f64, piece: usize, at: impl Fn() -> Location) -> Result<f64, ImportError> {
    check_f32(d, &at)?;
    if (d as f32) > 0.0 {
        Ok(d)
    } else {
        Err(ImportError::BadDuration {
            piece,
            at: at(),
            value: d,
        })
    }
}

/// The pieces of a Crazyswarm CSV: the header (`Duration,x^0,...,yaw^7`, the first name in
/// any case, names trimmed), then one row of 33 numbers per piece. Lines end in `\n` or
/// `\r\n`; blank lines are skipped, as NumPy's `loadtxt` skips them.
pub fn pieces_from_csv(text: &str) -> Result<Vec<Piece>, ImportError> {
    let names = csv_header_names();
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty());
    let (header_line, header) = lines.next().ok_or(ImportError::CsvEmpty)?;
    // a spreadsheet's byte-order mark is not part of the first name
    let header = header.strip_prefix('\u{feff}').unwrap_or(header);
    let found: Vec<&str> = header.split(',').map(str::trim).collect();
    for (column, expected) in names.iter().enumerate() {
        let got = found.get(column).copied().unwrap_or("");
        let same = if column == 0 {
            got.eq_ignore_ascii_case(expected)
        } else {
            got == expected
        };
        if !same {
            return Err(ImportError::CsvHeader {
                column: column + 1,
                expected: expected.clone(),
                found: got.to_string(),
            });
        }
    }
    if found.len() != CSV_COLUMNS {
        return Err(ImportError::CsvColumnCount {
            line: header_line,
            found: found.len(),
        });
    }
    let mut pieces = Vec::new();
    for (line, row) in lines {
        if pieces.len() == MAX_IMPORT_PIECES {
            let rest = text.lines().skip(line).filter(|l| !l.trim().is_empty());
            return Err(ImportError::TooManyPieces {
                found: MAX_IMPORT_PIECES + 1 + rest.count(),
            });
        }
        let cells: Vec<&str> = row.split(',').map(str::trim).collect();
        if cells.len() != CSV_COLUMNS {
            return Err(ImportError::CsvColumnCount {
                line,
                found: cells.len(),
            });
        }
        let at = |column: usize| Location::Csv {
            line,
            column: column + 1,
            name: names[column].clone(),
        };
        let mut values = [0.0f64; CSV_COLUMNS];
        for (column, (cell, slot)) in cells.iter().zip(&mut values).enumerate() {
            let v: f64 = cell.parse().map_err(|_| ImportError::CsvNumber {
                at: at(column),
                text: (*cell).to_string(),
            })?;
            *slot = check_f32(v, || at(column))?;
        }
        let duration = check_duration(values[0], pieces.len(), || at(0))?;
        pieces.push(Piece {
            coefficients: std::array::from_fn(|axis| {
                std::array::from_fn(|i| values[1 + axis * COEFFICIENTS_PER_AXIS + i])
            }),
            duration,
        });
    }
    if pieces.is_empty() {
        return Err(ImportError::NoPieces);
    }
    Ok(pieces)
}

/// The value of a base64 symbol in the standard alphabet.
fn base64_value(b: u8) -> Option<u8> {
    match b {
        b'A'..=b'Z' => Some(b - b'A'),
        b'a'..=b'z' => Some(b - b'a' + 26),
        b'0'..=b'9' => Some(b - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    }
}

/// Decode base64 text (standard alphabet; padding optional; ASCII whitespace, such as the
/// line breaks of `base64`'s output, ignored). Bits after the last whole byte are dropped.
pub fn decode_base64(text: &str) -> Result<Vec<u8>, ImportError> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3 + 2);
    let mut acc = 0u32;
    let mut bits = 0u32;
    let mut symbols = 0usize;
    let mut padding = 0usize;
    for (offset, b) in text.bytes().enumerate() {
        if b.is_ascii_whitespace() {
            continue;
        }
        if b == b'=' {
            padding += 1;
            symbols += 1;
            continue;
        }
        let bad = || ImportError::Base64Character {
            offset,
            found: text[offset..].chars().next().unwrap_or('\u{fffd}'),
        };
        if padding > 0 {
            return Err(bad());
        }
        let v = base64_value(b).ok_or_else(bad)?;
        symbols += 1;
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    let data = symbols - padding;
    let padded_ok = padding == 0 || (symbols.is_multiple_of(4) && padding == (4 - data % 4) % 4);
    if data % 4 == 1 || padding > 2 || !padded_ok {
        return Err(ImportError::Base64Length { symbols });
    }
    Ok(out)
}

/// The pieces of a trajectory memory image: [`PIECE_BYTES`] bytes a piece, each
/// [`Poly4d::from_le_bytes`].
pub fn pieces_from_image(bytes: &[u8]) -> Result<Vec<Piece>, ImportError> {
    if !bytes.len().is_multiple_of(PIECE_BYTES) {
        return Err(ImportError::PartialPiece { len: bytes.len() });
    }
    let count = bytes.len() / PIECE_BYTES;
    if count == 0 {
        return Err(ImportError::NoPieces);
    }
    if count > MAX_IMPORT_PIECES {
        return Err(ImportError::TooManyPieces { found: count });
    }
    let mut pieces = Vec::with_capacity(count);
    for (j, chunk) in bytes.chunks_exact(PIECE_BYTES).enumerate() {
        let mut raw = [0u8; PIECE_BYTES];
        raw.copy_from_slice(chunk);
        let piece = Piece::from_poly4d(&Poly4d::from_le_bytes(&raw));
        let at = |k: usize| Location::Image {
            offset: j * PIECE_BYTES + 4 * k,
            name: image_value_name(k),
        };
        for (k, &v) in piece.coefficients.iter().flatten().enumerate() {
            check_f32(v, || at(k))?;
        }
        check_duration(piece.duration, j, || at(VALUES_PER_PIECE - 1))?;
        pieces.push(piece);
    }
    Ok(pieces)
}

/// The pieces of a base64-encoded trajectory memory image (see [`decode_base64`] and
/// [`pieces_from_image`]; byte offsets are the decoded image's).
pub fn pieces_from_base64(text: &str) -> Result<Vec<Piece>, ImportError> {
    pieces_from_image(&decode_base64(text)?)
}

/// How a trajectory is started: the arguments of the high-level commander's
/// `start_trajectory`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartOptions {
    /// Time stretch: every duration multiplied (2 flies twice as slowly), Crazyswarm's
    /// `TIMESCALE`.
    pub time_scale: f64,
    /// `relative`: the position the vehicle is at when the trajectory starts; the whole
    /// trajectory is shifted so that its first point is there. `None` flies it where it is.
    pub relative_to: Option<[f64; 3]>,
}

impl Default for StartOptions {
    fn default() -> Self {
        StartOptions {
            time_scale: 1.0,
            relative_to: None,
        }
    }
}

/// What the firmware's trajectory evaluation gives at an instant (values of `float32`,
/// widened).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirmwareSample {
    /// Position (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Acceleration (m/s²).
    pub acceleration: [f64; 3],
    /// Yaw (rad).
    pub yaw: f64,
}

/// Pieces as the firmware flies them once started: stored in `float32`, stretched by
/// `time_scale` and shifted for `relative`.
#[derive(Clone, Debug, PartialEq)]
pub struct FirmwareTrajectory {
    pieces: Vec<Poly4d>,
    time_scale: f32,
    shift: [f32; 3],
}

/// `p` by Horner's rule in `float32`, each product and sum rounded on its own.
fn polyval(p: &[f32; COEFFICIENTS_PER_AXIS], t: f32) -> f32 {
    let mut x = 0.0f32;
    for &c in p.iter().rev() {
        x = x * t + c;
    }
    x
}

/// Replace every axis of `p` by its derivative, in `float32` as the firmware does.
fn differentiate(p: &mut Poly4d) {
    for row in &mut p.coefficients {
        for i in 1..COEFFICIENTS_PER_AXIS {
            row[i - 1] = i as f32 * row[i];
        }
        row[COEFFICIENTS_PER_AXIS - 1] = 0.0;
    }
}

fn xyz(p: &Poly4d, t: f32) -> [f64; 3] {
    std::array::from_fn(|axis| f64::from(polyval(&p.coefficients[axis], t)))
}

/// A piece's position, velocity, acceleration and yaw at local time `t`.
fn eval_piece(p: &Poly4d, t: f32) -> FirmwareSample {
    let position = xyz(p, t);
    let yaw = f64::from(polyval(&p.coefficients[3], t));
    let mut d = *p;
    differentiate(&mut d);
    let velocity = xyz(&d, t);
    differentiate(&mut d);
    let acceleration = xyz(&d, t);
    FirmwareSample {
        position,
        velocity,
        acceleration,
        yaw,
    }
}

impl FirmwareTrajectory {
    /// The pieces rounded to `float32` (as the vehicle stores them) and started with
    /// `options`. For `relative`, the shift is the start position less the first piece's
    /// first point, in `float32`.
    pub fn new(pieces: &[Piece], options: StartOptions) -> Result<Self, ImportError> {
        if pieces.is_empty() {
            return Err(ImportError::NoPieces);
        }
        if pieces.len() > MAX_IMPORT_PIECES {
            return Err(ImportError::TooManyPieces {
                found: pieces.len(),
            });
        }
        let s = options.time_scale;
        if !(s.is_finite() && s > 0.0 && (s as f32) > 0.0 && (s as f32).is_finite()) {
            return Err(ImportError::TimeScale { value: s });
        }
        let mut stored = Vec::with_capacity(pieces.len());
        for (j, p) in pieces.iter().enumerate() {
            let at = |k: usize| Location::Piece {
                piece: j,
                name: image_value_name(k),
            };
            for (k, &v) in p.coefficients.iter().flatten().enumerate() {
                check_f32(v, || at(k))?;
            }
            check_duration(p.duration, j, || at(VALUES_PER_PIECE - 1))?;
            stored.push(Poly4d {
                coefficients: p.coefficients.map(|row| row.map(|c| c as f32)),
                duration: p.duration as f32,
            });
        }
        let shift = match options.relative_to {
            None => [0.0; 3],
            Some(start) => {
                if !start
                    .iter()
                    .all(|v| v.is_finite() && (*v as f32).is_finite())
                {
                    return Err(ImportError::Start { value: start });
                }
                let first = eval_piece(&stored[0], 0.0).position;
                std::array::from_fn(|i| start[i] as f32 - first[i] as f32)
            }
        };
        Ok(FirmwareTrajectory {
            pieces: stored,
            time_scale: s as f32,
            shift,
        })
    }

    /// The pieces as stored on the vehicle.
    pub fn pieces(&self) -> &[Poly4d] {
        &self.pieces
    }

    /// The time stretch it was started with.
    pub fn time_scale(&self) -> f64 {
        f64::from(self.time_scale)
    }

    /// The shift of `relative` (m; zero without).
    pub fn shift(&self) -> [f64; 3] {
        self.shift.map(f64::from)
    }

    /// How long the trajectory runs (s): the sum of the durations, times the time scale,
    /// in `float32` as the firmware decides that a trajectory has finished.
    pub fn duration(&self) -> f64 {
        let total: f32 = self.pieces.iter().map(|p| p.duration).sum();
        f64::from(total * self.time_scale)
    }

    /// The sample at `t` seconds after `start_trajectory` (rounded to `float32`). Before
    /// the end: the piece where `t` falls, found by subtracting each piece's stretched
    /// duration in turn, its coefficients shifted and stretched, evaluated at what is left
    /// of `t`. After the end: the last piece at its own duration, shifted, with zero
    /// velocity and acceleration.
    pub fn eval(&self, t: f64) -> FirmwareSample {
        let mut t = t as f32;
        for piece in &self.pieces {
            let d = piece.duration * self.time_scale;
            if t <= d {
                let mut p = *piece;
                for (row, dx) in p.coefficients.iter_mut().zip(self.shift) {
                    row[0] += dx;
                }
                let recip = 1.0f32 / self.time_scale;
                for row in &mut p.coefficients {
                    let mut scale = recip;
                    for c in row.iter_mut().skip(1) {
                        *c *= scale;
                        scale *= recip;
                    }
                }
                p.duration *= self.time_scale;
                return eval_piece(&p, t);
            }
            t -= d;
        }
        // `new` refuses an empty trajectory
        let end = self.pieces[self.pieces.len() - 1];
        let mut out = eval_piece(&end, end.duration);
        for (x, dx) in out.position.iter_mut().zip(self.shift) {
            *x = f64::from(*x as f32 + dx);
        }
        out.velocity = [0.0; 3];
        out.acceleration = [0.0; 3];
        out
    }
}
