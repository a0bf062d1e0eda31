//! The `controller` section: the gains of eqs. (23)–(27), re-planning and time scaling,
//! and their checks.

use super::error::SpecError;
use super::limits::{MIN_S_MIN, finite_in, vec3_in};
use super::schema;
use crate::control::Gains;
use crate::control::firmware::{FirmwareKind, FirmwareParams, ParamError};
use crate::control::replan::ReplanParams;
use crate::control::time_scaling::TimeScalingParams;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Controller gains and options (section IV). All optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ControllerDoc {
    /// Which controller flies: `geometric` (the report's, eqs. 9–22; default), or one of
    /// the Crazyflie firmware's own, as it runs them: `pid` (its position → velocity →
    /// attitude → rate cascade), `mellinger` or `lee`. The gains `kp` … `kw`,
    /// `gravity_factor`, `gyroscopic`, `feedforward`, `time_scaling` and `replan` are the
    /// geometric controller's; the firmware's are set through `params`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<ControllerKindDoc>,
    /// Firmware parameters by the firmware's own names (`"posCtlPid.xKp": 2.0`,
    /// `"ctrlMel.massThrust": 132000`, …), over its defaults; for `pid`, `mellinger` and
    /// `lee` only. An unknown name is refused naming it. The names, defaults and their
    /// sources are in docs/REAL.md.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<std::collections::BTreeMap<String, f64>>)]
    pub params: Option<std::collections::BTreeMap<String, f64>>,
    /// K_p diagonal (1/s²). Default [10, 10, 15]. Each above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kp: Option<[f64; 3]>,
    /// K_d diagonal (1/s). Default 0.7·K_p (eq. 24), also when only `kp` is given. Each
    /// above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kd: Option<[f64; 3]>,
    /// K_R diagonal (1/s²). Default [180, 180, 180]. Each above 0, at most 100 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::AttitudeGain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kr: Option<[f64; 3]>,
    /// K_ω diagonal (1/s). Default [10, 10, 10]. Each above 0, at most 10 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Gain; 3]>, inline, min_items = 3, max_items = 3)]
    pub kw: Option<[f64; 3]>,
    /// Factor on mg, eq. (27). Default 1.0 (the seed's hardware used 1.12).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub gravity_factor: Option<f64>,
    /// Add ω × Iω to u2. Default false.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyroscopic: Option<bool>,
    /// Flatness feed-forward of body rates and angular acceleration. Default false.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<bool>,
    /// A reference that waits for the vehicle: trajectory time advances at a rate
    /// s(t) in [s_min, 1] that falls when the vehicle lags or its rotors near saturation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_scaling: Option<TimeScalingDoc>,
    /// The second stage: when the position error still exceeds a threshold, the rest of
    /// the current segment is re-planned as a minimum-jerk polynomial from the vehicle's
    /// state to the next waypoint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replan: Option<ReplanDoc>,
}

/// The controller that flies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKindDoc {
    /// The report's geometric controller (default).
    #[default]
    Geometric,
    /// The firmware's PID cascade (`controller_pid.c`).
    Pid,
    /// The firmware's Mellinger controller (`controller_mellinger.c`).
    Mellinger,
    /// The firmware's Lee controller (`controller_lee.c`).
    Lee,
}

/// The controller of a validated flight.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum ControllerSpec {
    /// The geometric controller with the spec's `gains`.
    #[default]
    Geometric,
    /// A firmware controller with its settings.
    Firmware {
        /// Which.
        kind: FirmwareKind,
        /// Its parameters, defaults overridden by the document's.
        params: Box<FirmwareParams>,
    },
}

/// Re-planning the rest of a segment (`control::replan`). Every field is checked even
/// when `enabled` is false.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplanDoc {
    /// Turn it on. Default false (the plan is flown as planned).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Position error above which the rest of the segment is re-planned (m), at most
    /// 100. Default 0.15.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub error_threshold_m: Option<f64>,
    /// Least real time between two re-plans (s), at most 1000. Default 0.5.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub min_interval_s: Option<f64>,
    /// Least trajectory time left in the segment for a re-plan (s), at most 1000.
    /// Default 0.3.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub min_remaining_s: Option<f64>,
}

/// Time scaling of the reference (the governor of `control::time_scaling`). Every field
/// is checked even when `enabled` is false.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TimeScalingDoc {
    /// Turn it on. Default false (the seed's open-loop reference clock).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Tracking error at which s reaches s_min (m), at most 100. Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub max_error_m: Option<f64>,
    /// Tracking error below which the reference is not slowed (m), below `max_error_m`.
    /// Default 0.02.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub error_deadband_m: Option<f64>,
    /// Lowest rate, 0.01–1: the trajectory then takes at most 1/s_min times as long.
    /// Default 0.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.01, maximum = 1.0)]
    pub s_min: Option<f64>,
    /// Slowing starts when the busiest rotor demands more than 1 − this fraction of the
    /// thrust it can give, (0, 0.9]. Default 0.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.9)]
    pub thrust_headroom: Option<f64>,
    /// Time constant with which s follows its target (s), at most 10. Default 0.25.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub response_s: Option<f64>,
    /// Largest |ds/dt| (1/s), at most 100. Default 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub max_rate: Option<f64>,
    /// Largest |d²s/dt²| (1/s²), at most 10 000. Default 20.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub max_accel: Option<f64>,
}

/// How the reference's trajectory time advances in a flight with time scaling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeScalingSpec {
    /// The governor's options.
    pub params: crate::control::time_scaling::TimeScalingParams,
    /// Hold s at this constant instead of governing it (not in the document: for checking
    /// the scaling against a plan whose segment times are divided by it).
    pub forced: Option<f64>,
}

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

impl ControllerDoc {
    /// Which controller flies, with its settings. A firmware controller refuses the
    /// geometric controller's options (they would be silently unused), and the geometric
    /// one refuses `params`.
    pub fn to_controller(&self) -> Result<ControllerSpec, SpecError> {
        let kind = match self.kind.unwrap_or_default() {
            ControllerKindDoc::Geometric => {
                if self.params.is_some() {
                    return Err(SpecError::combination(
                        "controller.params",
                        "are the firmware controllers' settings: set controller.kind to pid, mellinger or lee",
                    ));
                }
                return Ok(ControllerSpec::Geometric);
            }
            ControllerKindDoc::Pid => FirmwareKind::Pid,
            ControllerKindDoc::Mellinger => FirmwareKind::Mellinger,
            ControllerKindDoc::Lee => FirmwareKind::Lee,
        };
        let geometric_only = [
            ("kp", self.kp.is_some()),
            ("kd", self.kd.is_some()),
            ("kr", self.kr.is_some()),
            ("kw", self.kw.is_some()),
            ("gravity_factor", self.gravity_factor.is_some()),
            ("gyroscopic", self.gyroscopic.is_some()),
            ("feedforward", self.feedforward.is_some()),
            ("time_scaling", self.time_scaling.is_some()),
            ("replan", self.replan.is_some()),
        ];
        if let Some((name, _)) = geometric_only.iter().find(|(_, given)| *given) {
            return Err(SpecError::combination(
                format!("controller.{name}"),
                format!(
                    "is an option of the geometric controller; the {} controller takes the firmware's own settings in controller.params",
                    kind.name()
                ),
            ));
        }
        let mut params = FirmwareParams::default();
        for (name, &value) in self.params.iter().flatten() {
            params.set(name, value).map_err(|e| match e {
                ParamError::Unknown(n) => SpecError::new(
                    format!("controller.params.{n}"),
                    "is not a firmware parameter that quadflight models (docs/REAL.md lists them)",
                ),
                ParamError::Invalid { name, reason } => {
                    SpecError::new(format!("controller.params.{name}"), reason)
                }
            })?;
        }
        Ok(ControllerSpec::Firmware {
            kind,
            params: Box::new(params),
        })
    }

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
