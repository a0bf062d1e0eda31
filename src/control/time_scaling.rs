//! A reference that waits: the trajectory is evaluated at a trajectory time τ that
//! advances at a rate s(t) ∈ [s_min, 1], slowed when the vehicle falls behind or its
//! rotors near saturation; and the minimum-jerk polynomial for replanning a segment.
//!
//! ## Time-scaled derivatives
//! With p(τ) the plan and τ̇ = s, the chain rule gives the reference the controller
//! tracks (′ is d/dτ, dots are d/dt):
//! - ṗ = s p′
//! - p̈ = s² p″ + ṡ p′
//! - p⃛ = s³ p‴ + 3 s ṡ p″ + s̈ p′
//! - p⁗ = s⁴ p⁗ + 6 s² ṡ p‴ + (3 ṡ² + 4 s s̈) p″ + s⃛ p′
//! - ψ̇ = s ψ′, ψ̈ = s² ψ″ + ṡ ψ′
//!
//! so slowing down is itself part of the reference: the controller is asked for the
//! deceleration that the change of rate implies.
//!
//! ## The governor
//! A target rate is taken from two margins, each a ramp from 1 down to `s_min`:
//! - tracking: the error that slowing can help, `e = √(behind² + across²)` with
//!   `behind = max(0, −e_p·t̂)` the lag along the path tangent t̂ and `across` the part
//!   of e_p = p − p_ref off the tangent (being ahead is not slowed for); s falls from 1
//!   at `error_deadband_m` to `s_min` at `max_error_m`;
//! - thrust headroom: with ρ the largest rotor's demanded over available thrust, s
//!   falls from 1 at ρ = 1 − `thrust_headroom` to `s_min` at ρ = 1;
//!
//! and s follows the lower of the two through a critically damped second-order filter
//! (time constant `response_s`) with |ṡ| ≤ `max_rate` and |s̈| ≤ `max_accel`, so ṡ is
//! continuous and p̈ has no steps. Recovering, it aims 1 % past 1 so that it gets there.
//! s is held in [s_min, 1] (ṡ is zeroed at a bound, a step of about 0.04/s in ṡ) and
//! τ integrates the piecewise-linear s exactly, so τ is monotone; it stops at the plan's
//! end.
//!
//! Ideas from: PX4's trajectory time stretch (its smoothed position setpoints advance
//! more slowly while the vehicle lags the setpoint); reference governors (Kolmanovsky,
//! Garone and Di Cairano, "Reference and command governors for systems with
//! constraints", Automatica 2017), which modify the reference so constraints hold; and
//! dynamic time scaling (Hollerbach, "Dynamic scaling of manipulator trajectories",
//! 1984), which slows a planned path in time without changing its geometry until the
//! actuators can follow.

use super::Reference;
use crate::math::{Vec3, Vec4};

/// How far past 1 the governor aims when the tracking asks for full speed.
const RECOVERY_MARGIN: f64 = 0.01;

/// Options of the governor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeScalingParams {
    /// Lowest rate s_min, in (0, 1]. Default 0.2.
    pub s_min: f64,
    /// Tracking error at which s reaches s_min (m). Default 0.1.
    pub max_error_m: f64,
    /// Tracking error below which s is not slowed (m). Default 0.02.
    pub error_deadband_m: f64,
    /// Thrust headroom fraction: slowing starts when the busiest rotor demands more than
    /// 1 − this of its available thrust. Default 0.2.
    pub thrust_headroom: f64,
    /// Time constant with which s follows its target (s). Default 0.25.
    pub response_s: f64,
    /// Largest |ṡ| (1/s). Default 2.
    pub max_rate: f64,
    /// Largest |s̈| (1/s²). Default 20.
    pub max_accel: f64,
}

impl Default for TimeScalingParams {
    fn default() -> Self {
        TimeScalingParams {
            s_min: 0.2,
            max_error_m: 0.1,
            error_deadband_m: 0.02,
            thrust_headroom: 0.2,
            response_s: 0.25,
            max_rate: 2.0,
            max_accel: 20.0,
        }
    }
}

impl TimeScalingParams {
    /// Check the options are meaningful. Returns the offending field name.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let p = self;
        if !(p.s_min.is_finite() && p.s_min > 0.0 && p.s_min <= 1.0) {
            return Err((
                "controller.time_scaling.s_min",
                format!("must be in (0, 1], got {}", p.s_min),
            ));
        }
        if !(p.max_error_m.is_finite() && p.max_error_m > 0.0) {
            return Err((
                "controller.time_scaling.max_error_m",
                format!("must be a finite number > 0, got {}", p.max_error_m),
            ));
        }
        if !(p.error_deadband_m.is_finite()
            && p.error_deadband_m >= 0.0
            && p.error_deadband_m < p.max_error_m)
        {
            return Err((
                "controller.time_scaling.error_deadband_m",
                format!(
                    "must be >= 0 and below max_error_m ({}), got {}",
                    p.max_error_m, p.error_deadband_m
                ),
            ));
        }
        if !(p.thrust_headroom.is_finite() && p.thrust_headroom > 0.0 && p.thrust_headroom < 1.0) {
            return Err((
                "controller.time_scaling.thrust_headroom",
                format!("must be in (0, 1), got {}", p.thrust_headroom),
            ));
        }
        for (field, v) in [
            ("controller.time_scaling.response_s", p.response_s),
            ("controller.time_scaling.max_rate", p.max_rate),
            ("controller.time_scaling.max_accel", p.max_accel),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("must be a finite number > 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// The time scaling at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    /// Trajectory time τ (s).
    pub tau: f64,
    /// Rate s = dτ/dt.
    pub s: f64,
    /// ṡ (1/s).
    pub s_dot: f64,
    /// s̈ (1/s²).
    pub s_ddot: f64,
}

impl Scale {
    /// Real time: τ = t, s = 1.
    pub fn identity(t: f64) -> Self {
        Scale {
            tau: t,
            s: 1.0,
            s_dot: 0.0,
            s_ddot: 0.0,
        }
    }
}

/// What the governor is told at a control update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracking {
    /// e_p = p − p_ref (m).
    pub position_error: Vec3,
    /// The plan's τ-velocity p′(τ), whose direction is the path tangent (any length;
    /// zero when the plan is at rest).
    pub path_tangent: Vec3,
    /// Largest rotor's demanded over available thrust ([`thrust_ratio`]).
    pub thrust_ratio: f64,
}

/// The largest ratio of a rotor's demanded thrust (before clamping, N) to the thrust it
/// can give (N).
#[inline]
pub fn thrust_ratio(demand: &Vec4, available_per_rotor: f64) -> f64 {
    if available_per_rotor.is_nan() || available_per_rotor <= 0.0 {
        return f64::INFINITY;
    }
    demand.max() / available_per_rotor
}

fn ramp(x: f64, lo: f64, hi: f64) -> f64 {
    if x.is_nan() {
        return 1.0;
    }
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

/// The governor: s(t), its derivatives and τ.
#[derive(Clone, Debug)]
pub struct Governor {
    params: TimeScalingParams,
    forced: Option<f64>,
    tau_end: f64,
    now: Scale,
    /// Highest s allowed now (1 but during a re-plan).
    ceiling: f64,
}

impl Governor {
    /// A governor with `params`, starting at τ = 0, s = 1, for a plan ending at `tau_end`.
    pub fn new(params: TimeScalingParams, tau_end: f64) -> Self {
        Governor {
            params,
            forced: None,
            tau_end,
            now: Scale::identity(0.0),
            ceiling: 1.0,
        }
    }

    /// s held at `c` (clamped to (0, 1]) whatever the tracking: τ = c·t.
    pub fn forced(c: f64, tau_end: f64) -> Self {
        let c = if c.is_finite() {
            c.clamp(1e-6, 1.0)
        } else {
            1.0
        };
        Governor {
            params: TimeScalingParams {
                s_min: c,
                ..TimeScalingParams::default()
            },
            forced: Some(c),
            tau_end,
            now: Scale {
                s: c,
                ..Scale::identity(0.0)
            },
            ceiling: 1.0,
        }
    }

    /// The options in use.
    pub fn params(&self) -> &TimeScalingParams {
        &self.params
    }

    /// The current τ, s, ṡ, s̈.
    pub fn scale(&self) -> Scale {
        self.now
    }

    /// Hold s at or below `ceiling` (clamped to [s_min, 1]) from the next update on; 1
    /// lifts it. For a re-plan, whose new reference starts at the vehicle's own velocity
    /// and acceleration written in τ at the present s: a faster s would make the
    /// reference run ahead of the vehicle, a slower one only stretches it.
    pub fn set_ceiling(&mut self, ceiling: f64) {
        self.ceiling = if ceiling.is_nan() {
            1.0
        } else {
            ceiling.clamp(self.params.s_min, 1.0)
        };
    }

    /// The reference is slowed (s < 1).
    pub fn active(&self) -> bool {
        self.now.s < 1.0
    }

    /// τ reached the plan's end.
    pub fn finished(&self) -> bool {
        self.now.tau >= self.tau_end
    }

    /// The rate the tracking asks for, in [s_min, 1].
    pub fn target(&self, input: &Tracking) -> f64 {
        let p = &self.params;
        let e = input.position_error;
        let t = input.path_tangent;
        let tn = t.norm();
        let err = if tn > 1e-9 {
            let along = e.dot(&t) / tn;
            let across = (e - t * (along / tn)).norm();
            let behind = (-along).max(0.0);
            (behind * behind + across * across).sqrt()
        } else {
            e.norm()
        };
        let drop = 1.0 - p.s_min;
        let s_track = 1.0 - drop * ramp(err, p.error_deadband_m, p.max_error_m);
        let s_thrust = 1.0 - drop * ramp(input.thrust_ratio, 1.0 - p.thrust_headroom, 1.0);
        s_track.min(s_thrust).clamp(p.s_min, 1.0)
    }

    /// Advance by `dt` seconds (the control period) towards the rate `input` asks for;
    /// returns the new τ, s, ṡ, s̈. Once τ reaches the plan's end it stays there.
    pub fn update(&mut self, input: &Tracking, dt: f64) -> Scale {
        let p = self.params;
        let old = self.now;
        let (s, s_dot, s_ddot) = match self.forced {
            Some(c) => (c, 0.0, 0.0),
            None => {
                let top = self.ceiling;
                let mut target = self.target(input);
                // aim a little past the top when recovering, so s reaches it (where ṡ
                // stops, at about RECOVERY_MARGIN / response_s) instead of creeping
                // towards it
                if target >= top {
                    target = top + RECOVERY_MARGIN;
                }
                let want_rate = ((target - old.s) / p.response_s).clamp(-p.max_rate, p.max_rate);
                let acc = ((want_rate - old.s_dot) * (4.0 / p.response_s))
                    .clamp(-p.max_accel, p.max_accel);
                let mut rate = (old.s_dot + acc * dt).clamp(-p.max_rate, p.max_rate);
                let mut s = old.s + rate * dt;
                if s >= top {
                    s = top;
                    rate = 0.0;
                } else if s <= p.s_min {
                    s = p.s_min;
                    rate = 0.0;
                }
                (s, rate, (rate - old.s_dot) / dt)
            }
        };
        // s is linear over the step, from old.s to s: the trapezoid is its exact integral
        let tau = (old.tau + 0.5 * (old.s + s) * dt).min(self.tau_end);
        self.now = Scale {
            tau,
            s,
            s_dot,
            s_ddot,
        };
        self.now
    }
}

/// The reference in real time from the plan's τ-derivatives at τ (`r_tau.velocity` is
/// p′(τ), and so on) and the scaling (module docs). s⃛ is taken as zero: the filter's
/// s̈ is piecewise constant.
#[inline]
pub fn scaled_reference(r_tau: &Reference, sc: &Scale) -> Reference {
    let (s, sd, sdd) = (sc.s, sc.s_dot, sc.s_ddot);
    let (p1, p2, p3, p4) = (r_tau.velocity, r_tau.acceleration, r_tau.jerk, r_tau.snap);
    let s2 = s * s;
    Reference {
        position: r_tau.position,
        velocity: p1 * s,
        acceleration: p2 * s2 + p1 * sd,
        jerk: p3 * (s2 * s) + p2 * (3.0 * s * sd) + p1 * sdd,
        snap: p4 * (s2 * s2) + p3 * (6.0 * s2 * sd) + p2 * (3.0 * sd * sd + 4.0 * s * sdd),
        yaw: r_tau.yaw,
        yaw_rate: r_tau.yaw_rate * s,
        yaw_acceleration: r_tau.yaw_acceleration * s2 + r_tau.yaw_rate * sd,
    }
}

/// A quintic in local time t ∈ [0, duration], ascending coefficients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic {
    /// c₀ … c₅.
    pub coeffs: [f64; 6],
    /// Length of the segment (s).
    pub duration: f64,
}

impl Quintic {
    /// Position and its first four derivatives at t.
    pub fn eval(&self, t: f64) -> [f64; 5] {
        let c = &self.coeffs;
        let p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        let v = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])));
        let a = 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]));
        let j = 6.0 * c[3] + t * (24.0 * c[4] + t * 60.0 * c[5]);
        let s = 24.0 * c[4] + t * 120.0 * c[5];
        [p, v, a, j, s]
    }
}

/// The minimum-jerk polynomial (closed form) from position, velocity and acceleration
/// `from` to `to` in time `duration` (> 0), one axis: the quintic that meets the six
/// boundary conditions, which is the minimiser of ∫ p⃛² dt under them.
pub fn min_jerk(from: [f64; 3], to: [f64; 3], duration: f64) -> Quintic {
    let [p0, v0, a0] = from;
    let [p1, v1, a1] = to;
    let t = duration;
    let (t2, t3) = (t * t, t * t * t);
    let dp = p1 - p0;
    let c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t2) / (2.0 * t3);
    let c4 =
        (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t2) / (2.0 * t3 * t);
    let c5 = (12.0 * dp - 6.0 * (v1 + v0) * t + (a1 - a0) * t2) / (2.0 * t3 * t2);
    Quintic {
        coeffs: [p0, v0, 0.5 * a0, c3, c4, c5],
        duration,
    }
}

/// [`min_jerk`] per axis of three-vectors: (position, velocity, acceleration).
pub fn min_jerk_3d(from: [Vec3; 3], to: [Vec3; 3], duration: f64) -> [Quintic; 3] {
    std::array::from_fn(|i| {
        min_jerk(
            [from[0][i], from[1][i], from[2][i]],
            [to[0][i], to[1][i], to[2][i]],
            duration,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// p(τ) and its first four derivatives for ascending coefficients `c`.
    fn poly(c: &[f64], tau: f64) -> [f64; 5] {
        let mut out = [0.0; 5];
        for (d, o) in out.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (k, ck) in c.iter().enumerate().skip(d) {
                let falling: f64 = ((k - d + 1)..=k).map(|j| j as f64).product();
                acc += ck * falling * tau.powi((k - d) as i32);
            }
            *o = acc;
        }
        out
    }

    /// A smooth rate s(t) = s0 + A sin(ωt + φ) and its exact τ(t) = ∫₀ᵗ s.
    #[derive(Clone, Copy, Debug)]
    struct Wave {
        s0: f64,
        amp: f64,
        omega: f64,
        phase: f64,
    }

    impl Wave {
        fn tau(&self, t: f64) -> f64 {
            let w = self;
            w.s0 * t - w.amp / w.omega * ((w.omega * t + w.phase).cos() - w.phase.cos())
        }
        /// (Scale at t, s⃛).
        fn scale(&self, t: f64) -> (Scale, f64) {
            let (sn, cs) = (self.omega * t + self.phase).sin_cos();
            let (a, w) = (self.amp, self.omega);
            (
                Scale {
                    tau: self.tau(t),
                    s: self.s0 + a * sn,
                    s_dot: a * w * cs,
                    s_ddot: -a * w * w * sn,
                },
                -a * w * w * w * cs,
            )
        }
    }

    /// First to fourth derivative of f at t, fourth-order central differences.
    fn differences(f: &dyn Fn(f64) -> f64, t: f64, h: f64) -> [f64; 4] {
        let v = |k: f64| f(t + k * h);
        let d1 = (v(-2.0) - 8.0 * v(-1.0) + 8.0 * v(1.0) - v(2.0)) / (12.0 * h);
        let d2 =
            (-v(2.0) + 16.0 * v(1.0) - 30.0 * v(0.0) + 16.0 * v(-1.0) - v(-2.0)) / (12.0 * h * h);
        let d3 = (-v(3.0) + 8.0 * v(2.0) - 13.0 * v(1.0) + 13.0 * v(-1.0) - 8.0 * v(-2.0)
            + v(-3.0))
            / (8.0 * h * h * h);
        let d4 = (-v(3.0) + 12.0 * v(2.0) - 39.0 * v(1.0) + 56.0 * v(0.0) - 39.0 * v(-1.0)
            + 12.0 * v(-2.0)
            - v(-3.0))
            / (6.0 * h * h * h * h);
        [d1, d2, d3, d4]
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn scaled_derivatives_match_finite_differences(
            coeffs in prop::collection::vec(prop::collection::vec(-1.0f64..1.0, 7), 4),
            s0 in 0.35f64..0.8,
            amp in 0.0f64..0.15,
            omega in 0.3f64..3.0,
            phase in 0.0f64..6.2,
            t in 0.1f64..2.0,
        ) {
            let wave = Wave { s0, amp, omega, phase };
            let (sc, s3) = wave.scale(t);
            let tau = sc.tau;
            let at = |axis: usize| poly(&coeffs[axis], tau);
            let r_tau = Reference {
                position: Vec3::new(at(0)[0], at(1)[0], at(2)[0]),
                velocity: Vec3::new(at(0)[1], at(1)[1], at(2)[1]),
                acceleration: Vec3::new(at(0)[2], at(1)[2], at(2)[2]),
                jerk: Vec3::new(at(0)[3], at(1)[3], at(2)[3]),
                snap: Vec3::new(at(0)[4], at(1)[4], at(2)[4]),
                yaw: at(3)[0],
                yaw_rate: at(3)[1],
                yaw_acceleration: at(3)[2],
            };
            let r = scaled_reference(&r_tau, &sc);
            for (axis, c) in coeffs.iter().enumerate() {
                let f = |tt: f64| poly(c, wave.tau(tt))[0];
                let d = differences(&f, t, 1e-2);
                let (v, a, j, sn, label) = if axis < 3 {
                    (
                        r.velocity[axis],
                        r.acceleration[axis],
                        r.jerk[axis],
                        // the module takes s⃛ as zero; its term is s⃛ p′
                        r.snap[axis] + s3 * r_tau.velocity[axis],
                        "xyz",
                    )
                } else {
                    (r.yaw_rate, r.yaw_acceleration, d[2], d[3], "yaw")
                };
                prop_assert!(close(v, d[0], 1e-6), "{label} {axis} velocity {v} vs {}", d[0]);
                prop_assert!(close(a, d[1], 1e-6), "{label} {axis} acceleration {a} vs {}", d[1]);
                prop_assert!(close(j, d[2], 1e-5), "{label} {axis} jerk {j} vs {}", d[2]);
                prop_assert!(close(sn, d[3], 1e-4), "{label} {axis} snap {sn} vs {}", d[3]);
            }
        }

        #[test]
        fn s_stays_in_bounds_and_tau_is_monotone(
            inputs in prop::collection::vec((0.0f64..0.5, 0.0f64..1.5, -1.0f64..1.0), 1..400),
            s_min in 0.05f64..0.9,
            dt in 0.001f64..0.05,
        ) {
            let params = TimeScalingParams { s_min, ..TimeScalingParams::default() };
            let tau_end = 3.0;
            let mut g = Governor::new(params, tau_end);
            let mut last = g.scale();
            for (err, ratio, dir) in inputs {
                let sc = g.update(
                    &Tracking {
                        position_error: Vec3::new(dir * err, err, 0.0),
                        path_tangent: Vec3::new(1.0, 0.0, 0.0),
                        thrust_ratio: ratio,
                    },
                    dt,
                );
                prop_assert!(sc.s >= s_min && sc.s <= 1.0, "s = {}", sc.s);
                prop_assert!(sc.tau >= last.tau && sc.tau <= tau_end);
                prop_assert!(sc.s_dot.abs() <= params.max_rate);
                // ṡ changes by at most max_accel·dt, except when a bound stops it
                let stopped = sc.s == 1.0 || sc.s == s_min;
                prop_assert!(stopped || (sc.s_dot - last.s_dot).abs() <= params.max_accel * dt * (1.0 + 1e-12));
                // τ grew by the trapezoid of s
                if sc.tau < tau_end {
                    prop_assert!((sc.tau - last.tau - 0.5 * (sc.s + last.s) * dt).abs() < 1e-12);
                }
                last = sc;
            }
        }
    }

    #[test]
    fn forced_constant_rate_gives_tau_c_t() {
        for c in [0.25, 0.5, 0.8, 1.0] {
            let mut g = Governor::forced(c, 100.0);
            let dt = 0.002;
            let bad = Tracking {
                position_error: Vec3::new(-1.0, 2.0, 0.0),
                path_tangent: Vec3::x(),
                thrust_ratio: 3.0,
            };
            for k in 1..=5000 {
                let sc = g.update(&bad, dt);
                let t = k as f64 * dt;
                assert_eq!(sc.s, c);
                assert_eq!((sc.s_dot, sc.s_ddot), (0.0, 0.0));
                assert!(
                    (sc.tau - c * t).abs() < 1e-12 * (1.0 + t),
                    "{c} {t} {}",
                    sc.tau
                );
            }
        }
        // and the reference is the plan slowed: ṗ = c p′, p̈ = c² p″
        let r_tau = Reference {
            velocity: Vec3::new(1.0, 2.0, 3.0),
            acceleration: Vec3::new(-1.0, 0.5, 0.0),
            yaw_rate: 0.4,
            ..Reference::default()
        };
        let sc = Governor::forced(0.5, 1.0).scale();
        let r = scaled_reference(&r_tau, &sc);
        assert_eq!(r.velocity, r_tau.velocity * 0.5);
        assert_eq!(r.acceleration, r_tau.acceleration * 0.25);
        assert_eq!(r.yaw_rate, 0.2);
    }

    fn settle(g: &mut Governor, input: &Tracking, seconds: f64) -> Scale {
        let dt = 0.002;
        let n = (seconds / dt).round() as usize;
        for _ in 0..n {
            g.update(input, dt);
        }
        g.scale()
    }

    #[test]
    fn slows_when_behind_or_near_saturation_and_recovers() {
        let p = TimeScalingParams::default();
        let mut g = Governor::new(p, 1e9);
        let track = |e: Vec3, ratio: f64| Tracking {
            position_error: e,
            path_tangent: Vec3::new(2.0, 0.0, 0.0),
            thrust_ratio: ratio,
        };
        // good tracking: s stays at 1
        assert_eq!(
            settle(&mut g, &track(Vec3::new(-0.01, 0.0, 0.0), 0.5), 2.0).s,
            1.0
        );
        // ahead of the reference along the path: no slowing
        assert_eq!(
            settle(&mut g, &track(Vec3::new(0.5, 0.0, 0.0), 0.5), 2.0).s,
            1.0
        );
        // behind by more than max_error: s falls to s_min
        let behind = settle(&mut g, &track(Vec3::new(-0.3, 0.0, 0.0), 0.5), 3.0);
        assert!((behind.s - p.s_min).abs() < 1e-6, "{behind:?}");
        // back on track: recovers to 1
        let back = settle(&mut g, &track(Vec3::zeros(), 0.5), 3.0);
        assert_eq!(back.s, 1.0);
        assert!(!g.active());
        // half-way into the headroom: half-way down; off the path by half the ramp likewise
        let mid = 1.0 - 0.5 * (1.0 - p.s_min);
        let busy = settle(
            &mut g,
            &track(Vec3::zeros(), 1.0 - 0.5 * p.thrust_headroom),
            4.0,
        );
        assert!((busy.s - mid).abs() < 1e-6, "{busy:?}");
        let e_mid = 0.5 * (p.error_deadband_m + p.max_error_m);
        let off = settle(&mut g, &track(Vec3::new(0.0, e_mid, 0.0), 0.0), 4.0);
        assert!((off.s - mid).abs() < 1e-6, "{off:?}");
    }

    #[test]
    fn a_ceiling_holds_s_down_but_not_the_slowing() {
        let p = TimeScalingParams::default();
        let mut g = Governor::new(p, 1e9);
        let track = |e: f64| Tracking {
            position_error: Vec3::new(-e, 0.0, 0.0),
            path_tangent: Vec3::x(),
            thrust_ratio: 0.0,
        };
        settle(&mut g, &track(0.3), 3.0);
        g.set_ceiling(0.5);
        // good tracking recovers s only to the ceiling
        assert_eq!(settle(&mut g, &track(0.0), 3.0).s, 0.5);
        // bad tracking still slows it to s_min
        assert!((settle(&mut g, &track(0.3), 3.0).s - p.s_min).abs() < 1e-6);
        g.set_ceiling(1.0);
        assert_eq!(settle(&mut g, &track(0.0), 3.0).s, 1.0);
        // a ceiling below s_min is s_min
        g.set_ceiling(0.0);
        assert_eq!(settle(&mut g, &track(0.0), 3.0).s, p.s_min);
    }

    #[test]
    fn tau_stops_at_the_end() {
        let mut g = Governor::new(TimeScalingParams::default(), 0.5);
        let ok = Tracking {
            position_error: Vec3::zeros(),
            path_tangent: Vec3::x(),
            thrust_ratio: 0.0,
        };
        let sc = settle(&mut g, &ok, 1.0);
        assert_eq!(sc.tau, 0.5);
        assert!(g.finished());
    }

    #[test]
    fn min_jerk_meets_both_ends_and_is_optimal() {
        let cases = [
            ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2.0),
            ([0.3, -1.2, 4.0], [-0.7, 0.5, -2.0], 0.8),
            ([5.0, 2.0, 0.0], [5.0, 2.0, 0.0], 3.0),
        ];
        for (from, to, dur) in cases {
            let q = min_jerk(from, to, dur);
            let (a, b) = (q.eval(0.0), q.eval(dur));
            for k in 0..3 {
                assert!((a[k] - from[k]).abs() < 1e-12, "start {k}: {a:?}");
                assert!(
                    (b[k] - to[k]).abs() < 1e-9 * (1.0 + to[k].abs()),
                    "end {k}: {b:?}"
                );
            }
            // a bump t³(T − t)³ keeps all six boundary conditions; adding it only adds
            // jerk: the quintic is the stationary point of ∫ p⃛²
            let jerk_cost = |eps: f64| {
                let n = 2000;
                let h = dur / n as f64;
                (0..n)
                    .map(|i| {
                        let t = (i as f64 + 0.5) * h;
                        // third derivative of t³(T − t)³ = Σ binomial terms, by FD
                        let bump = |x: f64| x.powi(3) * (dur - x).powi(3);
                        let d = 1e-3;
                        let b3 = (bump(t + 2.0 * d) - 2.0 * bump(t + d) + 2.0 * bump(t - d)
                            - bump(t - 2.0 * d))
                            / (2.0 * d * d * d);
                        let j = q.eval(t)[3] + eps * b3;
                        j * j * h
                    })
                    .sum::<f64>()
            };
            let base = jerk_cost(0.0);
            for eps in [1e-3, -1e-3, 0.05, -0.05] {
                assert!(jerk_cost(eps) > base, "{eps}: {} vs {base}", jerk_cost(eps));
            }
        }
        // rest to rest: the classic 10τ³ − 15τ⁴ + 6τ⁵ profile
        let q = min_jerk([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 1.0);
        let want = [0.0, 0.0, 0.0, 10.0, -15.0, 6.0];
        for (c, w) in q.coeffs.iter().zip(want) {
            assert!((c - w).abs() < 1e-12, "{:?}", q.coeffs);
        }
        let q3 = min_jerk_3d(
            [Vec3::new(0.0, 1.0, 2.0), Vec3::zeros(), Vec3::zeros()],
            [Vec3::new(1.0, 1.0, 0.0), Vec3::x(), Vec3::zeros()],
            1.5,
        );
        assert!((q3[2].eval(1.5)[0]).abs() < 1e-12 && (q3[0].eval(1.5)[1] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn thrust_ratio_is_the_busiest_rotor() {
        let d = Vec4::new(0.05, 0.1, 0.02, 0.07);
        assert_eq!(thrust_ratio(&d, 0.2), 0.5);
        assert_eq!(thrust_ratio(&d, 0.0), f64::INFINITY);
    }

    #[test]
    fn validate_names_the_field() {
        let p = TimeScalingParams {
            s_min: 0.0,
            ..TimeScalingParams::default()
        };
        assert_eq!(p.validate().unwrap_err().0, "controller.time_scaling.s_min");
        let p = TimeScalingParams {
            error_deadband_m: 0.5,
            ..TimeScalingParams::default()
        };
        assert_eq!(
            p.validate().unwrap_err().0,
            "controller.time_scaling.error_deadband_m"
        );
        assert!(TimeScalingParams::default().validate().is_ok());
    }
}
