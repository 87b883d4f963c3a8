//! `tvgw sim-ecu`: the simulated vehicle on a real CAN interface, in real time.
//!
//! The same plant, sensors, driver and sensor bus as `tvgw simulate`, stepped at the plant's
//! step (1 ms) against absolute deadlines on the monotonic clock. Every input message goes
//! out at its DBC cycle time with COUNTER and CHECKSUM; the inverters apply the torque
//! requests they receive and fall back to zero torque when those stop for a few cycles.
//!
//! Before the maneuver begins the vehicle waits, frozen in its initial state (straight ahead
//! at the scenario's speed) but already sending its frames, until the gateway's first
//! `TVGW_STATUS` arrives and its state has left INIT (or `--settle-s` passed), or
//! `--wait-s` passed without any status, so that tests do not race the gateway's start-up.
//! Then scenario time starts at 0. Should the loop fall behind, the plant catches up with
//! extra steps: a vehicle does not pause when its ECU is late.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;

use tvgw::can::map::Output;
use tvgw::can::socket::{BusOptions, CanBus, IdFilter, Received};
use tvgw::can::{status, CanFrame};
use tvgw::gateway::clock::monotonic_ns;
use tvgw::gateway::rt::DeadlineTimer;
use tvgw::gateway::stats::{Histogram, Percentiles};
use tvgw::sim::bus::SensorBus;
use tvgw::sim::driver::{Path as DrivePath, SteerProfile};
use tvgw::sim::scenario::{LaneScore, Scenario, ScenarioName, ScenarioOptions};
use tvgw::sim::sensors::{DriverControls, Sensors};
use tvgw::sim::trace::{write_trace, TraceRow};
use tvgw::sim::{Plant, SensorNoise};

use super::run::{load_config, load_network_and_map};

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
    /// [s] after the first status frame, longest wait for the gateway to leave INIT.
    #[arg(long, default_value_t = 1.0)]
    pub settle_s: f64,
    /// Start at once, without waiting for a gateway.
    #[arg(long)]
    pub no_wait: bool,
    /// Sensors without noise and bias (quantisation by the codec remains).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// [s] trace row interval.
    #[arg(long, default_value_t = 0.005)]
    pub trace_interval_s: f64,
}

/// What the gateway last said in `TVGW_STATUS`.
#[derive(Clone, Copy, Debug)]
struct GatewayStatus {
    state: u8,
    yaw_rate_ref_radps: f64,
    yaw_moment_req_nm: f64,
    rho2_max: f64,
}

struct StatusDecoder {
    message: usize,
    id: u32,
    extended: bool,
    state: tvgw::can::map::Binding,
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
        Some(GatewayStatus {
            state: if state.is_finite() && (0.0..=255.0).contains(&state) {
                state as u8
            } else {
                u8::MAX
            },
            yaw_rate_ref_radps: v(&self.yaw_rate_ref),
            yaw_moment_req_nm: v(&self.yaw_moment),
            rho2_max: v(&self.rho2),
        })
    }
}

enum Phase {
    /// [ns] since when, and since when a status frame was seen.
    Waiting {
        status_since_ns: Option<u64>,
    },
    Running,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    super::run::init_tracing();
    let mut config = load_config(args.config.as_deref())?;
    if args.ideal_sensors {
        config.plant.sensors = SensorNoise::ideal();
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
    let mut scenario = Scenario::build(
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
        args.trace_interval_s > 0.0 && args.trace_interval_s <= 0.005 + 1e-12,
        "--trace-interval-s must be in (0, 0.005]"
    );
    anyhow::ensure!(
        args.wait_s.is_finite() && args.wait_s >= 0.0,
        "--wait-s must be >= 0"
    );

    let mut plant = Plant::new(
        &config.vehicle,
        &config.plant,
        scenario.mu,
        scenario.speed_mps,
    );
    let mut sensors = Sensors::new(&config.plant.sensors);
    let mut bus = SensorBus::new(&net, &map, 3)?;
    let mut status_dec = StatusDecoder::new(&net, &map);

    // Receive: the four torque requests and the status frame.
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
    let rx = CanBus::open(
        &args.iface,
        &BusOptions {
            filters: Some(filters),
            error_frames: true,
            recv_own: false,
            recv_timeout: Some(Duration::from_millis(50)),
        },
    )?;
    let tx = CanBus::open(
        &args.iface,
        &BusOptions {
            filters: Some(vec![]),
            error_frames: false,
            recv_own: false,
            recv_timeout: Some(Duration::from_millis(50)),
        },
    )?;

    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, stop.clone())?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, stop.clone())?;

    let (qtx, qrx) = sync_channel::<CanFrame>(512);
    let rx_stop = Arc::new(AtomicBool::new(false));
    let rx_thread = {
        let rx_stop = rx_stop.clone();
        std::thread::Builder::new()
            .name("sim-ecu-rx".into())
            .spawn(move || {
                let mut dropped = 0u64;
                while !rx_stop.load(Ordering::Relaxed) {
                    match rx.recv::<CanFrame>() {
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

    let step_s = plant.step_s();
    let step_ns = (step_s * 1e9).round() as u64;
    let trace_every = ((args.trace_interval_s / step_s).round() as u64).max(1);
    let total_steps = (scenario.duration_s / step_s).round() as u64;
    let mut timer = DeadlineTimer::new(step_ns);
    let start_ns = monotonic_ns();
    let mut phase = if args.no_wait {
        Phase::Running
    } else {
        Phase::Waiting {
            status_since_ns: None,
        }
    };
    let mut status: Option<GatewayStatus> = None;
    let mut controls = DriverControls::default();
    let mut k: u64 = 0;
    let mut rows: Vec<TraceRow> = Vec::with_capacity((total_steps / trace_every + 2) as usize);
    let mut lane = LaneScore::default();
    let mut out: Vec<CanFrame> = Vec::with_capacity(16);
    let mut lateness = Histogram::new();
    let mut caught_up = 0u64;
    let mut send_errors = 0u64;
    let mut started_at_s = None;
    let mut waited_without_status = false;
    let mu_reported = scenario.mu;

    while k < total_steps && !stop.load(Ordering::Relaxed) {
        let wake = timer.wait();
        lateness.record(wake.lateness_ns() / 1000);
        let bus_t = (wake.woke_ns - start_ns) as f64 * 1e-9;

        while let Ok(f) = qrx.try_recv() {
            if let Some(s) = status_dec.decode(&net, &f) {
                status = Some(s);
            } else {
                bus.on_frame(bus_t, &f);
            }
        }

        match phase {
            Phase::Waiting {
                ref mut status_since_ns,
            } => {
                let now = wake.woke_ns;
                if status.is_some() && status_since_ns.is_none() {
                    *status_since_ns = Some(now);
                }
                let go = match (*status_since_ns, status) {
                    (Some(since), Some(s)) => {
                        s.state != status::STATE_INIT
                            || (now - since) as f64 * 1e-9 >= args.settle_s
                    }
                    _ => {
                        let timed_out = (now - start_ns) as f64 * 1e-9 >= args.wait_s;
                        waited_without_status = timed_out;
                        timed_out
                    }
                };
                if go {
                    if waited_without_status {
                        tracing::warn!(
                            "no TVGW_STATUS within {} s: starting the maneuver without a gateway",
                            args.wait_s
                        );
                    }
                    started_at_s = Some(bus_t);
                    phase = Phase::Running;
                }
            }
            Phase::Running => {
                let steps = 1 + wake.skipped;
                caught_up += wake.skipped;
                for _ in 0..steps {
                    if k >= total_steps {
                        break;
                    }
                    let t = k as f64 * step_s;
                    let torque = bus.torque_commands(bus_t);
                    controls = scenario.driver.update(t, plant.truth(), step_s);
                    plant.step(&torque, controls.steer_wheel_rad);
                    k += 1;
                    if let Some(c) = &scenario.course {
                        lane.check(c, &config.vehicle, plant.truth());
                    }
                    if k % trace_every == 0 {
                        let s = status.unwrap_or(GatewayStatus {
                            state: u8::MAX,
                            yaw_rate_ref_radps: f64::NAN,
                            yaw_moment_req_nm: f64::NAN,
                            rho2_max: f64::NAN,
                        });
                        let mut truth = *plant.truth();
                        truth.t_s = k as f64 * step_s;
                        rows.push(TraceRow {
                            t_s: truth.t_s,
                            truth,
                            yaw_rate_ref_radps: s.yaw_rate_ref_radps,
                            yaw_moment_req_nm: s.yaw_moment_req_nm,
                            rho2_max_est: s.rho2_max,
                            steer_wheel_rad: controls.steer_wheel_rad,
                            torque_request_nm: torque,
                        });
                    }
                }
            }
        }

        if bus.any_due(bus_t) {
            let readings = sensors.read(plant.truth(), &controls, mu_reported);
            out.clear();
            bus.poll(bus_t, &readings, &mut out);
            for f in &out {
                if let Err(e) = tx.send(f) {
                    send_errors += 1;
                    if send_errors <= 10 {
                        tracing::warn!("{e}");
                    }
                }
            }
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

    let c = bus.counters();
    let peak_beta = rows
        .iter()
        .map(|r| r.truth.beta_rad.abs())
        .fold(0.0, f64::max);
    let lat = Percentiles::from(&lateness);
    eprintln!(
        "sim-ecu: {} {:.2} s simulated (started {}); frames sent {}, send errors {}; torque frames \
         accepted {}, rejected crc {} counter {}; rx dropped {rx_dropped}; steps caught up {caught_up}; \
         step wake-up lateness {lat}; peak |beta| {:.2} deg",
        scenario.name.as_str(),
        k as f64 * step_s,
        match started_at_s {
            Some(t) if waited_without_status => format!("after {t:.2} s without a gateway"),
            Some(t) => format!("{t:.2} s after start, gateway state {}", status.map_or(u8::MAX, |s| s.state)),
            None => "never".into(),
        },
        c.sent,
        send_errors,
        c.accepted,
        c.rejected_crc,
        c.rejected_counter,
        peak_beta.to_degrees()
    );
    if let Some(course) = &scenario.course {
        let _ = course;
        eprintln!(
            "sim-ecu: lanes {}: worst excursion {:.3} m",
            if lane.in_lanes() { "kept" } else { "NOT kept" },
            lane.worst_excursion_m
        );
    }
    Ok(ExitCode::SUCCESS)
}
