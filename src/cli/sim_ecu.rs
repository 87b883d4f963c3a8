//! `tvgw sim-ecu`: the simulated vehicle on a real CAN interface, in real time.
//!
//! The very vehicle of `tvgw simulate` (`sim::closed_loop::SimVehicle`: plant, sensors,
//! driver, sensor bus), stepped at the plant's step (1 ms) against absolute deadlines on the
//! monotonic clock. Every input message goes out at its DBC cycle time with COUNTER and
//! CHECKSUM; the inverters apply the torque requests they receive and fall back to zero
//! torque when those stop for a few cycles.
//!
//! The vehicle sends nothing until the gateway's first valid `TVGW_STATUS` arrives (or
//! `--wait-s` passed without one): then scenario time starts at 0 with the gateway in the
//! same position as in `tvgw simulate`, alive and without inputs, and tests do not race its
//! start-up. Should the loop fall behind, the plant catches up with extra steps (a vehicle
//! does not pause when its ECU is late), at most [`MAX_CATCH_UP_STEPS`] per tick: after a
//! longer stall of this process (a loaded or emulated machine) the simulated time slips
//! behind the wall clock instead of jumping, so the gateway never sees the vehicle leap, and
//! the slip is reported. The trace has one row per 5 ms, as `simulate`'s.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;

use tvgw::can::map::Output;
use tvgw::can::socket::{BusOptions, CanBus, IdFilter, Received};
use tvgw::can::CanFrame;
use tvgw::gateway::rt::DeadlineTimer;
use tvgw::gateway::stats::{Histogram, Percentiles};
use tvgw::sim::closed_loop::{reference_yaw_rate, SimVehicle, Summary, CYCLE_S};
use tvgw::sim::driver::{Path as DrivePath, SteerProfile};
use tvgw::sim::faults::{FaultInjector, FaultSpec};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};
use tvgw::sim::trace::{write_trace, TraceRow};
use tvgw::sim::SensorNoise;

use super::run::{load_config, load_network_and_map};

/// Most plant steps run in one tick to catch up with the wall clock (10 ms at 1 ms steps:
/// two control cycles).
pub const MAX_CATCH_UP_STEPS: u64 = 10;

/// Arguments of `tvgw sim-ecu`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// CAN interface to send the vehicle's frames on (e.g. vcan0).
    #[arg(long)]
    pub iface: String,
    /// The maneuver.
    #[arg(long, value_enum)]
    pub scenario: ScenarioName,
    /// [km/h] initial speed (default: the scenario's).
    #[arg(long)]
    pub speed_kph: Option<f64>,
    /// [-] road friction (default: the scenario's).
    #[arg(long)]
    pub mu: Option<f64>,
    /// [s] maneuver length (default: the scenario's).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// [s] preview of the path-following driver.
    #[arg(long)]
    pub preview_s: Option<f64>,
    /// Steering profile CSV (`t_s,steer_wheel_deg`) for `--scenario profile`.
    #[arg(long)]
    pub steer_profile: Option<PathBuf>,
    /// Path CSV (`x_m,y_m`) for `--scenario path`.
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// Configuration TOML (vehicle, plant); default: the embedded SUV.
    #[arg(long, alias = "vehicle")]
    pub config: Option<PathBuf>,
    /// DBC file (default: the embedded network).
    #[arg(long)]
    pub dbc: Option<PathBuf>,
    /// Signal map TOML (default: the embedded map).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Write the trace CSV here.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// [s] longest wait for the gateway's first status frame before the maneuver starts
    /// regardless.
    #[arg(long, default_value_t = 10.0)]
    pub wait_s: f64,
    /// Start at once, without waiting for a gateway.
    #[arg(long)]
    pub no_wait: bool,
    /// Sensors without noise and bias (quantisation by the codec remains).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// Seed of the sensor noise (default: the config's `plant.sensors.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Inject a fault at a scenario time, `KIND[:ARG]@START_S[+DURATION_S]` (repeatable):
    /// stop, crc, counter-freeze, wrong-length, value, scale, flood, spoof,
    /// motor-status-stop, motor-fault (see `tvgw::sim::faults`).
    #[arg(long = "fault", value_name = "KIND[:ARG]@T_S[+DUR_S]")]
    pub faults: Vec<FaultSpec>,
}

/// What the gateway last said in `TVGW_STATUS`.
#[derive(Clone, Copy, Debug)]
struct GatewayStatus {
    state: u8,
    faults: u32,
    yaw_rate_ref_radps: f64,
    yaw_moment_req_nm: f64,
    rho2_max: f64,
}

struct StatusDecoder {
    message: usize,
    id: u32,
    extended: bool,
    state: tvgw::can::map::Binding,
    faults: tvgw::can::map::Binding,
    yaw_rate_ref: tvgw::can::map::Binding,
    yaw_moment: tvgw::can::map::Binding,
    rho2: tvgw::can::map::Binding,
    values: Vec<f64>,
}

impl StatusDecoder {
    fn new(net: &tvgw::can::Network, map: &tvgw::can::map::SignalMap) -> StatusDecoder {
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

    fn decode(&mut self, net: &tvgw::can::Network, f: &CanFrame) -> Option<GatewayStatus> {
        if f.raw_id() != self.id || f.is_extended() != self.extended {
            return None;
        }
        let msg = &net.messages[self.message];
        tvgw::can::e2e::verify(msg, f.data()).ok()?;
        msg.decode(f.data(), &mut self.values).ok()?;
        let v = |b: &tvgw::can::map::Binding| b.to_si(self.values[b.signal]);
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

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    super::run::init_tracing();
    let mut config = load_config(args.config.as_deref())?;
    if args.ideal_sensors {
        config.plant.sensors = SensorNoise::ideal();
    }
    if let Some(seed) = args.seed {
        config.plant.sensors.seed = seed;
    }
    let (net, map) = load_network_and_map(args.dbc.as_deref(), args.map.as_deref())?;
    let read = |p: &PathBuf| {
        std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))
    };
    let steer_profile = match &args.steer_profile {
        Some(p) => Some(SteerProfile::from_csv(&read(p)?, &p.display().to_string())?),
        None => None,
    };
    let path = match &args.path {
        Some(p) => Some(DrivePath::from_csv(&read(p)?, &p.display().to_string())?),
        None => None,
    };
    let scenario = Scenario::build(
        args.scenario,
        &config.vehicle,
        ScenarioOptions {
            speed_kph: args.speed_kph,
            mu: args.mu,
            duration_s: args.duration_s,
            preview_s: args.preview_s,
            steer_profile,
            path,
        },
    )?;
    anyhow::ensure!(
        args.wait_s.is_finite() && args.wait_s >= 0.0,
        "--wait-s must be a number of seconds >= 0"
    );
    let name = scenario.name;
    let duration_s = scenario.duration_s;
    let mu = scenario.mu;
    let mut vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map)?;
    let mut status_dec = StatusDecoder::new(&net, &map);
    let mut injector = FaultInjector::new(&args.faults, &net)?;
    let mut injected: Vec<CanFrame> = Vec::with_capacity(tvgw::sim::faults::MAX_EXTRA_PER_CALL);

    // One socket: the four torque requests and the status frame in; the input frames out.
    let mut filters: Vec<IdFilter> = [
        Output::TorqueRequestFl,
        Output::TorqueRequestFr,
        Output::TorqueRequestRl,
        Output::TorqueRequestRr,
        Output::StatusState,
    ]
    .iter()
    .map(|&o| {
        let m = &net.messages[map.output(o).message];
        IdFilter {
            id: m.id,
            extended: m.extended,
        }
    })
    .collect();
    filters.dedup();
    let bus = Arc::new(CanBus::open(
        &args.iface,
        &BusOptions {
            filters: Some(filters),
            error_frames: true,
            recv_own: false,
            recv_timeout: Some(Duration::from_millis(50)),
        },
    )?);

    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, stop.clone())?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, stop.clone())?;

    let (qtx, qrx) = sync_channel::<CanFrame>(4096);
    let rx_stop = Arc::new(AtomicBool::new(false));
    let rx_thread = {
        let (rx_stop, bus) = (rx_stop.clone(), bus.clone());
        std::thread::Builder::new()
            .name("sim-ecu-rx".into())
            .spawn(move || {
                let mut dropped = 0u64;
                while !rx_stop.load(Ordering::Relaxed) {
                    match bus.recv::<CanFrame>() {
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
    let mut running = args.no_wait;
    let mut started_after_s: Option<f64> = running.then_some(0.0);
    let mut status: Option<GatewayStatus> = None;
    let mut n: u64 = 0;
    let mut rows: Vec<TraceRow> = Vec::with_capacity((total_steps / per_row + 2) as usize);
    let mut out: Vec<CanFrame> = Vec::with_capacity(32);
    let mut lateness = Histogram::new();
    let mut caught_up = 0u64;
    let mut slipped = 0u64;
    let mut send_errors = 0u64;
    let v = config.vehicle.clone();

    while n <= total_steps && !stop.load(Ordering::Relaxed) {
        let wake = timer.wait();
        let since_start_s = wake.woke_ns.saturating_sub(start_ns) as f64 * 1e-9;
        while let Ok(f) = qrx.try_recv() {
            if let Some(s) = status_dec.decode(&net, &f) {
                status = Some(s);
            } else if running {
                vehicle.on_frame(&f);
            }
        }
        if !running {
            let timed_out = since_start_s >= args.wait_s;
            if status.is_some() || timed_out {
                if status.is_none() {
                    tracing::warn!(
                        "no TVGW_STATUS within {} s: starting the maneuver without a gateway",
                        args.wait_s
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
                if let Some(g) = injector.filter(t_fault, f, &net) {
                    injected.push(g);
                }
            }
            injector.extra(t_fault, &net, &mut injected);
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
                    reference_yaw_rate(&v, truth.u_mps, steer / v.steering_ratio, mu)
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
        .map_err(|_| anyhow::anyhow!("the receive thread panicked"))?;

    if let Some(p) = &args.trace {
        let f =
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        write_trace(std::io::BufWriter::new(f), &rows)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }

    if !args.faults.is_empty() {
        let specs: Vec<String> = args.faults.iter().map(|f| f.to_string()).collect();
        eprintln!(
            "sim-ecu: faults {}: frames dropped {}, altered {}, added {}",
            specs.join(" "),
            injector.dropped,
            injector.altered,
            injector.added
        );
    }
    let c = vehicle.bus_counters();
    let lanes = vehicle.scenario().course.as_ref().map(|_| *vehicle.lanes());
    let summary = Summary::of(&rows, lanes);
    eprintln!(
        "sim-ecu: {} {:.3} s in real time ({}); {}",
        name.as_str(),
        vehicle.time_s(),
        match started_after_s {
            Some(t) if status.is_some() =>
                format!("started {t:.2} s after the first status frame wait began"),
            Some(t) => format!("started after {t:.2} s without a gateway"),
            None => "never started".into(),
        },
        summary.line()
    );
    eprintln!(
        "sim-ecu: frames sent {}, send errors {send_errors}; torque frames accepted {}, rejected \
         crc {} counter {}; rx queue drops {rx_dropped}; plant steps caught up {caught_up}, \
         slipped {slipped} ({:.3} s behind the wall clock); step wake-up lateness {}",
        c.sent,
        c.accepted,
        c.rejected_crc,
        c.rejected_counter,
        slipped as f64 * step_s,
        Percentiles::from(&lateness)
    );
    Ok(ExitCode::SUCCESS)
}
