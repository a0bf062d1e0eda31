//! `quadflight twin`: fly a real log's own setpoints from its first state with a given
//! vehicle and controller, and print how far the twin is from what really flew.

use super::Failure;
use super::fly::{check_telemetry_path, write_telemetry};
use super::io::{out, read_checked, to_json};
use crate::flight::{
    self, Caps, ControllerKindDoc, FlightDocument, FlightReport, Frame, SpecError,
};
use crate::recording::twin::{TwinComparison, compare_twin, twin_of};
use crate::recording::{AngleUnit, ColumnMap, Layout, ReadOptions, Recording, parse_csv};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::path::PathBuf;

/// The arguments of `quadflight twin`.
#[derive(Args)]
pub struct TwinArgs {
    /// The real flight's log (CSV with a header row), with its setpoints
    /// (`sp_x, sp_y, sp_z`, optionally `sp_yaw` in degrees) and its measured path
    /// (`t, x, y, z`, and if logged `vx..`, `qx..qw`, `p, q, r`).
    log: PathBuf,
    /// The controller the real vehicle ran.
    #[arg(long, value_enum, default_value_t = Kind::Pid)]
    controller: Kind,
    /// Which log column holds each quantity: a JSON file (`{"x": "px", "sp_x":
    /// "sp_ctrltarget_x", ...}`) or inline pairs (`x:px,y:py`).
    #[arg(long)]
    map: Option<String>,
    /// The unit of the log's angles and body rates.
    #[arg(long, value_enum, default_value_t = Unit::Rad)]
    angle_unit: Unit,
    /// A flight document giving the vehicle, the controller's `params` and the sim
    /// (default: the `crazyflie-2.1` preset and the controller's firmware defaults).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// The scored span `FROM,TO` in seconds from the first setpoint (default: see
    /// docs/REAL.md).
    #[arg(long, value_parser = parse_window)]
    window: Option<[f64; 2]>,
    /// Write the twin's telemetry here (`.csv`, `.json` or `.mcap`).
    #[arg(long)]
    telemetry: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Geometric,
    Pid,
    Mellinger,
    Lee,
}

#[derive(Clone, Copy, ValueEnum)]
enum Unit {
    Rad,
    Deg,
}

fn parse_window(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [a, b] = parts.as_slice() else {
        return Err("give FROM,TO in seconds".into());
    };
    let num = |x: &str| {
        x.parse::<f64>()
            .map_err(|_| format!("{x:?} is not a number"))
    };
    Ok([num(a)?, num(b)?])
}

/// What `quadflight twin` prints.
#[derive(Serialize)]
struct TwinOutput<'a> {
    comparison: TwinComparison,
    report: &'a FlightReport,
    /// The twin's flight document (its reference left out: it is the log's setpoints).
    document: serde_json::Value,
}

fn input(field: &str, e: impl std::fmt::Display) -> Failure {
    Failure::Input(SpecError::new(field, e.to_string()))
}

/// Run `quadflight twin`.
pub fn run(args: TwinArgs) -> Result<(), Failure> {
    let map = match &args.map {
        None => ColumnMap::default(),
        Some(m) => {
            let text = if m.trim_start().starts_with('{') || m.contains(':') {
                m.clone()
            } else {
                read_checked(&PathBuf::from(m))?
            };
            ColumnMap::parse(&text).map_err(|e| input(&format!("--map: {}", e.field), e.message))?
        }
    };
    if let Some(path) = &args.telemetry {
        check_telemetry_path(path)?;
    }
    let text = read_checked(&args.log)?;
    let columns = parse_csv(&text, &map).map_err(|e| input(&e.field, &e.message))?;
    let options = ReadOptions {
        map,
        angles: match args.angle_unit {
            Unit::Rad => AngleUnit::Rad,
            Unit::Deg => AngleUnit::Deg,
        },
    };
    let log =
        Recording::new(&columns, Layout::Csv, &options).map_err(|e| input(&e.field, &e.message))?;
    let mut base: FlightDocument = match &args.vehicle {
        Some(path) => flight::flight_document_from_text(&read_checked(path)?)?,
        None => FlightDocument::default(),
    };
    if base.vehicle.is_none() {
        base.vehicle = Some(flight::VehicleDoc {
            preset: Some("crazyflie-2.1".into()),
            ..Default::default()
        });
    }
    let mut controller = base.controller.take().unwrap_or_default();
    controller.kind = Some(match args.controller {
        Kind::Geometric => ControllerKindDoc::Geometric,
        Kind::Pid => ControllerKindDoc::Pid,
        Kind::Mellinger => ControllerKindDoc::Mellinger,
        Kind::Lee => ControllerKindDoc::Lee,
    });
    base.controller = Some(controller);
    let twin = twin_of(&log, &base, args.window).map_err(|e| input(&e.field, &e.message))?;
    let spec = twin.document.to_spec(&Caps::default())?;
    let plan = flight::plan_flight(&spec)?;
    let mut frames: Vec<Frame> = Vec::new();
    let report = flight::fly(&spec, &plan, &mut frames)?;
    let comparison = compare_twin(&log, &twin, &frames, report.outcome.as_str())
        .map_err(|e| input(&e.field, &e.message))?;
    if let Some(path) = &args.telemetry {
        write_telemetry(path, &frames, &plan, &spec, &report)?;
    }
    let mut document = serde_json::to_value(&twin.document)
        .map_err(|e| Failure::Other(format!("cannot encode the document: {e}")))?;
    if let Some(obj) = document.as_object_mut() {
        obj.remove("reference");
    }
    out(&format!(
        "{}\n",
        to_json(&TwinOutput {
            comparison,
            report: &report,
            document,
        })?
    ))
}
