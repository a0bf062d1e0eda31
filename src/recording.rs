//! Recorded flights: a real vehicle's log (CSV or JSON columns) read against the plan it
//! flew, aligned in time, and turned into the frames and the report a simulated flight
//! of that plan has, so both read alike and compare side by side.
//!
//! Pure like `flight`: text and numbers in, frames and a report out.

use crate::flight::{FlightReport, Frame};
use crate::math::Vec3;
use crate::planner::Plan;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::BTreeMap;

/// Most samples of one recording (10 minutes at 1 kHz).
pub const MAX_SAMPLES: usize = 600_000;
/// Longest recording (s).
pub const MAX_DURATION_S: f64 = 600.0;
/// Highest mean sample rate (Hz), with 1 % slack for clock jitter.
pub const MAX_RATE_HZ: f64 = 1000.0;
/// How close every kept waypoint must be passed for the report's `tracked` (m).
pub const WAYPOINT_TOLERANCE_M: f64 = 0.1;

/// How the log's time is matched to the plan's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Align {
    /// The log's `t` is trajectory time (default).
    #[default]
    None,
    /// Find the offset that best matches the plan (a log that starts before take-off).
    Auto,
}

/// What is wrong with a recording, naming the column and the row.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct RecordingError {
    /// The column or cell (`t`, `columns.x`, `rows[17].t`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn err(field: impl Into<String>, message: impl Into<String>) -> RecordingError {
    RecordingError {
        field: field.into(),
        message: message.into(),
    }
}

/// Named columns of numbers, all of one length.
pub type Columns = BTreeMap<String, Vec<f64>>;

/// Reads a CSV log: a header row naming the columns, then one row of numbers per sample
/// (an empty line ends nothing and is skipped). Columns quadflight does not use are read
/// and ignored, so its own telemetry CSV is accepted as it is.
pub fn parse_csv(text: &str) -> Result<Columns, RecordingError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(err(
            "body",
            "the CSV is empty; a header row naming the columns comes first",
        ));
    };
    let names: Vec<String> = header.split(',').map(|h| h.trim().to_string()).collect();
    // only the columns a recording uses are read (a telemetry CSV has dozens)
    let used: Vec<bool> = names
        .iter()
        .map(|n| USED_COLUMNS.contains(&n.as_str()))
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for (row, (_, line)) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != names.len() {
            return Err(err(
                format!("rows[{row}]"),
                format!(
                    "has {} cells, the header names {}",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        for (k, c) in cells.iter().enumerate().filter(|(k, _)| used[*k]) {
            let v: f64 = c.trim().parse().map_err(|_| {
                err(
                    format!("rows[{row}].{}", names[k]),
                    format!("{:?} is not a number", c.trim()),
                )
            })?;
            cols[k].push(v);
        }
        if row >= MAX_SAMPLES {
            return Err(err("rows", format!("more than {MAX_SAMPLES} rows")));
        }
    }
    Ok(names
        .into_iter()
        .zip(cols)
        .zip(used)
        .filter_map(|(c, u)| u.then_some(c))
        .collect())
}

/// The columns a recording reads; others are ignored.
pub const USED_COLUMNS: &[&str] = &[
    "t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "qx", "qy", "qz", "qw", "roll",
    "pitch", "yaw", "p", "q", "r", "w1", "w2", "w3", "w4",
];

/// One recorded sample.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sample {
    t: f64,
    p: Vec3,
    v: Option<Vec3>,
    a: Option<Vec3>,
    /// `[x, y, z, w]`.
    q: Option<[f64; 4]>,
    rpy: Option<[f64; 3]>,
    rates: Option<[f64; 3]>,
    rotors: Option<[f64; 4]>,
}

/// A recording, checked: times strictly increasing, every value finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    samples: Vec<Sample>,
}

fn group<const N: usize>(cols: &Columns, names: [&str; N], row: usize) -> Option<[f64; N]> {
    if names.iter().all(|n| cols.contains_key(*n)) {
        Some(names.map(|n| cols[n][row]))
    } else {
        None
    }
}

impl Recording {
    /// Checks columns (`t`, `x`, `y`, `z` at least; `vx, vy, vz`, `ax, ay, az`, `qw, qx,
    /// qy, qz` or `roll, pitch, yaw`, `p, q, r` and `w1`..`w4` when present) and builds
    /// the recording. `prefix` starts the field names of errors (`columns.` for JSON,
    /// `rows` for CSV).
    pub fn new(cols: &Columns, csv: bool) -> Result<Recording, RecordingError> {
        let name = |c: &str, row: Option<usize>| match (csv, row) {
            (true, Some(r)) => format!("rows[{r}].{c}"),
            (true, None) => c.to_string(),
            (false, Some(r)) => format!("columns.{c}[{r}]"),
            (false, None) => format!("columns.{c}"),
        };
        for c in ["t", "x", "y", "z"] {
            if !cols.contains_key(c) {
                return Err(err(
                    name(c, None),
                    "is required: a recording has t, x, y and z at least",
                ));
            }
        }
        let n = cols["t"].len();
        for (c, v) in cols {
            if v.len() != n {
                return Err(err(
                    name(c, None),
                    format!("has {} values, t has {n}", v.len()),
                ));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(err(name(c, Some(i)), "is not a finite number"));
            }
        }
        if n < 2 {
            return Err(err(name("t", None), "a recording needs at least 2 samples"));
        }
        if n > MAX_SAMPLES {
            return Err(err(
                name("t", None),
                format!("more than {MAX_SAMPLES} samples"),
            ));
        }
        let t = &cols["t"];
        if let Some(i) = (1..n).find(|&i| t[i] <= t[i - 1]) {
            return Err(err(
                name("t", Some(i)),
                format!(
                    "times must increase: {} follows {}{}",
                    t[i],
                    t[i - 1],
                    if t[i] == t[i - 1] {
                        " (a duplicate)"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let span = t[n - 1] - t[0];
        if span > MAX_DURATION_S {
            return Err(err(
                name("t", None),
                format!("the recording spans {span:.1} s, more than {MAX_DURATION_S} s"),
            ));
        }
        if (n - 1) as f64 / span > MAX_RATE_HZ * 1.01 {
            return Err(err(
                name("t", None),
                format!(
                    "{n} samples in {span:.3} s is more than {MAX_RATE_HZ} Hz; downsample the log"
                ),
            ));
        }
        let samples = (0..n)
            .map(|i| Sample {
                t: t[i],
                p: Vec3::new(cols["x"][i], cols["y"][i], cols["z"][i]),
                v: group(cols, ["vx", "vy", "vz"], i).map(Vec3::from),
                a: group(cols, ["ax", "ay", "az"], i).map(Vec3::from),
                q: group(cols, ["qx", "qy", "qz", "qw"], i),
                rpy: group(cols, ["roll", "pitch", "yaw"], i),
                rates: group(cols, ["p", "q", "r"], i),
                rotors: group(cols, ["w1", "w2", "w3", "w4"], i),
            })
            .collect();
        Ok(Recording { samples })
    }

    /// The offset (s) to subtract from the log's time to get trajectory time that best
    /// matches `plan` (smallest RMS distance to the reference over the trajectory): a
    /// coarse scan over every start the log allows, then a refinement to a tenth of
    /// the sampling interval.
    pub fn auto_offset(&self, plan: &Plan) -> f64 {
        let s = &self.samples;
        let duration = plan.trajectory.duration();
        let (first, last) = (s[0].t, s[s.len() - 1].t);
        let hi = (last - duration).max(first);
        // at most 2 000 samples for the scan
        let stride = (s.len() / 2000).max(1);
        let cost = |offset: f64, stride: usize| -> f64 {
            let mut sum = 0.0;
            let mut n = 0usize;
            let mut seg = 0;
            for x in s.iter().step_by(stride) {
                let tau = x.t - offset;
                if (0.0..=duration).contains(&tau) {
                    let r = plan.trajectory.eval_from(tau, &mut seg).position;
                    sum += (x.p - r).norm_squared();
                    n += 1;
                }
            }
            if n == 0 {
                f64::INFINITY
            } else {
                sum / n as f64
            }
        };
        let dt = (last - first) / (s.len() - 1) as f64;
        let steps = (((hi - first) / dt.max(1e-3)).ceil() as usize).clamp(1, 2000);
        let step = (hi - first) / steps as f64;
        let mut best = (f64::INFINITY, first);
        for k in 0..=steps {
            let o = first + step * k as f64;
            let c = cost(o, stride);
            if c < best.0 {
                best = (c, o);
            }
        }
        // golden-section search around the best scanned start, on every sample
        let (mut a, mut b) = ((best.1 - step).max(first), (best.1 + step).min(hi));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        while b - a > dt / 10.0 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if cost(c, 1) <= cost(d, 1) {
                b = d;
            } else {
                a = c;
            }
        }
        let o = 0.5 * (a + b);
        if cost(o, 1) <= best.0 { o } else { best.1 }
    }

    /// The frames and report of this recording flown against `plan`, its time shifted
    /// by `offset` (trajectory time = log time − offset). Samples before the trajectory
    /// starts are left out. The log must cover the whole trajectory.
    pub fn replay(
        &self,
        plan: &Plan,
        offset: f64,
    ) -> Result<(Vec<Frame>, FlightReport), RecordingError> {
        let duration = plan.trajectory.duration();
        let s: Vec<Sample> = self
            .samples
            .iter()
            .filter(|x| x.t - offset >= 0.0)
            .map(|x| Sample {
                t: x.t - offset,
                ..*x
            })
            .collect();
        let end = s.last().map_or(f64::NEG_INFINITY, |x| x.t);
        if s.len() < 2 || end < duration - 1e-9 {
            return Err(err(
                "t",
                format!(
                    "the recording ends at trajectory time {end:.3} s, before the plan's end at \
                     {duration:.3} s: a log shorter than the plan"
                ),
            ));
        }
        let n = s.len();
        // derivatives by differences where the log has none
        let diff = |i: usize, f: &dyn Fn(&Sample) -> Vec3| -> Vec3 {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (f(&s[b]) - f(&s[a])) / (s[b].t - s[a].t)
        };
        let vel: Vec<Vec3> = (0..n)
            .map(|i| s[i].v.unwrap_or_else(|| diff(i, &|x| x.p)))
            .collect();
        let acc: Vec<Vec3> = (0..n)
            .map(|i| {
                s[i].a.unwrap_or_else(|| {
                    let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                    (vel[b] - vel[a]) / (s[b].t - s[a].t)
                })
            })
            .collect();
        let mut frames = Vec::with_capacity(n);
        let mut seg = 0;
        let (mut err2, mut err_max, mut max_speed, mut min_cos_tilt) =
            (0.0, 0.0f64, 0.0f64, 1.0f64);
        let mut distance = 0.0;
        for i in 0..n {
            let x = &s[i];
            let r = plan.trajectory.eval_from(x.t, &mut seg);
            let q =
                x.q.unwrap_or_else(|| x.rpy.map_or([0.0, 0.0, 0.0, 1.0], quat_of_rpy));
            let rpy = x.rpy.unwrap_or_else(|| rpy_of_quat(q));
            let e = (x.p - r.position).norm();
            err2 += e * e;
            err_max = err_max.max(e);
            max_speed = max_speed.max(vel[i].norm());
            min_cos_tilt = min_cos_tilt.min(1.0 - 2.0 * (q[0] * q[0] + q[1] * q[1]));
            if i > 0 && x.t <= duration + 1e-12 {
                distance += (x.p - s[i - 1].p).norm();
            }
            let frame = json!({
                "t": x.t,
                "position": [x.p.x, x.p.y, x.p.z],
                "velocity": [vel[i].x, vel[i].y, vel[i].z],
                "acceleration": [acc[i].x, acc[i].y, acc[i].z],
                "orientation": q,
                "euler": rpy,
                "angular_velocity": x.rates.unwrap_or([0.0; 3]),
                "desired": {
                    "position": [r.position.x, r.position.y, r.position.z],
                    "velocity": [r.velocity.x, r.velocity.y, r.velocity.z],
                    "acceleration": [r.acceleration.x, r.acceleration.y, r.acceleration.z],
                    "yaw": r.yaw,
                },
                "rotor_speeds": x.rotors.unwrap_or([0.0; 4]),
                "thrust": 0.0,
                "saturated": false,
            });
            frames.push(
                serde_json::from_value::<Frame>(frame)
                    .map_err(|e| err("t", format!("sample {i} cannot be a frame: {e}")))?,
            );
        }
        // the closest approach to each kept waypoint, between its neighbours' times
        let starts = plan.trajectory.segment_starts();
        let times: Vec<f64> = starts
            .iter()
            .copied()
            .chain(std::iter::once(duration))
            .collect();
        let wps = &plan.waypoints;
        let miss: Vec<f64> = (0..wps.len())
            .map(|j| {
                let lo = times.get(j.wrapping_sub(1)).copied().unwrap_or(0.0);
                let hi = if j + 1 >= wps.len() {
                    f64::INFINITY
                } else {
                    times.get(j + 1).copied().unwrap_or(duration)
                };
                s.iter()
                    .filter(|x| (lo..=hi).contains(&x.t))
                    .map(|x| (x.p - wps[j].position).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let last_wp = wps.last().map_or(Vec3::zeros(), |w| w.position);
        let final_err = (s[n - 1].p - last_wp).norm();
        let miss_max = miss
            .iter()
            .map(|m| if m.is_finite() { *m } else { final_err })
            .fold(0.0, f64::max);
        let f = &plan.feasibility;
        let report = json!({
            "outcome": "completed",
            "tracked": miss_max <= WAYPOINT_TOLERANCE_M,
            "distance_flown_m": distance,
            "planned_distance_m": plan.planned_distance_m,
            "flight_time_s": duration,
            "average_speed_mps": if duration > 0.0 { distance / duration } else { 0.0 },
            "position_rms_error_m": (err2 / n as f64).sqrt(),
            "position_max_error_m": err_max,
            "waypoint_max_miss_m": miss_max,
            "final_position_error_m": final_err,
            "saturated_fraction": 0.0,
            "envelope_excess_m": plan.envelope.excess_m,
            "sim_time_s": s[n - 1].t,
            "trajectory_duration_s": duration,
            "physics_steps": 0,
            "control_steps": 0,
            "saturated_steps": 0,
            "frames": n,
            "waypoints_kept": wps.len(),
            "max_speed_mps": max_speed,
            "max_tilt_deg": min_cos_tilt.clamp(-1.0, 1.0).acos().to_degrees(),
            "peak_thrust_n": 0.0,
            "planned_peak_thrust_n": f.peak_thrust_n,
            "plan_feasible": f.feasible,
            "collided": false,
            "collision": null,
            "min_clearance_m": null,
            "stopped_at_goal": final_err <= 0.05 && vel[n - 1].norm() < 0.1,
        });
        let report: FlightReport = serde_json::from_value(report)
            .map_err(|e| err("t", format!("the report cannot be built: {e}")))?;
        Ok((frames, report))
    }
}

/// `[x, y, z, w]` of roll, pitch, yaw (Z-Y-X).
fn quat_of_rpy([r, p, y]: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (0.5 * r).sin_cos();
    let (sp, cp) = (0.5 * p).sin_cos();
    let (sy, cy) = (0.5 * y).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

/// Roll, pitch, yaw (Z-Y-X) of `[x, y, z, w]`.
fn rpy_of_quat([x, y, z, w]: [f64; 4]) -> [f64; 3] {
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::{Caps, FlightDocument, fly, frames_to_csv, plan_flight};

    fn flown() -> (Plan, Vec<Frame>, FlightReport) {
        let doc: FlightDocument = serde_json::from_value(json!({
            "waypoints": [[0, 0, 1], [2, 0, 1], [2, 2, 1.5], [0, 2, 1]],
            "sim": {"telemetry_rate_hz": 200, "settle_time_s": 1}
        }))
        .unwrap();
        let spec = doc.to_spec(&Caps::default()).unwrap();
        let plan = plan_flight(&spec).unwrap();
        let mut frames = Vec::new();
        let report = fly(&spec, &plan, &mut frames).unwrap();
        (plan, frames, report)
    }

    #[test]
    fn a_simulated_flights_own_csv_reads_back_as_the_same_flight() {
        let (plan, frames, sim) = flown();
        let cols = parse_csv(&frames_to_csv(&frames)).unwrap();
        let rec = Recording::new(&cols, true).unwrap();
        let (back, report) = rec.replay(&plan, 0.0).unwrap();
        assert_eq!(back.len(), frames.len());
        // the same metrics, within what 200 Hz samples of a 1 kHz flight can resolve
        let close = |a: f64, b: f64, tol: f64, what: &str| {
            assert!((a - b).abs() <= tol, "{what}: recorded {a}, simulated {b}");
        };
        close(
            report.distance_flown_m,
            sim.distance_flown_m,
            2e-3,
            "distance",
        );
        close(
            report.position_rms_error_m,
            sim.position_rms_error_m,
            1e-3,
            "rms",
        );
        close(
            report.position_max_error_m,
            sim.position_max_error_m,
            1e-3,
            "max",
        );
        close(
            report.waypoint_max_miss_m,
            sim.waypoint_max_miss_m,
            5e-3,
            "miss",
        );
        close(
            report.final_position_error_m,
            sim.final_position_error_m,
            1e-9,
            "final",
        );
        close(report.max_tilt_deg, sim.max_tilt_deg, 0.5, "tilt");
        assert_eq!(report.tracked, sim.tracked);
        assert_eq!(report.flight_time_s, sim.flight_time_s);
    }

    #[test]
    fn a_known_offset_is_found_to_within_one_sample() {
        let (plan, frames, _) = flown();
        let offset = 3.217;
        // the log starts 2 s before take-off, at rest on the first waypoint
        let dt = 0.005;
        let mut cols: Columns = ["t", "x", "y", "z"]
            .iter()
            .map(|c| (c.to_string(), Vec::new()))
            .collect();
        let mut push = |t: f64, p: [f64; 3]| {
            cols.get_mut("t").unwrap().push(t);
            cols.get_mut("x").unwrap().push(p[0]);
            cols.get_mut("y").unwrap().push(p[1]);
            cols.get_mut("z").unwrap().push(p[2]);
        };
        let before = (2.0 / dt) as usize;
        for k in 0..before {
            push(offset - 2.0 + k as f64 * dt, frames[0].position);
        }
        for f in &frames {
            push(offset + f.t, f.position);
        }
        let rec = Recording::new(&cols, false).unwrap();
        let found = rec.auto_offset(&plan);
        assert!((found - offset).abs() <= dt, "found {found}, want {offset}");
        let (_, report) = rec.replay(&plan, found).unwrap();
        assert!(report.position_rms_error_m < 0.02, "{report:?}");
    }

    #[test]
    fn bad_recordings_name_the_column_and_the_row() {
        let e = parse_csv("t,x,y,z\n0,0,0,1\n0.1,0,zero,1\n").unwrap_err();
        assert_eq!(e.field, "rows[1].y");
        let cols = parse_csv("t,x,y\n0,0,0\n0.1,0,0\n").unwrap();
        assert_eq!(Recording::new(&cols, true).unwrap_err().field, "z");
        let cols = parse_csv("t,x,y,z\n0,0,0,1\n0.1,0,0,1\n0.1,0,0,1\n").unwrap();
        let e = Recording::new(&cols, true).unwrap_err();
        assert_eq!(e.field, "rows[2].t");
        assert!(e.message.contains("duplicate"), "{e}");
        let cols: Columns = [
            ("t".to_string(), vec![0.0, 0.1]),
            ("x".to_string(), vec![0.0, f64::NAN]),
            ("y".to_string(), vec![0.0, 0.0]),
            ("z".to_string(), vec![1.0, 1.0]),
        ]
        .into_iter()
        .collect();
        assert_eq!(
            Recording::new(&cols, false).unwrap_err().field,
            "columns.x[1]"
        );
        let (plan, frames, _) = flown();
        let short: Vec<Frame> = frames.iter().take(frames.len() / 3).cloned().collect();
        let rec = Recording::new(&parse_csv(&frames_to_csv(&short)).unwrap(), true).unwrap();
        let e = rec.replay(&plan, 0.0).unwrap_err();
        assert!(e.message.contains("shorter than the plan"), "{e}");
    }

    #[test]
    fn euler_angles_and_quaternions_agree() {
        for rpy in [[0.1, -0.2, 0.3], [0.0, 0.0, 2.5], [-0.4, 0.3, -1.0]] {
            let back = rpy_of_quat(quat_of_rpy(rpy));
            for k in 0..3 {
                assert!((back[k] - rpy[k]).abs() < 1e-12, "{rpy:?} -> {back:?}");
            }
        }
    }
}
