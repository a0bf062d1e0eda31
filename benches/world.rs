//! Criterion benchmarks of worlds. Run with `cargo bench --bench world`.
//!
//! The maze of `quadflight::world::bench_maze` at 0.1, 0.05 and 0.025 m (1×, 8× and
//! 64× the voxels): building the occupancy grid, the route search with shortening,
//! and the whole pipeline to a checked, repaired plan.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use quadflight::flight::plan_waypoints;
use quadflight::math::Vec3;
use quadflight::model::VehicleParams;
use quadflight::planner::{PlannerOptions, Waypoint};
use quadflight::world::{
    DEFAULT_MAX_VOXELS, Obstacles, OccupancyGrid, RepairOptions, SearchOptions, SearchScratch,
    bench_maze, find_route, repair,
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
        let vehicle = VehicleParams::crazyflie();
        let planner = |points: &[Vec3]| {
            let wps: Vec<Waypoint> = points
                .iter()
                .map(|p| Waypoint::new(p.x, p.y, p.z, 0.0))
                .collect();
            plan_waypoints(&wps, &PlannerOptions::default(), &vehicle)
        };
        let repair_opts = RepairOptions::new(case.margin);
        g.bench_with_input(
            BenchmarkId::new("route_and_plan", voxels),
            &case,
            |b, case| {
                b.iter(|| {
                    let route = find_route(
                        &grid,
                        &obs,
                        &case.start,
                        &case.goal,
                        &opts,
                        &mut scratch,
                        &mut || false,
                    );
                    let route = match route {
                        Ok(r) => r,
                        Err(e) => panic!("maze route: {e}"),
                    };
                    black_box(
                        repair(&obs, &route.points, &route.kept, &repair_opts, planner).is_ok(),
                    )
                })
            },
        );
        g.bench_with_input(
            BenchmarkId::new("grid_route_and_plan", voxels),
            &case,
            |b, case| {
                b.iter(|| {
                    let grid = match OccupancyGrid::build(
                        &obs,
                        case.resolution,
                        case.margin,
                        DEFAULT_MAX_VOXELS,
                    ) {
                        Ok(g) => g,
                        Err(e) => panic!("maze grid: {e}"),
                    };
                    let route = find_route(
                        &grid,
                        &obs,
                        &case.start,
                        &case.goal,
                        &opts,
                        &mut scratch,
                        &mut || false,
                    );
                    let route = match route {
                        Ok(r) => r,
                        Err(e) => panic!("maze route: {e}"),
                    };
                    black_box(
                        repair(&obs, &route.points, &route.kept, &repair_opts, planner).is_ok(),
                    )
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, maze);
criterion_main!(benches);
