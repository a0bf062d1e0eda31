//! # quadflight
//!
//! Plans quadrotor trajectories through waypoints, flies them on a simulated Crazyflie 2.0
//! under a geometric controller, streams live state and keeps every run. The
//! specification is the report "Trajectory Tracking with Quadrotor Control"; equation
//! numbers in these docs are that report's.
//!
//! ## Code map
//!
//! Dependencies point one way:
//! `math → model → {sim, control, planner} → flight → {jobs, store} → http → app/main`.
//!
//! | module | job |
//! |---|---|
//! | [`math`] | nalgebra aliases, hat/vee maps (eq. 19), angle helpers; [`math::lanes`], four-`f64` lanes with a portable and an AVX implementation for the inner loops |
//! | [`model`] | vehicle parameters (units and source on every field), rotor geometry and the allocation matrix derived from it, the state |
//! | [`sim`] | rigid-body and rotor dynamics (eqs. 2–8), fixed-step RK4, seeded sensor noise, the checks that end a flight |
//! | [`control`] | the geometric controller (eqs. 9–27) and the rotor mixer |
//! | [`planner`] | waypoint clean-up, time allocation (eq. 28), piecewise polynomials solved with a banded (block-tridiagonal) system, feasibility and envelope |
//! | [`flight`] | the boundary: JSON documents in, validated [`flight::FlightSpec`], [`flight::fly`] with a caller-supplied telemetry sink that can cancel, [`flight::FlightReport`] out; Foxglove channels, schemas and MCAP export ([`flight::foxglove`]) |
//! | [`jobs`] | the worker pool: a bounded queue and worker threads of their own (nice +10 on Linux) that take jobs and fly them, never on the async executor's threads; the live hub |
//! | [`store`] | run results behind the [`store::RunStore`] trait; the embedded default is SQLite, with one writing connection and group commit on a thread of its own |
//! | [`http`] | routes, extractors, the JSON error type, WebSocket streaming (the JSON `live` stream and the Foxglove protocol at `/foxglove`), the OpenAPI document, the embedded dashboard (`static/`) |
//! | [`app`] | configuration, start-up, graceful shutdown (the only place `anyhow` is used) |
//! | [`bench`] | the standard workloads behind `quadflight bench` |
//!
//! ## Invariants
//!
//! - The numerical core (`math`, `model`, `sim`, `control`, `planner`) is pure: no async,
//!   no I/O, no wall clock, no global state. Time comes in as `t` and `dt`; randomness from
//!   a seed. The same spec gives bit-identical output.
//! - Which CPU path runs never changes a result: [`flight::fly`] and the planner's
//!   per-segment kernels run on AVX2 registers where the CPU has them (detected once)
//!   and on plain arrays elsewhere. The lane code is written once against
//!   [`math::lanes::Lanes`], whose operations are lane-wise IEEE arithmetic and exact
//!   comparisons with nothing fused, so both give the same bits (tested op by op, on
//!   whole flights and on plans).
//! - A failed flight is an outcome (`diverged`, `left_bounds`, `timeout`, `cancelled`),
//!   never a panic. Input that can be wrong is checked at the edge (`flight`, `http`) and
//!   every error names its field.
//! - Serde types live in `flight` and `http` only.

pub mod app;
pub mod bench;
pub mod control;
pub mod flight;
pub mod http;
pub mod jobs;
pub mod math;
pub mod model;
pub mod planner;
pub mod sim;
pub mod store;
pub mod world;
