//! Latency histograms: compute time, wake-up jitter, delays, in microseconds.
//!
//! A histogram of 1 us bins (up to [`Histogram::RANGE_US`], beyond that one overflow bin and
//! the exact maximum) holds any run length in fixed memory, and recording a sample is an
//! index increment: nothing allocates per cycle. Percentiles are the upper edge of the bin in
//! which the cumulative count crosses the rank, so they are exact to 1 us.

use std::fmt;

/// Latency histogram in microseconds.
#[derive(Clone)]
pub struct Histogram {
    bins: Box<[u32]>,
    count: u64,
    overflow: u64,
    max_us: u64,
    sum_us: u64,
}

impl fmt::Debug for Histogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Histogram")
            .field("count", &self.count)
            .field("p50_us", &self.percentile_us(50.0))
            .field("p99_us", &self.percentile_us(99.0))
            .field("max_us", &self.max_us)
            .finish()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// [us] samples up to here land in 1 us bins.
    pub const RANGE_US: usize = 50_000;

    pub fn new() -> Histogram {
        Histogram {
            bins: vec![0; Self::RANGE_US].into_boxed_slice(),
            count: 0,
            overflow: 0,
            max_us: 0,
            sum_us: 0,
        }
    }

    /// Add one sample [us].
    pub fn record(&mut self, us: u64) {
        self.count += 1;
        self.sum_us = self.sum_us.saturating_add(us);
        self.max_us = self.max_us.max(us);
        match self.bins.get_mut(us as usize) {
            Some(b) => *b = b.saturating_add(1),
            None => self.overflow += 1,
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// [us] the largest sample.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    /// [us] the mean.
    pub fn mean_us(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_us as f64 / self.count as f64
        }
    }

    /// [us] the `p`-th percentile (0 < p <= 100), 0 without samples; in the overflow range it
    /// is the maximum.
    pub fn percentile_us(&self, p: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((p / 100.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (us, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return (us as u64).min(self.max_us);
            }
        }
        self.max_us
    }

    /// Forget every sample.
    pub fn clear(&mut self) {
        self.bins.fill(0);
        self.count = 0;
        self.overflow = 0;
        self.max_us = 0;
        self.sum_us = 0;
    }
}

/// p50, p99 and max of one histogram.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Percentiles {
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
}

impl From<&Histogram> for Percentiles {
    fn from(h: &Histogram) -> Self {
        Percentiles {
            p50_us: h.percentile_us(50.0),
            p99_us: h.percentile_us(99.0),
            max_us: h.max_us(),
        }
    }
}

impl fmt::Display for Percentiles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "p50 {} us, p99 {} us, max {} us",
            self.p50_us, self.p99_us, self.max_us
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = Histogram::new();
        for us in 1..=1000 {
            h.record(us);
        }
        assert_eq!(h.percentile_us(50.0), 500);
        assert_eq!(h.percentile_us(99.0), 990);
        assert_eq!(h.percentile_us(100.0), 1000);
        assert_eq!(h.max_us(), 1000);
        assert!((h.mean_us() - 500.5).abs() < 1e-9);
    }

    #[test]
    fn outliers_beyond_the_range_are_kept_as_the_maximum() {
        let mut h = Histogram::new();
        for _ in 0..99 {
            h.record(10);
        }
        h.record(200_000);
        assert_eq!(h.percentile_us(50.0), 10);
        assert_eq!(h.percentile_us(99.0), 10);
        assert_eq!(h.percentile_us(99.9), 200_000);
        assert_eq!(h.max_us(), 200_000);
        h.clear();
        assert_eq!((h.count(), h.percentile_us(50.0)), (0, 0));
    }
}
