//! Absolute-deadline sleeps: the period of the daemon's cycle thread and of the simulated
//! vehicle's plant loop.
//!
//! The period is kept by sleeping to absolute deadlines on `CLOCK_MONOTONIC`
//! (`clock_nanosleep(TIMER_ABSTIME)`): deadline k is start + k * period whatever the previous
//! cycle cost, so lateness never accumulates, and a late wake-up does not shift the cycles
//! after it. tokio's timers have millisecond granularity and are no fit for a 5 ms loop.
use super::clock::monotonic_ns;

/// One wake-up of a [`DeadlineTimer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wakeup {
    /// [ns] the deadline this wake-up was for (monotonic clock).
    pub deadline_ns: u64,
    /// [ns] monotonic clock right after the wake-up.
    pub woke_ns: u64,
    /// Deadlines that had already passed before this one and were skipped (0 normally).
    pub skipped: u64,
}

impl Wakeup {
    /// [ns] how late the thread woke up.
    pub fn lateness_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.deadline_ns)
    }
}

/// Periodic wake-ups at absolute deadlines.
#[derive(Debug)]
pub struct DeadlineTimer {
    period_ns: u64,
    next_ns: u64,
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

impl DeadlineTimer {
    /// First deadline one period from now.
    pub fn new(period_ns: u64) -> DeadlineTimer {
        let period_ns = period_ns.max(1);
        DeadlineTimer {
            period_ns,
            next_ns: monotonic_ns() + period_ns,
        }
    }

    /// [ns] the period.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// [ns] the next deadline.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// Sleep until the next deadline and move on by one period. When the thread comes back so
    /// late that later deadlines have passed too, those are skipped (and counted in
    /// [`Wakeup::skipped`]): a burst of catch-up cycles would only send stale frames
    /// back to back.
    pub fn wait(&mut self) -> Wakeup {
        let deadline = self.next_ns;
        let ts = timespec(deadline);
        loop {
            // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
            // TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            // EINTR (a signal): sleep on to the same absolute deadline.
            if rc != libc::EINTR {
                break;
            }
        }
        let woke = monotonic_ns();
        let mut skipped = 0;
        self.next_ns = deadline + self.period_ns;
        while self.next_ns <= woke {
            self.next_ns += self.period_ns;
            skipped += 1;
        }
        Wakeup {
            deadline_ns: deadline,
            woke_ns: woke,
            skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_are_absolute_and_do_not_drift() {
        let period = 2_000_000;
        let mut t = DeadlineTimer::new(period);
        let first = t.next_deadline_ns();
        let mut last = Wakeup {
            deadline_ns: 0,
            woke_ns: 0,
            skipped: 0,
        };
        for k in 0..5u64 {
            last = t.wait();
            assert!(last.woke_ns >= last.deadline_ns, "woke before its deadline");
            if last.skipped == 0 {
                assert_eq!(last.deadline_ns % period, first % period, "cycle {k}");
            }
        }
        // However late each wake-up was, the schedule stays on the grid start + k * period.
        assert_eq!((t.next_deadline_ns() - first) % period, 0);
        assert!(last.deadline_ns >= first + 4 * period);
    }

    #[test]
    fn a_late_thread_skips_the_deadlines_it_missed() {
        let period = 1_000_000;
        let mut t = DeadlineTimer::new(period);
        std::thread::sleep(std::time::Duration::from_millis(5));
        let w = t.wait();
        assert!(w.skipped >= 3, "{w:?}");
        assert!(t.next_deadline_ns() > w.woke_ns);
    }
}
