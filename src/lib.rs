//! # quadflight
//!
//! Plans quadrotor trajectories through waypoints, flies them on a simulated Crazyflie 2.0
//! under a geometric controller, streams live state and keeps every run. The
//! specification is the report "Trajectory Tracking with Quadrotor Control"; equation
//! numbers in these docs are that report's.
//!
//! ## Code map
//!
//! Dependencies point one way (a module imports only those to its left; `tests/architecture.rs`
//! checks it on the source):
//!
//! `math → model → {sim, control, planner, world} → flight → {export, study, recording} → jobs → bus → service → http → {config, cli, app} → main`
//! (`world` also reads `planner`'s polynomials),
//! with `store` a leaf that imports nothing of the crate, which `jobs`, `service` and
//! `http` use through its trait.
//!
//! | module | job |
//! |---|---|
//! | [`math`] | nalgebra aliases, hat/vee maps (eq. 19), angle helpers; [`math::lanes`], four-`f64` lanes with a portable and a crate-private AVX2 implementation for the inner loops |
//! | [`model`] | vehicle parameters (units and source on every field; battery, drag and a motor curve optional), the presets (the seed's Crazyflie 2.0, RotorPy's, the Crazyflie 2.1 and 2.1 Brushless from published identification, with deck mass), rotor geometry and the allocation matrix derived from it, the state |
//! | [`sim`] | rigid-body and rotor dynamics (eqs. 2–8) and fixed-step RK4 ([`sim::dynamics`]), seeded sensor noise ([`sim::noise`]), the checks and outcomes that end a flight ([`sim::outcome`]); [`sim::battery`] (a draining 1S LiPo whose voltage caps the rotors), [`sim::wind`] (mean wind, gusts, Dryden turbulence) and [`sim::ground`] (a floor as a contact constraint with friction; touchdown, landing, crash) |
//! | [`control`] | the geometric controller (eqs. 9–27) and the rotor mixer; [`control::firmware`], the Crazyflie firmware's PID cascade, Mellinger and Lee controllers at its loop rates, its power distribution and PWM → thrust map, with parameters by the firmware's own names, what its commander hands them ([`control::firmware::commander`]: a setpoint stream held until the next sample, or trajectory pieces) and the Crazyflie's trajectory formats read into pieces ([`control::firmware::trajectory`]); [`control::time_scaling`], a governor for a reference that waits for the vehicle; [`control::replan`], the minimum-jerk re-plan of the rest of a segment from the vehicle's state |
//! | [`planner`] | waypoint clean-up, time allocation (eq. 28), piecewise polynomials solved with a banded (block-tridiagonal) system, feasibility and envelope |
//! | [`world`] | obstacle maps: exact point/segment/box distances, a block tree, the occupancy grid of a ball's configuration space, 26-connected A* and Dijkstra route search with budgets, line-of-sight shortening, certified Bernstein clearance of polynomial trajectories and their repair |
//! | [`flight`] | the boundary, one job: documents in, a flight out. `flight::doc` holds the JSON documents, one file per section with its check (planner, `reference` (what a real vehicle is told, instead of waypoints), vehicle, controller (geometric or a firmware kind with its `params`), sim, world, waypoints, the whole documents; ranges in `limits`, the [`flight::SpecError`]); `flight::plan` every way into the planner ([`flight::plan_reference`], a reference seen as a plan; [`flight::plan_document`] within the caps, [`flight::plan_parts`] with route search, certified repair, `no_route`/`unsafe_trajectory`; the caller's deadline handed in as an interrupt); `flight::run` the loop ([`flight::fly`]: a `FlightLoop` with one method per stage, reference, control, telemetry, physics, checks; its metrics, frames, re-planning and watches beside it) with a caller-supplied telemetry sink that can cancel and a world checked for contact at every physics step; [`flight::FlightReport`] with a typed [`flight::Outcome`] and the plan's views out |
//! | [`export`] | encodings of what a flight produced, importing `flight` and the core only: the telemetry storage codec ([`export::codec`]: prediction, extras, legacy decoding), Foxglove channels, payloads, scene and MCAP ([`export::foxglove`]), the Crazyflie formats and their import, evaluated as the firmware's high-level commander does ([`export::crazyflie`]) |
//! | [`store`] | run results behind the [`store::RunStore`] trait, with one contract test suite: SQLite (the embedded default; one writing connection, group commit on a thread of its own), PostgreSQL, and an in-memory store; [`store::open`] picks one by URL. Plans, flights, worlds, idempotency keys, and studies with one row per run (keyed by index, so stored at most once). PostgreSQL also has the job queue replicas share ([`store::FlightQueue`]: `SKIP LOCKED` claims under leases, renewal by the holder only, a reaper, results stored only under the current lease, study leases, `LISTEN/NOTIFY`) |
//! | [`jobs`] | the worker pool: a bounded queue and simulation threads of their own (nice +10 on Linux) that fly jobs and store their results (a claimed job's under its lease), never on the async executor's threads; background work ([`jobs::Background`], a study's runs) taken only when no flight waits; the live hub that fans frames out to streams, and holds mirrors of flights flown elsewhere |
//! | [`bus`] | live telemetry across replicas over NATS: a replica streams its flights to the replicas that ask (backlog, then numbered batches and heartbeats), and a mirror in the asker's hub serves its `/live` and `/foxglove` clients; gaps become `lagged`, silence an error |
//! | [`study`] | studies: a base flight document, parameters by dot path, grid / random / Latin hypercube designs and Monte Carlo seeds, expanded into runs that are pure functions of the document and the index (each validated before any flies); the front of the non-dominated completed runs and the objectives' aggregates, built one run at a time in bounded memory ([`study::FrontBuilder`], [`study::AggregateBuilder`]); the CSV table. The CLI's `quadflight study` flies them on every core |
//! | [`recording`] | recorded flights: a real vehicle's log (CSV with a column map and angle units, named columns, or the Crazyflie's SD-card log, decoded with its CRC and every structural error at its byte; thrust from a thrust, rotor-speed or PWM column; battery voltage) checked and bounded, aligned to its plan in time, judged by a simulated flight's rules (collision with the plan's world, loss of control, `tracked`, a smoothed path's length, `truncated`), and turned into the frames and report a simulated flight of that plan has; a log read against its own setpoints, and its twin ([`recording::twin`]: the setpoints flown from the log's first state, scored against the log with the lag of each) |
//! | [`service`] | the application logic that HTTP, the CLI and start-up recovery share: validate, resolve a `plan_id` or `world_id`, store and delete worlds, plan (inline or on the blocking pool; a route search takes one of as many places as memory allows, and stops at its deadline or when the request that asked for it is dropped), reserve a queue place (or, with a shared queue, leave the flight to the claimers: [`service::SharedQueue`] claims while a worker is free, renews, reaps and listens), store and submit, cancel (across replicas too), delete, read frames and plans back, mirror a flight flown elsewhere, export, recover; studies (accept, fly in a window of runs between flights, store in batches, cancel, delete, resume after a restart, keep the front's telemetry). Its [`service::ServiceError`] knows nothing of HTTP |
//! | [`http`] | routes (one module per resource, `/v1/studies` included), extractors, the JSON error type and the one middleware that logs internal errors, the guard that answers a request line too long in that shape ([`http::guard`]), WebSocket streaming (the JSON `live` stream and the Foxglove protocol at `/foxglove`), the OpenAPI document, the embedded dashboard (`static/`) |
//! | [`config`] | the `serve` flags and their environment variables, every default written once, validated into a [`config::Config`] |
//! | [`app`] | start-up (store and its queue, pool, NATS, service, recovery of flights and studies, listener), graceful shutdown, logging: the only place `anyhow` is used; the study figure of `quadflight bench`, which runs a real service, and `quadflight bench-replicas`, which runs replica processes |
//! | [`cli`] | the command line's subcommands, one file each (`plan`, `fly`, `study`, `twin`, `bench`, `serve`, `openapi`), on the same validation, limits and planning as the HTTP API; `main.rs` only parses and dispatches |
//! | [`bench`](mod@bench) | the standard workloads behind `quadflight bench` |
//!
//! A flight request goes: `http::flights::create_flight` parses the body
//! (`http::extract::ApiJson`) → [`service::Service::submit_flight`] validates and plans it
//! (`flight::doc`, `flight::plan`, [`planner`]), takes a queue place and stores it `queued`
//! ([`store::RunStore::insert_flight`]) → a [`jobs`] worker thread flies it
//! ([`flight::fly`] over [`sim`] and [`control`]), streams frames through the hub to
//! `http::live` and `http::foxglove`, and stores the report and telemetry → `GET
//! /v1/flights/{id}` reads it back through the service.
//!
//! ## Invariants
//!
//! - The numerical core (`math`, `model`, `sim`, `control`, `planner`, `world`) is pure: no async,
//!   no I/O, no serde, no wall clock, no global state. Time comes in as `t` and `dt`;
//!   randomness from a seed. The same spec gives bit-identical output.
//! - Which CPU path runs never changes a result: [`flight::fly`] and the planner's
//!   per-segment kernels run on AVX2 registers where the CPU has them (detected once)
//!   and on plain arrays elsewhere. The lane code is written once against
//!   [`math::lanes::Lanes`], whose operations are lane-wise IEEE arithmetic and exact
//!   comparisons with nothing fused, so both give the same bits (tested op by op, on
//!   whole flights and on plans). The AVX2 type cannot be named outside the crate, so
//!   safe code cannot reach AVX2 instructions on a CPU without them.
//! - A failed flight is an outcome (`diverged`, `left_bounds`, `timeout`, `cancelled`),
//!   never a panic. Input that can be wrong is checked at the edge (`flight`, `http`) and
//!   every error names its field.
//! - Serde types live in `flight`, `service` and `http`; the store keeps documents as
//!   opaque JSON text.
//! - Simulations run on the pool's threads and CPU-heavy requests on the blocking pool,
//!   never on the async executor's threads. A study's runs go through the same threads
//!   and never hold a flight back by more than the run in hand.
//! - A study's memory does not grow with its runs: a window of runs in flight, a
//!   quantile sketch, the front's points. Its rows depend only on its document.
//! - Route searches are bounded three ways: voxels and expansions per search (the caps),
//!   searches at once (places sized to memory), and time (a deadline, or the request
//!   going away).
//! - Internal errors are logged once, by `http`'s error middleware; error constructors
//!   do not log.
//! - Replicas share nothing but the database and NATS. A flight's result is written by
//!   the holder of its current lease only, so it is stored once however replicas die;
//!   a study's runs are keyed by index, so a study taken over is stored once too. The
//!   flight itself never waits for NATS.

pub mod app;
pub mod bench;
pub mod bus;
pub mod cli;
pub mod config;
pub mod control;
pub mod export;
pub mod flight;
pub mod http;
pub mod jobs;
pub mod math;
pub mod model;
pub mod planner;
pub mod recording;
pub mod service;
pub mod sim;
pub mod store;
pub mod study;
pub mod world;
