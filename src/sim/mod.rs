//! Rigid-body and rotor dynamics (eqs. 2–8), the fixed-step RK4 integrator, sensor noise
//! and the checks that end a flight.
//!
//! Pure: time enters as `dt`, randomness from a seed.

use crate::math::lanes::{Lanes, Scalar};
use crate::math::{Quat, Vec3, Vec4};
use crate::model::{State, VehicleParams};
use nalgebra::{Quaternion, Vector4};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

/// The vehicle's equations of motion, with everything that does not change during a
/// flight precomputed.
#[derive(Clone, Debug)]
pub struct Dynamics {
    params: VehicleParams,
    inv_inertia: Vec3,
    inv_mass: f64,
    yaw_coeff: Vec4,
    lag_rate: Option<f64>,
    /// The seed model's drive per rotor i, multiplied by ω_i² and summed:
    /// `[k_f r_y / I_x, −k_f r_x / I_y, ±k_m / I_z, k_f / m]`, i.e. the angular
    /// acceleration of the moment u2 and the thrust acceleration u1/m.
    drive_columns: [[f64; 4]; 4],
    /// `[(I_z − I_y)/I_x, (I_x − I_z)/I_y, (I_y − I_x)/I_z]`, the gyroscopic term of
    /// Euler's equation per axis.
    gyro_coeff: [f64; 3],
}

/// Time derivative of the integrated state, with the quaternion kept as raw coordinates.
#[derive(Clone, Copy, Debug)]
struct Rates {
    dp: Vec3,
    dv: Vec3,
    dq: Vector4<f64>,
    dw: Vec3,
    drot: Vec4,
}

/// The integrated state with a not-necessarily-unit quaternion (RK4 stages).
#[derive(Clone, Copy, Debug)]
struct Raw {
    p: Vec3,
    v: Vec3,
    q: Vector4<f64>,
    w: Vec3,
    rot: Vec4,
}

impl Raw {
    fn from_state(s: &State) -> Self {
        Raw {
            p: s.position,
            v: s.velocity,
            q: s.attitude.coords,
            w: s.angular_velocity,
            rot: s.rotor_speeds,
        }
    }

    fn add(&self, r: &Rates, h: f64) -> Self {
        Raw {
            p: self.p + r.dp * h,
            v: self.v + r.dv * h,
            q: self.q + r.dq * h,
            w: self.w + r.dw * h,
            rot: self.rot + r.drot * h,
        }
    }
}

/// `ω²` of a rotor-speed command, per rotor (rad²/s²).
#[inline(always)]
pub fn squares(cmd: &Vec4) -> [f64; 4] {
    [
        cmd[0] * cmd[0],
        cmd[1] * cmd[1],
        cmd[2] * cmd[2],
        cmd[3] * cmd[3],
    ]
}

impl Dynamics {
    /// Precompute the constant parts of the model.
    pub fn new(params: &VehicleParams) -> Self {
        let yaw_coeff =
            Vec4::from_iterator(params.rotors.iter().map(|r| r.spin.yaw_sign() * params.k_m));
        let (inertia, inv_inertia) = (params.inertia, params.inertia.map(|i| 1.0 / i));
        Dynamics {
            params: params.clone(),
            inv_inertia,
            inv_mass: 1.0 / params.mass_kg,
            yaw_coeff,
            lag_rate: params.motor_time_constant_s.map(|tau| 1.0 / tau),
            drive_columns: std::array::from_fn(|i| {
                let r = &params.rotors[i];
                let kf = params.k_f;
                [
                    kf * r.position.y / params.inertia.x,
                    -kf * r.position.x / params.inertia.y,
                    yaw_coeff[i] / params.inertia.z,
                    kf / params.mass_kg,
                ]
            }),
            gyro_coeff: [
                (inertia.z - inertia.y) * inv_inertia.x,
                (inertia.x - inertia.z) * inv_inertia.y,
                (inertia.y - inertia.x) * inv_inertia.z,
            ],
        }
    }

    /// The vehicle parameters this model was built from.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// Clamp a rotor-speed command to the vehicle's limits; returns how many rotors were
    /// clamped.
    #[inline(always)]
    pub fn clamp_command(&self, cmd: &Vec4) -> (Vec4, u32) {
        let (lo, hi) = (self.params.rotor_speed_min, self.params.rotor_speed_max);
        let mut clamped = 0;
        let mut out = *cmd;
        for i in 0..4 {
            let w = cmd[i];
            let c = if w.is_nan() { lo } else { w.clamp(lo, hi) };
            clamped += u32::from(c != w);
            out[i] = c;
        }
        (out, clamped)
    }

    /// Body-frame force (thrust plus rotor drag) and moment from the rotor speeds.
    /// Thrust per rotor is k_f ω², so the moment is exactly u2 of eq. (6).
    pub fn body_wrench(&self, rotor_speeds: &Vec4, v_body: &Vec3, w_body: &Vec3) -> (Vec3, Vec3) {
        let p = &self.params;
        let mut force = Vec3::zeros();
        let mut moment = Vec3::zeros();
        for i in 0..4 {
            let om = rotor_speeds[i];
            let thrust = p.k_f * om * om;
            let r = &p.rotors[i].position;
            force.z += thrust;
            moment.x += r.y * thrust;
            moment.y -= r.x * thrust;
            if let Some(d) = p.rotor_drag {
                let v_hub = v_body + w_body.cross(r);
                let h = Vec3::new(
                    -om * d.k_d * v_hub.x,
                    -om * d.k_d * v_hub.y,
                    -om * d.k_z * v_hub.z,
                );
                force += h;
                moment += r.cross(&h);
            }
        }
        moment.z += self
            .yaw_coeff
            .dot(&rotor_speeds.component_mul(rotor_speeds));
        (force, moment)
    }

    /// State derivative. `wrench` is the body force and moment when they do not depend on
    /// the stage (no motor lag, no rotor drag); otherwise they are computed here.
    fn rates(&self, x: &Raw, cmd: &Vec4, wrench: Option<&(Vec3, Vec3)>) -> Rates {
        // unit quaternion of this stage (RK4 stages drift off the unit sphere)
        let q = x.q / x.q.norm();
        let u = Vec3::new(q[0], q[1], q[2]);
        let w = q[3];
        // rotate with v' = v + 2w(u × v) + 2u × (u × v); inverse rotation uses −u
        let rotate = |v: &Vec3, s: f64| {
            let us = u * s;
            let t = us.cross(v) * 2.0;
            v + t * w + us.cross(&t)
        };
        let (f_body, m_body) = match wrench {
            Some(fm) => *fm,
            None => {
                let v_body = rotate(&x.v, -1.0);
                self.body_wrench(&x.rot, &v_body, &x.w)
            }
        };
        // eq. (7): m r̈ = −m g a₃ + R (0, 0, u1)ᵀ (+ rotor drag, rotated likewise)
        let mut dv = rotate(&f_body, 1.0) * self.inv_mass;
        dv.z -= self.params.gravity;
        // eq. (8): I ω̇ = u2 − ω × I ω
        let iw = self.params.inertia.component_mul(&x.w);
        let dw = (m_body - x.w.cross(&iw)).component_mul(&self.inv_inertia);
        // q̇ = ½ q ⊗ (ω, 0)
        let wq = Quaternion::new(0.0, x.w.x, x.w.y, x.w.z);
        let dq = (Quaternion::from(x.q) * wq).coords * 0.5;
        let drot = match self.lag_rate {
            Some(k) => (cmd - x.rot) * k,
            None => Vec4::zeros(),
        };
        Rates {
            dp: x.v,
            dv,
            dq,
            dw,
            drot,
        }
    }

    /// World-frame acceleration of the centre of mass in `state` (eq. 7).
    #[inline(always)]
    pub fn acceleration(&self, state: &State) -> Vec3 {
        let cmd = state.rotor_speeds;
        if self.lag_rate.is_none() && self.params.rotor_drag.is_none() {
            // the seed's model: thrust along b3 only, R e3 from the unit quaternion
            let fz = self.drive_of_squares::<Scalar>(&squares(&cmd))[3];
            let q = state.attitude.coords;
            let (qx, qy, qz, qw) = (q[0], q[1], q[2], q[3]);
            return Vec3::new(
                2.0 * (qx * qz + qw * qy) * fz,
                2.0 * (qy * qz - qw * qx) * fz,
                (qw * qw - qx * qx - qy * qy + qz * qz) * fz - self.params.gravity,
            );
        }
        self.rates(&Raw::from_state(state), &cmd, None).dv
    }

    /// Advance `state` by `dt` seconds with one classical Runge–Kutta step, holding the
    /// (already clamped) rotor-speed command. Without motor lag the rotors take the
    /// command at the start of the step. The quaternion is renormalised afterwards.
    /// Returns the acceleration at the start of the step.
    #[inline(always)]
    pub fn step(&self, state: &mut State, cmd: &Vec4, dt: f64) -> Vec3 {
        self.step_with::<Scalar>(state, cmd, dt)
    }

    /// [`step`](Self::step) on the given lane implementation (the same bits with any).
    #[inline(always)]
    pub fn step_with<L: Lanes>(&self, state: &mut State, cmd: &Vec4, dt: f64) -> Vec3 {
        let drive = self.drive_of_squares::<L>(&squares(cmd));
        self.step_with_drive::<L>(state, cmd, &drive, dt)
    }

    /// [`step_with`](Self::step_with) given also the seed model's drive of the command,
    /// `[u2/I, u1/m]` ([`drive_of_squares`](Self::drive_of_squares) of its squares, or
    /// [`drive_of_wrench`](Self::drive_of_wrench) of the wrench it was mixed from when no
    /// rotor saturated). Models with motor lag or rotor drag ignore `drive` and use
    /// `cmd`.
    #[inline(always)]
    pub fn step_with_drive<L: Lanes>(
        &self,
        state: &mut State,
        cmd: &Vec4,
        drive: &[f64; 4],
        dt: f64,
    ) -> Vec3 {
        if self.lag_rate.is_none() {
            state.rotor_speeds = *cmd;
            if self.params.rotor_drag.is_none() {
                return self.step_fixed_wrench::<L>(state, drive, dt);
            }
        }
        let x0 = Raw::from_state(state);
        let k1 = self.rates(&x0, cmd, None);
        let k2 = self.rates(&x0.add(&k1, dt * 0.5), cmd, None);
        let k3 = self.rates(&x0.add(&k2, dt * 0.5), cmd, None);
        let k4 = self.rates(&x0.add(&k3, dt), cmd, None);
        let h6 = dt / 6.0;
        let comb = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| (a + (b + c) * 2.0 + d) * h6;
        state.position += comb(k1.dp, k2.dp, k3.dp, k4.dp);
        state.velocity += comb(k1.dv, k2.dv, k3.dv, k4.dv);
        state.angular_velocity += comb(k1.dw, k2.dw, k3.dw, k4.dw);
        let q = x0.q + (k1.dq + (k2.dq + k3.dq) * 2.0 + k4.dq) * h6;
        state.attitude = Quat::new_normalize(Quaternion::from(q));
        if self.lag_rate.is_some() {
            state.rotor_speeds += (k1.drot + (k2.drot + k3.drot) * 2.0 + k4.drot) * h6;
        }
        k1.dv
    }

    /// The seed model's angular and thrust acceleration of a squared rotor-speed
    /// command `ω²` (rad²/s²), `[u2_x/I_x, u2_y/I_y, u2_z/I_z, u1/m]` (eqs. 5–8).
    #[inline(always)]
    pub fn drive_of_squares<L: Lanes>(&self, cmd_sq: &[f64; 4]) -> [f64; 4] {
        let w2 = L::load(cmd_sq);
        let col = |i: usize| L::load(&self.drive_columns[i]);
        col(0)
            .mul(w2.bcast0())
            .add(col(1).mul(w2.bcast1()))
            .add(col(2).mul(w2.bcast2()))
            .add(col(3).mul(w2.bcast3()))
            .to_array()
    }

    /// The same drive of a thrust `u1` (N) and moment `u2` (N·m): what rotors mixed
    /// from them without saturation produce, since the allocation matrix times its
    /// inverse is the identity (tested against [`drive_of_squares`](Self::drive_of_squares)
    /// of the mixer's output).
    #[inline(always)]
    pub fn drive_of_wrench(&self, u1: f64, u2: &Vec3) -> [f64; 4] {
        let i = &self.inv_inertia;
        [u2.x * i.x, u2.y * i.y, u2.z * i.z, u1 * self.inv_mass]
    }

    /// RK4 for the seed's model (no motor lag, no rotor drag), where thrust and moment
    /// are the same at every stage. The same equations as the general path, arranged for
    /// speed and tested against it:
    /// - the acceleration depends only on the attitude, so the velocity and position
    ///   stages collapse into the closed forms of RK4 for ṗ = v
    ///   (p₁ = p₀ + h v₀ + h²/6 (a₁ + a₂ + a₃)), with gravity added once;
    /// - the thrust axis of a non-unit stage quaternion q is Q(q)/‖q‖² with Q quadratic,
    ///   so a stage needs no square root;
    /// - it is written on four lanes ([`Lanes`]; the fourth lane pads 3-vectors), so it
    ///   runs on vector registers where the CPU has them and gives the same bits on any.
    #[inline(always)]
    fn step_fixed_wrench<L: Lanes>(&self, state: &mut State, d: &[f64; 4], dt: f64) -> Vec3 {
        let fz = L::splat(d[3]);
        let g = self.params.gravity;
        // I ω̇ = M − ω × Iω, per axis: ω̇_x = M_x/I_x − (I_z − I_y)/I_x ω_y ω_z, …
        let mi = L::new(d[0], d[1], d[2], 0.0);
        let gc = &self.gyro_coeff;
        let ci = L::new(gc[0], gc[1], gc[2], 0.0);
        let k = StageConsts {
            fz,
            mi,
            ci,
            s1: L::new(1.0, 1.0, -1.0, -1.0),
            s2: L::new(-1.0, 1.0, 1.0, -1.0),
            s3: L::new(1.0, -1.0, 1.0, -1.0),
            t1: L::new(1.0, 1.0, -1.0, 0.0),
            t2: L::new(1.0, -1.0, -1.0, 0.0),
            two: L::new(2.0, 2.0, 2.0, 0.0),
            lane_z: L::new(0.0, 0.0, 1.0, 0.0),
        };
        let c = state.attitude.coords;
        let q0 = L::new(c[0], c[1], c[2], c[3]);
        let w = state.angular_velocity;
        let w0 = L::new(w.x, w.y, w.z, 0.0);
        // the stage offsets of q use 2q̇, hence the extra ½
        let (hh, hq) = (0.5 * dt, 0.25 * dt);
        // running weighted sums of the stages (1, 2, 2, 1): fewer live values
        let (a1, dq, dw) = k.deriv(q0, w0);
        let (mut sq, mut sw, mut sa, mut sp) = (dq, dw, a1, a1);
        let (a, dq, dw) = k.deriv(q0.axpy(dq, hq), w0.axpy(dw, hh));
        sq = sq.axpy(dq, 2.0);
        sw = sw.axpy(dw, 2.0);
        sa = sa.axpy(a, 2.0);
        sp = sp.add(a);
        let (a, dq, dw) = k.deriv(q0.axpy(dq, hq), w0.axpy(dw, hh));
        sq = sq.axpy(dq, 2.0);
        sw = sw.axpy(dw, 2.0);
        sa = sa.axpy(a, 2.0);
        sp = sp.add(a);
        let (a, dq, dw) = k.deriv(q0.axpy(dq, hh), w0.axpy(dw, dt));
        sq = sq.add(dq);
        sw = sw.add(dw);
        sa = sa.add(a);
        let h6 = dt / 6.0;
        let v = state.velocity;
        let v0 = L::new(v.x, v.y, v.z, 0.0);
        let p = state.position;
        let p0 = L::new(p.x, p.y, p.z, 0.0);
        // gravity: Δv = −g h, Δp = −g h²/2
        let gv = L::new(0.0, 0.0, g * dt, 0.0);
        let gp = L::new(0.0, 0.0, 0.5 * g * dt * dt, 0.0);
        let p1 = p0
            .add(v0.mul(L::splat(dt)).add(sp.mul(L::splat(dt * h6))))
            .sub(gp)
            .to_array();
        let v1 = v0.axpy(sa, h6).sub(gv).to_array();
        let w1 = w0.axpy(sw, h6).to_array();
        let q = q0.axpy(sq, 0.5 * h6);
        state.position = Vec3::new(p1[0], p1[1], p1[2]);
        state.velocity = Vec3::new(v1[0], v1[1], v1[2]);
        state.angular_velocity = Vec3::new(w1[0], w1[1], w1[2]);
        // renormalise. One RK4 step moves ‖q‖² from 1 by about (hω/2)⁶/72 (2e-10 at
        // 100 rad/s and 1 ms). Within 1e-9 of 1, one Newton step for 1/√n from 1,
        // (3 − n)/2, is exact to double precision (error 3δ²/8) and keeps a square root
        // and a division off the step's critical path; otherwise divide.
        let n2 = q.mul(q).hsum().to_array()[0];
        let inv = if (n2 - 1.0).abs() < 1e-9 {
            1.5 - 0.5 * n2
        } else {
            1.0 / n2.sqrt()
        };
        let q = q.mul(L::splat(inv)).to_array();
        state.attitude = Quat::new_unchecked(Quaternion::new(q[3], q[0], q[1], q[2]));
        let a1 = a1.to_array();
        Vec3::new(a1[0], a1[1], a1[2] - g)
    }
}

/// The constants of one seed-model RK4 step on lanes.
struct StageConsts<L> {
    /// Thrust over mass (m/s²).
    fz: L,
    /// M/I per axis.
    mi: L,
    /// (I_z − I_y)/I_x, (I_x − I_z)/I_y, (I_y − I_x)/I_z.
    ci: L,
    s1: L,
    s2: L,
    s3: L,
    t1: L,
    t2: L,
    two: L,
    lane_z: L,
}

impl<L: Lanes> StageConsts<L> {
    /// One stage, q = [x, y, z, w]: (Q(q)·fz/‖q‖², 2q̇ = q ⊗ (ω, 0), ω̇).
    #[inline(always)]
    fn deriv(&self, q: L, w: L) -> (L, L, L) {
        // 2q̇ = ω_x [q_w, q_z, −q_y, −q_x] + ω_y [−q_z, q_w, q_x, −q_y]
        //      + ω_z [q_y, −q_x, q_w, −q_z]
        let dq = w
            .bcast0()
            .mul(q.rev().mul(self.s1))
            .add(w.bcast1().mul(q.swap_halves().mul(self.s2)))
            .add(w.bcast2().mul(q.swap_pairs().mul(self.s3)));
        // Q(q) = ‖q‖² R(q) e₃ = [2(q_x q_z + q_y q_w), 2(q_y q_z − q_x q_w),
        //                       ‖q‖² − 2(q_x² + q_y²)]
        let n2 = q.mul(q).hsum();
        let tq = q
            .xyx()
            .mul(q.zzx().mul(self.t1))
            .add(q.yxy().mul(q.wwy().mul(self.t2)))
            .mul(self.two)
            .add(n2.mul(self.lane_z));
        let a = tq.mul(self.fz.div(n2));
        let dw = self.mi.sub(self.ci.mul(w.yzx().mul(w.zxy())));
        (a, dq, dw)
    }
}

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
}

impl Outcome {
    /// Stable lower-case name used in reports and APIs.
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Diverged(_) => "diverged",
            Outcome::LeftBounds => "left_bounds",
            Outcome::Timeout => "timeout",
            Outcome::Cancelled => "cancelled",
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

/// Standard deviations of the Gaussian noise added to the state the controller sees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseSpec {
    /// Position noise per axis (m).
    pub position_std_m: f64,
    /// Velocity noise per axis (m/s).
    pub velocity_std_mps: f64,
    /// Attitude noise: a small rotation with this standard deviation per axis (rad).
    pub attitude_std_rad: f64,
    /// Body-rate noise per axis (rad/s).
    pub rate_std_radps: f64,
    /// Seed of the pseudo-random stream; the same seed gives the same noise.
    pub seed: u64,
}

/// A seeded source of measurement noise (ChaCha8 stream, Box–Muller normals).
#[derive(Clone, Debug)]
pub struct Sensor {
    spec: NoiseSpec,
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Sensor {
    /// A sensor with the given noise; the stream depends only on `spec.seed`.
    pub fn new(spec: NoiseSpec) -> Self {
        Sensor {
            spec,
            rng: ChaCha8Rng::seed_from_u64(spec.seed),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        // 53 random bits in (0, 1]
        ((self.rng.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// One standard normal sample.
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let a = std::f64::consts::TAU * u2;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }

    fn vec(&mut self, std: f64) -> Vec3 {
        if std == 0.0 {
            return Vec3::zeros();
        }
        Vec3::new(self.normal(), self.normal(), self.normal()) * std
    }

    /// The state as the controller measures it.
    pub fn measure(&mut self, truth: &State) -> State {
        let s = self.spec;
        let mut m = *truth;
        m.position += self.vec(s.position_std_m);
        m.velocity += self.vec(s.velocity_std_mps);
        let tilt = self.vec(s.attitude_std_rad);
        if s.attitude_std_rad > 0.0 {
            m.attitude = truth.attitude * Quat::from_scaled_axis(tilt);
        }
        m.angular_velocity += self.vec(s.rate_std_radps);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level(p: &VehicleParams, speed: f64) -> State {
        State::at_rest(Vec3::zeros(), 0.0, speed.max(p.rotor_speed_min))
    }

    #[test]
    fn free_fall_matches_closed_form() {
        let p = VehicleParams::crazyflie();
        let d = Dynamics::new(&p);
        let mut s = level(&p, 0.0);
        s.velocity = Vec3::new(0.5, -0.2, 1.0);
        let dt = 1e-3;
        for _ in 0..1000 {
            d.step(&mut s, &Vec4::zeros(), dt);
        }
        let t = 1.0;
        let expect = Vec3::new(0.5 * t, -0.2 * t, t - 0.5 * p.gravity * t * t);
        assert!((s.position - expect).norm() < 1e-12, "{:?}", s.position);
        assert!((s.velocity - Vec3::new(0.5, -0.2, 1.0 - p.gravity)).norm() < 1e-12);
    }

    #[test]
    fn hover_thrust_balances_gravity() {
        let p = VehicleParams::crazyflie();
        let d = Dynamics::new(&p);
        let w = p.hover_rotor_speed();
        let s = level(&p, w);
        assert!(d.acceleration(&s).norm() < 1e-12);
    }

    #[test]
    fn moment_is_u2_of_eq6() {
        let p = VehicleParams::crazyflie();
        let d = Dynamics::new(&p);
        let w = Vec4::new(1500.0, 1700.0, 1600.0, 1800.0);
        let (f, m) = d.body_wrench(&w, &Vec3::zeros(), &Vec3::zeros());
        let fi = w.map(|x| p.k_f * x * x);
        let mi = w.map(|x| p.k_m * x * x);
        let l = p.arm_length_m;
        assert!((f.z - fi.sum()).abs() < 1e-15);
        assert!((m.x - l * (fi[1] - fi[3])).abs() < 1e-15);
        assert!((m.y - l * (fi[2] - fi[0])).abs() < 1e-15);
        assert!((m.z - (mi[0] - mi[1] + mi[2] - mi[3])).abs() < 1e-18);
    }

    fn torque_free(dt: f64, t_end: f64) -> State {
        // zero gravity, no rotors: pure Euler equations for an asymmetric body
        let mut p = VehicleParams::crazyflie();
        p.inertia = Vec3::new(1.43e-5, 2.1e-5, 2.89e-5);
        p.gravity = 1e-300; // validate() wants > 0; negligible
        let d = Dynamics::new(&p);
        let mut s = level(&p, 0.0);
        s.angular_velocity = Vec3::new(3.0, 0.2, 1.0);
        let n = (t_end / dt).round() as usize;
        for _ in 0..n {
            d.step(&mut s, &Vec4::zeros(), dt);
        }
        s
    }

    #[test]
    fn torque_free_rotation_conserves_momentum_and_energy() {
        let i = Vec3::new(1.43e-5, 2.1e-5, 2.89e-5);
        let w0 = Vec3::new(3.0, 0.2, 1.0);
        let s0 = State::at_rest(Vec3::zeros(), 0.0, 0.0);
        let l0 = s0.attitude * i.component_mul(&w0);
        let e0 = 0.5 * w0.dot(&i.component_mul(&w0));
        let s = torque_free(1e-3, 5.0);
        let w = s.angular_velocity;
        let l = s.attitude * i.component_mul(&w);
        let e = 0.5 * w.dot(&i.component_mul(&w));
        assert!((l - l0).norm() / l0.norm() < 1e-8, "momentum drift");
        assert!((e - e0).abs() / e0 < 1e-8, "energy drift");
        // the intermediate-axis-free motion is not trivial: ω really changed
        assert!((w - w0).norm() > 0.1);
    }

    #[test]
    fn rk4_error_falls_about_sixteenfold() {
        // reference with a tiny step
        let reference = torque_free(1e-4, 1.0);
        let coarse = torque_free(0.02, 1.0);
        let fine = torque_free(0.01, 1.0);
        let err = |s: &State| {
            (s.angular_velocity - reference.angular_velocity).norm()
                + s.attitude.angle_to(&reference.attitude)
        };
        let ratio = err(&coarse) / err(&fine);
        assert!((11.0..22.0).contains(&ratio), "error ratio {ratio}");
    }

    #[test]
    fn fast_path_matches_the_general_equations() {
        // the seed's model takes the flat fast path; a negligible rotor drag forces the
        // general one with the same physics
        let p = VehicleParams::crazyflie();
        let mut q = p.clone();
        q.rotor_drag = Some(crate::model::RotorDrag { k_d: 0.0, k_z: 0.0 });
        let (fast, general) = (Dynamics::new(&p), Dynamics::new(&q));
        let mut a = State::at_rest(Vec3::new(0.1, 0.2, 0.3), 0.4, 0.0);
        a.velocity = Vec3::new(0.5, -0.3, 0.2);
        a.angular_velocity = Vec3::new(1.0, -2.0, 0.7);
        a.attitude = Quat::from_euler_angles(0.2, -0.1, 0.4);
        let mut b = a;
        let cmd = Vec4::new(1700.0, 1800.0, 1750.0, 1820.0);
        for _ in 0..500 {
            let da = fast.step(&mut a, &cmd, 1e-3);
            let db = general.step(&mut b, &cmd, 1e-3);
            assert!((da - db).norm() < 1e-12, "{da:?} {db:?}");
        }
        assert!(
            (a.position - b.position).norm() < 1e-12,
            "{:?} {:?}",
            a.position,
            b.position
        );
        assert!((a.velocity - b.velocity).norm() < 1e-12);
        assert!((a.angular_velocity - b.angular_velocity).norm() < 1e-10);
        assert!(a.attitude.angle_to(&b.attitude) < 1e-12);
    }

    #[test]
    fn motor_lag_is_first_order() {
        let p = VehicleParams::crazyflie_x();
        let d = Dynamics::new(&p);
        let mut s = level(&p, 1000.0);
        let cmd = Vec4::repeat(2000.0);
        let tau = p.motor_time_constant_s.unwrap_or(0.0);
        let n = (tau / 1e-3).round() as usize;
        for _ in 0..n {
            d.step(&mut s, &cmd, 1e-3);
        }
        // after one time constant: 1 − e⁻¹ of the way
        let expect = 2000.0 - 1000.0 * (-1.0f64).exp();
        assert!((s.rotor_speeds[0] - expect).abs() < 1e-3 * expect);
    }

    #[test]
    fn rotor_drag_opposes_motion() {
        let p = VehicleParams::crazyflie_x();
        let d = Dynamics::new(&p);
        let w = Vec4::repeat(p.hover_rotor_speed());
        let (f, _) = d.body_wrench(&w, &Vec3::new(1.0, 0.0, 0.0), &Vec3::zeros());
        assert!(f.x < 0.0);
        let expect = -4.0 * w[0] * 1.02506e-6;
        assert!((f.x - expect).abs() < 1e-12);
    }

    #[test]
    fn clamp_counts_rotors() {
        let p = VehicleParams::crazyflie();
        let d = Dynamics::new(&p);
        let (c, n) = d.clamp_command(&Vec4::new(-5.0, 100.0, 3000.0, f64::NAN));
        assert_eq!(n, 3);
        assert_eq!(c, Vec4::new(0.0, 100.0, 2500.0, 0.0));
    }

    #[test]
    fn checks_end_flights() {
        let lim = Limits::default();
        let mut s = State::at_rest(Vec3::zeros(), 0.0, 0.0);
        assert_eq!(check(&s, &lim, None), None);
        s.velocity.x = 25.0;
        assert_eq!(
            check(&s, &lim, None),
            Some(Outcome::Diverged(Divergence::Speed))
        );
        s.velocity.x = 0.0;
        s.angular_velocity.z = 150.0;
        assert_eq!(
            check(&s, &lim, None),
            Some(Outcome::Diverged(Divergence::BodyRate))
        );
        s.angular_velocity.z = f64::NAN;
        assert_eq!(
            check(&s, &lim, None),
            Some(Outcome::Diverged(Divergence::NonFinite))
        );
        let s = State::at_rest(Vec3::new(0.0, 0.0, -0.1), 0.0, 0.0);
        let floor = Bounds {
            min: Vec3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, 0.0),
            max: Vec3::repeat(f64::INFINITY),
        };
        assert_eq!(check(&s, &lim, Some(&floor)), Some(Outcome::LeftBounds));
    }

    #[test]
    fn noise_is_seeded_and_has_the_right_spread() {
        let spec = NoiseSpec {
            position_std_m: 0.01,
            seed: 7,
            ..NoiseSpec::default()
        };
        let truth = State::at_rest(Vec3::zeros(), 0.0, 0.0);
        let mut a = Sensor::new(spec);
        let mut b = Sensor::new(spec);
        let mut sum2 = 0.0;
        let n = 20000;
        for _ in 0..n {
            let ma = a.measure(&truth);
            let mb = b.measure(&truth);
            assert_eq!(ma.position, mb.position);
            assert_eq!(ma.velocity, truth.velocity);
            sum2 += ma.position.norm_squared();
        }
        let std = (sum2 / (3.0 * n as f64)).sqrt();
        assert!((std - 0.01).abs() < 0.0005, "std {std}");
    }
}
