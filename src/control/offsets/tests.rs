use super::*;
use crate::control::test_fixtures::lcg;
use crate::vehicle::VehicleParams;

const DT: f64 = 0.005;
/// [rad/s], [m/s2] the mismatch set's IMU of opposite sense.
const B_R: f64 = 0.017_453;
const B_AY: f64 = -0.3;

/// What the sensors read on a car at `u` [m/s] running a circle of curvature `kappa`
/// [1/m] (0: straight) with the steering of the linear car, a crossfall of `bank_mps2`
/// (gravity's part on the accelerometer), the IMU biased by (B_R, B_AY), noise as the
/// simulator's default sensors (0.2 deg/s, 0.05 m/s2, 0.02 rad/s per wheel, 0.1 deg).
fn reading(g: &Geometry, u: f64, kappa: f64, bank_mps2: f64, seed: &mut u64) -> Inputs {
    let r = u * kappa;
    let delta = kappa * (g.wheelbase_m + g.understeer_rad_per_mps2 * u * u);
    let h = g.half_track_m;
    let mut wheels = [h, -h, h, -h];
    for y in wheels.iter_mut() {
        *y = (u - *y * r) / g.wheel_radius_m + 0.02 * 1.7 * lcg(seed);
    }
    Inputs {
        dt_s: DT,
        wheel_speed_radps: wheels,
        steer_wheel_rad: delta * g.steering_ratio + 0.0017 * 1.7 * lcg(seed),
        yaw_rate_radps: r + B_R + 0.0035 * 1.7 * lcg(seed),
        ay_mps2: u * r + bank_mps2 + B_AY + 0.05 * 1.7 * lcg(seed),
        motor_torque_nm: [100.0; 4],
        ..Default::default()
    }
}

fn run(g: &Geometry, s: &mut SensorOffsets, secs: f64, f: impl Fn(&mut u64) -> Inputs) {
    let mut seed = 7;
    for _ in 0..(secs / DT) as usize {
        s.update(g, &f(&mut seed), DT);
    }
}

fn geometry() -> Geometry {
    Geometry::new(&VehicleParams::default())
}

#[test]
fn both_offsets_converge_on_a_straight_run_and_the_deadband_closes() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // Before any learning the deadband is the whole bound going straight.
    assert_eq!(s.deadband_radps(0.0), MAX_YAW_RATE_OFFSET_RADPS);
    assert_eq!(s.deadband_radps(0.1), 0.0);
    assert!(s.learning_pending());
    run(&g, &mut s, 1.5, |seed| reading(&g, 25.0, 0.0, 0.0, seed));
    assert_eq!(s.learning(), Learning::Straight);
    // Within 0.05 deg/s and 0.03 m/s2 after 1.5 s of straight running at 90 km/h.
    let (er, eay) = (s.yaw_rate_radps() - B_R, s.lat_accel_mps2() - B_AY);
    assert!(er.abs() < 0.05f64.to_radians(), "yaw {}", er.to_degrees());
    assert!(eay.abs() < 0.03, "a_y {eay}");
    assert!(s.deadband_radps(0.0) < 0.03f64.to_radians() && !s.learning_pending());
    let c = s.correct(&reading(&g, 25.0, 0.0, 0.0, &mut 3));
    assert!(c.yaw_rate_radps.abs() < 0.02, "{}", c.yaw_rate_radps);
}

#[test]
fn a_gentle_curve_is_refused() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // 2 km radius at 90 km/h: 0.72 deg/s, 0.31 m/s2, 1.4 deg at the steering wheel; every
    // single sensor within a healthy offset's size.
    run(&g, &mut s, 3.0, |seed| {
        reading(&g, 25.0, 1.0 / 2000.0, 0.0, seed)
    });
    assert_eq!(s.learning(), Learning::Held);
    assert_eq!((s.yaw_rate_radps(), s.lat_accel_mps2()), (0.0, 0.0));
    assert!(s.learning_pending());
}

#[test]
fn a_yaw_the_wheels_show_is_refused_even_with_the_steering_straight() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // Steering straight, but the car yaws at 0.7 deg/s (a crosswind, a torque difference):
    // the wheels say so.
    run(&g, &mut s, 3.0, |seed| {
        let mut i = reading(&g, 25.0, 1.0 / 2000.0, 0.0, seed);
        i.steer_wheel_rad = 0.0;
        i
    });
    assert_eq!(s.learning(), Learning::Held);
    assert_eq!(s.yaw_rate_radps(), 0.0);
    // And straight but with the motors 100 Nm apart left to right.
    run(&g, &mut s, 3.0, |seed| {
        let mut i = reading(&g, 25.0, 0.0, 0.0, seed);
        i.motor_torque_nm = [150.0, 50.0, 150.0, 50.0];
        i
    });
    assert_eq!(s.yaw_rate_radps(), 0.0);
}

#[test]
fn a_steep_bank_is_refused_and_a_slight_one_is_learnt_within_the_bound() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // A 4 % crossfall reads 0.39 m/s2: with the -0.3 offset -0.69, more than any healthy
    // sensor's offset.
    run(&g, &mut s, 3.0, |seed| reading(&g, 25.0, 0.0, -0.39, seed));
    assert_eq!(s.learning(), Learning::Held);
    assert_eq!(s.lat_accel_mps2(), 0.0);
    // A 1 % one (0.1 m/s2) cannot be told from an offset: learnt, within the bound.
    let mut s = SensorOffsets::default();
    run(&g, &mut s, 3.0, |seed| reading(&g, 25.0, 0.0, -0.1, seed));
    assert!(s.lat_accel_mps2().abs() <= MAX_LAT_ACCEL_OFFSET_MPS2);
    let e = s.lat_accel_mps2() - (B_AY - 0.1);
    assert!(e.abs() < 0.03, "{e}");
}

#[test]
fn a_gyro_beyond_a_healthy_offset_is_not_learnt() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    run(&g, &mut s, 3.0, |seed| {
        let mut i = reading(&g, 25.0, 0.0, 0.0, seed);
        i.yaw_rate_radps += 0.02; // 2.1 deg/s in all
        i
    });
    assert_eq!(s.yaw_rate_radps(), 0.0);
}

#[test]
fn standstill_learns_the_gyro_only() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // Parked on a crossfall: the accelerometer reads gravity, the gyro its offset.
    run(&g, &mut s, 2.0, |seed| reading(&g, 0.0, 0.0, 0.5, seed));
    assert_eq!(s.learning(), Learning::Standstill);
    assert!((s.yaw_rate_radps() - B_R).abs() < 0.05f64.to_radians());
    assert_eq!(s.lat_accel_mps2(), 0.0);
}

#[test]
fn a_healthy_imu_is_left_as_it_reads() {
    let g = geometry();
    let mut s = SensorOffsets::default();
    // No offset: what the learning makes of the noise is not taken off.
    run(&g, &mut s, 3.0, |seed| {
        let mut i = reading(&g, 25.0, 0.0, 0.0, seed);
        i.yaw_rate_radps -= B_R;
        i.ay_mps2 -= B_AY;
        i
    });
    assert_eq!(s.learning(), Learning::Straight);
    let i = reading(&g, 25.0, 0.0, 0.0, &mut 5);
    assert_eq!(s.correct(&i), i);
}
