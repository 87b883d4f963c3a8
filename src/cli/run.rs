//! `tvgw run`: the gateway daemon on a SocketCAN interface.
//!
//! Loads the network, the map and the configuration, builds the pipeline, opens one raw
//! socket (kernel filters for exactly the identifiers the pipeline subscribes to, error
//! frames on; its own frames are not looped back to it, so the pipeline's check for another
//! sender on tvgw's identifiers sees only other nodes) and hands everything to the daemon
//! (`tvgw::gateway::daemon`). SIGINT/SIGTERM begin the controlled stop; a second SIGINT or
//! SIGTERM ends the process at once.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;

/// Arguments of `tvgw run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// CAN interface (e.g. can0, vcan0).
    #[arg(long)]
    pub iface: String,
    /// DBC file (default: the embedded network).
    #[arg(long)]
    pub dbc: Option<PathBuf>,
    /// Signal map TOML (default: the embedded map).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Configuration TOML (default: the embedded SUV and controller).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Low-level controller.
    #[arg(long, value_enum, default_value_t = tvgw::control::Mode::Mpc)]
    pub controller: tvgw::control::Mode,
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
}

/// tracing to stderr, `RUST_LOG` or `info`.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// The configuration file, or the embedded default.
pub fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    Ok(Config::load(path)?)
}

/// The network and the map, from files or embedded.
pub fn load_network_and_map(
    dbc: Option<&Path>,
    map: Option<&Path>,
) -> anyhow::Result<(Network, SignalMap)> {
    let net = match dbc {
        Some(p) => Network::from_file(p)?,
        None => Network::embedded(),
    };
    let map = match map {
        Some(p) => SignalMap::from_file(p, &net)?,
        None => SignalMap::embedded(&net)?,
    };
    Ok((net, map))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let _ = args;
    anyhow::bail!("`tvgw run` needs the pipeline, which this build does not have yet")
}
