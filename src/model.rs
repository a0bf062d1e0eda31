//! The vehicle: physical parameters, rotor geometry and the rigid-body state.
//!
//! Rotors are data. The allocation matrix that maps rotor thrusts to the seed's inputs
//! `u1` (eq. 5) and `u2` (eq. 6) is derived from their positions and spin directions, so
//! a "+" and an "X" quadrotor differ only in their rotor list.

use crate::math::{Quat, Vec3, Vec4};
use nalgebra::Matrix4;

/// Spin direction of a propeller seen from above (looking down −b₃).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spin {
    /// Clockwise from above; its drag torque on the body points along +b₃.
    Clockwise,
    /// Counter-clockwise from above; its drag torque on the body points along −b₃.
    CounterClockwise,
}

impl Spin {
    /// Sign with which this rotor's reaction moment `M = k_m ω²` enters the yaw moment.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Spin::Clockwise => 1.0,
            Spin::CounterClockwise => -1.0,
        }
    }
}

/// One rotor: where it sits and which way it turns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotor {
    /// Rotor hub position in the body frame B (m). Thrust acts along +b₃ at this point.
    pub position: Vec3,
    /// Spin direction, which sets the sign of its yaw reaction moment.
    pub spin: Spin,
}

/// Rotor drag ("H-force"): a force opposing the rotor's airspeed, proportional to its speed,
/// `F_i = −ω_i · diag(k_d, k_d, k_z) · v_i` with `v_i` the hub velocity in the body frame.
/// Idea and values from RotorPy's multirotor model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorDrag {
    /// In-plane drag coefficient k_d (N·s/m per rad/s). Source: RotorPy 3.0 Crazyflie, 1.02506e-6.
    pub k_d: f64,
    /// Axial drag coefficient k_z (N·s/m per rad/s). Source: RotorPy 3.0 Crazyflie, 7.553e-7.
    pub k_z: f64,
}

/// Body drag of the airframe, acting at the centre of mass against the air-relative
/// velocity in the body frame, per body axis:
/// `F = −linear ∘ v_air − quadratic ∘ |v_air| ∘ v_air`.
///
/// Not in the seed's model (every preset has `body_drag: None`). For scale: a quadratic
/// coefficient is ½ ρ C_d A, and a Crazyflie-sized frame (A ≈ 1e-3 m² seen from the side,
/// C_d ≈ 1, ρ = 1.225 kg/m³) gives about 6e-4 N·s²/m²; linear terms model the lumped
/// rotor-induced drag when [`RotorDrag`] is off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyDrag {
    /// Linear coefficients along b₁, b₂, b₃ (N·s/m). Default 0.
    pub linear: Vec3,
    /// Quadratic coefficients along b₁, b₂, b₃ (N·s²/m²). Default 0.
    pub quadratic: Vec3,
}

impl Default for BodyDrag {
    fn default() -> Self {
        BodyDrag {
            linear: Vec3::zeros(),
            quadratic: Vec3::zeros(),
        }
    }
}

/// A one-cell lithium-polymer pack and the motors' electrical side.
///
/// The model (implemented in `sim::battery`):
/// - open-circuit voltage `ocv(soc)`: the piecewise-linear table [`LIPO_OCV_TABLE`];
/// - loaded voltage `V = OCV − I·R` with `I = I_e + P_m / V`, `P_m = Σ k_m ω_i³ / η`;
/// - state of charge falls by `I·dt / capacity`;
/// - the motors are driven at a duty cycle of the loaded voltage, and the thrust a rotor
///   gives at motor voltage `V_m` follows the Crazyflie firmware's published
///   thrust-stand fit (see the `sim::battery` module), so the highest rotor speed falls with
///   the loaded voltage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryParams {
    /// Capacity (mAh). Default 250, the Crazyflie 2.x pack.
    pub capacity_mah: f64,
    /// State of charge at the start of the flight, 0 (empty) to 1 (full). Default 1.
    pub initial_soc: f64,
    /// Internal resistance of cell, protection circuit and wiring (Ω). Default 0.12: the
    /// firmware's thrust-stand table shows the supply sagging from 4.01 V unloaded to
    /// 3.30 V at full thrust, about 5.8 A with this model's power draw.
    pub internal_resistance_ohm: f64,
    /// Effective efficiency η from rotor shaft power Σ k_m ω³ to battery power. Default
    /// 0.25. It lumps the brushed coreless motors, the PWM driver and the difference
    /// between the `crazyflie` preset's k_m (7.8e-11, 1.8 W of shaft power in hover) and a
    /// Crazyflie 2.x's measured draw (about 7 W in hover: a 250 mAh pack lasts about
    /// 7 minutes, Bitcraze's stated flight time). For a vehicle with another k_m, set
    /// [`torque_coefficient`](Self::torque_coefficient) instead of changing η.
    pub efficiency: f64,
    /// Rotor drag-torque coefficient the power draw uses (N·m/(rad/s)²); `None`: the
    /// vehicle's k_m. Default `None`. The crazyflie-x preset's k_m (7.8e-10, RotorPy's
    /// yaw-moment value) is ten times the crazyflie's; 7.8e-11 here keeps its draw at
    /// the Crazyflie's with the default η.
    pub torque_coefficient: Option<f64>,
    /// Constant draw of the electronics (MCU, radio, sensors, LEDs) (A). Default 0.1.
    pub electronics_current_a: f64,
    /// Loaded voltage below which the pack counts as depleted (V). Default 3.0, the
    /// firmware's "critically low" level and the empty end of the OCV table.
    pub cutoff_voltage_v: f64,
    /// Firmware battery compensation: scale the motor duty by the supply voltage so a
    /// commanded rotor speed is reached at any voltage until the available maximum falls
    /// below it. Default true (the firmware's default). Off, the duty is computed for
    /// [`reference_voltage_v`](Self::reference_voltage_v) and thrust falls with the
    /// voltage.
    pub compensation: bool,
    /// Supply voltage the uncompensated duty is computed for (V). Default 4.2 (full).
    pub reference_voltage_v: f64,
}

/// Thrust against motor voltage for the Crazyflie 2.x's motors and propellers, as
/// (volts across the motor, grams of thrust of four such rotors): Bitcraze's thrust-stand
/// measurements, as published in the Crazyflie firmware's battery-compensation notes
/// (thrust at PWM steps of 6.25 %, motor voltage = PWM × measured supply). `sim::battery`
/// interpolates it linearly and continues the last segment beyond 3.09 V; the crazyflie
/// preset's own `rotor_speed_max` (58.6 g) binds just above it.
pub const CRAZYFLIE_MOTOR_TABLE: [(f64, f64); 16] = [
    (0.0, 0.0),
    (0.24875, 1.6),
    (0.49375, 4.8),
    (0.735, 7.9),
    (0.97, 10.9),
    (1.2, 13.9),
    (1.425, 17.3),
    (1.6262, 21.0),
    (1.855, 24.4),
    (2.064375, 28.6),
    (2.28125, 32.8),
    (2.48875, 37.3),
    (2.67, 41.7),
    (2.8275, 46.0),
    (2.975, 51.9),
    (3.09375, 57.9),
];

/// A motor and propeller's thrust against the voltage across the motor, per rotor:
/// `F(V) = c0 + c1 V + c2 V² + c3 V³` (N), the form of Bitcraze's thrust-stand fits
/// that the Crazyflie firmware's battery compensation inverts (`VMOTOR2THRUST0..3` in
/// its `platform_defaults_*.h`). A PWM duty d on a supply V drives the motor at d·V.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorCurve {
    /// `[c0, c1, c2, c3]` (N, N/V, N/V², N/V³).
    pub coefficients: [f64; 4],
    /// Highest motor voltage the fit was measured to (V); above it the thrust is held.
    pub max_voltage_v: f64,
}

impl MotorCurve {
    /// Crazyflie 2.x brushed motors with the legacy propellers. Source: crazyflie-firmware
    /// `platform_defaults_cf2.h` (2025.x), the default branch of its thrust fits;
    /// measured to about 3.1 V (Bitcraze's thrust-stand table in the same firmware).
    pub const CRAZYFLIE_2_1: MotorCurve = MotorCurve {
        coefficients: [
            -0.014830744918356092,
            0.04724465241828281,
            -0.01847364358025878,
            0.005960923942142,
        ],
        max_voltage_v: 3.1,
    };

    /// Crazyflie 2.1 Brushless (08028-10000KV motors, 55 mm propellers). Source:
    /// crazyflie-firmware `platform_defaults_cf21bl.h` (2025.x); its battery-compensated
    /// `THRUST_MAX` of 0.2 N per rotor is reached at about 3.7 V.
    pub const CRAZYFLIE_2_1_BRUSHLESS: MotorCurve = MotorCurve {
        coefficients: [
            -0.014058926705279723,
            0.04265273261724981,
            0.0018327760144017432,
            0.0020576974784587178,
        ],
        max_voltage_v: 4.2,
    };

    /// Thrust of one rotor at motor voltage `v` (N), never negative; held above
    /// [`max_voltage_v`](Self::max_voltage_v).
    pub fn thrust(&self, v: f64) -> f64 {
        let v = v.clamp(0.0, self.max_voltage_v);
        let [c0, c1, c2, c3] = self.coefficients;
        (c0 + v * (c1 + v * (c2 + v * c3))).max(0.0)
    }

    /// Motor voltage that gives `thrust` (N): the real root of the cubic, which the
    /// curves here have exactly one of (their slope is positive everywhere), to within
    /// 1e-10 V. See [`voltage_for_near`](Self::voltage_for_near).
    pub fn voltage_for(&self, thrust: f64) -> f64 {
        self.voltage_for_near(thrust, f64::NAN)
    }

    /// [`voltage_for`](Self::voltage_for) starting from `near` (a root found for a thrust
    /// close to this one; NaN for none): Newton's method kept inside a bracket on
    /// [0, 10 V] (a step that would leave it bisects instead), so it needs no branch for
    /// the root's form. The power distribution solves it for every motor at every
    /// control update, from the motor's previous voltage, in two or three steps.
    pub fn voltage_for_near(&self, thrust: f64, near: f64) -> f64 {
        let [c0, c1, c2, c3] = self.coefficients;
        let f = |v: f64| c0 + v * (c1 + v * (c2 + v * c3)) - thrust;
        let df = |v: f64| c1 + v * (2.0 * c2 + v * 3.0 * c3);
        let (mut lo, mut hi) = (0.0_f64, 10.0_f64);
        let (f_lo, f_hi) = (f(lo), f(hi));
        if f_lo >= 0.0 {
            return lo;
        }
        if f_hi <= 0.0 {
            return hi;
        }
        let mut v = if near > lo && near < hi {
            near
        } else {
            // the chord's root is a start within the bracket
            lo - f_lo * (hi - lo) / (f_hi - f_lo)
        };
        for _ in 0..100 {
            let fv = f(v);
            if fv < 0.0 {
                lo = v;
            } else {
                hi = v;
            }
            let d = df(v);
            let mut next = if d > 0.0 { v - fv / d } else { f64::NAN };
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let done = (next - v).abs() < 1e-10;
            v = next;
            if done || hi - lo < 1e-10 {
                break;
            }
        }
        v
    }
}

/// Open-circuit voltage of a 1S LiPo over state of charge, (soc, volts), interpolated
/// linearly. Written for this model after the general shape of published LiPo discharge
/// curves at low rates (a steep knee below 10 %, a plateau near 3.7–3.8 V, a rise to
/// 4.2 V when full), anchored at the firmware's "4.2 V charged, 3.7 V mid-charge, 3 V
/// discharged".
pub const LIPO_OCV_TABLE: [(f64, f64); 12] = [
    (0.00, 3.00),
    (0.05, 3.30),
    (0.10, 3.50),
    (0.20, 3.62),
    (0.30, 3.68),
    (0.40, 3.72),
    (0.50, 3.76),
    (0.60, 3.81),
    (0.70, 3.87),
    (0.80, 3.95),
    (0.90, 4.05),
    (1.00, 4.20),
];

impl Default for BatteryParams {
    fn default() -> Self {
        BatteryParams {
            capacity_mah: 250.0,
            initial_soc: 1.0,
            internal_resistance_ohm: 0.12,
            efficiency: 0.25,
            torque_coefficient: None,
            electronics_current_a: 0.1,
            cutoff_voltage_v: 3.0,
            compensation: true,
            reference_voltage_v: 4.2,
        }
    }
}

impl BatteryParams {
    /// Check the parameters are physically meaningful. Returns the offending field name.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("vehicle.battery.capacity_mah", self.capacity_mah),
            (
                "vehicle.battery.reference_voltage_v",
                self.reference_voltage_v,
            ),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("must be a finite number > 0, got {v}")));
            }
        }
        let non_negative = [
            (
                "vehicle.battery.internal_resistance_ohm",
                self.internal_resistance_ohm,
            ),
            (
                "vehicle.battery.electronics_current_a",
                self.electronics_current_a,
            ),
            ("vehicle.battery.cutoff_voltage_v", self.cutoff_voltage_v),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((field, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if let Some(k) = self.torque_coefficient
            && !(k.is_finite() && k > 0.0)
        {
            return Err((
                "vehicle.battery.torque_coefficient",
                format!("must be a finite number > 0, got {k}"),
            ));
        }
        if !(self.initial_soc.is_finite() && (0.0..=1.0).contains(&self.initial_soc)) {
            return Err((
                "vehicle.battery.soc",
                format!("must be in [0, 1], got {}", self.initial_soc),
            ));
        }
        if !(self.efficiency.is_finite() && self.efficiency > 0.0 && self.efficiency <= 1.0) {
            return Err((
                "vehicle.battery.efficiency",
                format!("must be in (0, 1], got {}", self.efficiency),
            ));
        }
        Ok(())
    }
}

/// Physical parameters of a quadrotor.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleParams {
    /// Preset the parameters started from, for reports.
    pub preset: &'static str,
    /// Mass m (kg). Source: Crazyflie 2.0, 0.030.
    pub mass_kg: f64,
    /// Principal moments of inertia diag(I_xx, I_yy, I_zz) (kg·m²). Source: Crazyflie 2.0,
    /// (1.43e-5, 1.43e-5, 2.89e-5).
    pub inertia: Vec3,
    /// Distance from the centre of mass to each rotor hub, l in eq. (4) (m). Source:
    /// Crazyflie 2.0, 0.046. The rotor positions below are what the dynamics use; this is
    /// kept so a layout can be rebuilt after an override.
    pub arm_length_m: f64,
    /// Thrust coefficient k_f in F = k_f ω² (N/(rad/s)²). Source: Crazyflie 2.0, 2.3e-8.
    pub k_f: f64,
    /// Yaw-moment coefficient k_m in M = k_m ω² (N·m/(rad/s)²). Source: Crazyflie 2.0, 7.8e-11.
    pub k_m: f64,
    /// Lowest commandable rotor speed (rad/s). Source: Crazyflie 2.0, 0.
    pub rotor_speed_min: f64,
    /// Highest commandable rotor speed (rad/s). Source: Crazyflie 2.0, 2500.
    pub rotor_speed_max: f64,
    /// Gravitational acceleration g (m/s²), acting along −a₃. Source: seed report, 9.81.
    pub gravity: f64,
    /// The four rotors, in the seed's numbering (rotor 1 first).
    pub rotors: [Rotor; 4],
    /// First-order motor lag time constant τ (s): ω̇ = (ω_cmd − ω)/τ. `None`: rotors reach
    /// their command at once (the seed's model). Source: RotorPy 3.0 Crazyflie, 0.072.
    pub motor_time_constant_s: Option<f64>,
    /// Rotor drag; `None` in the seed's model.
    pub rotor_drag: Option<RotorDrag>,
    /// Airframe drag against the air-relative velocity; `None` in the seed's model.
    pub body_drag: Option<BodyDrag>,
    /// The battery; `None` in the seed's model (an ideal supply that never drains).
    pub battery: Option<BatteryParams>,
    /// Thrust against motor voltage, for controllers that command PWM duty (the Crazyflie
    /// firmware's); `None`: such a controller's own curve stands for the motors.
    pub motor_curve: Option<MotorCurve>,
    /// Mass of what a user has added to the preset (decks, markers) (kg), already
    /// included in [`mass_kg`](Self::mass_kg). Default 0.
    pub deck_mass_kg: f64,
}

/// Rotor list of a "+" layout as in eq. (4): rotor 1 on +x, 2 on +y, 3 on −x, 4 on −y;
/// rotors 1 and 3 spin clockwise (+M), 2 and 4 counter-clockwise (−M).
pub fn plus_layout(arm: f64) -> [Rotor; 4] {
    [
        Rotor {
            position: Vec3::new(arm, 0.0, 0.0),
            spin: Spin::Clockwise,
        },
        Rotor {
            position: Vec3::new(0.0, arm, 0.0),
            spin: Spin::CounterClockwise,
        },
        Rotor {
            position: Vec3::new(-arm, 0.0, 0.0),
            spin: Spin::Clockwise,
        },
        Rotor {
            position: Vec3::new(0.0, -arm, 0.0),
            spin: Spin::CounterClockwise,
        },
    ]
}

/// Rotor list of an "X" layout: the "+" layout turned by 45° about b₃ (rotor 1 at
/// (+x, +y)/√2, then counter-clockwise), spins alternating as in [`plus_layout`].
pub fn x_layout(arm: f64) -> [Rotor; 4] {
    let mut rotors = plus_layout(arm);
    let turn = Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_4);
    for r in &mut rotors {
        r.position = turn * r.position;
    }
    rotors
}

/// The Crazyflie's own quad-X in the firmware's motor order: M1 front right (+x, −y),
/// M2 back right, M3 back left, M4 front left, each `arm` from the centre. M1 and M3
/// turn counter-clockwise seen from above, M2 and M4 clockwise, as the firmware's mixer
/// implies (more thrust on M2 and M4 yaws the body positively about b₃).
pub fn crazyflie_layout(arm: f64) -> [Rotor; 4] {
    let d = arm / 2f64.sqrt();
    let rotor = |x: f64, y: f64, spin| Rotor {
        position: Vec3::new(x, y, 0.0),
        spin,
    };
    [
        rotor(d, -d, Spin::CounterClockwise),
        rotor(-d, -d, Spin::Clockwise),
        rotor(-d, d, Spin::CounterClockwise),
        rotor(d, d, Spin::Clockwise),
    ]
}

impl VehicleParams {
    /// The seed's Crazyflie 2.0, "+" layout, no motor lag, no rotor drag.
    pub fn crazyflie() -> Self {
        let arm = 0.046;
        VehicleParams {
            preset: "crazyflie",
            mass_kg: 0.030,
            inertia: Vec3::new(1.43e-5, 1.43e-5, 2.89e-5),
            arm_length_m: arm,
            k_f: 2.3e-8,
            k_m: 7.8e-11,
            rotor_speed_min: 0.0,
            rotor_speed_max: 2500.0,
            gravity: 9.81,
            rotors: plus_layout(arm),
            motor_time_constant_s: None,
            rotor_drag: None,
            body_drag: None,
            battery: None,
            motor_curve: None,
            deck_mass_kg: 0.0,
        }
    }

    /// A Crazyflie with RotorPy 3.0's parameters: X layout at 45°, arm 0.043 m,
    /// k_m = 7.8e-10, motor lag 0.072 s, rotor drag on.
    pub fn crazyflie_x() -> Self {
        let arm = 0.043;
        VehicleParams {
            preset: "crazyflie-x",
            arm_length_m: arm,
            k_m: 7.8e-10,
            rotors: x_layout(arm),
            motor_time_constant_s: Some(0.072),
            rotor_drag: Some(RotorDrag {
                k_d: 1.02506e-6,
                k_z: 7.553e-7,
            }),
            ..Self::crazyflie()
        }
    }

    /// A Crazyflie 2.1 without decks (brushed motors, legacy propellers, 250 mAh pack),
    /// rotors in the firmware's order M1..M4 ([`crazyflie_layout`]). Sources, per field
    /// (docs/REAL.md has the derivations):
    /// - mass 0.027 kg: Bitcraze's stated take-off weight of the 2.0/2.1 (the 2.1 is a
    ///   drop-in replacement with the same frame, motors and propellers), also Förster's
    ///   measured mass;
    /// - inertia (16.571710, 16.655602, 29.261652)·1e-6 kg·m²: J. Förster, "System
    ///   Identification of the Crazyflie 2.0 Nano Quadrocopter", BA thesis, ETH Zürich
    ///   2015 (the values the firmware's Lee controller carries);
    /// - arm 0.046 m: the firmware's `ARM_LENGTH`;
    /// - k_f 3.16e-8 N/(rad/s)²: Förster's PWM→thrust and PWM→rpm fits evaluated at hover
    ///   thrust (0.066 N per rotor); k_m = 0.005964552 m × k_f, his thrust-to-torque
    ///   ratio (the firmware's `THRUST2TORQUE`);
    /// - highest rotor speed 2160 rad/s: where k_f ω² reaches 0.147 N, a quarter of the
    ///   60 g that the firmware's legacy thrust map gives full PWM;
    /// - motor time constant 0.05 s: Bitcraze's step response of an M1 motor and propeller
    ///   (0 to 25 000 rpm in about 180 ms on a full battery, "Measuring propeller RPM,
    ///   part 3", 2015), read as about 3.6 time constants;
    /// - motor curve [`MotorCurve::CRAZYFLIE_2_1`].
    pub fn crazyflie_2_1() -> Self {
        let arm = 0.046;
        let k_f = 3.16e-8;
        VehicleParams {
            preset: "crazyflie-2.1",
            mass_kg: 0.027,
            inertia: Vec3::new(16.571710e-6, 16.655602e-6, 29.261652e-6),
            arm_length_m: arm,
            k_f,
            k_m: 0.005964552 * k_f,
            rotor_speed_min: 0.0,
            rotor_speed_max: 2160.0,
            gravity: 9.81,
            rotors: crazyflie_layout(arm),
            motor_time_constant_s: Some(0.05),
            rotor_drag: None,
            body_drag: None,
            battery: None,
            motor_curve: Some(MotorCurve::CRAZYFLIE_2_1),
            deck_mass_kg: 0.0,
        }
    }

    /// A Crazyflie 2.1 Brushless without decks, with its 350 mAh pack, rotors in the
    /// firmware's order. Sources (docs/REAL.md): mass 0.032 kg (Bitcraze's specification
    /// of the 2.1 Brushless, "32 grams including 350mAh battery"); arm 0.050 m and
    /// k_m/k_f = 0.00569278844371417 m (`ARM_LENGTH`, `THRUST2TORQUE` of the firmware's
    /// `platform_defaults_cf21bl.h`); highest rotor thrust 0.294 N (Bitcraze: "up to 30
    /// grams thrust each"). No published identification of the inertia, k_f or motor lag
    /// was found: inertia is the 2.1's scaled by mass and arm² (an estimate), k_f puts
    /// that highest thrust at 3140 rad/s (30 000 rpm, an estimate for 10 000 KV motors
    /// on a loaded 1S pack), and the motor time constant 0.02 s is an estimate.
    pub fn crazyflie_2_1_brushless() -> Self {
        let arm = 0.050;
        let w_max: f64 = 3140.0;
        let k_f = 0.294 / (w_max * w_max);
        let scale = (0.032 / 0.027) * (arm / 0.046) * (arm / 0.046);
        VehicleParams {
            preset: "crazyflie-2.1-brushless",
            mass_kg: 0.032,
            inertia: Vec3::new(16.571710e-6, 16.655602e-6, 29.261652e-6) * scale,
            arm_length_m: arm,
            k_f,
            k_m: 0.00569278844371417 * k_f,
            rotor_speed_min: 0.0,
            rotor_speed_max: w_max,
            gravity: 9.81,
            rotors: crazyflie_layout(arm),
            motor_time_constant_s: Some(0.02),
            rotor_drag: None,
            body_drag: None,
            battery: None,
            motor_curve: Some(MotorCurve::CRAZYFLIE_2_1_BRUSHLESS),
            deck_mass_kg: 0.0,
        }
    }

    /// Add `kg` of decks or other payload at the centre of mass: the mass grows, the
    /// inertia is left as it is (a deck is small and sits on the centre).
    pub fn with_deck_mass(mut self, kg: f64) -> Self {
        self.mass_kg += kg;
        self.deck_mass_kg += kg;
        self
    }

    /// A preset by name (`crazyflie`, `crazyflie-x`, `crazyflie-2.1`,
    /// `crazyflie-2.1-brushless`).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "crazyflie" => Some(Self::crazyflie()),
            "crazyflie-x" => Some(Self::crazyflie_x()),
            "crazyflie-2.1" => Some(Self::crazyflie_2_1()),
            "crazyflie-2.1-brushless" => Some(Self::crazyflie_2_1_brushless()),
            _ => None,
        }
    }

    /// Names accepted by [`VehicleParams::preset`].
    pub const PRESETS: [&'static str; 4] = [
        "crazyflie",
        "crazyflie-x",
        "crazyflie-2.1",
        "crazyflie-2.1-brushless",
    ];

    /// The allocation matrix A with `[u1, u2ᵀ]ᵀ = A · [F1, F2, F3, F4]ᵀ` (eqs. 5–6),
    /// derived from the rotor list: row 0 sums thrust, rows 1–2 are the moments
    /// `p_i × (0, 0, F_i)`, row 3 the yaw reaction `±(k_m / k_f) F_i`.
    pub fn allocation_matrix(&self) -> Matrix4<f64> {
        let ratio = self.k_m / self.k_f;
        let mut a = Matrix4::zeros();
        for (i, r) in self.rotors.iter().enumerate() {
            a[(0, i)] = 1.0;
            a[(1, i)] = r.position.y;
            a[(2, i)] = -r.position.x;
            a[(3, i)] = r.spin.yaw_sign() * ratio;
        }
        a
    }

    /// Largest thrust one rotor can give, k_f ω_max² (N).
    pub fn max_rotor_thrust(&self) -> f64 {
        self.k_f * self.rotor_speed_max * self.rotor_speed_max
    }

    /// Smallest thrust one rotor can give, k_f ω_min² (N).
    pub fn min_rotor_thrust(&self) -> f64 {
        self.k_f * self.rotor_speed_min * self.rotor_speed_min
    }

    /// Largest collective thrust, four rotors at full speed (N).
    pub fn max_collective_thrust(&self) -> f64 {
        4.0 * self.max_rotor_thrust()
    }

    /// Rotor speed at which four rotors carry the weight (rad/s).
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.mass_kg * self.gravity / (4.0 * self.k_f)).sqrt()
    }

    /// Check the parameters are physically meaningful. Returns the offending field name.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("vehicle.mass_kg", self.mass_kg),
            ("vehicle.inertia", self.inertia.min()),
            ("vehicle.arm_length_m", self.arm_length_m),
            ("vehicle.k_f", self.k_f),
            ("vehicle.k_m", self.k_m),
            ("vehicle.rotor_speed_max", self.rotor_speed_max),
            ("vehicle.gravity", self.gravity),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("must be a finite number > 0, got {v}")));
            }
        }
        if !(self.rotor_speed_min.is_finite()
            && self.rotor_speed_min >= 0.0
            && self.rotor_speed_min < self.rotor_speed_max)
        {
            return Err((
                "vehicle.rotor_speed_min",
                format!(
                    "must be >= 0 and below rotor_speed_max ({}), got {}",
                    self.rotor_speed_max, self.rotor_speed_min
                ),
            ));
        }
        if let Some(tau) = self.motor_time_constant_s
            && !(tau.is_finite() && tau > 0.0)
        {
            return Err((
                "vehicle.motor_time_constant_s",
                format!("must be a finite number > 0, got {tau}"),
            ));
        }
        if let Some(d) = self.rotor_drag
            && !(d.k_d.is_finite() && d.k_d >= 0.0 && d.k_z.is_finite() && d.k_z >= 0.0)
        {
            return Err((
                "vehicle.rotor_drag",
                "k_d and k_z must be finite numbers >= 0".to_string(),
            ));
        }
        if let Some(d) = self.body_drag
            && !(d.linear.iter().chain(d.quadratic.iter())).all(|c| c.is_finite() && *c >= 0.0)
        {
            return Err((
                "vehicle.body_drag",
                "linear and quadratic coefficients must be finite numbers >= 0".to_string(),
            ));
        }
        if !(self.deck_mass_kg.is_finite() && self.deck_mass_kg >= 0.0) {
            return Err((
                "vehicle.deck_mass_kg",
                format!("must be a finite number >= 0, got {}", self.deck_mass_kg),
            ));
        }
        if let Some(b) = &self.battery {
            b.validate()?;
        }
        if self.allocation_matrix().try_inverse().is_none() {
            return Err((
                "vehicle.rotors",
                "the rotor layout cannot produce independent thrust and moments".to_string(),
            ));
        }
        Ok(())
    }
}

/// The full state of the simulated vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Position of the centre of mass in the world frame A, z up (m).
    pub position: Vec3,
    /// Velocity in the world frame (m/s).
    pub velocity: Vec3,
    /// Attitude ᴬR_B as a unit quaternion, body → world.
    pub attitude: Quat,
    /// Body angular velocity ω = (p, q, r) in frame B (rad/s).
    pub angular_velocity: Vec3,
    /// Rotor speeds (rad/s), seed numbering.
    pub rotor_speeds: Vec4,
}

impl State {
    /// At rest at `position` with heading `yaw` (rad), rotors at `rotor_speed`.
    pub fn at_rest(position: Vec3, yaw: f64, rotor_speed: f64) -> Self {
        State {
            position,
            velocity: Vec3::zeros(),
            attitude: Quat::from_euler_angles(0.0, 0.0, yaw),
            angular_velocity: Vec3::zeros(),
            rotor_speeds: Vec4::repeat(rotor_speed),
        }
    }

    /// True when every number in the state is finite.
    pub fn is_finite(&self) -> bool {
        // a NaN or infinity anywhere makes the sum NaN or infinite (∞ − ∞ is NaN); finite
        // values this large (~1e308) are no state a flight survives, so they count too
        let sum = self.position.sum()
            + self.velocity.sum()
            + self.attitude.coords.sum()
            + self.angular_velocity.sum()
            + self.rotor_speeds.sum();
        sum.is_finite()
    }
}

#[cfg(test)]
#[path = "model_tests.rs"]
mod tests;
