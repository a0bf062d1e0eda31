//! The storage form of telemetry: frames encoded exactly (every f64 bit for bit) and
//! compactly, one blob a flight (see [`encode_frames`]).

use super::telemetry::{EXTRA_VALUES, FRAME_VALUES, Frame};

/// Why a stored telemetry blob could not be decoded.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryDecodeError {
    /// Shorter than a header, or a header of no known format.
    #[error("not a telemetry blob")]
    NotABlob,
    /// The header counts more frames than this machine can address.
    #[error("frame count too large")]
    CountTooLarge,
    /// Too short for the per-value lengths of the frames the header counts.
    #[error("telemetry blob is too short for {frames} frames")]
    TooShort {
        /// Frames the header counts.
        frames: usize,
    },
    /// A column's predictor order beyond what the format allows.
    #[error("telemetry blob is damaged: predictor order {order}")]
    BadOrder {
        /// The order found.
        order: u8,
    },
    /// The residuals end before the last frame.
    #[error("telemetry blob is damaged: it ends early")]
    EndsEarly,
    /// Bytes left over after the last frame.
    #[error("telemetry blob is damaged: {extra} bytes after the last frame")]
    TrailingBytes {
        /// How many.
        extra: usize,
    },
    /// A blob of the previous format whose LZ4 body does not decompress.
    #[error("telemetry blob is damaged: {0}")]
    Lz4(#[source] lz4_flex::block::DecompressError),
    /// A blob of the previous format whose body is not the size its frame count needs.
    #[error("telemetry blob holds {found} bytes, expected {expected} for {frames} frames")]
    WrongSize {
        /// Bytes decompressed.
        found: usize,
        /// Bytes `frames` frames take.
        expected: usize,
        /// Frames the header counts.
        frames: usize,
    },
}

const BLOB_MAGIC_V1: &[u8; 4] = b"QFT1";
const BLOB_MAGIC: &[u8; 4] = b"QFT2";
/// A `QFT2` blob followed by the frames' optional columns (battery, wind, time scale):
/// written only when some frame has one, so flights without them store as before.
const BLOB_MAGIC_EXTRAS: &[u8; 4] = b"QFT3";
/// An optional value a frame does not have, in the optional columns: a signalling NaN
/// with a payload no arithmetic produces (only the bits are ever stored or compared).
const ABSENT_BITS: u64 = 0x7ff4_0000_0000_0a5e;
/// Magic, then the frame count (u64 LE).
const BLOB_HEAD: usize = 12;
/// Highest predictor order the header allows (a table of 16 differences).
const MAX_ORDER: usize = 15;
/// Highest order the encoder tries: the vehicle's columns choose orders up to about this
/// one, higher ones would save next to nothing, and each order tried costs a pass per
/// row of the window.
const MAX_CHOSEN_ORDER: usize = 11;
/// Rows the encoder tries the orders on: a window a third of the way into the flight.
const ORDER_WINDOW: usize = 64;

/// The columns' predictors: the backward differences of each column's last values,
/// `d[j][col]` the j-th, kept for every column to the deepest order in use. A column's
/// next value is predicted as the sum of its differences up to its own order (the
/// polynomial through its last `order + 1` values, extrapolated one step), summed from
/// `d[0]` up, the deeper ones masked out. A whole row is predicted and pushed at once,
/// the columns side by side, so the loops vectorise.
struct Differences {
    d: [[u64; FRAME_VALUES]; MAX_ORDER + 1],
    /// `active[j][col]`: all ones where depth `j` is within the column's order.
    active: [[u64; FRAME_VALUES]; MAX_ORDER + 1],
    /// The deepest order of any column.
    deepest: usize,
}

impl Differences {
    fn new(orders: &[u8; FRAME_VALUES]) -> Self {
        let mut active = [[0u64; FRAME_VALUES]; MAX_ORDER + 1];
        for (j, row) in active.iter_mut().enumerate() {
            for (a, &o) in row.iter_mut().zip(orders) {
                *a = if j <= usize::from(o) { u64::MAX } else { 0 };
            }
        }
        Differences {
            d: [[0; FRAME_VALUES]; MAX_ORDER + 1],
            active,
            deepest: orders.iter().map(|&o| usize::from(o)).max().unwrap_or(0),
        }
    }

    /// The predictions of the next row, after `known` rows: for each column the sum of
    /// its differences from `d[0]` down to its order, every other depth up to the
    /// deepest adding +0.0 in its place (so the sum is the same whichever loop runs it).
    #[inline(always)]
    fn predict(&self, known: usize) -> [u64; FRAME_VALUES] {
        let used = known.min(self.deepest + 1);
        let mut p = [0.0f64; FRAME_VALUES];
        for (j, (dj, aj)) in self
            .d
            .iter()
            .zip(&self.active)
            .enumerate()
            .take(self.deepest + 1)
        {
            let take = if j < used { u64::MAX } else { 0 };
            for ((p, &d), &a) in p.iter_mut().zip(dj).zip(aj) {
                *p += f64::from_bits(d & a & take);
            }
        }
        p.map(prediction_bits)
    }

    /// [`Self::predict`] then [`Self::push`] in one pass over the table, for the encoder,
    /// which knows the row before it is predicted: `W` columns at a time down all the
    /// depths, their sums and carries in registers. The AVX2 build takes twelve (three
    /// registers of sums, three of carries: a third of the loop iterations of four at a
    /// time, and three independent chains in each, so the additions' latencies overlap);
    /// the portable build, with half as wide and as many registers, keeps four. Same
    /// arithmetic in the same order for every column, so the same bits either way.
    #[inline(always)]
    fn predict_push<const W: usize>(
        &mut self,
        known: usize,
        x: &[f64; FRAME_VALUES],
    ) -> [u64; FRAME_VALUES] {
        const { assert!(FRAME_VALUES.is_multiple_of(W), "W must divide the row") };
        let mut out = [0u64; FRAME_VALUES];
        let used = known.min(self.deepest + 1);
        for g in 0..FRAME_VALUES / W {
            let cols = g * W..g * W + W;
            let mut p = [0.0f64; W];
            let mut carry = [0.0f64; W];
            carry.copy_from_slice(&x[cols.clone()]);
            for j in 0..=self.deepest {
                let mut dj = [0u64; W];
                dj.copy_from_slice(&self.d[j][cols.clone()]);
                let mut aj = [0u64; W];
                aj.copy_from_slice(&self.active[j][cols.clone()]);
                let take = if j < used { u64::MAX } else { 0 };
                for l in 0..W {
                    p[l] += f64::from_bits(dj[l] & aj[l] & take);
                    let old = f64::from_bits(dj[l]);
                    dj[l] = carry[l].to_bits();
                    carry[l] -= old;
                }
                self.d[j][cols.clone()].copy_from_slice(&dj);
            }
            for l in 0..W {
                out[g * W + l] = prediction_bits(p[l]);
            }
        }
        out
    }

    /// Take `x` as the newest row. Every column keeps all depths up to the deepest
    /// order; those beyond its own are never read unmasked.
    #[inline(always)]
    fn push(&mut self, x: &[f64; FRAME_VALUES]) {
        let mut carry = *x;
        for dj in self.d.iter_mut().take(self.deepest + 1) {
            for (d, c) in dj.iter_mut().zip(&mut carry) {
                let old = f64::from_bits(*d);
                *d = c.to_bits();
                *c -= old;
            }
        }
    }
}

/// A prediction's bits, with every NaN as +0.0. Which NaN an operation on NaNs returns
/// is left open by IEEE 754, and compilers may swap the operands of an addition, so the
/// encoder's and decoder's loops could disagree on it; whether a result is NaN, and
/// every other value, they cannot.
#[inline(always)]
fn prediction_bits(p: f64) -> u64 {
    if p.is_nan() { 0 } else { p.to_bits() }
}

/// Bytes a residual keeps once its leading zero bytes are dropped.
#[inline(always)]
fn kept_bytes(r: u64) -> usize {
    8 - (r.leading_zeros() / 8) as usize
}

/// For each column, the order (0 = repeat the last value, up to [`MAX_CHOSEN_ORDER`]) that
/// stores a window of the flight in the fewest bytes, and the bytes a row of residuals
/// took in that window with those orders (all eight a value when nothing was scored).
/// Every order's prediction is a prefix sum of the deepest table, so one pass prices
/// them all.
#[inline(always)]
fn choose_orders(frames: &[Frame]) -> ([u8; FRAME_VALUES], usize) {
    let start = (frames.len() / 3).min(frames.len().saturating_sub(ORDER_WINDOW));
    let window = &frames[start..frames.len().min(start + ORDER_WINDOW)];
    // zero bytes each order's residuals would drop
    let mut cost = [[0u32; FRAME_VALUES]; MAX_CHOSEN_ORDER + 1];
    let mut t = Differences::new(&[MAX_CHOSEN_ORDER as u8; FRAME_VALUES]);
    for (known, f) in window.iter().enumerate() {
        let x = f.to_values();
        // rows before the table is full would favour low orders: fill it, do not score
        if known > MAX_CHOSEN_ORDER {
            let bits = x.map(f64::to_bits);
            // order k predicts with the first k + 1 differences
            let mut p = [0.0f64; FRAME_VALUES];
            for (ck, dk) in cost.iter_mut().zip(&t.d) {
                for (p, &d) in p.iter_mut().zip(dk) {
                    *p += f64::from_bits(d);
                }
                for ((c, &b), p) in ck.iter_mut().zip(&bits).zip(&p) {
                    *c += (b ^ p.to_bits()).leading_zeros() / 8;
                }
            }
        }
        t.push(&x);
    }
    let scored = window.len().saturating_sub(MAX_CHOSEN_ORDER + 1);
    let mut orders = [0u8; FRAME_VALUES];
    let mut dropped = 0usize;
    for (col, o) in orders.iter_mut().enumerate() {
        // the most zero bytes dropped; the lowest order among equals
        let best =
            (0..=MAX_CHOSEN_ORDER).fold(0, |b, k| if cost[k][col] > cost[b][col] { k } else { b });
        *o = best as u8;
        dropped += cost[best][col] as usize;
    }
    let row_bytes = match scored {
        0 => FRAME_VALUES * 8,
        rows => (FRAME_VALUES * 8 * rows - dropped).div_ceil(rows),
    };
    (orders, row_bytes)
}

/// Encode frames for storage, exactly (every f64 kept bit for bit) and compactly. Each of
/// the 36 columns predicts its next value by extrapolating the polynomial through its
/// last few values (a difference table of the column's own order, chosen per flight),
/// and stores only the value's bits XORed with the prediction's, without their leading
/// zero bytes: a 4-bit length per value, the lengths first, then the remaining bytes.
/// XORing with a prediction follows Burtscher and Ratanaworabhan's FPC and Facebook's
/// Gorilla; the per-column polynomial predictor is this project's. Telemetry sampled at
/// 100 Hz is so smooth that high orders win for the vehicle's state, and the plan's own
/// degree for the desired columns, so each column's order is chosen per flight rather
/// than fixed. Blobs of the previous format (`QFT1`: XOR with the previous value, byte
/// planes, LZ4) still decode.
pub fn encode_frames(frames: &[Frame]) -> Vec<u8> {
    let mut out = encode_core(frames);
    if frames.iter().any(Frame::has_extras) {
        out[..4].copy_from_slice(BLOB_MAGIC_EXTRAS);
        encode_extras(frames, &mut out);
    }
    out
}

/// The 36 columns every frame has, as a `QFT2` blob.
fn encode_core(frames: &[Frame]) -> Vec<u8> {
    #[cfg(target_arch = "x86_64")]
    if wide_available() {
        // SAFETY: the CPU has AVX2 and LZCNT, checked just above.
        return unsafe { encode_wide(frames) };
    }
    encode_with::<PORTABLE_COLUMNS>(frames)
}

/// Append the optional columns: a byte whose bit `c` says column `c` of
/// [`Frame::extras`] is stored, then for those columns, row by row, each value's bits
/// XORed with a prediction from the column's last two ([`extra_prediction`]; absent
/// values as [`ABSENT_BITS`]) without their leading zero bytes: the 4-bit lengths
/// first, then the bytes. The columns vary slowly (a voltage, a rate), so a line is a
/// good enough predictor.
fn encode_extras(frames: &[Frame], out: &mut Vec<u8>) {
    let mut mask = 0u8;
    for f in frames {
        for (c, e) in f.extras().iter().enumerate() {
            if e.is_some() {
                mask |= 1 << c;
            }
        }
    }
    let cols: Vec<usize> = (0..EXTRA_VALUES).filter(|c| mask & (1 << c) != 0).collect();
    out.push(mask);
    let values = frames.len() * cols.len();
    let at = out.len();
    out.resize(at + values.div_ceil(2), 0);
    let mut history = [[0u64; 2]; EXTRA_VALUES];
    let mut k = 0usize;
    for f in frames {
        let e = f.extras();
        for &c in &cols {
            let bits = e[c].map_or(ABSENT_BITS, f64::to_bits);
            let r = bits ^ extra_prediction(&history[c]);
            history[c] = [bits, history[c][0]];
            let len = kept_bytes(r);
            out[at + k / 2] |= (len as u8) << ((k % 2) * 4);
            out.extend_from_slice(&r.to_le_bytes()[..len]);
            k += 1;
        }
    }
}

/// The predicted bits of an optional column's next value from its last two (newest
/// first): the line through them, or the last one when either is absent or the line is
/// not a number.
#[inline]
fn extra_prediction(last: &[u64; 2]) -> u64 {
    let [a, b] = *last;
    if a == ABSENT_BITS || b == ABSENT_BITS {
        return a;
    }
    let p = 2.0 * f64::from_bits(a) - f64::from_bits(b);
    if p.is_finite() { p.to_bits() } else { a }
}

/// Read what [`encode_extras`] appended into `frames`; `body` must hold exactly that.
fn decode_extras(body: &[u8], frames: &mut [Frame]) -> Result<(), TelemetryDecodeError> {
    let n = frames.len();
    let (&mask, rest) = body
        .split_first()
        .ok_or(TelemetryDecodeError::TooShort { frames: n })?;
    let cols: Vec<usize> = (0..EXTRA_VALUES).filter(|c| mask & (1 << c) != 0).collect();
    let values = n
        .checked_mul(cols.len())
        .ok_or(TelemetryDecodeError::TooShort { frames: n })?;
    if rest.len() < values.div_ceil(2) {
        return Err(TelemetryDecodeError::TooShort { frames: n });
    }
    let (nibbles, data) = rest.split_at(values.div_ceil(2));
    let mut history = [[0u64; 2]; EXTRA_VALUES];
    let mut pos = 0usize;
    let mut k = 0usize;
    for f in frames.iter_mut() {
        let mut e = [None; EXTRA_VALUES];
        for &c in &cols {
            let len = usize::from((nibbles[k / 2] >> ((k % 2) * 4)) & 0xf);
            let bytes = data
                .get(pos..pos + len)
                .filter(|_| len <= 8)
                .ok_or(TelemetryDecodeError::EndsEarly)?;
            let mut r = [0u8; 8];
            r[..len].copy_from_slice(bytes);
            pos += len;
            k += 1;
            let bits = u64::from_le_bytes(r) ^ extra_prediction(&history[c]);
            history[c] = [bits, history[c][0]];
            e[c] = (bits != ABSENT_BITS).then(|| f64::from_bits(bits));
        }
        f.set_extras(&e);
    }
    if pos != data.len() {
        return Err(TelemetryDecodeError::TrailingBytes {
            extra: data.len() - pos,
        });
    }
    Ok(())
}

/// True when this CPU can run the AVX2 + LZCNT build of the codec. Both builds give the
/// same bytes: the codec is IEEE additions and subtractions and integer operations.
#[cfg(target_arch = "x86_64")]
fn wide_available() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("lzcnt")
}

/// [`encode_with`] compiled for AVX2 and LZCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,lzcnt")]
fn encode_wide(frames: &[Frame]) -> Vec<u8> {
    encode_with::<WIDE_COLUMNS>(frames)
}

/// [`decode_with`] compiled for AVX2 and LZCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,lzcnt")]
fn decode_wide(body: &[u8], n: usize) -> Result<(Vec<Frame>, usize), TelemetryDecodeError> {
    decode_with(body, n)
}

/// Columns the AVX2 encoder predicts at a time (see [`Differences::predict_push`]).
#[cfg(target_arch = "x86_64")]
const WIDE_COLUMNS: usize = 12;
/// Columns the portable encoder predicts at a time.
const PORTABLE_COLUMNS: usize = 4;

/// The encoder, predicting `W` columns at a time (`W` divides [`FRAME_VALUES`]).
#[inline(always)]
fn encode_with<const W: usize>(frames: &[Frame]) -> Vec<u8> {
    let n = frames.len();
    let values = n * FRAME_VALUES;
    let lengths = values.div_ceil(2);
    let (orders, row_bytes) = choose_orders(frames);
    let head = BLOB_HEAD + FRAME_VALUES + lengths;
    // Room for what the window predicts plus a quarter: the window is one stretch of the
    // flight and can underestimate the rest. The rows are appended, so a flight that needs
    // more only grows the vector. Not sized for the worst case (eight bytes a value):
    // that would zero several times the blob, on fresh pages, and hold that capacity
    // until the store takes the blob.
    let mut out = Vec::with_capacity(head + n * (row_bytes + row_bytes / 4) + 8);
    out.extend_from_slice(BLOB_MAGIC);
    out.extend_from_slice(&(n as u64).to_le_bytes());
    out.extend_from_slice(&orders);
    out.resize(head, 0);
    let mut t = Differences::new(&orders);
    // one row's residuals; 8 bytes of slack for the wide stores
    let mut buf = [0u8; FRAME_VALUES * 8 + 8];
    for (row, f) in frames.iter().enumerate() {
        let x = f.to_values();
        let p = t.predict_push::<W>(row, &x);
        let mut lens = [0u8; FRAME_VALUES];
        let mut len = 0usize;
        for ((&x, p), l) in x.iter().zip(&p).zip(&mut lens) {
            let r = x.to_bits() ^ p;
            // a whole 8-byte store, then advance by the bytes that matter
            buf[len..len + 8].copy_from_slice(&r.to_le_bytes());
            *l = kept_bytes(r) as u8;
            len += usize::from(*l);
        }
        // FRAME_VALUES is even, so each row's lengths fill whole bytes
        let at = BLOB_HEAD + FRAME_VALUES + row * (FRAME_VALUES / 2);
        for (b, pair) in out[at..at + FRAME_VALUES / 2]
            .iter_mut()
            .zip(lens.chunks_exact(2))
        {
            *b = pair[0] | (pair[1] << 4);
        }
        out.extend_from_slice(&buf[..len]);
    }
    if out.capacity() > out.len() + out.len() / 4 {
        out.shrink_to_fit();
    }
    out
}

/// Decode what [`encode_frames`] wrote, or a blob of the previous format.
pub fn decode_frames(blob: &[u8]) -> Result<Vec<Frame>, TelemetryDecodeError> {
    if blob.len() < BLOB_HEAD {
        return Err(TelemetryDecodeError::NotABlob);
    }
    let mut count = [0u8; 8];
    count.copy_from_slice(&blob[4..12]);
    let n = usize::try_from(u64::from_le_bytes(count))
        .map_err(|_| TelemetryDecodeError::CountTooLarge)?;
    let body = &blob[BLOB_HEAD..];
    let core = |body: &[u8]| {
        #[cfg(target_arch = "x86_64")]
        if wide_available() {
            // SAFETY: the CPU has AVX2 and LZCNT, checked just above.
            return unsafe { decode_wide(body, n) };
        }
        decode_with(body, n)
    };
    match &blob[..4] {
        m if m == BLOB_MAGIC => {
            let (frames, used) = core(body)?;
            if used != body.len() {
                return Err(TelemetryDecodeError::TrailingBytes {
                    extra: body.len() - used,
                });
            }
            Ok(frames)
        }
        m if m == BLOB_MAGIC_EXTRAS => {
            let (mut frames, used) = core(body)?;
            decode_extras(&body[used..], &mut frames)?;
            Ok(frames)
        }
        m if m == BLOB_MAGIC_V1 => decode_v1(body, n),
        _ => Err(TelemetryDecodeError::NotABlob),
    }
}

/// The frames of a `QFT2` body and the bytes of `body` they took.
#[inline(always)]
fn decode_with(body: &[u8], n: usize) -> Result<(Vec<Frame>, usize), TelemetryDecodeError> {
    let short = || TelemetryDecodeError::TooShort { frames: n };
    let values = n.checked_mul(FRAME_VALUES).ok_or_else(short)?;
    let head = FRAME_VALUES + values.div_ceil(2);
    if body.len() < head {
        return Err(short());
    }
    let (top, data) = body.split_at(head);
    let (order_bytes, nibbles) = top.split_at(FRAME_VALUES);
    let mut orders = [0u8; FRAME_VALUES];
    for (o, &b) in orders.iter_mut().zip(order_bytes) {
        if usize::from(b) > MAX_ORDER {
            return Err(TelemetryDecodeError::BadOrder { order: b });
        }
        *o = b;
    }
    let mut frames = Vec::with_capacity(n);
    let mut pos = 0usize;
    let mut t = Differences::new(&orders);
    let mut x = [0.0f64; FRAME_VALUES];
    for row in 0..n {
        let p = t.predict(row);
        for (col, (slot, p)) in x.iter_mut().zip(&p).enumerate() {
            let k = row * FRAME_VALUES + col;
            let len = usize::from((nibbles[k / 2] >> ((k % 2) * 4)) & 0xf);
            let bytes = data
                .get(pos..pos + len)
                .filter(|_| len <= 8)
                .ok_or(TelemetryDecodeError::EndsEarly)?;
            let mut r = [0u8; 8];
            r[..len].copy_from_slice(bytes);
            pos += len;
            *slot = f64::from_bits(u64::from_le_bytes(r) ^ p);
        }
        t.push(&x);
        frames.push(Frame::from_values(&x));
    }
    Ok((frames, head + pos))
}

/// The previous format: each column XORed with its previous value, split into byte
/// planes, then LZ4 (`u32` LE size first).
fn decode_v1(body: &[u8], n: usize) -> Result<Vec<Frame>, TelemetryDecodeError> {
    let raw = lz4_flex::decompress_size_prepended(body).map_err(TelemetryDecodeError::Lz4)?;
    if Some(raw.len()) != n.checked_mul(FRAME_VALUES * 8) {
        return Err(TelemetryDecodeError::WrongSize {
            found: raw.len(),
            expected: n.saturating_mul(FRAME_VALUES * 8),
            frames: n,
        });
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

    /// The previous format's encoder, kept here to prove its blobs still decode.
    fn encode_v1(frames: &[Frame]) -> Vec<u8> {
        let n = frames.len();
        let mut raw = vec![0u8; n * FRAME_VALUES * 8];
        let mut prev = [0u64; FRAME_VALUES];
        for (row, f) in frames.iter().enumerate() {
            for (col, v) in f.to_values().iter().enumerate() {
                let bits = v.to_bits();
                let bytes = (bits ^ prev[col]).to_le_bytes();
                prev[col] = bits;
                for (plane, b) in bytes.iter().enumerate() {
                    raw[col * n * 8 + row + plane * n] = *b;
                }
            }
        }
        let mut out = BLOB_MAGIC_V1.to_vec();
        out.extend_from_slice(&(n as u64).to_le_bytes());
        out.extend_from_slice(&lz4_flex::compress_prepend_size(&raw));
        out
    }

    fn bits(frames: &[Frame]) -> Vec<[u64; FRAME_VALUES]> {
        frames
            .iter()
            .map(|f| f.to_values().map(f64::to_bits))
            .collect()
    }

    /// Frames whose every value is drawn from `pool` (awkward floats included).
    fn odd_frames(pool: &[f64], n: usize, seed: u64) -> Vec<Frame> {
        let mut x = seed | 1;
        (0..n)
            .map(|_| {
                let mut v = [0.0; FRAME_VALUES];
                for slot in &mut v {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    *slot = pool[(x % pool.len() as u64) as usize];
                }
                v[FRAME_VALUES - 1] = f64::from(u8::from(x.is_multiple_of(2)));
                Frame::from_values(&v)
            })
            .collect()
    }

    #[test]
    fn every_float_survives_storage_bit_for_bit() {
        let pool = [
            0.0,
            -0.0,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff8_dead_beef_0001),
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            -f64::from_bits(0x000f_ffff_ffff_ffff),
            f64::MAX,
            f64::MIN,
            1.0,
            -1.5e-300,
            std::f64::consts::PI,
            1_790.123_456_789,
        ];
        for (n, seed) in [(1, 7), (2, 11), (3, 13), (4, 17), (257, 19), (1000, 23)] {
            let frames = odd_frames(&pool, n, seed);
            let blob = encode_frames(&frames);
            let back = decode_frames(&blob).expect("decodes");
            assert_eq!(bits(&back), bits(&frames), "{n} frames");
            let old = decode_frames(&encode_v1(&frames)).expect("v1 decodes");
            assert_eq!(bits(&old), bits(&frames), "{n} frames, previous format");
        }
    }

    #[test]
    fn the_portable_codec_writes_and_reads_the_same_bytes() {
        let pool = [
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            1.0,
            -2.5,
            1e-310,
            7.0e12,
        ];
        let mut frames = odd_frames(&pool, 300, 29);
        // and a smooth stretch, where the predictors are deep
        for (i, f) in frames.iter_mut().enumerate().skip(100).take(150) {
            let t = i as f64 * 0.01;
            f.position = [t.sin(), t.cos(), t * t];
            f.rotor_speeds = [1800.0 + t, 1800.0 - t, 1790.0 + t * t, 1795.0];
        }
        #[cfg(target_arch = "x86_64")]
        let wide_here = wide_available();
        #[cfg(not(target_arch = "x86_64"))]
        let wide_here = false;
        if !wide_here {
            eprintln!(
                "SKIPPED: no AVX2 on this CPU (or no LZCNT), so the portable codec is \
                 compared with itself, not with the AVX2 one"
            );
        }
        let wide = encode_frames(&frames);
        assert_eq!(
            encode_with::<PORTABLE_COLUMNS>(&frames),
            wide,
            "portable encoder"
        );
        let (back, used) = decode_with(&wide[BLOB_HEAD..], frames.len()).expect("portable decoder");
        assert_eq!(used, wide.len() - BLOB_HEAD);
        assert_eq!(bits(&back), bits(&frames));
    }

    /// Frames of a flight with a battery, wind and time scaling, some values absent.
    fn frames_with_extras() -> Vec<Frame> {
        (0..700)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                Frame {
                    t,
                    position: [t.sin(), 0.0, 1.0],
                    battery_voltage_v: Some(3.9 - 0.001 * t),
                    battery_current_a: Some(2.0 + 0.3 * (5.0 * t).sin()),
                    battery_soc: Some(0.8 - 1e-4 * t),
                    wind: (i % 7 != 3).then(|| [0.0, 3.0 + (3.0 * t).cos(), -0.0]),
                    time_scale: Some(if i == 5 {
                        f64::NAN
                    } else {
                        1.0 - 0.5 * (t / 7.0)
                    }),
                    trajectory_time_s: (i > 10).then_some(t * 0.7),
                    ..Frame::default()
                }
            })
            .collect()
    }

    #[test]
    fn optional_columns_are_stored_exactly_and_only_when_a_flight_has_them() {
        let frames = frames_with_extras();
        let blob = encode_frames(&frames);
        assert_eq!(&blob[..4], BLOB_MAGIC_EXTRAS);
        let back = decode_frames(&blob).expect("decodes");
        assert_eq!(bits(&back), bits(&frames));
        let extra_bits = |f: &[Frame]| -> Vec<Vec<Option<u64>>> {
            f.iter()
                .map(|f| f.extras().iter().map(|e| e.map(f64::to_bits)).collect())
                .collect()
        };
        assert_eq!(extra_bits(&back), extra_bits(&frames));
        // the slowly varying columns cost little beside the 36 the frame always has
        let core = encode_frames(
            &frames
                .iter()
                .map(|f| Frame::from_values(&f.to_values()))
                .collect::<Vec<_>>(),
        );
        assert_eq!(
            &core[..4],
            BLOB_MAGIC,
            "flights without them keep the QFT2 form"
        );
        assert_eq!(&blob[4..core.len()], &core[4..], "the same core bytes");
        eprintln!(
            "core {} bytes, with optional columns {}",
            core.len(),
            blob.len()
        );
        // under half of the raw eight bytes a value
        assert!(blob.len() - core.len() < frames.len() * EXTRA_VALUES * 8 / 2);
        // damage is an error, not a panic
        for cut in [core.len(), core.len() + 1, blob.len() - 1] {
            assert!(decode_frames(&blob[..cut]).is_err(), "cut at {cut}");
        }
        let mut longer = blob.clone();
        longer.push(0);
        assert!(matches!(
            decode_frames(&longer),
            Err(TelemetryDecodeError::TrailingBytes { extra: 1 })
        ));
    }

    #[test]
    fn damaged_blobs_are_errors_not_panics() {
        use TelemetryDecodeError as E;
        let frames = odd_frames(&[0.25, -3.0, 1e9, f64::NAN], 40, 5);
        let blob = encode_frames(&frames);
        let err = |b: &[u8]| decode_frames(b).expect_err("damaged");
        assert!(
            matches!(err(&blob[..blob.len() - 1]), E::EndsEarly),
            "short data"
        );
        assert!(
            matches!(err(&blob[..60]), E::TooShort { frames: 40 }),
            "short lengths"
        );
        assert!(matches!(err(&blob[..5]), E::NotABlob), "short header");
        let mut longer = blob.clone();
        longer.push(0);
        assert!(
            matches!(err(&longer), E::TrailingBytes { extra: 1 }),
            "trailing bytes"
        );
        let mut bad_len = blob.clone();
        bad_len[BLOB_HEAD + FRAME_VALUES] = 0xff;
        assert!(matches!(err(&bad_len), E::EndsEarly), "a length above 8");
        let mut bad_order = blob.clone();
        bad_order[BLOB_HEAD] = 16;
        assert!(
            matches!(err(&bad_order), E::BadOrder { order: 16 }),
            "an order above 15"
        );
        let mut huge = blob.clone();
        huge[4..12].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(
            matches!(err(&huge), E::TooShort { .. } | E::CountTooLarge),
            "absurd frame count"
        );
        let mut magic = blob;
        magic[3] = b'9';
        assert!(matches!(err(&magic), E::NotABlob), "unknown format");
    }

    #[test]
    fn damaged_blobs_of_the_previous_format_keep_their_cause() {
        use std::error::Error as _;
        let frames = odd_frames(&[0.25, -3.0, 1e9], 10, 9);
        let v1 = encode_v1(&frames);
        // the LZ4 body claims more bytes than it holds
        let cut = &v1[..v1.len() - 4];
        let e = decode_frames(cut).expect_err("cut short");
        assert!(matches!(e, TelemetryDecodeError::Lz4(_)), "{e}");
        assert!(e.source().is_some(), "the LZ4 error is the cause");
        // a body that decompresses to the wrong size for the count
        let mut miscounted = v1.clone();
        miscounted[4..12].copy_from_slice(&11u64.to_le_bytes());
        let e = decode_frames(&miscounted).expect_err("miscounted");
        assert!(
            matches!(
                e,
                TelemetryDecodeError::WrongSize {
                    found,
                    expected,
                    frames: 11
                } if found == 10 * FRAME_VALUES * 8 && expected == 11 * FRAME_VALUES * 8
            ),
            "{e}"
        );
    }

    #[test]
    fn a_real_flight_stores_in_under_a_third_of_its_raw_size() {
        let doc: crate::flight::FlightDocument = crate::flight::from_json(
            r#"{"waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]],
                "planner": {"segment_times": [2,2,2,2,2]}}"#,
        )
        .expect("document");
        let spec = doc.to_spec(&crate::flight::Caps::default()).expect("spec");
        let plan = crate::flight::plan_flight(&spec).expect("plan");
        let mut frames: Vec<Frame> = Vec::new();
        crate::flight::fly(&spec, &plan, &mut frames).expect("flight");
        let blob = encode_frames(&frames);
        let raw = frames.len() * FRAME_VALUES * 8;
        assert!(blob.len() * 3 < raw, "{} of {raw} bytes", blob.len());
        assert!(
            blob.len() * 2 < encode_v1(&frames).len(),
            "under half the previous format"
        );
        // the desired columns follow the plan's quintic: their orders find it
        let orders = &blob[BLOB_HEAD..BLOB_HEAD + FRAME_VALUES];
        assert_eq!(orders[0], 1, "t is a line");
        assert!(orders[20..23].iter().all(|&o| o == 5), "{orders:?}");
        assert_eq!(bits(&decode_frames(&blob).expect("decodes")), bits(&frames));
        // the window's estimate sizes the buffer: close to what the flight took, and
        // the blob holds little more memory than its bytes
        let (_, row_bytes) = choose_orders(&frames);
        let data = blob.len() - (BLOB_HEAD + FRAME_VALUES + frames.len() * FRAME_VALUES / 2);
        let estimate = row_bytes * frames.len();
        assert!(
            estimate * 10 >= data * 8 && estimate * 10 <= data * 12,
            "estimated {estimate} bytes of residuals, took {data}"
        );
        assert!(blob.capacity() <= blob.len() + blob.len() / 4);
    }

    #[test]
    fn encoding_holds_little_more_memory_than_the_blob() {
        // noise the window cannot foresee: the buffer grows, then gives back the rest
        let mut frames = odd_frames(&[0.0, 1.0, -2.5, 7.0e12, f64::NAN], 500, 3);
        for (i, f) in frames.iter_mut().enumerate().take(200) {
            let t = i as f64 * 0.01;
            *f = Frame {
                t,
                position: [t.sin(), t.cos(), t * t],
                ..Frame::default()
            };
        }
        let blob = encode_frames(&frames);
        assert!(
            blob.capacity() <= blob.len() + blob.len() / 4,
            "{} of {}",
            blob.capacity(),
            blob.len()
        );
        assert_eq!(bits(&decode_frames(&blob).expect("decodes")), bits(&frames));
    }
}
