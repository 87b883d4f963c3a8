//! The daemon and the real-time vehicle in one process, joined by the in-process loopback
//! bus (no kernel CAN needed, so this runs on every host): the same threads, deadline loop,
//! record and controlled stop as `tvgw run` + `tvgw sim-ecu`, only the transport differs.
//!
//! Checks what holds on any schedule the host's load makes of the run (`loopback_support`):
//! the vehicle's trace is the offline vehicle's on the frames it took, the record holds every
//! frame each side sent, in order, and `tvgw replay` of the daemon's record reproduces every
//! torque request the daemon sent. How far the run lies from the offline closed loop on the
//! fixed schedule is printed, not asserted: that depends on the host's load (on the fixed
//! schedule, over vcan in the VM's virtual time, tests/vcan_loop.rs asserts it).

use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

mod loopback_support;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::daemon::{self, record, DaemonOptions};
use tvgw::gateway::Gateway;
use tvgw::rt::{loopback, Transport};
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::realtime::{self, VehicleOptions};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

/// The simulated vehicle driving a step steer of `duration_s` [s]: the same for both runs.
fn step_steer_vehicle(cfg: &Config, net: &Network, map: &SignalMap, duration_s: f64) -> SimVehicle {
    let scenario = Scenario::build(
        ScenarioName::StepSteer,
        &cfg.vehicle,
        ScenarioOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .unwrap();
    SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).unwrap()
}

#[test]
fn real_time_loop_over_loopback_is_exact_on_any_schedule_and_replays() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let duration_s = 2.5;

    // Offline: the deterministic closed loop (what `tvgw simulate` runs).
    let mut offline_gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Mpc).unwrap();
    let offline = closed_loop::run(
        step_steer_vehicle(&cfg, &net, &map, duration_s),
        &mut offline_gw,
    );

    // Real time: daemon and vehicle on a two-node loopback bus.
    let mut nodes = loopback::bus(2, Duration::from_millis(20));
    let car: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
    let ecu: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("record.log");
    let (recorder, writer) = record::start(&rec_path, "lo0", 8192).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Mpc).unwrap();
    let daemon = {
        let (stop, params) = (stop.clone(), cfg.gateway.clone());
        std::thread::spawn(move || {
            daemon::run(
                gw,
                ecu,
                DaemonOptions {
                    recorder: Some(recorder),
                    ..DaemonOptions::new(params, stop)
                },
            )
        })
    };
    let run = realtime::run(
        step_steer_vehicle(&cfg, &net, &map, duration_s),
        &net,
        &map,
        car,
        VehicleOptions {
            wait_s: 10.0,
            no_wait: false,
            stop: Arc::new(AtomicBool::new(false)),
            log_frames: true,
        },
    )
    .unwrap();
    stop.store(true, Ordering::Relaxed);
    let report = daemon.join().unwrap().unwrap();
    let (written, dropped) = writer.finish().unwrap();
    assert!(run.saw_gateway);
    assert!(report.shutdown_complete);
    assert_eq!(dropped, 0);
    assert!(written > 1000);
    eprintln!("daemon: {}", report.stats);
    eprintln!(
        "vehicle: slipped {} steps, caught up {}, lateness {}",
        run.slipped, run.caught_up, run.lateness
    );

    let exact = loopback_support::check_exact(
        &run,
        step_steer_vehicle(&cfg, &net, &map, duration_s),
        &net,
        &map,
        &rec_path,
        &["lo0"],
    );
    eprintln!("exact on this schedule: {exact:?}");
    assert_eq!(exact.rows, offline.rows.len(), "the whole maneuver ran");
    assert!(exact.inputs > 1500 && exact.taken > 1000, "{exact:?}");

    let n = offline.rows.len().min(run.rows.len());
    let peak = |rows: &[tvgw::sim::trace::TraceRow]| {
        rows[..n]
            .iter()
            .fold(0.0f64, |m, r| m.max(r.truth.beta_rad.abs()))
            .to_degrees()
    };
    let (b_off, b_rt) = (peak(&offline.rows), peak(&run.rows));
    let worst_path = (0..n)
        .map(|i| {
            let (a, b) = (&offline.rows[i].truth, &run.rows[i].truth);
            (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
        })
        .fold(0.0f64, f64::max);
    eprintln!(
        "step-steer {duration_s} s: peak |beta| offline {b_off:.3} deg, loopback real time \
         {b_rt:.3} deg; worst path difference {worst_path:.3} m (not asserted: the schedule's)"
    );
    assert!(
        b_off > 0.3 && b_rt > 0.3,
        "the step steer ran: {b_off} {b_rt}"
    );

    // The record replays to exactly what the daemon sent.
    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args([
            "replay",
            rec_path.to_str().unwrap(),
            "-o",
            dir.path().join("replayed.log").to_str().unwrap(),
            "--check",
            // The controller the daemon above ran.
            "--controller",
            "mpc",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert!(out.status.success(), "{err}");
    let replayed = dir.path().join("replayed.log");
    let n = loopback_support::assert_replayed_bitwise(&net, &map, &rec_path, &replayed);
    assert_eq!(
        n as u64,
        5 * report.stats.cycles,
        "four torque requests and the status a cycle"
    );
}
