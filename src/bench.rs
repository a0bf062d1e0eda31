//! The standard workloads behind `quadflight bench`: planning at growing sizes and a
//! 10-s flight, timed on this machine with medians over repetitions.
//!
//! This module reads the wall clock; the numerical modules it drives do not.

use crate::flight::{FlightDocument, FlightSpec, Frame, fly, plan_flight, plan_waypoints};
use crate::model::VehicleParams;
use crate::planner::{PlannerOptions, Waypoint};
use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::Serialize;
use std::time::Instant;

/// A reproducible random walk of `n` waypoints with steps of 0.5–2 m (seeded), which the
/// clean-up keeps whole.
pub fn random_waypoints(n: usize, seed: u64) -> Vec<Waypoint> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut u = move || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut p = Vector3::new(0.0, 0.0, 1.0);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(Waypoint {
            position: p,
            yaw: 0.0,
        });
        let dir = Vector3::new(u() - 0.5, u() - 0.5, 0.5 * (u() - 0.5));
        let len = 0.5 + 1.5 * u();
        p += dir.normalize() * len;
    }
    out
}

/// The square climb of the seed-style tests, timed to a 10-s trajectory (2 s a segment).
pub fn ten_second_flight() -> FlightSpec {
    let doc: FlightDocument = serde_json::from_value(serde_json::json!({
        "waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]],
        "planner": {"segment_times": [2.0, 2.0, 2.0, 2.0, 2.0]}
    }))
    .unwrap_or_default();
    doc.to_spec(&crate::flight::Caps::default())
        .unwrap_or_else(|e| unreachable!("the built-in flight is valid: {e}"))
}

/// [`ten_second_flight`] with the models of issue #20 all on: a battery at full charge,
/// a 3 m/s crosswind with moderate Dryden turbulence (acting through body drag, which
/// makes the dynamics the general RK4 of the air-relative velocity), and a reference
/// that waits.
pub fn ten_second_flight_with_battery_wind_and_time_scaling() -> FlightSpec {
    let doc: FlightDocument = serde_json::from_value(serde_json::json!({
        "waypoints": [[0,0,0],[2,0,0],[2,2,0],[2,2,2],[0,2,2],[0,0,2]],
        "planner": {"segment_times": [2.0, 2.0, 2.0, 2.0, 2.0]},
        "vehicle": {"battery": {}, "body_drag": {"quadratic": [6e-4, 6e-4, 6e-4]}},
        "controller": {"time_scaling": {"enabled": true}},
        "sim": {"wind": {"mean": [0, 3, 0], "turbulence": "moderate", "seed": 11}}
    }))
    .unwrap_or_default();
    doc.to_spec(&crate::flight::Caps::default())
        .unwrap_or_else(|e| unreachable!("the built-in flight is valid: {e}"))
}

/// A 20-s figure-8 at 1 m streamed as 100 Hz full-state setpoints (position, velocity,
/// acceleration, as Crazyswarm's `cmdFullState` sends them, so that every controller
/// flies all of it) to the `crazyflie-2.1` preset without motor lag (the geometric
/// controller's default gains are tuned for rotors without it) under `controller` (`geometric`, `pid`,
/// `mellinger` or `lee`), with no telemetry but the ends: the workload of a twin or a
/// calibration's evaluation.
pub fn setpoint_stream_flight(controller: &str) -> FlightSpec {
    let n = 2000;
    let t: Vec<f64> = (0..=n).map(|k| f64::from(k) / 100.0).collect();
    let w = std::f64::consts::TAU / 10.0;
    let at = |tk: f64, d: i32| {
        // the d-th derivative of (0.8 sin wt, 0.4 sin 2wt, 1)
        let (s1, c1) = (w * tk).sin_cos();
        let (s2, c2) = (2.0 * w * tk).sin_cos();
        match d {
            0 => [0.8 * s1, 0.4 * s2, 1.0],
            1 => [0.8 * w * c1, 0.8 * w * c2, 0.0],
            _ => [-0.8 * w * w * s1, -1.6 * w * w * s2, 0.0],
        }
    };
    let position: Vec<[f64; 3]> = t.iter().map(|&tk| at(tk, 0)).collect();
    let velocity: Vec<[f64; 3]> = t.iter().map(|&tk| at(tk, 1)).collect();
    let acceleration: Vec<[f64; 3]> = t.iter().map(|&tk| at(tk, 2)).collect();
    let doc: FlightDocument = serde_json::from_value(serde_json::json!({
        "vehicle": {"preset": "crazyflie-2.1", "motor_lag": false},
        "controller": {"kind": controller},
        "reference": {"kind": "setpoints", "t": t, "position": position,
                      "velocity": velocity, "acceleration": acceleration},
        "sim": {"initial_state": {"position": [0, 0, 1]}, "settle_time_s": 0,
                "telemetry_rate_hz": 0}
    }))
    .unwrap_or_default();
    doc.to_spec(&crate::flight::Caps::default())
        .unwrap_or_else(|e| unreachable!("the built-in flight is valid: {e}"))
}

/// Median of `reps` timings of `f`, in seconds.
pub fn median_secs<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    let mut times: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// One planning measurement.
#[derive(Debug, Serialize)]
pub struct PlanFigure {
    /// Polynomial degree.
    pub degree: usize,
    /// Waypoints planned.
    pub waypoints: usize,
    /// Median time of one `plan` call (ms).
    pub median_ms: f64,
    /// Waypoints per millisecond.
    pub waypoints_per_ms: f64,
    /// Time per waypoint relative to the 1 000-waypoint run of the same degree.
    pub per_waypoint_vs_1000: Option<f64>,
}

/// The flight measurement.
#[derive(Debug, Serialize)]
pub struct FlightFigure {
    /// Simulated seconds per flight (trajectory plus settle).
    pub sim_time_s: f64,
    /// Median wall time of one flight, one core, telemetry at 100 Hz kept in memory (ms).
    pub median_ms: f64,
    /// Simulated seconds per wall second on one core.
    pub realtime_factor_one_core: f64,
    /// Threads used for the all-core figure.
    pub threads: usize,
    /// Flights per second with every thread flying, each recording its frames.
    pub flights_per_s_all_cores: f64,
    /// Frames recorded by one flight (100 Hz).
    pub frames: usize,
    /// Size of its stored telemetry blob (bytes).
    pub telemetry_bytes: usize,
    /// The same frames as a JSON array (bytes), for comparison.
    pub telemetry_json_bytes: usize,
    /// Median time to encode the blob (ms).
    pub telemetry_encode_ms: f64,
}

/// One route-search measurement on the benchmark maze.
#[derive(Debug, Serialize)]
pub struct RouteFigure {
    /// Voxel size (m).
    pub resolution_m: f64,
    /// Voxels of the occupancy grid.
    pub voxels: usize,
    /// Voxels relative to the 0.1 m grid.
    pub voxels_vs_base: f64,
    /// Median time of grid, search, shortening, planning and certified repair (ms).
    pub median_ms: f64,
    /// That time relative to the 0.1 m grid's.
    pub time_vs_base: f64,
    /// Length of the route found (m).
    pub route_length_m: f64,
}

/// The cost of checking a flight against a world.
#[derive(Debug, Serialize)]
pub struct WorldFlightFigure {
    /// Blocks in the world.
    pub blocks: usize,
    /// Median time of the built-in flight without a world (ms).
    pub without_world_ms: f64,
    /// Median time of the same flight in the world (ms).
    pub with_world_ms: f64,
    /// with / without, measured alternately in the same minute.
    pub ratio: f64,
}

/// The cost of the battery, wind and time-scaling models.
#[derive(Debug, Serialize)]
pub struct FeaturesFlightFigure {
    /// Median time of the built-in flight (ms).
    pub default_ms: f64,
    /// Median time of the same waypoints with battery, wind and time scaling (ms).
    pub with_features_ms: f64,
    /// Simulated time of that flight, stretched by the time scaling (s).
    pub with_features_sim_time_s: f64,
    /// with / default, measured alternately in the same minute (target at most 1.5).
    pub ratio: f64,
    /// with / default per simulated second.
    pub ratio_per_sim_second: f64,
}

/// Everything `quadflight bench` measures.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    /// Planning figures.
    pub planning: Vec<PlanFigure>,
    /// Flight figures.
    pub flight: FlightFigure,
    /// Route search plus planning on the 20 × 10 × 3 m maze at 0.1 m and finer.
    pub routes: Vec<RouteFigure>,
    /// A flight checked against 100 blocks.
    pub world_flight: WorldFlightFigure,
    /// A flight with battery, wind and time scaling against the default flight.
    pub features_flight: FeaturesFlightFigure,
}

/// Route search and planning on the benchmark maze, `refine` times finer than 0.1 m:
/// the median time (s), the voxel count and the route length.
fn route_figure(refine: u32, reps: usize) -> (f64, usize, f64) {
    use crate::flight::{PlanInput, PlanParts, WorldSpec, plan_parts};
    let case = crate::world::bench_maze(refine);
    let voxels = crate::world::Obstacles::new(&case.world);
    let voxels = crate::world::OccupancyGrid::build(
        &voxels,
        case.resolution,
        case.margin,
        crate::world::DEFAULT_MAX_VOXELS,
    )
    .map_or(0, |g| g.voxel_count());
    let parts = PlanParts {
        input: PlanInput::Route {
            start: case.start,
            goal: case.goal,
        },
        options: PlannerOptions::default(),
        vehicle: VehicleParams::crazyflie(),
        world: Some(WorldSpec {
            world: case.world.clone(),
            resolution: case.resolution,
            margin: case.margin,
            algorithm: crate::world::Algorithm::AStar,
            allow_unsafe: true,
        }),
    };
    let caps = crate::flight::Caps {
        max_voxels: crate::world::DEFAULT_MAX_VOXELS,
        max_expanded: usize::MAX,
        ..crate::flight::Caps::default()
    };
    let mut length = 0.0;
    let secs = median_secs(reps, || {
        let p = plan_parts(&parts, &caps, &mut || false);
        if let Ok(Some(r)) = p
            .as_ref()
            .map(|p| p.world.as_ref().and_then(|w| w.route.as_ref()))
        {
            length = r.shortened_length_m;
        }
        std::hint::black_box(&p);
    });
    (secs, voxels, length)
}

/// The built-in flight's world: 100 small cubes scattered around its path, none
/// closer to the waypoints' polyline than 0.4 m, so the check runs but nothing is hit.
pub fn hundred_block_world(spec: &FlightSpec) -> crate::world::World {
    use crate::world::{Aabb, Block, World};
    let path: Vec<crate::math::Vec3> = spec.waypoints.iter().map(|w| w.position).collect();
    let near_path = |p: &crate::math::Vec3| {
        path.windows(2).any(|w| {
            let d = w[1] - w[0];
            let t = ((p - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            (p - (w[0] + d * t)).norm() < 0.4 + 0.05 * 3f64.sqrt()
        })
    };
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut blocks = Vec::with_capacity(100);
    while blocks.len() < 100 {
        let c = crate::math::Vec3::new(
            -0.8 + 3.6 * next(),
            -0.8 + 3.6 * next(),
            -0.8 + 3.6 * next(),
        );
        if !near_path(&c) {
            blocks.push(Block {
                aabb: Aabb::new(c.add_scalar(-0.05), c.add_scalar(0.05)),
                color: None,
            });
        }
    }
    World {
        bounds: Aabb::new(
            crate::math::Vec3::new(-1.0, -1.0, -1.0),
            crate::math::Vec3::new(3.0, 3.0, 3.0),
        ),
        blocks,
    }
}

/// Run the standard workloads. `quick` uses fewer repetitions.
pub fn run(quick: bool) -> BenchReport {
    let vehicle = VehicleParams::crazyflie();
    let mut planning = Vec::new();
    for degree in [5usize, 7] {
        let opts = PlannerOptions {
            degree,
            ..PlannerOptions::default()
        };
        let mut base = None;
        for n in [10usize, 100, 1_000, 10_000, 100_000] {
            let wps = random_waypoints(n, 42);
            let reps = match (quick, n) {
                (true, 100_000) => 3,
                (true, _) => 7,
                (false, 100_000) => 9,
                (false, _) => 31,
            };
            let secs = median_secs(reps, || {
                let p = plan_waypoints(&wps, &opts, &vehicle);
                std::hint::black_box(&p);
            });
            let per = secs / n as f64;
            if n == 1_000 {
                base = Some(per);
            }
            planning.push(PlanFigure {
                degree,
                waypoints: n,
                median_ms: secs * 1e3,
                waypoints_per_ms: n as f64 / (secs * 1e3),
                per_waypoint_vs_1000: base.map(|b| per / b),
            });
        }
    }
    let spec = ten_second_flight();
    let plan = plan_flight(&spec).unwrap_or_else(|e| unreachable!("built-in plan: {e}"));
    let sim_time = plan.trajectory.duration() + spec.sim.settle_time_s;
    let reps = if quick { 11 } else { 51 };
    let secs = median_secs(reps, || {
        let mut frames: Vec<Frame> = Vec::with_capacity(1300);
        let r = fly(&spec, &plan, &mut frames);
        std::hint::black_box((&r, &frames));
    });
    let mut frames: Vec<Frame> = Vec::new();
    let _ = fly(&spec, &plan, &mut frames);
    let blob = crate::export::encode_frames(&frames);
    let json_len = serde_json::to_vec(&frames).map_or(0, |v| v.len());
    let encode = median_secs(reps, || {
        std::hint::black_box(crate::export::encode_frames(&frames));
    });
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // long enough (about a second of one core's flights on each thread) that the figure
    // is the machine's sustained rate, comparable with a service run of several seconds;
    // 40 flights (50 ms) varied by ±20 % between runs
    let per_thread = if quick {
        10
    } else {
        ((1.0 / secs).ceil() as usize).clamp(40, 2_000)
    };
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                for _ in 0..per_thread {
                    // frames recorded as in the one-core figure and in the service
                    let mut frames: Vec<Frame> = Vec::with_capacity(1300);
                    let r = fly(&spec, &plan, &mut frames);
                    std::hint::black_box((&r, &frames));
                }
            });
        }
    });
    let all = t0.elapsed().as_secs_f64();

    let mut routes = Vec::new();
    let refines: &[u32] = if quick { &[1, 2] } else { &[1, 2, 4] };
    let mut base: Option<(f64, usize)> = None;
    for &refine in refines {
        let reps = match (quick, refine) {
            (_, 4) => 1,
            (true, _) => 3,
            (false, 1) => 11,
            (false, _) => 3,
        };
        let (t, voxels, length) = route_figure(refine, reps);
        let (t0, v0) = *base.get_or_insert((t, voxels));
        routes.push(RouteFigure {
            resolution_m: 0.1 / f64::from(refine),
            voxels,
            voxels_vs_base: voxels as f64 / v0.max(1) as f64,
            median_ms: t * 1e3,
            time_vs_base: t / t0,
            route_length_m: length,
        });
    }

    // with and without the world, alternately, so both see the same machine
    let mut in_world = spec.clone();
    let world = hundred_block_world(&spec);
    in_world.world = Some(crate::flight::FlightWorld {
        world,
        collision_radius_m: crate::flight::DEFAULT_COLLISION_RADIUS_M,
    });
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        for (spec, out) in [(&spec, &mut without), (&in_world, &mut with)] {
            let t = Instant::now();
            let mut frames: Vec<Frame> = Vec::with_capacity(1300);
            let r = fly(spec, &plan, &mut frames);
            std::hint::black_box((&r, &frames));
            out.push(t.elapsed().as_secs_f64());
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (w, wo) = (median(&mut with), median(&mut without));

    // with and without battery, wind and time scaling, alternately
    let featured = ten_second_flight_with_battery_wind_and_time_scaling();
    let featured_plan =
        plan_flight(&featured).unwrap_or_else(|e| unreachable!("built-in plan: {e}"));
    let time_one = |spec: &FlightSpec, plan: &crate::planner::Plan| {
        let t = Instant::now();
        let mut frames: Vec<Frame> = Vec::with_capacity(2600);
        let r = fly(spec, plan, &mut frames);
        std::hint::black_box((&r, &frames));
        (t.elapsed().as_secs_f64(), r.map_or(0.0, |r| r.sim_time_s))
    };
    let (mut with_f, mut plain) = (Vec::new(), Vec::new());
    let mut featured_sim_time = 0.0;
    for _ in 0..reps {
        plain.push(time_one(&spec, &plan).0);
        let (t, sim) = time_one(&featured, &featured_plan);
        with_f.push(t);
        featured_sim_time = sim;
    }
    let (fw, fp) = (median(&mut with_f), median(&mut plain));
    BenchReport {
        features_flight: FeaturesFlightFigure {
            default_ms: fp * 1e3,
            with_features_ms: fw * 1e3,
            with_features_sim_time_s: featured_sim_time,
            ratio: fw / fp,
            ratio_per_sim_second: (fw / featured_sim_time.max(1e-9)) / (fp / sim_time),
        },
        routes,
        world_flight: WorldFlightFigure {
            blocks: 100,
            without_world_ms: wo * 1e3,
            with_world_ms: w * 1e3,
            ratio: w / wo,
        },
        planning,
        flight: FlightFigure {
            sim_time_s: sim_time,
            median_ms: secs * 1e3,
            realtime_factor_one_core: sim_time / secs,
            threads,
            flights_per_s_all_cores: (threads * per_thread) as f64 / all,
            frames: frames.len(),
            telemetry_bytes: blob.len(),
            telemetry_json_bytes: json_len,
            telemetry_encode_ms: encode * 1e3,
        },
    }
}

/// A human-readable rendering of the report.
pub fn render(r: &BenchReport) -> String {
    let mut s = String::from(
        "planning (median of repetitions)\n degree  waypoints   time [ms]   waypoints/ms   per-waypoint vs 1000\n",
    );
    for p in &r.planning {
        s.push_str(&format!(
            " {:>6}  {:>9}  {:>10.4}  {:>13.0}   {}\n",
            p.degree,
            p.waypoints,
            p.median_ms,
            p.waypoints_per_ms,
            p.per_waypoint_vs_1000
                .map_or("-".to_string(), |x| format!("{x:.2}"))
        ));
    }
    let f = &r.flight;
    s.push_str(&format!(
        "flight: {:.1} s simulated in {:.3} ms on one core ({:.0}x real time); {:.0} flights/s on {} threads\n",
        f.sim_time_s, f.median_ms, f.realtime_factor_one_core, f.flights_per_s_all_cores, f.threads
    ));
    s.push_str(&format!(
        "telemetry: {} frames stored in {} bytes ({} as JSON), encoded in {:.3} ms\n",
        f.frames, f.telemetry_bytes, f.telemetry_json_bytes, f.telemetry_encode_ms
    ));
    s.push_str(
        "route search + planning, 20 x 10 x 3 m maze (grid, A*, shortening, plan, certified repair)\n resolution [m]     voxels  x base   time [ms]  x base   route [m]\n",
    );
    for r in &r.routes {
        s.push_str(&format!(
            " {:>14}  {:>9}  {:>6.0}  {:>10.1}  {:>6.1}  {:>9.2}\n",
            r.resolution_m,
            r.voxels,
            r.voxels_vs_base,
            r.median_ms,
            r.time_vs_base,
            r.route_length_m
        ));
    }
    let w = &r.world_flight;
    s.push_str(&format!(
        "flight in a world of {} blocks: {:.3} ms vs {:.3} ms without ({:.2}x)\n",
        w.blocks, w.with_world_ms, w.without_world_ms, w.ratio
    ));
    let f = &r.features_flight;
    s.push_str(&format!(
        "flight with battery, wind (moderate turbulence) and time scaling: {:.3} ms vs {:.3} ms \
         ({:.2}x; {:.1} s simulated, {:.2}x per simulated second)\n",
        f.with_features_ms,
        f.default_ms,
        f.ratio,
        f.with_features_sim_time_s,
        f.ratio_per_sim_second
    ));
    s
}
