//! Re-planning the rest of a segment: when the vehicle is further from the reference
//! than a threshold, the reference for the rest of the current segment is replaced by
//! the minimum-jerk quintic (per axis, closed form:
//! [`min_jerk`](super::time_scaling::min_jerk)) from where the vehicle is, with its
//! velocity and acceleration, to the plan's next waypoint, meeting the plan there with
//! the plan's own velocity and acceleration.
//!
//! So the reference starts at the vehicle's state (the position error is zero at the
//! switch, and the controller is not asked to close a large error at once) and rejoins
//! the plan at the waypoint continuous in position, velocity and acceleration (jerk and
//! snap may step there). The quintic is written in the plan's trajectory time τ, so it
//! is read through the time scaling like the plan is: with τ̇ = s the vehicle's velocity
//! v and acceleration a are p′ = v / s and p″ = (a − ṡ p′) / s² in τ
//! ([`tau_derivatives`]).
//!
//! Yaw is left to the plan.

use super::Reference;
use super::time_scaling::{Quintic, Scale, min_jerk_3d};
use crate::math::Vec3;

/// Options of the re-planning stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplanParams {
    /// Position error ‖p − p_ref‖ above which the rest of the segment is re-planned (m).
    /// Default 0.15, above the time scaling's default `max_error_m` (0.1), so that with
    /// both on the governor slows first and re-planning is the second stage.
    pub error_threshold_m: f64,
    /// Least real time between two re-plans (s): a re-plan resets the error, and one that
    /// comes back at once shows the vehicle cannot follow any reference. Default 0.5.
    pub min_interval_s: f64,
    /// Least trajectory time left in the segment for a re-plan (s): a quintic over a
    /// shorter time would ask for violent accelerations; the next segment gets its
    /// chance instead. Default 0.3.
    pub min_remaining_s: f64,
}

impl Default for ReplanParams {
    fn default() -> Self {
        ReplanParams {
            error_threshold_m: 0.15,
            min_interval_s: 0.5,
            min_remaining_s: 0.3,
        }
    }
}

impl ReplanParams {
    /// Check the options are meaningful. Returns the offending field name.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (field, v) in [
            (
                "controller.replan.error_threshold_m",
                self.error_threshold_m,
            ),
            ("controller.replan.min_interval_s", self.min_interval_s),
            ("controller.replan.min_remaining_s", self.min_remaining_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("must be a finite number > 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// The vehicle's velocity `v` and acceleration `a` (real time) as derivatives in the
/// trajectory time τ under the scaling `sc`: p′ = v / s, p″ = (a − ṡ p′) / s² (the
/// inverse of [`scaled_reference`](super::time_scaling::scaled_reference)'s first two).
#[inline]
pub fn tau_derivatives(v: &Vec3, a: &Vec3, sc: &Scale) -> (Vec3, Vec3) {
    let p1 = v / sc.s;
    let p2 = (a - p1 * sc.s_dot) / (sc.s * sc.s);
    (p1, p2)
}

/// The reference of the rest of one segment, replaced: a quintic per axis over
/// τ ∈ [start, end].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Replacement {
    /// Trajectory time at which it starts (s).
    pub start: f64,
    /// Trajectory time of the waypoint where it rejoins the plan (s).
    pub end: f64,
    /// x, y, z in local time τ − start.
    pub axes: [Quintic; 3],
}

impl Replacement {
    /// From position, τ-velocity and τ-acceleration `from` at τ = `start` to `to` at
    /// τ = `end` (> start).
    pub fn new(start: f64, end: f64, from: [Vec3; 3], to: [Vec3; 3]) -> Self {
        Replacement {
            start,
            end,
            axes: min_jerk_3d(from, to, end - start),
        }
    }

    /// Whether it, rather than the plan, gives the reference at τ.
    #[inline]
    pub fn covers(&self, tau: f64) -> bool {
        tau < self.end
    }

    /// Position and its four τ-derivatives at τ, per axis: `[p, p′, p″, p‴, p⁗]`.
    pub fn eval(&self, tau: f64) -> [Vec3; 5] {
        let t = (tau - self.start).clamp(0.0, self.axes[0].duration);
        let e = self.axes.map(|q| q.eval(t));
        std::array::from_fn(|d| Vec3::new(e[0][d], e[1][d], e[2][d]))
    }

    /// `r_tau` (the plan's reference in τ at τ) with its position and derivatives
    /// replaced by the quintic's; yaw stays the plan's.
    pub fn apply(&self, r_tau: &Reference, tau: f64) -> Reference {
        let [p, v, a, j, s] = self.eval(tau);
        Reference {
            position: p,
            velocity: v,
            acceleration: a,
            jerk: j,
            snap: s,
            ..*r_tau
        }
    }
}

/// Decides, at each control update, whether to re-plan, and holds the replacement.
#[derive(Clone, Debug)]
pub struct Replanner {
    params: ReplanParams,
    active: Option<Replacement>,
    last_t: f64,
    count: u64,
}

impl Replanner {
    /// A re-planner with `params` that has not re-planned yet.
    pub fn new(params: ReplanParams) -> Self {
        Replanner {
            params,
            active: None,
            last_t: f64::NEG_INFINITY,
            count: 0,
        }
    }

    /// The options in use.
    pub fn params(&self) -> &ReplanParams {
        &self.params
    }

    /// How many times it re-planned.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The replacement in force at τ, if any (one that ended is dropped).
    #[inline]
    pub fn current(&mut self, tau: f64) -> Option<&Replacement> {
        if self.active.is_some_and(|r| !r.covers(tau)) {
            self.active = None;
        }
        self.active.as_ref()
    }

    /// Whether a re-plan is due at real time `t`, trajectory time `tau`, with position
    /// error `error_m` and the current segment ending at τ = `segment_end`.
    #[inline]
    pub fn due(&self, t: f64, tau: f64, error_m: f64, segment_end: f64) -> bool {
        let p = &self.params;
        error_m > p.error_threshold_m
            && t - self.last_t >= p.min_interval_s
            && segment_end - tau >= p.min_remaining_s
    }

    /// Re-plan at real time `t`: `r` from then on, until its end.
    pub fn replace(&mut self, t: f64, r: Replacement) {
        self.active = Some(r);
        self.last_t = t;
        self.count += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::time_scaling::scaled_reference;

    #[test]
    fn tau_derivatives_invert_the_scaling() {
        let sc = Scale {
            tau: 1.0,
            s: 0.6,
            s_dot: -0.4,
            s_ddot: 3.0,
        };
        let (v, a) = (Vec3::new(0.3, -1.2, 0.5), Vec3::new(2.0, 0.1, -0.7));
        let (p1, p2) = tau_derivatives(&v, &a, &sc);
        let r = scaled_reference(
            &Reference {
                velocity: p1,
                acceleration: p2,
                ..Reference::default()
            },
            &sc,
        );
        assert!((r.velocity - v).norm() < 1e-12 && (r.acceleration - a).norm() < 1e-12);
        // without scaling, the same bits
        let (p1, p2) = tau_derivatives(&v, &a, &Scale::identity(2.0));
        assert_eq!((p1, p2), (v, a));
    }

    #[test]
    fn a_replacement_starts_at_the_state_and_ends_at_the_target() {
        let from = [
            Vec3::new(0.2, 0.1, 1.0),
            Vec3::new(1.0, -0.5, 0.0),
            Vec3::new(0.0, 2.0, -1.0),
        ];
        let to = [
            Vec3::new(1.5, 0.0, 1.0),
            Vec3::new(0.5, 0.5, 0.0),
            Vec3::zeros(),
        ];
        let r = Replacement::new(2.0, 3.1, from, to);
        let a = r.eval(2.0);
        let b = r.eval(3.1);
        for d in 0..3 {
            assert!((a[d] - from[d]).norm() < 1e-12, "start {d}");
            assert!((b[d] - to[d]).norm() < 1e-9, "end {d}");
        }
        assert!(r.covers(3.0) && !r.covers(3.1));
        let plan = Reference {
            yaw: 0.7,
            yaw_rate: 0.1,
            ..Reference::default()
        };
        let out = r.apply(&plan, 2.0);
        assert_eq!((out.position, out.yaw, out.yaw_rate), (from[0], 0.7, 0.1));
    }

    #[test]
    fn due_only_past_the_threshold_after_the_interval_with_time_left() {
        let p = ReplanParams::default();
        let mut rp = Replanner::new(p);
        assert!(!rp.due(1.0, 1.0, 0.1, 2.0), "under the threshold");
        assert!(rp.due(1.0, 1.0, 0.2, 2.0));
        assert!(
            !rp.due(1.0, 1.9, 0.2, 2.0),
            "too little of the segment left"
        );
        rp.replace(
            1.0,
            Replacement::new(
                1.0,
                2.0,
                [Vec3::zeros(); 3],
                [Vec3::x(), Vec3::zeros(), Vec3::zeros()],
            ),
        );
        assert_eq!(rp.count(), 1);
        assert!(!rp.due(1.2, 1.2, 0.5, 3.0), "within the interval");
        assert!(rp.due(1.5, 1.5, 0.5, 3.0));
        assert!(rp.current(1.5).is_some());
        assert!(rp.current(2.0).is_none());
    }

    #[test]
    fn validate_names_the_field() {
        let p = ReplanParams {
            min_interval_s: 0.0,
            ..ReplanParams::default()
        };
        assert_eq!(
            p.validate().unwrap_err().0,
            "controller.replan.min_interval_s"
        );
        assert!(ReplanParams::default().validate().is_ok());
    }
}
