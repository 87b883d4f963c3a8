//! Property tests of the controller: finite inputs inside a physical envelope give finite
//! requests inside every limit, and a tire nearer its capacity takes a smaller share of the
//! correction.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Vector3, Vector4};
use proptest::prelude::*;

use tvgw::control::allocation::{nonpredictive_df, penalty_weight, Weights};
use tvgw::control::block_solver::BlockTridiagonal;
use tvgw::control::model::Geometry;
use tvgw::control::mpc::solve_df1;
use tvgw::control::prediction::Prediction;
use tvgw::control::{Controller, ControllerParams, Inputs, Mode};
use tvgw::vehicle::VehicleParams;

/// One cycle's inputs anywhere in a physical envelope: up to 216 km/h, +-2.5 steering
/// turns, +-1.5 rad/s yaw, +-12 m/s2, any motor torque and fault pattern, any friction.
fn cycle() -> impl Strategy<Value = Inputs> {
    (
        (0.0f64..60.0, prop::array::uniform4(-3.0f64..3.0)),
        (-15.0f64..15.0, -1.5f64..1.5),
        (-12.0f64..12.0, -12.0f64..12.0),
        prop::array::uniform4(-1000.0f64..1000.0),
        (
            -4000.0f64..4000.0,
            prop::array::uniform4(prop::bool::weighted(0.05)),
        ),
        (prop::option::of(0.05f64..1.3), 0.001f64..0.03),
    )
        .prop_map(
            |((u, slip), (sw, r), (ax, ay), tq, (drv, fault), (mu, dt))| {
                let w = [0, 1, 2, 3].map(|i| (u + slip[i]) / 0.35);
                Inputs {
                    dt_s: dt,
                    wheel_speed_radps: w,
                    steer_wheel_rad: sw,
                    yaw_rate_radps: r,
                    ax_mps2: ax,
                    ay_mps2: ay,
                    motor_torque_nm: tq,
                    motor_speed_radps: w,
                    motor_fault: fault,
                    driver_torque_nm: drv,
                    mu,
                    ..Default::default()
                }
            },
        )
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Off),
        Just(Mode::Nonpredictive),
        Just(Mode::Mpc),
        Just(Mode::MpcCoupled)
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn outputs_are_finite_and_within_every_limit(
        mode in mode(),
        gamma in prop_oneof![Just(0.006f64), 1.0f64..300.0],
        cycles in prop::collection::vec(cycle(), 1..40),
    ) {
        let vp = VehicleParams::default();
        let cp = ControllerParams { penalty_gain: gamma, ..Default::default() };
        let mut c = Controller::new(&vp, &cp, mode);
        let mut prev: Option<[f64; 4]> = None;
        for i in &cycles {
            let before = c.status();
            let out = c.step(i);
            let after = c.status();
            let dt = i.dt_s.clamp(0.1 * cp.sample_time_s, 4.0 * cp.sample_time_s);
            for w in 0..4 {
                let t = out.torque_nm[w];
                prop_assert!(t.is_finite());
                prop_assert!(t.abs() <= vp.motor_max_torque_nm + 1e-9);
                let bound = (vp.motor_max_power_w / i.wheel_speed_radps[w].abs())
                    .min(vp.motor_max_torque_nm);
                prop_assert!(t.abs() <= bound + 1e-9, "power: {t} at {}", i.wheel_speed_radps[w]);
                if i.motor_fault[w] {
                    prop_assert_eq!(t, 0.0);
                }
                if let Some(p) = prev {
                    // The rate limit holds unless a hard limit moved below the last request.
                    if p[w].abs() <= bound && !i.motor_fault[w] {
                        prop_assert!((t - p[w]).abs() <= vp.motor_torque_rate_nmps * dt + 1e-6);
                    }
                }
            }
            let sum: f64 = out.torque_nm.iter().sum();
            if after.sum_unmet_cycles == before.sum_unmet_cycles {
                prop_assert!((sum - i.driver_torque_nm).abs() < 1e-6, "sum {sum}");
            }
            prop_assert!(out.yaw_rate_ref_radps.is_finite());
            prop_assert!(out.yaw_moment_req_nm.is_finite());
            prop_assert!(out.rho2_max_est.is_finite());
            prev = Some(out.torque_nm);
        }
        prop_assert_eq!(c.status().nonfinite_resets, 0);
    }

    #[test]
    fn a_wheel_nearer_its_capacity_takes_less_of_the_correction(
        wheel in 0usize..4,
        delta in -0.1f64..0.1,
        gz_err in prop_oneof![-8000.0f64..-200.0, 200.0f64..8000.0],
        gamma in prop_oneof![Just(0.006f64), 1.0f64..300.0],
        rho_lo in 0.4f64..0.95,
        step in 0.02f64..0.1,
    ) {
        let g = Geometry::new(&VehicleParams::default());
        let p = ControllerParams { penalty_gain: gamma, ..Default::default() };
        let w = Weights::new(p.error_weight, p.effort_weight);
        let af = g.af(delta);
        let e = Vector3::new(0.0, 0.0, gz_err);
        let share = |df: &Vector4<f64>| df[wheel].abs() / df.abs().sum();
        let wf_at = |rho2: f64| {
            let mut wf = Vector4::from_element(penalty_weight(gamma, 6, 0.3));
            wf[wheel] = penalty_weight(gamma, p.penalty_exponent, rho2);
            wf
        };
        let rho_hi = (rho_lo + step).min(1.0);
        // Eq 8.
        let lo = nonpredictive_df(&af, &w, &wf_at(rho_lo), &e, &Vector4::zeros()).unwrap();
        let hi = nonpredictive_df(&af, &w, &wf_at(rho_hi), &e, &Vector4::zeros()).unwrap();
        prop_assert!(share(&hi) < share(&lo), "Eq 8: {} !< {}", share(&hi), share(&lo));
        // Eq 19, the wheel's rho raised over the whole horizon.
        let mpc = |rho2: f64| {
            let mut pred = Prediction { n: p.horizon, ..Default::default() };
            for k in 0..pred.n {
                pred.e[k] = e;
                pred.wf[k] = wf_at(rho2);
            }
            let mut sys = BlockTridiagonal::default();
            solve_df1(&mut sys, &af, &w, p.smoothness_weight, &pred, &Vector4::zeros()).unwrap()
        };
        let (lo, hi) = (mpc(rho_lo), mpc(rho_hi));
        prop_assert!(share(&hi) < share(&lo), "Eq 19: {} !< {}", share(&hi), share(&lo));
    }
}
