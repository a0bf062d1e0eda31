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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::geometry::Aabb;
    use crate::world::grid::DEFAULT_MAX_VOXELS;
    use crate::world::map::{Block, World};
    use crate::world::search::RouteError;
    use proptest::prelude::*;

    fn route_in(
        blocks: &[[f64; 6]],
        res: f64,
        margin: f64,
        s: Vec3,
        g: Vec3,
    ) -> (Obstacles, Result<Route, RouteError>) {
        let w = World {
            bounds: Aabb::from_extents([0.0, 4.0, 0.0, 4.0, 0.0, 2.0]),
            blocks: blocks
                .iter()
                .map(|e| Block {
                    aabb: Aabb::from_extents(*e),
                    color: None,
                })
                .collect(),
        };
        let obs = Obstacles::new(&w);
        let grid = OccupancyGrid::build(&obs, [res; 3], margin, DEFAULT_MAX_VOXELS).unwrap();
        let r = find_route(
            &grid,
            &obs,
            &s,
            &g,
            &SearchOptions::default(),
            &mut SearchScratch::new(),
            &mut || false,
        );
        (obs, r)
    }

    #[test]
    fn a_clear_straight_line_needs_no_search() {
        let (s, g) = (Vec3::new(0.5, 0.5, 1.0), Vec3::new(3.5, 3.5, 1.0));
        let (_, r) = route_in(&[], 0.1, 0.25, s, g);
        let r = r.unwrap();
        assert_eq!(r.points, vec![s, g]);
        assert_eq!(r.waypoints, vec![s, g]);
        assert_eq!(r.expanded, 0);
        assert!((r.length - (g - s).norm()).abs() < 1e-12);
    }

    #[test]
    fn shortening_a_detour_keeps_a_corner_per_turn() {
        let wall = [1.9, 2.1, -1.0, 3.0, -1.0, 3.0];
        let (s, g) = (Vec3::new(1.0, 1.0, 1.0), Vec3::new(3.0, 1.0, 1.0));
        let (obs, r) = route_in(&[wall], 0.1, 0.25, s, g);
        let r = r.unwrap();
        assert!(r.expanded > 0);
        assert!(
            r.waypoints.len() >= 3 && r.waypoints.len() <= 6,
            "{:?}",
            r.waypoints
        );
        for w in r.waypoints.windows(2) {
            assert!(obs.segment_clear(&w[0], &w[1], 0.25));
        }
        // Over the wall's 0.2 m thick end the path keeps y ≥ 3.25, so no path is
        // shorter than the one through (1.9, 3.25) and (2.1, 3.25); the voxels cost
        // less than a tenth on top.
        let bound = 2.0 * (0.9f64.powi(2) + 2.25f64.powi(2)).sqrt() + 0.2;
        assert!(
            r.length >= bound - 1e-9 && r.length < 1.1 * bound,
            "{} vs {bound}: {:?}",
            r.length,
            r.waypoints
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]

        /// The shortened path keeps both exact ends, is never longer than the voxel
        /// path, and every piece of it is clear by the exact test.
        #[test]
        fn shortened_paths_are_no_longer_and_clear(
            boxes in prop::collection::vec(
                (prop::array::uniform3(0.0f64..3.5), prop::array::uniform3(0.1f64..1.5)), 0..10),
            res in 0.08f64..0.2,
            margin in 0.05f64..0.3,
            s in prop::array::uniform3(0.0f64..1.0),
            g in prop::array::uniform3(0.0f64..1.0),
        ) {
            let blocks: Vec<[f64; 6]> = boxes.iter()
                .map(|(lo, sz)| [lo[0], lo[0] + sz[0], lo[1], lo[1] + sz[1], lo[2], lo[2] + sz[2]])
                .collect();
            let at = |u: [f64; 3]| Vec3::new(4.0 * u[0], 4.0 * u[1], 2.0 * u[2]);
            let (s, g) = (at(s), at(g));
            let (obs, r) = route_in(&blocks, res, margin, s, g);
            if let Ok(r) = r {
                prop_assert_eq!(r.waypoints.first(), Some(&s));
                prop_assert_eq!(r.waypoints.last(), Some(&g));
                prop_assert!(r.length <= r.points_length + 1e-9);
                prop_assert!(r.kept.windows(2).all(|w| w[0] < w[1]));
                for w in r.points.windows(2) {
                    prop_assert!(obs.segment_clear(&w[0], &w[1], margin));
                }
                for w in r.waypoints.windows(2) {
                    prop_assert!(obs.segment_clear(&w[0], &w[1], margin));
                }
            }
        }
    }
}
