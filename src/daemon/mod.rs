//! The gateway daemon (`tvgw run`): the deadline thread that cycles the gateway, statistics,
//! systemd, the record.
//!
//! Everything here knows threads, clocks and files; each cycle's work is
//! [`crate::gateway::Gateway`]'s, called with the time passed in. Frames come and go through
//! the real-time I/O of [`crate::rt`] (the transport, the receive loop, the deadline timer),
//! which the simulated vehicle's real-time shell shares.
//!
//! - [`run`]: the receive and cycle threads and the main thread that watches them;
//! - [`stats`]: cycle compute time and wake-up jitter, missed deadlines;
//! - [`systemd`]: `Type=notify` readiness and watchdog pings;
//! - [`record`]: the candump log of what the daemon received and sent.

mod cycle;
pub mod record;
mod run;
pub mod stats;
pub mod systemd;

pub use run::{run, run_buses, DaemonCounters, DaemonOptions, DaemonReport};

use serde::{Deserialize, Serialize};

use crate::gateway::TriggerMode;
use crate::vehicle::ParamError;

/// Scheduling and I/O settings of the daemon (`[gateway]` in the config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GatewayParams {
    /// [us] control period: one cycle (inputs, controller, four torque frames and the status
    /// frame) per period. design.md: 5 ms.
    pub period_us: u32,
    /// SCHED_FIFO priority of the cycle thread, 1 (lowest) to 99; 0 keeps the normal
    /// scheduler. Needs CAP_SYS_NICE (or an RLIMIT_RTPRIO); without it the daemon warns and
    /// runs on. 0 by default: a real-time priority is a deployment decision.
    pub rt_priority: u8,
    /// CPUs the cycle thread may run on (e.g. `[3]` for a core isolated with isolcpus);
    /// empty: wherever the scheduler likes.
    pub cpu_affinity: Vec<usize>,
    /// Lock all current and future memory (mlockall) so that no page fault stalls a cycle.
    /// Needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK; warns without.
    pub mlockall: bool,
    /// [us] the longest CPU wake-up latency the daemon asks the kernel for while it runs
    /// (PM QoS, `/dev/cpu_dma_latency`; 0: CPUs poll when idle instead of halting). An idle
    /// CPU's wake-up is on the path from a sensor frame to its torque frames; on a virtual
    /// machine it was most of it (docs/gateway.md). Needs access to the device (root's by
    /// default); without it the daemon warns and runs on. Unset by default: it costs power.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_latency_us: Option<u32>,
    /// [frames] queue between the receive thread and the cycle thread. At 500 kbit/s at most
    /// about 3700 frames per second exist, i.e. about 19 per 5 ms cycle: 1024 covers more than
    /// 250 ms of a full bus, so even a cycle thread stalled for many periods loses nothing.
    /// A frame that finds the queue full is counted and dropped.
    pub rx_queue_frames: usize,
    /// [us] how long a blocking receive on a bus waits for a frame (`Transport::recv`, for
    /// tools); the daemon's receive tasks await frames and do not poll.
    pub rx_poll_us: u32,
    /// [ms] longest controlled stop: after SIGINT/SIGTERM the gateway ramps the correction to
    /// zero; should it not report completion within this time the daemon sends the even split
    /// it has and exits all the same.
    pub shutdown_timeout_ms: u32,
    /// [s] interval of the `--stats` lines.
    pub stats_interval_s: f64,
    /// [frames] queue between the cycle thread and the `--record` writer; a full queue drops
    /// the log line (counted), never delays a cycle.
    pub record_queue_frames: usize,
    /// What runs a cycle: `"deadline"` (every period at a fixed deadline) or `"data"` (as
    /// soon as the period's sensor set is complete, the deadline as the fallback;
    /// `gateway::trigger`). `"deadline"` by default.
    pub trigger: TriggerMode,
}

impl Default for GatewayParams {
    fn default() -> Self {
        Self {
            period_us: 5000,
            rt_priority: 0,
            cpu_affinity: Vec::new(),
            mlockall: false,
            cpu_latency_us: None,
            rx_queue_frames: 1024,
            rx_poll_us: 50_000,
            shutdown_timeout_ms: 1000,
            stats_interval_s: 1.0,
            record_queue_frames: 4096,
            trigger: TriggerMode::Deadline,
        }
    }
}

impl GatewayParams {
    /// Validate every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |field: &str, value: f64, reason: &'static str| {
            Err(ParamError {
                field: format!("gateway.{field}"),
                value,
                reason,
            })
        };
        if !(500..=1_000_000).contains(&self.period_us) {
            return bad(
                "period_us",
                f64::from(self.period_us),
                "must be between 500 and 1000000",
            );
        }
        if self.rt_priority > 99 {
            return bad(
                "rt_priority",
                f64::from(self.rt_priority),
                "must be 0 (normal scheduling) or a SCHED_FIFO priority 1 to 99",
            );
        }
        if let Some(&cpu) = self
            .cpu_affinity
            .iter()
            .find(|&&c| c >= libc::CPU_SETSIZE as usize)
        {
            return bad("cpu_affinity", cpu as f64, "CPU number out of range");
        }
        if let Some(us) = self.cpu_latency_us.filter(|&us| us > 1_000_000) {
            return bad(
                "cpu_latency_us",
                f64::from(us),
                "must be between 0 and 1000000 (unset: no request)",
            );
        }
        if self.rx_queue_frames == 0 {
            return bad("rx_queue_frames", 0.0, "must be at least 1");
        }
        if !(1000..=1_000_000).contains(&self.rx_poll_us) {
            return bad(
                "rx_poll_us",
                f64::from(self.rx_poll_us),
                "must be between 1000 and 1000000",
            );
        }
        if self.shutdown_timeout_ms == 0 {
            return bad("shutdown_timeout_ms", 0.0, "must be at least 1");
        }
        if !(self.stats_interval_s.is_finite() && self.stats_interval_s >= 0.1) {
            return bad(
                "stats_interval_s",
                self.stats_interval_s,
                "must be a finite number of at least 0.1",
            );
        }
        if self.record_queue_frames == 0 {
            return bad("record_queue_frames", 0.0, "must be at least 1");
        }
        Ok(())
    }

    /// [s] the control period.
    pub fn period_s(&self) -> f64 {
        f64::from(self.period_us) * 1e-6
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_five_ms() {
        let p = GatewayParams::default();
        p.validate().unwrap();
        assert_eq!(p.period_us, 5000);
    }

    #[test]
    fn bad_fields_are_named() {
        let mut p = GatewayParams {
            rt_priority: 120,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "gateway.rt_priority");
        p.rt_priority = 0;
        p.period_us = 10;
        assert_eq!(p.validate().unwrap_err().field, "gateway.period_us");
        p.period_us = 5000;
        p.cpu_affinity = vec![0, 100_000];
        assert_eq!(p.validate().unwrap_err().field, "gateway.cpu_affinity");
        p.cpu_affinity.clear();
        p.stats_interval_s = f64::NAN;
        assert_eq!(p.validate().unwrap_err().field, "gateway.stats_interval_s");
        p.stats_interval_s = 1.0;
        p.cpu_latency_us = Some(1_000_001);
        assert_eq!(p.validate().unwrap_err().field, "gateway.cpu_latency_us");
        p.cpu_latency_us = Some(1_000_000);
        assert!(p.validate().is_ok());
    }

    #[test]
    fn parses_from_toml() {
        let p: GatewayParams = toml::from_str(
            "rt_priority = 80\ncpu_affinity = [1]\nmlockall = true\ntrigger = \"data\"\n\
             cpu_latency_us = 0\n",
        )
        .unwrap();
        assert_eq!(p.cpu_latency_us, Some(0));
        assert_eq!(GatewayParams::default().cpu_latency_us, None);
        assert_eq!(p.rt_priority, 80);
        assert_eq!(p.cpu_affinity, vec![1]);
        assert!(p.mlockall);
        assert_eq!(p.trigger, TriggerMode::Data);
        assert_eq!(p.period_us, 5000);
        assert!(toml::from_str::<GatewayParams>("trigger = \"imu\"\n").is_err());
        assert!(toml::from_str::<GatewayParams>("priority = 3\n").is_err());
    }
}
