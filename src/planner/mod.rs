//! Trajectory planner: minimum-derivative piecewise polynomials through
//! waypoints, with thrust feasibility checking for a quadrotor.
//!
//! [`plan`] turns waypoints (x, y, z in metres, z up; yaw in radians) into a
//! [`PiecewisePolynomial`] of odd degree `2k − 1` in x, y, z and yaw:
//!
//! 1. **Validation**: every coordinate finite (the error names the index and
//!    field), degree odd in `3..=15`, options and vehicle parameters in range.
//! 2. **Clean-up** (see [`Removal`]): yaw is unwrapped along the input (each
//!    yaw replaced by the congruent value within `[−π, π)` of the previous
//!    one); consecutive duplicates (xyz within `duplicate_tolerance_m` and
//!    the same yaw) are dropped keeping the first; optionally, interior points
//!    whose 4-D (xyz, yaw) second difference is negligible relative to the
//!    neighbouring steps are dropped (equally spaced collinear samples),
//!    judged on the deduplicated sequence. A point is kept anyway if dropping
//!    it would leave more than π of yaw between consecutive kept waypoints,
//!    so every kept yaw is within π of the previous one and long turns are
//!    not folded back by the unwrapping.
//! 3. **Time allocation** per segment ([`TimeAllocation`]: the seed report's
//!    eq. 28 log rule, constant speed, or explicit input durations, which add
//!    up when segments merge), times [`PlannerOptions::time_scale`].
//! 4. **Spline**: every kept waypoint interpolated, at rest (derivatives
//!    `1..k` zero) at both ends. [`Continuity::Smooth`] makes derivatives
//!    `1..=2k−2` continuous, which characterises the minimiser of `Σ∫(p⁽ᵏ⁾)² dt`
//!    through the waypoints at the given times (minimum jerk for degree 5,
//!    minimum snap for degree 7; Mellinger & Kumar 2011). It is solved in
//!    two-point Hermite form with the interior derivatives as unknowns, whose
//!    stationarity conditions form a block-tridiagonal system (the banded
//!    structure also exploited by Wang et al.'s MINCO), factored once by
//!    block LDLᵀ in time and memory linear in the number of waypoints; see
//!    the `solve` submodule for scaling, refinement and accuracy.
//!    [`Continuity::Stop`] comes to rest at every waypoint (independent
//!    Hermite segments, no solve).
//! 5. **Feasibility** (differential flatness): the collective thrust needed
//!    is `m‖a(t) + g e3‖`. Its peak is taken over samples at both ends of
//!    every segment plus `feasibility_samples_per_segment` (default 8)
//!    equally spaced interior points, and compared with the vehicle's
//!    maximum. With [`PlannerOptions::thrust_margin`] the whole plan is slowed
//!    down uniformly by the smallest sufficient factor (exact per-sample
//!    solve; uniform time scaling maps the spline exactly).
//! 6. **Envelope** excess of the sampled path over the kept waypoints'
//!    bounding box, and the planned arc length (8-point Gauss–Legendre
//!    quadrature of the speed per segment).
//!
//! Interior samples whose values provably cannot raise any reported maximum
//! are skipped: a segment's Bernstein control points bound its position,
//! velocity and acceleration (convex hull property), so the reported figures
//! equal those of evaluating every sample.
//!
//! The cost of a plan grows linearly with its waypoints (`docs/PERFORMANCE.md` has the
//! figures). The module is pure: no I/O, clocks or global state, and no allocation
//! per waypoint inside loops (a plan call makes a fixed number of
//! allocations).
#![warn(missing_docs)]

mod cleanup;
mod error;
mod feasibility;
mod hermite;
mod poly;
mod solve;
mod timing;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;

pub use error::PlanError;
pub use poly::{FlatOutput, KinematicsCursor, PiecewisePolynomial};

use crate::math::lanes::{Lanes, Scalar};
use cleanup::xyzw;
use feasibility::{GAUSS_NODES, SampleTables, Sampler, gauss_legendre_unit};
use solve::{Consts, Derivs};

/// A waypoint: position in metres (z up) and yaw in radians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Position in metres.
    pub position: Vector3<f64>,
    /// Yaw (heading about +z) in radians; any finite value, unwrapped by the
    /// planner.
    pub yaw: f64,
}

impl Waypoint {
    /// Waypoint at `(x, y, z)` metres with `yaw` radians.
    pub fn new(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        Waypoint {
            position: Vector3::new(x, y, z),
            yaw,
        }
    }
}

/// Smoothness imposed at interior waypoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Continuity {
    /// Derivatives `1..=2k−2` continuous at interior waypoints: the
    /// minimum-`∫(p⁽ᵏ⁾)²` spline (degree `2k − 1`).
    #[default]
    Smooth,
    /// Come to rest at every waypoint (derivatives `1..k` zero there); each
    /// segment is an independent Hermite polynomial.
    Stop,
}

/// How segment durations are chosen (before [`PlannerOptions::time_scale`]).
///
/// For the automatic rules the "distance" `d` of a segment is its xyz length
/// in metres; for a segment that only turns (xyz length at most
/// `duplicate_tolerance_m`) it is the absolute yaw change in radians.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeAllocation {
    /// `T = ln(d + 1) / k_t` seconds (seed report eq. 28); `k_t` in 1/s,
    /// default 0.6.
    Log {
        /// Rate constant in 1/s (positive).
        k_t: f64,
    },
    /// `T = d / speed_mps` seconds.
    ConstantSpeed {
        /// Nominal speed in m/s (positive).
        speed_mps: f64,
    },
    /// One duration in seconds per consecutive pair of INPUT waypoints
    /// (input length − 1 values, each finite and ≥ 0). When clean-up removes
    /// waypoints, the durations of the merged input segments are added.
    Explicit(Vec<f64>),
}

impl Default for TimeAllocation {
    fn default() -> Self {
        TimeAllocation::Log { k_t: 0.6 }
    }
}

/// Planner options. `Default` gives degree 5 (minimum jerk), smooth,
/// log time allocation with `k_t = 0.6`, no time scaling, redundant-point
/// removal on, tolerances 1e-9 m and 1e-6, no thrust margin and 8 interior
/// feasibility samples per segment.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerOptions {
    /// Polynomial degree `2k − 1`: odd, from 3 to 15 (default 5).
    pub degree: usize,
    /// Continuity at interior waypoints (default [`Continuity::Smooth`]).
    pub continuity: Continuity,
    /// Segment time allocation (default `Log { k_t: 0.6 }`).
    pub time_allocation: TimeAllocation,
    /// Factor applied to every segment duration (positive, default 1.0).
    pub time_scale: f64,
    /// Drop redundant interior waypoints (default true).
    pub remove_redundant: bool,
    /// Two consecutive waypoints closer than this in xyz (metres), whose yaws
    /// also differ by at most this many radians, are duplicates
    /// (finite, ≥ 0, default 1e-9).
    pub duplicate_tolerance_m: f64,
    /// Relative tolerance of the redundant-point test (finite, ≥ 0,
    /// default 1e-6).
    pub collinear_tolerance: f64,
    /// If `Some(m)` with `0 < m <= 1`: when the sampled peak thrust exceeds
    /// `m · max_thrust_n`, all segment times are scaled by the smallest
    /// `α ≥ 1` that brings the sampled peak to at most `m · max_thrust_n`
    /// (solved exactly per sample, then rounded up by a relative 1e-9 so
    /// that rounding cannot leave the peak above the margin). Hovering must
    /// fit (`mass · g <= m · max_thrust_n`), otherwise planning fails with
    /// [`PlanError::HoverInfeasible`]. Default `None` (report only).
    pub thrust_margin: Option<f64>,
    /// Interior samples per segment for feasibility and envelope checks, in
    /// addition to both segment ends (1..=1000, default 8).
    pub feasibility_samples_per_segment: usize,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions {
            degree: 5,
            continuity: Continuity::Smooth,
            time_allocation: TimeAllocation::default(),
            time_scale: 1.0,
            remove_redundant: true,
            duplicate_tolerance_m: 1e-9,
            collinear_tolerance: 1e-6,
            thrust_margin: None,
            feasibility_samples_per_segment: 8,
        }
    }
}

/// Vehicle parameters for the thrust feasibility check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustLimit {
    /// Vehicle mass in kg (positive).
    pub mass_kg: f64,
    /// Gravitational acceleration in m/s² (finite, ≥ 0), acting along −z.
    pub gravity_mps2: f64,
    /// Maximum collective thrust in newtons (positive).
    pub max_thrust_n: f64,
}

/// Why an input waypoint was removed during clean-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Removal {
    /// Same position (within `duplicate_tolerance_m`) and yaw as the kept
    /// waypoint with input index `of`.
    Duplicate {
        /// Input index of the kept waypoint it duplicates.
        of: usize,
    },
    /// Lies on the straight (4-D) line between its neighbours at equal
    /// spacing, so the spline does not need it.
    Redundant,
}

/// Result of the thrust feasibility check (after any time scaling).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feasibility {
    /// Largest sampled collective thrust `m‖a + g e3‖` in newtons.
    pub peak_thrust_n: f64,
    /// Time in seconds of the sample with the largest thrust.
    pub peak_thrust_time_s: f64,
    /// The vehicle's maximum collective thrust in newtons.
    pub max_thrust_n: f64,
    /// `peak_thrust_n / max_thrust_n`.
    pub thrust_ratio: f64,
    /// `peak_thrust_n <= max_thrust_n`.
    pub feasible: bool,
    /// Factor by which all segment times were stretched to meet the thrust
    /// margin (1.0 if none).
    pub time_scale_applied: f64,
    /// Largest sampled speed in m/s.
    pub peak_speed_mps: f64,
    /// Largest sampled acceleration magnitude (without gravity) in m/s².
    pub peak_acceleration_mps2: f64,
}

/// How far the planned path leaves the axis-aligned bounding box of the kept
/// waypoints (over the feasibility samples).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Envelope {
    /// Lower corner of the waypoints' box in metres.
    pub min: Vector3<f64>,
    /// Upper corner of the waypoints' box in metres.
    pub max: Vector3<f64>,
    /// Largest distance in metres from a sampled position to the box (0 if
    /// the path never leaves it).
    pub excess_m: f64,
    /// Per-axis largest excursion above `max` in metres (≥ 0).
    pub excess_above: Vector3<f64>,
    /// Per-axis largest excursion below `min` in metres (≥ 0).
    pub excess_below: Vector3<f64>,
}

/// A planned trajectory and its diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Number of input waypoints.
    pub input_count: usize,
    /// Input indices of the kept waypoints, ascending.
    pub kept: Vec<usize>,
    /// Removed input indices (ascending) with the reason.
    pub removed: Vec<(usize, Removal)>,
    /// The kept waypoints with unwrapped yaw; waypoint `i` is reached at
    /// `trajectory.segment_starts()[i]` (the last at `trajectory.duration()`).
    pub waypoints: Vec<Waypoint>,
    /// The trajectory, starting at t = 0 s.
    pub trajectory: PiecewisePolynomial,
    /// Arc length of the planned xyz path in metres (8-point Gauss–Legendre
    /// quadrature of the speed per segment).
    pub planned_distance_m: f64,
    /// Thrust feasibility.
    pub feasibility: Feasibility,
    /// Envelope excess.
    pub envelope: Envelope,
}

fn require_positive(field: &'static str, v: f64) -> Result<(), PlanError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(PlanError::InvalidOption {
            field,
            reason: format!("must be a positive finite number, got {v}"),
        })
    }
}

fn require_non_negative(field: &'static str, v: f64) -> Result<(), PlanError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(PlanError::InvalidOption {
            field,
            reason: format!("must be a finite number of at least 0, got {v}"),
        })
    }
}

/// Largest accepted `feasibility_samples_per_segment`.
const MAX_SAMPLES_PER_SEGMENT: usize = 1000;

fn validate(
    waypoints: &[Waypoint],
    options: &PlannerOptions,
    limit: &ThrustLimit,
) -> Result<(), PlanError> {
    let degree = options.degree;
    if degree.is_multiple_of(2) || !(3..=15).contains(&degree) {
        return Err(PlanError::InvalidDegree { degree });
    }
    match &options.time_allocation {
        TimeAllocation::Log { k_t } => require_positive("planner.k_t", *k_t)?,
        TimeAllocation::ConstantSpeed { speed_mps } => {
            require_positive("planner.speed_mps", *speed_mps)?
        }
        TimeAllocation::Explicit(_) => {}
    }
    require_positive("planner.time_scale", options.time_scale)?;
    require_non_negative(
        "planner.duplicate_tolerance_m",
        options.duplicate_tolerance_m,
    )?;
    require_non_negative("planner.collinear_tolerance", options.collinear_tolerance)?;
    if let Some(m) = options.thrust_margin
        && !(m > 0.0 && m <= 1.0)
    {
        return Err(PlanError::InvalidOption {
            field: "planner.thrust_margin",
            reason: format!("must be greater than 0 and at most 1, got {m}"),
        });
    }
    let samples = options.feasibility_samples_per_segment;
    if !(1..=MAX_SAMPLES_PER_SEGMENT).contains(&samples) {
        return Err(PlanError::InvalidOption {
            field: "planner.feasibility_samples_per_segment",
            reason: format!("must be from 1 to {MAX_SAMPLES_PER_SEGMENT}, got {samples}"),
        });
    }
    require_positive("vehicle.mass_kg", limit.mass_kg)?;
    require_non_negative("vehicle.gravity_mps2", limit.gravity_mps2)?;
    require_positive("vehicle.max_thrust_n", limit.max_thrust_n)?;

    for (index, w) in waypoints.iter().enumerate() {
        let p = &w.position;
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(PlanError::NonFinite {
                index,
                field: "position",
            });
        }
        if !w.yaw.is_finite() {
            return Err(PlanError::NonFinite {
                index,
                field: "yaw",
            });
        }
    }
    if let TimeAllocation::Explicit(times) = &options.time_allocation {
        let expected = waypoints.len().saturating_sub(1);
        if times.len() != expected {
            return Err(PlanError::ExplicitTimesMismatch {
                expected,
                got: times.len(),
            });
        }
        for (index, &value) in times.iter().enumerate() {
            if !(value >= 0.0 && value.is_finite()) {
                return Err(PlanError::InvalidSegmentTime { index, value });
            }
        }
    }
    Ok(())
}

/// Everything the per-degree kernels need besides the geometry.
struct SampleSetup {
    /// Use the portable kernels even where AVX2 is available (tests compare the two).
    portable: bool,
    interior: usize,
    gauss: Vec<(f64, f64)>,
    fresh: Sampler,
}

const NON_FINITE_RESULT: PlanError = PlanError::NumericalFailure {
    reason: "the spline coefficients are not finite",
};

/// Builds the spline for one degree and samples it in the same pass.
///
/// The per-segment kernels run on four lanes (x, y, z, yaw): on AVX2 registers where
/// the CPU has them, otherwise on plain arrays. Both compute the same IEEE operations
/// in the same order, so a plan is bit for bit the same either way (tested).
fn construct<const K: usize, const N: usize, const M: usize>(
    pts: &[Waypoint],
    durations: Vec<f64>,
    continuity: Continuity,
    setup: &SampleSetup,
) -> Result<(PiecewisePolynomial, Sampler), PlanError> {
    #[cfg(target_arch = "x86_64")]
    if !setup.portable && crate::math::lanes::avx_available() {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { construct_avx2::<K, N, M>(pts, durations, continuity, setup) };
    }
    construct_with::<Scalar, K, N, M>(pts, durations, continuity, setup)
}

/// [`construct_with`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn construct_avx2<const K: usize, const N: usize, const M: usize>(
    pts: &[Waypoint],
    durations: Vec<f64>,
    continuity: Continuity,
    setup: &SampleSetup,
) -> Result<(PiecewisePolynomial, Sampler), PlanError> {
    construct_with::<crate::math::lanes::Avx, K, N, M>(pts, durations, continuity, setup)
}

#[inline(always)]
fn construct_with<L: Lanes, const K: usize, const N: usize, const M: usize>(
    pts: &[Waypoint],
    durations: Vec<f64>,
    continuity: Continuity,
    setup: &SampleSetup,
) -> Result<(PiecewisePolynomial, Sampler), PlanError> {
    let (Some(first), Some(last)) = (pts.first(), pts.last()) else {
        return Err(PlanError::TooFewWaypoints {
            distinct: pts.len(),
        });
    };
    let (first, last) = (xyzw(first), xyzw(last));
    let consts = Consts::<K, N, M>::new();
    let tables = SampleTables::<N>::new(setup.interior, &setup.gauss);
    let segments = durations.len();
    let mut starts = Vec::with_capacity(segments);
    let mut t_ref: f64 = 0.0;
    let mut t = 0.0;
    for &d in &durations {
        starts.push(t);
        t += d;
        t_ref = t_ref.max(d);
    }
    let inv_ref = 1.0 / t_ref;
    let smooth = continuity == Continuity::Smooth;
    // With k = 2 and stops the acceleration jumps at waypoints, so both ends
    // of every segment are sampled; otherwise a segment's end sample equals
    // the next one's start sample and only the final end is added.
    let end_every_segment = K == 2 && !smooth;
    let mut coefficients = Vec::new();
    let mut emitter = Emitter::<L, K, N, M> {
        consts: &consts,
        tables: &tables,
        pts,
        durations: &durations,
        starts: &starts,
        inv_ref,
        end_every_segment,
        sampler: setup.fresh.clone(),
        nan_probe: L::splat(0.0),
    };
    solve::solve_and_emit(
        &consts,
        pts,
        &durations,
        inv_ref,
        smooth,
        &mut coefficients,
        &mut emitter,
    )?;
    if emitter.nan_probe.hsum().to_array()[0] != 0.0 {
        return Err(NON_FINITE_RESULT);
    }
    let sampler = emitter.sampler;
    let poly =
        PiecewisePolynomial::from_parts(2 * K - 1, starts, durations, coefficients, first, last);
    Ok((poly, sampler))
}

/// Turns the solved derivatives of one segment into its coefficients and samples it
/// (the per-segment half of [`construct_with`]).
struct Emitter<'a, L, const K: usize, const N: usize, const M: usize> {
    consts: &'a Consts<K, N, M>,
    tables: &'a SampleTables<N>,
    pts: &'a [Waypoint],
    durations: &'a [f64],
    starts: &'a [f64],
    inv_ref: f64,
    end_every_segment: bool,
    sampler: Sampler,
    /// `x · 0` is ±0 for finite `x` and NaN otherwise: the sum of every coefficient
    /// times 0 finds, with one comparison at the end, any that is not finite.
    nan_probe: L,
}

impl<L: Lanes, const K: usize, const N: usize, const M: usize> solve::Emit<M>
    for Emitter<'_, L, K, N, M>
{
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // fixed-size numeric kernel reads best indexed
    fn emit(&mut self, j: usize, ys: &Derivs<M>, ye: &Derivs<M>, slot: &mut [f64]) {
        let consts = self.consts;
        let zero = L::splat(0.0);
        let dur = self.durations[j];
        let tau = dur * self.inv_ref;
        let p0 = xyzw(&self.pts[j]);
        let p1 = xyzw(&self.pts[j + 1]);
        // Hermite data in normalised time, positions relative to p0.
        let mut ds = [zero; N];
        ds[K] = L::load(&p1).sub(L::load(&p0));
        let mut tp = 1.0;
        for i in 0..M {
            tp *= tau;
            ds[1 + i] = L::splat(tp).mul(L::load(&ys[i]));
            ds[K + 1 + i] = L::splat(tp).mul(L::load(&ye[i]));
        }
        // Power coefficients in s (relative to p0). Rows below K are
        // diagonal: the s^p coefficient is the p-th start derivative / p!.
        let mut a = [zero; N];
        for p in 1..K {
            a[p] = L::splat(consts.h[p][p]).mul(ds[p]);
        }
        for p in K..N {
            let mut acc = zero;
            for d in 1..N {
                acc = acc.add(L::splat(consts.h[p][d]).mul(ds[d]));
            }
            a[p] = acc;
        }
        // Bernstein control points (relative to p0) for sample pruning.
        let mut b = [zero; N];
        for i in 0..K {
            let (mut lo, mut hi) = (zero, ds[K]);
            for r in 1..=i {
                lo = lo.add(L::splat(consts.bern_start[i][r]).mul(ds[r]));
                hi = hi.add(L::splat(consts.bern_end[i][r]).mul(ds[K + r]));
            }
            b[i] = lo;
            b[N - 1 - i] = hi;
        }
        // Local-time coefficients c_p = a_p / T^p, stored axis by axis.
        let inv = 1.0 / dur;
        let mut f = inv;
        for p in 1..N {
            let c = a[p].mul(L::splat(f));
            self.nan_probe = self.nan_probe.add(c.mul(zero));
            let c = c.to_array();
            for ax in 0..4 {
                slot[ax * N + p] = c[ax];
            }
            f *= inv;
        }
        for ax in 0..4 {
            slot[ax * N] = p0[ax];
        }
        let sample_end = self.end_every_segment || j + 1 == self.durations.len();
        self.sampler.segment(
            self.tables,
            &a,
            &p0,
            Some(&b),
            self.starts[j],
            dur,
            sample_end,
        );
    }
}

/// Samples an existing spline again (after time scaling), without pruning.
fn resample<const K: usize, const N: usize, const M: usize>(
    poly: &PiecewisePolynomial,
    continuity: Continuity,
    setup: &SampleSetup,
) -> Result<Sampler, PlanError> {
    let tables = SampleTables::<N>::new(setup.interior, &setup.gauss);
    let mut sampler = setup.fresh.clone();
    let segments = poly.segment_count();
    let end_every_segment = K == 2 && continuity == Continuity::Stop;
    for (j, (&t0, &dur)) in poly
        .segment_starts()
        .iter()
        .zip(poly.segment_durations())
        .enumerate()
    {
        let mut a = [[0.0; 4]; N];
        let mut p0 = [0.0; 4];
        for ax in 0..4 {
            let c = poly.coefficients(j, ax);
            let mut f = 1.0;
            for (p, &v) in c.iter().enumerate().take(N) {
                if p == 0 {
                    p0[ax] = v;
                } else {
                    a[p][ax] = v * f;
                }
                f *= dur;
            }
        }
        let a: [Scalar; N] = std::array::from_fn(|p| Scalar(a[p]));
        let sample_end = end_every_segment || j + 1 == segments;
        sampler.segment(&tables, &a, &p0, None::<&[Scalar; N]>, t0, dur, sample_end);
    }
    Ok(sampler)
}

/// Calls `$func::<K, 2K, K−1>(args)` for the runtime `k` in `2..=8`.
macro_rules! with_k {
    ($k:expr, $func:ident ( $($arg:expr),* $(,)? )) => {
        match $k {
            2 => $func::<2, 4, 1>($($arg),*),
            3 => $func::<3, 6, 2>($($arg),*),
            4 => $func::<4, 8, 3>($($arg),*),
            5 => $func::<5, 10, 4>($($arg),*),
            6 => $func::<6, 12, 5>($($arg),*),
            7 => $func::<7, 14, 6>($($arg),*),
            8 => $func::<8, 16, 7>($($arg),*),
            k => Err(PlanError::InvalidDegree { degree: 2 * k - 1 }),
        }
    };
}

/// Relative safety factor on the thrust-margin time scale so that rounding
/// never leaves the rescaled peak above the margin.
const ALPHA_ROUND_UP: f64 = 1.0 + 1e-9;

/// Plans a trajectory through `waypoints` (see the module documentation for
/// the steps).
///
/// Errors name the offending input (see [`PlanError::field`]). Cost and memory
/// are linear in the number of waypoints.
pub fn plan(
    waypoints: &[Waypoint],
    options: &PlannerOptions,
    limit: &ThrustLimit,
) -> Result<Plan, PlanError> {
    plan_on(waypoints, options, limit, false)
}

/// [`plan`], on the portable kernels when `portable` (the result is the same bits).
fn plan_on(
    waypoints: &[Waypoint],
    options: &PlannerOptions,
    limit: &ThrustLimit,
    portable: bool,
) -> Result<Plan, PlanError> {
    validate(waypoints, options, limit)?;
    let k = options.degree.div_ceil(2);

    let cleaned = cleanup::clean(
        waypoints,
        options.duplicate_tolerance_m,
        options.remove_redundant,
        options.collinear_tolerance,
    );
    if cleaned.points.len() < 2 {
        return Err(PlanError::TooFewWaypoints {
            distinct: cleaned.points.len(),
        });
    }
    let durations = timing::allocate(
        &cleaned.kept,
        &cleaned.points,
        &options.time_allocation,
        options.time_scale,
        options.duplicate_tolerance_m,
    )?;

    let mut box_min = [f64::INFINITY; 3];
    let mut box_max = [f64::NEG_INFINITY; 3];
    for w in &cleaned.points {
        for (ax, &v) in [w.position.x, w.position.y, w.position.z]
            .iter()
            .enumerate()
        {
            // Plain comparisons: the coordinates are validated finite.
            if v < box_min[ax] {
                box_min[ax] = v;
            }
            if v > box_max[ax] {
                box_max[ax] = v;
            }
        }
    }

    let mass = limit.mass_kg;
    let g = limit.gravity_mps2;
    let hover_n = mass * g;
    let allowed_n = options.thrust_margin.map(|m| m * limit.max_thrust_n);
    let margin_c = allowed_n.and_then(|allowed| {
        let f = allowed / mass;
        let c = f * f - g * g;
        (c >= 0.0).then_some(c)
    });
    let setup = SampleSetup {
        portable,
        interior: options.feasibility_samples_per_segment,
        gauss: gauss_legendre_unit(GAUSS_NODES),
        fresh: Sampler::new(g, box_min, box_max, margin_c),
    };

    let (mut trajectory, first_pass) = with_k!(
        k,
        construct(&cleaned.points, durations, options.continuity, &setup)
    )?;
    let mut sampler = first_pass;
    let mut alpha = 1.0;
    if let Some(allowed) = allowed_n {
        let peak_n = mass * sampler.peak_thrust_sq.sqrt();
        if peak_n > allowed {
            if hover_n > allowed {
                return Err(PlanError::HoverInfeasible {
                    hover_thrust_n: hover_n,
                    allowed_thrust_n: allowed,
                });
            }
            alpha = if sampler.alpha_sq.is_finite() {
                sampler.alpha_sq.sqrt().max(1.0) * ALPHA_ROUND_UP
            } else {
                f64::INFINITY
            };
            if !alpha.is_finite() {
                return Err(PlanError::HoverInfeasible {
                    hover_thrust_n: hover_n,
                    allowed_thrust_n: allowed,
                });
            }
            trajectory.scale_time(alpha);
            sampler = with_k!(k, resample(&trajectory, options.continuity, &setup))?;
        }
    }

    let peak_thrust_n = mass * sampler.peak_thrust_sq.sqrt();
    let feasibility = Feasibility {
        peak_thrust_n,
        peak_thrust_time_s: sampler.peak_time,
        max_thrust_n: limit.max_thrust_n,
        thrust_ratio: peak_thrust_n / limit.max_thrust_n,
        feasible: peak_thrust_n <= limit.max_thrust_n,
        time_scale_applied: alpha,
        peak_speed_mps: sampler.peak_speed_sq.sqrt(),
        peak_acceleration_mps2: sampler.peak_acc_sq.sqrt(),
    };
    let envelope = Envelope {
        min: Vector3::from(box_min),
        max: Vector3::from(box_max),
        excess_m: sampler.excess_sq.sqrt(),
        excess_above: Vector3::from(sampler.above),
        excess_below: Vector3::from(sampler.below),
    };
    let diagnostics_finite = [
        feasibility.peak_thrust_n,
        feasibility.peak_speed_mps,
        feasibility.peak_acceleration_mps2,
        envelope.excess_m,
        sampler.arc,
    ]
    .iter()
    .all(|v| v.is_finite());
    if !diagnostics_finite {
        return Err(PlanError::NumericalFailure {
            reason: "the sampled trajectory is not finite",
        });
    }
    Ok(Plan {
        input_count: waypoints.len(),
        kept: cleaned.kept,
        removed: cleaned.removed,
        waypoints: cleaned.points,
        trajectory,
        planned_distance_m: sampler.arc,
        feasibility,
        envelope,
    })
}
