//! Every way into the planner: a flight spec's waypoints, validated plan parts (without a
//! world as the planner does; in a world through a searched route or the user's
//! waypoints, repaired until every point keeps the margin, or the reason it cannot), and
//! a whole plan document within the service's caps.
//!
//! Pure like the numerical core: the only outside input is `interrupt`, which the
//! caller ties to a deadline.

use super::doc::{
    Caps, FlightSpec, PlanDocument, PlanInput, PlanParts, SpecError, SpecErrorKind, WorldSpec,
};
use super::report::{Planned, RouteView, UnsafeSegmentView, WorldPlanView};
use crate::control::firmware::commander::CommanderReference;
use crate::math::Vec3;
use crate::model::VehicleParams;
use crate::planner::{
    Continuity, Envelope, Feasibility, PiecewisePolynomial as Trajectory, Plan, PlannerOptions,
    ThrustLimit, Waypoint, plan,
};
use crate::world::{
    GridError, Obstacle, Obstacles, OccupancyGrid, RepairOptions, SearchOptions, SearchScratch,
    Verdict, find_route, polyline_length, repair,
};

/// A trajectory is safe when it keeps the margin less this (m): a point exactly at the
/// margin (a start on the margin's edge, a segment that grazes it) cannot be certified
/// by bounds that converge towards it, and a millimetre is far below what any vehicle
/// tracks.
pub const CERTIFY_SLACK_M: f64 = 1e-3;

/// The thrust limit of a vehicle for the planner's feasibility check.
pub fn thrust_limit(v: &crate::model::VehicleParams) -> ThrustLimit {
    ThrustLimit {
        mass_kg: v.mass_kg,
        gravity_mps2: v.gravity,
        max_thrust_n: v.max_collective_thrust(),
    }
}

/// Plan the trajectory for a set of waypoints and a vehicle.
pub fn plan_waypoints(
    waypoints: &[Waypoint],
    options: &PlannerOptions,
    vehicle: &crate::model::VehicleParams,
) -> Result<Plan, SpecError> {
    Ok(plan(waypoints, options, &thrust_limit(vehicle))?)
}

/// Plan the trajectory of a flight spec; for a flight with a `reference`, the view of
/// the reference as a plan ([`plan_reference`]).
pub fn plan_flight(spec: &FlightSpec) -> Result<Plan, SpecError> {
    match &spec.reference {
        Some(r) => Ok(plan_reference(r, &spec.vehicle)),
        None => plan_waypoints(&spec.waypoints, &spec.planner, &spec.vehicle),
    }
}

/// Most segments of the plan that shows a setpoint stream: a longer stream is shown
/// through every k-th sample (the flight flies every sample).
pub const MAX_STREAM_VIEW_SEGMENTS: usize = 10_000;

/// A reference seen as a plan, for the views and the report: no waypoints (so the
/// metrics that need them are null), the path the reference draws and its length, and
/// for trajectory pieces the thrust they need (a stream carries no acceleration: its
/// peak thrust is 0 here and null in the report). A stream is drawn through its samples
/// (at most [`MAX_STREAM_VIEW_SEGMENTS`] segments, straight between samples); pieces
/// are the pieces themselves, stretched and shifted as they were started. The flight
/// itself flies the reference, not this plan.
pub fn plan_reference(reference: &CommanderReference, vehicle: &VehicleParams) -> Plan {
    let limit = thrust_limit(vehicle);
    let g = Vec3::new(0.0, 0.0, vehicle.gravity);
    let mut peak = (0.0f64, 0.0f64);
    let mut peak_speed = 0.0f64;
    let mut peak_accel = 0.0f64;
    let (trajectory, distance) = match reference {
        CommanderReference::Stream(s) => {
            let n = s.t.len();
            let stride = n.div_ceil(MAX_STREAM_VIEW_SEGMENTS).max(1);
            let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
            if idx.last() != Some(&(n - 1)) {
                idx.push(n - 1);
            }
            let yaw = |i: usize| s.yaw.as_ref().map_or(0.0, |y| y[i]);
            let mut starts = Vec::new();
            let mut durations = Vec::new();
            let mut coefficients = Vec::new();
            for w in idx.windows(2) {
                let (a, b) = (w[0], w[1]);
                let d = s.t[b] - s.t[a];
                starts.push(s.t[a]);
                durations.push(d);
                let pa = [s.position[a].x, s.position[a].y, s.position[a].z, yaw(a)];
                let pb = [s.position[b].x, s.position[b].y, s.position[b].z, yaw(b)];
                for axis in 0..4 {
                    coefficients.extend([pa[axis], (pb[axis] - pa[axis]) / d, 0.0, 0.0]);
                }
            }
            let first = [s.position[0].x, s.position[0].y, s.position[0].z, yaw(0)];
            let last = [
                s.position[n - 1].x,
                s.position[n - 1].y,
                s.position[n - 1].z,
                yaw(n - 1),
            ];
            let distance: f64 = s.position.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
            let traj = Trajectory::from_parts(3, starts, durations, coefficients, first, last);
            (traj, distance)
        }
        CommanderReference::Trajectory(tr) => {
            let scale = tr.time_scale();
            let shift = tr.shift();
            let mut starts = Vec::new();
            let mut durations = Vec::new();
            let mut coefficients = Vec::new();
            let mut t0 = 0.0;
            for p in tr.pieces() {
                let d = f64::from(p.duration) * scale;
                starts.push(t0);
                durations.push(d);
                t0 += d;
                for (axis, row) in p.coefficients.iter().enumerate() {
                    let mut k = 1.0;
                    for (i, c) in row.iter().enumerate() {
                        let mut v = f64::from(*c) * k;
                        if i == 0 && axis < 3 {
                            v += shift[axis];
                        }
                        coefficients.push(v);
                        k /= scale;
                    }
                }
            }
            let at = |t: f64| {
                let s = tr.eval(t);
                [s.position[0], s.position[1], s.position[2], s.yaw]
            };
            let first = at(0.0);
            let last = at(f64::INFINITY);
            let duration = tr.duration();
            // the path and the thrust sampled as the firmware evaluates it, every 10 ms
            let samples = ((duration / 0.01).ceil() as usize).clamp(1, 1_000_000);
            let mut distance = 0.0;
            let mut prev = Vec3::from(tr.eval(0.0).position);
            for k in 0..=samples {
                let t = duration * k as f64 / samples as f64;
                let s = tr.eval(t);
                let p = Vec3::from(s.position);
                distance += (p - prev).norm();
                prev = p;
                let a = Vec3::from(s.acceleration);
                let thrust = limit.mass_kg * (a + g).norm();
                if thrust > peak.0 {
                    peak = (thrust, t);
                }
                peak_speed = peak_speed.max(Vec3::from(s.velocity).norm());
                peak_accel = peak_accel.max(a.norm());
            }
            let traj = Trajectory::from_parts(7, starts, durations, coefficients, first, last);
            (traj, distance)
        }
    };
    let pieces = matches!(reference, CommanderReference::Trajectory(_));
    let (lo, hi) = (Vec3::zeros(), Vec3::zeros());
    Plan {
        input_count: 0,
        kept: Vec::new(),
        removed: Vec::new(),
        waypoints: Vec::new(),
        trajectory,
        planned_distance_m: distance,
        feasibility: Feasibility {
            peak_thrust_n: peak.0,
            peak_thrust_time_s: peak.1,
            max_thrust_n: limit.max_thrust_n,
            thrust_ratio: peak.0 / limit.max_thrust_n,
            feasible: !pieces || peak.0 <= limit.max_thrust_n,
            time_scale_applied: 1.0,
            peak_speed_mps: peak_speed,
            peak_acceleration_mps2: peak_accel,
        },
        envelope: Envelope {
            min: lo,
            max: hi,
            excess_m: 0.0,
            excess_above: Vec3::zeros(),
            excess_below: Vec3::zeros(),
        },
    }
}

fn a3(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn block_of(o: Obstacle) -> Option<usize> {
    match o {
        Obstacle::Block(i) => Some(i),
        Obstacle::Bounds => None,
    }
}

fn describe(o: Obstacle) -> String {
    match o {
        Obstacle::Block(i) => format!("world.blocks[{i}]"),
        Obstacle::Bounds => "the bounds".to_string(),
    }
}

/// Plan validated parts: without a world as the planner does; with one, through a
/// searched route or the user's waypoints, repaired until safe. `interrupt` is asked
/// now and then during a route search and stops it when it answers true.
pub fn plan_parts(
    parts: &PlanParts,
    caps: &Caps,
    interrupt: &mut dyn FnMut() -> bool,
) -> Result<Planned, SpecError> {
    let Some(world) = &parts.world else {
        let PlanInput::Waypoints(w) = &parts.input else {
            return Err(SpecError::combination(
                "start",
                "start and goal need a world to search a route in",
            ));
        };
        return Ok(Planned {
            plan: plan_waypoints(w, &parts.options, &parts.vehicle)?,
            world: None,
        });
    };
    let obstacles = Obstacles::new(&world.world);
    let margin = world.margin;
    let certified = margin - CERTIFY_SLACK_M;
    // Repairs add points on the straight pieces between route points, which the
    // seed's clean-up would take out again as redundant.
    let repair_options = PlannerOptions {
        remove_redundant: false,
        ..parts.options.clone()
    };
    // a route's view, or the plan of the user's waypoints with the seed's clean-up
    let (route_points, kept, yaws, route_or_first) = match &parts.input {
        PlanInput::Route { start, goal } => {
            let (points, kept, view) = search(world, &obstacles, start, goal, caps, interrupt)?;
            let yaws = vec![0.0; points.len()];
            (points, kept, yaws, Ok(view))
        }
        PlanInput::Waypoints(wps) => {
            if !world.allow_unsafe {
                for (i, w) in wps.iter().enumerate() {
                    let (c, o) = obstacles.point_clearance(&w.position);
                    if c < certified {
                        return Err(SpecError::of_kind(
                            SpecErrorKind::UnsafeTrajectory,
                            format!("waypoints[{i}]"),
                            format!(
                                "is {c:.3} m from {}, less than the margin {margin} m",
                                describe(o)
                            ),
                        ));
                    }
                }
            }
            // the seed's clean-up applies to the user's waypoints once
            let first = plan_waypoints(wps, &parts.options, &parts.vehicle)?;
            let points: Vec<Vec3> = wps.iter().map(|w| w.position).collect();
            let yaws: Vec<f64> = wps.iter().map(|w| w.yaw).collect();
            (points, first.kept.clone(), yaws, Err(first))
        }
    };
    let planner = |points: &[Vec3]| -> Result<Plan, SpecError> {
        let wps = with_yaws(points, &route_points, &yaws);
        plan_waypoints(&wps, &repair_options, &parts.vehicle)
    };
    let repaired = repair(
        &obstacles,
        &route_points,
        &kept,
        &RepairOptions::new(certified),
        planner,
    )?;
    let unsafe_segment = repaired.offending.map(|o| {
        let c = o.clearance;
        let (time_s, point, clearance_m, block) = match c.verdict {
            Verdict::Violation {
                t,
                point,
                obstacle,
                clearance,
                ..
            } => (t, a3(&point), clearance, block_of(obstacle)),
            Verdict::Safe => (c.t_min, [0.0; 3], c.min_clearance, block_of(c.nearest)),
        };
        UnsafeSegmentView {
            segment: c.segment,
            time_s,
            point,
            clearance_m,
            block,
        }
    });
    if !repaired.safe && !world.allow_unsafe {
        let (field, detail) = match &unsafe_segment {
            Some(u) => (
                format!("segments[{}]", u.segment),
                format!(
                    "segment {} of the trajectory comes within {:.3} m of {} at t = {:.2} s, \
                     less than the margin {margin} m, after {} repairs; add waypoints, lower \
                     the margin, or set route.allow_unsafe",
                    u.segment,
                    u.clearance_m,
                    u.block
                        .map_or("the bounds".to_string(), |b| format!("world.blocks[{b}]")),
                    u.time_s,
                    repaired.repairs
                ),
            ),
            None => (
                "route".to_string(),
                "the trajectory could not be certified to keep the margin".to_string(),
            ),
        };
        return Err(SpecError::of_kind(
            SpecErrorKind::UnsafeTrajectory,
            field,
            detail,
        ));
    }
    let min_clearance_m = if repaired.min_clearance.is_finite() {
        repaired.min_clearance
    } else {
        f64::MAX
    };
    let (plan, route) = match route_or_first {
        Ok(view) => (repaired.plan, Some(view)),
        // unrepaired, the first plan is the same trajectory and keeps the clean-up's
        // indices into the user's waypoints
        Err(first) if repaired.repairs == 0 => (first, None),
        Err(_) => (repaired.plan, None),
    };
    Ok(Planned {
        plan,
        world: Some(WorldPlanView {
            route,
            min_clearance_m,
            margin_m: margin,
            safe: repaired.safe,
            repairs: repaired.repairs,
            unsafe_segment,
        }),
    })
}

/// Waypoints at `points`, each with the yaw of the route point it is (a point added
/// between two route points takes the yaw of the one before it).
fn with_yaws(points: &[Vec3], route: &[Vec3], yaws: &[f64]) -> Vec<Waypoint> {
    let mut j = 0;
    let mut yaw = yaws.first().copied().unwrap_or(0.0);
    points
        .iter()
        .map(|p| {
            if let Some(k) = route[j..].iter().position(|r| r == p) {
                j += k;
                yaw = yaws[j];
            }
            Waypoint { position: *p, yaw }
        })
        .collect()
}

/// Route search: the straight line when it keeps the margin, else the occupancy grid
/// and A* (or Dijkstra), shortened by line of sight.
fn search(
    world: &WorldSpec,
    obstacles: &Obstacles,
    start: &Vec3,
    goal: &Vec3,
    caps: &Caps,
    interrupt: &mut dyn FnMut() -> bool,
) -> Result<(Vec<Vec3>, Vec<usize>, RouteView), SpecError> {
    let no_route = |e: crate::world::RouteError| {
        SpecError::of_kind(SpecErrorKind::NoRoute, e.field(), e.to_string())
    };
    let (route, voxels) = if obstacles.segment_clear(start, goal, world.margin) {
        let points = vec![*start, *goal];
        let length = polyline_length(&points);
        (
            crate::world::Route {
                points: points.clone(),
                points_length: length,
                kept: vec![0, 1],
                waypoints: points,
                length,
                expanded: 0,
            },
            0,
        )
    } else {
        let grid = OccupancyGrid::build(obstacles, world.resolution, world.margin, caps.max_voxels)
            .map_err(|e| match e {
                GridError::TooManyVoxels { .. } => {
                    SpecError::combination("route.resolution", e.to_string())
                }
                other => SpecError::new(format!("route.{}", other.field()), other.to_string()),
            })?;
        let options = SearchOptions {
            algorithm: world.algorithm,
            max_expanded: caps.max_expanded,
            ..SearchOptions::default()
        };
        let mut scratch = SearchScratch::new();
        let route = find_route(
            &grid,
            obstacles,
            start,
            goal,
            &options,
            &mut scratch,
            interrupt,
        )
        .map_err(no_route)?;
        (route, grid.voxel_count())
    };
    let view = RouteView {
        points: route.points.iter().map(a3).collect(),
        length_m: route.points_length,
        waypoints: route.waypoints.iter().map(a3).collect(),
        shortened_length_m: route.length,
        expanded: route.expanded,
        voxels,
    };
    Ok((route.points, route.kept, view))
}

/// Plan a document within the caps, on the calling thread: validate it into parts, plan
/// them, and check the result's figures and duration. `interrupt` is asked now and then
/// during a route search and stops it when it answers true; the caller ties it to its
/// deadline (the service: `caps.max_route_search_s` of wall-clock time, or a request
/// that has gone away).
pub fn plan_document(
    doc: &PlanDocument,
    caps: &Caps,
    interrupt: &mut dyn FnMut() -> bool,
) -> Result<(Planned, Continuity), SpecError> {
    let parts = doc.to_parts(caps)?;
    let continuity = parts.options.continuity;
    let planned = plan_parts(&parts, caps, interrupt)?;
    let plan = &planned.plan;
    check_figures(plan)?;
    if plan.trajectory.duration() > caps.max_duration_s {
        return Err(SpecError::combination(
            "planner",
            format!(
                "the planned trajectory lasts {:.1} s, more than the {} s allowed",
                plan.trajectory.duration(),
                caps.max_duration_s
            ),
        ));
    }
    Ok((planned, continuity))
}

/// A plan's figures must be numbers: JSON has no infinity (serde writes `null`), and the
/// document promises numbers. Each input is within its range, but together they can still
/// overflow: a thrust coefficient and a top rotor speed whose thrust limit k_f·ω_max² is
/// subnormal make the peak-to-limit ratio infinite.
fn check_figures(plan: &Plan) -> Result<(), SpecError> {
    let f = &plan.feasibility;
    let trajectory = [
        f.peak_thrust_n,
        f.peak_thrust_time_s,
        f.time_scale_applied,
        f.peak_speed_mps,
        f.peak_acceleration_mps2,
        plan.planned_distance_m,
        plan.envelope.excess_m,
    ];
    if trajectory.iter().any(|x| !x.is_finite()) {
        return Err(SpecError::combination(
            "planner",
            "the planned trajectory's speed, acceleration or thrust is not a finite number; \
             lengthen the segment times",
        ));
    }
    if !(f.max_thrust_n.is_finite() && f.thrust_ratio.is_finite()) {
        return Err(SpecError::combination(
            "vehicle",
            format!(
                "the vehicle's thrust limit ({} N, from k_f and rotor_speed_max) is too small \
                 or too large to compare the plan's peak thrust ({} N) with",
                f.max_thrust_n, f.peak_thrust_n
            ),
        ));
    }
    Ok(())
}
