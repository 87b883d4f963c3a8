//! One compiled DBC signal: where its bits sit in the payload, how raw bits become a physical
//! value and back.
//!
//! A signal is compiled once into a shift and a mask on a 64-bit view of the payload: Intel
//! (little-endian, `@1`) signals read the payload as a little-endian `u64`, Motorola
//! (big-endian, `@0`) signals as a big-endian `u64`. Decoding a signal is then one shift and
//! one mask, whatever its start bit, length or byte order.
//!
//! Bit numbering follows the DBC convention: bit `8*i + j` is bit `j` (LSB = 0) of payload
//! byte `i`. An Intel start bit names the signal's least significant bit; a Motorola start bit
//! names its most significant bit, and the signal continues towards less significant bits of
//! the same byte, then on bit 7 of the next byte ("sawtooth" numbering). In MSB0 numbering
//! (`8*floor(s/8) + 7 - s%8`) a Motorola signal is `size` consecutive bits starting at its MSB.

/// Byte order of a signal (`@1` Intel, `@0` Motorola in DBC syntax).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteOrder {
    /// Little-endian (`@1`): the start bit is the least significant bit.
    Intel,
    /// Big-endian (`@0`): the start bit is the most significant bit, sawtooth numbering.
    Motorola,
}

/// How the raw bits of a signal are interpreted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueType {
    /// Unsigned integer (`+`).
    Unsigned,
    /// Two's complement signed integer (`-`).
    Signed,
    /// IEEE 754 binary32 (`SIG_VALTYPE_ ... : 1`), 32 bits.
    Float32,
    /// IEEE 754 binary64 (`SIG_VALTYPE_ ... : 2`), 64 bits.
    Float64,
}

/// The role of a signal in a multiplexed message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Multiplex {
    /// Present in every frame of its message.
    Plain,
    /// Present only while the multiplexor `switch` (a signal index of the same message) has a
    /// raw value inside one of the inclusive ranges `values`.
    Multiplexed {
        /// Index of the multiplexor signal in [`crate::can::dbc::Message::signals`].
        switch: usize,
        /// Inclusive ranges of the multiplexor's raw value for which this signal is present.
        values: Vec<(u64, u64)>,
    },
}

/// The most payload bytes a message can have (CAN FD).
pub const MAX_PAYLOAD: usize = 64;

/// Where a signal's bits are.
///
/// In a message of at most 8 bytes (`wide == false`, `base == 0`): `raw = (word >> shift) &
/// mask`, with `word` the whole payload read as a little-endian (Intel) or big-endian
/// (Motorola) `u64`, so one pair of views serves every signal of a frame. In a longer (CAN FD)
/// message (`wide == true`): the same rule on a 128-bit window of the payload that starts at
/// byte `base`, the signal's first byte (Intel: the byte of its LSB; Motorola: the byte of its
/// MSB); any signal of up to 64 bits fits in the 16 bytes from there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    /// [bit] right shift of the payload word (or window).
    pub(crate) shift: u32,
    /// Mask of `size` low bits.
    pub(crate) mask: u64,
    /// Read the payload as a big-endian word (Motorola).
    pub(crate) motorola: bool,
    /// The message is longer than 8 bytes: use the window at `base`.
    pub(crate) wide: bool,
    /// [byte] first payload byte of the window (0 unless `wide`).
    pub(crate) base: u8,
}

impl Layout {
    /// Compile a layout; `None` when the signal does not fit in `len_bytes` (at most
    /// [`MAX_PAYLOAD`]).
    pub(crate) fn new(
        order: ByteOrder,
        start_bit: u32,
        size: u32,
        len_bytes: usize,
    ) -> Option<Self> {
        if len_bytes > MAX_PAYLOAD || size == 0 || size > 64 {
            return None;
        }
        let total = 8 * u32::try_from(len_bytes).ok()?;
        let mask = if size == 64 {
            u64::MAX
        } else {
            (1u64 << size) - 1
        };
        let wide = len_bytes > 8;
        let (word_bits, base) = if wide { (128, start_bit / 8) } else { (64, 0) };
        match order {
            ByteOrder::Intel => {
                if start_bit + size > total {
                    return None;
                }
                Some(Layout {
                    shift: start_bit - 8 * base,
                    mask,
                    motorola: false,
                    wide,
                    base: base as u8,
                })
            }
            ByteOrder::Motorola => {
                // MSB0 index of the most significant bit, then `size` consecutive MSB0 bits.
                let msb0 = 8 * (start_bit / 8) + 7 - start_bit % 8;
                if msb0 + size > total {
                    return None;
                }
                // In the big-endian word, MSB0 index k (counted from the word's first byte)
                // is bit word_bits - 1 - k; the signal's LSB has index msb0 + size - 1.
                Some(Layout {
                    shift: word_bits - (msb0 - 8 * base) - size,
                    mask,
                    motorola: true,
                    wide,
                    base: base as u8,
                })
            }
        }
    }

    /// The signal's bits in the common numbering (bit `8*i + j` = byte i, bit j) of a payload
    /// of at most 8 bytes.
    pub(crate) fn payload_mask(&self) -> u64 {
        debug_assert!(!self.wide);
        let m = self.mask << self.shift;
        if self.motorola {
            m.swap_bytes()
        } else {
            m
        }
    }

    /// The signal's bits in any payload: bit `j` of byte `i` is bit `(8*i + j) % 64` of word
    /// `(8*i + j) / 64`. For overlap checks when a DBC is compiled.
    pub(crate) fn payload_bits(&self) -> [u64; MAX_PAYLOAD / 8] {
        let mut bits = [0u64; MAX_PAYLOAD / 8];
        if !self.wide {
            bits[0] = self.payload_mask();
            return bits;
        }
        let m = u128::from(self.mask) << self.shift;
        let window = if self.motorola {
            m.to_be_bytes()
        } else {
            m.to_le_bytes()
        };
        for (k, &b) in window.iter().enumerate() {
            let i = usize::from(self.base) + k;
            if i < MAX_PAYLOAD {
                bits[i / 8] |= u64::from(b) << (8 * (i % 8));
            }
        }
        bits
    }

    /// Extract the raw bits from the two views of a payload of at most 8 bytes.
    #[inline]
    pub(crate) fn extract(&self, le: u64, be: u64) -> u64 {
        let word = if self.motorola { be } else { le };
        (word >> self.shift) & self.mask
    }

    /// OR the raw bits into the matching view of a payload of at most 8 bytes (the views are
    /// merged afterwards).
    #[inline]
    pub(crate) fn insert(&self, raw: u64, le: &mut u64, be: &mut u64) {
        let word = if self.motorola { be } else { le };
        *word |= (raw & self.mask) << self.shift;
    }

    /// The 16-byte window of a wide layout, read in the signal's byte order.
    #[inline]
    fn window(&self, data: &[u8]) -> u128 {
        let mut buf = [0u8; 16];
        let from = usize::from(self.base).min(data.len());
        let n = (data.len() - from).min(16);
        buf[..n].copy_from_slice(&data[from..from + n]);
        if self.motorola {
            u128::from_be_bytes(buf)
        } else {
            u128::from_le_bytes(buf)
        }
    }

    /// Raw bits of the signal in `data` (the payload, at least as long as the message).
    #[inline]
    pub(crate) fn read(&self, data: &[u8]) -> u64 {
        if self.wide {
            ((self.window(data) >> self.shift) as u64) & self.mask
        } else {
            let (le, be) = views(data);
            self.extract(le, be)
        }
    }

    /// Overwrite the signal's bits in `data` (the payload, at least as long as the message)
    /// with `raw`, leaving every other bit alone.
    #[inline]
    pub(crate) fn write(&self, data: &mut [u8], raw: u64) {
        if self.wide {
            let m = u128::from(self.mask) << self.shift;
            let w = (self.window(data) & !m) | ((u128::from(raw & self.mask) << self.shift) & m);
            let bytes = if self.motorola {
                w.to_be_bytes()
            } else {
                w.to_le_bytes()
            };
            let from = usize::from(self.base).min(data.len());
            let n = (data.len() - from).min(16);
            data[from..from + n].copy_from_slice(&bytes[..n]);
        } else {
            let n = data.len().min(8);
            let (le, _) = views(&data[..n]);
            let (mut l, mut b) = (0u64, 0u64);
            self.insert(raw, &mut l, &mut b);
            // Both views describe the same bytes: bring the Motorola view into Intel numbering.
            let bits = l | b.swap_bytes();
            let merged = (le & !self.payload_mask()) | bits;
            data[..n].copy_from_slice(&merged.to_le_bytes()[..n]);
        }
    }
}

/// Read up to 8 payload bytes as the little- and big-endian views.
#[inline]
pub(crate) fn views(data: &[u8]) -> (u64, u64) {
    let mut buf = [0u8; 8];
    let n = data.len().min(8);
    buf[..n].copy_from_slice(&data[..n]);
    (u64::from_le_bytes(buf), u64::from_be_bytes(buf))
}

/// Merge the two views back into payload bytes (`out` gets `min(out.len(), 8)` bytes).
#[inline]
pub(crate) fn merge(le: u64, be: u64, out: &mut [u8]) {
    let a = le.to_le_bytes();
    let b = be.to_be_bytes();
    for (i, o) in out.iter_mut().take(8).enumerate() {
        *o = a[i] | b[i];
    }
}

/// A compiled signal of a [`crate::can::dbc::Message`].
#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    /// Signal name as in the DBC.
    pub name: String,
    /// [bit] start bit as written in the DBC (Intel: LSB; Motorola: MSB, sawtooth numbering).
    pub start_bit: u32,
    /// [bit] length, 1 to 64.
    pub size: u32,
    /// Byte order.
    pub byte_order: ByteOrder,
    /// Interpretation of the raw bits.
    pub value_type: ValueType,
    /// [unit/raw] physical = raw * factor + offset.
    pub factor: f64,
    /// [unit] physical = raw * factor + offset.
    pub offset: f64,
    /// [unit] smallest physical value the DBC allows (encode clamps to it unless min == max).
    pub min: f64,
    /// [unit] largest physical value the DBC allows (encode clamps to it unless min == max).
    pub max: f64,
    /// Physical unit as written in the DBC (`"rad/s"`, `"deg"`, ...).
    pub unit: String,
    /// Receiving nodes.
    pub receivers: Vec<String>,
    /// Multiplexing role.
    pub multiplex: Multiplex,
    /// This signal is a multiplexor (`M`) for other signals of its message.
    pub is_multiplexor: bool,
    /// Value table (`VAL_`): raw value and its label.
    pub choices: Vec<(i64, String)>,
    /// `CM_` comment, if any.
    pub comment: Option<String>,
    pub(crate) layout: Layout,
}

impl Signal {
    /// Raw bits of this signal from the payload views.
    #[inline]
    pub(crate) fn raw(&self, le: u64, be: u64) -> u64 {
        self.layout.extract(le, be)
    }

    /// Raw bits of this signal in a payload at least as long as its message.
    #[inline]
    pub(crate) fn raw_in(&self, data: &[u8]) -> u64 {
        self.layout.read(data)
    }

    /// The raw bits as a number before scaling: sign-extended for signed signals, the IEEE
    /// value for float signals.
    #[inline]
    pub fn raw_value(&self, raw: u64) -> f64 {
        match self.value_type {
            ValueType::Unsigned => raw as f64,
            ValueType::Signed => sign_extend(raw, self.size) as f64,
            ValueType::Float32 => f64::from(f32::from_bits(raw as u32)),
            ValueType::Float64 => f64::from_bits(raw),
        }
    }

    /// Physical value of raw bits: `raw_value * factor + offset`.
    #[inline]
    pub fn physical(&self, raw: u64) -> f64 {
        self.raw_value(raw) * self.factor + self.offset
    }

    /// The value a multiplexor's raw bits select with: the raw value of an unsigned
    /// multiplexor, the sign-extended one of a signed multiplexor (`None` when negative: the
    /// DBC's multiplexer values are non-negative, so it selects nothing).
    #[inline]
    pub fn selector(&self, raw: u64) -> Option<u64> {
        match self.value_type {
            ValueType::Signed => u64::try_from(sign_extend(raw, self.size)).ok(),
            _ => Some(raw),
        }
    }

    /// The label of a raw value in the value table, if any.
    pub fn label(&self, raw: i64) -> Option<&str> {
        self.choices
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, l)| l.as_str())
    }

    /// Whether the DBC range `[min, max]` applies (a DBC writes `[0|0]` for "no range").
    pub fn has_range(&self) -> bool {
        self.min < self.max
    }

    /// [unit] one raw step of an integer signal (`|factor|`); 0 for float signals.
    pub fn resolution(&self) -> f64 {
        match self.value_type {
            ValueType::Unsigned | ValueType::Signed => self.factor.abs(),
            ValueType::Float32 | ValueType::Float64 => 0.0,
        }
    }

    /// Raw bits for a physical value, clamped to the DBC range and to what the bits can hold.
    /// Returns the bits and whether the value was clamped. `value` must not be NaN.
    pub fn to_raw(&self, value: f64) -> (u64, bool) {
        let mut clamped = false;
        let mut v = value;
        if self.has_range() {
            if v < self.min {
                v = self.min;
                clamped = true;
            } else if v > self.max {
                v = self.max;
                clamped = true;
            }
        }
        let scaled = if self.factor != 0.0 {
            (v - self.offset) / self.factor
        } else {
            0.0
        };
        match self.value_type {
            ValueType::Float32 => {
                let f = scaled as f32;
                if f.is_infinite() && scaled.is_finite() {
                    clamped = true;
                }
                (u64::from(f.to_bits()), clamped)
            }
            ValueType::Float64 => (scaled.to_bits(), clamped),
            ValueType::Unsigned => {
                let r = scaled.round();
                let max = if self.size == 64 {
                    u64::MAX as f64
                } else {
                    ((1u64 << self.size) - 1) as f64
                };
                if r < 0.0 {
                    (0, true)
                } else if r >= max {
                    // `max as f64` may round up for 64-bit signals: saturate on `>=`.
                    (
                        if self.size == 64 {
                            u64::MAX
                        } else {
                            (1u64 << self.size) - 1
                        },
                        clamped || r > max,
                    )
                } else {
                    (r as u64, clamped)
                }
            }
            ValueType::Signed => {
                let r = scaled.round();
                let (lo, hi) = if self.size == 64 {
                    (i64::MIN, i64::MAX)
                } else {
                    (-(1i64 << (self.size - 1)), (1i64 << (self.size - 1)) - 1)
                };
                let i = if r < lo as f64 {
                    clamped = true;
                    lo
                } else if r >= hi as f64 {
                    clamped |= r > hi as f64;
                    hi
                } else {
                    r as i64
                };
                (i as u64 & self.layout.mask, clamped)
            }
        }
    }
}

/// Sign-extend the low `size` bits of `raw`.
#[inline]
pub(crate) fn sign_extend(raw: u64, size: u32) -> i64 {
    if size >= 64 {
        raw as i64
    } else {
        let s = 64 - size;
        ((raw << s) as i64) >> s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motorola_layout_matches_msb0_rule() {
        // 16-bit Motorola signal starting at bit 7: bytes 0 and 1, byte 0 most significant.
        let l = Layout::new(ByteOrder::Motorola, 7, 16, 8).unwrap();
        let (le, be) = views(&[0x12, 0x34, 0, 0, 0, 0, 0, 0]);
        assert_eq!(l.extract(le, be), 0x1234);
        // 12 bits starting at bit 27 (byte 3 low nibble, then byte 4).
        let l = Layout::new(ByteOrder::Motorola, 27, 12, 8).unwrap();
        let (le, be) = views(&[0, 0, 0, 0xAB, 0xCD, 0, 0, 0]);
        assert_eq!(l.extract(le, be), 0xBCD);
        assert_eq!(l.payload_mask(), 0x0000_00FF_0F00_0000);
    }

    #[test]
    fn intel_layout_crosses_bytes() {
        let l = Layout::new(ByteOrder::Intel, 13, 13, 8).unwrap();
        let data = [0u8, 0xE0, 0xFF, 0x03, 0, 0, 0, 0];
        let (le, be) = views(&data);
        assert_eq!(l.extract(le, be), 0x1FFF);
        assert_eq!(l.payload_mask(), 0x03FF_E000);
    }

    #[test]
    fn layouts_that_do_not_fit_are_rejected() {
        assert!(Layout::new(ByteOrder::Intel, 60, 8, 8).is_none());
        assert!(Layout::new(ByteOrder::Intel, 0, 9, 1).is_none());
        assert!(Layout::new(ByteOrder::Motorola, 0, 2, 8).is_some()); // bits 0, then byte 1 bit 7
        assert!(Layout::new(ByteOrder::Motorola, 56, 2, 8).is_none()); // runs past byte 7
        assert!(Layout::new(ByteOrder::Motorola, 7, 64, 8).is_some());
        assert!(Layout::new(ByteOrder::Intel, 0, 0, 8).is_none());
        assert!(Layout::new(ByteOrder::Intel, 0, 65, 8).is_none());
    }

    #[test]
    fn sign_extension() {
        assert_eq!(sign_extend(0xFFF, 12), -1);
        assert_eq!(sign_extend(0x800, 12), -2048);
        assert_eq!(sign_extend(0x7FF, 12), 2047);
        assert_eq!(sign_extend(u64::MAX, 64), -1);
    }
}
