//! The daemon's threads: receive, cycle, record; and the main thread that watches them.
//!
//! ```text
//!  RX thread:    socket --recv (kernel timestamp)--> bounded queue
//!  cycle thread: every period at an absolute deadline:
//!                  drain the queue -> Core::on_frame(t_rx) ...
//!                  Core::cycle(t_now) -> frames -> socket, record, statistics
//!  main thread:  signals -> stop request; systemd READY and watchdog pings while the cycle
//!                  thread makes progress; joins everything, returns the report
//! ```
//!
//! Frames reach the core only on the cycle thread, in receive order and between two cycles,
//! so the core stays single-threaded and a recorded run replays exactly. The queue between
//! the threads is a bounded `sync_channel`: no allocation per frame, and a full queue drops
//! (and counts) frames rather than blocking the receive thread.
//!
//! The daemon is generic over the [`Core`] (in `tvgw run` the pipeline) and the
//! [`Transport`] (SocketCAN, or the in-process [`loopback`](super::loopback) for tests and
//! benchmarks).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use crate::can::socket::{BusCountersSnapshot, CanBus, Received, TransportError};
use crate::can::CanFrame;

use super::clock::{monotonic_ns, us_to_s, wall_us, Timebase};
use super::record::Recorder;
use super::rt::{self, DeadlineTimer};
use super::stats::{CycleStats, StatsSummary};
use super::systemd::Systemd;
use super::GatewayParams;

/// The frames one cycle sends (the pipeline sends five: four torque requests and the status).
#[derive(Clone, Copy, Debug, Default)]
pub struct Outbox {
    frames: [CanFrame; Outbox::CAPACITY],
    len: usize,
}

impl Outbox {
    pub const CAPACITY: usize = 8;

    /// Queue a frame; false when full.
    pub fn push(&mut self, f: CanFrame) -> bool {
        match self.frames.get_mut(self.len) {
            Some(slot) => {
                *slot = f;
                self.len += 1;
                true
            }
            None => false,
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    pub fn frames(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }
}

/// What the daemon logs about a cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleInfo {
    /// `TVGW_STATUS.STATE` (crate::can::status).
    pub state: u8,
    /// `TVGW_STATUS.FAULTS` bits.
    pub faults: u32,
}

/// The per-cycle work, with time passed in. `tvgw run` uses the pipeline.
pub trait Core: Send {
    /// A received frame and its receive time [s] (the daemon's timebase).
    fn on_frame(&mut self, now_s: f64, frame: &CanFrame);
    /// One cycle at `now_s` [s]; `last_cycle_us` is the previous cycle's compute time.
    fn cycle(&mut self, now_s: f64, last_cycle_us: u32, out: &mut Outbox) -> CycleInfo;
    /// Begin the controlled stop.
    fn request_shutdown(&mut self);
    /// The controlled stop is over (the even split is what `cycle` sends now).
    fn shutdown_complete(&self) -> bool;
}

/// Frames in and out. `recv` blocks for at most its poll interval and returns `Ok(None)`
/// when nothing came.
pub trait Transport: Send + Sync {
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError>;
    fn send(&self, frame: &CanFrame) -> Result<(), TransportError>;
    /// Socket counters, where the transport keeps them.
    fn counters(&self) -> BusCountersSnapshot {
        BusCountersSnapshot::default()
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

/// How the daemon runs.
pub struct DaemonOptions {
    pub params: GatewayParams,
    /// Print a statistics line every `params.stats_interval_s`.
    pub stats: bool,
    /// Where `--record` lines go.
    pub recorder: Option<Recorder>,
    /// Set (by a signal handler or a caller) to begin the controlled stop.
    pub stop: Arc<AtomicBool>,
    /// Stop by itself after this many cycles (tests, benchmarks); the stop is controlled.
    pub max_cycles: Option<u64>,
    /// systemd notifications.
    pub systemd: Systemd,
}

/// Counters of the daemon's own queues and of what it logged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DaemonCounters {
    /// Frames dropped because the RX queue was full.
    pub rx_queue_dropped: u64,
    /// Receive failures (other than timeouts).
    pub rx_errors: u64,
    /// CAN error frames received.
    pub error_frames: u64,
    /// Bus-off reports.
    pub bus_off: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Sends refused because the transmit queue was full.
    pub tx_queue_full: u64,
    /// Other send failures.
    pub tx_errors: u64,
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct DaemonReport {
    /// Over the whole run.
    pub stats: StatsSummary,
    pub counters: DaemonCounters,
    /// The last cycle's state and faults.
    pub last: CycleInfo,
    /// The controlled stop ran to completion (false: it hit the shutdown timeout).
    pub shutdown_complete: bool,
    /// What the real-time settings managed.
    pub rt_warnings: Vec<String>,
}

/// A received frame on its way to the cycle thread.
#[derive(Clone, Copy, Debug)]
struct RxItem {
    /// [us] receive time, daemon timebase.
    t_us: u64,
    frame: CanFrame,
}

/// Log at most once per interval; counts what it held back.
struct RateLimit {
    every_us: u64,
    last_us: Option<u64>,
    held: u64,
}

impl RateLimit {
    fn new(every: Duration) -> RateLimit {
        RateLimit {
            every_us: every.as_micros() as u64,
            last_us: None,
            held: 0,
        }
    }

    /// Some(number held back since the last log) when it is time to log.
    fn allow(&mut self, now_us: u64) -> Option<u64> {
        match self.last_us {
            Some(t) if now_us < t + self.every_us => {
                self.held += 1;
                None
            }
            _ => {
                self.last_us = Some(now_us);
                Some(std::mem::take(&mut self.held))
            }
        }
    }
}

#[derive(Default)]
struct Shared {
    /// Cycles completed (the watchdog's sign of life).
    heartbeat: AtomicU64,
    rx_queue_dropped: AtomicU64,
    rx_errors: AtomicU64,
    error_frames: AtomicU64,
    bus_off: AtomicU64,
    tx_frames: AtomicU64,
    tx_queue_full: AtomicU64,
    tx_errors: AtomicU64,
    /// The RX thread should end.
    rx_stop: AtomicBool,
}

fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

fn rx_thread(rx: Arc<dyn Transport>, queue: SyncSender<RxItem>, tb: Timebase, sh: Arc<Shared>) {
    let mut err_log = RateLimit::new(Duration::from_secs(1));
    let mut errframe_log = RateLimit::new(Duration::from_secs(1));
    let mut drop_log = RateLimit::new(Duration::from_secs(1));
    while !sh.rx_stop.load(Ordering::Relaxed) {
        match rx.recv() {
            Ok(None) => {}
            Ok(Some(Received::Frame { frame, rx_time })) => {
                let now_us = tb.now_us();
                let t_us = tb.from_wall(rx_time, wall_us(SystemTime::now()), now_us);
                match queue.try_send(RxItem { t_us, frame }) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        bump(&sh.rx_queue_dropped);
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
                bump(&sh.error_frames);
                if error.bus_off {
                    bump(&sh.bus_off);
                    // Always logged: bus-off stops all traffic until the controller restarts
                    // (restart-ms), and the inputs will go stale.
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
                bump(&sh.rx_errors);
                if let Some(held) = err_log.allow(tb.now_us()) {
                    tracing::warn!("{e} ({held} more since the last report)");
                }
                // A persistent failure (interface down) must not spin a core.
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

struct CycleThreadResult {
    stats: StatsSummary,
    last: CycleInfo,
    shutdown_complete: bool,
    rt_warnings: Vec<String>,
}

struct CycleCtx<C: Core> {
    core: C,
    tx: Arc<dyn Transport>,
    queue: Receiver<RxItem>,
    tb: Timebase,
    sh: Arc<Shared>,
    params: GatewayParams,
    stats_lines: bool,
    recorder: Option<Recorder>,
    stop: Arc<AtomicBool>,
    max_cycles: Option<u64>,
}

fn cycle_thread<C: Core>(mut cx: CycleCtx<C>) -> CycleThreadResult {
    let rt = rt::apply(&cx.params);
    for w in &rt.warnings {
        tracing::warn!("{w}");
    }
    if let Some(p) = rt.fifo_priority {
        tracing::info!("cycle thread: SCHED_FIFO priority {p}");
    }
    let period_us = u64::from(cx.params.period_us);
    let mut timer = DeadlineTimer::new(period_us * 1000);
    let mut total = CycleStats::default();
    let mut interval = CycleStats::default();
    let stats_every_us = (cx.params.stats_interval_s * 1e6) as u64;
    let mut next_stats_us = cx.tb.now_us() + stats_every_us;
    let shutdown_limit_us = u64::from(cx.params.shutdown_timeout_ms) * 1000;
    let mut out = Outbox::default();
    let mut last_compute_us: u32 = 0;
    let mut last = CycleInfo::default();
    let mut shutdown_since_us: Option<u64> = None;
    let mut tx_log = RateLimit::new(Duration::from_secs(1));
    let mut shutdown_complete = false;
    loop {
        let wake = timer.wait();
        let woke_us = cx.tb.at_mono_ns(wake.woke_ns);

        // Inputs: every frame received so far, in receive order.
        let mut newest_input_us: Option<u64> = None;
        while let Ok(item) = cx.queue.try_recv() {
            newest_input_us = Some(item.t_us);
            cx.core.on_frame(us_to_s(item.t_us), &item.frame);
            if let Some(r) = &cx.recorder {
                r.push(item.t_us, &item.frame);
            }
        }
        // A frame can arrive between the wake-up and the end of the drain: the cycle's time is
        // never earlier than the newest input it sees, so time runs forwards for the core and
        // in the record.
        let now_us = woke_us.max(newest_input_us.unwrap_or(0));
        let now_s = us_to_s(now_us);

        let stop_requested =
            cx.stop.load(Ordering::Relaxed) || cx.max_cycles.is_some_and(|m| total.cycles >= m);
        if stop_requested && shutdown_since_us.is_none() {
            tracing::info!("controlled stop: ramping the correction to zero");
            cx.core.request_shutdown();
            shutdown_since_us = Some(now_us);
            if let Some(r) = &cx.recorder {
                r.push_stop(now_us);
            }
        }

        out.clear();
        let info = cx.core.cycle(now_s, last_compute_us, &mut out);
        for f in out.frames() {
            match cx.tx.send(f) {
                Ok(()) => bump(&cx.sh.tx_frames),
                Err(e) => {
                    if matches!(e, TransportError::QueueFull { .. }) {
                        bump(&cx.sh.tx_queue_full);
                    } else {
                        bump(&cx.sh.tx_errors);
                    }
                    if let Some(held) = tx_log.allow(now_us) {
                        tracing::warn!("{e} ({held} more since the last report)");
                    }
                }
            }
            if let Some(r) = &cx.recorder {
                r.push(now_us, f);
            }
        }
        let done_ns = monotonic_ns();
        let compute_us = done_ns.saturating_sub(wake.woke_ns) / 1000;
        if let Some(t) = newest_input_us {
            let age = cx.tb.at_mono_ns(done_ns).saturating_sub(t);
            total.record_input_age(age);
            interval.record_input_age(age);
        }
        last_compute_us = u32::try_from(compute_us).unwrap_or(u32::MAX);
        let lateness_us = wake.lateness_ns() / 1000;
        total.record(lateness_us, compute_us, wake.skipped, period_us);
        interval.record(lateness_us, compute_us, wake.skipped, period_us);
        if wake.skipped > 0 {
            tracing::warn!(
                "cycle woke {lateness_us} us late: {} deadline(s) missed",
                wake.skipped
            );
        }
        if info != last {
            log_state_change(last, info);
            last = info;
        }
        cx.sh.heartbeat.fetch_add(1, Ordering::Relaxed);

        if cx.stats_lines && now_us >= next_stats_us {
            eprintln!("tvgw stats: {}", interval.summary());
            interval.clear();
            next_stats_us = now_us + stats_every_us;
        }
        if let Some(since) = shutdown_since_us {
            if cx.core.shutdown_complete() {
                shutdown_complete = true;
                break;
            }
            if now_us.saturating_sub(since) >= shutdown_limit_us {
                tracing::warn!(
                    "controlled stop not complete after {} ms; exiting",
                    cx.params.shutdown_timeout_ms
                );
                break;
            }
        }
    }
    CycleThreadResult {
        stats: total.summary(),
        last,
        shutdown_complete,
        rt_warnings: rt.warnings,
    }
}

fn log_state_change(from: CycleInfo, to: CycleInfo) {
    let name = |s: u8| crate::can::status::state_name(s).unwrap_or("?");
    let faults: Vec<&str> = crate::can::status::fault_names(to.faults).collect();
    if from.state != to.state {
        tracing::info!(
            "state {} -> {} (faults: {})",
            name(from.state),
            name(to.state),
            if faults.is_empty() {
                "none".to_string()
            } else {
                faults.join(", ")
            }
        );
    } else {
        tracing::debug!("faults now: {faults:?}");
    }
}

/// Run until a stop request has led through the controlled stop. Blocks the calling thread,
/// which pings the systemd watchdog.
pub fn run<C: Core + 'static>(
    core: C,
    rx: Arc<dyn Transport>,
    tx: Arc<dyn Transport>,
    opts: DaemonOptions,
) -> std::io::Result<DaemonReport> {
    let tb = Timebase::start();
    let sh = Arc::new(Shared::default());
    let (qtx, qrx) = sync_channel::<RxItem>(opts.params.rx_queue_frames);

    let rx_handle: JoinHandle<()> = {
        let (rx, sh) = (rx.clone(), sh.clone());
        std::thread::Builder::new()
            .name("tvgw-rx".into())
            .spawn(move || rx_thread(rx, qtx, tb, sh))?
    };
    let cx = CycleCtx {
        core,
        tx: tx.clone(),
        queue: qrx,
        tb,
        sh: sh.clone(),
        params: opts.params.clone(),
        stats_lines: opts.stats,
        recorder: opts.recorder,
        stop: opts.stop.clone(),
        max_cycles: opts.max_cycles,
    };
    let cycle_handle = match std::thread::Builder::new()
        .name("tvgw-cycle".into())
        .spawn(move || cycle_thread(cx))
    {
        Ok(h) => h,
        Err(e) => {
            sh.rx_stop.store(true, Ordering::Relaxed);
            let _ = rx_handle.join();
            return Err(e);
        }
    };

    // Watch: READY after the first cycle, watchdog pings while cycles complete.
    let sd = &opts.systemd;
    let ping_every = sd.ping_interval();
    let mut ready = false;
    let mut stopping_told = false;
    let mut last_beat = 0;
    let mut last_ping = Instant::now();
    while !cycle_handle.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        let beat = sh.heartbeat.load(Ordering::Relaxed);
        if !ready && beat > 0 {
            sd.ready("cycling");
            ready = true;
        }
        if let Some(every) = ping_every {
            if last_ping.elapsed() >= every && beat != last_beat {
                sd.ping();
                last_ping = Instant::now();
                last_beat = beat;
            }
        }
        if !stopping_told && opts.stop.load(Ordering::Relaxed) {
            sd.stopping();
            stopping_told = true;
        }
    }
    let result = cycle_handle.join();
    sh.rx_stop.store(true, Ordering::Relaxed);
    let _ = rx_handle.join();
    let result = result.map_err(|_| std::io::Error::other("the cycle thread panicked"))?;
    let r = |c: &AtomicU64| c.load(Ordering::Relaxed);
    Ok(DaemonReport {
        stats: result.stats,
        counters: DaemonCounters {
            rx_queue_dropped: r(&sh.rx_queue_dropped),
            rx_errors: r(&sh.rx_errors),
            error_frames: r(&sh.error_frames),
            bus_off: r(&sh.bus_off),
            tx_frames: r(&sh.tx_frames),
            tx_queue_full: r(&sh.tx_queue_full),
            tx_errors: r(&sh.tx_errors),
        },
        last: result.last,
        shutdown_complete: result.shutdown_complete,
        rt_warnings: result.rt_warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_counts_what_it_holds_back() {
        let mut r = RateLimit::new(Duration::from_secs(1));
        assert_eq!(r.allow(0), Some(0));
        assert_eq!(r.allow(10), None);
        assert_eq!(r.allow(999_999), None);
        assert_eq!(r.allow(1_000_000), Some(2));
    }

    #[test]
    fn outbox_holds_its_capacity() {
        let mut o = Outbox::default();
        let f = CanFrame::new(1, false, &[]).unwrap();
        for _ in 0..Outbox::CAPACITY {
            assert!(o.push(f));
        }
        assert!(!o.push(f));
        assert_eq!(o.frames().len(), Outbox::CAPACITY);
        o.clear();
        assert!(o.frames().is_empty());
    }

    /// Counts what it gets; after a stop request it sends three more cycles, then is done.
    struct Echo {
        seen: u8,
        last_rx_s: f64,
        ramp_left: Option<u8>,
    }

    impl Core for Echo {
        fn on_frame(&mut self, now_s: f64, _frame: &CanFrame) {
            self.seen = self.seen.wrapping_add(1);
            self.last_rx_s = now_s;
        }
        fn cycle(&mut self, now_s: f64, _last: u32, out: &mut Outbox) -> CycleInfo {
            assert!(
                now_s >= self.last_rx_s,
                "frames come before the cycle that sees them"
            );
            let ramp = self.ramp_left.unwrap_or(9);
            out.push(CanFrame::new(0xA0, false, &[self.seen, ramp]).unwrap());
            if let Some(r) = &mut self.ramp_left {
                *r = r.saturating_sub(1);
            }
            CycleInfo {
                state: u8::from(self.seen > 0),
                faults: 0,
            }
        }
        fn request_shutdown(&mut self) {
            self.ramp_left = Some(3);
        }
        fn shutdown_complete(&self) -> bool {
            self.ramp_left == Some(0)
        }
    }

    #[test]
    fn frames_reach_the_core_and_a_stop_runs_the_controlled_stop() {
        let mut nodes = super::super::loopback::bus(2, Duration::from_millis(5));
        let peer = nodes.pop().unwrap();
        let gw: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
        let stop = Arc::new(AtomicBool::new(false));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.log");
        let (recorder, writer) = super::super::record::start(&path, "lo0", 1024).unwrap();
        let opts = DaemonOptions {
            params: GatewayParams::default(),
            stats: false,
            recorder: Some(recorder),
            stop: stop.clone(),
            max_cycles: None,
            systemd: Systemd::from_env(),
        };
        let core = Echo {
            seen: 0,
            last_rx_s: 0.0,
            ramp_left: None,
        };
        let handle = std::thread::spawn(move || run(core, gw.clone(), gw, opts));
        for i in 0..10u8 {
            peer.send(&CanFrame::new(0x10, false, &[i]).unwrap())
                .unwrap();
            std::thread::sleep(Duration::from_millis(3));
        }
        std::thread::sleep(Duration::from_millis(50));
        stop.store(true, Ordering::Relaxed);
        let report = handle.join().unwrap().unwrap();
        assert!(report.shutdown_complete);
        assert_eq!(report.last.state, 1);
        assert!(report.stats.cycles >= 10, "{:?}", report.stats);
        assert_eq!(report.counters.tx_frames, report.stats.cycles);

        // The peer saw every cycle's frame; the last ones count the ramp down to zero.
        let mut got = Vec::new();
        while let Some(Received::Frame { frame, .. }) = peer.recv().unwrap() {
            got.push([frame.data()[0], frame.data()[1]]);
        }
        assert_eq!(got.len() as u64, report.stats.cycles);
        assert_eq!(got.last().unwrap(), &[10, 1]);
        assert!(got.iter().any(|d| d[1] == 3));

        // The record has the ten inputs and every sent frame, in processing order, in time
        // order, each input before the cycle that used it.
        let (written, dropped) = writer.finish().unwrap();
        assert_eq!(dropped, 0);
        assert_eq!(
            written,
            10 + report.stats.cycles + 1,
            "inputs, frames, stop marker"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let inputs: Vec<&&str> = lines.iter().filter(|l| l.contains(" 010#")).collect();
        assert_eq!(inputs.len(), 10);
        let marker = lines
            .iter()
            .position(|l| l.contains(" tvgw-stop 000#"))
            .unwrap();
        assert!(
            lines.len() - marker <= 5,
            "the stop begins a few cycles before the end"
        );
        let known = |l: &&str| l.contains(" lo0 ") || l.contains(" tvgw-stop ");
        assert!(lines.iter().all(|l| l.starts_with('(') && known(l)));
    }
}
