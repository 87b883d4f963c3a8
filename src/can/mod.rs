//! The bus edge: DBC compile and signal codec, signal map, E2E, candump logs, transport.

pub mod socket;
