//! Criterion benchmarks of the numerical core. Run with `cargo bench --bench engine`.
//!
//! Ratios matter more than absolute times on a noisy machine: compare planning at
//! 1 000 and 10 000 waypoints (linear scaling means a 10× ratio), and a flight with
//! telemetry against the same flight without (the cost of recording), and encoding its
//! telemetry for storage against the flight.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use quadflight::bench::{random_waypoints, setpoint_stream_flight, ten_second_flight};
use quadflight::export::{decode_frames, encode_frames};
use quadflight::flight::{Discard, Frame, fly, plan_flight, plan_waypoints};
use quadflight::model::VehicleParams;
use quadflight::planner::PlannerOptions;
use std::hint::black_box;

fn planning(c: &mut Criterion) {
    let vehicle = VehicleParams::crazyflie();
    let mut g = c.benchmark_group("plan");
    for degree in [5usize, 7] {
        let opts = PlannerOptions {
            degree,
            ..PlannerOptions::default()
        };
        for n in [1_000usize, 10_000] {
            let wps = random_waypoints(n, 42);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(
                BenchmarkId::new(format!("degree{degree}"), n),
                &wps,
                |b, w| b.iter(|| black_box(plan_waypoints(w, &opts, &vehicle))),
            );
        }
    }
    g.finish();
}

fn flight(c: &mut Criterion) {
    let spec = ten_second_flight();
    let plan = match plan_flight(&spec) {
        Ok(p) => p,
        Err(e) => panic!("built-in plan: {e}"),
    };
    let mut g = c.benchmark_group("flight_12s");
    g.bench_function("telemetry_100hz", |b| {
        b.iter(|| {
            let mut frames: Vec<Frame> = Vec::with_capacity(1300);
            black_box(fly(&spec, &plan, &mut frames))
        })
    });
    g.bench_function("no_telemetry_baseline", |b| {
        b.iter(|| black_box(fly(&spec, &plan, &mut Discard)))
    });
    g.finish();
}

/// The stored blob of the same flight: encoding it is work the service adds to each
/// flight on the simulation thread, so it is measured against the flight it stores.
fn telemetry(c: &mut Criterion) {
    let spec = ten_second_flight();
    let plan = match plan_flight(&spec) {
        Ok(p) => p,
        Err(e) => panic!("built-in plan: {e}"),
    };
    let mut frames: Vec<Frame> = Vec::new();
    if let Err(e) = fly(&spec, &plan, &mut frames) {
        panic!("built-in flight: {e}");
    }
    let blob = encode_frames(&frames);
    let mut g = c.benchmark_group("telemetry_12s");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("encode", |b| b.iter(|| black_box(encode_frames(&frames))));
    g.bench_function("decode", |b| b.iter(|| black_box(decode_frames(&blob))));
    g.finish();
}

/// The firmware's controllers against the geometric one on the same 100 Hz setpoint
/// stream: the ratio is the cost of flying what a real Crazyflie runs.
fn controllers(c: &mut Criterion) {
    let mut g = c.benchmark_group("setpoints_20s");
    for kind in ["geometric", "pid", "mellinger", "lee"] {
        let spec = setpoint_stream_flight(kind);
        let plan = match plan_flight(&spec) {
            Ok(p) => p,
            Err(e) => panic!("built-in plan: {e}"),
        };
        // a flight cut short would time less than the flight
        match fly(&spec, &plan, &mut Discard) {
            Ok(r) if r.outcome == quadflight::flight::Outcome::Completed => {}
            other => panic!("{kind} does not fly the stream: {other:?}"),
        }
        g.bench_function(kind, |b| {
            b.iter(|| black_box(fly(&spec, &plan, &mut Discard)))
        });
    }
    g.finish();
}

criterion_group!(benches, planning, flight, telemetry, controllers);
criterion_main!(benches);
