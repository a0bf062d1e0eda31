//! A deterministic benchmark world: a 20 × 10 × 3 m maze.
//!
//! The floor is a grid of 10 × 5 cells of 2 m, joined into a perfect maze (one path
//! between any two cells, carved by a seeded depth-first search) with floor-to-ceiling
//! walls 0.2 m thick between unjoined cells; the bounds are the outer walls. A fixed
//! pseudo-random third of the cells hold a slab, either on the floor (up to 1 m) or
//! hanging from the ceiling (down to 2 m), so a route must also climb and dive.

use super::geometry::Aabb;
use super::map::{Block, World};
use crate::math::Vec3;

const CELLS: [usize; 2] = [10, 5];
const CELL_M: f64 = 2.0;
const HEIGHT_M: f64 = 3.0;
const HALF_WALL_M: f64 = 0.1;

/// A benchmark case: the world, the route's ends and the grid parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchMaze {
    /// The maze.
    pub world: World,
    /// Start, in the first cell at 1 m height.
    pub start: Vec3,
    /// Goal, in the far corner cell at 2 m height.
    pub goal: Vec3,
    /// Voxel size in metres on each axis: 0.1 m divided by `refine`.
    pub resolution: [f64; 3],
    /// Clearance in metres (0.25).
    pub margin: f64,
}

/// SplitMix64: a tiny seeded generator, so the maze needs no crate and never changes.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The maze at resolution `0.1 / refine` m: `refine` 1, 2 and 4 give 600 000,
/// 4.8 million and 38.4 million voxels (1×, 8× and 64×) over the same world.
#[allow(clippy::needless_range_loop)] // cell coordinates index several grids at once
pub fn bench_maze(refine: u32) -> BenchMaze {
    let [nx, ny] = CELLS;
    let mut rng = SplitMix(0x6D61_7A65);
    // open_east[x][y]: passage from (x, y) to (x + 1, y); open_north to (x, y + 1).
    let mut open_east = vec![vec![false; ny]; nx];
    let mut open_north = vec![vec![false; ny]; nx];
    let mut seen = vec![vec![false; ny]; nx];
    let mut stack = vec![(0usize, 0usize)];
    seen[0][0] = true;
    while let Some(&(x, y)) = stack.last() {
        let mut next = Vec::with_capacity(4);
        if x + 1 < nx && !seen[x + 1][y] {
            next.push((x + 1, y));
        }
        if x > 0 && !seen[x - 1][y] {
            next.push((x - 1, y));
        }
        if y + 1 < ny && !seen[x][y + 1] {
            next.push((x, y + 1));
        }
        if y > 0 && !seen[x][y - 1] {
            next.push((x, y - 1));
        }
        if next.is_empty() {
            stack.pop();
            continue;
        }
        let (u, v) = next[rng.below(next.len())];
        match (u > x, u < x, v > y) {
            (true, _, _) => open_east[x][y] = true,
            (_, true, _) => open_east[u][v] = true,
            (_, _, true) => open_north[x][y] = true,
            _ => open_north[u][v] = true,
        }
        seen[u][v] = true;
        stack.push((u, v));
    }

    let wall = [0.5, 0.5, 0.55];
    let mut blocks = Vec::new();
    let mut push = |e: [f64; 6], color: [f64; 3]| {
        blocks.push(Block {
            aabb: Aabb::from_extents(e),
            color: Some(color),
        })
    };
    // Walls on the line x = 2(i + 1), merged over runs of closed cells.
    for i in 0..nx - 1 {
        let x = CELL_M * (i + 1) as f64;
        let mut y = 0;
        while y < ny {
            if open_east[i][y] {
                y += 1;
                continue;
            }
            let from = y;
            while y < ny && !open_east[i][y] {
                y += 1;
            }
            let (y0, y1) = (CELL_M * from as f64, CELL_M * y as f64);
            push(
                [
                    x - HALF_WALL_M,
                    x + HALF_WALL_M,
                    y0 - HALF_WALL_M,
                    y1 + HALF_WALL_M,
                    0.0,
                    HEIGHT_M,
                ],
                wall,
            );
        }
    }
    for j in 0..ny - 1 {
        let y = CELL_M * (j + 1) as f64;
        let mut x = 0;
        while x < nx {
            if open_north[x][j] {
                x += 1;
                continue;
            }
            let from = x;
            while x < nx && !open_north[x][j] {
                x += 1;
            }
            let (x0, x1) = (CELL_M * from as f64, CELL_M * x as f64);
            push(
                [
                    x0 - HALF_WALL_M,
                    x1 + HALF_WALL_M,
                    y - HALF_WALL_M,
                    y + HALF_WALL_M,
                    0.0,
                    HEIGHT_M,
                ],
                wall,
            );
        }
    }
    // Slabs, never in the start or goal cells.
    for x in 0..nx {
        for y in 0..ny {
            if (x, y) == (0, 0) || (x, y) == (nx - 1, ny - 1) || rng.below(3) != 0 {
                continue;
            }
            let (x0, y0) = (CELL_M * x as f64, CELL_M * y as f64);
            let (z0, z1, color) = if rng.below(2) == 0 {
                (0.0, 1.0, [0.8, 0.5, 0.2])
            } else {
                (2.0, HEIGHT_M, [0.2, 0.5, 0.8])
            };
            push([x0, x0 + CELL_M, y0, y0 + CELL_M, z0, z1], color);
        }
    }
    let r = 0.1 / f64::from(refine.max(1));
    BenchMaze {
        world: World {
            bounds: Aabb::from_extents([
                0.0,
                CELL_M * nx as f64,
                0.0,
                CELL_M * ny as f64,
                0.0,
                HEIGHT_M,
            ]),
            blocks,
        },
        start: Vec3::new(1.0, 1.0, 1.0),
        goal: Vec3::new(19.0, 9.0, 2.0),
        resolution: [r; 3],
        margin: 0.25,
    }
}
