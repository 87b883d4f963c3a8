//! Worst-case bus load of a network's cyclic messages.
//!
//! A classic CAN data frame with `n` data bytes has 47 + 8n bits (11-bit identifier) or
//! 67 + 8n bits (29-bit identifier) including the 3-bit interframe space. Bit stuffing inserts
//! at most one bit per 4 after the first of the 34 + 8n (54 + 8n) stuffed bits, SOF through
//! CRC, so the worst case is 55 + 10n bits (standard) or 80 + 10n bits (extended): 135 and 160
//! bits for 8 bytes (Davis et al., "Controller Area Network (CAN) schedulability analysis",
//! Real-Time Systems 35, 2007, eq. 1).

use super::dbc::{Message, Network};

/// [bit] worst-case length of a data frame with `len` bytes, stuff bits and interframe space
/// included.
pub fn frame_bits_worst_case(len: usize, extended: bool) -> u32 {
    let n = len.min(8) as u32;
    if extended {
        80 + 10 * n
    } else {
        55 + 10 * n
    }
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
    let bits = frame_bits_worst_case(m.len, m.extended);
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
    }

    #[test]
    fn embedded_network_stays_well_under_60_percent() {
        let l = bus_load(&Network::embedded(), 500_000.0);
        assert_eq!(l.acyclic, 0);
        assert!((l.frames_per_s - 1910.0).abs() < 1e-9, "{l:?}");
        assert!((l.load - 0.5157).abs() < 1e-4, "{l:?}");
    }
}
