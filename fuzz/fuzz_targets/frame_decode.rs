//! Fuzz target `frame_decode`: the property `props::frame_decode` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::frame_decode(data));
