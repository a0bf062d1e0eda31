//! Making a planned trajectory safe: plan through the waypoints, check every segment
//! exactly, and where one breaks the margin add the route's midpoint between its two
//! waypoints and plan again, up to a budget.
//!
//! The planner is a closure, so callers choose its options (and the vehicle); it
//! returns anything that exposes its trajectory and which of the given waypoints it
//! kept ([`Planned`]).

use super::clearance::{
    ClearanceOptions, SegmentClearance, TrajectoryClearance, trajectory_clearance,
};
use super::index::Obstacles;
use crate::math::Vec3;
use crate::planner::{PiecewisePolynomial, Plan};

/// A plan as [`repair`] needs it.
pub trait Planned {
    /// The trajectory.
    fn trajectory(&self) -> &PiecewisePolynomial;
    /// Indices (into the waypoints given to the planner, ascending) of the waypoints
    /// the trajectory passes through, one per segment end: segment `j` runs from
    /// `kept()[j]` to `kept()[j + 1]`.
    fn kept(&self) -> &[usize];
}

impl Planned for Plan {
    fn trajectory(&self) -> &PiecewisePolynomial {
        &self.trajectory
    }
    fn kept(&self) -> &[usize] {
        &self.kept
    }
}

/// Repair limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RepairOptions {
    /// The clearance check.
    pub clearance: ClearanceOptions,
    /// Most waypoints added (default 64).
    pub max_repairs: usize,
}

impl RepairOptions {
    /// Defaults for a margin in metres.
    pub fn new(margin: f64) -> Self {
        RepairOptions {
            clearance: ClearanceOptions::new(margin),
            max_repairs: 64,
        }
    }
}

/// A segment that is still unsafe when the repair stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Offending {
    /// Its clearance and verdict (`segment` indexes the final trajectory).
    pub clearance: SegmentClearance,
    /// Indices into [`Repaired::waypoints`] of its two ends.
    pub from: usize,
    /// See `from`.
    pub to: usize,
}

/// The outcome of [`repair`].
#[derive(Clone, Debug)]
pub struct Repaired<P> {
    /// The last plan made.
    pub plan: P,
    /// The waypoints it was planned through.
    pub waypoints: Vec<Vec3>,
    /// Their indices into the route points (grown by any midpoints added between
    /// two consecutive route points: see [`Repaired::route`]).
    pub route_indices: Vec<usize>,
    /// The route points with any such midpoints.
    pub route: Vec<Vec3>,
    /// Waypoints added.
    pub repairs: usize,
    /// The trajectory's clearance check.
    pub clearance: TrajectoryClearance,
    /// The smallest clearance found on the trajectory, in metres.
    pub min_clearance: f64,
    /// True when every segment is certified safe.
    pub safe: bool,
    /// The first segment that is not, when not safe.
    pub offending: Option<Offending>,
}

/// Plans through `route[kept]` with `planner`, and while a segment breaks the margin
/// adds a waypoint between its ends and plans again: the route point halfway (by
/// index) between them, or when they are consecutive route points, the midpoint of
/// the straight piece between them. Stops when safe, when the budget of added
/// waypoints is spent, or when no waypoint can be added (the planner dropped the
/// one added before); the outcome says which through `safe` and `offending`.
///
/// `kept` must be ascending indices into `route`, with at least two entries.
/// Planner errors are passed through.
pub fn repair<P: Planned, E>(
    obstacles: &Obstacles,
    route: &[Vec3],
    kept: &[usize],
    options: &RepairOptions,
    mut planner: impl FnMut(&[Vec3]) -> Result<P, E>,
) -> Result<Repaired<P>, E> {
    let mut points = route.to_vec();
    let mut kept = kept.to_vec();
    let mut repairs = 0;
    loop {
        let waypoints: Vec<Vec3> = kept.iter().map(|&i| points[i]).collect();
        let plan = planner(&waypoints)?;
        let check = trajectory_clearance(obstacles, plan.trajectory(), &options.clearance);
        let ends = |segment: usize| -> (usize, usize) {
            let k = plan.kept();
            let at = |j: usize| k.get(j).copied().unwrap_or(j).min(waypoints.len() - 1);
            (at(segment), at(segment + 1))
        };
        let bad: Vec<(usize, usize)> = check
            .segments
            .iter()
            .filter(|s| !s.verdict.is_safe())
            .map(|s| ends(s.segment))
            .collect();
        let mut added = 0;
        if !bad.is_empty() && repairs < options.max_repairs {
            // Back to front, so inserting route points does not move the ones ahead.
            let mut spans: Vec<(usize, usize)> =
                bad.iter().map(|&(a, b)| (kept[a], kept[b])).collect();
            spans.sort_unstable();
            spans.dedup();
            for &(ra, rb) in spans.iter().rev() {
                if repairs + added >= options.max_repairs {
                    break;
                }
                let mid = if rb >= ra + 2 {
                    (ra + rb) / 2
                } else {
                    let m = (points[ra] + points[rb]) * 0.5;
                    points.insert(rb, m);
                    for i in kept.iter_mut().filter(|i| **i >= rb) {
                        *i += 1;
                    }
                    rb
                };
                if let Err(slot) = kept.binary_search(&mid) {
                    kept.insert(slot, mid);
                    added += 1;
                }
            }
        }
        if added == 0 {
            let offending = check.first_violation().map(|s| {
                let (from, to) = ends(s.segment);
                Offending {
                    clearance: *s,
                    from,
                    to,
                }
            });
            return Ok(Repaired {
                plan,
                waypoints,
                route_indices: kept,
                route: points,
                repairs,
                min_clearance: check.min_clearance,
                safe: check.safe,
                clearance: check,
                offending,
            });
        }
        repairs += added;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{PlanError, PlannerOptions, ThrustLimit, Waypoint, plan};
    use crate::world::{
        DEFAULT_MAX_VOXELS, Obstacle, OccupancyGrid, SearchOptions, SearchScratch, Verdict,
        bench_maze, find_route,
    };

    fn planner(points: &[Vec3]) -> Result<Plan, PlanError> {
        let wps: Vec<Waypoint> = points
            .iter()
            .map(|p| Waypoint::new(p.x, p.y, p.z, 0.0))
            .collect();
        plan(&wps, &PlannerOptions::default(), &limit())
    }

    fn limit() -> ThrustLimit {
        ThrustLimit {
            mass_kg: 0.03,
            gravity_mps2: 9.81,
            max_thrust_n: 0.6,
        }
    }

    /// Dense sampling of a trajectory's clearance.
    fn sampled_clearance(obs: &Obstacles, traj: &PiecewisePolynomial) -> f64 {
        let n = 20_000;
        (0..=n)
            .map(|i| {
                obs.point_clearance(&traj.eval(traj.duration() * i as f64 / n as f64).position)
                    .0
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn the_maze_route_becomes_a_safe_trajectory() {
        let mut case = bench_maze(1);
        case.resolution = [0.2; 3];
        let obs = Obstacles::new(&case.world);
        let grid =
            OccupancyGrid::build(&obs, case.resolution, case.margin, DEFAULT_MAX_VOXELS).unwrap();
        let route = find_route(
            &grid,
            &obs,
            &case.start,
            &case.goal,
            &SearchOptions::default(),
            &mut SearchScratch::new(),
            &mut || false,
        )
        .unwrap();
        assert!(route.length <= route.points_length + 1e-9);
        assert!(
            route.waypoints.len() < route.points.len() / 4,
            "{} of {}",
            route.waypoints.len(),
            route.points.len()
        );
        let out = repair(
            &obs,
            &route.points,
            &route.kept,
            &RepairOptions::new(case.margin),
            planner,
        )
        .unwrap();
        assert!(out.safe, "{:?}", out.offending);
        assert!(out.offending.is_none());
        assert!(out.min_clearance >= case.margin);
        let sampled = sampled_clearance(&obs, &out.plan.trajectory);
        assert!(sampled >= case.margin - 1e-9, "{sampled}");
        assert!(out.min_clearance <= sampled + 1e-3 + 1e-9);
        assert_eq!(out.waypoints.len(), route.waypoints.len() + out.repairs);
        assert_eq!(out.waypoints[0], case.start);
        assert_eq!(out.waypoints.last(), Some(&case.goal));
    }

    #[test]
    fn a_wall_across_the_waypoints_cannot_be_repaired_and_is_named() {
        let world = crate::world::World {
            bounds: crate::world::Aabb::from_extents([0.0, 6.0, 0.0, 4.0, 0.0, 3.0]),
            blocks: vec![crate::world::Block {
                aabb: crate::world::Aabb::from_extents([2.9, 3.1, 0.0, 4.0, 0.0, 3.0]),
                color: None,
            }],
        };
        let obs = Obstacles::new(&world);
        let route = [Vec3::new(1.0, 2.0, 1.5), Vec3::new(5.0, 2.0, 1.5)];
        let opts = RepairOptions {
            max_repairs: 5,
            ..RepairOptions::new(0.25)
        };
        // The default planner drops the midpoint added on the straight line (equally
        // spaced collinear points are redundant), so the repair stops at once.
        let out = repair(&obs, &route, &[0, 1], &opts, planner).unwrap();
        assert!(!out.safe);
        assert_eq!(out.repairs, 1);
        assert_eq!(out.waypoints.len(), 3);
        assert_eq!(out.plan.kept, vec![0, 2]);
        // Keeping every point, it spends its budget.
        let keep_all = |points: &[Vec3]| {
            let wps: Vec<Waypoint> = points
                .iter()
                .map(|p| Waypoint::new(p.x, p.y, p.z, 0.0))
                .collect();
            let options = PlannerOptions {
                remove_redundant: false,
                ..PlannerOptions::default()
            };
            plan(&wps, &options, &limit())
        };
        let out = repair(&obs, &route, &[0, 1], &opts, keep_all).unwrap();
        assert!(!out.safe);
        assert_eq!(out.repairs, 5);
        assert_eq!(out.waypoints.len(), 7);
        let bad = out.offending.unwrap();
        assert!(matches!(
            bad.clearance.verdict,
            Verdict::Violation {
                obstacle: Obstacle::Block(0),
                proven: true,
                ..
            }
        ));
        // Its ends straddle or touch the wall (the added midpoints lie in it).
        assert!(bad.from < bad.to);
        assert!(out.waypoints[bad.from].x <= 3.1 && out.waypoints[bad.to].x >= 2.9);
        assert!(out.min_clearance == 0.0);
    }

    #[test]
    fn planner_errors_pass_through() {
        let world = crate::world::World {
            bounds: crate::world::Aabb::from_extents([0.0, 6.0, 0.0, 4.0, 0.0, 3.0]),
            blocks: vec![],
        };
        let obs = Obstacles::new(&world);
        let p = Vec3::new(1.0, 1.0, 1.0);
        let err = repair(&obs, &[p, p], &[0, 1], &RepairOptions::new(0.25), planner).unwrap_err();
        assert!(matches!(err, PlanError::TooFewWaypoints { .. }));
    }
}
