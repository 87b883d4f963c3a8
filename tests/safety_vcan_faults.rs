//! Fault injection over a real (virtual) CAN interface: `tvgw run` and `tvgw sim-ecu` drive a
//! double lane change in real time while sim-ecu injects one fault (`--fault`, see
//! `tvgw::sim::faults`). From the daemon's own record (`--record`: every frame it received
//! and sent, with its timestamps) each test measures the cycles from the fault's first
//! appearance on the bus to the state it causes, and asserts the bound, the state and FAULTS
//! bit, that every frame the daemon sent was E2E valid, finite and within the guard's limits,
//! and that the daemon kept running to its end and exited cleanly.
//!
//! Runs where `TVGW_VCAN` names a vcan interface (tools/test-all, tools/vcan-vm); see
//! tests/vcan_support. Figures measured under emulation are in docs/safety.md.

mod vcan_support;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use tvgw::can::candump::Reader;
use tvgw::can::status;
use tvgw::can::{e2e, CanFrame, Network};
use tvgw::config::Config;
use tvgw::safety::State;

/// [s] scenario time at which the fault starts, and how long it lasts.
const FAULT_AT_S: f64 = 1.0;
const FAULT_FOR_S: f64 = 0.8;
/// [s] the vehicle's run, and the daemon's (longer: it starts first).
const SIM_S: f64 = 2.6;
const GATEWAY_S: f64 = 5.0;
/// Extra cycles allowed over the host-measured bound for scheduling under emulation.
const JITTER_CYCLES: usize = 4;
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
    Command::new(env!("CARGO_BIN_EXE_tvgw"))
}

fn spawn(mut c: Command, what: &str) -> Child {
    c.stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"))
}

/// Wait for `c` with a timeout; its exit code and stderr.
fn finish(mut c: Child, what: &str, timeout: Duration) -> (i32, String) {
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
    (code, err)
}

/// `tvgw run` recording to `rec_path` and `tvgw sim-ecu` driving the lane change on `iface`
/// with one `--fault` (`fault`: the spec with its timing), both waited for: the exit code and
/// stderr of sim-ecu, then of the daemon.
fn run_with_fault(iface: &str, fault: &str, rec_path: &Path) -> ((i32, String), (i32, String)) {
    let mut gw = tvgw();
    gw.args(["run", "--iface", iface, "--json-summary"])
        .args(["--duration-s", &GATEWAY_S.to_string()])
        .arg("--record")
        .arg(rec_path)
        .env("RUST_LOG", "warn");
    let gw = spawn(gw, "tvgw run");
    let mut sim = tvgw();
    sim.args(["sim-ecu", "--iface", iface, "--scenario", "dlc"])
        .args(["--duration-s", &SIM_S.to_string()])
        .args(["--fault", fault])
        .env("RUST_LOG", "warn");
    let sim = spawn(sim, "tvgw sim-ecu");
    let sim_exit = finish(sim, "sim-ecu", Duration::from_secs(30));
    let gw_exit = finish(gw, "tvgw run", Duration::from_secs(30));
    (sim_exit, gw_exit)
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
            // The next frame was due one period after the last one before the gap.
            let mut last = None;
            let mut period = 0.0;
            for l in rx_of(&is_target).into_iter() {
                if l.t > t_nominal + 0.1 {
                    break;
                }
                let m = net
                    .message_index(l.f.raw_id(), false)
                    .map(|i| &net.messages[i]);
                period = m.and_then(|m| m.cycle_time_ms).unwrap_or(10) as f64 * 1e-3;
                last = Some(l.t);
            }
            last.expect("frames before the stop") + period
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
    let dir = tempfile::tempdir().expect("tempdir");
    let rec_path = dir.path().join("record.log");

    let fault = format!("{}@{FAULT_AT_S}+{FAULT_FOR_S}", case.spec);
    let ((sim_code, sim_err), (gw_code, gw_err)) = run_with_fault(&iface, &fault, &rec_path);
    assert_eq!(sim_code, 0, "{}: sim-ecu failed: {sim_err}", case.name);
    assert_eq!(
        gw_code, 0,
        "{}: the daemon did not exit cleanly: {gw_err}",
        case.name
    );
    assert!(
        sim_err.contains("faults"),
        "{}: no fault summary: {sim_err}",
        case.name
    );

    let rec = read_record(&rec_path);
    let cycles = sent_cycles(&net, &rec);
    assert_limits(&cycles, case.name);

    let t0 = scenario_start(&net, &rec);
    let t_nominal = t0 + FAULT_AT_S;
    let t_on = onset(case, &net, &rec, t_nominal);
    // Under emulation the vehicle's scenario time can lag the wall clock (it catches up
    // with extra plant steps), so the fault is found on the bus, not at its nominal time.
    assert!(
        t_on > t_nominal - 0.2 && t_on < t_nominal + FAULT_FOR_S,
        "{}: fault seen at {t_on}, nominal {t_nominal}",
        case.name
    );
    let was_active = cycles
        .iter()
        .any(|c| c.t < t_on && c.state == State::Active.code());
    assert!(was_active, "{}: never ACTIVE before the fault", case.name);
    let state_before = cycles
        .iter()
        .rev()
        .find(|c| c.t < t_on)
        .map_or(u8::MAX, |c| c.state);
    let after: Vec<&Sent> = cycles.iter().filter(|c| c.t > t_on).collect();
    let n = after
        .iter()
        .position(|c| c.state == case.state.code() && c.faults & case.bit != 0)
        .map(|p| p + 1)
        .unwrap_or_else(|| panic!("{}: never reached {:?}", case.name, case.state));
    let at = after[n - 1];
    assert_ne!(
        at.faults & case.bit,
        0,
        "{}: FAULTS {:#x}",
        case.name,
        at.faults
    );
    let bound = case.host_bound + JITTER_CYCLES;
    // The daemon kept cycling: a status frame every period to its end.
    let last = cycles.last().expect("cycles").t;
    assert!(
        last > t_on + 1.0,
        "{}: the daemon stopped cycling",
        case.name
    );
    let gaps = cycles
        .windows(2)
        .filter(|w| w[1].t - w[0].t > 0.0125)
        .count();
    eprintln!(
        "{}: detected after {n} cycles ({:.1} ms), {} FAULTS {:#x} (state before: {}); {} cycles, {gaps} gaps > 2.5 periods",
        case.name,
        (at.t - t_on) * 1e3,
        State::from_code(at.state).map_or("?", |s| s.name()),
        at.faults,
        State::from_code(state_before).map_or("?", |s| s.name()),
        cycles.len()
    );
    assert!(n <= bound, "{}: {n} cycles, bound {bound}", case.name);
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
    let iface = vcan_iface!("flood_of_unrelated_ids");
    let net = Network::embedded();
    let dir = tempfile::tempdir().expect("tempdir");
    let rec_path = dir.path().join("record.log");
    let fault = format!("flood:{FLOOD_HZ}@{FAULT_AT_S}+{FAULT_FOR_S}");
    let ((sim_code, sim_err), (gw_code, gw_err)) = run_with_fault(&iface, &fault, &rec_path);
    assert_eq!(sim_code, 0, "{sim_err}");
    assert_eq!(gw_code, 0, "{gw_err}");
    let added: u64 = sim_err
        .split("added ")
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|s| s.parse().ok())
        .expect("flood count in the sim-ecu summary");
    let rec = read_record(&rec_path);
    let cycles = sent_cycles(&net, &rec);
    assert_limits(&cycles, "flood");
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
    // The daemon kept cycling through the flood (under emulation not every 5 ms: the
    // figure above says how often) and after it.
    let longest_gap = during
        .windows(2)
        .map(|w| w[1].t - w[0].t)
        .fold(0.0, f64::max);
    assert!(
        !during.is_empty() && longest_gap < 0.25,
        "cycling stalled: {longest_gap} s"
    );
    assert!(
        cycles
            .iter()
            .any(|c| c.t > t0 + FAULT_AT_S + FAULT_FOR_S + 0.2),
        "cycles after the flood"
    );
    assert!(
        during.iter().all(|c| c.state != State::Fault.code()),
        "a flood is no reason for FAULT"
    );
    // The kernel filters keep the flood out of the daemon (a stray frame may pass while the
    // socket is being set up, never the flood).
    assert!(
        (unknown_in_record as f64) <= 0.001 * added as f64,
        "the kernel filters keep unknown IDs out: {unknown_in_record} of {added} reached the daemon"
    );
}
