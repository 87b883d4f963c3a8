//! The simulated vehicle in real time: [`SimVehicle`] (the very vehicle of `tvgw simulate`)
//! stepped at its plant step against absolute deadlines, speaking CAN frames over any
//! [`Transport`] (SocketCAN in `tvgw sim-ecu`, the in-process loopback in tests and
//! benchmarks), with the receive loop and the deadline timer the daemon uses too
//! ([`crate::rt`]).
//!
//! The vehicle sends nothing until the gateway's first valid `TVGW_STATUS` arrives (or
//! `wait_s` passed without one): then scenario time starts at 0 with the gateway in the same
//! position as in `tvgw simulate`, alive and without inputs, and tests do not race its
//! start-up. Should the loop fall behind, the plant catches up with extra steps (a vehicle
//! does not pause when its ECU is late), at most [`MAX_CATCH_UP_STEPS`] per tick: after a
//! longer stall of this process (a loaded or emulated machine) the simulated time slips behind
//! the wall clock instead of jumping, so the gateway never sees the vehicle leap, and the slip
//! is reported. The trace has one row per 5 ms, as `simulate`'s.
//!
//! With [`VehicleOptions::log_frames`] the run keeps every frame it took from the bus (with
//! the plant step it was taken before) and every frame it sent: [`rerun`] then drives the
//! same vehicle offline through the same frames at the same steps and gives the same trace
//! bit for bit, whatever the schedule the machine's load made of the real-time run. With the
//! daemon's `--record` (which `tvgw replay` reproduces bit for bit) that pins down both halves
//! of a real-time closed loop on any host.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::can::map::SignalMap;
use crate::can::{CanFrame, Network};
use crate::gateway::{Bus, OwnFrames};
use crate::rt::{DeadlineTimer, Histogram, Percentiles, RxLoop, Timebase, Transport, Wakeup};

use super::bus::{BusCounters, BusFrame};
use super::closed_loop::{SimVehicle, Summary, CYCLE_S};
use super::faults::FaultInjector;
use super::trace::{GatewayStatus, TraceRow};

/// Most plant steps run in one tick to catch up with the wall clock (10 ms at 1 ms steps:
/// two control cycles).
pub const MAX_CATCH_UP_STEPS: u64 = 10;

/// Frames that may wait between the receive thread and the plant loop.
const RX_QUEUE_FRAMES: usize = 4096;

/// How the vehicle runs.
pub struct VehicleOptions {
    /// [s] longest wait for the gateway's first status frame.
    pub wait_s: f64,
    /// Start at once.
    pub no_wait: bool,
    /// Set to end the run early.
    pub stop: Arc<AtomicBool>,
    /// Keep every frame taken and sent ([`VehicleRun::frames`], for [`rerun`]).
    pub log_frames: bool,
}

/// A frame the vehicle took from the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Taken {
    /// The plant step it was taken before (0 while waiting for the gateway).
    pub step: u64,
    /// The maneuver ran (before it, only the gateway's status is kept).
    pub running: bool,
    pub bus: Bus,
    pub frame: CanFrame,
}

/// Every frame of a run, in order ([`VehicleOptions::log_frames`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameLog {
    /// Taken from the bus, in receive order.
    pub taken: Vec<Taken>,
    /// Sent, in send order (with the frames that failed to send).
    pub sent: Vec<BusFrame>,
    /// Plant steps run.
    pub steps: u64,
}

/// What [`rerun`] gives: the trace and the frames the vehicle sent.
#[derive(Clone, Debug)]
pub struct Rerun {
    pub rows: Vec<TraceRow>,
    pub sent: Vec<BusFrame>,
}

/// A finished real-time run.
pub struct VehicleRun {
    /// One row per 5 ms of scenario time.
    pub rows: Vec<TraceRow>,
    /// The figures of `simulate`'s summary line.
    pub summary: Summary,
    /// [s] scenario time reached.
    pub time_s: f64,
    /// [s] wall time from the start of the wait to the start of the maneuver.
    pub started_after_s: Option<f64>,
    /// A valid status frame of the gateway was seen.
    pub saw_gateway: bool,
    /// The sensor bus' counters.
    pub bus: BusCounters,
    /// Frames that could not be sent.
    pub send_errors: u64,
    /// Received frames dropped because the loop did not drain them in time.
    pub rx_dropped: u64,
    /// Extra plant steps run to catch up with the wall clock.
    pub caught_up: u64,
    /// Plant steps the simulated time fell behind the wall clock.
    pub slipped: u64,
    /// Wake-up lateness of the plant loop.
    pub lateness: Percentiles,
    /// [s] plant step.
    pub step_s: f64,
    /// The vehicle's fault injector with its counters, when it had one.
    pub faults: Option<FaultInjector>,
    /// Every frame taken and sent, when [`VehicleOptions::log_frames`] asked for it.
    pub frames: Option<FrameLog>,
}

/// The plant loop's running state.
struct Loop {
    vehicle: SimVehicle,
    own: OwnFrames,
    /// One transport per bus, by [`Bus`] index.
    buses: Vec<Arc<dyn Transport>>,
    status: Option<GatewayStatus>,
    per_row: u64,
    total_steps: u64,
    n: u64,
    rows: Vec<TraceRow>,
    out: Vec<BusFrame>,
    lateness: Histogram,
    caught_up: u64,
    slipped: u64,
    send_errors: u64,
    log: Option<FrameLog>,
}

/// Run `vehicle` in real time on `bus` (a network of one bus) until its scenario ends (or
/// `opts.stop`); `net` and `map` say which frames are the gateway's.
pub fn run(
    vehicle: SimVehicle,
    net: &Network,
    map: &SignalMap,
    bus: Arc<dyn Transport>,
    opts: VehicleOptions,
) -> io::Result<VehicleRun> {
    run_buses(vehicle, net, map, vec![bus], opts)
}

/// [`run`] on one transport per bus of `net` (`buses[k]` is bus `k`): each frame goes out on
/// its message's bus, the gateway's frames are taken on theirs.
pub fn run_buses(
    vehicle: SimVehicle,
    net: &Network,
    map: &SignalMap,
    buses: Vec<Arc<dyn Transport>>,
    opts: VehicleOptions,
) -> io::Result<VehicleRun> {
    if buses.len() != net.buses.len() {
        return Err(io::Error::other(format!(
            "{} transports for a network of {} buses",
            buses.len(),
            net.buses.len()
        )));
    }
    let rx = RxLoop::spawn_buses(
        "sim-ecu-rx",
        buses.clone(),
        Timebase::start(),
        RX_QUEUE_FRAMES,
    )?;
    let mut lp = Loop::new(vehicle, net, map, buses, opts.log_frames);
    let step_s = lp.vehicle.step_s();
    let mut timer = DeadlineTimer::new((step_s * 1e9).round() as u64);
    let start_ns = timer.next_deadline_ns();
    let mut started_after_s: Option<f64> = opts.no_wait.then_some(0.0);
    while lp.n <= lp.total_steps && !opts.stop.load(Ordering::Relaxed) {
        let wake = timer.wait();
        let since_start_s = wake.woke_ns.saturating_sub(start_ns) as f64 * 1e-9;
        lp.receive(&rx, started_after_s.is_some());
        if started_after_s.is_none() {
            if lp.status.is_none() && since_start_s < opts.wait_s {
                continue;
            }
            if lp.status.is_none() {
                tracing::warn!(
                    "no TVGW_STATUS within {} s: starting the maneuver without a gateway",
                    opts.wait_s
                );
            }
            started_after_s = Some(since_start_s);
        }
        lp.tick(&wake);
    }
    let rx_dropped = rx.stop()?;
    let v = &lp.vehicle;
    let lanes = v.scenario().course.as_ref().map(|_| *v.lanes());
    Ok(VehicleRun {
        summary: Summary::of(&lp.rows, lanes),
        time_s: v.time_s(),
        started_after_s,
        saw_gateway: lp.status.is_some(),
        bus: v.bus_counters(),
        send_errors: lp.send_errors,
        rx_dropped,
        caught_up: lp.caught_up,
        slipped: lp.slipped,
        lateness: Percentiles::from(&lp.lateness),
        step_s,
        faults: v.faults().cloned(),
        frames: lp.log.map(|mut log| {
            log.steps = lp.n;
            log
        }),
        rows: lp.rows,
    })
}

/// `vehicle` driven offline through the frames of a logged real-time run of it, each taken
/// before the plant step it was taken before then: the trace and the frames sent are those
/// of the real-time run, bit for bit, however its steps fell on the wall clock.
pub fn rerun(vehicle: SimVehicle, net: &Network, map: &SignalMap, log: &FrameLog) -> Rerun {
    let mut lp = Loop::new(vehicle, net, map, Vec::new(), false);
    let mut sent = Vec::with_capacity(log.sent.len());
    let mut taken = log.taken.iter().peekable();
    while lp.n < log.steps {
        while let Some(t) = taken.next_if(|t| t.step <= lp.n) {
            lp.take(t.bus, &t.frame, t.running);
        }
        lp.step(false);
        sent.extend_from_slice(&lp.out);
    }
    Rerun {
        rows: lp.rows,
        sent,
    }
}

impl Loop {
    fn new(
        vehicle: SimVehicle,
        net: &Network,
        map: &SignalMap,
        buses: Vec<Arc<dyn Transport>>,
        log_frames: bool,
    ) -> Loop {
        let step_s = vehicle.step_s();
        let total_steps = (vehicle.scenario().duration_s / step_s).round() as u64;
        let per_row = ((CYCLE_S / step_s).round() as u64).max(1);
        Loop {
            vehicle,
            own: OwnFrames::new(net, map),
            buses,
            status: None,
            per_row,
            total_steps,
            n: 0,
            rows: Vec::with_capacity((total_steps / per_row + 2) as usize),
            out: Vec::with_capacity(32),
            lateness: Histogram::new(),
            caught_up: 0,
            slipped: 0,
            send_errors: 0,
            log: log_frames.then(FrameLog::default),
        }
    }

    /// Every frame received so far.
    fn receive(&mut self, rx: &RxLoop, running: bool) {
        while let Some(item) = rx.try_next() {
            self.take(item.bus, &item.frame, running);
        }
    }

    /// One frame from the bus: the gateway's status is kept, the rest goes to the motors once
    /// the maneuver runs.
    fn take(&mut self, bus: Bus, frame: &CanFrame, running: bool) {
        if let Some(log) = &mut self.log {
            log.taken.push(Taken {
                step: self.n,
                running,
                bus,
                frame: *frame,
            });
        }
        let status = self
            .own
            .decode(bus, frame)
            .and_then(|f| GatewayStatus::from_frame(&f));
        if let Some(s) = status {
            self.status = Some(s);
        } else if running {
            self.vehicle.on_frame(bus, frame);
        }
    }

    /// One tick of real time: one plant step, more when the loop fell behind.
    fn tick(&mut self, wake: &Wakeup) {
        self.lateness.record(wake.lateness_ns() / 1000);
        let extra = wake.skipped.min(MAX_CATCH_UP_STEPS);
        self.caught_up += extra;
        self.slipped += wake.skipped - extra;
        for _ in 0..=extra {
            if self.n > self.total_steps {
                break;
            }
            self.step(true);
        }
    }

    /// One plant step: the frames due now into `out` (and onto the bus with `send`), a trace
    /// row every 5 ms.
    fn step(&mut self, send: bool) {
        self.out.clear();
        self.vehicle.emit(&mut self.out);
        if send {
            self.send();
        }
        if self.n % self.per_row == 0 {
            let said = self.status.unwrap_or(GatewayStatus::UNKNOWN);
            self.rows.push(self.vehicle.trace_row(&said));
        }
        if self.n < self.total_steps {
            self.vehicle.advance();
        }
        self.n += 1;
    }

    /// The step's frames onto their buses.
    fn send(&mut self) {
        if let Some(log) = &mut self.log {
            log.sent.extend_from_slice(&self.out);
        }
        for (bus, f) in &self.out {
            let sent = match self.buses.get(bus.index()) {
                Some(t) => t.send(f).map_err(|e| e.to_string()),
                None => Err(format!("frame {:#x}: no bus {}", f.raw_id(), bus.0)),
            };
            if let Err(e) = sent {
                self.send_errors += 1;
                if self.send_errors <= 10 {
                    tracing::warn!("{e}");
                }
            }
        }
    }
}
