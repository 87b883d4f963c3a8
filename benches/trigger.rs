//! The cycle's trigger, deadline against data (`gateway::trigger`), side by side in one run.
//!
//! 1. **Closed loop, offline** (deterministic, the same on every machine): the simulated
//!    vehicle and the gateway core in one process, `[gateway] trigger` deadline and data, on
//!    sine with dwell (FMVSS 126 / UN R140 shape: 0.7 Hz, 500 ms dwell, 80 km/h, amplitude
//!    6.5 times the angle of 0.3 g in steady state), the ISO 3888-2 lane change (figures at
//!    the default 95 km/h and the highest entry speed that stays in the lanes, 2 km/h steps)
//!    and the paper's step steer (overshoot, t90). The sensors' phases are the simulated
//!    bus's (each message's schedule starts 1 ms after the previous one), the plant steps
//!    1 ms: a data-triggered cycle runs at the step its set completes.
//! 2. **Newest sensor frame to torque frames sent, in process**: `daemon::run` (its cycle
//!    thread and receive path, as `tvgw run` runs them) against the real-time simulated
//!    vehicle over the in-process loopback bus, rounds of the lane change alternating
//!    deadline and data; the daemon's own figure (`input_to_tx`), p50/p99/max. Wall-clock
//!    figures on whatever runs it: on a shared machine they carry its load (the load
//!    average is printed with each round), so compare the two triggers of one run, as
//!    ratios.
//!
//! `cargo bench --bench trigger`; `TVGW_BENCH_TRIGGER_S` seconds per round (default 6),
//! `TVGW_BENCH_TRIGGER_ROUNDS` rounds per trigger (default 2), `TVGW_BENCH_TRIGGER_RT` the
//! daemon's cycle thread at that SCHED_FIFO priority with its memory locked, as deployed
//! (default 0: normal scheduling; a refusal is printed) and the vehicle's plant loop 10
//! below it (sensor ECUs are on time whatever the gateway's host runs),
//! `TVGW_BENCH_TRIGGER_CPU_LATENCY_US` the daemon's `[gateway] cpu_latency_us` (a PM QoS
//! request that idle CPUs wake within that many microseconds; default unset: none),
//! `TVGW_BENCH_TRIGGER_LATENCY_ONLY=1` part 2 alone.
//!
//! Each round of part 2 first measures the host's own floor with the same settings
//! (`support/host_floor.rs`: a timer's wake-up, as cyclictest; the receive path alone, a
//! frame through the loopback bus and the daemon's receive queue to a waiting thread), so
//! that the daemon's tail is read against what the machine itself allows in that sitting.

#[path = "support/host_floor.rs"]
mod host_floor;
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
use tvgw::gateway::{Gateway, TriggerMode};
use tvgw::rt::{loopback, Transport};
use tvgw::sim::closed_loop::{self, RunResult, SimVehicle};
use tvgw::sim::driver::SteerProfile;
use tvgw::sim::realtime::{self, VehicleOptions};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

use support::{env_or, load_average};
use tvgw::vehicle::G;

const TRIGGERS: [TriggerMode; 2] = [TriggerMode::Deadline, TriggerMode::Data];
const MODE: Mode = Mode::MpcCoupled;

/// Sine with dwell: 0.7 Hz from t = 1 s, held for 0.5 s at the second peak, then the last
/// quarter period back to zero; amplitude [deg] of the steering wheel.
fn sine_with_dwell(amplitude_deg: f64) -> (SteerProfile, f64) {
    let w = 2.0 * std::f64::consts::PI * 0.7;
    let (t0, quarter) = (1.0, 0.25 / 0.7);
    let mut pts = vec![(0.0, 0.0)];
    let mut t = t0;
    while t < t0 + 3.0 * quarter {
        pts.push((t, amplitude_deg * (w * (t - t0)).sin()));
        t += 0.005;
    }
    let dwell_end = t0 + 3.0 * quarter + 0.5;
    pts.push((t0 + 3.0 * quarter, -amplitude_deg));
    pts.push((dwell_end, -amplitude_deg));
    let mut t = dwell_end + 0.005;
    while t < dwell_end + quarter {
        pts.push((
            t,
            -amplitude_deg * (w * (t - dwell_end) + 0.5 * std::f64::consts::PI).sin(),
        ));
        t += 0.005;
    }
    let end = dwell_end + quarter;
    pts.push((end, 0.0));
    (
        SteerProfile::from_points_deg(&pts, "sine with dwell").expect("increasing times"),
        end,
    )
}

/// The closed loop offline with the sensors' schedules started `delay_s` [s] late.
fn offline(
    cfg: &Config,
    (net, map): (&Network, &SignalMap),
    s: Scenario,
    t: TriggerMode,
    delay_s: f64,
) -> RunResult {
    let v = SimVehicle::new(&cfg.vehicle, &cfg.plant, s, net, map)
        .expect("sensor bus")
        .with_sensor_delay(delay_s);
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), MODE).expect("gateway");
    gw.set_trigger_mode(t);
    closed_loop::run(v, &mut gw)
}

fn scenario(cfg: &Config, name: ScenarioName, opts: ScenarioOptions) -> Scenario {
    Scenario::build(name, &cfg.vehicle, opts).expect("scenario")
}

/// |r| at `t` [s] over the peak |r| after `from` [s] (FMVSS 126's yaw-rate ratio).
fn yaw_ratio(r: &RunResult, from: f64, t: f64) -> f64 {
    let peak = r
        .rows
        .iter()
        .filter(|w| w.t_s >= from)
        .fold(0.0f64, |m, w| m.max(w.truth.r_radps.abs()));
    let at = r
        .rows
        .iter()
        .find(|w| w.t_s >= t)
        .map_or(0.0, |w| w.truth.r_radps.abs());
    100.0 * at / peak.max(1e-9)
}

/// The sensors' phases: the simulated bus's own (wheel speeds, steering, IMU at 0, 1, 2 ms
/// of the period: on the deadline the cycle sees them 0, 4 and 3 ms old), and 1 ms later
/// (1, 2, 3 ms: 4, 3 and 2 ms old, the largest mean age the 1 ms plant step allows).
const PHASES: [(&str, f64); 2] = [("sensors at 0/1/2 ms", 0.0), ("sensors at 1/2/3 ms", 0.001)];

fn closed_loop_figures(cfg: &Config, net: &Network, map: &SignalMap, full: bool) {
    let v = &cfg.vehicle;
    // The steering-wheel angle of 0.3 g in steady state at 80 km/h (Eq 18's steady state).
    let u = 80.0 / 3.6;
    let delta = 0.3 * G / u * (v.wheelbase_m + v.understeer_gradient_rad_per_mps2() * u * u) / u;
    let a03_deg = (delta * v.steering_ratio).to_degrees();
    let amp = (6.5 * a03_deg).min(270.0);
    let (profile, cos) = sine_with_dwell(amp);
    println!(
        "sine with dwell: 80 km/h, mu 0.9, A(0.3 g) {a03_deg:.1} deg, amplitude {amp:.0} deg, \
         completion of steer (COS) at {cos:.2} s; lane change: ISO 3888-2, mu 0.75"
    );
    let nm = (net, map);
    for (phase, delay) in PHASES.into_iter().take(if full { 2 } else { 1 }) {
        for t in TRIGGERS {
            if !full {
                let s = scenario(cfg, ScenarioName::StepSteer, Default::default());
                let r = offline(cfg, nm, s, t, delay);
                println!("{phase}, {:8} step steer: {}", t.name(), r.summary.line());
                continue;
            }
            let opts = ScenarioOptions {
                speed_kph: Some(80.0),
                mu: Some(0.9),
                duration_s: Some(cos + 2.0),
                steer_profile: Some(profile.clone()),
                ..Default::default()
            };
            let r = offline(
                cfg,
                nm,
                scenario(cfg, ScenarioName::Profile, opts),
                t,
                delay,
            );
            println!(
                "{phase}, {:8} sine with dwell: peak |beta| {:.2} deg, yaw-rate ratio at \
                 COS+1.0 s {:.1} %, at COS+1.75 s {:.1} %, RMS yaw-rate error {:.2} deg/s \
                 ({} of {} cycles data-triggered)",
                t.name(),
                r.summary.peak_abs_beta_rad.to_degrees(),
                yaw_ratio(&r, 1.0 + 0.25 / 0.7, cos + 1.0),
                yaw_ratio(&r, 1.0 + 0.25 / 0.7, cos + 1.75),
                r.summary.rms_yaw_err_radps.to_degrees(),
                r.cycles.1,
                r.cycles.0
            );
            let dlc = |kph: f64| {
                let opts = ScenarioOptions {
                    speed_kph: Some(kph),
                    ..Default::default()
                };
                offline(cfg, nm, scenario(cfg, ScenarioName::Dlc, opts), t, delay)
            };
            let limit = (40..=110)
                .step_by(2)
                .take_while(|&k| {
                    dlc(f64::from(k))
                        .summary
                        .lanes
                        .is_some_and(|l| l.in_lanes())
                })
                .last();
            println!(
                "{phase}, {:8} lane change at 95 km/h: {}; highest entry speed in the lanes \
                 (2 km/h steps from 40, every lower one passing): {}",
                t.name(),
                dlc(95.0).summary.line(),
                limit.map_or("none".into(), |k| format!("{k} km/h"))
            );
            let r = offline(
                cfg,
                nm,
                scenario(cfg, ScenarioName::StepSteer, Default::default()),
                t,
                delay,
            );
            println!("{phase}, {:8} step steer: {}", t.name(), r.summary.line());
        }
    }
}

/// One round of the lane change with the daemon on trigger `t`: its summary.
fn daemon_round(
    cfg: &Config,
    net: &Network,
    map: &SignalMap,
    t: TriggerMode,
    s: f64,
) -> StatsSummary {
    let sc = scenario(
        cfg,
        ScenarioName::Dlc,
        ScenarioOptions {
            duration_s: Some(s),
            ..Default::default()
        },
    );
    let vehicle = SimVehicle::new(&cfg.vehicle, &cfg.plant, sc, net, map).expect("sensor bus");
    let mut nodes = loopback::bus(2, Duration::from_millis(20));
    let car: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    let ecu: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    let stop = Arc::new(AtomicBool::new(false));
    let gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), MODE).expect("gateway");
    let mut params = cfg.gateway.clone();
    params.trigger = t;
    let rt = env_or("TVGW_BENCH_TRIGGER_RT", 0.0).clamp(0.0, 99.0) as u8;
    if let Ok(us) = std::env::var("TVGW_BENCH_TRIGGER_CPU_LATENCY_US") {
        params.cpu_latency_us = Some(us.parse().expect("TVGW_BENCH_TRIGGER_CPU_LATENCY_US"));
    }
    if rt > 0 {
        (params.rt_priority, params.mlockall) = (rt, true);
        // The sensors of a vehicle are ECUs of their own, on time whatever the gateway's
        // host runs: the plant loop (this thread) real-time too, below the daemon's threads.
        if let Err(e) = tvgw::rt::sched::set_fifo(rt.saturating_sub(10).max(1)) {
            println!("real-time settings: the vehicle's plant loop: {e}");
        }
    }
    let daemon = {
        let stop = stop.clone();
        std::thread::spawn(move || daemon::run(gw, ecu, DaemonOptions::new(params, stop)))
    };
    let opts = VehicleOptions {
        wait_s: 10.0,
        no_wait: false,
        stop: Arc::new(AtomicBool::new(false)),
        log_frames: false,
    };
    let run = realtime::run(vehicle, net, map, car, opts).expect("vehicle");
    stop.store(true, Ordering::Relaxed);
    let report = daemon.join().expect("daemon thread").expect("daemon");
    assert!(run.saw_gateway, "the vehicle never saw the gateway");
    for w in &report.rt_warnings {
        println!("real-time settings: {w}");
    }
    report.stats
}

fn latency_figures(cfg: &Config, net: &Network, map: &SignalMap, full: bool) {
    let (s, rounds) = match full {
        true => (
            env_or("TVGW_BENCH_TRIGGER_S", 6.0),
            env_or("TVGW_BENCH_TRIGGER_ROUNDS", 2.0).max(1.0) as usize,
        ),
        false => (1.0, 1),
    };
    let mut p99 = [Vec::new(), Vec::new()];
    let mut p50 = [Vec::new(), Vec::new()];
    let (mut floor_p99, mut data_p99) = (Vec::new(), Vec::new());
    let rt = env_or("TVGW_BENCH_TRIGGER_RT", 0.0).clamp(0.0, 99.0) as u8;
    let cpu_latency_us = std::env::var("TVGW_BENCH_TRIGGER_CPU_LATENCY_US")
        .ok()
        .map(|us| us.parse().expect("TVGW_BENCH_TRIGGER_CPU_LATENCY_US"));
    for k in 0..rounds {
        let floor = host_floor::measure(s.min(6.0), rt, cpu_latency_us);
        println!(
            "host floor round {k} (load {}): timer wake-up lateness {} (p99.9 {} us); \
             a frame through the receive path to a waiting thread {} (p99.9 {} us)",
            load_average(),
            floor.timer,
            floor.timer_p999_us,
            floor.path,
            floor.path_p999_us
        );
        floor_p99.push(floor.path.p99_us as f64);
        for (i, t) in TRIGGERS.into_iter().enumerate() {
            let st = daemon_round(cfg, net, map, t, s);
            println!(
                "latency round {k} {:8} (load {}): newest input to torque frames sent {} \
                 (data-triggered cycles {}); {} of {} cycles data-triggered, missed deadlines \
                 {}, compute {}",
                t.name(),
                load_average(),
                st.input_to_tx,
                st.input_to_tx_data,
                st.data_triggered,
                st.cycles,
                st.missed,
                st.compute
            );
            if t == TriggerMode::Data {
                data_p99.push(st.input_to_tx_data.p99_us as f64);
            }
            p50[i].push(st.input_to_tx.p50_us as f64);
            p99[i].push(st.input_to_tx.p99_us as f64);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "latency over {rounds} rounds of {s} s: p50 deadline {:.0} us, data {:.0} us (ratio \
         {:.3}); p99 deadline {:.0} us, data {:.0} us (ratio {:.3})",
        mean(&p50[0]),
        mean(&p50[1]),
        mean(&p50[1]) / mean(&p50[0]).max(1.0),
        mean(&p99[0]),
        mean(&p99[1]),
        mean(&p99[1]) / mean(&p99[0]).max(1.0)
    );
    println!(
        "against the host's floor, mean over the rounds: data-triggered cycles' p99 {:.0} us, \
         the receive path alone p99 {:.0} us (ratio {:.2}); rounds with the data-triggered \
         p99 at most 200 us: {} of {rounds}, with the floor's: {} of {rounds}",
        mean(&data_p99),
        mean(&floor_p99),
        mean(&data_p99) / mean(&floor_p99).max(1.0),
        data_p99.iter().filter(|&&v| v <= 200.0).count(),
        floor_p99.iter().filter(|&&v| v <= 200.0).count()
    );
}

fn main() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).expect("embedded map");
    // `cargo bench` passes --bench; `cargo test --all-targets` does not: then the step steer
    // and one short latency round per trigger, as a smoke test that the bench still runs.
    let full = std::env::args().any(|a| a == "--bench");
    if env_or("TVGW_BENCH_TRIGGER_LATENCY_ONLY", 0.0) == 0.0 {
        closed_loop_figures(&cfg, &net, &map, full);
    }
    latency_figures(&cfg, &net, &map, full);
}
