//! What the lenient load ([`Network::parse_lenient`](super::dbc::Network::parse_lenient))
//! did with the messages it could not use as written: the warnings it gives, and the messages
//! it left out, which the network keeps so that a map binding one is refused with the reason
//! (`crate::can::map`).

use super::bus::Bus;
use super::dbc::DbcError;

/// What the lenient load did with a message it could not use as written.
#[derive(Debug)]
pub struct DbcWarning {
    /// What is wrong, naming the file, the message and the signal.
    pub error: DbcError,
    /// The message was left out (else it was kept: a classic message over 8 bytes, an
    /// identifier over 0x7FF without the extended flag).
    pub skipped: bool,
}

impl std::fmt::Display for DbcWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.skipped {
            "message skipped"
        } else {
            "message kept"
        };
        write!(f, "{} ({what})", self.error)
    }
}

/// A message of the DBC that the lenient load left out, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SkippedMessage {
    /// Its bus.
    pub bus: Bus,
    /// Its name as the DBC writes it.
    pub name: String,
    /// Its identifier as written (possibly out of range: that may be why it was skipped).
    pub id: u32,
    /// It is written as an extended identifier.
    pub extended: bool,
    /// Why it was skipped (the strict load's error, naming the file and the signal).
    pub reason: String,
}
