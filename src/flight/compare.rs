//! Two flights' paths against each other: how far apart they are over the time both were
//! flying, axis by axis, and the delay that best lines one up with the other.
//!
//! Both paths are read on one grid of times, every [`CompareSettings::grid_step_s`] from
//! the start of their common span, each linearly interpolated between its own samples.
//! The differences (A − B) at zero shift are the figures reported; the delay is searched
//! for and reported beside them, with the RMS the paths would have if it were taken
//! out, never in their place.
//!
//! The delay `d` is the shift at which path B at `t − d` best matches path A at `t`
//! (least mean square difference): positive when B reaches A's positions `d` earlier (B
//! runs ahead), negative when B lags. It is searched over ±[`CompareSettings::max_delay_s`]
//! at every grid step, then around the best of those at a tenth of a step, then placed
//! between those fine shifts by the parabola through the best one and its neighbours. A
//! shift is tried as `A(t + d/2)` against `B(t − d/2)` on the grid, so the search treats
//! the two paths alike: swapping them negates the delay and changes no other figure. A
//! shift counts only when it leaves at least half of the zero-shift samples (and two)
//! in common, so that a sliver of overlap at a far shift cannot win by being short.

use super::telemetry::Frame;

/// Grid step of a comparison (s): every 10 ms.
pub const COMPARE_GRID_STEP_S: f64 = 0.01;

/// Largest delay a comparison searches for (s), either way.
pub const COMPARE_MAX_DELAY_S: f64 = 2.0;

/// The refinement searches around the best grid shift at this fraction of a step.
const FINE_STEPS_PER_GRID_STEP: i64 = 10;

/// Most grid samples one comparison reads: ten hours at the default step, far beyond any
/// flight the service flies or imports.
pub const MAX_COMPARE_SAMPLES: usize = 3_600_000;

/// One sample of a path: a time and a position.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathSample {
    /// Time (s).
    pub t: f64,
    /// Position (m, world).
    pub position: [f64; 3],
}

impl From<&Frame> for PathSample {
    fn from(f: &Frame) -> Self {
        PathSample {
            t: f.t,
            position: f.position,
        }
    }
}

/// How a comparison samples and searches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompareSettings {
    /// Spacing of the common grid (s); finite and positive.
    pub grid_step_s: f64,
    /// The delay is searched in ±this (s); finite and not negative.
    pub max_delay_s: f64,
}

impl Default for CompareSettings {
    fn default() -> Self {
        CompareSettings {
            grid_step_s: COMPARE_GRID_STEP_S,
            max_delay_s: COMPARE_MAX_DELAY_S,
        }
    }
}

/// Difference along one axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisDifference {
    /// Root mean square of the difference (m).
    pub rms_m: f64,
    /// Largest absolute difference (m).
    pub max_m: f64,
}

/// What a comparison of two paths found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathComparison {
    /// The common span `[t0, t1]` (s): from the later start to the earlier end.
    pub span_s: [f64; 2],
    /// Grid samples in the common span (`t0`, `t0 + step`, … up to `t1`).
    pub samples: usize,
    /// Spacing of the grid (s).
    pub grid_step_s: f64,
    /// RMS of the distance between the paths at zero shift (m).
    pub position_rms_m: f64,
    /// Largest distance between the paths at zero shift (m).
    pub position_max_m: f64,
    /// Grid time of that largest distance (s); the first, when it is reached more than
    /// once.
    pub max_at_s: f64,
    /// The difference along x, y and z at zero shift.
    pub per_axis: [AxisDifference; 3],
    /// The delay that best aligns B to A (s): B at `t − delay_s` best matches A at `t`.
    pub delay_s: f64,
    /// RMS of the distance between A at `t` and B at `t − delay_s` (m).
    pub rms_after_delay_m: f64,
    /// Grid samples the paths have in common at that delay.
    pub samples_after_delay: usize,
    /// The delay was searched in ±this (s).
    pub max_delay_s: f64,
    /// The span of A's usable samples (s).
    pub span_a_s: [f64; 2],
    /// The span of B's usable samples (s).
    pub span_b_s: [f64; 2],
}

/// Which of the two paths.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathSide {
    /// The first path.
    A,
    /// The second path.
    B,
}

impl std::fmt::Display for PathSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PathSide::A => "A",
            PathSide::B => "B",
        })
    }
}

/// Why two paths could not be compared.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// A path has no sample with a finite time and position.
    #[error("path {0} has no sample with a finite time and position")]
    NoSamples(PathSide),
    /// The paths share fewer than two grid samples of time.
    #[error(
        "path A spans t = [{}, {}] s and path B t = [{}, {}] s: they have fewer than two \
         samples {step_s} s apart in common",
        a[0], a[1], b[0], b[1]
    )]
    NoCommonSpan {
        /// A's span (s).
        a: [f64; 2],
        /// B's span (s).
        b: [f64; 2],
        /// The grid step (s).
        step_s: f64,
    },
    /// The common span holds more grid samples than [`MAX_COMPARE_SAMPLES`].
    #[error(
        "the common span holds {samples} samples, more than the {MAX_COMPARE_SAMPLES} compared at most"
    )]
    TooLong {
        /// Samples the span would hold.
        samples: f64,
    },
    /// A setting is out of range.
    #[error("{0}")]
    Settings(&'static str),
}

/// The samples of a path that can be read: those with a finite time and position, each
/// later than the one kept before it (a repeated or earlier time is dropped).
pub fn usable_samples(samples: &[PathSample]) -> Vec<PathSample> {
    let mut out: Vec<PathSample> = Vec::with_capacity(samples.len());
    for s in samples {
        if !(s.t.is_finite() && s.position.iter().all(|x| x.is_finite())) {
            continue;
        }
        if out.last().is_some_and(|p| s.t <= p.t) {
            continue;
        }
        out.push(*s);
    }
    out
}

/// Compare two flights' frames with the default settings (see [`compare_paths`]).
pub fn compare_frames(a: &[Frame], b: &[Frame]) -> Result<PathComparison, CompareError> {
    let a: Vec<PathSample> = a.iter().map(PathSample::from).collect();
    let b: Vec<PathSample> = b.iter().map(PathSample::from).collect();
    compare_paths(&a, &b, &CompareSettings::default())
}

/// Compare path A with path B (the module's documentation says how). Samples that are not
/// usable ([`usable_samples`]) are left out.
pub fn compare_paths(
    a: &[PathSample],
    b: &[PathSample],
    settings: &CompareSettings,
) -> Result<PathComparison, CompareError> {
    let h = settings.grid_step_s;
    if !(h.is_finite() && h > 0.0) {
        return Err(CompareError::Settings(
            "the grid step must be finite and positive",
        ));
    }
    if !(settings.max_delay_s.is_finite() && settings.max_delay_s >= 0.0) {
        return Err(CompareError::Settings(
            "the largest delay must be finite and not negative",
        ));
    }
    let a = usable_samples(a);
    let b = usable_samples(b);
    let (Some(a_first), Some(a_last)) = (a.first(), a.last()) else {
        return Err(CompareError::NoSamples(PathSide::A));
    };
    let (Some(b_first), Some(b_last)) = (b.first(), b.last()) else {
        return Err(CompareError::NoSamples(PathSide::B));
    };
    let span_a = [a_first.t, a_last.t];
    let span_b = [b_first.t, b_last.t];
    let t0 = span_a[0].max(span_b[0]);
    let t1 = span_a[1].min(span_b[1]);
    let no_span = || CompareError::NoCommonSpan {
        a: span_a,
        b: span_b,
        step_s: h,
    };
    if t1 < t0 {
        return Err(no_span());
    }
    let estimate = ((t1 - t0) / h).floor() + 1.0;
    if !estimate.is_finite() || estimate > MAX_COMPARE_SAMPLES as f64 {
        return Err(CompareError::TooLong { samples: estimate });
    }
    let grid = Grid { t0, h };
    let samples = grid.count_up_to(t1, estimate as usize);
    if samples < 2 {
        return Err(no_span());
    }
    let paths = Paths { a: &a, b: &b, grid };
    let zero = paths.at_shift(0.0);
    let need = (samples / 2).max(2);
    let (delay_s, after) = paths.best_shift(settings.max_delay_s, need, zero);
    let rms = |sum_sq: f64, n: usize| (sum_sq / n as f64).sqrt();
    let n = zero.n.max(1);
    let per_axis = std::array::from_fn(|i| AxisDifference {
        rms_m: rms(zero.axis_sum_sq[i], n),
        max_m: zero.axis_max[i],
    });
    Ok(PathComparison {
        span_s: [t0, t1],
        samples: zero.n,
        grid_step_s: h,
        position_rms_m: rms(zero.sum_sq, n),
        position_max_m: zero.max,
        max_at_s: zero.max_at,
        per_axis,
        delay_s,
        rms_after_delay_m: rms(after.sum_sq, after.n.max(1)),
        samples_after_delay: after.n,
        max_delay_s: settings.max_delay_s,
        span_a_s: span_a,
        span_b_s: span_b,
    })
}

/// The times of the grid: `t0 + k·h` for every integer `k` (negative too, for shifts).
#[derive(Clone, Copy, Debug)]
struct Grid {
    t0: f64,
    h: f64,
}

impl Grid {
    fn time(&self, k: i64) -> f64 {
        self.t0 + k as f64 * self.h
    }

    /// How many of `t0, t0 + h, …` are at or before `t1`, starting from an estimate.
    fn count_up_to(&self, t1: f64, estimate: usize) -> usize {
        let mut n = estimate as i64;
        while self.time(n) <= t1 {
            n += 1;
        }
        while n > 0 && self.time(n - 1) > t1 {
            n -= 1;
        }
        n.max(0) as usize
    }
}

/// Sums of the differences at one shift.
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    n: usize,
    sum_sq: f64,
    axis_sum_sq: [f64; 3],
    max: f64,
    max_at: f64,
    axis_max: [f64; 3],
}

impl Sums {
    fn mean_sq(&self) -> f64 {
        self.sum_sq / self.n as f64
    }
}

/// A path read at increasing times, linearly between its samples.
struct Reader<'a> {
    s: &'a [PathSample],
    /// The segment last read from: `s[i]` to `s[i + 1]`.
    i: usize,
}

impl<'a> Reader<'a> {
    fn new(s: &'a [PathSample]) -> Self {
        Reader { s, i: 0 }
    }

    /// The position at `t`; `None` outside the path's span.
    fn at(&mut self, t: f64) -> Option<[f64; 3]> {
        let s = self.s;
        let (first, last) = (s.first()?, s.last()?);
        if !(t >= first.t && t <= last.t) {
            return None;
        }
        if s.len() == 1 {
            return Some(first.position);
        }
        let segments = s.len() - 1;
        if self.i >= segments || s[self.i].t > t {
            self.i = s.partition_point(|p| p.t <= t).saturating_sub(1);
        }
        while self.i + 1 < segments && s[self.i + 1].t <= t {
            self.i += 1;
        }
        let i = self.i.min(segments - 1);
        let (p, q) = (&s[i], &s[i + 1]);
        // exact at either end: p at u = 0, q at u = 1
        let u = (t - p.t) / (q.t - p.t);
        Some(std::array::from_fn(|k| {
            (1.0 - u) * p.position[k] + u * q.position[k]
        }))
    }
}

/// The two paths on their grid.
struct Paths<'a> {
    a: &'a [PathSample],
    b: &'a [PathSample],
    grid: Grid,
}

impl Paths<'_> {
    /// The differences `A(t + d/2) − B(t − d/2)` over the grid times `t` at which both
    /// are defined, in increasing `t`.
    fn at_shift(&self, d: f64) -> Sums {
        let half = d / 2.0;
        let (a, b) = (self.a, self.b);
        let (Some(a0), Some(a1), Some(b0), Some(b1)) = (a.first(), a.last(), b.first(), b.last())
        else {
            return Sums::default();
        };
        let lo = (a0.t - half).max(b0.t + half);
        let hi = (a1.t - half).min(b1.t + half);
        let mut out = Sums::default();
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return out;
        }
        let g = self.grid;
        // one step wider each way than the bounds: the reads below decide
        let k_lo = ((lo - g.t0) / g.h).ceil() as i64 - 1;
        let k_hi = ((hi - g.t0) / g.h).floor() as i64 + 1;
        let mut ra = Reader::new(a);
        let mut rb = Reader::new(b);
        for k in k_lo..=k_hi {
            let t = g.time(k);
            let (Some(pa), Some(pb)) = (ra.at(t + half), rb.at(t - half)) else {
                continue;
            };
            let e: [f64; 3] = std::array::from_fn(|i| pa[i] - pb[i]);
            let sq = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
            out.n += 1;
            out.sum_sq += sq;
            for ((sum, max), e) in out.axis_sum_sq.iter_mut().zip(&mut out.axis_max).zip(e) {
                *sum += e * e;
                *max = max.max(e.abs());
            }
            let dist = sq.sqrt();
            if dist > out.max || out.n == 1 {
                out.max = dist;
                out.max_at = t;
            }
        }
        out
    }

    /// The mean square difference at shift `m·step`, when at least `need` samples remain
    /// in common there.
    fn cost(&self, m: i64, step: f64, need: usize) -> Option<(f64, Sums)> {
        let sums = self.at_shift(m as f64 * step);
        (sums.n >= need && sums.n > 0).then(|| (sums.mean_sq(), sums))
    }

    /// The best of the shifts `m·step` for `m` in `range`: least mean square, then
    /// nearest to zero.
    fn best_of(
        &self,
        range: std::ops::RangeInclusive<i64>,
        step: f64,
        need: usize,
    ) -> Option<(i64, f64)> {
        let mut best: Option<(i64, f64)> = None;
        for m in range {
            let Some((c, _)) = self.cost(m, step, need) else {
                continue;
            };
            let better = match best {
                None => true,
                Some((bm, bc)) => c < bc || (c == bc && m.unsigned_abs() < bm.unsigned_abs()),
            };
            if better {
                best = Some((m, c));
            }
        }
        best
    }

    /// The delay and the sums at it: the best grid shift within ±`max_delay`, refined.
    /// `zero` is the zero shift's sums, the answer when nothing beats it.
    fn best_shift(&self, max_delay: f64, need: usize, zero: Sums) -> (f64, Sums) {
        let h = self.grid.h;
        let reach = (max_delay / h).floor().min(i64::MAX as f64 / 4.0) as i64;
        let Some((coarse, _)) = self.best_of(-reach..=reach, h, need) else {
            return (0.0, zero);
        };
        let fine_step = h / FINE_STEPS_PER_GRID_STEP as f64;
        let centre = coarse * FINE_STEPS_PER_GRID_STEP;
        let fine_reach = (max_delay / fine_step).floor() as i64;
        let lo = (centre - FINE_STEPS_PER_GRID_STEP).max(-fine_reach);
        let hi = (centre + FINE_STEPS_PER_GRID_STEP).min(fine_reach);
        let Some((fine, c0)) = self.best_of(lo..=hi, fine_step, need) else {
            return (0.0, zero);
        };
        let mut delay = fine as f64 * fine_step;
        if c0 > 0.0
            && let (Some((cm, _)), Some((cp, _))) = (
                self.cost(fine - 1, fine_step, need),
                self.cost(fine + 1, fine_step, need),
            )
        {
            // the vertex of the parabola through the three; written so that swapping
            // the paths (which mirrors cm and cp) negates it exactly
            let curvature = (cm + cp) - 2.0 * c0;
            let offset = 0.5 * (cm - cp) / curvature * fine_step;
            if curvature > 0.0 && offset.is_finite() && offset.abs() <= 0.5 * fine_step {
                let refined = delay + offset;
                if refined.abs() <= max_delay {
                    delay = refined;
                }
            }
        }
        if delay == 0.0 {
            return (0.0, zero);
        }
        let at = self.at_shift(delay);
        if at.n >= need {
            (delay, at)
        } else {
            (
                fine as f64 * fine_step,
                self.at_shift(fine as f64 * fine_step),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A path through 3-D space, varied enough that no shift looks like another.
    fn wiggle(t: f64) -> [f64; 3] {
        [
            (0.9 * t).sin() + 0.3 * (2.3 * t).cos(),
            0.5 * t + 0.2 * (1.7 * t).sin(),
            1.0 + 0.4 * (0.6 * t).cos(),
        ]
    }

    fn sampled(f: impl Fn(f64) -> [f64; 3], t0: f64, t1: f64, rate_hz: f64) -> Vec<PathSample> {
        let n = ((t1 - t0) * rate_hz).round() as usize;
        (0..=n)
            .map(|i| {
                let t = t0 + i as f64 / rate_hz;
                PathSample { t, position: f(t) }
            })
            .collect()
    }

    fn compare(a: &[PathSample], b: &[PathSample]) -> PathComparison {
        compare_paths(a, b, &CompareSettings::default()).expect("comparable")
    }

    #[test]
    fn identical_paths_differ_by_nothing_at_no_delay() {
        let a = sampled(wiggle, 0.0, 10.0, 100.0);
        let c = compare(&a, &a);
        assert_eq!(c.position_rms_m, 0.0);
        assert_eq!(c.position_max_m, 0.0);
        assert_eq!(c.delay_s, 0.0);
        assert_eq!(c.rms_after_delay_m, 0.0);
        for axis in c.per_axis {
            assert_eq!(axis, AxisDifference::default());
        }
        assert_eq!(c.span_s, [0.0, 10.0]);
        assert_eq!(c.samples, 1001, "every 10 ms from 0 to 10 s, both ends");
        assert_eq!(c.samples_after_delay, c.samples);
    }

    #[test]
    fn a_path_ahead_by_0_3_s_has_delay_0_3_and_nothing_left_after_it() {
        let a = sampled(wiggle, 0.0, 12.0, 100.0);
        // B reaches each of A's positions 0.3 s earlier: B at t − 0.3 is A at t
        let b = sampled(|t| wiggle(t + 0.3), 0.0, 12.0, 100.0);
        let c = compare(&a, &b);
        assert!(
            (c.delay_s - 0.3).abs() <= COMPARE_GRID_STEP_S,
            "delay {}",
            c.delay_s
        );
        assert!(c.rms_after_delay_m < 1e-3, "{}", c.rms_after_delay_m);
        assert!(
            c.position_rms_m > 0.05,
            "the difference at zero shift is kept: {}",
            c.position_rms_m
        );
        assert!(c.position_rms_m > 50.0 * c.rms_after_delay_m);
    }

    #[test]
    fn a_path_behind_by_0_3_s_has_delay_minus_0_3() {
        let a = sampled(wiggle, 0.0, 12.0, 100.0);
        // B is A delayed: it reaches each of A's positions 0.3 s later
        let b = sampled(|t| wiggle(t - 0.3), 0.0, 12.0, 100.0);
        let c = compare(&a, &b);
        assert!(
            (c.delay_s + 0.3).abs() <= COMPARE_GRID_STEP_S,
            "delay {}",
            c.delay_s
        );
        assert!(c.rms_after_delay_m < 1e-3, "{}", c.rms_after_delay_m);
    }

    #[test]
    fn the_refined_delay_finds_a_delay_between_grid_steps() {
        // sampled at 250 Hz, so that 0.1234 s is between grid and fine steps alike
        let a = sampled(wiggle, 0.0, 12.0, 250.0);
        let b = sampled(|t| wiggle(t + 0.1234), 0.0, 12.0, 250.0);
        let c = compare(&a, &b);
        assert!((c.delay_s - 0.1234).abs() < 2e-4, "delay {}", c.delay_s);
    }

    #[test]
    fn an_offset_along_y_shows_on_y_alone() {
        let a = sampled(wiggle, 0.0, 8.0, 100.0);
        let b: Vec<PathSample> = a
            .iter()
            .map(|s| PathSample {
                t: s.t,
                position: [s.position[0], s.position[1] + 0.1, s.position[2]],
            })
            .collect();
        let c = compare(&a, &b);
        let [x, y, z] = c.per_axis;
        assert!((y.rms_m - 0.1).abs() < 1e-12, "{y:?}");
        assert!((y.max_m - 0.1).abs() < 1e-12, "{y:?}");
        assert_eq!((x.rms_m, x.max_m), (0.0, 0.0));
        assert_eq!((z.rms_m, z.max_m), (0.0, 0.0));
        assert!((c.position_rms_m - 0.1).abs() < 1e-12);
        assert!((c.position_max_m - 0.1).abs() < 1e-12);
        // B's path drifts along y, so a shift can hide part of the offset: reported
        // beside the figures above, which it does not change
        assert!(c.rms_after_delay_m <= c.position_rms_m);
    }

    #[test]
    fn the_figures_are_over_the_common_span_only() {
        let a = sampled(|t| [t, 0.0, 0.0], 0.0, 5.0, 100.0);
        // B starts 2 s later and ends 1 s later, 1 m off along z
        let b = sampled(|t| [t, 0.0, 1.0], 2.0, 6.0, 50.0);
        let c = compare(&a, &b);
        assert_eq!(c.span_s, [2.0, 5.0]);
        assert_eq!(c.span_a_s, [0.0, 5.0]);
        assert_eq!(c.span_b_s, [2.0, 6.0]);
        assert_eq!(c.samples, 301);
        assert!((c.position_rms_m - 1.0).abs() < 1e-12);
        assert!((c.per_axis[2].rms_m - 1.0).abs() < 1e-12);
        assert!(c.per_axis[0].max_m < 1e-12);
        assert!(c.max_at_s >= 2.0 && c.max_at_s <= 5.0);
    }

    #[test]
    fn the_largest_difference_is_found_where_it_is() {
        let a = sampled(|_| [0.0, 0.0, 1.0], 0.0, 4.0, 100.0);
        let b = sampled(
            |t| [0.0, 0.0, 1.0 + (-(t - 2.5) * (t - 2.5) * 20.0).exp()],
            0.0,
            4.0,
            100.0,
        );
        let c = compare(&a, &b);
        assert!((c.max_at_s - 2.5).abs() < 1e-9, "{}", c.max_at_s);
        assert!((c.position_max_m - 1.0).abs() < 1e-9);
        assert!((c.per_axis[2].max_m - 1.0).abs() < 1e-9);
    }

    #[test]
    fn paths_without_a_common_span_are_refused_with_both_spans() {
        let a = sampled(wiggle, 0.0, 3.0, 100.0);
        let b = sampled(wiggle, 5.0, 9.0, 100.0);
        let e = compare_paths(&a, &b, &CompareSettings::default()).expect_err("apart");
        assert_eq!(
            e,
            CompareError::NoCommonSpan {
                a: [0.0, 3.0],
                b: [5.0, 9.0],
                step_s: COMPARE_GRID_STEP_S
            }
        );
        let text = e.to_string();
        assert!(text.contains("[0, 3]") && text.contains("[5, 9]"), "{text}");
        // touching at one instant is one sample: still too few
        let c = sampled(wiggle, 3.0, 4.0, 100.0);
        assert!(matches!(
            compare_paths(&a, &c, &CompareSettings::default()),
            Err(CompareError::NoCommonSpan { .. })
        ));
        // overlapping by less than one step too
        let d = sampled(wiggle, 2.995, 4.0, 1000.0);
        assert!(matches!(
            compare_paths(&a, &d, &CompareSettings::default()),
            Err(CompareError::NoCommonSpan { .. })
        ));
    }

    #[test]
    fn unusable_samples_are_left_out_and_an_empty_path_is_named() {
        let mut a = sampled(wiggle, 0.0, 3.0, 100.0);
        a.insert(
            10,
            PathSample {
                t: f64::NAN,
                position: [0.0; 3],
            },
        );
        a.insert(
            20,
            PathSample {
                t: a[19].t,
                position: [9.0; 3],
            },
        );
        a.insert(
            30,
            PathSample {
                t: 1.0,
                position: [f64::INFINITY, 0.0, 0.0],
            },
        );
        let clean = sampled(wiggle, 0.0, 3.0, 100.0);
        let c = compare(&a, &clean);
        assert_eq!(c.position_max_m, 0.0, "{c:?}");
        let bad = [PathSample {
            t: f64::NAN,
            position: [0.0; 3],
        }];
        assert_eq!(
            compare_paths(&[], &clean, &CompareSettings::default()),
            Err(CompareError::NoSamples(PathSide::A))
        );
        assert_eq!(
            compare_paths(&clean, &bad, &CompareSettings::default()),
            Err(CompareError::NoSamples(PathSide::B))
        );
    }

    #[test]
    fn bad_settings_are_refused() {
        let a = sampled(wiggle, 0.0, 3.0, 100.0);
        for s in [
            CompareSettings {
                grid_step_s: 0.0,
                ..CompareSettings::default()
            },
            CompareSettings {
                grid_step_s: f64::NAN,
                ..CompareSettings::default()
            },
            CompareSettings {
                max_delay_s: -1.0,
                ..CompareSettings::default()
            },
        ] {
            assert!(matches!(
                compare_paths(&a, &a, &s),
                Err(CompareError::Settings(_))
            ));
        }
        let far = [
            PathSample {
                t: 0.0,
                position: [0.0; 3],
            },
            PathSample {
                t: 1e9,
                position: [0.0; 3],
            },
        ];
        assert!(matches!(
            compare_paths(&far, &far, &CompareSettings::default()),
            Err(CompareError::TooLong { .. })
        ));
    }

    #[test]
    fn frames_compare_by_their_positions() {
        let frame = |t: f64, x: f64| Frame {
            t,
            position: [x, 0.0, 0.0],
            ..Frame::default()
        };
        let a: Vec<Frame> = (0..=100).map(|i| frame(i as f64 * 0.01, 0.0)).collect();
        let b: Vec<Frame> = (0..=100).map(|i| frame(i as f64 * 0.01, 0.25)).collect();
        let c = compare_frames(&a, &b).expect("comparable");
        assert!((c.per_axis[0].rms_m - 0.25).abs() < 1e-12);
        assert_eq!(c.samples, 101);
    }

    /// A path of a few random knots, sampled at a random rate.
    fn path() -> impl Strategy<Value = Vec<PathSample>> {
        (
            -5.0f64..5.0,
            1.0f64..6.0,
            20.0f64..300.0,
            proptest::collection::vec(proptest::array::uniform3(-3.0f64..3.0), 2..8),
        )
            .prop_map(|(t0, len, rate, knots)| {
                let n = (len * rate) as usize;
                (0..=n)
                    .map(|i| {
                        let t = t0 + i as f64 / rate;
                        let u = (t - t0) / len * (knots.len() - 1) as f64;
                        let j = (u.floor() as usize).min(knots.len() - 2);
                        let f = u - j as f64;
                        let position =
                            std::array::from_fn(|k| knots[j][k] * (1.0 - f) + knots[j + 1][k] * f);
                        PathSample { t, position }
                    })
                    .collect()
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn figures_are_finite_rms_within_max_and_swapping_negates_the_delay(
            a in path(),
            b in path(),
        ) {
            let s = CompareSettings::default();
            let ab = compare_paths(&a, &b, &s);
            let ba = compare_paths(&b, &a, &s);
            match (ab, ba) {
                (Ok(ab), Ok(ba)) => {
                    let all = [
                        ab.position_rms_m, ab.position_max_m, ab.max_at_s, ab.delay_s,
                        ab.rms_after_delay_m, ab.per_axis[0].rms_m, ab.per_axis[1].rms_m,
                        ab.per_axis[2].rms_m, ab.per_axis[0].max_m, ab.per_axis[1].max_m,
                        ab.per_axis[2].max_m,
                    ];
                    prop_assert!(all.iter().all(|x| x.is_finite()), "{:?}", ab);
                    prop_assert!(ab.position_rms_m <= ab.position_max_m * (1.0 + 1e-12));
                    for axis in ab.per_axis {
                        prop_assert!(axis.rms_m <= axis.max_m * (1.0 + 1e-12));
                        prop_assert!(axis.max_m <= ab.position_max_m * (1.0 + 1e-12));
                    }
                    prop_assert!(ab.rms_after_delay_m <= ab.position_rms_m * (1.0 + 1e-9) + 1e-12,
                        "the delay found is no worse than none: {:?}", ab);
                    prop_assert!(ab.delay_s.abs() <= s.max_delay_s);
                    prop_assert!(ab.samples >= 2);
                    // swapped: the same figures, the delay negated
                    prop_assert_eq!(ba.delay_s, -ab.delay_s);
                    prop_assert_eq!(ba.position_rms_m, ab.position_rms_m);
                    prop_assert_eq!(ba.position_max_m, ab.position_max_m);
                    prop_assert_eq!(ba.rms_after_delay_m, ab.rms_after_delay_m);
                    prop_assert_eq!(ba.per_axis, ab.per_axis);
                    prop_assert_eq!(ba.span_s, ab.span_s);
                    prop_assert_eq!(ba.samples, ab.samples);
                }
                (Err(CompareError::NoCommonSpan { a: sa, b: sb, .. }),
                 Err(CompareError::NoCommonSpan { a: sb2, b: sa2, .. })) => {
                    prop_assert_eq!((sa, sb), (sa2, sb2));
                    prop_assert!(sa[1].min(sb[1]) - sa[0].max(sb[0]) < s.grid_step_s * (1.0 + 1e-9));
                }
                (x, y) => prop_assert!(false, "one way {:?}, the other {:?}", x, y),
            }
        }

        #[test]
        fn a_shifted_copy_is_found_at_its_shift(
            a in path(),
            shift in -1.5f64..1.5,
        ) {
            // B(t) = A(t + shift), sampled where A is: B at t − shift is A at t
            let b: Vec<PathSample> = a
                .iter()
                .map(|s| PathSample { t: s.t - shift, position: s.position })
                .collect();
            let c = compare_paths(&a, &b, &CompareSettings::default());
            if let Ok(c) = c {
                prop_assert!(c.rms_after_delay_m <= c.position_rms_m * (1.0 + 1e-9) + 1e-12);
                if c.samples_after_delay >= 2 {
                    prop_assert!(c.rms_after_delay_m < 0.05 + 0.05 * c.position_rms_m,
                        "shift {} found {}: {:?}", shift, c.delay_s, c);
                }
            }
        }
    }
}
