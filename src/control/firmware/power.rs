//! The firmware's power distribution: the legacy quad-X mixer (PWM-ish counts), the
//! force-torque mixer (newtons), the battery-voltage compensation, the cap to 16 bits,
//! and the motors' PWM → thrust map.
//!
//! After crazyflie-firmware's `power_distribution_quadrotor.c` and `motors.c`
//! (2025.x): mix into signed per-motor counts, compensate each for the supply voltage,
//! then lower all four by the excess of the highest over 65535 (so the attitude
//! command survives saturation at the cost of thrust) and raise any below the idle
//! thrust to it.

use crate::math::Vec4;
use crate::model::MotorCurve;

/// Largest PWM count, `UINT16_MAX`.
pub const PWM_MAX: f64 = 65535.0;

/// What the firmware believes about its motors, for turning forces into PWM counts and
/// compensating for the supply. Defaults: crazyflie-firmware 2025.x,
/// `platform_defaults_cf2.h` (legacy propellers) and `power_distribution_quadrotor.c`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerParams {
    /// `THRUST_MAX`, one rotor's thrust at 65535 counts after compensation (N). Default 0.1125.
    pub thrust_max: f64,
    /// `THRUST_MIN`: below it the compensation commands 0 (N). Default 0.02.
    pub thrust_min: f64,
    /// `ARM_LENGTH`, centre to rotor hub (m). Default 0.046.
    pub arm_length: f64,
    /// `THRUST2TORQUE`, yaw torque per newton of thrust (m). Default 0.005964552.
    pub thrust_to_torque: f64,
    /// `powerDist.idleThrust`, the lowest count a motor gets (counts). Default 0.
    pub idle_thrust: f64,
    /// The `VMOTOR2THRUST` fit the compensation inverts. Default
    /// [`MotorCurve::CRAZYFLIE_2_1`].
    pub curve: MotorCurve,
    /// `CONFIG_ENABLE_THRUST_BAT_COMPENSATED`: scale the duty by the supply voltage.
    /// Default true. Off, a count is the duty itself.
    pub battery_compensation: bool,
}

impl Default for PowerParams {
    fn default() -> Self {
        PowerParams {
            thrust_max: 0.1125,
            thrust_min: 0.02,
            arm_length: 0.046,
            thrust_to_torque: 0.005964552,
            idle_thrust: 0.0,
            curve: MotorCurve::CRAZYFLIE_2_1,
            battery_compensation: true,
        }
    }
}

/// The legacy mixer: collective `thrust` and the attitude outputs `roll`, `pitch`, `yaw`
/// (signed 16-bit counts, pitch in the firmware's inverted sense), motors M1..M4 in
/// counts before compensation. Roll and pitch are halved to 16-bit integers first, as
/// the firmware does.
pub fn mix_legacy(thrust: f64, roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let r = (roll / 2.0).trunc();
    let p = (pitch / 2.0).trunc();
    let m = [
        thrust - r + p + yaw,
        thrust - r - p - yaw,
        thrust + r - p + yaw,
        thrust + r + p - yaw,
    ];
    // the firmware stores these as 32-bit integers
    m.map(f64::trunc)
}

/// The force-torque mixer: collective thrust (N) and body torques (N·m), motors M1..M4
/// in counts (each rotor's force over `THRUST_MAX`, negative forces raised to 0).
pub fn mix_force_torque(p: &PowerParams, thrust: f64, torque: [f64; 3]) -> [f64; 4] {
    let arm = std::f64::consts::FRAC_1_SQRT_2 * p.arm_length;
    let roll = 0.25 / arm * torque[0];
    let pitch = 0.25 / arm * torque[1];
    let base = 0.25 * thrust;
    let yaw = 0.25 * torque[2] / p.thrust_to_torque;
    let f = [
        base - roll - pitch - yaw,
        base - roll + pitch + yaw,
        base + roll + pitch - yaw,
        base + roll - pitch + yaw,
    ];
    f.map(|fi| (fi.max(0.0) / p.thrust_max * PWM_MAX).trunc())
}

/// One motor's count after the battery compensation: the count stands for
/// `count / 65535 · THRUST_MAX` newtons; the motor voltage that gives them on the
/// firmware's curve, over the supply, is the duty. Below `THRUST_MIN`, or on a supply
/// under 2 V (a broken pack), the motor gets 0. Not clamped: the cap follows.
pub fn compensate(p: &PowerParams, count: f64, supply_v: f64) -> f64 {
    let mut start = f64::NAN;
    compensate_near(p, count, supply_v, &mut start)
}

/// [`compensate`], solving for the motor voltage from `near` (the motor's previous
/// voltage, updated here): the same count to within the curve's inversion tolerance.
pub fn compensate_near(p: &PowerParams, count: f64, supply_v: f64, near: &mut f64) -> f64 {
    if !p.battery_compensation {
        return count;
    }
    if supply_v < 2.0 {
        return 0.0;
    }
    let thrust = count / PWM_MAX * p.thrust_max;
    if thrust < p.thrust_min {
        return 0.0;
    }
    *near = p.curve.voltage_for_near(thrust, *near);
    (PWM_MAX * *near / supply_v).trunc()
}

/// The cap: all four lowered by the excess of the highest over 65535, then each raised
/// to the idle thrust. Returns the counts and whether they had to be lowered.
pub fn cap(p: &PowerParams, counts: [f64; 4]) -> ([f64; 4], bool) {
    let highest = counts.iter().copied().fold(0.0, f64::max);
    let reduction = (highest - PWM_MAX).max(0.0);
    let out = counts.map(|c| (c - reduction).max(p.idle_thrust).min(PWM_MAX));
    (out, reduction > 0.0)
}

/// The motors: a count is the PWM duty `count / 65535`, the motor sees duty × supply,
/// and the curve gives its thrust (N).
pub fn motor_thrust(curve: &MotorCurve, count: f64, supply_v: f64) -> f64 {
    curve.thrust(count.clamp(0.0, PWM_MAX) / PWM_MAX * supply_v)
}

/// The count that makes a motor give `thrust` (N) on `supply_v`: the inverse of
/// [`motor_thrust`] on its range (not rounded).
pub fn count_for_thrust(curve: &MotorCurve, thrust: f64, supply_v: f64) -> f64 {
    curve.voltage_for(thrust) / supply_v * PWM_MAX
}

/// All four motors' thrusts (N).
pub fn motor_thrusts(curve: &MotorCurve, counts: &[f64; 4], supply_v: f64) -> Vec4 {
    Vec4::from_fn(|i, _| motor_thrust(curve, counts[i], supply_v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legacy_mixer_moves_the_right_motors() {
        let base = mix_legacy(30000.0, 0.0, 0.0, 0.0);
        assert_eq!(base, [30000.0; 4]);
        // positive roll: M3 and M4 (the +y side) up
        let r = mix_legacy(30000.0, 2000.0, 0.0, 0.0);
        assert_eq!(r, [29000.0, 29000.0, 31000.0, 31000.0]);
        // positive (inverted) pitch: M1 and M4 (the front) up, nose up
        let p = mix_legacy(30000.0, 0.0, 2000.0, 0.0);
        assert_eq!(p, [31000.0, 29000.0, 29000.0, 31000.0]);
        // halving truncates toward zero as a 16-bit integer does
        assert_eq!(mix_legacy(0.0, 3.0, -3.0, 0.0), [-2.0, 0.0, 2.0, 0.0]);
    }

    #[test]
    fn force_torque_mixer_inverts_the_allocation() {
        let p = PowerParams::default();
        let counts = mix_force_torque(&p, 0.3, [1e-4, -2e-4, 1e-5]);
        let f = counts.map(|c| c / PWM_MAX * p.thrust_max);
        let d = p.arm_length * std::f64::consts::FRAC_1_SQRT_2;
        let total: f64 = f.iter().sum();
        let tx = d * (-f[0] - f[1] + f[2] + f[3]);
        let ty = d * (-f[0] + f[1] + f[2] - f[3]);
        let tz = p.thrust_to_torque * (-f[0] + f[1] - f[2] + f[3]);
        // within the truncation of four counts
        let q = p.thrust_max / PWM_MAX;
        assert!((total - 0.3).abs() < 4.0 * q);
        assert!((tx - 1e-4).abs() < 4.0 * q * d && (ty + 2e-4).abs() < 4.0 * q * d);
        assert!((tz - 1e-5).abs() < 4.0 * q * p.thrust_to_torque);
    }

    #[test]
    fn cap_keeps_differences_and_clamps() {
        let p = PowerParams::default();
        let (c, capped) = cap(&p, [70000.0, 60000.0, -10.0, 65535.0]);
        assert!(capped);
        assert_eq!(c, [65535.0, 55535.0, 0.0, 61070.0]);
        let (c, capped) = cap(&p, [100.0, 200.0, 300.0, 400.0]);
        assert!(!capped);
        assert_eq!(c, [100.0, 200.0, 300.0, 400.0]);
        let idle = PowerParams {
            idle_thrust: 7000.0,
            ..p
        };
        assert_eq!(
            cap(&idle, [0.0, 8000.0, 0.0, 0.0]).0,
            [7000.0, 8000.0, 7000.0, 7000.0]
        );
    }

    #[test]
    fn compensation_gives_the_commanded_thrust_at_any_voltage() {
        let p = PowerParams::default();
        for v in [3.0, 3.5, 3.7, 4.2] {
            let count = 40000.0;
            let duty = compensate(&p, count, v);
            let f = motor_thrust(&p.curve, duty, v);
            // within one count of truncation
            assert!(
                (f - count / PWM_MAX * p.thrust_max).abs() < 2e-5,
                "{v}: {f}"
            );
        }
        // a lower supply needs a higher duty
        assert!(compensate(&p, 40000.0, 3.2) > compensate(&p, 40000.0, 4.1));
        assert_eq!(compensate(&p, 1000.0, 4.0), 0.0);
        assert_eq!(compensate(&p, 40000.0, 1.5), 0.0);
        let off = PowerParams {
            battery_compensation: false,
            ..p
        };
        assert_eq!(compensate(&off, 40000.0, 3.3), 40000.0);
    }
}
