//! The `sim` section: rates, limits, bounds, sensor noise, wind and the initial state,
//! and their checks into [`SimSettings`].

use super::error::SpecError;
use super::limits::{Caps, MAX_YAW_RAD, MIN_REALTIME_FACTOR, finite_in, steps_per, vec3_in};
use super::schema;
use crate::math::Vec3;
use crate::sim::{Bounds, Gust, Limits, NoiseSpec, Turbulence, WindSpec};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Simulation options. All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SimDoc {
    /// RK4 physics rate (Hz). Default 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 50.0, maximum = 20000.0)]
    pub physics_rate_hz: Option<f64>,
    /// Controller rate (Hz); the physics rate must be a whole multiple. Default 500.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 10.0, maximum = 20000.0)]
    pub control_rate_hz: Option<f64>,
    /// Telemetry recording rate (Hz); the physics rate must be a whole multiple; 0 records
    /// only the first and last frame. Default 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub telemetry_rate_hz: Option<f64>,
    /// Time simulated after the trajectory ends, holding the last point (s). Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 600.0)]
    pub settle_time_s: Option<f64>,
    /// Simulated-time budget (s); a flight that needs more ends with `timeout`. At most the
    /// service's `QUADFLIGHT_MAX_SIM_TIME_S` (default 600, the maximum stated here).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub max_time_s: Option<f64>,
    /// Pacing against wall-clock time (service only): 0 as fast as possible (default),
    /// 1 real time, 2 twice as fast. 0, or from 0.01 to 1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<schema::RealtimeFactor>, inline)]
    pub realtime_factor: Option<f64>,
    /// World box; a flight that leaves it ends with `left_bounds`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<BoundsDoc>,
    /// Speed above which the flight is diverged (m/s). Default 20.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub max_speed_mps: Option<f64>,
    /// Body rate above which the flight is diverged (rad/s). Default 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_body_rate_radps: Option<f64>,
    /// Distance from the reference beyond which the vehicle has lost control (m): the
    /// flight ends `lost_control` (reason `tracking`) at that instant. Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_position_error_m: Option<f64>,
    /// How close every kept waypoint must be passed for the report's `tracked` (m).
    /// Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub waypoint_tolerance_m: Option<f64>,
    /// Measurement noise on the state the controller sees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseDoc>,
    /// Initial state; default at rest at the first waypoint, hovering.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<InitialStateDoc>,
    /// Wind: a mean vector, gusts and Dryden turbulence, acting through the air-relative
    /// velocity on the rotor drag and body drag (a vehicle with neither feels none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wind: Option<WindDoc>,
    /// A floor the vehicle rests on: it stands on it, takes off from it and lands on it
    /// (contact with no penetration and with friction; docs/REAL.md gives the model).
    /// Default false (no floor: the seed's free flight).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground: Option<bool>,
    /// With `ground`: the height of the vehicle's centre when it stands on the floor (m;
    /// what a motion-capture system reports at rest, within ±1 000). Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -1000.0, maximum = 1000.0)]
    pub ground_height_m: Option<f64>,
    /// For a flight that starts in the air: hover this long at the first setpoint (or
    /// waypoint) before t = 0, so the controller's integrators and the motors settle
    /// (s, at most 30). Not reported and not in the telemetry. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 30.0)]
    pub warmup_s: Option<f64>,
}

/// Wind at the vehicle (world frame). All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"mean": [0, 3, 0], "turbulence": "moderate", "seed": 11}))]
pub struct WindDoc {
    /// Mean wind [x, y, z] (m/s), each within ±100. Default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::WindComponent; 3]>, inline, min_items = 3, max_items = 3)]
    pub mean: Option<[f64; 3]>,
    /// Discrete gusts (at most 100).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 100)]
    pub gusts: Option<Vec<GustDoc>>,
    /// Dryden turbulence (MIL-F-8785C low altitude): `none` (default), `light`,
    /// `moderate` or `severe` (15, 30, 45 knots at 20 ft).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub turbulence: Option<TurbulenceDoc>,
    /// Explicit turbulence intensities [σ_u, σ_v, σ_w] (m/s), each 0–100; instead of
    /// `turbulence`'s.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::TurbulenceIntensity; 3]>, inline, min_items = 3, max_items = 3)]
    pub intensities_mps: Option<[f64; 3]>,
    /// Altitude the Dryden scales are taken at (m), 0–1000 (clamped to 3.05–305 m).
    /// Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub altitude_m: Option<f64>,
    /// Length scales [L_u, L_v, L_w] (m), each in (0, 10 000], instead of the altitude's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::LengthScale; 3]>, inline, min_items = 3, max_items = 3)]
    pub length_scales_m: Option<[f64; 3]>,
    /// Seed of the turbulence, any unsigned 64-bit integer; default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(format = "uint64", minimum = 0, maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

/// Turbulence level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TurbulenceDoc {
    /// No turbulence.
    None,
    /// 15 knots at 20 ft.
    Light,
    /// 30 knots at 20 ft.
    Moderate,
    /// 45 knots at 20 ft.
    Severe,
}

/// A discrete gust: rises as a half cosine over `rise_s`, holds for `hold_s`, falls
/// the same way.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GustDoc {
    /// Start time (s), 0–3600. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 3600.0)]
    pub start_s: Option<f64>,
    /// Peak wind added [x, y, z] (m/s), each within ±100. Default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::WindComponent; 3]>, inline, min_items = 3, max_items = 3)]
    pub amplitude: Option<[f64; 3]>,
    /// Rise (and fall) time (s), in (0, 600]. Default 0.5.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub rise_s: Option<f64>,
    /// Time at the peak (s), 0–600. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 600.0)]
    pub hold_s: Option<f64>,
}

/// World box; any bound may be null (open). `floor` and `ceiling` are shorthands for
/// the z bounds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BoundsDoc {
    /// Lower corner [x, y, z] (m), entries may be null.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::OptionalCoordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub min: Option<[Option<f64>; 3]>,
    /// Upper corner [x, y, z] (m), entries may be null; each above the lower corner's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::OptionalCoordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub max: Option<[Option<f64>; 3]>,
    /// Lowest allowed z (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub floor: Option<f64>,
    /// Highest allowed z (m); above `floor`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub ceiling: Option<f64>,
}

/// Gaussian measurement noise (standard deviations) and its seed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NoiseDoc {
    /// Position noise (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub position_std_m: Option<f64>,
    /// Velocity noise (m/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub velocity_std_mps: Option<f64>,
    /// Attitude noise (rad).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub attitude_std_rad: Option<f64>,
    /// Body-rate noise (rad/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub rate_std_radps: Option<f64>,
    /// Seed, any unsigned 64-bit integer; default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(format = "uint64", minimum = 0, maximum = 18446744073709551615u64)]
    pub seed: Option<u64>,
}

/// Initial state overrides.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct InitialStateDoc {
    /// Position (m); default the first waypoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Coordinate; 3]>, inline, min_items = 3, max_items = 3)]
    pub position: Option<[f64; 3]>,
    /// Velocity (m/s), each component within ±100; default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Velocity; 3]>, inline, min_items = 3, max_items = 3)]
    pub velocity: Option<[f64; 3]>,
    /// Yaw (rad); default the first waypoint's.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -10000.0, maximum = 10000.0)]
    pub yaw: Option<f64>,
    /// Attitude as a quaternion `[qx, qy, qz, qw]` (body → world; its norm within
    /// 1 ± 0.1, then normalised), as a motion-capture log gives it. Not with `yaw`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::QuaternionComponent; 4]>, inline, min_items = 4, max_items = 4)]
    pub attitude: Option<[f64; 4]>,
    /// Body rates `[p, q, r]` (rad/s), each within ±100. Default zero.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::BodyRate; 3]>, inline, min_items = 3, max_items = 3)]
    pub angular_velocity: Option<[f64; 3]>,
}

/// Validated simulation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Physics step (s).
    pub physics_dt: f64,
    /// Physics steps per control update.
    pub control_every: u32,
    /// Physics steps per telemetry frame; 0 for first and last only.
    pub telemetry_every: u32,
    /// Settle time after the trajectory (s).
    pub settle_time_s: f64,
    /// Simulated-time budget (s).
    pub max_time_s: Option<f64>,
    /// Wall-clock pacing factor (0 = unpaced). The engine ignores it; the service paces.
    pub realtime_factor: f64,
    /// Divergence thresholds.
    pub limits: Limits,
    /// Position error beyond which the vehicle has lost control (m).
    pub max_position_error_m: f64,
    /// Closest approach to each kept waypoint for `tracked` (m).
    pub waypoint_tolerance_m: f64,
    /// World box.
    pub bounds: Option<Bounds>,
    /// Sensor noise.
    pub noise: Option<NoiseSpec>,
    /// Initial position override (m).
    pub initial_position: Option<Vec3>,
    /// Initial velocity (m/s).
    pub initial_velocity: Vec3,
    /// Initial yaw override (rad).
    pub initial_yaw: Option<f64>,
    /// Wind; `None` is still air.
    pub wind: Option<crate::sim::WindSpec>,
    /// Initial attitude override (body → world).
    pub initial_attitude: Option<crate::math::Quat>,
    /// Initial body rates (rad/s).
    pub initial_angular_velocity: Vec3,
    /// The floor, if the flight has one.
    pub ground: Option<crate::sim::Ground>,
    /// Hover before t = 0 (s).
    pub warmup_s: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            physics_dt: 1e-3,
            control_every: 2,
            telemetry_every: 10,
            settle_time_s: 2.0,
            max_time_s: None,
            realtime_factor: 0.0,
            limits: Limits::default(),
            max_position_error_m: 2.0,
            waypoint_tolerance_m: 0.1,
            bounds: None,
            noise: None,
            initial_position: None,
            initial_velocity: Vec3::zeros(),
            initial_yaw: None,
            wind: None,
            initial_attitude: None,
            initial_angular_velocity: Vec3::zeros(),
            ground: None,
            warmup_s: 0.0,
        }
    }
}

impl WindDoc {
    /// The wind's specification, each value in its range.
    pub fn to_spec(&self) -> Result<WindSpec, SpecError> {
        let mut w = WindSpec::default();
        if let Some(m) = self.mean {
            w.mean = vec3_in("sim.wind.mean", m, -100.0, 100.0, false)?;
        }
        if let Some(gusts) = &self.gusts {
            if gusts.len() > 100 {
                return Err(SpecError::new(
                    "sim.wind.gusts",
                    format!("at most 100 gusts, got {}", gusts.len()),
                ));
            }
            for (i, g) in gusts.iter().enumerate() {
                let f = |name: &str| format!("sim.wind.gusts[{i}].{name}");
                w.gusts.push(Gust {
                    start_s: finite_in(
                        &f("start_s"),
                        g.start_s.unwrap_or(0.0),
                        0.0,
                        3600.0,
                        false,
                    )?,
                    amplitude: match g.amplitude {
                        Some(a) => vec3_in(&f("amplitude"), a, -100.0, 100.0, false)?,
                        None => Vec3::zeros(),
                    },
                    rise_s: finite_in(&f("rise_s"), g.rise_s.unwrap_or(0.5), 0.0, 600.0, true)?,
                    hold_s: finite_in(&f("hold_s"), g.hold_s.unwrap_or(0.0), 0.0, 600.0, false)?,
                });
            }
        }
        w.turbulence = match self.turbulence.unwrap_or(TurbulenceDoc::None) {
            TurbulenceDoc::None => Turbulence::None,
            TurbulenceDoc::Light => Turbulence::Light,
            TurbulenceDoc::Moderate => Turbulence::Moderate,
            TurbulenceDoc::Severe => Turbulence::Severe,
        };
        if let Some(s) = self.intensities_mps {
            w.turbulence =
                Turbulence::Sigma(vec3_in("sim.wind.intensities_mps", s, 0.0, 100.0, false)?);
        }
        if let Some(a) = self.altitude_m {
            w.altitude_m = finite_in("sim.wind.altitude_m", a, 0.0, 1000.0, false)?;
        }
        if let Some(l) = self.length_scales_m {
            w.length_scales_m = Some(vec3_in("sim.wind.length_scales_m", l, 0.0, 1e4, true)?);
        }
        w.seed = self.seed.unwrap_or(0);
        w.validate().map_err(|(f, m)| SpecError::new(f, m))?;
        Ok(w)
    }
}

impl SimDoc {
    /// Validated simulation settings.
    pub fn to_settings(&self, caps: &Caps) -> Result<SimSettings, SpecError> {
        let mut s = SimSettings::default();
        let phys = finite_in(
            "sim.physics_rate_hz",
            self.physics_rate_hz.unwrap_or(1000.0),
            50.0,
            20000.0,
            false,
        )?;
        s.physics_dt = 1.0 / phys;
        let ctrl = finite_in(
            "sim.control_rate_hz",
            self.control_rate_hz.unwrap_or(500.0f64.min(phys)),
            10.0,
            20000.0,
            false,
        )?;
        s.control_every = steps_per("sim.control_rate_hz", phys, ctrl)?;
        let tel = finite_in(
            "sim.telemetry_rate_hz",
            self.telemetry_rate_hz.unwrap_or(100.0f64.min(phys)),
            0.0,
            1000.0,
            false,
        )?;
        s.telemetry_every = if tel == 0.0 {
            0
        } else {
            steps_per("sim.telemetry_rate_hz", phys, tel)?
        };
        if let Some(t) = self.settle_time_s {
            s.settle_time_s = finite_in("sim.settle_time_s", t, 0.0, 600.0, false)?;
        }
        if let Some(t) = self.max_time_s {
            s.max_time_s = Some(finite_in(
                "sim.max_time_s",
                t,
                0.0,
                caps.max_sim_time_s,
                true,
            )?);
        }
        if let Some(r) = self.realtime_factor {
            let r = finite_in("sim.realtime_factor", r, 0.0, 1000.0, false)?;
            // the service sleeps until t / r: a tiny factor would overflow the wall-clock
            // arithmetic (a panic) or hold a worker for years
            if r > 0.0 && r < MIN_REALTIME_FACTOR {
                return Err(SpecError::new(
                    "sim.realtime_factor",
                    format!("must be 0 (unpaced) or from {MIN_REALTIME_FACTOR} to 1000, got {r}"),
                ));
            }
            s.realtime_factor = r;
        }
        if let Some(v) = self.max_position_error_m {
            s.max_position_error_m = finite_in("sim.max_position_error_m", v, 0.0, 10000.0, true)?;
        }
        if let Some(v) = self.waypoint_tolerance_m {
            s.waypoint_tolerance_m = finite_in("sim.waypoint_tolerance_m", v, 0.0, 100.0, true)?;
        }
        if let Some(v) = self.max_speed_mps {
            s.limits.max_speed_mps = finite_in("sim.max_speed_mps", v, 0.0, 1000.0, true)?;
        }
        if let Some(v) = self.max_body_rate_radps {
            s.limits.max_body_rate_radps =
                finite_in("sim.max_body_rate_radps", v, 0.0, 10000.0, true)?;
        }
        if let Some(b) = &self.bounds {
            s.bounds = Some(b.to_bounds()?);
        }
        if let Some(n) = &self.noise {
            let std = |f: &str, v: Option<f64>, hi: f64| {
                finite_in(&format!("sim.noise.{f}"), v.unwrap_or(0.0), 0.0, hi, false)
            };
            s.noise = Some(NoiseSpec {
                position_std_m: std("position_std_m", n.position_std_m, 10.0)?,
                velocity_std_mps: std("velocity_std_mps", n.velocity_std_mps, 10.0)?,
                attitude_std_rad: std("attitude_std_rad", n.attitude_std_rad, 1.0)?,
                rate_std_radps: std("rate_std_radps", n.rate_std_radps, 10.0)?,
                seed: n.seed.unwrap_or(0),
            });
        }
        if let Some(w) = &self.wind {
            s.wind = Some(w.to_spec()?);
        }
        if let Some(i) = &self.initial_state {
            let lim = caps.max_coordinate_m;
            if let Some(p) = i.position {
                s.initial_position =
                    Some(vec3_in("sim.initial_state.position", p, -lim, lim, false)?);
            }
            if let Some(v) = i.velocity {
                s.initial_velocity =
                    vec3_in("sim.initial_state.velocity", v, -100.0, 100.0, false)?;
            }
            if let Some(y) = i.yaw {
                s.initial_yaw = Some(finite_in(
                    "sim.initial_state.yaw",
                    y,
                    -MAX_YAW_RAD,
                    MAX_YAW_RAD,
                    false,
                )?);
            }
            if let Some(q) = i.attitude {
                if i.yaw.is_some() {
                    return Err(SpecError::combination(
                        "sim.initial_state.attitude",
                        "gives the yaw too: give attitude or yaw, not both",
                    ));
                }
                for (k, v) in q.iter().enumerate() {
                    finite_in(
                        &format!("sim.initial_state.attitude[{k}]"),
                        *v,
                        -2.0,
                        2.0,
                        false,
                    )?;
                }
                let quat = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
                let norm = quat.norm();
                if (norm - 1.0).abs() > 0.1 {
                    return Err(SpecError::combination(
                        "sim.initial_state.attitude",
                        format!("has norm {norm:.3}; a unit quaternion [qx, qy, qz, qw] is 1"),
                    ));
                }
                s.initial_attitude = Some(crate::math::Quat::from_quaternion(quat));
            }
            if let Some(w) = i.angular_velocity {
                s.initial_angular_velocity = vec3_in(
                    "sim.initial_state.angular_velocity",
                    w,
                    -100.0,
                    100.0,
                    false,
                )?;
            }
        }
        let height = match self.ground_height_m {
            Some(h) => finite_in("sim.ground_height_m", h, -1000.0, 1000.0, false)?,
            None => 0.0,
        };
        if self.ground.unwrap_or(false) {
            s.ground = Some(crate::sim::Ground::at(height));
        } else if self.ground_height_m.is_some() {
            return Err(SpecError::combination(
                "sim.ground_height_m",
                "is the floor's height: set sim.ground to true",
            ));
        }
        if let Some(w) = self.warmup_s {
            s.warmup_s = finite_in("sim.warmup_s", w, 0.0, 30.0, false)?;
        }
        Ok(s)
    }
}

impl BoundsDoc {
    /// The world box, open where a bound is null.
    pub fn to_bounds(&self) -> Result<Bounds, SpecError> {
        let mut min = Vec3::repeat(f64::NEG_INFINITY);
        let mut max = Vec3::repeat(f64::INFINITY);
        for (name, src, dst) in [("min", &self.min, &mut min), ("max", &self.max, &mut max)] {
            if let Some(arr) = src {
                for (i, v) in arr.iter().enumerate() {
                    if let Some(v) = v {
                        dst[i] =
                            finite_in(&format!("sim.bounds.{name}[{i}]"), *v, -1e4, 1e4, false)?;
                    }
                }
            }
        }
        if let Some(f) = self.floor {
            min.z = finite_in("sim.bounds.floor", f, -1e4, 1e4, false)?;
        }
        if let Some(c) = self.ceiling {
            max.z = finite_in("sim.bounds.ceiling", c, -1e4, 1e4, false)?;
        }
        for i in 0..3 {
            if min[i] >= max[i] {
                return Err(SpecError::combination(
                    "sim.bounds",
                    format!(
                        "lower bound {} must be below upper bound {} on axis {i}",
                        min[i], max[i]
                    ),
                ));
            }
        }
        Ok(Bounds { min, max })
    }
}
