//! `tvgw sweep` and `--preset` from the command line: a tiny study writes its CSV, table and
//! figure; `--preset paper` runs the paper's mpc with Table 4.

mod cli_support;

use cli_support::tvgw;

#[test]
fn a_small_sweep_writes_csv_table_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("t.csv");
    let svg = dir.path().join("t.svg");
    let md = dir.path().join("t.md");
    let (ok, out, err) = tvgw(&[
        "sweep",
        "--quick",
        "--speed-min-kph",
        "50",
        "--speed-max-kph",
        "50",
        "--mu",
        "0.75",
        "--preview-s",
        "0.7",
        "--jobs",
        "2",
        "--out",
        csv.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
        "--table",
        md.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("| off |") && out.contains("best mpc-coupled"),
        "{out}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with("controller,yaw_gain,"), "{}", lines[0]);
    // off, nonpredictive, mpc, mpc-coupled at its defaults and at Table 4: a lane change
    // and a step steer each.
    assert_eq!(lines.len(), 1 + 5 * 2, "{text}");
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("mpc-coupled,80000,0,1,12,10,dlc,50,0.75,0.7,1,1,")),
        "{text}"
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    assert!(std::fs::read_to_string(&md).unwrap().contains("t90 / off"));
}

#[test]
fn sweep_rejects_bad_ranges_before_running() {
    let (ok, _, err) = tvgw(&["sweep", "--speed-step-kph", "0"]);
    assert!(!ok && err.contains("--speed-step-kph"), "{err}");
    let (ok, _, err) = tvgw(&["sweep", "--mu", "3"]);
    assert!(!ok && err.contains("--mu"), "{err}");
    let (ok, _, err) = tvgw(&["sweep", "--plot", "x.pdf"]);
    assert!(!ok && err.contains("unknown figure format"), "{err}");
}

#[test]
fn preset_paper_runs_the_papers_mpc_and_the_default_is_mpc_coupled() {
    let (ok, out, err) = tvgw(&["simulate", "--scenario", "step-steer", "--preset", "paper"]);
    assert!(ok, "{err}");
    assert!(out.starts_with("step-steer mpc: "), "{out}");
    // Table 4's P: the paper's slow rise (t90 about 0.97 s, docs/paper-reproduced.md).
    assert!(out.contains("t90 0.9"), "{out}");
    let (ok, out, err) = tvgw(&["simulate", "--scenario", "step-steer"]);
    assert!(ok, "{err}");
    assert!(out.starts_with("step-steer mpc-coupled: "), "{out}");
    assert!(out.contains("t90 0.1"), "{out}");
}
