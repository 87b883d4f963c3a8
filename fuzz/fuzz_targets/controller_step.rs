//! Fuzz target `controller_step`: the property `props::controller_step` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::controller_step(data));
