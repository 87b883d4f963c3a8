//! The pipeline as the daemon's per-cycle [`Core`]: a thin adapter, no logic of its own.

use crate::can::CanFrame;
use crate::pipeline::{Gateway, TxFrames};

use super::daemon::{Core, CycleInfo, Outbox};

/// [`crate::pipeline::Gateway`] driven by the daemon.
pub struct PipelineCore {
    gateway: Gateway,
    tx: TxFrames,
}

impl PipelineCore {
    pub fn new(gateway: Gateway) -> PipelineCore {
        PipelineCore {
            gateway,
            tx: TxFrames::default(),
        }
    }

    /// The pipeline (counters, state).
    pub fn gateway(&self) -> &Gateway {
        &self.gateway
    }
}

impl Core for PipelineCore {
    fn on_frame(&mut self, now_s: f64, frame: &CanFrame) {
        self.gateway.on_frame(now_s, frame);
    }

    fn cycle(&mut self, now_s: f64, last_cycle_us: u32, out: &mut Outbox) -> CycleInfo {
        let report = self.gateway.cycle(now_s, last_cycle_us, &mut self.tx);
        for f in self.tx.as_slice() {
            out.push(*f);
        }
        CycleInfo {
            state: report.state.code(),
            faults: report.faults,
        }
    }

    fn request_shutdown(&mut self) {
        self.gateway.request_shutdown();
    }

    fn shutdown_complete(&self) -> bool {
        self.gateway.shutdown_complete()
    }
}
