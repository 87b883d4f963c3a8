//! The edge where files become values: the whole configuration (one TOML file, one section
//! per concern, every field with a default), the DBC and the signal map. Each is read,
//! parsed and validated here, once; nothing uses a half-loaded one, and nothing in the core
//! imports this module: the gateway takes the sections it needs ([`Config::core`]).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::can::bus::{Access, BusInfo, JoinError};
use crate::can::dbc::DbcWarning;
use crate::can::map::{MapError, Output, SignalMap};
use crate::can::map_buses::{self, BusDecl};
use crate::can::{Bus, DbcError, Network};
use crate::control::ControllerParams;
use crate::daemon::GatewayParams;
use crate::gateway::CoreParams;
use crate::safety::SafetyParams;
use crate::sim::closed_loop::LoopParams;
use crate::sim::PlantParams;
use crate::vehicle::{ParamError, VehicleParams};

/// The validated configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// `[vehicle]`: physical parameters shared by the controller and the plant.
    pub vehicle: VehicleParams,
    /// `[controller]`: the paper's Table 4 and the estimator.
    pub controller: ControllerParams,
    /// `[plant]`: the simulated vehicle only (tires, resistances, sensor noise).
    pub plant: PlantParams,
    /// `[safety]`: input validation and output guard limits.
    pub safety: SafetyParams,
    /// `[gateway]`: the daemon's scheduling and I/O.
    pub gateway: GatewayParams,
}

/// A configuration that could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {error}")]
    Read { file: String, error: std::io::Error },
    #[error("{file}: {error}")]
    Parse {
        file: String,
        error: toml::de::Error,
    },
    #[error("{file}: {error}")]
    Invalid { file: String, error: ParamError },
}

impl Config {
    /// The embedded default: the paper's SUV and controller (`config/suv.toml`).
    pub const DEFAULT_TOML: &'static str = include_str!("../config/suv.toml");

    /// Parse and validate TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|error| ConfigError::Parse {
            file: file.to_string(),
            error,
        })?;
        cfg.validate().map_err(|error| ConfigError::Invalid {
            file: file.to_string(),
            error,
        })?;
        Ok(cfg)
    }

    /// Read, parse and validate a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            file: file.clone(),
            error,
        })?;
        Self::from_toml_str(&text, &file)
    }

    /// The embedded default configuration.
    pub fn embedded() -> Self {
        // The embedded file is part of the build and covered by a test, so this cannot fail
        // at run time; fall back to the compiled-in defaults all the same.
        Self::from_toml_str(Self::DEFAULT_TOML, "config/suv.toml (embedded)").unwrap_or_default()
    }

    /// `path` when given, else the embedded default.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Ok(Self::embedded()),
        }
    }

    /// Check every section; the error names the first bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.vehicle.validate()?;
        self.controller.validate()?;
        self.plant.validate()?;
        self.safety.validate()?;
        self.gateway.validate()
    }

    /// The sections the gateway is built from: `[vehicle]`, `[controller]`, `[safety]`.
    pub fn core(&self) -> CoreParams {
        CoreParams {
            vehicle: self.vehicle.clone(),
            controller: self.controller.clone(),
            safety: self.safety.clone(),
        }
    }

    /// The sections an offline closed loop is built from: the gateway's, `[plant]`, and the
    /// cycle trigger of `[gateway]` (the daemon's and the simulator's cycles run alike).
    pub fn sim_loop(&self) -> LoopParams {
        LoopParams {
            core: self.core(),
            plant: self.plant.clone(),
            trigger: self.gateway.trigger,
        }
    }
}

/// The DBC file at `path` read, parsed and compiled strictly, or the embedded network without
/// one. DBC files are often Windows-1252: ASCII is kept and anything else replaced.
pub fn load_dbc(path: Option<&Path>) -> Result<Network, DbcError> {
    let Some(path) = path else {
        return Ok(Network::embedded());
    };
    let (text, file) = read_dbc(path)?;
    Network::parse(&text, &file)
}

/// The DBC file at `path` compiled leniently (every command's): a message it cannot compile
/// is skipped, and named in the warnings ([`Network::parse_lenient`]).
pub fn load_dbc_lenient(path: &Path) -> Result<(Network, Vec<DbcWarning>), DbcError> {
    let (text, file) = read_dbc(path)?;
    Network::parse_lenient(&text, &file)
}

/// A DBC file's text (lossy UTF-8) and its name for errors.
fn read_dbc(path: &Path) -> Result<(String, String), DbcError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| DbcError::Io {
        file: file.clone(),
        error,
    })?;
    Ok((String::from_utf8_lossy(&bytes).into_owned(), file))
}

/// The signal map file at `path`, or the embedded map without one, checked against `net` for
/// a vehicle whose wheels roll on `wheel_radius_m` [m] (wheel speeds in km/h, mph or m/s).
pub fn load_map(
    path: Option<&Path>,
    net: &Network,
    wheel_radius_m: f64,
) -> Result<SignalMap, MapError> {
    let Some(path) = path else {
        return SignalMap::embedded(net);
    };
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|error| MapError::Io {
        file: file.clone(),
        error,
    })?;
    SignalMap::parse_for_vehicle(&text, &file, net, wheel_radius_m)
}

/// A network or a map that could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error(transparent)]
    Dbc(#[from] DbcError),
    #[error(transparent)]
    Map(#[from] MapError),
    /// The map's buses cannot form one network.
    #[error("{file}: [buses]: {error}")]
    Buses { file: String, error: JoinError },
    /// `--dbc` given where every bus of the map names its own DBC.
    #[error("{file}: every bus in [buses] names its DBC, so --dbc is not used; leave it out or drop a bus's `dbc`")]
    DbcUnused { file: String },
}

/// The network and the map ([`load_dbc_lenient`], [`load_map`]), and what the DBCs' lenient
/// loads left out or kept with a fault. A map with a `[buses]` table names each bus's DBC
/// (relative to the map file; a bus without `dbc` takes `dbc`, else the embedded network) and
/// the network spans those buses; a bus whose `access` is not written is read-write when the
/// map binds an output to it, else read only.
///
/// Every DBC loads leniently, the daemon's too: a real car's DBC often has a message that
/// cannot be compiled as written (signals sharing bits, an 11-bit identifier over 0x7FF)
/// among hundreds the gateway never reads. Such a message is skipped and named in the
/// warnings; a map that binds it, a message with its identifier, or a classic message over
/// 8 bytes is an error naming the binding and the reason (`SignalMap::parse`).
pub fn load_network(
    dbc: Option<&Path>,
    map: Option<&Path>,
    wheel_radius_m: f64,
) -> Result<(Network, SignalMap, Vec<DbcWarning>), NetworkError> {
    let mut warnings = Vec::new();
    let mut lenient = |path: Option<&Path>| match path {
        Some(p) => load_dbc_lenient(p).map(|(net, w)| {
            warnings.extend(w);
            net
        }),
        None => Ok(Network::embedded()),
    };
    let (net, map) = load_network_by(dbc, map, wheel_radius_m, &mut lenient)?;
    Ok((net, map, warnings))
}

/// What loads one DBC (`None`: the embedded one).
type DbcLoader<'a> = dyn FnMut(Option<&Path>) -> Result<Network, DbcError> + 'a;

/// [`load_network`], each DBC through `load`.
fn load_network_by(
    dbc: Option<&Path>,
    map: Option<&Path>,
    wheel_radius_m: f64,
    load: &mut DbcLoader<'_>,
) -> Result<(Network, SignalMap), NetworkError> {
    let Some(map_path) = map else {
        let net = load(dbc)?;
        let map = SignalMap::embedded(&net)?;
        return Ok((net, map));
    };
    let file = map_path.display().to_string();
    let text = std::fs::read_to_string(map_path).map_err(|error| MapError::Io {
        file: file.clone(),
        error,
    })?;
    let buses = map_buses::declared(&text, &file)?;
    let mut net = if buses.is_empty() {
        load(dbc)?
    } else if dbc.is_some() && buses.iter().all(|b| b.dbc.is_some()) {
        return Err(NetworkError::DbcUnused { file });
    } else {
        load_buses(&buses, map_path, dbc, load)?
    };
    let map = SignalMap::parse_for_vehicle(&text, &file, &net, wheel_radius_m)?;
    for (k, decl) in buses.iter().enumerate() {
        let bus = Bus(k as u8);
        let sends = Output::ALL
            .iter()
            .any(|&o| net.messages[map.output(o).message].bus == bus);
        if decl.access.is_none() && !sends {
            net.set_access(bus, Access::Read);
        }
    }
    Ok((net, map))
}

/// One network of the DBCs of `buses`, in their order; a relative DBC path is taken from the
/// directory of the map file `map_path`.
fn load_buses(
    buses: &[BusDecl],
    map_path: &Path,
    dbc: Option<&Path>,
    load: &mut DbcLoader<'_>,
) -> Result<Network, NetworkError> {
    let dir = map_path.parent().unwrap_or(Path::new(""));
    let mut parts = Vec::with_capacity(buses.len());
    for b in buses {
        let part = match &b.dbc {
            Some(d) => load(Some(&dir.join(d)))?,
            None => load(dbc)?,
        };
        let mut info = BusInfo::new(&b.name, &part.source, b.access.unwrap_or_default());
        info.iface = b.iface.clone();
        parts.push((info, part));
    }
    Network::join(parts).map_err(|error| NetworkError::Buses {
        file: map_path.display().to_string(),
        error,
    })
}

/// Why the buses' interfaces cannot be told.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum IfaceError {
    /// A `--bus` argument not of the form `NAME=IFACE` with a bus of the network.
    #[error("--bus {arg}: {detail}")]
    BusArg { arg: String, detail: String },
    /// `--iface` on a network of several buses.
    #[error("--iface {iface}: the network has the buses {buses}; name each one's interface with --bus NAME=IFACE (or `iface` in the map's [buses])")]
    SeveralBuses { iface: String, buses: String },
    /// A bus without an interface.
    #[error("bus {bus}: no CAN interface; give {hint}")]
    Missing { bus: String, hint: &'static str },
    /// Two buses on one interface: their frames could not be told apart.
    #[error("buses {a} and {b} are both on interface {iface}")]
    Shared { a: String, b: String, iface: String },
}

/// Each bus's CAN interface, by [`Bus`] index: `--bus NAME=IFACE` (`bus_args`) first, then the
/// map's `iface`; a network of one bus takes `iface` (`--iface`) as well.
pub fn bus_ifaces(
    net: &Network,
    iface: Option<&str>,
    bus_args: &[String],
) -> Result<Vec<String>, IfaceError> {
    let names = || {
        net.buses
            .iter()
            .map(|b| b.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out: Vec<Option<String>> = net.buses.iter().map(|b| b.iface.clone()).collect();
    match (iface, out.as_mut_slice()) {
        (Some(i), [one]) => *one = Some(i.to_string()),
        (Some(i), _) => {
            return Err(IfaceError::SeveralBuses {
                iface: i.to_string(),
                buses: names(),
            })
        }
        (None, _) => {}
    }
    for arg in bus_args {
        let bad = |detail: String| IfaceError::BusArg {
            arg: arg.clone(),
            detail,
        };
        let (name, i) = arg
            .split_once('=')
            .ok_or_else(|| bad("expected NAME=IFACE".into()))?;
        let bus = net
            .bus_by_name(name)
            .ok_or_else(|| bad(format!("no bus {name}; the network has {}", names())))?;
        map_buses::valid_iface(i).map_err(bad)?;
        out[bus.index()] = Some(i.to_string());
    }
    let hint = if net.buses.len() == 1 {
        "--iface IFACE"
    } else {
        "--bus NAME=IFACE or `iface` in the map's [buses]"
    };
    let ifaces = out
        .into_iter()
        .zip(&net.buses)
        .map(|(i, b)| {
            i.ok_or_else(|| IfaceError::Missing {
                bus: b.name.clone(),
                hint,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    for (k, a) in ifaces.iter().enumerate() {
        if let Some(j) = ifaces[..k].iter().position(|b| b == a) {
            return Err(IfaceError::Shared {
                a: net.buses[j].name.clone(),
                b: net.buses[k].name.clone(),
                iface: a.clone(),
            });
        }
    }
    Ok(ifaces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_config_parses_and_validates() {
        Config::from_toml_str(Config::DEFAULT_TOML, "suv.toml").unwrap();
    }

    #[test]
    fn unknown_field_is_named() {
        let e = Config::from_toml_str("[vehicle]\nmass = 3\n", "x.toml").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("x.toml") && s.contains("mass"), "{s}");
    }

    #[test]
    fn embedded_plant_section_is_the_documented_default() {
        let cfg = Config::embedded();
        let mut d = PlantParams::default();
        // The file writes the noise in rounded radians.
        d.sensors.steer_noise_rad = 0.001745;
        d.sensors.yaw_rate_noise_radps = 0.003491;
        assert_eq!(cfg.plant, d);
    }

    /// A configuration file that leaves a section out gets the same values as the embedded
    /// one: a partial file (say, only `[gateway]`) must not run another controller than
    /// `tvgw replay` and `simulate` run without a file, or a replay no longer reproduces the
    /// daemon's torque requests bit for bit.
    #[test]
    fn a_file_without_a_section_gets_the_embedded_values() {
        let empty = Config::from_toml_str("", "empty.toml").unwrap();
        let embedded = Config::embedded();
        assert_eq!(empty.vehicle, embedded.vehicle);
        assert_eq!(empty.controller, embedded.controller);
        assert_eq!(empty.safety, embedded.safety);
        assert_eq!(empty.gateway, embedded.gateway);
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = load_dbc(Some(Path::new("/nonexistent/x.dbc")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.dbc") && e.contains("cannot read"), "{e}");
        let net = Network::embedded();
        let e = load_map(Some(Path::new("/nonexistent/m.toml")), &net, 0.35)
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.toml") && e.contains("cannot read"), "{e}");
    }

    #[test]
    fn invalid_value_is_named() {
        let e = Config::from_toml_str("[vehicle]\nmass_kg = 0.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("vehicle.mass_kg"), "{e}");
    }

    #[test]
    fn each_bus_gets_its_interface_and_every_mistake_is_named() {
        let one = Network::embedded();
        assert_eq!(bus_ifaces(&one, Some("vcan0"), &[]).unwrap(), ["vcan0"]);
        assert_eq!(
            bus_ifaces(&one, Some("vcan0"), &["main=vcan3".into()]).unwrap(),
            ["vcan3"]
        );
        let e = bus_ifaces(&one, None, &[]).unwrap_err().to_string();
        assert!(e.contains("bus main") && e.contains("--iface"), "{e}");
        let part = |name: &str, iface: &str| {
            let mut info = BusInfo::new(name, "x.dbc", Access::ReadWrite);
            info.iface = Some(iface.to_string());
            (info, Network::embedded())
        };
        let two = Network::join(vec![part("chassis", "can0"), part("powertrain", "can1")]).unwrap();
        assert_eq!(bus_ifaces(&two, None, &[]).unwrap(), ["can0", "can1"]);
        let args = ["powertrain=vcan1".to_string(), "chassis=vcan0".to_string()];
        assert_eq!(bus_ifaces(&two, None, &args).unwrap(), ["vcan0", "vcan1"]);
        let e = bus_ifaces(&two, Some("can0"), &[]).unwrap_err().to_string();
        assert!(
            e.contains("chassis, powertrain") && e.contains("--bus"),
            "{e}"
        );
        let e = bus_ifaces(&two, None, &["body=can2".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--bus body=can2") && e.contains("no bus body"),
            "{e}"
        );
        let e = bus_ifaces(&two, None, &["chassis".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("NAME=IFACE"), "{e}");
        let e = bus_ifaces(&two, None, &["chassis=can1".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("chassis and powertrain are both on interface can1"),
            "{e}"
        );
    }
}
