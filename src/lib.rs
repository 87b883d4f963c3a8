//! tvgw: a torque-vectoring gateway for electric vehicles with one motor per wheel.
//!
//! A pure core wrapped by two thin shells. Data flows one way through the core:
//!
//! ```text
//!  frames in -> can (decode, E2E) -> safety (validate, supervise) -> control (estimate,
//!  Eq 17-18, Eq 8 or Eq 19) -> safety (guard) -> can (encode, E2E) -> frames out
//! ```
//!
//! The core: plain Rust, no I/O, no clock, time passed in, allocation-free per cycle.
//!
//! * [`can`]: the pure codec. DBC compile and signal codec, the logical signal map, E2E
//!   protection (counter, CRC-8/SAE-J1850), candump lines, the status contract, bus load.
//! * [`vehicle`]: parameters shared by the controller and the plant.
//! * [`control`]: estimator, high level, low level, output stage.
//! * [`safety`]: reception checks, plausibility, the supervisor, the output guard.
//! * [`gateway`]: the per-cycle core, frames in and frames out: the one face every shell
//!   drives.
//!
//! The shells and the edge, which may use the core but not each other (except through
//! [`rt`]):
//!
//! * [`rt`]: real-time I/O both shells share: the transport trait, SocketCAN, the loopback
//!   bus, the receive loop, the deadline timer, the timebase.
//! * [`daemon`]: the gateway daemon (`tvgw run`): the cycle thread, statistics, systemd,
//!   record.
//! * [`sim`]: the simulated vehicle (plant, tires, motors, sensors, driver, scenarios,
//!   traces), its offline closed loop and its real-time shell (`tvgw sim-ecu`).
//! * [`config`]: the edge where files become values: the configuration, the DBC, the map.

pub mod can;
pub mod config;
pub mod control;
pub mod daemon;
pub mod gateway;
pub mod rt;
pub mod safety;
pub mod sim;
pub mod vehicle;
