//! Configuration errors (`tvgw run`): a bad TOML, DBC or map makes the daemon refuse to start
//! with a message naming the file and the line, key or field, before it opens any socket.
//! The interface named here does not exist, so a run that got as far as the socket would fail
//! with a message about the interface instead; the control case shows that it does.

use std::path::{Path, PathBuf};
use std::process::Command;

const IFACE: &str = "tvgwnone0";

fn tvgw_run(extra: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args(["run", "--iface", IFACE, "--duration-s", "0.1"])
        .args(extra)
        .env("RUST_LOG", "error")
        .output()
        .expect("run tvgw");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

/// Refused, naming the file and each of `needles`, and not the interface.
fn assert_refused(extra: &[&str], file: &Path, needles: &[&str]) {
    let (code, err) = tvgw_run(extra);
    assert_ne!(code, 0, "must refuse: {err}");
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(err.contains(name.as_ref()), "names the file {name}: {err}");
    for n in needles {
        assert!(err.contains(n), "names `{n}`: {err}");
    }
    assert!(!err.contains(IFACE), "refused before the socket: {err}");
}

#[test]
fn valid_files_get_as_far_as_the_socket() {
    // The control case: the embedded files are fine, the interface is not.
    let (code, err) = tvgw_run(&[]);
    assert_ne!(code, 0);
    assert!(
        err.contains(IFACE),
        "the error is about the interface: {err}"
    );
}

#[test]
fn bad_toml() {
    let d = tempfile::tempdir().unwrap();
    let cases: [(&str, &[&str]); 4] = [
        // Syntax error on line 3.
        (
            "[vehicle]\nmass_kg = 2270.0\ntrack_m = = 1.6\n",
            &["line 3"],
        ),
        // Unknown field in [safety].
        (
            "[safety]\nstale_periods = 3.0\n",
            &["stale_periods", "line 2"],
        ),
        // A value out of range names the field.
        (
            "[safety]\nmax_torque_nm = -5.0\n",
            &["safety.max_torque_nm"],
        ),
        // A wrong type.
        (
            "[safety]\nrecovery_frames = \"five\"\n",
            &["recovery_frames", "line 2"],
        ),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let p = write(d.path(), &format!("bad{i}.toml"), text);
        assert_refused(&["--config", p.to_str().unwrap()], &p, needles);
        // Said once, not once per layer of the error chain.
        let (_, err) = tvgw_run(&["--config", p.to_str().unwrap()]);
        for marker in ["TOML parse error", "must be a finite", "invalid type"] {
            assert!(err.matches(marker).count() <= 1, "{err}");
        }
    }
}

#[test]
fn bad_dbc() {
    let d = tempfile::tempdir().unwrap();
    let good = tvgw::can::dbc::EMBEDDED_DBC;
    // A syntax error: a signal line with its bit layout torn.
    let broken = good.replacen(
        " SG_ YAW_RATE : 7|16@0- (0.01,0)",
        " SG_ YAW_RATE : 7|16@0- (0.01,,0)",
        1,
    );
    assert_ne!(broken, good);
    let p = write(d.path(), "broken.dbc", &broken);
    assert_refused(&["--dbc", p.to_str().unwrap()], &p, &[]);
    // A signal that does not fit its message names message and signal.
    let overflow = good.replacen(
        " SG_ BRAKE_PRESSED : 16|1@1+",
        " SG_ BRAKE_PRESSED : 63|9@1+",
        1,
    );
    assert_ne!(overflow, good);
    let p = write(d.path(), "overflow.dbc", &overflow);
    assert_refused(
        &["--dbc", p.to_str().unwrap()],
        &p,
        &["DRIVER_DEMAND", "BRAKE_PRESSED"],
    );
    // A message without its CHECKSUM, and no other scheme declared in the map: refused.
    let unprotected = good.replacen(
        " SG_ CHECKSUM : 63|8@0+ (1,0) [0|255] \"\" TVGW\n\nBO_ 192",
        "\nBO_ 192",
        1,
    );
    assert_ne!(unprotected, good);
    let p = write(d.path(), "unprotected.dbc", &unprotected);
    assert_refused(&["--dbc", p.to_str().unwrap()], &p, &["IMU", "CHECKSUM"]);
    // The IMU as a CAN FD frame: `run` opens a CAN FD socket on that bus and gets as far as
    // the interface (it once refused such a network at start).
    let fd = good
        .replacen(
            "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;",
            "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\nBA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";",
            1,
        )
        + "\nBA_ \"VFrameFormat\" BO_ 178 14;\n";
    let p = write(d.path(), "fd_imu.dbc", &fd);
    let (code, err) = tvgw_run(&["--dbc", p.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(
        err.contains(IFACE),
        "the error is about the interface: {err}"
    );
    assert!(!err.contains("classic CAN sockets only"), "{err}");
    // A file that does not exist.
    let missing = d.path().join("missing.dbc");
    assert_refused(&["--dbc", missing.to_str().unwrap()], &missing, &[]);
}

#[test]
fn bad_map() {
    let d = tempfile::tempdir().unwrap();
    let good = tvgw::can::map::EMBEDDED_MAP;
    let cases: [(&str, String, &[&str]); 4] = [
        (
            "unknown_signal",
            good.replacen("signal = \"YAW_RATE\"", "signal = \"YAW_RATE_X\"", 1),
            &["yaw_rate", "YAW_RATE_X"],
        ),
        (
            "unknown_key",
            good.replacen("yaw_rate =", "yaw_rat =", 1),
            &["yaw_rat"],
        ),
        (
            "missing_key",
            good.replacen(
                "lat_accel = { message = \"IMU\", signal = \"LAT_ACCEL\" }\n",
                "",
                1,
            ),
            &["lat_accel"],
        ),
        (
            "syntax",
            good.replacen("[outputs]", "[outputs", 1),
            &["line"],
        ),
    ];
    for (name, text, needles) in cases {
        assert_ne!(text, good, "{name}: edit applied");
        let p = write(d.path(), &format!("{name}.map.toml"), &text);
        assert_refused(&["--map", p.to_str().unwrap()], &p, needles);
    }
}
