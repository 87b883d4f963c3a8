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

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::{json, Value};
use tvgw::can::{Message, Multiplex, Network, ValueType};

/// Random payloads per message.
const PAYLOADS_PER_MESSAGE: usize = 600;
/// Frames tvgw encodes from random values, per message.
const TVGW_ENCODED_PER_MESSAGE: usize = 150;
/// Frames cantools encodes from random values, per message.
const CANTOOLS_ENCODED_PER_MESSAGE: usize = 200;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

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

/// splitmix64: a small deterministic generator, so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn cantools_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cantools"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!("python3 with cantools is required in CI (pip install cantools)");
        }
        eprintln!();
        eprintln!("==================================================================");
        eprintln!("  SKIPPED: codec_cantools needs python3 with cantools");
        eprintln!("  (pip install cantools); the differential test did not run.");
        eprintln!("==================================================================");
    }
    ok
}

/// Multiplexor values a frame can select: the union of its children's ranges.
fn switch_choices(m: &Message, switch: usize) -> Vec<(u64, u64)> {
    m.signals
        .iter()
        .filter_map(|s| match &s.multiplex {
            Multiplex::Multiplexed { switch: k, values } if *k == switch => Some(values.clone()),
            _ => None,
        })
        .flatten()
        .collect()
}

/// A random payload; multiplexors get a value that selects something 9 times in 10.
fn random_payload(m: &Message, rng: &mut Rng) -> Vec<u8> {
    let mut data: Vec<u8> = (0..m.len).map(|_| rng.next() as u8).collect();
    let mut switches: Vec<usize> = (0..m.signals.len())
        .filter(|&i| m.signals[i].is_multiplexor)
        .collect();
    switches.sort_by_key(|&i| !matches!(m.signals[i].multiplex, Multiplex::Plain));
    for sw in switches {
        let choices = switch_choices(m, sw);
        if choices.is_empty() || rng.below(10) == 0 {
            continue;
        }
        let (lo, hi) = choices[rng.below(choices.len() as u64) as usize];
        let v = lo + rng.below(hi - lo + 1);
        assert!(m.write_raw(&mut data, sw, v));
    }
    data
}

/// Random physical values on each signal's raw grid (within its range when it has one),
/// and a multiplexor value that selects one branch.
fn random_values(m: &Message, rng: &mut Rng) -> Vec<f64> {
    let mut values = vec![0.0; m.signals.len()];
    for (i, s) in m.signals.iter().enumerate() {
        values[i] = match s.value_type {
            ValueType::Float32 => {
                f64::from(((rng.unit() - 0.5) * 2e6) as f32) * s.factor + s.offset
            }
            ValueType::Float64 => (rng.unit() - 0.5) * 2e6 * s.factor + s.offset,
            ValueType::Unsigned | ValueType::Signed => {
                let bits = s.size.min(50) as i32;
                let (mut lo, mut hi) = if s.value_type == ValueType::Signed {
                    (-(2f64.powi(bits - 1)), 2f64.powi(bits - 1) - 1.0)
                } else {
                    (0.0, 2f64.powi(bits) - 1.0)
                };
                if s.has_range() {
                    let a = (s.min - s.offset) / s.factor;
                    let b = (s.max - s.offset) / s.factor;
                    lo = lo.max((a.min(b) - 1e-9).ceil());
                    hi = hi.min((a.max(b) + 1e-9).floor());
                }
                let raw = (lo + (rng.unit() * (hi - lo + 1.0)).floor()).min(hi);
                raw * s.factor + s.offset
            }
        };
        if s.is_multiplexor {
            let choices = switch_choices(m, i);
            if !choices.is_empty() {
                let (lo, hi) = choices[rng.below(choices.len() as u64) as usize];
                values[i] = (lo + rng.below(hi - lo + 1)) as f64 * s.factor + s.offset;
            }
        }
    }
    values
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) if s == "nan" => Some(f64::NAN),
        Value::String(s) if s == "inf" => Some(f64::INFINITY),
        Value::String(s) if s == "-inf" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

/// Exact for integers below 2^53, relative difference < 1e-9 otherwise; NaN equals NaN.
fn agree(ours: f64, theirs: f64, theirs_is_int: bool) -> bool {
    if ours.is_nan() || theirs.is_nan() {
        return ours.is_nan() && theirs.is_nan();
    }
    if ours.is_infinite() || theirs.is_infinite() {
        return ours == theirs;
    }
    if theirs_is_int && theirs.abs() < 9.0e15 {
        return ours == theirs;
    }
    let scale = ours.abs().max(theirs.abs());
    scale == 0.0 || (ours - theirs).abs() / scale < 1e-9
}

#[derive(Default, Debug)]
struct Tally {
    frames: usize,
    signals: usize,
    cantools_rejected: usize,
    cantools_encoded: usize,
}

fn compare_frame(
    m: &Message,
    data: &[u8],
    theirs: &serde_json::Map<String, Value>,
    what: &str,
) -> usize {
    let mut out = vec![0.0; m.signals.len()];
    m.decode(data, &mut out)
        .unwrap_or_else(|e| panic!("{what}: tvgw cannot decode: {e}"));
    let mut n = 0;
    for (i, s) in m.signals.iter().enumerate() {
        match theirs.get(&s.name) {
            Some(v) => {
                let t = number(v).unwrap_or_else(|| panic!("{what}: {}: not a number: {v}", s.name));
                assert!(
                    agree(out[i], t, v.is_i64() || v.is_u64()),
                    "{what}: {}.{}: tvgw {} cantools {v} (data {})",
                    m.name,
                    s.name,
                    out[i],
                    hex(data)
                );
                n += 1;
            }
            None => assert!(
                out[i].is_nan(),
                "{what}: {}.{}: tvgw decodes {} but cantools says the frame does not carry it (data {})",
                m.name,
                s.name,
                out[i],
                hex(data)
            ),
        }
    }
    n
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// Run `tests/cantools/diff.py` with one JSON request; its JSON reply.
fn cantools(request: &Value, what: &Path) -> Value {
    let mut child = Command::new("python3")
        .arg(root().join("tests/cantools/diff.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 starts");
    let body = serde_json::to_vec(request).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(&body));
    let output = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(
        output.status.success(),
        "cantools run failed for {}:\n{}",
        what.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

fn run_dbc(path: &Path, seed: u64) -> Tally {
    let text = std::fs::read_to_string(path).unwrap();
    let net = Network::parse(&text, &path.display().to_string()).unwrap();
    let mut rng = Rng(seed);
    let mut frames = Vec::new();
    for m in &net.messages {
        for _ in 0..PAYLOADS_PER_MESSAGE {
            frames.push((m, random_payload(m, &mut rng)));
        }
        for _ in 0..TVGW_ENCODED_PER_MESSAGE {
            let values = random_values(m, &mut rng);
            let mut data = vec![0u8; m.len];
            m.encode(&values, &mut data).unwrap();
            frames.push((m, data));
        }
    }
    let request = json!({
        "dbc": path,
        "frames": frames.iter().map(|(m, d)| json!({"msg": m.name, "data": hex(d)})).collect::<Vec<_>>(),
        "encode_per_message": CANTOOLS_ENCODED_PER_MESSAGE,
        "seed": seed,
    });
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
                tally.signals += compare_frame(m, data, sig, &what);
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
        tally.signals += compare_frame(
            m,
            &data,
            values,
            &format!("{} cantools-encoded", path.display()),
        );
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
    assert!(t.frames >= 14 * PAYLOADS_PER_MESSAGE);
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
