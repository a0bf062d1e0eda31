//! Rigid-body and rotor dynamics (eqs. 2–8), the fixed-step RK4 integrator, sensor noise
//! and the checks that end a flight; the battery ([`battery`]) and the wind ([`wind`]).
//!
//! - [`dynamics`]: the equations of motion and the general RK4 step;
//! - `fixed`: the faster steps of a vehicle without motor lag, checked against it;
//! - [`outcome`]: how a flight ends and the checks that end it;
//! - [`noise`]: seeded normal samples and the sensor's noise.
//!
//! Aerodynamic forces (rotor drag, body drag) act through the velocity relative to the
//! air, `v − w` with `w` the wind, which the step takes (zero in still air).
//!
//! Pure: time enters as `dt`, randomness from a seed.

pub mod battery;
pub mod dynamics;
mod fixed;
pub mod ground;
pub mod noise;
pub mod outcome;
#[cfg(test)]
mod tests;
pub mod wind;

pub use battery::{Battery, BatteryStep};
pub use dynamics::{Dynamics, body_drag, squares};
pub use ground::{Contact, Ground};
pub use noise::{NoiseSpec, Normals, Sensor, Ziggurat};
pub use outcome::{Bounds, Divergence, Limits, LossOfControl, Outcome, check};
pub use wind::{Gust, Turbulence, Wind, WindSpec};
