//! CAN FD on the daemon's and the simulated vehicle's sockets: the embedded network with the
//! IMU as a 16-byte CAN FD input and TVGW_STATUS as a 12-byte CAN FD output (the DBC's
//! `VFrameFormat` says so), the closed loop of `tvgw run` and `tvgw sim-ecu` over one vcan
//! interface (MTU 72, as the harness makes them), a `candump -L` listening.
//!
//! Checked: the IMU and the status go over the bus as CAN FD frames of their DBC length
//! (candump's `##` lines); the gateway decodes the FD IMU (it goes ACTIVE and stays free of
//! faults: an IMU that never arrived would be INPUT_STALE from the first cycles, a bad one CRC
//! or RANGE); every status frame decodes with a valid E2E, by the library and by `tvgw
//! decode`; the classic frames stay classic; the daemon's timing is within the limits every
//! vcan test asserts.

mod vcan_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use tvgw::can::candump::Record;
use tvgw::can::status;
use vcan_support::timing::{self, DaemonTiming};
use vcan_support::{candump, read_log, tvgw, Proc};

const IMU_LEN: usize = 16;
const STATUS_LEN: usize = 12;

/// The embedded DBC with the IMU (178) and TVGW_STATUS (224) as CAN FD messages of
/// [`IMU_LEN`] and [`STATUS_LEN`] bytes, written to `dir`.
fn fd_dbc(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/tvgw.dbc"))
        .unwrap();
    let def = "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;";
    let formats = "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";";
    let fd = text
        .replacen(def, &format!("{def}\n{formats}"), 1)
        .replacen(
            "BO_ 178 IMU: 8 IMU",
            &format!("BO_ 178 IMU: {IMU_LEN} IMU"),
            1,
        )
        .replacen(
            "BO_ 224 TVGW_STATUS: 8 TVGW",
            &format!("BO_ 224 TVGW_STATUS: {STATUS_LEN} TVGW"),
            1,
        )
        + "\nBA_ \"VFrameFormat\" BO_ 178 14;\nBA_ \"VFrameFormat\" BO_ 224 14;\n";
    assert_ne!(fd, text);
    let p = dir.join("fd.dbc");
    std::fs::write(&p, fd).unwrap();
    p
}

/// The interface's MTU: 72 carries CAN FD, 16 classic CAN only.
fn mtu(iface: &str) -> u32 {
    std::fs::read_to_string(format!("/sys/class/net/{iface}/mtu"))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn fd_input_and_output_in_a_closed_loop() {
    let test = "fd_input_and_output_in_a_closed_loop";
    let iface = vcan_iface!(test);
    assert_eq!(
        mtu(&iface),
        72,
        "{iface} must carry CAN FD: the harness sets `ip link set {iface} mtu 72`"
    );
    let dir = vcan_support::run_dir(test);
    let dbc = fd_dbc(dir.path());
    let net = tvgw::config::load_dbc(Some(&dbc)).unwrap();
    let (imu, st) = (
        &net.messages[net.message_by_name("IMU").unwrap()],
        &net.messages[net.message_by_name("TVGW_STATUS").unwrap()],
    );
    assert!(imu.fd && st.fd && imu.len == IMU_LEN && st.len == STATUS_LEN);

    let (mut cd, cd_path) = candump(&iface, dir.path());
    let mut gw = Proc::spawn(
        "run",
        dir.path(),
        vcan_support::gateway(&iface, dir.path()).args(["--dbc", dbc.to_str().unwrap()]),
    );
    let mut sim = Proc::spawn(
        "sim-ecu",
        dir.path(),
        vcan_support::equipment(&mut Command::new(tvgw()))
            .args(["sim-ecu", "--iface", &iface, "--dbc", dbc.to_str().unwrap()])
            .args([
                "--scenario",
                "step-steer",
                "--duration-s",
                "4",
                "--wait-s",
                "20",
            ]),
    );
    let st_sim = sim.wait(Duration::from_secs(120));
    let sim_err = std::fs::read_to_string(dir.path().join("sim-ecu.err")).unwrap();
    assert!(st_sim.success(), "sim-ecu failed: {st_sim}\n{sim_err}");
    assert!(!sim_err.contains("without a gateway"), "{sim_err}");
    gw.signal(libc::SIGINT);
    let st_gw = gw.wait(Duration::from_secs(20));
    let gw_err = std::fs::read_to_string(dir.path().join("run.err")).unwrap();
    assert!(st_gw.success(), "tvgw run failed: {st_gw}\n{gw_err}");
    assert!(gw_err.contains("CAN FD socket"), "{gw_err}");
    std::thread::sleep(Duration::from_millis(300));
    cd.signal(libc::SIGINT);
    cd.wait(Duration::from_secs(10));
    let log = read_log(&cd_path);

    // On the bus: the two FD messages as CAN FD frames of their length, the rest classic.
    let of = |id: u32| -> Vec<&Record> { log.iter().filter(|r| r.frame.raw_id() == id).collect() };
    let (imus, statuses) = (of(imu.id), of(st.id));
    assert!(imus.len() > 200, "{} IMU frames", imus.len());
    assert!(statuses.len() > 200, "{} status frames", statuses.len());
    for r in imus.iter().chain(&statuses) {
        assert!(r.frame.is_fd(), "{:?}", r.frame);
    }
    assert!(imus.iter().all(|r| r.frame.data().len() == IMU_LEN));
    assert!(statuses.iter().all(|r| r.frame.data().len() == STATUS_LEN));
    let classic = log
        .iter()
        .filter(|r| ![imu.id, st.id].contains(&r.frame.raw_id()))
        .count();
    assert!(classic > 1000, "{classic} classic frames");
    assert!(log
        .iter()
        .filter(|r| ![imu.id, st.id].contains(&r.frame.raw_id()))
        .all(|r| !r.frame.is_fd() && r.frame.data().len() <= 8));

    // The gateway read the FD IMU: ACTIVE, no faults, from early on to the controlled stop.
    let mut values = vec![0.0; st.signals.len()];
    let sig = |name: &str| st.signals.iter().position(|s| s.name == name).unwrap();
    let (state, faults) = (sig("STATE"), sig("FAULTS"));
    let decoded: Vec<(u8, u32)> = statuses
        .iter()
        .map(|r| {
            st.decode(r.frame.data(), &mut values).unwrap();
            (values[state] as u8, values[faults] as u32)
        })
        .collect();
    let first_active = decoded
        .iter()
        .position(|&(s, _)| s == status::STATE_ACTIVE)
        .expect("the gateway never went ACTIVE: the FD IMU was not read");
    let active = &decoded[first_active..];
    let clean = active
        .iter()
        .take_while(|&&(s, f)| s == status::STATE_ACTIVE && f == 0)
        .count();
    assert!(
        clean > 400,
        "ACTIVE and fault-free for only {clean} cycles, then {:?}",
        active.get(clean)
    );

    // `tvgw decode` of the capture: every status frame a CAN FD frame with a valid E2E.
    let out = Command::new(tvgw())
        .args([
            "decode",
            "--dbc",
            dbc.to_str().unwrap(),
            cd_path.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let st_lines: Vec<&serde_json::Value> = lines
        .iter()
        .filter(|v| v["name"] == "TVGW_STATUS")
        .collect();
    assert_eq!(st_lines.len(), statuses.len());
    assert!(
        st_lines.iter().all(|v| v["fd"] == true && v["e2e"] == "ok"),
        "{:?}",
        st_lines
            .iter()
            .find(|v| v["fd"] != true || v["e2e"] != "ok")
    );
    let imu_ok = lines
        .iter()
        .filter(|v| v["name"] == "IMU" && v["fd"] == true && v["e2e"] == "ok")
        .count();
    assert_eq!(
        imu_ok,
        imus.len(),
        "every IMU frame an FD frame with a valid E2E"
    );

    // The timing every vcan run is held to.
    let summary: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(dir.path().join("run.out"))
            .unwrap()
            .trim(),
    )
    .unwrap();
    assert_eq!(summary["counters"]["tx_errors"], 0, "{summary}");
    let daemon = DaemonTiming::from_summary(&summary);
    let own = timing::own_streams(&net, &log);
    timing::print(test, &daemon, timing::worst(&own));
    daemon.assert_limits(test);
    timing::assert_streams(test, &own);
}
