//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data` relative to the repository root, or `None` (with the
/// reason printed) when it is absent, so tests that need it skip visibly.
pub fn shared_data(test: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if dir.join("MANIFEST.md").is_file() {
        Some(dir)
    } else {
        eprintln!("SKIPPED {test}: {} not found (the real-data set is not present on this machine)", dir.display());
        None
    }
}

/// The `penumbra` binary built for these tests.
pub fn penumbra() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_penumbra"))
}
