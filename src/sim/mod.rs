//! The simulated vehicle: plant, tires, motors, sensors, driver models, scenarios, traces.

pub mod faults;

use serde::{Deserialize, Serialize};

/// Plant-only parameters (tires, resistances, sensor noise).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {}

impl PlantParams {
    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::vehicle::ParamError> {
        Ok(())
    }
}
