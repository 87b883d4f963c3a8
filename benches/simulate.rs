//! Real-time factor of `tvgw simulate`: the double lane change (paper Table 5, 8 s) through
//! the whole loop (plant at 1 kHz, sensor frames, the gateway core every 5 ms, torque frames),
//! with each controller, and the plant alone for comparison. Runs the cases interleaved,
//! several rounds, and prints the median of each and their ratios (shared machines are
//! noisy; compare within one run). Both wall-clock and thread CPU time are reported: on a
//! loaded machine the CPU time is the figure of the code, the wall time that of the machine.
//! `cargo bench --bench simulate`.

use std::hint::black_box;
use std::time::Instant;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::plant::Plant;
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

fn dlc_loop(cfg: &Config, net: &Network, map: &SignalMap, mode: Mode) -> f64 {
    let scenario = Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default())
        .expect("dlc scenario");
    let duration = scenario.duration_s;
    let vehicle =
        SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).expect("sensor bus");
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), mode).expect("gateway");
    let r = closed_loop::run(vehicle, &mut gw);
    black_box(r.summary.peak_rho2_max);
    duration
}

fn plant_only(cfg: &Config) -> f64 {
    let mut p = Plant::new(&cfg.vehicle, &cfg.plant, 0.75, 95.0 / 3.6);
    let steps = (8.0 / p.step_s()).round() as usize;
    for i in 0..steps {
        let steer = 0.5 * (i as f64 * 1e-3).sin();
        p.step(black_box(&[100.0, -100.0, 100.0, -100.0]), steer);
    }
    black_box(p.truth().x_m);
    8.0
}

/// [s] CPU time of the calling thread.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).expect("embedded map");
    type Case<'a> = (&'a str, Box<dyn Fn() -> f64 + 'a>);
    let cases: Vec<Case> = vec![
        (
            "plant alone (RK4 1 kHz, 8 s)",
            Box::new(|| plant_only(&cfg)),
        ),
        (
            "dlc loop, off",
            Box::new(|| dlc_loop(&cfg, &net, &map, Mode::Off)),
        ),
        (
            "dlc loop, nonpredictive",
            Box::new(|| dlc_loop(&cfg, &net, &map, Mode::Nonpredictive)),
        ),
        (
            "dlc loop, mpc",
            Box::new(|| dlc_loop(&cfg, &net, &map, Mode::Mpc)),
        ),
    ];
    // `cargo bench` passes --bench; `cargo test --all-targets` does not: then one round, as a
    // smoke test that the bench still runs.
    let rounds = if std::env::args().any(|a| a == "--bench") {
        9
    } else {
        1
    };
    let mut wall = vec![Vec::new(); cases.len()];
    let mut cpu = vec![Vec::new(); cases.len()];
    let mut sim_s = vec![0.0; cases.len()];
    for (k, (_, f)) in cases.iter().enumerate() {
        sim_s[k] = f(); // warm-up
    }
    for _ in 0..rounds {
        for (k, (_, f)) in cases.iter().enumerate() {
            let c0 = thread_cpu_s();
            let t0 = Instant::now();
            f();
            wall[k].push(t0.elapsed().as_secs_f64());
            cpu[k].push(thread_cpu_s() - c0);
        }
    }
    println!(
        "simulate: median of {rounds} interleaved rounds (real-time factor = simulated / elapsed)"
    );
    let mut med_cpu = Vec::new();
    for (k, (name, _)) in cases.iter().enumerate() {
        let w = median(&mut wall[k]);
        let c = median(&mut cpu[k]);
        med_cpu.push(c);
        println!(
            "  {name:30} cpu {:7.2} ms = {:6.0}x real time | wall {:7.2} ms = {:6.0}x",
            c * 1e3,
            sim_s[k] / c,
            w * 1e3,
            sim_s[k] / w
        );
    }
    println!(
        "  cpu ratios: mpc loop / off loop {:.2}, mpc loop / plant alone {:.2}",
        med_cpu[3] / med_cpu[1],
        med_cpu[3] / med_cpu[0]
    );
}
