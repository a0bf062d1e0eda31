//! What a flight under a commander's reference or a firmware controller adds to the
//! loop: the rotor command of either controller, the reference of a setpoint, and the
//! warm-up before t = 0.

use super::{FlightLoop, RotorCommand, control};
use crate::control::firmware::{FirmwareController, Setpoint};
use crate::control::{Controller, Reference};
use crate::math::lanes::Lanes;
use crate::math::{Vec3, Vec4};
use crate::model::State;
use crate::sim::{Battery, Dynamics, squares};

/// The rotor command of a control update: the firmware controller's when the flight has
/// one, else the geometric controller's.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn command<L: Lanes>(
    firmware: Option<&mut FirmwareController>,
    controller: &Controller,
    dynamics: &Dynamics,
    t: f64,
    measured: &State,
    r: &Reference,
    setpoint: Option<&Setpoint>,
    supply_v: Option<f64>,
) -> RotorCommand {
    match firmware {
        None => control::<L>(controller, dynamics, measured, r),
        Some(fc) => firmware_control::<L>(fc, dynamics, t, measured, setpoint, supply_v),
    }
}

/// A firmware controller's update towards `setpoint` (none yet: the motors stay off,
/// as the firmware's are before its first setpoint), the rotor limits, and the drive.
#[inline(always)]
fn firmware_control<L: Lanes>(
    controller: &mut FirmwareController,
    dynamics: &Dynamics,
    t: f64,
    measured: &State,
    setpoint: Option<&Setpoint>,
    supply_v: Option<f64>,
) -> RotorCommand {
    let Some(sp) = setpoint else {
        return RotorCommand {
            speeds: Vec4::zeros(),
            drive: dynamics.drive_of_squares::<L>(&[0.0; 4]),
            saturated: false,
            u1: 0.0,
            u2: Vec3::zeros(),
        };
    };
    let out = controller.update(t, measured, sp, supply_v);
    let (speeds, n) = dynamics.clamp_command(&out.rotor_speeds);
    RotorCommand {
        speeds,
        drive: dynamics.drive_of_squares::<L>(&squares(&speeds)),
        saturated: out.capped || n > 0,
        u1: out.rotor_thrusts.sum(),
        u2: Vec3::zeros(),
    }
}

/// The reference of a commander's setpoint: what it does not carry is zero.
pub(super) fn setpoint_reference(s: &Setpoint) -> Reference {
    Reference {
        position: s.position,
        velocity: s.velocity.unwrap_or_default(),
        acceleration: s.acceleration.unwrap_or_default(),
        yaw: s.yaw.unwrap_or(0.0),
        ..Reference::default()
    }
}

impl<L: Lanes> FlightLoop<'_, L> {
    /// Hover towards the first setpoint (or the plan's start) for `sim.warmup_s` before
    /// t = 0, in still air and without sensor noise, so the controller's integrators
    /// and the motors settle; nothing is measured or sent. The battery drains as it
    /// would.
    pub(super) fn warmup(&mut self) {
        let steps = (self.spec.sim.warmup_s / self.dt).round() as u64;
        if steps == 0 {
            return;
        }
        let r0 = match self.commander {
            Some(c) => {
                self.setpoint = c.at(0.0, &mut 0);
                self.setpoint.as_ref().map_or(self.r, setpoint_reference)
            }
            None => self.references.full_at(&self.plan.trajectory, 0.0),
        };
        let every = u64::from(self.spec.sim.control_every.max(1));
        for j in 0..steps {
            let t = (j as f64 - steps as f64) * self.dt;
            if j % every == 0 {
                let supply = self.battery.as_ref().map(Battery::voltage);
                self.command = command::<L>(
                    self.firmware.as_deref_mut(),
                    &self.controller,
                    &self.dynamics,
                    t,
                    &self.state,
                    &r0,
                    self.setpoint.as_ref(),
                    supply,
                );
            }
            self.physics();
        }
        // a crash while warming up is not the flight's
        self.impact = None;
        self.metrics.restart(&self.state);
    }
}
