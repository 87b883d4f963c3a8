//! Fuzz target `pipeline_step`: the property `props::pipeline_run` (see `fuzz/props.rs`).
#![no_main]

#[path = "../props.rs"]
mod props;

libfuzzer_sys::fuzz_target!(|data: &[u8]| props::pipeline_run(data));
