//! The daemon's two threads of its own and its tasks on the I/O runtime.
//!
//! ```text
//!  I/O thread (rt::io, tokio current-thread runtime), one task each:
//!    receive, per bus:  tokio socket --await (kernel timestamp)--> bounded queue  (rt::RxLoop)
//!    signals:           SIGINT/SIGTERM -> stop request                           (rt::io)
//!    systemd:           READY after the first cycle, watchdog pings while cycles complete,
//!                       STOPPING once a stop is requested                        (watch)
//!    statistics:        the `--stats` lines the cycle thread hands over          (print_stats)
//!  cycle thread (SCHED_FIFO as deployed; no async code):                          (cycle.rs)
//!    every period at an absolute deadline (or as the sensor set completes):
//!      drain the queue -> Gateway::on_frame(t_rx) ... Gateway::cycle(t_now)
//!      -> frames: one non-blocking write each on the bus's socket; record; statistics
//!  calling thread: starts everything, joins the cycle thread, returns the report
//! ```
//!
//! The queue is the one hand-over from the runtime to the cycle thread (a futex wake-up),
//! and the statistics channel the one back. Frames reach the gateway only on the cycle
//! thread, in receive order and between two cycles, so the gateway stays single-threaded and
//! a recorded run replays exactly.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::gateway::{Counters, CycleReport, Gateway, TriggerMode};
use crate::rt::{io, sched, BusCountersSnapshot, RxLoop, Timebase, Transport};

use super::cycle::{cycle_thread, CycleCtx};
use super::record::Recorder;
use super::stats::StatsSummary;
use super::systemd::Systemd;
use super::GatewayParams;

/// How the daemon runs.
pub struct DaemonOptions {
    /// The `[gateway]` section. Its `period_us` gives way to the gateway's own period (the
    /// DBC cycle time of the torque messages), with a warning when they differ.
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

impl DaemonOptions {
    /// `params`, stopped by `stop`: no statistics lines, no record, no cycle limit, systemd as
    /// the environment says.
    pub fn new(params: GatewayParams, stop: Arc<AtomicBool>) -> DaemonOptions {
        DaemonOptions {
            params,
            stats: false,
            recorder: None,
            stop,
            max_cycles: None,
            systemd: Systemd::from_env(),
        }
    }
}

/// What the transport counted, and the daemon's own receive queue.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct DaemonCounters {
    /// Frames dropped because the receive queue was full.
    pub rx_queue_dropped: u64,
    /// The transports' own counters (frames, errors, error frames, bus-off, full queue),
    /// summed over the buses.
    #[serde(flatten)]
    pub bus: BusCountersSnapshot,
}

/// What a finished run reports.
#[derive(Clone, Debug)]
pub struct DaemonReport {
    /// Over the whole run.
    pub stats: StatsSummary,
    pub counters: DaemonCounters,
    /// What the gateway counted (frames per message and kind, guard interventions).
    pub gateway: Counters,
    /// The last cycle.
    pub last: CycleReport,
    /// The controlled stop ran to completion (false: it hit the shutdown timeout).
    pub shutdown_complete: bool,
    /// What the real-time settings managed.
    pub rt_warnings: Vec<String>,
}

/// Run `gateway` on `bus` (a network of one bus) until a stop request has led through the
/// controlled stop. Blocks the calling thread until the cycle thread ends.
pub fn run(
    gateway: Gateway,
    bus: Arc<dyn Transport>,
    opts: DaemonOptions,
) -> std::io::Result<DaemonReport> {
    run_buses(gateway, vec![bus], opts)
}

/// [`run`] on one transport per bus of the gateway's network (`buses[k]` is bus `k`): one
/// receive task per bus into one queue, each frame sent on its bus's transport.
pub fn run_buses(
    mut gateway: Gateway,
    buses: Vec<Arc<dyn Transport>>,
    opts: DaemonOptions,
) -> std::io::Result<DaemonReport> {
    if buses.len() != gateway.network().buses.len() {
        return Err(std::io::Error::other(format!(
            "{} transports for a network of {} buses",
            buses.len(),
            gateway.network().buses.len()
        )));
    }
    let tb = Timebase::start();
    let mut params = opts.params.clone();
    // The torque messages' DBC cycle time is the period; the receivers' timeouts are set
    // for what is sent.
    let period_us = gateway.period_us();
    if u64::from(params.period_us) != period_us {
        tracing::warn!(
            "[gateway] period_us = {} but the DBC's torque messages have a {period_us} us cycle \
             time: using the DBC's",
            params.period_us
        );
        params.period_us = u32::try_from(period_us).unwrap_or(u32::MAX);
    }
    gateway.set_trigger_mode(params.trigger);
    // Data-triggered, the receive tasks are on the path to the cycle: their thread (the
    // process's I/O thread) real-time too, one step below the cycle thread (which preempts
    // it). Where the cycle waits on the receive side, a receiver under normal scheduling
    // waits for whatever ordinary task the frame's arrival interrupted (on a shared CPU the
    // sender itself, until it sleeps again): hundreds of microseconds now and then.
    let io_priority = params.rt_priority.saturating_sub(1).max(1);
    if params.trigger == TriggerMode::Data && params.rt_priority > 0 {
        if let Err(e) = io::set_fifo(io_priority) {
            tracing::warn!("cannot set SCHED_FIFO {io_priority} on the I/O thread ({e})");
        }
    }
    // Held until the daemon returns: the kernel drops the request when the file closes.
    let mut rt_warnings = Vec::new();
    let _cpu_latency = params
        .cpu_latency_us
        .and_then(|us| request_cpu_latency(us, &mut rt_warnings));
    let rx = RxLoop::spawn_buses("tvgw-rx", buses.clone(), tb, params.rx_queue_frames)?;
    let heartbeat = Arc::new(AtomicU64::new(0));
    let (tasks, stats) = Tasks::start(&opts, &heartbeat)?;
    let cx = CycleCtx {
        gateway,
        buses: buses.clone(),
        rx,
        tb,
        heartbeat: heartbeat.clone(),
        params,
        stats,
        recorder: opts.recorder,
        stop: opts.stop.clone(),
        max_cycles: opts.max_cycles,
    };
    let cycle = std::thread::Builder::new()
        .name("tvgw-cycle".into())
        .spawn(move || cycle_thread(cx))?;
    let result = cycle
        .join()
        .map_err(|_| std::io::Error::other("the cycle thread panicked"))?;
    tasks.finish()?;
    let rx_queue_dropped = result.rx.stop()?;
    Ok(DaemonReport {
        stats: result.stats,
        counters: DaemonCounters {
            rx_queue_dropped,
            bus: buses
                .iter()
                .map(|b| b.counters())
                .fold(BusCountersSnapshot::default(), |a, b| a.plus(&b)),
        },
        gateway: result.gateway.counters().clone(),
        last: result.last,
        shutdown_complete: result.shutdown_complete,
        rt_warnings: rt_warnings.into_iter().chain(result.rt_warnings).collect(),
    })
}

/// `[gateway] cpu_latency_us` as a held PM QoS request, or a warning (logged and added to
/// `warnings`) and none.
fn request_cpu_latency(
    latency_us: u32,
    warnings: &mut Vec<String>,
) -> Option<sched::CpuLatencyRequest> {
    match sched::CpuLatencyRequest::request(latency_us) {
        Ok(r) => {
            tracing::info!("CPU wake-up latency: {latency_us} us requested (PM QoS)");
            Some(r)
        }
        Err(e) => {
            let w = format!(
                "cannot request a CPU wake-up latency of {latency_us} us at {} ({e}); CPUs \
                 keep their idle states",
                sched::CPU_DMA_LATENCY
            );
            tracing::warn!("{w}");
            warnings.push(w);
            None
        }
    }
}

/// The daemon's own tasks on the I/O runtime (the receive tasks are the [`RxLoop`]'s).
struct Tasks {
    watchdog: tokio::task::JoinHandle<()>,
    cycle_done: Arc<AtomicBool>,
    printer: Option<tokio::task::JoinHandle<()>>,
}

impl Tasks {
    /// The systemd task, and the statistics printer when `opts` asks for `--stats` lines
    /// (with the sender the cycle thread hands them to).
    fn start(
        opts: &DaemonOptions,
        heartbeat: &Arc<AtomicU64>,
    ) -> std::io::Result<(Tasks, Option<tokio::sync::mpsc::Sender<StatsSummary>>)> {
        let (stats, printer) = if opts.stats {
            let (tx, rx) = tokio::sync::mpsc::channel(STATS_QUEUE);
            (Some(tx), Some(io::spawn(print_stats(rx))?))
        } else {
            (None, None)
        };
        let cycle_done = Arc::new(AtomicBool::new(false));
        let watchdog = io::spawn(watch(
            heartbeat.clone(),
            opts.systemd.clone(),
            opts.stop.clone(),
            cycle_done.clone(),
        ))?;
        let tasks = Tasks {
            watchdog,
            cycle_done,
            printer,
        };
        Ok((tasks, stats))
    }

    /// After the cycle thread has ended: the systemd task's last look (a stop that completed
    /// between two looks still tells STOPPING), the statistics lines left (the cycle thread's
    /// sender is gone with it, so the printer ends).
    fn finish(self) -> std::io::Result<()> {
        self.cycle_done.store(true, Ordering::Relaxed);
        io::join(self.watchdog)?;
        if let Some(p) = self.printer {
            io::join(p)?;
        }
        Ok(())
    }
}

/// Statistics lines waiting to be printed; the cycle thread drops a line rather than wait.
const STATS_QUEUE: usize = 4;

/// Print each `--stats` line the cycle thread hands over, until it is gone.
async fn print_stats(mut lines: tokio::sync::mpsc::Receiver<StatsSummary>) {
    while let Some(s) = lines.recv().await {
        eprintln!("tvgw stats: {s}");
    }
}

/// Until the cycle thread has ended (`done`, then one last look): READY after the first
/// cycle, watchdog pings while cycles complete, STOPPING once a stop is requested. Looks
/// every 20 ms.
async fn watch(
    heartbeat: Arc<AtomicU64>,
    sd: Systemd,
    stop: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
) {
    let ping_every = sd.ping_interval();
    let mut ready = false;
    let mut stopping_told = false;
    let mut last_beat = 0;
    let mut last_ping = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let last_look = done.load(Ordering::Relaxed);
        let beat = heartbeat.load(Ordering::Relaxed);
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
        if !stopping_told && stop.load(Ordering::Relaxed) {
            sd.stopping();
            stopping_told = true;
        }
        if last_look {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::map::SignalMap;
    use crate::can::{CanFrame, Network};
    use crate::gateway::CoreParams;
    use crate::rt::{loopback, Received};
    use crate::safety::State;

    #[test]
    fn frames_reach_the_gateway_and_a_stop_runs_the_controlled_stop() {
        let mut nodes = loopback::bus(2, Duration::from_millis(5));
        let peer = nodes.pop().unwrap();
        let gw_node: Arc<dyn Transport> = Arc::new(nodes.pop().unwrap());
        let stop = Arc::new(AtomicBool::new(false));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.log");
        let (recorder, writer) = super::super::record::start(&path, "lo0", 1024).unwrap();
        let opts = DaemonOptions {
            recorder: Some(recorder),
            ..DaemonOptions::new(GatewayParams::default(), stop.clone())
        };
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).unwrap();
        let p = CoreParams::default();
        let gateway = Gateway::new(&p, net, map, crate::control::Mode::Mpc).unwrap();
        let handle = std::thread::spawn(move || run(gateway, gw_node, opts));
        // Frames on an identifier the gateway does not know: counted, nothing else.
        for i in 0..10u8 {
            peer.send(&CanFrame::new(0x10, false, &[i]).unwrap())
                .unwrap();
            std::thread::sleep(Duration::from_millis(3));
        }
        std::thread::sleep(Duration::from_millis(50));
        stop.store(true, Ordering::Relaxed);
        let report = handle.join().unwrap().unwrap();
        assert!(report.shutdown_complete);
        assert_eq!(report.last.state, State::Init, "no inputs: never active");
        assert_eq!(report.gateway.frames, 10);
        assert_eq!(report.gateway.unknown_id, 10);
        // About 16 cycles in 80 ms; a loaded host skips deadlines.
        assert!(report.stats.cycles >= 3, "{:?}", report.stats);
        assert_eq!(report.gateway.cycles, report.stats.cycles);
        // Five frames a cycle, counted by the transport, seen by the peer.
        assert_eq!(report.counters.bus.tx_frames, 5 * report.stats.cycles);
        assert_eq!(report.counters.bus.rx_frames, 10);
        let mut got = 0;
        while let Some(Received::Frame { .. }) = peer.recv().unwrap() {
            got += 1;
        }
        assert_eq!(got, 5 * report.stats.cycles);

        // The record has the ten inputs and every sent frame, in processing order, in time
        // order, each input before the cycle that used it.
        let (written, dropped) = writer.finish().unwrap();
        assert_eq!(dropped, 0);
        assert_eq!(
            written,
            10 + 5 * report.stats.cycles + 1,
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
            lines.len() - marker <= 5 * 5,
            "the stop begins a few cycles before the end"
        );
        let known = |l: &&str| l.contains(" lo0 ") || l.contains(" tvgw-stop ");
        assert!(lines.iter().all(|l| l.starts_with('(') && known(l)));
    }
}
