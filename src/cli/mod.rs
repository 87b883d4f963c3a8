//! The command-line edge: one file per subcommand. Each parses its own arguments (clap),
//! loads files, and calls into the library; nothing here is needed by the pure core.
//! [`args`] holds what several subcommands take alike.

pub mod args;
pub mod dbc;
pub mod decode;
pub mod replay;
pub mod run;
pub mod safety_report;
pub mod scenario;
pub mod sim_ecu;
pub mod simulate;
pub mod suite;
pub mod sweep;
