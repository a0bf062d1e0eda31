//! Piecewise-polynomial trajectory storage and evaluation.

use crate::math::lanes::Lanes;
use nalgebra::Vector3;

/// Flat outputs of the quadrotor (Mellinger & Kumar 2011) at one instant:
/// position and its first four time derivatives in xyz, plus yaw and its
/// first two derivatives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlatOutput {
    /// Position in metres.
    pub position: Vector3<f64>,
    /// Velocity in m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration in m/s².
    pub acceleration: Vector3<f64>,
    /// Jerk in m/s³.
    pub jerk: Vector3<f64>,
    /// Snap in m/s⁴.
    pub snap: Vector3<f64>,
    /// Yaw in radians (unwrapped, so it may leave `[−π, π)`).
    pub yaw: f64,
    /// Yaw rate in rad/s.
    pub yaw_rate: f64,
    /// Yaw acceleration in rad/s².
    pub yaw_acceleration: f64,
}

/// A piecewise polynomial in four dimensions (x, y, z in metres, yaw in
/// radians) over `[0, duration()]` seconds.
///
/// Segment `j` covers `[segment_starts()[j], segment_starts()[j] +
/// segment_durations()[j]]`; its coefficients for each axis are in ascending
/// powers of the local time `τ = t − segment_starts()[j]` (seconds), stored
/// flat as `[segment][axis 0..4][power 0..=degree]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewisePolynomial {
    degree: usize,
    starts: Vec<f64>,
    durations: Vec<f64>,
    coefficients: Vec<f64>,
    first: [f64; 4],
    last: [f64; 4],
    total: f64,
}

/// Value and derivatives `0..D` of the polynomial `c` (ascending powers) at
/// `x`, by repeated synthetic division (Horner), allocation free.
#[inline(always)]
fn derivatives<const D: usize>(c: &[f64], x: f64) -> [f64; D] {
    let mut d = [0.0; D];
    for &ci in c.iter().rev() {
        for r in (1..D).rev() {
            d[r] = d[r] * x + d[r - 1];
        }
        d[0] = d[0] * x + ci;
    }
    // d[r] holds p^(r)(x) / r!.
    let mut f = 1.0;
    for (r, v) in d.iter_mut().enumerate().skip(1) {
        f *= r as f64;
        *v *= f;
    }
    d
}

impl PiecewisePolynomial {
    /// Assembles a trajectory from segment start times and durations (s)
    /// and flat coefficients (`durations.len() * 4 * (degree + 1)` values);
    /// `first` and `last` are the rest points `[x, y, z, yaw]` held before and
    /// after. `starts` must be the prefix sums of `durations`.
    pub(crate) fn from_parts(
        degree: usize,
        starts: Vec<f64>,
        durations: Vec<f64>,
        coefficients: Vec<f64>,
        first: [f64; 4],
        last: [f64; 4],
    ) -> Self {
        debug_assert_eq!(coefficients.len(), durations.len() * 4 * (degree + 1));
        debug_assert_eq!(starts.len(), durations.len());
        let total = match (starts.last(), durations.last()) {
            (Some(s), Some(d)) => s + d,
            _ => 0.0,
        };
        PiecewisePolynomial {
            degree,
            starts,
            durations,
            coefficients,
            first,
            last,
            total,
        }
    }

    fn recompute_starts(&mut self) {
        self.starts.clear();
        self.starts.reserve(self.durations.len());
        let mut t = 0.0;
        for &d in &self.durations {
            self.starts.push(t);
            t += d;
        }
        self.total = t;
    }

    /// Polynomial degree (odd, 3..=15).
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Total duration in seconds.
    pub fn duration(&self) -> f64 {
        self.total
    }

    /// Number of polynomial segments (kept waypoints − 1).
    pub fn segment_count(&self) -> usize {
        self.durations.len()
    }

    /// Duration of each segment in seconds.
    pub fn segment_durations(&self) -> &[f64] {
        &self.durations
    }

    /// Start time of each segment in seconds (the first is 0); these are the
    /// times at which the kept waypoints (except the last) are reached.
    pub fn segment_starts(&self) -> &[f64] {
        &self.starts
    }

    /// Coefficients of `segment` for `axis` (0 = x, 1 = y, 2 = z in metres,
    /// 3 = yaw in radians) in ascending powers of local time in seconds
    /// (`degree + 1` values, unit m/sⁱ or rad/sⁱ for power `i`). Returns an
    /// empty slice when `segment` or `axis` is out of range.
    pub fn coefficients(&self, segment: usize, axis: usize) -> &[f64] {
        let n = self.degree + 1;
        if segment >= self.durations.len() || axis >= 4 {
            return &[];
        }
        let base = (segment * 4 + axis) * n;
        self.coefficients.get(base..base + n).unwrap_or(&[])
    }

    fn rest(point: &[f64; 4]) -> FlatOutput {
        FlatOutput {
            position: Vector3::new(point[0], point[1], point[2]),
            yaw: point[3],
            ..FlatOutput::default()
        }
    }

    /// Index of the segment containing `t`, for `0 < t < duration()`.
    fn locate(&self, t: f64) -> usize {
        self.starts
            .partition_point(|&s| s <= t)
            .saturating_sub(1)
            .min(self.durations.len().saturating_sub(1))
    }

    #[inline(always)]
    fn eval_segment(&self, segment: usize, t: f64) -> FlatOutput {
        self.eval_segment_upto::<5>(segment, t)
    }

    /// Derivatives `0..D` (D = 3: up to acceleration, D = 5: up to snap); orders not
    /// computed are zero.
    #[inline(always)]
    fn eval_segment_upto<const D: usize>(&self, segment: usize, t: f64) -> FlatOutput {
        let n = self.degree + 1;
        let base = segment * 4 * n;
        let Some(c) = self.coefficients.get(base..base + 4 * n) else {
            return FlatOutput::default();
        };
        let tau = (t - self.starts[segment]).clamp(0.0, self.durations[segment]);
        let x = derivatives::<D>(&c[..n], tau);
        let y = derivatives::<D>(&c[n..2 * n], tau);
        let z = derivatives::<D>(&c[2 * n..3 * n], tau);
        let w = derivatives::<3>(&c[3 * n..], tau);
        let at = |r: usize| {
            if r < D {
                Vector3::new(x[r], y[r], z[r])
            } else {
                Vector3::zeros()
            }
        };
        FlatOutput {
            position: at(0),
            velocity: at(1),
            acceleration: at(2),
            jerk: at(3),
            snap: at(4),
            yaw: w[0],
            yaw_rate: w[1],
            yaw_acceleration: w[2],
        }
    }

    /// Flat outputs at time `t` (s), locating the segment by binary search.
    ///
    /// For `t <= 0` (and NaN) this is the first waypoint at rest; for
    /// `t >= duration()` the last waypoint at rest (all derivatives zero).
    pub fn eval(&self, t: f64) -> FlatOutput {
        if t.is_nan() || t <= 0.0 || self.durations.is_empty() {
            return Self::rest(&self.first);
        }
        if t >= self.total {
            return Self::rest(&self.last);
        }
        self.eval_segment(self.locate(t), t)
    }

    /// Like [`eval`](Self::eval) but starts the segment search at `*cursor`
    /// and stores the segment used back into it, so a monotone sequence of
    /// queries (e.g. a 500 Hz control loop) costs O(1) per query. Any cursor
    /// value is accepted; a query earlier than the cursor's segment falls back
    /// to binary search. Allocation free.
    #[inline(always)]
    pub fn eval_from(&self, t: f64, cursor: &mut usize) -> FlatOutput {
        match self.segment_from(t, cursor) {
            Some(i) => self.eval_segment(i, t),
            None => self.rest_at(t),
        }
    }

    /// Like [`eval_from`](Self::eval_from) but only up to acceleration: `jerk` and
    /// `snap` are left zero: cheaper, for controllers without feed-forward.
    #[inline(always)]
    pub fn eval_kinematics_from(&self, t: f64, cursor: &mut usize) -> FlatOutput {
        match self.segment_from(t, cursor) {
            Some(i) => self.eval_segment_upto::<3>(i, t),
            None => self.rest_at(t),
        }
    }

    /// The rest point held before the start (also for NaN) or after the end.
    fn rest_at(&self, t: f64) -> FlatOutput {
        if t >= self.total && !self.durations.is_empty() {
            Self::rest(&self.last)
        } else {
            Self::rest(&self.first)
        }
    }

    /// The segment holding `t`, searched from `*cursor` (which is updated); `None`
    /// before the start, after the end, or for NaN (see [`Self::rest_at`]).
    #[inline(always)]
    fn segment_from(&self, t: f64, cursor: &mut usize) -> Option<usize> {
        let count = self.durations.len();
        if t.is_nan() || t <= 0.0 || count == 0 {
            *cursor = 0;
            return None;
        }
        if t >= self.total {
            *cursor = count - 1;
            return None;
        }
        let mut i = (*cursor).min(count - 1);
        if t < self.starts[i] {
            i = self.locate(t);
        } else {
            let mut steps = 0;
            while i + 1 < count && self.starts[i + 1] <= t {
                i += 1;
                steps += 1;
                if steps == 8 {
                    i = self.locate(t);
                    break;
                }
            }
        }
        *cursor = i;
        Some(i)
    }

    /// Scales time uniformly by `alpha` (> 1 slows down): durations become
    /// `alpha·T` and coefficient `c_j` becomes `c_j / alpha^j`, which maps the
    /// trajectory exactly onto `t ↦ p(t / alpha)`; the path is unchanged,
    /// velocity scales by `1/alpha`, acceleration by `1/alpha²`. A
    /// non-positive or non-finite `alpha` is ignored.
    pub fn scale_time(&mut self, alpha: f64) {
        if !(alpha > 0.0 && alpha.is_finite()) {
            return;
        }
        let inv = 1.0 / alpha;
        for segment in self.coefficients.chunks_exact_mut(self.degree + 1) {
            let mut f = 1.0;
            for c in segment.iter_mut() {
                *c *= f;
                f *= inv;
            }
        }
        for d in &mut self.durations {
            *d *= alpha;
        }
        self.recompute_starts();
    }
}

/// The most coefficients a segment has (degree 15).
const MAX_COEFFS: usize = 16;

/// Position, velocity and acceleration of all four axes at once, on lanes
/// (`[x, y, z, yaw]`), for a monotone sequence of queries such as a control loop.
///
/// It keeps the current segment's coefficients arranged by power, with those of the
/// velocity and acceleration pre-multiplied, so a query is three short Horner loops on
/// four lanes. The values agree with [`PiecewisePolynomial::eval_kinematics_from`] to
/// rounding (tested), and are the same bits on any [`Lanes`] implementation.
#[derive(Clone, Debug)]
pub struct KinematicsCursor<L> {
    cursor: usize,
    loaded: Option<usize>,
    start: f64,
    duration: f64,
    n: usize,
    pos: [L; MAX_COEFFS],
    vel: [L; MAX_COEFFS],
    acc: [L; MAX_COEFFS],
}

impl<L: Lanes> Default for KinematicsCursor<L> {
    fn default() -> Self {
        let z = L::splat(0.0);
        KinematicsCursor {
            cursor: 0,
            loaded: None,
            start: 0.0,
            duration: 0.0,
            n: 0,
            pos: [z; MAX_COEFFS],
            vel: [z; MAX_COEFFS],
            acc: [z; MAX_COEFFS],
        }
    }
}

impl<L: Lanes> KinematicsCursor<L> {
    /// The segment of the last query (as the `cursor` of
    /// [`PiecewisePolynomial::eval_from`]).
    pub fn segment(&self) -> usize {
        self.cursor
    }

    fn load(&mut self, traj: &PiecewisePolynomial, segment: usize) {
        let n = (traj.degree + 1).min(MAX_COEFFS);
        let c = |axis: usize, j: usize| traj.coefficients(segment, axis).get(j).copied();
        let lanes = |j: usize, f: f64| {
            let at = |axis| c(axis, j).unwrap_or(0.0) * f;
            L::new(at(0), at(1), at(2), at(3))
        };
        for j in 0..n {
            self.pos[j] = lanes(j, 1.0);
            if j + 1 < n {
                self.vel[j] = lanes(j + 1, (j + 1) as f64);
            }
            if j + 2 < n {
                self.acc[j] = lanes(j + 2, ((j + 1) * (j + 2)) as f64);
            }
        }
        self.n = n;
        self.start = traj.starts[segment];
        self.duration = traj.durations[segment];
        self.loaded = Some(segment);
    }

    /// Flat outputs up to acceleration at `t` (s); `jerk` and `snap` are zero. Before
    /// the start and after the end, the rest points as in
    /// [`PiecewisePolynomial::eval`].
    #[inline(always)]
    pub fn eval(&mut self, traj: &PiecewisePolynomial, t: f64) -> FlatOutput {
        let Some(i) = traj.segment_from(t, &mut self.cursor) else {
            return traj.rest_at(t);
        };
        if self.loaded != Some(i) {
            self.load(traj, i);
        }
        let n = self.n;
        let tau = L::splat((t - self.start).clamp(0.0, self.duration));
        let horner = |c: &[L]| {
            let mut it = c.iter().rev();
            let first = it.next().copied().unwrap_or(L::splat(0.0));
            it.fold(first, |acc, ci| acc.mul(tau).add(*ci))
        };
        let p = horner(&self.pos[..n]).to_array();
        let v = horner(&self.vel[..n.saturating_sub(1)]).to_array();
        let a = horner(&self.acc[..n.saturating_sub(2)]).to_array();
        FlatOutput {
            position: Vector3::new(p[0], p[1], p[2]),
            velocity: Vector3::new(v[0], v[1], v[2]),
            acceleration: Vector3::new(a[0], a[1], a[2]),
            jerk: Vector3::zeros(),
            snap: Vector3::zeros(),
            yaw: p[3],
            yaw_rate: v[3],
            yaw_acceleration: a[3],
        }
    }
}
