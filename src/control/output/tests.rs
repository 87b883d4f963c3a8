//! The output stage's limits, projections and the wheel-slip limiter.

use super::*;

/// The default controller's slip limiter (`ControllerParams`' defaults).
const LIMIT: SlipLimit = SlipLimit {
    slip: 0.08,
    gain_nm: 10_000.0,
    onset_share: 0.8,
    release_nmps: 300.0,
};

fn stage() -> OutputStage {
    OutputStage::new(MotorLimits::new(&VehicleParams::default()), false)
}

#[test]
fn power_limit_by_hand() {
    let l = MotorLimits::new(&VehicleParams::default());
    // 75 kW at 100 rad/s -> 750 Nm; at 50 rad/s the 1000 Nm torque limit holds.
    assert!((l.torque_bound(100.0) - 750.0).abs() < 1e-12);
    assert_eq!(l.torque_bound(-50.0), 1000.0);
}

#[test]
fn free_projection_is_an_equal_shift() {
    let (t, ok) = project_sum(
        &[100.0, -100.0, 50.0, 0.0],
        &[-1000.0; 4],
        &[1000.0; 4],
        450.0,
    );
    // sum 50 -> 450: +100 each.
    assert!(ok);
    let expect = [200.0, 0.0, 150.0, 100.0];
    for i in 0..4 {
        assert!((t[i] - expect[i]).abs() < 1e-9, "{t:?}");
    }
}

#[test]
fn projection_redistributes_around_a_saturated_wheel() {
    // FL wants 950 + shift but its box ends at 1000: the others take the rest.
    let (t, ok) = project_sum(&[950.0, 0.0, 0.0, 0.0], &[-1000.0; 4], &[1000.0; 4], 1350.0);
    assert!(ok);
    assert_eq!(t[0], 1000.0);
    for x in &t[1..] {
        assert!((x - 350.0 / 3.0).abs() < 1e-9, "{t:?}");
    }
    assert!((t.iter().sum::<f64>() - 1350.0).abs() < 1e-9);
}

#[test]
fn unreachable_sum_saturates_every_wheel() {
    let (t, ok) = project_sum(&[0.0; 4], &[-1000.0; 4], &[1000.0; 4], 5000.0);
    assert!(!ok);
    assert_eq!(t, [1000.0; 4]);
}

#[test]
fn keeping_the_split_is_the_projection_where_the_sum_is_reachable() {
    let (lo, hi) = (
        [-1000.0, -1000.0, 0.0, -500.0],
        [1000.0, 300.0, 1000.0, 800.0],
    );
    for (t, sum) in [
        ([100.0, -100.0, 50.0, 0.0], 450.0),
        ([950.0, 0.0, 0.0, 0.0], 1350.0),
        ([0.0; 4], -1500.0),
        ([0.0; 4], 3100.0),
    ] {
        assert_eq!(
            project_sum_keeping_split(&t, &lo, &hi, sum),
            project_sum(&t, &lo, &hi, sum)
        );
    }
}

#[test]
fn out_of_reach_the_sum_falls_short_and_the_split_stays() {
    // The left wheels held at 200 Nm (spinning on the low side), the driver's 4000 Nm
    // out of reach: the right side matches the left instead of going to 1000 Nm.
    let (lo, hi) = ([-1000.0; 4], [200.0, 1000.0, 200.0, 1000.0]);
    let (t, ok) = project_sum_keeping_split(&[100.0; 4], &lo, &hi, 4000.0);
    assert!(!ok);
    assert_eq!(t, [200.0; 4]);
    assert_eq!(project_sum(&[100.0; 4], &lo, &hi, 4000.0).0, hi);
    // The target's split (right 400 Nm stronger) is kept.
    let (t, _) = project_sum_keeping_split(&[0.0, 200.0, 0.0, 200.0], &lo, &hi, 4000.0);
    assert_eq!(t, [200.0, 400.0, 200.0, 400.0]);
    // A split the boxes cannot give is clamped to the nearest they can: the left at
    // most 400 above the right's least (-2000).
    let (t, _) = project_sum_keeping_split(&[1000.0, -3000.0, 0.0, 0.0], &lo, &hi, 4000.0);
    assert_eq!(t, [200.0, -1000.0, 200.0, -1000.0]);
    // Braking, the mirror image: the left locking, held at -200 Nm.
    let (lo, hi) = ([-200.0, -1000.0, -200.0, -1000.0], [1000.0; 4]);
    let (t, ok) = project_sum_keeping_split(&[-100.0; 4], &lo, &hi, -4000.0);
    assert!(!ok);
    assert_eq!(t, [-200.0; 4]);
    let (t, _) = project_sum_keeping_split(&[0.0, -300.0, 0.0, -300.0], &lo, &hi, -4000.0);
    assert_eq!(t, [-200.0, -500.0, -200.0, -500.0]);
}

/// A split-friction launch through the stage: FL and RL spin at 0.5 slip, FR and RR
/// grip at the motors' limit, the driver asks 4000 Nm.
fn launch(keep_split: bool) -> (OutputStage, [f64; 4]) {
    let mut s = OutputStage::new(MotorLimits::new(&VehicleParams::default()), keep_split);
    s.set_command([600.0, 1000.0, 600.0, 1000.0]);
    let limit = LIMIT;
    s.limit_slip(
        &limit,
        &[0.5, 0.0, 0.5, 0.0],
        &[600.0, 1000.0, 600.0, 1000.0],
        0.005,
    );
    let (t, r) = s.apply(
        &[600.0, 1000.0, 600.0, 1000.0],
        4000.0,
        &[20.0; 4],
        &[false; 4],
        0.005,
    );
    assert!(r.sum_unmet);
    (s, t)
}

#[test]
fn a_launch_on_split_friction_comes_down_on_both_sides() {
    // The yaw modes: the spinning wheels come down at the rate limit (100 Nm a cycle),
    // the gripping ones with them, so the car is not turned towards the high side.
    let (_, t) = launch(true);
    assert_eq!(t, [500.0, 900.0, 500.0, 900.0]);
    let (mut s, _) = launch(true);
    let mut last = [0.0; 4];
    for _ in 0..20 {
        let (t, _) = s.apply(
            &[600.0, 1000.0, 600.0, 1000.0],
            4000.0,
            &[20.0; 4],
            &[false; 4],
            0.005,
        );
        last = t;
    }
    // The bounds lasted one cycle: unbounded again, the four go back up together.
    assert!(
        (last[0] + last[2] - last[1] - last[3]).abs() < 1e-6,
        "{last:?}"
    );
    // The passive car's even split saturates every wheel it can, as before.
    let (_, t) = launch(false);
    assert_eq!(t, [500.0, 1000.0, 500.0, 1000.0]);
}

#[test]
fn the_traction_hold_keeps_a_wheel_below_what_it_slipped_at_while_the_sum_is_unmet() {
    let limit = LIMIT;
    let (mut s, _) = launch(true);
    // FL began to slip at 600 Nm: held at 480, rising 1.5 Nm a cycle once it grips.
    s.limit_slip(
        &limit,
        &[0.0, 0.0, 0.5, 0.0],
        &[500.0, 900.0, 500.0, 900.0],
        0.005,
    );
    assert_eq!(s.slip_hi[0], 481.5);
    s.limit_slip(
        &limit,
        &[0.0, 0.0, 0.5, 0.0],
        &[500.0, 900.0, 500.0, 900.0],
        0.005,
    );
    assert_eq!(s.slip_hi[0], 483.0);
    // The gripping wheels never slipped: no hold.
    assert_eq!(s.slip_hi[1], f64::INFINITY);
    // A second slip lowers the hold to 0.8 of the torque it slipped at, if lower.
    s.limit_slip(
        &limit,
        &[0.5, 0.0, 0.0, 0.0],
        &[400.0, 900.0, 500.0, 900.0],
        0.005,
    );
    assert_eq!(s.hold_hi[0], 320.0);
    // With the sum reached, the hold does not bound the request.
    s.sum_unmet = false;
    s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
    assert_eq!(s.slip_hi, [f64::INFINITY; 4]);
    assert_eq!(s.hold_hi[0], 321.5);
    // It rises at the full rate up to 0.95 of the 400 Nm the wheel broke away at, then at a
    // tenth of it (probing for more grip).
    s.sum_unmet = true;
    let mut cycles = 0;
    while s.hold_hi[0] < KNEE_SHARE * 400.0 {
        s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
        cycles += 1;
    }
    // (380 - 321.5) / 1.5.
    assert_eq!(cycles, 39, "{}", s.hold_hi[0]);
    let knee = s.hold_hi[0];
    assert!((knee - 380.0).abs() < 1e-9, "{knee}");
    for _ in 0..10 {
        s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
    }
    assert!(
        (s.hold_hi[0] - knee - 10.0 * 0.15).abs() < 1e-9,
        "{}",
        s.hold_hi[0]
    );
    // Past 1.02 of it (408 Nm) the wheel grips where it broke away before: the full rate.
    while s.hold_hi[0] < KNEE_END_SHARE * 400.0 {
        s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
    }
    let past = s.hold_hi[0];
    s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
    assert!((s.hold_hi[0] - past - 1.5).abs() < 1e-9, "{}", s.hold_hi[0]);
    // Risen past the motor's limit, the hold is gone, and so is its knee.
    for _ in 0..5000 {
        s.limit_slip(&limit, &[0.0; 4], &[400.0; 4], 0.005);
    }
    assert_eq!(s.hold_hi, [f64::INFINITY; 4]);
    assert_eq!(s.onset_hi, [f64::INFINITY; 4]);
    // Braking, the mirror image: a wheel that begins to lock at -500 Nm is held at -400
    // (cut to zero while it locks).
    s.limit_slip(&limit, &[-0.5, 0.0, 0.0, 0.0], &[-500.0; 4], 0.005);
    assert_eq!(s.hold_lo[0], -400.0);
    assert_eq!(s.slip_lo[0], 0.0);
    s.limit_slip(&limit, &[0.0; 4], &[-500.0; 4], 0.005);
    assert_eq!(s.slip_lo[0], -401.5);
}

#[test]
fn off_a_slippery_patch_the_hold_is_gone_in_3_s() {
    // A wheel that broke away at 560 Nm and then grips, the driver's sum out of reach: held
    // at 448, 0.28 s at 300 Nm/s to the knee (532), 1.31 s at 30 Nm/s through it (to 571),
    // 1.43 s at 300 Nm/s past the motor's 1000 Nm: 3.0 s (1.8 s without the knee).
    let mut s = stage();
    s.sum_unmet = true;
    let slipping = [0.5, 0.0, 0.0, 0.0];
    s.limit_slip(&LIMIT, &slipping, &[560.0, 0.0, 0.0, 0.0], 0.005);
    assert_eq!(s.hold_hi[0], 448.0);
    let mut t = 0.0;
    while s.hold_hi[0].is_finite() {
        s.limit_slip(&LIMIT, &[0.0; 4], &[560.0, 0.0, 0.0, 0.0], 0.005);
        t += 0.005;
        assert!(t < 3.1, "{}", s.hold_hi[0]);
    }
    assert!(t > 2.9, "{t}");
}

#[test]
fn coasting_the_slip_bound_shapes_only_the_accumulator() {
    // Sum zero (the yaw moment's torques either way): a cut wheel follows its
    // accumulated command at the rate limit, the others keep the sum.
    let mut s = stage();
    s.set_command([300.0, -300.0, 300.0, -300.0]);
    let limit = LIMIT;
    s.limit_slip(
        &limit,
        &[0.5, 0.0, 0.0, 0.0],
        &[300.0, -300.0, 300.0, -300.0],
        0.005,
    );
    let target = [300.0, -300.0, 300.0, -300.0];
    let (t, _) = s.apply(&target, 0.0, &[20.0; 4], &[false; 4], 0.005);
    assert_eq!(s.accumulator()[0], 0.0);
    assert!(t[0] > 200.0 - 1e-9, "{t:?}");
    assert!(t.iter().sum::<f64>().abs() < 1e-9, "{t:?}");
}

#[test]
fn rate_limit_and_fault() {
    let mut s = stage();
    // 20 kNm/s over 5 ms: 100 Nm per cycle from zero.
    let (t, r) = s.apply(&[1000.0; 4], 4000.0, &[0.0; 4], &[false; 4], 0.005);
    assert_eq!(t, [100.0; 4]);
    assert!(r.sum_unmet && r.limited);
    // A faulted motor gets zero at once, whatever the rate limit.
    let (t, _) = s.apply(
        &[100.0; 4],
        400.0,
        &[0.0; 4],
        &[true, false, false, false],
        0.005,
    );
    assert_eq!(t[0], 0.0);
    assert!((t[1..].iter().sum::<f64>() - 400.0).abs() < 1e-9, "{t:?}");
}

#[test]
fn hard_limit_beats_the_rate_limit() {
    let mut s = stage();
    s.set_command([1000.0; 4]);
    // At 150 rad/s the power limit is 500 Nm: drop there at once.
    let (t, _) = s.apply(&[1000.0; 4], 4000.0, &[150.0; 4], &[false; 4], 0.005);
    for x in t {
        assert!((x - 500.0).abs() < 1e-9);
    }
}

#[test]
fn a_spinning_wheel_gives_its_torque_to_the_others_at_the_rate_limit() {
    let mut s = stage();
    s.set_command([300.0; 4]);
    let limit = SlipLimit {
        slip: 0.2,
        gain_nm: 5000.0,
        onset_share: 0.8,
        release_nmps: 300.0,
    };
    // RL spins at 0.3 slip while it reports 300 Nm: at most 300 - 5000 * 0.1 = -200,
    // so no more than zero (the limiter only takes drive torque away).
    s.limit_slip(&limit, &[0.0, 0.05, 0.3, -0.1], &[300.0; 4], 0.005);
    let (t, _) = s.apply(&[300.0; 4], 1200.0, &[50.0; 4], &[false; 4], 0.005);
    // The accumulated command moves at once; the request follows at 100 Nm per cycle.
    assert_eq!(s.accumulator()[2], 0.0);
    assert!((t[2] - 200.0).abs() < 1e-9, "{t:?}");
    assert!((t.iter().sum::<f64>() - 1200.0).abs() < 1e-9, "{t:?}");
    // The bounds last one cycle: without a new call the wheel is free again.
    let (t, _) = s.apply(&[300.0; 4], 1200.0, &[50.0; 4], &[false; 4], 0.005);
    assert!((t[2] - 300.0).abs() < 1e-9, "{t:?}");
    // A locking wheel under braking is held from below the same way.
    s.set_command([-300.0; 4]);
    s.limit_slip(&limit, &[-0.3, 0.0, 0.0, 0.0], &[-300.0; 4], 0.005);
    s.apply(&[-300.0; 4], -1200.0, &[50.0; 4], &[false; 4], 0.005);
    assert_eq!(s.accumulator()[0], 0.0);
}
