//! Real-time plumbing of the cycle thread: absolute-deadline sleeps and the optional
//! SCHED_FIFO priority, CPU affinity and memory locking.
//!
//! The period is kept by sleeping to absolute deadlines on `CLOCK_MONOTONIC`
//! (`clock_nanosleep(TIMER_ABSTIME)`): deadline k is start + k * period whatever the previous
//! cycle cost, so lateness never accumulates, and a late wake-up does not shift the cycles
//! after it. tokio's timers have millisecond granularity and are no fit for a 5 ms loop.
//!
//! Privileges are asked for, not required: every setting that the kernel refuses becomes a
//! warning ([`apply`] returns them) and the daemon runs with normal scheduling.

use std::io;

use super::clock::monotonic_ns;
use super::GatewayParams;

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

/// What [`apply`] managed; the warnings say what it could not do and why.
#[derive(Debug, Default)]
pub struct RtReport {
    /// The SCHED_FIFO priority in force, if any.
    pub fifo_priority: Option<u8>,
    /// The CPUs the thread is pinned to, if any.
    pub cpus: Vec<usize>,
    /// mlockall succeeded.
    pub memory_locked: bool,
    /// What was asked for and refused.
    pub warnings: Vec<String>,
}

/// Apply `params`' scheduling settings to the calling thread (affinity and priority) and the
/// whole process (mlockall).
pub fn apply(params: &GatewayParams) -> RtReport {
    let mut report = RtReport::default();
    if params.mlockall {
        match lock_memory() {
            Ok(()) => report.memory_locked = true,
            Err(e) => report.warnings.push(format!(
                "mlockall failed ({e}); memory stays pageable (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK)"
            )),
        }
    }
    if !params.cpu_affinity.is_empty() {
        match set_affinity(&params.cpu_affinity) {
            Ok(()) => report.cpus = params.cpu_affinity.clone(),
            Err(e) => report.warnings.push(format!(
                "cannot pin the cycle thread to CPUs {:?} ({e}); it runs on any CPU",
                params.cpu_affinity
            )),
        }
    }
    if params.rt_priority > 0 {
        match set_fifo(params.rt_priority) {
            Ok(()) => report.fifo_priority = Some(params.rt_priority),
            Err(e) => report.warnings.push(format!(
                "cannot set SCHED_FIFO priority {} ({e}); normal scheduling \
                 (needs CAP_SYS_NICE or RLIMIT_RTPRIO)",
                params.rt_priority
            )),
        }
    }
    report
}

/// mlockall(MCL_CURRENT | MCL_FUTURE).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: plain system call without pointers.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pin the calling thread to `cpus`.
pub fn set_affinity(cpus: &[usize]) -> io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write inside it, and the numbers
    // were checked against CPU_SETSIZE by `GatewayParams::validate` (and are here again).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &c in cpus {
            if c >= libc::CPU_SETSIZE as usize {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "CPU out of range",
                ));
            }
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(io::Error::last_os_error())
        }
    }
}

/// SCHED_FIFO at `priority` for the calling thread.
pub fn set_fifo(priority: u8) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: libc::c_int::from(priority),
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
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

    #[test]
    fn refused_settings_become_warnings() {
        let p = GatewayParams {
            cpu_affinity: vec![libc::CPU_SETSIZE as usize - 1],
            ..Default::default()
        };
        let r = apply(&p);
        assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
        assert!(r.cpus.is_empty());
        assert!(r.warnings[0].contains("cannot pin"));
    }
}
