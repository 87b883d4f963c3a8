//! Fault injection over a real (virtual) CAN interface: `tvgw run` and `tvgw sim-ecu` drive a
//! double lane change in real time while sim-ecu injects one fault (`--fault`, see
//! `tvgw::sim::faults`). From the daemon's own record (`--record`: every frame it received
//! and sent, with its timestamps) each test finds the fault's first appearance on the bus,
//! requires the gateway ACTIVE (no FAULTS bit) in every cycle of the 0.2 s before it, and
//! counts the cycles to the first cycle that is not ACTIVE, which must be in the fault's
//! state with the fault's own FAULTS bit, within the bound that tests/gateway_faults.rs
//! asserts in process (the same count: 1 = the first cycle after the onset). It also asserts
//! that every frame the daemon sent was E2E valid, in counter sequence, finite and within the
//! guard's limits, that the daemon kept its timing (tests/vcan_support/timing.rs) and ran to
//! its end and exited cleanly, and that the vehicle kept real time.
//!
//! Runs where `TVGW_VCAN` names a vcan interface (tools/test-all, tools/vcan-vm); see
//! tests/vcan_support. Figures measured in the VM's virtual time are in docs/safety.md.

mod vcan_support;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tvgw::can::candump::Reader;
use tvgw::can::status;
use tvgw::can::{e2e, CanFrame, Network};
use tvgw::config::Config;
use tvgw::safety::State;
use vcan_support::timing::{self, DaemonTiming, MAX_GAP_US};

/// [s] scenario time at which the fault starts, and how long it lasts.
const FAULT_AT_S: f64 = 1.0;
const FAULT_FOR_S: f64 = 0.8;
/// [s] the vehicle's run. The daemon is stopped (SIGINT) once the vehicle is done; its own
/// `--duration-s` only bounds a run that hangs.
const SIM_S: f64 = 2.6;
const GATEWAY_S: f64 = 30.0;
/// [s] how long the gateway must have been ACTIVE, without a FAULTS bit, before the onset.
const ACTIVE_BEFORE_S: f64 = 0.2;
/// [1/s] flood rate: the worst-case frame rate of a 500 kbit/s bus.
const FLOOD_HZ: f64 = 3700.0;

struct Case {
    name: &'static str,
    /// The `--fault` spec without timing.
    spec: &'static str,
    state: State,
    bit: u32,
    /// Cycles on the host (tests/gateway_faults.rs bound).
    host_bound: usize,
}

fn tvgw() -> Command {
    Command::new(vcan_support::tvgw())
}

fn spawn(mut c: Command, what: &str) -> Child {
    c.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"))
}

/// How a process ended: exit code, stdout, stderr.
struct Exit {
    code: i32,
    out: String,
    err: String,
}

/// Wait for `c` with a timeout.
fn finish(mut c: Child, what: &str, timeout: Duration) -> Exit {
    let t0 = Instant::now();
    loop {
        match c.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if t0.elapsed() < timeout => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = c.kill();
                break;
            }
        }
    }
    let out = c.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let code = out.status.code().unwrap_or(-1);
    assert!(
        t0.elapsed() < timeout,
        "{what} did not finish in {timeout:?}: {err}"
    );
    Exit {
        code,
        out: String::from_utf8_lossy(&out.stdout).into_owned(),
        err,
    }
}

/// `tvgw run` recording to `rec_path` and `tvgw sim-ecu` driving the lane change on `iface`
/// with one `--fault` (`fault`: the spec with its timing), both waited for and checked: both
/// exit cleanly, nothing was lost or refused on sending, the vehicle kept real time. The
/// sim-ecu's stderr and the daemon's timing.
fn run_with_fault(test: &str, iface: &str, fault: &str, rec_path: &Path) -> (String, DaemonTiming) {
    let mut gw = vcan_support::gateway(iface, rec_path.parent().expect("the run directory"));
    gw.args(["--duration-s", &GATEWAY_S.to_string()])
        .arg("--record")
        .arg(rec_path)
        .env("RUST_LOG", "warn");
    let gw = spawn(gw, "tvgw run");
    let mut sim = tvgw();
    vcan_support::equipment(&mut sim);
    sim.args(["sim-ecu", "--iface", iface, "--scenario", "dlc"])
        .args(["--duration-s", &SIM_S.to_string()])
        .args(["--fault", fault])
        .env("RUST_LOG", "warn");
    let sim = spawn(sim, "tvgw sim-ecu");
    let sim = finish(sim, "sim-ecu", Duration::from_secs(30));
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(gw.id() as i32, libc::SIGINT) };
    let gw = finish(gw, "tvgw run", Duration::from_secs(30));
    assert_eq!(sim.code, 0, "{test}: sim-ecu failed: {}", sim.err);
    assert_eq!(
        gw.code, 0,
        "{test}: the daemon did not exit cleanly: {}",
        gw.err
    );
    assert_eq!(
        vcan_support::sim_slipped(&sim.err),
        0,
        "{test}: the vehicle fell behind real time: {}",
        sim.err
    );
    let summary: serde_json::Value = serde_json::from_str(gw.out.trim())
        .unwrap_or_else(|e| panic!("{test}: daemon summary: {e}: {}", gw.out));
    for c in ["tx_errors", "tx_queue_full", "rx_queue_dropped"] {
        assert_eq!(summary["counters"][c], 0, "{test}: {c}: {summary}");
    }
    (sim.err, DaemonTiming::from_summary(&summary))
}

/// [us] the largest gap between the cycles the daemon sent; the timing figures printed.
fn timing_figures(test: &str, cycles: &[Sent], daemon: &DaemonTiming) -> u64 {
    let gap_us = cycles
        .windows(2)
        .map(|w| ((w[1].t - w[0].t) * 1e6).round() as u64)
        .max()
        .unwrap_or(u64::MAX);
    // The counters were checked in sequence when the cycles were read.
    timing::print(test, daemon, (gap_us, 0));
    gap_us
}

/// The daemon's timing within the limits, and no gap over [`MAX_GAP_US`] between its cycles.
fn assert_timing(test: &str, daemon: &DaemonTiming, gap_us: u64) {
    daemon.assert_limits(test);
    assert!(
        gap_us <= MAX_GAP_US,
        "{test}: {gap_us} us between two cycles (limit {MAX_GAP_US})"
    );
}

/// One record line: receive or cycle time [s] and the frame.
struct Line {
    t: f64,
    f: CanFrame,
}

fn read_record(p: &Path) -> Vec<Line> {
    let text = std::fs::read(p).expect("record file");
    Reader::new(std::io::Cursor::new(text))
        .map(|r| r.expect("a valid record line"))
        .map(|r| Line {
            t: r.t_s(),
            f: r.frame,
        })
        .collect()
}

/// [s] record time of scenario time 0: the vehicle's first frame on the bus.
fn scenario_start(net: &Network, rec: &[Line]) -> f64 {
    rec.iter()
        .find(|l| {
            net.message_index(l.f.raw_id(), l.f.is_extended())
                .is_some_and(|i| net.messages[i].sender != "TVGW")
        })
        .expect("the vehicle's frames")
        .t
}

/// A status frame the daemon sent, with the torque requests of its cycle.
#[derive(Debug, Clone, Copy)]
struct Sent {
    t: f64,
    state: u8,
    faults: u32,
    torque: [f64; 4],
}

/// Every cycle the daemon sent: the record writes each cycle's frames together, the four
/// torque requests then the status, at the cycle time; a frame on our identifiers outside
/// such a group was received (another sender). Each of ours: E2E valid, counter +1, finite.
fn sent_cycles(net: &Network, rec: &[Line]) -> Vec<Sent> {
    const ORDER: [&str; 5] = [
        "MOTOR_TORQUE_REQ_FL",
        "MOTOR_TORQUE_REQ_FR",
        "MOTOR_TORQUE_REQ_RL",
        "MOTOR_TORQUE_REQ_RR",
        "TVGW_STATUS",
    ];
    let name_of = |l: &Line| {
        net.message_index(l.f.raw_id(), l.f.is_extended())
            .map(|i| net.messages[i].name.as_str())
    };
    let mut out = Vec::new();
    let mut last_counter: Vec<Option<u8>> = vec![None; net.messages.len()];
    let mut i = 0;
    while i + ORDER.len() <= rec.len() {
        let group = &rec[i..i + ORDER.len()];
        let is_cycle = group
            .iter()
            .zip(ORDER)
            .all(|(l, n)| name_of(l) == Some(n) && l.t == group[0].t);
        if !is_cycle {
            i += 1;
            continue;
        }
        let mut torque = [f64::NAN; 4];
        let mut state = 0;
        let mut faults = 0;
        for (k, l) in group.iter().enumerate() {
            let m = net
                .message_index(l.f.raw_id(), l.f.is_extended())
                .expect("ours");
            let msg = &net.messages[m];
            let c = e2e::verify(msg, l.f.data())
                .unwrap_or_else(|e| panic!("{} sent with a bad CRC: {e}", msg.name));
            if let Some(p) = last_counter[m] {
                assert_eq!(c, e2e::counter_next(p), "{} counter sequence", msg.name);
            }
            last_counter[m] = Some(c);
            let mut v = vec![0.0; msg.signals.len()];
            msg.decode(l.f.data(), &mut v).expect("decode");
            assert!(v.iter().all(|x| x.is_finite()), "{} non-finite", msg.name);
            let get = |n: &str| v[msg.signal_index(n).expect("signal")];
            if k < 4 {
                torque[k] = get("TORQUE_REQUEST");
            } else {
                state = get("STATE") as u8;
                faults = get("FAULTS") as u32;
            }
        }
        out.push(Sent {
            t: group[0].t,
            state,
            faults,
            torque,
        });
        i += ORDER.len();
    }
    out
}

/// The guard's limits on every cycle sent.
fn assert_limits(cycles: &[Sent], name: &str) {
    let lim = Config::embedded().safety;
    let q = 0.1 + 1e-6;
    for w in cycles.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dt = (b.t - a.t).clamp(0.0, tvgw::safety::guard::MAX_RATE_DT_S);
        for k in 0..4 {
            let t = b.torque[k];
            assert!(
                t.is_finite(),
                "{name}: torque missing in the cycle at {}",
                b.t
            );
            assert!(
                t.abs() <= lim.max_torque_nm + q,
                "{name}: {t} Nm at {}",
                b.t
            );
            let step = (t - a.torque[k]).abs();
            assert!(
                step <= lim.max_torque_rate_nmps * dt + 2.0 * q,
                "{name}: wheel {k} stepped {step} Nm in {dt} s at {}",
                b.t
            );
        }
    }
}

/// The received (and sent) frames of the messages `pred` selects.
fn rx_where<'a>(
    net: &Network,
    rec: &'a [Line],
    pred: &dyn Fn(&tvgw::can::Message) -> bool,
) -> Vec<&'a Line> {
    rec.iter()
        .filter(|l| {
            net.message_index(l.f.raw_id(), l.f.is_extended())
                .is_some_and(|i| pred(&net.messages[i]))
        })
        .collect()
}

/// When the fault first shows on the bus (daemon time), from the received frames.
fn onset(case: &Case, net: &Network, rec: &[Line], t_nominal: f64) -> f64 {
    let (kind, arg) = case.spec.split_once(':').unwrap_or((case.spec, ""));
    let msg_name = arg.split('.').next().unwrap_or("");
    let by_name = |n: &str| net.message_by_name(n).map(|i| &net.messages[i]);
    let rx_of = |pred: &dyn Fn(&tvgw::can::Message) -> bool| rx_where(net, rec, pred);
    let early = t_nominal - 0.2;
    match kind {
        "stop" | "motor-status-stop" => {
            let is_target = |m: &tvgw::can::Message| {
                if kind == "stop" {
                    m.name == msg_name
                } else {
                    m.name.starts_with("MOTOR_STATUS")
                }
            };
            // The first missing frame: the earliest of each stopped message's last frame
            // before the gap plus its period.
            let mut last: Vec<(u32, f64, f64)> = Vec::new();
            for l in rx_of(&is_target).into_iter() {
                if l.t > t_nominal + 0.1 {
                    break;
                }
                let m = net
                    .message_index(l.f.raw_id(), false)
                    .map(|i| &net.messages[i])
                    .expect("a known message");
                let period = f64::from(m.cycle_time_ms.expect("a cyclic message")) * 1e-3;
                match last.iter_mut().find(|(id, _, _)| *id == m.id) {
                    Some(e) => e.1 = l.t,
                    None => last.push((m.id, l.t, period)),
                }
            }
            last.iter()
                .map(|&(_, t, p)| t + p)
                .reduce(f64::min)
                .expect("frames before the stop")
        }
        "spoof" => {
            rec.iter()
                .filter(|l| l.t > early)
                .find(|l| {
                    let m = net
                        .message_index(l.f.raw_id(), false)
                        .map(|i| &net.messages[i]);
                    m.is_some_and(|m| m.name == msg_name) && {
                        // The spoofer's torque is 1000 Nm; ours never steps there.
                        let m = m.unwrap();
                        let mut v = vec![0.0; m.signals.len()];
                        m.decode(l.f.data(), &mut v).is_ok()
                            && (v[m.signal_index("TORQUE_REQUEST").unwrap()] - 1000.0).abs() < 0.05
                    }
                })
                .expect("a spoofed frame")
                .t
        }
        _ => {
            let m = by_name(msg_name).expect("fault message");
            rx_of(&|x| x.name == m.name)
                .into_iter()
                .filter(|l| l.t > early)
                .find(|l| {
                    let d = l.f.data();
                    if d.len() != m.len {
                        return true;
                    }
                    if e2e::verify(m, d).is_err() {
                        return true;
                    }
                    let mut v = vec![0.0; m.signals.len()];
                    if m.decode(d, &mut v).is_err() {
                        return true;
                    }
                    match kind {
                        "value" => {
                            let (sig, val) = arg
                                .split_once('.')
                                .and_then(|(_, r)| r.split_once('='))
                                .expect("value spec");
                            let want: f64 = val.parse().expect("value");
                            (v[m.signal_index(sig).expect("signal")] - want).abs()
                                < 2.0 * m.signals[m.signal_index(sig).unwrap()].resolution()
                        }
                        "motor-fault" => v[m.signal_index("MOTOR_FAULT").unwrap()] > 0.5,
                        "scale" => {
                            let fl = v[m.signal_index("WHEEL_SPEED_FL").unwrap()];
                            let fr = v[m.signal_index("WHEEL_SPEED_FR").unwrap()];
                            fr > 1.0 && fl / fr > 1.3
                        }
                        "counter-freeze" => false,
                        _ => false,
                    }
                })
                .map(|l| l.t)
                .unwrap_or_else(|| {
                    // A frozen counter: the second frame with the same counter.
                    assert_eq!(kind, "counter-freeze", "{}: fault not found", case.name);
                    let mut prev = None;
                    rx_of(&|x| x.name == m.name)
                        .into_iter()
                        .filter(|l| l.t > early)
                        .find(|l| {
                            let c = e2e::verify(m, l.f.data()).ok();
                            let same = c.is_some() && c == prev;
                            prev = c;
                            same
                        })
                        .expect("a repeated counter")
                        .t
                })
        }
    }
}

fn run_case(case: &Case) {
    let iface = match vcan_support::iface(case.name) {
        Some(i) => i,
        None => return,
    };
    let net = Network::embedded();
    let dir = vcan_support::run_dir(case.name);
    let rec_path = dir.path().join("record.log");

    let fault = format!("{}@{FAULT_AT_S}+{FAULT_FOR_S}", case.spec);
    let (sim_err, daemon) = run_with_fault(case.name, &iface, &fault, &rec_path);
    assert!(
        sim_err.contains("faults"),
        "{}: no fault summary: {sim_err}",
        case.name
    );

    let rec = read_record(&rec_path);
    let cycles = sent_cycles(&net, &rec);
    let gap_us = timing_figures(case.name, &cycles, &daemon);
    assert_limits(&cycles, case.name);

    let t0 = scenario_start(&net, &rec);
    let t_nominal = t0 + FAULT_AT_S;
    let t_on = onset(case, &net, &rec, t_nominal);
    // The vehicle keeps real time: the fault shows in the first frame due after its start
    // (a motor status every 20 ms is the slowest message faulted here).
    assert!(
        t_on > t_nominal - 0.002 && t_on < t_nominal + 0.025,
        "{}: fault seen at {t_on}, nominal {t_nominal}",
        case.name
    );
    let before: Vec<&Sent> = cycles
        .iter()
        .filter(|c| c.t < t_on && c.t >= t_on - ACTIVE_BEFORE_S)
        .collect();
    assert!(
        before.len() as f64 >= ACTIVE_BEFORE_S / 0.005 - 1.0,
        "{}: only {} cycles in the {ACTIVE_BEFORE_S} s before the fault",
        case.name,
        before.len()
    );
    for c in &before {
        assert!(
            c.state == State::Active.code() && c.faults == 0,
            "{}: not ACTIVE before the fault: state {} FAULTS {:#x} at {} (onset {t_on})",
            case.name,
            c.state,
            c.faults,
            c.t
        );
    }
    let after: Vec<&Sent> = cycles.iter().filter(|c| c.t > t_on).collect();
    let n = after
        .iter()
        .position(|c| c.state != State::Active.code())
        .map(|p| p + 1)
        .unwrap_or_else(|| panic!("{}: never left ACTIVE", case.name));
    let at = after[n - 1];
    eprintln!(
        "{}: detected after {n} cycles ({:.1} ms after the onset), {} FAULTS {:#x}; bound {} cycles",
        case.name,
        (at.t - t_on) * 1e3,
        State::from_code(at.state).map_or("?", |s| s.name()),
        at.faults,
        case.host_bound
    );
    assert_eq!(
        at.state,
        case.state.code(),
        "{}: the first cycle out of ACTIVE is in state {} (FAULTS {:#x})",
        case.name,
        at.state,
        at.faults
    );
    assert_ne!(
        at.faults & case.bit,
        0,
        "{}: the first cycle out of ACTIVE has FAULTS {:#x}, not the fault's bit {:#x}",
        case.name,
        at.faults,
        case.bit
    );
    assert!(
        n <= case.host_bound,
        "{}: {n} cycles, bound {}",
        case.name,
        case.host_bound
    );
    assert_timing(case.name, &daemon, gap_us);
    // The daemon kept cycling to its end.
    let last = cycles.last().expect("cycles").t;
    assert!(
        last > t_on + 1.0,
        "{}: the daemon stopped cycling",
        case.name
    );
}

macro_rules! fault_test {
    ($name:ident, $spec:expr, $state:expr, $bit:expr, $bound:expr) => {
        #[test]
        fn $name() {
            run_case(&Case {
                name: stringify!($name),
                spec: $spec,
                state: $state,
                bit: $bit,
                host_bound: $bound,
            });
        }
    };
}

fault_test!(
    imu_stops,
    "stop:IMU",
    State::Degraded,
    status::FAULT_INPUT_STALE,
    3
);
fault_test!(
    crc_corrupt,
    "crc:WHEEL_SPEEDS",
    State::Degraded,
    status::FAULT_CRC,
    1
);
fault_test!(
    counter_frozen,
    "counter-freeze:STEERING",
    State::Degraded,
    status::FAULT_COUNTER,
    2
);
fault_test!(
    wrong_length,
    "wrong-length:IMU",
    State::Degraded,
    status::FAULT_CRC,
    1
);
fault_test!(
    out_of_range,
    "value:IMU.YAW_RATE=250",
    State::Degraded,
    status::FAULT_RANGE,
    1
);
fault_test!(
    implausible,
    "scale:WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5",
    State::Degraded,
    status::FAULT_RANGE,
    2
);
fault_test!(
    spoofed_torque,
    "spoof:MOTOR_TORQUE_REQ_FL",
    State::Fault,
    status::FAULT_TX_SPOOF,
    1
);
fault_test!(
    motor_status_stops,
    "motor-status-stop",
    State::Degraded,
    status::FAULT_INPUT_STALE,
    7
);

/// A flood of unrelated identifiers at the most a 500 kbit/s bus carries (about 3700
/// frames/s): the daemon keeps running, every frame it sends stays within the limits, and
/// the kernel filters keep the flood away from the gateway.
#[test]
fn flood_of_unrelated_ids() {
    let test = "flood_of_unrelated_ids";
    let iface = vcan_iface!(test);
    let net = Network::embedded();
    let dir = vcan_support::run_dir(test);
    let rec_path = dir.path().join("record.log");
    let fault = format!("flood:{FLOOD_HZ}@{FAULT_AT_S}+{FAULT_FOR_S}");
    let (sim_err, daemon) = run_with_fault(test, &iface, &fault, &rec_path);
    let added: u64 = sim_err
        .split("added ")
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|s| s.parse().ok())
        .expect("flood count in the sim-ecu summary");
    let rec = read_record(&rec_path);
    let cycles = sent_cycles(&net, &rec);
    let gap_us = timing_figures(test, &cycles, &daemon);
    assert_limits(&cycles, "flood");
    assert_timing(test, &daemon, gap_us);
    let t0 = scenario_start(&net, &rec);
    let during: Vec<&Sent> = cycles
        .iter()
        .filter(|c| c.t > t0 + FAULT_AT_S && c.t < t0 + FAULT_AT_S + FAULT_FOR_S)
        .collect();
    let active = during
        .iter()
        .filter(|c| c.state == State::Active.code())
        .count();
    let unknown_in_record = rec
        .iter()
        .filter(|l| !l.f.is_error() && net.message_index(l.f.raw_id(), l.f.is_extended()).is_none())
        .count();
    eprintln!(
        "flood: {added} frames sent ({:.0}/s), {active} of {} cycles ACTIVE during the flood, \
         {unknown_in_record} unknown frames reached the daemon",
        added as f64 / FAULT_FOR_S,
        during.len()
    );
    assert!(
        added as f64 >= 0.5 * FLOOD_HZ * FAULT_FOR_S,
        "the flood was sent: {added}"
    );
    // The daemon kept cycling through the flood (every cycle on time: checked above) and
    // after it, and the flood changed nothing: ACTIVE throughout.
    assert!(
        during.len() as f64 >= FAULT_FOR_S / 0.005 - 1.0,
        "only {} cycles during the flood",
        during.len()
    );
    assert!(
        cycles
            .iter()
            .any(|c| c.t > t0 + FAULT_AT_S + FAULT_FOR_S + 0.2),
        "cycles after the flood"
    );
    assert_eq!(
        active,
        during.len(),
        "the flood made the gateway leave ACTIVE"
    );
    // The kernel filters keep the flood out of the daemon (a stray frame may pass while the
    // socket is being set up, never the flood).
    assert!(
        (unknown_in_record as f64) <= 0.001 * added as f64,
        "the kernel filters keep unknown IDs out: {unknown_in_record} of {added} reached the daemon"
    );
}
