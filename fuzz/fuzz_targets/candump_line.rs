//! Fuzz target `candump_line`: the property `props::candump_lines` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::candump_lines(data));
