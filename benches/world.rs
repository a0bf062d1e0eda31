//! Criterion benchmarks of worlds. Run with `cargo bench --bench world`.
//!
//! The maze of `quadflight::world::bench_maze` at 0.1, 0.05 and 0.025 m (1×, 8× and
//! 64× the voxels): building the occupancy grid, the route search with shortening,
//! and the whole pipeline to a checked, repaired plan.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use quadflight::world::{
    DEFAULT_MAX_VOXELS, Obstacles, OccupancyGrid, SearchOptions, SearchScratch, bench_maze,
    find_route,
};
use std::hint::black_box;

fn maze(c: &mut Criterion) {
    let mut g = c.benchmark_group("maze");
    g.sample_size(10);
    for refine in [1u32, 2, 4] {
        let case = bench_maze(refine);
        let obs = Obstacles::new(&case.world);
        let grid =
            match OccupancyGrid::build(&obs, case.resolution, case.margin, DEFAULT_MAX_VOXELS) {
                Ok(g) => g,
                Err(e) => panic!("maze grid: {e}"),
            };
        let voxels = grid.voxel_count();
        g.bench_with_input(BenchmarkId::new("grid", voxels), &case, |b, case| {
            b.iter(|| {
                black_box(OccupancyGrid::build(
                    &obs,
                    case.resolution,
                    case.margin,
                    DEFAULT_MAX_VOXELS,
                ))
            })
        });
        let mut scratch = SearchScratch::new();
        let opts = SearchOptions::default();
        g.bench_with_input(BenchmarkId::new("route", voxels), &case, |b, case| {
            b.iter(|| {
                black_box(find_route(
                    &grid,
                    &obs,
                    &case.start,
                    &case.goal,
                    &opts,
                    &mut scratch,
                    &mut || false,
                ))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, maze);
criterion_main!(benches);
