//! What several subcommands take alike: `--dbc` and `--map`, and the command line's own
//! enums. clap stays here; each enum maps onto the library's type (`control::Mode`,
//! `control::Preset`, `sim::scenario::ScenarioName`).

use std::path::{Path, PathBuf};

use tvgw::can::dbc::DbcWarning;
use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::{Mode, Preset};
use tvgw::gateway::TriggerMode;
use tvgw::sim::bus::DEFAULT_STAGGER_S;
use tvgw::sim::closed_loop::SimVehicle;
use tvgw::sim::scenario::ScenarioName;
use tvgw::sim::standard::Direction;

/// `--dbc` and `--map` of the commands that talk to the bus: declared once so that they
/// read and load alike.
#[derive(clap::Args, Debug)]
pub struct NetworkArgs {
    /// DBC file (default: the embedded network).
    #[arg(long)]
    pub dbc: Option<PathBuf>,
    /// Signal map TOML (default: the embedded map).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The CAN interface of a bus the map's `[buses]` names (repeatable), over the map's
    /// `iface`.
    #[arg(long = "bus", value_name = "NAME=IFACE")]
    pub buses: Vec<String>,
}

impl NetworkArgs {
    /// The network and the map these options name, for a vehicle whose wheels roll on
    /// `wheel_radius_m` [m] (wheel speeds in linear units); each message a DBC's lenient load
    /// skipped (or kept with a fault) is reported as a warning of `command`.
    pub fn load(&self, wheel_radius_m: f64, command: &str) -> anyhow::Result<(Network, SignalMap)> {
        load_network(
            self.dbc.as_deref(),
            self.map.as_deref(),
            wheel_radius_m,
            command,
        )
    }

    /// Each bus's interface ([`tvgw::config::bus_ifaces`]), `iface` being `--iface`.
    pub fn ifaces(&self, net: &Network, iface: Option<&str>) -> anyhow::Result<Vec<String>> {
        Ok(tvgw::config::bus_ifaces(net, iface, &self.buses)?)
    }
}

/// [`tvgw::config::load_network`], each of the DBCs' warnings reported as one of `command`
/// ([`warn_dbc`]).
pub fn load_network(
    dbc: Option<&Path>,
    map: Option<&Path>,
    wheel_radius_m: f64,
    command: &str,
) -> anyhow::Result<(Network, SignalMap)> {
    let (net, map, warnings) = tvgw::config::load_network(dbc, map, wheel_radius_m)?;
    warn_dbc(command, &warnings);
    Ok((net, map))
}

/// Each message a DBC's lenient load skipped or kept with a fault, on stderr: through tracing
/// where the command logs with it (the daemon, the simulated vehicle), else as
/// `tvgw COMMAND: warning: ...`.
pub fn warn_dbc(command: &str, warnings: &[DbcWarning]) {
    let traced = tracing::dispatcher::has_been_set();
    for w in warnings {
        if traced {
            tracing::warn!("DBC: {w}");
        } else {
            eprintln!("tvgw {command}: warning: {w}");
        }
    }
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

/// `--controller`: the low-level controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// No yaw control: the driver's torque split evenly over the four wheels.
    Off,
    /// The non-predictive closed-form allocation of Eq 8.
    Nonpredictive,
    /// The paper's closed-form MPC, Eq 19.
    Mpc,
    /// Beyond the paper: a closed-form MPC whose predictions include the effect of its own
    /// earlier moves (yaw dynamics of Eq 16, lateral force rates of Eq 14, motor lag),
    /// solved in O(N) by a Riccati recursion. The default: the tuning study (docs/tuning.md)
    /// found it the fastest and best-tracking mode at the limit.
    #[default]
    MpcCoupled,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Mode {
        match m {
            ModeArg::Off => Mode::Off,
            ModeArg::Nonpredictive => Mode::Nonpredictive,
            ModeArg::Mpc => Mode::Mpc,
            ModeArg::MpcCoupled => Mode::MpcCoupled,
        }
    }
}

/// `--sensor-delay-ms`, `--sensor-stagger-ms`: the simulated sensors' phase against the
/// gateway's cycles (`SimVehicle::with_sensor_phase`), the same for `simulate` and `sim-ecu`.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct SensorPhaseArgs {
    /// [ms] start every input message's schedule this much later (the sensors' phase against
    /// the gateway's cycles).
    #[arg(long, default_value_t = 0.0, value_name = "MS")]
    pub sensor_delay_ms: f64,
    /// [ms] input message k (by identifier) starts k times this after the first, modulo its
    /// cycle time: 1 puts wheel speeds, steering and IMU at 0, 1 and 2 ms of each period.
    #[arg(long, default_value_t = 1000.0 * DEFAULT_STAGGER_S, value_name = "MS")]
    pub sensor_stagger_ms: f64,
}

impl SensorPhaseArgs {
    /// `vehicle` with this phase; a value out of range is refused, naming its option.
    pub fn apply(&self, vehicle: SimVehicle) -> anyhow::Result<SimVehicle> {
        for (name, v, max) in [
            ("--sensor-delay-ms", self.sensor_delay_ms, 1000.0),
            ("--sensor-stagger-ms", self.sensor_stagger_ms, 100.0),
        ] {
            anyhow::ensure!(
                v.is_finite() && (0.0..=max).contains(&v),
                "{name} must be a number of milliseconds from 0 to {max}, not {v}"
            );
        }
        Ok(vehicle.with_sensor_phase(self.sensor_delay_ms * 1e-3, self.sensor_stagger_ms * 1e-3))
    }
}

/// `--trigger`: what runs the gateway's cycles (overrides `[gateway] trigger`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TriggerArg {
    /// Every period at a fixed deadline.
    Deadline,
    /// As soon as the period's sensor set is complete, the deadline as the fallback.
    Data,
}

impl From<TriggerArg> for TriggerMode {
    fn from(t: TriggerArg) -> TriggerMode {
        match t {
            TriggerArg::Deadline => TriggerMode::Deadline,
            TriggerArg::Data => TriggerMode::Data,
        }
    }
}

/// `--preset`: a named tuning of the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum PresetArg {
    /// The paper exactly: `mpc` (Eq 19) with Table 4's P 15000, WE diag(0,0,1), Wdf 80,
    /// gamma 0.006, n 6, Ws 80, N 10 (also in the `mpc-coupled` fields, for comparison).
    Paper,
    /// The defaults chosen by the tuning study (docs/tuning.md): `mpc-coupled` with its
    /// tuned weights; the faithful modes keep Table 4.
    #[default]
    Tuned,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Preset {
        match p {
            PresetArg::Paper => Preset::Paper,
            PresetArg::Tuned => Preset::Tuned,
        }
    }
}

/// `--scenario`: the maneuver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioArg {
    /// Paper Table 3: 80 km/h, mu 0.9, 45 deg steering-wheel step at 1.0 s.
    StepSteer,
    /// Paper Table 5: 95 km/h, mu 0.75, ISO 3888-2 double lane change, 0.7 s preview driver.
    Dlc,
    /// Open-loop steering from `--steer-profile FILE`.
    Profile,
    /// The preview driver follows `--path FILE`.
    Path,
    /// FMVSS 126 / UN R140 sine with dwell: 80 km/h, 0.7 Hz, 500 ms dwell (`--steer-deg`, 5A).
    SineWithDwell,
    /// FMVSS 126 slowly increasing steer: 80 km/h, 13.5 deg/s (finds A).
    SlowlyIncreasingSteer,
    /// NHTSA fishhook: 6.5A at 720 deg/s, 250 ms, -6.5A held 3 s.
    Fishhook,
    /// NHTSA J-turn: 8A at 1000 deg/s, held.
    JTurn,
    /// ISO 4138 steady-state circular driving: 100 km/h, steering 4 deg/s to 100 deg.
    SteadyCircle,
    /// ISO 7401 step steer: 80 km/h, the angle of a 4 m/s2 steady state within 0.1 s.
    IsoStepSteer,
    /// ISO 7401 frequency response: a 0.2-2 Hz sweep at 80 km/h.
    FrequencySweep,
    /// A friction drop from mu 1.0 to 0.4 in a 0.6 g turn.
    FrictionDrop,
    /// Full drive torque from 20 km/h with the left and right wheels on mu 1.0 and 0.3.
    SplitMu,
    /// ISO 9816 power-off in a 0.7 g turn of 100 m radius.
    ThrottleLift,
}

impl From<ScenarioArg> for ScenarioName {
    fn from(s: ScenarioArg) -> ScenarioName {
        match s {
            ScenarioArg::StepSteer => ScenarioName::StepSteer,
            ScenarioArg::Dlc => ScenarioName::Dlc,
            ScenarioArg::Profile => ScenarioName::Profile,
            ScenarioArg::Path => ScenarioName::Path,
            ScenarioArg::SineWithDwell => ScenarioName::SineWithDwell,
            ScenarioArg::SlowlyIncreasingSteer => ScenarioName::SlowlyIncreasingSteer,
            ScenarioArg::Fishhook => ScenarioName::Fishhook,
            ScenarioArg::JTurn => ScenarioName::JTurn,
            ScenarioArg::SteadyCircle => ScenarioName::SteadyCircle,
            ScenarioArg::IsoStepSteer => ScenarioName::IsoStepSteer,
            ScenarioArg::FrequencySweep => ScenarioName::FrequencySweep,
            ScenarioArg::FrictionDrop => ScenarioName::FrictionDrop,
            ScenarioArg::SplitMu => ScenarioName::SplitMu,
            ScenarioArg::ThrottleLift => ScenarioName::ThrottleLift,
        }
    }
}

/// `--direction`: which way a catalogue maneuver turns first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum DirectionArg {
    /// Left (counterclockwise) first.
    #[default]
    Left,
    /// Right (clockwise) first.
    Right,
}

impl From<DirectionArg> for Direction {
    fn from(d: DirectionArg) -> Direction {
        match d {
            DirectionArg::Left => Direction::Left,
            DirectionArg::Right => Direction::Right,
        }
    }
}

/// The controller mode of `--controller` and `--preset`: the one named, else the preset's
/// (`mpc-coupled` for `tuned`, the default).
pub fn mode_of(controller: Option<ModeArg>, preset: Option<PresetArg>) -> Mode {
    match controller {
        Some(m) => m.into(),
        None => Preset::from(preset.unwrap_or_default()).mode(),
    }
}

/// The configuration of `path` (the embedded SUV without one) with the `preset`'s tuning and
/// the sensor noise `seed` laid over it: what `simulate`, `suite` and `sweep` run.
pub fn load_config(
    path: Option<&Path>,
    preset: Option<PresetArg>,
    seed: Option<u64>,
) -> anyhow::Result<Config> {
    let mut config = Config::load(path)?;
    if let Some(p) = preset {
        Preset::from(p).apply(&mut config.controller);
    }
    if let Some(seed) = seed {
        config.plant.sensors.seed = seed;
    }
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn the_command_line_names_are_the_library_names() {
        for m in ModeArg::value_variants() {
            let name = m.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(name, Mode::from(*m).name());
        }
        for s in ScenarioArg::value_variants() {
            let name = s.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(name, ScenarioName::from(*s).as_str());
        }
        assert_eq!(Mode::from(ModeArg::default()), Mode::default());
        assert_eq!(Preset::from(PresetArg::default()), Preset::default());
        assert_eq!(mode_of(None, Some(PresetArg::Paper)), Mode::Mpc);
        assert_eq!(
            mode_of(Some(ModeArg::Off), Some(PresetArg::Paper)),
            Mode::Off
        );
    }
}
