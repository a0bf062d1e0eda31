//! Worlds: flight bounds and box obstacles, exact clearance geometry, an occupancy grid
//! of the configuration space of a sphere, route search on it, path shortening by exact
//! line of sight, certified clearance of polynomial trajectories and their repair.
//!
//! The module is pure: no I/O, clock, serde or global state; the same input gives the
//! same bits.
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
