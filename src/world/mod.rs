//! Worlds: flight bounds and box obstacles, exact clearance geometry, an occupancy grid
//! of the configuration space of a sphere, route search on it, path shortening by exact
//! line of sight, certified clearance of polynomial trajectories and their repair.
//!
//! The pipeline from a map to a safe trajectory:
//!
//! 1. [`World::validate`] (errors name `bounds.extents`, `blocks[i].extents`, …), then
//!    [`Obstacles::new`] indexes the blocks for exact point, segment and box queries.
//! 2. [`OccupancyGrid::build`]: voxels at `resolution`, blocked when the voxel's box
//!    comes closer than `margin` to a block or the walls, so a voxel path is safe.
//! 3. [`find_route`]: the straight line if it is clear, else the shortest voxel path
//!    ([`shortest_path`], A* or Dijkstra) from the exact start to the exact goal, then
//!    [`shorten`]ed by exact line-of-sight tests.
//! 4. [`repair`]: plan through the kept points with the caller's planner, check each
//!    segment with [`trajectory_clearance`] (certified, Bernstein bounds), add route
//!    midpoints between the ends of unsafe segments and plan again.
//!
//! During a flight, [`Obstacles::contact`] tells whether a ball at a point touches
//! anything (about `log(blocks)` box tests), and [`Obstacles::point_clearance`] how far
//! the nearest obstacle is.
//!
//! Conventions: "clear" means a distance of at least the margin (touching the margin
//! sphere is allowed); clearance to the bounds is signed (negative outside); blocks
//! may cross the bounds.
//!
//! The module is pure: no I/O, clock, serde or global state; the same input gives the
//! same bits. Deadlines reach the route search as an interrupt callback.
#![warn(missing_docs)]

mod clearance;
mod geometry;
mod grid;
mod index;
mod map;
mod maze;
mod repair;
mod route;
mod search;

pub use clearance::{
    ClearanceOptions, SegmentClearance, TrajectoryClearance, Verdict, bernstein, segment_clearance,
    trajectory_clearance,
};
pub use geometry::Aabb;
pub use grid::{DEFAULT_MAX_VOXELS, GridError, OccupancyGrid, SLACK_M, Voxel};
pub use index::{Obstacle, Obstacles};
pub use map::{Block, MAX_BLOCKS, MAX_EXTENT_M, Part, World, WorldError};
pub use maze::{BenchMaze, bench_maze};
pub use repair::{Offending, Planned, RepairOptions, Repaired, repair};
pub use route::{Route, find_route, polyline_length, shorten};
pub use search::{
    Algorithm, CONNECT_RADIUS, Obstruction, RouteError, SearchOptions, SearchScratch, VoxelPath,
    shortest_path,
};
