//! A floor the vehicle stands on, takes off from and lands on.
//!
//! Contact is a constraint applied after each physics step, not a stiff spring inside
//! it: a vehicle below the floor is put back on it and its downward speed removed, so
//! it never penetrates and the step size needs no change. While the vehicle presses on
//! the floor (its thrust is below its weight), the floor carries the rest of its weight
//! through its feet: Coulomb friction of that normal force slows it horizontally, and
//! the feet hold it level (roll and pitch return to zero, the body rates stop). A vehicle
//! that arrives faster than [`HARD_IMPACT_MPS`] has crashed rather than landed.

use crate::math::{Quat, Vec3, euler_rpy};
use crate::model::State;

/// Friction coefficient of the feet on the floor (plastic on a hard floor).
pub const FRICTION: f64 = 0.5;

/// Speed into the floor above which a touchdown is a crash (m/s): faster than a fall
/// from about 20 cm.
pub const HARD_IMPACT_MPS: f64 = 2.0;

/// A horizontal floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    /// The height of the vehicle's centre when it stands on the floor (m).
    pub height: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
}

/// What the floor did in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Contact {
    /// The vehicle is in the air.
    Air,
    /// The vehicle is on the floor; `impact_speed` is the speed into the floor the
    /// contact removed (m/s, 0 when it was already resting).
    Floor {
        /// Speed into the floor removed (m/s).
        impact_speed: f64,
    },
}

impl Ground {
    /// A floor at `height` with the default friction.
    pub fn at(height: f64) -> Self {
        Ground {
            height,
            friction: FRICTION,
        }
    }

    /// Whether `state` stands on the floor (within a micrometre).
    pub fn supports(&self, state: &State) -> bool {
        state.position.z <= self.height + 1e-6
    }

    /// Apply contact after a physics step of `dt` seconds in which the rotors gave a
    /// collective thrust of `thrust_n` (N) to a vehicle of `mass_kg` under `gravity`.
    pub fn apply(
        &self,
        state: &mut State,
        thrust_n: f64,
        mass_kg: f64,
        gravity: f64,
        dt: f64,
    ) -> Contact {
        if state.position.z > self.height {
            return Contact::Air;
        }
        state.position.z = self.height;
        let impact_speed = (-state.velocity.z).max(0.0);
        if state.velocity.z < 0.0 {
            state.velocity.z = 0.0;
        }
        // the floor carries what the thrust's vertical part does not
        let b3z = (state.attitude * Vec3::z()).z;
        let support = (gravity - thrust_n * b3z / mass_kg).max(0.0);
        if support > 0.0 {
            // the impulse of the touchdown and the weight on the feet, both with friction
            let slow = self.friction * (support * dt + impact_speed);
            let horizontal = Vec3::new(state.velocity.x, state.velocity.y, 0.0);
            let speed = horizontal.norm();
            if speed <= slow {
                state.velocity.x = 0.0;
                state.velocity.y = 0.0;
            } else {
                state.velocity -= horizontal * (slow / speed);
            }
            let yaw = euler_rpy(&state.attitude).z;
            state.attitude = Quat::from_euler_angles(0.0, 0.0, yaw);
            state.angular_velocity = Vec3::zeros();
        }
        Contact::Floor { impact_speed }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vehicle_without_thrust_rests_on_the_floor_level_and_still() {
        let g = Ground::at(0.05);
        let mut s = State::at_rest(Vec3::new(0.0, 0.0, 0.049), 0.3, 0.0);
        s.velocity = Vec3::new(0.01, 0.0, -0.5);
        s.attitude = Quat::from_euler_angles(0.1, -0.05, 0.3);
        s.angular_velocity = Vec3::new(1.0, 2.0, 3.0);
        let c = g.apply(&mut s, 0.0, 0.03, 9.81, 1e-3);
        assert_eq!(c, Contact::Floor { impact_speed: 0.5 });
        assert_eq!(s.position.z, 0.05);
        assert_eq!(s.velocity, Vec3::zeros());
        let rpy = euler_rpy(&s.attitude);
        assert!(rpy.x.abs() < 1e-12 && rpy.y.abs() < 1e-12);
        assert!((rpy.z - 0.3).abs() < 1e-9);
        assert!(g.supports(&s));
    }

    #[test]
    fn friction_slows_a_sliding_vehicle_by_mu_g() {
        let g = Ground::at(0.0);
        let mut s = State::at_rest(Vec3::new(0.0, 0.0, -1e-4), 0.0, 0.0);
        s.velocity = Vec3::new(1.0, 0.0, 0.0);
        g.apply(&mut s, 0.0, 0.03, 9.81, 1e-3);
        assert!((s.velocity.x - (1.0 - 0.5 * 9.81 * 1e-3)).abs() < 1e-12);
    }

    #[test]
    fn thrust_above_weight_lifts_and_the_floor_lets_go() {
        let g = Ground::at(0.0);
        let mut s = State::at_rest(Vec3::new(0.0, 0.0, 0.001), 0.0, 0.0);
        assert_eq!(g.apply(&mut s, 1.0, 0.03, 9.81, 1e-3), Contact::Air);
        // on the floor with more thrust than weight: no friction, no levelling
        let mut s = State::at_rest(Vec3::new(0.0, 0.0, 0.0), 0.0, 0.0);
        s.velocity = Vec3::new(0.5, 0.0, 0.0);
        s.angular_velocity = Vec3::new(0.0, 1.0, 0.0);
        g.apply(&mut s, 1.0, 0.03, 9.81, 1e-3);
        assert_eq!(s.velocity.x, 0.5);
        assert_eq!(s.angular_velocity.y, 1.0);
    }
}
