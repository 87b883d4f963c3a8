//! `tvgw sweep`, `tvgw suite` and `--preset` from the command line: bad arguments are refused
//! before any simulation (a whole catalogue is too slow for a debug test; the catalogue's
//! numbers are checked in tests/standard_catalogue.rs); `--preset paper` runs the paper's mpc
//! with Table 4.

mod cli_support;

use cli_support::tvgw;

#[test]
fn sweep_and_suite_reject_bad_arguments_before_running() {
    // A figure format that cannot be written is an error before minutes of simulation.
    for cmd in ["sweep", "suite"] {
        let (ok, _, err) = tvgw(&[cmd, "--plot", "x.pdf"]);
        assert!(!ok && err.contains("unknown figure format"), "{cmd}: {err}");
    }
    let (ok, _, err) = tvgw(&["suite", "--controllers", "mpc,fast"]);
    assert!(!ok && err.contains("fast"), "{err}");
    let (ok, _, err) = tvgw(&["sweep", "--config", "no-such-file.toml"]);
    assert!(!ok && err.contains("no-such-file.toml"), "{err}");
    // The noise seed is a number (the seed vehicles take the next two).
    for cmd in ["sweep", "suite"] {
        let (ok, _, err) = tvgw(&[cmd, "--seed", "seven"]);
        assert!(!ok && err.contains("--seed"), "{cmd}: {err}");
    }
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
    // Against r_d, faster than the paper's 0.9 s (0.28 s with the stability envelope).
    assert!(out.contains("t90 0.2") || out.contains("t90 0.1"), "{out}");
}
