//! tvgw: a torque-vectoring gateway for electric vehicles with one motor per wheel.
//!
//! Data flows one way through a pure core wrapped by two thin shells:
//!
//! ```text
//!  frames in -> can (decode, E2E) -> safety (validate) -> control (estimate, Eq 17-18,
//!  Eq 8 or Eq 19) -> safety (guard) -> can (encode, E2E) -> frames out
//! ```
//!
//! * [`can`]: the bus edge. DBC compile and signal codec, the logical signal map, E2E
//!   protection (counter, CRC-8/SAE-J1850), candump logs, the SocketCAN transport.
//! * [`vehicle`]: parameters shared by the controller and the plant.
//! * [`control`]: pure and allocation-free per cycle: estimator, high level, low level.
//! * [`safety`]: input validation, the state machine, the output guard.
//! * [`pipeline`]: the gateway's per-cycle core, frames in and frames out, with time passed in.
//!   The daemon, replay and the offline simulator all run it.
//! * [`sim`]: the simulated vehicle (plant, tires, motors, sensors, driver, scenarios, traces).
//! * [`gateway`]: the daemon shell: sockets, the deadline thread, statistics, systemd.
//! * [`config`]: the validated configuration that every part takes its parameters from.

pub mod can;
pub mod config;
pub mod control;
pub mod gateway;
pub mod pipeline;
pub mod safety;
pub mod sim;
pub mod vehicle;
