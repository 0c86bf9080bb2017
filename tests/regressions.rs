//! Inputs that once crashed, hung or over-allocated a loader (see
//! tests/regressions/README.md): each must now fail cleanly, naming the
//! file, with no panic printed.

mod common;

use penumbra::volume::Warning;
use std::path::PathBuf;
use std::time::Duration;

fn input(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/regressions").join(name)
}

#[test]
fn a_corrupt_rle_segment_is_the_files_error_not_a_panic() {
    let path = input("rle-segment-overrun.dcm");
    let err = penumbra::io::load(&path, &Default::default()).expect_err("corrupt pixel data");
    let message = err.to_string();
    // penumbra's own RLE decoder (src/io/dicom/codec/rle.rs) finds the
    // overrun that made dicom-pixeldata's index past its buffer.
    assert!(message.contains("rle-segment-overrun.dcm") && message.contains("RLE segment 1"), "{message}");
    let (code, _, stderr) = common::run(&[std::ffi::OsStr::new("info"), path.as_os_str()], Duration::from_secs(20));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "the decoder's panic leaked: {stderr}");
    assert!(stderr.contains("cannot decode pixel data: RLE segment 1"), "{stderr}");
}

/// `penumbra info` on `path` with its address space capped at 768 MiB (as
/// `prlimit`, util-linux, sets it): an allocation of what a lying header
/// claims aborts the process instead of passing unnoticed.
fn info_in_little_memory(path: &std::path::Path) -> (Option<i32>, String) {
    let mut cmd = std::process::Command::new("prlimit");
    cmd.arg(format!("--as={}", 3u64 << 28)).arg("--").arg(env!("CARGO_BIN_EXE_penumbra")).arg("info").arg(path);
    let (code, _, stderr) = common::run_command(&mut cmd, Duration::from_secs(20));
    (code, stderr)
}

/// The input is refused in little memory, with its name, each of `reasons`
/// and no panic in the message.
fn refused_in_little_memory(name: &str, reasons: &[&str]) {
    let (code, stderr) = info_in_little_memory(&input(name));
    assert_eq!(code, Some(1), "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    for part in std::iter::once(name).chain(reasons.iter().copied()) {
        assert!(stderr.contains(part), "{name}: expected '{part}' in {stderr}");
    }
}

#[test]
fn junk_after_the_pixel_data_is_ignored_not_allocated() {
    let path = input("junk-after-pixel-data.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(0), "{stderr}");
    let v = penumbra::io::load(&path, &Default::default()).expect("loads");
    assert!(
        v.warnings().iter().any(|w| matches!(w, Warning::TrailingBytes { files } if files.iter().any(|f| f.ends_with("junk-after-pixel-data.dcm")))),
        "{:?}",
        v.warnings()
    );
}

#[test]
fn a_lying_meta_length_is_refused_before_allocating() {
    refused_in_little_memory("meta-length-lies.dcm", &["claims"]);
}

#[test]
fn a_numeric_value_of_the_wrong_length_is_refused_before_it_misaligns_the_parser() {
    refused_in_little_memory("short-numeric-length.dcm", &["not a multiple of 4"]);
}

#[test]
fn the_meta_group_is_checked_to_its_group_length() {
    refused_in_little_memory("meta-element-outside-group-2.dcm", &["claims"]);
}

#[test]
fn pixel_data_of_a_binary_vr_must_hold_whole_values() {
    refused_in_little_memory("pixel-data-ov-odd-length.dcm", &["not a multiple of 8"]);
}

#[test]
fn a_data_file_pattern_with_an_absurd_width_is_refused() {
    refused_in_little_memory("nrrd-pattern-width.nhdr", &["field width"]);
}

#[test]
fn an_element_running_past_its_item_is_refused() {
    refused_in_little_memory("element-past-its-item.dcm", &["remain"]);
}

#[test]
fn nothing_inside_the_meta_groups_length_is_cut_off_as_junk() {
    refused_in_little_memory("pixel-data-inside-the-meta-group.dcm", &["claims 825032716"]);
}

#[test]
fn a_group_length_of_another_vr_still_bounds_the_meta_group() {
    refused_in_little_memory("meta-group-length-as-us.dcm", &["claims 1999926637"]);
}

#[test]
fn declared_frames_must_fit_in_the_file() {
    refused_in_little_memory("frames-declared-past-the-file.dcm", &["NumberOfFrames 65024", "cannot fit"]);
}
