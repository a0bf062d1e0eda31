//! Routes: the shortest voxel path, shortened to few waypoints by exact line of sight.

use super::grid::OccupancyGrid;
use super::index::Obstacles;
use super::search::{RouteError, SearchOptions, SearchScratch, shortest_path};
use crate::math::Vec3;

/// A route from start to goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    /// The searched path before shortening: the exact start, voxel centres, the exact
    /// goal (just the two ends when the straight line is clear).
    pub points: Vec<Vec3>,
    /// Its length in metres.
    pub points_length: f64,
    /// Indices into `points` of the waypoints kept by shortening (first and last
    /// included, ascending).
    pub kept: Vec<usize>,
    /// The kept points.
    pub waypoints: Vec<Vec3>,
    /// Length of the shortened path in metres (never more than `points_length`).
    pub length: f64,
    /// Voxels the search expanded (0 when the straight line was clear).
    pub expanded: usize,
}

/// Length of the polyline through `points`.
pub fn polyline_length(points: &[Vec3]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Greedy line-of-sight shortening: from each kept point, keep the farthest later
/// point reachable through a run of clear straight segments from it (exact
/// segment–rounded-box tests through [`Obstacles`], no sampling). Returns the kept
/// indices, always including both ends.
///
/// Each kept segment is checked clear; a step between consecutive points is kept
/// even if it is not (the input's own segments are the caller's responsibility: a
/// voxel path's are clear by construction). By the triangle inequality the result
/// is never longer than the input.
pub fn shorten(obstacles: &Obstacles, points: &[Vec3], margin: f64) -> Vec<usize> {
    let n = points.len();
    if n <= 2 {
        return (0..n).collect();
    }
    let mut kept = vec![0];
    let mut i = 0;
    while i + 1 < n {
        let mut best = i + 1;
        let mut k = i + 2;
        while k < n && obstacles.segment_clear(&points[i], &points[k], margin) {
            best = k;
            k += 1;
        }
        kept.push(best);
        i = best;
    }
    kept
}

/// Searches the shortest voxel path (unless the straight line is clear) and shortens
/// it. See [`shortest_path`] for `interrupt` and the errors.
pub fn find_route(
    grid: &OccupancyGrid,
    obstacles: &Obstacles,
    start: &Vec3,
    goal: &Vec3,
    options: &SearchOptions,
    scratch: &mut SearchScratch,
    interrupt: &mut dyn FnMut() -> bool,
) -> Result<Route, RouteError> {
    let margin = grid.margin();
    let (points, expanded) = if obstacles.segment_clear(start, goal, margin) {
        (vec![*start, *goal], 0)
    } else {
        let path = shortest_path(grid, obstacles, start, goal, options, scratch, interrupt)?;
        (path.points, path.expanded)
    };
    let kept = shorten(obstacles, &points, margin);
    let waypoints: Vec<Vec3> = kept.iter().map(|&i| points[i]).collect();
    Ok(Route {
        points_length: polyline_length(&points),
        length: polyline_length(&waypoints),
        points,
        kept,
        waypoints,
        expanded,
    })
}
