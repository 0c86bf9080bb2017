#![no_main]
//! Arbitrary bytes split at "--SLICE--" into up to six DICOM files in one
//! folder: series grouping, sorting, spacing, gaps and duplicates.

#[path = "common.rs"]
mod common;

const SEPARATOR: &[u8] = b"--SLICE--";

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let dir = common::scratch().join("series");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a series folder");
    let mut rest = data;
    for i in 0..6 {
        let (part, next) = match rest.windows(SEPARATOR.len()).position(|w| w == SEPARATOR) {
            Some(p) => (&rest[..p], Some(&rest[p + SEPARATOR.len()..])),
            None => (rest, None),
        };
        std::fs::write(dir.join(format!("{i}.dcm")), part).expect("write a slice");
        match next {
            Some(n) => rest = n,
            None => break,
        }
    }
    common::load(&[dir]);
});
