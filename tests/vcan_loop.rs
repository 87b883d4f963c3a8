//! The whole loop over a real (virtual) CAN interface, as separate processes: `tvgw run`
//! (recording), `tvgw sim-ecu` (the vehicle), `candump -L` (a third node listening), then
//! offline checks of what went over the bus against `tvgw simulate` of the same scenario,
//! `tvgw decode`, the E2E protection of every torque frame, the cycle timing, and
//! `tvgw replay` of the daemon's own record.
//!
//! Tolerances (real time against the deterministic offline run of the same vehicle and
//! controller): the gateway cycles at its own phase against the plant's 1 ms steps and sees
//! each frame up to a cycle later than offline, and the sensor noise is drawn at other
//! instants. In-process on a host (tests/replay_loopback.rs) that moves peak |beta| by
//! 0.001-0.05 deg and the path by 0.002-0.05 m. Here peak |beta| must agree within 0.5 deg
//! and the path within 0.3 m; under QEMU TCG (every instruction emulated, the vCPUs
//! preempted by whatever else the host runs) both processes stall now and then, each stall
//! delays the torque response, and the path is allowed 1.0 m: what this emulated test
//! guards there is the real sockets, processes, E2E and replay, while the agreement itself
//! is pinned by the in-process test.
//!
//! Cycle timing: no gap between two consecutive `TVGW_STATUS` frames on the bus may exceed
//! two periods (10 ms: no cycle missed by more than one period). Under TCG, timer wake-ups
//! come several milliseconds late at times (1 ms sleeps take about 1.3 ms on an idle host and
//! much longer on a busy one): there the limit is 30 ms, and fewer than 5 % of the gaps may
//! exceed 1.5 periods; at least 80 % of the nominal number of torque frames must be sent.
//!
//! An emulated run on an overloaded host may not keep real time at all (the vehicle's
//! clock slipping by seconds, most deadlines missed): each run measures that (more than 5 %
//! slip or missed deadlines), and then the timing limits are reported instead of asserted,
//! the path is held to 3 m and the torque frames to 40 % of nominal, with a NOTE in the
//! output. Everything that does not depend on timing (decode, E2E, counters, the controlled
//! stop, exact replay, peak |beta|) is asserted in every run; on a native host real time
//! itself is asserted.

mod vcan_support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use tvgw::can::map::{Output, SignalMap};
use tvgw::can::{e2e, Network};
use vcan_support::{candump, emulated, read_log, read_trace, tvgw, Proc};

struct LoopRun {
    dir: tempfile::TempDir,
    candump: std::path::PathBuf,
    record: std::path::PathBuf,
    trace: std::path::PathBuf,
    summary: serde_json::Value,
    /// The run kept real time: the vehicle's time slipped behind the wall clock by under 5 %
    /// of the run and the gateway missed under 5 % of its deadlines. Always so on a native
    /// host; under an overloaded emulator it may not be.
    real_time: bool,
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
fn run_loop(iface: &str, scenario: &str, duration_s: f64) -> LoopRun {
    let dir = vcan_support::local_tempdir();
    let (mut cd, cd_path) = candump(iface, dir.path());
    let record = dir.path().join("record.log");
    let trace = dir.path().join("vcan.csv");
    let mut gw = Proc::spawn(
        "run",
        dir.path(),
        Command::new(tvgw()).args([
            "run",
            "--iface",
            iface,
            "--record",
            record.to_str().unwrap(),
            "--json-summary",
        ]),
    );
    let mut sim = Proc::spawn(
        "sim-ecu",
        dir.path(),
        Command::new(tvgw())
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
    let slip_s: f64 = sim_err
        .split(" s behind the wall clock")
        .next()
        .and_then(|h| h.rsplit('(').next())
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(f64::INFINITY);
    let cycles = summary["stats"]["cycles"].as_f64().unwrap_or(0.0);
    let missed = summary["stats"]["missed"].as_f64().unwrap_or(f64::INFINITY);
    // Under emulation a run counts as real time only if the gateway itself missed under 1 %
    // of its deadlines (the gap limits below allow no more); a native host gets 5 %.
    let missed_share = if emulated() { 0.01 } else { 0.05 };
    let real_time = slip_s < 0.05 * duration_s && missed < missed_share * cycles.max(1.0);
    eprintln!(
        "real time kept: {real_time} (vehicle slipped {slip_s:.3} s, gateway missed {missed} of {cycles} deadlines)"
    );
    if !emulated() {
        assert!(real_time, "a native host must keep real time");
    }
    LoopRun {
        dir,
        candump: cd_path,
        record,
        trace,
        summary,
        real_time,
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
    let limit = match (emulated(), run.real_time) {
        (false, _) => 0.3,
        (true, true) => 1.0,
        (true, false) => {
            eprintln!(
                "NOTE: the emulated VM did not keep real time; path agreement checked to 3 m only"
            );
            3.0
        }
    };
    assert!(
        worst_path < limit,
        "path differs by {worst_path:.3} m (limit {limit} m)"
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

/// Per torque request message (FL, FR, RL, RR): its name and, in order, the time [us] and E2E
/// counter of each of its frames in `log`. A frame whose CRC does not verify fails the test.
fn torque_counters(log: &[tvgw::can::candump::Record]) -> Vec<(String, Vec<(u64, u8)>)> {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    [
        Output::TorqueRequestFl,
        Output::TorqueRequestFr,
        Output::TorqueRequestRl,
        Output::TorqueRequestRr,
    ]
    .into_iter()
    .map(|o| {
        let msg = &net.messages[map.output(o).message];
        let counters = log
            .iter()
            .filter(|r| r.frame.raw_id() == msg.id)
            .map(|r| {
                let c = e2e::verify(msg, r.frame.data())
                    .unwrap_or_else(|e| panic!("{} at {}: {e}", msg.name, r.t_us));
                (r.t_us, c)
            })
            .collect();
        (msg.name.clone(), counters)
    })
    .collect()
}

/// Every torque request frame on the bus has a valid CRC and a counter that advances by one;
/// a larger step is a frame lost on the way to the listener (counted; none allowed on a
/// native host, at most 0.5 % under emulation, where the VM's softirq can fall behind), a
/// repeated or backward counter fails. Returns (frames checked, frames lost).
fn check_torque_e2e(log: &[tvgw::can::candump::Record]) -> (usize, usize) {
    let (mut checked, mut lost) = (0, 0);
    for (name, counters) in torque_counters(log) {
        for w in counters.windows(2) {
            let ((_, l), (t_us, c)) = (w[0], w[1]);
            let step = (c + 16 - l) % 16;
            assert!(
                (1..=8).contains(&step),
                "{name} counter {l} -> {c} at {t_us}: repeated or backwards"
            );
            lost += usize::from(step - 1);
        }
        checked += counters.len();
    }
    let allowed = if emulated() { checked / 200 } else { 0 };
    assert!(
        lost <= allowed,
        "{lost} torque frames lost on the bus (allowed {allowed})"
    );
    (checked, lost)
}

/// The daemon's own record: every torque frame it sent advances its counter by exactly one.
fn check_record_counters(record: &Path) {
    for (name, counters) in torque_counters(&read_log(record)) {
        for w in counters.windows(2) {
            let ((_, l), (_, c)) = (w[0], w[1]);
            assert_eq!(c, e2e::counter_next(l), "{name} counter in the record");
        }
    }
}

/// Gaps between consecutive status frames; returns (max gap [ms], share over 1.5 periods).
fn check_cycle_timing(log: &[tvgw::can::candump::Record], real_time: bool) -> (f64, f64) {
    let net = Network::embedded();
    let status = &net.messages[net.message_by_name("TVGW_STATUS").unwrap()];
    let t: Vec<u64> = log
        .iter()
        .filter(|r| r.frame.raw_id() == status.id)
        .map(|r| r.t_us)
        .collect();
    assert!(t.len() > 100, "only {} status frames", t.len());
    let gaps: Vec<u64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let max = *gaps.iter().max().unwrap() as f64 / 1000.0;
    let late = gaps.iter().filter(|&&g| g > 7_500).count() as f64 / gaps.len() as f64;
    let mean = gaps.iter().sum::<u64>() as f64 / gaps.len() as f64 / 1000.0;
    eprintln!(
        "status frames: {}, mean gap {mean:.3} ms, max gap {max:.3} ms, gaps over 7.5 ms {:.2} %{}",
        t.len(),
        late * 100.0,
        if emulated() { " (emulated VM)" } else { "" }
    );
    if emulated() && !real_time {
        eprintln!(
            "NOTE: the emulated VM did not keep real time: cycle timing reported, not asserted"
        );
        return (max, late);
    }
    let mean_tol = if emulated() { 1.0 } else { 0.25 };
    assert!((mean - 5.0).abs() < mean_tol, "mean period {mean:.3} ms");
    if emulated() {
        assert!(
            max <= 15.0,
            "a cycle was missed by more than two periods: {max} ms"
        );
        assert!(
            late < 0.02,
            "{:.2} % of the gaps over 1.5 periods",
            late * 100.0
        );
    } else {
        assert!(
            max <= 10.0,
            "a cycle was missed by more than one period: {max} ms"
        );
    }
    (max, late)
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

fn full_check(iface: &str, scenario: &str, duration_s: f64) {
    let run = run_loop(iface, scenario, duration_s);
    let s = &run.summary;
    assert_eq!(s["shutdown_complete"], true, "{s}");
    assert_eq!(s["counters"]["tx_errors"], 0, "{s}");
    assert_eq!(s["counters"]["rx_queue_dropped"], 0, "{s}");
    compare_with_offline(&run, scenario, duration_s);
    let log = read_log(&run.candump);
    check_decode(&run.candump, log.len());
    let (torque, lost) = check_torque_e2e(&log);
    eprintln!("torque frames on the bus: {torque}, lost {lost}");
    check_record_counters(&run.record);
    let share = match (emulated(), run.real_time) {
        (false, _) => 0.97,
        (true, true) => 0.8,
        (true, false) => 0.4,
    };
    assert!(
        torque as f64 >= 4.0 * duration_s / 0.005 * share,
        "{torque} torque frames"
    );
    check_cycle_timing(&log, run.real_time);
    check_replay(&run);
}

#[test]
fn step_steer_over_vcan_matches_the_offline_simulation() {
    let iface = vcan_iface!("step_steer_over_vcan_matches_the_offline_simulation");
    full_check(&iface, "step-steer", 3.0);
}

#[test]
fn double_lane_change_over_vcan_matches_the_offline_simulation() {
    let iface = vcan_iface!("double_lane_change_over_vcan_matches_the_offline_simulation");
    full_check(&iface, "dlc", 5.0);
}
