//! Small linear-algebra vocabulary shared by every numerical module.
//!
//! Everything is `f64` and stack allocated (nalgebra's fixed-size types), so the
//! simulation's inner loop never touches the heap.

use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector4};

pub mod lanes;

/// A 3-vector (metres, metres per second, radians per second … as the field says).
pub type Vec3 = Vector3<f64>;
/// A 4-vector, used for per-rotor quantities.
pub type Vec4 = Vector4<f64>;
/// A 3×3 matrix.
pub type Mat3 = Matrix3<f64>;
/// A unit quaternion; in this crate always the rotation body → world (ᴬR_B).
pub type Quat = UnitQuaternion<f64>;

/// The unit vector a₃ = b₃ in its own frame: `[0, 0, 1]`.
pub const E3: Vec3 = Vec3::new(0.0, 0.0, 1.0);

/// The hat map ℝ³ → so(3): `hat(w) * v == w × v`.
pub fn hat(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The vee map so(3) → ℝ³ of the seed's eq. (19): `[-R(2,3), R(1,3), -R(1,2)]`
/// (one-based indices), the inverse of [`hat`] on skew-symmetric matrices.
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(-m[(1, 2)], m[(0, 2)], -m[(0, 1)])
}

/// Roll, pitch and yaw (rad) of a body → world rotation in the Z-Y-X (yaw, then pitch,
/// then roll) convention used by ROS and Foxglove.
pub fn euler_rpy(q: &Quat) -> Vec3 {
    let (r, p, y) = q.euler_angles();
    Vec3::new(r, p, y)
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    } else if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

/// True when every component is finite.
pub fn all_finite(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vee_inverts_hat_and_hat_is_cross_product() {
        let w = Vec3::new(0.3, -1.7, 2.5);
        let v = Vec3::new(-4.0, 0.25, 1.5);
        assert_eq!(vee(&hat(&w)), w);
        assert!((hat(&w) * v - w.cross(&v)).norm() < 1e-15);
        // eq. (19) written out with one-based indices
        let m = hat(&w);
        assert_eq!(vee(&m), Vec3::new(-m[(1, 2)], m[(0, 2)], -m[(0, 1)]));
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        for k in -20..20 {
            let a = 0.37 + f64::from(k) * std::f64::consts::TAU;
            assert!((wrap_angle(a) - 0.37).abs() < 1e-9);
        }
        assert!((wrap_angle(std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-15);
        assert!((wrap_angle(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-15);
    }

    #[test]
    fn euler_of_pure_yaw() {
        let q = Quat::from_euler_angles(0.0, 0.0, 0.8);
        let e = euler_rpy(&q);
        assert!((e - Vec3::new(0.0, 0.0, 0.8)).norm() < 1e-12);
    }
}
