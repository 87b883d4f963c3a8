//! Cycle statistics of the daemon: compute time and wake-up jitter as histograms
//! ([`Histogram`]), missed deadlines, overruns, the age of the newest input.

use std::fmt;

use crate::rt::{Histogram, Percentiles};

/// What the cycle thread measures.
#[derive(Clone, Debug, Default)]
pub struct CycleStats {
    /// [us] from the wake-up to the last frame handed to the kernel.
    pub compute: Histogram,
    /// [us] wake-up time minus deadline.
    pub jitter: Histogram,
    /// Cycles run.
    pub cycles: u64,
    /// Deadlines that passed without a cycle (the thread woke up a period or more late).
    pub missed: u64,
    /// Cycles whose frames left after the next deadline (lateness plus compute over a
    /// period).
    pub overruns: u64,
    /// [us] from the arrival of the newest input frame a cycle used to the moment its torque
    /// frames had left: the sampling delay (up to a period) plus wake-up lateness and compute.
    pub input_to_tx: Histogram,
}

impl CycleStats {
    /// Record one cycle.
    pub fn record(&mut self, lateness_us: u64, compute_us: u64, skipped: u64, period_us: u64) {
        self.cycles += 1;
        self.jitter.record(lateness_us);
        self.compute.record(compute_us);
        self.missed += skipped;
        if lateness_us + compute_us >= period_us {
            self.overruns += 1;
        }
    }

    /// Record the age [us] of the newest input at the moment the cycle's frames had left.
    pub fn record_input_age(&mut self, us: u64) {
        self.input_to_tx.record(us);
    }

    /// Forget everything (the `--stats` interval restarts).
    pub fn clear(&mut self) {
        self.input_to_tx.clear();
        self.compute.clear();
        self.jitter.clear();
        self.cycles = 0;
        self.missed = 0;
        self.overruns = 0;
    }

    /// The figures of the summary.
    pub fn summary(&self) -> StatsSummary {
        StatsSummary {
            cycles: self.cycles,
            missed: self.missed,
            overruns: self.overruns,
            compute: Percentiles::from(&self.compute),
            jitter: Percentiles::from(&self.jitter),
            input_to_tx: Percentiles::from(&self.input_to_tx),
        }
    }
}

/// A printable summary of [`CycleStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StatsSummary {
    pub cycles: u64,
    pub missed: u64,
    pub overruns: u64,
    pub compute: Percentiles,
    pub jitter: Percentiles,
    pub input_to_tx: Percentiles,
}

impl fmt::Display for StatsSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cycles {}, missed deadlines {}, overruns {}; compute {}; wake-up jitter {}; \
             newest input to torque frames sent {}",
            self.cycles, self.missed, self.overruns, self.compute, self.jitter, self.input_to_tx
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missed_deadlines_and_overruns_are_counted() {
        let mut s = CycleStats::default();
        s.record(50, 100, 0, 5000);
        s.record(4000, 1500, 0, 5000); // frames left after the next deadline
        s.record(12_000, 100, 2, 5000); // two deadlines passed without a cycle
        let m = s.summary();
        assert_eq!((m.cycles, m.missed, m.overruns), (3, 2, 2));
        assert_eq!(m.jitter.max_us, 12_000);
        let text = m.to_string();
        assert!(text.contains("missed deadlines 2"), "{text}");
    }
}
