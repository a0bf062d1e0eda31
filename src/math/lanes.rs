//! Four `f64` lanes for the simulation's inner loop, with a portable implementation
//! and one on AVX registers.
//!
//! Every operation is lane-wise IEEE-754 arithmetic (add, subtract, multiply, divide,
//! square root), an exact comparison (`max`, `min`) or an exact rearrangement (permutes, multiplying by ±1 or 0), and nothing is fused,
//! so a computation written once against [`Lanes`] gives the same bits with either
//! implementation: a flight is identical on every CPU. The tests below check that on
//! random inputs.
//!
//! The AVX type is crate-private: its safe operations execute AVX2 instructions, which
//! is sound only because every value of it is made inside a function compiled for AVX2
//! and entered after `avx_available` said yes. Outside the crate the lanes are reached
//! only through code that chose its path that way (the flight loop, the planner), and
//! the type cannot be named:
//!
//! ```compile_fail
//! use quadflight::math::lanes::Lanes;
//! let _ = quadflight::math::lanes::Avx::splat(1.0);
//! ```

/// Four `f64` lanes `[l0, l1, l2, l3]`.
pub trait Lanes: Copy {
    /// `[a, b, c, d]`.
    fn new(a: f64, b: f64, c: f64, d: f64) -> Self;
    /// The same value in every lane.
    fn splat(x: f64) -> Self;
    /// The lanes as an array.
    fn to_array(self) -> [f64; 4];
    /// Lane-wise `self + o`.
    fn add(self, o: Self) -> Self;
    /// Lane-wise `self − o`.
    fn sub(self, o: Self) -> Self;
    /// Lane-wise `self · o`.
    fn mul(self, o: Self) -> Self;
    /// Lane-wise `self / o`.
    fn div(self, o: Self) -> Self;
    /// Lane-wise square root (correctly rounded, as `f64::sqrt`).
    fn sqrt(self) -> Self;
    /// Lane-wise `if self > o { self } else { o }` (so `o` when either is NaN).
    fn max(self, o: Self) -> Self;
    /// Lane-wise `if self < o { self } else { o }` (so `o` when either is NaN).
    fn min(self, o: Self) -> Self;
    /// The four values of `x`.
    #[inline(always)]
    fn load(x: &[f64; 4]) -> Self {
        Self::new(x[0], x[1], x[2], x[3])
    }
    /// `self + k·h`, rounded as a multiply then an add.
    #[inline(always)]
    fn axpy(self, k: Self, h: f64) -> Self {
        self.add(k.mul(Self::splat(h)))
    }
    /// `[l3, l2, l1, l0]`.
    fn rev(self) -> Self;
    /// `[l1, l0, l3, l2]`.
    fn swap_pairs(self) -> Self;
    /// `[l2, l3, l0, l1]`.
    fn swap_halves(self) -> Self;
    /// `[l1, l2, l0, l3]` (x, y, z → y, z, x).
    fn yzx(self) -> Self;
    /// `[l2, l0, l1, l3]` (x, y, z → z, x, y).
    fn zxy(self) -> Self;
    /// `[l0, l1, l0, l3]`.
    fn xyx(self) -> Self;
    /// `[l2, l2, l0, l3]`.
    fn zzx(self) -> Self;
    /// `[l1, l0, l1, l3]`.
    fn yxy(self) -> Self;
    /// `[l3, l3, l1, l3]`.
    fn wwy(self) -> Self;
    /// Lane 0 in every lane.
    fn bcast0(self) -> Self;
    /// Lane 1 in every lane.
    fn bcast1(self) -> Self;
    /// Lane 2 in every lane.
    fn bcast2(self) -> Self;
    /// Lane 3 in every lane.
    fn bcast3(self) -> Self;
    /// The sum `(l0 + l1) + (l2 + l3)` in every lane.
    #[inline(always)]
    fn hsum(self) -> Self {
        let t = self.add(self.swap_pairs());
        // lanes 0 and 1 now hold l0 + l1, lanes 2 and 3 hold l2 + l3; adding the
        // swapped halves gives (l0 + l1) + (l2 + l3) in lanes 0, 1 and the same sum,
        // added the other way round (exactly equal), in lanes 2, 3
        t.add(t.swap_halves())
    }
}

/// The lane permutations of [`Lanes`] other than `swap_pairs`, as source lane per
/// destination lane: one table, expanded by each implementation's `$m!(name, indices)`.
macro_rules! permutes {
    ($m:ident) => {
        $m!(rev, [3, 2, 1, 0]);
        $m!(swap_halves, [2, 3, 0, 1]);
        $m!(yzx, [1, 2, 0, 3]);
        $m!(zxy, [2, 0, 1, 3]);
        $m!(xyx, [0, 1, 0, 3]);
        $m!(zzx, [2, 2, 0, 3]);
        $m!(yxy, [1, 0, 1, 3]);
        $m!(wwy, [3, 3, 1, 3]);
        $m!(bcast0, [0, 0, 0, 0]);
        $m!(bcast1, [1, 1, 1, 1]);
        $m!(bcast2, [2, 2, 2, 2]);
        $m!(bcast3, [3, 3, 3, 3]);
    };
}

macro_rules! scalar_permute {
    ($name:ident, $i:expr) => {
        #[inline(always)]
        fn $name(self) -> Self {
            self.pick($i)
        }
    };
}

/// The portable implementation: a plain array, any CPU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scalar(pub [f64; 4]);

impl Scalar {
    #[inline(always)]
    fn map2(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let (a, b) = (self.0, o.0);
        Scalar([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
    }

    #[inline(always)]
    fn pick(self, i: [usize; 4]) -> Self {
        let a = self.0;
        Scalar([a[i[0]], a[i[1]], a[i[2]], a[i[3]]])
    }
}

impl Lanes for Scalar {
    #[inline(always)]
    fn new(a: f64, b: f64, c: f64, d: f64) -> Self {
        Scalar([a, b, c, d])
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Scalar([x; 4])
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self.0
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.map2(o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.map2(o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.map2(o, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self.map2(o, |a, b| a / b)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let a = self.0;
        Scalar([a[0].sqrt(), a[1].sqrt(), a[2].sqrt(), a[3].sqrt()])
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.map2(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.map2(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn swap_pairs(self) -> Self {
        self.pick([1, 0, 3, 2])
    }
    permutes!(scalar_permute);
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx::Avx;
#[cfg(target_arch = "x86_64")]
pub use avx::avx_available;

/// For tests that compare the AVX2 and portable paths: true when this CPU can run the
/// AVX2 one; otherwise says loudly that `test` was skipped (a silent pass would claim a
/// comparison that never ran).
#[cfg(test)]
pub(crate) fn avx2_or_skip(test: &str) -> bool {
    #[cfg(target_arch = "x86_64")]
    if avx_available() {
        return true;
    }
    eprintln!("SKIPPED: no AVX2 on this CPU, so {test} has no AVX2 path to compare");
    false
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::Lanes;
    use std::arch::x86_64::*;

    /// The AVX implementation: one 256-bit register.
    ///
    /// Its operations are AVX2 instructions behind safe methods, so the type is
    /// crate-private and the crate makes its values only where [`avx_available`] is
    /// true, inside a function compiled with `#[target_feature(enable = "avx2")]` (the
    /// operations are inlined there). A public type would let safe code elsewhere reach
    /// an illegal instruction on a CPU without AVX2.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx(__m256d);

    /// True when this CPU has AVX2, so the flight loop and the planner take their AVX2
    /// paths.
    pub fn avx_available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    // SAFETY (every `unsafe` block below): the intrinsics need AVX2 and nothing else (the
    // loads and stores are unaligned ones on valid references). `Avx` is crate-private,
    // and the crate creates and uses its values only in functions compiled for AVX2 that
    // are entered after `avx_available()` returned true (see the type's docs), so the CPU
    // has AVX2 whenever one of these runs.
    macro_rules! avx_permute {
        ($name:ident, $i:expr) => {
            #[inline(always)]
            fn $name(self) -> Self {
                // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
                Avx(unsafe { _mm256_permute4x64_pd::<{ imm($i) }>(self.0) })
            }
        };
    }

    /// The `_mm256_permute4x64_pd` immediate that puts source lane `i[k]` in lane `k`.
    const fn imm(i: [i32; 4]) -> i32 {
        i[0] | (i[1] << 2) | (i[2] << 4) | (i[3] << 6)
    }

    impl Lanes for Avx {
        #[inline(always)]
        fn new(a: f64, b: f64, c: f64, d: f64) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_setr_pd(a, b, c, d) })
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 4] {
            let mut out = [0.0; 4];
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_add_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_sub_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_mul_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_div_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_sqrt_pd(self.0) })
        }
        // MAXPD and MINPD return the second operand unless the comparison holds, which is
        // the definition of `Lanes::max` and `Lanes::min`.
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn load(x: &[f64; 4]) -> Self {
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_loadu_pd(x.as_ptr()) })
        }
        permutes!(avx_permute);
        #[inline(always)]
        fn swap_pairs(self) -> Self {
            // within each 128-bit half: cheaper than a cross-half permute
            // SAFETY: AVX2 is present whenever `Avx` code runs (see above).
            Avx(unsafe { _mm256_permute_pd::<0b0101>(self.0) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutes_put_the_named_lanes_in_place() {
        let a = Scalar([1.0, 2.0, 3.0, 4.0]);
        assert_eq!(a.rev().0, [4.0, 3.0, 2.0, 1.0]);
        assert_eq!(a.swap_pairs().0, [2.0, 1.0, 4.0, 3.0]);
        assert_eq!(a.swap_halves().0, [3.0, 4.0, 1.0, 2.0]);
        assert_eq!(a.yzx().0, [2.0, 3.0, 1.0, 4.0]);
        assert_eq!(a.zxy().0, [3.0, 1.0, 2.0, 4.0]);
        assert_eq!(a.xyx().0, [1.0, 2.0, 1.0, 4.0]);
        assert_eq!(a.zzx().0, [3.0, 3.0, 1.0, 4.0]);
        assert_eq!(a.yxy().0, [2.0, 1.0, 2.0, 4.0]);
        assert_eq!(a.wwy().0, [4.0, 4.0, 2.0, 4.0]);
        assert_eq!(a.bcast2().0, [3.0; 4]);
        assert_eq!(a.bcast3().0, [4.0; 4]);
        assert_eq!(a.hsum().0, [10.0; 4]);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_and_scalar_give_the_same_bits() {
        if !avx2_or_skip("avx_and_scalar_give_the_same_bits") {
            return;
        }
        // SAFETY: AVX2 was detected above.
        unsafe { same_bits() }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn same_bits() {
        use rand_chacha::ChaCha8Rng;
        use rand_chacha::rand_core::{Rng, SeedableRng};
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut r = move || {
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            (u - 0.5) * 10f64.powi((rng.next_u64() % 7) as i32 - 3)
        };
        fn both<L: Lanes>(x: [f64; 4], y: [f64; 4]) -> Vec<[f64; 4]> {
            let a = L::new(x[0], x[1], x[2], x[3]);
            let b = L::new(y[0], y[1], y[2], y[3]);
            vec![
                a.add(b).to_array(),
                a.sub(b).to_array(),
                a.mul(b).to_array(),
                a.div(b).to_array(),
                a.sqrt().to_array(),
                a.max(b).to_array(),
                a.min(b).to_array(),
                L::load(&x).to_array(),
                a.axpy(b, 0.37).to_array(),
                a.rev().to_array(),
                a.swap_pairs().to_array(),
                a.swap_halves().to_array(),
                a.yzx().to_array(),
                a.zxy().to_array(),
                a.xyx().to_array(),
                a.zzx().to_array(),
                a.yxy().to_array(),
                a.wwy().to_array(),
                a.bcast0().to_array(),
                a.bcast1().to_array(),
                a.bcast2().to_array(),
                a.bcast3().to_array(),
                a.hsum().to_array(),
                L::splat(x[0]).to_array(),
            ]
        }
        let special = [f64::NAN, 0.0, -0.0, 1.0, f64::INFINITY];
        for (i, j) in (0..25).map(|n| (n / 5, n % 5)) {
            let (x, y) = ([special[i]; 4], [special[j]; 4]);
            let (s, v) = (both::<Scalar>(x, y), both::<Avx>(x, y));
            for (a, b) in s.iter().zip(&v) {
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{x:?} {y:?}");
            }
        }
        for _ in 0..2000 {
            let x = [r(), r(), r(), r()];
            let y = [r(), r(), r(), r()];
            let (s, v) = (both::<Scalar>(x, y), both::<Avx>(x, y));
            for (a, b) in s.iter().zip(&v) {
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{x:?} {y:?}");
            }
        }
    }
}
