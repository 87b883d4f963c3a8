//! Fuzz target `gateway_step`: the property `props::gateway_run` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::gateway_run(data));
