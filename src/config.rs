//! The whole configuration: one TOML file, one section per concern, every field with a
//! default. `Config::from_toml_str` parses and validates; nothing uses a half-loaded config.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::control::ControllerParams;
use crate::gateway::GatewayParams;
use crate::safety::SafetyParams;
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
    fn invalid_value_is_named() {
        let e = Config::from_toml_str("[vehicle]\nmass_kg = 0.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("vehicle.mass_kg"), "{e}");
    }
}
