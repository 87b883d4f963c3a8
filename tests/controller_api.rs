//! The `Controller` interface: modes, reset, fallbacks and counters.

#![allow(clippy::needless_range_loop)]

use tvgw::control::{Controller, ControllerParams, Inputs, Mode};
use tvgw::vehicle::VehicleParams;

fn cornering(driver: f64) -> Inputs {
    Inputs {
        dt_s: 0.005,
        wheel_speed_radps: [62.0, 65.0, 62.5, 65.5],
        steer_wheel_rad: 0.9,
        yaw_rate_radps: 0.15,
        ay_mps2: 4.0,
        motor_torque_nm: [driver / 4.0; 4],
        driver_torque_nm: driver,
        mu: Some(0.9),
        ..Default::default()
    }
}

fn controller(mode: Mode) -> Controller {
    Controller::new(
        &VehicleParams::default(),
        &ControllerParams::default(),
        mode,
    )
}

#[test]
fn off_sends_the_drivers_even_split() {
    let mut c = controller(Mode::Off);
    assert_eq!(c.mode(), Mode::Off);
    for _ in 0..50 {
        let out = c.step(&cornering(800.0));
        assert_eq!(out.torque_nm, [200.0; 4]);
        // The reference and demand are still computed and reported.
        assert!(out.yaw_rate_ref_radps > 0.15 && out.yaw_moment_req_nm > 0.0);
    }
}

#[test]
fn understeer_gets_a_ccw_moment_at_the_drivers_total() {
    // Yawing less than r_d to the left: the right wheels drive, the left wheels brake.
    for mode in [Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled] {
        let mut c = controller(mode);
        let mut out = c.step(&cornering(400.0));
        for _ in 0..40 {
            out = c.step(&cornering(400.0));
        }
        let t = out.torque_nm;
        assert!(t[1] > t[0] && t[3] > t[2], "{mode:?}: {t:?}");
        assert!(
            (t.iter().sum::<f64>() - 400.0).abs() < 1e-6,
            "{mode:?}: {t:?}"
        );
        assert!(c.estimate().u_mps > 21.0 && c.estimate().mu_from_bus);
    }
}

#[test]
fn non_finite_inputs_give_the_even_split_and_are_counted() {
    let mut c = controller(Mode::Mpc);
    for _ in 0..20 {
        c.step(&cornering(400.0));
    }
    let mut bad = cornering(400.0);
    bad.yaw_rate_radps = f64::NAN;
    // The request returns towards the even split at the rate limit; within a few cycles
    // it is there.
    let mut out = c.step(&bad);
    for _ in 0..20 {
        out = c.step(&bad);
        assert!(out.torque_nm.iter().all(|x| x.is_finite()));
    }
    assert_eq!(out.torque_nm, [100.0; 4]);
    assert_eq!(c.status().nonfinite_inputs, 21);
    bad.driver_torque_nm = f64::INFINITY;
    let out = c.step(&bad);
    assert!(out.torque_nm.iter().all(|x| x.is_finite()));
}

#[test]
fn low_speed_hands_back_to_the_driver() {
    let mut c = controller(Mode::Mpc);
    let mut slow = cornering(400.0);
    slow.wheel_speed_radps = [2.0; 4];
    slow.ay_mps2 = 0.0;
    for _ in 0..20 {
        assert_eq!(c.step(&slow).torque_nm, [100.0; 4]);
    }
    assert_eq!(c.status().low_speed_cycles, 20);
}

#[test]
fn reset_returns_to_the_even_split() {
    let mut c = controller(Mode::Nonpredictive);
    for _ in 0..40 {
        c.step(&cornering(0.0));
    }
    c.reset();
    let mut slow = cornering(0.0);
    slow.wheel_speed_radps = [1.0; 4];
    let mut out = c.step(&slow);
    for _ in 0..20 {
        out = c.step(&slow);
    }
    assert_eq!(out.torque_nm, [0.0; 4]);
}

#[test]
fn reset_drops_the_correction_at_the_rate_limit() {
    let vp = VehicleParams::default();
    let mut c = controller(Mode::Nonpredictive);
    let mut last = [0.0; 4];
    for _ in 0..200 {
        last = c.step(&cornering(0.0)).torque_nm;
    }
    assert!(
        last[1] - last[0] > 50.0,
        "a correction was built up: {last:?}"
    );
    c.reset();
    let out = c.step(&cornering(0.0));
    for w in 0..4 {
        assert!((out.torque_nm[w] - last[w]).abs() <= vp.motor_torque_rate_nmps * 0.005 + 1e-9);
    }
    // The correction restarts from the even split: much smaller than before the reset.
    let d = |t: [f64; 4]| t[1] - t[0];
    let mut out = out;
    for _ in 0..10 {
        out = c.step(&cornering(0.0));
    }
    assert!(
        d(out.torque_nm) < 0.5 * d(last),
        "{:?} vs {last:?}",
        out.torque_nm
    );
}

#[test]
fn a_restart_after_a_dropout_keeps_the_envelopes_sideslip_and_the_friction_shown() {
    // A left turn whose yaw rate lags a_y / u (0.15 rad/s against 4 / 20.3): the kinematic
    // sideslip builds up in the envelope, and 0.4 g of friction has been shown.
    let mut c = controller(Mode::MpcCoupled);
    for _ in 0..200 {
        c.step(&cornering(0.0));
    }
    let before = *c.envelope().report();
    let shown = c.estimate().mu_shown;
    // (0.57 deg: the pull onto the estimate allows for the IMU offsets, never learnt here.)
    assert!(before.beta_rad.abs() > 0.005, "{before:?}");
    assert!(shown > 0.3, "{shown}");
    // Taking the control up again after a dropout: the envelope is where it was, the first
    // cycle integrates on from there, and the friction shown is not forgotten.
    // The car back on a straight (no lateral acceleration) when the control returns.
    let straight = Inputs {
        steer_wheel_rad: 0.0,
        yaw_rate_radps: 0.0,
        ay_mps2: 0.0,
        wheel_speed_radps: [63.0; 4],
        ..cornering(0.0)
    };
    let mut kept = c.clone();
    kept.reset_after_dropout();
    assert_eq!(kept.envelope().report(), &before);
    kept.step(&straight);
    let after = *kept.envelope().report();
    assert!(
        (after.beta_rad - before.beta_rad).abs() < 0.002,
        "{after:?}"
    );
    assert!(kept.estimate().mu_shown >= shown - 0.01);
    // A plain reset forgets both.
    c.reset();
    assert_eq!(c.envelope().report().beta_rad, 0.0);
    c.step(&straight);
    assert!(c.envelope().report().beta_rad.abs() < 0.002);
    assert!(c.estimate().mu_shown < 0.1, "{}", c.estimate().mu_shown);
}
