//! The daemon and the real-time vehicle on two buses (`dbc/examples/oem/`: the read-only
//! chassis bus and the powertrain bus), in one process, each bus an in-process loopback bus:
//! one transport per bus on each side, as `tvgw run` and `tvgw sim-ecu` open one socket per
//! bus. The gateway never transmits on the chassis bus, each half of the loop is exact on the
//! schedule the host's load made of the run (`loopback_support`: the vehicle's trace reruns
//! offline bit for bit, the record holds each side's frames per bus in order), and `tvgw
//! replay` of the record (each frame under its bus's interface) reproduces every torque
//! request. The distance from the offline run on the fixed schedule is printed only.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

mod loopback_support;

use tvgw::can::candump::Reader;
use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::{self, Config};
use tvgw::control::Mode;
use tvgw::daemon::{self, record, DaemonOptions};
use tvgw::gateway::{Bus, Gateway, OwnFrames};
use tvgw::rt::{loopback, Transport};
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::realtime::{self, VehicleOptions};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

fn map_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/examples/oem/map.toml")
}

fn lane_change(cfg: &Config, net: &Network, map: &SignalMap, duration_s: f64) -> SimVehicle {
    let scenario = Scenario::build(
        ScenarioName::Dlc,
        &cfg.vehicle,
        ScenarioOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .unwrap();
    SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).unwrap()
}

fn peak_beta_deg(rows: &[tvgw::sim::trace::TraceRow]) -> f64 {
    rows.iter()
        .fold(0.0f64, |m, r| m.max(r.truth.beta_rad.abs()))
        .to_degrees()
}

#[test]
fn daemon_on_two_buses_never_sends_on_the_read_only_one_and_replays_exactly() {
    let cfg = Config::embedded();
    let (net, map, _) =
        config::load_network(None, Some(&map_file()), cfg.vehicle.wheel_radius_m).unwrap();
    let ifaces: Vec<String> = net.buses.iter().map(|b| b.iface.clone().unwrap()).collect();
    assert_eq!(ifaces, ["can0", "can1"]);
    let duration_s = 4.0;

    let mut offline_gw =
        Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
    let offline = closed_loop::run(lane_change(&cfg, &net, &map, duration_s), &mut offline_gw);

    // Bus k: node 0 the gateway's, node 1 the vehicle's.
    let mut ecu: Vec<Arc<dyn Transport>> = Vec::new();
    let mut car: Vec<Arc<dyn Transport>> = Vec::new();
    for _ in &net.buses {
        let mut nodes = loopback::bus(2, Duration::from_millis(20));
        car.push(Arc::new(nodes.pop().unwrap()));
        ecu.push(Arc::new(nodes.pop().unwrap()));
    }
    let dir = tempfile::tempdir().unwrap();
    let rec_path = dir.path().join("record.log");
    let (recorder, writer) = record::start_buses(&rec_path, ifaces.clone(), 16384).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
    let daemon = {
        let (stop, params, buses) = (stop.clone(), cfg.gateway.clone(), ecu.clone());
        std::thread::spawn(move || {
            daemon::run_buses(
                gw,
                buses,
                DaemonOptions {
                    recorder: Some(recorder),
                    ..DaemonOptions::new(params, stop)
                },
            )
        })
    };
    let run = realtime::run_buses(
        lane_change(&cfg, &net, &map, duration_s),
        &net,
        &map,
        car.clone(),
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
    assert!(run.saw_gateway && report.shutdown_complete);
    assert_eq!(dropped, 0);
    assert!(written > 1000, "{written} lines");

    // Nothing from the gateway on the chassis bus; everything it sent on the powertrain bus.
    assert_eq!(
        ecu[0].counters().tx_frames,
        0,
        "a frame sent on the read-only bus"
    );
    assert!(ecu[1].counters().tx_frames > 700, "{:?}", ecu[1].counters());
    assert!(ecu[0].counters().rx_frames > 0 && ecu[1].counters().rx_frames > 0);
    assert_eq!(report.gateway.tx_conflict, 0);
    assert_eq!(report.gateway.unknown_id, 0);
    assert_eq!(run.send_errors, 0);
    assert_eq!((run.bus.rejected_crc, run.bus.rejected_counter), (0, 0));

    // The record: each frame under its bus's interface; tvgw's only under the powertrain's.
    let own = OwnFrames::new(&net, &map);
    let text = std::fs::read_to_string(&rec_path).unwrap();
    let mut per_iface = [0u64; 2];
    for rec in Reader::new(text.as_bytes()) {
        let rec = rec.unwrap();
        if rec.iface == "tvgw-stop" {
            continue;
        }
        let k = ifaces.iter().position(|i| *i == rec.iface).unwrap();
        per_iface[k] += 1;
        let ours = own.is_ours(Bus(k as u8), rec.frame.raw_id(), rec.frame.is_extended());
        assert!(
            !(k == 0 && ours),
            "a tvgw frame recorded on the chassis bus"
        );
    }
    assert!(per_iface[0] > 0 && per_iface[1] > 0, "{per_iface:?}");

    let (b_off, b_rt) = (peak_beta_deg(&offline.rows), peak_beta_deg(&run.rows));
    eprintln!(
        "lane change {duration_s} s on two buses: peak |beta| offline {b_off:.3} deg, \
         real time {b_rt:.3} deg (not asserted: the schedule's); daemon {}",
        report.stats
    );
    assert!(
        b_off > 0.3 && b_rt > 0.3,
        "the lane change ran: {b_off} {b_rt}"
    );
    let names: Vec<&str> = ifaces.iter().map(String::as_str).collect();
    let vehicle = lane_change(&cfg, &net, &map, duration_s);
    let exact = loopback_support::check_exact(&run, vehicle, &net, &map, &rec_path, &names);
    eprintln!("exact on this schedule: {exact:?}");
    assert_eq!(exact.rows, offline.rows.len(), "the whole maneuver ran");
    assert!(exact.inputs > 2000 && exact.taken > 700, "{exact:?}");

    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args([
            "replay",
            rec_path.to_str().unwrap(),
            "--map",
            map_file().to_str().unwrap(),
            "-o",
            dir.path().join("replayed.log").to_str().unwrap(),
            "--check",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains(" 0 bad lines"), "{stderr}");
    let replayed = std::fs::read_to_string(dir.path().join("replayed.log")).unwrap();
    assert!(!replayed.is_empty());
    assert!(
        replayed.lines().all(|l| l.contains(") can1 ")),
        "every replayed frame on the powertrain interface"
    );
    let replayed_path = dir.path().join("replayed.log");
    let n = loopback_support::assert_replayed_bitwise(&net, &map, &rec_path, &replayed_path);
    assert_eq!(
        n as u64,
        ecu[1].counters().tx_frames,
        "every frame the daemon sent"
    );

    // decode with the map: each frame looked up on its interface's bus, E2E by its scheme.
    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args(["decode", "--map", map_file().to_str().unwrap()])
        .arg(&rec_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut seen = std::collections::BTreeMap::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if v["iface"] == "tvgw-stop" {
            continue;
        }
        let key = (v["bus"].to_string(), v["name"].to_string());
        assert!(v["e2e"] == "ok" || v["e2e"] == "none", "{line}");
        *seen.entry(key).or_insert(0) += 1;
    }
    for (bus, name) in [
        ("chassis", "SAS11"),
        ("chassis", "WHL_SPD11"),
        ("powertrain", "MOTOR_TORQUE_REQ_FL"),
        ("powertrain", "TVGW_STATUS"),
    ] {
        let key = (format!("{bus:?}"), format!("{name:?}"));
        assert!(seen.contains_key(&key), "{key:?} not in {seen:?}");
    }
    assert!(seen.keys().all(|(_, n)| n != "null"), "{seen:?}");
}
