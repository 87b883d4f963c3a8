//! The production-style network of `dbc/examples/oem/` on two CAN interfaces, as separate
//! processes: `tvgw run` and `tvgw sim-ecu`, each with one socket per bus (`--bus
//! chassis=IF0 --bus powertrain=IF1`), and a `candump -L` listening on each bus.
//!
//! - The closed loop: the lane change over both buses matches `tvgw simulate` of the same
//!   network (peak |beta| within 0.5 deg), every frame on the chassis bus is one of the
//!   chassis DBC's sensor messages (tvgw never sends there), and the torque requests and the
//!   status are on the powertrain bus, each with a valid E2E.
//! - Faults on the vehicle maker's schemes: a corrupt 4-bit XOR checksum (`SAS11`), a frozen
//!   counter split over two 2-bit fields (`WHL_SPD11`), and a qualifier reporting the yaw rate
//!   invalid (`ESP12.YAW_RATE_STAT`) are each seen in `TVGW_STATUS.FAULTS` on the powertrain
//!   bus (CRC, COUNTER, INPUT_STALE), counted from the first altered frame on the chassis bus
//!   (both logs carry the kernel's receive times, so the two buses' times compare). The
//!   bound, 60 ms, is loose for emulated runs; the cycle counts are pinned in-process
//!   (tests/gateway_e2e_schemes.rs). The figures are printed.

mod vcan_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use tvgw::can::candump::Record;
use tvgw::can::map::{Output, SignalMap};
use tvgw::can::{status, Bus, Network};
use tvgw::gateway::OwnFrames;
use vcan_support::{
    candump, deployed_config, equipment, read_log, read_trace, run_dir, tvgw, Proc,
};

const CHASSIS: Bus = Bus(0);
const POWERTRAIN: Bus = Bus(1);

fn map_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/examples/oem/map.toml")
}

fn network() -> (Network, SignalMap) {
    let (net, map, _) = tvgw::config::load_network(None, Some(&map_file()), 0.35).unwrap();
    (net, map)
}

/// The two interfaces, or `None` when the test cannot run here.
fn two_ifaces(test: &str) -> Option<[String; 2]> {
    let all = vcan_support::ifaces(test)?;
    match all.as_slice() {
        [a, b, ..] => Some([a.clone(), b.clone()]),
        _ => panic!("{test}: needs two CAN interfaces, the harness made {all:?}"),
    }
}

/// What one run left: each bus's candump log, the vehicle's trace and stderr.
struct Run {
    _dir: vcan_support::RunDir,
    logs: [Vec<Record>; 2],
    trace: PathBuf,
    sim_err: String,
}

/// Gateway (as deployed), vehicle and a candump per bus (test equipment, nice 19); the
/// gateway stopped with SIGINT once the vehicle is done.
fn run(test: &str, ifaces: &[String; 2], scenario: &[&str], duration_s: f64) -> Run {
    let dir = run_dir(test);
    let sub: Vec<PathBuf> = ["chassis", "powertrain"]
        .iter()
        .map(|b| {
            let d = dir.path().join(b);
            std::fs::create_dir(&d).unwrap();
            d
        })
        .collect();
    let (mut cd0, log0) = candump(&ifaces[0], &sub[0]);
    let (mut cd1, log1) = candump(&ifaces[1], &sub[1]);
    let buses = [
        format!("chassis={}", ifaces[0]),
        format!("powertrain={}", ifaces[1]),
    ];
    let net_args = [
        "--map",
        map_file().to_str().unwrap(),
        "--bus",
        &buses[0],
        "--bus",
        &buses[1],
    ]
    .map(str::to_string);
    let mut gw = Proc::spawn(
        "run",
        dir.path(),
        Command::new(tvgw())
            .arg("run")
            .args(&net_args)
            .arg("--config")
            .arg(deployed_config(dir.path())),
    );
    let trace = dir.path().join("vcan.csv");
    let mut sim = Proc::spawn(
        "sim-ecu",
        dir.path(),
        equipment(&mut Command::new(tvgw()))
            .arg("sim-ecu")
            .args(&net_args)
            .args(scenario)
            .args(["--duration-s", &duration_s.to_string(), "--wait-s", "20"])
            .args(["--trace", trace.to_str().unwrap()]),
    );
    let st = sim.wait(Duration::from_secs_f64(duration_s * 10.0 + 60.0));
    let sim_err = std::fs::read_to_string(dir.path().join("sim-ecu.err")).unwrap();
    eprintln!("{sim_err}");
    assert!(st.success(), "sim-ecu failed: {st}\n{sim_err}");
    assert!(!sim_err.contains("without a gateway"), "{sim_err}");
    gw.signal(libc::SIGINT);
    let st = gw.wait(Duration::from_secs(20));
    let gw_err = std::fs::read_to_string(dir.path().join("run.err")).unwrap();
    assert!(st.success(), "tvgw run failed: {st}\n{gw_err}");
    assert!(
        gw_err.contains("bus chassis on") && gw_err.contains("(read only)"),
        "{gw_err}"
    );
    std::thread::sleep(Duration::from_millis(300));
    for cd in [&mut cd0, &mut cd1] {
        cd.signal(libc::SIGINT);
        cd.wait(Duration::from_secs(10));
    }
    // Beside the other files, where the run directory keeps them.
    let keep = |log: &Path, bus: &str| {
        let to = dir.path().join(format!("candump-{bus}.log"));
        std::fs::rename(log, &to).unwrap();
        to
    };
    let (k0, k1) = (keep(&log0, "chassis"), keep(&log1, "powertrain"));
    Run {
        logs: [read_log(&k0), read_log(&k1)],
        trace,
        sim_err,
        _dir: dir,
    }
}

const LANE_CHANGE: [&str; 4] = ["--scenario", "dlc", "--preview-s", "1.5"];

#[test]
fn closed_loop_over_two_buses_never_sends_on_the_chassis_bus() {
    let test = "closed_loop_over_two_buses_never_sends_on_the_chassis_bus";
    let Some(ifaces) = two_ifaces(test) else {
        return;
    };
    let (net, map) = network();
    let duration_s = 6.0;
    let r = run(test, &ifaces, &LANE_CHANGE, duration_s);

    // Chassis bus: the vehicle's sensor messages only.
    let [chassis, powertrain] = &r.logs;
    assert!(
        chassis.len() as f64 > duration_s * 500.0,
        "{} frames",
        chassis.len()
    );
    for rec in chassis {
        let m = net.message_on(CHASSIS, rec.frame.raw_id(), rec.frame.is_extended());
        let m = m.unwrap_or_else(|| panic!("unknown frame on the chassis bus: {rec:?}"));
        assert_ne!(
            net.messages[m].sender, "TVGW",
            "tvgw sent on the read-only bus"
        );
    }
    // Powertrain bus: every tvgw frame with a valid E2E, in counter sequence.
    let mut own = OwnFrames::new(&net, &map);
    let torque = &net.messages[map.output(Output::TorqueRequestFl).message];
    let (mut ours, mut last) = (0, None);
    for rec in powertrain {
        if !own.is_ours(POWERTRAIN, rec.frame.raw_id(), rec.frame.is_extended()) {
            continue;
        }
        let d = own.decode(POWERTRAIN, &rec.frame).unwrap();
        assert!(d.e2e_ok, "a torque or status frame with a bad E2E: {rec:?}");
        ours += 1;
        if rec.frame.raw_id() == torque.id {
            if let Some(c) = last {
                assert_eq!(d.counter, Some((c + 1) % 16), "{rec:?}");
            }
            last = d.counter;
        }
    }
    assert!(
        ours as f64 > duration_s / 0.005 * 5.0 * 0.8,
        "{ours} tvgw frames"
    );

    // The same network offline.
    let offline = r.trace.with_file_name("offline.csv");
    let st = Command::new(tvgw())
        .args(["simulate", "--map", map_file().to_str().unwrap()])
        .args(LANE_CHANGE)
        .args(["--duration-s", &duration_s.to_string()])
        .args(["--trace", offline.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    let (off, rt) = (read_trace(&offline), read_trace(&r.trace));
    let n = off["t_s"].len().min(rt["t_s"].len());
    let peak = |c: &Vec<f64>| {
        c[..n]
            .iter()
            .fold(0.0f64, |m, b| m.max(b.abs()))
            .to_degrees()
    };
    let (b_off, b_rt) = (peak(&off["beta_rad"]), peak(&rt["beta_rad"]));
    eprintln!("two buses: peak |beta| offline {b_off:.3} deg, over vcan {b_rt:.3} deg");
    assert!(b_off > 0.3, "{b_off}");
    assert!((b_off - b_rt).abs() < 0.5, "{b_off} vs {b_rt}");
}

/// [us] the receive time of the first chassis frame of `message` for which `altered` holds.
fn onset(net: &Network, log: &[Record], message: &str, altered: impl FnMut(&[u8]) -> bool) -> u64 {
    let msg = &net.messages[net.message_by_name(message).unwrap()];
    let mut altered = altered;
    log.iter()
        .filter(|r| r.frame.raw_id() == msg.id)
        .find(|r| altered(r.frame.data()))
        .unwrap_or_else(|| panic!("no altered {message} frame on the chassis bus"))
        .t_us
}

/// [us] from `t0_us` to the first status frame on the powertrain bus with `bit` in FAULTS.
fn detection_us(own: &mut OwnFrames, log: &[Record], t0_us: u64, bit: u32) -> u64 {
    log.iter()
        .filter(|r| r.t_us >= t0_us)
        .find(|r| {
            own.decode(POWERTRAIN, &r.frame)
                .and_then(|d| d.get(Output::StatusFaults))
                .is_some_and(|f| (f as u32) & bit != 0)
        })
        .map(|r| r.t_us - t0_us)
        .unwrap_or_else(|| panic!("FAULTS bit {bit:#x} never reported after the onset"))
}

#[test]
fn faults_on_the_vehicle_makers_schemes_are_detected_over_vcan() {
    let test = "faults_on_the_vehicle_makers_schemes_are_detected_over_vcan";
    let Some(ifaces) = two_ifaces(test) else {
        return;
    };
    let (net, map) = network();
    let scenario = [
        "--scenario",
        "step-steer",
        "--fault",
        "crc:SAS11@2+0.3",
        "--fault",
        "counter-freeze:WHL_SPD11@3+0.3",
        "--fault",
        "value:ESP12.YAW_RATE_STAT=1@4+0.3",
    ];
    let r = run(test, &ifaces, &scenario, 5.0);
    assert!(
        r.sim_err.contains("frames dropped 0, altered"),
        "{}",
        r.sim_err
    );
    let [chassis, powertrain] = &r.logs;
    let scheme = |name: &str| {
        let m = net.message_by_name(name).unwrap();
        (&net.messages[m], *map.e2e(m).unwrap())
    };
    let (sas, sas_e2e) = scheme("SAS11");
    let crc_t0 = onset(&net, chassis, "SAS11", |d| sas_e2e.verify(sas, d).is_err());
    let (whl, whl_e2e) = scheme("WHL_SPD11");
    let mut prev = None;
    let freeze_t0 = onset(&net, chassis, "WHL_SPD11", |d| {
        let c = whl_e2e.verify(whl, d).ok().flatten();
        let frozen = c.is_some() && c == prev;
        prev = c;
        frozen
    });
    let esp = &net.messages[net.message_by_name("ESP12").unwrap()];
    let stat = esp.signal_index("YAW_RATE_STAT").unwrap();
    let stale_t0 = onset(&net, chassis, "ESP12", |d| esp.raw(d, stat) == Some(1));
    let mut own = OwnFrames::new(&net, &map);
    let crc = detection_us(&mut own, powertrain, crc_t0, status::FAULT_CRC);
    let counter = detection_us(&mut own, powertrain, freeze_t0, status::FAULT_COUNTER);
    let stale = detection_us(&mut own, powertrain, stale_t0, status::FAULT_INPUT_STALE);
    eprintln!(
        "over vcan, first altered chassis frame to FAULTS on the powertrain bus: corrupt XOR \
         checksum {crc} us, frozen split counter {counter} us, qualifier invalid {stale} us"
    );
    for (what, us) in [("crc", crc), ("counter", counter), ("qualifier", stale)] {
        assert!(us <= 60_000, "{what}: detected after {us} us");
    }
}
