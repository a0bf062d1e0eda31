//! The planner's tests, continued: feasibility and envelope, evaluation, extreme cases.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::*;

// ------------------------------------------------------------ feasibility --

/// Brute-force evaluation of the documented sample set.
struct Brute {
    thrust_sq: f64,
    time: f64,
    speed: f64,
    acc: f64,
    excess: f64,
    above: [f64; 3],
    below: [f64; 3],
}

fn brute_force(plan: &Plan, interior: usize, g: f64) -> Brute {
    let traj = &plan.trajectory;
    let (lo, hi) = (plan.envelope.min, plan.envelope.max);
    let mut b = Brute {
        thrust_sq: -1.0,
        time: 0.0,
        speed: 0.0,
        acc: 0.0,
        excess: 0.0,
        above: [0.0; 3],
        below: [0.0; 3],
    };
    for j in 0..traj.segment_count() {
        let t = traj.segment_durations()[j];
        for m in 0..=interior + 1 {
            let tau = t * m as f64 / (interior + 1) as f64;
            let q = |r: usize| -> [f64; 3] {
                std::array::from_fn(|ax| deriv(traj.coefficients(j, ax), r, tau))
            };
            let (p, v, a) = (q(0), q(1), q(2));
            let th = a[0] * a[0] + a[1] * a[1] + (a[2] + g) * (a[2] + g);
            if th > b.thrust_sq {
                b.thrust_sq = th;
                b.time = traj.segment_starts()[j] + tau;
            }
            b.speed = b
                .speed
                .max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
            b.acc = b.acc.max((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt());
            let mut ex = 0.0;
            for ax in 0..3 {
                let up = p[ax] - hi[ax];
                let down = lo[ax] - p[ax];
                b.above[ax] = b.above[ax].max(up);
                b.below[ax] = b.below[ax].max(down);
                ex += up.max(down).max(0.0).powi(2);
            }
            b.excess = b.excess.max(ex.sqrt());
        }
    }
    b
}

#[test]
fn feasibility_and_envelope_equal_brute_force_sampling() {
    let mut rng = Rng(5);
    let limit = crazyflie();
    for degree in [3, 5, 7, 9] {
        for continuity in [Continuity::Smooth, Continuity::Stop] {
            for samples in [1, 3, 8] {
                let wps = random_waypoints(&mut rng, 25);
                let o = PlannerOptions {
                    degree,
                    continuity,
                    feasibility_samples_per_segment: samples,
                    ..PlannerOptions::default()
                };
                let p = plan(&wps, &o, &limit).expect("plan");
                let b = brute_force(&p, samples, limit.gravity_mps2);
                let f = &p.feasibility;
                let peak = limit.mass_kg * b.thrust_sq.sqrt();
                let close = |x: f64, y: f64, what: &str| {
                    assert!(
                        (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                        "degree {degree} {continuity:?} n={samples} {what}: {x} vs {y}"
                    )
                };
                close(f.peak_thrust_n, peak, "peak thrust");
                // The reported time is a sample whose thrust is the peak.
                let at = p.trajectory.eval(f.peak_thrust_time_s).acceleration
                    + Vector3::new(0.0, 0.0, limit.gravity_mps2);
                let at_time = limit.mass_kg * at.norm();
                assert!(
                    (at_time - peak).abs() <= 1e-6 * peak
                        || (b.time - f.peak_thrust_time_s).abs() < 1e-9,
                    "peak time {} (brute {})",
                    f.peak_thrust_time_s,
                    b.time
                );
                close(f.peak_speed_mps, b.speed, "peak speed");
                close(f.peak_acceleration_mps2, b.acc, "peak acceleration");
                close(f.thrust_ratio, peak / limit.max_thrust_n, "ratio");
                assert_eq!(f.feasible, f.peak_thrust_n <= limit.max_thrust_n);
                assert_eq!(f.time_scale_applied, 1.0);
                assert!((p.envelope.excess_m - b.excess).abs() <= 1e-9);
                for ax in 0..3 {
                    assert!((p.envelope.excess_above[ax] - b.above[ax]).abs() <= 1e-9);
                    assert!((p.envelope.excess_below[ax] - b.below[ax]).abs() <= 1e-9);
                }
            }
        }
    }
}

#[test]
fn envelope_reports_overshoot_above_the_waypoints() {
    // A sharp climb then a level leg: the minimum-jerk spline overshoots
    // the top altitude (like the seed's Path 2).
    let wps = vec![
        Waypoint::new(0.0, 0.0, 0.0, 0.0),
        Waypoint::new(0.2, 0.0, 2.0, 0.0),
        Waypoint::new(3.0, 0.0, 2.0, 0.0),
        Waypoint::new(3.2, 0.0, 0.0, 0.0),
    ];
    let p = plan_with(&wps, |_| {});
    let e = &p.envelope;
    assert_eq!(e.min, Vector3::new(0.0, 0.0, 0.0));
    assert_eq!(e.max, Vector3::new(3.2, 0.0, 2.0));
    assert!(e.excess_above.z > 0.01, "{e:?}");
    assert!(e.excess_m >= e.excess_above.z);
    // Dense check: the true overshoot is at least the sampled one.
    let d = p.trajectory.duration();
    let zmax = (0..=20_000)
        .map(|i| p.trajectory.eval(d * i as f64 / 20_000.0).position.z)
        .fold(f64::MIN, f64::max);
    assert!(zmax - 2.0 >= e.excess_above.z - 1e-12);
}

#[test]
fn thrust_margin_scales_time_minimally() {
    let wps = vec![
        Waypoint::new(0.0, 0.0, 1.0, 0.0),
        Waypoint::new(2.0, 1.0, 1.5, 0.5),
        Waypoint::new(4.0, -1.0, 1.0, 1.0),
        Waypoint::new(6.0, 0.0, 2.0, 0.0),
    ];
    let limit = crazyflie();
    let fast = |o: &mut PlannerOptions| o.time_allocation = TimeAllocation::Explicit(vec![0.6; 3]);
    let raw = plan_with(&wps, fast);
    let margin = 0.8;
    let allowed = margin * limit.max_thrust_n;
    assert!(
        raw.feasibility.peak_thrust_n > allowed,
        "test needs an infeasible plan"
    );
    let scaled = plan_with(&wps, |o| {
        fast(o);
        o.thrust_margin = Some(margin);
    });
    let f = scaled.feasibility;
    let alpha = f.time_scale_applied;
    assert!(alpha > 1.0);
    assert!(f.peak_thrust_n <= allowed * (1.0 + 1e-6), "{f:?}");
    assert!(
        f.peak_thrust_n >= allowed * (1.0 - 1e-6),
        "not minimal: {f:?}"
    );
    assert!(f.feasible);
    assert!((scaled.trajectory.duration() - alpha * raw.trajectory.duration()).abs() < 1e-9);
    // Slightly less stretching violates the margin (time_scale stretches
    // every segment exactly like the applied uniform scaling).
    let less = plan_with(&wps, |o| {
        fast(o);
        o.time_scale = alpha * 0.999;
    });
    assert!(less.feasibility.peak_thrust_n > allowed);
    // Uniform scaling maps the spline exactly: c_j → c_j / α^j.
    let mut manual = raw.trajectory.clone();
    manual.scale_time(alpha);
    for j in 0..manual.segment_count() {
        for ax in 0..4 {
            for (a, b) in manual
                .coefficients(j, ax)
                .iter()
                .zip(scaled.trajectory.coefficients(j, ax))
            {
                assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-12));
            }
        }
    }
    // Speed and acceleration shrink by α and α².
    assert!((f.peak_speed_mps * alpha - raw.feasibility.peak_speed_mps).abs() < 1e-9);
    assert!(
        (f.peak_acceleration_mps2 * alpha * alpha - raw.feasibility.peak_acceleration_mps2).abs()
            < 1e-9
    );
    // The path itself is unchanged.
    assert!((scaled.planned_distance_m - raw.planned_distance_m).abs() < 1e-9);
    // A feasible plan is left alone.
    let calm = plan_with(&wps, |o| o.thrust_margin = Some(1.0));
    assert_eq!(calm.feasibility.time_scale_applied, 1.0);
}

#[test]
fn thrust_margin_errors_when_hover_is_impossible() {
    let wps = random_waypoints(&mut Rng(3), 4);
    let limit = ThrustLimit {
        mass_kg: 0.05,
        gravity_mps2: 9.81,
        max_thrust_n: 0.6,
    };
    let o = PlannerOptions {
        thrust_margin: Some(0.5),
        ..PlannerOptions::default()
    };
    let err = plan(&wps, &o, &limit).expect_err("hover needs 0.49 N > 0.3 N");
    assert!(matches!(err, PlanError::HoverInfeasible { .. }), "{err:?}");
    assert_eq!(err.field(), "vehicle.max_thrust_n");
    // Without a margin the plan is simply reported infeasible.
    let p = plan(&wps, &PlannerOptions::default(), &limit).expect("plan");
    assert!(p.feasibility.peak_thrust_n >= 0.05 * 9.81 - 1e-12);
}

#[test]
fn straight_line_distance_and_thrust() {
    let wps = vec![
        Waypoint::new(1.0, 2.0, 1.0, 0.0),
        Waypoint::new(4.0, 6.0, 1.0, 0.0),
    ];
    let p = plan_with(&wps, |o| {
        o.time_allocation = TimeAllocation::Explicit(vec![2.0])
    });
    assert!(
        (p.planned_distance_m - 5.0).abs() < 1e-12,
        "{}",
        p.planned_distance_m
    );
    // Minimum jerk rest-to-rest: v(s) = 30 s²(1 − s)² d/T; the samples
    // nearest the mid-time peak are s = 4/9 and 5/9.
    let s: f64 = 4.0 / 9.0;
    let sampled = 30.0 * s * s * (1.0 - s) * (1.0 - s) * 5.0 / 2.0;
    assert!((p.feasibility.peak_speed_mps - sampled).abs() < 1e-12);
    let hover = 0.027 * 9.81;
    assert!(p.feasibility.peak_thrust_n > hover);
}

#[test]
fn planned_distance_matches_fine_integration() {
    let wps = random_waypoints(&mut Rng(17), 12);
    for degree in [3, 5, 7] {
        let p = plan_with(&wps, |o| o.degree = degree);
        let traj = &p.trajectory;
        let mut fine = 0.0;
        for j in 0..traj.segment_count() {
            let t0 = traj.segment_starts()[j];
            let t = traj.segment_durations()[j];
            let n = 4000;
            for i in 0..n {
                // Midpoint rule on the speed.
                let tm = t0 + t * (i as f64 + 0.5) / n as f64;
                fine += traj.eval(tm).velocity.norm() * t / n as f64;
            }
        }
        assert!(
            (p.planned_distance_m - fine).abs() <= 1e-5 * fine,
            "{} vs {fine}",
            p.planned_distance_m
        );
    }
}

// ------------------------------------------------------------- evaluation --

#[test]
fn evaluation_ends_are_at_rest() {
    let wps = random_waypoints(&mut Rng(1), 5);
    let p = plan_with(&wps, |_| {});
    let traj = &p.trajectory;
    let first = &p.waypoints[0];
    let last = p.waypoints.last().expect("kept");
    for t in [-1.0, 0.0, f64::NAN, f64::NEG_INFINITY] {
        let o = traj.eval(t);
        assert_eq!(o.position, first.position);
        assert_eq!(o.yaw, first.yaw);
        assert_eq!(o.velocity, Vector3::zeros());
        assert_eq!(o.snap, Vector3::zeros());
        assert_eq!(o.yaw_rate, 0.0);
        let mut c = 3;
        assert_eq!(traj.eval_from(t, &mut c), o);
    }
    for t in [traj.duration(), traj.duration() + 5.0, f64::INFINITY] {
        let o = traj.eval(t);
        assert_eq!(o.position, last.position);
        assert_eq!(o.yaw, last.yaw);
        assert_eq!(o.acceleration, Vector3::zeros());
        assert_eq!(o.jerk, Vector3::zeros());
        assert_eq!(o.yaw_acceleration, 0.0);
    }
    // Just inside the ends the trajectory is continuous with the rest state.
    let o = traj.eval(1e-9);
    assert!((o.position - first.position).norm() < 1e-9);
    let o = traj.eval(traj.duration() - 1e-9);
    assert!((o.position - last.position).norm() < 1e-9);
}

#[test]
fn eval_derivatives_match_coefficients_and_cursor_matches_search() {
    let wps = random_waypoints(&mut Rng(8), 9);
    let p = plan_with(&wps, |o| o.degree = 7);
    let traj = &p.trajectory;
    let d = traj.duration();
    let mut cursor = 0;
    let mut rng = Rng(4);
    for i in 0..=2000 {
        let t = d * i as f64 / 2000.0;
        let o = traj.eval(t);
        assert_eq!(traj.eval_from(t, &mut cursor), o);
        if t > 0.0 && t < d {
            let j = traj.segment_starts().partition_point(|&s| s <= t) - 1;
            assert_eq!(cursor, j);
            let tau = t - traj.segment_starts()[j];
            let c = |ax: usize, r: usize| deriv(traj.coefficients(j, ax), r, tau);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
            for ax in 0..3 {
                assert!(close(o.position[ax], c(ax, 0)));
                assert!(close(o.velocity[ax], c(ax, 1)));
                assert!(close(o.acceleration[ax], c(ax, 2)));
                assert!(close(o.jerk[ax], c(ax, 3)));
                assert!(close(o.snap[ax], c(ax, 4)));
            }
            assert!(close(o.yaw, c(3, 0)));
            assert!(close(o.yaw_rate, c(3, 1)));
            assert!(close(o.yaw_acceleration, c(3, 2)));
        }
        // Random (non-monotone) queries with arbitrary cursors agree too.
        let tr = rng.uniform(-1.0, d + 1.0);
        let mut wild = (rng.next_u64() % 1000) as usize;
        assert_eq!(traj.eval_from(tr, &mut wild), traj.eval(tr));
    }
}

#[test]
fn scale_time_maps_the_trajectory_exactly() {
    let wps = random_waypoints(&mut Rng(21), 6);
    let p = plan_with(&wps, |_| {});
    let mut s = p.trajectory.clone();
    let alpha = 1.7;
    s.scale_time(alpha);
    assert!((s.duration() - alpha * p.trajectory.duration()).abs() < 1e-12);
    for i in 1..100 {
        let t = p.trajectory.duration() * i as f64 / 100.0;
        let a = p.trajectory.eval(t);
        let b = s.eval(alpha * t);
        assert!((a.position - b.position).norm() < 1e-9);
        assert!((a.velocity - alpha * b.velocity).norm() < 1e-9);
        assert!((a.acceleration - alpha * alpha * b.acceleration).norm() < 1e-8);
        assert!((a.yaw_rate - alpha * b.yaw_rate).abs() < 1e-9);
    }
    let before = s.clone();
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        s.scale_time(bad);
        assert_eq!(s, before);
    }
    assert!(s.coefficients(99, 0).is_empty());
    assert!(s.coefficients(0, 4).is_empty());
}

// ------------------------------------------------------- extreme cases --

#[test]
fn two_points_a_micrometre_apart() {
    let wps = vec![
        Waypoint::new(1.0, 1.0, 1.0, 0.0),
        Waypoint::new(1.0 + 1e-6, 1.0, 1.0, 0.0),
    ];
    for degree in [3, 5, 15] {
        let p = plan_with(&wps, |o| o.degree = degree);
        let t = p.trajectory.duration();
        assert!((t - (1e-6f64).ln_1p() / 0.6).abs() <= 1e-15, "{t}");
        assert_plan_finite(&p);
        assert_interpolates(&p, 1e-15);
        assert!((p.planned_distance_m - 1e-6).abs() < 1e-15);
    }
}

#[test]
fn thousands_of_collinear_points() {
    let n = 5000;
    let line: Vec<Waypoint> = (0..n)
        .map(|i| Waypoint::new(0.001 * i as f64, 0.002 * i as f64, 1.0, 0.0))
        .collect();
    let p = plan_with(&line, |_| {});
    assert_eq!(p.kept, vec![0, n - 1]);
    assert_plan_finite(&p);
    // Unequal spacing keeps them all; the solve must still be fine.
    let mut rng = Rng(12);
    let mut x = 0.0;
    let uneven: Vec<Waypoint> = (0..3000)
        .map(|_| {
            x += rng.uniform(0.001, 0.05);
            Waypoint::new(x, 0.5 * x, 1.0, 0.0)
        })
        .collect();
    for degree in [3, 5, 7, 9] {
        let p = plan_with(&uneven, |o| o.degree = degree);
        assert_eq!(p.kept.len(), uneven.len());
        assert_plan_finite(&p);
        assert_stress_continuity(&p.trajectory, degree, true);
        assert_interpolates(&p, 1e-12);
        assert!(p.envelope.excess_m < 1e-6, "{:?}", p.envelope);
    }
}

#[test]
fn millimetre_segments_next_to_kilometre_segments() {
    let mut wps = Vec::new();
    let mut x = 0.0;
    for i in 0..40 {
        wps.push(Waypoint::new(x, (i % 3) as f64 * 1e-3, 10.0, 0.0));
        x += if i % 2 == 0 { 1e-3 } else { 1e3 };
    }
    for degree in [3, 5, 7, 9] {
        for continuity in [Continuity::Smooth, Continuity::Stop] {
            let p = plan_with(&wps, |o| {
                o.degree = degree;
                o.continuity = continuity;
            });
            assert_plan_finite(&p);
            assert_interpolates(&p, 1e-12);
            assert_stress_continuity(&p.trajectory, degree, continuity == Continuity::Smooth);
        }
    }
}

#[test]
fn microsecond_segments_next_to_ten_second_segments() {
    let mut rng = Rng(31);
    let wps = random_waypoints(&mut rng, 12);
    let times: Vec<f64> = (0..11)
        .map(|i| if i % 2 == 0 { 1e-6 } else { 10.0 })
        .collect();
    for degree in [3, 5, 7] {
        let p = plan_with(&wps, |o| {
            o.degree = degree;
            o.time_allocation = TimeAllocation::Explicit(times.clone());
        });
        assert_plan_finite(&p);
        assert_interpolates(&p, 1e-12);
        assert_stress_continuity(&p.trajectory, degree, true);
    }
}

#[test]
fn all_waypoints_equal_is_too_few() {
    let same = vec![Waypoint::new(1.0, 2.0, 3.0, 0.5); 10];
    let err = plan(&same, &PlannerOptions::default(), &crazyflie()).expect_err("equal");
    assert_eq!(err, PlanError::TooFewWaypoints { distinct: 1 });
    assert_eq!(err.field(), "waypoints");
    let err = plan(&[], &PlannerOptions::default(), &crazyflie()).expect_err("empty");
    assert_eq!(err, PlanError::TooFewWaypoints { distinct: 0 });
    let err = plan(&same[..1], &PlannerOptions::default(), &crazyflie()).expect_err("one");
    assert_eq!(err, PlanError::TooFewWaypoints { distinct: 1 });
}

#[test]
fn extreme_magnitudes_do_not_panic_or_produce_nan() {
    let cases: Vec<Vec<Waypoint>> = vec![
        vec![
            Waypoint::new(0.0, 0.0, 0.0, 0.0),
            Waypoint::new(1e150, 0.0, 0.0, 0.0),
        ],
        vec![
            Waypoint::new(0.0, 0.0, 0.0, 0.0),
            Waypoint::new(1e-300, 0.0, 0.0, 0.0),
            Waypoint::new(1.0, 0.0, 0.0, 0.0),
        ],
        vec![
            Waypoint::new(0.0, 0.0, 0.0, 1e300),
            Waypoint::new(1.0, 0.0, 0.0, -1e300),
            Waypoint::new(2.0, 3.0, 0.0, 0.0),
        ],
        vec![
            Waypoint::new(-1e308, 0.0, 0.0, 0.0),
            Waypoint::new(1e308, 0.0, 0.0, 0.0),
        ],
    ];
    for wps in &cases {
        for degree in [3, 5, 15] {
            for scale in [1e-12, 1.0, 1e12] {
                match plan(&wps[..], &options(degree, Continuity::Smooth), &crazyflie()).and_then(
                    |_| {
                        plan(
                            &wps[..],
                            &PlannerOptions {
                                degree,
                                time_scale: scale,
                                ..PlannerOptions::default()
                            },
                            &crazyflie(),
                        )
                    },
                ) {
                    Ok(p) => assert_plan_finite(&p),
                    Err(e) => assert!(!e.to_string().is_empty()),
                }
            }
        }
    }
}

// ------------------------------------------------------------- validation --

#[test]
fn validation_errors_name_the_field() {
    let good = random_waypoints(&mut Rng(2), 4);
    let limit = crazyflie();
    let check = |wps: &[Waypoint], o: PlannerOptions, l: ThrustLimit, field: &str| -> PlanError {
        let e = plan(wps, &o, &l).expect_err("invalid input");
        assert_eq!(e.field(), field, "{e}");
        e
    };
    let mut bad = good.clone();
    bad[3].position.y = f64::NAN;
    let e = check(
        &bad,
        PlannerOptions::default(),
        limit,
        "waypoints[3].position",
    );
    assert_eq!(
        e,
        PlanError::NonFinite {
            index: 3,
            field: "position"
        }
    );
    let mut bad = good.clone();
    bad[1].yaw = f64::INFINITY;
    check(&bad, PlannerOptions::default(), limit, "waypoints[1].yaw");

    for degree in [0, 1, 2, 4, 16, 17, 101] {
        let e = check(
            &good,
            options(degree, Continuity::Smooth),
            limit,
            "planner.degree",
        );
        assert_eq!(
            e.to_string(),
            format!("planner.degree must be an odd number from 3 to 15, got {degree}")
        );
    }
    let with = |f: &dyn Fn(&mut PlannerOptions)| {
        let mut o = PlannerOptions::default();
        f(&mut o);
        o
    };
    for k_t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let o = with(&|o| o.time_allocation = TimeAllocation::Log { k_t });
        let e = check(&good, o, limit, "planner.k_t");
        assert!(
            e.to_string()
                .starts_with("planner.k_t must be a positive finite number")
        );
    }
    let o = with(&|o| o.time_allocation = TimeAllocation::ConstantSpeed { speed_mps: 0.0 });
    check(&good, o, limit, "planner.speed_mps");
    let o = with(&|o| o.time_allocation = TimeAllocation::Explicit(vec![1.0; 2]));
    let e = check(&good, o, limit, "planner.segment_times");
    assert_eq!(
        e,
        PlanError::ExplicitTimesMismatch {
            expected: 3,
            got: 2
        }
    );
    let o = with(&|o| o.time_allocation = TimeAllocation::Explicit(vec![1.0, -2.0, 1.0]));
    check(&good, o, limit, "planner.segment_times[1]");
    let o = with(&|o| o.time_allocation = TimeAllocation::Explicit(vec![1.0, 0.0, 1.0]));
    let e = check(&good, o, limit, "planner.segment_times");
    assert!(
        matches!(e, PlanError::InvalidDuration { from: 1, to: 2, .. }),
        "{e:?}"
    );
    check(
        &good,
        with(&|o| o.time_scale = 0.0),
        limit,
        "planner.time_scale",
    );
    check(
        &good,
        with(&|o| o.duplicate_tolerance_m = -1.0),
        limit,
        "planner.duplicate_tolerance_m",
    );
    check(
        &good,
        with(&|o| o.collinear_tolerance = f64::NAN),
        limit,
        "planner.collinear_tolerance",
    );
    for m in [0.0, 1.5, f64::NAN] {
        check(
            &good,
            with(&|o| o.thrust_margin = Some(m)),
            limit,
            "planner.thrust_margin",
        );
    }
    check(
        &good,
        with(&|o| o.feasibility_samples_per_segment = 0),
        limit,
        "planner.feasibility_samples_per_segment",
    );
    let l = ThrustLimit {
        mass_kg: 0.0,
        ..limit
    };
    check(&good, PlannerOptions::default(), l, "vehicle.mass_kg");
    let l = ThrustLimit {
        gravity_mps2: -9.81,
        ..limit
    };
    check(&good, PlannerOptions::default(), l, "vehicle.gravity_mps2");
    let l = ThrustLimit {
        max_thrust_n: f64::INFINITY,
        ..limit
    };
    check(&good, PlannerOptions::default(), l, "vehicle.max_thrust_n");
}

#[test]
fn defaults_are_as_documented() {
    let o = PlannerOptions::default();
    assert_eq!(o.degree, 5);
    assert_eq!(o.continuity, Continuity::Smooth);
    assert_eq!(o.time_allocation, TimeAllocation::Log { k_t: 0.6 });
    assert_eq!(o.time_scale, 1.0);
    assert!(o.remove_redundant);
    assert_eq!(o.duplicate_tolerance_m, 1e-9);
    assert_eq!(o.collinear_tolerance, 1e-6);
    assert_eq!(o.thrust_margin, None);
    assert_eq!(o.feasibility_samples_per_segment, 8);
    assert_eq!(Continuity::default(), Continuity::Smooth);
}

#[test]
fn gauss_legendre_integrates_polynomials_exactly() {
    let rule = super::feasibility::gauss_legendre_unit(8);
    assert_eq!(rule.len(), 8);
    for j in 0..=15 {
        let q: f64 = rule.iter().map(|(s, w)| w * s.powi(j)).sum();
        assert!((q - 1.0 / (j as f64 + 1.0)).abs() < 1e-15, "s^{j}: {q}");
    }
}

// --------------------------------------------------------------- proptest --

fn waypoint_strategy() -> impl Strategy<Value = Waypoint> {
    (-5.0..5.0f64, -5.0..5.0f64, 0.0..4.0f64, -10.0..10.0f64)
        .prop_map(|(x, y, z, yaw)| Waypoint::new(x, y, z, yaw))
}

proptest! {
    // No failure persistence: a regression file would land outside this
    // module's directory.
    #![proptest_config(ProptestConfig {
        cases: 96,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_waypoint_sets_plan_cleanly(
        wps in prop::collection::vec(waypoint_strategy(), 2..50),
        degree in prop::sample::select(vec![3usize, 5, 7]),
        stop in any::<bool>(),
        repeat in 0usize..3,
    ) {
        // Occasionally repeat points to exercise the clean-up.
        let mut wps = wps;
        if repeat > 0 && wps.len() > 2 {
            let copy = wps[1];
            wps.insert(1, copy);
        }
        let continuity = if stop { Continuity::Stop } else { Continuity::Smooth };
        let p = plan(&wps, &options(degree, continuity), &crazyflie()).expect("plan");
        prop_assert!(p.kept.len() >= 2);
        prop_assert_eq!(p.kept.len() + p.removed.len(), wps.len());
        prop_assert_eq!(p.trajectory.segment_count(), p.kept.len() - 1);
        assert_interpolates(&p, 1e-11);
        // Orders 0..k hold by construction; the solved orders k..=2k−2 are
        // held to 1e-9 for degrees 3 and 5 and to 1e-8 for degree 7, whose
        // top order occasionally reaches ~1.5e-9 on sets mixing very short
        // and long segments (the double-precision limit of the Hermite form,
        // see the `solve` module docs).
        let k = degree.div_ceil(2);
        assert_continuity(&p.trajectory, k - 1, 1e-9, Scale::Value);
        if !stop {
            let tol = if degree <= 5 { 1e-9 } else { 1e-8 };
            assert_continuity_from(&p.trajectory, k, 2 * k - 2, tol, Scale::Value);
        }
        assert_plan_finite(&p);
        let d = p.trajectory.duration();
        let mut cursor = 0;
        for i in 0..=200 {
            let t = d * i as f64 / 200.0;
            let o = p.trajectory.eval_from(t, &mut cursor);
            assert_output_finite(&o);
            prop_assert_eq!(o, p.trajectory.eval(t));
        }
    }
}

#[test]
fn kinematics_only_evaluation_matches_the_full_one() {
    let wps: Vec<Waypoint> = [
        [0.0, 0.0, 0.0],
        [1.0, 0.5, 0.2],
        [2.0, -0.5, 1.0],
        [2.5, 1.0, 1.5],
    ]
    .iter()
    .map(|p| Waypoint::new(p[0], p[1], p[2], 0.3))
    .collect();
    let limit = ThrustLimit {
        mass_kg: 0.03,
        gravity_mps2: 9.81,
        max_thrust_n: 0.575,
    };
    let p = plan(&wps, &PlannerOptions::default(), &limit).expect("plan");
    let (mut c1, mut c2) = (0, 0);
    let d = p.trajectory.duration();
    for i in 0..=400 {
        let t = d * f64::from(i) / 390.0 - 0.01;
        let full = p.trajectory.eval_from(t, &mut c1);
        let kin = p.trajectory.eval_kinematics_from(t, &mut c2);
        assert_eq!(full.position, kin.position);
        assert_eq!(full.velocity, kin.velocity);
        assert_eq!(full.acceleration, kin.acceleration);
        assert_eq!(full.yaw, kin.yaw);
        assert_eq!(kin.jerk, nalgebra::Vector3::zeros());
        assert_eq!(c1, c2);
    }
}

/// The lane evaluator of the control loop against the polynomial evaluation, for
/// degrees 3 to 9, times before, inside and after the trajectory, and yaw.
fn lane_evaluator_agrees<L: crate::math::lanes::Lanes>() {
    let limit = crazyflie();
    let mut rng = Rng(11);
    for degree in [3usize, 5, 7, 9] {
        let mut wps = random_waypoints(&mut rng, 7);
        for (i, w) in wps.iter_mut().enumerate() {
            w.yaw = 0.4 * i as f64;
        }
        let opts = PlannerOptions {
            degree,
            ..PlannerOptions::default()
        };
        let p = plan(&wps, &opts, &limit).expect("plan");
        let d = p.trajectory.duration();
        let mut lanes = KinematicsCursor::<L>::default();
        let mut cursor = 0;
        for i in 0..=997 {
            let t = d * (f64::from(i) / 950.0) - 0.02;
            let got = lanes.eval(&p.trajectory, t);
            let want = p.trajectory.eval_kinematics_from(t, &mut cursor);
            let close =
                |a: &Vector3<f64>, b: &Vector3<f64>| (a - b).norm() <= 1e-9 * (1.0 + b.norm());
            assert!(close(&got.position, &want.position), "t {t}");
            assert!(close(&got.velocity, &want.velocity), "t {t}");
            assert!(close(&got.acceleration, &want.acceleration), "t {t}");
            for (a, b) in [
                (got.yaw, want.yaw),
                (got.yaw_rate, want.yaw_rate),
                (got.yaw_acceleration, want.yaw_acceleration),
            ] {
                assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "t {t}: {a} {b}");
            }
            assert_eq!(got.jerk, Vector3::zeros());
            assert_eq!(lanes.segment(), cursor);
        }
    }
}

#[test]
fn lane_evaluator_matches_the_polynomials() {
    lane_evaluator_agrees::<crate::math::lanes::Scalar>();
}

#[cfg(target_arch = "x86_64")]
#[test]
fn lane_evaluator_gives_the_same_bits_on_avx() {
    use crate::math::lanes::{Avx, Scalar};
    #[target_feature(enable = "avx2")]
    fn run() {
        lane_evaluator_agrees::<Avx>();
        let wps = [
            Waypoint::new(0.0, 0.0, 0.0, 0.0),
            Waypoint::new(1.0, 2.0, 0.5, 1.0),
            Waypoint::new(-1.0, 2.5, 1.5, -0.5),
        ];
        let p = plan(&wps, &PlannerOptions::default(), &crazyflie()).expect("plan");
        let (mut a, mut s) = (
            KinematicsCursor::<Avx>::default(),
            KinematicsCursor::<Scalar>::default(),
        );
        for i in 0..500 {
            let t = p.trajectory.duration() * f64::from(i) / 499.0;
            assert_eq!(a.eval(&p.trajectory, t), s.eval(&p.trajectory, t));
        }
    }
    if crate::math::lanes::avx2_or_skip("lane_evaluator_gives_the_same_bits_on_avx") {
        // SAFETY: AVX2 was detected just above.
        unsafe { run() }
    }
}

#[test]
fn avx_and_portable_kernels_give_the_same_plan() {
    // `plan` takes the AVX2 kernels where the CPU has them; the portable ones must give
    // the same bits (Debug prints every f64 exactly, signed zeros included)
    if !crate::math::lanes::avx2_or_skip("avx_and_portable_kernels_give_the_same_plan") {
        return;
    }
    let mut rng = Rng(0x5EED_1A7E);
    let mut cases = 0;
    for degree in [3, 5, 7, 9, 15] {
        for continuity in [Continuity::Smooth, Continuity::Stop] {
            for margin in [None, Some(0.9)] {
                let n = 2 + (rng.next_u64() % 40) as usize;
                let wps = random_waypoints(&mut rng, n);
                let opts = PlannerOptions {
                    thrust_margin: margin,
                    feasibility_samples_per_segment: 1 + (rng.next_u64() % 12) as usize,
                    ..options(degree, continuity)
                };
                let fast = plan(&wps, &opts, &crazyflie());
                let portable = plan_on(&wps, &opts, &crazyflie(), true);
                assert_eq!(
                    format!("{fast:?}"),
                    format!("{portable:?}"),
                    "degree {degree}, {continuity:?}, margin {margin:?}"
                );
                cases += usize::from(fast.is_ok());
            }
        }
    }
    assert!(cases >= 15, "most cases plan: {cases}");
}
