//! The safety supervisor: input validation, the state machine, the output guard.

use serde::{Deserialize, Serialize};

/// Limits and thresholds of the supervisor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyParams {}

impl SafetyParams {
    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::vehicle::ParamError> {
        Ok(())
    }
}
