//! The Crazyflie firmware's controllers as it runs them, for flying what a real
//! Crazyflie flies: [`pid`] (the position → velocity → attitude → rate cascade),
//! [`mellinger`] and [`lee`], the power distribution and motors of [`power`], and the
//! firmware's parameter names ([`params`]).
//!
//! A [`FirmwareController`] takes what the real vehicle's controller takes — the time,
//! the state as its estimator gives it, and a setpoint of a position with optionally a
//! velocity, an acceleration and a yaw (only what the stream carries; a missing field
//! is zero, as in the firmware's setpoint packet) — and gives four rotor thrusts (N)
//! through the firmware's mixer, its battery compensation and the motors' PWM → thrust
//! curve. It decimates itself from `t`: the attitude loop runs once in every 2 ms
//! (500 Hz), the position loop once in every 10 ms (100 Hz) of the firmware's 1 kHz
//! tick, so it may be called at 500 Hz or faster.
//!
//! What the controller believes about the vehicle (mass, inertia, thrust map) is its
//! own settings; the vehicle it flies is the [`VehicleParams`] given to
//! [`FirmwareController::new`], whose [`motor_curve`](VehicleParams::motor_curve) stands
//! for the real motors.
//!
//! Sources and the firmware version read are in docs/REAL.md.

pub mod commander;
pub mod lee;
pub mod mellinger;
pub mod params;
pub mod pid;
pub mod power;
pub mod trajectory;

pub use params::{FirmwareParams, ParamError};

use crate::math::{Mat3, Quat, Vec3, Vec4, euler_rpy};
use crate::model::{MotorCurve, Spin, State, VehicleParams};

/// Which firmware controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FirmwareKind {
    /// `controller_pid.c`.
    Pid,
    /// `controller_mellinger.c`.
    Mellinger,
    /// `controller_lee.c`.
    Lee,
}

impl FirmwareKind {
    /// Every kind, in the order of [`name`](Self::name)s.
    pub const ALL: [FirmwareKind; 3] = [
        FirmwareKind::Pid,
        FirmwareKind::Mellinger,
        FirmwareKind::Lee,
    ];

    /// `pid`, `mellinger` or `lee`.
    pub fn name(self) -> &'static str {
        match self {
            FirmwareKind::Pid => "pid",
            FirmwareKind::Mellinger => "mellinger",
            FirmwareKind::Lee => "lee",
        }
    }

    /// The kind of a [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// One setpoint as the commander hands it to the controller. Fields the stream does
/// not carry are `None` and reach the controller as zero.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    /// Position (m, world).
    pub position: Vec3,
    /// Velocity (m/s, world), if streamed.
    pub velocity: Option<Vec3>,
    /// Acceleration (m/s², world), if streamed.
    pub acceleration: Option<Vec3>,
    /// Yaw (rad), if streamed.
    pub yaw: Option<f64>,
}

impl Setpoint {
    /// A position-only setpoint (what cflib's `send_position_setpoint` carries, with
    /// its yaw).
    pub fn position(position: Vec3, yaw: f64) -> Self {
        Setpoint {
            position,
            velocity: None,
            acceleration: None,
            yaw: Some(yaw),
        }
    }
}

/// The setpoint as the control laws read it: missing fields zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Position (m, world).
    pub position: Vec3,
    /// Velocity (m/s, world).
    pub velocity: Vec3,
    /// Acceleration (m/s², world).
    pub acceleration: Vec3,
    /// Yaw (rad).
    pub yaw: f64,
}

impl From<&Setpoint> for Target {
    fn from(s: &Setpoint) -> Self {
        Target {
            position: s.position,
            velocity: s.velocity.unwrap_or_default(),
            acceleration: s.acceleration.unwrap_or_default(),
            yaw: s.yaw.unwrap_or(0.0),
        }
    }
}

/// The state in the firmware's terms: Euler angles in degrees with the pitch inverted
/// (the firmware's legacy convention, positive pitch nose up), gyro in deg/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Position (m, world).
    pub position: Vec3,
    /// Velocity (m/s, world).
    pub velocity: Vec3,
    /// Attitude, body → world.
    pub attitude: Quat,
    /// Roll, inverted pitch, yaw (deg).
    pub attitude_deg: [f64; 3],
    /// Body rates p, q, r (deg/s), as the gyro reads them.
    pub gyro_deg: Vec3,
    cos_yaw: f64,
    sin_yaw: f64,
}

impl Estimate {
    /// The estimate of a (measured) state.
    pub fn from_state(s: &State) -> Self {
        let rpy = euler_rpy(&s.attitude);
        let yaw_deg = rpy.z.to_degrees();
        // the firmware turns degrees back into radians for the body-yaw frame
        let (sin_yaw, cos_yaw) = yaw_deg.to_radians().sin_cos();
        Estimate {
            position: s.position,
            velocity: s.velocity,
            attitude: s.attitude,
            attitude_deg: [rpy.x.to_degrees(), -rpy.y.to_degrees(), yaw_deg],
            gyro_deg: s.angular_velocity.map(f64::to_degrees),
            cos_yaw,
            sin_yaw,
        }
    }

    /// x and y of a world vector in the body-yaw-aligned frame.
    pub fn body_yaw_xy(&self, v: Vec3) -> (f64, f64) {
        (
            v.x * self.cos_yaw + v.y * self.sin_yaw,
            -v.x * self.sin_yaw + v.y * self.cos_yaw,
        )
    }

    /// Body rates in the firmware's legacy convention (pitch inverted) (deg/s).
    pub fn legacy_rates_deg(&self) -> [f64; 3] {
        [self.gyro_deg.x, -self.gyro_deg.y, self.gyro_deg.z]
    }

    /// Body rates (rad/s).
    pub fn gyro_rad(&self) -> Vec3 {
        self.gyro_deg.map(f64::to_radians)
    }

    /// The rotation matrix, body → world.
    pub fn rotation(&self) -> Mat3 {
        *self.attitude.to_rotation_matrix().matrix()
    }
}

/// A controller's output, in the form the firmware's power distribution takes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Control {
    /// Collective thrust and attitude outputs in counts (roll, inverted pitch, yaw), for
    /// the legacy mixer.
    Legacy {
        /// Collective (counts).
        thrust: f64,
        /// Roll (counts).
        roll: f64,
        /// Pitch, inverted (counts).
        pitch: f64,
        /// Yaw (counts).
        yaw: f64,
    },
    /// Collective force (N) and body torques (N·m), for the force-torque mixer.
    ForceTorque {
        /// Collective (N).
        thrust: f64,
        /// Torques about b1, b2, b3 (N·m).
        torque: [f64; 3],
    },
}

impl Control {
    /// No thrust, no moment.
    pub fn zero() -> Self {
        Control::Legacy {
            thrust: 0.0,
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.0,
        }
    }
}

/// One update's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorOutput {
    /// What the controller asked of the power distribution.
    pub control: Control,
    /// The PWM counts of M1..M4 after compensation and cap (0..65535).
    pub pwm: [f64; 4],
    /// Whether the cap lowered the motors (a motor wanted more than 65535).
    pub capped: bool,
    /// Rotor thrusts in the flown vehicle's rotor order (N).
    pub rotor_thrusts: Vec4,
    /// Rotor speeds giving those thrusts on the flown vehicle, `√(F/k_f)` (rad/s), not
    /// clamped to its limits.
    pub rotor_speeds: Vec4,
}

/// A vehicle the firmware controllers cannot fly.
#[derive(Clone, Debug, PartialEq)]
pub struct FirmwareError {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong.
    pub message: String,
}

/// The control law of a [`FirmwareController`].
#[derive(Clone, Debug)]
pub enum Law {
    /// The PID cascade (boxed: its twelve PIDs outweigh the other laws).
    Pid(Box<pid::PidController>),
    /// The Mellinger controller.
    Mellinger(mellinger::Mellinger),
    /// The Lee controller.
    Lee(lee::Lee),
}

/// A firmware controller with its power distribution, flying one vehicle.
#[derive(Clone, Debug)]
pub struct FirmwareController {
    law: Law,
    power: power::PowerParams,
    motors: MotorCurve,
    /// Index in the vehicle's rotor list of each firmware motor M1..M4.
    order: [usize; 4],
    inv_k_f: f64,
    supply_v: f64,
    /// The last attitude and position slots run (2 ms and 10 ms of the 1 kHz tick).
    slots: Option<(i64, i64)>,
    control: Control,
    /// Each motor's last compensated voltage, where the next inversion starts.
    voltages: [f64; 4],
}

/// Which of the vehicle's rotors is each firmware motor M1..M4: the one in the same
/// quadrant (M1 front right, M2 back right, M3 back left, M4 front left) with the same
/// spin (M1, M3 counter-clockwise). `None` if the vehicle is no such quad-X.
pub fn motor_order(v: &VehicleParams) -> Option<[usize; 4]> {
    let want = [
        (1.0, -1.0, Spin::CounterClockwise),
        (-1.0, -1.0, Spin::Clockwise),
        (-1.0, 1.0, Spin::CounterClockwise),
        (1.0, 1.0, Spin::Clockwise),
    ];
    let mut order = [0usize; 4];
    for (m, (sx, sy, spin)) in want.into_iter().enumerate() {
        let found = v
            .rotors
            .iter()
            .position(|r| r.spin == spin && r.position.x * sx > 1e-9 && r.position.y * sy > 1e-9)?;
        order[m] = found;
    }
    let mut seen = order;
    seen.sort_unstable();
    (seen == [0, 1, 2, 3]).then_some(order)
}

impl FirmwareController {
    /// The controller `kind` with `params`, flying `vehicle` (a quad-X: the firmware's
    /// mixers know no other layout).
    pub fn new(
        kind: FirmwareKind,
        params: &FirmwareParams,
        vehicle: &VehicleParams,
    ) -> Result<Self, FirmwareError> {
        let order = motor_order(vehicle).ok_or_else(|| FirmwareError {
            field: "vehicle.rotors",
            message: "the firmware controllers fly a quad-X (layout \"x\"); this rotor \
                      layout has no motor in each quadrant with the firmware's spins"
                .to_string(),
        })?;
        let law = match kind {
            FirmwareKind::Pid => Law::Pid(Box::new(pid::PidController::new(&params.pid))),
            FirmwareKind::Mellinger => Law::Mellinger(mellinger::Mellinger::new(&params.mellinger)),
            FirmwareKind::Lee => Law::Lee(lee::Lee::new(&params.lee)),
        };
        Ok(FirmwareController {
            law,
            power: params.power,
            motors: vehicle.motor_curve.unwrap_or(params.power.curve),
            order,
            inv_k_f: 1.0 / vehicle.k_f,
            supply_v: params.supply_voltage_v,
            slots: None,
            control: Control::zero(),
            voltages: [f64::NAN; 4],
        })
    }

    /// The control law and its state.
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// One stabilizer tick at time `t` (s) from the (measured) `state` towards
    /// `setpoint`, on a supply of `supply_v` volts (`None`: the settings' nominal
    /// voltage, for a vehicle without a battery model).
    pub fn update(
        &mut self,
        t: f64,
        state: &State,
        setpoint: &Setpoint,
        supply_v: Option<f64>,
    ) -> MotorOutput {
        // the firmware's 1 kHz tick; the loops run on the first call in their slot
        let tick = (t * 1000.0 + 1e-6).floor() as i64;
        let slots = (tick.div_euclid(2), tick.div_euclid(10));
        let (attitude_due, position_due) = match self.slots {
            Some((a, p)) => (slots.0 != a, slots.1 != p),
            None => (true, true),
        };
        self.slots = Some(slots);
        if attitude_due || position_due {
            let e = Estimate::from_state(state);
            let target = Target::from(setpoint);
            self.control = match &mut self.law {
                Law::Pid(c) => c.update(&e, &target, position_due, attitude_due),
                Law::Mellinger(c) => c.update(&e, &target, attitude_due),
                Law::Lee(c) => c.update(&e, &target, attitude_due),
            };
        }
        self.distribute(supply_v.unwrap_or(self.supply_v))
    }

    /// The power distribution of the held control on a supply of `v` volts.
    fn distribute(&mut self, v: f64) -> MotorOutput {
        let p = &self.power;
        let counts = match self.control {
            Control::Legacy {
                thrust,
                roll,
                pitch,
                yaw,
            } => power::mix_legacy(thrust, roll, pitch, yaw),
            Control::ForceTorque { thrust, torque } => power::mix_force_torque(p, thrust, torque),
        };
        let mut compensated = [0.0; 4];
        for ((out, c), near) in compensated.iter_mut().zip(counts).zip(&mut self.voltages) {
            *out = power::compensate_near(p, c, v, near);
        }
        let (pwm, capped) = power::cap(p, compensated);
        let mut rotor_thrusts = Vec4::zeros();
        for (m, &i) in self.order.iter().enumerate() {
            rotor_thrusts[i] = power::motor_thrust(&self.motors, pwm[m], v);
        }
        let rotor_speeds = rotor_thrusts.map(|f| (f * self.inv_k_f).sqrt());
        MotorOutput {
            control: self.control,
            pwm,
            capped,
            rotor_thrusts,
            rotor_speeds,
        }
    }
}
