//! Tests of the E2E schemes: tvgw's own on the embedded network, and every algorithm against
//! published values (AUTOSAR's E2E protocol examples, frames recorded from vehicles) or
//! another implementation's definition written out here.
//!
//! Why this is long: one test per scheme, field layout and refusal, each with its published
//! check values written out; they share the one-message network builder below, and split by
//! scheme they would repeat it.

use super::*;
use crate::can::dbc::Network;

/// A one-message network: `BO_ 100 M: len A` with `signals` (DBC `SG_` lines), CAN FD when
/// longer than 8 bytes.
fn message(len: usize, signals: &str) -> Network {
    message_with_id(100, len, signals)
}

/// [`message`] with the DBC identifier `id` (bit 31 set: extended).
pub(super) fn message_with_id(id: u32, len: usize, signals: &str) -> Network {
    let fd = if len > 8 {
        format!(
            "BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"StandardCAN_FD\";\n\
             BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\nBA_ \"VFrameFormat\" BO_ {id} 2;\n"
        )
    } else {
        String::new()
    };
    let text = format!(
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\nBO_ {id} M: {len} A\n{signals}\n\n{fd}"
    );
    Network::parse(&text, "e2e-test.dbc").unwrap()
}

/// 500 pseudo-random 8-byte payloads (an LCG from `seed`).
pub(super) fn payloads(mut seed: u64) -> impl Iterator<Item = [u8; 8]> {
    (0..500).map(move |_| {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        seed.to_le_bytes()
    })
}

pub(super) fn idx(m: &Message, name: &str) -> usize {
    m.signal_index(name).unwrap()
}

pub(super) fn counter(m: &Message, signals: &[&str], modulus: u16) -> Counter {
    let s: Vec<usize> = signals.iter().map(|n| idx(m, n)).collect();
    Counter {
        fields: Fields::new(m, &s).unwrap(),
        modulus,
        step: 1,
    }
}

#[test]
fn crc_check_value() {
    assert_eq!(crc8_sae_j1850(*b"123456789"), 0x4B);
    assert_eq!(crc8_sae_j1850([]), 0x00);
}

#[test]
fn every_embedded_message_is_protected_and_round_trips() {
    let net = Network::embedded();
    for m in &net.messages {
        check(m).unwrap_or_else(|e| panic!("{}: {e}", m.name));
        let scheme = Scheme::tvgw(m).unwrap();
        assert!(scheme.is_complete());
        let mut data = [0u8; 8];
        let values: Vec<f64> = m
            .signals
            .iter()
            .map(|s| if s.has_range() { s.max } else { 0.0 })
            .collect();
        m.encode(&values, &mut data).unwrap();
        for counter in 0..20u8 {
            protect(m, counter, &mut data).unwrap();
            assert_eq!(verify(m, &data), Ok(counter % 16), "{}", m.name);
            // The scheme value and the free functions are the same scheme.
            let mut again = data;
            scheme.protect(m, counter, &mut again).unwrap();
            assert_eq!(again, data, "{}", m.name);
            assert_eq!(scheme.verify(m, &data), Ok(Some(counter % 16)));
            assert_eq!(
                scheme.next_counter(counter % 16),
                counter_next(counter % 16)
            );
        }
        // Any single-bit flip is caught (CRC-8 detects all 1-bit errors).
        for bit in 0..64 {
            let mut bad = data;
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(
                matches!(verify(m, &bad), Err(E2eError::Checksum { .. })),
                "{} bit {bit}",
                m.name
            );
            assert!(scheme.verify(m, &bad).is_err(), "{} bit {bit}", m.name);
        }
        assert!(matches!(
            verify(m, &data[..7]),
            Err(E2eError::TooShort { .. })
        ));
    }
}

#[test]
fn same_payload_under_another_id_fails() {
    let net = Network::embedded();
    let fl = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let fr = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FR").unwrap()];
    let mut data = [0u8; 8];
    protect(fl, 3, &mut data).unwrap();
    assert!(verify(fl, &data).is_ok());
    assert!(verify(fr, &data).is_err());
}

#[test]
fn torque_request_frame_vector() {
    // MOTOR_TORQUE_REQ_FL (0x0A0): 1000.0 Nm (raw 0x2710), COUNTER 3; CRC over
    // A0 10 27 00 00 00 00 03 computed independently: 0x03.
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let mut data = [0u8; 8];
    m.encode(&[1000.0, f64::NAN, f64::NAN], &mut data).unwrap();
    protect(m, 3, &mut data).unwrap();
    assert_eq!(data, [0x10, 0x27, 0, 0, 0, 0, 0x03, 0x03]);
}

#[test]
fn counter_wraps() {
    assert_eq!(counter_next(14), 15);
    assert_eq!(counter_next(15), 0);
}

/// The E2E header of AUTOSAR's Profile 1 examples at byte `offset`: CRC in that byte, the
/// counter in the next byte's low nibble, the data-ID nibble in its high nibble.
fn profile1(len: usize, offset: u32) -> Network {
    message(
        len,
        &format!(
            " SG_ CRC : {}|8@1+ (1,0) [0|255] \"\" A\n SG_ CNT : {}|4@1+ (1,0) [0|15] \"\" A\n SG_ NIB : {}|4@1+ (1,0) [0|15] \"\" A\n",
            8 * offset,
            8 * offset + 8,
            8 * offset + 12
        ),
    )
}

fn profile1_scheme(m: &Message, mode: DataIdMode) -> Scheme {
    let nibble = (mode == DataIdMode::Nibble).then(|| idx(m, "NIB") as u16);
    let alg = Algorithm::Profile1 {
        data_id: 0x123,
        mode,
        nibble,
    };
    Scheme::new(
        m,
        Some(counter(m, &["CNT"], 15)),
        Some((&[idx(m, "CRC")], alg, false)),
    )
    .unwrap()
}

#[test]
fn autosar_profile1_protocol_examples() {
    // AUTOSAR E2E protocol specification, Profile 1 examples: data ID 0x123, 8 bytes of
    // zeros, counter 0 then 1, in each data-ID mode (CRC byte, counter byte).
    let net = profile1(8, 0);
    let m = &net.messages[0];
    let cases = [
        (DataIdMode::Both, [0xCC, 0x00], [0x91, 0x01]),
        (DataIdMode::Alternating, [0xCE, 0x00], [0x02, 0x01]),
        (DataIdMode::Low, [0xCE, 0x00], [0x93, 0x01]),
        (DataIdMode::Nibble, [0x2A, 0x10], [0x77, 0x11]),
    ];
    for (mode, c0, c1) in cases {
        let s = profile1_scheme(m, mode);
        for (counter, expect) in [(0u8, c0), (1, c1)] {
            let mut data = [0u8; 8];
            s.protect(m, counter, &mut data).unwrap();
            assert_eq!(data[..2], expect, "{mode:?} counter {counter}");
            assert_eq!(data[2..], [0; 6]);
            assert_eq!(s.verify(m, &data), Ok(Some(counter)), "{mode:?}");
        }
    }
    // The counter runs 0..=14: 15 is never sent, and is refused.
    let s = profile1_scheme(m, DataIdMode::Both);
    assert_eq!(s.next_counter(14), 0);
    let mut data = [0u8; 8];
    s.protect(m, 14, &mut data).unwrap();
    data[1] = (data[1] & 0xF0) | 15;
    assert!(matches!(
        s.verify(m, &data),
        Err(E2eError::CounterRange { value: 15, .. })
    ));
    // A wrong data-ID nibble is refused even with a matching CRC.
    let s = profile1_scheme(m, DataIdMode::Nibble);
    let mut data = [0u8; 8];
    s.protect(m, 0, &mut data).unwrap();
    data[1] ^= 0x20;
    assert!(matches!(
        s.verify(m, &data),
        Err(E2eError::DataIdNibble { .. })
    ));
}

#[test]
fn autosar_profile1_example_with_an_offset_header() {
    // The same specification's example of a 16-byte data element with the header at byte 8,
    // data-ID mode nibble: 7D 10 for counter 0, 20 11 for counter 1.
    let net = profile1(16, 8);
    let m = &net.messages[0];
    let s = profile1_scheme(m, DataIdMode::Nibble);
    for (counter, expect) in [(0u8, [0x7D, 0x10]), (1, [0x20, 0x11])] {
        let mut data = [0u8; 16];
        s.protect(m, counter, &mut data).unwrap();
        assert_eq!(data[8..10], expect, "counter {counter}");
        assert_eq!(s.verify(m, &data), Ok(Some(counter)));
    }
}

fn profile2(m: &Message, data_ids: [u8; 16]) -> Scheme {
    Scheme::new(
        m,
        Some(counter(m, &["CNT"], 16)),
        Some((&[idx(m, "CRC")], Algorithm::Profile2 { data_ids }, false)),
    )
    .unwrap()
}

#[test]
fn autosar_profile2_examples() {
    let net = message(
        8,
        " SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" A\n SG_ CNT : 8|4@1+ (1,0) [0|15] \"\" A\n SG_ REST : 12|52@1+ (1,0) [0|0] \"\" A\n",
    );
    let m = &net.messages[0];
    // Zeros with data-ID list zeros, counter 1: 45 01.
    let s = profile2(m, [0; 16]);
    let mut data = [0u8; 8];
    s.protect(m, 1, &mut data).unwrap();
    assert_eq!(data, [0x45, 0x01, 0, 0, 0, 0, 0, 0]);
    // Payload 00 01 .. 07 with the list 0..15: counter 1 gives 61 01 02 .., counter 2 BC 02.
    let ids: [u8; 16] = std::array::from_fn(|i| i as u8);
    let s = profile2(m, ids);
    for (c, crc) in [(1u8, 0x61u8), (2, 0xBC)] {
        let mut data = [0u8, 1, 2, 3, 4, 5, 6, 7];
        s.protect(m, c, &mut data).unwrap();
        assert_eq!(data[..2], [crc, c]);
        assert_eq!(data[2..], [2, 3, 4, 5, 6, 7]);
    }
    // List 1..16 over a whole counter cycle, zeros otherwise.
    let s = profile2(m, std::array::from_fn(|i| i as u8 + 1));
    let crcs = [
        0x0E, 0x1B, 0x98, 0x31, 0x0D, 0x18, 0x9B, 0x65, 0x08, 0x1D, 0x9E, 0x37, 0x0B, 0x1E, 0x9D,
        0xCD,
    ];
    for (c, crc) in crcs.iter().enumerate() {
        let mut data = [0u8; 8];
        s.protect(m, c as u8, &mut data).unwrap();
        assert_eq!((data[0], data[1]), (*crc, c as u8), "counter {c}");
    }
}

#[test]
fn autosar_profile2_on_frames_recorded_from_vehicles() {
    // Volkswagen MQB frames recorded from cars (opendbc's checksum tests), Profile 2 with each
    // message's data-ID list: every one of the 16 counter values verifies, and protect
    // rebuilds the recorded CRC byte from the rest.
    let net = message(
        8,
        " SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" A\n SG_ CNT : 8|4@1+ (1,0) [0|15] \"\" A\n SG_ REST : 12|52@1+ (1,0) [0|0] \"\" A\n",
    );
    let m = &net.messages[0];
    let esp_21 = [
        0xB4, 0xEF, 0xF8, 0x49, 0x1E, 0xE5, 0xC2, 0xC0, 0x97, 0x19, 0x3C, 0xC9, 0xF1, 0x98, 0xD6,
        0x61,
    ];
    let cases: [([u8; 16], [[u8; 8]; 4]); 2] = [
        (
            [0x86; 16], // LWI_01
            [
                [0x6b, 0x00, 0xbd, 0x00, 0x00, 0x00, 0x00, 0x00],
                [0x03, 0x03, 0xbe, 0xa2, 0x12, 0x00, 0x00, 0x00],
                [0x5f, 0x09, 0x7e, 0x60, 0x01, 0x00, 0x00, 0x00],
                [0x60, 0x0f, 0x62, 0xc0, 0x00, 0x00, 0x00, 0x00],
            ],
        ),
        (
            esp_21, // ESP_21
            [
                [0x66, 0xd0, 0x1f, 0x80, 0x45, 0x05, 0x00, 0x00],
                [0xfd, 0xd3, 0x1f, 0x80, 0x35, 0x02, 0x00, 0x00],
                [0x1e, 0xd8, 0x1f, 0x80, 0xb3, 0x03, 0x00, 0x00],
                [0xfb, 0xdf, 0x1f, 0x80, 0x46, 0x00, 0x00, 0x00],
            ],
        ),
    ];
    for (ids, frames) in cases {
        let s = profile2(m, ids);
        for f in frames {
            assert_eq!(s.verify(m, &f), Ok(Some(f[1] & 0x0F)), "{f:02x?}");
            let mut rebuilt = f;
            rebuilt[0] = 0;
            s.protect(m, f[1] & 0x0F, &mut rebuilt).unwrap();
            assert_eq!(rebuilt, f);
        }
    }
}

fn profile5(len: usize, offset: u32) -> (Network, Scheme) {
    let net = message(
        len,
        &format!(
            " SG_ CRC : {}|16@1+ (1,0) [0|65535] \"\" A\n SG_ CNT : {}|8@1+ (1,0) [0|255] \"\" A\n",
            8 * offset,
            8 * offset + 16
        ),
    );
    let m = &net.messages[0];
    let s = Scheme::new(
        m,
        Some(counter(m, &["CNT"], 256)),
        Some((
            &[idx(m, "CRC")],
            Algorithm::Profile5 { data_id: 0x1234 },
            false,
        )),
    )
    .unwrap();
    (net, s)
}

#[test]
fn autosar_profile5_protocol_examples() {
    // AUTOSAR E2E protocol specification, Profile 5 examples, data ID 0x1234. Short: 8 bytes
    // (header at 0), counter 0 -> CRC 0xCA1C, counter 1 -> 0x8DCF, written low byte first.
    let (net, s) = profile5(8, 0);
    let m = &net.messages[0];
    for (c, expect) in [(0u8, [0x1C, 0xCA, 0x00]), (1, [0xCF, 0x8D, 0x01])] {
        let mut data = [0u8; 8];
        s.protect(m, c, &mut data).unwrap();
        assert_eq!(data[..3], expect, "counter {c}");
        assert_eq!(s.verify(m, &data), Ok(Some(c)));
    }
    // Long: 16 bytes with the header at byte 8: 28 91 for counter 0, FB D6 for counter 1.
    let (net, s) = profile5(16, 8);
    let m = &net.messages[0];
    for (c, expect) in [(0u8, [0x28, 0x91, 0x00]), (1, [0xFB, 0xD6, 0x01])] {
        let mut data = [0u8; 16];
        s.protect(m, c, &mut data).unwrap();
        assert_eq!(data[8..11], expect, "counter {c}");
        assert_eq!(s.verify(m, &data), Ok(Some(c)));
    }
    assert_eq!(s.next_counter(255), 0);
}

/// A Hyundai-style WHL_SPD11: four 14-bit wheel speeds, a 2-bit alive counter and a 2-bit
/// checksum each split over two fields, least significant first.
fn whl_spd11() -> Network {
    message(
        8,
        " SG_ FL : 0|14@1+ (0.03125,0) [0|511.96875] \"km/h\" A\n\
          SG_ CNT_LSB : 14|2@1+ (1,0) [0|3] \"\" A\n\
          SG_ FR : 16|14@1+ (0.03125,0) [0|511.96875] \"km/h\" A\n\
          SG_ CNT_MSB : 30|2@1+ (1,0) [0|3] \"\" A\n\
          SG_ RL : 32|14@1+ (0.03125,0) [0|511.96875] \"km/h\" A\n\
          SG_ CHK_LSB : 46|2@1+ (1,0) [0|3] \"\" A\n\
          SG_ RR : 48|14@1+ (0.03125,0) [0|511.96875] \"km/h\" A\n\
          SG_ CHK_MSB : 62|2@1+ (1,0) [0|3] \"\" A\n",
    )
}

#[test]
fn bit_count_xor_matches_a_vehicle_implementation() {
    // opendbc's Hyundai WHL_SPD11 check, written out: the set bits of the payload outside the
    // two counter and two checksum fields, XOR 9, in 4 bits; the checksum is
    // (byte 7 >> 6) << 2 | byte 5 >> 6, the counter (byte 3 >> 6) << 2 | byte 1 >> 6.
    let reference = |d: &[u8; 8]| -> u8 {
        let mut n = 0u32;
        for (i, b) in d.iter().enumerate() {
            for j in 0..8 {
                if (i % 2 == 0 || j < 6) && (b >> j) & 1 == 1 {
                    n += 1;
                }
            }
        }
        ((n ^ 9) & 15) as u8
    };
    let net = whl_spd11();
    let m = &net.messages[0];
    let s = Scheme::new(
        m,
        Some(counter(m, &["CNT_LSB", "CNT_MSB"], 16)),
        Some((
            &[idx(m, "CHK_LSB"), idx(m, "CHK_MSB")],
            Algorithm::BitCountXor { constant: 9 },
            false,
        )),
    )
    .unwrap();
    for (k, mut d) in payloads(7).enumerate() {
        let c = (k % 16) as u8;
        s.protect(m, c, &mut d).unwrap();
        assert_eq!(((d[3] >> 6) << 2) | (d[1] >> 6), c);
        assert_eq!(((d[7] >> 6) << 2) | (d[5] >> 6), reference(&d), "{d:02x?}");
        assert_eq!(s.verify(m, &d), Ok(Some(c)));
        d[0] ^= 1 << (k % 8);
        assert!(s.verify(m, &d).is_err());
    }
}

#[test]
fn nibble_sum_and_xor_match_vehicle_implementations() {
    // opendbc's Hyundai EMS16-style check (counter included, checksum in byte 7's low
    // nibble): (16 - sum of every nibble % 16) % 16 with the checksum nibble as 0; and a
    // 4-bit XOR checksum (an ECU library's XOR4: the XOR of the bytes with the checksum
    // nibble as 0, folded into 4 bits).
    let net = message(
        8,
        " SG_ DATA : 0|52@1+ (1,0) [0|0] \"\" A\n SG_ CNT : 52|4@1+ (1,0) [0|15] \"\" A\n SG_ CHK : 56|4@1+ (1,0) [0|15] \"\" A\n SG_ TOP : 60|4@1+ (1,0) [0|15] \"\" A\n",
    );
    let m = &net.messages[0];
    let scheme = |alg, covers| {
        Scheme::new(
            m,
            Some(counter(m, &["CNT"], 16)),
            Some((&[idx(m, "CHK")], alg, covers)),
        )
        .unwrap()
    };
    let nibble = scheme(
        Algorithm::NibbleSum {
            constant: 0,
            include_id: false,
        },
        true,
    );
    let xor = scheme(Algorithm::Xor, true);
    let nibble_sum = |d: &[u8; 8]| -> u8 {
        let s: u32 = d
            .iter()
            .enumerate()
            .map(|(i, &b)| if i == 7 { b & 0xF0 } else { b })
            .map(|b| u32::from(b % 16 + b / 16))
            .sum();
        ((16 - s % 16) % 16) as u8
    };
    let xor4 = |d: &[u8; 8]| -> u8 {
        let x = d[..7].iter().fold(d[7] & 0xF0, |a, b| a ^ b);
        (x >> 4) ^ (x & 0x0F)
    };
    for (k, mut d) in payloads(11).enumerate() {
        nibble.protect(m, (k % 16) as u8, &mut d).unwrap();
        assert_eq!(d[7] & 0x0F, nibble_sum(&d), "{d:02x?}");
        assert!(nibble.verify(m, &d).is_ok());
        xor.protect(m, (k % 16) as u8, &mut d).unwrap();
        assert_eq!(d[7] & 0x0F, xor4(&d), "{d:02x?}");
        assert!(xor.verify(m, &d).is_ok());
    }
    // Outside the counter (the default): the counter does not change the checksum.
    let outside = scheme(
        Algorithm::NibbleSum {
            constant: 0,
            include_id: false,
        },
        false,
    );
    let (mut a, mut b) = (
        [0x12u8, 0x34, 0, 0, 0, 0, 0, 0],
        [0x12u8, 0x34, 0, 0, 0, 0, 0, 0],
    );
    outside.protect(m, 3, &mut a).unwrap();
    outside.protect(m, 9, &mut b).unwrap();
    assert_eq!(a[7] & 0x0F, b[7] & 0x0F);
    assert_ne!(a[6] >> 4, b[6] >> 4);
}

#[test]
fn schemes_that_cannot_work_are_refused_with_the_reason() {
    let net = whl_spd11();
    let m = &net.messages[0];
    let c = counter(m, &["CNT_LSB", "CNT_MSB"], 16);
    let two = [idx(m, "CHK_LSB"), idx(m, "CHK_MSB")];
    // A CRC needs a whole byte.
    let e = Scheme::new(m, Some(c), Some((&two, Algorithm::Tvgw, false))).unwrap_err();
    assert!(e.contains("8 bits on whole bytes"), "{e}");
    // The counter and checksum cannot share a signal.
    let e = Scheme::new(
        m,
        Some(c),
        Some((&[idx(m, "CNT_LSB")], Algorithm::Xor, false)),
    )
    .unwrap_err();
    assert!(e.contains("both counter and checksum"), "{e}");
    // A scaled signal cannot be a counter field.
    assert!(Fields::new(m, &[idx(m, "FL")])
        .unwrap_err()
        .contains("factor 1"));
    // Modulus beyond what the bits hold, and a step of 0.
    let big = Counter { modulus: 32, ..c };
    assert!(Scheme::new(m, Some(big), None).is_err());
    let still = Counter { step: 0, ..c };
    assert!(Scheme::new(m, Some(still), None).is_err());
    // No counter, no checksum: nothing checked, nothing refused.
    assert_eq!(Scheme::NONE.verify(m, &[0; 8]), Ok(None));
    assert!(!Scheme::NONE.is_complete());
}

/// A message whose signals do not all fit a counter or a checksum: an 8-bit CRC, a 4-bit
/// counter and data-ID nibble, a 12-bit and a 6-bit value, a data byte.
fn odd_fields() -> Network {
    message(
        8,
        " SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" A\n\
          SG_ CNT : 8|4@1+ (1,0) [0|15] \"\" A\n\
          SG_ NIB : 12|4@1+ (1,0) [0|15] \"\" A\n\
          SG_ WIDE : 16|12@1+ (1,0) [0|4095] \"\" A\n\
          SG_ SIX : 28|6@1+ (1,0) [0|63] \"\" A\n\
          SG_ DATA : 40|8@1+ (1,0) [0|255] \"\" A\n",
    )
}

#[test]
fn fields_that_cannot_hold_one_value_are_refused_with_the_reason() {
    let net = odd_fields();
    let m = &net.messages[0];
    let [crc, cnt, nib, wide, six, data] =
        ["CRC", "CNT", "NIB", "WIDE", "SIX", "DATA"].map(|n| idx(m, n));
    for none_or_five in [&[][..], &[crc, cnt, nib, six, data]] {
        let e = Fields::new(m, none_or_five).unwrap_err();
        assert_eq!(e, "needs 1 to 4 signals");
    }
    assert_eq!(
        Fields::new(m, &[99]).unwrap_err(),
        "signal #99 is not in message M"
    );
    assert_eq!(
        Fields::new(m, &[cnt, nib, cnt]).unwrap_err(),
        "signal CNT is named twice"
    );
    // 16 bits together are the most; 18 are refused.
    assert_eq!(Fields::new(m, &[wide, cnt]).unwrap().width(), 16);
    assert_eq!(
        Fields::new(m, &[wide, six]).unwrap_err(),
        "18 bits: at most 16"
    );
    let three = Fields::new(m, &[six, nib, cnt]).unwrap();
    assert_eq!(three.width(), 14);
    assert_eq!(three.signals().collect::<Vec<_>>(), [six, nib, cnt]);
}

#[test]
fn schemes_with_a_part_in_the_wrong_place_are_refused_with_the_reason() {
    let net = odd_fields();
    let m = &net.messages[0];
    let [crc, cnt, nib, wide, six, data] =
        ["CRC", "CNT", "NIB", "WIDE", "SIX", "DATA"].map(|n| idx(m, n));
    let on = |signals: &[usize], modulus| Counter {
        fields: Fields::new(m, signals).unwrap(),
        modulus,
        step: 1,
    };
    let p1 = |mode, nibble| Algorithm::Profile1 {
        data_id: 0x123,
        mode,
        nibble,
    };
    let err = |counter, alg| Scheme::new(m, counter, Some((&[crc][..], alg, false))).unwrap_err();
    assert_eq!(
        Scheme::new(m, Some(on(&[wide], 16)), None).unwrap_err(),
        "the counter has 12 bits: at most 8"
    );
    assert_eq!(
        err(None, p1(DataIdMode::Alternating, None)),
        "data-ID mode alternating needs a counter"
    );
    assert_eq!(
        err(
            Some(on(&[cnt], 15)),
            p1(DataIdMode::Nibble, Some(six as u16))
        ),
        "the data-ID nibble signal must have 4 bits"
    );
    assert_eq!(
        err(Some(on(&[cnt], 15)), p1(DataIdMode::Nibble, None)),
        "data-ID mode nibble needs its data_id_nibble signal"
    );
    assert_eq!(
        err(Some(on(&[cnt], 15)), p1(DataIdMode::Both, Some(nib as u16))),
        "data_id_nibble belongs to data-ID mode nibble only"
    );
    // A simple checksum has 1 to 8 bits; 8 (DATA) is accepted below, 12 is refused.
    assert_eq!(
        Scheme::new(m, None, Some((&[wide][..], Algorithm::Xor, false))).unwrap_err(),
        "a 12-bit checksum: this one has 1 to 8"
    );
    assert!(Scheme::new(
        m,
        None,
        Some((
            &[data][..],
            Algorithm::NibbleSum {
                constant: 0,
                include_id: false
            },
            false
        ))
    )
    .is_ok());
    let p2 = Algorithm::Profile2 { data_ids: [7; 16] };
    for counter in [None, Some(on(&[data], 17))] {
        assert_eq!(
            err(counter, p2),
            "Profile 2 needs a counter of at most 16 values"
        );
    }
    // At the limits: 16 counter values for Profile 2, a 4-bit nibble signal in nibble mode.
    assert!(Scheme::new(m, Some(on(&[data], 16)), Some((&[crc], p2, false))).is_ok());
    let nibble = p1(DataIdMode::Nibble, Some(nib as u16));
    assert!(Scheme::new(m, Some(on(&[cnt], 15)), Some((&[crc], nibble, false))).is_ok());
}

#[test]
fn a_counter_alone_or_a_checksum_alone_protects_what_it_covers() {
    let net = odd_fields();
    let m = &net.messages[0];
    let (cnt, data) = (idx(m, "CNT"), idx(m, "DATA"));
    let frame = [0x00u8, 0x50, 0x34, 0x12, 0x00, 0xA5, 0x00, 0x00];

    // A counter only (modulo 15): the counter is written and its range checked, the rest of
    // the frame is not covered.
    let counter = Scheme::new(m, Some(counter(m, &["CNT"], 15)), None).unwrap();
    assert!(!counter.is_complete());
    let mut d = frame;
    counter.protect(m, 17, &mut d).unwrap();
    let mut expect = frame;
    expect[1] = 0x52;
    assert_eq!(d, expect);
    assert_eq!(counter.verify(m, &d), Ok(Some(2)));
    d[5] ^= 0xFF;
    assert_eq!(counter.verify(m, &d), Ok(Some(2)));
    m.write_raw(&mut d, cnt, 15);
    assert_eq!(
        counter.verify(m, &d),
        Err(E2eError::CounterRange {
            id: 100,
            value: 15,
            modulus: 15
        })
    );

    // A checksum only (XOR into DATA): the counter argument is ignored, any change is caught.
    let xor = Scheme::new(m, None, Some((&[data], Algorithm::Xor, false))).unwrap();
    assert!(!xor.is_complete());
    let mut d = frame;
    xor.protect(m, 9, &mut d).unwrap();
    assert_eq!(m.raw(&d, cnt), m.raw(&frame, cnt));
    assert_eq!(d[5], 0x50 ^ 0x34 ^ 0x12);
    assert_eq!(xor.verify(m, &d), Ok(None));
    d[2] ^= 0x01;
    assert!(matches!(
        xor.verify(m, &d),
        Err(E2eError::Checksum {
            id: 100,
            received: 0x76,
            computed: 0x77
        })
    ));
}

#[test]
fn a_frame_shorter_than_its_message_is_refused_and_left_alone() {
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let scheme = Scheme::tvgw(m).unwrap();
    let short = E2eError::TooShort {
        id: m.id,
        need: 8,
        got: 7,
    };
    let mut d = [0x5Au8; 7];
    assert_eq!(scheme.verify(m, &d), Err(short));
    assert_eq!(scheme.protect(m, 3, &mut d), Err(short));
    assert_eq!(protect(m, 3, &mut d), Err(short));
    assert_eq!(d, [0x5A; 7]);
}

#[test]
fn counters_past_the_modulus_are_sent_mod_the_modulus() {
    // tvgw's own scheme: any u8 counter, the top ones included, goes out mod 16.
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let scheme = Scheme::tvgw(m).unwrap();
    for counter in [15u8, 16, 31, 240, 254, 255] {
        let mut data = [0u8; 8];
        protect(m, counter, &mut data).unwrap();
        assert_eq!(verify(m, &data), Ok(counter % 16), "counter {counter}");
        let mut again = [0u8; 8];
        scheme.protect(m, counter, &mut again).unwrap();
        assert_eq!(again, data, "counter {counter}");
    }
    // Profile 1 counts mod 15: 15 and 255 go out as 0, 16 as 1, with the CRCs of the
    // published examples for counters 0 and 1 (data-ID mode both).
    let net = profile1(8, 0);
    let m = &net.messages[0];
    let s = profile1_scheme(m, DataIdMode::Both);
    for (counter, expect) in [
        (15u8, [0xCC, 0x00]),
        (255, [0xCC, 0x00]),
        (16, [0x91, 0x01]),
    ] {
        let mut data = [0u8; 8];
        s.protect(m, counter, &mut data).unwrap();
        assert_eq!(data[..2], expect, "counter {counter}");
    }
}

#[test]
fn a_message_without_the_signals_of_tvgws_scheme_is_refused() {
    let net = message(8, " SG_ DATA : 0|8@1+ (1,0) [0|255] \"\" A\n");
    let m = &net.messages[0];
    let not = E2eError::NotProtected { id: 100 };
    assert_eq!(check(m), Err(not));
    assert_eq!(Scheme::tvgw(m), Err(not));
    let mut d = [0x5Au8; 8];
    assert_eq!(protect(m, 1, &mut d), Err(not));
    assert_eq!(d, [0x5A; 8]);
    assert_eq!(verify(m, &d), Err(not));
}
