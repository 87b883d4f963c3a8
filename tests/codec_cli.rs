//! `tvgw decode` and `tvgw dbc` as a user runs them: files and stdin, the DBC flag, malformed
//! lines reported with their line number and skipped.

use std::io::Write;
use std::process::{Command, Output, Stdio};

use serde_json::Value;
use tvgw::can::candump::Record;
use tvgw::can::{e2e, CanFrame, Network};

fn tvgw() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tvgw"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// Run `tvgw ARGS...` with `input` on its stdin, to its end.
fn tvgw_with_stdin(args: &[&str], input: &str) -> Output {
    let mut child = tvgw()
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

/// A log with a protected WHEEL_SPEEDS frame, an unknown id, a malformed line, a remote frame.
fn log_text() -> String {
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("WHEEL_SPEEDS").unwrap()];
    let mut data = [0u8; 8];
    m.encode(&[12.34, 20.0, 0.0, 327.64, f64::NAN, f64::NAN], &mut data)
        .unwrap();
    e2e::protect(m, 7, &mut data).unwrap();
    let rec = Record {
        t_us: 1_436_509_052_249_713,
        iface: "vcan0".into(),
        frame: CanFrame::new(m.id, false, &data).unwrap(),
    };
    format!(
        "{rec}\n(1436509052.250000) vcan0 12345678#00\nnot a candump line\n(1436509052.260000) vcan0 0B0#R\n"
    )
}

/// The JSON lines of a `tvgw decode` run that succeeded.
fn json_lines(out: &Output) -> Vec<Value> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

fn check_output(stdout: &[u8]) {
    let lines: Vec<Value> = String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    assert_eq!(lines.len(), 3);
    let w = &lines[0];
    assert_eq!(w["t"].as_f64(), Some(1436509052.249713));
    assert_eq!(w["iface"], "vcan0");
    assert_eq!(w["id"], 176);
    assert_eq!(w["extended"], false);
    assert_eq!(w["name"], "WHEEL_SPEEDS");
    let fl = w["signals"]["WHEEL_SPEED_FL"].as_f64().unwrap();
    assert!(
        (fl - 12.32).abs() < 1e-9 || (fl - 12.36).abs() < 1e-9,
        "{fl}"
    );
    assert!((w["signals"]["WHEEL_SPEED_RR"].as_f64().unwrap() - 327.64).abs() < 1e-9);
    assert_eq!(w["signals"]["COUNTER"], 7);
    assert_eq!(w["e2e"], "ok");
    assert_eq!(lines[1]["name"], Value::Null);
    assert_eq!(lines[1]["extended"], true);
    assert_eq!(lines[1]["signals"].as_object().unwrap().len(), 0);
    assert_eq!(lines[2]["remote"], true);
}

#[test]
fn decode_a_log_file_with_an_explicit_dbc() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("drive.log");
    std::fs::write(&log, log_text()).unwrap();
    let out = tvgw()
        .args(["decode", "--dbc", "dbc/tvgw.dbc"])
        .arg(&log)
        .output()
        .unwrap();
    check_output(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3") && err.contains("drive.log"), "{err}");
    assert_eq!(
        out.status.code(),
        Some(1),
        "malformed lines make the exit status 1"
    );
}

#[test]
fn decode_stdin_with_the_embedded_dbc() {
    let out = tvgw_with_stdin(&["decode"], &log_text());
    check_output(&out.stdout);
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 3"));
}

#[test]
fn decode_with_another_dbc_and_clean_log() {
    // A multiplexed fixture: page 1 carries P1_PRESS and P1_BIG only.
    let log = "(10.000000) can0 401#0A1122334455667F\n(10.001000) can0 400#0900010000000000\n";
    let out = tvgw_with_stdin(
        &["decode", "--dbc", "tests/fixtures/multiplexed.dbc", "-"],
        log,
    );
    let lines = json_lines(&out);
    let s = lines[1]["signals"].as_object().unwrap();
    assert_eq!(lines[1]["name"], "SIMPLE_MUX");
    let keys: Vec<&str> = s.keys().map(String::as_str).collect();
    assert_eq!(keys, ["COMMON", "P1_BIG", "P1_PRESS", "PAGE"]); // serde_json sorts keys
    assert_eq!(s["P1_PRESS"].as_f64(), Some(128.0));
    let m = lines[0]["signals"].as_object().unwrap();
    assert_eq!(m["SEL"], 10);
    assert!(m.contains_key("S10") && !m.contains_key("S20"));
}

#[test]
fn bad_dbc_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    // A bad message: decode warns with file, message and signal, and goes on.
    let dbc = dir.path().join("broken.dbc");
    std::fs::write(
        &dbc,
        "VERSION \"\"\n\nBO_ 1 M: 8 A\n SG_ S : 60|8@1+ (1,0) [0|0] \"\" A\n",
    )
    .unwrap();
    let decode = |dbc: &std::path::Path| {
        let out = tvgw()
            .args(["decode", "--dbc"])
            .arg(dbc)
            .arg("/dev/null")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (out.status.code(), err)
    };
    let (code, err) = decode(&dbc);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("broken.dbc") && err.contains("message M") && err.contains("signal S"),
        "{err}"
    );
    // A file that is not a DBC at all is an error.
    let garbage = dir.path().join("garbage.dbc");
    std::fs::write(&garbage, "BO_ this is not a DBC\n").unwrap();
    let (code, err) = decode(&garbage);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("garbage.dbc"), "{err}");
}

#[test]
fn dbc_lists_messages_and_bus_load() {
    let out = tvgw()
        .args(["dbc", "--dbc", "dbc/tvgw.dbc"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in [
        "WHEEL_SPEEDS",
        "STEERING",
        "IMU",
        "TVGW_STATUS",
        "ROAD_FRICTION",
        "BRAKE_ECU",
    ] {
        assert!(text.contains(name), "{name}\n{text}");
    }
    assert!(text.contains("51.6 %"), "{text}");
    let out = tvgw()
        .args(["dbc", "--dbc", "tests/fixtures/long.dbc", "--signals"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("U64"));
}

#[test]
fn decode_and_dbc_skip_a_bad_message_with_a_warning_naming_it() {
    // overlap.dbc: message OVERLAP has two signals on the same bits; `run` refuses the file,
    // `decode` and `dbc` skip that message, say so, and keep the rest.
    let dbc = "tests/fixtures/invalid/overlap.dbc";
    let out = tvgw().args(["dbc", "--dbc", dbc]).output().unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning") && err.contains("message OVERLAP") && err.contains("skipped"),
        "{err}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("OVERLAP "));
    let out = tvgw_with_stdin(
        &["decode", "--dbc", dbc],
        "(1.000000) vcan0 100#0102030405060708\n",
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("message OVERLAP"));
    assert!(tvgw::config::load_dbc(Some(std::path::Path::new(dbc))).is_err());
}

#[test]
fn decode_can_fd_frames_with_long_names_and_cascaded_multiplexing() {
    let dbc = "tests/fixtures/fd_long_names.dbc";
    let net = tvgw::config::load_dbc(Some(std::path::Path::new(dbc))).unwrap();
    let m = &net.messages[net.message_by_name("FD_WIDE").unwrap()];
    let mut values = vec![0.0; m.signals.len()];
    let wheel = m
        .signal_index("WheelSpeedFrontLeftWithAVeryLongName")
        .unwrap();
    values[wheel] = 123.45;
    values[m.signal_index("LAST_BITS").unwrap()] = 17.0;
    let mut data = [0u8; 64];
    m.encode(&values, &mut data).unwrap();
    let fd = CanFrame::new_fd(m.id, false, &data, 1).unwrap();
    let rec = Record {
        t_us: 2_000_000,
        iface: "can1".into(),
        frame: fd,
    };
    let line = rec.to_string();
    assert!(line.contains("600##1"), "{line}");
    // FD_CASCADE: MUX_A = 2 selects A_2_MUX_B, which = 5 selects B_1.
    let c = &net.messages[net.message_by_name("FD_CASCADE").unwrap()];
    let mut cascade = [0u8; 24];
    c.write_raw(&mut cascade, c.signal_index("MUX_A").unwrap(), 2);
    c.write_raw(&mut cascade, c.signal_index("A_2_MUX_B").unwrap(), 5);
    c.write_raw(&mut cascade, c.signal_index("B_1").unwrap(), 0xABCD);
    let cascade = Record {
        t_us: 2_000_100,
        iface: "can1".into(),
        frame: CanFrame::new_fd(c.id, false, &cascade, 0).unwrap(),
    };
    let out = tvgw_with_stdin(&["decode", "--dbc", dbc], &format!("{line}\n{cascade}\n"));
    let lines = json_lines(&out);
    assert_eq!(lines[0]["name"], "FD_WIDE");
    assert_eq!(lines[0]["fd"], true);
    assert_eq!(lines[0]["fd_flags"], 1);
    assert_eq!(
        lines[0]["signals"]["WheelSpeedFrontLeftWithAVeryLongName"].as_f64(),
        Some(123.45)
    );
    assert_eq!(lines[0]["signals"]["LAST_BITS"], 17);
    let s = &lines[1]["signals"];
    assert_eq!(
        (s["MUX_A"].as_i64(), s["A_2_MUX_B"].as_i64()),
        (Some(2), Some(5))
    );
    assert_eq!(s["B_1"].as_u64(), Some(0xABCD));
    assert!(s.get("A_1").is_none() && s.get("B_0").is_none() && s.get("B_RANGE").is_none());
    // `tvgw dbc --signals` shows the FD format, the long names and the multiplexing tree.
    let out = tvgw()
        .args(["dbc", "--dbc", dbc, "--signals"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("FD_TWELVE_BYTES_EXTENDED_WITH_A_LONG_NAME"),
        "{text}"
    );
    assert!(text.contains("CHASSIS_CONTROLLER_NODE_LONG_NAME"), "{text}");
    assert!(text.contains("[M, m2-3 of MUX_A]"), "{text}");
    assert!(text.contains(" 64 FD "), "{text}");
}

#[test]
fn decode_checks_each_message_with_the_scheme_the_map_declares() {
    let (dbc, map_file) = (
        "tests/fixtures/oem_style.dbc",
        "tests/fixtures/oem_style.map.toml",
    );
    let net = tvgw::config::load_dbc(Some(std::path::Path::new(dbc))).unwrap();
    let map = tvgw::config::load_map(Some(std::path::Path::new(map_file)), &net, 0.35).unwrap();
    let line = |name: &str, corrupt: bool| {
        let i = net.message_by_name(name).unwrap();
        let m = &net.messages[i];
        let mut data = vec![0x5Au8; m.len];
        map.e2e(i).unwrap().protect(m, 5, &mut data).unwrap();
        if corrupt {
            data[2] ^= 1;
        }
        let rec = Record {
            t_us: 1_000_000,
            iface: "can1".into(),
            frame: CanFrame::new(m.id, false, &data).unwrap(),
        };
        rec.to_string()
    };
    let log = [
        line("WHL_SPD11", false),
        line("WHL_SPD11", true),
        line("EMS_DEMAND", false),
        line("ROAD_FRICTION", false),
    ]
    .join("\n");
    let e2e = |args: &[&str]| -> Vec<Value> {
        json_lines(&tvgw_with_stdin(args, &log))
            .into_iter()
            .map(|v| v["e2e"].clone())
            .collect()
    };
    let with_map = e2e(&["decode", "--dbc", dbc, "--map", map_file]);
    assert_eq!(with_map[0], "ok");
    assert!(
        with_map[1].as_str().unwrap().contains("CHECKSUM"),
        "{with_map:?}"
    );
    assert_eq!(with_map[2], "ok");
    assert_eq!(with_map[3], "none");
    // Without the map these messages have no scheme tvgw knows: no verdict.
    let without = e2e(&["decode", "--dbc", dbc]);
    assert!(without.iter().all(Value::is_null), "{without:?}");
}

#[test]
fn decode_over_several_buses_skips_a_bad_message_with_a_warning_naming_it() {
    // The production-style two-bus network with a message of overlapping signals added to the
    // chassis DBC: every command's load (the daemon's too) skips that message, remembers it on
    // its bus, and says so; `decode` decodes the rest on each bus.
    let d = tempfile::tempdir().unwrap();
    let oem = std::path::Path::new("dbc/examples/oem");
    for f in ["map.toml", "chassis.dbc", "powertrain.dbc"] {
        std::fs::copy(oem.join(f), d.path().join(f)).unwrap();
    }
    let chassis = d.path().join("chassis.dbc");
    let mut text = std::fs::read_to_string(&chassis).unwrap();
    text.push_str(
        "\nBO_ 1000 BROKEN_MSG: 8 ESC\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" TVGW\n SG_ B : 4|8@1+ (1,0) [0|255] \"\" TVGW\n",
    );
    std::fs::write(&chassis, text).unwrap();
    let map = d.path().join("map.toml");
    let (net, _, warnings) = tvgw::config::load_network(None, Some(&map), 0.35).unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(net.skipped.len(), 1, "{:?}", net.skipped);
    let chassis_bus = net.bus_by_name("chassis").unwrap();
    assert_eq!(
        (net.skipped[0].name.as_str(), net.skipped[0].bus),
        ("BROKEN_MSG", chassis_bus)
    );
    // The same name on the other bus is another message: it is found, not refused.
    assert!(net.message_named("powertrain.BROKEN_MSG").is_err());
    let e = net
        .message_named("chassis.BROKEN_MSG")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("cannot be used") && e.contains("shares bits"),
        "{e}"
    );
    let tq = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let input = format!(
        "(1.000000) can0 3E8#0102030405060708\n(1.001000) can1 {:03X}#0000000000000000\n",
        tq.id
    );
    let out = tvgw_with_stdin(&["decode", "--map", map.to_str().unwrap()], &input);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("warning") && err.contains("BROKEN_MSG") && err.contains("skipped"),
        "{err}"
    );
    assert!(err.contains("chassis.dbc"), "names the file: {err}");
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0]["name"].is_null(), "the skipped message is unknown");
    assert_eq!(lines[1]["name"], "MOTOR_TORQUE_REQ_FL");
}
