//! The receive path: one task per bus on the I/O runtime ([`io`](super::io)) waits on its
//! transport (socketcan's tokio socket, or the loopback bus) and hands every frame, stamped
//! with its receive time and its bus, to the thread that runs the cycle, through one bounded
//! queue (each bus's frames in their order, the buses' interleaved as their tasks received
//! them). The daemon feeds the gateway from it, the real-time simulated vehicle its motors.
//!
//! The queue is a bounded `sync_channel`, the one point where the I/O runtime and a timing
//! thread meet: the task puts a frame in without blocking and the consuming thread, blocked
//! in [`RxLoop::next_within`] or polling [`RxLoop::try_next`], takes it out with no async code
//! of its own; one futex wake-up is the whole hand-over. No allocation per frame, and a full
//! queue drops (and counts) a frame rather than stalling the task. Error frames and receive
//! failures are counted by the transport itself ([`Transport::counters`]) and logged here, at
//! most once a second per kind, except bus-off, which is always logged: it stops all traffic
//! until the controller restarts, and the inputs will go stale.

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use tokio::task::JoinHandle;

use super::clock::{wall_us, Timebase};
use super::rate_limit::RateLimit;
use super::transport::{bump, Received, Transport, TransportError};
use crate::can::{Bus, CanFrame};

/// A received frame on its way to the cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RxItem {
    /// [us] receive time in the [`Timebase`] the loop was started with (the kernel's receive
    /// timestamp carried over by its age).
    pub t_us: u64,
    /// The bus it was received on.
    pub bus: Bus,
    /// The frame.
    pub frame: CanFrame,
}

/// The running receive tasks and the consuming end of their queue.
pub struct RxLoop {
    name: String,
    queue: Receiver<RxItem>,
    dropped: Arc<AtomicU64>,
    tasks: Vec<JoinHandle<()>>,
}

impl RxLoop {
    /// Receive from `bus` (the network's one bus, [`Bus::MAIN`]), stamping frames in `tb`; at
    /// most `capacity` frames wait in the queue. `name` names the loop in errors.
    pub fn spawn(
        name: &str,
        bus: Arc<dyn Transport>,
        tb: Timebase,
        capacity: usize,
    ) -> io::Result<RxLoop> {
        Self::spawn_buses(name, vec![bus], tb, capacity)
    }

    /// Receive from each of `buses` (bus `k` is [`Bus`]`(k)`) in a task of its own on the I/O
    /// runtime, into one queue of at most `capacity` frames.
    pub fn spawn_buses(
        name: &str,
        buses: Vec<Arc<dyn Transport>>,
        tb: Timebase,
        capacity: usize,
    ) -> io::Result<RxLoop> {
        let rt = super::io::handle()?;
        let (tx, queue) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let mut tasks = Vec::with_capacity(buses.len());
        for (k, transport) in buses.into_iter().enumerate() {
            let bus = Bus(u8::try_from(k).map_err(|_| io::Error::other("too many buses"))?);
            let deliver = Deliver::new(bus, tx.clone(), tb, dropped.clone());
            tasks.push(transport.spawn_receive(&rt, deliver));
        }
        Ok(RxLoop {
            name: name.to_string(),
            queue,
            dropped,
            tasks,
        })
    }

    /// The oldest queued frame, if any; never blocks.
    pub fn try_next(&self) -> Option<RxItem> {
        self.queue.try_recv().ok()
    }

    /// The oldest queued frame, waiting for one at most `timeout` (no wait for zero). Should
    /// every receive task be gone, the whole timeout is slept (no busy loop).
    pub fn next_within(&self, timeout: Duration) -> Option<RxItem> {
        if timeout.is_zero() {
            return self.try_next();
        }
        match self.queue.recv_timeout(timeout) {
            Ok(item) => Some(item),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => {
                std::thread::sleep(timeout);
                None
            }
        }
    }

    /// Frames dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// End the receive tasks and wait for them; the frames dropped over the whole run. Call
    /// it from a thread of its own, not from a task of the I/O runtime.
    pub fn stop(self) -> io::Result<u64> {
        let mut panicked = false;
        for t in &self.tasks {
            t.abort();
        }
        for t in self.tasks {
            panicked |= super::io::join(t).is_err();
        }
        if panicked {
            return Err(io::Error::other(format!(
                "{}: a receive task panicked",
                self.name
            )));
        }
        Ok(self.dropped.load(Ordering::Relaxed))
    }
}

/// What a transport's receive task does with each receive: stamp a frame and queue it, count
/// and log the rest. One per bus, owned by its task.
pub struct Deliver {
    bus: Bus,
    queue: SyncSender<RxItem>,
    tb: Timebase,
    dropped: Arc<AtomicU64>,
    err_log: RateLimit,
    errframe_log: RateLimit,
    drop_log: RateLimit,
}

/// What the receive task does next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Next {
    /// Receive the next frame.
    Receive,
    /// The receive failed: wait [`Deliver::BACK_OFF`] first (a persistent failure, such as an
    /// interface that is down, must not spin the I/O thread).
    BackOff,
    /// Nobody takes frames any more: end the task.
    End,
}

impl Deliver {
    /// How long a receive task waits after a failed receive.
    pub const BACK_OFF: Duration = Duration::from_millis(10);

    fn new(bus: Bus, queue: SyncSender<RxItem>, tb: Timebase, dropped: Arc<AtomicU64>) -> Self {
        let second = Duration::from_secs(1);
        Deliver {
            bus,
            queue,
            tb,
            dropped,
            err_log: RateLimit::new(second),
            errframe_log: RateLimit::new(second),
            drop_log: RateLimit::new(second),
        }
    }

    /// Take one receive's result.
    pub fn take(&mut self, got: Result<Received<CanFrame>, TransportError>) -> Next {
        match got {
            Ok(Received::Frame { frame, rx_time }) => self.queue_frame(frame, rx_time),
            Ok(Received::Error { error, .. }) => {
                if error.bus_off {
                    tracing::error!("CAN bus-off: {}", error.description);
                } else if error.restarted {
                    tracing::warn!("CAN controller restarted after bus-off");
                } else if let Some(held) = self.errframe_log.allow(self.tb.now_us()) {
                    tracing::warn!(
                        "CAN error frame {:#x}: {} ({held} more since the last report)",
                        error.class_bits,
                        error.description
                    );
                }
                Next::Receive
            }
            Err(e) => {
                if let Some(held) = self.err_log.allow(self.tb.now_us()) {
                    tracing::warn!("{e} ({held} more since the last report)");
                }
                Next::BackOff
            }
        }
    }

    fn queue_frame(&mut self, frame: CanFrame, rx_time: SystemTime) -> Next {
        let now_us = self.tb.now_us();
        let t_us = self
            .tb
            .from_wall(rx_time, wall_us(SystemTime::now()), now_us);
        let item = RxItem {
            t_us,
            bus: self.bus,
            frame,
        };
        match self.queue.try_send(item) {
            Ok(()) => Next::Receive,
            Err(TrySendError::Full(_)) => {
                bump(&self.dropped);
                if let Some(held) = self.drop_log.allow(now_us) {
                    tracing::warn!(
                        "receive queue full: frame {:#x} dropped ({held} more since the last report)",
                        frame.raw_id()
                    );
                }
                Next::Receive
            }
            Err(TrySendError::Disconnected(_)) => Next::End,
        }
    }
}

impl Deliver {
    /// The whole receive task: `recv` again and again, each result taken as [`Deliver::take`]
    /// says, until nobody takes frames any more (or the task is aborted).
    pub async fn run<Fut>(mut self, mut recv: impl FnMut() -> Fut)
    where
        Fut: std::future::Future<Output = Result<Received<CanFrame>, TransportError>>,
    {
        loop {
            match self.take(recv().await) {
                Next::Receive => {}
                Next::BackOff => tokio::time::sleep(Self::BACK_OFF).await,
                Next::End => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::loopback;

    #[test]
    fn frames_arrive_in_order_stamped_and_a_full_queue_drops() {
        let mut nodes = loopback::bus(2, Duration::from_millis(5));
        let peer = nodes.pop().unwrap();
        let me: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
        let tb = Timebase::start();
        let rx = RxLoop::spawn("test-rx", me, tb, 4).unwrap();
        let t0 = tb.now_us();
        for i in 0..10u8 {
            peer.send(&CanFrame::new(0x10, false, &[i]).unwrap())
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
        let got: Vec<RxItem> = std::iter::from_fn(|| rx.try_next()).collect();
        assert_eq!(got.len(), 4, "the queue holds its capacity");
        assert!(got
            .iter()
            .enumerate()
            .all(|(i, g)| g.frame.data() == [i as u8]));
        // Two clocks are read for each stamp: allow a millisecond of rounding.
        assert!(got
            .iter()
            .all(|g| g.t_us + 1000 >= t0 && g.t_us <= tb.now_us()));
        assert_eq!(rx.stop().unwrap(), 6);
    }

    #[test]
    fn frames_of_several_buses_come_out_of_one_queue_with_their_bus() {
        let (mut a, mut b) = (
            loopback::bus(2, Duration::from_millis(5)),
            loopback::bus(2, Duration::from_millis(5)),
        );
        let (peer_a, peer_b) = (a.pop().unwrap(), b.pop().unwrap());
        let buses: Vec<Arc<dyn Transport>> =
            vec![Arc::new(a.pop().unwrap()), Arc::new(b.pop().unwrap())];
        let rx = RxLoop::spawn_buses("test-rx", buses, Timebase::start(), 64).unwrap();
        for i in 0..6u8 {
            let f = CanFrame::new(0x10, false, &[i]).unwrap();
            if i % 2 == 0 {
                peer_a.send(&f)
            } else {
                peer_b.send(&f)
            }
            .unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(50));
        let got: Vec<(Bus, u8)> = std::iter::from_fn(|| rx.try_next())
            .map(|g| (g.bus, g.frame.data()[0]))
            .collect();
        // Each bus's frames in their order, with their bus (between buses the order is the
        // receive threads', which a loaded machine may swap).
        for b in [Bus(0), Bus(1)] {
            let on: Vec<u8> = got.iter().filter(|g| g.0 == b).map(|g| g.1).collect();
            let want: Vec<u8> = (0..6u8).filter(|i| Bus(i % 2) == b).collect();
            assert_eq!(on, want, "{b:?}: {got:?}");
        }
        assert_eq!(rx.stop().unwrap(), 0);
    }

    #[test]
    fn next_within_waits_for_a_frame_or_the_timeout() {
        let mut nodes = loopback::bus(2, Duration::from_millis(5));
        let peer = nodes.pop().unwrap();
        let me: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
        let rx = RxLoop::spawn("test-rx", me, Timebase::start(), 4).unwrap();
        let t = std::time::Instant::now();
        assert!(rx.next_within(Duration::from_millis(20)).is_none());
        assert!(
            t.elapsed() >= Duration::from_millis(20),
            "waited the timeout"
        );
        assert!(rx.next_within(Duration::ZERO).is_none());
        peer.send(&CanFrame::new(0x10, false, &[7]).unwrap())
            .unwrap();
        let got = rx.next_within(Duration::from_secs(5)).unwrap();
        assert_eq!(got.frame.data(), [7]);
        assert_eq!(rx.stop().unwrap(), 0);
    }
}
