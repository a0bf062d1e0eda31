//! The `vehicle` section: a preset and its overrides, the battery and the drag, and
//! their check into [`VehicleParams`](crate::model::VehicleParams).

use super::error::SpecError;
use super::limits::{MIN_INERTIA, finite_in, vec3_in};
use super::schema;
use crate::model::{BatteryParams, BodyDrag, RotorDrag, VehicleParams, plus_layout, x_layout};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Vehicle selection and overrides. All optional; the preset supplies the rest.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleDoc {
    /// `crazyflie` (default, the seed's "+" model) or `crazyflie-x` (RotorPy's parameters).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<schema::Preset>, inline)]
    pub preset: Option<String>,
    /// Rotor layout, `plus` or `x`; default the preset's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub layout: Option<LayoutDoc>,
    /// Mass (kg), 0.001–1000: a gram to a tonne.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.001, maximum = 1000.0)]
    pub mass_kg: Option<f64>,
    /// Mass added to the preset (decks, markers, a bigger battery) at the centre of mass
    /// (kg), 0–1000; added to `mass_kg` (or the preset's mass), the inertia unchanged.
    /// Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1000.0)]
    pub deck_mass_kg: Option<f64>,
    /// Principal inertia [Ixx, Iyy, Izz] (kg·m²), each 1e-9–1000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::Inertia; 3]>, inline, min_items = 3, max_items = 3)]
    pub inertia: Option<[f64; 3]>,
    /// Arm length (m), 0.005–10.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.005, maximum = 10.0)]
    pub arm_length_m: Option<f64>,
    /// Thrust coefficient (N/(rad/s)²), 1e-12–0.01 (the Crazyflie's is 6.1e-8).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-12, maximum = 0.01)]
    pub k_f: Option<f64>,
    /// Yaw-moment coefficient (N·m/(rad/s)²), 1e-14–0.001 (the Crazyflie's is 1.5e-9).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-14, maximum = 0.001)]
    pub k_m: Option<f64>,
    /// Lowest rotor speed (rad/s), 0–100 000 and below `rotor_speed_max`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100000.0)]
    pub rotor_speed_min: Option<f64>,
    /// Highest rotor speed (rad/s), at most 100 000.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub rotor_speed_max: Option<f64>,
    /// Gravity (m/s²), at most 100.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub gravity: Option<f64>,
    /// Model first-order motor lag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_lag: Option<bool>,
    /// Motor time constant (s), 0.0001–10; implies `motor_lag` unless it is false.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0001, maximum = 10.0)]
    pub motor_time_constant_s: Option<f64>,
    /// Model rotor drag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_drag: Option<bool>,
    /// In-plane rotor drag coefficient (N·s/m per rad/s), 0–0.01.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 0.01)]
    pub k_d: Option<f64>,
    /// Axial rotor drag coefficient (N·s/m per rad/s), 0–0.01.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 0.01)]
    pub k_z: Option<f64>,
    /// Radius of the sphere that must not touch a block or leave a world's bounds (m),
    /// at most 10. Default 0.1 (the Crazyflie 2.0 with propellers spans about 0.07 m
    /// from its centre).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub collision_radius_m: Option<f64>,
    /// A draining one-cell LiPo whose loaded voltage caps the rotor speeds. Absent: the
    /// seed's ideal supply.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub battery: Option<BatteryDoc>,
    /// Airframe drag against the air-relative velocity (what wind pushes on besides the
    /// rotor drag). Absent: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub body_drag: Option<BodyDragDoc>,
}

/// The battery (a 1S LiPo; see docs/ENGINE.md). All optional; defaults are the
/// Crazyflie 2.x pack's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BatteryDoc {
    /// Capacity (mAh), at most 100 000. Default 250.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub capacity_mah: Option<f64>,
    /// State of charge at the start, 0 (empty) to 1 (full). Default 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub soc: Option<f64>,
    /// Internal resistance of cell, protection and wiring (Ω), at most 10. Default 0.12.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub internal_resistance_ohm: Option<f64>,
    /// Firmware battery compensation: the same thrust at any voltage until the available
    /// maximum falls below the command. Default true.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compensation: Option<bool>,
    /// Efficiency from rotor shaft power to battery power, (0, 1]. Default 0.25.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub efficiency: Option<f64>,
    /// Rotor drag-torque coefficient for the power draw (N·m/(rad/s)²), at most 1;
    /// default the vehicle's k_m.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub torque_coefficient: Option<f64>,
    /// Constant draw of the electronics (A), at most 100. Default 0.1.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 100.0)]
    pub electronics_current_a: Option<f64>,
    /// Loaded voltage below which the pack is depleted (V), at most 5. Default 3.0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 5.0)]
    pub cutoff_voltage_v: Option<f64>,
    /// Supply voltage the uncompensated duty is computed for (V), at most 5. Default 4.2.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 5.0)]
    pub reference_voltage_v: Option<f64>,
}

/// Body drag `F = −linear ∘ v − quadratic ∘ |v| ∘ v` per body axis, v the air-relative
/// velocity in the body frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BodyDragDoc {
    /// Linear coefficients along b₁, b₂, b₃ (N·s/m), each 0–100. Default 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::DragCoefficient; 3]>, inline, min_items = 3, max_items = 3)]
    pub linear: Option<[f64; 3]>,
    /// Quadratic coefficients along b₁, b₂, b₃ (N·s²/m²), each 0–100. Default 0 (about
    /// 6e-4 for a Crazyflie-sized frame).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<[schema::DragCoefficient; 3]>, inline, min_items = 3, max_items = 3)]
    pub quadratic: Option<[f64; 3]>,
}

/// Rotor layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LayoutDoc {
    /// Rotors on ±x and ±y (seed eq. 4).
    Plus,
    /// Rotors at 45°.
    X,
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
        let deck_mass_kg = check("deck_mass_kg", self.deck_mass_kg, 0.0, 1e3, false)?;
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
        let was_plus = p.rotors == plus_layout(p.arm_length_m);
        let old_arm = p.arm_length_m;
        set(arm_length_m, &mut p.arm_length_m);
        p.rotors = match self.layout {
            Some(LayoutDoc::Plus) => plus_layout(p.arm_length_m),
            Some(LayoutDoc::X) => x_layout(p.arm_length_m),
            None if was_x => x_layout(p.arm_length_m),
            None if was_plus => plus_layout(p.arm_length_m),
            // a preset of its own layout (the Crazyflie 2.1's motor order) keeps it, scaled
            // to the arm length
            None => p.rotors.map(|mut r| {
                r.position *= p.arm_length_m / old_arm;
                r
            }),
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
        if let Some(d) = deck_mass_kg {
            p = p.with_deck_mass(d);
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
