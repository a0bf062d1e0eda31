//! `quadflight fly`: plan a document as the service does, fly it and print the report;
//! the telemetry to a file on request.

use super::Failure;
use super::io::{out, read_document, to_json};
use crate::flight::{self, Caps, FlightReport, Frame, SpecError};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

/// The arguments of `quadflight fly`.
#[derive(Args)]
pub struct FlyArgs {
    /// Flight document (JSON), a world map with `start` and `goal` (the MEAM 620 and
    /// RotorPy format), or plain `x y z [yaw]` rows; `-` reads standard input.
    file: PathBuf,
    /// A world map (JSON) to fly in, beside the waypoints of `file`.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Write every telemetry frame here: `.csv`, `.json` or `.mcap` (Foxglove: pose,
    /// transform, planned path, scene and scalar telemetry on simulated time) by
    /// extension.
    #[arg(long)]
    telemetry: Option<PathBuf>,
    /// Fly this setpoint stream (CSV with a header row: `t,x,y,z[,yaw]`, times in
    /// seconds, yaw in radians unless `--yaw-unit deg`) as the document's `reference`;
    /// the document then gives the vehicle, controller and sim.
    #[arg(long, conflicts_with = "crazyswarm_csv")]
    setpoints: Option<PathBuf>,
    /// The unit of the `yaw` column of `--setpoints`.
    #[arg(long, value_enum, default_value_t = YawUnit::Rad)]
    yaw_unit: YawUnit,
    /// Fly this Crazyswarm trajectory CSV (`Duration,x^0,...,yaw^7`) as the document's
    /// `reference`, as the firmware's high-level commander flies it.
    #[arg(long)]
    crazyswarm_csv: Option<PathBuf>,
    /// With `--crazyswarm-csv`: every duration multiplied by this (Crazyswarm's
    /// TIMESCALE).
    #[arg(long, requires = "crazyswarm_csv")]
    time_scale: Option<f64>,
    /// With `--crazyswarm-csv`: shift the trajectory to start where the vehicle starts
    /// (`sim.initial_state.position`).
    #[arg(long, requires = "crazyswarm_csv")]
    relative: bool,
    /// Output format of the report.
    #[arg(long, value_enum, default_value_t = Format::Json)]
    format: Format,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum YawUnit {
    Rad,
    Deg,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Json,
    Table,
}

/// Run `quadflight fly`.
pub fn run(args: FlyArgs) -> Result<(), Failure> {
    let mut doc = read_document(&args.file, args.world.as_deref())?;
    if let Some(reference) = reference_of(&args)? {
        if doc.reference.is_some() {
            return Err(Failure::Input(SpecError::combination(
                "reference",
                "the document has a reference already; give it there or on the command line, \
                 not both",
            )));
        }
        doc.reference = Some(reference);
    }
    let spec = doc.to_spec(&Caps::default())?;
    if let Some(path) = &args.telemetry {
        // a wrong extension is an input error before any work is done
        check_telemetry_path(path)?;
    }
    let plan = match &spec.reference {
        Some(_) => flight::plan_flight(&spec)?,
        None => {
            crate::service::plan_document(
                &doc.plan_document(),
                &Caps::default(),
                &Default::default(),
            )?
            .0
            .plan
        }
    };
    let mut frames: Vec<Frame> = Vec::new();
    let report = flight::fly(&spec, &plan, &mut frames)?;
    if let Some(path) = args.telemetry {
        write_telemetry(&path, &frames, &plan, &spec, &report)?;
    }
    match args.format {
        Format::Json => out(&format!("{}\n", to_json(&report)?))?,
        Format::Table => out(&table(&report))?,
    }
    Ok(())
}

/// The reference the command line gives, read from its file.
fn reference_of(args: &FlyArgs) -> Result<Option<flight::ReferenceDoc>, Failure> {
    let read = |path: &Path, flag: &str| {
        std::fs::read_to_string(path).map_err(|e| {
            Failure::Input(SpecError::new(
                flag,
                format!("cannot read {}: {e}", path.display()),
            ))
        })
    };
    if let Some(path) = &args.setpoints {
        let text = read(path, "--setpoints")?;
        let doc = flight::setpoints_from_csv(&text, args.yaw_unit == YawUnit::Deg)
            .map_err(Failure::Input)?;
        return Ok(Some(doc));
    }
    if let Some(path) = &args.crazyswarm_csv {
        let csv = read(path, "--crazyswarm-csv")?;
        return Ok(Some(
            flight::CrazyswarmCsvDoc {
                csv,
                time_scale: args.time_scale,
                relative: args.relative.then_some(true),
            }
            .into(),
        ));
    }
    Ok(None)
}

/// Flight id of CLI flights in MCAP files (topics `/flights/local/...`).
const CLI_FLIGHT_ID: &str = "local";

pub(crate) fn check_telemetry_path(path: &Path) -> Result<(), Failure> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    if matches!(ext, "csv" | "json" | "mcap") {
        Ok(())
    } else {
        Err(Failure::Input(SpecError::new(
            "--telemetry",
            format!("unknown extension {ext:?}; use .csv, .json or .mcap"),
        )))
    }
}

pub(crate) fn write_telemetry(
    path: &Path,
    frames: &[Frame],
    plan: &crate::planner::Plan,
    spec: &flight::FlightSpec,
    report: &FlightReport,
) -> Result<(), Failure> {
    check_telemetry_path(path)?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let body = match ext {
        "csv" => flight::frames_to_csv(frames).into_bytes(),
        "json" => serde_json::to_vec(frames)
            .map_err(|e| Failure::Other(format!("cannot encode telemetry: {e}")))?,
        _ => {
            // simulated time from 0: the same flight gives the same file; the scene shows
            // the world it flew in and where it collided
            let extras = crate::export::foxglove::SceneExtras::of_flight(spec, Some(report));
            crate::export::foxglove::to_mcap_with(
                CLI_FLIGHT_ID,
                plan,
                frames,
                0,
                &Default::default(),
                &extras,
            )
            .map_err(|e| Failure::Other(e.to_string()))?
        }
    };
    std::fs::write(path, body)
        .map_err(|e| Failure::Other(format!("cannot write {}: {e}", path.display())))
}

/// The report as a two-column table.
fn table(r: &FlightReport) -> String {
    let rows: [(&str, String); 13] = [
        ("outcome", r.outcome.as_str().to_string()),
        // the one-word verdict: completed, and every kept waypoint passed within tolerance
        ("tracked", r.tracked.to_string()),
        ("distance flown [m]", format!("{:.4}", r.distance_flown_m)),
        (
            "planned distance [m]",
            format!("{:.4}", r.planned_distance_m),
        ),
        ("flight time [s]", format!("{:.4}", r.flight_time_s)),
        ("average speed [m/s]", format!("{:.4}", r.average_speed_mps)),
        (
            "position RMS error [m]",
            format!("{:.4}", r.position_rms_error_m),
        ),
        (
            "position max error [m]",
            format!("{:.4}", r.position_max_error_m),
        ),
        ("waypoint max miss [m]", opt4(r.waypoint_max_miss_m)),
        (
            "final position error [m]",
            format!("{:.4}", r.final_position_error_m),
        ),
        ("saturated fraction", format!("{:.4}", r.saturated_fraction)),
        ("envelope excess [m]", opt4(r.envelope_excess_m)),
        (
            "plan feasible",
            r.plan_feasible.map_or("-".to_string(), |f| f.to_string()),
        ),
    ];
    let mut text: String = rows.iter().map(|(k, v)| format!("{k:<26} {v}\n")).collect();
    if let Some(c) = r.min_clearance_m {
        text += &format!("{:<26} {}\n", "collided", r.collided);
        text += &format!("{:<26} {c:.4}\n", "min clearance [m]");
    }
    text += &format!("{:<26} {}\n", "stopped at goal", r.stopped_at_goal);
    // the figures of the opt-in models, when the flight had them
    for (name, value) in [
        ("battery charge at end", r.battery_soc_end),
        ("battery min voltage [V]", r.battery_min_voltage_v),
        ("energy used [J]", r.energy_used_j),
        ("mean wind [m/s]", r.wind_mean_mps),
        ("time stretch", r.time_stretch),
        ("time scaling active", r.time_scaling_active_fraction),
    ] {
        if let Some(v) = value {
            text += &format!("{name:<26} {v:.4}\n");
        }
    }
    if r.replans > 0 {
        text += &format!("{:<26} {}\n", "replans", r.replans);
    }
    text
}

/// A figure the report may not have (`-` for null).
fn opt4(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.4}"))
}
