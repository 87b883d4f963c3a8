//! The receive loop: a thread of its own per bus that blocks in [`Transport::recv`] and hands
//! every frame, stamped with its receive time and its bus, to the thread that runs the cycle,
//! through one bounded queue (each bus's frames in their order, the buses' interleaved as
//! their threads received them). The
//! daemon feeds the gateway from it, the real-time simulated vehicle its motors.
//!
//! The queue is a bounded `sync_channel`: no allocation per frame, and a full queue drops
//! (and counts) a frame rather than blocking the receive thread. Error frames and receive
//! failures are counted by the transport itself ([`Transport::counters`]) and logged here, at
//! most once a second per kind, except bus-off, which is always logged: it stops all traffic
//! until the controller restarts, and the inputs will go stale.

use std::io;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use super::clock::{wall_us, Timebase};
use super::rate_limit::RateLimit;
use super::transport::{bump, Received, Transport};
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

/// The running receive threads and the consuming end of their queue.
pub struct RxLoop {
    queue: Receiver<RxItem>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    handles: Vec<JoinHandle<()>>,
}

impl RxLoop {
    /// Receive from `bus` (the network's one bus, [`Bus::MAIN`]) on a thread called `name`,
    /// stamping frames in `tb`; at most `capacity` frames wait in the queue.
    pub fn spawn(
        name: &str,
        bus: Arc<dyn Transport>,
        tb: Timebase,
        capacity: usize,
    ) -> io::Result<RxLoop> {
        Self::spawn_buses(name, vec![bus], tb, capacity)
    }

    /// Receive from each of `buses` (bus `k` is [`Bus`]`(k)`) on a thread of its own, called
    /// `name` and the bus number, into one queue of at most `capacity` frames.
    pub fn spawn_buses(
        name: &str,
        buses: Vec<Arc<dyn Transport>>,
        tb: Timebase,
        capacity: usize,
    ) -> io::Result<RxLoop> {
        Self::spawn_buses_at(name, buses, tb, capacity, 0)
    }

    /// [`RxLoop::spawn_buses`] with the receive threads at SCHED_FIFO `priority` (0: normal
    /// scheduling; a refusal is logged and they run on normally). Where the cycle waits on
    /// the receive thread (the data-triggered cycle), a receive thread under normal
    /// scheduling waits for whatever ordinary task the frame's arrival interrupted (on a
    /// shared CPU the sender itself, until it sleeps again): hundreds of microseconds now and
    /// then.
    pub fn spawn_buses_at(
        name: &str,
        buses: Vec<Arc<dyn Transport>>,
        tb: Timebase,
        capacity: usize,
        priority: u8,
    ) -> io::Result<RxLoop> {
        let (tx, queue) = sync_channel(capacity.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let mut rx = RxLoop {
            queue,
            stop,
            dropped,
            handles: Vec::with_capacity(buses.len()),
        };
        let several = buses.len() > 1;
        for (k, transport) in buses.into_iter().enumerate() {
            let (stop, dropped, tx) = (rx.stop.clone(), rx.dropped.clone(), tx.clone());
            let bus = Bus(u8::try_from(k).map_err(|_| io::Error::other("too many buses"))?);
            let thread = if several {
                format!("{name}{k}")
            } else {
                name.to_string()
            };
            let spawned = std::thread::Builder::new().name(thread).spawn(move || {
                if priority > 0 {
                    if let Err(e) = super::sched::set_fifo(priority) {
                        tracing::warn!("receive thread: cannot set SCHED_FIFO {priority} ({e})");
                    }
                }
                receive(&*transport, bus, &tx, tb, &stop, &dropped)
            });
            match spawned {
                Ok(h) => rx.handles.push(h),
                Err(e) => {
                    let _ = rx.stop();
                    return Err(e);
                }
            }
        }
        Ok(rx)
    }

    /// The oldest queued frame, if any; never blocks.
    pub fn try_next(&self) -> Option<RxItem> {
        self.queue.try_recv().ok()
    }

    /// The oldest queued frame, waiting for one at most `timeout` (no wait for zero). Should
    /// the receive thread be gone, the whole timeout is slept (no busy loop).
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

    /// End the threads (within the transports' poll interval) and wait for them; the frames
    /// dropped over the whole run.
    pub fn stop(self) -> io::Result<u64> {
        self.stop.store(true, Ordering::Relaxed);
        let mut panicked = false;
        for h in self.handles {
            panicked |= h.join().is_err();
        }
        if panicked {
            return Err(io::Error::other("a receive thread panicked"));
        }
        Ok(self.dropped.load(Ordering::Relaxed))
    }
}

fn receive(
    transport: &dyn Transport,
    bus: Bus,
    queue: &SyncSender<RxItem>,
    tb: Timebase,
    stop: &AtomicBool,
    dropped: &AtomicU64,
) {
    let second = Duration::from_secs(1);
    let (mut err_log, mut errframe_log, mut drop_log) = (
        RateLimit::new(second),
        RateLimit::new(second),
        RateLimit::new(second),
    );
    while !stop.load(Ordering::Relaxed) {
        match transport.recv() {
            Ok(None) => {}
            Ok(Some(Received::Frame { frame, rx_time })) => {
                let now_us = tb.now_us();
                let t_us = tb.from_wall(rx_time, wall_us(SystemTime::now()), now_us);
                match queue.try_send(RxItem { t_us, bus, frame }) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        bump(dropped);
                        if let Some(held) = drop_log.allow(now_us) {
                            tracing::warn!(
                                "receive queue full: frame {:#x} dropped ({held} more since the last report)",
                                frame.raw_id()
                            );
                        }
                    }
                    Err(TrySendError::Disconnected(_)) => break,
                }
            }
            Ok(Some(Received::Error { error, .. })) => {
                if error.bus_off {
                    tracing::error!("CAN bus-off: {}", error.description);
                } else if error.restarted {
                    tracing::warn!("CAN controller restarted after bus-off");
                } else if let Some(held) = errframe_log.allow(tb.now_us()) {
                    tracing::warn!(
                        "CAN error frame {:#x}: {} ({held} more since the last report)",
                        error.class_bits,
                        error.description
                    );
                }
            }
            Err(e) => {
                if let Some(held) = err_log.allow(tb.now_us()) {
                    tracing::warn!("{e} ({held} more since the last report)");
                }
                // A persistent failure (interface down) must not spin a core.
                std::thread::sleep(Duration::from_millis(10));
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
