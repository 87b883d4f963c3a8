//! The simulated vehicle's per-step path does not allocate: plant step, driver, sensors,
//! bus frames out and torque frames in. Counts only this thread's allocations, so the test
//! harness's other threads do not disturb the count.

mod alloc_support;

use alloc_support::{counted, Counting};
use tvgw::can::map::SignalMap;
use tvgw::can::{CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, Gateway, TxFrames};
use tvgw::sim::closed_loop::SimVehicle;
use tvgw::sim::plant::Plant;
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

#[global_allocator]
static GLOBAL: Counting = Counting::marked_threads();

#[test]
fn plant_step_does_not_allocate() {
    let cfg = Config::embedded();
    let mut p = Plant::new(&cfg.vehicle, &cfg.plant, 0.75, 26.0);
    let (_, n) = counted(|| {
        for i in 0..2000 {
            let steer = 1.5 * (i as f64 * 0.004).sin();
            p.step(&[100.0, -100.0, 50.0, -50.0], steer);
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn vehicle_side_of_the_loop_does_not_allocate() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let scenario =
        Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default()).unwrap();
    let mut v = SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net, map, Mode::Mpc).unwrap();
    let mut rx: Vec<(Bus, CanFrame)> = Vec::with_capacity(32);
    let mut tx = TxFrames::default();
    let mut step = |v: &mut SimVehicle, gw: &mut Gateway, k: usize| {
        let t = v.time_us();
        rx.clear();
        v.emit(&mut rx);
        for (bus, f) in &rx {
            gw.on_frame(t, *bus, f);
        }
        if k % 5 == 0 {
            gw.cycle(t, 0, &mut tx);
            for (bus, f) in tx.iter() {
                v.on_frame(bus, f);
            }
        }
        v.advance();
    };
    // Warm up (the frame buffer reaches its size), then count 3 s of the lane change.
    for k in 0..200 {
        step(&mut v, &mut gw, k);
    }
    let (_, n) = counted(|| {
        for k in 200..3200 {
            step(&mut v, &mut gw, k);
        }
    });
    assert_eq!(n, 0);
    assert!(v.truth().x_m > 60.0, "the car drove into the course");
}
