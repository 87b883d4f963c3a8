//! `Controller::step` allocates nothing after warm-up, in every mode: a counting global
//! allocator around the system one, read before and after many cycles. Only allocations
//! of the measuring thread count (the test harness's own threads allocate when they like).

mod alloc_support;

use alloc_support::{allocations, count_this_thread, Counting};
use tvgw::control::{Controller, ControllerParams, Inputs, Mode};
use tvgw::vehicle::VehicleParams;

#[global_allocator]
static GLOBAL: Counting = Counting::marked_threads();

fn inputs(k: usize) -> Inputs {
    let t = k as f64 * 0.005;
    let sw = 0.8 * (2.0 * t).sin();
    Inputs {
        dt_s: 0.005,
        wheel_speed_radps: [70.0, 71.0, 70.5, 71.5],
        steer_wheel_rad: sw,
        yaw_rate_radps: 0.3 * (2.0 * t - 0.3).sin(),
        ax_mps2: 0.1,
        ay_mps2: 6.0 * (2.0 * t - 0.2).sin(),
        motor_torque_nm: [100.0, 120.0, 90.0, 110.0],
        motor_speed_radps: [70.0, 71.0, 70.5, 71.5],
        driver_torque_nm: 400.0,
        // Alternate bus friction and the default, and a non-finite cycle now and then, so
        // that every path of `step` runs inside the counted window.
        mu: if k % 3 == 0 { None } else { Some(0.75) },
        ..Default::default()
    }
}

#[test]
fn step_allocates_nothing_after_warm_up_in_every_mode() {
    count_this_thread(true);
    let vp = VehicleParams::default();
    let cp = ControllerParams::default();
    // Mode has no iterator; list every variant (a new one is a compile error below).
    let modes = [Mode::Off, Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled];
    for mode in modes {
        match mode {
            Mode::Off | Mode::Nonpredictive | Mode::Mpc | Mode::MpcCoupled => {}
        }
        let mut c = Controller::new(&vp, &cp, mode);
        for k in 0..10 {
            std::hint::black_box(c.step(&inputs(k)));
        }
        let before = allocations();
        for k in 10..610 {
            let mut i = inputs(k);
            if k % 150 == 0 {
                i.ay_mps2 = f64::NAN;
            }
            std::hint::black_box(c.step(&i));
        }
        c.reset();
        std::hint::black_box(c.step(&inputs(0)));
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{mode:?} allocated {} times",
            after - before
        );
        // The counter does count: one boxed value is one allocation.
        let b = std::hint::black_box(Box::new(1u64));
        assert_eq!(allocations(), after + 1);
        drop(b);
        assert!(c.status().nonfinite_inputs >= 4, "{:?}", c.status());
    }
}
