//! The pure codec: DBC compile and signal codec, signal map, E2E, candump lines. No files, no
//! sockets: text and bytes in, values out (files are read at the edge, `crate::config`; the
//! SocketCAN transport is `crate::rt::socket`).
//!
//! * [`frame`]: [`CanFrame`], the frame value that crosses the edge (`embedded_can::Frame`).
//! * [`bus`]: the buses of a network ([`Bus`], each with its DBC and whether tvgw may send
//!   on it), several DBCs joined into one [`Network`].
//! * [`dbc`]: [`Network`] and [`Message`], a DBC compiled into allocation-free decoders and
//!   encoders; [`signal`] holds the per-signal bit layout and scaling; [`lenient`]: what a
//!   lenient load skipped or kept with a fault (a real car's DBC has such messages).
//! * [`e2e`]: end-to-end protection per message: counters and checksums in one or more
//!   signals, tvgw's own CRC or one of the built-in algorithms ([`checksum`]).
//! * [`status`]: the `TVGW_STATUS` contract (STATE values, FAULTS bits).
//! * [`map`]: the controller's logical inputs and outputs bound to DBC signals, scaled to SI
//!   ([`units`]), with the inputs' qualifiers; [`map_messages`]: each message's E2E scheme;
//!   [`map_buses`]: the buses the map declares, with their DBCs and interfaces.
//! * [`candump`]: `candump -L` log lines, parsed and formatted.
//! * [`busload`]: worst-case bus load of the cyclic messages.

pub mod bus;
pub mod busload;
pub mod candump;
pub mod checksum;
mod compile;
pub mod dbc;
pub mod e2e;
pub mod fields;
pub mod frame;
pub mod lenient;
pub mod map;
pub mod map_buses;
pub mod map_messages;
mod message_id;
pub mod qualifier;
pub mod signal;
pub mod status;
mod syntax;
pub mod units;

#[cfg(test)]
mod codec_tests;

pub use bus::{Access, Bus, BusInfo};
pub use dbc::{DbcError, DecodeError, EncodeError, EncodeReport, Message, Network};
pub use frame::CanFrame;
pub use signal::{ByteOrder, Multiplex, Signal, ValueType};
