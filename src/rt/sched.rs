//! Real-time settings of a thread: SCHED_FIFO priority, CPU affinity, memory locking; and of
//! the machine: a CPU wake-up latency request ([`CpuLatencyRequest`]).
//!
//! Privileges are asked for, not required: every setting that the kernel refuses becomes a
//! warning ([`apply`] returns them) and the thread runs with normal scheduling.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;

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

/// The kernel's PM QoS interface for CPU wake-up latency (Documentation/power/pm_qos_interface).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A held request that no CPU enters an idle state whose exit latency exceeds a bound.
///
/// A real-time priority decides who runs once a CPU is awake; it does nothing for the time an
/// idle CPU takes to wake. On a virtual machine that is a halt trapped by the hypervisor and a
/// host reschedule: measured in process (`benches/trigger.rs`, SCHED_FIFO, an idle host), a
/// sensor frame to its torque frames took p99 564-875 us data-triggered with the request
/// absent and 58-76 us with 0 us requested. The kernel keeps the request while the file stays
/// open and drops it when it is closed, so it lasts as long as this value (cyclictest holds
/// it the same way). The price is power: at 0 us an idle CPU polls instead of halting.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: File,
    /// [us] the bound requested.
    pub latency_us: u32,
}

impl CpuLatencyRequest {
    /// Request `latency_us` at [`CPU_DMA_LATENCY`] (root's by default: see tools/tvgw.service).
    pub fn request(latency_us: u32) -> io::Result<CpuLatencyRequest> {
        Self::request_at(Path::new(CPU_DMA_LATENCY), latency_us)
    }

    /// Request `latency_us` through the PM QoS device at `path`: the value as a binary
    /// signed 32-bit integer in native byte order, the form the interface documents.
    pub fn request_at(path: &Path, latency_us: u32) -> io::Result<CpuLatencyRequest> {
        let value = i32::try_from(latency_us)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "latency over i32::MAX us"))?;
        let mut file = std::fs::OpenOptions::new().write(true).open(path)?;
        file.write_all(&value.to_ne_bytes())?;
        Ok(CpuLatencyRequest {
            _file: file,
            latency_us,
        })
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

    #[test]
    fn a_latency_request_writes_the_binary_value_and_holds_the_file() {
        let dir = std::env::temp_dir().join(format!("tvgw-pmqos-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cpu_dma_latency");
        std::fs::write(&path, b"").unwrap();
        let req = CpuLatencyRequest::request_at(&path, 20).unwrap();
        assert_eq!(req.latency_us, 20);
        assert_eq!(std::fs::read(&path).unwrap(), 20i32.to_ne_bytes());
        drop(req);
        let missing = CpuLatencyRequest::request_at(&dir.join("absent"), 0);
        assert_eq!(missing.unwrap_err().kind(), io::ErrorKind::NotFound);
        let too_big = CpuLatencyRequest::request_at(&path, u32::MAX);
        assert_eq!(too_big.unwrap_err().kind(), io::ErrorKind::InvalidInput);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
