//! Shared by the differential tests against cantools (tests/codec_cantools*.rs): the
//! cantools side (`tests/cantools/diff.py`, JSON over stdin/stdout), random payloads and
//! values, and the comparison of one decoded frame.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;
use tvgw::can::{Message, Multiplex, ValueType};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// splitmix64: a small deterministic generator, so failures reproduce.
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Whether python3 with cantools runs; without it the caller's test fails when `CI` is set
/// and is skipped loudly otherwise.
pub fn cantools_available(test: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cantools"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        skip_or_fail(
            test,
            "needs python3 with cantools (pip install cantools); the differential test did not run",
        );
    }
    ok
}

/// A test that cannot run: a failure in CI (`CI` set), a loud note otherwise.
pub fn skip_or_fail(test: &str, why: &str) {
    if std::env::var_os("CI").is_some() {
        panic!("{test}: {why} (required in CI)");
    }
    eprintln!();
    eprintln!("==================================================================");
    eprintln!("  SKIPPED: {test} {why}");
    eprintln!("==================================================================");
}

/// Multiplexor values a frame can select: the union of its children's ranges.
pub fn switch_choices(m: &Message, switch: usize) -> Vec<(u64, u64)> {
    m.signals
        .iter()
        .filter_map(|s| match &s.multiplex {
            Multiplex::Multiplexed { switch: k, values } if *k == switch => Some(values.clone()),
            _ => None,
        })
        .flatten()
        .collect()
}

/// A random payload; multiplexors (outer ones first) get a value that selects something 9
/// times in 10.
pub fn random_payload(m: &Message, rng: &mut Rng) -> Vec<u8> {
    let mut data: Vec<u8> = (0..m.len).map(|_| rng.next() as u8).collect();
    let mut switches: Vec<usize> = (0..m.signals.len())
        .filter(|&i| m.signals[i].is_multiplexor)
        .collect();
    switches.sort_by_key(|&i| depth(m, i));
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

/// How many multiplexors select signal `i` (0 for a plain signal).
fn depth(m: &Message, i: usize) -> usize {
    let mut k = i;
    let mut d = 0;
    while let Multiplex::Multiplexed { switch, .. } = &m.signals[k].multiplex {
        k = *switch;
        d += 1;
        if d > m.signals.len() {
            break;
        }
    }
    d
}

/// Random physical values on each signal's raw grid (within its range when it has one),
/// and a multiplexor value that selects one branch.
pub fn random_values(m: &Message, rng: &mut Rng) -> Vec<f64> {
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

/// Per message of `net`: `payloads` random payloads, then `encoded` frames tvgw encodes from
/// random values.
pub fn test_frames<'a>(
    net: &'a tvgw::can::Network,
    rng: &mut Rng,
    payloads: usize,
    encoded: usize,
) -> Vec<(&'a Message, Vec<u8>)> {
    let mut frames = Vec::new();
    for m in &net.messages {
        for _ in 0..payloads {
            frames.push((m, random_payload(m, rng)));
        }
        for _ in 0..encoded {
            let values = random_values(m, rng);
            let mut data = vec![0u8; m.len];
            m.encode(&values, &mut data).unwrap();
            frames.push((m, data));
        }
    }
    frames
}

/// How many frames per message a differential run compares.
#[derive(Clone, Copy, Debug)]
pub struct Sizes {
    /// Random payloads.
    pub payloads: usize,
    /// Frames tvgw encodes from random values.
    pub tvgw_encoded: usize,
    /// Frames cantools encodes from random values.
    pub cantools_encoded: usize,
}

/// The frames of one differential run over `net` (the DBC at `path`) and the request that
/// asks cantools to decode them and to encode its own, seeded by `seed`.
pub fn sample<'a>(
    net: &'a tvgw::can::Network,
    path: &Path,
    seed: u64,
    strict: bool,
    n: Sizes,
) -> (Vec<(&'a Message, Vec<u8>)>, Value) {
    let mut rng = Rng(seed);
    let frames = test_frames(net, &mut rng, n.payloads, n.tvgw_encoded);
    let req = request(path, &frames, strict, n.cantools_encoded, seed);
    (frames, req)
}

/// The request of `tests/cantools/diff.py` for `frames` of the DBC at `path`: decode them,
/// encode `encode_per_message` frames per message (seeded by `seed`), load strictly or not.
pub fn request(
    path: &Path,
    frames: &[(&Message, Vec<u8>)],
    strict: bool,
    encode_per_message: usize,
    seed: u64,
) -> Value {
    serde_json::json!({
        "dbc": path,
        "strict": strict,
        "frames": frames.iter().map(|(m, d)| serde_json::json!({"msg": m.name, "data": hex(d)})).collect::<Vec<_>>(),
        "encode_per_message": encode_per_message,
        "seed": seed,
    })
}

pub fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) if s == "nan" => Some(f64::NAN),
        Value::String(s) if s == "inf" => Some(f64::INFINITY),
        Value::String(s) if s == "-inf" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

/// Exact for integers below 2^53, relative difference < 1e-9 otherwise; NaN equals NaN.
pub fn agree(ours: f64, theirs: f64, theirs_is_int: bool) -> bool {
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

/// Decode `data` with `m` and compare every signal with cantools' values `theirs`: the number
/// of values compared, or the first difference.
pub fn compare_frame(
    m: &Message,
    data: &[u8],
    theirs: &serde_json::Map<String, Value>,
) -> Result<usize, String> {
    let mut out = vec![0.0; m.signals.len()];
    m.decode(data, &mut out)
        .map_err(|e| format!("{}: tvgw cannot decode: {e}", m.name))?;
    let mut n = 0;
    for (i, s) in m.signals.iter().enumerate() {
        match theirs.get(&s.name) {
            Some(v) => {
                let t = number(v).ok_or_else(|| format!("{}: not a number: {v}", s.name))?;
                if !agree(out[i], t, v.is_i64() || v.is_u64()) {
                    return Err(format!(
                        "{}.{}: tvgw {} cantools {v} (data {})",
                        m.name,
                        s.name,
                        out[i],
                        hex(data)
                    ));
                }
                n += 1;
            }
            None if !out[i].is_nan() => {
                return Err(format!(
                "{}.{}: tvgw decodes {} but cantools says the frame does not carry it (data {})",
                m.name,
                s.name,
                out[i],
                hex(data)
            ))
            }
            None => {}
        }
    }
    if let Some(extra) = theirs.keys().find(|k| m.signal_index(k).is_none()) {
        return Err(format!(
            "{}: cantools decodes a signal {extra} that tvgw does not have (data {})",
            m.name,
            hex(data)
        ));
    }
    Ok(n)
}

pub fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

pub fn unhex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// Run `tests/cantools/diff.py` with one JSON request; its JSON reply.
pub fn cantools(request: &Value, what: &Path) -> Value {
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
