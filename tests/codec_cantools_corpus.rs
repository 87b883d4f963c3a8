//! Differential test of the DBC codec over cantools' own DBC test corpus (`tests/files/dbc` of
//! the cantools source distribution of the installed version).
//!
//! `tools/test-all` fetches that sdist once from PyPI into a cache outside the tree and points
//! `TVGW_CANTOOLS_CORPUS` at its `tests/files/dbc`; without the variable the test looks in
//! `${XDG_CACHE_HOME:-$HOME/.cache}/tvgw/cantools-VERSION/tests/files/dbc`. Without the
//! corpus it fails when `CI` is set and is skipped loudly otherwise.
//!
//! For every file cantools loads (its lenient, non-strict load), tvgw loads it leniently too
//! (a message it cannot compile is skipped with a warning naming it) and both decode random
//! payloads, frames tvgw encodes from random values and frames cantools encodes from random
//! values: every signal of every message tvgw keeps must agree (integers exactly, others to a
//! relative 1e-9), and so must the messages' names, identifiers, lengths, FD flags and signal
//! names. A file is identical when all of that holds; files where tvgw skipped messages are
//! listed with the warning. The test fails on any file that differs.

mod cantools_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use cantools_support::{cantools, compare_frame, sample, skip_or_fail, unhex};
use serde_json::{json, Value};
use tvgw::can::Network;

/// Frames per message: random payloads, tvgw-encoded and cantools-encoded ones.
const SIZES: cantools_support::Sizes = cantools_support::Sizes {
    payloads: 120,
    tvgw_encoded: 40,
    cantools_encoded: 40,
};

fn cantools_version() -> Option<String> {
    let out = Command::new("python3")
        .args(["-c", "import cantools; print(cantools.__version__)"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The corpus directory, if it is there.
fn corpus_dir(version: &str) -> Option<PathBuf> {
    let dir = match std::env::var_os("TVGW_CANTOOLS_CORPUS") {
        Some(d) => PathBuf::from(d),
        None => {
            let cache = std::env::var_os("XDG_CACHE_HOME")
                .map(PathBuf::from)
                .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
            cache
                .join("tvgw")
                .join(format!("cantools-{version}"))
                .join("tests/files/dbc")
        }
    };
    dir.is_dir().then_some(dir)
}

/// `.dbc` files of the corpus (any case of the extension), sorted by name.
fn corpus_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("dbc")))
        .collect();
    v.sort();
    v
}

/// What comparing one file found.
#[derive(Debug, Default)]
struct FileResult {
    cantools_loads: bool,
    /// tvgw's load error, when it refused the whole file.
    tvgw_error: Option<String>,
    /// Warnings of tvgw's lenient load, and whether each skipped its message.
    warnings: Vec<(String, bool)>,
    /// Differences, at most a few per message.
    differences: Vec<String>,
    frames: usize,
    values: usize,
}

fn load_tvgw(path: &Path) -> Result<(Network, Vec<(String, bool)>), String> {
    tvgw::config::load_dbc_lenient(path)
        .map(|(n, w)| (n, w.iter().map(|e| (e.to_string(), e.skipped)).collect()))
        .map_err(|e| e.to_string())
}

/// Messages' metadata: names, identifiers, lengths, FD, signal names.
fn compare_messages(net: &Network, warnings: &[(String, bool)], theirs: &[Value]) -> Vec<String> {
    let mut differences = Vec::new();
    for t in theirs {
        let name = t["name"].as_str().unwrap_or("?");
        let Some(i) = net.message_by_name(name) else {
            let skipped = warnings
                .iter()
                .any(|(w, skipped)| *skipped && w.contains(&format!("message {name}:")));
            if !skipped {
                differences.push(format!(
                    "{name}: cantools has it, tvgw neither has nor skipped it"
                ));
            }
            continue;
        };
        let m = &net.messages[i];
        let same = t["id"].as_u64() == Some(u64::from(m.id))
            && t["extended"].as_bool() == Some(m.extended)
            && t["length"].as_u64() == Some(m.len as u64)
            && t["fd"].as_bool() == Some(m.fd);
        if !same {
            differences.push(format!(
                "{name}: cantools id {} extended {} length {} fd {}, tvgw 0x{:X} {} {} {}",
                t["id"], t["extended"], t["length"], t["fd"], m.id, m.extended, m.len, m.fd
            ));
        }
        // The order differs (cantools sorts by start bit); the names must not.
        let mut their_signals: Vec<&str> = t["signals"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let mut ours: Vec<&str> = m.signals.iter().map(|s| s.name.as_str()).collect();
        their_signals.sort_unstable();
        ours.sort_unstable();
        if their_signals != ours {
            differences.push(format!(
                "{name}: signals differ: cantools {their_signals:?}, tvgw {ours:?}"
            ));
        }
    }
    differences
}

fn run_file(path: &Path, seed: u64) -> FileResult {
    let mut r = FileResult::default();
    let (net, warnings) = match load_tvgw(path) {
        Ok(x) => x,
        Err(e) => {
            let reply = cantools(
                &json!({"dbc": path, "load_only": true, "strict": false}),
                path,
            );
            r.cantools_loads = reply["loaded"] == true;
            r.tvgw_error = Some(e);
            return r;
        }
    };
    r.warnings = warnings;
    let (frames, request) = sample(&net, path, seed, false, SIZES);
    let reply = cantools(&request, path);
    r.cantools_loads = reply["loaded"] == true;
    if !r.cantools_loads {
        return r;
    }
    r.differences = compare_messages(&net, &r.warnings, reply["messages"].as_array().unwrap());
    let mut rejected = 0;
    let decoded = reply["decoded"].as_array().unwrap();
    for ((m, data), d) in frames.iter().zip(decoded) {
        match d.get("signals").and_then(Value::as_object) {
            Some(sig) => match compare_frame(m, data, sig) {
                Ok(n) => {
                    r.values += n;
                    r.frames += 1;
                }
                Err(e) => r.differences.push(e),
            },
            None => {
                let err = d["error"].as_str().unwrap_or("");
                if err.contains("multiplexer") {
                    rejected += 1;
                } else {
                    r.differences
                        .push(format!("{}: cantools cannot decode: {err}", m.name));
                }
            }
        }
    }
    if rejected * 5 > frames.len().max(1) {
        r.differences.push(format!(
            "{rejected} of {} frames select no multiplexed branch in cantools",
            frames.len()
        ));
    }
    for e in reply["encoded"].as_array().unwrap() {
        let name = e["msg"].as_str().unwrap();
        let Some(i) = net.message_by_name(name) else {
            continue; // skipped by tvgw, reported above
        };
        let data = unhex(e["data"].as_str().unwrap());
        match compare_frame(&net.messages[i], &data, e["values"].as_object().unwrap()) {
            Ok(n) => {
                r.values += n;
                r.frames += 1;
            }
            Err(e) => r.differences.push(format!("cantools-encoded: {e}")),
        }
    }
    r.differences
        .dedup_by(|a, b| a.split(':').next() == b.split(':').next());
    r
}

#[test]
fn cantools_corpus_decodes_identically() {
    if !cantools_support::cantools_available("codec_cantools_corpus") {
        return;
    }
    let Some(version) = cantools_version() else {
        return skip_or_fail("codec_cantools_corpus", "cannot read cantools' version");
    };
    let Some(dir) = corpus_dir(&version) else {
        return skip_or_fail(
            "codec_cantools_corpus",
            "needs the cantools sdist's tests/files/dbc (tools/test-all fetches it; or set TVGW_CANTOOLS_CORPUS)",
        );
    };
    let files = corpus_files(&dir);
    assert!(files.len() > 50, "{}: {} files", dir.display(), files.len());
    let (mut loaded, mut identical, mut with_skips, mut frames, mut values) = (0, 0, 0, 0, 0);
    let mut failures = Vec::new();
    for (k, p) in files.iter().enumerate() {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        let r = run_file(p, 1000 + k as u64);
        if !r.cantools_loads {
            eprintln!("{name}: cantools does not load it (not counted)");
            continue;
        }
        loaded += 1;
        frames += r.frames;
        values += r.values;
        if let Some(e) = &r.tvgw_error {
            eprintln!("{name}: DIFFERS: tvgw refuses the file: {e}");
            failures.push(name);
            continue;
        }
        for (w, _) in &r.warnings {
            eprintln!("{name}: tvgw warns: {w}");
        }
        if r.differences.is_empty() {
            identical += 1;
            if r.warnings.iter().any(|(_, skipped)| *skipped) {
                with_skips += 1;
            }
            eprintln!(
                "{name}: identical ({} frames, {} values)",
                r.frames, r.values
            );
        } else {
            for d in r.differences.iter().take(5) {
                eprintln!("{name}: DIFFERS: {d}");
            }
            failures.push(name);
        }
    }
    eprintln!(
        "cantools {version} corpus: {identical} of {loaded} files cantools loads decode identically \
         ({with_skips} of them with messages tvgw skipped), {frames} frames, {values} signal values"
    );
    assert!(loaded >= 60, "only {loaded} files loaded by cantools");
    assert!(failures.is_empty(), "files that differ: {failures:?}");
}
