//! The contract of `TVGW_STATUS`: the values of `STATE` and the bits of `FAULTS`.
//!
//! These constants are the single source for the supervisor that sets them and for anyone
//! reading the bus; `dbc/tvgw.dbc` carries the same values as `VAL_` tables, and a test checks
//! that both agree.

/// `STATE` 0: starting up, inputs not yet all fresh; tvgw sends the driver's even split.
pub const STATE_INIT: u8 = 0;
/// `STATE` 1: torque vectoring active.
pub const STATE_ACTIVE: u8 = 1;
/// `STATE` 2: correction withdrawn for a recoverable reason (stale or implausible input,
/// driver braking); even split, returns to ACTIVE when the cause clears.
pub const STATE_DEGRADED: u8 = 2;
/// `STATE` 3: latched fault (motor fault, own identifier spoofed, repeated E2E errors); even
/// split or zero torque as the supervisor decides, cleared only by a restart.
pub const STATE_FAULT: u8 = 3;

/// `(value, label)` of every `STATE`, as in the DBC's `VAL_` table.
pub const STATES: [(u8, &str); 4] = [
    (STATE_INIT, "INIT"),
    (STATE_ACTIVE, "ACTIVE"),
    (STATE_DEGRADED, "DEGRADED"),
    (STATE_FAULT, "FAULT"),
];

/// `FAULTS` bit 0: a required input message missed its timeout.
pub const FAULT_INPUT_STALE: u32 = 1 << 0;
/// `FAULTS` bit 1: a received frame failed its CHECKSUM.
pub const FAULT_CRC: u32 = 1 << 1;
/// `FAULTS` bit 2: a received message's COUNTER sequence is broken (repeated or skipped).
pub const FAULT_COUNTER: u32 = 1 << 2;
/// `FAULTS` bit 3: an input is outside its range or implausible against the others.
pub const FAULT_RANGE: u32 = 1 << 3;
/// `FAULTS` bit 4: an inverter reports `MOTOR_FAULT`.
pub const FAULT_MOTOR: u32 = 1 << 4;
/// `FAULTS` bit 5: one of tvgw's own identifiers was received from another node.
pub const FAULT_TX_SPOOF: u32 = 1 << 5;
/// `FAULTS` bit 6: the output guard limited or rejected a torque request (limit, rate, sum).
pub const FAULT_GUARD: u32 = 1 << 6;
/// `FAULTS` bit 7: the driver brakes; correction withdrawn (a reason, not an ECU fault).
pub const FAULT_BRAKE: u32 = 1 << 7;
/// `FAULTS` bit 8: the controller produced a non-finite value and was reset.
pub const FAULT_CONTROLLER: u32 = 1 << 8;
/// `FAULTS` bit 9: a control cycle missed its deadline.
pub const FAULT_DEADLINE: u32 = 1 << 9;

/// `FAULTS` bit 10: a message the gateway receives or sends has no E2E checksum or no
/// counter (the map declares it so, e.g. `e2e = "none"`): a corrupt or frozen frame of it is
/// caught only by freshness, range and plausibility. A standing condition of the
/// configuration, set in every cycle; it does not change the state.
pub const FAULT_UNPROTECTED: u32 = 1 << 10;

/// Every defined `FAULTS` bit; the signal has 11 bits.
pub const FAULT_ALL: u32 = (1 << 11) - 1;

/// `(bit, label)` of every `FAULTS` bit, as in the DBC's `VAL_` table.
pub const FAULTS: [(u32, &str); 11] = [
    (FAULT_INPUT_STALE, "INPUT_STALE"),
    (FAULT_CRC, "CRC"),
    (FAULT_COUNTER, "COUNTER"),
    (FAULT_RANGE, "RANGE"),
    (FAULT_MOTOR, "MOTOR"),
    (FAULT_TX_SPOOF, "TX_SPOOF"),
    (FAULT_GUARD, "GUARD"),
    (FAULT_BRAKE, "BRAKE"),
    (FAULT_CONTROLLER, "CONTROLLER"),
    (FAULT_DEADLINE, "DEADLINE"),
    (FAULT_UNPROTECTED, "UNPROTECTED"),
];

/// Label of a `STATE` value.
pub fn state_name(state: u8) -> Option<&'static str> {
    STATES.iter().find(|(v, _)| *v == state).map(|(_, n)| *n)
}

/// Labels of the bits set in `faults`, lowest bit first.
pub fn fault_names(faults: u32) -> impl Iterator<Item = &'static str> {
    FAULTS
        .iter()
        .filter(move |(b, _)| faults & b != 0)
        .map(|(_, n)| *n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::dbc::Network;

    #[test]
    fn dbc_value_tables_match_the_constants() {
        let net = Network::embedded();
        let m = &net.messages[net.message_by_name("TVGW_STATUS").unwrap()];
        let state = &m.signals[m.signal_index("STATE").unwrap()];
        for (v, n) in STATES {
            assert_eq!(state.label(i64::from(v)), Some(n));
        }
        assert_eq!(state.choices.len(), STATES.len());
        let faults = &m.signals[m.signal_index("FAULTS").unwrap()];
        assert_eq!(faults.size, 11);
        for (b, n) in FAULTS {
            assert_eq!(faults.label(i64::from(b)), Some(n));
        }
        assert_eq!(faults.label(0), Some("NONE"));
        assert_eq!(FAULTS.iter().fold(0, |a, (b, _)| a | b), FAULT_ALL);
    }

    #[test]
    fn names() {
        assert_eq!(state_name(STATE_DEGRADED), Some("DEGRADED"));
        assert_eq!(state_name(9), None);
        let v: Vec<_> = fault_names(FAULT_CRC | FAULT_DEADLINE).collect();
        assert_eq!(v, ["CRC", "DEADLINE"]);
    }
}
