//! Real-time I/O that both shells share, and neither owns: the daemon (`tvgw run`) and the
//! real-time simulated vehicle (`tvgw sim-ecu`) run on it.
//!
//! * [`transport`]: the [`Transport`] trait (frames in and out), what a receive delivers,
//!   transport errors and counters;
//! * [`socket`]: the SocketCAN transport (kernel filters, error frames, receive timestamps);
//! * [`loopback`]: an in-process bus for tests and benchmarks;
//! * [`io`]: the I/O runtime, one tokio current-thread runtime on a thread of its own, where
//!   every receive (and the daemon's signals, systemd notifications and statistics) runs;
//! * [`rx`]: the receive path, a task per bus on that runtime feeding one bounded queue;
//! * [`deadline`]: periodic wake-ups at absolute deadlines on `CLOCK_MONOTONIC`;
//! * [`sched`]: SCHED_FIFO priority, CPU affinity, memory locking;
//! * [`clock`]: the timebase (monotonic time from a wall-clock anchor, in microseconds) that
//!   frames are stamped in and the gateway's time is counted in;
//! * [`histogram`]: latency histograms and their percentiles;
//! * [`rate_limit`]: at most one log line per interval.
//!
//! Nothing here knows the gateway or the vehicle: frames go in and out as
//! [`CanFrame`](crate::can::CanFrame) values, time as microseconds.

pub mod clock;
pub mod deadline;
pub mod histogram;
pub mod io;
pub mod loopback;
pub mod rate_limit;
pub mod rx;
pub mod sched;
pub mod socket;
pub mod transport;

pub use clock::Timebase;
pub use deadline::{DeadlineTimer, Wakeup};
pub use histogram::{Histogram, Percentiles};
pub use rate_limit::RateLimit;
pub use rx::{Deliver, RxItem, RxLoop};
pub use transport::{
    BusCounters, BusCountersSnapshot, BusError, Received, Transport, TransportError,
};
