//! `tvgw replay LOG --safety-report`: what the safety layer did over a log, the way opendbc's
//! safety replay reports a drive.
//!
//! * Receive, per message the gateway reads: frames received, accepted, and refused per
//!   reason (length, CHECKSUM, undecodable, repeated counter); accepted counter jumps; how
//!   often it went stale; cycles with a value out of range or a failed cross-check. Then the
//!   frames that belong to no input: unknown identifiers, messages the map does not use, our
//!   own identifiers from another node, error and remote frames.
//! * Transmit, per output message: frames sent, frames whose value the output guard limited
//!   (torque requests), frames the TX whitelist blocked, each also counted while ACTIVE (a
//!   limit or a block while ACTIVE is what a safety review looks at: outside ACTIVE the rate
//!   limit is how a fade or the ramp to zero is meant to look); the guard's interventions per
//!   kind.
//! * States: the time in each (from each cycle to the next, the last one a nominal period),
//!   the cycles in each, the transitions.
//!
//! Pure bookkeeping over `Gateway::cycle`'s reports and frames and the gateway's counters;
//! printed as a table or as one JSON object.

use std::fmt;

use serde::Serialize;

use tvgw::can::map::Output;
use tvgw::gateway::{Counters, CycleReport, Gateway, TxFrames};
use tvgw::safety::guard::violation;
use tvgw::safety::State;

/// The torque request outputs, wheel by wheel.
const TORQUE: [Output; 4] = [
    Output::TorqueRequestFl,
    Output::TorqueRequestFr,
    Output::TorqueRequestRl,
    Output::TorqueRequestRr,
];

/// The guard's interventions, in `violation` bit order, with their report names.
const GUARD_KINDS: [(u32, &str); 5] = [
    (violation::NONFINITE, "non-finite"),
    (violation::SUM, "sum"),
    (violation::LR_DIFF, "left/right"),
    (violation::TORQUE, "torque"),
    (violation::RATE, "rate"),
];

/// One received message.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RxRow {
    pub message: String,
    pub id: u32,
    pub received: u64,
    pub accepted: u64,
    pub refused_length: u64,
    pub refused_checksum: u64,
    pub refused_undecodable: u64,
    pub refused_repeated_counter: u64,
    pub counter_jumps: u64,
    pub went_stale: u64,
    pub range_cycles: u64,
    pub implausible_cycles: u64,
}

/// Frames that belong to no input message.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RxOther {
    pub unknown_id: u64,
    pub unsubscribed: u64,
    pub on_our_ids: u64,
    pub error_frames: u64,
    pub remote_frames: u64,
}

/// One output message.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TxRow {
    pub message: String,
    pub id: u32,
    pub sent: u64,
    pub limited: u64,
    pub limited_active: u64,
    pub blocked: u64,
    pub blocked_active: u64,
}

/// One kind of guard intervention: cycles with it, and those in ACTIVE.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct GuardRow {
    pub kind: &'static str,
    pub cycles: u64,
    pub active: u64,
}

/// One state.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StateRow {
    pub state: &'static str,
    pub time_s: f64,
    pub cycles: u64,
}

/// The whole report.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Report {
    pub log: String,
    pub cycles: u64,
    pub rx: Vec<RxRow>,
    pub rx_other: RxOther,
    pub tx: Vec<TxRow>,
    pub guard: Vec<GuardRow>,
    pub states: Vec<StateRow>,
    pub transitions: u64,
}

/// Collects the report over a replay's cycles.
#[derive(Clone, Debug)]
pub struct SafetyReport {
    tx: Vec<TxRow>,
    /// Per output row: the torque wheel it carries (guard `limited` bit), if any.
    wheel: Vec<Option<usize>>,
    guard: [(u64, u64); 5],
    state_us: [u64; 4],
    state_cycles: [u64; 4],
    transitions: u64,
    /// The previous cycle's time [us] and state.
    last: Option<(u64, State)>,
    period_us: u64,
}

impl SafetyReport {
    /// An empty report for `gw`'s outputs.
    pub fn new(gw: &Gateway) -> SafetyReport {
        let (net, map) = (gw.network(), gw.map());
        let mut tx: Vec<TxRow> = Vec::new();
        let mut wheel = Vec::new();
        for &o in Output::ALL {
            let m = &net.messages[map.output(o).message];
            if tx.iter().any(|r| r.id == m.id && r.message == m.name) {
                continue;
            }
            tx.push(TxRow {
                message: m.name.clone(),
                id: m.id,
                ..TxRow::default()
            });
            wheel.push(TORQUE.iter().position(|&t| t == o));
        }
        SafetyReport {
            tx,
            wheel,
            guard: [(0, 0); 5],
            state_us: [0; 4],
            state_cycles: [0; 4],
            transitions: 0,
            last: None,
            period_us: gw.period_us(),
        }
    }

    /// One cycle at `t_us` [us]: its report and the frames it sent.
    pub fn on_cycle(&mut self, t_us: u64, r: &CycleReport, sent: &TxFrames) {
        let active = r.state == State::Active;
        for (row, wheel) in self.tx.iter_mut().zip(&self.wheel) {
            let n = sent
                .as_slice()
                .iter()
                .filter(|f| f.raw_id() == row.id)
                .count() as u64;
            row.sent += n;
            if n == 0 {
                row.blocked += 1;
                row.blocked_active += u64::from(active);
            }
            if wheel.is_some_and(|w| r.guard_limited & (1 << w) != 0) {
                row.limited += 1;
                row.limited_active += u64::from(active);
            }
        }
        for (count, (bit, _)) in self.guard.iter_mut().zip(GUARD_KINDS) {
            if r.guard_violations & bit != 0 {
                count.0 += 1;
                count.1 += u64::from(active);
            }
        }
        if let Some((t0, s0)) = self.last {
            self.state_us[s0 as usize] += t_us.saturating_sub(t0);
            self.transitions += u64::from(s0 != r.state);
        }
        self.state_cycles[r.state as usize] += 1;
        self.last = Some((t_us, r.state));
    }

    /// The report, with the receive side from the gateway's counters.
    pub fn finish(&self, log: &str, c: &Counters) -> Report {
        let mut state_us = self.state_us;
        if let Some((_, s)) = self.last {
            state_us[s as usize] += self.period_us;
        }
        let rx = c
            .messages
            .iter()
            .map(|m| RxRow {
                message: m.name.clone(),
                id: m.id,
                received: m.accepted + m.length + m.checksum + m.undecodable + m.counter_repeat,
                accepted: m.accepted,
                refused_length: m.length,
                refused_checksum: m.checksum,
                refused_undecodable: m.undecodable,
                refused_repeated_counter: m.counter_repeat,
                counter_jumps: m.counter_jump,
                went_stale: m.stale,
                range_cycles: m.range,
                implausible_cycles: m.implausible,
            })
            .collect();
        Report {
            log: log.to_string(),
            cycles: self.state_cycles.iter().sum(),
            rx,
            rx_other: RxOther {
                unknown_id: c.unknown_id,
                unsubscribed: c.unsubscribed,
                on_our_ids: c.tx_conflict,
                error_frames: c.error_frames,
                remote_frames: c.remote_frames,
            },
            tx: self.tx.clone(),
            guard: GUARD_KINDS
                .iter()
                .zip(self.guard)
                .map(|(&(_, kind), (cycles, active))| GuardRow {
                    kind,
                    cycles,
                    active,
                })
                .collect(),
            states: State::ALL
                .iter()
                .map(|&s| StateRow {
                    state: s.name(),
                    time_s: state_us[s as usize] as f64 * 1e-6,
                    cycles: self.state_cycles[s as usize],
                })
                .collect(),
            transitions: self.transitions,
        }
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "safety report: {} ({} cycles)", self.log, self.cycles)?;
        self.fmt_rx(f)?;
        self.fmt_tx(f)?;
        let states: Vec<String> = self
            .states
            .iter()
            .map(|s| format!("{} {:.3} s ({} cycles)", s.state, s.time_s, s.cycles))
            .collect();
        writeln!(
            f,
            "states: {}; {} transitions",
            states.join(", "),
            self.transitions
        )
    }
}

impl Report {
    /// The receive table: frames per message, refused per reason, and the other frames.
    fn fmt_rx(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "receive: frames per message, refused per reason")?;
        writeln!(
            f,
            "  {:<18} {:>5} {:>9} {:>9} | {:>7} {:>9} {:>11} {:>8} | {:>6} {:>6} {:>6} {:>11}",
            "message",
            "id",
            "received",
            "accepted",
            "length",
            "checksum",
            "undecodable",
            "repeated",
            "jumps",
            "stale",
            "range",
            "implausible"
        )?;
        for r in &self.rx {
            writeln!(
                f,
                "  {:<18} 0x{:03X} {:>9} {:>9} | {:>7} {:>9} {:>11} {:>8} | {:>6} {:>6} {:>6} {:>11}",
                r.message,
                r.id,
                r.received,
                r.accepted,
                r.refused_length,
                r.refused_checksum,
                r.refused_undecodable,
                r.refused_repeated_counter,
                r.counter_jumps,
                r.went_stale,
                r.range_cycles,
                r.implausible_cycles
            )?;
        }
        let o = &self.rx_other;
        writeln!(
            f,
            "  other frames: {} unknown identifier, {} unused message, {} on our identifiers \
             (another sender), {} error, {} remote",
            o.unknown_id, o.unsubscribed, o.on_our_ids, o.error_frames, o.remote_frames
        )
    }

    /// The transmit table: frames per output, limited or blocked, and the guard's rules.
    fn fmt_tx(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "transmit: frames per output, limited or blocked by the guard (of them while ACTIVE)"
        )?;
        writeln!(
            f,
            "  {:<20} {:>5} {:>7} {:>16} {:>16}",
            "message", "id", "sent", "limited (ACTIVE)", "blocked (ACTIVE)"
        )?;
        for r in &self.tx {
            writeln!(
                f,
                "  {:<20} 0x{:03X} {:>7} {:>16} {:>16}",
                r.message,
                r.id,
                r.sent,
                format!("{} ({})", r.limited, r.limited_active),
                format!("{} ({})", r.blocked, r.blocked_active)
            )?;
        }
        let kinds: Vec<String> = self
            .guard
            .iter()
            .map(|g| format!("{} {} ({})", g.kind, g.cycles, g.active))
            .collect();
        writeln!(
            f,
            "  guard interventions, cycles (ACTIVE): {}",
            kinds.join(", ")
        )
    }
}
