//! What the gateway counted: per received message and per kind, for logs and statistics.
//! Plain integers, updated in place (no allocation per frame or cycle).

use crate::safety::guard::GuardCounters;

/// Counters of one received message.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MessageCounters {
    /// Message name as in the DBC.
    pub name: String,
    /// CAN identifier.
    pub id: u32,
    /// Frames accepted (length, CRC and counter rule passed) and stored.
    pub accepted: u64,
    /// Frames refused for a length other than the DBC's.
    pub length: u64,
    /// Frames refused for a CHECKSUM mismatch.
    pub checksum: u64,
    /// Frames refused because they could not be decoded.
    pub undecodable: u64,
    /// Frames whose counter jumped (lost frames); accepted and scored.
    pub counter_jump: u64,
    /// Frames refused because their counter repeated the previous one.
    pub counter_repeat: u64,
    /// Times the message went stale.
    pub stale: u64,
    /// Cycles in which one of its values was out of range.
    pub range: u64,
    /// Cycles in which a cross-check involving it failed (after debouncing).
    pub implausible: u64,
    /// Input-cycles in which a sensor reported itself invalid (its qualifier signal).
    pub disowned: u64,
}

impl MessageCounters {
    /// All refusals and findings (everything but `accepted`).
    pub fn problems(&self) -> u64 {
        self.length
            + self.checksum
            + self.undecodable
            + self.counter_jump
            + self.counter_repeat
            + self.stale
            + self.range
            + self.implausible
            + self.disowned
    }

    fn add(&mut self, o: &MessageCounters) {
        self.accepted += o.accepted;
        self.length += o.length;
        self.checksum += o.checksum;
        self.undecodable += o.undecodable;
        self.counter_jump += o.counter_jump;
        self.counter_repeat += o.counter_repeat;
        self.stale += o.stale;
        self.range += o.range;
        self.implausible += o.implausible;
        self.disowned += o.disowned;
    }
}

/// Everything the gateway counts.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames handed to `on_frame`.
    pub frames: u64,
    /// Frames whose identifier is not in the DBC (e.g. a flood of unrelated IDs), or that came
    /// on a bus the network does not have.
    pub unknown_id: u64,
    /// Frames of DBC messages the map does not use.
    pub unsubscribed: u64,
    /// CAN error frames.
    pub error_frames: u64,
    /// Remote frames.
    pub remote_frames: u64,
    /// Frames received on one of our own transmit identifiers (another sender).
    pub tx_conflict: u64,
    /// Control cycles run.
    pub cycles: u64,
    /// Of them, cycles the completed sensor set triggered (the rest ran on the deadline).
    pub data_triggered: u64,
    /// Deadline cycles in `data` mode whose sensor set had all sent but spread over more than
    /// half a period (`trigger::Schedule::spread_too_wide`): the data trigger cannot work.
    pub set_spread_wide: u64,
    /// State changes.
    pub state_changes: u64,
    /// Cycles in which the controller returned a non-finite value.
    pub controller_nonfinite: u64,
    /// Transmitted values clamped by the encoder to the DBC range.
    pub tx_clamped: u64,
    /// Frames not sent because the TX whitelist did not allow them.
    pub tx_blocked: u64,
    /// Output guard interventions per kind.
    pub guard: GuardCounters,
    /// Per received message, in DBC order.
    pub messages: Vec<MessageCounters>,
}

impl Counters {
    /// The counters of the message called `name`.
    pub fn message(&self, name: &str) -> Option<&MessageCounters> {
        self.messages.iter().find(|m| m.name == name)
    }

    /// Sum over all messages (name `"all"`).
    pub fn totals(&self) -> MessageCounters {
        let mut t = MessageCounters {
            name: "all".into(),
            ..Default::default()
        };
        for m in &self.messages {
            t.add(m);
        }
        t
    }
}
