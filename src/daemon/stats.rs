//! Cycle statistics of the daemon: compute time and wake-up jitter as histograms
//! ([`Histogram`]), missed deadlines, overruns, the age of the newest input.

use std::fmt;

use crate::rt::{Histogram, Percentiles};

/// What the cycle thread measures.
#[derive(Clone, Debug, Default)]
pub struct CycleStats {
    /// [us] from the wake-up to the last frame handed to the kernel.
    pub compute: Histogram,
    /// [us] wake-up time minus deadline (for a data-triggered cycle: minus the receive time
    /// of the frame that completed the sensor set).
    pub jitter: Histogram,
    /// Cycles run.
    pub cycles: u64,
    /// Of them, cycles the completed sensor set triggered (`[gateway] trigger = "data"`);
    /// the others ran on the deadline.
    pub data_triggered: u64,
    /// Deadline cycles the data trigger could not run: the sensor set had all sent, spread
    /// over more than half a period (`gateway::CycleReport::set_spread_wide`).
    pub set_spread_wide: u64,
    /// Deadlines that passed without a cycle (the thread woke up a period or more late).
    pub missed: u64,
    /// Cycles whose frames left after the next deadline (lateness plus compute over a
    /// period).
    pub overruns: u64,
    /// [us] from the arrival of the newest input frame a cycle used to the moment its torque
    /// frames had left: the sampling delay (up to a period) plus wake-up lateness and compute.
    pub input_to_tx: Histogram,
    /// [us] the same, of the data-triggered cycles only (from the frame that completed the
    /// sensor set, or a later input, to the frames sent).
    pub input_to_tx_data: Histogram,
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

    /// Count a cycle the sensor set triggered, with its newest input's age [us].
    pub fn record_data_trigger(&mut self, input_age_us: Option<u64>) {
        self.data_triggered += 1;
        if let Some(us) = input_age_us {
            self.input_to_tx_data.record(us);
        }
    }

    /// Record the age [us] of the newest input at the moment the cycle's frames had left.
    pub fn record_input_age(&mut self, us: u64) {
        self.input_to_tx.record(us);
    }

    /// Forget everything (the `--stats` interval restarts).
    pub fn clear(&mut self) {
        self.input_to_tx.clear();
        self.input_to_tx_data.clear();
        self.compute.clear();
        self.jitter.clear();
        self.cycles = 0;
        self.data_triggered = 0;
        self.set_spread_wide = 0;
        self.missed = 0;
        self.overruns = 0;
    }

    /// The figures of the summary.
    pub fn summary(&self) -> StatsSummary {
        StatsSummary {
            cycles: self.cycles,
            data_triggered: self.data_triggered,
            set_spread_wide: self.set_spread_wide,
            missed: self.missed,
            overruns: self.overruns,
            compute: Percentiles::from(&self.compute),
            jitter: Percentiles::from(&self.jitter),
            input_to_tx: Percentiles::from(&self.input_to_tx),
            input_to_tx_data: Percentiles::from(&self.input_to_tx_data),
        }
    }
}

/// A printable summary of [`CycleStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct StatsSummary {
    pub cycles: u64,
    /// Cycles the sensor set triggered (the rest: the deadline).
    pub data_triggered: u64,
    /// Deadline cycles whose sensor set had sent but spread over more than half a period.
    pub set_spread_wide: u64,
    pub missed: u64,
    pub overruns: u64,
    pub compute: Percentiles,
    pub jitter: Percentiles,
    pub input_to_tx: Percentiles,
    /// Of the data-triggered cycles only.
    pub input_to_tx_data: Percentiles,
}

impl fmt::Display for StatsSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cycles {} ({} data-triggered), missed deadlines {}, overruns {}; compute {}; \
             wake-up jitter {}; newest input to torque frames sent {}",
            self.cycles,
            self.data_triggered,
            self.missed,
            self.overruns,
            self.compute,
            self.jitter,
            self.input_to_tx
        )?;
        if self.data_triggered > 0 {
            write!(f, " (data-triggered cycles {})", self.input_to_tx_data)?;
        }
        if self.set_spread_wide > 0 {
            write!(
                f,
                "; in {} deadline cycles the sensor set had sent but spread over more than \
                 half a period (the data trigger cannot complete it)",
                self.set_spread_wide
            )?;
        }
        Ok(())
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
        s.record_data_trigger(Some(70));
        let m = s.summary();
        assert_eq!((m.cycles, m.missed, m.overruns), (3, 2, 2));
        assert_eq!(m.data_triggered, 1);
        assert_eq!(m.input_to_tx_data.max_us, 70);
        assert_eq!(m.jitter.max_us, 12_000);
        let text = m.to_string();
        assert!(text.contains("missed deadlines 2"), "{text}");
        assert!(text.contains("(1 data-triggered)"), "{text}");
        assert!(!text.contains("spread"), "{text}");
        s.set_spread_wide = 3;
        let text = s.summary().to_string();
        assert!(
            text.contains("in 3 deadline cycles the sensor set"),
            "{text}"
        );
    }
}
