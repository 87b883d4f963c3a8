//! The bus edge: DBC compile and signal codec, signal map, E2E, candump logs, transport.
//!
//! * [`frame`]: [`CanFrame`], the frame value that crosses the edge (`embedded_can::Frame`).
//! * [`dbc`]: [`Network`] and [`Message`], a DBC compiled into allocation-free decoders and
//!   encoders; [`signal`] holds the per-signal bit layout and scaling.
//! * [`e2e`]: COUNTER and CRC-8/SAE-J1850 CHECKSUM of every tvgw message.
//! * [`status`]: the `TVGW_STATUS` contract (STATE values, FAULTS bits).
//! * [`map`]: the controller's logical inputs and outputs bound to DBC signals, scaled to SI.
//! * [`candump`]: `candump -L` log lines, read and written.
//! * [`busload`]: worst-case bus load of the cyclic messages.
//! * [`socket`]: the SocketCAN transport (filters, error frames, receive timestamps).

pub mod busload;
pub mod candump;
mod compile;
pub mod dbc;
pub mod e2e;
pub mod frame;
pub mod map;
pub mod signal;
pub mod socket;
pub mod status;

#[cfg(test)]
mod codec_tests;

pub use dbc::{DbcError, DecodeError, EncodeError, EncodeReport, Message, Network};
pub use frame::CanFrame;
pub use signal::{ByteOrder, Multiplex, Signal, ValueType};
