//! Tests of the vehicle makers' simple schemes (`dbc/README.md`, "E2E per message"): Honda's
//! and PSA's nibble sums, Toyota's, Subaru's and Tesla's byte sums, Chrysler's and Rivian's
//! CRCs without the identifier, Hyundai's CAN FD CRC-16 with it. Each against checksums known from vehicles where there are some (opendbc's
//! tests and comments), and over random payloads against the maker's definition written out
//! here as opendbc's car ports compute it.

use super::tests::{counter, idx, message_with_id, payloads};
use super::*;

/// The scheme of message `m`: counter `cnt` (if any) and checksum `chk` by `alg`, the
/// counter's bits covered or not.
fn scheme(
    m: &Message,
    cnt: Option<(&str, u16)>,
    chk: &str,
    alg: Algorithm,
    covers: bool,
) -> Scheme {
    let c = cnt.map(|(name, modulus)| counter(m, &[name], modulus));
    Scheme::new(m, c, Some((&[idx(m, chk)], alg, covers))).unwrap()
}

/// Honda's LKAS_HUD, 5 bytes, Motorola: the counter in bits 5-4 and the checksum in bits 3-0
/// of the last byte.
const HONDA_LKAS_HUD: &str = " SG_ LKAS_READY : 0|1@0+ (1,0) [0|1] \"\" A\n SG_ LKAS_STATE_CHANGE : 6|1@0+ (1,0) [0|1] \"\" A\n SG_ STEERING_REQUIRED : 8|1@0+ (1,0) [0|1] \"\" A\n SG_ SOLID_LANES : 10|1@0+ (1,0) [0|1] \"\" A\n SG_ COUNTER : 37|2@0+ (1,0) [0|3] \"\" A\n SG_ CHECKSUM : 35|4@0+ (1,0) [0|15] \"\" A\n";

#[test]
fn honda_nibble_sum_gives_the_checksums_known_from_the_car() {
    // opendbc's checksum test: LKAS_HUD (0x33D) and LKAS_HUD_A (extended 0x33DA) with
    // LKAS_READY, LKAS_STATE_CHANGE, STEERING_REQUIRED and SOLID_LANES set have, for the
    // counter 0 to 3, the checksums 11, 10, 9, 8 and 4, 3, 2, 1 ("known correct").
    // Honda: 8 (11 for an extended identifier) less the sum of the identifier's and the
    // payload's nibbles, counter included.
    for (id, constant, known) in [(0x33D, 8, [11, 10, 9, 8]), (0x8000_33DA, 11, [4, 3, 2, 1])] {
        let net = message_with_id(id, 5, HONDA_LKAS_HUD);
        let m = &net.messages[0];
        let alg = Algorithm::NibbleSum {
            constant,
            include_id: true,
        };
        let s = scheme(m, Some(("COUNTER", 4)), "CHECKSUM", alg, true);
        for (c, &want) in known.iter().enumerate() {
            let mut d = [0x41, 0x05, 0x00, 0x00, 0x00];
            s.protect(m, c as u8, &mut d).unwrap();
            assert_eq!(
                (d[4] >> 4, d[4] & 0x0F),
                (c as u8, want),
                "0x{id:X} counter {c}"
            );
            assert_eq!(s.verify(m, &d), Ok(Some(c as u8)));
            d[1] ^= 0x10;
            assert!(s.verify(m, &d).is_err(), "a flipped bit is caught");
        }
    }
}

#[test]
fn honda_and_psa_nibble_sums_match_their_definitions() {
    // Honda (hondacan.py): s = the identifier's nibbles + every payload nibble but the last
    // byte's low one (the checksum); (8 - s) & 0xF. PSA (psacan.py): (chk_ini - the sum of
    // every nibble with the checksum's as 0) & 0xF, chk_ini a constant per message (0xB).
    let layout = " SG_ DATA : 0|56@1+ (1,0) [0|0] \"\" A\n SG_ CHK : 56|4@1+ (1,0) [0|15] \"\" A\n SG_ CNT : 60|4@1+ (1,0) [0|15] \"\" A\n";
    let net = message_with_id(0x1A4, 8, layout);
    let m = &net.messages[0];
    let nibbles = |d: &[u8]| -> u32 {
        d.iter()
            .map(|&b| u32::from(b & 0xF) + u32::from(b >> 4))
            .sum()
    };
    let honda = scheme(
        m,
        Some(("CNT", 16)),
        "CHK",
        Algorithm::NibbleSum {
            constant: 8,
            include_id: true,
        },
        true,
    );
    let psa = scheme(
        m,
        Some(("CNT", 16)),
        "CHK",
        Algorithm::NibbleSum {
            constant: 0xB,
            include_id: false,
        },
        true,
    );
    for (k, mut d) in payloads(21).enumerate() {
        let c = (k % 16) as u8;
        honda.protect(m, c, &mut d).unwrap();
        let s = (1 + 0xA + 4) + nibbles(&d[..7]) + u32::from(d[7] >> 4);
        assert_eq!(
            u32::from(d[7] & 0xF),
            8u32.wrapping_sub(s) & 0xF,
            "{d:02x?}"
        );
        psa.protect(m, c, &mut d).unwrap();
        let mut z = d;
        z[7] &= 0xF0;
        assert_eq!(
            u32::from(d[7] & 0xF),
            0xBu32.wrapping_sub(nibbles(&z)) & 0xF,
            "{d:02x?}"
        );
        assert!(psa.verify(m, &d).is_ok());
    }
}

#[test]
fn toyota_subaru_and_tesla_byte_sums_match_their_definitions() {
    // Toyota (toyota.h, toyota_compute_checksum): the low byte of the identifier's bytes +
    // the length + every payload byte but the last (the checksum). Subaru (subarucan.py): the
    // identifier's bytes + bytes 1.. (the checksum is byte 0). Tesla (teslacan.py): the
    // identifier's two low bytes + every byte but the checksum's (here byte 0).
    let toyota_layout =
        " SG_ DATA : 7|56@0+ (1,0) [0|0] \"\" A\n SG_ CHECKSUM : 63|8@0+ (1,0) [0|255] \"\" A\n";
    let net = message_with_id(0x2E4, 8, toyota_layout);
    let m = &net.messages[0];
    let toyota = scheme(
        m,
        None,
        "CHECKSUM",
        Algorithm::ByteSum {
            constant: 0,
            include_id: true,
            include_length: true,
        },
        true,
    );
    for mut d in payloads(22) {
        toyota.protect(m, 0, &mut d).unwrap();
        let s = 0xE4 + 0x02 + 8 + d[..7].iter().map(|&b| u32::from(b)).sum::<u32>();
        assert_eq!(u32::from(d[7]), s & 0xFF, "{d:02x?}");
        assert_eq!(toyota.verify(m, &d), Ok(None));
    }
    // Toyota's STEERING_LKA with only its top bit set: 0xE4 + 0x02 + 5 + 0x80 = 0x16B.
    let net5 = message_with_id(
        0x2E4,
        5,
        " SG_ DATA : 7|32@0+ (1,0) [0|0] \"\" A\n SG_ CHECKSUM : 39|8@0+ (1,0) [0|255] \"\" A\n",
    );
    let m5 = &net5.messages[0];
    let t5 = scheme(
        m5,
        None,
        "CHECKSUM",
        toyota.checksum.unwrap().algorithm,
        true,
    );
    let mut d = [0x80, 0, 0, 0, 0];
    t5.protect(m5, 0, &mut d).unwrap();
    assert_eq!(d[4], 0x6B);

    // Subaru and Tesla: the checksum first, a counter in byte 1's low nibble, covered; a
    // 29-bit identifier enters with all its bytes.
    let layout = " SG_ CHECKSUM : 0|8@1+ (1,0) [0|255] \"\" A\n SG_ COUNTER : 8|4@1+ (1,0) [0|15] \"\" A\n SG_ DATA : 12|52@1+ (1,0) [0|0] \"\" A\n";
    for (id, id_sum) in [
        (0x119, 0x19 + 0x01),
        (0x8000_0000 | 0x18FF_A1F0, 0xF0 + 0xA1 + 0xFF + 0x18),
    ] {
        let net = message_with_id(id, 8, layout);
        let m = &net.messages[0];
        let alg = Algorithm::ByteSum {
            constant: 0,
            include_id: true,
            include_length: false,
        };
        let s = scheme(m, Some(("COUNTER", 16)), "CHECKSUM", alg, true);
        for (k, mut d) in payloads(23).enumerate() {
            s.protect(m, (k % 16) as u8, &mut d).unwrap();
            let sum = id_sum + d[1..].iter().map(|&b| u32::from(b)).sum::<u32>();
            assert_eq!(u32::from(d[0]), sum & 0xFF, "0x{id:X} {d:02x?}");
            assert_eq!(s.verify(m, &d), Ok(Some((k % 16) as u8)));
        }
    }
}

#[test]
fn chrysler_crc_without_the_identifier_matches_a_known_frame() {
    // openpilot's Chrysler port: the frame 14 00 00 00 20 has the good checksum 0xCC in its
    // last byte (CRC-8/SAE-J1850 over the payload alone); the identifier does not enter.
    for id in [0x292, 0x2A6] {
        let net = message_with_id(
            id,
            6,
            " SG_ DATA : 7|40@0+ (1,0) [0|0] \"\" A\n SG_ CHECKSUM : 47|8@0+ (1,0) [0|255] \"\" A\n",
        );
        let m = &net.messages[0];
        let alg = Algorithm::Crc8J1850 {
            init: 0xFF,
            xor_out: 0xFF,
        };
        let s = scheme(m, None, "CHECKSUM", alg, true);
        let mut d = [0x14, 0x00, 0x00, 0x00, 0x20, 0x00];
        s.protect(m, 0, &mut d).unwrap();
        assert_eq!(d[5], 0xCC, "0x{id:X}");
        assert_eq!(s.verify(m, &d), Ok(None));
        d[5] = 0xCD;
        assert!(s.verify(m, &d).is_err());
    }
}

#[test]
fn rivian_crc_matches_its_definition() {
    // Rivian (riviancan.py): a CRC-8 with polynomial 0x1D from 0 over every byte after the
    // checksum (byte 0), XOR a constant per message at the end (ESP_Status 0xB1,
    // VDM_PropStatus 0x9A); the counter counts modulo 15.
    let layout = " SG_ CHK : 0|8@1+ (1,0) [0|255] \"\" A\n SG_ CNT : 8|4@1+ (1,0) [0|14] \"\" A\n SG_ DATA : 12|52@1+ (1,0) [0|0] \"\" A\n";
    let definition = |d: &[u8], xor: u8| -> u8 {
        let mut crc = 0u8;
        for &b in d {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 {
                    (crc << 1) ^ 0x1D
                } else {
                    crc << 1
                };
            }
        }
        crc ^ xor
    };
    for (id, xor) in [(0x208, 0xB1), (0x150, 0x9A)] {
        let net = message_with_id(id, 8, layout);
        let m = &net.messages[0];
        let alg = Algorithm::Crc8J1850 {
            init: 0,
            xor_out: xor,
        };
        let s = scheme(m, Some(("CNT", 15)), "CHK", alg, true);
        for (k, mut d) in payloads(24).enumerate() {
            let c = (k % 15) as u8;
            s.protect(m, c, &mut d).unwrap();
            assert_eq!(d[0], definition(&d[1..], xor), "{d:02x?}");
            assert_eq!(s.verify(m, &d), Ok(Some(c)));
        }
    }
}

#[test]
fn hyundai_can_fd_crc16_matches_its_definition() {
    // Hyundai and Kia CAN FD (hyundaicanfd.py, hkg_can_fd_checksum): CRC-16/XMODEM (0x1021
    // from 0) over bytes 2.. (the checksum is bytes 0-1, Intel), then the identifier's low
    // and next byte, XOR a constant per length: 0x5F29 for 8 bytes, 0x9F5B for 32.
    let definition = |d: &[u8], id: u32, xor: u16| -> u16 {
        let mut crc = 0u16;
        for &b in d[2..]
            .iter()
            .chain(&[(id & 0xFF) as u8, ((id >> 8) & 0xFF) as u8])
        {
            crc ^= u16::from(b) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x1021
                } else {
                    crc << 1
                };
            }
        }
        crc ^ xor
    };
    for (id, len, xor) in [(0x1A0, 8, 0x5F29), (0x12A, 32, 0x9F5B)] {
        let layout = format!(
            " SG_ CHECKSUM : 0|16@1+ (1,0) [0|65535] \"\" A\n SG_ COUNTER : 16|8@1+ (1,0) [0|255] \"\" A\n SG_ DATA : 24|{}@1+ (1,0) [0|0] \"\" A\n",
            (len * 8 - 24).min(64)
        );
        let net = message_with_id(id, len, &layout);
        let m = &net.messages[0];
        let alg = Algorithm::Crc16Ccitt {
            init: 0,
            xor_out: xor,
            include_id: true,
        };
        let s = scheme(m, Some(("COUNTER", 256)), "CHECKSUM", alg, true);
        for (k, p) in payloads(25).enumerate() {
            let mut d = vec![0u8; len];
            for (i, b) in d.iter_mut().enumerate().skip(2) {
                *b = p[i % 8] ^ (i as u8);
            }
            let c = (k % 256) as u8;
            s.protect(m, c, &mut d).unwrap();
            let got = u16::from_le_bytes([d[0], d[1]]);
            assert_eq!(got, definition(&d, id, xor), "0x{id:X} {d:02x?}");
            assert_eq!(s.verify(m, &d), Ok(Some(c)));
            d[len - 1] ^= 0x01;
            assert!(s.verify(m, &d).is_err());
        }
    }
}
