//! Exact distances between points, segments and axis-aligned boxes.
//!
//! Every function here is exact up to floating-point rounding: no sampling. The
//! segment–box distance minimises the squared distance along the segment, which is
//! convex and piecewise quadratic with breakpoints where a coordinate crosses a face
//! plane; each piece is minimised in closed form.

use crate::math::Vec3;

/// An axis-aligned box `[min, max]` in metres (closed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The box with corners `min` and `max` (not checked; see [`super::World::validate`]).
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    /// The box from `[xmin, xmax, ymin, ymax, zmin, zmax]`, the order of the world
    /// document's `extents` (not checked).
    pub fn from_extents(e: [f64; 6]) -> Self {
        Aabb {
            min: Vec3::new(e[0], e[2], e[4]),
            max: Vec3::new(e[1], e[3], e[5]),
        }
    }

    /// `[xmin, xmax, ymin, ymax, zmin, zmax]`.
    pub fn extents(&self) -> [f64; 6] {
        [
            self.min.x, self.max.x, self.min.y, self.max.y, self.min.z, self.max.z,
        ]
    }

    /// Edge lengths (negative on an inverted axis).
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// The centre point.
    pub fn centre(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// True when `p` lies in the closed box.
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }

    /// The box grown by `r` on every side (an AABB that contains the rounded box).
    pub fn grown(&self, r: f64) -> Aabb {
        let d = Vec3::repeat(r);
        Aabb {
            min: self.min - d,
            max: self.max + d,
        }
    }

    /// The smallest box holding both.
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.inf(&other.min),
            max: self.max.sup(&other.max),
        }
    }

    /// Squared Euclidean distance from `p` to the box (0 inside).
    #[inline]
    pub fn point_distance_sq(&self, p: &Vec3) -> f64 {
        let mut s = 0.0;
        for i in 0..3 {
            let g = gap(p[i], p[i], self.min[i], self.max[i]);
            s += g * g;
        }
        s
    }

    /// Euclidean distance from `p` to the box (0 inside).
    #[inline]
    pub fn point_distance(&self, p: &Vec3) -> f64 {
        self.point_distance_sq(p).sqrt()
    }

    /// Squared distance between two boxes (0 when they touch or overlap).
    #[inline]
    pub fn box_distance_sq(&self, other: &Aabb) -> f64 {
        let mut s = 0.0;
        for i in 0..3 {
            let g = gap(other.min[i], other.max[i], self.min[i], self.max[i]);
            s += g * g;
        }
        s
    }

    /// Distance between two boxes (0 when they touch or overlap).
    #[inline]
    pub fn box_distance(&self, other: &Aabb) -> f64 {
        self.box_distance_sq(other).sqrt()
    }

    /// Closest approach of the segment `a`–`b` to the box: the squared distance and
    /// the segment parameter `t ∈ [0, 1]` (point `a + t (b − a)`) where it is reached.
    pub fn segment_distance_sq(&self, a: &Vec3, b: &Vec3) -> (f64, f64) {
        let d = b - a;
        // Breakpoints: where a coordinate crosses one of the six face planes.
        let mut ts = [0.0f64; 8];
        let mut n = 0;
        ts[n] = 0.0;
        n += 1;
        for i in 0..3 {
            if d[i] != 0.0 {
                for bound in [self.min[i], self.max[i]] {
                    let t = (bound - a[i]) / d[i];
                    if t > 0.0 && t < 1.0 {
                        ts[n] = t;
                        n += 1;
                    }
                }
            }
        }
        ts[n] = 1.0;
        n += 1;
        ts[..n].sort_unstable_by(f64::total_cmp);
        let mut best = (f64::INFINITY, 0.0);
        for w in ts[..n].windows(2) {
            let (t0, t1) = (w[0], w[1]);
            let tm = 0.5 * (t0 + t1);
            // On this piece each axis is below, inside or above the slab; the squared
            // distance is the sum of the squared gaps of the axes outside it.
            let (mut qa, mut qb) = (0.0, 0.0);
            for i in 0..3 {
                let x = a[i] + tm * d[i];
                let c = if x < self.min[i] {
                    self.min[i]
                } else if x > self.max[i] {
                    self.max[i]
                } else {
                    continue;
                };
                qa += d[i] * d[i];
                qb += (a[i] - c) * d[i];
            }
            let t = if qa > 0.0 {
                (-qb / qa).clamp(t0, t1)
            } else {
                t0
            };
            let dist = self.point_distance_sq(&(a + d * t));
            if dist < best.0 {
                best = (dist, t);
            }
        }
        best
    }

    /// Distance from the segment `a`–`b` to the box.
    pub fn segment_distance(&self, a: &Vec3, b: &Vec3) -> f64 {
        self.segment_distance_sq(a, b).0.sqrt()
    }

    /// True when the segment `a`–`b` meets the box inflated by `margin` (the
    /// Minkowski sum of the box and a ball of radius `margin`, a rounded box) in its
    /// interior: some point of the segment is closer than `margin` to the box.
    pub fn segment_hits_inflated(&self, a: &Vec3, b: &Vec3, margin: f64) -> bool {
        // Cheap reject against the grown (square-cornered) box first.
        let g = self.grown(margin);
        if !segment_overlaps_box(a, b, &g) {
            return false;
        }
        self.segment_distance_sq(a, b).0 < margin * margin
    }

    /// Signed clearance of `p` from the walls of this box seen from inside: the
    /// distance to the nearest face when `p` is inside, negative outside (minus the
    /// largest excursion beyond a face).
    #[inline]
    pub fn inside_clearance(&self, p: &Vec3) -> f64 {
        let mut c = f64::INFINITY;
        for i in 0..3 {
            c = c.min(p[i] - self.min[i]).min(self.max[i] - p[i]);
        }
        c
    }

    /// [`inside_clearance`](Self::inside_clearance) of the segment `a`–`b`: a minimum
    /// of linear functions is concave, so the smaller end value is exact.
    pub fn segment_inside_clearance(&self, a: &Vec3, b: &Vec3) -> f64 {
        self.inside_clearance(a).min(self.inside_clearance(b))
    }
}

/// Distance on one axis between the interval `[lo, hi]` and `[min, max]` (0 when
/// they overlap).
#[inline(always)]
pub(crate) fn gap(lo: f64, hi: f64, min: f64, max: f64) -> f64 {
    if hi < min {
        min - hi
    } else if lo > max {
        lo - max
    } else {
        0.0
    }
}

/// Slab test: does the closed segment `a`–`b` meet the closed box?
pub(crate) fn segment_overlaps_box(a: &Vec3, b: &Vec3, bx: &Aabb) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..3 {
        if d[i] == 0.0 {
            if a[i] < bx.min[i] || a[i] > bx.max[i] {
                return false;
            }
        } else {
            let inv = 1.0 / d[i];
            let mut lo = (bx.min[i] - a[i]) * inv;
            let mut hi = (bx.max[i] - a[i]) * inv;
            if lo > hi {
                std::mem::swap(&mut lo, &mut hi);
            }
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn unit() -> Aabb {
        Aabb::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 2.0, 3.0))
    }

    #[test]
    fn point_distance_faces_edges_corners_and_inside() {
        let b = unit();
        assert_eq!(b.point_distance(&Vec3::new(0.5, 1.0, 1.0)), 0.0);
        assert_eq!(b.point_distance(&Vec3::new(-2.0, 1.0, 1.0)), 2.0);
        assert!((b.point_distance(&Vec3::new(4.0, 6.0, 1.0)) - 5.0).abs() < 1e-15);
        let corner = Vec3::new(-1.0, -1.0, -1.0);
        assert!((b.point_distance(&corner) - 3f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn segment_distance_known_cases() {
        let b = unit();
        // Passes straight through: distance 0.
        let (d, _) = b.segment_distance_sq(&Vec3::new(-1.0, 1.0, 1.0), &Vec3::new(2.0, 1.0, 1.0));
        assert_eq!(d, 0.0);
        // Parallel to a face at 0.5.
        let d = b.segment_distance(&Vec3::new(-1.0, 2.5, 1.0), &Vec3::new(2.0, 2.5, 1.0));
        assert!((d - 0.5).abs() < 1e-15);
        // Diagonal passing an edge (x = 1, y = 2) at distance 1/√2·(…): the line
        // x + y = 4 is √2/2·1 = 0.7071 from the edge point (1, 2).
        let d = b.segment_distance(&Vec3::new(0.0, 4.0, 1.0), &Vec3::new(4.0, 0.0, 1.0));
        assert!((d - 0.5f64.sqrt()).abs() < 1e-15, "{d}");
        // A degenerate segment is a point.
        let p = Vec3::new(3.0, 1.0, 1.0);
        assert!((b.segment_distance(&p, &p) - 2.0).abs() < 1e-15);
        // The closest parameter is reported.
        let (_, t) = b.segment_distance_sq(&Vec3::new(-1.0, 3.0, 1.0), &Vec3::new(3.0, 3.0, 1.0));
        assert!((0.25..=0.5).contains(&t), "{t}");
    }

    #[test]
    fn inflated_hit_is_strict_at_the_margin() {
        let b = unit();
        let a = Vec3::new(-1.0, 2.5, 1.0);
        let c = Vec3::new(2.0, 2.5, 1.0);
        assert!(b.segment_hits_inflated(&a, &c, 0.5 + 1e-12));
        assert!(!b.segment_hits_inflated(&a, &c, 0.5));
        // Near a corner the rounded box is round: the square box would be hit.
        let a = Vec3::new(1.3, 2.3, -1.0);
        let c = Vec3::new(1.3, 2.3, 5.0);
        let r = 0.3f64.hypot(0.3);
        assert!(!b.segment_hits_inflated(&a, &c, r - 1e-12));
        assert!(b.segment_hits_inflated(&a, &c, r + 1e-12));
    }

    #[test]
    fn inside_clearance_signs() {
        let b = unit();
        assert_eq!(b.inside_clearance(&Vec3::new(0.5, 1.0, 1.0)), 0.5);
        assert_eq!(b.inside_clearance(&Vec3::new(-0.25, 1.0, 1.0)), -0.25);
        assert_eq!(
            b.segment_inside_clearance(&Vec3::new(0.5, 1.0, 1.5), &Vec3::new(0.5, 1.0, 2.9)),
            3.0 - 2.9
        );
    }

    fn arb_box() -> impl Strategy<Value = Aabb> {
        (
            prop::array::uniform3(-3.0f64..3.0),
            prop::array::uniform3(0.0f64..2.0),
        )
            .prop_map(|(lo, sz)| {
                let min = Vec3::from(lo);
                Aabb::new(min, min + Vec3::from(sz))
            })
    }

    fn arb_point() -> impl Strategy<Value = Vec3> {
        prop::array::uniform3(-6.0f64..6.0).prop_map(Vec3::from)
    }

    /// Brute force: the nearest point of a box is the per-axis clamp, checked against
    /// a dense lattice of points of the box.
    fn brute_point(b: &Aabb, p: &Vec3) -> f64 {
        let n = 24;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = |t: usize, ax: usize| {
                        b.min[ax] + (b.max[ax] - b.min[ax]) * t as f64 / n as f64
                    };
                    let q = Vec3::new(f(i, 0), f(j, 1), f(k, 2));
                    best = best.min((q - p).norm());
                }
            }
        }
        best
    }

    /// Brute force over the segment: dense parameters, then golden-section polish
    /// around the best (the squared distance is convex along the segment).
    fn brute_segment(b: &Aabb, a: &Vec3, c: &Vec3) -> f64 {
        let f = |t: f64| b.point_distance(&(a + (c - a) * t));
        let n = 2000;
        let (mut bt, mut bv) = (0.0, f(0.0));
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let v = f(t);
            if v < bv {
                (bt, bv) = (t, v);
            }
        }
        let (mut lo, mut hi) = (
            (bt - 1.0 / n as f64).max(0.0),
            (bt + 1.0 / n as f64).min(1.0),
        );
        for _ in 0..100 {
            let m1 = lo + (hi - lo) * 0.382;
            let m2 = lo + (hi - lo) * 0.618;
            if f(m1) < f(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        bv.min(f(0.5 * (lo + hi)))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn point_distance_matches_brute_force(b in arb_box(), p in arb_point()) {
            let exact = b.point_distance(&p);
            let brute = brute_point(&b, &p);
            // The exact value is a true minimum, the lattice an upper bound close to it.
            let cell = (b.max - b.min).norm() / 24.0;
            prop_assert!(exact <= brute + 1e-12);
            prop_assert!(brute - exact <= cell + 1e-12, "exact {exact} brute {brute}");
        }

        #[test]
        fn segment_distance_matches_brute_force(b in arb_box(), a in arb_point(), c in arb_point()) {
            let (sq, t) = b.segment_distance_sq(&a, &c);
            let exact = sq.sqrt();
            let brute = brute_segment(&b, &a, &c);
            prop_assert!(exact <= brute + 1e-9, "exact {exact} brute {brute}");
            prop_assert!(brute - exact <= 1e-7, "exact {exact} brute {brute}");
            // The reported parameter attains it.
            let at = b.point_distance(&(a + (c - a) * t));
            prop_assert!((at - exact).abs() <= 1e-12);
            // And the inflated-box test agrees with it on both sides.
            prop_assert!(!b.segment_hits_inflated(&a, &c, (exact - 1e-9).max(0.0)));
            prop_assert!(b.segment_hits_inflated(&a, &c, exact + 1e-9));
        }

        #[test]
        fn slab_test_agrees_with_distance(b in arb_box(), a in arb_point(), c in arb_point()) {
            let d = b.segment_distance(&a, &c);
            if d > 1e-9 {
                prop_assert!(!segment_overlaps_box(&a, &c, &b));
            }
            if d == 0.0 {
                prop_assert!(segment_overlaps_box(&a, &c, &b.grown(1e-12)));
            }
        }
    }
}
