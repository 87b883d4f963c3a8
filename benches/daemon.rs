//! The daemon's own timing in process: `daemon::run` (its cycle thread, receive path and
//! controlled stop, as `tvgw run` runs them) against the real-time simulated vehicle, the two
//! joined by the in-process loopback bus, so it runs on any host. Each round drives the lane
//! change (Table 5 driver) for `TVGW_BENCH_DAEMON_S` seconds (default 8) and prints the
//! daemon's statistics: missed deadlines, overruns, wake-up jitter, compute time per cycle,
//! and the newest input's age when the cycle's torque frames had left. `TVGW_BENCH_DAEMON_ROUNDS`
//! rounds (default 3), then the median of each figure over the rounds.
//!
//! The figures are wall-clock times on whatever machine runs it: on a shared machine they
//! measure the machine's load too. The load average is printed with each round; compare
//! builds by running them interleaved on the same machine. `cargo bench --bench daemon`.

mod support;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::daemon::stats::StatsSummary;
use tvgw::daemon::{self, DaemonOptions};
use tvgw::gateway::Gateway;
use tvgw::rt::{loopback, Transport};
use tvgw::sim::closed_loop::SimVehicle;
use tvgw::sim::realtime::{self, VehicleOptions};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

use support::{env_or, load_average};

/// One round: the daemon's summary.
fn round(cfg: &Config, net: &Network, map: &SignalMap, duration_s: f64) -> StatsSummary {
    let scenario = Scenario::build(
        ScenarioName::Dlc,
        &cfg.vehicle,
        ScenarioOptions {
            duration_s: Some(duration_s),
            preview_s: Some(1.5),
            ..Default::default()
        },
    )
    .expect("dlc scenario");
    let vehicle =
        SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).expect("sensor bus");
    let mut nodes = loopback::bus(2, Duration::from_millis(20));
    let car: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    let ecu: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    let stop = Arc::new(AtomicBool::new(false));
    let gw =
        Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).expect("gateway");
    let daemon = {
        let (stop, params) = (stop.clone(), cfg.gateway.clone());
        std::thread::spawn(move || daemon::run(gw, ecu, DaemonOptions::new(params, stop)))
    };
    let run = realtime::run(
        vehicle,
        net,
        map,
        car,
        VehicleOptions {
            wait_s: 10.0,
            no_wait: false,
            stop: Arc::new(AtomicBool::new(false)),
            log_frames: false,
        },
    )
    .expect("vehicle");
    stop.store(true, Ordering::Relaxed);
    let report = daemon.join().expect("daemon thread").expect("daemon");
    assert!(run.saw_gateway, "the vehicle never saw the gateway");
    report.stats
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

fn main() {
    let duration_s = env_or("TVGW_BENCH_DAEMON_S", 8.0);
    let rounds = env_or("TVGW_BENCH_DAEMON_ROUNDS", 3.0).max(1.0) as usize;
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).expect("embedded map");
    let mut all = Vec::new();
    for k in 0..rounds {
        let s = round(&cfg, &net, &map, duration_s);
        println!("daemon round {k} (load {}): {s}", load_average());
        all.push(s);
    }
    let m = |f: fn(&StatsSummary) -> u64| median(all.iter().map(f).collect());
    println!(
        "daemon median of {rounds} rounds of {duration_s} s: cycles {}, missed {}, overruns {}; \
         jitter p50 {} p99 {} max {} us; compute p50 {} p99 {} max {} us; newest input to \
         torque frames p50 {} p99 {} max {} us",
        m(|s| s.cycles),
        m(|s| s.missed),
        m(|s| s.overruns),
        m(|s| s.jitter.p50_us),
        m(|s| s.jitter.p99_us),
        m(|s| s.jitter.max_us),
        m(|s| s.compute.p50_us),
        m(|s| s.compute.p99_us),
        m(|s| s.compute.max_us),
        m(|s| s.input_to_tx.p50_us),
        m(|s| s.input_to_tx.p99_us),
        m(|s| s.input_to_tx.max_us),
    );
}
