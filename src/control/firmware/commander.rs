//! What the real vehicle is told, as its commander hands it to the controller: a
//! streamed setpoint held until the next one arrives, or the high-level commander's
//! trajectory pieces evaluated as the firmware evaluates them.
//!
//! Time is the commander's: 0 at the stream's first sample (or at `start_trajectory`).
//! Before the first sample nothing has been received; after the last, the last is held.

use super::Setpoint;
use super::trajectory::FirmwareTrajectory;
use crate::math::Vec3;

/// How a stream's sample is read between two arrivals.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Hold {
    /// Each sample is held until the next arrives (the commander's behaviour).
    #[default]
    ZeroOrder,
    /// Positions, velocities, accelerations and yaw interpolated linearly between
    /// samples: what a ground station that sends faster than the log recorded would
    /// approach.
    Linear,
}

/// A setpoint stream: samples at strictly increasing times from 0, each with a position
/// and whatever else the stream carries.
#[derive(Clone, Debug, PartialEq)]
pub struct SetpointStream {
    /// Sample times (s), the first 0, strictly increasing.
    pub t: Vec<f64>,
    /// Positions (m, world).
    pub position: Vec<Vec3>,
    /// Yaw (rad), if streamed.
    pub yaw: Option<Vec<f64>>,
    /// Velocities (m/s), if streamed.
    pub velocity: Option<Vec<Vec3>>,
    /// Accelerations (m/s²), if streamed.
    pub acceleration: Option<Vec<Vec3>>,
    /// How samples are read between arrivals.
    pub hold: Hold,
}

impl SetpointStream {
    /// Time of the last sample (s).
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// The index of the sample in force at `t` (the last one at or before it), found
    /// from `cursor` onwards, as flights ask for times in order; `None` before the first.
    pub fn index_at(&self, t: f64, cursor: &mut usize) -> Option<usize> {
        if self.t.is_empty() || t < self.t[0] {
            return None;
        }
        let mut i = (*cursor).min(self.t.len() - 1);
        if self.t[i] > t {
            // asked for an earlier time: search from the start
            i = self.t.partition_point(|&s| s <= t).saturating_sub(1);
        }
        while i + 1 < self.t.len() && self.t[i + 1] <= t {
            i += 1;
        }
        *cursor = i;
        Some(i)
    }

    /// The setpoint in force at `t`; `None` before the first sample.
    pub fn at(&self, t: f64, cursor: &mut usize) -> Option<Setpoint> {
        let i = self.index_at(t, cursor)?;
        let sample = |j: usize| Setpoint {
            position: self.position[j],
            velocity: self.velocity.as_ref().map(|v| v[j]),
            acceleration: self.acceleration.as_ref().map(|a| a[j]),
            yaw: self.yaw.as_ref().map(|y| y[j]),
        };
        let here = sample(i);
        if self.hold == Hold::ZeroOrder || i + 1 >= self.t.len() {
            return Some(here);
        }
        let next = sample(i + 1);
        let w = (t - self.t[i]) / (self.t[i + 1] - self.t[i]);
        let lerp3 = |a: Vec3, b: Vec3| a + (b - a) * w;
        Some(Setpoint {
            position: lerp3(here.position, next.position),
            velocity: here.velocity.zip(next.velocity).map(|(a, b)| lerp3(a, b)),
            acceleration: here
                .acceleration
                .zip(next.acceleration)
                .map(|(a, b)| lerp3(a, b)),
            yaw: here.yaw.zip(next.yaw).map(|(a, b)| a + (b - a) * w),
        })
    }

    /// Every sample's setpoint, in order.
    pub fn samples(&self) -> impl Iterator<Item = (f64, Setpoint)> + '_ {
        let mut cursor = 0;
        self.t.iter().map(move |&t| {
            let s = self.at(t, &mut cursor).unwrap_or_default();
            (t, s)
        })
    }
}

/// What a flight with a `reference` flies: a stream or trajectory pieces.
#[derive(Clone, Debug, PartialEq)]
pub enum CommanderReference {
    /// A streamed setpoint (cflib's `send_position_setpoint`, Crazyswarm's
    /// `cmdPosition` / `cmdFullState`).
    Stream(SetpointStream),
    /// Trajectory pieces started with `start_trajectory` at t = 0.
    Trajectory(FirmwareTrajectory),
}

impl CommanderReference {
    /// How long the reference runs (s): the last sample's time, or the pieces' stretched
    /// duration.
    pub fn duration(&self) -> f64 {
        match self {
            CommanderReference::Stream(s) => s.duration(),
            CommanderReference::Trajectory(tr) => tr.duration(),
        }
    }

    /// The setpoint at `t` (`None` before a stream's first sample). A trajectory gives
    /// position, velocity, acceleration and yaw, as the high-level commander does.
    pub fn at(&self, t: f64, cursor: &mut usize) -> Option<Setpoint> {
        match self {
            CommanderReference::Stream(s) => s.at(t, cursor),
            CommanderReference::Trajectory(tr) => {
                let s = tr.eval(t.max(0.0));
                Some(Setpoint {
                    position: Vec3::from(s.position),
                    velocity: Some(Vec3::from(s.velocity)),
                    acceleration: Some(Vec3::from(s.acceleration)),
                    yaw: Some(s.yaw),
                })
            }
        }
    }

    /// Where the reference starts, and its yaw there (0 if it carries none).
    pub fn start(&self) -> (Vec3, f64) {
        let s = self.at(0.0, &mut 0).unwrap_or_default();
        (s.position, s.yaw.unwrap_or(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn stream(hold: Hold) -> SetpointStream {
        SetpointStream {
            t: vec![0.0, 0.01, 0.02, 0.05],
            position: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::new(3.0, 0.0, 1.0),
            ],
            yaw: Some(vec![0.0, 0.1, 0.2, 0.3]),
            velocity: None,
            acceleration: None,
            hold,
        }
    }

    #[test]
    fn zero_order_hold_keeps_each_sample_until_the_next() {
        let s = stream(Hold::ZeroOrder);
        let mut c = 0;
        assert_eq!(s.at(-0.001, &mut c), None);
        assert_eq!(s.at(0.0, &mut c).unwrap().position.x, 0.0);
        assert_eq!(s.at(0.0099, &mut c).unwrap().position.x, 0.0);
        assert_eq!(s.at(0.01, &mut c).unwrap().position.x, 1.0);
        assert_eq!(s.at(0.049, &mut c).unwrap().position.x, 2.0);
        let end = s.at(10.0, &mut c).unwrap();
        assert_eq!(end.position, Vec3::new(3.0, 0.0, 1.0));
        assert_eq!(end.yaw, Some(0.3));
        // nothing the stream does not carry is invented
        assert_eq!(end.velocity, None);
        assert_eq!(end.acceleration, None);
        // an earlier time after a later one
        assert_eq!(s.at(0.015, &mut c).unwrap().position.x, 1.0);
    }

    #[test]
    fn linear_hold_interpolates() {
        let s = stream(Hold::Linear);
        let mut c = 0;
        let p = s.at(0.035, &mut c).unwrap();
        assert!((p.position.x - 2.5).abs() < 1e-12);
        assert!((p.position.z - 0.5).abs() < 1e-12);
        assert!((p.yaw.unwrap() - 0.25).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn the_sample_in_force_is_the_last_at_or_before(
            gaps in prop::collection::vec(1e-4f64..0.1, 1..50),
            probes in prop::collection::vec(-0.1f64..6.0, 1..40),
        ) {
            let mut t = vec![0.0];
            for g in &gaps {
                let last = *t.last().unwrap();
                t.push(last + g);
            }
            let position = (0..t.len()).map(|i| Vec3::new(i as f64, 0.0, 0.0)).collect();
            let s = SetpointStream {
                t: t.clone(),
                position,
                yaw: None,
                velocity: None,
                acceleration: None,
                hold: Hold::ZeroOrder,
            };
            let mut c = 0;
            for &p in &probes {
                let want = t.iter().rposition(|&x| x <= p);
                let got = s.at(p, &mut c).map(|sp| sp.position.x as usize);
                prop_assert_eq!(got, want);
            }
        }
    }
}
