//! Signals of one message that together hold one value: a counter or a checksum split over
//! several fields (production networks put a 4-bit alive counter in two 2-bit fields beside
//! their signals), least significant first. Reads and writes go through the message's codec,
//! so every field may have its own position and byte order.

use super::dbc::Message;
use super::signal::{Multiplex, ValueType, MAX_PAYLOAD};

/// The most signals one counter or checksum may be split over.
pub const MAX_FIELDS: usize = 4;

/// Signals of one message that together hold one value, least significant first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fields {
    signal: [u16; MAX_FIELDS],
    width: [u8; MAX_FIELDS],
    n: u8,
}

impl Fields {
    /// The signals `lsb_first` (indices into `msg.signals`, least significant first). Each must
    /// be a plain unsigned integer without scaling (the raw bits are the value), at most
    /// [`MAX_FIELDS`] of them and 16 bits together.
    pub fn new(msg: &Message, lsb_first: &[usize]) -> Result<Fields, String> {
        if lsb_first.is_empty() || lsb_first.len() > MAX_FIELDS {
            return Err(format!("needs 1 to {MAX_FIELDS} signals"));
        }
        let mut f = Fields {
            signal: [0; MAX_FIELDS],
            width: [0; MAX_FIELDS],
            n: lsb_first.len() as u8,
        };
        for (k, &i) in lsb_first.iter().enumerate() {
            let s = msg
                .signals
                .get(i)
                .ok_or_else(|| format!("signal #{i} is not in message {}", msg.name))?;
            if lsb_first[..k].contains(&i) {
                return Err(format!("signal {} is named twice", s.name));
            }
            if s.value_type != ValueType::Unsigned
                || s.factor != 1.0
                || s.offset != 0.0
                || s.multiplex != Multiplex::Plain
            {
                return Err(format!(
                    "signal {} must be an unsigned integer with factor 1, offset 0, not multiplexed",
                    s.name
                ));
            }
            f.signal[k] = i as u16;
            f.width[k] = s.size as u8;
        }
        if f.width() > 16 {
            return Err(format!("{} bits: at most 16", f.width()));
        }
        Ok(f)
    }

    /// [bit] the width of the value.
    pub fn width(&self) -> u32 {
        self.width[..usize::from(self.n)]
            .iter()
            .map(|&w| u32::from(w))
            .sum()
    }

    /// The signal indices, least significant first.
    pub fn signals(&self) -> impl Iterator<Item = usize> + '_ {
        self.signal[..usize::from(self.n)]
            .iter()
            .map(|&s| usize::from(s))
    }

    fn parts(&self) -> impl Iterator<Item = (usize, u32, u32)> + '_ {
        let mut shift = 0;
        (0..usize::from(self.n)).map(move |k| {
            let w = u32::from(self.width[k]);
            let p = (usize::from(self.signal[k]), w, shift);
            shift += w;
            p
        })
    }

    /// The value in `data` (at least the message's length).
    pub fn read(&self, msg: &Message, data: &[u8]) -> u16 {
        self.parts()
            .map(|(s, _, shift)| (msg.raw(data, s).unwrap_or(0) << shift) as u16)
            .fold(0, |a, b| a | b)
    }

    /// Write `value` into the fields of `data` (at least the message's length).
    pub fn write(&self, msg: &Message, data: &mut [u8], value: u16) {
        for (s, w, shift) in self.parts() {
            let part = (u64::from(value) >> shift) & ((1u64 << w) - 1);
            msg.write_raw(data, s, part);
        }
    }

    /// The payload bytes the fields cover as a bit set (bit `i` = byte `i`), when they cover
    /// whole bytes only.
    pub(crate) fn whole_bytes(&self, msg: &Message) -> Option<u64> {
        let mut bytes = 0u64;
        let mut bits = [0u64; MAX_PAYLOAD / 8];
        for s in self.signals() {
            for (a, b) in bits.iter_mut().zip(msg.signals[s].layout.payload_bits()) {
                *a |= b;
            }
        }
        for (w, word) in bits.iter().enumerate() {
            for k in 0..8 {
                match (word >> (8 * k)) & 0xFF {
                    0 => {}
                    0xFF => bytes |= 1 << (8 * w + k),
                    _ => return None,
                }
            }
        }
        Some(bytes)
    }
}
