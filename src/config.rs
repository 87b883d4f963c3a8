//! The edge where files become values: the whole configuration (one TOML file, one section
//! per concern, every field with a default), the DBC and the signal map. Each is read,
//! parsed and validated here, once; nothing uses a half-loaded one, and nothing in the core
//! imports this module: the gateway takes the sections it needs ([`Config::core`]).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::can::dbc::DbcWarning;
use crate::can::map::{MapError, SignalMap};
use crate::can::{DbcError, Network};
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

/// The DBC file at `path` compiled leniently (`tvgw decode`, `tvgw dbc`): a message it cannot
/// compile is skipped, and named in the warnings ([`Network::parse_lenient`]).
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
}

/// The network and the map ([`load_dbc`], [`load_map`]).
pub fn load_network(
    dbc: Option<&Path>,
    map: Option<&Path>,
    wheel_radius_m: f64,
) -> Result<(Network, SignalMap), NetworkError> {
    let net = load_dbc(dbc)?;
    let map = load_map(map, &net, wheel_radius_m)?;
    Ok((net, map))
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
}
