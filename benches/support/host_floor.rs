//! The host's own floor under the daemon's latency figures, measured in the same sitting with
//! the same settings: what a sensor frame to torque frames cannot beat on this machine
//! whatever the daemon does.
//!
//! 1. **Timer wake-up** (what cyclictest measures): a thread at the cycle thread's priority
//!    sleeping to absolute 5 ms deadlines (`rt::DeadlineTimer`, as the daemon's fallback
//!    deadline and the vehicle's plant loop do); its lateness.
//! 2. **The receive path alone**: a sender on a 5 ms timer at the vehicle's priority sends a
//!    frame on the in-process loopback bus; the daemon's receive side (`rt::RxLoop`: the I/O
//!    runtime's receive task, its queue) hands it to a thread at the cycle thread's priority
//!    waiting as the data-triggered cycle waits (`next_within`), which takes the frame's age.
//!    Two thread wake-ups, as from a sensor frame to the cycle: the daemon's figure less its
//!    compute and its send.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tvgw::can::frame::CanFrame;
use tvgw::rt::sched::{self, CpuLatencyRequest};
use tvgw::rt::{loopback, DeadlineTimer, Histogram, Percentiles, RxLoop, Timebase, Transport};

/// The two floors of one round.
pub struct Floor {
    /// [us] timer wake-up lateness.
    pub timer: Percentiles,
    /// [us] a frame's age when the waiting thread has it: the receive path alone.
    pub path: Percentiles,
    /// p99.9 of both [us]: where the hypervisor's stalls show.
    pub timer_p999_us: u64,
    pub path_p999_us: u64,
}

const PERIOD_NS: u64 = 5_000_000;

/// Both floors for `s` seconds each, the cycle's priority `rt` (0: normal scheduling), the
/// vehicle's 10 below it, the I/O thread's 1 below it (as `daemon::run` sets them data-
/// triggered), and the PM QoS request `cpu_latency_us` held around both, as the daemon holds
/// it.
pub fn measure(s: f64, rt: u8, cpu_latency_us: Option<u32>) -> Floor {
    let _request = cpu_latency_us.and_then(|us| CpuLatencyRequest::request(us).ok());
    let n = (s * 1e9 / PERIOD_NS as f64).max(1.0) as usize;
    let timer = timer_floor(n, rt);
    let path = path_floor(n, rt);
    Floor {
        timer: Percentiles::from(&timer),
        path: Percentiles::from(&path),
        timer_p999_us: timer.percentile_us(99.9),
        path_p999_us: path.percentile_us(99.9),
    }
}

fn set_fifo(priority: u8) {
    if priority > 0 {
        if let Err(e) = sched::set_fifo(priority) {
            println!("host floor: SCHED_FIFO {priority}: {e}");
        }
    }
}

fn timer_floor(n: usize, rt: u8) -> Histogram {
    std::thread::spawn(move || {
        set_fifo(rt);
        let mut h = Histogram::new();
        let mut timer = DeadlineTimer::new(PERIOD_NS);
        for _ in 0..n {
            h.record(timer.wait().lateness_ns() / 1000);
        }
        h
    })
    .join()
    .expect("timer floor thread")
}

fn path_floor(n: usize, rt: u8) -> Histogram {
    let mut nodes = loopback::bus(2, Duration::from_millis(20));
    let car: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    let ecu: Arc<dyn Transport> = Arc::new(nodes.pop().expect("node"));
    if rt > 0 {
        if let Err(e) = tvgw::rt::io::set_fifo(rt.saturating_sub(1).max(1)) {
            println!("host floor: the I/O thread: {e}");
        }
    }
    let tb = Timebase::start();
    let rx = RxLoop::spawn("host floor", ecu, tb, 64).expect("receive loop");
    let done = Arc::new(AtomicBool::new(false));
    let sender = {
        let done = done.clone();
        std::thread::spawn(move || {
            set_fifo(rt.saturating_sub(10).max(1).min(rt));
            let frame = CanFrame::new(0x100, false, &[0; 8]).expect("a valid frame");
            let mut timer = DeadlineTimer::new(PERIOD_NS);
            while !done.load(Ordering::Relaxed) {
                timer.wait();
                let _ = car.send(&frame);
            }
        })
    };
    let sink = std::thread::spawn(move || {
        set_fifo(rt);
        let mut h = Histogram::new();
        while (h.count() as usize) < n {
            if let Some(item) = rx.next_within(Duration::from_millis(100)) {
                h.record(tb.now_us().saturating_sub(item.t_us));
            }
        }
        let _ = rx.stop();
        h
    });
    let h = sink.join().expect("path floor thread");
    done.store(true, Ordering::Relaxed);
    sender.join().expect("sender thread");
    h
}
