//! Sampling of a planned spline: thrust feasibility (differential flatness),
//! peak speed and acceleration, envelope excess and arc length.
//!
//! Each segment is sampled at its two ends and at `n` equally spaced interior
//! points `s = 1/(n+1), …, n/(n+1)` of its normalised time (default `n = 8`).
//! Because uniform time scaling maps `s` to itself, the samples of a rescaled
//! plan are the same points of the path, which makes the exact per-sample
//! rescaling solve in [`Sampler`] valid.
//!
//! Interior samples of a segment are skipped when they provably cannot change
//! any running maximum: the segment's Bernstein control points bound the
//! position, velocity and acceleration over the whole segment (convex hull
//! property), so if those bounds do not exceed the current peaks (and the
//! control polygon stays inside the waypoint box) the samples cannot either.
//! The reported values are therefore those of sampling every point, at a
//! fraction of the cost for typical paths.
//!
//! Arc length uses 8-point Gauss–Legendre quadrature of the speed per segment
//! (exact for a polynomial integrand of degree ≤ 15, e.g. straight segments;
//! the speed is the square root of a polynomial, so in general this is an
//! approximation: on a 2 000-waypoint random path the total is within about
//! 1e-5 of a 64-fold composite rule, while a single segment whose velocity
//! nearly vanishes inside it, where the speed has a kink, can be off by a
//! few tenths of a percent).
#![allow(clippy::needless_range_loop)] // fixed-size numeric kernels read best indexed

/// Number of Gauss–Legendre nodes per segment used for the arc length.
pub(crate) const GAUSS_NODES: usize = 8;
const _: () = assert!(GAUSS_NODES.is_multiple_of(CHUNK));

/// Samples are processed in SIMD-friendly groups of this many.
const CHUNK: usize = 4;
type Lanes = [f64; CHUNK];

use crate::math::lanes::Lanes as Vector;

/// Relative slack on the pruning bounds so that rounding differences between
/// a bound and a sample can never hide a larger sample.
const BOUND_SLACK: f64 = 1.0 + 1e-9;

/// Gauss–Legendre nodes and weights on `[0, 1]` (weights sum to 1), by Newton
/// iteration on the Legendre polynomial `P_n`.
pub(crate) fn gauss_legendre_unit(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for m in 2..=n {
                let p2 = ((2 * m - 1) as f64 * x * p1 - (m - 1) as f64 * p0) / m as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() <= 1e-16 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push(((1.0 - x) / 2.0, w / 2.0));
    }
    out
}

#[derive(Debug, Clone, Copy)]
struct Chunk<const N: usize> {
    s: Lanes,
    pos: [Lanes; N],
    vel: [Lanes; N],
    acc: [Lanes; N],
}

/// Precomputed monomial rows at the fixed normalised sample times.
#[derive(Debug, Clone)]
pub(crate) struct SampleTables<const N: usize> {
    chunks: Vec<Chunk<N>>,
    /// Quadrature weights and velocity monomial rows at the nodes.
    gauss_w: [[f64; CHUNK]; GAUSS_NODES / CHUNK],
    gauss_vel: [[[f64; CHUNK]; GAUSS_NODES / CHUNK]; N],
    end_vel: [f64; N],
    end_acc: [f64; N],
}

/// `[s^p, p s^(p−1), p(p−1) s^(p−2)]` for `p in 0..N`.
fn monomials<const N: usize>(s: f64) -> ([f64; N], [f64; N], [f64; N]) {
    let mut pw = [0.0; N];
    let mut v = 1.0;
    for p in pw.iter_mut() {
        *p = v;
        v *= s;
    }
    let mut vel = [0.0; N];
    let mut acc = [0.0; N];
    for j in 1..N {
        vel[j] = j as f64 * pw[j - 1];
    }
    for j in 2..N {
        acc[j] = (j * (j - 1)) as f64 * pw[j - 2];
    }
    (pw, vel, acc)
}

impl<const N: usize> SampleTables<N> {
    /// Tables for `interior` (≥ 1) interior samples and the given quadrature
    /// rule on `[0, 1]`. Groups are padded by repeating the last sample
    /// (repeats cannot change a maximum) or with zero quadrature weight.
    pub fn new(interior: usize, gauss: &[(f64, f64)]) -> Self {
        let interior = interior.max(1);
        let groups = interior.div_ceil(CHUNK);
        let mut chunks = Vec::with_capacity(groups);
        for g in 0..groups {
            let mut c = Chunk {
                s: [0.0; CHUNK],
                pos: [[0.0; CHUNK]; N],
                vel: [[0.0; CHUNK]; N],
                acc: [[0.0; CHUNK]; N],
            };
            for lane in 0..CHUNK {
                let m = (g * CHUNK + lane).min(interior - 1) + 1;
                let s = m as f64 / (interior + 1) as f64;
                let (pw, vel, acc) = monomials::<N>(s);
                c.s[lane] = s;
                for p in 0..N {
                    c.pos[p][lane] = pw[p];
                    c.vel[p][lane] = vel[p];
                    c.acc[p][lane] = acc[p];
                }
            }
            chunks.push(c);
        }
        let mut gauss_w = [[0.0; CHUNK]; GAUSS_NODES / CHUNK];
        let mut gauss_vel = [[[0.0; CHUNK]; GAUSS_NODES / CHUNK]; N];
        for (node, &(s, weight)) in gauss.iter().enumerate().take(GAUSS_NODES) {
            let (_, v, _) = monomials::<N>(s);
            gauss_w[node / CHUNK][node % CHUNK] = weight;
            for p in 0..N {
                gauss_vel[p][node / CHUNK][node % CHUNK] = v[p];
            }
        }
        let (_, end_vel, end_acc) = monomials::<N>(1.0);
        SampleTables {
            chunks,
            gauss_w,
            gauss_vel,
            end_vel,
            end_acc,
        }
    }
}

/// `Σ_p table[p][lane] · a[p][axis]` for `p in first..N`.
#[inline(always)]
fn eval_lanes<const N: usize>(
    table: &[Lanes; N],
    a: &[[f64; 4]; N],
    axis: usize,
    first: usize,
) -> Lanes {
    let mut out = [0.0; CHUNK];
    for p in first..N {
        let c = a[p][axis];
        for lane in 0..CHUNK {
            out[lane] += table[p][lane] * c;
        }
    }
    out
}

/// `max` without NaN special-casing (compiles to one instruction); NaNs are
/// caught later by the finiteness checks of the caller.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

#[inline(always)]
fn lane_max(v: &Lanes) -> f64 {
    fmax(fmax(v[0], v[1]), fmax(v[2], v[3]))
}

/// Running maxima over all samples of a plan.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sampler {
    gravity: f64,
    box_min: [f64; 3],
    box_max: [f64; 3],
    /// `F² − g²` with `F = thrust_margin · max_thrust / mass` (m²/s⁴), when
    /// the rescaling factor is wanted and hovering fits.
    margin_c: Option<f64>,
    /// Largest `‖a + g e3‖²` seen (m²/s⁴).
    pub peak_thrust_sq: f64,
    /// Time of the earliest sample attaining it (s).
    pub peak_time: f64,
    /// Largest `‖v‖²` (m²/s²).
    pub peak_speed_sq: f64,
    /// Largest `‖a‖²` (m²/s⁴).
    pub peak_acc_sq: f64,
    /// Smallest `α²` such that every sample meets the margin after scaling
    /// all times by `α` (below 1 when nothing is violated).
    pub alpha_sq: f64,
    /// Largest squared distance from the sampled path to the box (m²).
    pub excess_sq: f64,
    /// Per-axis largest excess above `box_max` (m, ≥ 0).
    pub above: [f64; 3],
    /// Per-axis largest excess below `box_min` (m, ≥ 0).
    pub below: [f64; 3],
    /// Accumulated arc length (m).
    pub arc: f64,
}

impl Sampler {
    /// Fresh accumulator for gravity `gravity` (m/s²), the waypoint box and
    /// `margin_c` as documented on the field.
    pub fn new(gravity: f64, box_min: [f64; 3], box_max: [f64; 3], margin_c: Option<f64>) -> Self {
        Sampler {
            gravity,
            box_min,
            box_max,
            margin_c,
            peak_thrust_sq: f64::NEG_INFINITY,
            peak_time: 0.0,
            peak_speed_sq: 0.0,
            peak_acc_sq: 0.0,
            alpha_sq: 0.0,
            excess_sq: 0.0,
            above: [0.0; 3],
            below: [0.0; 3],
            arc: 0.0,
        }
    }

    /// `α²` needed so that acceleration `a` (m/s², squared norm `acc_sq`)
    /// meets the margin after scaling time by `α`: with `β = 1/α²`,
    /// `‖β a + g e3‖² <= F²` is a convex quadratic in `β` that holds at
    /// `β = 0`, so it holds on `[0, β*]`; both branches avoid cancellation.
    #[inline(always)]
    fn requirement(&self, c: f64, a: [f64; 3], acc_sq: f64) -> f64 {
        if acc_sq > 0.0 {
            let ga = self.gravity * a[2];
            let root = (ga * ga + acc_sq * c).sqrt();
            let beta = if ga <= 0.0 {
                (root - ga) / acc_sq
            } else {
                c / (ga + root)
            };
            1.0 / beta
        } else {
            0.0
        }
    }

    #[inline(always)]
    fn record_thrust(&mut self, thrust_sq: f64, t: f64) {
        if thrust_sq > self.peak_thrust_sq
            || (thrust_sq == self.peak_thrust_sq && t < self.peak_time)
        {
            self.peak_thrust_sq = thrust_sq;
            self.peak_time = t;
        }
    }

    /// A sample at a waypoint (inside the box by construction): velocity
    /// (m/s) and acceleration (m/s²) at time `t` (s).
    #[inline(always)]
    fn knot(&mut self, t: f64, v: [f64; 3], a: [f64; 3]) {
        let g = self.gravity;
        let horiz = a[0] * a[0] + a[1] * a[1];
        let az_g = a[2] + g;
        self.record_thrust(horiz + az_g * az_g, t);
        self.peak_speed_sq = fmax(self.peak_speed_sq, v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        let acc_sq = horiz + a[2] * a[2];
        self.peak_acc_sq = fmax(self.peak_acc_sq, acc_sq);
        if let Some(c) = self.margin_c {
            let need = self.requirement(c, a, acc_sq);
            if need > self.alpha_sq || need.is_nan() {
                self.alpha_sq = need;
            }
        }
    }

    /// Which interior quantities could still raise a maximum, judged from the
    /// segment's Bernstein control points `b[i]` (lanes x, y, z, yaw; relative to the
    /// start `p0`): returns `(position, velocity, acceleration)` flags.
    #[inline(always)]
    fn needs<L: Vector, const N: usize>(
        &self,
        b: &[L; N],
        p0: &[f64; 4],
        inv2: f64,
    ) -> (bool, bool, bool) {
        // End control points are waypoints, inside the box by construction.
        let (mut lo, mut hi) = (b[1], b[1]);
        for bi in &b[2..N - 1] {
            lo = lo.min(*bi);
            hi = hi.max(*bi);
        }
        let (lo, hi) = (lo.to_array(), hi.to_array());
        let mut outside = false;
        for ax in 0..3 {
            outside |= lo[ax] + p0[ax] < self.box_min[ax] || hi[ax] + p0[ax] > self.box_max[ax];
        }

        // Velocity control points are (N−1)·Δb, acceleration ones
        // (N−1)(N−2)·Δ²b (normalised time). The yaw lane is masked out of the norms.
        let xyz = L::new(1.0, 1.0, 1.0, 0.0);
        let n = (N - 1) as f64;
        let mut vmax = L::splat(0.0);
        for i in 0..N - 1 {
            let d = b[i + 1].sub(b[i]).mul(xyz);
            vmax = vmax.max(d.mul(d).hsum());
        }
        let vmax = vmax.to_array()[0];
        let need_vel = vmax * (n * n * inv2) * BOUND_SLACK >= self.peak_speed_sq;

        let g = L::new(0.0, 0.0, self.gravity, 0.0);
        let scale = L::splat(n * (n - 1.0) * inv2);
        let two = L::splat(2.0);
        let mut acc = [L::splat(0.0); N];
        let (mut tmax, mut amax) = (L::splat(0.0), L::splat(0.0));
        for i in 0..N - 2 {
            let a = b[i + 2]
                .sub(two.mul(b[i + 1]))
                .add(b[i])
                .mul(scale)
                .mul(xyz);
            acc[i] = a;
            let t = a.add(g);
            tmax = tmax.max(t.mul(t).hsum());
            amax = amax.max(a.mul(a).hsum());
        }
        let (tmax, amax) = (tmax.to_array()[0], amax.to_array()[0]);
        let mut need_acc =
            tmax * BOUND_SLACK >= self.peak_thrust_sq || amax * BOUND_SLACK >= self.peak_acc_sq;
        if let (false, Some(c)) = (need_acc, self.margin_c) {
            let beta = 1.0 / fmax(self.alpha_sq, 1.0);
            let mut mmax: f64 = 0.0;
            for a in acc.iter().take(N - 2) {
                let a = a.to_array();
                let horiz = a[0] * a[0] + a[1] * a[1];
                let bz = beta * a[2] + self.gravity;
                mmax = fmax(mmax, beta * beta * horiz + bz * bz);
            }
            need_acc = mmax * BOUND_SLACK > c + self.gravity * self.gravity;
        }
        (outside, need_vel, need_acc)
    }

    /// Samples one segment.
    ///
    /// `a[p]` are its normalised-time power coefficients relative to the start point
    /// `p0` (so `a[0]` is zero), lanes x, y, z, yaw; `bern`, if given, its Bernstein
    /// control points relative to `p0` in the same lanes (used to skip samples that
    /// cannot matter); `t0` and `dur` its start time and duration in seconds;
    /// `sample_end` whether to sample `s = 1` too (needed when the next segment does
    /// not start with the same acceleration, or for the last segment).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn segment<L: Vector, const N: usize>(
        &mut self,
        tables: &SampleTables<N>,
        a: &[L; N],
        p0: &[f64; 4],
        bern: Option<&[L; N]>,
        t0: f64,
        dur: f64,
        sample_end: bool,
    ) {
        let inv = 1.0 / dur;
        let inv2 = inv * inv;
        let v0 = a[1].mul(L::splat(inv)).to_array();
        let a0 = L::splat(2.0).mul(a[2]).mul(L::splat(inv2)).to_array();
        self.knot(t0, [v0[0], v0[1], v0[2]], [a0[0], a0[1], a0[2]]);
        if sample_end {
            let (mut v1, mut a1) = (L::splat(0.0), L::splat(0.0));
            for p in 1..N {
                v1 = v1.add(L::splat(tables.end_vel[p]).mul(a[p]));
                a1 = a1.add(L::splat(tables.end_acc[p]).mul(a[p]));
            }
            let v1 = v1.mul(L::splat(inv)).to_array();
            let a1 = a1.mul(L::splat(inv2)).to_array();
            self.knot(t0 + dur, [v1[0], v1[1], v1[2]], [a1[0], a1[1], a1[2]]);
        }

        let (need_pos, need_vel, need_acc) = match bern {
            Some(b) => self.needs(b, p0, inv2),
            None => (true, true, true),
        };
        if need_pos || need_vel || need_acc {
            let a: [[f64; 4]; N] = std::array::from_fn(|p| a[p].to_array());
            for chunk in &tables.chunks {
                self.chunk(
                    chunk,
                    &a,
                    p0,
                    t0,
                    dur,
                    inv,
                    inv2,
                    [need_pos, need_vel, need_acc],
                );
            }
        }

        // Speed at the quadrature nodes, CHUNK nodes a vector: each coefficient is
        // broadcast once and serves both groups.
        let coef: [[L; 3]; N] =
            std::array::from_fn(|p| [a[p].bcast0(), a[p].bcast1(), a[p].bcast2()]);
        let mut total = 0.0;
        for group in 0..GAUSS_NODES / CHUNK {
            let mut v = [L::splat(0.0); 3];
            for p in 1..N {
                let row = L::load(&tables.gauss_vel[p][group]);
                for ax in 0..3 {
                    v[ax] = v[ax].add(row.mul(coef[p][ax]));
                }
            }
            let sq = v[0].mul(v[0]).add(v[1].mul(v[1])).add(v[2].mul(v[2]));
            let part = L::load(&tables.gauss_w[group]).mul(sq.sqrt());
            total += part.hsum().to_array()[0];
        }
        self.arc += total;
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn chunk<const N: usize>(
        &mut self,
        chunk: &Chunk<N>,
        a: &[[f64; 4]; N],
        p0: &[f64; 4],
        t0: f64,
        dur: f64,
        inv: f64,
        inv2: f64,
        need: [bool; 3],
    ) {
        let [need_pos, need_vel, need_acc] = need;
        if need_acc {
            let mut acc = [[0.0; CHUNK]; 3];
            for ax in 0..3 {
                acc[ax] = eval_lanes(&chunk.acc, a, ax, 2);
                for lane in 0..CHUNK {
                    acc[ax][lane] *= inv2;
                }
            }
            let g = self.gravity;
            let mut thrust = [0.0; CHUNK];
            let mut mag = [0.0; CHUNK];
            for lane in 0..CHUNK {
                let horiz = acc[0][lane] * acc[0][lane] + acc[1][lane] * acc[1][lane];
                let az_g = acc[2][lane] + g;
                thrust[lane] = horiz + az_g * az_g;
                mag[lane] = horiz + acc[2][lane] * acc[2][lane];
            }
            if lane_max(&thrust) >= self.peak_thrust_sq {
                for lane in 0..CHUNK {
                    self.record_thrust(thrust[lane], t0 + chunk.s[lane] * dur);
                }
            }
            self.peak_acc_sq = fmax(self.peak_acc_sq, lane_max(&mag));
            if let Some(c) = self.margin_c {
                for lane in 0..CHUNK {
                    let need =
                        self.requirement(c, [acc[0][lane], acc[1][lane], acc[2][lane]], mag[lane]);
                    if need > self.alpha_sq || need.is_nan() {
                        self.alpha_sq = need;
                    }
                }
            }
        }
        if need_vel {
            let mut speed = [0.0; CHUNK];
            for ax in 0..3 {
                let v = eval_lanes(&chunk.vel, a, ax, 1);
                for lane in 0..CHUNK {
                    speed[lane] += v[lane] * v[lane];
                }
            }
            self.peak_speed_sq = fmax(self.peak_speed_sq, lane_max(&speed) * inv * inv);
        }
        if need_pos {
            let mut ex = [0.0; CHUNK];
            for ax in 0..3 {
                let p = eval_lanes(&chunk.pos, a, ax, 1);
                let hi = self.box_max[ax] - p0[ax];
                let lo = self.box_min[ax] - p0[ax];
                let mut up = [0.0; CHUNK];
                let mut down = [0.0; CHUNK];
                for lane in 0..CHUNK {
                    up[lane] = p[lane] - hi;
                    down[lane] = lo - p[lane];
                    let e = fmax(fmax(up[lane], down[lane]), 0.0);
                    ex[lane] += e * e;
                }
                self.above[ax] = fmax(self.above[ax], lane_max(&up));
                self.below[ax] = fmax(self.below[ax], lane_max(&down));
            }
            self.excess_sq = fmax(self.excess_sq, lane_max(&ex));
        }
    }
}
