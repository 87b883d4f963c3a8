//! End-to-end protection of a message: a counter and a checksum, each held by one or more
//! signals of the message, with the checksum computed by one of a built-in set of algorithms.
//! A DBC has no standard place for this, so the signal map declares it per message
//! (`[messages.NAME]`, see `dbc/README.md`); a message it does not declare uses tvgw's own
//! scheme when it has the signals for it.
//!
//! tvgw's own scheme (design.md section 4): a 4-bit `COUNTER` (+1 mod 16 per transmission)
//! and an 8-bit `CHECKSUM` on a byte boundary, CRC-8/SAE-J1850 over the low byte of the CAN
//! identifier followed by the payload bytes in order, skipping the CHECKSUM byte. Covering the
//! identifier's low byte means a frame with a valid payload for one message does not pass as
//! another (every tvgw message has a distinct identifier low byte). The free functions
//! [`verify`], [`protect`], [`check`] and [`counter_next`] are that scheme.
//!
//! The algorithms of a [`Scheme`] ([`Algorithm`]; arithmetic in [`crate::can::checksum`]):
//! * `Tvgw`: tvgw's CRC, as above, in a checksum field of 8 bits on byte boundaries;
//! * AUTOSAR E2E Profile 1: CRC-8 with the SAE-J1850 polynomial from 0 (CRC-8/GSM-A) over the
//!   data ID, then the payload without the CRC byte; the data ID enters as both bytes (low
//!   first, `Both`), the low byte for even and the high byte for odd counters (`Alternating`),
//!   the low byte only (`Low`, high byte 0), or the low byte then 0 with the high byte's low
//!   nibble sent in a 4-bit signal of the frame (`Nibble`). The counter runs 0..=14;
//! * AUTOSAR E2E Profile 2: CRC-8/AUTOSAR (8H2F) over the payload without the CRC byte, then
//!   the entry of a 16-byte data-ID list the counter selects;
//! * AUTOSAR E2E Profile 5: CRC-16/CCITT-FALSE over the payload without the 2 CRC bytes, then
//!   the data ID, low byte first (the CRC's byte order is its DBC signal's);
//! * `Crc8J1850`: a CRC-8 with the SAE-J1850 polynomial, its start and final XOR given,
//!   over the payload without the CRC byte, no identifier (Chrysler's, Rivian's);
//! * `Crc16Ccitt`: a CRC-16 with the CCITT polynomial, its start and final XOR given, over
//!   the payload without the CRC bytes and optionally the identifier's two low bytes
//!   (Hyundai's and Kia's CAN FD);
//! * `Xor`, `NibbleSum`, `ByteSum`, `BitCountXor`: the simple checksums of 1 to 8 bits, over
//!   the payload with the checksum fields, and unless the map says otherwise the counter
//!   fields, as 0; the two sums may add the identifier (its four bytes, least significant
//!   first, as a 29-bit or 11-bit number), a constant and, the byte sum, the length: the
//!   schemes of Honda, Toyota, Subaru, Tesla and PSA vehicles (`dbc/README.md`).
//!
//! A counter of `width` bits counts `+step mod modulus` (modulus 2^width unless declared, 15 for
//! Profile 1). [`Scheme::verify`] checks one frame and returns its counter; the counter
//! sequence is judged by the receiver's supervisor, which knows the history. Nothing here
//! allocates: a scheme is a small `Copy` value and works on the caller's bytes.

use super::checksum::{
    bit_count_xor, byte_sum, nibble_sum_complement, xor_fold, Crc, CRC16_CCITT_FALSE, CRC8_H2F,
    CRC8_SAE_J1850, CRC8_SAE_J1850_ZERO,
};
use super::dbc::Message;
pub use super::fields::{Fields, MAX_FIELDS};
use super::signal::MAX_PAYLOAD;

/// Counter modulus of tvgw's own scheme: COUNTER has 4 bits.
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
    /// The checksum field does not hold the checksum of the frame.
    #[error("frame 0x{id:X}: CHECKSUM 0x{received:02X}, computed 0x{computed:02X}")]
    Checksum {
        id: u32,
        received: u16,
        computed: u16,
    },
    /// The counter holds a value its scheme never sends (e.g. 15 under Profile 1).
    #[error("frame 0x{id:X}: counter {value} is outside 0..{modulus}")]
    CounterRange { id: u32, value: u16, modulus: u16 },
    /// The data-ID nibble the frame carries (Profile 1, `Nibble` mode) is not ours.
    #[error("frame 0x{id:X}: data-ID nibble 0x{received:X}, expected 0x{expected:X}")]
    DataIdNibble { id: u32, received: u8, expected: u8 },
}

/// A counter: its fields, `+step mod modulus` per transmission.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Counter {
    /// Where it is.
    pub fields: Fields,
    /// The values are `0..modulus` (at most 2^8).
    pub modulus: u16,
    /// Added per transmission (1 to modulus - 1).
    pub step: u16,
}

/// How AUTOSAR E2E Profile 1 puts its 16-bit data ID into the CRC.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataIdMode {
    /// Low byte, then high byte (`E2E_P01_DATAID_BOTH`).
    Both,
    /// Low byte for an even counter, high byte for an odd one (`E2E_P01_DATAID_ALT`).
    Alternating,
    /// Low byte only; the high byte must be 0 (`E2E_P01_DATAID_LOW`).
    Low,
    /// Low byte then 0; the high byte's low nibble travels in a 4-bit signal of the frame
    /// (`E2E_P01_DATAID_NIBBLE`).
    Nibble,
}

/// The checksum algorithms tvgw knows. See the module documentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// CRC-8/SAE-J1850 over the identifier's low byte and the payload (tvgw's own).
    Tvgw,
    /// AUTOSAR E2E Profile 1; `nibble` is the signal of the data-ID nibble (`Nibble` mode).
    Profile1 {
        data_id: u16,
        mode: DataIdMode,
        nibble: Option<u16>,
    },
    /// AUTOSAR E2E Profile 2 with its data-ID list, indexed by the counter.
    Profile2 { data_ids: [u8; 16] },
    /// AUTOSAR E2E Profile 5 with its data ID.
    Profile5 { data_id: u16 },
    /// A CRC-8 with the SAE-J1850 polynomial (0x1D) from `init`, XOR `xor_out` at the end,
    /// over the payload alone (no identifier byte): CRC-8/SAE-J1850 itself (0xFF, 0xFF) is
    /// Chrysler's; Rivian's starts from 0 and ends with a constant per message.
    Crc8J1850 { init: u8, xor_out: u8 },
    /// A CRC-16 with the CCITT polynomial (0x1021) from `init`, over the payload and, with
    /// `include_id`, the identifier's low and next byte after it, XOR `xor_out` at the end:
    /// Hyundai's and Kia's CAN FD messages (from 0, with the identifier, a constant per
    /// length).
    Crc16Ccitt {
        init: u16,
        xor_out: u16,
        include_id: bool,
    },
    /// XOR of the payload bytes, folded to the field's width.
    Xor,
    /// `constant` less the sum of the payload's nibbles (and with `include_id` the
    /// identifier's), in the field's width: 0 for the plain complemented sum; Honda's is 8
    /// (11 for an extended identifier), PSA's a constant per message.
    NibbleSum { constant: u8, include_id: bool },
    /// `constant` plus the sum of the payload's bytes, with `include_id` the identifier's bytes
    /// and with `include_length` the payload's length, in the field's width: Toyota's is the
    /// sum with both, Subaru's and Tesla's with the identifier.
    ByteSum {
        constant: u8,
        include_id: bool,
        include_length: bool,
    },
    /// The number of set bits of the payload XOR `constant`.
    BitCountXor { constant: u8 },
}

impl Algorithm {
    /// The CRC algorithms: computed over whole bytes, their checksum fields must be whole
    /// bytes of this many bits.
    fn crc_bits(&self) -> Option<u32> {
        match self {
            Algorithm::Tvgw
            | Algorithm::Crc8J1850 { .. }
            | Algorithm::Profile1 { .. }
            | Algorithm::Profile2 { .. } => Some(8),
            Algorithm::Profile5 { .. } | Algorithm::Crc16Ccitt { .. } => Some(16),
            _ => None,
        }
    }
}

/// A checksum: its fields and algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Checksum {
    /// Where it is.
    pub fields: Fields,
    /// How it is computed.
    pub algorithm: Algorithm,
    /// `Xor`, `NibbleSum`, `BitCountXor`: the counter's bits count too (else they are read as
    /// 0). The CRCs always cover the counter.
    pub covers_counter: bool,
    /// Payload bytes of the checksum (bit `i` = byte `i`), for the CRCs.
    skip: u64,
}

/// A message's E2E protection: a counter, a checksum, both or neither (`none`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scheme {
    /// The counter, if the message has one.
    pub counter: Option<Counter>,
    /// The checksum, if the message has one.
    pub checksum: Option<Checksum>,
}

impl Scheme {
    /// No counter, no checksum: freshness, range and plausibility only.
    pub const NONE: Scheme = Scheme {
        counter: None,
        checksum: None,
    };

    /// tvgw's own scheme on the message's `COUNTER` and `CHECKSUM` signals (design rule).
    pub fn tvgw(msg: &Message) -> Result<Scheme, E2eError> {
        let not = E2eError::NotProtected { id: msg.id };
        let (Some(c), Some(s)) = (msg.counter, msg.checksum) else {
            return Err(not);
        };
        let counter = Counter {
            fields: Fields::new(msg, &[c]).map_err(|_| not)?,
            modulus: u16::from(COUNTER_MODULUS),
            step: 1,
        };
        Scheme::new(msg, Some(counter), Some((&[s], Algorithm::Tvgw, false))).map_err(|_| not)
    }

    /// A scheme from its parts, checked against `msg`: the checksum as (signals least
    /// significant first, algorithm, whether a simple checksum covers the counter). The error
    /// says what does not fit.
    pub fn new(
        msg: &Message,
        counter: Option<Counter>,
        checksum: Option<(&[usize], Algorithm, bool)>,
    ) -> Result<Scheme, String> {
        if let Some(c) = &counter {
            let w = c.fields.width();
            if w > 8 {
                return Err(format!("the counter has {w} bits: at most 8"));
            }
            if c.modulus < 2 || u32::from(c.modulus) > 1 << w {
                return Err(format!(
                    "a counter of {w} bits cannot count modulo {}",
                    c.modulus
                ));
            }
            if c.step == 0 || c.step >= c.modulus {
                return Err(format!(
                    "step {} must be 1 to {} (modulus {})",
                    c.step,
                    c.modulus - 1,
                    c.modulus
                ));
            }
        }
        let checksum = match checksum {
            None => None,
            Some((signals, algorithm, covers_counter)) => Some(Self::checksum(
                msg,
                counter.as_ref(),
                signals,
                algorithm,
                covers_counter,
            )?),
        };
        Ok(Scheme { counter, checksum })
    }

    fn checksum(
        msg: &Message,
        counter: Option<&Counter>,
        signals: &[usize],
        algorithm: Algorithm,
        covers_counter: bool,
    ) -> Result<Checksum, String> {
        let fields = Fields::new(msg, signals)?;
        if let Some(c) = counter {
            if let Some(s) = c
                .fields
                .signals()
                .find(|s| fields.signals().any(|t| t == *s))
            {
                return Err(format!(
                    "signal {} is both counter and checksum",
                    msg.signals[s].name
                ));
            }
        }
        let w = fields.width();
        let mut skip = 0;
        match algorithm.crc_bits() {
            Some(bits) => {
                skip = fields.whole_bytes(msg).filter(|_| w == bits).ok_or_else(|| {
                    format!("this CRC needs a checksum of {bits} bits on whole bytes, the signals have {w}")
                })?;
            }
            None if w > 8 => return Err(format!("a {w}-bit checksum: this one has 1 to 8")),
            None => {}
        }
        match algorithm {
            Algorithm::Profile1 { mode, nibble, .. } => {
                if mode == DataIdMode::Alternating && counter.is_none() {
                    return Err("data-ID mode alternating needs a counter".into());
                }
                match (mode, nibble) {
                    (DataIdMode::Nibble, Some(n)) => {
                        let nf = Fields::new(msg, &[usize::from(n)])?;
                        if nf.width() != 4 {
                            return Err("the data-ID nibble signal must have 4 bits".into());
                        }
                    }
                    (DataIdMode::Nibble, None) => {
                        return Err("data-ID mode nibble needs its data_id_nibble signal".into())
                    }
                    (_, Some(_)) => {
                        return Err("data_id_nibble belongs to data-ID mode nibble only".into())
                    }
                    _ => {}
                }
            }
            Algorithm::Profile2 { .. } => match counter {
                Some(c) if c.modulus <= 16 => {}
                _ => return Err("Profile 2 needs a counter of at most 16 values".into()),
            },
            _ => {}
        }
        Ok(Checksum {
            fields,
            algorithm,
            covers_counter,
            skip,
        })
    }

    /// Whether the scheme has a checksum and a counter (corrupt and frozen frames caught).
    pub fn is_complete(&self) -> bool {
        self.counter.is_some() && self.checksum.is_some()
    }

    /// The counter after `c` (`+step mod modulus`); `c` when there is no counter.
    pub fn next_counter(&self, c: u8) -> u8 {
        match &self.counter {
            Some(k) => ((u16::from(c) + k.step) % k.modulus) as u8,
            None => c,
        }
    }

    /// Verify a received frame (at least as long as the message): its checksum and the range
    /// of its counter. On success its counter, if the scheme has one.
    pub fn verify(&self, msg: &Message, data: &[u8]) -> Result<Option<u8>, E2eError> {
        let id = msg.id;
        if data.len() < msg.len {
            return Err(E2eError::TooShort {
                id,
                need: msg.len,
                got: data.len(),
            });
        }
        let data = &data[..msg.len];
        let counter = self.counter.map(|c| (c, c.fields.read(msg, data)));
        if let Some((c, value)) = counter {
            if value >= c.modulus {
                return Err(E2eError::CounterRange {
                    id,
                    value,
                    modulus: c.modulus,
                });
            }
        }
        if let Some(cs) = &self.checksum {
            if let Algorithm::Profile1 {
                data_id,
                nibble: Some(n),
                ..
            } = cs.algorithm
            {
                let received = msg.raw(data, usize::from(n)).unwrap_or(0) as u8;
                let expected = ((data_id >> 8) & 0x0F) as u8;
                if received != expected {
                    return Err(E2eError::DataIdNibble {
                        id,
                        received,
                        expected,
                    });
                }
            }
            let computed = self.compute(cs, msg, data, counter.map_or(0, |(_, v)| v));
            let received = cs.fields.read(msg, data);
            if computed != received {
                return Err(E2eError::Checksum {
                    id,
                    received,
                    computed,
                });
            }
        }
        Ok(counter.map(|(_, v)| v as u8))
    }

    /// Write `counter` (mod the modulus), the data-ID nibble where the scheme sends one, then
    /// the checksum into `data`. Call after [`Message::encode`]. Fails (and leaves `data`
    /// alone) when `data` is shorter than the message.
    pub fn protect(&self, msg: &Message, counter: u8, data: &mut [u8]) -> Result<(), E2eError> {
        if data.len() < msg.len {
            return Err(E2eError::TooShort {
                id: msg.id,
                need: msg.len,
                got: data.len(),
            });
        }
        let data = &mut data[..msg.len];
        let value = self.counter.map_or(0, |c| u16::from(counter) % c.modulus);
        if let Some(c) = &self.counter {
            c.fields.write(msg, data, value);
        }
        if let Some(cs) = &self.checksum {
            if let Algorithm::Profile1 {
                data_id,
                nibble: Some(n),
                ..
            } = cs.algorithm
            {
                msg.write_raw(data, usize::from(n), u64::from((data_id >> 8) & 0x0F));
            }
            let crc = self.compute(cs, msg, data, value);
            cs.fields.write(msg, data, crc);
        }
        Ok(())
    }

    /// The checksum of a frame of `msg` (`data` exactly its length) whose counter is `counter`.
    fn compute(&self, cs: &Checksum, msg: &Message, data: &[u8], counter: u16) -> u16 {
        let w = cs.fields.width();
        match cs.algorithm {
            Algorithm::Tvgw => {
                let reg = CRC8_SAE_J1850.step(CRC8_SAE_J1850.start(), (msg.id & 0xFF) as u8);
                CRC8_SAE_J1850.finish(crc_over(&CRC8_SAE_J1850, reg, data, cs.skip))
            }
            Algorithm::Profile1 { data_id, mode, .. } => {
                let c = &CRC8_SAE_J1850_ZERO;
                let [lo, hi] = data_id.to_le_bytes();
                let reg = match mode {
                    DataIdMode::Both => c.step(c.step(c.start(), lo), hi),
                    DataIdMode::Alternating if counter % 2 == 0 => c.step(c.start(), lo),
                    DataIdMode::Alternating => c.step(c.start(), hi),
                    DataIdMode::Low => c.step(c.start(), lo),
                    DataIdMode::Nibble => c.step(c.step(c.start(), lo), 0),
                };
                c.finish(crc_over(c, reg, data, cs.skip))
            }
            Algorithm::Profile2 { data_ids } => {
                let c = &CRC8_H2F;
                let reg = crc_over(c, c.start(), data, cs.skip);
                c.finish(c.step(reg, data_ids[usize::from(counter & 0x0F)]))
            }
            Algorithm::Profile5 { data_id } => {
                let c = &CRC16_CCITT_FALSE;
                let [lo, hi] = data_id.to_le_bytes();
                let reg = crc_over(c, c.start(), data, cs.skip);
                c.finish(c.step(c.step(reg, lo), hi))
            }
            Algorithm::Crc16Ccitt {
                init,
                xor_out,
                include_id,
            } => {
                let c = &CRC16_CCITT_FALSE;
                let mut reg = crc_over(c, init, data, cs.skip);
                if include_id {
                    let [lo, hi, ..] = msg.id.to_le_bytes();
                    reg = c.step(c.step(reg, lo), hi);
                }
                reg ^ xor_out
            }
            Algorithm::Crc8J1850 { init, xor_out } => {
                crc_over(&CRC8_SAE_J1850, u16::from(init), data, cs.skip) ^ u16::from(xor_out)
            }
            Algorithm::Xor => u16::from(xor_fold(self.simple_input(cs, msg, data), w)),
            Algorithm::NibbleSum {
                constant,
                include_id,
            } => {
                let id = msg.id.to_le_bytes().into_iter().filter(|_| include_id);
                let input = self.simple_input(cs, msg, data).chain(id);
                u16::from(nibble_sum_complement(input, u32::from(constant), w))
            }
            Algorithm::ByteSum {
                constant,
                include_id,
                include_length,
            } => {
                let id = msg.id.to_le_bytes().into_iter().filter(|_| include_id);
                let len = u32::from(include_length) * data.len() as u32;
                let input = self.simple_input(cs, msg, data).chain(id);
                u16::from(byte_sum(input, u32::from(constant) + len, w))
            }
            Algorithm::BitCountXor { constant } => {
                u16::from(bit_count_xor(self.simple_input(cs, msg, data), constant, w))
            }
        }
    }

    /// What a simple checksum is computed over: the payload with the checksum (and unless
    /// covered, the counter) as 0.
    fn simple_input(&self, cs: &Checksum, msg: &Message, data: &[u8]) -> impl Iterator<Item = u8> {
        let mut buf = [0u8; MAX_PAYLOAD];
        buf[..data.len()].copy_from_slice(data);
        cs.fields.write(msg, &mut buf[..data.len()], 0);
        if let (Some(c), false) = (&self.counter, cs.covers_counter) {
            c.fields.write(msg, &mut buf[..data.len()], 0);
        }
        buf.into_iter().take(data.len())
    }
}

/// A CRC register carried over the bytes of `data` that are not in `skip` (bit `i` = byte
/// `i`).
#[inline]
fn crc_over<const W: u32>(crc: &Crc<W>, mut reg: u16, data: &[u8], skip: u64) -> u16 {
    for (i, &b) in data.iter().enumerate() {
        if skip & (1 << i) == 0 {
            reg = crc.step(reg, b);
        }
    }
    reg
}

/// CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xor-out 0xFF, no reflection (check value of
/// `"123456789"`: 0x4B).
pub fn crc8_sae_j1850(bytes: impl IntoIterator<Item = u8>) -> u8 {
    CRC8_SAE_J1850.checksum(bytes) as u8
}

/// The next counter value of tvgw's own scheme after `c` (+1 mod 16).
pub fn counter_next(c: u8) -> u8 {
    (c.wrapping_add(1)) % COUNTER_MODULUS
}

/// Check once (e.g. when a gateway is built) that `msg` carries tvgw's own E2E signals.
pub fn check(msg: &Message) -> Result<(), E2eError> {
    layout(msg).map(|_| ())
}

fn layout(msg: &Message) -> Result<(usize, usize, usize), E2eError> {
    match (msg.counter, msg.checksum, msg.checksum_byte()) {
        (Some(c), Some(s), Some(b)) => Ok((c, s, b)),
        _ => Err(E2eError::NotProtected { id: msg.id }),
    }
}

/// tvgw's CRC of a frame of `msg`: identifier low byte, then `data[..len]` without the
/// CHECKSUM byte. `data` must hold at least `msg.len` bytes.
pub fn frame_crc(msg: &Message, checksum_byte: usize, data: &[u8]) -> u8 {
    let reg = CRC8_SAE_J1850.step(CRC8_SAE_J1850.start(), (msg.id & 0xFF) as u8);
    let n = msg.len.min(data.len());
    CRC8_SAE_J1850.finish(crc_over(
        &CRC8_SAE_J1850,
        reg,
        &data[..n],
        1u64 << checksum_byte,
    )) as u8
}

/// tvgw's own scheme: write `counter` (mod 16) into COUNTER, then the CRC into CHECKSUM. Call
/// after [`Message::encode`]. Fails (and leaves `data` alone) when the message is not
/// protected or `data` is shorter than the message.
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

/// tvgw's own scheme: verify a received frame's CHECKSUM; on success return its COUNTER.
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
            received: u16::from(received),
            computed: u16::from(computed),
        });
    }
    let counter = msg.raw(data, c).unwrap_or(0) as u8;
    Ok(counter)
}

#[cfg(test)]
#[path = "e2e_tests.rs"]
mod tests;

#[cfg(test)]
#[path = "e2e_makers_tests.rs"]
mod makers_tests;
