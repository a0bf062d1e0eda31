//! A draining one-cell LiPo and the rotor-speed limit its voltage sets.
//!
//! Per physics step, from the rotor-speed command:
//! 1. motor power `P_m = Σ k_m |ω_i|³ / η` (rotor drag torque k_m ω² times ω, through the
//!    motor and driver efficiency η);
//! 2. the loaded voltage and current, solved together: `V = OCV(soc) − I·R` and
//!    `I = I_e + P_m / V`, i.e. `R J² − (OCV − R I_e) J + P_m = 0` for the motor current
//!    `J = I − I_e`, whose smaller root is the operating point. Past the pack's largest
//!    power (no real root) the voltage collapses to that point, `(OCV − R I_e) / 2`;
//! 3. the rotor speeds the motors reach at that voltage: the duty cycle scales the supply
//!    to a motor voltage `V_m`, and Bitcraze's thrust-stand table
//!    ([`CRAZYFLIE_MOTOR_TABLE`], interpolated linearly, the last segment continued)
//!    gives the thrust at `V_m`, hence ω = √(F / k_f). With compensation (the firmware's
//!    default) the duty is `V_m(ω_cmd) / V`, so a command is met exactly until it needs
//!    more than full duty; without it the duty is `V_m(ω_cmd) / V_ref` and thrust falls
//!    with the voltage;
//! 4. since the speeds change the power and the power the voltage, steps 2–3 are one
//!    scalar equation in V, solved to 1e-10 V (a bracketing Illinois iteration) whenever
//!    the voltage changes the speeds;
//! 5. the state of charge falls by `I·dt / capacity`.
//!
//! Deterministic: the same commands and `dt` give the same bits.

use crate::math::Vec4;
use crate::model::{BatteryParams, CRAZYFLIE_MOTOR_TABLE, LIPO_OCV_TABLE, VehicleParams};

/// Standard gravity, for the firmware's grams of thrust (m/s²).
const G0: f64 = 9.80665;

/// Open-circuit voltage of the cell at state of charge `soc` (clamped to [0, 1]), by
/// linear interpolation in [`LIPO_OCV_TABLE`] (V).
pub fn open_circuit_voltage(soc: f64) -> f64 {
    let s = if soc.is_nan() {
        0.0
    } else {
        soc.clamp(0.0, 1.0)
    };
    interpolate(&LIPO_OCV_TABLE, s, |p| p)
}

/// Linear interpolation in a table increasing in both columns, the first and last
/// segments continued beyond its ends; `key` picks (from, to) out of a row.
#[inline]
fn interpolate(t: &[(f64, f64)], x: f64, key: impl Fn((f64, f64)) -> (f64, f64)) -> f64 {
    let mut k = 1;
    while k + 1 < t.len() && x > key(t[k]).0 {
        k += 1;
    }
    let ((x0, y0), (x1, y1)) = (key(t[k - 1]), key(t[k]));
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Loaded voltage and current drawn at open-circuit voltage `ocv` for motor power
/// `p_motor` (W) (steps 2 of the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Load {
    /// Terminal voltage (V).
    pub voltage_v: f64,
    /// Current out of the pack (A).
    pub current_a: f64,
    /// The power asked exceeded what the pack can deliver; the voltage is at the
    /// largest-power point.
    pub brownout: bool,
}

/// What one battery step gave the motors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryStep {
    /// Rotor speeds the motors reach this step (rad/s): the command, limited by the
    /// voltage.
    pub rotor_speeds: Vec4,
    /// Rotors the voltage holds back: at full duty (or the vehicle's cap) and short of
    /// what was asked.
    pub limited: u32,
    /// Highest rotor speed available at this step's voltage (rad/s).
    pub max_rotor_speed: f64,
    /// Loaded voltage during the step (V).
    pub voltage_v: f64,
    /// Current during the step (A).
    pub current_a: f64,
}

/// The pack's state and the model's constants for one vehicle.
#[derive(Clone, Debug)]
pub struct Battery {
    params: BatteryParams,
    k_f: f64,
    k_m: f64,
    speed_max: f64,
    /// Coulombs per unit of state of charge.
    capacity_c: f64,
    /// Table grams (four rotors) per newton of one rotor: 4 / (g₀ · 1e-3).
    grams_per_newton: f64,
    soc: f64,
    voltage: f64,
    current: f64,
    energy_j: f64,
    min_voltage: f64,
    charge_c: f64,
}

impl Battery {
    /// A pack at `params.initial_soc` for `vehicle`'s rotors, unloaded.
    pub fn new(vehicle: &VehicleParams, params: &BatteryParams) -> Self {
        let soc = params.initial_soc.clamp(0.0, 1.0);
        let mut b = Battery {
            params: *params,
            k_f: vehicle.k_f,
            k_m: params.torque_coefficient.unwrap_or(vehicle.k_m),
            speed_max: vehicle.rotor_speed_max,
            capacity_c: params.capacity_mah * 3.6,
            grams_per_newton: 4.0 / (G0 * 1e-3),
            soc,
            voltage: 0.0,
            current: 0.0,
            energy_j: 0.0,
            min_voltage: f64::INFINITY,
            charge_c: 0.0,
        };
        let idle = b.load(open_circuit_voltage(soc), 0.0);
        b.voltage = idle.voltage_v;
        b.current = idle.current_a;
        b.min_voltage = idle.voltage_v;
        b
    }

    /// The parameters in use.
    pub fn params(&self) -> &BatteryParams {
        &self.params
    }

    /// State of charge, 0 to 1.
    pub fn soc(&self) -> f64 {
        self.soc
    }

    /// Loaded voltage of the last step (unloaded before the first) (V).
    pub fn voltage(&self) -> f64 {
        self.voltage
    }

    /// Current of the last step (A).
    pub fn current(&self) -> f64 {
        self.current
    }

    /// Lowest loaded voltage so far (V).
    pub fn min_voltage(&self) -> f64 {
        self.min_voltage
    }

    /// Energy taken from the cell so far, ∫ OCV·I dt, internal losses included (J).
    pub fn energy_used_j(&self) -> f64 {
        self.energy_j
    }

    /// Charge drawn so far (C).
    pub fn charge_used_c(&self) -> f64 {
        self.charge_c
    }

    /// The pack is empty or its loaded voltage fell below the cut-off.
    pub fn depleted(&self) -> bool {
        self.soc <= 0.0 || self.voltage < self.params.cutoff_voltage_v
    }

    /// Electrical power the motors draw at these rotor speeds, Σ k_m |ω|³ / η (W).
    #[inline]
    pub fn motor_power(&self, speeds: &Vec4) -> f64 {
        let cube = |w: f64| w * w * w.abs();
        let shaft = cube(speeds[0]) + cube(speeds[1]) + cube(speeds[2]) + cube(speeds[3]);
        self.k_m * shaft / self.params.efficiency
    }

    /// Loaded voltage and current at open-circuit voltage `ocv` for motor power
    /// `p_motor` (W).
    #[inline]
    pub fn load(&self, ocv: f64, p_motor: f64) -> Load {
        let r = self.params.internal_resistance_ohm;
        let ie = self.params.electronics_current_a;
        let c = ocv - r * ie;
        let disc = c * c - 4.0 * r * p_motor;
        let (j, brownout) = if disc >= 0.0 {
            // the smaller root (c − √disc) / 2R, written without the cancellation
            let den = c + disc.sqrt();
            (if den > 0.0 { 2.0 * p_motor / den } else { 0.0 }, false)
        } else {
            (c / (2.0 * r), true)
        };
        let i = ie + j;
        Load {
            voltage_v: ocv - r * i,
            current_a: i,
            brownout,
        }
    }

    /// Rotor speed one motor reaches at motor voltage `vm` (rad/s).
    #[inline]
    pub fn speed_at_motor_voltage(&self, vm: f64) -> f64 {
        if vm.is_nan() || vm <= 0.0 {
            return 0.0;
        }
        let grams = interpolate(&CRAZYFLIE_MOTOR_TABLE, vm, |p| p);
        (grams / (self.grams_per_newton * self.k_f)).sqrt()
    }

    /// Motor voltage that gives rotor speed `w` (V).
    #[inline]
    pub fn motor_voltage_for_speed(&self, w: f64) -> f64 {
        let grams = self.grams_per_newton * self.k_f * w * w;
        interpolate(&CRAZYFLIE_MOTOR_TABLE, grams, |(v, g)| (g, v))
    }

    /// Highest rotor speed at supply voltage `v`: full duty, and no more than the
    /// vehicle's `rotor_speed_max` (rad/s).
    #[inline]
    pub fn max_rotor_speed(&self, v: f64) -> f64 {
        self.speed_at_motor_voltage(v).min(self.speed_max)
    }

    /// Rotor speeds the command gives at supply voltage `v`, and how many the voltage
    /// changed.
    fn speeds_at(&self, cmd: &Vec4, v: f64) -> (Vec4, u32) {
        let mut out = *cmd;
        let mut limited = 0;
        if self.params.compensation {
            let w_max = self.max_rotor_speed(v);
            for i in 0..4 {
                if cmd[i] > w_max {
                    out[i] = w_max;
                    limited += 1;
                }
            }
        } else {
            let v_ref = self.params.reference_voltage_v;
            for i in 0..4 {
                let duty = self.motor_voltage_for_speed(cmd[i]) / v_ref;
                let w = self.speed_at_motor_voltage(duty.min(1.0) * v);
                let capped = w.min(self.speed_max);
                limited += u32::from((duty >= 1.0 || capped < w) && capped < cmd[i]);
                out[i] = capped;
            }
        }
        (out, limited)
    }

    /// The rotor speeds, loaded voltage and current for `cmd` at open-circuit voltage
    /// `ocv`, consistent with each other (steps 2–4 of the module docs).
    pub fn solve(&self, ocv: f64, cmd: &Vec4) -> (Vec4, u32, Load) {
        let (w, n, load, _) = self.solve_with_top_speed(ocv, cmd);
        (w, n, load)
    }

    /// [`solve`](Self::solve), and the highest rotor speed at the loaded voltage when the
    /// common path already knows it (`None` otherwise).
    #[inline]
    fn solve_with_top_speed(&self, ocv: f64, cmd: &Vec4) -> (Vec4, u32, Load, Option<f64>) {
        let at = |v: f64| {
            let (w, n) = self.speeds_at(cmd, v);
            (w, n, self.load(ocv, self.motor_power(&w)))
        };
        if self.params.compensation {
            // the common case: the command is within reach at the voltage it causes
            let full = self.load(ocv, self.motor_power(cmd));
            let top = self.max_rotor_speed(full.voltage_v);
            if cmd.max() <= top {
                return (*cmd, 0, full, Some(top));
            }
        }
        // h(V) = V_load(speeds(V)) − V falls with V: faster rotors, more current, lower
        // voltage. The root lies between the voltage at the most power the command can
        // ask (its speeds at the open-circuit voltage) and the idle voltage.
        let h = |v: f64| at(v).2.voltage_v - v;
        let mut lo = at(ocv).2.voltage_v;
        let mut hi = self.load(ocv, 0.0).voltage_v;
        let (mut h_lo, mut h_hi) = (h(lo), h(hi));
        // Illinois: regula falsi that halves the weight of an end kept twice
        let mut side = 0i8;
        for _ in 0..100 {
            if hi - lo <= 1e-10 || h_lo <= 0.0 {
                break;
            }
            let m = if h_lo - h_hi > 0.0 {
                (lo * -h_hi + hi * h_lo) / (h_lo - h_hi)
            } else {
                0.5 * (lo + hi)
            };
            let m = if m > lo && m < hi { m } else { 0.5 * (lo + hi) };
            let hm = h(m);
            if hm == 0.0 {
                lo = m;
                break;
            }
            if hm > 0.0 {
                lo = m;
                h_lo = hm;
                if side == 1 {
                    h_hi *= 0.5;
                }
                side = 1;
            } else {
                hi = m;
                h_hi = hm;
                if side == -1 {
                    h_lo *= 0.5;
                }
                side = -1;
            }
        }
        // the lower end: speeds that the voltage they cause can indeed deliver
        let (w, n, load) = at(lo);
        (w, n, load, None)
    }

    /// Advance by `dt` seconds with rotor-speed command `cmd` (rad/s, already within the
    /// vehicle's limits): the speeds the motors reach, the voltage and current; the
    /// state of charge falls by I·dt / capacity.
    pub fn step(&mut self, cmd: &Vec4, dt: f64) -> BatteryStep {
        let ocv = open_circuit_voltage(self.soc);
        let (w, limited, load, top) = self.solve_with_top_speed(ocv, cmd);
        let i = load.current_a;
        self.voltage = load.voltage_v;
        self.current = i;
        self.min_voltage = self.min_voltage.min(load.voltage_v);
        self.charge_c += i * dt;
        self.energy_j += ocv * i * dt;
        self.soc = (self.soc - i * dt / self.capacity_c).max(0.0);
        BatteryStep {
            rotor_speeds: w,
            limited,
            max_rotor_speed: top.unwrap_or_else(|| self.max_rotor_speed(load.voltage_v)),
            voltage_v: load.voltage_v,
            current_a: i,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crazyflie() -> (VehicleParams, BatteryParams) {
        (VehicleParams::crazyflie(), BatteryParams::default())
    }

    #[test]
    fn ocv_table_endpoints_and_monotone() {
        assert_eq!(open_circuit_voltage(1.0), 4.2);
        assert_eq!(open_circuit_voltage(0.0), 3.0);
        assert!((open_circuit_voltage(0.5) - 3.76).abs() < 1e-12);
        assert!((open_circuit_voltage(0.55) - 3.785).abs() < 1e-12);
        assert_eq!(open_circuit_voltage(-1.0), 3.0);
        assert_eq!(open_circuit_voltage(2.0), 4.2);
        assert_eq!(open_circuit_voltage(f64::NAN), 3.0);
        let mut last = 0.0;
        for k in 0..=1000 {
            let v = open_circuit_voltage(k as f64 / 1000.0);
            assert!(v > last, "not increasing at {k}");
            last = v;
        }
    }

    #[test]
    fn load_satisfies_ohm_and_power() {
        let (v, b) = crazyflie();
        let bat = Battery::new(&v, &b);
        for (ocv, p) in [(4.2, 7.0), (3.7, 12.0), (3.1, 0.0), (3.5, 20.0)] {
            let l = bat.load(ocv, p);
            assert!(!l.brownout);
            let r = b.internal_resistance_ohm;
            assert!((l.voltage_v - (ocv - l.current_a * r)).abs() < 1e-12);
            let motor_i = l.current_a - b.electronics_current_a;
            assert!((motor_i * l.voltage_v - p).abs() < 1e-9, "{l:?}");
        }
        // more than OCV²/4R: the voltage sits at the largest-power point
        let l = bat.load(3.0, 100.0);
        assert!(l.brownout);
        let c = 3.0 - 0.12 * 0.1;
        assert!((l.voltage_v - c / 2.0).abs() < 1e-12);
    }

    #[test]
    fn motor_curve_round_trips_and_caps_at_the_vehicle_limit() {
        let (v, b) = crazyflie();
        let bat = Battery::new(&v, &b);
        for w in [0.0, 300.0, 1200.0, 1789.0, 2400.0, 2500.0, 2700.0] {
            let vm = bat.motor_voltage_for_speed(w);
            assert!((bat.speed_at_motor_voltage(vm) - w).abs() < 1e-9 * (1.0 + w));
        }
        // between rows the thrust is linear in the voltage; beyond the last the last
        // segment continues
        let grams = |vm: f64| {
            let w = bat.speed_at_motor_voltage(vm);
            v.k_f * w * w * 4.0 / (G0 * 1e-3)
        };
        assert!((grams(0.5 * (1.855 + 2.064375)) - 26.5).abs() < 1e-9);
        assert!((grams(3.09375 + 0.119) - (57.9 + 6.0 * 0.119 / 0.11875)).abs() < 1e-9);
        // hover (30 g) needs about 2.14 V at the motors
        let hover_v = bat.motor_voltage_for_speed(v.hover_rotor_speed());
        assert!((2.1..2.2).contains(&hover_v), "{hover_v}");
        // the vehicle's 2500 rad/s (58.6 g) binds just above the table's top
        assert_eq!(bat.max_rotor_speed(3.2), v.rotor_speed_max);
        assert!(bat.max_rotor_speed(3.09) < v.rotor_speed_max);
        let mut last = 0.0;
        for k in 1..=400 {
            let w = bat.speed_at_motor_voltage(k as f64 * 0.01);
            assert!(w > last);
            last = w;
        }
    }

    /// Hover power, current and voltage of the seed's vehicle at a state of charge.
    fn hover_at(soc: f64) -> BatteryStep {
        let (v, b) = crazyflie();
        let mut bat = Battery::new(
            &v,
            &BatteryParams {
                initial_soc: soc,
                ..b
            },
        );
        bat.step(&Vec4::repeat(v.hover_rotor_speed()), 1e-3)
    }

    #[test]
    fn hover_draws_about_two_amps_near_three_point_seven_volts() {
        let mid = hover_at(0.5);
        assert!((1.8..2.4).contains(&mid.current_a), "{mid:?}");
        assert!((3.45..3.95).contains(&mid.voltage_v), "{mid:?}");
        assert_eq!(mid.limited, 0);
        let full = hover_at(1.0);
        assert!(full.current_a < mid.current_a && full.voltage_v > mid.voltage_v);
    }

    #[test]
    fn a_full_pack_hovers_five_to_eight_minutes() {
        let (v, b) = crazyflie();
        let mut bat = Battery::new(&v, &b);
        let hover = Vec4::repeat(v.hover_rotor_speed());
        let dt = 0.01;
        let mut t = 0.0;
        let (mut i_sum, mut v_sum, mut n) = (0.0, 0.0, 0u64);
        while !bat.depleted() && t < 1200.0 {
            let s = bat.step(&hover, dt);
            // compensation keeps the hover speed until the cut-off
            assert_eq!(s.rotor_speeds, hover);
            i_sum += s.current_a;
            v_sum += s.voltage_v;
            n += 1;
            t += dt;
        }
        let minutes = t / 60.0;
        let (i_mean, v_mean) = (i_sum / n as f64, v_sum / n as f64);
        eprintln!(
            "hover: {minutes:.2} min, mean {i_mean:.3} A at {v_mean:.3} V, soc end {:.3}, \
             {:.0} J",
            bat.soc(),
            bat.energy_used_j()
        );
        assert!((5.0..8.0).contains(&minutes), "{minutes} min");
        assert!((1.8..2.4).contains(&i_mean) && (3.4..3.9).contains(&v_mean));
        // the charge drawn is what the state of charge lost
        let lost = (1.0 - bat.soc()) * b.capacity_mah * 3.6;
        assert!((bat.charge_used_c() - lost).abs() < 1e-6 * lost);
        assert!(bat.min_voltage() <= bat.voltage());
    }

    #[test]
    fn low_charge_lowers_the_top_speed_and_saturates_a_full_command() {
        let (v, b) = crazyflie();
        let full_cmd = Vec4::repeat(v.rotor_speed_max);
        let mut top = Vec::new();
        for soc in [1.0, 0.5, 0.2, 0.05] {
            let mut bat = Battery::new(
                &v,
                &BatteryParams {
                    initial_soc: soc,
                    ..b
                },
            );
            let s = bat.step(&full_cmd, 1e-3);
            // consistent: the speeds are what that voltage allows, and they cause it
            let ocv = open_circuit_voltage(soc);
            let again = bat.load(ocv, bat.motor_power(&s.rotor_speeds));
            assert!((again.voltage_v - s.voltage_v).abs() < 1e-8, "{soc}");
            assert!(s.rotor_speeds.max() <= bat.max_rotor_speed(s.voltage_v) + 1e-6);
            top.push(s.rotor_speeds.max());
        }
        eprintln!("top speed at soc 1, 0.5, 0.2, 0.05: {top:?}");
        assert!(top.windows(2).all(|w| w[1] < w[0]), "{top:?}");
        assert!(top[3] < 0.9 * v.rotor_speed_max);
    }

    #[test]
    fn without_compensation_thrust_falls_with_voltage() {
        let (v, b) = crazyflie();
        let hover = Vec4::repeat(v.hover_rotor_speed());
        let at = |soc: f64, compensation: bool| {
            let p = BatteryParams {
                initial_soc: soc,
                compensation,
                ..b
            };
            let mut bat = Battery::new(&v, &p);
            let s = bat.step(&hover, 1e-3);
            let again = bat.load(open_circuit_voltage(soc), bat.motor_power(&s.rotor_speeds));
            assert!((again.voltage_v - s.voltage_v).abs() < 1e-8);
            s.rotor_speeds[0]
        };
        let (full, low) = (at(1.0, false), at(0.1, false));
        assert!(low < full && full < hover[0], "{low} {full}");
        assert_eq!(at(0.1, true), hover[0]);
    }

    #[test]
    fn torque_coefficient_overrides_the_vehicle_k_m() {
        let x = VehicleParams::crazyflie_x();
        let hover = Vec4::repeat(x.hover_rotor_speed());
        let draw = |b: BatteryParams| Battery::new(&x, &b).step(&hover, 1e-3).current_a;
        let own = draw(BatteryParams::default());
        let cf = draw(BatteryParams {
            torque_coefficient: Some(7.8e-11),
            ..BatteryParams::default()
        });
        // ten times the torque is ten times the motor power: far more than ten amps
        assert!(own > 10.0 && (1.8..2.4).contains(&cf), "{own} {cf}");
    }

    #[test]
    fn deterministic_and_dt_only() {
        let (v, b) = crazyflie();
        let run = || {
            let mut bat = Battery::new(&v, &b);
            let mut out = Vec::new();
            for k in 0..2000 {
                let w = 1500.0 + 900.0 * ((k as f64) * 0.01).sin();
                out.push(bat.step(&Vec4::new(w, 2500.0, w * 0.9, 1700.0), 2e-3));
            }
            (out, bat.soc().to_bits())
        };
        assert_eq!(run(), run());
    }
}
