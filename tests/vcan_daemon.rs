//! The daemon as a service: SIGTERM in the middle of a maneuver leads through the controlled
//! stop to the driver's even split; systemd's notify protocol (READY, watchdog pings,
//! STOPPING); bus-off reports are logged and the daemon keeps running. Each run is held to
//! the timing limits of tests/vcan_support/timing.rs.

mod vcan_support;

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use socketcan::{CanErrorFrame, CanFrame as ScFrame, CanSocket, Socket};
use tvgw::can::map::{Output, SignalMap};
use tvgw::can::Network;
use vcan_support::timing::{self, DaemonTiming};
use vcan_support::{candump, read_log, tvgw, Proc};

/// [Nm] decoded torque requests of every cycle in a candump log, FL, FR, RL, RR, in order.
fn torque_cycles(log: &[tvgw::can::candump::Record]) -> Vec<[f64; 4]> {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let outs = [
        Output::TorqueRequestFl,
        Output::TorqueRequestFr,
        Output::TorqueRequestRl,
        Output::TorqueRequestRr,
    ];
    let mut cur = [f64::NAN; 4];
    let mut cycles = Vec::new();
    let mut values = vec![0.0; 16];
    for r in log {
        for (w, &o) in outs.iter().enumerate() {
            let b = map.output(o);
            let msg = &net.messages[b.message];
            if r.frame.raw_id() == msg.id {
                values.resize(msg.signals.len(), 0.0);
                msg.decode(r.frame.data(), &mut values).unwrap();
                cur[w] = b.to_si(values[b.signal]);
                if w == 3 {
                    cycles.push(cur);
                    cur = [f64::NAN; 4];
                }
            }
        }
    }
    cycles
}

/// `tvgw run --json-summary` on `iface`, its stdout and stderr in `dir` (run.out, run.err).
fn spawn_gateway(iface: &str, dir: &Path) -> Proc {
    Proc::spawn("run", dir, &mut vcan_support::gateway(iface, dir))
}

/// The daemon's `--json-summary`, from run.out in `dir`.
fn json_summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(std::fs::read_to_string(dir.join("run.out")).unwrap().trim()).unwrap()
}

/// The daemon's timing (its summary) and its frames on the bus (the capture) within the
/// limits; the figures printed.
fn check_timing(test: &str, summary: &serde_json::Value, capture: &[tvgw::can::candump::Record]) {
    let daemon = DaemonTiming::from_summary(summary);
    let own = timing::own_streams(&Network::embedded(), capture);
    timing::print(test, &daemon, timing::worst(&own));
    daemon.assert_limits(test);
    timing::assert_streams(test, &own);
}

/// Wait (at most 60 s) until the daemon's status frame is on `iface`: it is up and cycling.
fn wait_for_status(iface: &str) {
    let net = Network::embedded();
    let status = net.messages[net.message_by_name("TVGW_STATUS").unwrap()].id;
    let sock = CanSocket::open(iface).unwrap();
    sock.set_read_timeout(Duration::from_millis(100)).unwrap();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        if let Ok(ScFrame::Data(f)) = sock.read_frame() {
            if tvgw::can::frame::raw_id(embedded_can::Frame::id(&f)) == status {
                return;
            }
        }
    }
    panic!("no TVGW_STATUS on {iface} within 60 s");
}

#[test]
fn sigterm_mid_maneuver_ramps_to_the_even_split_and_exits_cleanly() {
    let test = "sigterm_mid_maneuver_ramps_to_the_even_split_and_exits_cleanly";
    let iface = vcan_iface!(test);
    let dir = vcan_support::run_dir(test);
    let (mut cd, cd_path) = candump(&iface, dir.path());
    let mut gw = spawn_gateway(&iface, dir.path());
    let mut sim = Proc::spawn(
        "sim-ecu",
        dir.path(),
        vcan_support::equipment(&mut Command::new(tvgw())).args([
            "sim-ecu",
            "--iface",
            &iface,
            "--scenario",
            "step-steer",
            "--duration-s",
            "4",
            "--wait-s",
            "20",
        ]),
    );
    // Wait until the step (at 1 s of the maneuver) has the controller correcting hard.
    let err_path = dir.path().join("sim-ecu.err");
    let start = Instant::now();
    let mut active = Vec::new();
    while start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(200));
        let log = read_log(&cd_path);
        let cycles = torque_cycles(&log);
        active = cycles
            .iter()
            .filter(|c| (c[0] - c[1]).abs() > 20.0)
            .copied()
            .collect();
        if active.len() > 40 {
            break;
        }
    }
    assert!(
        active.len() > 40,
        "the controller never corrected: {}",
        std::fs::read_to_string(&err_path).unwrap_or_default()
    );
    gw.signal(libc::SIGTERM);
    let st = gw.wait(Duration::from_secs(20));
    assert!(st.success(), "tvgw run exit status after SIGTERM: {st}");
    sim.wait(Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(300));
    cd.signal(libc::SIGINT);
    cd.wait(Duration::from_secs(10));

    let summary = json_summary(dir.path());
    assert_eq!(summary["shutdown_complete"], true, "{summary}");
    let capture = read_log(&cd_path);
    check_timing(test, &summary, &capture);
    let cycles = torque_cycles(&capture);
    let last = *cycles.last().unwrap();
    // No pedal in the step steer: the driver's even split is zero torque on every wheel.
    for t in last {
        assert!(
            t.abs() <= 1.0,
            "last torque requests {last:?}: not the even split"
        );
    }
    // The correction was ramped out, not cut: some cycle between the last correcting one and
    // the end has a correction smaller than the largest but not yet zero.
    let peak = active
        .iter()
        .map(|c| (c[0] - c[1]).abs())
        .fold(0.0, f64::max);
    let tail: Vec<f64> = cycles
        .iter()
        .rev()
        .take(200)
        .map(|c| (c[0] - c[1]).abs())
        .collect();
    assert!(
        tail.iter().any(|&d| d > 1.0 && d < 0.9 * peak),
        "no intermediate step between a {peak:.0} Nm correction and zero"
    );
}

#[test]
fn systemd_notify_ready_watchdog_and_stopping() {
    let test = "systemd_notify_ready_watchdog_and_stopping";
    let iface = vcan_iface!(test);
    let dir = vcan_support::run_dir(test);
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    // systemd sets WATCHDOG_PID to the service's pid; `exec` keeps the shell's.
    let mut gw = Proc::spawn(
        "run",
        dir.path(),
        Command::new("sh")
            .args([
                "-c",
                &format!(
                    "WATCHDOG_PID=$$ exec {} run --iface {iface} --json-summary --config {}",
                    tvgw(),
                    vcan_support::deployed_config(dir.path()).display()
                ),
            ])
            .env("NOTIFY_SOCKET", &sock_path)
            .env("WATCHDOG_USEC", "400000"),
    );
    let mut msgs: Vec<(Instant, String)> = Vec::new();
    let mut buf = [0u8; 512];
    let start = Instant::now();
    let mut stopped = false;
    while start.elapsed() < Duration::from_secs(30) {
        if let Ok(n) = sock.recv(&mut buf) {
            msgs.push((
                Instant::now(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
        let pings = msgs
            .iter()
            .filter(|(_, m)| m.contains("WATCHDOG=1"))
            .count();
        if !stopped && pings >= 4 {
            gw.signal(libc::SIGTERM);
            stopped = true;
        }
        if msgs.iter().any(|(_, m)| m.contains("STOPPING=1")) {
            break;
        }
    }
    let st = gw.wait(Duration::from_secs(20));
    assert!(st.success(), "{st}");
    let daemon = DaemonTiming::from_summary(&json_summary(dir.path()));
    timing::print(test, &daemon, (0, 0));
    daemon.assert_limits(test);
    let all: Vec<&str> = msgs.iter().map(|(_, m)| m.as_str()).collect();
    let ready = all.iter().position(|m| m.contains("READY=1"));
    let first_ping = all.iter().position(|m| m.contains("WATCHDOG=1"));
    assert!(ready.is_some(), "no READY=1: {all:?}");
    assert!(first_ping > ready, "pings before READY: {all:?}");
    assert!(all.iter().any(|m| m.contains("STOPPING=1")), "{all:?}");
    // Pings at half the 400 ms watchdog interval: well inside it.
    let pings: Vec<Instant> = msgs
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    for w in pings.windows(2) {
        let gap = w[1] - w[0];
        assert!(gap < Duration::from_millis(400), "ping gap {gap:?}");
    }
}

#[test]
fn bus_off_is_reported_and_the_daemon_keeps_cycling() {
    let test = "bus_off_is_reported_and_the_daemon_keeps_cycling";
    let iface = vcan_iface!(test);
    let dir = vcan_support::run_dir(test);
    let (mut cd, cd_path) = candump(&iface, dir.path());
    let mut gw = spawn_gateway(&iface, dir.path());
    wait_for_status(&iface);
    // What a CAN controller driver sends when it goes bus-off.
    let raw = CanSocket::open(&iface).unwrap();
    let busoff = CanErrorFrame::new_error(libc::CAN_ERR_BUSOFF, &[]).unwrap();
    raw.write_frame(&ScFrame::Error(busoff)).unwrap();
    let before = read_log(&cd_path).len();
    std::thread::sleep(Duration::from_millis(1000));
    let after = read_log(&cd_path).len();
    gw.signal(libc::SIGINT);
    assert!(gw.wait(Duration::from_secs(20)).success());
    cd.signal(libc::SIGINT);
    cd.wait(Duration::from_secs(10));
    let err = std::fs::read_to_string(dir.path().join("run.err")).unwrap();
    assert!(err.contains("bus-off"), "bus-off not logged: {err}");
    let summary = json_summary(dir.path());
    assert_eq!(summary["counters"]["bus_off"], 1, "{summary}");
    check_timing(test, &summary, &read_log(&cd_path));
    assert!(
        after > before + 100,
        "the daemon stopped sending after the bus-off report ({before} -> {after} frames)"
    );
}
