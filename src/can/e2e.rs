//! End-to-end protection of every tvgw message: a 4-bit `COUNTER` (+1 mod 16 per
//! transmission) and an 8-bit `CHECKSUM` on a byte boundary, CRC-8/SAE-J1850 (poly 0x1D, init
//! 0xFF, xor-out 0xFF, not reflected) over the low byte of the CAN identifier followed by the
//! payload bytes in order, skipping the CHECKSUM byte.
//!
//! Covering the identifier's low byte means a frame with a valid payload for one message does
//! not pass as another (every tvgw message has a distinct identifier low byte).
//! [`verify`] checks one frame; the counter sequence (last + 1 mod 16) is judged by the
//! receiver's supervisor, which knows the history ([`counter_next`] is the rule).

use super::dbc::Message;

/// Counter modulus: COUNTER has 4 bits.
pub const COUNTER_MODULUS: u8 = 16;

/// Why a frame fails E2E, or why a message cannot be protected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum E2eError {
    /// The message has no COUNTER or no CHECKSUM that follows the design rule.
    #[error("message 0x{id:X} has no E2E COUNTER/CHECKSUM signals")]
    NotProtected { id: u32 },
    /// The payload is shorter than the message.
    #[error("frame 0x{id:X} has {got} bytes, its message needs {need}")]
    TooShort { id: u32, need: usize, got: usize },
    /// The CHECKSUM byte does not match the CRC of the frame.
    #[error("frame 0x{id:X}: CHECKSUM 0x{received:02X}, computed 0x{computed:02X}")]
    Checksum { id: u32, received: u8, computed: u8 },
}

/// CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xor-out 0xFF, no reflection (check value of
/// `"123456789"`: 0x4B).
pub fn crc8_sae_j1850(bytes: impl IntoIterator<Item = u8>) -> u8 {
    let mut crc = 0xFFu8;
    for b in bytes {
        crc = CRC_TABLE[usize::from(crc ^ b)];
    }
    crc ^ 0xFF
}

const CRC_TABLE: [u8; 256] = crc_table();

const fn crc_table() -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x80 != 0 {
                (c << 1) ^ 0x1D
            } else {
                c << 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

/// The next counter value after `c` (+1 mod 16).
pub fn counter_next(c: u8) -> u8 {
    (c.wrapping_add(1)) % COUNTER_MODULUS
}

/// Check once (e.g. when a gateway is built) that `msg` carries E2E signals.
pub fn check(msg: &Message) -> Result<(), E2eError> {
    layout(msg).map(|_| ())
}

fn layout(msg: &Message) -> Result<(usize, usize, usize), E2eError> {
    match (msg.counter, msg.checksum, msg.checksum_byte()) {
        (Some(c), Some(s), Some(b)) => Ok((c, s, b)),
        _ => Err(E2eError::NotProtected { id: msg.id }),
    }
}

/// The CRC of a frame of `msg`: identifier low byte, then `data[..len]` without the CHECKSUM
/// byte. `data` must hold at least `msg.len` bytes.
pub fn frame_crc(msg: &Message, checksum_byte: usize, data: &[u8]) -> u8 {
    let mut crc = CRC_TABLE[usize::from(0xFF ^ (msg.id & 0xFF) as u8)];
    for (i, &b) in data.iter().take(msg.len).enumerate() {
        if i != checksum_byte {
            crc = CRC_TABLE[usize::from(crc ^ b)];
        }
    }
    crc ^ 0xFF
}

/// Write `counter` (mod 16) into COUNTER, then the CRC into CHECKSUM. Call after
/// [`Message::encode`]. Fails (and leaves `data` alone) when the message is not protected or
/// `data` is shorter than the message.
pub fn protect(msg: &Message, counter: u8, data: &mut [u8]) -> Result<(), E2eError> {
    let (c, s, b) = layout(msg)?;
    if data.len() < msg.len {
        return Err(E2eError::TooShort {
            id: msg.id,
            need: msg.len,
            got: data.len(),
        });
    }
    msg.write_raw(data, c, u64::from(counter % COUNTER_MODULUS));
    let crc = frame_crc(msg, b, data);
    msg.write_raw(data, s, u64::from(crc));
    Ok(())
}

/// Verify a received frame's CHECKSUM; on success return its COUNTER.
pub fn verify(msg: &Message, data: &[u8]) -> Result<u8, E2eError> {
    let (c, _, b) = layout(msg)?;
    if data.len() < msg.len {
        return Err(E2eError::TooShort {
            id: msg.id,
            need: msg.len,
            got: data.len(),
        });
    }
    let computed = frame_crc(msg, b, data);
    let received = data[b];
    if computed != received {
        return Err(E2eError::Checksum {
            id: msg.id,
            received,
            computed,
        });
    }
    let counter = msg.raw(data, c).unwrap_or(0) as u8;
    Ok(counter)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::dbc::Network;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc8_sae_j1850(*b"123456789"), 0x4B);
        assert_eq!(crc8_sae_j1850([]), 0x00);
        // Bitwise reference for a few inputs.
        for seed in 0u8..=255 {
            let bytes = [seed, seed.wrapping_mul(7), 0x5A, !seed];
            let mut crc = 0xFFu8;
            for b in bytes {
                crc ^= b;
                for _ in 0..8 {
                    crc = if crc & 0x80 != 0 {
                        (crc << 1) ^ 0x1D
                    } else {
                        crc << 1
                    };
                }
            }
            assert_eq!(crc8_sae_j1850(bytes), crc ^ 0xFF);
        }
    }

    #[test]
    fn every_embedded_message_is_protected_and_round_trips() {
        let net = Network::embedded();
        for m in &net.messages {
            check(m).unwrap_or_else(|e| panic!("{}: {e}", m.name));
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
}
