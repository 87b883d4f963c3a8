//! Property tests of the signal codec over random signal definitions: both byte orders, any
//! start bit and length that fit, signed, unsigned and float, random factor and offset.

use proptest::prelude::*;
use tvgw::can::{ByteOrder, Network, ValueType};

#[derive(Clone, Debug)]
struct SigDef {
    motorola: bool,
    start: u32,
    size: u32,
    kind: ValueType,
    factor: f64,
    offset: f64,
}

fn sig_def() -> impl Strategy<Value = SigDef> {
    let kind = prop_oneof![
        4 => Just(ValueType::Unsigned),
        4 => Just(ValueType::Signed),
        1 => Just(ValueType::Float32),
        1 => Just(ValueType::Float64),
    ];
    (
        kind,
        any::<bool>(),
        1u32..=64,
        any::<u32>(),
        -3i32..4,
        -100i32..100,
        1u32..9,
    )
        .prop_map(|(kind, motorola, size, pos, exp, off, mant)| {
            let size = match kind {
                ValueType::Float32 => 32,
                ValueType::Float64 => 64,
                _ => size,
            };
            // A position of the first (Intel: LSB, Motorola: MSB in MSB0 order) bit that fits.
            let first = pos % (64 - size + 1);
            let start = if motorola {
                8 * (first / 8) + 7 - first % 8
            } else {
                first
            };
            let factor = f64::from(mant) * 10f64.powi(exp) * if off % 2 == 0 { 1.0 } else { -1.0 };
            let offset = f64::from(off) * 0.5;
            SigDef {
                motorola,
                start,
                size,
                kind,
                factor,
                offset,
            }
        })
}

fn dbc_for(d: &SigDef) -> String {
    let order = if d.motorola { 0 } else { 1 };
    let sign = if d.kind == ValueType::Signed {
        '-'
    } else {
        '+'
    };
    let mut s = format!(
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 100 M: 8 A\n SG_ S : {}|{}@{order}{sign} ({},{}) [0|0] \"\" A\n\n",
        d.start, d.size, d.factor, d.offset
    );
    match d.kind {
        ValueType::Float32 => s.push_str("SIG_VALTYPE_ 100 S : 1;\n"),
        ValueType::Float64 => s.push_str("SIG_VALTYPE_ 100 S : 2;\n"),
        _ => {}
    }
    s
}

/// The raw-value interval a signal can hold.
fn raw_range(d: &SigDef) -> (f64, f64) {
    match d.kind {
        ValueType::Unsigned => (0.0, 2f64.powi(d.size as i32) - 1.0),
        ValueType::Signed => (
            -(2f64.powi(d.size as i32 - 1)),
            2f64.powi(d.size as i32 - 1) - 1.0,
        ),
        ValueType::Float32 => (-1e30, 1e30),
        ValueType::Float64 => (-1e300, 1e300),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// encode then decode returns the value within one scaling step (floats: their precision).
    #[test]
    fn encode_then_decode_within_one_step(d in sig_def(), u in 0.0f64..1.0) {
        let net = Network::parse(&dbc_for(&d), "prop.dbc").unwrap();
        let m = &net.messages[0];
        let s = &m.signals[0];
        prop_assert_eq!(s.byte_order, if d.motorola { ByteOrder::Motorola } else { ByteOrder::Intel });
        let (rlo, rhi) = raw_range(&d);
        let raw = rlo + u * (rhi - rlo);
        let value = raw * d.factor + d.offset;
        let mut data = [0u8; 8];
        let report = m.encode(&[value], &mut data).unwrap();
        let mut out = [0.0];
        m.decode(&data, &mut out).unwrap();
        let tol = match d.kind {
            ValueType::Float32 => value.abs() * 1.2e-7 + d.offset.abs() * 1e-6 + 1e-30,
            ValueType::Float64 => value.abs() * 1e-12 + d.offset.abs() * 1e-12,
            _ => d.factor.abs() * (1.0 + 1e-9) + value.abs() * 1e-15,
        };
        prop_assert!((out[0] - value).abs() <= tol, "value {value} decoded {} tol {tol} report {report:?}", out[0]);
        // Nothing outside the signal's bits is written.
        let mask = bit_mask(&d);
        let written = u64::from_le_bytes(data);
        prop_assert_eq!(written & !mask, 0);
    }

    /// Any payload decodes without panic, and re-encoding the decoded value reproduces the
    /// signal's bits exactly (integers; floats unless NaN).
    #[test]
    fn decode_any_payload_and_reencode_bits(d in sig_def(), payload in any::<[u8; 8]>()) {
        let net = Network::parse(&dbc_for(&d), "prop.dbc").unwrap();
        let m = &net.messages[0];
        let mut out = [0.0];
        m.decode(&payload, &mut out).unwrap();
        if out[0].is_nan() {
            return Ok(());
        }
        let mut data = [0u8; 8];
        m.encode(&out, &mut data).unwrap();
        let mask = bit_mask(&d);
        let exact = match d.kind {
            // Above 2^53 the f64 physical value cannot hold every raw integer.
            ValueType::Unsigned | ValueType::Signed => d.size <= 50,
            _ => d.factor == 1.0 && d.offset == 0.0,
        };
        if exact {
            prop_assert_eq!(u64::from_le_bytes(data) & mask, u64::from_le_bytes(payload) & mask);
        }
    }

    /// Short frames are errors, never panics; long frames decode.
    #[test]
    fn short_frames_are_errors(d in sig_def(), payload in proptest::collection::vec(any::<u8>(), 0..16)) {
        let net = Network::parse(&dbc_for(&d), "prop.dbc").unwrap();
        let m = &net.messages[0];
        let mut out = [0.0];
        let r = m.decode(&payload, &mut out);
        prop_assert_eq!(r.is_ok(), payload.len() >= 8);
    }

    /// The embedded network decodes arbitrary payloads of any length without panicking.
    #[test]
    fn embedded_network_never_panics(idx in 0usize..14, payload in proptest::collection::vec(any::<u8>(), 0..12)) {
        let net = Network::embedded();
        let m = &net.messages[idx % net.messages.len()];
        let mut out = vec![0.0; m.signals.len()];
        let r = m.decode(&payload, &mut out);
        prop_assert_eq!(r.is_ok(), payload.len() >= m.len);
        if r.is_ok() {
            for (v, s) in out.iter().zip(&m.signals) {
                prop_assert!(v.is_finite(), "{} = {v}", s.name);
            }
        }
    }
}

/// The signal's bits in payload numbering (bit 8i+j = byte i bit j).
fn bit_mask(d: &SigDef) -> u64 {
    let mut mask = 0u64;
    if d.motorola {
        let msb0 = 8 * (d.start / 8) + 7 - d.start % 8;
        for k in msb0..msb0 + d.size {
            let bit = 8 * (k / 8) + 7 - k % 8;
            mask |= 1 << bit;
        }
    } else {
        for b in d.start..d.start + d.size {
            mask |= 1 << b;
        }
    }
    mask
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// A damaged DBC is an error or a network, never a panic; whatever compiles decodes
    /// arbitrary payloads without panicking.
    #[test]
    fn damaged_dbc_never_panics(
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        payload in any::<[u8; 8]>(),
    ) {
        let mut bytes = tvgw::can::dbc::EMBEDDED_DBC.as_bytes().to_vec();
        for (pos, b) in edits {
            let i = pos % bytes.len();
            // Printable replacements keep most edits inside the grammar's reach.
            const ALPHABET: &[u8] = b" 0123456789|@+-()[],.:;\"xMm_";
            bytes[i] = ALPHABET[usize::from(b) % ALPHABET.len()];
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(net) = Network::parse(&text, "damaged.dbc") {
            for m in &net.messages {
                let mut out = vec![0.0; m.signals.len()];
                let _ = m.decode(&payload[..m.len.min(8)], &mut out);
                let mut data = [0u8; 8];
                let _ = m.encode(&out, &mut data);
            }
        }
    }

    /// Any text is a record or an error, never a panic; records print and parse back.
    #[test]
    fn candump_lines_never_panic(line in "\\PC{0,60}", frame in "[0-9A-Fa-f#R._]{0,30}") {
        let _ = line.parse::<tvgw::can::candump::Record>();
        let text = format!("(12.000001) vcan0 {frame}");
        if let Ok(r) = text.parse::<tvgw::can::candump::Record>() {
            let back: tvgw::can::candump::Record = r.to_string().parse().unwrap();
            prop_assert_eq!(back, r);
        }
    }
}

/// A signal anywhere in a CAN FD message of `len` bytes: (motorola, start bit, size).
fn fd_sig() -> impl Strategy<Value = (usize, bool, u32, u32)> {
    (
        prop_oneof![
            Just(12usize),
            Just(16),
            Just(24),
            Just(32),
            Just(48),
            Just(64)
        ],
        any::<bool>(),
        1u32..=64,
        any::<u32>(),
    )
        .prop_map(|(len, motorola, size, pos)| {
            let total = 8 * len as u32;
            let first = pos % (total - size + 1);
            let start = if motorola {
                8 * (first / 8) + 7 - first % 8
            } else {
                first
            };
            (len, motorola, start, size)
        })
}

/// Payload bit numbers (8i + j = byte i bit j) of a signal, most significant first: the
/// DBC's definition, bit by bit, as an independent reference for the compiled layouts.
fn bits_msb_first(motorola: bool, start: u32, size: u32) -> Vec<u32> {
    if motorola {
        let msb0 = 8 * (start / 8) + 7 - start % 8;
        (msb0..msb0 + size)
            .map(|k| 8 * (k / 8) + 7 - k % 8)
            .collect()
    } else {
        (start..start + size).rev().collect()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// In a CAN FD message every layout reads and writes exactly the bits the DBC says, and
    /// encode/decode round-trip the raw value.
    #[test]
    fn fd_layouts_match_the_bit_by_bit_definition(
        (len, motorola, start, size) in fd_sig(),
        payload in proptest::collection::vec(any::<u8>(), 64),
        raw in any::<u64>(),
    ) {
        let order = if motorola { 0 } else { 1 };
        let text = format!(
            "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ 100 M: {len} A\n SG_ S : {start}|{size}@{order}+ (1,0) [0|0] \"\" A\n\n\
             BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n\
             BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\nBA_ \"VFrameFormat\" BO_ 100 2;\n"
        );
        let net = Network::parse(&text, "fd.dbc").unwrap();
        let m = &net.messages[0];
        prop_assert!(m.fd && m.len == len);
        let bits = bits_msb_first(motorola, start, size);
        let get = |d: &[u8], b: u32| (d[(b / 8) as usize] >> (b % 8)) & 1;
        let reference = bits.iter().fold(0u64, |acc, &b| (acc << 1) | u64::from(get(&payload, b)));
        let data = &payload[..len];
        prop_assert_eq!(m.raw(data, 0), Some(reference));
        let mut out = [0.0];
        m.decode(data, &mut out).unwrap();
        if size <= 50 {
            prop_assert_eq!(out[0], reference as f64);
        }
        // write_raw changes the signal's bits only, to the value given.
        let raw = if size == 64 { raw } else { raw & ((1u64 << size) - 1) };
        let mut written = data.to_vec();
        prop_assert!(m.write_raw(&mut written, 0, raw));
        for b in 0..8 * len as u32 {
            match bits.iter().position(|&x| x == b) {
                Some(k) => prop_assert_eq!(u64::from(get(&written, b)), (raw >> (size as usize - 1 - k)) & 1),
                None => prop_assert_eq!(get(&written, b), get(data, b), "bit {} changed", b),
            }
        }
        // encode writes the signal and zeroes everything else.
        if size <= 50 {
            let mut enc = vec![0xA5u8; len];
            m.encode(&[raw as f64], &mut enc).unwrap();
            prop_assert_eq!(m.raw(&enc, 0), Some(raw));
            for b in 0..8 * len as u32 {
                if !bits.contains(&b) {
                    prop_assert_eq!(get(&enc, b), 0, "bit {} set", b);
                }
            }
        }
    }
}
