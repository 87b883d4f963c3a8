//! `tvgw simulate` end to end: the README's command with embedded defaults, the trace and
//! figure files, the user's steering profile and path, a DBC with a broken message, and
//! errors that name what is wrong.

mod cli_support;

use cli_support::tvgw;

#[test]
fn dlc_with_no_other_arguments_runs_on_embedded_defaults() {
    let (ok, out, err) = tvgw(&["simulate", "--scenario", "dlc"]);
    assert!(ok, "{err}");
    assert!(out.starts_with("dlc mpc-coupled: peak |beta|"), "{out}");
    assert!(
        out.contains("rho2_max") && out.contains("RMS yaw-rate error"),
        "{out}"
    );
    assert!(out.contains("lanes"), "{out}");
}

#[test]
fn compare_writes_one_trace_per_controller_and_a_figure() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("step.csv");
    let plot = dir.path().join("step.svg");
    let (ok, out, err) = tvgw(&[
        "simulate",
        "--scenario",
        "step-steer",
        "--duration-s",
        "2",
        "--compare",
        "--trace",
        trace.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // Every mode, the default (mpc-coupled) included.
    assert_eq!(out.lines().count(), 4, "{out}");
    assert!(out.contains("step-steer mpc-coupled: "), "{out}");
    for m in ["off", "nonpredictive", "mpc", "mpc-coupled"] {
        let text = std::fs::read_to_string(dir.path().join(format!("step-{m}.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        for c in [
            "t_s",
            "x_m",
            "y_m",
            "psi_rad",
            "vx_mps",
            "vy_mps",
            "yaw_rate_radps",
            "yaw_rate_ref_radps",
            "beta_rad",
            "ax_mps2",
            "ay_mps2",
            "steer_wheel_deg",
            "torque_fl_nm",
            "torque_fr_nm",
            "torque_rl_nm",
            "torque_rr_nm",
            "rho2_fl",
            "rho2_fr",
            "rho2_rl",
            "rho2_rr",
            "rho2_max",
        ] {
            assert!(header.contains(&c), "{m}: missing {c}");
        }
        // One row per 5 ms over 2 s, plus the row at t = 0.
        assert_eq!(lines.count(), 401, "{m}");
    }
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("Yaw rate"),
        "not the figure"
    );
}

#[test]
fn png_figures_too() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("dlc.png");
    let (ok, _, err) = tvgw(&[
        "simulate",
        "--scenario",
        "dlc",
        "--duration-s",
        "1",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let bytes = std::fs::read(&plot).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

#[test]
fn path_driver_follows_a_user_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("path.csv");
    std::fs::write(&path, "x_m,y_m\n0,0\n50,0\n110,3\n800,3\n").unwrap();
    let trace = dir.path().join("t.csv");
    let (ok, _, err) = tvgw(&[
        "simulate",
        "--scenario",
        "path",
        "--path",
        path.to_str().unwrap(),
        "--speed-kph",
        "60",
        "--duration-s",
        "12",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&trace).unwrap();
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // Columns 1 and 2: x_m, y_m. Well past the offset the car runs on the new line.
    assert!(last[1] > 150.0, "x {}", last[1]);
    assert!((last[2] - 3.0).abs() < 0.2, "y {}", last[2]);
}

#[test]
fn bad_inputs_name_what_is_wrong() {
    let (ok, _, err) = tvgw(&["simulate", "--scenario", "profile"]);
    assert!(!ok && err.contains("--steer-profile"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t_s,steer_wheel_deg\n0,0\n1,ten\n").unwrap();
    let (ok, _, err) = tvgw(&[
        "simulate",
        "--scenario",
        "profile",
        "--steer-profile",
        bad.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("bad.csv:3") && err.contains("`ten`"),
        "{err}"
    );
    let (ok, _, err) = tvgw(&["simulate", "--scenario", "dlc", "--mu", "7"]);
    assert!(!ok && err.contains("--mu"), "{err}");
    let (ok, _, err) = tvgw(&[
        "simulate",
        "--scenario",
        "dlc",
        "--plot",
        dir.path().join("x.gif").to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("gif"), "{err}");
    let (ok, _, err) = tvgw(&[
        "simulate",
        "--scenario",
        "dlc",
        "--vehicle",
        "/nonexistent.toml",
    ]);
    assert!(!ok && err.contains("nonexistent.toml"), "{err}");
}

/// The README's main job, exactly as written there: the passive car against every controller.
#[test]
fn the_readme_main_job_compares_the_passive_car_with_every_controller() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let command = readme
        .lines()
        .find_map(|l| l.trim().strip_prefix("cargo run --release -- "))
        .expect("the README gives the main job as `cargo run --release -- ...`");
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("dlc.svg");
    let args: Vec<String> = command
        .split_whitespace()
        .map(|a| {
            if a == "dlc.svg" {
                plot.to_str().unwrap().to_string()
            } else {
                a.to_string()
            }
        })
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, out, err) = tvgw(&args);
    assert!(ok, "{err}");
    let peak_beta = |mode: &str| -> f64 {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("dlc {mode}: ")))
            .unwrap_or_else(|| panic!("no line for {mode}: {out}"));
        let rest = line.split("peak |beta| ").nth(1).unwrap();
        rest.split(' ').next().unwrap().parse().unwrap()
    };
    assert_eq!(out.lines().count(), 4, "{out}");
    // What the README says of it: the passive car spins, the default holds its sideslip.
    assert!(peak_beta("off") > 30.0, "{out}");
    assert!(peak_beta("mpc-coupled") < 3.0, "{out}");
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("Body sideslip angle"),
        "not the figure"
    );
}

/// `tvgw simulate ... | head -1`: the reader goes after one line, and tvgw ends as the
/// shell's tools do, without a panic on stderr.
#[test]
fn a_reader_that_goes_early_ends_it_without_a_panic() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args([
            "simulate",
            "--scenario",
            "step-steer",
            "--duration-s",
            "1",
            "--compare",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The pipe's read end is closed here, with three lines still to write.
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(first.starts_with("step-steer off: "), "{first}");
    assert!(!err.contains("panicked"), "{err}");
}

/// A real car's DBC often has a broken message among hundreds the gateway never reads: every
/// command (the daemon's too) skips it with a warning naming it and runs; a map that binds a
/// broken message is refused, naming the binding and the fault.
#[test]
fn a_dbc_with_a_broken_message_runs_unless_the_map_binds_it() {
    let dir = tempfile::tempdir().unwrap();
    let dbc = std::fs::read_to_string("dbc/tvgw.dbc").unwrap();
    let broken = "BO_ 1500 BODY_STATUS: 8 BCM\n SG_ DOOR : 0|16@1+ (1,0) [0|0] \"\" XXX\n SG_ LAMP : 8|8@1+ (1,0) [0|0] \"\" XXX\n";
    let car = dir.path().join("car.dbc");
    std::fs::write(&car, format!("{dbc}\n{broken}")).unwrap();
    let car = car.to_str().unwrap();
    let (ok, out, err) = tvgw(&["simulate", "--scenario", "step-steer", "--dbc", car]);
    assert!(ok, "{err}");
    assert!(out.contains("step-steer mpc-coupled"), "{out}");
    assert!(
        err.contains("tvgw simulate: warning")
            && err.contains("car.dbc")
            && err.contains("BODY_STATUS")
            && err.contains("message skipped"),
        "{err}"
    );
    // The daemon loads it the same way: it gets as far as the CAN interface.
    let (ok, _, err) = tvgw(&["run", "--iface", "tvgwnone0", "--dbc", car]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("BODY_STATUS") && err.contains("message skipped"),
        "{err}"
    );
    assert!(
        err.contains("tvgwnone0") && !err.contains("error: car.dbc"),
        "{err}"
    );
    // The wheel speeds' message broken: refused, naming the map's key and the DBC's fault.
    let bad = dir.path().join("bad.dbc");
    let overlap = dbc.replace("WHEEL_SPEED_FR : 13|13@1+", "WHEEL_SPEED_FR : 12|13@1+");
    assert_ne!(overlap, dbc);
    std::fs::write(&bad, overlap).unwrap();
    let bad = bad.to_str().unwrap();
    for cmd in [
        &["simulate", "--scenario", "step-steer", "--dbc", bad][..],
        &["run", "--iface", "tvgwnone0", "--dbc", bad][..],
    ] {
        let (ok, _, err) = tvgw(cmd);
        assert!(!ok, "{err}");
        assert!(
            err.contains("[inputs] wheel_speed_fl")
                && err.contains("WHEEL_SPEEDS cannot be used")
                && err.contains("bad.dbc")
                && err.contains("shares bits"),
            "{cmd:?}: {err}"
        );
    }
}
