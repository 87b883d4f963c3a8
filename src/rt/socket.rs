//! SocketCAN transport: a thin shell over the `socketcan` crate for classic CAN raw sockets.
//!
//! What it adds to a bare socket is what a gateway needs at the bus edge:
//! - kernel acceptance filters for exactly the IDs the signal map subscribes to, so the
//!   process never wakes for traffic it does not use;
//! - CAN error frames (bus-off, controller problems, protocol violations) delivered as
//!   [`BusError`] values next to the data frames, never mistaken for data;
//! - a receive timestamp per frame, taken by the kernel when the frame entered the socket
//!   layer (`SO_TIMESTAMPNS`), not when user space got around to reading it;
//! - sends that tell a full transmit queue (`ENOBUFS`) apart from other failures, and
//!   counters for all of it ([`BusCounters`]) that any thread may read.
//!
//! Frames cross this edge as [`embedded_can::Frame`] values: the codec's own frame type or
//! any other implementation converts in and out through [`to_socketcan`] and [`from_socketcan`],
//! so nothing past this module depends on socketcan's types.

use std::io;
use std::time::{Duration, SystemTime};

use embedded_can::Frame as _;
use socketcan::{CanFilter, CanSocket, Socket, SocketOptions};

use super::transport::{
    bump, BusCounters, BusCountersSnapshot, BusError, Received, Transport, TransportError,
};
use crate::can::frame::raw_id;
use crate::can::CanFrame;

/// `CAN_EFF_FLAG`: the ID word carries a 29-bit extended identifier.
const EFF_FLAG: u32 = 0x8000_0000;
/// `CAN_RTR_FLAG`: remote transmission request.
const RTR_FLAG: u32 = 0x4000_0000;
/// `CAN_SFF_MASK`: an 11-bit standard identifier.
const SFF_MASK: u32 = 0x0000_07FF;
/// `CAN_EFF_MASK`: a 29-bit extended identifier.
const EFF_MASK: u32 = 0x1FFF_FFFF;
/// `CAN_ERR_BUSOFF`: the controller went bus-off.
const ERR_BUSOFF: u32 = 0x0000_0040;
/// `CAN_ERR_RESTARTED`: the controller restarted after bus-off.
const ERR_RESTARTED: u32 = 0x0000_0100;

/// One identifier to accept, as the kernel filter sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IdFilter {
    /// The identifier: 11 bits when `extended` is false, else 29 bits.
    pub id: u32,
    /// 29-bit (extended) identifier.
    pub extended: bool,
}

impl IdFilter {
    /// The kernel filter that accepts exactly this identifier in this format, data frames only
    /// (a remote frame with the same ID is not a sample of the signal).
    fn to_kernel(self) -> CanFilter {
        if self.extended {
            CanFilter::new(
                (self.id & EFF_MASK) | EFF_FLAG,
                EFF_MASK | EFF_FLAG | RTR_FLAG,
            )
        } else {
            CanFilter::new(self.id & SFF_MASK, SFF_MASK | EFF_FLAG | RTR_FLAG)
        }
    }
}

/// How to open a [`CanBus`].
#[derive(Clone, Debug)]
pub struct BusOptions {
    /// Identifiers to receive. `None`: every frame. `Some(&[])`: no data frames at all (a
    /// transmit-only socket, whose receive queue then never fills).
    pub filters: Option<Vec<IdFilter>>,
    /// Receive CAN error frames (all error classes) as [`Received::Error`].
    pub error_frames: bool,
    /// Receive the frames this socket sends itself (off in a gateway; useful in tests).
    pub recv_own: bool,
    /// How long [`CanBus::recv`] blocks before it returns `Ok(None)`; `None` blocks forever.
    /// A receive thread uses it to notice a stop request.
    pub recv_timeout: Option<Duration>,
}

impl Default for BusOptions {
    fn default() -> Self {
        Self {
            filters: None,
            error_frames: true,
            recv_own: false,
            recv_timeout: Some(Duration::from_millis(100)),
        }
    }
}

/// A raw classic-CAN socket bound to one interface.
///
/// `recv` and `send` take `&self`: one thread may block in `recv` while another sends on the
/// same socket. A gateway usually opens two, a filtered receive socket and a transmit socket
/// with no filters (`Some(vec![])`) so that its receive queue never fills.
#[derive(Debug)]
pub struct CanBus {
    socket: CanSocket,
    iface: String,
    counters: BusCounters,
}

impl CanBus {
    /// Open a raw socket on `iface` with `options`.
    pub fn open(iface: &str, options: &BusOptions) -> Result<CanBus, TransportError> {
        let socket = CanSocket::open(iface).map_err(|source| TransportError::Open {
            iface: iface.to_string(),
            source,
        })?;
        let set = |option: &'static str, r: io::Result<()>| {
            r.map_err(|source| TransportError::SetOption {
                iface: iface.to_string(),
                option,
                source,
            })
        };
        match &options.filters {
            None => set("the accept-all filter", socket.set_filter_accept_all())?,
            Some(f) if f.is_empty() => set("the drop-all filter", socket.set_filter_drop_all())?,
            Some(f) => {
                let kernel: Vec<CanFilter> = f.iter().map(|f| f.to_kernel()).collect();
                set("the receive filters", socket.set_filters(&kernel))?;
            }
        }
        if options.error_frames {
            set("the error filter", socket.set_error_filter_accept_all())?;
        } else {
            set("the error filter", socket.set_error_filter_drop_all())?;
        }
        set(
            "CAN_RAW_RECV_OWN_MSGS",
            socket.set_recv_own_msgs(options.recv_own),
        )?;
        set("SO_TIMESTAMPNS", socket.set_recv_timestamp(true))?;
        set(
            "the receive timeout",
            socket.set_read_timeout(options.recv_timeout),
        )?;
        Ok(CanBus {
            socket,
            iface: iface.to_string(),
            counters: BusCounters::default(),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The socket's counters.
    pub fn counters(&self) -> &BusCounters {
        &self.counters
    }

    /// Block until a frame or an error frame arrives; `Ok(None)` when the receive timeout
    /// passed or a signal interrupted the call. A received frame that `F` cannot hold (none
    /// should exist on a classic CAN socket) counts as a receive error.
    pub fn recv<F: embedded_can::Frame>(&self) -> Result<Option<Received<F>>, TransportError> {
        let (frame, ts) = match self.socket.read_frame_with_timestamps() {
            Ok(v) => v,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                return Ok(None)
            }
            Err(source) => {
                bump(&self.counters.rx_errors);
                return Err(TransportError::Receive {
                    iface: self.iface.clone(),
                    source,
                });
            }
        };
        // The kernel stamps every frame once SO_TIMESTAMPNS is on; should a control message be
        // missing all the same, the time of reading is the next best thing.
        let rx_time = ts.socket.unwrap_or_else(SystemTime::now);
        match frame {
            socketcan::CanFrame::Error(e) => {
                let bits = e.error_bits();
                let error = BusError {
                    class_bits: bits,
                    bus_off: bits & ERR_BUSOFF != 0,
                    restarted: bits & ERR_RESTARTED != 0,
                    description: e.into_error().to_string(),
                };
                bump(&self.counters.rx_error_frames);
                if error.bus_off {
                    bump(&self.counters.bus_off);
                }
                Ok(Some(Received::Error { error, rx_time }))
            }
            other => match from_socketcan(&other) {
                Some(frame) => {
                    bump(&self.counters.rx_frames);
                    Ok(Some(Received::Frame { frame, rx_time }))
                }
                None => {
                    bump(&self.counters.rx_errors);
                    Err(TransportError::Receive {
                        iface: self.iface.clone(),
                        source: io::Error::new(
                            io::ErrorKind::InvalidData,
                            "received frame not representable in the frame type",
                        ),
                    })
                }
            },
        }
    }

    /// Send one frame. A full transmit queue is [`TransportError::QueueFull`] (the frame is
    /// dropped, not retried: in a 5 ms loop the next cycle's frame supersedes it).
    pub fn send<F: embedded_can::Frame>(&self, frame: &F) -> Result<(), TransportError> {
        let Some(sc) = to_socketcan(frame) else {
            bump(&self.counters.tx_errors);
            return Err(TransportError::Unrepresentable {
                iface: self.iface.clone(),
                id: raw_id(frame.id()),
            });
        };
        match self.socket.write_frame(&sc) {
            Ok(()) => {
                bump(&self.counters.tx_frames);
                Ok(())
            }
            Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) => {
                bump(&self.counters.tx_queue_full);
                Err(TransportError::QueueFull {
                    iface: self.iface.clone(),
                })
            }
            Err(source) => {
                bump(&self.counters.tx_errors);
                Err(TransportError::Send {
                    iface: self.iface.clone(),
                    source,
                })
            }
        }
    }
}

impl Transport for CanBus {
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError> {
        CanBus::recv::<CanFrame>(self)
    }
    fn send(&self, frame: &CanFrame) -> Result<(), TransportError> {
        CanBus::send(self, frame)
    }
    fn counters(&self) -> BusCountersSnapshot {
        CanBus::counters(self).snapshot()
    }
}

/// Any `embedded_can` frame as socketcan's classic frame; `None` if it does not fit (never for
/// a frame of at most 8 bytes with a valid ID).
pub fn to_socketcan<F: embedded_can::Frame>(frame: &F) -> Option<socketcan::CanFrame> {
    if frame.is_remote_frame() {
        socketcan::CanFrame::new_remote(frame.id(), frame.dlc())
    } else {
        socketcan::CanFrame::new(frame.id(), frame.data())
    }
}

/// socketcan's classic frame as any `embedded_can` frame; `None` for error frames (see
/// [`Received::Error`]) or a frame `F` cannot hold.
pub fn from_socketcan<F: embedded_can::Frame>(frame: &socketcan::CanFrame) -> Option<F> {
    match frame {
        socketcan::CanFrame::Data(d) => F::new(d.id(), d.data()),
        socketcan::CanFrame::Remote(r) => F::new_remote(r.id(), r.dlc()),
        socketcan::CanFrame::Error(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::frame::make_id;

    #[test]
    fn standard_filter_matches_only_its_id_and_format() {
        let f = IdFilter {
            id: 0x123,
            extended: false,
        }
        .to_kernel();
        let raw: &libc::can_filter = f.as_ref();
        assert_eq!(raw.can_id, 0x123);
        assert_eq!(raw.can_mask, 0x7FF | EFF_FLAG | RTR_FLAG);
        // A frame is accepted when (id_word & mask) == (can_id & mask).
        let accepts = |word: u32| word & raw.can_mask == raw.can_id & raw.can_mask;
        assert!(accepts(0x123));
        assert!(!accepts(0x124));
        assert!(
            !accepts(0x123 | EFF_FLAG),
            "extended 0x123 is another frame"
        );
        assert!(!accepts(0x123 | RTR_FLAG), "remote frames are no samples");
    }

    #[test]
    fn extended_filter_keeps_the_format_flag() {
        let f = IdFilter {
            id: 0x18DA_F110,
            extended: true,
        }
        .to_kernel();
        let raw: &libc::can_filter = f.as_ref();
        assert_eq!(raw.can_id, 0x18DA_F110 | EFF_FLAG);
        let accepts = |word: u32| word & raw.can_mask == raw.can_id & raw.can_mask;
        assert!(accepts(0x18DA_F110 | EFF_FLAG));
        assert!(!accepts(0x18DA_F110 & SFF_MASK));
    }

    #[test]
    fn frames_convert_both_ways() {
        let id = make_id(0x2A5, false).unwrap();
        let f = socketcan::CanFrame::new(id, &[1, 2, 3]).unwrap();
        let back: socketcan::CanFrame = from_socketcan(&to_socketcan(&f).unwrap()).unwrap();
        assert_eq!(back.id(), id);
        assert_eq!(back.data(), &[1, 2, 3]);
        let ext = make_id(0x1234_5678, true).unwrap();
        let r = socketcan::CanFrame::new_remote(ext, 4).unwrap();
        let back: socketcan::CanFrame = from_socketcan(&to_socketcan(&r).unwrap()).unwrap();
        assert!(back.is_remote_frame() && back.is_extended() && back.dlc() == 4);
    }

    #[test]
    fn ids_out_of_range_are_refused() {
        assert!(make_id(0x800, false).is_none());
        assert!(make_id(0x2000_0000, true).is_none());
        assert_eq!(raw_id(make_id(0x7FF, false).unwrap()), 0x7FF);
    }

    #[test]
    fn open_names_the_interface() {
        // No CAN on most build hosts, and no such interface where there is.
        let e = CanBus::open("tvgw-none0", &BusOptions::default()).unwrap_err();
        assert!(e.to_string().contains("tvgw-none0"), "{e}");
    }
}
