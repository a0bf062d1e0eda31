//! A real flight's twin: the log's own setpoints flown from the log's first state, and
//! the gap between the twin and what really flew.
//!
//! [`twin_of`] turns a log with setpoints (`sp_x, sp_y, sp_z`, optionally `sp_yaw`) into
//! a flight document: the setpoints as a `reference` stream from the first row where the
//! setpoint is not all zero, the log's state in that row as the initial state, and a
//! floor under the vehicle when the log starts with it standing. [`compare_twin`] scores
//! the twin's frames against the log over a window, as docs/REAL.md describes:
//!
//! - **window**: by default from [`WINDOW_AFTER_MOVE_S`] after the setpoint first moves
//!   in x–y while airborne to [`WINDOW_BEFORE_END_S`] before it is last airborne;
//!   airborne is a setpoint above [`AIRBORNE_FRACTION`] of the median height of the
//!   setpoints off the floor.
//! - **sim-vs-real**: every [`SCORE_STEP_S`], the distance between the twin's and the
//!   log's positions at the same time (both linearly interpolated): RMS and max, in total
//!   and per axis.
//! - **lag**: for the real path and the twin alike, the delay d in 0..[`MAX_LAG_S`] (in
//!   steps of [`SCORE_STEP_S`]) that minimises the RMS distance between the path at t and
//!   the setpoint at t − d.
//!
//! Pure: a checked [`Recording`] and frames in, numbers out.

use super::{Recording, RecordingError, Sample, err};
use crate::flight::{FlightDocument, Frame, InitialStateDoc, ReferenceDoc, SetpointsDoc, SimDoc};
use crate::math::Vec3;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A setpoint above this fraction of the typical flying height is airborne.
pub const AIRBORNE_FRACTION: f64 = 0.9;
/// The window starts this long after the setpoint first moves in x–y (s).
pub const WINDOW_AFTER_MOVE_S: f64 = 2.0;
/// The window ends this long before the setpoint is last airborne (s).
pub const WINDOW_BEFORE_END_S: f64 = 1.0;
/// Longest lag searched (s).
pub const MAX_LAG_S: f64 = 1.0;
/// Spacing of the scored instants and of the lags searched (s).
pub const SCORE_STEP_S: f64 = 0.01;
/// A log starts standing when it moves slower than this (m/s) with its setpoint not
/// above it by more than [`STANDING_SETPOINT_M`].
pub const STANDING_SPEED_MPS: f64 = 0.1;
/// See [`STANDING_SPEED_MPS`] (m).
pub const STANDING_SETPOINT_M: f64 = 0.05;

/// A twin ready to fly.
#[derive(Clone, Debug, PartialEq)]
pub struct Twin {
    /// The flight document: the base's vehicle, controller and sim, the log's setpoints
    /// as the reference, the log's state as the initial state.
    pub document: FlightDocument,
    /// The log's time of the twin's t = 0 (the first setpoint).
    pub log_t0: f64,
    /// The scored span, in the twin's time (s).
    pub window: [f64; 2],
    /// Whether the log starts with the vehicle standing (the twin then has a floor).
    pub starts_standing: bool,
}

/// Position errors along one axis or in total.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AxisGap {
    /// RMS (m).
    pub rms_m: f64,
    /// Largest (m).
    pub max_m: f64,
}

/// Per-axis errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AxesGap {
    /// x.
    pub x: AxisGap,
    /// y.
    pub y: AxisGap,
    /// z.
    pub z: AxisGap,
}

/// How far a twin is from the real flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TwinComparison {
    /// The scored span in the twin's time (s from the first setpoint).
    pub window_s: [f64; 2],
    /// Scored instants.
    pub samples: usize,
    /// RMS distance between the twin and the real vehicle (m).
    pub position_rms_m: f64,
    /// Largest distance (m).
    pub position_max_m: f64,
    /// The same per axis.
    pub per_axis: AxesGap,
    /// RMS distance of the real vehicle from its setpoint (m): what a perfect tracker
    /// would predict, the figure a twin must beat.
    pub real_vs_setpoint_rms_m: f64,
    /// RMS distance of the twin from the setpoint (m).
    pub twin_vs_setpoint_rms_m: f64,
    /// The real vehicle's lag behind its setpoint (s).
    pub lag_real_s: f64,
    /// The twin's lag behind the same setpoint (s).
    pub lag_twin_s: f64,
    /// Whether the twin flew the whole log (a twin that crashed or diverged is scored
    /// over what it flew, and says so).
    pub twin_outcome: String,
}

fn setpoint_nonzero(s: &Sample) -> bool {
    s.sp.is_some_and(|(p, _)| p != Vec3::zeros())
}

/// The twin of `log` with `base`'s vehicle, controller and sim. `window` (the twin's
/// time) replaces the default window.
pub fn twin_of(
    log: &Recording,
    base: &FlightDocument,
    window: Option<[f64; 2]>,
) -> Result<Twin, RecordingError> {
    if !log.has_setpoints() {
        return Err(err(
            "sp_x",
            "the log has no setpoints (sp_x, sp_y, sp_z): map the columns that hold what the \
             vehicle's controller was given, e.g. map=sp_x:sp_ctrltarget_x,...",
        ));
    }
    for (field, given) in [
        ("reference", base.reference.is_some()),
        ("waypoints", base.waypoints.is_some()),
        ("plan_id", base.plan_id.is_some()),
    ] {
        if given {
            return Err(err(
                field,
                "a twin flies the log's own setpoints: the base document gives the vehicle, \
                 controller and sim only",
            ));
        }
    }
    let samples = &log.samples;
    let Some(i0) = samples.iter().position(setpoint_nonzero) else {
        return Err(err("sp_x", "every setpoint in the log is zero"));
    };
    let rows = &samples[i0..];
    if rows.len() < 2 {
        return Err(err("sp_x", "the log has fewer than two setpoints to fly"));
    }
    let t0 = rows[0].t;
    let first = &rows[0];
    let mut reference = SetpointsDoc {
        yaw: first.sp.and_then(|(_, y)| y).map(|_| Vec::new()),
        ..SetpointsDoc::default()
    };
    for s in rows {
        let (p, yaw) = s.sp.unwrap_or((Vec3::zeros(), None));
        reference.t.push(s.t - t0);
        reference.position.push([p.x, p.y, p.z]);
        if let Some(y) = reference.yaw.as_mut() {
            y.push(yaw.unwrap_or(0.0));
        }
    }
    let velocity = first.v.unwrap_or_default();
    let sp0 = first.sp.map_or(Vec3::zeros(), |(p, _)| p);
    let standing = velocity.norm() < STANDING_SPEED_MPS && sp0.z <= first.p.z + STANDING_SETPOINT_M;
    let mut sim = base.sim.clone().unwrap_or_default();
    let mut initial = sim.initial_state.clone().unwrap_or_default();
    initial.position = Some([first.p.x, first.p.y, first.p.z]);
    initial.velocity = Some([velocity.x, velocity.y, velocity.z]);
    initial.yaw = None;
    initial.attitude = first.q.or_else(|| first.rpy.map(super::quat_of_rpy));
    if initial.attitude.is_none() {
        initial.yaw = reference.yaw.as_ref().map(|y| y[0]);
    }
    initial.angular_velocity = first.rates;
    sim.initial_state = Some(InitialStateDoc { ..initial });
    if sim.ground.is_none() && standing {
        sim.ground = Some(true);
        sim.ground_height_m = Some(first.p.z);
    }
    if sim.settle_time_s.is_none() {
        sim.settle_time_s = Some(0.0);
    }
    let document = FlightDocument {
        reference: Some(ReferenceDoc::from(reference.clone())),
        sim: Some(SimDoc { ..sim }),
        ..base.clone()
    };
    let window = match window {
        Some(w) => {
            if !(w[0].is_finite() && w[1].is_finite() && w[0] < w[1]) {
                return Err(err(
                    "window",
                    format!("[{}, {}] is not a span: from below to", w[0], w[1]),
                ));
            }
            w
        }
        None => default_window(&reference)?,
    };
    Ok(Twin {
        document,
        log_t0: t0,
        window,
        starts_standing: standing,
    })
}

/// The default scored span of a stream (see the module docs).
fn default_window(s: &SetpointsDoc) -> Result<[f64; 2], RecordingError> {
    let mut heights: Vec<f64> = s
        .position
        .iter()
        .map(|p| p[2])
        .filter(|z| *z > 0.05)
        .collect();
    if heights.is_empty() {
        return Err(err(
            "window",
            "the setpoint never leaves the floor: give a window",
        ));
    }
    heights.sort_by(f64::total_cmp);
    let threshold = AIRBORNE_FRACTION * heights[heights.len() / 2];
    let airborne: Vec<usize> = (0..s.t.len())
        .filter(|&i| s.position[i][2] > threshold)
        .collect();
    let moved = airborne.windows(2).find(|w| {
        let (a, b) = (s.position[w[0]], s.position[w[1]]);
        w[1] == w[0] + 1 && (a[0] != b[0] || a[1] != b[1])
    });
    let (Some(m), Some(&last)) = (moved, airborne.last()) else {
        return Err(err(
            "window",
            "the setpoint never moves in x–y while airborne: give a window",
        ));
    };
    let from = s.t[m[1]] + WINDOW_AFTER_MOVE_S;
    let to = s.t[last] - WINDOW_BEFORE_END_S;
    if from >= to {
        return Err(err(
            "window",
            format!(
                "the default window [{from:.2}, {to:.2}] s is empty (the flight is too short): \
                 give a window"
            ),
        ));
    }
    Ok([from, to])
}

/// A path sampled at increasing times, read by linear interpolation (held at its ends).
struct Path<'a> {
    t: &'a [f64],
    p: &'a [Vec3],
}

impl Path<'_> {
    fn at(&self, t: f64, cursor: &mut usize) -> Vec3 {
        let n = self.t.len();
        if t <= self.t[0] {
            return self.p[0];
        }
        if t >= self.t[n - 1] {
            return self.p[n - 1];
        }
        let mut i = (*cursor).min(n - 2);
        if self.t[i] > t {
            i = self.t.partition_point(|&x| x <= t).saturating_sub(1);
        }
        while self.t[i + 1] < t {
            i += 1;
        }
        *cursor = i;
        let w = (t - self.t[i]) / (self.t[i + 1] - self.t[i]);
        self.p[i] + (self.p[i + 1] - self.p[i]) * w
    }
}

fn rms_against(path: &Path<'_>, other: &Path<'_>, times: &[f64], shift: f64) -> f64 {
    let (mut c1, mut c2) = (0, 0);
    let sum: f64 = times
        .iter()
        .map(|&t| (path.at(t, &mut c1) - other.at(t - shift, &mut c2)).norm_squared())
        .sum();
    (sum / times.len() as f64).sqrt()
}

/// The lag of `path` behind `setpoint` over `times` (s).
fn lag(path: &Path<'_>, setpoint: &Path<'_>, times: &[f64]) -> f64 {
    let steps = (MAX_LAG_S / SCORE_STEP_S).round() as usize;
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..=steps {
        let d = k as f64 * SCORE_STEP_S;
        let e = rms_against(path, setpoint, times, d);
        if e < best.0 {
            best = (e, d);
        }
    }
    best.1
}

/// Score the twin's `frames` against `log` over the twin's window. `outcome` is the
/// twin flight's outcome, reported beside the figures.
pub fn compare_twin(
    log: &Recording,
    twin: &Twin,
    frames: &[Frame],
    outcome: &str,
) -> Result<TwinComparison, RecordingError> {
    if frames.len() < 2 {
        return Err(err("twin", "the twin flew fewer than two frames"));
    }
    let real_t: Vec<f64> = log.samples.iter().map(|s| s.t - twin.log_t0).collect();
    let real_p: Vec<Vec3> = log.samples.iter().map(|s| s.p).collect();
    let sp: Vec<(f64, Vec3)> = log
        .samples
        .iter()
        .filter_map(|s| s.sp.map(|(p, _)| (s.t - twin.log_t0, p)))
        .filter(|(t, _)| *t >= 0.0)
        .collect();
    let sp_t: Vec<f64> = sp.iter().map(|x| x.0).collect();
    let sp_p: Vec<Vec3> = sp.iter().map(|x| x.1).collect();
    let twin_t: Vec<f64> = frames.iter().map(|f| f.t).collect();
    let twin_p: Vec<Vec3> = frames.iter().map(|f| Vec3::from(f.position)).collect();
    let real = Path {
        t: &real_t,
        p: &real_p,
    };
    let setpoint = Path { t: &sp_t, p: &sp_p };
    let sim = Path {
        t: &twin_t,
        p: &twin_p,
    };
    let [from, to] = twin.window;
    let end = to
        .min(twin_t[twin_t.len() - 1])
        .min(real_t[real_t.len() - 1]);
    let start = from.max(0.0);
    if end <= start {
        return Err(err(
            "window",
            format!(
                "[{from:.2}, {to:.2}] s does not overlap both the log and the twin (the twin \
                 flew to {:.2} s)",
                twin_t[twin_t.len() - 1]
            ),
        ));
    }
    let n = ((end - start) / SCORE_STEP_S).floor() as usize + 1;
    let times: Vec<f64> = (0..n).map(|k| start + k as f64 * SCORE_STEP_S).collect();
    let (mut c1, mut c2) = (0, 0);
    let mut sum = [0.0f64; 4];
    let mut max = [0.0f64; 4];
    for &t in &times {
        let d = sim.at(t, &mut c1) - real.at(t, &mut c2);
        let parts = [d.x.abs(), d.y.abs(), d.z.abs(), d.norm()];
        for k in 0..4 {
            sum[k] += parts[k] * parts[k];
            max[k] = max[k].max(parts[k]);
        }
    }
    let rms = sum.map(|s| (s / n as f64).sqrt());
    let axis = |k: usize| AxisGap {
        rms_m: rms[k],
        max_m: max[k],
    };
    Ok(TwinComparison {
        window_s: [start, end],
        samples: n,
        position_rms_m: rms[3],
        position_max_m: max[3],
        per_axis: AxesGap {
            x: axis(0),
            y: axis(1),
            z: axis(2),
        },
        real_vs_setpoint_rms_m: rms_against(&real, &setpoint, &times, 0.0),
        twin_vs_setpoint_rms_m: rms_against(&sim, &setpoint, &times, 0.0),
        lag_real_s: lag(&real, &setpoint, &times),
        lag_twin_s: lag(&sim, &setpoint, &times),
        twin_outcome: outcome.to_string(),
    })
}
