//! Tests of the planner (unit, regression and property tests).
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, Vector3};
use proptest::prelude::*;

use super::hermite::HermiteTables;
use super::*;

// ---------------------------------------------------------------- helpers --

/// Small deterministic generator (SplitMix64) so tests need no extra crate.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn random_waypoints(rng: &mut Rng, n: usize) -> Vec<Waypoint> {
    (0..n)
        .map(|_| {
            Waypoint::new(
                rng.uniform(-3.0, 3.0),
                rng.uniform(-3.0, 3.0),
                rng.uniform(0.0, 3.0),
                rng.uniform(-PI, PI),
            )
        })
        .collect()
}

/// A Crazyflie-like vehicle: 27 g, about 0.6 N of collective thrust.
fn crazyflie() -> ThrustLimit {
    ThrustLimit {
        mass_kg: 0.027,
        gravity_mps2: 9.81,
        max_thrust_n: 0.6,
    }
}

fn options(degree: usize, continuity: Continuity) -> PlannerOptions {
    PlannerOptions {
        degree,
        continuity,
        ..PlannerOptions::default()
    }
}

/// `r`-th derivative of the ascending-power polynomial `c` at `x`.
fn deriv(c: &[f64], r: usize, x: f64) -> f64 {
    let mut v = 0.0;
    for p in (r..c.len()).rev() {
        let falling: f64 = (0..r).map(|i| (p - i) as f64).product();
        v = v * x + c[p] * falling;
    }
    // The loop above is Horner on the derivative's coefficients, whose
    // powers are p − r; it multiplies by x once per term, which is right.
    v
}

/// `Σ_p |c_p · p!/(p−r)! · x^(p−r)|`: the magnitude of the terms summed when
/// evaluating the `r`-th derivative (its floating-point error scale).
fn deriv_terms(c: &[f64], r: usize, x: f64) -> f64 {
    (r..c.len())
        .map(|p| {
            let falling: f64 = (0..r).map(|i| (p - i) as f64).product();
            (c[p] * falling * x.powi((p - r) as i32)).abs()
        })
        .sum()
}

/// Derivatives `0..=max_r` of every axis at both ends of every segment:
/// `out[segment][end][axis][r]`, with `terms` the matching term magnitudes.
fn knot_values(p: &PiecewisePolynomial, max_r: usize) -> Vec<[[Vec<f64>; 4]; 2]> {
    knot_values_with(p, max_r, deriv)
}

fn knot_values_with(
    p: &PiecewisePolynomial,
    max_r: usize,
    f: fn(&[f64], usize, f64) -> f64,
) -> Vec<[[Vec<f64>; 4]; 2]> {
    (0..p.segment_count())
        .map(|j| {
            let t = p.segment_durations()[j];
            let at = |x: f64| -> [Vec<f64>; 4] {
                std::array::from_fn(|ax| {
                    (0..=max_r)
                        .map(|r| f(p.coefficients(j, ax), r, x))
                        .collect()
                })
            };
            [at(0.0), at(t)]
        })
        .collect()
}

/// How the tolerance of [`assert_continuity`] is scaled.
#[derive(Clone, Copy, PartialEq)]
enum Scale {
    /// Relative to the largest magnitude of that derivative (per axis) over
    /// all knots, floored by the natural scale `max |Δp| / Tʳ`.
    Value,
    /// Additionally allow the floating-point scale of evaluating the power
    /// form at the knot (the summed term magnitudes), for stress cases where
    /// the power basis itself cancels heavily.
    Terms,
}

/// Checks continuity of derivatives `0..=max_r` at every interior knot to
/// `tol` relative to the chosen scale, and returns the per-order value
/// scales.
fn assert_continuity(
    p: &PiecewisePolynomial,
    max_r: usize,
    tol: f64,
    mode: Scale,
) -> Vec<[f64; 4]> {
    assert_continuity_from(p, 0, max_r, tol, mode)
}

/// [`assert_continuity`] for derivative orders `min_r..=max_r` only.
fn assert_continuity_from(
    p: &PiecewisePolynomial,
    min_r: usize,
    max_r: usize,
    tol: f64,
    mode: Scale,
) -> Vec<[f64; 4]> {
    let kv = knot_values(p, max_r);
    let terms = knot_values_with(p, max_r, deriv_terms);
    // Per order: the largest magnitude over all axes at the knots and at
    // a few interior points of every segment (the derivative's scale).
    let mut value = vec![1e-300f64; max_r + 1];
    for j in 0..p.segment_count() {
        let t = p.segment_durations()[j];
        for ax in 0..4 {
            let c = p.coefficients(j, ax);
            for f in [0.0, 0.25, 0.5, 0.75, 1.0] {
                for (r, v) in value.iter_mut().enumerate() {
                    *v = v.max(deriv(c, r, f * t).abs());
                }
            }
        }
    }
    let scale: Vec<[f64; 4]> = value.iter().map(|&v| [v; 4]).collect();
    for j in 0..kv.len().saturating_sub(1) {
        for ax in 0..4 {
            for r in min_r..=max_r {
                let left = kv[j][1][ax][r];
                let right = kv[j + 1][0][ax][r];
                let mut s = scale[r][ax];
                if mode == Scale::Terms {
                    s = s.max(terms[j][1][ax][r]).max(terms[j + 1][0][ax][r]);
                }
                assert!(
                    (left - right).abs() <= tol * s,
                    "knot {} axis {ax} derivative {r}: {left} vs {right} (scale {s})",
                    j + 1,
                );
            }
        }
    }
    scale
}

/// Continuity check for stress cases (strongly uneven durations).
///
/// Derivatives `0..k` are continuous by construction in Hermite form; in the
/// power form at the segment start they carry the conversion's rounding,
/// amplified at degree 9 by the basis (coefficients up to ~540) and falling
/// factorials. The solved orders `k..=2k−2` also carry the rounding of the
/// Hermite derivatives themselves: storing even the *exact* solution's
/// derivatives in `f64` leaves top-order jumps of about 1e-9 (degree 7) and
/// 1e-6 (degree 9) for duration ratios near 50. Hence degree-dependent
/// tolerances, relative to the evaluation scale.
fn assert_stress_continuity(p: &PiecewisePolynomial, degree: usize, smooth: bool) {
    let k = degree.div_ceil(2);
    let (low, high) = match degree {
        0..=5 => (1e-9, 1e-9),
        7 => (1e-9, 1e-6),
        _ => (1e-7, 1e-3),
    };
    assert_continuity(p, k - 1, low, Scale::Terms);
    if smooth {
        assert_continuity_from(p, k, 2 * k - 2, high, Scale::Terms);
    }
}

/// Asserts derivatives `1..k` vanish at both trajectory ends (relative to
/// `scale` from [`assert_continuity`]).
fn assert_end_rest(p: &PiecewisePolynomial, k: usize, scale: &[[f64; 4]], tol: f64) {
    let kv = knot_values(p, k - 1);
    let last = kv.len() - 1;
    for ax in 0..4 {
        for r in 1..k {
            assert_eq!(kv[0][0][ax][r], 0.0, "start derivative {r} axis {ax}");
            let end = kv[last][1][ax][r];
            assert!(
                end.abs() <= tol * scale[r][ax],
                "end derivative {r} axis {ax}: {end}"
            );
        }
    }
}

fn kept_positions(plan: &Plan) -> Vec<[f64; 4]> {
    plan.waypoints
        .iter()
        .map(|w| [w.position.x, w.position.y, w.position.z, w.yaw])
        .collect()
}

/// Every kept waypoint is reached at its knot time.
fn assert_interpolates(plan: &Plan, tol: f64) {
    let traj = &plan.trajectory;
    let pts = kept_positions(plan);
    let scale = pts.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
    let mut times: Vec<f64> = traj.segment_starts().to_vec();
    times.push(traj.duration());
    for (i, (p, &t)) in pts.iter().zip(&times).enumerate() {
        let out = traj.eval(t);
        let got = [out.position.x, out.position.y, out.position.z, out.yaw];
        for ax in 0..4 {
            assert!(
                (got[ax] - p[ax]).abs() <= tol * scale,
                "waypoint {i} axis {ax}: {} vs {}",
                got[ax],
                p[ax]
            );
        }
        if i + 1 < pts.len() {
            for ax in 0..4 {
                let c0 = traj.coefficients(i, ax)[0];
                assert!(
                    (c0 - p[ax]).abs() <= tol * scale,
                    "segment {i} start axis {ax}"
                );
            }
        }
    }
}

fn assert_output_finite(o: &FlatOutput) {
    let vals = [
        o.position.iter().copied().collect::<Vec<_>>(),
        o.velocity.iter().copied().collect(),
        o.acceleration.iter().copied().collect(),
        o.jerk.iter().copied().collect(),
        o.snap.iter().copied().collect(),
        vec![o.yaw, o.yaw_rate, o.yaw_acceleration],
    ];
    assert!(vals.iter().flatten().all(|v| v.is_finite()), "{o:?}");
}

fn assert_plan_finite(plan: &Plan) {
    let f = &plan.feasibility;
    for v in [
        f.peak_thrust_n,
        f.peak_thrust_time_s,
        f.thrust_ratio,
        f.time_scale_applied,
        f.peak_speed_mps,
        f.peak_acceleration_mps2,
        plan.planned_distance_m,
        plan.envelope.excess_m,
    ] {
        assert!(v.is_finite(), "{plan:?}");
    }
    let traj = &plan.trajectory;
    for j in 0..traj.segment_count() {
        for ax in 0..4 {
            assert!(traj.coefficients(j, ax).iter().all(|c| c.is_finite()));
        }
    }
    let d = traj.duration();
    assert!(d > 0.0 && d.is_finite());
    for i in 0..=50 {
        assert_output_finite(&traj.eval(d * i as f64 / 50.0));
    }
}

// ------------------------------------------------------------ spline math --

/// Degree 3, one middle waypoint: the clamped cubic spline derived by hand.
#[test]
fn cubic_with_one_middle_waypoint_is_the_clamped_cubic_spline() {
    let p = [
        [0.3, -1.2, 0.5, 0.1],
        [1.7, 0.4, 1.9, -0.8],
        [2.2, 2.5, 0.7, 0.6],
    ];
    let (t0, t1) = (1.3, 2.1);
    let wps: Vec<Waypoint> = p
        .iter()
        .map(|q| Waypoint::new(q[0], q[1], q[2], q[3]))
        .collect();
    let opts = PlannerOptions {
        degree: 3,
        time_allocation: TimeAllocation::Explicit(vec![t0, t1]),
        ..PlannerOptions::default()
    };
    let plan = plan(&wps, &opts, &crazyflie()).expect("plan");
    assert_eq!(plan.kept, vec![0, 1, 2]);
    let traj = &plan.trajectory;
    assert_eq!(traj.degree(), 3);
    for ax in 0..4 {
        let (x0, x1, x2) = (p[0][ax], p[1][ax], p[2][ax]);
        // C2 at the middle knot with zero end velocities:
        // (6x0 − 6x1 + 4 T0 v)/T0² = (6x2 − 6x1 − 4 T1 v)/T1².
        let v = 1.5 * ((x1 - x0) / (t0 * t0) + (x2 - x1) / (t1 * t1)) / (1.0 / t0 + 1.0 / t1);
        // Cubic Hermite in local time with end velocities (v_a, v_b).
        let hermite = |xa: f64, xb: f64, va: f64, vb: f64, t: f64| {
            [
                xa,
                va,
                (3.0 * (xb - xa) / t - 2.0 * va - vb) / t,
                (2.0 * (xa - xb) / t + va + vb) / (t * t),
            ]
        };
        let expected = [hermite(x0, x1, 0.0, v, t0), hermite(x1, x2, v, 0.0, t1)];
        for (seg, exp) in expected.iter().enumerate() {
            let got = traj.coefficients(seg, ax);
            let floor = exp.iter().fold(0.0f64, |m, c| m.max(c.abs())) * 1e-15;
            for (g, e) in got.iter().zip(exp) {
                assert!(
                    (g - e).abs() <= 1e-12 * e.abs().max(floor),
                    "axis {ax} segment {seg}: {got:?} vs {exp:?}"
                );
            }
        }
    }
}

#[test]
fn smooth_continuity_and_end_rest_for_degrees_3_to_9() {
    let mut rng = Rng(7);
    for degree in [3usize, 5, 7, 9] {
        let k = degree.div_ceil(2);
        for trial in 0..5 {
            let n = 3 + trial * 3;
            let wps = random_waypoints(&mut rng, n);
            let plan =
                plan(&wps, &options(degree, Continuity::Smooth), &crazyflie()).expect("plan");
            let scale = assert_continuity(&plan.trajectory, 2 * k - 2, 1e-9, Scale::Value);
            assert_end_rest(&plan.trajectory, k, &scale, 1e-9);
            assert_interpolates(&plan, 1e-12);
        }
    }
}

#[test]
fn stop_mode_rests_at_every_waypoint() {
    let mut rng = Rng(11);
    for degree in [3usize, 5, 7, 9, 15] {
        let k = degree.div_ceil(2);
        let wps = random_waypoints(&mut rng, 7);
        let plan = plan(&wps, &options(degree, Continuity::Stop), &crazyflie()).expect("plan");
        let traj = &plan.trajectory;
        // Degree 15's power form cancels heavily at the segment ends.
        let mode = if degree <= 9 {
            Scale::Value
        } else {
            Scale::Terms
        };
        let scale = assert_continuity(traj, k - 1, 1e-9, mode);
        let terms = knot_values_with(traj, k - 1, deriv_terms);
        for (seg, seg_terms) in knot_values(traj, k - 1).iter().zip(&terms) {
            for (end, end_terms) in seg.iter().zip(seg_terms) {
                for ax in 0..4 {
                    for r in 1..k {
                        let s = match mode {
                            Scale::Value => scale[r][ax],
                            Scale::Terms => scale[r][ax].max(end_terms[ax][r]),
                        };
                        assert!(end[ax][r].abs() <= 1e-9 * s, "{}", end[ax][r]);
                    }
                }
            }
        }
        assert_interpolates(&plan, 1e-12);
    }
}

/// Independent dense solve of all coefficients (degree 5): interpolation,
/// rest at both ends and continuity of derivatives 1..=4 at interior knots.
fn dense_min_jerk(x: &[f64], t: &[f64]) -> Vec<[f64; 6]> {
    let s = t.len();
    let n = 6 * s;
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DVector::<f64>::zeros(n);
    let row_of = |r: usize, tau: f64| -> [f64; 6] {
        std::array::from_fn(|p| {
            if p < r {
                0.0
            } else {
                let falling: f64 = (0..r).map(|i| (p - i) as f64).product();
                falling * tau.powi((p - r) as i32)
            }
        })
    };
    let mut row = 0;
    let put = |a: &mut DMatrix<f64>, row: usize, seg: usize, coeffs: [f64; 6], sign: f64| {
        for p in 0..6 {
            a[(row, 6 * seg + p)] += sign * coeffs[p];
        }
    };
    for j in 0..s {
        put(&mut a, row, j, row_of(0, 0.0), 1.0);
        b[row] = x[j];
        row += 1;
        put(&mut a, row, j, row_of(0, t[j]), 1.0);
        b[row] = x[j + 1];
        row += 1;
    }
    for r in 1..=2 {
        put(&mut a, row, 0, row_of(r, 0.0), 1.0);
        row += 1;
        put(&mut a, row, s - 1, row_of(r, t[s - 1]), 1.0);
        row += 1;
    }
    for j in 1..s {
        for r in 1..=4 {
            put(&mut a, row, j - 1, row_of(r, t[j - 1]), 1.0);
            put(&mut a, row, j, row_of(r, 0.0), -1.0);
            row += 1;
        }
    }
    assert_eq!(row, n);
    let sol = a.lu().solve(&b).expect("dense system is regular");
    (0..s)
        .map(|j| std::array::from_fn(|p| sol[6 * j + p]))
        .collect()
}

#[test]
fn degree5_matches_an_independent_dense_solve() {
    let mut rng = Rng(23);
    for segments in 1..=6 {
        let wps = random_waypoints(&mut rng, segments + 1);
        let times: Vec<f64> = (0..segments).map(|_| rng.uniform(0.4, 2.5)).collect();
        let opts = PlannerOptions {
            time_allocation: TimeAllocation::Explicit(times.clone()),
            ..PlannerOptions::default()
        };
        let plan = plan(&wps, &opts, &crazyflie()).expect("plan");
        assert_eq!(plan.trajectory.segment_count(), segments);
        for ax in 0..4 {
            let x: Vec<f64> = plan
                .waypoints
                .iter()
                .map(|w| [w.position.x, w.position.y, w.position.z, w.yaw][ax])
                .collect();
            let dense = dense_min_jerk(&x, &times);
            for (j, d) in dense.iter().enumerate() {
                let got = plan.trajectory.coefficients(j, ax);
                // Compare normalised coefficients c_p T^p (metres / radians).
                for p in 0..6 {
                    let tp = times[j].powi(p as i32);
                    let (g, e) = (got[p] * tp, d[p] * tp);
                    assert!(
                        (g - e).abs() <= 1e-9 * (1.0 + e.abs()),
                        "segments {segments} axis {ax} seg {j} power {p}: {g} vs {e}"
                    );
                }
            }
        }
    }
}

/// `Σ ∫ (p⁽ᵏ⁾)² dτ` of one axis, integrated exactly.
fn cost(segments: &[(Vec<f64>, f64)], k: usize) -> f64 {
    let mut total = 0.0;
    for (c, t) in segments {
        let d: Vec<f64> = (k..c.len())
            .map(|p| c[p] * (0..k).map(|i| (p - i) as f64).product::<f64>())
            .collect();
        for (m, dm) in d.iter().enumerate() {
            for (n, dn) in d.iter().enumerate() {
                let e = (m + n + 1) as i32;
                total += dm * dn * t.powi(e) / e as f64;
            }
        }
    }
    total
}

/// Rebuilds a spline axis from positions and (physical) derivatives `1..k`
/// at every waypoint with the Hermite basis.
fn from_hermite(
    h: &HermiteTables,
    k: usize,
    pos: &[f64],
    der: &[Vec<f64>],
    t: &[f64],
) -> Vec<(Vec<f64>, f64)> {
    let n = 2 * k;
    (0..t.len())
        .map(|j| {
            let mut data = vec![0.0; n];
            data[0] = pos[j];
            data[k] = pos[j + 1];
            for i in 1..k {
                data[i] = der[j][i - 1] * t[j].powi(i as i32);
                data[k + i] = der[j + 1][i - 1] * t[j].powi(i as i32);
            }
            let c = (0..n)
                .map(|p| {
                    let a: f64 = (0..n).map(|d| h.h[p * n + d] * data[d]).sum();
                    a / t[j].powi(p as i32)
                })
                .collect();
            (c, t[j])
        })
        .collect()
}

#[test]
fn smooth_spline_minimises_the_derivative_energy() {
    let mut rng = Rng(99);
    for degree in [3usize, 5, 7] {
        let k = degree.div_ceil(2);
        let h = HermiteTables::new(k);
        let wps = random_waypoints(&mut rng, 6);
        let plan = plan(&wps, &options(degree, Continuity::Smooth), &crazyflie()).expect("plan");
        let traj = &plan.trajectory;
        let t = traj.segment_durations().to_vec();
        for ax in 0..4 {
            let pos: Vec<f64> = kept_positions(&plan).iter().map(|p| p[ax]).collect();
            // Optimal derivatives read off the plan (zero at both ends).
            let mut der: Vec<Vec<f64>> = vec![vec![0.0; k - 1]; pos.len()];
            for (j, d) in der.iter_mut().enumerate().take(pos.len() - 1).skip(1) {
                for i in 1..k {
                    d[i - 1] = deriv(traj.coefficients(j, ax), i, 0.0);
                }
            }
            let own: Vec<(Vec<f64>, f64)> = (0..t.len())
                .map(|j| (traj.coefficients(j, ax).to_vec(), t[j]))
                .collect();
            let best = cost(&own, k);
            let rebuilt = cost(&from_hermite(&h, k, &pos, &der, &t), k);
            assert!((rebuilt - best).abs() <= 1e-9 * best.max(1e-12));
            for size in [1e-3, 1e-1, 1.0] {
                for _ in 0..10 {
                    let mut pert = der.clone();
                    for d in pert.iter_mut().take(pos.len() - 1).skip(1) {
                        for v in d.iter_mut() {
                            *v += size * rng.uniform(-1.0, 1.0);
                        }
                    }
                    let worse = cost(&from_hermite(&h, k, &pos, &pert, &t), k);
                    assert!(worse > best, "degree {degree} axis {ax}: {worse} <= {best}");
                }
            }
        }
    }
}

// --------------------------------------------------------------- clean-up --

#[test]
fn redundant_samples_along_lines_keep_only_the_corners() {
    // Seed Path-1 style: a rectangle at 1 m altitude sampled every 0.25 m.
    let corners: [[f64; 2]; 5] = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0], [0.0, 0.0]];
    let mut wps = vec![Waypoint::new(0.0, 0.0, 1.0, 0.0)];
    let mut corner_idx = vec![0];
    for pair in corners.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len / 0.25).round() as usize;
        for s in 1..=steps {
            let f = s as f64 / steps as f64;
            wps.push(Waypoint::new(
                a[0] + f * (b[0] - a[0]),
                a[1] + f * (b[1] - a[1]),
                1.0,
                0.0,
            ));
        }
        corner_idx.push(wps.len() - 1);
    }
    let plan = plan(&wps, &PlannerOptions::default(), &crazyflie()).expect("plan");
    assert_eq!(plan.kept, corner_idx);
    assert_eq!(plan.input_count, wps.len());
    assert_eq!(plan.removed.len(), wps.len() - corner_idx.len());
    assert!(plan.removed.iter().all(|(_, r)| *r == Removal::Redundant));
    let removed: Vec<usize> = plan.removed.iter().map(|(i, _)| *i).collect();
    let mut all: Vec<usize> = removed.iter().chain(&plan.kept).copied().collect();
    all.sort_unstable();
    assert_eq!(all, (0..wps.len()).collect::<Vec<_>>());

    // Turning redundancy removal off keeps everything.
    let all_kept = plan_with(&wps, |o| o.remove_redundant = false);
    assert_eq!(all_kept.kept.len(), wps.len());
}

fn plan_with(wps: &[Waypoint], f: impl FnOnce(&mut PlannerOptions)) -> Plan {
    let mut o = PlannerOptions::default();
    f(&mut o);
    plan(wps, &o, &crazyflie()).expect("plan")
}

#[test]
fn unequal_spacing_on_a_line_is_not_redundant() {
    let xs = [0.0, 0.5, 2.0, 2.2, 4.0];
    let wps: Vec<Waypoint> = xs
        .iter()
        .map(|&x| Waypoint::new(x, 0.0, 1.0, 0.0))
        .collect();
    let p = plan_with(&wps, |_| {});
    assert_eq!(p.kept, vec![0, 1, 2, 3, 4]);
}

#[test]
fn consecutive_duplicates_are_dropped_keeping_the_first() {
    let wps = vec![
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(1.0, 0.0, 1.0, 0.0),
        Waypoint::new(1.0 + 5e-10, 0.0, 1.0, 0.0),
        Waypoint::new(1.0, 0.0, 1.0, 2.0 * PI), // same yaw modulo 2π
        Waypoint::new(1.0, 0.0, 1.0, 0.5),      // pure turn: kept
        Waypoint::new(1.0, 2.0, 1.0, 0.5),
    ];
    let p = plan_with(&wps, |_| {});
    assert_eq!(p.kept, vec![0, 2, 5, 6]);
    assert_eq!(
        p.removed,
        vec![
            (1, Removal::Duplicate { of: 0 }),
            (3, Removal::Duplicate { of: 2 }),
            (4, Removal::Duplicate { of: 2 }),
        ]
    );
    // The pure yaw turn got a positive duration from the yaw change.
    let expected = (0.5f64 + 1.0).ln() / 0.6;
    let d = p.trajectory.segment_durations()[1];
    assert!(
        (d - expected).abs() <= 1e-12 * expected,
        "{d} vs {expected}"
    );
    assert_plan_finite(&p);
}

#[test]
fn explicit_times_of_merged_segments_add_up() {
    let wps = vec![
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(1.0, 0.0, 1.0, 0.0), // redundant
        Waypoint::new(2.0, 0.0, 1.0, 0.0),
        Waypoint::new(2.0, 0.0, 1.0, 0.0), // duplicate
        Waypoint::new(2.0, 1.0, 1.0, 0.0), // redundant
        Waypoint::new(2.0, 2.0, 1.0, 0.0),
    ];
    let times = vec![1.0, 2.0, 0.5, 3.0, 4.0];
    let p = plan_with(&wps, |o| {
        o.time_allocation = TimeAllocation::Explicit(times.clone());
        o.time_scale = 2.0;
    });
    assert_eq!(p.kept, vec![0, 2, 5]);
    assert_eq!(
        p.removed,
        vec![
            (1, Removal::Redundant),
            (3, Removal::Duplicate { of: 2 }),
            (4, Removal::Redundant),
        ]
    );
    let d = p.trajectory.segment_durations();
    assert_eq!(d.len(), 2);
    assert!(
        (d[0] - 6.0).abs() < 1e-12 && (d[1] - 15.0).abs() < 1e-12,
        "{d:?}"
    );
    assert!((p.trajectory.duration() - 21.0).abs() < 1e-12);
}

#[test]
fn yaw_is_unwrapped_along_the_input() {
    let yaws = [3.0, -3.0, 3.1, -3.1, 0.0, 7.0];
    let wps: Vec<Waypoint> = yaws
        .iter()
        .enumerate()
        .map(|(i, &y)| Waypoint::new(i as f64, (i * i) as f64 * 0.3, 1.0, y))
        .collect();
    let p = plan_with(&wps, |_| {});
    let got: Vec<f64> = p.waypoints.iter().map(|w| w.yaw).collect();
    assert_eq!(got.len(), yaws.len());
    assert_eq!(got[0], 3.0);
    for i in 1..got.len() {
        let d = got[i] - got[i - 1];
        assert!(d.abs() <= PI, "step {i}: {d}");
        let k = (got[i] - yaws[i]) / (2.0 * PI);
        assert!((k - k.round()).abs() < 1e-12, "yaw {i} not congruent");
    }
    assert!((got[1] - (-3.0 + 2.0 * PI)).abs() < 1e-12);
    // The trajectory follows the unwrapped values.
    let end = p.trajectory.eval(p.trajectory.duration());
    assert!((end.yaw - got[5]).abs() < 1e-12);
}

#[test]
fn redundant_removal_keeps_a_long_turn() {
    // Equally spaced in position and yaw (4-D collinear) but turning 6 rad:
    // removing all middle points would leave a 6 rad jump that unwrapping
    // would turn into −0.28 rad, so enough points stay to keep steps <= π.
    let wps: Vec<Waypoint> = (0..7)
        .map(|i| Waypoint::new(i as f64, 0.0, 1.0, i as f64))
        .collect();
    let p = plan_with(&wps, |_| {});
    assert_eq!(p.kept, vec![0, 3, 6]);
    let end = p.trajectory.eval(1e9);
    assert!((end.yaw - 6.0).abs() < 1e-12);
    // A short turn along a line collapses to its ends.
    let short: Vec<Waypoint> = (0..7)
        .map(|i| Waypoint::new(i as f64, 0.0, 1.0, 0.1 * i as f64))
        .collect();
    assert_eq!(plan_with(&short, |_| {}).kept, vec![0, 6]);
}

// -------------------------------------------------------- time allocation --

#[test]
fn log_time_allocation_follows_eq_28() {
    let wps = vec![
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(3.0, 4.0, 1.0, 0.0),
        Waypoint::new(3.0, 4.0, 1.5, 0.0),
        Waypoint::new(3.0, 4.0, 1.5, -1.0),
    ];
    let p = plan_with(&wps, |o| {
        o.time_allocation = TimeAllocation::Log { k_t: 0.6 }
    });
    let expected = [6.0f64.ln() / 0.6, 1.5f64.ln() / 0.6, 2.0f64.ln() / 0.6];
    for (d, e) in p.trajectory.segment_durations().iter().zip(expected) {
        assert!((d - e).abs() <= 1e-12 * e, "{d} vs {e}");
    }
    let default_kt = plan_with(&wps, |_| {});
    assert_eq!(
        default_kt.trajectory.segment_durations(),
        p.trajectory.segment_durations()
    );
    let p2 = plan_with(&wps, |o| {
        o.time_allocation = TimeAllocation::Log { k_t: 1.2 };
        o.time_scale = 3.0;
    });
    for (d, e) in p2.trajectory.segment_durations().iter().zip(expected) {
        assert!((d - 1.5 * e).abs() <= 1e-12 * e);
    }
    let starts = p.trajectory.segment_starts();
    assert_eq!(starts[0], 0.0);
    assert!((starts[2] - expected[0] - expected[1]).abs() < 1e-12);
}

#[test]
fn constant_speed_allocation() {
    let wps = vec![
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(2.0, 0.0, 1.0, 0.0),
        Waypoint::new(2.0, 0.0, 1.0, 1.0),
    ];
    let p = plan_with(&wps, |o| {
        o.time_allocation = TimeAllocation::ConstantSpeed { speed_mps: 0.5 }
    });
    assert_eq!(p.trajectory.segment_durations(), &[4.0, 2.0]);
}

mod ext;
