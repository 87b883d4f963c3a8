//! The whole loop over a real (virtual) CAN interface, as separate processes: `tvgw run`
//! (recording), `tvgw sim-ecu` (the vehicle), `candump -L` (a third node listening), then
//! offline checks of what went over the bus against `tvgw simulate` of the same scenario,
//! `tvgw decode`, the E2E protection of every frame, the cycle timing, the input-to-torque
//! latency, and `tvgw replay` of the daemon's own record.
//!
//! Tolerances (real time against the deterministic offline run of the same vehicle and
//! controller): the gateway cycles at its own phase against the plant's 1 ms steps and sees
//! each frame up to a cycle later than offline, and the sensor noise is drawn at other
//! instants. In-process on a host (tests/replay_loopback.rs) that moves peak |beta| by
//! 0.001-0.05 deg and the path by 0.002-0.05 m. Here peak |beta| must agree within 0.5 deg
//! and the path within 0.3 m.
//!
//! Timing, on every run (tests/vcan_support/timing.rs): no missed deadline, no overrun,
//! wake-up jitter within its limits, no gap over 1.5 cycle times in any message on the bus,
//! every counter on the bus in sequence (the vehicle's and the gateway's), one status frame
//! and four torque frames per cycle the daemon counted, and a vehicle that kept real time
//! (no plant step slipped).

mod vcan_support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use tvgw::can::candump::Record;
use tvgw::can::Network;
use vcan_support::timing::{self, DaemonTiming, PERIOD_US};
use vcan_support::{candump, latency, read_log, read_trace, tvgw, Proc, RunDir};

struct LoopRun {
    dir: RunDir,
    candump: std::path::PathBuf,
    record: std::path::PathBuf,
    trace: std::path::PathBuf,
    summary: serde_json::Value,
}

/// The scenario arguments of both runs. The lane change uses the paper's Table 5 driver
/// (1.5 s preview), which keeps the tires well inside their capacity: at the friction limit
/// (the default 0.7 s driver at 95 km/h) the outcome turns on single cycles, and the
/// comparison would measure the emulator's timing, not the transport.
fn scenario_args(scenario: &str) -> Vec<&str> {
    match scenario {
        "dlc" => vec!["--scenario", "dlc", "--preview-s", "1.5"],
        other => vec!["--scenario", other],
    }
}

/// Gateway, vehicle and candump on `iface` for `scenario`; the gateway is stopped with
/// SIGINT once the vehicle is done.
fn run_loop(test: &str, iface: &str, scenario: &str, duration_s: f64, trigger: &str) -> LoopRun {
    let dir = vcan_support::run_dir(test);
    let (mut cd, cd_path) = candump(iface, dir.path());
    let record = dir.path().join("record.log");
    let trace = dir.path().join("vcan.csv");
    let mut gw = Proc::spawn(
        "run",
        dir.path(),
        vcan_support::gateway(iface, dir.path())
            .args(["--trigger", trigger])
            .arg("--record")
            .arg(&record),
    );
    let mut sim = Proc::spawn(
        "sim-ecu",
        dir.path(),
        vcan_support::equipment(&mut Command::new(tvgw()))
            .args(["sim-ecu", "--iface", iface])
            .args(scenario_args(scenario))
            .args([
                "--duration-s",
                &duration_s.to_string(),
                "--wait-s",
                "20",
                "--trace",
                trace.to_str().unwrap(),
            ]),
    );
    let st = sim.wait(Duration::from_secs_f64(duration_s * 10.0 + 60.0));
    let sim_err = std::fs::read_to_string(dir.path().join("sim-ecu.err")).unwrap();
    eprintln!("{sim_err}");
    assert!(st.success(), "sim-ecu failed: {st}\n{sim_err}");
    assert!(
        !sim_err.contains("without a gateway"),
        "sim-ecu did not see the gateway: {sim_err}"
    );
    gw.signal(libc::SIGINT);
    let st = gw.wait(Duration::from_secs(20));
    let gw_err = std::fs::read_to_string(dir.path().join("run.err")).unwrap();
    let tail: String = gw_err.lines().rev().take(6).collect::<Vec<_>>().join("\n");
    eprintln!("{tail}");
    assert!(st.success(), "tvgw run failed: {st}\n{gw_err}");
    // Let candump write out what it has, then stop it.
    std::thread::sleep(Duration::from_millis(300));
    cd.signal(libc::SIGINT);
    cd.wait(Duration::from_secs(10));
    let out = std::fs::read_to_string(dir.path().join("run.out")).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("summary JSON: {e}: {out}"));
    // The vehicle kept real time: not one plant step slipped behind the clock.
    assert_eq!(
        vcan_support::sim_slipped(&sim_err),
        0,
        "the vehicle fell behind real time: {sim_err}"
    );
    LoopRun {
        dir,
        candump: cd_path,
        record,
        trace,
        summary,
    }
}

fn offline(dir: &Path, scenario: &str, duration_s: f64) -> std::path::PathBuf {
    let trace = dir.join("offline.csv");
    let st = Command::new(tvgw())
        .args(["simulate"])
        .args(scenario_args(scenario))
        .args([
            "--duration-s",
            &duration_s.to_string(),
            "--trace",
            trace.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(st.success(), "tvgw simulate failed");
    trace
}

/// The trace agreement checks; returns (peak beta difference [deg], worst path error [m]).
fn compare_with_offline(run: &LoopRun, scenario: &str, duration_s: f64) -> (f64, f64) {
    let off = read_trace(&offline(run.dir.path(), scenario, duration_s));
    let rt = read_trace(&run.trace);
    let n = off["t_s"].len().min(rt["t_s"].len());
    assert!(
        n as f64 >= duration_s / 0.005 - 2.0,
        "traces too short: offline {}, vcan {}",
        off["t_s"].len(),
        rt["t_s"].len()
    );
    let peak = |c: &Vec<f64>| c[..n].iter().fold(0.0f64, |m, b| m.max(b.abs()));
    let beta_off = peak(&off["beta_rad"]).to_degrees();
    let beta_rt = peak(&rt["beta_rad"]).to_degrees();
    let mut worst_path = 0.0f64;
    for i in 0..n {
        assert!(
            (off["t_s"][i] - rt["t_s"][i]).abs() < 1e-6,
            "row {i}: times differ"
        );
        let d = (off["x_m"][i] - rt["x_m"][i]).hypot(off["y_m"][i] - rt["y_m"][i]);
        worst_path = worst_path.max(d);
    }
    let peak_r_off = peak(&off["yaw_rate_radps"]).to_degrees();
    let peak_r_rt = peak(&rt["yaw_rate_radps"]).to_degrees();
    eprintln!(
        "{scenario}: peak |beta| offline {beta_off:.3} deg, vcan {beta_rt:.3} deg; peak |r| \
         offline {peak_r_off:.2} deg/s, vcan {peak_r_rt:.2} deg/s; worst path difference {worst_path:.3} m"
    );
    assert!(
        beta_off > 0.3,
        "the maneuver must excite the vehicle (peak beta {beta_off})"
    );
    assert!(
        (beta_off - beta_rt).abs() < 0.5,
        "peak |beta| offline {beta_off:.3} deg vs vcan {beta_rt:.3} deg"
    );
    assert!(
        worst_path < 0.3,
        "path differs by {worst_path:.3} m (limit 0.3 m)"
    );
    ((beta_off - beta_rt).abs(), worst_path)
}

/// Every frame on the bus decodes with `tvgw decode`, E2E-valid where the DBC protects it.
fn check_decode(log: &Path, n_frames: usize) {
    let out = Command::new(tvgw())
        .args(["decode", log.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "tvgw decode failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut n = 0;
    for line in text.lines() {
        let j: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(j["name"].is_string(), "unknown frame on the bus: {line}");
        assert!(j.get("decode_error").is_none(), "{line}");
        assert_eq!(j["e2e"], "ok", "{line}");
        n += 1;
    }
    assert_eq!(n, n_frames, "one JSON object per frame");
}

/// What went over the bus (`log`, the capture) and into the daemon's record, per message.
struct Bus {
    /// Every E2E-protected message on the bus, the vehicle's and ours.
    all: Vec<timing::Stream>,
    /// Our own messages on the bus.
    own: Vec<timing::Stream>,
    /// Our own messages in the record.
    own_record: Vec<timing::Stream>,
}

fn bus(net: &Network, log: &[Record], record: &[Record]) -> Bus {
    let all = timing::streams(net, log, &|m| m.counter.is_some());
    let own = timing::own_streams(net, log);
    let own_record = timing::own_streams(net, record);
    Bus {
        all,
        own,
        own_record,
    }
}

/// Every frame on the bus: CRC valid, counters in sequence, no gap over 1.5 cycle times; the
/// daemon's record likewise for its own frames; one status frame and four torque frames per
/// cycle the daemon counted, at a mean period of 5 ms.
fn check_bus(test: &str, bus: &Bus, log: &[Record], cycles: u64) {
    timing::assert_streams(test, &bus.all);
    timing::assert_streams(&format!("{test} (record)"), &bus.own_record);
    assert_eq!(
        bus.own.len(),
        5,
        "{test}: four torque requests and the status"
    );
    for s in &bus.own {
        assert_eq!(
            s.frames as u64, cycles,
            "{test}: {} frames on the bus",
            s.name
        );
    }
    let net = Network::embedded();
    let status_id = net.messages[net.message_by_name("TVGW_STATUS").unwrap()].id;
    let status: Vec<u64> = log
        .iter()
        .filter(|r| r.frame.raw_id() == status_id)
        .map(|r| r.t_us)
        .collect();
    let mean = (status[status.len() - 1] - status[0]) as f64 / (status.len() - 1) as f64;
    eprintln!(
        "{test}: {} status frames, mean period {mean:.1} us",
        status.len()
    );
    assert!(
        (mean - PERIOD_US as f64).abs() < 10.0,
        "{test}: mean period {mean:.1} us"
    );
}

fn check_replay(run: &LoopRun) {
    let out = run.dir.path().join("replayed.log");
    let res = Command::new(tvgw())
        .args([
            "replay",
            run.record.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--check",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&res.stderr);
    eprintln!("{err}");
    assert!(
        res.status.success(),
        "replay differs from the daemon: {err}"
    );
    assert!(err.contains(" equal, 0 missing"), "{err}");
}

fn full_check(test: &str, iface: &str, scenario: &str, duration_s: f64, trigger: &str) {
    let run = run_loop(test, iface, scenario, duration_s, trigger);
    let s = &run.summary;
    let log = read_log(&run.candump);
    let record = read_log(&run.record);
    let net = Network::embedded();
    // The figures first, so that a failing run still reports them.
    let daemon = DaemonTiming::from_summary(s);
    let bus = bus(&net, &log, &record);
    timing::print(test, &daemon, timing::worst(&bus.own));
    let lat = latency::measure(&net, &record, &log);
    eprintln!("vcan latency: {test}: {}", lat.summary());

    assert_eq!(s["shutdown_complete"], true, "{s}");
    assert_eq!(s["counters"]["tx_errors"], 0, "{s}");
    assert_eq!(s["counters"]["tx_queue_full"], 0, "{s}");
    assert_eq!(s["counters"]["rx_queue_dropped"], 0, "{s}");
    daemon.assert_limits(test);
    check_bus(test, &bus, &log, daemon.cycles);
    match trigger {
        "data" => latency::assert_data_triggered(test, &lat, s),
        _ => latency::assert_fixed_deadline(test, &lat, &daemon),
    }
    compare_with_offline(&run, scenario, duration_s);
    check_decode(&run.candump, log.len());
    check_replay(&run);
}

#[test]
fn step_steer_over_vcan_matches_the_offline_simulation() {
    let test = "step_steer_over_vcan_matches_the_offline_simulation";
    let iface = vcan_iface!(test);
    full_check(test, &iface, "step-steer", 3.0, "deadline");
}

#[test]
fn double_lane_change_over_vcan_matches_the_offline_simulation() {
    let test = "double_lane_change_over_vcan_matches_the_offline_simulation";
    let iface = vcan_iface!(test);
    full_check(test, &iface, "dlc", 5.0, "deadline");
}

/// The same loop with the cycle triggered by the complete sensor set (`--trigger data`): the
/// same timing limits, bus checks, agreement with the offline run and replay, and the newest
/// sensor frame to the torque frames on the bus within 1 ms at p99.
#[test]
fn double_lane_change_data_triggered_over_vcan() {
    let test = "double_lane_change_data_triggered_over_vcan";
    let iface = vcan_iface!(test);
    full_check(test, &iface, "dlc", 5.0, "data");
}
