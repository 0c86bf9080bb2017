#![no_main]
//! Arbitrary bytes as a .nrrd file.

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::write("input.nrrd", data);
    common::load(&[path]);
});
