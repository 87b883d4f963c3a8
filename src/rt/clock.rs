//! The timebase of the real-time shells (the daemon, the real-time vehicle's receive loop).
//!
//! Cycles are scheduled on `CLOCK_MONOTONIC`, which never jumps. Logs (candump) and people
//! want wall-clock times. The timebase reads the monotonic clock and the wall clock once at
//! start and from then on counts monotonic time from that wall-clock anchor, in whole
//! microseconds: [`Timebase::now_us`]. That one number is what the gateway gets,
//! what `--record` writes, and so what `tvgw replay` reads back: replay sees exactly the
//! times the daemon used.
//!
//! Kernel receive timestamps (`SO_TIMESTAMPNS`) are wall-clock times. [`Timebase::from_wall`]
//! carries one into the timebase through the current offset between the two clocks, so a
//! wall-clock step (NTP, an operator) moves no frame in the daemon's time.

use std::time::{SystemTime, UNIX_EPOCH};

/// [us] a `libc::timespec` as microseconds (negative values clamp to zero).
fn timespec_us(ts: &libc::timespec) -> u64 {
    let us = i128::from(ts.tv_sec) * 1_000_000 + i128::from(ts.tv_nsec) / 1000;
    u64::try_from(us.max(0)).unwrap_or(u64::MAX)
}

/// [ns] the monotonic clock.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    let ns = i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec);
    u64::try_from(ns.max(0)).unwrap_or(u64::MAX)
}

/// [us] since the Unix epoch, of a wall-clock time (0 for times before the epoch).
pub fn wall_us(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

/// Monotonic time counted from a wall-clock anchor.
#[derive(Clone, Copy, Debug)]
pub struct Timebase {
    /// [ns] monotonic clock at the anchor.
    anchor_mono_ns: u64,
    /// [us] wall clock (since the epoch) at the anchor.
    anchor_wall_us: u64,
}

impl Timebase {
    /// Anchor now.
    pub fn start() -> Timebase {
        let mut real = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        let mono = monotonic_ns();
        // SAFETY: as in `monotonic_ns`.
        unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut real) };
        Timebase {
            anchor_mono_ns: mono,
            anchor_wall_us: timespec_us(&real),
        }
    }

    /// An anchor given explicitly (tests).
    pub fn with_anchor(anchor_mono_ns: u64, anchor_wall_us: u64) -> Timebase {
        Timebase {
            anchor_mono_ns,
            anchor_wall_us,
        }
    }

    /// [us] a monotonic reading in the timebase.
    pub fn at_mono_ns(&self, mono_ns: u64) -> u64 {
        let since = mono_ns.saturating_sub(self.anchor_mono_ns) / 1000;
        self.anchor_wall_us.saturating_add(since)
    }

    /// [ns] the monotonic reading of a time [us] in the timebase (the inverse of
    /// [`Timebase::at_mono_ns`]); the anchor for a time before it.
    pub fn mono_ns_at(&self, us: u64) -> u64 {
        let since_us = us.saturating_sub(self.anchor_wall_us);
        self.anchor_mono_ns
            .saturating_add(since_us.saturating_mul(1000))
    }

    /// [us] now.
    pub fn now_us(&self) -> u64 {
        self.at_mono_ns(monotonic_ns())
    }

    /// [us] a wall-clock time (a kernel receive timestamp) in the timebase, given the wall
    /// clock and the timebase read together just now. Never later than `now_us`: a frame
    /// cannot have arrived in the future.
    pub fn from_wall(&self, t: SystemTime, wall_now_us: u64, now_us: u64) -> u64 {
        let age_us = wall_now_us.saturating_sub(wall_us(t));
        now_us.saturating_sub(age_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn counts_monotonic_time_from_the_anchor() {
        let tb = Timebase::with_anchor(5_000_000_000, 1_700_000_000_000_000);
        assert_eq!(tb.at_mono_ns(5_000_000_000), 1_700_000_000_000_000);
        assert_eq!(tb.at_mono_ns(5_012_345_678), 1_700_000_000_012_345);
        assert_eq!(tb.at_mono_ns(1), 1_700_000_000_000_000, "before the anchor");
        assert_eq!(tb.mono_ns_at(1_700_000_000_012_345), 5_012_345_000);
        assert_eq!(tb.mono_ns_at(0), 5_000_000_000, "before the anchor");
    }

    #[test]
    fn receive_timestamps_keep_their_age_across_a_wall_clock_step() {
        let tb = Timebase::with_anchor(0, 1_000_000);
        let now = 2_000_000;
        // The wall clock was stepped one hour ahead; a frame received 1.5 ms ago carries a
        // stepped timestamp and lands 1.5 ms before now all the same.
        let wall_now = now + 3_600_000_000;
        let rx = UNIX_EPOCH + Duration::from_micros(wall_now - 1500);
        assert_eq!(tb.from_wall(rx, wall_now, now), now - 1500);
        let future = UNIX_EPOCH + Duration::from_micros(wall_now + 10);
        assert_eq!(tb.from_wall(future, wall_now, now), now);
    }

    #[test]
    fn now_advances() {
        let tb = Timebase::start();
        let a = tb.now_us();
        std::thread::sleep(Duration::from_millis(2));
        let b = tb.now_us();
        assert!(b >= a + 2000, "{a} {b}");
        let wall = wall_us(SystemTime::now());
        assert!(a.abs_diff(wall) < 1_000_000, "anchored to the wall clock");
    }
}
