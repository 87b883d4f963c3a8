//! The simulated vehicle in real time: `sim::closed_loop::SimVehicle` (the very vehicle of
//! `tvgw simulate`) stepped at its plant step against absolute deadlines, speaking CAN
//! frames over any [`Transport`] (SocketCAN in `tvgw sim-ecu`, the in-process loopback in
//! tests and benchmarks).
//!
//! The vehicle sends nothing until the gateway's first valid `TVGW_STATUS` arrives (or
//! `wait_s` passed without one): then scenario time starts at 0 with the gateway in the same
//! position as in `tvgw simulate`, alive and without inputs, and tests do not race its
//! start-up. Should the loop fall behind, the plant catches up with extra steps (a vehicle
//! does not pause when its ECU is late), at most [`MAX_CATCH_UP_STEPS`] per tick: after a
//! longer stall of this process (a loaded or emulated machine) the simulated time slips behind
//! the wall clock instead of jumping, so the gateway never sees the vehicle leap, and the slip
//! is reported. The trace has one row per 5 ms, as `simulate`'s.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::map::{Output, SignalMap};
use crate::can::socket::Received;
use crate::can::{CanFrame, Network};
use crate::sim::closed_loop::{reference_yaw_rate, SimVehicle, Summary, CYCLE_S};
use crate::sim::faults::{FaultInjector, MAX_EXTRA_PER_CALL};
use crate::sim::trace::TraceRow;
use crate::vehicle::VehicleParams;

use super::daemon::Transport;
use super::rt::DeadlineTimer;
use super::stats::{Histogram, Percentiles};

/// Most plant steps run in one tick to catch up with the wall clock (10 ms at 1 ms steps:
/// two control cycles).
pub const MAX_CATCH_UP_STEPS: u64 = 10;

/// What the gateway last said in `TVGW_STATUS`.
#[derive(Clone, Copy, Debug)]
pub struct GatewayStatus {
    /// `STATE` (u8::MAX: unreadable).
    pub state: u8,
    /// `FAULTS` bits.
    pub faults: u32,
    /// [rad/s] desired yaw rate, CCW +.
    pub yaw_rate_ref_radps: f64,
    /// [Nm] yaw moment demand, CCW +.
    pub yaw_moment_req_nm: f64,
    /// [-] the gateway's rho2_max estimate.
    pub rho2_max: f64,
}

/// Decodes (and E2E-checks) the gateway's `TVGW_STATUS`.
pub struct StatusDecoder {
    message: usize,
    id: u32,
    extended: bool,
    state: crate::can::map::Binding,
    faults: crate::can::map::Binding,
    yaw_rate_ref: crate::can::map::Binding,
    yaw_moment: crate::can::map::Binding,
    rho2: crate::can::map::Binding,
    values: Vec<f64>,
}

impl StatusDecoder {
    pub fn new(net: &Network, map: &SignalMap) -> StatusDecoder {
        let state = map.output(Output::StatusState);
        let msg = &net.messages[state.message];
        StatusDecoder {
            message: state.message,
            id: msg.id,
            extended: msg.extended,
            state,
            faults: map.output(Output::StatusFaults),
            yaw_rate_ref: map.output(Output::StatusYawRateRef),
            yaw_moment: map.output(Output::StatusYawMomentReq),
            rho2: map.output(Output::StatusRho2Max),
            values: vec![f64::NAN; msg.signals.len()],
        }
    }

    /// The status, when `f` is a valid status frame.
    pub fn decode(&mut self, net: &Network, f: &CanFrame) -> Option<GatewayStatus> {
        if f.raw_id() != self.id || f.is_extended() != self.extended {
            return None;
        }
        let msg = &net.messages[self.message];
        crate::can::e2e::verify(msg, f.data()).ok()?;
        msg.decode(f.data(), &mut self.values).ok()?;
        let v = |b: &crate::can::map::Binding| b.to_si(self.values[b.signal]);
        let state = v(&self.state);
        let faults = v(&self.faults);
        Some(GatewayStatus {
            state: if state.is_finite() && (0.0..=255.0).contains(&state) {
                state as u8
            } else {
                u8::MAX
            },
            faults: if faults.is_finite() && faults >= 0.0 {
                faults as u32
            } else {
                0
            },
            yaw_rate_ref_radps: v(&self.yaw_rate_ref),
            yaw_moment_req_nm: v(&self.yaw_moment),
            rho2_max: v(&self.rho2),
        })
    }
}

/// How the vehicle runs.
pub struct VehicleOptions {
    /// [s] longest wait for the gateway's first status frame.
    pub wait_s: f64,
    /// Start at once.
    pub no_wait: bool,
    /// Set to end the run early.
    pub stop: Arc<AtomicBool>,
    /// Faults injected between the vehicle and the bus, on scenario time (`--fault`).
    pub faults: FaultInjector,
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
    pub bus: crate::sim::bus::BusCounters,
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
    /// The fault injector, with its counters.
    pub faults: FaultInjector,
}

/// Run `vehicle` in real time on `bus` until its scenario ends (or `opts.stop`).
pub fn run(
    mut vehicle: SimVehicle,
    net: &Network,
    map: &SignalMap,
    v: &VehicleParams,
    bus: Arc<dyn Transport>,
    opts: VehicleOptions,
) -> io::Result<VehicleRun> {
    let mut status_dec = StatusDecoder::new(net, map);
    let mut injector = opts.faults;
    let mut injected: Vec<CanFrame> = Vec::with_capacity(MAX_EXTRA_PER_CALL);
    let duration_s = vehicle.scenario().duration_s;
    let mu = vehicle.scenario().mu;
    let (qtx, qrx) = sync_channel::<CanFrame>(4096);
    let rx_stop = Arc::new(AtomicBool::new(false));
    let rx_thread = {
        let (rx_stop, bus) = (rx_stop.clone(), bus.clone());
        std::thread::Builder::new()
            .name("sim-ecu-rx".into())
            .spawn(move || {
                let mut dropped = 0u64;
                while !rx_stop.load(Ordering::Relaxed) {
                    match bus.recv() {
                        Ok(Some(Received::Frame { frame, .. })) => {
                            if let Err(TrySendError::Full(_)) = qtx.try_send(frame) {
                                dropped += 1;
                            }
                        }
                        Ok(Some(Received::Error { error, .. })) => {
                            tracing::warn!("CAN error frame: {}", error.description)
                        }
                        Ok(None) => {}
                        Err(e) => {
                            tracing::warn!("{e}");
                            std::thread::sleep(Duration::from_millis(10));
                        }
                    }
                }
                dropped
            })?
    };

    let step_s = vehicle.step_s();
    let step_ns = (step_s * 1e9).round() as u64;
    let per_row = ((CYCLE_S / step_s).round() as u64).max(1);
    let total_steps = (duration_s / step_s).round() as u64;
    let mut timer = DeadlineTimer::new(step_ns);
    let start_ns = timer.next_deadline_ns();
    let mut running = opts.no_wait;
    let mut started_after_s: Option<f64> = running.then_some(0.0);
    let mut status: Option<GatewayStatus> = None;
    let mut n: u64 = 0;
    let mut rows: Vec<TraceRow> = Vec::with_capacity((total_steps / per_row + 2) as usize);
    let mut out: Vec<CanFrame> = Vec::with_capacity(32);
    let mut lateness = Histogram::new();
    let mut caught_up = 0u64;
    let mut slipped = 0u64;
    let mut send_errors = 0u64;

    while n <= total_steps && !opts.stop.load(Ordering::Relaxed) {
        let wake = timer.wait();
        let since_start_s = wake.woke_ns.saturating_sub(start_ns) as f64 * 1e-9;
        while let Ok(f) = qrx.try_recv() {
            if let Some(s) = status_dec.decode(net, &f) {
                status = Some(s);
            } else if running {
                vehicle.on_frame(&f);
            }
        }
        if !running {
            let timed_out = since_start_s >= opts.wait_s;
            if status.is_some() || timed_out {
                if status.is_none() {
                    tracing::warn!(
                        "no TVGW_STATUS within {} s: starting the maneuver without a gateway",
                        opts.wait_s
                    );
                }
                running = true;
                started_after_s = Some(since_start_s);
            } else {
                continue;
            }
        }
        // Real time: one plant step per tick, more when the loop fell behind.
        lateness.record(wake.lateness_ns() / 1000);
        let extra = wake.skipped.min(MAX_CATCH_UP_STEPS);
        caught_up += extra;
        slipped += wake.skipped - extra;
        for _ in 0..=extra {
            if n > total_steps {
                break;
            }
            out.clear();
            vehicle.emit(&mut out);
            // Faults act between the vehicle and the bus, on scenario time.
            let t_fault = vehicle.time_s();
            injected.clear();
            for f in &out {
                if let Some(g) = injector.filter(t_fault, f, net) {
                    injected.push(g);
                }
            }
            injector.extra(t_fault, net, &mut injected);
            for f in &injected {
                if let Err(e) = bus.send(f) {
                    send_errors += 1;
                    if send_errors <= 10 {
                        tracing::warn!("{e}");
                    }
                }
            }
            if n % per_row == 0 {
                let truth = *vehicle.truth();
                let steer = vehicle.controls().steer_wheel_rad;
                let s = status.unwrap_or(GatewayStatus {
                    state: u8::MAX,
                    faults: 0,
                    yaw_rate_ref_radps: f64::NAN,
                    yaw_moment_req_nm: f64::NAN,
                    rho2_max: f64::NAN,
                });
                let r_ref = if s.yaw_rate_ref_radps.is_finite() {
                    s.yaw_rate_ref_radps
                } else {
                    reference_yaw_rate(v, truth.u_mps, steer / v.steering_ratio, mu)
                };
                rows.push(TraceRow {
                    t_s: vehicle.time_s(),
                    truth,
                    yaw_rate_ref_radps: r_ref,
                    yaw_moment_req_nm: s.yaw_moment_req_nm,
                    rho2_max_est: s.rho2_max,
                    state: s.state,
                    faults: s.faults,
                    steer_wheel_rad: steer,
                    torque_request_nm: vehicle.torque_commands(),
                });
            }
            if n < total_steps {
                vehicle.advance();
            }
            n += 1;
        }
    }
    rx_stop.store(true, Ordering::Relaxed);
    let rx_dropped = rx_thread
        .join()
        .map_err(|_| io::Error::other("the receive thread panicked"))?;

    let lanes = vehicle.scenario().course.as_ref().map(|_| *vehicle.lanes());
    Ok(VehicleRun {
        summary: Summary::of(&rows, lanes),
        rows,
        time_s: vehicle.time_s(),
        started_after_s,
        saw_gateway: status.is_some(),
        bus: vehicle.bus_counters(),
        send_errors,
        rx_dropped,
        caught_up,
        slipped,
        lateness: Percentiles::from(&lateness),
        step_s,
        faults: injector,
    })
}
