#![no_main]
//! Arbitrary bytes as a .nii file.

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::write("input.nii", data);
    common::load(&[path]);
});
