//! The occupancy grid: the configuration space of a ball of radius `margin`,
//! voxelised at `resolution`.
//!
//! Voxels tile the bounds from their lower corner: voxel `i` on an axis spans
//! `[min + i·r, min + (i + 1)·r]`, and `ceil(extent / r)` voxels cover the extent (the
//! last may stick out, and then it is blocked by the walls). A voxel is **blocked when
//! its box** (not only its centre) comes closer than `margin` to a block, or closer
//! than `margin` to the bounds' walls. So every point of a free voxel has clearance of
//! at least `margin`, and the straight move between the centres of two 26-adjacent
//! free voxels stays inside their two closed boxes, hence clear: a voxel path is safe
//! as it stands. A tiny slack (`SLACK_M`) keeps rounding from turning that into a
//! near miss.
//!
//! Building costs one zeroed byte per voxel plus, for each block, the voxels of its
//! inflated box (never voxels × blocks). Storage is one byte per voxel with a blocked
//! one-voxel border around the grid, so the search reads neighbours without bounds
//! checks.

use super::geometry::{Aabb, gap};
use super::index::Obstacles;
use crate::math::Vec3;

/// Extra clearance the grid demands beyond the margin, in metres, so that floating
/// rounding in the exact checks never rejects a path the grid admitted.
pub const SLACK_M: f64 = 1e-9;

/// Default cap on the voxel count (about 50 million: 50 MB of grid and 600 MB of
/// search state at most).
pub const DEFAULT_MAX_VOXELS: usize = 50_000_000;

/// Why a grid cannot be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GridError {
    /// A resolution is not a positive finite number.
    #[error("resolution must be positive and finite on every axis, got {value} on {}", ['x', 'y', 'z'][*axis])]
    InvalidResolution {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The value in metres.
        value: f64,
    },
    /// The margin is not a positive finite number.
    #[error("margin must be a positive finite number of metres, got {value}")]
    InvalidMargin {
        /// The value in metres.
        value: f64,
    },
    /// The bounds at this resolution need more voxels than allowed.
    #[error(
        "the bounds at this resolution need {voxels} voxels, more than the limit of {max}; \
         use a coarser resolution"
    )]
    TooManyVoxels {
        /// Voxels needed.
        voxels: f64,
        /// The limit.
        max: usize,
    },
}

impl GridError {
    /// The option at fault: `resolution` or `margin`.
    pub fn field(&self) -> &'static str {
        match self {
            GridError::InvalidMargin { .. } => "margin",
            _ => "resolution",
        }
    }
}

/// A voxel's integer coordinates `[i, j, k]`.
pub type Voxel = [usize; 3];

/// A blocked/free voxel grid over a world's bounds.
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    origin: Vec3,
    resolution: Vec3,
    margin: f64,
    dims: [usize; 3],
    /// Strides of the padded array: 1, nx + 2, (nx + 2)(ny + 2).
    strides: [usize; 3],
    /// 1 = blocked (including the border), 0 = free.
    cells: Vec<u8>,
}

impl OccupancyGrid {
    /// Builds the grid of `obstacles` at `resolution` (metres per voxel on x, y, z)
    /// for a ball of radius `margin` (metres, positive).
    pub fn build(
        obstacles: &Obstacles,
        resolution: [f64; 3],
        margin: f64,
        max_voxels: usize,
    ) -> Result<OccupancyGrid, GridError> {
        for (axis, &value) in resolution.iter().enumerate() {
            if !(value > 0.0 && value.is_finite()) {
                return Err(GridError::InvalidResolution { axis, value });
            }
        }
        if !(margin > 0.0 && margin.is_finite()) {
            return Err(GridError::InvalidMargin { value: margin });
        }
        let bounds = *obstacles.bounds();
        let size = bounds.size();
        let counts: [f64; 3] =
            std::array::from_fn(|a| (size[a] / resolution[a] * (1.0 - 1e-12)).ceil().max(1.0));
        let padded: f64 = counts.iter().map(|n| n + 2.0).product();
        let voxels: f64 = counts.iter().product();
        if voxels > max_voxels as f64 || padded > usize::MAX as f64 / 16.0 {
            return Err(GridError::TooManyVoxels {
                voxels,
                max: max_voxels,
            });
        }
        let dims = counts.map(|n| n as usize);
        let strides = [1, dims[0] + 2, (dims[0] + 2) * (dims[1] + 2)];
        let mut grid = OccupancyGrid {
            origin: bounds.min,
            resolution: Vec3::from(resolution),
            margin,
            dims,
            strides,
            cells: vec![0u8; padded as usize],
        };
        grid.mark_border();
        grid.mark_walls(&bounds);
        let reach = margin + SLACK_M;
        let mut gaps: [Vec<(usize, f64)>; 3] = Default::default();
        for b in obstacles.blocks() {
            grid.mark_block(b, reach, &mut gaps);
        }
        Ok(grid)
    }

    /// Voxel counts `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Number of voxels (without the border).
    pub fn voxel_count(&self) -> usize {
        self.dims.iter().product()
    }

    /// Number of free voxels (counts them: linear in the voxels).
    pub fn free_count(&self) -> usize {
        self.cells.iter().filter(|&&c| c == 0).count()
    }

    /// Voxel edge lengths in metres.
    pub fn resolution(&self) -> Vec3 {
        self.resolution
    }

    /// The margin the grid was built for, in metres.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Lower corner of voxel `[0, 0, 0]`.
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// True when `v` is blocked or outside the grid.
    pub fn is_blocked(&self, v: Voxel) -> bool {
        if (0..3).any(|a| v[a] >= self.dims[a]) {
            return true;
        }
        self.cells[self.index(v)] != 0
    }

    /// The voxel holding `p`, or `None` outside the grid.
    pub fn voxel_of(&self, p: &Vec3) -> Option<Voxel> {
        let mut v = [0usize; 3];
        for a in 0..3 {
            let f = ((p[a] - self.origin[a]) / self.resolution[a]).floor();
            // NaN fails too.
            if f.is_nan() || f < 0.0 {
                return None;
            }
            let i = f as usize;
            // A point exactly on the far face belongs to the last voxel.
            if i >= self.dims[a] {
                if p[a] <= self.origin[a] + self.dims[a] as f64 * self.resolution[a] {
                    v[a] = self.dims[a] - 1;
                } else {
                    return None;
                }
            } else {
                v[a] = i;
            }
        }
        Some(v)
    }

    /// Centre of voxel `v` in metres.
    pub fn centre(&self, v: Voxel) -> Vec3 {
        Vec3::from(std::array::from_fn(|a| {
            self.origin[a] + (v[a] as f64 + 0.5) * self.resolution[a]
        }))
    }

    /// Box of voxel `v`.
    pub fn voxel_box(&self, v: Voxel) -> Aabb {
        let lo: [f64; 3] =
            std::array::from_fn(|a| self.origin[a] + v[a] as f64 * self.resolution[a]);
        let hi: [f64; 3] =
            std::array::from_fn(|a| self.origin[a] + (v[a] + 1) as f64 * self.resolution[a]);
        Aabb::new(Vec3::from(lo), Vec3::from(hi))
    }

    /// Index of `v` in the padded array.
    #[inline]
    pub(crate) fn index(&self, v: Voxel) -> usize {
        (v[0] + 1) + (v[1] + 1) * self.strides[1] + (v[2] + 1) * self.strides[2]
    }

    /// Voxel of a padded index (which must not be on the border).
    #[inline]
    pub(crate) fn voxel_at(&self, index: usize) -> Voxel {
        let z = index / self.strides[2];
        let r = index - z * self.strides[2];
        let y = r / self.strides[1];
        let x = r - y * self.strides[1];
        [x - 1, y - 1, z - 1]
    }

    pub(crate) fn strides(&self) -> [usize; 3] {
        self.strides
    }

    pub(crate) fn cells(&self) -> &[u8] {
        &self.cells
    }

    fn mark_border(&mut self) {
        let [sx, sy, sz] = [self.dims[0] + 2, self.dims[1] + 2, self.dims[2] + 2];
        for z in 0..sz {
            for y in 0..sy {
                let row = z * self.strides[2] + y * self.strides[1];
                if z == 0 || z == sz - 1 || y == 0 || y == sy - 1 {
                    self.cells[row..row + sx].fill(1);
                } else {
                    self.cells[row] = 1;
                    self.cells[row + sx - 1] = 1;
                }
            }
        }
    }

    /// Blocks every slab of voxels that reaches within `margin` of a wall.
    fn mark_walls(&mut self, bounds: &Aabb) {
        let m = self.margin + SLACK_M;
        for axis in 0..3 {
            for i in 0..self.dims[axis] {
                let lo = self.origin[axis] + i as f64 * self.resolution[axis];
                let hi = self.origin[axis] + (i + 1) as f64 * self.resolution[axis];
                if lo < bounds.min[axis] + m || hi > bounds.max[axis] - m {
                    self.fill_slab(axis, i);
                }
            }
        }
    }

    fn fill_slab(&mut self, axis: usize, i: usize) {
        let [nx, ny, nz] = self.dims;
        let (r0, r1, r2) = match axis {
            0 => (i..i + 1, 0..ny, 0..nz),
            1 => (0..nx, i..i + 1, 0..nz),
            _ => (0..nx, 0..ny, i..i + 1),
        };
        for z in r2 {
            for y in r1.clone() {
                let start = self.index([r0.start, y, z]);
                self.cells[start..start + r0.len()].fill(1);
            }
        }
    }

    /// Blocks the voxels whose boxes come closer than `reach` to `b`: only the voxels
    /// of `b` grown by `reach` are visited, with per-axis gaps computed once.
    fn mark_block(&mut self, b: &Aabb, reach: f64, gaps: &mut [Vec<(usize, f64)>; 3]) {
        let r2 = reach * reach;
        for (axis, list) in gaps.iter_mut().enumerate() {
            list.clear();
            let r = self.resolution[axis];
            let o = self.origin[axis];
            let n = self.dims[axis] as f64;
            let lo = ((b.min[axis] - reach - o) / r).floor() - 1.0;
            let hi = ((b.max[axis] + reach - o) / r).floor() + 1.0;
            let lo = lo.clamp(0.0, n) as usize;
            let hi = hi.clamp(-1.0, n - 1.0);
            if hi < 0.0 {
                return;
            }
            for i in lo..=hi as usize {
                let vlo = o + i as f64 * r;
                let vhi = o + (i + 1) as f64 * r;
                let g = gap(vlo, vhi, b.min[axis], b.max[axis]);
                if g * g < r2 {
                    list.push((i, g * g));
                }
            }
            if list.is_empty() {
                return;
            }
        }
        let [gx, gy, gz] = &*gaps;
        for &(k, z2) in gz {
            for &(j, y2) in gy {
                let yz = y2 + z2;
                if yz >= r2 {
                    continue;
                }
                let row = self.index([0, j, k]);
                for &(i, x2) in gx {
                    // Summed in x, y, z order, as `Aabb::box_distance_sq` does.
                    if x2 + y2 + z2 < r2 {
                        self.cells[row + i] = 1;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::map::{Block, World};
    use proptest::prelude::*;

    fn world(blocks: &[[f64; 6]]) -> World {
        World {
            bounds: Aabb::from_extents([0.0, 4.0, 0.0, 3.0, 0.0, 2.0]),
            blocks: blocks
                .iter()
                .map(|e| Block {
                    aabb: Aabb::from_extents(*e),
                    color: None,
                })
                .collect(),
        }
    }

    #[test]
    fn dims_cover_the_bounds_and_points_map_to_voxels() {
        let obs = Obstacles::new(&world(&[]));
        let g = OccupancyGrid::build(&obs, [0.1, 0.1, 0.1], 0.15, DEFAULT_MAX_VOXELS).unwrap();
        assert_eq!(g.dims(), [40, 30, 20]);
        assert_eq!(g.voxel_of(&Vec3::new(0.0, 0.0, 0.0)), Some([0, 0, 0]));
        assert_eq!(g.voxel_of(&Vec3::new(4.0, 3.0, 2.0)), Some([39, 29, 19]));
        assert_eq!(g.voxel_of(&Vec3::new(0.15, 0.25, 1.95)), Some([1, 2, 19]));
        assert_eq!(g.voxel_of(&Vec3::new(-0.01, 1.0, 1.0)), None);
        assert_eq!(g.voxel_of(&Vec3::new(1.0, 1.0, 2.01)), None);
        let c = g.centre([1, 2, 3]);
        assert!((c - Vec3::new(0.15, 0.25, 0.35)).norm() < 1e-15);
        assert_eq!(g.voxel_at(g.index([7, 8, 9])), [7, 8, 9]);
        // Walls: margin 0.15 blocks two layers on every face.
        assert!(g.is_blocked([1, 10, 10]));
        assert!(!g.is_blocked([2, 10, 10]));
        assert!(g.is_blocked([10, 10, 18]));
        assert!(!g.is_blocked([10, 10, 17]));
        assert!(g.is_blocked([40, 0, 0]));
        assert_eq!(g.free_count(), 36 * 26 * 16);
    }

    #[test]
    fn options_are_checked() {
        let obs = Obstacles::new(&world(&[]));
        let e = OccupancyGrid::build(&obs, [0.1, 0.0, 0.1], 0.2, 100).unwrap_err();
        assert_eq!(
            e,
            GridError::InvalidResolution {
                axis: 1,
                value: 0.0
            }
        );
        let e = OccupancyGrid::build(&obs, [0.1; 3], f64::NAN, 100).unwrap_err();
        assert_eq!(e.field(), "margin");
        let e = OccupancyGrid::build(&obs, [0.1; 3], 0.2, 100).unwrap_err();
        assert!(matches!(e, GridError::TooManyVoxels { max: 100, .. }));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]

        /// The grid equals the definition evaluated voxel by voxel, block by block.
        #[test]
        fn grid_matches_the_definition(
            boxes in prop::collection::vec(
                (prop::array::uniform3(-0.5f64..4.0), prop::array::uniform3(0.0f64..1.2)), 0..8),
            res in prop::array::uniform3(0.07f64..0.3),
            margin in 0.01f64..0.5,
        ) {
            let extents: Vec<[f64; 6]> = boxes.iter().map(|(lo, sz)| {
                [lo[0], lo[0] + sz[0], lo[1], lo[1] + sz[1], lo[2], lo[2] + sz[2]]
            }).collect();
            let w = world(&extents);
            let obs = Obstacles::new(&w);
            let g = OccupancyGrid::build(&obs, res, margin, DEFAULT_MAX_VOXELS).unwrap();
            let reach = margin + SLACK_M;
            let [nx, ny, nz] = g.dims();
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let vb = g.voxel_box([i, j, k]);
                        let near_block = w.blocks.iter().any(|b| b.aabb.box_distance_sq(&vb) < reach * reach);
                        let near_wall = (0..3).any(|a| {
                            vb.min[a] < w.bounds.min[a] + reach || vb.max[a] > w.bounds.max[a] - reach
                        });
                        prop_assert_eq!(g.is_blocked([i, j, k]), near_block || near_wall, "{:?}", [i, j, k]);
                    }
                }
            }
        }
    }
}
