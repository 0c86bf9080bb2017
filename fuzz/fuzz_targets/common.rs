#![allow(dead_code)]
//! Shared by the fuzz targets: a private scratch folder, and loading with a
//! small memory ceiling (a lying header must be refused, not allocated).

use std::path::PathBuf;

pub fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("penumbra-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir
}

pub fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch().join(name);
    std::fs::write(&path, bytes).expect("write the input");
    path
}

pub fn options() -> penumbra::io::LoadOptions {
    penumbra::io::LoadOptions { max_bytes: Some(64 << 20), ..Default::default() }
}

/// Loads, and checks that a failure names a file.
pub fn load(paths: &[PathBuf]) {
    if let Err(e) = penumbra::io::load_paths(paths, &options()) {
        let message = e.to_string();
        assert!(message.contains(scratch().to_string_lossy().as_ref()) || message.contains('/'), "{message}");
    }
}
