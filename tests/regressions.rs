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
