//! Certified clearance of polynomial trajectory segments.
//!
//! A segment's position, a polynomial of degree `n` in local time `τ ∈ [0, T]`, is
//! rewritten in Bernstein form over `s = τ / T ∈ [0, 1]`. The curve lies in the convex
//! hull of its `n + 1` control points, so in their bounding box, and the distance
//! from that box to an obstacle bounds the curve's distance from below. The two end
//! control points are points of the curve, so their exact distances bound the
//! minimum from above. Branch and bound: a (sub-curve, obstacle) pair is dropped
//! once its lower bound proves it can neither break the margin nor lower the
//! minimum by more than the tolerance; otherwise the sub-curve is split in half (de
//! Casteljau), whose control boxes shrink towards the curve.
//!
//! The verdict is `Safe` only when every pair was dropped with a lower bound of at
//! least the margin, so it never calls a segment safe that comes closer than the
//! margin anywhere (tested against dense sampling), up to floating rounding, which a
//! small allowance covers. A violation is `proven` when a curve point closer than the
//! margin was found; when the subdivision budget runs out first (a curve grazing the
//! margin), the segment is reported as a violation that is not proven.

use super::geometry::Aabb;
use super::index::{Obstacle, Obstacles};
use crate::math::Vec3;
use crate::planner::PiecewisePolynomial;

/// Most control points (degree 15).
const MAX_POINTS: usize = 16;
/// The bounds as a candidate obstacle.
const BOUNDS: u32 = u32::MAX;

/// Options of the clearance check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClearanceOptions {
    /// Clearance every point must keep, in metres (from blocks and from the bounds).
    pub margin: f64,
    /// The reported minimum is within this many metres above the true one
    /// (default 1 mm).
    pub tolerance: f64,
    /// Deepest halving of a segment (default 40: 2⁻⁴⁰ of its duration).
    pub max_depth: u32,
    /// Most sub-curves examined per segment (default 100 000).
    pub max_pieces: usize,
}

impl ClearanceOptions {
    /// Defaults for a margin in metres.
    pub fn new(margin: f64) -> Self {
        ClearanceOptions {
            margin,
            tolerance: 1e-3,
            max_depth: 40,
            max_pieces: 100_000,
        }
    }
}

/// Whether a segment keeps the margin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// Certified: every point keeps at least the margin.
    Safe,
    /// Some point comes closer than the margin (or may: see `proven`).
    Violation {
        /// Trajectory time in seconds.
        t: f64,
        /// The point in metres.
        point: Vec3,
        /// What it comes close to.
        obstacle: Obstacle,
        /// Its clearance in metres (when not proven, a lower bound near `point`).
        clearance: f64,
        /// True when `point` is a point of the curve closer than the margin; false
        /// when the subdivision budget ran out while the bound was still below the
        /// margin (the segment grazes it).
        proven: bool,
    },
}

impl Verdict {
    /// True for [`Verdict::Safe`].
    pub fn is_safe(&self) -> bool {
        matches!(self, Verdict::Safe)
    }
}

/// The clearance of one segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentClearance {
    /// Index of the segment in the trajectory.
    pub segment: usize,
    /// The smallest clearance found at a point of the segment, in metres: an upper
    /// bound on the true minimum, within `tolerance` of it unless the budget ran out.
    pub min_clearance: f64,
    /// Certified lower bound on the segment's clearance, in metres.
    pub lower_bound: f64,
    /// Trajectory time (s) of the point where `min_clearance` was found.
    pub t_min: f64,
    /// What that closest approach is to.
    pub nearest: Obstacle,
    /// Safe or not.
    pub verdict: Verdict,
}

/// The clearance of a whole trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectoryClearance {
    /// Per segment, in order.
    pub segments: Vec<SegmentClearance>,
    /// The smallest `min_clearance` (infinite for an empty trajectory).
    pub min_clearance: f64,
    /// The smallest `lower_bound`.
    pub lower_bound: f64,
    /// True when every segment is safe.
    pub safe: bool,
}

impl TrajectoryClearance {
    /// The first segment that is not safe.
    pub fn first_violation(&self) -> Option<&SegmentClearance> {
        self.segments.iter().find(|s| !s.verdict.is_safe())
    }
}

/// Bernstein control points over `s ∈ [0, 1]` of the polynomial with ascending
/// coefficients `c` in `τ ∈ [0, duration]`.
pub fn bernstein(c: &[f64], duration: f64) -> Vec<f64> {
    let n = c.len().saturating_sub(1);
    // Power coefficients in s.
    let mut a = Vec::with_capacity(c.len());
    let mut f = 1.0;
    for &ci in c {
        a.push(ci * f);
        f *= duration;
    }
    let binom = |n: usize, k: usize| -> f64 {
        let mut r = 1.0;
        for i in 0..k {
            r = r * (n - i) as f64 / (i + 1) as f64;
        }
        r
    };
    (0..=n)
        .map(|k| (0..=k).map(|i| binom(k, i) / binom(n, i) * a[i]).sum())
        .collect()
}

/// Clearance of the candidate `c` (a block index or [`BOUNDS`]) at a point.
fn point_clearance(obs: &Obstacles, c: u32, p: &Vec3) -> f64 {
    if c == BOUNDS {
        obs.bounds().inside_clearance(p)
    } else {
        obs.blocks()[c as usize].point_distance(p)
    }
}

/// Lower bound of the clearance to `c` of any point in `b`.
fn box_clearance(obs: &Obstacles, c: u32, b: &Aabb) -> f64 {
    if c == BOUNDS {
        let w = obs.bounds();
        let mut m = f64::INFINITY;
        for i in 0..3 {
            m = m.min(b.min[i] - w.min[i]).min(w.max[i] - b.max[i]);
        }
        m
    } else {
        obs.blocks()[c as usize].box_distance(b)
    }
}

fn obstacle(c: u32) -> Obstacle {
    if c == BOUNDS {
        Obstacle::Bounds
    } else {
        Obstacle::Block(c as usize)
    }
}

struct Search<'a> {
    obs: &'a Obstacles,
    opts: ClearanceOptions,
    n: usize,
    t0: f64,
    duration: f64,
    cand: Vec<u32>,
    pieces: usize,
    /// Smallest sampled clearance: (value, s, point, candidate).
    best: (f64, f64, Vec3, u32),
    /// Smallest lower bound of a dropped pair.
    lower: f64,
    /// A pair left below the margin when the budget ran out: (bound, s, point, candidate).
    open: Option<(f64, f64, Vec3, u32)>,
}

impl Search<'_> {
    fn sample(&mut self, c: u32, s: f64, p: &Vec3) -> f64 {
        let v = point_clearance(self.obs, c, p);
        if v < self.best.0 {
            self.best = (v, s, *p, c);
        }
        v
    }

    /// Examines the sub-curve over `[s0, s1]` with control points `cp` against the
    /// candidates `cand[from..to]`.
    fn visit(
        &mut self,
        cp: &[Vec3; MAX_POINTS],
        s0: f64,
        s1: f64,
        depth: u32,
        from: usize,
        to: usize,
    ) {
        let n = self.n;
        self.pieces += 1;
        let mut bbox = Aabb::new(cp[0], cp[0]);
        let mut scale: f64 = 1.0;
        for p in &cp[1..=n] {
            bbox.min = bbox.min.inf(p);
            bbox.max = bbox.max.sup(p);
        }
        for p in &cp[..=n] {
            scale = scale.max(p.amax());
        }
        // Rounding in the subdivision moves control points by a few ulps.
        let allowance = 1e-13 * scale * n as f64;
        let margin = self.opts.margin;
        let tol = self.opts.tolerance;
        let exhausted = depth >= self.opts.max_depth || self.pieces >= self.opts.max_pieces;
        let keep_from = self.cand.len();
        for k in from..to {
            let c = self.cand[k];
            let e0 = self.sample(c, s0, &cp[0]);
            let e1 = self.sample(c, s1, &cp[n]);
            let lb = box_clearance(self.obs, c, &bbox) - allowance;
            let best = self.best.0;
            let matters = lb < best - tol || (best >= margin && lb < margin);
            if !matters {
                self.lower = self.lower.min(lb);
            } else if exhausted {
                self.lower = self.lower.min(lb);
                if lb < margin && self.open.is_none_or(|o| lb < o.0) {
                    let (s, p) = if e0 <= e1 { (s0, cp[0]) } else { (s1, cp[n]) };
                    self.open = Some((lb, s, p, c));
                }
            } else {
                self.cand.push(c);
            }
        }
        let keep_to = self.cand.len();
        if keep_to > keep_from {
            let (left, right) = split(cp, n);
            let sm = 0.5 * (s0 + s1);
            self.visit(&left, s0, sm, depth + 1, keep_from, keep_to);
            self.visit(&right, sm, s1, depth + 1, keep_from, keep_to);
        }
        self.cand.truncate(keep_from);
    }
}

/// De Casteljau at 1/2: the control points of both halves.
fn split(cp: &[Vec3; MAX_POINTS], n: usize) -> ([Vec3; MAX_POINTS], [Vec3; MAX_POINTS]) {
    let mut left = [Vec3::zeros(); MAX_POINTS];
    let mut right = [Vec3::zeros(); MAX_POINTS];
    let mut w = *cp;
    for r in 0..=n {
        left[r] = w[0];
        right[n - r] = w[n - r];
        for i in 0..n - r {
            w[i] = (w[i] + w[i + 1]) * 0.5;
        }
    }
    (left, right)
}

/// The clearance of a polynomial segment: `coefficients[axis]` ascending in local
/// time `τ ∈ [0, duration]` (seconds), which starts at trajectory time `t0`.
pub fn segment_clearance(
    obs: &Obstacles,
    coefficients: [&[f64]; 3],
    duration: f64,
    t0: f64,
    segment: usize,
    opts: &ClearanceOptions,
) -> SegmentClearance {
    let n = coefficients
        .iter()
        .map(|c| c.len())
        .max()
        .unwrap_or(1)
        .clamp(1, MAX_POINTS)
        - 1;
    let mut cp = [Vec3::zeros(); MAX_POINTS];
    for (axis, c) in coefficients.iter().enumerate() {
        let mut padded = c.to_vec();
        padded.resize(n + 1, 0.0);
        for (k, b) in bernstein(&padded, duration)
            .into_iter()
            .enumerate()
            .take(n + 1)
        {
            cp[k][axis] = b;
        }
    }
    let mut bbox = Aabb::new(cp[0], cp[0]);
    for p in &cp[1..=n] {
        bbox.min = bbox.min.inf(p);
        bbox.max = bbox.max.sup(p);
    }
    // Blocks at least this far from the whole control box can matter neither for the
    // margin nor for the minimum, which is at most the start point's clearance.
    let (start_clearance, _) = obs.point_clearance(&cp[0]);
    let reach = start_clearance.max(opts.margin) + opts.tolerance;
    let mut cand = vec![BOUNDS];
    obs.blocks_near(&bbox, reach, &mut cand);
    let count = cand.len();
    let mut search = Search {
        obs,
        opts: *opts,
        n,
        t0,
        duration,
        cand,
        pieces: 0,
        best: (f64::INFINITY, 0.0, cp[0], BOUNDS),
        lower: reach,
        open: None,
    };
    search.visit(&cp, 0.0, 1.0, 0, 0, count);
    let time = |s: f64| search.t0 + s * search.duration;
    let (value, s, point, c) = search.best;
    let verdict = if value < opts.margin {
        Verdict::Violation {
            t: time(s),
            point,
            obstacle: obstacle(c),
            clearance: value,
            proven: true,
        }
    } else if let Some((lb, s, point, c)) = search.open {
        Verdict::Violation {
            t: time(s),
            point,
            obstacle: obstacle(c),
            clearance: lb,
            proven: false,
        }
    } else {
        Verdict::Safe
    };
    SegmentClearance {
        segment,
        min_clearance: value,
        lower_bound: search.lower.min(value),
        t_min: time(s),
        nearest: obstacle(c),
        verdict,
    }
}

/// The clearance of every segment of `trajectory` (x, y, z; yaw is ignored).
pub fn trajectory_clearance(
    obs: &Obstacles,
    trajectory: &PiecewisePolynomial,
    opts: &ClearanceOptions,
) -> TrajectoryClearance {
    let segments: Vec<SegmentClearance> = (0..trajectory.segment_count())
        .map(|j| {
            segment_clearance(
                obs,
                [
                    trajectory.coefficients(j, 0),
                    trajectory.coefficients(j, 1),
                    trajectory.coefficients(j, 2),
                ],
                trajectory.segment_durations()[j],
                trajectory.segment_starts()[j],
                j,
                opts,
            )
        })
        .collect();
    TrajectoryClearance {
        min_clearance: segments
            .iter()
            .map(|s| s.min_clearance)
            .fold(f64::INFINITY, f64::min),
        lower_bound: segments
            .iter()
            .map(|s| s.lower_bound)
            .fold(f64::INFINITY, f64::min),
        safe: segments.iter().all(|s| s.verdict.is_safe()),
        segments,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::map::{Block, World};
    use proptest::prelude::*;

    fn obstacles(blocks: &[[f64; 6]]) -> Obstacles {
        Obstacles::new(&World {
            bounds: Aabb::from_extents([-4.0, 4.0, -4.0, 4.0, -4.0, 4.0]),
            blocks: blocks
                .iter()
                .map(|e| Block {
                    aabb: Aabb::from_extents(*e),
                    color: None,
                })
                .collect(),
        })
    }

    fn horner(c: &[f64], x: f64) -> f64 {
        c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
    }

    fn de_casteljau(b: &[f64], s: f64) -> f64 {
        let mut w = b.to_vec();
        for r in 1..w.len() {
            for i in 0..w.len() - r {
                w[i] = w[i] * (1.0 - s) + w[i + 1] * s;
            }
        }
        w[0]
    }

    #[test]
    fn bernstein_form_is_the_same_polynomial() {
        let c = [0.3, -1.2, 0.7, 2.0, -0.4, 0.05];
        let dur = 1.7;
        let b = bernstein(&c, dur);
        for i in 0..=20 {
            let s = i as f64 / 20.0;
            assert!((de_casteljau(&b, s) - horner(&c, s * dur)).abs() < 1e-12);
        }
        assert_eq!(b[0], c[0]);
    }

    #[test]
    fn a_straight_pass_by_a_block_has_the_exact_distance() {
        // x(τ) from −2 to 2 in 2 s along y = 1.3, z = 0, a block [−0.5, 0.5] × [−1, 1]
        // × [−1, 1]: the closest approach is 0.3 m along the face.
        let obs = obstacles(&[[-0.5, 0.5, -1.0, 1.0, -1.0, 1.0]]);
        let x = [-2.0, 2.0, 0.0, 0.0, 0.0, 0.0];
        let y = [1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let z = [0.0; 6];
        let safe = segment_clearance(
            &obs,
            [&x, &y, &z],
            2.0,
            5.0,
            3,
            &ClearanceOptions::new(0.25),
        );
        assert!(safe.verdict.is_safe());
        assert!((safe.min_clearance - 0.3).abs() < 1e-3 + 1e-12, "{safe:?}");
        assert!(safe.lower_bound <= 0.3 + 1e-12 && safe.lower_bound > 0.3 - 1e-3 - 1e-9);
        assert_eq!(safe.nearest, Obstacle::Block(0));
        assert!(safe.t_min >= 5.0 + 0.75 && safe.t_min <= 5.0 + 1.25);
        let unsafe_ = segment_clearance(
            &obs,
            [&x, &y, &z],
            2.0,
            5.0,
            3,
            &ClearanceOptions::new(0.35),
        );
        match unsafe_.verdict {
            Verdict::Violation {
                t,
                point,
                obstacle,
                clearance,
                proven,
            } => {
                assert!(proven);
                assert_eq!(obstacle, Obstacle::Block(0));
                assert!(clearance < 0.35);
                assert!((point - Vec3::new(-2.0 + 2.0 * (t - 5.0), 1.3, 0.0)).norm() < 1e-12);
            }
            Verdict::Safe => panic!("0.3 m from a block is not 0.35 m clear"),
        }
        // The bounds count too: 3.8 m up is 0.2 m from the ceiling.
        let y = [1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let z = [3.8, 0.0, 0.0, 0.0, 0.0, 0.0];
        let near_top = segment_clearance(
            &obs,
            [&x, &y, &z],
            2.0,
            0.0,
            0,
            &ClearanceOptions::new(0.25),
        );
        assert!(matches!(
            near_top.verdict,
            Verdict::Violation {
                obstacle: Obstacle::Bounds,
                ..
            }
        ));
    }

    #[test]
    fn a_curve_tangent_to_the_margin_is_not_called_safe() {
        // z(τ) = 1.5 − (τ − 1)² on τ ∈ [0, 2] peaks at 1.5 under a block whose floor is
        // at 1.75: tangent to a margin of exactly 0.25.
        let obs = obstacles(&[[-3.0, 3.0, -3.0, 3.0, 1.75, 3.0]]);
        let x = [0.0, 0.5, 0.0];
        let y = [0.0; 3];
        let z = [0.5, 2.0, -1.0];
        let v = segment_clearance(
            &obs,
            [&x, &y, &z],
            2.0,
            0.0,
            0,
            &ClearanceOptions::new(0.25),
        );
        assert!(!v.verdict.is_safe(), "{v:?}");
        assert!((v.min_clearance - 0.25).abs() < 1e-12);
        let clear = segment_clearance(
            &obs,
            [&x, &y, &z],
            2.0,
            0.0,
            0,
            &ClearanceOptions::new(0.2499),
        );
        assert!(clear.verdict.is_safe(), "{clear:?}");
    }

    /// A random polynomial segment of degree 3 to 7 inside [−3, 3]³ and some blocks.
    fn arb_segment() -> impl Strategy<Value = (Vec<[f64; 3]>, f64, Vec<[f64; 6]>, f64)> {
        (
            (3usize..=7).prop_flat_map(|deg| {
                prop::collection::vec(prop::array::uniform3(-2.5f64..2.5), deg + 1)
            }),
            0.2f64..3.0,
            prop::collection::vec(
                (
                    prop::array::uniform3(-3.0f64..2.5),
                    prop::array::uniform3(0.0f64..1.5),
                ),
                0..6,
            ),
            0.02f64..0.6,
        )
            .prop_map(|(cps, dur, boxes, margin)| {
                let blocks = boxes
                    .iter()
                    .map(|(lo, sz)| {
                        [
                            lo[0],
                            lo[0] + sz[0],
                            lo[1],
                            lo[1] + sz[1],
                            lo[2],
                            lo[2] + sz[2],
                        ]
                    })
                    .collect();
                (cps, dur, blocks, margin)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(150))]

        /// Never safe when dense sampling finds a point closer than the margin; the
        /// bounds bracket the sampled minimum.
        #[test]
        fn the_bound_never_says_safe_when_sampling_finds_a_violation(
            (cps, dur, blocks, margin) in arb_segment()
        ) {
            // Random Bernstein control points, converted to power form in τ so the
            // test starts from coefficients like a planner's.
            let n = cps.len() - 1;
            let mut coeffs = [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]];
            let binom = |n: usize, k: usize| -> f64 {
                (0..k).fold(1.0, |r, i| r * (n - i) as f64 / (i + 1) as f64)
            };
            for (axis, c) in coeffs.iter_mut().enumerate() {
                // p(s) = Σ_k b_k C(n,k) s^k (1−s)^(n−k); expand and rescale to τ.
                for (k, cp) in cps.iter().enumerate() {
                    for j in 0..=(n - k) {
                        let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                        c[k + j] += cp[axis] * binom(n, k) * binom(n - k, j) * sign;
                    }
                }
                let mut f = 1.0;
                for ci in c.iter_mut() {
                    *ci /= f;
                    f *= dur;
                }
            }
            let obs = obstacles(&blocks);
            let opts = ClearanceOptions::new(margin);
            let r = segment_clearance(&obs, [&coeffs[0], &coeffs[1], &coeffs[2]], dur, 0.0, 0, &opts);
            let samples = 4000;
            let mut sampled = f64::INFINITY;
            for i in 0..=samples {
                let tau = dur * i as f64 / samples as f64;
                let p = Vec3::new(horner(&coeffs[0], tau), horner(&coeffs[1], tau), horner(&coeffs[2], tau));
                sampled = sampled.min(obs.point_clearance(&p).0);
            }
            if sampled < margin - 1e-9 {
                prop_assert!(!r.verdict.is_safe(), "safe, but a sample has {sampled} < {margin}");
            }
            prop_assert!(r.lower_bound <= sampled + 1e-9, "{r:?} vs {sampled}");
            prop_assert!(r.min_clearance <= sampled + opts.tolerance + 1e-9, "{r:?} vs {sampled}");
            if let Verdict::Violation { t, point, clearance, proven: true, .. } = r.verdict {
                let q = Vec3::new(horner(&coeffs[0], t), horner(&coeffs[1], t), horner(&coeffs[2], t));
                prop_assert!((q - point).norm() < 1e-9);
                prop_assert!(clearance < margin);
                prop_assert!(obs.point_clearance(&point).0 <= clearance + 1e-12);
            }
        }
    }
}
