//! The checksum arithmetic of the E2E schemes ([`crate::can::e2e`]), over plain bytes: the
//! CRCs (table-driven, every parameter from the CRC catalogue) and the simple checksums
//! vehicle networks use in 4- and 8-bit fields.
//!
//! | function | parameters | check value of `"123456789"` |
//! |---|---|---|
//! | [`CRC8_SAE_J1850`] | poly 0x1D, init 0xFF, xor-out 0xFF, not reflected | 0x4B |
//! | [`CRC8_SAE_J1850_ZERO`] (CRC-8/GSM-A; AUTOSAR E2E Profile 1) | poly 0x1D, init 0x00, xor-out 0x00 | 0x37 |
//! | [`CRC8_H2F`] (CRC-8/AUTOSAR; E2E Profile 2) | poly 0x2F, init 0xFF, xor-out 0xFF | 0xDF |
//! | [`CRC16_CCITT_FALSE`] (CRC-16/IBM-3740; E2E Profile 5) | poly 0x1021, init 0xFFFF, xor-out 0 | 0x29B1 |
//!
//! The simple checksums of a `width`-bit field (1 to 8 bits):
//! * [`xor_fold`]: the XOR of the bytes, folded to `width` bits by XOR-ing its `width`-bit
//!   pieces (for 4 bits: the XOR of every nibble);
//! * [`nibble_sum_complement`]: a constant (0: the value that makes the sum of every nibble,
//!   checksum included, a multiple of 2^`width`; for 4 bits `(16 - sum % 16) % 16`) less the
//!   sum of every nibble;
//! * [`byte_sum`]: a constant plus the sum of the bytes;
//! * [`bit_count_xor`]: the number of set bits XOR a constant, in `width` bits.

/// A CRC of up to 16 bits, not reflected, table-driven (one lookup per byte).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Crc<const W: u32> {
    table: [u16; 256],
    init: u16,
    xor_out: u16,
}

impl<const W: u32> Crc<W> {
    /// The CRC of width `W` (8 or 16) with polynomial `poly` (without the top bit).
    pub const fn new(poly: u16, init: u16, xor_out: u16) -> Self {
        let top: u16 = 1 << (W - 1);
        let mask: u16 = if W == 16 { u16::MAX } else { (1 << W) - 1 };
        let mut table = [0u16; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = (i as u16) << (W - 8);
            let mut k = 0;
            while k < 8 {
                c = if c & top != 0 {
                    ((c << 1) ^ poly) & mask
                } else {
                    (c << 1) & mask
                };
                k += 1;
            }
            table[i] = c;
            i += 1;
        }
        Crc {
            table,
            init,
            xor_out,
        }
    }

    /// The register before any byte.
    #[inline]
    pub fn start(&self) -> u16 {
        self.init
    }

    /// The register after one more byte.
    #[inline]
    pub fn step(&self, reg: u16, byte: u8) -> u16 {
        let mask: u16 = if W == 16 { u16::MAX } else { (1 << W) - 1 };
        let idx = ((reg >> (W - 8)) as u8) ^ byte;
        ((reg << 8) & mask) ^ self.table[usize::from(idx)]
    }

    /// The CRC of a register after the last byte.
    #[inline]
    pub fn finish(&self, reg: u16) -> u16 {
        reg ^ self.xor_out
    }

    /// The CRC of `bytes`.
    pub fn checksum(&self, bytes: impl IntoIterator<Item = u8>) -> u16 {
        self.finish(bytes.into_iter().fold(self.start(), |r, b| self.step(r, b)))
    }
}

/// CRC-8/SAE-J1850: tvgw's own network.
pub static CRC8_SAE_J1850: Crc<8> = Crc::new(0x1D, 0xFF, 0xFF);
/// CRC-8/GSM-A: the SAE-J1850 polynomial from 0 without final XOR, as AUTOSAR E2E Profile 1
/// computes it.
pub static CRC8_SAE_J1850_ZERO: Crc<8> = Crc::new(0x1D, 0x00, 0x00);
/// CRC-8/AUTOSAR (polynomial 0x2F, "8H2F"): AUTOSAR E2E Profile 2.
pub static CRC8_H2F: Crc<8> = Crc::new(0x2F, 0xFF, 0xFF);
/// CRC-16/CCITT-FALSE (CRC-16/IBM-3740): AUTOSAR E2E Profile 5.
pub static CRC16_CCITT_FALSE: Crc<16> = Crc::new(0x1021, 0xFFFF, 0x0000);

/// The low `width` bits (1 to 31; the callers pass 1 to 16).
fn mask(width: u32) -> u32 {
    (1 << width) - 1
}

/// XOR of `bytes` folded to `width` bits (1 to 8).
pub fn xor_fold(bytes: impl IntoIterator<Item = u8>, width: u32) -> u8 {
    let x = u32::from(bytes.into_iter().fold(0u8, |a, b| a ^ b));
    let w = width.clamp(1, 8);
    let mut folded = 0;
    let mut rest = x;
    while rest != 0 {
        folded ^= rest & mask(w);
        rest >>= w;
    }
    folded as u8
}

/// `constant` less the sum of every nibble of `bytes`, in `width` bits (1 to 8). With
/// `constant` 0 the value that makes the sum of every nibble, checksum included, a multiple
/// of 2^`width`; Honda's and PSA's schemes start from a constant of their own.
pub fn nibble_sum_complement(bytes: impl IntoIterator<Item = u8>, constant: u32, width: u32) -> u8 {
    let sum: u32 = bytes
        .into_iter()
        .map(|b| u32::from(b & 0x0F) + u32::from(b >> 4))
        .sum();
    (constant.wrapping_sub(sum) & mask(width.clamp(1, 8))) as u8
}

/// `constant` plus the sum of `bytes`, in `width` bits (1 to 8).
pub fn byte_sum(bytes: impl IntoIterator<Item = u8>, constant: u32, width: u32) -> u8 {
    let sum: u32 = bytes.into_iter().map(u32::from).sum();
    (constant.wrapping_add(sum) & mask(width.clamp(1, 8))) as u8
}

/// The number of set bits of `bytes` XOR `constant`, in `width` bits (1 to 8).
pub fn bit_count_xor(bytes: impl IntoIterator<Item = u8>, constant: u8, width: u32) -> u8 {
    let n: u32 = bytes.into_iter().map(u8::count_ones).sum();
    ((n ^ u32::from(constant)) & mask(width.clamp(1, 8))) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    const CHECK: &[u8] = b"123456789";

    /// Bit by bit, from the catalogue's definition: the reference for the tables.
    fn crc_bitwise(width: u32, poly: u32, init: u32, xor_out: u32, bytes: &[u8]) -> u32 {
        let top = 1u32 << (width - 1);
        let m = mask(width);
        let mut reg = init;
        for &b in bytes {
            reg ^= u32::from(b) << (width - 8);
            for _ in 0..8 {
                reg = if reg & top != 0 {
                    ((reg << 1) ^ poly) & m
                } else {
                    (reg << 1) & m
                };
            }
        }
        reg ^ xor_out
    }

    #[test]
    fn crc_catalogue_check_values() {
        assert_eq!(CRC8_SAE_J1850.checksum(CHECK.iter().copied()), 0x4B);
        assert_eq!(CRC8_SAE_J1850_ZERO.checksum(CHECK.iter().copied()), 0x37);
        assert_eq!(CRC8_H2F.checksum(CHECK.iter().copied()), 0xDF);
        assert_eq!(CRC16_CCITT_FALSE.checksum(CHECK.iter().copied()), 0x29B1);
        // The AUTOSAR CRC library's examples (SWS CRCLibrary, section 7.2): each data
        // vector with its SAE-J1850, 8H2F and CCITT-FALSE results.
        let examples: [(&[u8], u8, u8, u16); 7] = [
            (&[0x00, 0x00, 0x00, 0x00], 0x59, 0x12, 0x84C0),
            (&[0xF2, 0x01, 0x83], 0x37, 0xC2, 0xD374),
            (&[0x0F, 0xAA, 0x00, 0x55], 0x79, 0xC6, 0x2023),
            (&[0x00, 0xFF, 0x55, 0x11], 0xB8, 0x77, 0xB8F9),
            (
                &[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF],
                0xCB,
                0x11,
                0xF53F,
            ),
            (&[0x92, 0x6B, 0x55], 0x8C, 0x33, 0x0745),
            (&[0xFF, 0xFF, 0xFF, 0xFF], 0x74, 0x6C, 0x1D0F),
        ];
        for (data, j1850, h2f, ccitt) in examples {
            let d = data.iter().copied();
            assert_eq!(
                CRC8_SAE_J1850.checksum(d.clone()),
                u16::from(j1850),
                "{data:02X?}"
            );
            assert_eq!(CRC8_H2F.checksum(d.clone()), u16::from(h2f), "{data:02X?}");
            assert_eq!(CRC16_CCITT_FALSE.checksum(d), ccitt, "{data:02X?}");
        }
    }

    /// The tables are built at compile time; built at run time they are the same.
    #[test]
    fn tables_built_at_run_time_are_the_same() {
        use std::hint::black_box;
        let crc8 = Crc::<8>::new(black_box(0x1D), black_box(0xFF), black_box(0xFF));
        assert_eq!(crc8.table, CRC8_SAE_J1850.table);
        let crc16 = Crc::<16>::new(black_box(0x1021), black_box(0xFFFF), black_box(0));
        assert_eq!(crc16.table, CRC16_CCITT_FALSE.table);
    }

    #[test]
    fn tables_match_the_bitwise_definition() {
        let mut seed = 0x1234_5678u32;
        for len in 0..40 {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    (seed >> 16) as u8
                })
                .collect();
            let b = bytes.iter().copied();
            assert_eq!(
                u32::from(CRC8_SAE_J1850.checksum(b.clone())),
                crc_bitwise(8, 0x1D, 0xFF, 0xFF, &bytes)
            );
            assert_eq!(
                u32::from(CRC8_H2F.checksum(b.clone())),
                crc_bitwise(8, 0x2F, 0xFF, 0xFF, &bytes)
            );
            assert_eq!(
                u32::from(CRC16_CCITT_FALSE.checksum(b)),
                crc_bitwise(16, 0x1021, 0xFFFF, 0, &bytes)
            );
        }
    }

    #[test]
    fn simple_checksums_by_their_definitions() {
        // XOR of "123456789" is 0x31; folded to 4 bits 3 ^ 1 = 2.
        assert_eq!(xor_fold(CHECK.iter().copied(), 8), 0x31);
        assert_eq!(xor_fold(CHECK.iter().copied(), 4), 0x2);
        assert_eq!(xor_fold([0xA5, 0x0F], 4), 0xA ^ 0xA);
        // Nibbles of "123456789": 3 * 9 + (1 + ... + 9) = 72; 72 % 16 = 8 -> 8; in 8 bits 184.
        assert_eq!(nibble_sum_complement(CHECK.iter().copied(), 0, 4), 8);
        assert_eq!(nibble_sum_complement(CHECK.iter().copied(), 0, 8), 184);
        assert_eq!(nibble_sum_complement([0x00; 8], 0, 4), 0);
        // The sum of every nibble including the checksum is a multiple of 16.
        for seed in 0u8..=255 {
            let bytes = [seed, seed.wrapping_mul(3), 0x5A, !seed];
            let c = nibble_sum_complement(bytes, 0, 4);
            let total: u32 = bytes
                .iter()
                .map(|b| u32::from(b & 15) + u32::from(b >> 4))
                .sum::<u32>()
                + u32::from(c);
            assert_eq!(total % 16, 0);
        }
        // "123456789" has 0x31..0x39 -> 3, 3, 4, 3, 4, 4, 5, 3, 4 = 33 set bits.
        assert_eq!(bit_count_xor(CHECK.iter().copied(), 0, 8), 33);
        assert_eq!(bit_count_xor(CHECK.iter().copied(), 9, 4), (33 ^ 9) & 15);
    }
}
