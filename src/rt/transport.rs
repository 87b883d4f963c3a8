//! Frames in and out: the [`Transport`] trait both shells run on (SocketCAN in `tvgw run` and
//! `tvgw sim-ecu`, the in-process [`loopback`](super::loopback) bus in tests and benchmarks),
//! what a receive delivers, its errors and counters.

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::SystemTime;

use tokio::runtime::Handle;
use tokio::task::JoinHandle;

use super::rx::Deliver;
use crate::can::CanFrame;

/// Frames in and out. The receive path runs as a task on the I/O runtime
/// ([`spawn_receive`](Transport::spawn_receive)); `send` never blocks and runs on the
/// caller's thread (the cycle thread: no async code there, one system call per frame).
/// `recv` is the blocking receive for tools and tests: at most its poll interval, `Ok(None)`
/// when nothing came. All take `&self`, so the receive task and a sender share one transport.
pub trait Transport: Send + Sync {
    /// The next frame or error frame, or `Ok(None)` after the poll interval. Not on a task of
    /// the I/O runtime (it waits on that runtime).
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError>;
    /// Send one frame without blocking; a full transmit queue is
    /// [`TransportError::QueueFull`].
    fn send(&self, frame: &CanFrame) -> Result<(), TransportError>;
    /// Start the receive task on the I/O runtime `rt`: every receive goes to `deliver`
    /// ([`Deliver::run`]) until nobody takes frames or the task is aborted.
    fn spawn_receive(self: Arc<Self>, rt: &Handle, deliver: Deliver) -> JoinHandle<()>;
    /// What was received, sent and refused so far.
    fn counters(&self) -> BusCountersSnapshot;
}

/// A CAN error frame, decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct BusError {
    /// The error class bits of the ID word (`CAN_ERR_*`).
    pub class_bits: u32,
    /// The controller went bus-off: it neither sends nor receives until it restarts.
    pub bus_off: bool,
    /// The controller restarted after a bus-off.
    pub restarted: bool,
    /// The causes, as socketcan words them.
    pub description: String,
}

/// What [`Transport::recv`] delivers.
#[derive(Clone, Debug, PartialEq)]
pub enum Received<F> {
    /// A data or remote frame and the time the kernel received it.
    Frame { frame: F, rx_time: SystemTime },
    /// A CAN error frame (bus state or bus error report) and its receive time.
    Error {
        error: BusError,
        rx_time: SystemTime,
    },
}

/// Counters of one transport (a socket, a loopback node); every field counts events since it
/// was opened, on whichever thread they happen.
#[derive(Debug, Default)]
pub struct BusCounters {
    /// Data and remote frames received.
    pub rx_frames: AtomicU64,
    /// Receive calls that failed (other than a timeout).
    pub rx_errors: AtomicU64,
    /// CAN error frames received.
    pub rx_error_frames: AtomicU64,
    /// Bus-off reports among the error frames.
    pub bus_off: AtomicU64,
    /// Frames handed to the kernel.
    pub tx_frames: AtomicU64,
    /// Sends refused because the interface's transmit queue was full (`ENOBUFS`).
    pub tx_queue_full: AtomicU64,
    /// Other send failures (interface down, bus-off, ...).
    pub tx_errors: AtomicU64,
}

/// A snapshot of [`BusCounters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusCountersSnapshot {
    pub rx_frames: u64,
    pub rx_errors: u64,
    pub rx_error_frames: u64,
    pub bus_off: u64,
    pub tx_frames: u64,
    pub tx_queue_full: u64,
    pub tx_errors: u64,
}

impl BusCounters {
    /// The current values.
    pub fn snapshot(&self) -> BusCountersSnapshot {
        let r = |c: &AtomicU64| c.load(Ordering::Relaxed);
        BusCountersSnapshot {
            rx_frames: r(&self.rx_frames),
            rx_errors: r(&self.rx_errors),
            rx_error_frames: r(&self.rx_error_frames),
            bus_off: r(&self.bus_off),
            tx_frames: r(&self.tx_frames),
            tx_queue_full: r(&self.tx_queue_full),
            tx_errors: r(&self.tx_errors),
        }
    }
}

impl BusCountersSnapshot {
    /// The two counts added, field by field (several buses' totals).
    pub fn plus(&self, o: &BusCountersSnapshot) -> BusCountersSnapshot {
        BusCountersSnapshot {
            rx_frames: self.rx_frames + o.rx_frames,
            rx_errors: self.rx_errors + o.rx_errors,
            rx_error_frames: self.rx_error_frames + o.rx_error_frames,
            bus_off: self.bus_off + o.bus_off,
            tx_frames: self.tx_frames + o.tx_frames,
            tx_queue_full: self.tx_queue_full + o.tx_queue_full,
            tx_errors: self.tx_errors + o.tx_errors,
        }
    }
}

/// Count one event.
pub(super) fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// A transport failure; each names the interface.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("CAN interface {iface}: cannot open a raw CAN socket: {source}")]
    Open { iface: String, source: io::Error },
    #[error("CAN interface {iface}: cannot set {option}: {source}")]
    SetOption {
        iface: String,
        option: &'static str,
        source: io::Error,
    },
    #[error("CAN interface {iface}: receive failed: {source}")]
    Receive { iface: String, source: io::Error },
    #[error("CAN interface {iface}: transmit queue full (ENOBUFS), frame dropped")]
    QueueFull { iface: String },
    #[error("CAN interface {iface}: send failed: {source}")]
    Send { iface: String, source: io::Error },
    #[error("CAN interface {iface}: frame with ID {id:#x} cannot be sent: {why}")]
    Unrepresentable {
        iface: String,
        id: u32,
        why: &'static str,
    },
}
