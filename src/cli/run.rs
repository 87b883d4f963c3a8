//! `tvgw run`: the gateway daemon on a SocketCAN interface.
//!
//! Loads the network, the map and the configuration, builds the gateway, opens one raw
//! socket (kernel filters for exactly the identifiers the gateway subscribes to, error
//! frames on; its own frames are not looped back to it, so the gateway's check for another
//! sender on tvgw's identifiers sees only other nodes) and hands everything to the daemon
//! (`tvgw::daemon`). SIGINT/SIGTERM begin the controlled stop; a second SIGINT or
//! SIGTERM ends the process at once.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;

use tvgw::can::{Access, Network};
use tvgw::config::Config;
use tvgw::control::Preset;
use tvgw::daemon::systemd::Systemd;
use tvgw::daemon::{self, record, DaemonOptions, DaemonReport};
use tvgw::gateway::{Bus, Gateway};
use tvgw::rt::socket::{BusOptions, CanBus, IdFilter};
use tvgw::rt::Transport;

use super::args::{init_tracing, mode_of, ModeArg, NetworkArgs, PresetArg, TriggerArg};

/// Arguments of `tvgw run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// CAN interface (e.g. can0, vcan0) of a network of one bus; a network of several buses
    /// takes each one's from `--bus NAME=IFACE` or the map's `[buses]`.
    #[arg(long)]
    pub iface: Option<String>,
    /// The DBC and the signal map.
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Configuration TOML (default: the embedded SUV and controller).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Low-level controller (default: the preset's, mpc-coupled for `tuned`).
    #[arg(long, value_enum)]
    pub controller: Option<ModeArg>,
    /// Controller tuning: `paper` (Table 4, mpc) or `tuned` (the study's defaults); without
    /// it, the configuration's `[controller]` values.
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// Print cycle statistics every `[gateway] stats_interval_s` (a summary is always
    /// printed on exit).
    #[arg(long)]
    pub stats: bool,
    /// Write what was received and sent as a candump -L log (replay it with `tvgw replay`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Stop by itself (controlled) after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Print the exit summary as one JSON object on stdout as well.
    #[arg(long)]
    pub json_summary: bool,
    /// What runs a cycle (default: the configuration's `[gateway] trigger`).
    #[arg(long, value_enum)]
    pub trigger: Option<TriggerArg>,
}

/// Say at start which messages the gateway uses without a checksum or a counter (the map
/// declares them so); `TVGW_STATUS.FAULTS` carries `UNPROTECTED` while it runs so.
pub fn report_unprotected(gateway: &Gateway) {
    let names = gateway.unprotected_messages();
    if !names.is_empty() {
        tracing::warn!(
            "E2E: {} without a checksum or a counter (as the map declares): corruption or a frozen sender on them is caught only by freshness, range and plausibility; TVGW_STATUS.FAULTS reports UNPROTECTED",
            names.join(", ")
        );
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    init_tracing();
    let mut config = Config::load(args.config.as_deref())?;
    if let Some(p) = args.preset {
        Preset::from(p).apply(&mut config.controller);
    }
    let mode = mode_of(args.controller, args.preset);
    let (net, map) = args.network.load(config.vehicle.wheel_radius_m, "run")?;
    let gateway = Gateway::new(&config.core(), net, map, mode)?;
    report_unprotected(&gateway);
    let mut params = config.gateway.clone();
    if let Some(t) = args.trigger {
        params.trigger = t.into();
    }
    let ifaces = args
        .network
        .ifaces(gateway.network(), args.iface.as_deref())?;
    let buses = ifaces
        .iter()
        .enumerate()
        .map(|(k, iface)| open_bus(iface, &gateway, Bus(k as u8), params.rx_poll_us))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let stop = tvgw::rt::io::stop_on_signals(true)?;
    let (recorder, writer) = match &args.record {
        Some(p) => {
            let (r, w) = record::start_buses(p, ifaces.clone(), params.record_queue_frames)
                .with_context(|| format!("cannot create the record file {}", p.display()))?;
            (Some(r), Some(w))
        }
        None => (None, None),
    };
    let max_cycles = match args.duration_s {
        Some(d) if d.is_finite() && d > 0.0 => {
            Some((d / (gateway.period_us() as f64 * 1e-6)).ceil() as u64)
        }
        Some(d) => anyhow::bail!("--duration-s must be a positive number of seconds, got {d}"),
        None => None,
    };
    tracing::info!(
        "tvgw run on {}: controller {:?}, period {} us, {}-triggered cycles (sensor set: {}){}",
        bus_list(gateway.network(), &ifaces),
        mode,
        gateway.period_us(),
        params.trigger.name(),
        gateway.sensor_set().join(", "),
        args.record
            .as_ref()
            .map(|p| format!(", recording to {}", p.display()))
            .unwrap_or_default()
    );
    let opts = DaemonOptions {
        params,
        stats: args.stats,
        recorder,
        stop,
        max_cycles,
        systemd: Systemd::from_env(),
    };
    let report = daemon::run_buses(gateway, buses, opts)?;
    let record_note = match writer {
        Some(w) => {
            let (written, dropped) = w.finish().context("writing the record file")?;
            format!("; record: {written} lines, {dropped} dropped")
        }
        None => String::new(),
    };
    print_summary(&report, &record_note, args.json_summary);
    Ok(ExitCode::SUCCESS)
}

/// `iface` for one bus, `NAME on IFACE (read only), ...` for several.
fn bus_list(net: &Network, ifaces: &[String]) -> String {
    match ifaces {
        [one] if net.buses.len() == 1 => one.clone(),
        _ => net
            .buses
            .iter()
            .zip(ifaces)
            .map(|(b, i)| {
                let ro = if b.access == Access::Read {
                    " (read only)"
                } else {
                    ""
                };
                format!("bus {} on {i}{ro}", b.name)
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// One raw socket on `iface` for `bus`: kernel filters for exactly what `gateway` subscribes
/// to there, error frames on, own frames not looped back; `recv` returns after `poll_us` [us]
/// at most. A CAN FD socket where the bus's DBC has CAN FD messages, else a classic one.
fn open_bus(
    iface: &str,
    gateway: &Gateway,
    bus: Bus,
    poll_us: u32,
) -> anyhow::Result<Arc<dyn Transport>> {
    let filters: Vec<IdFilter> = gateway
        .subscriptions(bus)
        .into_iter()
        .map(|(id, extended)| IdFilter { id, extended })
        .collect();
    let socket = CanBus::open(
        iface,
        &BusOptions {
            filters: Some(filters),
            error_frames: true,
            recv_own: false,
            recv_timeout: Some(Duration::from_micros(u64::from(poll_us))),
            fd: gateway.network().fd_messages(bus).next().is_some(),
        },
    )?;
    if socket.is_fd() {
        tracing::info!("{iface}: CAN FD socket (the DBC has CAN FD messages on this bus)");
    }
    Ok(Arc::new(socket))
}

/// The exit summary on stderr, and as one JSON object on stdout when asked.
fn print_summary(report: &DaemonReport, record_note: &str, json: bool) {
    let c = report.counters.bus;
    eprintln!("tvgw summary: {}", report.stats);
    eprintln!(
        "tvgw summary: tx {} frames, tx queue full {}, tx errors {}; rx errors {}, rx queue drops {}, \
         error frames {}, bus-off {}; last state {}; controlled stop {}{record_note}",
        c.tx_frames,
        c.tx_queue_full,
        c.tx_errors,
        c.rx_errors,
        report.counters.rx_queue_dropped,
        c.rx_error_frames,
        c.bus_off,
        report.last.state.name(),
        if report.shutdown_complete {
            "complete"
        } else {
            "timed out"
        },
    );
    if json {
        let j = serde_json::json!({
            "stats": report.stats,
            "counters": report.counters,
            "last_state": report.last.state.code(),
            "last_faults": report.last.faults,
            "shutdown_complete": report.shutdown_complete,
            "rt_warnings": report.rt_warnings,
        });
        println!("{j}");
    }
}
