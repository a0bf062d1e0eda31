//! Validation of the documents and their translation into the numerical types: every
//! value against its documented range, then the rules across fields, within the service's
//! [`Caps`].

use super::world::{WorldFields, WorldSpec};
use super::{
    BatteryDoc, BoundsDoc, ContinuityDoc, ControllerDoc, DEFAULT_COLLISION_RADIUS_M,
    FlightDocument, FlightSpec, FlightWorld, LayoutDoc, PlanDocument, PlannerDoc, ReplanDoc,
    SimDoc, SimSettings, SpecError, TimeAllocationDoc, TimeScalingDoc, TimeScalingSpec,
    TurbulenceDoc, VehicleDoc, WaypointRow, WindDoc,
};
use crate::control::Gains;
use crate::control::replan::ReplanParams;
use crate::control::time_scaling::TimeScalingParams;
use crate::math::Vec3;
use crate::model::{BatteryParams, BodyDrag, RotorDrag, VehicleParams, plus_layout, x_layout};
use crate::planner::{Continuity, PlannerOptions, TimeAllocation, Waypoint};
use crate::sim::{Bounds, Gust, NoiseSpec, Turbulence, WindSpec};

/// Service-wide ceilings on what one request may ask for, so that no request can
/// allocate or compute without bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Caps {
    /// Most waypoints in one request.
    pub max_waypoints: usize,
    /// Largest absolute coordinate (m).
    pub max_coordinate_m: f64,
    /// Longest planned trajectory (s).
    pub max_duration_s: f64,
    /// Longest simulated flight, trajectory plus settle (s).
    pub max_sim_time_s: f64,
    /// Most voxels of one route search's occupancy grid.
    pub max_voxels: usize,
    /// Most voxels one route search expands.
    pub max_expanded: usize,
    /// Longest one route search may take (s of wall-clock time).
    pub max_route_search_s: f64,
}

/// Longest flight name (characters).
pub const MAX_NAME_CHARS: usize = 100;
/// Most tags of one flight.
pub const MAX_TAGS: usize = 20;
/// Longest tag (characters).
pub const MAX_TAG_CHARS: usize = 50;

/// A label (a name or a tag) is 1 to `max` characters and none is a control character.
fn check_label(field: String, text: &str, max: usize) -> Result<(), SpecError> {
    let n = text.chars().count();
    if n == 0 || n > max {
        return Err(SpecError::new(
            field,
            format!("must be 1 to {max} characters, got {n}"),
        ));
    }
    if text.chars().any(char::is_control) {
        return Err(SpecError::new(field, "must not contain control characters"));
    }
    Ok(())
}

impl FlightDocument {
    /// The part of the flight document that planning reads: its waypoints, planner
    /// options and vehicle.
    pub fn plan_document(&self) -> PlanDocument {
        PlanDocument {
            waypoints: self.waypoints.clone().unwrap_or_default(),
            planner: self.planner.clone(),
            vehicle: self.vehicle.clone(),
            world: self.world.clone(),
            world_id: self.world_id.clone(),
            start: self.start,
            goal: self.goal,
            route: self.route.clone(),
        }
    }

    /// The flight's `name` and `tags` are within their limits.
    pub fn check_labels(&self) -> Result<(), SpecError> {
        if let Some(name) = &self.name {
            check_label("name".into(), name, MAX_NAME_CHARS)?;
        }
        if let Some(tags) = &self.tags {
            if tags.len() > MAX_TAGS {
                return Err(SpecError::new(
                    "tags",
                    format!("at most {MAX_TAGS} tags, got {}", tags.len()),
                ));
            }
            for (i, t) in tags.iter().enumerate() {
                check_label(format!("tags[{i}]"), t, MAX_TAG_CHARS)?;
            }
        }
        Ok(())
    }
}

impl Caps {
    /// The ceilings the service runs with unless configured otherwise.
    pub const DEFAULT: Caps = Caps {
        max_waypoints: 10_000,
        max_coordinate_m: 10_000.0,
        max_duration_s: 3_600.0,
        max_sim_time_s: 600.0,
        max_voxels: 20_000_000,
        max_expanded: 20_000_000,
        max_route_search_s: 10.0,
    };
}

impl Default for Caps {
    fn default() -> Self {
        Caps::DEFAULT
    }
}

/// Largest absolute yaw of a waypoint or of the initial state (rad).
pub(super) const MAX_YAW_RAD: f64 = 1e4;

/// Smallest principal inertia (kg·m²): far below a 1-gram vehicle's.
pub(super) const MIN_INERTIA: f64 = 1e-9;

fn finite_in(field: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<f64, SpecError> {
    let low_ok = if lo_open { v > lo } else { v >= lo };
    if v.is_finite() && low_ok && v <= hi {
        Ok(v)
    } else {
        let op = if lo_open { ">" } else { ">=" };
        Err(SpecError::new(
            field,
            format!("must be a finite number {op} {lo} and <= {hi}, got {v}"),
        ))
    }
}

fn vec3_in(field: &str, v: [f64; 3], lo: f64, hi: f64, lo_open: bool) -> Result<Vec3, SpecError> {
    for (i, x) in v.iter().enumerate() {
        finite_in(&format!("{field}[{i}]"), *x, lo, hi, lo_open)?;
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// Parse waypoint rows into waypoints, checking shape, finiteness and the caps.
pub fn waypoints_from_rows(rows: &[WaypointRow], caps: &Caps) -> Result<Vec<Waypoint>, SpecError> {
    if rows.len() < 2 {
        return Err(SpecError::new(
            "waypoints",
            format!("at least 2 waypoints are needed, got {}", rows.len()),
        ));
    }
    if rows.len() > caps.max_waypoints {
        return Err(SpecError::new(
            "waypoints",
            format!(
                "at most {} waypoints are allowed, got {}",
                caps.max_waypoints,
                rows.len()
            ),
        ));
    }
    let lim = caps.max_coordinate_m;
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            if r.len() != 3 && r.len() != 4 {
                return Err(SpecError::new(
                    format!("waypoints[{i}]"),
                    format!(
                        "must be [x, y, z] or [x, y, z, yaw], got {} numbers",
                        r.len()
                    ),
                ));
            }
            for (j, v) in r.iter().enumerate().take(3) {
                if !(v.is_finite() && v.abs() <= lim) {
                    return Err(SpecError::new(
                        format!("waypoints[{i}][{j}]"),
                        format!("must be a finite coordinate within ±{lim} m, got {v}"),
                    ));
                }
            }
            let yaw = r.get(3).copied().unwrap_or(0.0);
            if !(yaw.is_finite() && yaw.abs() <= MAX_YAW_RAD) {
                return Err(SpecError::new(
                    format!("waypoints[{i}][3]"),
                    format!("yaw must be a finite angle within ±{MAX_YAW_RAD} rad, got {yaw}"),
                ));
            }
            Ok(Waypoint {
                position: Vec3::new(r[0], r[1], r[2]),
                yaw,
            })
        })
        .collect()
}

/// Parse a plain-text waypoint list: one `x y z [yaw]` row per line, separated by spaces,
/// tabs or commas; `#` starts a comment; blank lines are skipped.
pub fn parse_waypoint_text(text: &str) -> Result<Vec<WaypointRow>, SpecError> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let row: Result<Vec<f64>, _> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(str::parse::<f64>)
            .collect();
        match row {
            Ok(r) => rows.push(r),
            Err(e) => {
                return Err(SpecError::new(
                    format!("waypoints[{}]", rows.len()),
                    format!("line {}: {e}: {line:?}", n + 1),
                ));
            }
        }
    }
    Ok(rows)
}

impl PlannerDoc {
    /// Translate into planner options.
    pub fn to_options(&self) -> Result<PlannerOptions, SpecError> {
        let mut o = PlannerOptions::default();
        if let Some(d) = self.degree {
            if !(3..=11).contains(&d) || d % 2 == 0 {
                return Err(SpecError::new(
                    "planner.degree",
                    format!("must be an odd number from 3 to 11, got {d}"),
                ));
            }
            o.degree = d;
        }
        if let Some(c) = self.continuity {
            o.continuity = match c {
                ContinuityDoc::Smooth => Continuity::Smooth,
                ContinuityDoc::Stop => Continuity::Stop,
            };
        }
        // every value given is checked, also those the chosen rule does not use
        let k_t = finite_in("planner.k_t", self.k_t.unwrap_or(0.6), 0.0, 100.0, true)?;
        let speed = self
            .speed_mps
            .map(|v| finite_in("planner.speed_mps", v, 0.0, 100.0, true))
            .transpose()?;
        if let Some(ts) = &self.segment_times {
            for (i, t) in ts.iter().enumerate() {
                finite_in(
                    &format!("planner.segment_times[{i}]"),
                    *t,
                    0.0,
                    3600.0,
                    true,
                )?;
            }
        }
        let rule = self
            .time_allocation
            .unwrap_or(if self.segment_times.is_some() {
                TimeAllocationDoc::Explicit
            } else if self.speed_mps.is_some() {
                TimeAllocationDoc::ConstantSpeed
            } else {
                TimeAllocationDoc::Log
            });
        o.time_allocation = match rule {
            TimeAllocationDoc::Log => TimeAllocation::Log { k_t },
            TimeAllocationDoc::ConstantSpeed => TimeAllocation::ConstantSpeed {
                speed_mps: speed.ok_or_else(|| {
                    SpecError::combination("planner.speed_mps", "is required for constant_speed")
                })?,
            },
            TimeAllocationDoc::Explicit => {
                TimeAllocation::Explicit(self.segment_times.clone().ok_or_else(|| {
                    SpecError::combination("planner.segment_times", "is required for explicit")
                })?)
            }
        };
        if let Some(s) = self.time_scale {
            o.time_scale = finite_in("planner.time_scale", s, 0.0, 1000.0, true)?;
        }
        if let Some(r) = self.remove_redundant {
            o.remove_redundant = r;
        }
        if let Some(m) = self.thrust_margin {
            o.thrust_margin = Some(finite_in("planner.thrust_margin", m, 0.0, 1.0, true)?);
        }
        Ok(o)
    }
}

impl VehicleDoc {
    /// The preset with the overrides applied, validated.
    pub fn to_params(&self) -> Result<VehicleParams, SpecError> {
        let name = self.preset.as_deref().unwrap_or("crazyflie");
        let mut p = VehicleParams::preset(name).ok_or_else(|| {
            SpecError::new(
                "vehicle.preset",
                format!(
                    "unknown preset {name:?}; expected one of {}",
                    VehicleParams::PRESETS.join(", ")
                ),
            )
        })?;
        // Every override is checked against its range, also those that a flag turns off
        // (`motor_time_constant_s` without `motor_lag`, `k_d` and `k_z` without `rotor_drag`).
        let check = |field: &str, v: Option<f64>, lo: f64, hi: f64, lo_open: bool| {
            v.map(|x| finite_in(&format!("vehicle.{field}"), x, lo, hi, lo_open))
                .transpose()
        };
        // what a real multirotor can be: a gram to a tonne, a thrust coefficient from a
        // nano drone's to a heavy lifter's; outside, a vehicle that "flies" is nonsense
        let mass_kg = check("mass_kg", self.mass_kg, 1e-3, 1e3, false)?;
        let arm_length_m = check("arm_length_m", self.arm_length_m, 5e-3, 10.0, false)?;
        let k_f = check("k_f", self.k_f, 1e-12, 1e-2, false)?;
        let k_m = check("k_m", self.k_m, 1e-14, 1e-3, false)?;
        let speed_min = check("rotor_speed_min", self.rotor_speed_min, 0.0, 1e5, false)?;
        let speed_max = check("rotor_speed_max", self.rotor_speed_max, 0.0, 1e5, true)?;
        let gravity = check("gravity", self.gravity, 0.0, 100.0, true)?;
        // used by flights in a world; checked wherever a vehicle is given
        check(
            "collision_radius_m",
            self.collision_radius_m,
            0.0,
            10.0,
            true,
        )?;
        let tau = check(
            "motor_time_constant_s",
            self.motor_time_constant_s,
            1e-4,
            10.0,
            false,
        )?;
        let k_d = check("k_d", self.k_d, 0.0, 1e-2, false)?;
        let k_z = check("k_z", self.k_z, 0.0, 1e-2, false)?;
        let set = |v: Option<f64>, slot: &mut f64| {
            if let Some(x) = v {
                *slot = x;
            }
        };
        set(mass_kg, &mut p.mass_kg);
        set(k_f, &mut p.k_f);
        set(k_m, &mut p.k_m);
        set(speed_min, &mut p.rotor_speed_min);
        set(speed_max, &mut p.rotor_speed_max);
        set(gravity, &mut p.gravity);
        if let Some(i) = self.inertia {
            p.inertia = vec3_in("vehicle.inertia", i, MIN_INERTIA, 1e3, false)?;
        }
        let was_x = p.rotors == x_layout(p.arm_length_m);
        set(arm_length_m, &mut p.arm_length_m);
        let layout = self
            .layout
            .unwrap_or(if was_x { LayoutDoc::X } else { LayoutDoc::Plus });
        p.rotors = match layout {
            LayoutDoc::Plus => plus_layout(p.arm_length_m),
            LayoutDoc::X => x_layout(p.arm_length_m),
        };
        let lag = self
            .motor_lag
            .unwrap_or(tau.is_some() || p.motor_time_constant_s.is_some());
        p.motor_time_constant_s = if lag {
            Some(tau.or(p.motor_time_constant_s).unwrap_or(0.072))
        } else {
            None
        };
        let drag = self
            .rotor_drag
            .unwrap_or(k_d.is_some() || k_z.is_some() || p.rotor_drag.is_some());
        p.rotor_drag = if drag {
            let base = p.rotor_drag.unwrap_or(RotorDrag {
                k_d: 1.02506e-6,
                k_z: 7.553e-7,
            });
            Some(RotorDrag {
                k_d: k_d.unwrap_or(base.k_d),
                k_z: k_z.unwrap_or(base.k_z),
            })
        } else {
            None
        };
        if let Some(b) = &self.battery {
            p.battery = Some(b.to_params()?);
        }
        if let Some(d) = &self.body_drag {
            let mut drag = BodyDrag::default();
            if let Some(l) = d.linear {
                drag.linear = vec3_in("vehicle.body_drag.linear", l, 0.0, 100.0, false)?;
            }
            if let Some(q) = d.quadratic {
                drag.quadratic = vec3_in("vehicle.body_drag.quadratic", q, 0.0, 100.0, false)?;
            }
            p.body_drag = Some(drag);
        }
        // every value is in range by now: what is left are rules across fields
        // (rotor_speed_min below rotor_speed_max, a layout that can be mixed)
        p.validate()
            .map_err(|(f, m)| SpecError::combination(f, m))?;
        Ok(p)
    }
}

impl BatteryDoc {
    /// The battery's parameters, defaults filled in, each value in its range.
    pub fn to_params(&self) -> Result<BatteryParams, SpecError> {
        let mut b = BatteryParams::default();
        let check = |field: &str, v: Option<f64>, slot: &mut f64, hi: f64, lo_open: bool| {
            if let Some(x) = v {
                *slot = finite_in(&format!("vehicle.battery.{field}"), x, 0.0, hi, lo_open)?;
            }
            Ok::<(), SpecError>(())
        };
        check(
            "capacity_mah",
            self.capacity_mah,
            &mut b.capacity_mah,
            1e5,
            true,
        )?;
        check("soc", self.soc, &mut b.initial_soc, 1.0, false)?;
        check(
            "internal_resistance_ohm",
            self.internal_resistance_ohm,
            &mut b.internal_resistance_ohm,
            10.0,
            false,
        )?;
        check("efficiency", self.efficiency, &mut b.efficiency, 1.0, true)?;
        check(
            "electronics_current_a",
            self.electronics_current_a,
            &mut b.electronics_current_a,
            100.0,
            false,
        )?;
        check(
            "cutoff_voltage_v",
            self.cutoff_voltage_v,
            &mut b.cutoff_voltage_v,
            5.0,
            false,
        )?;
        check(
            "reference_voltage_v",
            self.reference_voltage_v,
            &mut b.reference_voltage_v,
            5.0,
            true,
        )?;
        if let Some(k) = self.torque_coefficient {
            b.torque_coefficient = Some(finite_in(
                "vehicle.battery.torque_coefficient",
                k,
                0.0,
                1.0,
                true,
            )?);
        }
        if let Some(c) = self.compensation {
            b.compensation = c;
        }
        Ok(b)
    }
}

/// Lowest `controller.time_scaling.s_min`: it bounds how much longer than planned a
/// flight can take, 1 / s_min.
pub const MIN_S_MIN: f64 = 0.01;

impl TimeScalingDoc {
    /// The governor's options, each value in its range; `None` unless enabled.
    pub fn to_params(&self) -> Result<Option<TimeScalingSpec>, SpecError> {
        let mut p = TimeScalingParams::default();
        let check = |field: &str, v: Option<f64>, slot: &mut f64, hi: f64, lo_open: bool| {
            if let Some(x) = v {
                *slot = finite_in(
                    &format!("controller.time_scaling.{field}"),
                    x,
                    0.0,
                    hi,
                    lo_open,
                )?;
            }
            Ok::<(), SpecError>(())
        };
        check(
            "max_error_m",
            self.max_error_m,
            &mut p.max_error_m,
            100.0,
            true,
        )?;
        check(
            "error_deadband_m",
            self.error_deadband_m,
            &mut p.error_deadband_m,
            100.0,
            false,
        )?;
        if let Some(v) = self.s_min {
            p.s_min = finite_in("controller.time_scaling.s_min", v, MIN_S_MIN, 1.0, false)?;
        }
        check(
            "thrust_headroom",
            self.thrust_headroom,
            &mut p.thrust_headroom,
            0.9,
            true,
        )?;
        check("response_s", self.response_s, &mut p.response_s, 10.0, true)?;
        check("max_rate", self.max_rate, &mut p.max_rate, 100.0, true)?;
        check("max_accel", self.max_accel, &mut p.max_accel, 1e4, true)?;
        // each value is in range: what is left is the deadband below max_error_m
        p.validate()
            .map_err(|(f, m)| SpecError::combination(f, m))?;
        Ok(self.enabled.unwrap_or(false).then_some(TimeScalingSpec {
            params: p,
            forced: None,
        }))
    }
}

impl ReplanDoc {
    /// The re-planner's options, each value in its range; `None` unless enabled.
    pub fn to_params(&self) -> Result<Option<ReplanParams>, SpecError> {
        let mut p = ReplanParams::default();
        for (field, v, slot) in [
            (
                "error_threshold_m",
                self.error_threshold_m,
                &mut p.error_threshold_m,
            ),
            ("min_interval_s", self.min_interval_s, &mut p.min_interval_s),
            (
                "min_remaining_s",
                self.min_remaining_s,
                &mut p.min_remaining_s,
            ),
        ] {
            if let Some(x) = v {
                let hi = if field == "error_threshold_m" {
                    100.0
                } else {
                    1000.0
                };
                *slot = finite_in(&format!("controller.replan.{field}"), x, 0.0, hi, true)?;
            }
        }
        p.validate().map_err(|(f, m)| SpecError::new(f, m))?;
        Ok(self.enabled.unwrap_or(false).then_some(p))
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

impl ControllerDoc {
    /// The gains, with eq. (24)'s K_d = 0.7 K_p when only K_p is given.
    pub fn to_gains(&self) -> Result<Gains, SpecError> {
        let mut g = Gains::default();
        if let Some(kp) = self.kp {
            g.kp = vec3_in("controller.kp", kp, 0.0, 1e4, true)?;
            g.kd = g.kp * 0.7;
        }
        if let Some(kd) = self.kd {
            g.kd = vec3_in("controller.kd", kd, 0.0, 1e4, true)?;
        }
        if let Some(kr) = self.kr {
            g.kr = vec3_in("controller.kr", kr, 0.0, 1e5, true)?;
        }
        if let Some(kw) = self.kw {
            g.kw = vec3_in("controller.kw", kw, 0.0, 1e4, true)?;
        }
        if let Some(f) = self.gravity_factor {
            g.gravity_factor = finite_in("controller.gravity_factor", f, 0.0, 10.0, false)?;
        }
        g.gyroscopic = self.gyroscopic.unwrap_or(false);
        g.feedforward = self.feedforward.unwrap_or(false);
        Ok(g)
    }
}

/// Slowest pacing the service accepts (other than 0, unpaced): a flight of the longest
/// simulated time then takes at most 100 times as long on the wall clock.
pub const MIN_REALTIME_FACTOR: f64 = 0.01;

fn steps_per(field: &str, physics_hz: f64, rate_hz: f64) -> Result<u32, SpecError> {
    let ratio = physics_hz / rate_hz;
    let n = ratio.round();
    if n < 1.0 || (ratio - n).abs() > 1e-9 * ratio {
        return Err(SpecError::combination(
            field,
            format!(
                "the physics rate ({physics_hz} Hz) must be a whole multiple of it, got {rate_hz} Hz"
            ),
        ));
    }
    Ok(n as u32)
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

/// What a plan is made from: waypoints to pass through, or a start and goal to search
/// a route between.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanInput {
    /// The user's waypoints.
    Waypoints(Vec<Waypoint>),
    /// A route to search in the world.
    Route {
        /// Where it starts (m).
        start: Vec3,
        /// Where it ends (m).
        goal: Vec3,
    },
}

/// A plan document, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanParts {
    /// Waypoints, or start and goal.
    pub input: PlanInput,
    /// Planner options.
    pub options: PlannerOptions,
    /// Vehicle for the thrust check.
    pub vehicle: VehicleParams,
    /// The world and route settings, if the plan is made in one.
    pub world: Option<WorldSpec>,
}

impl PlanDocument {
    /// The flight document that flies this plan (the inverse of
    /// [`FlightDocument::plan_document`]); the flight's own fields are left unset.
    pub fn into_flight_document(self) -> FlightDocument {
        FlightDocument {
            waypoints: (!self.waypoints.is_empty()).then_some(self.waypoints),
            planner: self.planner,
            vehicle: self.vehicle,
            world: self.world,
            world_id: self.world_id,
            start: self.start,
            goal: self.goal,
            route: self.route,
            ..FlightDocument::default()
        }
    }

    fn world_fields(&self) -> WorldFields<'_> {
        WorldFields {
            waypoints: &self.waypoints,
            world: self.world.as_ref(),
            world_id: self.world_id.as_deref(),
            start: self.start,
            goal: self.goal,
            route: self.route.as_ref(),
        }
    }

    /// Waypoints (or start and goal), planner options, vehicle and world, validated.
    /// A `world_id` must have been resolved into `world` by the caller.
    pub fn to_parts(&self, caps: &Caps) -> Result<PlanParts, SpecError> {
        let (input, world) = self.world_fields().resolve(caps)?;
        let options = self.planner.clone().unwrap_or_default().to_options()?;
        let vehicle = self.vehicle.clone().unwrap_or_default().to_params()?;
        Ok(PlanParts {
            input,
            options,
            vehicle,
            world,
        })
    }
}

impl FlightDocument {
    /// Validate into a flight spec. `plan_id` and `world_id` must already have been
    /// resolved into `waypoints` (and `planner`) and `world` by the caller; here they
    /// are errors.
    pub fn to_spec(&self, caps: &Caps) -> Result<FlightSpec, SpecError> {
        self.check_labels()?;
        if self.plan_id.is_some() && self.waypoints.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "give either waypoints or plan_id, not both",
            ));
        }
        if self.plan_id.is_some() {
            return Err(SpecError::combination(
                "plan_id",
                "stored plans can only be flown through the service",
            ));
        }
        if self.waypoints.is_none() && self.world.is_none() && self.world_id.is_none() {
            return Err(SpecError::combination(
                "waypoints",
                "is required (or plan_id, or a world with start and goal)",
            ));
        }
        let rows = self.waypoints.as_deref().unwrap_or_default();
        let fields = WorldFields {
            waypoints: rows,
            world: self.world.as_ref(),
            world_id: self.world_id.as_deref(),
            start: self.start,
            goal: self.goal,
            route: self.route.as_ref(),
        };
        let (input, world) = fields.resolve(caps)?;
        let vehicle_doc = self.vehicle.clone().unwrap_or_default();
        let radius = vehicle_doc
            .collision_radius_m
            .map(|r| finite_in("vehicle.collision_radius_m", r, 0.0, 10.0, true))
            .transpose()?
            .unwrap_or(DEFAULT_COLLISION_RADIUS_M);
        Ok(FlightSpec {
            waypoints: match input {
                PlanInput::Waypoints(w) => w,
                PlanInput::Route { .. } => Vec::new(),
            },
            planner: self.planner.clone().unwrap_or_default().to_options()?,
            vehicle: vehicle_doc.to_params()?,
            gains: self.controller.clone().unwrap_or_default().to_gains()?,
            time_scaling: match self
                .controller
                .as_ref()
                .and_then(|c| c.time_scaling.as_ref())
            {
                Some(t) => t.to_params()?,
                None => None,
            },
            replan: match self.controller.as_ref().and_then(|c| c.replan.as_ref()) {
                Some(r) => r.to_params()?,
                None => None,
            },
            sim: self.sim.clone().unwrap_or_default().to_settings(caps)?,
            world: world.map(|w| FlightWorld {
                world: w.world,
                collision_radius_m: radius,
            }),
        })
    }
}

/// Parse a JSON document, naming the field of any type error or unknown field.
pub fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, SpecError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { String::new() } else { path };
        SpecError::new(field, e.into_inner().to_string())
    })
}

/// Read a flight document from text: JSON if it starts with `{`, else a plain waypoint list.
pub fn flight_document_from_text(text: &str) -> Result<FlightDocument, SpecError> {
    if text.trim_start().starts_with('{') {
        from_json(text)
    } else {
        Ok(FlightDocument {
            waypoints: Some(parse_waypoint_text(text)?),
            ..FlightDocument::default()
        })
    }
}
