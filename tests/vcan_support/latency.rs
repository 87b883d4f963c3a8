//! Input-to-torque latency on the bus: for each cycle, from the newest input frame the cycle
//! used to its torque frames on the bus.
//!
//! Which frames a cycle used comes from the daemon's `--record` (the frames fed to the core
//! before a cycle, then the frames that cycle sent); when they were on the bus comes from a
//! third node's capture (`candump -L`, kernel receive timestamps): a frame of the record is
//! found in the capture by its identifier and payload, nearest in time. Both ends of every
//! interval are then taken by the same clock at the same listener, independent of the
//! daemon's own statistics (which report the same interval as `input_to_tx`).
//!
//! On the fixed 5 ms deadline the figure is mostly the wait for the next deadline
//! ([`assert_fixed_deadline`]); data-triggered it is the cycle's compute and send time
//! ([`assert_data_triggered`]).

use std::collections::HashMap;

use tvgw::can::candump::Record;
use tvgw::can::Network;

use super::timing::{DaemonTiming, Percentiles, JITTER_MAX_US, PERIOD_US};

/// [us] per cycle that used at least one input frame.
#[derive(Clone, Debug, Default)]
pub struct Latency {
    /// Newest input used to the cycle's first torque frame on the bus.
    pub to_first: Vec<u64>,
    /// Newest input used to the cycle's last torque frame on the bus (all four have left).
    pub to_last: Vec<u64>,
    /// Newest 5 ms sensor frame used (wheel speeds, steering, IMU) to the last torque frame.
    pub sensor_to_last: Vec<u64>,
}

/// Frames of a capture by identifier and payload, each with its times.
struct Index {
    by_key: HashMap<(u32, Vec<u8>), Vec<u64>>,
}

impl Index {
    fn new(capture: &[Record]) -> Index {
        let mut by_key: HashMap<(u32, Vec<u8>), Vec<u64>> = HashMap::new();
        for r in capture.iter().filter(|r| !r.frame.is_error()) {
            by_key
                .entry((r.frame.raw_id(), r.frame.data().to_vec()))
                .or_default()
                .push(r.t_us);
        }
        Index { by_key }
    }

    /// [us] bus time of the capture's copy of `r` nearest to `r`'s own time.
    fn bus_time(&self, r: &Record) -> Option<u64> {
        let times = self
            .by_key
            .get(&(r.frame.raw_id(), r.frame.data().to_vec()))?;
        times.iter().copied().min_by_key(|&t| t.abs_diff(r.t_us))
    }
}

/// The latency of every cycle of `record` (the daemon's `--record` of a run) whose frames are
/// in `capture` (a `candump -L` of the same bus).
pub fn measure(net: &Network, record: &[Record], capture: &[Record]) -> Latency {
    let index = Index::new(capture);
    let sender_of = |r: &Record| {
        net.message_index(r.frame.raw_id(), r.frame.is_extended())
            .map(|i| &net.messages[i])
    };
    let is_torque =
        |r: &Record| sender_of(r).is_some_and(|m| m.name.starts_with("MOTOR_TORQUE_REQ"));
    let is_sensor = |r: &Record| {
        sender_of(r).is_some_and(|m| matches!(m.name.as_str(), "WHEEL_SPEEDS" | "STEERING" | "IMU"))
    };
    let is_ours = |r: &Record| sender_of(r).is_some_and(|m| m.sender == "TVGW");
    let mut out = Latency::default();
    let mut newest: Option<&Record> = None;
    let mut newest_sensor: Option<&Record> = None;
    let mut i = 0;
    while i < record.len() {
        let r = &record[i];
        // The stop marker is on a pseudo-interface and is no frame of the bus.
        if r.iface.starts_with("tvgw-") {
            i += 1;
            continue;
        }
        if !is_ours(r) {
            newest = Some(r);
            if is_sensor(r) {
                newest_sensor = Some(r);
            }
            i += 1;
            continue;
        }
        // A cycle: the run of our frames at one time.
        let end = record[i..]
            .iter()
            .position(|x| !is_ours(x) || x.t_us != r.t_us)
            .map_or(record.len(), |p| i + p);
        let torque: Vec<u64> = record[i..end]
            .iter()
            .filter(|x| is_torque(x))
            .filter_map(|x| index.bus_time(x))
            .collect();
        if let (Some(input), Some(&first), Some(&last)) = (
            newest.and_then(|n| index.bus_time(n)),
            torque.first(),
            torque.last(),
        ) {
            out.to_first.push(first.saturating_sub(input));
            out.to_last.push(last.saturating_sub(input));
            if let Some(s) = newest_sensor.and_then(|n| index.bus_time(n)) {
                out.sensor_to_last.push(last.saturating_sub(s));
            }
        }
        newest = None;
        newest_sensor = None;
        i = end;
    }
    out
}

impl Latency {
    /// One line of figures.
    pub fn summary(&self) -> String {
        format!(
            "{} cycles; newest input to first torque frame {}, to last torque frame {}; \
             newest 5 ms sensor frame to last torque frame {}",
            self.to_last.len(),
            Percentiles::of(&self.to_first),
            Percentiles::of(&self.to_last),
            Percentiles::of(&self.sensor_to_last)
        )
    }
}

/// Today's cycle runs on a fixed deadline: a frame is used at the latest by the first cycle
/// after it arrived, so no interval exceeds one period plus the wake-up jitter and the cycle's
/// compute time (the receive path adds nothing when it keeps up). This is the bound a
/// data-triggered cycle is to shorten; it fails when frames wait in the receive path.
pub fn assert_fixed_deadline(test: &str, lat: &Latency, daemon: &DaemonTiming) {
    assert!(
        lat.to_last.len() >= 100,
        "{test}: only {} cycles with inputs found on the bus (the daemon ran {})",
        lat.to_last.len(),
        daemon.cycles
    );
    let bound = PERIOD_US + JITTER_MAX_US + daemon.compute.max;
    let worst = Percentiles::of(&lat.to_last).max;
    assert!(
        worst <= bound,
        "{test}: an input waited {worst} us for its torque frames (bound {bound} us)"
    );
}

/// [us] the data-triggered cycle's bound: newest 5 ms sensor frame to the last torque frame on
/// the bus, at p99 (issue target, in virtual time).
pub const DATA_TRIGGERED_P99_US: u64 = 1000;

/// A data-triggered run: most cycles with inputs ran on their sensor set (the daemon's
/// `data_triggered` count), and the newest sensor frame reached the torque frames on the bus
/// within [`DATA_TRIGGERED_P99_US`] at p99.
pub fn assert_data_triggered(test: &str, lat: &Latency, summary: &serde_json::Value) {
    let stats = &summary["stats"];
    let data = stats["data_triggered"].as_u64().unwrap_or(0);
    let n = lat.sensor_to_last.len() as u64;
    assert!(
        n >= 100,
        "{test}: only {n} cycles with sensor frames on the bus"
    );
    assert!(
        data * 100 >= n * 95,
        "{test}: {data} data-triggered cycles of {n} with sensor frames ({stats})"
    );
    let p = Percentiles::of(&lat.sensor_to_last);
    assert!(
        p.p99 <= DATA_TRIGGERED_P99_US,
        "{test}: newest sensor frame to torque frames p99 {} us (limit {DATA_TRIGGERED_P99_US} us): {}",
        p.p99,
        lat.summary()
    );
}
