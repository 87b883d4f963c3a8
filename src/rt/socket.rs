//! SocketCAN transport: a thin shell over the `socketcan` crate's tokio raw sockets, classic
//! CAN or CAN FD (a bus whose DBC has CAN FD messages: up to 64 bytes a frame).
//!
//! What it adds to a bare socket is what a gateway needs at the bus edge:
//! - kernel acceptance filters for exactly the IDs the signal map subscribes to, so the
//!   process never wakes for traffic it does not use;
//! - CAN error frames (bus-off, controller problems, protocol violations) delivered as
//!   [`BusError`] values next to the data frames, never mistaken for data;
//! - a receive timestamp per frame, taken by the kernel when the frame entered the socket
//!   layer (`SO_TIMESTAMPNS`), not when user space got around to reading it;
//! - sends that tell a full transmit queue (`ENOBUFS`, or a full socket buffer) apart from
//!   other failures, and counters for all of it ([`BusCounters`]) that any thread may read.
//!
//! The socket is non-blocking and registered with the I/O runtime ([`io`](super::io)): its
//! receive task awaits frames there, and a send is one non-blocking `write` on the caller's
//! thread (the cycle thread), past the runtime, so the cycle never waits on it.
//!
//! Frames cross this edge as [`embedded_can::Frame`] values: the codec's own frame type or
//! any other implementation converts in and out through [`to_socketcan`] and [`from_socketcan`],
//! so nothing past this module depends on socketcan's types.

use std::io;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use embedded_can::Frame as _;
use socketcan::{CanAnyFrame, CanFilter, SocketOptions};
use tokio::runtime::Handle;
use tokio::task::JoinHandle;

use super::rx::Deliver;
use super::transport::{
    bump, BusCounters, BusCountersSnapshot, BusError, Received, Transport, TransportError,
};
use crate::can::frame::{raw_id, CANFD_FDF};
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
    /// How long the blocking [`CanBus::recv`] waits before it returns `Ok(None)`; `None`
    /// waits for ever. The receive task does not use it.
    pub recv_timeout: Option<Duration>,
    /// A CAN FD socket (`CAN_RAW_FD_FRAMES`): CAN FD frames in and out besides classic ones.
    /// The interface must carry CAN FD (MTU 72), or sending an FD frame fails.
    pub fd: bool,
}

impl Default for BusOptions {
    fn default() -> Self {
        Self {
            filters: None,
            error_frames: true,
            recv_own: false,
            recv_timeout: Some(Duration::from_millis(100)),
            fd: false,
        }
    }
}

/// socketcan's tokio raw socket, classic or CAN FD.
#[derive(Debug)]
enum Sock {
    Classic(socketcan::tokio::CanSocket),
    Fd(socketcan::tokio::CanFdSocket),
}

/// A raw CAN socket (classic, or CAN FD with [`BusOptions::fd`]) bound to one interface.
///
/// `recv` and `send` take `&self`: the receive task awaits frames while another thread sends
/// on the same socket. A gateway usually opens two, a filtered receive socket and a transmit
/// socket with no filters (`Some(vec![])`) so that its receive queue never fills.
#[derive(Debug)]
pub struct CanBus {
    socket: Sock,
    iface: String,
    rt: Handle,
    recv_timeout: Option<Duration>,
    counters: BusCounters,
}

impl CanBus {
    /// Open a raw socket on `iface` with `options`, registered with the I/O runtime.
    pub fn open(iface: &str, options: &BusOptions) -> Result<CanBus, TransportError> {
        let open_err = |source| TransportError::Open {
            iface: iface.to_string(),
            source,
        };
        let rt = super::io::handle().map_err(open_err)?;
        let socket = {
            let _in_runtime = rt.enter();
            if options.fd {
                Sock::Fd(socketcan::tokio::CanFdSocket::open(iface).map_err(open_err)?)
            } else {
                Sock::Classic(socketcan::tokio::CanSocket::open(iface).map_err(open_err)?)
            }
        };
        match &socket {
            Sock::Classic(s) => configure(s, iface, options)?,
            Sock::Fd(s) => configure(s, iface, options)?,
        }
        Ok(CanBus {
            socket,
            iface: iface.to_string(),
            rt,
            recv_timeout: options.recv_timeout,
            counters: BusCounters::default(),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// A CAN FD socket.
    pub fn is_fd(&self) -> bool {
        matches!(self.socket, Sock::Fd(_))
    }

    /// The socket's counters.
    pub fn counters(&self) -> &BusCounters {
        &self.counters
    }

    /// Wait until a frame or an error frame arrives; `Ok(None)` when the receive timeout
    /// passed. A received frame that `F` cannot hold (a CAN FD frame, unless `F` is
    /// socketcan's or ours through [`Transport::recv`]) counts as a receive error. Not on a
    /// task of the I/O runtime.
    pub fn recv<F: embedded_can::Frame>(&self) -> Result<Option<Received<F>>, TransportError> {
        self.blocking(self.recv_as(from_socketcan_any::<F>))
    }

    /// The next frame or error frame as our [`CanFrame`] (CAN FD frames with their flags),
    /// awaited on the I/O runtime.
    pub async fn recv_async(&self) -> Result<Received<CanFrame>, TransportError> {
        self.recv_as(frame_of).await
    }

    /// `fut` on the I/O runtime, waited for on this thread at most the receive timeout.
    fn blocking<T>(
        &self,
        fut: impl std::future::Future<Output = Result<T, TransportError>>,
    ) -> Result<Option<T>, TransportError> {
        match self.recv_timeout {
            Some(t) => self
                .rt
                .block_on(async { tokio::time::timeout(t, fut).await })
                .ok()
                .transpose(),
            None => self.rt.block_on(fut).map(Some),
        }
    }

    /// The next frame or error frame, its data frames through `convert`. A signal
    /// interrupting the read is no frame: the read goes on.
    async fn recv_as<F>(
        &self,
        convert: impl Fn(&CanAnyFrame) -> Option<F>,
    ) -> Result<Received<F>, TransportError> {
        loop {
            let read = match &self.socket {
                Sock::Classic(s) => s
                    .read_frame_with_timestamps()
                    .await
                    .map(|(f, ts)| (CanAnyFrame::from(f), ts)),
                Sock::Fd(s) => s.read_frame_with_timestamps().await,
            };
            match read {
                Ok((frame, ts)) => {
                    // The kernel stamps every frame once SO_TIMESTAMPNS is on; should a control
                    // message be missing all the same, the time of reading is the next best.
                    let rx_time = ts.socket.unwrap_or_else(SystemTime::now);
                    return self.received(frame, rx_time, &convert);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    bump(&self.counters.rx_errors);
                    return Err(TransportError::Receive {
                        iface: self.iface.clone(),
                        source,
                    });
                }
            }
        }
    }

    /// A frame read from the socket, counted and converted.
    fn received<F>(
        &self,
        frame: CanAnyFrame,
        rx_time: SystemTime,
        convert: impl Fn(&CanAnyFrame) -> Option<F>,
    ) -> Result<Received<F>, TransportError> {
        if let CanAnyFrame::Error(e) = frame {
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
            return Ok(Received::Error { error, rx_time });
        }
        match convert(&frame) {
            Some(frame) => {
                bump(&self.counters.rx_frames);
                Ok(Received::Frame { frame, rx_time })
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
        }
    }

    /// Send one frame without blocking. A full transmit queue (`ENOBUFS`, or the socket's send
    /// buffer full) is [`TransportError::QueueFull`] (the frame is dropped, not retried: in a
    /// 5 ms loop the next cycle's frame supersedes it). A frame of more than 8 bytes goes out
    /// as CAN FD, which needs a CAN FD socket.
    pub fn send<F: embedded_can::Frame>(&self, frame: &F) -> Result<(), TransportError> {
        self.write(raw_id(frame.id()), to_socketcan_any(frame, 0))
    }

    /// Write one frame; `id` names it in errors.
    fn write(&self, id: u32, frame: Option<CanAnyFrame>) -> Result<(), TransportError> {
        let unrepresentable = |why| {
            bump(&self.counters.tx_errors);
            Err(TransportError::Unrepresentable {
                iface: self.iface.clone(),
                id,
                why,
            })
        };
        let written = match (&self.socket, frame) {
            (_, None) | (_, Some(CanAnyFrame::Error(_))) => {
                return unrepresentable("not a CAN or CAN FD data or remote frame")
            }
            (Sock::Classic(_), Some(CanAnyFrame::Fd(_))) => {
                return unrepresentable("a CAN FD frame on a classic CAN socket")
            }
            (Sock::Classic(s), Some(CanAnyFrame::Normal(f))) => s.try_write_frame(f.into()),
            (Sock::Classic(s), Some(CanAnyFrame::Remote(f))) => s.try_write_frame(f.into()),
            (Sock::Fd(s), Some(CanAnyFrame::Fd(f))) => s.try_write_frame(&f),
            (Sock::Fd(s), Some(CanAnyFrame::Normal(f))) => s.try_write_frame(&f),
            (Sock::Fd(s), Some(CanAnyFrame::Remote(f))) => s.try_write_frame(&f),
        };
        match written {
            Ok(()) => {
                bump(&self.counters.tx_frames);
                Ok(())
            }
            Err(e)
                if e.raw_os_error() == Some(libc::ENOBUFS)
                    || e.kind() == io::ErrorKind::WouldBlock =>
            {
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

/// Filters, error frames, own frames and receive timestamps as `options` say.
fn configure<S: SocketOptions>(
    socket: &S,
    iface: &str,
    options: &BusOptions,
) -> Result<(), TransportError> {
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
    set("SO_TIMESTAMPNS", socket.set_recv_timestamp(true))
}

impl Transport for CanBus {
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError> {
        self.blocking(self.recv_async())
    }
    fn send(&self, frame: &CanFrame) -> Result<(), TransportError> {
        let flags = if frame.is_fd() {
            frame.fd_flags() | CANFD_FDF
        } else {
            0
        };
        self.write(frame.raw_id(), to_socketcan_any(frame, flags))
    }
    fn counters(&self) -> BusCountersSnapshot {
        CanBus::counters(self).snapshot()
    }
    fn spawn_receive(self: Arc<Self>, rt: &Handle, deliver: Deliver) -> JoinHandle<()> {
        rt.spawn(async move {
            let bus = &*self;
            deliver.run(|| bus.recv_async()).await;
        })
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

/// Any `embedded_can` frame as socketcan's frame of either kind: CAN FD (with the BRS / ESI
/// bits of `fd_flags`) when it has more than 8 bytes or `fd_flags` marks it CAN FD
/// (`CANFD_FDF`), else classic; `None` if it fits neither.
pub fn to_socketcan_any<F: embedded_can::Frame>(frame: &F, fd_flags: u8) -> Option<CanAnyFrame> {
    if frame.dlc() <= 8 && fd_flags & CANFD_FDF == 0 {
        return to_socketcan(frame).map(CanAnyFrame::from);
    }
    socketcan::CanFdFrame::with_flags(
        frame.id(),
        frame.data(),
        socketcan::id::FdFlags::from_bits_truncate(fd_flags & !CANFD_FDF),
    )
    .map(CanAnyFrame::Fd)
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

/// socketcan's frame of either kind as any `embedded_can` frame; `None` for error frames or
/// a frame `F` cannot hold (a CAN FD frame, for most `F`).
pub fn from_socketcan_any<F: embedded_can::Frame>(frame: &CanAnyFrame) -> Option<F> {
    match frame {
        CanAnyFrame::Normal(d) => F::new(d.id(), d.data()),
        CanAnyFrame::Remote(r) => F::new_remote(r.id(), r.dlc()),
        CanAnyFrame::Fd(f) => F::new(f.id(), f.data()),
        CanAnyFrame::Error(_) => None,
    }
}

/// socketcan's frame of either kind as our [`CanFrame`]: a CAN FD frame keeps its length and
/// its BRS / ESI flags; `None` for error frames.
pub fn frame_of(frame: &CanAnyFrame) -> Option<CanFrame> {
    match frame {
        CanAnyFrame::Fd(f) => {
            let id = f.id();
            let extended = matches!(id, embedded_can::Id::Extended(_));
            CanFrame::new_fd(raw_id(id), extended, f.data(), f.flags().bits() & 0x0F)
        }
        other => from_socketcan_any(other),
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
    fn can_fd_frames_convert_both_ways_with_their_flags() {
        use crate::can::frame::CANFD_BRS;
        let ours = CanFrame::new_fd(0x1F0, false, &[7u8; 16], CANFD_BRS).unwrap();
        let any = to_socketcan_any(&ours, ours.fd_flags() | CANFD_FDF).unwrap();
        assert!(matches!(any, CanAnyFrame::Fd(_)), "{any:?}");
        let back = frame_of(&any).unwrap();
        assert!(back.is_fd() && back.data() == ours.data(), "{back:?}");
        assert!(back.fd_flags() & CANFD_BRS != 0, "bit rate switch kept");
        // An 8-byte CAN FD frame stays CAN FD; a classic one stays classic.
        let fd8 = CanFrame::new_fd(0x10, false, &[1; 8], 0).unwrap();
        let any8 = to_socketcan_any(&fd8, fd8.fd_flags() | CANFD_FDF);
        assert!(matches!(any8, Some(CanAnyFrame::Fd(_))), "{any8:?}");
        let classic = CanFrame::new(0x10, false, &[1, 2]).unwrap();
        let anyc = to_socketcan_any(&classic, 0);
        assert!(matches!(anyc, Some(CanAnyFrame::Normal(_))), "{anyc:?}");
        assert_eq!(frame_of(&anyc.unwrap()), Some(classic));
        // Through the generic path a frame type without CAN FD cannot hold 16 bytes.
        assert!(from_socketcan_any::<socketcan::CanFrame>(&any).is_none());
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
