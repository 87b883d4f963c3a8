//! When a cycle runs: as soon as the period's sensor set is complete (data-triggered), or at
//! the deadline that bounds it.
//!
//! With a fixed 5 ms deadline a sensor frame waits for the next deadline before the
//! controller sees it: on average half a period, up to a whole one, of pure transport delay
//! in the yaw loop. PX4's rate controller removes that wait by running on each new gyro
//! sample. We run the cycle when the **period's sensor set is complete**: every received
//! message whose cycle time is at most the control period (on tvgw's network `WHEEL_SPEEDS`,
//! `STEERING` and `IMU`) has a fresh accepted frame. Why the set and not the IMU frame alone:
//!
//! - the three messages come from three ECUs (brake, steering, IMU) with unrelated phases.
//!   Triggering on the IMU frame would feed the controller a wheel-speed or steering value
//!   up to one period old whenever that frame happens to come after the IMU's, and the
//!   cycle would be exactly as late for it as today. The reference yaw rate (Eq 18) is made
//!   from the steering angle and the speed, the error of Eq 17 from it and the IMU's yaw
//!   rate: all three are in the loop, with the same weight of delay;
//! - waiting for the last of the set makes every input of the cycle the newest of its
//!   period, and the newest frame's delay to the torque frames the cycle's compute time only;
//! - the set is derived from the DBC's cycle times, so another vehicle's network needs no
//!   code: a network whose fastest input is slower than the period has an empty set and
//!   runs on the deadline alone.
//!
//! **Complete** means: the newest frame of the set arrived after the last cycle, and the
//! set's latest frames all lie within half a period of one another ([`SPAN_FRACTION`]).
//! The second condition finds the end of the set's cluster of arrivals whatever the
//! cycles' phase: at the arrival of any other member, the members after it in the cluster
//! still hold the previous period's frames, more than half a period older, so only the last
//! frame of the cluster completes the set. (A simpler "every member has a frame since the
//! last cycle" locks onto whichever member happens to complete the first set: with the
//! simulated bus's 0/1/2 ms phases and a first cycle at 0 it completes at the wheel speeds'
//! frame, with the steering and IMU frames 4 and 3 ms old, no better than the deadline.)
//! Sensors whose phases spread over more than half a period never complete a set: the
//! deadline runs every cycle, as today. That is not silent: a deadline cycle in `data` mode
//! whose members all sent since the last cycle, spread wider than that, is reported
//! ([`Schedule::spread_too_wide`], the `set_spread_wide` counter, the daemon's statistics),
//! and where the phases are known before the start (the simulator), [`phase_spread_us`]
//! says so at once.
//!
//! The bounds, in control periods P:
//!
//! - **Fallback deadline.** After a data-triggered cycle at t the next deadline is
//!   t + 1.25 P ([`SLACK_FRACTION`]): a sensor frame late by less than a quarter period still
//!   triggers, a missing or late sensor lets the deadline run the cycle, as it does today, and
//!   no gap between two cycles exceeds 1.25 P. After a deadline cycle the deadlines follow on
//!   the grid of that deadline (D + P, D + 2P, ...), exactly today's fixed-period loop: a
//!   sensor that stays away gives today's timing, cycle for cycle.
//! - **Shortest gap.** A data-triggered cycle runs no sooner than 0.5 P after the last cycle
//!   ([`MIN_GAP_FRACTION`]); a set completed sooner waits until then. Sensors sending at
//!   twice their DBC rate (a fault, or another vehicle's faster sensors) therefore cannot
//!   more than double the torque frames' rate, and the first data-triggered cycle after a
//!   deadline cycle is never a near-duplicate of it (the estimator differentiates wheel
//!   speeds over the cycle's dt).
//!
//! `TVGW_STATUS` has no spare bit (its 64 bits are all assigned), so the trigger of each
//! cycle is reported in the [`CycleReport`](super::CycleReport), in the counters
//! (`data_triggered`) and the daemon's statistics, not on the bus.
//!
//! Pure: time comes in as whole microseconds, the set's state as its frames' receive times.
//! Allocation-free after construction.

/// [P] the fallback deadline after a data-triggered cycle, past one period.
pub const SLACK_FRACTION: f64 = 0.25;
/// [P] the shortest gap from any cycle to a data-triggered one.
pub const MIN_GAP_FRACTION: f64 = 0.5;
/// [P] the widest spread of the set's latest frames that still makes a complete set.
pub const SPAN_FRACTION: f64 = 0.5;

/// [us] how far `phases_us` (each modulo `period_us`) spread on the circle of one period:
/// the shortest arc that holds them all (0 for none or one).
pub fn phase_spread_us(phases_us: &[u64], period_us: u64) -> u64 {
    let p = period_us.max(1);
    let mut ph: Vec<u64> = phases_us.iter().map(|t| t % p).collect();
    ph.sort_unstable();
    let (Some(&first), Some(&last)) = (ph.first(), ph.last()) else {
        return 0;
    };
    let widest_gap = ph
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(first + p - last, u64::max);
    p - widest_gap
}

/// Whether sensors at `phases_us` can complete a set of a `period_us` schedule: their spread
/// at most [`SPAN_FRACTION`] of a period.
pub fn phases_complete_a_set(phases_us: &[u64], period_us: u64) -> bool {
    phase_spread_us(phases_us, period_us) <= (period_us as f64 * SPAN_FRACTION).round() as u64
}

/// What makes a cycle run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TriggerMode {
    /// Every period at a fixed deadline (the classic loop).
    #[default]
    Deadline,
    /// As soon as the period's sensor set is complete, the deadline as the fallback.
    Data,
}

impl TriggerMode {
    /// The name used in configuration and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TriggerMode::Deadline => "deadline",
            TriggerMode::Data => "data",
        }
    }
}

/// What made one cycle run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Trigger {
    /// The deadline: the sensor set was not complete (or the mode is `deadline`).
    #[default]
    Deadline,
    /// The period's sensor set became complete.
    Data,
}

impl Trigger {
    /// Its name in statistics.
    pub fn name(self) -> &'static str {
        match self {
            Trigger::Deadline => "deadline",
            Trigger::Data => "data",
        }
    }
}

/// [us] receive times of the sensor set's latest accepted frames: the oldest and the newest
/// of them; `None` while a member has none.
pub type SetTimes = Option<(u64, u64)>;

/// The cycle schedule. See the module documentation.
#[derive(Clone, Debug)]
pub struct Schedule {
    mode: TriggerMode,
    period_us: u64,
    slack_us: u64,
    min_gap_us: u64,
    span_us: u64,
    /// Receive-store slots of the period's sensor set.
    set: Vec<usize>,
    last_cycle_us: Option<u64>,
    next_deadline_us: Option<u64>,
}

impl Schedule {
    /// A schedule of `period_us` whose sensor set is every slot with a cycle time of at
    /// most the period (`slot_periods_us` in slot order).
    pub fn new(period_us: u64, slot_periods_us: impl Iterator<Item = u64>) -> Schedule {
        let set: Vec<usize> = slot_periods_us
            .enumerate()
            .filter(|&(_, p)| p <= period_us)
            .map(|(s, _)| s)
            .collect();
        let frac = |f: f64| (period_us as f64 * f).round() as u64;
        Schedule {
            mode: TriggerMode::Deadline,
            period_us,
            slack_us: frac(SLACK_FRACTION),
            min_gap_us: frac(MIN_GAP_FRACTION),
            span_us: frac(SPAN_FRACTION),
            set,
            last_cycle_us: None,
            next_deadline_us: None,
        }
    }

    /// Choose the trigger mode.
    pub fn set_mode(&mut self, mode: TriggerMode) {
        self.mode = mode;
    }

    /// The trigger mode.
    pub fn mode(&self) -> TriggerMode {
        self.mode
    }

    /// Receive-store slots of the period's sensor set.
    pub fn sensor_set(&self) -> &[usize] {
        &self.set
    }

    /// Whether the set is complete: its newest frame came after the last cycle and its
    /// latest frames lie within [`SPAN_FRACTION`] of a period (false for an empty set).
    pub fn set_complete(&self, set: SetTimes) -> bool {
        let Some((oldest, newest)) = set else {
            return false;
        };
        !self.set.is_empty()
            && newest - oldest.min(newest) <= self.span_us
            && self.last_cycle_us.map_or(true, |t| newest > t)
    }

    /// Whether a cycle about to run by `trigger` is one the data trigger should have run and
    /// could not: `data` mode, the deadline, every member of the set sent since the last
    /// cycle, but their frames spread over more than [`SPAN_FRACTION`] of a period.
    pub fn spread_too_wide(&self, trigger: Trigger, set: SetTimes) -> bool {
        let Some((oldest, newest)) = set else {
            return false;
        };
        self.mode == TriggerMode::Data
            && trigger == Trigger::Deadline
            && !self.set.is_empty()
            && newest.saturating_sub(oldest) > self.span_us
            && self.last_cycle_us.is_some_and(|t| oldest > t)
    }

    /// [us] the next deadline; the first is the first time asked (the first cycle runs at
    /// once, as in the offline loop).
    pub fn next_deadline_us(&mut self, now_us: u64) -> u64 {
        *self.next_deadline_us.get_or_insert(now_us)
    }

    /// [us] the earliest time a cycle becomes due if no other frame arrives: the deadline,
    /// or sooner the end of the shortest gap when the set is complete.
    pub fn wake_us(&mut self, now_us: u64, set: SetTimes) -> u64 {
        let deadline = self.next_deadline_us(now_us);
        if self.mode == TriggerMode::Data && self.set_complete(set) {
            let earliest = self
                .last_cycle_us
                .map_or(now_us, |t| t.saturating_add(self.min_gap_us));
            deadline.min(earliest.max(now_us))
        } else {
            deadline
        }
    }

    /// Whether a cycle is due at `now_us` [us], and by what. A complete set counts before
    /// a deadline reached at the same time, so that a set whose last frame falls on the
    /// deadline grid is not taken for a late one.
    pub fn due(&mut self, now_us: u64, set: SetTimes) -> Option<Trigger> {
        let gap_ok = self
            .last_cycle_us
            .map_or(true, |t| now_us >= t.saturating_add(self.min_gap_us));
        if self.mode == TriggerMode::Data && gap_ok && self.set_complete(set) {
            Some(Trigger::Data)
        } else {
            (now_us >= self.next_deadline_us(now_us)).then_some(Trigger::Deadline)
        }
    }

    /// A cycle ran at `now_us` [us] by `trigger`: the next deadline is set. Returns the
    /// deadlines that passed without a cycle (a deadline cycle that came a period or more
    /// late).
    pub fn ran(&mut self, trigger: Trigger, now_us: u64) -> u64 {
        self.last_cycle_us = Some(now_us);
        let p = self.period_us.max(1);
        let mut skipped = 0;
        let next = match trigger {
            Trigger::Data => now_us.saturating_add(p + self.slack_us),
            Trigger::Deadline => {
                let d = self.next_deadline_us.unwrap_or(now_us).saturating_add(p);
                if d <= now_us {
                    // Woken a period or more late: on to the first deadline after now.
                    skipped = (now_us - d) / p + 1;
                }
                d.saturating_add(skipped.saturating_mul(p))
            }
        };
        self.next_deadline_us = Some(next);
        skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 5000;

    /// Three 5 ms messages and a 20 ms one.
    fn schedule() -> Schedule {
        let mut s = Schedule::new(P, [5000, 5000, 5000, 20_000].into_iter());
        s.set_mode(TriggerMode::Data);
        s
    }

    /// The set's times from the latest frames of its three members.
    fn times(latest: [Option<u64>; 3]) -> SetTimes {
        let all: Option<Vec<u64>> = latest.into_iter().collect();
        all.map(|v| (*v.iter().min().unwrap(), *v.iter().max().unwrap()))
    }

    #[test]
    fn the_set_is_the_messages_as_fast_as_the_period() {
        assert_eq!(schedule().sensor_set(), &[0, 1, 2]);
        let none = Schedule::new(P, [10_000, 20_000].into_iter());
        assert!(none.sensor_set().is_empty());
        assert!(
            !none.set_complete(Some((0, 0))),
            "an empty set never completes"
        );
        assert!(!schedule().set_complete(times([Some(0), None, Some(0)])));
    }

    /// Members at phases 0, 1 and 2 ms: the set completes at the 2 ms frame of each period,
    /// whatever the phase of the first cycle; `first_us` is where the first cycle runs.
    fn lock_on(first_us: u64) -> Vec<(u64, Trigger)> {
        let mut s = schedule();
        let mut latest = [None; 3];
        let mut cycles = Vec::new();
        for t in (first_us..first_us + 20 * P).step_by(100) {
            if t % 1000 == 0 && t % P / 1000 < 3 {
                latest[(t % P / 1000) as usize] = Some(t);
            }
            if let Some(tr) = s.due(t, times(latest)) {
                s.ran(tr, t);
                cycles.push((t, tr));
            }
        }
        cycles
    }

    #[test]
    fn the_last_frame_of_the_cluster_triggers_whatever_the_first_cycles_phase() {
        for first in [0, 1000, 2000, 3000, 4700] {
            let c = lock_on(first);
            assert_eq!(c[0].0, first, "first cycle at once");
            // At most two cycles to lock on, then every cycle at the 2 ms frame, by data.
            let locked: Vec<_> = c.iter().skip(3).collect();
            assert!(
                locked
                    .iter()
                    .all(|&&(t, tr)| t % P == 2000 && tr == Trigger::Data),
                "first cycle at {first}: {c:?}"
            );
            assert!(locked.windows(2).all(|w| w[1].0 - w[0].0 == P));
        }
    }

    #[test]
    fn a_missing_sensor_falls_back_to_the_deadline_grid_as_today() {
        let mut s = schedule();
        s.ran(Trigger::Deadline, 0);
        assert_eq!(
            s.due(3000, times([Some(1000), Some(2000), Some(3000)])),
            Some(Trigger::Data)
        );
        s.ran(Trigger::Data, 3000);
        // Message 2 stops: its last frame ages, the set is never complete again; the
        // deadline 1.25 P after the data cycle bounds the gap, then the cycles run on that
        // deadline's grid.
        let quiet = |t: u64| times([Some(t - 2000), Some(t - 1000), Some(3000)]);
        assert_eq!(s.due(8000, quiet(8000)), None);
        assert_eq!(s.wake_us(8000, quiet(8000)), 3000 + P + P / 4);
        let d0 = 3000 + P + P / 4;
        assert_eq!(s.due(d0, quiet(d0)), Some(Trigger::Deadline));
        s.ran(Trigger::Deadline, d0);
        for k in 1..10 {
            let d = d0 + k * P;
            assert_eq!(s.wake_us(d - 100, quiet(d - 100)), d);
            assert_eq!(s.due(d - 1, quiet(d - 1)), None);
            assert_eq!(s.due(d, quiet(d)), Some(Trigger::Deadline));
            s.ran(Trigger::Deadline, d + 40); // woken 40 us late: the grid holds
        }
        assert_eq!(s.next_deadline_us(0), d0 + 10 * P);
    }

    #[test]
    fn no_cycle_twice_on_the_same_frames_and_at_most_one_per_half_period() {
        let mut s = schedule();
        s.ran(Trigger::Deadline, 0);
        // The set completes 0.3 ms after a deadline cycle: it runs at 0.5 P, as data.
        let set = times([Some(100), Some(200), Some(300)]);
        assert_eq!(s.due(300, set), None);
        assert_eq!(s.wake_us(300, set), P / 2);
        assert_eq!(s.due(P / 2, set), Some(Trigger::Data));
        s.ran(Trigger::Data, P / 2);
        assert_eq!(
            s.due(P / 2 + 1000, set),
            None,
            "the same frames: no second cycle"
        );
        assert_eq!(s.wake_us(P / 2 + 1000, set), P / 2 + P + P / 4);
        // Sensors at four times the rate: at most one cycle per half period.
        let mut cycles = 0;
        for k in 1..=40u64 {
            let t = P / 2 + k * P / 4;
            if let Some(tr) = s.due(t, times([Some(t - 20), Some(t - 10), Some(t)])) {
                s.ran(tr, t);
                cycles += 1;
            }
        }
        assert_eq!(cycles, 20, "40 sets in 10 ms: 20 cycles");
    }

    #[test]
    fn a_set_spread_over_more_than_half_a_period_is_seen_and_reported() {
        assert_eq!(phase_spread_us(&[0, 1000, 2000], P), 2000);
        assert_eq!(
            phase_spread_us(&[4500, 500], P),
            1000,
            "across the period's end"
        );
        assert_eq!(phase_spread_us(&[0, 3000, 6000], P), 3000, "0, 3 and 1 ms");
        assert_eq!(phase_spread_us(&[], P), 0);
        assert!(phases_complete_a_set(&[0, 1000, 2500], P));
        assert!(!phases_complete_a_set(&[0, 1000, 2600], P));
        // Members at 0, 1 and 3 ms of each period: the set never completes, every cycle runs
        // on the deadline and each one after the first is reported.
        let mut s = schedule();
        let mut latest = [None; 3];
        let (mut wide, mut cycles) = (0, 0);
        for t in (0..20 * P).step_by(500) {
            if let Some(k) = [0, 1000, 3000].iter().position(|&ph| t % P == ph) {
                latest[k] = Some(t);
            }
            if let Some(tr) = s.due(t, times(latest)) {
                assert_eq!(tr, Trigger::Deadline);
                wide += u64::from(s.spread_too_wide(tr, times(latest)));
                s.ran(tr, t);
                cycles += 1;
            }
        }
        assert_eq!((cycles, wide), (20, 19));
        // A quiet member is not a wide spread: its frame is older than the last cycle.
        assert!(!s.spread_too_wide(
            Trigger::Deadline,
            times([Some(0), Some(99_000), Some(99_500)])
        ));
        s.set_mode(TriggerMode::Deadline);
        assert!(
            !s.spread_too_wide(Trigger::Deadline, times(latest)),
            "deadline mode"
        );
    }

    #[test]
    fn deadline_mode_ignores_the_set_and_counts_missed_deadlines() {
        let mut s = schedule();
        s.set_mode(TriggerMode::Deadline);
        s.ran(Trigger::Deadline, 0);
        let set = times([Some(800), Some(900), Some(1000)]);
        assert_eq!(s.due(1000, set), None);
        assert_eq!(s.wake_us(1000, set), P);
        // Woken 2.2 periods late: two deadlines passed without a cycle.
        assert_eq!(s.ran(Trigger::Deadline, P + 2 * P + 1000), 2);
        assert_eq!(s.next_deadline_us(0), 4 * P);
        // A clock that jumps to the end of time: no overflow, no endless catch-up.
        s.ran(Trigger::Deadline, u64::MAX);
        assert_eq!(s.next_deadline_us(0), u64::MAX);
        s.set_mode(TriggerMode::Data);
        s.ran(Trigger::Data, u64::MAX);
        assert_eq!(s.due(u64::MAX, set), Some(Trigger::Deadline));
    }
}
