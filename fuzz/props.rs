//! The properties the fuzz targets check, one function per target, each taking raw bytes and
//! panicking when a property fails. Shared by the cargo-fuzz targets (`fuzz/fuzz_targets/`)
//! and by `tests/safety_fuzz_props.rs`, which runs the same properties under proptest in a
//! normal `cargo test`, so that a regression a fuzzer once found cannot land again.

use std::io::Cursor;
use std::sync::OnceLock;

use tvgw::can::candump::{Reader, Record};
use tvgw::can::map::SignalMap;
use tvgw::can::{e2e, CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::{Controller, Inputs, Mode};
use tvgw::gateway::{Bus, Gateway, TxFrames};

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
    if let Ok((net, _)) = Network::parse_lenient(&text, "fuzz.dbc") {
        exercise(&net);
    }
    let Ok(net) = Network::parse(&text, "fuzz.dbc") else {
        return;
    };
    for m in &net.messages {
        assert!(m.len <= 8 || m.fd, "{}: len {}", m.name, m.len);
    }
    exercise(&net);
    if let Err(e) = SignalMap::embedded(&net) {
        assert!(!e.to_string().is_empty());
    }
}

/// Any frame on any of our DBC's identifiers: decode never panics; decoded values re-encode
/// to the same payload bits the signals cover (decode(encode(decode(x))) == decode(x)), and
/// a frame protected with `e2e::protect` verifies with its counter.
pub fn frame_decode(data: &[u8]) {
    let (net, _, _) = embedded();
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let m = &net.messages[usize::from(b.u8()) % net.messages.len()];
        let len = usize::from(b.u8() % 9);
        let mut payload = [0u8; 8];
        payload.iter_mut().for_each(|x| *x = b.u8());
        let mut v = vec![0.0; m.signals.len()];
        match m.decode(&payload[..len], &mut v) {
            Err(_) => assert!(len < m.len, "{}: decode refused {len} bytes", m.name),
            Ok(()) => {
                let mut enc = [0u8; 8];
                m.encode(&v, &mut enc).expect("encode what was decoded");
                let mut v2 = vec![0.0; m.signals.len()];
                m.decode(&enc, &mut v2).expect("decode");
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

/// Any text through the candump reader: never panics, errors carry a line number, and
/// every record read prints as a line that parses back to the same record.
pub fn candump_lines(data: &[u8]) {
    let mut lines = 0;
    for r in Reader::new(Cursor::new(data)) {
        lines += 1;
        match r {
            Ok(rec) => {
                let line = rec.to_string();
                let back: Record = line.parse().expect("a printed record parses");
                assert_eq!(back, rec, "{line}");
            }
            Err(e) => assert!(e.line() >= 1),
        }
        if lines > 100_000 {
            break;
        }
    }
}

/// Arbitrary frames (on our identifiers, with valid or broken E2E, and on others) and
/// cycles at arbitrary times (backwards and far ahead too) through the gateway: every cycle
/// sends the four torque requests and the status, whitelisted and E2E protected, with finite
/// values within the guard's torque limit and rate limit.
pub fn gateway_run(data: &[u8]) {
    let (net, map, cfg) = embedded();
    let mut gw = match Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Mpc) {
        Ok(g) => g,
        Err(e) => panic!("embedded configuration refused: {e}"),
    };
    let lim = &cfg.safety;
    let mut b = Bytes::new(data);
    let mut now = 0u64;
    let mut counters = [0u8; 64];
    let mut last_torque: Option<[f64; 4]> = None;
    let mut last_cycle: Option<u64> = None;
    let mut out = TxFrames::default();
    let mut steps = 0;
    while !b.is_empty() && steps < 4000 {
        steps += 1;
        let op = b.u8();
        match op % 8 {
            0..=4 => {
                // A frame of one of the DBC's messages, E2E valid unless the byte says not.
                let mi = usize::from(b.u8()) % net.messages.len();
                let m = &net.messages[mi];
                let mut payload = [0u8; 8];
                payload.iter_mut().for_each(|x| *x = b.u8());
                let flags = b.u8();
                if flags & 1 == 0 {
                    let c = &mut counters[mi % 64];
                    if flags & 2 == 0 {
                        *c = e2e::counter_next(*c);
                    }
                    let _ = e2e::protect(m, *c, &mut payload);
                }
                let len = if flags & 4 == 0 {
                    m.len
                } else {
                    usize::from(flags >> 4) % 9
                };
                if let Some(f) = CanFrame::new(m.id, m.extended, &payload[..len]) {
                    gw.on_frame(now, Bus::MAIN, &f);
                }
                now += u64::from(b.u8()) * 100;
            }
            5 => {
                let id = u32::from(b.u16()) & 0x7FF;
                let mut payload = [0u8; 8];
                payload.iter_mut().for_each(|x| *x = b.u8());
                if let Some(f) = CanFrame::new(id, false, &payload) {
                    gw.on_frame(now, Bus::MAIN, &f);
                }
            }
            6 if b.u8() == 0 => {
                // A clock glitch: backwards, far ahead, or anywhere.
                let t = match b.u8() % 3 {
                    0 => now / 2,
                    1 => u64::MAX - u64::from(b.u16()),
                    _ => b.f64().to_bits(),
                };
                let r = gw.cycle(t, u32::from(b.u16()), &mut out);
                check_cycle(net, &out, &r.outputs.torque_nm, None, lim);
                last_torque = Some(r.outputs.torque_nm);
                last_cycle = None;
            }
            _ => {
                now += 5000;
                let r = gw.cycle(now, u32::from(b.u16()), &mut out);
                let dt = last_cycle.map(|t| (now - t) as f64 * 1e-6);
                check_cycle(net, &out, &r.outputs.torque_nm, last_torque.zip(dt), lim);
                last_torque = Some(r.outputs.torque_nm);
                last_cycle = Some(now);
            }
        }
    }
}

fn check_cycle(
    net: &Network,
    out: &TxFrames,
    torque: &[f64; 4],
    prev: Option<([f64; 4], f64)>,
    lim: &tvgw::safety::SafetyParams,
) {
    assert_eq!(out.len, 5, "five frames every cycle");
    for f in out.as_slice() {
        let m = net
            .message_index(f.raw_id(), f.is_extended())
            .map(|i| &net.messages[i])
            .expect("a DBC message");
        assert_eq!(m.sender, "TVGW");
        e2e::verify(m, f.data()).expect("E2E valid");
        let mut v = vec![0.0; m.signals.len()];
        m.decode(f.data(), &mut v).expect("decodes");
        assert!(v.iter().all(|x| x.is_finite()));
    }
    for t in torque {
        assert!(t.is_finite() && t.abs() <= lim.max_torque_nm, "{torque:?}");
    }
    if let Some((p, dt)) = prev {
        let dt = dt.clamp(0.0, tvgw::safety::guard::MAX_RATE_DT_S);
        for (a, b) in torque.iter().zip(p.iter()) {
            assert!(
                (a - b).abs() <= lim.max_torque_rate_nmps * dt + 1e-6,
                "{p:?} -> {torque:?} in {dt} s"
            );
        }
    }
}

/// The controller with arbitrary inputs, non-finite ones included: outputs are always
/// finite and each torque within the motor's limit.
pub fn controller_step(data: &[u8]) {
    let (_, _, cfg) = embedded();
    let mut b = Bytes::new(data);
    let mode = match b.u8() % 3 {
        0 => Mode::Off,
        1 => Mode::Nonpredictive,
        _ => Mode::Mpc,
    };
    let mut c = Controller::new(&cfg.vehicle, &cfg.controller, mode);
    let max = cfg.vehicle.motor_max_torque_nm;
    let mut steps = 0;
    while !b.is_empty() && steps < 500 {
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
