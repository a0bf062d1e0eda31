//! The `quadflight` command: `serve`, `plan`, `fly`, `study`, `twin`, `bench`, `bench-replicas`,
//! `openapi`, `healthcheck`. Parsing and dispatch only; each subcommand lives in
//! `quadflight::cli`.

use clap::{Parser, Subcommand};
use quadflight::cli::{self, Failure, bench, fly, plan, serve, study, twin};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "quadflight",
    version,
    about = "Quadrotor trajectory planning and flight simulation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP/WebSocket service.
    Serve(Box<quadflight::app::ServeArgs>),
    /// Plan a trajectory and print it as JSON.
    Plan(plan::PlanArgs),
    /// Fly a trajectory and print the report.
    Fly(fly::FlyArgs),
    /// Run a study (a campaign of flights from one base document) on every core: one row
    /// per run, in run order, as CSV or JSON lines; progress on standard error.
    Study(study::StudyArgs),
    /// Fly a real log's own setpoints from its first state (its twin) and print how far
    /// the twin is from what really flew.
    Twin(twin::TwinArgs),
    /// Time the standard workloads on this machine.
    Bench(bench::BenchArgs),
    /// Flights per second of one and two replicas on PostgreSQL, beside a single
    /// SQLite replica, and how long a killed replica's flights take to be picked up.
    BenchReplicas(bench::BenchReplicasArgs),
    /// Print the OpenAPI document.
    Openapi,
    /// Exit 0 when the service at `--url` answers `/healthz` (for container health checks).
    Healthcheck(serve::HealthcheckArgs),
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Serve(args) => serve::run(*args),
        Command::Plan(args) => plan::run(args),
        Command::Fly(args) => fly::run(args),
        Command::Study(args) => study::run(args),
        Command::Twin(args) => twin::run(args),
        Command::Bench(args) => bench::run(args),
        Command::BenchReplicas(args) => bench::run_replicas(args),
        Command::Openapi => cli::openapi::run(),
        Command::Healthcheck(args) => serve::healthcheck(args),
    }
}

fn main() -> ExitCode {
    cli::exit_code(run(Cli::parse()))
}
