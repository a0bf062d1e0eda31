use super::*;

#[test]
fn plus_allocation_is_eq4() {
    let p = VehicleParams::crazyflie();
    let a = p.allocation_matrix();
    let f = nalgebra::Vector4::new(0.07, 0.08, 0.065, 0.072);
    let u = a * f;
    let l = p.arm_length_m;
    let m = f.map(|fi| fi / p.k_f * p.k_m);
    assert!((u[0] - f.sum()).abs() < 1e-15);
    assert!((u[1] - l * (f[1] - f[3])).abs() < 1e-15);
    assert!((u[2] - l * (f[2] - f[0])).abs() < 1e-15);
    assert!((u[3] - (m[0] - m[1] + m[2] - m[3])).abs() < 1e-18);
}

#[test]
fn x_layout_is_a_rotated_list_and_invertible() {
    let p = VehicleParams::crazyflie_x();
    let d = p.arm_length_m / 2f64.sqrt();
    assert!((p.rotors[0].position - Vec3::new(d, d, 0.0)).norm() < 1e-15);
    assert!((p.rotors[1].position - Vec3::new(-d, d, 0.0)).norm() < 1e-15);
    assert!(p.validate().is_ok());
    let a = p.allocation_matrix();
    let inv = a.try_inverse().expect("X layout is invertible");
    assert!((a * inv - Matrix4::identity()).norm() < 1e-9);
}

#[test]
fn hover_speed_carries_weight() {
    let p = VehicleParams::crazyflie();
    let w = p.hover_rotor_speed();
    assert!((4.0 * p.k_f * w * w - p.mass_kg * p.gravity).abs() < 1e-15);
    assert!(w < p.rotor_speed_max);
}

#[test]
fn non_finite_anywhere_is_caught() {
    let ok = State::at_rest(Vec3::new(1.0, 2.0, 3.0), 0.3, 1800.0);
    assert!(ok.is_finite());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut s = ok;
        s.angular_velocity.y = bad;
        assert!(!s.is_finite());
        let mut s = ok;
        s.rotor_speeds[3] = bad;
        assert!(!s.is_finite());
        let mut s = ok;
        s.position.x = bad;
        s.velocity.x = -bad;
        assert!(!s.is_finite());
    }
}

#[test]
fn battery_and_drag_defaults_are_valid_and_checked() {
    let mut p = VehicleParams::crazyflie();
    assert_eq!((p.battery, p.body_drag), (None, None));
    p.battery = Some(BatteryParams::default());
    p.body_drag = Some(BodyDrag::default());
    assert!(p.validate().is_ok());
    p.battery = Some(BatteryParams {
        efficiency: 1.5,
        ..BatteryParams::default()
    });
    assert_eq!(p.validate().unwrap_err().0, "vehicle.battery.efficiency");
    p.battery = Some(BatteryParams {
        initial_soc: -0.1,
        ..BatteryParams::default()
    });
    assert_eq!(p.validate().unwrap_err().0, "vehicle.battery.soc");
    p.battery = None;
    p.body_drag = Some(BodyDrag {
        linear: Vec3::new(0.0, -1.0, 0.0),
        ..BodyDrag::default()
    });
    assert_eq!(p.validate().unwrap_err().0, "vehicle.body_drag");
    // the tables rise monotonically from their stated ends
    assert_eq!(LIPO_OCV_TABLE[0], (0.0, 3.0));
    assert_eq!(LIPO_OCV_TABLE[LIPO_OCV_TABLE.len() - 1], (1.0, 4.2));
    for t in [&LIPO_OCV_TABLE[..], &CRAZYFLIE_MOTOR_TABLE[..]] {
        assert!(t.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 > w[0].1));
    }
}

#[test]
fn crazyflie_2_1_presets_are_valid_and_hover_within_their_motors() {
    for name in ["crazyflie-2.1", "crazyflie-2.1-brushless"] {
        let p = VehicleParams::preset(name).expect("preset");
        assert_eq!(p.preset, name);
        assert!(p.validate().is_ok(), "{name}");
        // hover needs well under the highest rotor speed, with room for a deck
        let w = p.hover_rotor_speed();
        assert!(w < 0.75 * p.rotor_speed_max, "{name}: {w}");
        // the motor curve reaches the hover thrust below its measured range
        let c = p.motor_curve.expect("curve");
        let hover = p.mass_kg * p.gravity / 4.0;
        let v = c.voltage_for(hover);
        assert!(v > 0.5 && v < c.max_voltage_v, "{name}: {v}");
        assert!((c.thrust(v) - hover).abs() < 1e-12);
    }
    // the 2.1's k_f gives the per-rotor hover thrust at about 1500 rad/s
    let p = VehicleParams::crazyflie_2_1();
    assert!((p.hover_rotor_speed() - 1445.0).abs() < 10.0);
    let heavy = p.clone().with_deck_mass(0.0027);
    assert!((heavy.mass_kg - 0.0297).abs() < 1e-15);
    assert_eq!(heavy.deck_mass_kg, 0.0027);
    assert_eq!(heavy.inertia, p.inertia);
    let bad = VehicleParams {
        deck_mass_kg: -1.0,
        ..p
    };
    assert_eq!(bad.validate().unwrap_err().0, "vehicle.deck_mass_kg");
}

#[test]
fn crazyflie_layout_yaws_positively_on_m2_and_m4() {
    let p = VehicleParams::crazyflie_2_1();
    let a = p.allocation_matrix();
    // M2 and M4 up, M1 and M3 down by as much: pure positive yaw
    let u = a * Vec4::new(-1e-3, 1e-3, -1e-3, 1e-3);
    assert!(u[0].abs() < 1e-18 && u[1].abs() < 1e-18 && u[2].abs() < 1e-18);
    assert!(u[3] > 0.0);
    // M3 and M4 (at +y) up: positive roll; M2 and M3 (at −x) up: positive pitch
    let roll = a * Vec4::new(0.0, 0.0, 1e-3, 1e-3);
    assert!(roll[1] > 0.0);
    let pitch = a * Vec4::new(0.0, 1e-3, 1e-3, 0.0);
    assert!(pitch[2] > 0.0);
}

#[test]
fn validate_names_the_field() {
    let mut p = VehicleParams::crazyflie();
    p.mass_kg = -1.0;
    assert_eq!(p.validate().unwrap_err().0, "vehicle.mass_kg");
    let mut p = VehicleParams::crazyflie();
    p.rotor_speed_min = 3000.0;
    assert_eq!(p.validate().unwrap_err().0, "vehicle.rotor_speed_min");
}

proptest::proptest! {
    #[test]
    fn a_motor_voltage_gives_back_its_thrust(frac in 0.0f64..1.0) {
        for c in [MotorCurve::CRAZYFLIE_2_1, MotorCurve::CRAZYFLIE_2_1_BRUSHLESS] {
            let top = c.thrust(c.max_voltage_v);
            let want = frac * top;
            let v = c.voltage_for(want);
            proptest::prop_assert!((0.0..=10.0).contains(&v));
            if want >= c.thrust(0.0) {
                proptest::prop_assert!((c.thrust(v) - want).abs() < 1e-10, "{} at {}", want, v);
            }
        }
    }
}
