//! Inputs that once crashed, hung or over-allocated a loader (see
//! tests/regressions/README.md): each must now fail cleanly, naming the
//! file, with no panic printed.

mod common;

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
    assert!(message.contains("rle-segment-overrun.dcm") && message.contains("corrupt"), "{message}");
    let (code, _, stderr) = common::run(&[std::ffi::OsStr::new("info"), path.as_os_str()], Duration::from_secs(20));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "the decoder's panic leaked: {stderr}");
    assert!(stderr.contains("pixel data is corrupt"), "{stderr}");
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

#[test]
fn junk_after_the_pixel_data_is_ignored_not_allocated() {
    let path = input("junk-after-pixel-data.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(0), "{stderr}");
    let v = penumbra::io::load(&path, &Default::default()).expect("loads");
    assert!(
        v.warnings().iter().any(|w| w.contains("not DICOM") && w.contains("junk-after-pixel-data.dcm")),
        "{:?}",
        v.warnings()
    );
}

#[test]
fn a_lying_meta_length_is_refused_before_allocating() {
    let path = input("meta-length-lies.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("meta-length-lies.dcm") && stderr.contains("claims"), "{stderr}");
}

#[test]
fn a_numeric_value_of_the_wrong_length_is_refused_before_it_misaligns_the_parser() {
    let path = input("short-numeric-length.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("short-numeric-length.dcm") && stderr.contains("not a multiple of 4"), "{stderr}");
}

#[test]
fn the_meta_group_is_checked_to_its_group_length() {
    let path = input("meta-element-outside-group-2.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("meta-element-outside-group-2.dcm") && stderr.contains("claims"), "{stderr}");
}

#[test]
fn pixel_data_of_a_binary_vr_must_hold_whole_values() {
    let path = input("pixel-data-ov-odd-length.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("pixel-data-ov-odd-length.dcm") && stderr.contains("not a multiple of 8"), "{stderr}");
}

#[test]
fn a_data_file_pattern_with_an_absurd_width_is_refused() {
    let path = input("nrrd-pattern-width.nhdr");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("nrrd-pattern-width.nhdr") && stderr.contains("field width"), "{stderr}");
}

#[test]
fn an_element_running_past_its_item_is_refused() {
    let path = input("element-past-its-item.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("element-past-its-item.dcm") && stderr.contains("remain"), "{stderr}");
}

#[test]
fn nothing_inside_the_meta_groups_length_is_cut_off_as_junk() {
    let path = input("pixel-data-inside-the-meta-group.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("pixel-data-inside-the-meta-group.dcm") && stderr.contains("claims 825032716"), "{stderr}");
}

#[test]
fn a_group_length_of_another_vr_still_bounds_the_meta_group() {
    let path = input("meta-group-length-as-us.dcm");
    let (code, stderr) = info_in_little_memory(&path);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("meta-group-length-as-us.dcm") && stderr.contains("claims 1999926637"), "{stderr}");
}
