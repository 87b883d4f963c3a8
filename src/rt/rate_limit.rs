//! Log at most once per interval: a stream of the same warning (a failing interface, a
//! flood of error frames) becomes one line per second that says how many it held back.

use std::time::Duration;

/// Allows one log line per interval and counts what it held back.
#[derive(Debug)]
pub struct RateLimit {
    every_us: u64,
    last_us: Option<u64>,
    held: u64,
}

impl RateLimit {
    /// At most one line per `every`.
    pub fn new(every: Duration) -> RateLimit {
        RateLimit {
            every_us: u64::try_from(every.as_micros()).unwrap_or(u64::MAX),
            last_us: None,
            held: 0,
        }
    }

    /// At `now_us` [us]: `Some(number held back since the last line)` when a line may be
    /// logged, else `None` (and one more is held back).
    pub fn allow(&mut self, now_us: u64) -> Option<u64> {
        match self.last_us {
            Some(t) if now_us < t.saturating_add(self.every_us) => {
                self.held += 1;
                None
            }
            _ => {
                self.last_us = Some(now_us);
                Some(std::mem::take(&mut self.held))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_what_it_holds_back() {
        let mut r = RateLimit::new(Duration::from_secs(1));
        assert_eq!(r.allow(0), Some(0));
        assert_eq!(r.allow(10), None);
        assert_eq!(r.allow(999_999), None);
        assert_eq!(r.allow(1_000_000), Some(2));
    }
}
