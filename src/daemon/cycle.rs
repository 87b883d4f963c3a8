//! The cycle thread: every period at an absolute deadline, the frames received since the last
//! cycle into the gateway in receive order, one gateway cycle, its frames out; then the
//! statistics, the record and the controlled stop.
//!
//! With `[gateway] trigger = "data"` the thread waits instead until a frame arrives or the
//! gateway's next absolute deadline, hands each frame to the gateway as it comes and runs the
//! cycle as soon as the gateway says one is due (its sensor set complete, or the deadline:
//! `gateway::trigger`).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::can::status;
use crate::gateway::{CycleReport, Gateway, Trigger, TriggerMode, TxFrames};
use crate::rt::clock::monotonic_ns;
use crate::rt::{sched, DeadlineTimer, RateLimit, RxLoop, Timebase, Transport, Wakeup};

use super::record::Recorder;
use super::stats::{CycleStats, StatsSummary};
use super::GatewayParams;

/// Deadline cycles with the sensor set spread too wide for the data trigger before the
/// daemon warns (0.1 s at 5 ms: not a single late frame).
const SPREAD_WARN_CYCLES: u64 = 20;

/// What the cycle thread works with.
pub(super) struct CycleCtx {
    pub gateway: Gateway,
    /// One transport per bus of the gateway's network, by [`Bus`] index.
    pub buses: Vec<Arc<dyn Transport>>,
    pub rx: RxLoop,
    pub tb: Timebase,
    /// Cycles completed (the watchdog's sign of life).
    pub heartbeat: Arc<AtomicU64>,
    pub params: GatewayParams,
    /// Where the `--stats` lines go (a task on the I/O runtime prints them).
    pub stats: Option<tokio::sync::mpsc::Sender<StatsSummary>>,
    pub recorder: Option<Recorder>,
    pub stop: Arc<AtomicBool>,
    pub max_cycles: Option<u64>,
}

/// What the cycle thread hands back when it ends.
pub(super) struct CycleResult {
    pub gateway: Gateway,
    pub rx: RxLoop,
    pub stats: StatsSummary,
    pub last: CycleReport,
    pub shutdown_complete: bool,
    pub rt_warnings: Vec<String>,
}

/// The loop's running state beside the context.
struct Loop {
    timer: DeadlineTimer,
    period_us: u64,
    total: CycleStats,
    interval: CycleStats,
    next_stats_us: u64,
    stats_every_us: u64,
    out: TxFrames,
    last_compute_us: u32,
    last: CycleReport,
    shutdown_since_us: Option<u64>,
    tx_log: RateLimit,
}

pub(super) fn cycle_thread(mut cx: CycleCtx) -> CycleResult {
    let p = &cx.params;
    let rt = sched::apply(p.rt_priority, &p.cpu_affinity, p.mlockall);
    for w in &rt.warnings {
        tracing::warn!("{w}");
    }
    if let Some(prio) = rt.fifo_priority {
        tracing::info!("cycle thread: SCHED_FIFO priority {prio}");
    }
    let period_us = u64::from(p.period_us);
    let stats_every_us = (p.stats_interval_s * 1e6) as u64;
    let shutdown_limit_us = u64::from(p.shutdown_timeout_ms) * 1000;
    let mut lp = Loop {
        timer: DeadlineTimer::new(period_us * 1000),
        period_us,
        total: CycleStats::default(),
        interval: CycleStats::default(),
        next_stats_us: cx.tb.now_us() + stats_every_us,
        stats_every_us,
        out: TxFrames::default(),
        last_compute_us: 0,
        last: CycleReport::default(),
        shutdown_since_us: None,
        tx_log: RateLimit::new(Duration::from_secs(1)),
    };
    let shutdown_complete = loop {
        let (wake, now_us, newest_input_us, trigger) = match cx.gateway.trigger_mode() {
            TriggerMode::Deadline => {
                let (wake, now_us, newest) = wake_and_feed(&mut cx, &mut lp);
                (wake, now_us, newest, Trigger::Deadline)
            }
            TriggerMode::Data => feed_until_due(&mut cx),
        };
        begin_stop_if_asked(&mut cx, &mut lp, now_us);
        let report = cx
            .gateway
            .cycle_by(trigger, now_us, lp.last_compute_us, &mut lp.out);
        send(&cx, &mut lp, now_us);
        measure(&cx, &mut lp, &wake, newest_input_us, trigger);
        if report.set_spread_wide {
            count_spread_wide(&cx, &mut lp);
        }
        if (report.state, report.faults) != (lp.last.state, lp.last.faults) {
            log_state_change(&lp.last, &report);
        }
        lp.last = report;
        cx.heartbeat.fetch_add(1, Ordering::Relaxed);
        if let Some(lines) = cx.stats.as_ref().filter(|_| now_us >= lp.next_stats_us) {
            // Never waits: with the printer behind, the line is dropped.
            let _ = lines.try_send(lp.interval.summary());
            lp.interval.clear();
            lp.next_stats_us = now_us + lp.stats_every_us;
        }
        if let Some(since) = lp.shutdown_since_us {
            if cx.gateway.shutdown_complete() {
                break true;
            }
            if now_us.saturating_sub(since) >= shutdown_limit_us {
                tracing::warn!(
                    "controlled stop not complete after {} ms; exiting",
                    cx.params.shutdown_timeout_ms
                );
                break false;
            }
        }
    };
    CycleResult {
        gateway: cx.gateway,
        rx: cx.rx,
        stats: lp.total.summary(),
        last: lp.last,
        shutdown_complete,
        rt_warnings: rt.warnings,
    }
}

/// Sleep to the next deadline, then every frame received so far into the gateway, in receive
/// order. The wake-up, the cycle's time [us] and the newest input's time [us].
fn wake_and_feed(cx: &mut CycleCtx, lp: &mut Loop) -> (Wakeup, u64, Option<u64>) {
    let wake = lp.timer.wait();
    let woke_us = cx.tb.at_mono_ns(wake.woke_ns);
    let mut newest_input_us: Option<u64> = None;
    while let Some(item) = cx.rx.try_next() {
        newest_input_us = Some(item.t_us);
        cx.gateway.on_frame(item.t_us, item.bus, &item.frame);
        if let Some(r) = &cx.recorder {
            r.push(item.t_us, item.bus, &item.frame);
        }
    }
    // A frame can arrive between the wake-up and the end of the drain: the cycle's time is
    // never earlier than the newest input it sees, so time runs forwards for the gateway and
    // in the record.
    let now_us = woke_us.max(newest_input_us.unwrap_or(0));
    (wake, now_us, newest_input_us)
}

/// Data-triggered: every frame into the gateway as it arrives, until a cycle is due (the
/// sensor set complete, or the gateway's absolute deadline, waited for in between). The
/// wake-up (its "deadline" the moment the cycle became due: the deadline, or the completing
/// frame's receive time), the cycle's time [us], the newest input's time [us], the trigger.
fn feed_until_due(cx: &mut CycleCtx) -> (Wakeup, u64, Option<u64>, Trigger) {
    let mut newest_input_us: Option<u64> = None;
    loop {
        let now_us = cx.tb.now_us().max(newest_input_us.unwrap_or(0));
        let deadline_us = cx.gateway.next_deadline_us(now_us);
        if let Some(trigger) = cx.gateway.due(now_us) {
            let due_us = match trigger {
                Trigger::Deadline => deadline_us,
                Trigger::Data => newest_input_us.unwrap_or(now_us),
            };
            let woke_ns = monotonic_ns();
            let period_us = cx.gateway.period_us().max(1);
            let wake = Wakeup {
                deadline_ns: cx.tb.mono_ns_at(due_us),
                woke_ns,
                skipped: match trigger {
                    Trigger::Deadline => now_us.saturating_sub(deadline_us) / period_us,
                    Trigger::Data => 0,
                },
            };
            return (wake, now_us, newest_input_us, trigger);
        }
        let wake_ns = cx.tb.mono_ns_at(cx.gateway.wake_us(now_us));
        let timeout = Duration::from_nanos(wake_ns.saturating_sub(monotonic_ns()));
        if let Some(item) = cx.rx.next_within(timeout) {
            newest_input_us = Some(newest_input_us.unwrap_or(0).max(item.t_us));
            cx.gateway.on_frame(item.t_us, item.bus, &item.frame);
            if let Some(r) = &cx.recorder {
                r.push(item.t_us, item.bus, &item.frame);
            }
        }
    }
}

/// A cycle the data trigger could not run, the sensor set spread too wide: counted, and
/// warned about once it is no single late frame.
fn count_spread_wide(cx: &CycleCtx, lp: &mut Loop) {
    lp.total.set_spread_wide += 1;
    lp.interval.set_spread_wide += 1;
    if lp.total.set_spread_wide == SPREAD_WARN_CYCLES {
        tracing::warn!(
            "the sensor set ({}) has sent but spread over more than half a period in {} \
             cycles: the data trigger cannot complete it, the cycles run on the deadline",
            cx.gateway.sensor_set().join(", "),
            SPREAD_WARN_CYCLES
        );
    }
}

/// Begin the controlled stop at the first cycle after a stop request (or the cycle limit).
fn begin_stop_if_asked(cx: &mut CycleCtx, lp: &mut Loop, now_us: u64) {
    let asked =
        cx.stop.load(Ordering::Relaxed) || cx.max_cycles.is_some_and(|m| lp.total.cycles >= m);
    if asked && lp.shutdown_since_us.is_none() {
        tracing::info!("controlled stop: ramping the correction to zero");
        cx.gateway.request_shutdown();
        lp.shutdown_since_us = Some(now_us);
        if let Some(r) = &cx.recorder {
            r.push_stop(now_us);
        }
    }
}

/// The cycle's frames to their buses' transports (which count them) and the record. A frame
/// for a bus the network does not let tvgw write is never sent (the gateway puts none there;
/// this holds whatever it does).
fn send(cx: &CycleCtx, lp: &mut Loop, now_us: u64) {
    for (bus, f) in lp.out.iter() {
        let transport = cx
            .buses
            .get(bus.index())
            .filter(|_| cx.gateway.network().writable(bus));
        let Some(transport) = transport else {
            if let Some(held) = lp.tx_log.allow(now_us) {
                tracing::error!(
                    "frame {:#x} for bus {} not sent: not a bus tvgw may write ({held} more since the last report)",
                    f.raw_id(),
                    bus.0
                );
            }
            continue;
        };
        if let Err(e) = transport.send(f) {
            if let Some(held) = lp.tx_log.allow(now_us) {
                tracing::warn!("{e} ({held} more since the last report)");
            }
        }
        if let Some(r) = &cx.recorder {
            r.push(now_us, bus, f);
        }
    }
}

/// Compute time, wake-up lateness, missed deadlines, the newest input's age and the
/// trigger.
fn measure(
    cx: &CycleCtx,
    lp: &mut Loop,
    wake: &Wakeup,
    newest_input_us: Option<u64>,
    trigger: Trigger,
) {
    let done_ns = monotonic_ns();
    let compute_us = done_ns.saturating_sub(wake.woke_ns) / 1000;
    let age = newest_input_us.map(|t| cx.tb.at_mono_ns(done_ns).saturating_sub(t));
    if let Some(age) = age {
        lp.total.record_input_age(age);
        lp.interval.record_input_age(age);
    }
    if trigger == Trigger::Data {
        lp.total.record_data_trigger(age);
        lp.interval.record_data_trigger(age);
    }
    lp.last_compute_us = u32::try_from(compute_us).unwrap_or(u32::MAX);
    let lateness_us = wake.lateness_ns() / 1000;
    lp.total
        .record(lateness_us, compute_us, wake.skipped, lp.period_us);
    lp.interval
        .record(lateness_us, compute_us, wake.skipped, lp.period_us);
    if wake.skipped > 0 {
        tracing::warn!(
            "cycle woke {lateness_us} us late: {} deadline(s) missed",
            wake.skipped
        );
    }
}

fn log_state_change(from: &CycleReport, to: &CycleReport) {
    let faults: Vec<&str> = status::fault_names(to.faults).collect();
    if from.state != to.state {
        tracing::info!(
            "state {} -> {} (faults: {})",
            from.state.name(),
            to.state.name(),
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
