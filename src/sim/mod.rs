//! Rigid-body and rotor dynamics (eqs. 2–8), the fixed-step RK4 integrator, sensor noise
//! and the checks that end a flight; the battery ([`battery`]) and the wind ([`wind`]).
//!
//! Aerodynamic forces (rotor drag, body drag) act through the velocity relative to the
//! air, `v − w` with `w` the wind: the `*_in_wind` variants of the step take it, and
//! the plain ones are the same with still air.
//!
//! Pure: time enters as `dt`, randomness from a seed.

pub mod battery;
#[cfg(test)]
mod tests;
pub mod wind;

pub use battery::{Battery, BatteryStep};
pub use wind::{Gust, Turbulence, Wind, WindSpec};

use crate::math::lanes::{Lanes, Scalar};
use crate::math::{Quat, Vec3, Vec4};
use crate::model::{BodyDrag, State, VehicleParams};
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
    /// Rotor or body drag: the wrench depends on the air-relative velocity.
    aero: bool,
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
            aero: params.rotor_drag.is_some() || params.body_drag.is_some(),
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

    /// Body-frame force (thrust, rotor drag and body drag) and moment from the rotor
    /// speeds, the air-relative velocity `v_body` and the body rates, all in the body
    /// frame. Thrust per rotor is k_f ω², so the moment is exactly u2 of eq. (6).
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
        if let Some(d) = &p.body_drag {
            force += body_drag(d, v_body);
        }
        (force, moment)
    }

    /// State derivative in wind `wind` (world frame, m/s).
    fn rates(&self, x: &Raw, cmd: &Vec4, wind: &Vec3) -> Rates {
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
        // air-relative velocity; in still air `v − 0` is `v`, bit for bit
        let v_body = rotate(&(x.v - wind), -1.0);
        let (f_body, m_body) = self.body_wrench(&x.rot, &v_body, &x.w);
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
        self.acceleration_in_wind(state, &Vec3::zeros())
    }

    /// [`acceleration`](Self::acceleration) in wind `wind` (world frame, m/s).
    #[inline(always)]
    pub fn acceleration_in_wind(&self, state: &State, wind: &Vec3) -> Vec3 {
        let cmd = state.rotor_speeds;
        if self.lag_rate.is_none() && !self.aero {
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
        self.rates(&Raw::from_state(state), &cmd, wind).dv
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
        self.step_with_drive_in_wind::<L>(state, cmd, drive, &Vec3::zeros(), dt)
    }

    /// [`step`](Self::step) in wind `wind` (world frame, m/s), held over the step.
    #[inline(always)]
    pub fn step_in_wind(&self, state: &mut State, cmd: &Vec4, wind: &Vec3, dt: f64) -> Vec3 {
        let drive = self.drive_of_squares::<Scalar>(&squares(cmd));
        self.step_with_drive_in_wind::<Scalar>(state, cmd, &drive, wind, dt)
    }

    /// [`step_with_drive`](Self::step_with_drive) in wind `wind` (world frame, m/s), held
    /// over the step. Without rotor or body drag the air does not act on the vehicle and
    /// the wind changes nothing.
    #[inline(always)]
    pub fn step_with_drive_in_wind<L: Lanes>(
        &self,
        state: &mut State,
        cmd: &Vec4,
        drive: &[f64; 4],
        wind: &Vec3,
        dt: f64,
    ) -> Vec3 {
        if self.lag_rate.is_none() {
            state.rotor_speeds = *cmd;
            return if self.aero {
                self.step_fixed_wrench_aero::<L>(state, cmd, drive, wind, dt)
            } else {
                self.step_fixed_wrench::<L>(state, drive, dt)
            };
        }
        self.step_rk4_in_wind(state, cmd, wind, dt)
    }

    /// The classical RK4 step of the general equations (`Dynamics::rates` at every
    /// stage: attitude, air-relative velocity, body rates and rotor speeds all advanced
    /// together), in wind `wind` held over the step. Motor lag takes this path; the
    /// others are checked against it.
    pub fn step_rk4_in_wind(&self, state: &mut State, cmd: &Vec4, wind: &Vec3, dt: f64) -> Vec3 {
        if self.lag_rate.is_none() {
            state.rotor_speeds = *cmd;
        }
        let x0 = Raw::from_state(state);
        let k1 = self.rates(&x0, cmd, wind);
        let k2 = self.rates(&x0.add(&k1, dt * 0.5), cmd, wind);
        let k3 = self.rates(&x0.add(&k2, dt * 0.5), cmd, wind);
        let k4 = self.rates(&x0.add(&k3, dt), cmd, wind);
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

impl Dynamics {
    /// RK4 with rotor or body drag and no motor lag. The thrust, its moment and the
    /// rotation are [`step_fixed_wrench`](Self::step_fixed_wrench)'s; the aerodynamic
    /// force is evaluated at every stage on that stage's velocity, which is what it
    /// mostly depends on, with the parts that change more slowly held over the step at
    /// their values predicted for its midpoint (as the wind and the rotor command are
    /// held over it): the attitude that turns the air-relative velocity into the body
    /// frame and the force back, the body rates in the rotor drag's ω × r part, and the
    /// rotor drag's moment. Tested against [`step_rk4_in_wind`](Self::step_rk4_in_wind).
    #[inline(always)]
    fn step_fixed_wrench_aero<L: Lanes>(
        &self,
        state: &mut State,
        cmd: &Vec4,
        d: &[f64; 4],
        wind: &Vec3,
        dt: f64,
    ) -> Vec3 {
        let p = &self.params;
        let g = p.gravity;
        let ii = &self.inv_inertia;
        let gc = &self.gyro_coeff;
        let mut k = StageConsts {
            fz: L::splat(d[3]),
            mi: L::new(d[0], d[1], d[2], 0.0),
            ci: L::new(gc[0], gc[1], gc[2], 0.0),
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
        let v0 = state.velocity;
        let (hh, hq) = (0.5 * dt, 0.25 * dt);
        // the first stage without the rotor drag's moment, for the midpoint prediction
        let (t1, dq1, dw1) = k.deriv(q0, w0);
        let qm = q0.axpy(dq1, hq).to_array();
        let rot = Quat::new_normalize(Quaternion::new(qm[3], qm[0], qm[1], qm[2]));
        let r_mid = *rot.to_rotation_matrix().matrix();
        let rt = r_mid.transpose();
        let wm = w0.axpy(dw1, hh).to_array();
        let w_mid = Vec3::new(wm[0], wm[1], wm[2]);
        // rotor drag, per rotor −ω_i D (v_b + ω × r_i): −(Σ ω_i) D v_b at each stage,
        // the ω × r part held
        let (mut f_held, mut d_lin) = (Vec3::zeros(), Vec3::zeros());
        let rotor = p.rotor_drag.map(|rd| Vec3::new(rd.k_d, rd.k_d, rd.k_z));
        if let Some(dd) = rotor {
            let mut sum = 0.0;
            for i in 0..4 {
                let spin = w_mid.cross(&p.rotors[i].position);
                f_held -= spin.component_mul(&dd) * cmd[i];
                sum += cmd[i];
            }
            d_lin = dd * sum;
        }
        let inv_mass = self.inv_mass;
        let aero = |v: &Vec3| -> Vec3 {
            let vb = rt * (v - wind);
            let mut f = f_held - d_lin.component_mul(&vb);
            if let Some(bd) = &p.body_drag {
                f += body_drag(bd, &vb);
            }
            r_mid * f * inv_mass
        };
        // a stage's acceleration: thrust (lanes), drag at the stage's velocity, gravity
        let total = |thrust: L, v: &Vec3| -> Vec3 {
            let t = thrust.to_array();
            let mut a = Vec3::new(t[0], t[1], t[2]) + aero(v);
            a.z -= g;
            a
        };
        let a1 = total(t1, &v0);
        let v2 = v0 + a1 * hh;
        let mut dw1 = dw1;
        if let Some(dd) = rotor {
            // the rotor drag's moment Σ r_i × H_i at the midpoint's velocity and rates
            let vb = rt * (v2 - wind);
            let mut m = Vec3::zeros();
            for i in 0..4 {
                let r = &p.rotors[i].position;
                let h = -(vb + w_mid.cross(r)).component_mul(&dd) * cmd[i];
                m += r.cross(&h);
            }
            let mi = L::new(m.x * ii.x, m.y * ii.y, m.z * ii.z, 0.0);
            k.mi = k.mi.add(mi);
            dw1 = dw1.add(mi);
        }
        let (mut sq, mut sw) = (dq1, dw1);
        let (t2, dq, dw) = k.deriv(q0.axpy(dq1, hq), w0.axpy(dw1, hh));
        let a2 = total(t2, &v2);
        sq = sq.axpy(dq, 2.0);
        sw = sw.axpy(dw, 2.0);
        let v3 = v0 + a2 * hh;
        let (t3, dq, dw) = k.deriv(q0.axpy(dq, hq), w0.axpy(dw, hh));
        let a3 = total(t3, &v3);
        sq = sq.axpy(dq, 2.0);
        sw = sw.axpy(dw, 2.0);
        let v4 = v0 + a3 * dt;
        let (t4, dq, dw) = k.deriv(q0.axpy(dq, hh), w0.axpy(dw, dt));
        let a4 = total(t4, &v4);
        sq = sq.add(dq);
        sw = sw.add(dw);
        let h6 = dt / 6.0;
        state.position += (v0 + (v2 + v3) * 2.0 + v4) * h6;
        state.velocity = v0 + (a1 + (a2 + a3) * 2.0 + a4) * h6;
        let w1 = w0.axpy(sw, h6).to_array();
        state.angular_velocity = Vec3::new(w1[0], w1[1], w1[2]);
        let q = q0.axpy(sq, 0.5 * h6);
        let n2 = q.mul(q).hsum().to_array()[0];
        let inv = if (n2 - 1.0).abs() < 1e-9 {
            1.5 - 0.5 * n2
        } else {
            1.0 / n2.sqrt()
        };
        let q = q.mul(L::splat(inv)).to_array();
        state.attitude = Quat::new_unchecked(Quaternion::new(q[3], q[0], q[1], q[2]));
        a1
    }
}

/// Body drag (body frame, N) at air-relative velocity `v_air` (body frame, m/s):
/// `−linear ∘ v − quadratic ∘ |v| ∘ v`, per axis.
#[inline]
pub fn body_drag(d: &BodyDrag, v_air: &Vec3) -> Vec3 {
    -(d.linear.component_mul(v_air) + d.quadratic.component_mul(&v_air.map(|v| v.abs() * v)))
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
    /// The vehicle no longer flew the trajectory: it turned over, or fell too far behind.
    LostControl(LossOfControl),
    /// The vehicle touched an obstacle or a world's bounds.
    Collided,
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

/// Seeded standard normal samples: a ChaCha8 stream, Box–Muller pairs.
#[derive(Clone, Debug)]
pub struct Normals {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Normals {
    /// The samples of `seed` on ChaCha stream `stream`: users of randomness take streams
    /// of their own, so the same seed given to two of them does not correlate them.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if stream != 0 {
            rng.set_stream(stream);
        }
        Normals { rng, spare: None }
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
}

/// Layers of [`Ziggurat`].
const ZIG_LAYERS: usize = 128;
/// Where [`Ziggurat`]'s tail starts, and the area of each of its layers (Marsaglia and
/// Tsang's constants for 128 layers).
const ZIG_R: f64 = 3.442619855899;
const ZIG_V: f64 = 9.91256303526217e-3;

/// Seeded standard normal samples by the ziggurat method (Marsaglia and Tsang, "The
/// ziggurat method for generating random variables", J. Stat. Softw. 2000, in Doornik's
/// floating-point form, "An improved ziggurat method to generate normal random samples",
/// 2005) on a ChaCha8 stream: one 64-bit draw, a multiplication and a comparison for
/// about 99 % of samples, where Box–Muller ([`Normals`]) takes a logarithm, a square
/// root, a sine and a cosine a pair. Exact in distribution (the rejection steps cover
/// the wedges and the tail), deterministic from the seed.
#[derive(Clone, Debug)]
pub struct Ziggurat {
    rng: ChaCha8Rng,
    /// Layer edges x_0 > x_1 = R > … > x_128 = 0.
    x: Box<[f64; ZIG_LAYERS + 1]>,
    /// x_{i+1} / x_i: below it a sample is inside layer i's rectangle.
    ratio: Box<[f64; ZIG_LAYERS]>,
}

impl Ziggurat {
    /// The samples of `seed` on ChaCha stream `stream` (see [`Normals::new`]).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if stream != 0 {
            rng.set_stream(stream);
        }
        let mut x = Box::new([0.0; ZIG_LAYERS + 1]);
        let mut f = (-0.5 * ZIG_R * ZIG_R).exp();
        x[0] = ZIG_V / f;
        x[1] = ZIG_R;
        for i in 2..ZIG_LAYERS {
            x[i] = (-2.0 * (ZIG_V / x[i - 1] + f).ln()).sqrt();
            f = (-0.5 * x[i] * x[i]).exp();
        }
        x[ZIG_LAYERS] = 0.0;
        let ratio = Box::new(std::array::from_fn(|i| x[i + 1] / x[i]));
        Ziggurat { rng, x, ratio }
    }

    /// Uniform in (0, 1].
    fn open_uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// One standard normal sample.
    #[inline]
    pub fn normal(&mut self) -> f64 {
        loop {
            let bits = self.rng.next_u64();
            // the layer from the low 7 bits, a uniform in [−1, 1) from the top 53
            let i = (bits & (ZIG_LAYERS as u64 - 1)) as usize;
            let u = 2.0 * ((bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0;
            if u.abs() < self.ratio[i] {
                return u * self.x[i];
            }
            if i == 0 {
                return self.tail(u < 0.0);
            }
            // the wedge between the rectangle and the density
            let x = u * self.x[i];
            let (xi, xj) = (self.x[i], self.x[i + 1]);
            let f0 = (-0.5 * (xi * xi - x * x)).exp();
            let f1 = (-0.5 * (xj * xj - x * x)).exp();
            if f1 + self.open_uniform() * (f0 - f1) < 1.0 {
                return x;
            }
        }
    }

    /// A sample beyond ±R (Marsaglia's tail method).
    #[cold]
    fn tail(&mut self, negative: bool) -> f64 {
        loop {
            let x = self.open_uniform().ln() / ZIG_R;
            let y = self.open_uniform().ln();
            if -2.0 * y >= x * x {
                return if negative { x - ZIG_R } else { ZIG_R - x };
            }
        }
    }
}

/// A seeded source of measurement noise (stream 0 of [`Normals`]).
#[derive(Clone, Debug)]
pub struct Sensor {
    spec: NoiseSpec,
    normals: Normals,
}

impl Sensor {
    /// A sensor with the given noise; the stream depends only on `spec.seed`.
    pub fn new(spec: NoiseSpec) -> Self {
        Sensor {
            spec,
            normals: Normals::new(spec.seed, 0),
        }
    }

    /// One standard normal sample.
    pub fn normal(&mut self) -> f64 {
        self.normals.normal()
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
