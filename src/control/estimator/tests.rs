//! The estimator's unit tests (by hand: the tire model, the load transfer, the friction in use, the lateral bias's gate).

use super::*;
use crate::vehicle::VehicleParams;

#[test]
fn fiala_by_hand() {
    // C = 200 kN/rad, Fz = 10 kN, mu 1: alpha_sl = 3 * 10000 / 200000 = 0.15 rad.
    let (f, d) = fiala(200_000.0, 10_000.0, 1.0, 0.0);
    assert_eq!((f, d), (0.0, 200_000.0));
    // alpha = 0.05: s = 1/3, F = 10000 (1 - (2/3)^3) = 7037.04, slope C (2/3)^2.
    let (f, d) = fiala(200_000.0, 10_000.0, 1.0, -0.05);
    assert!((f + 10_000.0 * (1.0 - (8.0 / 27.0))).abs() < 1e-9);
    assert!((d - 200_000.0 * 4.0 / 9.0).abs() < 1e-9);
    assert_eq!(fiala(200_000.0, 10_000.0, 1.0, 0.2), (10_000.0, 0.0));
}

#[test]
fn straight_and_steady_by_hand() {
    let vp = VehicleParams::default();
    let g = Geometry::new(&vp);
    let mut e = Estimator::new(g, &ControllerParams::default());
    let inp = Inputs {
        dt_s: 0.005,
        wheel_speed_radps: [50.0; 4],
        motor_torque_nm: [70.0; 4],
        ax_mps2: 0.0,
        mu: Some(0.6),
        ..Default::default()
    };
    for _ in 0..100 {
        e.update(&inp, 0.005);
    }
    let est = e.estimate();
    // u = omega R = 17.5 m/s; Fx = T / R = 200 N; static loads; no lateral force.
    assert!((est.u_mps - 17.5).abs() < 1e-9);
    assert!(est.v_mps.abs() < 1e-9);
    for i in 0..4 {
        assert!((est.fx_n[i] - 200.0).abs() < 1e-9);
        assert!((est.fz_n[i] - g.static_load_n[i]).abs() < 1e-6);
        assert!(est.fy_n[i].abs() < 1e-6);
    }
    // rho^2 = (200 / (0.6 Fz))^2 at the front.
    let expect = (200.0 / (0.6 * g.static_load_n[0])).powi(2);
    assert!((est.rho2[0] - expect).abs() < 1e-12);
    assert!(est.mu_from_bus && est.mu == 0.6);
}

#[test]
fn friction_in_use_is_never_below_what_the_car_has_shown() {
    let vp = VehicleParams::default();
    let g = Geometry::new(&vp);
    let turn = |ay: f64| {
        let r = ay / 17.5;
        let d = r * 0.8 / 0.35;
        Inputs {
            wheel_speed_radps: [50.0 - d, 50.0 + d, 50.0 - d, 50.0 + d],
            ay_mps2: ay,
            yaw_rate_radps: r,
            mu: Some(0.3),
            ..Default::default()
        }
    };
    let p = ControllerParams::default();
    let mut e = Estimator::new(g, &p);
    // A 0.5 g turn for 0.5 s: the reported 0.3 is raised to what the car shows.
    for _ in 0..100 {
        e.update(&turn(0.5 * G), 0.005);
    }
    let shown = e.estimate().mu;
    assert!((shown - 0.5).abs() < 0.02, "{shown}");
    // Straight again: the shown friction decays at 0.2 per second, to the reported 0.3.
    for _ in 0..200 {
        e.update(&turn(0.0), 0.005);
    }
    let later = e.estimate().mu;
    assert!((later - (shown - 0.2)).abs() < 0.02, "{later}");
    for _ in 0..400 {
        e.update(&turn(0.0), 0.005);
    }
    assert_eq!(e.estimate().mu, 0.3);
    // Without the observer the reported value is used as it is.
    let off = ControllerParams {
        friction_observer: false,
        ..p
    };
    let mut e = Estimator::new(g, &off);
    for _ in 0..100 {
        e.update(&turn(0.5 * G), 0.005);
    }
    assert_eq!(e.estimate().mu, 0.3);
}

#[test]
fn the_lateral_bias_is_learnt_only_after_a_stretch_in_the_linear_range() {
    let vp = VehicleParams::default();
    let g = Geometry::new(&vp);
    let mut e = Estimator::new(g, &ControllerParams::default());
    // Straight ahead at 17.5 m/s with a lateral accelerometer that reads 0.4 m/s2 (level
    // 0.07 of mu 0.6 g): a bias, but it is learnt only once the level has held 0.5 s.
    let inp = Inputs {
        wheel_speed_radps: [50.0; 4],
        ay_mps2: 0.4,
        mu: Some(0.6),
        ..Default::default()
    };
    for _ in 0..90 {
        e.update(&inp, 0.005);
    }
    assert_eq!(e.estimate().ay_bias_mps2, 0.0, "{:?}", e.estimate());
    for _ in 0..400 {
        e.update(&inp, 0.005);
    }
    let b = e.estimate().ay_bias_mps2;
    assert!(b > 0.1, "{b}");
    // A restart starts the stretch afresh: no learning in the first 0.5 s.
    e.reset();
    for _ in 0..90 {
        e.update(&inp, 0.005);
    }
    assert_eq!(e.estimate().ay_bias_mps2, 0.0);
}

#[test]
fn load_transfer_by_hand() {
    let vp = VehicleParams::default();
    let g = Geometry::new(&vp);
    let mut e = Estimator::new(g, &ControllerParams::default());
    // Constant ax = 2, ay = 4 for 0.3 s (the 15 Hz filters settle), with wheel speeds and
    // yaw rate consistent with them so that the filters read no bias.
    let mut w = 50.0;
    let r = 4.0 / 17.5;
    for _ in 0..60 {
        w += 0.005 * 2.0 / 0.35;
        let inp = Inputs {
            wheel_speed_radps: [
                w - r * 0.8 / 0.35,
                w + r * 0.8 / 0.35,
                w - r * 0.8 / 0.35,
                w + r * 0.8 / 0.35,
            ],
            ax_mps2: 2.0,
            ay_mps2: 4.0,
            yaw_rate_radps: r,
            ..Default::default()
        };
        e.update(&inp, 0.005);
    }
    let est = e.estimate();
    // dFz_long = m h ax / (2 L) = 2270 * 0.647 * 2 / 5.71 = 514.4 N per wheel;
    // dFz_lat,front = m h ay / w * Lr / L = 2270 * 0.647 * 4 / 1.6 * 1.505 / 2.855.
    let m_h = 2270.0 * 0.647;
    let dlong = m_h * 2.0 / (2.0 * 2.855);
    let dlat_f = m_h * 4.0 / 1.6 * 1.505 / 2.855;
    let expect_fl = g.static_load_n[0] - dlong - dlat_f;
    assert!(
        (est.fz_n[0] - expect_fl).abs() < 0.02 * expect_fl,
        "{} vs {expect_fl}",
        est.fz_n[0]
    );
    let total: f64 = est.fz_n.iter().sum();
    assert!((total - g.weight_n()).abs() < 1e-6);
}
