//! Fuzz target `world`: see `harness.rs`.
#![no_main]

#[path = "../harness.rs"]
#[allow(dead_code)] // each target uses one of the harness's functions
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::world(data));
