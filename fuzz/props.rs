//! The properties the fuzz targets check, one function per target, each taking raw bytes and
//! panicking when a property fails. Shared by the cargo-fuzz targets (`fuzz/fuzz_targets/`)
//! and by `tests/safety_fuzz_props.rs`, which runs the same properties under proptest in a
//! normal `cargo test`, so that a regression a fuzzer once found cannot land again.

use std::io::Cursor;
use std::sync::OnceLock;

use tvgw::can::candump::{Reader, Record, MAX_LINE_BYTES};
use tvgw::can::map::{SignalMap, EMBEDDED_MAP_NAME};
use tvgw::can::{e2e, Network};
use tvgw::config::Config;
use tvgw::control::{Controller, Inputs};

#[path = "gateway_props.rs"]
mod gateway_props;
#[allow(unused_imports)]
pub use gateway_props::{gateway_active, recovery_window, ActiveStats, MAX_CYCLES, MODES};

fn embedded() -> &'static (Network, SignalMap, Config) {
    static E: OnceLock<(Network, SignalMap, Config)> = OnceLock::new();
    E.get_or_init(|| {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).expect("embedded map");
        (net, map, Config::embedded())
    })
}

/// A little reader over the fuzzer's bytes (zeros once they run out).
pub struct Bytes<'a> {
    data: &'a [u8],
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data }
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn u8(&mut self) -> u8 {
        match self.data.split_first() {
            Some((b, rest)) => {
                self.data = rest;
                *b
            }
            None => 0,
        }
    }
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    pub fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        b.iter_mut().for_each(|x| *x = self.u8());
        u64::from_le_bytes(b)
    }
    /// Any f64, with the special values (NaN, infinities, huge, tiny, zero) made likely.
    pub fn f64(&mut self) -> f64 {
        match self.u8() % 8 {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => f64::from_bits(self.u64()),
            4 => 0.0,
            _ => (f64::from(self.u16()) - 32768.0) / 64.0,
        }
    }
}

/// DBC parse and compile of arbitrary text never panics, strictly or leniently; whatever
/// compiles decodes and encodes any payload without panicking (classic messages have at most
/// 8 bytes in the strict load, CAN FD ones 64), and a map either loads or names its error.
pub fn dbc_parse(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    let mut payload = [0u8; 64];
    for (i, p) in payload.iter_mut().enumerate() {
        *p = (i as u8).wrapping_mul(0x5B) ^ 0xA5;
    }
    let exercise = |net: &Network| {
        for m in &net.messages {
            assert!(m.len <= 64, "{}: len {}", m.name, m.len);
            let mut v = vec![0.0; m.signals.len()];
            if m.decode(&payload, &mut v).is_ok() {
                let mut out = [0u8; 64];
                let _ = m.encode(&v, &mut out);
            }
            let _ = e2e::verify(m, &payload);
        }
    };
    // Every error and warning names the file it is about.
    let names_file = |e: &dyn std::fmt::Display| {
        let e = e.to_string();
        assert!(e.starts_with("fuzz.dbc: "), "{e}");
    };
    // One parse, both loads (the parse is nearly all of a load's cost).
    let (lenient, strict) = match Network::parse_both(&text, "fuzz.dbc") {
        Ok(loads) => loads,
        Err(e) => return names_file(&e),
    };
    match &lenient {
        Ok((net, warnings)) => {
            warnings.iter().for_each(|w| names_file(w));
            exercise(net);
        }
        Err(e) => names_file(e),
    }
    let net = match strict {
        Ok(net) => net,
        Err(e) => return names_file(&e),
    };
    // What the strict load accepts, the lenient one accepts as it is: no warning, the same
    // messages.
    let (lax, warnings) = lenient.expect("the strict load succeeded");
    assert!(warnings.is_empty(), "{}", warnings[0]);
    let ids = |n: &Network| n.messages.iter().map(|m| (m.id, m.len)).collect::<Vec<_>>();
    assert_eq!(ids(&lax), ids(&net));
    for m in &net.messages {
        assert!(m.len <= 8 || m.fd, "{}: len {}", m.name, m.len);
    }
    exercise(&net);
    if let Err(e) = SignalMap::embedded(&net) {
        let e = e.to_string();
        assert!(e.starts_with(EMBEDDED_MAP_NAME), "{e}");
    }
}

/// Largest number of frames one input decodes.
pub const MAX_FRAMES: u32 = 64;

/// Any frame on any of our DBC's identifiers: decode never panics; decoded values re-encode
/// to the same payload bits the signals cover (decode(encode(decode(x))) == decode(x)), and
/// a frame protected with `e2e::protect` verifies with its counter.
pub fn frame_decode(data: &[u8]) {
    let (net, _, _) = embedded();
    let mut b = Bytes::new(data);
    let n_max = net
        .messages
        .iter()
        .map(|m| m.signals.len())
        .max()
        .unwrap_or(0);
    let (mut v, mut v2) = (vec![0.0; n_max], vec![0.0; n_max]);
    let mut frames = 0;
    while !b.is_empty() && frames < MAX_FRAMES {
        frames += 1;
        let m = &net.messages[usize::from(b.u8()) % net.messages.len()];
        let len = usize::from(b.u8() % 9);
        let mut payload = [0u8; 8];
        payload.iter_mut().for_each(|x| *x = b.u8());
        let (v, v2) = (&mut v[..m.signals.len()], &mut v2[..m.signals.len()]);
        match m.decode(&payload[..len], v) {
            Err(_) => assert!(len < m.len, "{}: decode refused {len} bytes", m.name),
            Ok(()) => {
                let mut enc = [0u8; 8];
                m.encode(v, &mut enc).expect("encode what was decoded");
                m.decode(&enc, v2).expect("decode");
                for (i, (a, c)) in v.iter().zip(v2.iter()).enumerate() {
                    // Encoding clamps to the DBC range: a raw value beyond it comes back
                    // clamped, everything else exactly.
                    let s = &m.signals[i];
                    let same = if s.has_range() && (*a < s.min || *a > s.max) {
                        let want = a.clamp(s.min, s.max);
                        (c - want).abs() <= s.resolution() + 1e-9 * want.abs()
                    } else {
                        a == c || (a.is_nan() && c.is_nan())
                    };
                    assert!(same, "{}.{}: {a} -> {c}", m.name, s.name);
                }
                let counter = b.u8() % 16;
                if e2e::protect(m, counter, &mut enc).is_ok() {
                    assert_eq!(e2e::verify(m, &enc[..m.len]), Ok(counter), "{}", m.name);
                }
            }
        }
    }
}

/// Any bytes through the candump reader: never panics; every non-empty line gives exactly
/// one item, in order (a bad line never costs a good one): an error naming that line (not
/// UTF-8, too long, not a candump line), or a record that prints as a line parsing back to
/// it; the item is what the line gives on its own (a good line is a record wherever it is).
pub fn candump_lines(data: &[u8]) {
    let alone = |line: &[u8]| {
        let text = std::str::from_utf8(line).ok()?;
        (line.len() <= MAX_LINE_BYTES).then(|| text.parse::<Record>().ok())?
    };
    let mut lines = data.split(|&b| b == b'\n').enumerate().filter(|(_, l)| {
        l.len() > MAX_LINE_BYTES || std::str::from_utf8(l).map_or(true, |t| !t.trim().is_empty())
    });
    for r in Reader::new(Cursor::new(data)) {
        let (k, line) = lines.next().expect("an item for every non-empty line");
        match r {
            Ok(rec) => {
                assert!(
                    line.len() <= MAX_LINE_BYTES,
                    "line {} of {} bytes",
                    k + 1,
                    line.len()
                );
                assert_eq!(alone(line).as_ref(), Some(&rec), "line {}", k + 1);
                let text = rec.to_string();
                let back: Record = text.parse().expect("a printed record parses");
                assert_eq!(back, rec, "{text}");
            }
            Err(e) => {
                assert_eq!(e.line(), k + 1, "{e}");
                assert_eq!(alone(line), None, "a good line lost: {e}");
            }
        }
    }
    assert!(lines.next().is_none(), "a line without its item");
}

/// One controller per mode, built once (each run starts from a clone).
fn controllers() -> &'static [Controller] {
    static C: OnceLock<Vec<Controller>> = OnceLock::new();
    C.get_or_init(|| {
        let (_, _, cfg) = embedded();
        MODES
            .iter()
            .map(|&m| Controller::new(&cfg.vehicle, &cfg.controller, m))
            .collect()
    })
}

/// Largest number of controller steps one input drives.
pub const MAX_CONTROLLER_STEPS: u32 = 128;

/// The controller in every mode (the first byte picks it from [`MODES`], the default
/// included) with arbitrary inputs, non-finite ones included: outputs are always finite and
/// each torque within the motor's limit.
pub fn controller_step(data: &[u8]) {
    let (_, _, cfg) = embedded();
    let mut b = Bytes::new(data);
    let all = controllers();
    let mut c = all[usize::from(b.u8()) % all.len()].clone();
    let max = cfg.vehicle.motor_max_torque_nm;
    let mut steps = 0;
    while !b.is_empty() && steps < MAX_CONTROLLER_STEPS {
        steps += 1;
        let mut f = || b.f64();
        let inputs = Inputs {
            dt_s: f(),
            wheel_speed_radps: [f(), f(), f(), f()],
            steer_wheel_rad: f(),
            steer_wheel_rate_radps: f(),
            yaw_rate_radps: f(),
            ax_mps2: f(),
            ay_mps2: f(),
            motor_torque_nm: [f(), f(), f(), f()],
            motor_speed_radps: [f(), f(), f(), f()],
            motor_fault: [false; 4],
            driver_torque_nm: f(),
            brake_pressed: false,
            mu: None,
        };
        let mut inputs = inputs;
        let flags = b.u8();
        inputs.motor_fault = [
            flags & 1 != 0,
            flags & 2 != 0,
            flags & 4 != 0,
            flags & 8 != 0,
        ];
        inputs.brake_pressed = flags & 16 != 0;
        inputs.mu = (flags & 32 != 0).then(|| b.f64());
        let o = c.step(&inputs);
        for t in o.torque_nm {
            assert!(
                t.is_finite() && t.abs() <= max * (1.0 + 1e-9),
                "{inputs:?} -> {o:?}"
            );
        }
        assert!(o.yaw_rate_ref_radps.is_finite(), "{inputs:?} -> {o:?}");
        assert!(o.yaw_moment_req_nm.is_finite(), "{inputs:?} -> {o:?}");
        assert!(o.rho2_max_est.is_finite(), "{inputs:?} -> {o:?}");
        if flags & 64 != 0 {
            c.reset();
        }
    }
}
