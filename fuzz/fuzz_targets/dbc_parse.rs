//! Fuzz target `dbc_parse`: the property `props::dbc_parse` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::dbc_parse(data));
