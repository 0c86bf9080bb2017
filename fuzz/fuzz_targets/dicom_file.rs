#![no_main]
//! Arbitrary bytes as one DICOM file: header scan, series assembly, pixel decode.

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = common::write("input.dcm", data);
    common::load(&[path]);
});
