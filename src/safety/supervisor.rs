//! The supervisor: what one cycle's reception results and plausibility findings mean for the
//! state, the `TVGW_STATUS.FAULTS` word and the weight of the torque correction.
//!
//! One [`Supervisor::step`] per cycle takes
//!
//! * the per-message reception results ([`Reception`], folded from each message's
//!   [`RxCheck`]: which sensor groups are invalid, and why),
//! * the range and cross-check findings of [`super::plausibility`] on the inputs assembled
//!   from the valid messages,
//! * the driver's brake, the inverters' fault flags, whether the last cycle overran, and
//!   whether a controlled stop was requested,
//!
//! and returns a [`Verdict`]: the state, the fault word, the correction weight, whether the
//! controller may run, and which sensor groups the cycle may use. The debounce of the
//! cross-checks, the FAULT latch and its causes (a motor fault, another node on our
//! identifiers) live here and nowhere else. A frame on one of our own transmit identifiers is
//! reported to the supervisor on the receive path ([`Supervisor::sent_by_another`]), which
//! latches the conflict.
//!
//! A group's inputs are trusted when its messages are valid and its values in range; the
//! controller runs only while every needed group is trusted and no cross-check has failed for
//! `plausibility_debounce_cycles` cycles in a row. Range findings come per message (only a
//! valid message's values are checked); a cross-check on an invalid group is not reported.

use super::guard::{GuardReport, TxWhitelist};
use super::plausibility::{group, Findings};
use super::rx::RxCheck;
use super::state::{Conditions, State, StateMachine};
use super::SafetyParams;
use crate::can::map::sensor_group;
use crate::can::status;
use crate::can::Bus;

/// Sensor groups (`can::map::sensor_group` bits) without which yaw control is off. The
/// friction estimate is optional: a configured default replaces it.
pub const NEEDED_GROUPS: u32 = sensor_group::WHEEL_SPEEDS
    | sensor_group::STEERING
    | sensor_group::IMU
    | sensor_group::DRIVER
    | sensor_group::MOTORS;

/// Every sensor group.
const ALL_GROUPS: u32 = NEEDED_GROUPS | sensor_group::FRICTION;

/// The sensor groups (`can::map::sensor_group` bits) whose inputs a plausibility finding
/// (`plausibility::group` bits) distrusts.
pub fn groups_of_findings(bits: u32) -> u32 {
    let pairs = [
        (group::WHEEL_SPEED, sensor_group::WHEEL_SPEEDS),
        (group::STEER, sensor_group::STEERING),
        (group::YAW_RATE | group::ACCEL, sensor_group::IMU),
        (group::DRIVER, sensor_group::DRIVER),
        (
            group::MOTOR_TORQUE | group::MOTOR_SPEED,
            sensor_group::MOTORS,
        ),
        (group::FRICTION, sensor_group::FRICTION),
    ];
    pairs
        .iter()
        .filter(|(p, _)| bits & p != 0)
        .fold(0, |g, (_, s)| g | s)
}

/// The reception results of one cycle, folded over the received messages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Reception {
    /// Sensor groups carried by a message that is not valid.
    pub invalid_groups: u32,
    /// `FAULTS` bits of the needed messages that are not valid: `FAULT_INPUT_STALE` for one
    /// that is stale or not yet trusted, and the cause that made it lose trust.
    pub faults: u32,
}

impl Reception {
    /// Add one message carrying the sensor groups `groups`, as its check stands after this
    /// cycle's `tick`.
    pub fn add(&mut self, groups: u32, check: &RxCheck, p: &SafetyParams) {
        if check.is_valid(p) {
            return;
        }
        self.invalid_groups |= groups;
        if groups & NEEDED_GROUPS != 0 {
            // Stale, and the cause that made it lose trust (a message whose frames are all
            // refused goes stale too); a message still on its first run of good frames
            // counts as not yet fresh.
            if check.is_stale() || check.cause() == 0 {
                self.faults |= status::FAULT_INPUT_STALE;
            }
            self.faults |= check.cause();
        }
    }

    /// Inputs of the sensor groups `groups` whose sensor reports itself invalid (its
    /// qualifier signal) in a valid message: as a stale input.
    pub fn disown(&mut self, groups: u32) {
        self.invalid_groups |= groups;
        if groups & NEEDED_GROUPS != 0 {
            self.faults |= status::FAULT_INPUT_STALE;
        }
    }
}

/// What the supervisor sees in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SupervisorInput {
    /// [s] time since the previous cycle.
    pub dt_s: f64,
    /// The messages' reception results.
    pub reception: Reception,
    /// Range and cross-check findings on this cycle's inputs, the range findings on the values
    /// of valid messages only (`plausibility::check_aged`: a refused motor status hides no
    /// other motor's value).
    pub findings: Findings,
    /// The driver brakes (as decoded; used only while the driver's inputs are trusted).
    pub brake_pressed: bool,
    /// An inverter reports a fault (from a valid motor status message).
    pub motor_fault: bool,
    /// The previous cycle took longer than a period.
    pub deadline_missed: bool,
    /// A controlled stop was requested.
    pub shutdown: bool,
}

/// What the supervisor decided for one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Verdict {
    /// The state after the cycle.
    pub state: State,
    /// `TVGW_STATUS.FAULTS` bits (the output stage adds its own: [`Verdict::add_output`]).
    pub faults: u32,
    /// [-] weight of the torque correction in [0, 1].
    pub correction_weight: f64,
    /// The controller may run: every needed input valid, in range and plausible.
    pub inputs_usable: bool,
    /// Sensor groups whose inputs this cycle may use: valid messages, values in range.
    pub trusted_groups: u32,
    /// Sensor groups with a value out of range (on valid messages).
    pub range_groups: u32,
    /// Sensor groups distrusted by a cross-check that has failed long enough to count.
    pub implausible_groups: u32,
}

impl Verdict {
    /// Whether this cycle may use the inputs of sensor group `g`.
    pub fn trusts(&self, g: u32) -> bool {
        self.trusted_groups & g == g
    }

    /// Add the output stage's findings: what the guard did, and a controller that returned
    /// a non-finite value (and was reset).
    pub fn add_output(&mut self, guard: &GuardReport, controller_failed: bool) {
        self.faults |= guard.fault_bits(self.state);
        if controller_failed {
            self.faults |= status::FAULT_CONTROLLER;
        }
        self.faults &= status::FAULT_ALL;
    }
}

/// The supervisor. See the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct Supervisor {
    machine: StateMachine,
    debounce_cycles: u32,
    /// Consecutive cycles with a failed cross-check on a needed group.
    implausible_run: u32,
    /// Our transmit identifiers: seeing one from another node is a conflict.
    own: TxWhitelist,
    /// Another node sent on one of our identifiers (latched).
    tx_conflict: bool,
    /// `FAULT_MOTOR` / `FAULT_TX_SPOOF` once seen: reported as long as the FAULT lasts.
    fatal_bits: u32,
}

impl Supervisor {
    /// A supervisor in INIT with the limits of `p`, for a gateway that sends on `own`.
    pub fn new(p: &SafetyParams, own: TxWhitelist) -> Supervisor {
        Supervisor {
            machine: StateMachine::new(p.recovery_cycles, p.correction_fade_s),
            debounce_cycles: p.plausibility_debounce_cycles,
            implausible_run: 0,
            own,
            tx_conflict: false,
            fatal_bits: 0,
        }
    }

    /// A received frame's identifier and bus: `true` when it is one of ours on that bus, i.e.
    /// another node sends in our name. The conflict latches FAULT at the next step; the frame
    /// must be ignored.
    pub fn sent_by_another(&mut self, bus: Bus, id: u32, extended: bool) -> bool {
        let ours = self.own.is_ours(bus, id, extended);
        self.tx_conflict |= ours;
        ours
    }

    /// One cycle. See the module documentation.
    pub fn step(&mut self, i: &SupervisorInput) -> Verdict {
        let invalid = i.reception.invalid_groups;
        let mut faults = i.reception.faults;
        let range = groups_of_findings(i.findings.range);
        let implausible_now = groups_of_findings(i.findings.implausible) & !invalid;
        self.implausible_run = if implausible_now & NEEDED_GROUPS != 0 {
            self.implausible_run.saturating_add(1)
        } else {
            0
        };
        let implausible = self.implausible_run >= self.debounce_cycles;
        let needed_range = range & NEEDED_GROUPS != 0;
        if needed_range || implausible {
            faults |= status::FAULT_RANGE;
        }
        let trusted = ALL_GROUPS & !invalid & !range;
        let brake = trusted & sensor_group::DRIVER != 0 && i.brake_pressed;
        if brake {
            faults |= status::FAULT_BRAKE;
        }
        if i.motor_fault {
            faults |= status::FAULT_MOTOR;
        }
        if self.tx_conflict {
            faults |= status::FAULT_TX_SPOOF;
        }
        // The cause of a FAULT stays reported as long as the FAULT (until restart).
        self.fatal_bits |= faults & (status::FAULT_MOTOR | status::FAULT_TX_SPOOF);
        faults |= self.fatal_bits;
        if i.deadline_missed {
            faults |= status::FAULT_DEADLINE;
        }
        let usable = invalid & NEEDED_GROUPS == 0 && !needed_range && !implausible;
        let state = self.machine.step(&Conditions {
            dt_s: i.dt_s,
            degrade: !usable || brake,
            fatal: i.motor_fault || self.tx_conflict,
            shutdown: i.shutdown,
        });
        Verdict {
            state,
            faults: faults & status::FAULT_ALL,
            correction_weight: self.machine.correction_weight(),
            inputs_usable: usable,
            trusted_groups: trusted,
            range_groups: range,
            implausible_groups: if implausible { implausible_now } else { 0 },
        }
    }

    /// The state after the last step.
    pub fn state(&self) -> State {
        self.machine.state()
    }

    /// [-] weight of the torque correction after the last step.
    pub fn correction_weight(&self) -> f64 {
        self.machine.correction_weight()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn sup() -> Supervisor {
        let mut own = TxWhitelist::default();
        own.allow(Bus::MAIN, 0x100, false, 8);
        Supervisor::new(&SafetyParams::default(), own)
    }

    fn input(reception: Reception, findings: Findings) -> SupervisorInput {
        SupervisorInput {
            dt_s: DT,
            reception,
            findings,
            ..Default::default()
        }
    }

    fn good() -> SupervisorInput {
        input(Reception::default(), Findings::default())
    }

    #[test]
    fn good_cycles_go_active_and_fade_in() {
        let mut s = sup();
        let v = s.step(&good());
        assert_eq!(v.state, State::Active);
        assert!(v.inputs_usable && v.trusts(ALL_GROUPS));
        assert_eq!(v.faults, 0);
        assert!((v.correction_weight - DT / 0.2).abs() < 1e-12);
        // What the gateway reads back between cycles is what the step returned.
        assert_eq!(
            (s.state(), s.correction_weight()),
            (v.state, v.correction_weight)
        );
    }

    #[test]
    fn an_invalid_needed_message_degrades_with_its_cause() {
        let mut s = sup();
        for _ in 0..50 {
            s.step(&good());
        }
        let r = Reception {
            invalid_groups: sensor_group::IMU,
            faults: status::FAULT_CRC,
        };
        let v = s.step(&input(r, Findings::default()));
        assert_eq!(v.state, State::Degraded);
        assert_eq!(v.faults, status::FAULT_CRC);
        assert!(!v.inputs_usable && !v.trusts(sensor_group::IMU));
        assert!(v.trusts(sensor_group::WHEEL_SPEEDS));
    }

    #[test]
    fn an_invalid_friction_message_changes_nothing_but_its_trust() {
        let mut s = sup();
        let r = Reception {
            invalid_groups: sensor_group::FRICTION,
            faults: 0,
        };
        let v = s.step(&input(r, Findings::default()));
        assert_eq!(v.state, State::Active);
        assert!(v.inputs_usable && !v.trusts(sensor_group::FRICTION));
    }

    #[test]
    fn a_range_finding_acts_at_once_a_cross_check_after_the_debounce() {
        let mut s = sup();
        s.step(&good());
        let range = Findings {
            range: group::YAW_RATE,
            implausible: 0,
            ..Default::default()
        };
        let v = s.step(&input(Reception::default(), range));
        assert_eq!((v.state, v.faults), (State::Degraded, status::FAULT_RANGE));
        assert_eq!(v.range_groups, sensor_group::IMU);

        let mut s = sup();
        s.step(&good());
        let cross = Findings {
            range: 0,
            implausible: group::WHEEL_SPEED | group::MOTOR_SPEED,
            ..Default::default()
        };
        let debounce = SafetyParams::default().plausibility_debounce_cycles;
        for _ in 1..debounce {
            let v = s.step(&input(Reception::default(), cross));
            assert_eq!(
                (v.state, v.faults, v.implausible_groups),
                (State::Active, 0, 0)
            );
        }
        let v = s.step(&input(Reception::default(), cross));
        assert_eq!((v.state, v.faults), (State::Degraded, status::FAULT_RANGE));
        assert_eq!(
            v.implausible_groups,
            sensor_group::WHEEL_SPEEDS | sensor_group::MOTORS
        );
        // A finding on a group whose messages are invalid is not reported again.
        let r = Reception {
            invalid_groups: sensor_group::WHEEL_SPEEDS | sensor_group::MOTORS,
            faults: status::FAULT_INPUT_STALE,
        };
        let v = s.step(&input(r, cross));
        assert_eq!(v.faults, status::FAULT_INPUT_STALE);
    }

    #[test]
    fn braking_degrades_only_while_the_driver_is_trusted() {
        let mut s = sup();
        let v = s.step(&SupervisorInput {
            brake_pressed: true,
            ..good()
        });
        assert_eq!((v.state, v.faults), (State::Init, status::FAULT_BRAKE));
        let r = Reception {
            invalid_groups: sensor_group::DRIVER,
            faults: status::FAULT_INPUT_STALE,
        };
        let v = s.step(&SupervisorInput {
            brake_pressed: true,
            ..input(r, Findings::default())
        });
        assert_eq!(v.faults, status::FAULT_INPUT_STALE);
    }

    #[test]
    fn fatal_causes_latch_with_the_fault() {
        let mut s = sup();
        s.step(&good());
        assert!(!s.sent_by_another(Bus::MAIN, 0x101, false));
        assert!(
            !s.sent_by_another(Bus::MAIN, 0x100, true),
            "another format is another identifier"
        );
        assert!(
            !s.sent_by_another(Bus(1), 0x100, false),
            "another bus is another message"
        );
        assert!(s.sent_by_another(Bus::MAIN, 0x100, false));
        for _ in 0..100 {
            let v = s.step(&good());
            assert_eq!((v.state, v.faults), (State::Fault, status::FAULT_TX_SPOOF));
        }
        let mut s = sup();
        let v = s.step(&SupervisorInput {
            motor_fault: true,
            ..good()
        });
        assert_eq!((v.state, v.faults), (State::Fault, status::FAULT_MOTOR));
        let v = s.step(&good());
        assert_eq!((v.state, v.faults), (State::Fault, status::FAULT_MOTOR));
        assert_eq!(v.correction_weight, 0.0);
    }

    #[test]
    fn an_overrun_is_reported_and_changes_nothing_else() {
        let mut s = sup();
        let v = s.step(&SupervisorInput {
            deadline_missed: true,
            ..good()
        });
        assert_eq!((v.state, v.faults), (State::Active, status::FAULT_DEADLINE));
    }

    #[test]
    fn output_findings_join_the_fault_word() {
        let mut v = sup().step(&good());
        let g = GuardReport {
            torque_nm: [0.0; 4],
            violations: super::super::guard::violation::RATE,
            limited: 1,
        };
        v.add_output(&g, true);
        assert_eq!(v.faults, status::FAULT_GUARD | status::FAULT_CONTROLLER);
    }

    /// A message with a counter, 10 ms cycle, after `frames` good frames from t = 0 and a
    /// tick at `tick_us`.
    fn message(frames: u32, tick_us: u64) -> RxCheck {
        let p = SafetyParams::default();
        let mut c = RxCheck::new(super::super::RxExpect {
            len: 8,
            period_us: 10_000,
            counter_modulus: Some(16),
            counter_step: 1,
        });
        for k in 0..frames {
            let counter = Some((k % 16) as u8);
            let check = super::super::FrameCheck::Ok { counter };
            assert!(c.on_frame(u64::from(k) * 10_000, check, &p).is_ok());
        }
        c.tick(tick_us, &p);
        c
    }

    /// Each needed message that is not valid adds its groups and the faults that say why:
    /// stale (or not yet trusted) and the cause of its lost trust; an optional message only
    /// its groups.
    #[test]
    fn reception_folds_each_invalid_message_into_groups_and_causes() {
        let p = SafetyParams::default();
        let n = p.recovery_frames;
        let last_us = u64::from(n - 1) * 10_000;
        let valid = message(n, last_us);
        let refused = |stale: bool| {
            let mut c = message(n, last_us);
            let bad = super::super::FrameCheck::BadChecksum;
            assert!(c.on_frame(last_us + 10_000, bad, &p).is_err());
            c.tick(
                if stale {
                    last_us + 25_000
                } else {
                    last_us + 10_000
                },
                &p,
            );
            assert_eq!(c.is_stale(), stale);
            c
        };
        let stale_bits = status::FAULT_INPUT_STALE;
        let cases = [
            ("valid", valid, sensor_group::IMU, 0, 0),
            (
                "never seen",
                message(0, 0),
                sensor_group::IMU,
                sensor_group::IMU,
                stale_bits,
            ),
            (
                "not yet trusted",
                message(n - 1, last_us),
                sensor_group::IMU,
                sensor_group::IMU,
                stale_bits,
            ),
            (
                "refused, fresh",
                refused(false),
                sensor_group::DRIVER,
                sensor_group::DRIVER,
                status::FAULT_CRC,
            ),
            (
                "refused, then stale",
                refused(true),
                sensor_group::DRIVER,
                sensor_group::DRIVER,
                stale_bits | status::FAULT_CRC,
            ),
            (
                "optional, never seen",
                message(0, 0),
                sensor_group::FRICTION,
                sensor_group::FRICTION,
                0,
            ),
        ];
        let mut all = Reception::default();
        for (what, check, groups, invalid_groups, faults) in cases {
            let mut r = Reception::default();
            r.add(groups, &check, &p);
            let want = Reception {
                invalid_groups,
                faults,
            };
            assert_eq!(r, want, "{what}");
            all.add(groups, &check, &p);
        }
        let want = Reception {
            invalid_groups: sensor_group::IMU | sensor_group::DRIVER | sensor_group::FRICTION,
            faults: stale_bits | status::FAULT_CRC,
        };
        assert_eq!(all, want, "the messages of one cycle together");
    }

    /// An input whose sensor disowns it (its qualifier) counts as stale, for a needed group;
    /// an optional one only loses its trust. Both add to what the messages found.
    #[test]
    fn a_disowned_input_is_a_stale_input() {
        let mut r = Reception {
            invalid_groups: sensor_group::MOTORS,
            faults: status::FAULT_CRC,
        };
        r.disown(sensor_group::FRICTION);
        let crc_and_friction = Reception {
            invalid_groups: sensor_group::MOTORS | sensor_group::FRICTION,
            faults: status::FAULT_CRC,
        };
        assert_eq!(r, crc_and_friction);
        r.disown(sensor_group::IMU);
        let want = Reception {
            invalid_groups: sensor_group::MOTORS | sensor_group::FRICTION | sensor_group::IMU,
            faults: status::FAULT_CRC | status::FAULT_INPUT_STALE,
        };
        assert_eq!(r, want);
    }

    #[test]
    fn findings_map_onto_sensor_groups() {
        assert_eq!(groups_of_findings(0), 0);
        assert_eq!(groups_of_findings(group::ACCEL), sensor_group::IMU);
        assert_eq!(
            groups_of_findings(group::MOTOR_TORQUE | group::FRICTION),
            sensor_group::MOTORS | sensor_group::FRICTION
        );
    }
}
