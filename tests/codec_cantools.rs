//! Differential test of the DBC codec against cantools (an independent Python implementation).
//!
//! For `dbc/tvgw.dbc` and the fixtures in `tests/fixtures/` (Motorola, signed, float, signals
//! over 32 bits, simple and extended multiplexing, extended identifiers, short messages, a
//! Vector-style file with attributes, value tables and signal groups):
//! * thousands of random payloads, and frames encoded by tvgw from random values, are decoded
//!   by both; every signal agrees (exactly for integers, relative difference < 1e-9 else), and
//!   both agree on which multiplexed signals a frame carries;
//! * frames encoded by cantools from random values decode in tvgw to those values;
//! * each DBC loads in cantools' strict mode without a warning.
//!
//! cantools runs once per DBC (`tests/cantools/diff.py`, JSON over stdin/stdout). Without
//! python3 + cantools the test fails when `CI` is set and is skipped loudly otherwise.

mod cantools_support;

use std::path::{Path, PathBuf};

use cantools_support::{cantools, compare_frame, root, sample, unhex};
use serde_json::{json, Value};
use tvgw::can::Network;

/// Frames per message: random payloads, tvgw-encoded and cantools-encoded ones.
const SIZES: cantools_support::Sizes = cantools_support::Sizes {
    payloads: 600,
    tvgw_encoded: 150,
    cantools_encoded: 200,
};

/// The `.dbc` files in `dir` (relative to the crate root), sorted by name.
fn dbc_files(dir: &str) -> Vec<PathBuf> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "dbc"))
        .collect();
    names.sort();
    names
}

fn cantools_available() -> bool {
    cantools_support::cantools_available("codec_cantools")
}

#[derive(Default, Debug)]
struct Tally {
    frames: usize,
    signals: usize,
    cantools_rejected: usize,
    cantools_encoded: usize,
}

fn run_dbc(path: &Path, seed: u64) -> Tally {
    let text = std::fs::read_to_string(path).unwrap();
    let net = Network::parse(&text, &path.display().to_string()).unwrap();
    let (frames, request) = sample(&net, path, seed, true, SIZES);
    let reply = cantools(&request, path);
    let warnings = reply["warnings"].as_array().unwrap();
    assert!(
        warnings.is_empty(),
        "{}: cantools warns: {warnings:?}",
        path.display()
    );

    let mut tally = Tally::default();
    let decoded = reply["decoded"].as_array().unwrap();
    assert_eq!(decoded.len(), frames.len());
    for ((m, data), d) in frames.iter().zip(decoded) {
        let what = format!("{} payload", path.display());
        match d.get("signals").and_then(Value::as_object) {
            Some(sig) => {
                tally.signals +=
                    compare_frame(m, data, sig).unwrap_or_else(|e| panic!("{what}: {e}"));
                tally.frames += 1;
            }
            None => {
                // cantools refuses frames whose multiplexor selects nothing; tvgw then decodes
                // the plain signals and marks every multiplexed one absent.
                let err = d["error"].as_str().unwrap_or("");
                assert!(
                    err.contains("multiplexer"),
                    "{what}: {}: cantools: {err}",
                    m.name
                );
                let mut out = vec![0.0; m.signals.len()];
                m.decode(data, &mut out).unwrap();
                tally.cantools_rejected += 1;
            }
        }
    }
    for e in reply["encoded"].as_array().unwrap() {
        let m = &net.messages[net.message_by_name(e["msg"].as_str().unwrap()).unwrap()];
        let data = unhex(e["data"].as_str().unwrap());
        let values = e["values"].as_object().unwrap();
        tally.signals += compare_frame(m, &data, values)
            .unwrap_or_else(|e| panic!("{} cantools-encoded: {e}", path.display()));
        tally.cantools_encoded += 1;
    }
    let total = tally.frames + tally.cantools_rejected;
    assert!(
        tally.cantools_rejected * 5 < total.max(1),
        "{}: too many frames rejected: {tally:?}",
        path.display()
    );
    eprintln!(
        "{}: cantools {}: {} frames agree on {} signal values ({} cantools-encoded); {} frames with an unselected multiplexor",
        path.display(),
        reply["cantools"].as_str().unwrap_or("?"),
        tally.frames + tally.cantools_encoded,
        tally.signals,
        tally.cantools_encoded,
        tally.cantools_rejected
    );
    tally
}

#[test]
fn tvgw_dbc_agrees_with_cantools() {
    if !cantools_available() {
        return;
    }
    let t = run_dbc(&root().join("dbc/tvgw.dbc"), 1);
    assert!(t.frames >= 14 * SIZES.payloads);
}

#[test]
fn fixtures_agree_with_cantools() {
    if !cantools_available() {
        return;
    }
    let names = dbc_files("tests/fixtures");
    assert!(names.len() >= 4, "{names:?}");
    for (k, p) in names.iter().enumerate() {
        let t = run_dbc(p, 100 + k as u64);
        assert!(t.frames > 1000, "{}: {t:?}", p.display());
    }
}

#[test]
fn broken_dbcs_are_rejected_by_both() {
    if !cantools_available() {
        return;
    }
    let names = dbc_files("tests/fixtures/invalid");
    assert!(names.len() >= 4, "{names:?}");
    for p in &names {
        let file = p.display().to_string();
        let ours = tvgw::config::load_dbc(Some(p))
            .expect_err(&file)
            .to_string();
        assert!(
            ours.contains(&file) && ours.contains("message ") && ours.contains("signal "),
            "{ours}"
        );
        let theirs = cantools(&json!({"dbc": p, "load_only": true}), p);
        assert_eq!(
            theirs["loaded"], false,
            "{file}: cantools loads it, tvgw says: {ours}"
        );
        eprintln!("{file}: tvgw: {ours}; cantools: {}", theirs["error"]);
    }
}
