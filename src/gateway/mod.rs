//! The daemon shell: SocketCAN, the 5 ms deadline thread, statistics, systemd.

use serde::{Deserialize, Serialize};

/// Scheduling and I/O settings of the daemon.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GatewayParams {}

impl GatewayParams {
    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), crate::vehicle::ParamError> {
        Ok(())
    }
}
