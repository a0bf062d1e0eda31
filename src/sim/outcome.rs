//! How a flight ends, and the checks of the state that end it.

use crate::math::Vec3;
use crate::model::State;

/// Why a flight was declared diverged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Divergence {
    /// A state value became NaN or infinite.
    NonFinite,
    /// Speed exceeded [`Limits::max_speed_mps`].
    Speed,
    /// Body rate exceeded [`Limits::max_body_rate_radps`].
    BodyRate,
}

/// How a flight ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The trajectory and the settle time were flown.
    Completed,
    /// The state left the physically plausible region.
    Diverged(Divergence),
    /// The vehicle left the world box.
    LeftBounds,
    /// The simulated-time budget ran out first.
    Timeout,
    /// The caller stopped the flight.
    Cancelled,
    /// The vehicle no longer flew the trajectory: it turned over, or fell too far behind.
    LostControl(LossOfControl),
    /// The vehicle touched an obstacle or a world's bounds, or hit the floor hard.
    Collided,
    /// The reference and the settle time were flown and the vehicle ended standing on
    /// the floor (`sim.ground`).
    Landed,
}

/// How a vehicle lost control.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LossOfControl {
    /// Its body z axis pointed below the horizon for longer than the grace period.
    Flipped,
    /// Its distance from the reference exceeded the tracking limit.
    Tracking,
}

impl Outcome {
    /// Stable lower-case name used in reports and APIs.
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::LostControl(_) => "lost_control",
            Outcome::Diverged(_) => "diverged",
            Outcome::LeftBounds => "left_bounds",
            Outcome::Timeout => "timeout",
            Outcome::Cancelled => "cancelled",
            Outcome::Collided => "collided",
            Outcome::Landed => "landed",
        }
    }
}

/// Thresholds beyond which a flight is declared diverged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Largest plausible speed (m/s). Default 20.
    pub max_speed_mps: f64,
    /// Largest plausible body rate (rad/s). Default 100.
    pub max_body_rate_radps: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_speed_mps: 20.0,
            max_body_rate_radps: 100.0,
        }
    }
}

/// An axis-aligned world box (m); use ±∞ for open sides (e.g. only a floor and a ceiling).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower corner (m).
    pub min: Vec3,
    /// Upper corner (m).
    pub max: Vec3,
}

impl Bounds {
    /// True when `p` lies inside or on the box.
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// The outcome that ends the flight in `state`, if any.
#[inline(always)]
pub fn check(state: &State, limits: &Limits, bounds: Option<&Bounds>) -> Option<Outcome> {
    if !state.is_finite() {
        return Some(Outcome::Diverged(Divergence::NonFinite));
    }
    if state.velocity.norm_squared() > limits.max_speed_mps * limits.max_speed_mps {
        return Some(Outcome::Diverged(Divergence::Speed));
    }
    if state.angular_velocity.norm_squared()
        > limits.max_body_rate_radps * limits.max_body_rate_radps
    {
        return Some(Outcome::Diverged(Divergence::BodyRate));
    }
    if let Some(b) = bounds
        && !b.contains(&state.position)
    {
        return Some(Outcome::LeftBounds);
    }
    None
}
