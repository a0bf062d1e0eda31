//! Linear-time minimum-derivative spline solve in Hermite coordinates.
//!
//! Every segment `j` (duration `T_j`) is written in normalised time
//! `s = τ / T_j ∈ [0, 1]` as a two-point Hermite polynomial of degree
//! `2k − 1` fixed by derivatives `0..k` at both ends. In normalised time the
//! `i`-th derivative datum is `T_jⁱ · yᵢ` (with `yᵢ` the `i`-th time
//! derivative), so the cost `∫(p⁽ᵏ⁾)² dτ` of the segment is
//! `T_j^(1−2k) · dᵀ Q d` with the constant Gram matrix `Q` of
//! [`HermiteTables`] and `d` the scaled data; `T_j` only enters through the
//! diagonal scalings `T_jⁱ`.
//!
//! The unknowns are derivatives `1..k` at interior waypoints (`k − 1` per
//! waypoint and axis). Setting the gradient of `Σ_j T_j^(1−2k) dⱼᵀ Q dⱼ` to zero
//! gives a symmetric positive-definite block-tridiagonal system with
//! `(k−1) × (k−1)` blocks; its rows are exactly the continuity conditions of
//! derivatives `k..=2k−2` (integrate by parts). The system is assembled on the
//! fly, scaled symmetrically by the Jacobi factors `1/sqrt(A_ii)` rounded to
//! powers of two (exact in floating point, no square roots; the scaled
//! diagonal lies in `[1, 4)`, so a 1 µs segment next to a 10 s one keeps
//! order-one pivots), factored once by block LDLᵀ (scalar LDLᵀ of the band,
//! backward stable for positive-definite matrices) and applied to all four
//! axes (x, y, z, yaw) at once. Durations are first divided by the longest one
//! so that the powers `T^(3−2k) … T^(−1)` cannot overflow unless durations
//! differ by more than ~20 orders of magnitude.
//!
//! * Degrees 3, 5 and 7 (`k <= 4`): the factor blocks are written into the
//!   caller's coefficient buffer (they fit its slots), and back substitution
//!   is fused with the conversion to power coefficients: segments are
//!   emitted from last to first as soon as both end derivatives are known.
//!   For degree 5 the scaled condition number stays below about `2.4/ρ` for
//!   a duration ratio `ρ`, so one plain solve is always enough in practice.
//! * Degrees 9 to 15: the factor blocks do not fit the coefficient slots,
//!   so they are kept in their own vector; otherwise the same.
//! * If a pivot falls below [`PIVOT_FLOOR`] (numerically singular, only for
//!   extreme duration ratios, mostly at high degree where the scaled
//!   condition number grows like `ρ^(3−2k)`) the system is factored once
//!   more with a tiny relative diagonal shift [`REGULARISATION`], and the
//!   solution is polished by fixed-precision iterative refinement against
//!   the unshifted system with that factorisation until the componentwise
//!   backward error stops improving; this restores every direction the data
//!   determine in double precision.
//!
//! Cost and memory are linear in the number of waypoints; nothing is
//! allocated per waypoint in the loops.
//!
//! Accuracy: derivatives `0..k` are continuous by construction; the solved
//! orders `k..=2k−2` are continuous to about 1e-11 of their scale for degree
//! 5. For high degrees and strongly uneven durations the top orders lose
//! digits (about 1e-8 at degree 7 and 1e-4 at degree 9 for duration ratios
//! near 50): that is inherent to representing the solution by Hermite
//! derivatives in double precision (rounding the *exact* solution's
//! derivatives to `f64` already produces jumps of that size).
#![allow(clippy::needless_range_loop)] // small fixed-size numeric kernels read best indexed

use super::hermite::HermiteTables;
use super::{PlanError, Waypoint};

/// Per-degree constants in fixed-size form (`N = 2K`, `M = K − 1`).
pub(crate) struct Consts<const K: usize, const N: usize, const M: usize> {
    /// `h[power][data]`: Hermite basis in ascending powers of `s`.
    pub h: [[f64; N]; N],
    /// Bernstein control point `i < K` (relative to the start position) as
    /// `Σ_r bern_start[i][r] · d_r` over start derivatives `r = 1..=i`.
    pub bern_start: [[f64; K]; K],
    /// Control point `N − 1 − i` relative to the end position, over end
    /// derivatives.
    pub bern_end: [[f64; K]; K],
    q_ss: [[f64; M]; M],
    q_ee: [[f64; M]; M],
    q_es: [[f64; M]; M],
    q_sp: [f64; M],
    q_ep: [f64; M],
}

impl<const K: usize, const N: usize, const M: usize> Consts<K, N, M> {
    /// Computes the constants for this degree (`O(K³)`, done once per plan).
    pub fn new() -> Self {
        const { assert!(N == 2 * K && M + 1 == K && K >= 2) };
        let t = HermiteTables::new(K);
        let q = |a: usize, b: usize| t.q[a * N + b];
        let mut h = [[0.0; N]; N];
        for p in 0..N {
            for d in 0..N {
                h[p][d] = t.h[p * N + d];
            }
        }
        // Bernstein form of degree n = N − 1: the r-th derivative at 0 is
        // n!/(n−r)! Δʳb₀, so b_i = Σ_r C(i, r) (n−r)!/n! p⁽ʳ⁾(0); at 1 the
        // same with backward differences and sign (−1)ʳ.
        let n = N - 1;
        let mut bern_start = [[0.0; K]; K];
        let mut bern_end = [[0.0; K]; K];
        for i in 0..K {
            let mut binom = 1.0; // C(i, r)
            let mut falling = 1.0; // n!/(n−r)!
            for r in 0..=i {
                if r > 0 {
                    binom = binom * (i + 1 - r) as f64 / r as f64;
                    falling *= (n + 1 - r) as f64;
                }
                bern_start[i][r] = binom / falling;
                bern_end[i][r] = if r % 2 == 0 { 1.0 } else { -1.0 } * binom / falling;
            }
        }
        let mut c = Consts {
            h,
            bern_start,
            bern_end,
            q_ss: [[0.0; M]; M],
            q_ee: [[0.0; M]; M],
            q_es: [[0.0; M]; M],
            q_sp: [0.0; M],
            q_ep: [0.0; M],
        };
        for i in 0..M {
            for l in 0..M {
                c.q_ss[i][l] = q(1 + i, 1 + l);
                c.q_ee[i][l] = q(K + 1 + i, K + 1 + l);
                c.q_es[i][l] = q(K + 1 + i, 1 + l);
            }
            c.q_sp[i] = q(1 + i, K);
            c.q_ep[i] = q(K + 1 + i, K);
        }
        c
    }
}

/// Derivatives `1..K` (rows) of the four axes (columns) at one waypoint, in
/// units of the normalised time `t / T_ref`.
pub(crate) type Derivs<const M: usize> = [[f64; 4]; M];

/// One interior waypoint's share of the LDLᵀ factor of the banded system:
/// `A = L D Lᵀ` with `L` block lower bidiagonal (unit lower triangular
/// diagonal blocks `l`, sub-diagonal blocks `f`) and `D` diagonal. This is
/// exactly scalar LDLᵀ of the band, which is backward stable for symmetric
/// positive-definite matrices without pivoting.
#[derive(Debug, Clone, Copy)]
struct Block<const M: usize> {
    /// Sub-diagonal block `F_w = Ẽ_w L_{w−1}⁻ᵀ D_{w−1}⁻¹`.
    f: [[f64; M]; M],
    /// Unit lower-triangular diagonal block (strict lower part used).
    l: [[f64; M]; M],
    /// Reciprocal pivots `1 / D`.
    rd: [f64; M],
    /// Forward-substituted right-hand side `D⁻¹ L⁻¹ b` (4 axes).
    z: Derivs<M>,
    /// Jacobi scaling (a power of two close to `1 / sqrt(A_ii)`).
    sigma: [f64; M],
}

impl<const M: usize> Block<M> {
    /// Number of `f64` a block occupies when packed (only the strict lower
    /// triangle of `l` is stored).
    const PACKED: usize = M * M + M * (M - 1) / 2 + 6 * M;

    /// Copies the block into `dst[..PACKED]` (the caller guarantees the
    /// length).
    #[inline(always)]
    fn pack(&self, dst: &mut [f64]) {
        let (f, rest) = dst.split_at_mut(M * M);
        f.copy_from_slice(self.f.as_flattened());
        let (l, rest) = rest.split_at_mut(M * (M - 1) / 2);
        let mut k = 0;
        for i in 1..M {
            for p in 0..i {
                l[k] = self.l[i][p];
                k += 1;
            }
        }
        let (rd, rest) = rest.split_at_mut(M);
        rd.copy_from_slice(&self.rd);
        let (z, rest) = rest.split_at_mut(4 * M);
        z.copy_from_slice(self.z.as_flattened());
        rest[..M].copy_from_slice(&self.sigma);
    }

    /// Inverse of [`pack`](Self::pack).
    #[inline(always)]
    fn unpack(src: &[f64]) -> Self {
        let mut b = Block {
            f: [[0.0; M]; M],
            l: [[0.0; M]; M],
            rd: [0.0; M],
            z: [[0.0; 4]; M],
            sigma: [0.0; M],
        };
        let (f, rest) = src.split_at(M * M);
        b.f.as_flattened_mut().copy_from_slice(f);
        let (l, rest) = rest.split_at(M * (M - 1) / 2);
        let mut k = 0;
        for i in 1..M {
            for p in 0..i {
                b.l[i][p] = l[k];
                k += 1;
            }
        }
        let (rd, rest) = rest.split_at(M);
        b.rd.copy_from_slice(rd);
        let (z, rest) = rest.split_at(4 * M);
        b.z.as_flattened_mut().copy_from_slice(z);
        b.sigma.copy_from_slice(&rest[..M]);
        b
    }
}

/// `w[r] = τ^(1 − N + r)` for `r in 1..=N−2` (other entries unused).
#[inline(always)]
fn weights<const N: usize>(tau: f64) -> [f64; N] {
    let inv = 1.0 / tau;
    let mut w = [0.0; N];
    let mut v = inv;
    let mut r = N - 2;
    loop {
        w[r] = v;
        if r == 1 {
            break;
        }
        r -= 1;
        v *= inv;
    }
    w
}

#[inline(always)]
fn delta(a: &Waypoint, b: &Waypoint) -> [f64; 4] {
    [
        b.position.x - a.position.x,
        b.position.y - a.position.y,
        b.position.z - a.position.z,
        b.yaw - a.yaw,
    ]
}

const PIVOT_FAILURE: PlanError = PlanError::NumericalFailure {
    reason: "the smoothness equations are numerically singular",
};

/// Jacobi scaling factor for a positive diagonal entry `d`, rounded to a
/// power of two (`σ = 2^(−⌊e/2⌋)` for `d = m·2^e`, so `σ² d ∈ [1, 4)`).
/// Power-of-two scaling is exact in floating point and needs no square root
/// or division. Fails for non-positive, subnormal or non-finite `d`.
#[inline(always)]
fn jacobi_scale(d: f64) -> Result<f64, PlanError> {
    if !(d >= f64::MIN_POSITIVE && d.is_finite()) {
        return Err(PIVOT_FAILURE);
    }
    let e = ((d.to_bits() >> 52) & 0x7ff) as i64 - 1023;
    let half = e.div_euclid(2);
    Ok(f64::from_bits(((1023 - half) as u64) << 52))
}

/// Smallest accepted pivot relative to the (scaled, order-one) diagonal
/// entry it came from. The exact pivots of the positive-definite system are
/// positive, but for extreme duration ratios at high degree (the scaled
/// condition number grows like `ρ^(3−2k)` for a duration ratio `ρ`) they
/// sink into the rounding noise of the elimination. Then the system is
/// factored again with the Tikhonov term [`REGULARISATION`].
const PIVOT_FLOOR: f64 = 1e-11;

/// Relative diagonal shift `λ` of the fallback factorisation: it damps only
/// directions the data cannot determine in double precision (eigenvalues of
/// the scaled system below about `λ`); iterative refinement against the
/// unshifted system then restores every well-determined direction.
const REGULARISATION: f64 = 1e-11;

/// LDLᵀ of a small symmetric positive-definite block: unit lower `l` and
/// reciprocal pivots. `diag` are the diagonal entries before elimination
/// (for the pivot floor).
#[inline(always)]
fn ldl<const M: usize>(
    s: &[[f64; M]; M],
    diag: &[[f64; M]; M],
) -> Result<([[f64; M]; M], [f64; M]), PlanError> {
    let mut l = [[0.0; M]; M];
    let mut t = [[0.0; M]; M]; // t[i][p] = l[i][p] · d_p
    let mut rd = [0.0; M];
    if M == 2 {
        // Same factor, but the second pivot comes from the determinant
        // (d₁ = det / d₀) so both divisions run in parallel instead of in
        // sequence on the elimination's dependency chain.
        let (s00, s10, s11) = (s[0][0], s[M - 1][0], s[M - 1][M - 1]);
        let det = s00 * s11 - s10 * s10;
        if !(s00 > PIVOT_FLOOR * diag[0][0]
            && det > PIVOT_FLOOR * diag[M - 1][M - 1] * s00
            && det.is_finite())
        {
            return Err(PIVOT_FAILURE);
        }
        rd[0] = 1.0 / s00;
        rd[M - 1] = s00 / det;
        l[M - 1][0] = s10 * rd[0];
        return Ok((l, rd));
    }
    for j in 0..M {
        let mut d = s[j][j];
        for p in 0..j {
            d -= l[j][p] * t[j][p];
        }
        if !d.is_finite() {
            return Err(PIVOT_FAILURE);
        }
        if d <= PIVOT_FLOOR * diag[j][j] {
            return Err(PIVOT_FAILURE);
        }
        rd[j] = 1.0 / d;
        for i in j + 1..M {
            let mut v = s[i][j];
            for p in 0..j {
                v -= l[i][p] * t[j][p];
            }
            t[i][j] = v;
            l[i][j] = v * rd[j];
        }
    }
    Ok((l, rd))
}

/// The scaled rows of one interior waypoint `w`: diagonal block `D̃_w`,
/// coupling `Ẽ_w` to waypoint `w − 1` (zero for the first), right-hand side
/// `b̃_w` and the Jacobi scaling used.
struct Local<const M: usize> {
    d: [[f64; M]; M],
    e: [[f64; M]; M],
    b: Derivs<M>,
    sigma: [f64; M],
}

/// Assembles [`Local`] from the weights and position differences of the
/// segments left (`wl`, `dl`) and right (`wr`, `dr`) of the waypoint.
#[inline(always)]
fn local<const K: usize, const N: usize, const M: usize>(
    c: &Consts<K, N, M>,
    wl: &[f64; N],
    wr: &[f64; N],
    dl: &[f64; 4],
    dr: &[f64; 4],
    prev_sigma: Option<&[f64; M]>,
    shift: f64,
) -> Result<Local<M>, PlanError> {
    let mut d = [[0.0; M]; M];
    for i in 0..M {
        for l in 0..M {
            let r = i + l + 2;
            d[i][l] = wl[r] * c.q_ee[i][l] + wr[r] * c.q_ss[i][l];
        }
    }
    let mut sigma = [0.0; M];
    for i in 0..M {
        sigma[i] = jacobi_scale(d[i][i])?;
    }
    for i in 0..M {
        for l in 0..M {
            d[i][l] *= sigma[i] * sigma[l];
        }
        d[i][i] *= 1.0 + shift;
    }
    let mut b = [[0.0; 4]; M];
    for i in 0..M {
        let left = wl[i + 1] * c.q_ep[i];
        let right = wr[i + 1] * c.q_sp[i];
        for ax in 0..4 {
            b[i][ax] = -sigma[i] * (left * dl[ax] + right * dr[ax]);
        }
    }
    let mut e = [[0.0; M]; M];
    if let Some(ps) = prev_sigma {
        for i in 0..M {
            for l in 0..M {
                e[i][l] = wl[i + l + 2] * c.q_es[i][l] * sigma[i] * ps[l];
            }
        }
    }
    Ok(Local { d, e, b, sigma })
}

/// The previous waypoint's unit factor, reciprocal pivots and
/// unit-forward-substituted right-hand side.
type PrevFactor<'a, const M: usize> = (&'a [[f64; M]; M], &'a [f64; M], &'a Derivs<M>);

/// Forward elimination step for one waypoint: given its rows and the
/// previous waypoint's `(l, rd, y)` (unit factor, reciprocal pivots and
/// unit-forward-substituted right-hand side), returns the new block and the
/// waypoint's own `y`. `rhs` replaces `loc.b` when solving for a correction.
#[inline(always)]
fn eliminate<const M: usize>(
    loc: &Local<M>,
    rhs: &Derivs<M>,
    prev: Option<PrevFactor<'_, M>>,
) -> Result<(Block<M>, Derivs<M>), PlanError> {
    let mut s = loc.d;
    let mut y = *rhs;
    let mut f = [[0.0; M]; M];
    if let Some((pl, prd, py)) = prev {
        // H = Ẽ L⁻ᵀ, F = H D⁻¹, S −= F Hᵀ, y −= F y_prev.
        let mut h = [[0.0; M]; M];
        for i in 0..M {
            for col in 0..M {
                let mut v = loc.e[i][col];
                for p in 0..col {
                    v -= pl[col][p] * h[i][p];
                }
                h[i][col] = v;
                f[i][col] = v * prd[col];
            }
        }
        for i in 0..M {
            for l in 0..=i {
                let mut v = 0.0;
                for p in 0..M {
                    v += f[i][p] * h[l][p];
                }
                s[i][l] -= v;
            }
            for ax in 0..4 {
                let mut v = 0.0;
                for p in 0..M {
                    v += f[i][p] * py[p][ax];
                }
                y[i][ax] -= v;
            }
        }
        for i in 0..M {
            for l in i + 1..M {
                s[i][l] = s[l][i];
            }
        }
    }
    let (l, rd) = ldl(&s, &loc.d)?;
    for i in 0..M {
        for p in 0..i {
            for ax in 0..4 {
                y[i][ax] -= l[i][p] * y[p][ax];
            }
        }
    }
    let mut z = y;
    for i in 0..M {
        for ax in 0..4 {
            z[i][ax] *= rd[i];
        }
    }
    let block = Block {
        f,
        l,
        rd,
        z,
        sigma: loc.sigma,
    };
    Ok((block, y))
}

/// Backward substitution step: `x_w = L_w⁻ᵀ (z_w − F_{w+1}ᵀ x_{w+1})`.
#[inline(always)]
fn back_step<const M: usize>(
    b: &Block<M>,
    z: &Derivs<M>,
    next: Option<(&[[f64; M]; M], &Derivs<M>)>,
) -> Derivs<M> {
    let mut x = *z;
    if let Some((nf, nx)) = next {
        for col in 0..M {
            for ax in 0..4 {
                let mut v = 0.0;
                for i in 0..M {
                    v += nf[i][col] * nx[i][ax];
                }
                x[col][ax] -= v;
            }
        }
    }
    for i in (0..M).rev() {
        for p in i + 1..M {
            for ax in 0..4 {
                x[i][ax] -= b.l[p][i] * x[p][ax];
            }
        }
    }
    x
}

/// Forward pass of the fast path (`K <= 4`): factors the system into the
/// coefficient buffer (slot `w` holds the block of waypoint `w`, slot 0 is
/// unused), so the buffer never needs a separate zero fill. Returns `false`
/// (and leaves `storage` to be rebuilt) if the plain factorisation is
/// numerically singular.
fn fast_forward<const K: usize, const N: usize, const M: usize>(
    c: &Consts<K, N, M>,
    pts: &[Waypoint],
    durations: &[f64],
    inv_ref: f64,
    storage: &mut Vec<f64>,
) -> Result<bool, PlanError> {
    let width = 4 * N;
    let segments = durations.len().min(pts.len().saturating_sub(1));
    if segments < 2 {
        return Ok(false);
    }
    storage.clear();
    storage.resize(width, 0.0);
    let mut wl = weights::<N>(durations[0] * inv_ref);
    let mut dl = delta(&pts[0], &pts[1]);
    let mut prev: Option<(Block<M>, Derivs<M>)> = None;
    for w in 1..segments {
        let wr = weights::<N>(durations[w] * inv_ref);
        let dr = delta(&pts[w], &pts[w + 1]);
        let loc = local(
            c,
            &wl,
            &wr,
            &dl,
            &dr,
            prev.as_ref().map(|p| &p.0.sigma),
            0.0,
        )?;
        let Ok((block, y)) = eliminate(
            &loc,
            &loc.b,
            prev.as_ref().map(|(pb, py)| (&pb.l, &pb.rd, py)),
        ) else {
            storage.clear();
            return Ok(false);
        };
        let mut slot = [[0.0; N]; 4];
        block.pack(slot.as_flattened_mut());
        storage.extend_from_slice(slot.as_flattened());
        prev = Some((block, y));
        wl = wr;
        dl = dr;
    }
    Ok(storage.len() == segments * width)
}

/// Largest number of iterative-refinement steps of the regularised fallback.
const MAX_REFINEMENT_STEPS: usize = 4;

/// Receives the solved end derivatives of one segment (see [`solve_and_emit`]).
pub(crate) trait Emit<const M: usize> {
    /// `(segment, start, end, slot)`.
    fn emit(&mut self, j: usize, start: &Derivs<M>, end: &Derivs<M>, slot: &mut [f64]);
}

/// Solves the smoothness equations and hands every segment to
/// `emit.emit(segment, start, end, slot)`, from the last segment to the first,
/// where `start`/`end` are its end derivatives and `slot` is its
/// `4·N`-value chunk of `storage` (the caller's coefficient buffer, which is
/// also used as scratch space for the factor when it fits).
///
/// `pts` are the kept waypoints, `durations[j]` the duration of segment `j`
/// in seconds and `inv_ref = 1 / T_ref` the time normalisation of the
/// derivative units. With `smooth == false` (or two waypoints) all interior
/// derivatives are zero and no system is solved.
///
/// See the module documentation for the fast path (`K <= 4`, factor stored
/// in the coefficient buffer), the general path and the regularised,
/// refined fallback for numerically singular systems.
///
/// Inlined into its caller, so that an [`Emit`] whose method is inlined too is
/// compiled with the caller's target features (the planner's AVX2 copy).
#[inline(always)]
pub(crate) fn solve_and_emit<const K: usize, const N: usize, const M: usize, F>(
    c: &Consts<K, N, M>,
    pts: &[Waypoint],
    durations: &[f64],
    inv_ref: f64,
    smooth: bool,
    storage: &mut Vec<f64>,
    emit: &mut F,
) -> Result<(), PlanError>
where
    F: Emit<M>,
{
    let width = 4 * N;
    let segments = durations.len().min(pts.len().saturating_sub(1));
    storage.clear();
    storage.reserve(segments * width);
    let zero: Derivs<M> = [[0.0; 4]; M];
    if !smooth || segments < 2 {
        storage.resize(segments * width, 0.0);
        for (j, slot) in storage.chunks_exact_mut(width).enumerate().rev() {
            emit.emit(j, &zero, &zero, slot);
        }
        return Ok(());
    }
    let interior = segments - 1;
    let weights_of = |j: usize| weights::<N>(durations[j] * inv_ref);

    let in_place = Block::<M>::PACKED <= width;
    if in_place && fast_forward(c, pts, durations, inv_ref, storage)? {
        // Back substitution fused with emission; the block of waypoint w
        // lives in the slot of segment w and is read before that segment
        // is emitted.
        let mut next: Option<([[f64; M]; M], Derivs<M>)> = None;
        let mut next_y = zero;
        for w in (1..=interior).rev() {
            let slot = &mut storage[w * width..(w + 1) * width];
            let b = Block::unpack(slot);
            let x = back_step(&b, &b.z, next.as_ref().map(|(f, x)| (f, x)));
            let mut y = [[0.0; 4]; M];
            for i in 0..M {
                for ax in 0..4 {
                    y[i][ax] = x[i][ax] * b.sigma[i];
                }
            }
            emit.emit(w, &y, &next_y, slot);
            next = Some((b.f, x));
            next_y = y;
        }
        emit.emit(0, &zero, &next_y, &mut storage[..width]);
        return Ok(());
    }

    // General path: factor into a separate vector (plain first, shifted if
    // the plain factorisation is numerically singular), solve, refine
    // against the unshifted system, emit.
    let mut blocks: Vec<Block<M>> = Vec::with_capacity(interior);
    let factor = |blocks: &mut Vec<Block<M>>, shift: f64| -> Result<(), PlanError> {
        blocks.clear();
        let mut wl = weights_of(0);
        let mut dl = delta(&pts[0], &pts[1]);
        let mut prev_y = zero;
        for w in 1..=interior {
            let wr = weights_of(w);
            let dr = delta(&pts[w], &pts[w + 1]);
            let prev = blocks.last();
            let loc = local(c, &wl, &wr, &dl, &dr, prev.map(|p| &p.sigma), shift)?;
            let (block, y) = eliminate(&loc, &loc.b, prev.map(|pb| (&pb.l, &pb.rd, &prev_y)))?;
            blocks.push(block);
            prev_y = y;
            wl = wr;
            dl = dr;
        }
        Ok(())
    };
    // (The fast path already tried the plain factorisation when it applies.)
    if !in_place && factor(&mut blocks, 0.0).is_ok() {
        // The plain LDLᵀ of the band is backward stable: back substitution
        // fused with emission, as in the fast path.
        storage.resize(segments * width, 0.0);
        let mut next: Option<([[f64; M]; M], Derivs<M>)> = None;
        let mut next_y = zero;
        for w in (1..=interior).rev() {
            let b = &blocks[w - 1];
            let x = back_step(b, &b.z, next.as_ref().map(|(f, x)| (f, x)));
            let mut y = [[0.0; 4]; M];
            for i in 0..M {
                for ax in 0..4 {
                    y[i][ax] = x[i][ax] * b.sigma[i];
                }
            }
            emit.emit(w, &y, &next_y, &mut storage[w * width..(w + 1) * width]);
            next = Some((b.f, x));
            next_y = y;
        }
        emit.emit(0, &zero, &next_y, &mut storage[..width]);
        return Ok(());
    }
    factor(&mut blocks, REGULARISATION)?;
    // Back substitution into a solution vector (scaled unknowns).
    let mut xs: Vec<Derivs<M>> = vec![zero; interior];
    let substitute =
        |blocks: &[Block<M>], zs: &dyn Fn(usize) -> Derivs<M>, xs: &mut [Derivs<M>]| {
            for w in (0..blocks.len()).rev() {
                let next = if w + 1 < blocks.len() {
                    Some((&blocks[w + 1].f, &xs[w + 1]))
                } else {
                    None
                };
                let x = back_step(&blocks[w], &zs(w), next);
                xs[w] = x;
            }
        };
    substitute(&blocks, &|w| blocks[w].z, &mut xs);

    // Fixed-precision iterative refinement.
    let mut best = f64::INFINITY;
    let mut correction_z: Vec<Derivs<M>> = Vec::new();
    for _ in 0..MAX_REFINEMENT_STEPS {
        // Residual r = b̃ − Ã x and componentwise scale |Ã||x| + |b̃|.
        let mut residual: Vec<Derivs<M>> = vec![zero; interior];
        let mut worst: f64 = 0.0;
        let mut wl = weights_of(0);
        let mut dl = delta(&pts[0], &pts[1]);
        let mut pending: Option<(Derivs<M>, Derivs<M>)> = None; // r, scale of w − 1
        for w in 1..=interior {
            let wr = weights_of(w);
            let dr = delta(&pts[w], &pts[w + 1]);
            let prev_sigma = if w > 1 {
                Some(&blocks[w - 2].sigma)
            } else {
                None
            };
            let loc = local(c, &wl, &wr, &dl, &dr, prev_sigma, 0.0)?;
            let x = &xs[w - 1];
            let mut r = loc.b;
            let mut scale = [[0.0; 4]; M];
            for i in 0..M {
                for ax in 0..4 {
                    scale[i][ax] = loc.b[i][ax].abs();
                    for p in 0..M {
                        let t = loc.d[i][p] * x[p][ax];
                        r[i][ax] -= t;
                        scale[i][ax] += t.abs();
                    }
                }
            }
            if w > 1 {
                let xp = &xs[w - 2];
                let (pr, ps) = pending.as_mut().ok_or(PIVOT_FAILURE)?;
                for i in 0..M {
                    for ax in 0..4 {
                        for p in 0..M {
                            let t = loc.e[i][p] * xp[p][ax];
                            r[i][ax] -= t;
                            scale[i][ax] += t.abs();
                            // Symmetric term Ẽ_wᵀ x_w in the row of w − 1.
                            let u = loc.e[p][i] * x[p][ax];
                            pr[i][ax] -= u;
                            ps[i][ax] += u.abs();
                        }
                    }
                }
            }
            if let Some((pr, ps)) = pending.take() {
                residual[w - 2] = pr;
                worst = worst.max(backward_error(&pr, &ps));
            }
            pending = Some((r, scale));
            wl = wr;
            dl = dr;
        }
        if let Some((pr, ps)) = pending.take() {
            residual[interior - 1] = pr;
            worst = worst.max(backward_error(&pr, &ps));
        }
        if worst.is_nan() || worst >= 0.5 * best || worst <= 4.0 * f64::EPSILON {
            break;
        }
        best = worst;
        // Correction: forward with the stored factor, then back substitution.
        correction_z.clear();
        let mut prev_y = zero;
        for (w, b) in blocks.iter().enumerate() {
            let mut y = residual[w];
            if w > 0 {
                for i in 0..M {
                    for ax in 0..4 {
                        for p in 0..M {
                            y[i][ax] -= b.f[i][p] * prev_y[p][ax];
                        }
                    }
                }
            }
            for i in 0..M {
                for p in 0..i {
                    for ax in 0..4 {
                        y[i][ax] -= b.l[i][p] * y[p][ax];
                    }
                }
            }
            let mut z = y;
            for i in 0..M {
                for ax in 0..4 {
                    z[i][ax] *= b.rd[i];
                }
            }
            correction_z.push(z);
            prev_y = y;
        }
        let mut delta_x: Vec<Derivs<M>> = vec![zero; interior];
        substitute(&blocks, &|w| correction_z[w], &mut delta_x);
        for (x, d) in xs.iter_mut().zip(&delta_x) {
            for i in 0..M {
                for ax in 0..4 {
                    x[i][ax] += d[i][ax];
                }
            }
        }
    }

    storage.resize(segments * width, 0.0);
    let mut next_y = zero;
    for w in (1..=interior).rev() {
        let b = &blocks[w - 1];
        let x = &xs[w - 1];
        let mut y = [[0.0; 4]; M];
        for i in 0..M {
            for ax in 0..4 {
                y[i][ax] = x[i][ax] * b.sigma[i];
            }
        }
        emit.emit(w, &y, &next_y, &mut storage[w * width..(w + 1) * width]);
        next_y = y;
    }
    emit.emit(0, &zero, &next_y, &mut storage[..width]);
    Ok(())
}

/// Componentwise backward error `max |r| / scale` of one block row.
#[inline(always)]
fn backward_error<const M: usize>(r: &Derivs<M>, scale: &Derivs<M>) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..M {
        for ax in 0..4 {
            if scale[i][ax] > 0.0 {
                worst = worst.max(r[i][ax].abs() / scale[i][ax]);
            } else if r[i][ax] != 0.0 {
                worst = f64::INFINITY;
            }
        }
    }
    worst
}
