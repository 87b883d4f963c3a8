//! Worst-case bus load of a network's cyclic messages.
//!
//! A classic CAN data frame with `n` data bytes has 47 + 8n bits (11-bit identifier) or
//! 67 + 8n bits (29-bit identifier) including the 3-bit interframe space. Bit stuffing inserts
//! at most one bit per 4 after the first of the 34 + 8n (54 + 8n) stuffed bits, SOF through
//! CRC, so the worst case is 55 + 10n bits (standard) or 80 + 10n bits (extended): 135 and 160
//! bits for 8 bytes (Davis et al., "Controller Area Network (CAN) schedulability analysis",
//! Real-Time Systems 35, 2007, eq. 1).
//!
//! A CAN FD frame (ISO 11898-1:2015) has 22 (11-bit identifier) or 41 (29-bit) header bits
//! from SOF through the DLC, then the data, all dynamically stuffed (at most one stuff bit per
//! 4 after the first); then the stuff count and CRC (4 + 17 bits up to 16 data bytes, 4 + 21
//! above) with their fixed stuff bits (6 or 7), CRC and ACK delimiters, ACK slot, 7 bits of
//! end of frame and 3 of interframe space. The figures here count every bit at the nominal
//! bit rate, as a frame without bit-rate switching has them: an upper bound for a frame that
//! switches (BRS), whose data phase runs faster.

use super::dbc::{Message, Network};
use super::frame::is_fd_len;

/// [bit] worst-case length of a classic data frame with `len` bytes (at most 8 count), stuff
/// bits and interframe space included.
pub fn frame_bits_worst_case(len: usize, extended: bool) -> u32 {
    let n = len.min(8) as u32;
    if extended {
        80 + 10 * n
    } else {
        55 + 10 * n
    }
}

/// [bit] worst-case length of a CAN FD data frame carrying `len` bytes (rounded up to the next
/// CAN FD length), every bit at the nominal rate (no bit-rate switch), stuff bits and
/// interframe space included.
pub fn fd_frame_bits_worst_case(len: usize, extended: bool) -> u32 {
    let n = (len.min(64)..=64).find(|&l| is_fd_len(l)).unwrap_or(64) as u32;
    let header = if extended { 41 } else { 22 };
    let stuffed = header + 8 * n;
    let (crc, fixed_stuff) = if n <= 16 { (4 + 17, 6) } else { (4 + 21, 7) };
    stuffed + (stuffed - 1) / 4 + crc + fixed_stuff + 1 + 1 + 1 + 7 + 3
}

/// One message's share of the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MessageLoad {
    /// [1/s] frames per second (1000 / cycle time in ms).
    pub frames_per_s: f64,
    /// [bit] worst-case frame length.
    pub bits: u32,
    /// [-] fraction of the bus, 0..1.
    pub load: f64,
}

/// The load of a message sent every `cycle_time_ms`; `None` when it is not cyclic.
pub fn message_load(m: &Message, bitrate: f64) -> Option<MessageLoad> {
    let cycle = m.cycle_time_ms?;
    let frames_per_s = 1000.0 / f64::from(cycle);
    let bits = if m.fd {
        fd_frame_bits_worst_case(m.len, m.extended)
    } else {
        frame_bits_worst_case(m.len, m.extended)
    };
    Some(MessageLoad {
        frames_per_s,
        bits,
        load: frames_per_s * f64::from(bits) / bitrate,
    })
}

/// Totals over a network.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BusLoad {
    /// [1/s] frames per second of all cyclic messages.
    pub frames_per_s: f64,
    /// [bit/s] worst-case bits per second.
    pub bits_per_s: f64,
    /// [-] worst-case fraction of the bus, 0..1.
    pub load: f64,
    /// Messages without a cycle time (not counted).
    pub acyclic: usize,
}

/// Worst-case load of every cyclic message of `net` at `bitrate` [bit/s].
pub fn bus_load(net: &Network, bitrate: f64) -> BusLoad {
    let mut total = BusLoad::default();
    for m in &net.messages {
        match message_load(m, bitrate) {
            Some(l) => {
                total.frames_per_s += l.frames_per_s;
                total.bits_per_s += l.frames_per_s * f64::from(l.bits);
            }
            None => total.acyclic += 1,
        }
    }
    total.load = total.bits_per_s / bitrate;
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_lengths() {
        assert_eq!(frame_bits_worst_case(8, false), 135);
        assert_eq!(frame_bits_worst_case(0, false), 55);
        assert_eq!(frame_bits_worst_case(8, true), 160);
        // FD, 11-bit, 64 bytes: 22 + 512 stuffed bits + 133 stuff bits + 25 + 7 + 13.
        assert_eq!(fd_frame_bits_worst_case(64, false), 712);
        // 0 bytes: 22 + 5 stuff bits + 21 + 6 + 13.
        assert_eq!(fd_frame_bits_worst_case(0, false), 67);
        // 10 bytes travel as 12; 29-bit header 41 bits.
        assert_eq!(
            fd_frame_bits_worst_case(10, true),
            fd_frame_bits_worst_case(12, true)
        );
        assert_eq!(
            fd_frame_bits_worst_case(12, true),
            41 + 96 + 34 + 21 + 6 + 13
        );
    }

    #[test]
    fn embedded_network_stays_well_under_60_percent() {
        let l = bus_load(&Network::embedded(), 500_000.0);
        assert_eq!(l.acyclic, 0);
        assert!((l.frames_per_s - 1910.0).abs() < 1e-9, "{l:?}");
        assert!((l.load - 0.5157).abs() < 1e-4, "{l:?}");
    }
}
