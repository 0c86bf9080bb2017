#![no_main]
//! Arbitrary bytes as a .mha file.

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::write("input.mha", data);
    common::load(&[path]);
});
