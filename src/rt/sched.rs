//! Real-time settings of a thread: SCHED_FIFO priority, CPU affinity, memory locking.
//!
//! Privileges are asked for, not required: every setting that the kernel refuses becomes a
//! warning ([`apply`] returns them) and the thread runs with normal scheduling.

use std::io;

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

/// Apply scheduling settings to the calling thread (`priority`: SCHED_FIFO 1-99, 0 for
/// normal scheduling; `cpus`: the CPUs it may run on, empty for any) and to the whole process
/// (`mlockall`).
pub fn apply(priority: u8, cpus: &[usize], mlockall: bool) -> RtReport {
    let mut report = RtReport::default();
    if mlockall {
        match lock_memory() {
            Ok(()) => report.memory_locked = true,
            Err(e) => report.warnings.push(format!(
                "mlockall failed ({e}); memory stays pageable (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK)"
            )),
        }
    }
    if !cpus.is_empty() {
        match set_affinity(cpus) {
            Ok(()) => report.cpus = cpus.to_vec(),
            Err(e) => report.warnings.push(format!(
                "cannot pin the thread to CPUs {cpus:?} ({e}); it runs on any CPU"
            )),
        }
    }
    if priority > 0 {
        match set_fifo(priority) {
            Ok(()) => report.fifo_priority = Some(priority),
            Err(e) => report.warnings.push(format!(
                "cannot set SCHED_FIFO priority {priority} ({e}); normal scheduling \
                 (needs CAP_SYS_NICE or RLIMIT_RTPRIO)"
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
    // are checked against CPU_SETSIZE here (the daemon's configuration checks them at load too).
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
    fn refused_settings_become_warnings() {
        let r = apply(0, &[libc::CPU_SETSIZE as usize - 1], false);
        assert_eq!(r.warnings.len(), 1, "{:?}", r.warnings);
        assert!(r.cpus.is_empty());
        assert!(r.warnings[0].contains("cannot pin"));
    }
}
