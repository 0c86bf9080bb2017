//! Load and save errors. Every message names the file it is about.

use std::path::{Path, PathBuf};

/// A summary of one series found in a DICOM folder, for choosing among several.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesSummary {
    pub uid: String,
    pub modality: String,
    pub description: String,
    pub slices: usize,
    pub rows: u32,
    pub columns: u32,
}

impl std::fmt::Display for SeriesSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} — {} {}×{}, {} slice{}",
            self.uid,
            self.modality,
            self.columns,
            self.rows,
            self.slices,
            if self.slices == 1 { "" } else { "s" }
        )?;
        if !self.description.is_empty() {
            write!(f, " \"{}\"", self.description)?;
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{}: {error}", .path.display())]
    Io { path: PathBuf, error: std::io::Error },
    /// The file's content is malformed or inconsistent.
    #[error("{}: {reason}", .path.display())]
    Invalid { path: PathBuf, reason: String },
    #[error("{}: loading cancelled", .path.display())]
    Cancelled { path: PathBuf },
    #[error(
        "{}: the data holds {actual} bytes but the header's dims {dims:?} of {sample_type} need {expected} bytes",
        .path.display()
    )]
    DataLength { path: PathBuf, dims: [usize; 3], sample_type: String, expected: u64, actual: u64 },
    #[error(
        "{}: the volume would need {} ({dims:?} voxels of {bytes_per_voxel} bytes), more than the limit of {} ({limit_source}); refused before allocating (--max-memory or PENUMBRA_MAX_MEMORY raise it)",
        .path.display(), human_bytes(*.bytes), human_bytes(*.limit)
    )]
    TooLarge { path: PathBuf, dims: [u64; 3], bytes_per_voxel: usize, bytes: u64, limit: u64, limit_source: String },
    #[error("{}: transfer syntax {uid} ({name}) is not supported", .path.display())]
    UnsupportedTransferSyntax { path: PathBuf, uid: String, name: String },
    #[error("{}: not an image ({what})", .path.display())]
    NotAnImage { path: PathBuf, what: String },
    #[error("{}: no DICOM images found ({details})", .path.display())]
    NoImages { path: PathBuf, details: String },
    #[error(
        "{}: {} series found; choose one with --series UID:\n{}",
        .path.display(), .series.len(), list_series(.series)
    )]
    MultipleSeries { path: PathBuf, series: Vec<SeriesSummary> },
    #[error(
        "{}: no series with UID {uid}; found:\n{}",
        .path.display(), list_series(.series)
    )]
    SeriesNotFound { path: PathBuf, uid: String, series: Vec<SeriesSummary> },
    #[error("{}: {reason}", .path.display())]
    UnknownFormat { path: PathBuf, reason: String },
    /// A server's answer (or its absence) at `url`, shown without credentials.
    #[error("{url}: {reason}")]
    Remote { url: String, reason: String },
}

impl LoadError {
    pub fn invalid(path: &Path, reason: impl Into<String>) -> LoadError {
        LoadError::Invalid { path: path.to_path_buf(), reason: reason.into() }
    }

    pub fn io(path: &Path, error: std::io::Error) -> LoadError {
        LoadError::Io { path: path.to_path_buf(), error }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            LoadError::Io { path, .. }
            | LoadError::Invalid { path, .. }
            | LoadError::Cancelled { path }
            | LoadError::DataLength { path, .. }
            | LoadError::TooLarge { path, .. }
            | LoadError::UnsupportedTransferSyntax { path, .. }
            | LoadError::NotAnImage { path, .. }
            | LoadError::NoImages { path, .. }
            | LoadError::MultipleSeries { path, .. }
            | LoadError::SeriesNotFound { path, .. }
            | LoadError::UnknownFormat { path, .. } => path,
            LoadError::Remote { url, .. } => Path::new(url),
        }
    }
}

fn list_series(series: &[SeriesSummary]) -> String {
    series.iter().map(|s| format!("  {s}")).collect::<Vec<_>>().join("\n")
}

/// `1.5 GiB`-style sizes for messages.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 { format!("{bytes} bytes") } else { format!("{value:.1} {}", UNITS[unit]) }
}

/// Joins an error and its sources with ": " — the libraries we call
/// (dicom-rs in particular) put the useful detail in the source chain.
pub fn error_chain(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(e) = source {
        let s = e.to_string();
        if !text.contains(&s) {
            text.push_str(": ");
            text.push_str(&s);
        }
        source = e.source();
    }
    text
}

/// Why a volume could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SaveError {
    #[error("{}: {error}", .path.display())]
    Io { path: PathBuf, error: std::io::Error },
    #[error("{}: already exists (pass --force to overwrite)", .path.display())]
    Exists { path: PathBuf },
    #[error("{}: {reason}", .path.display())]
    Unsupported { path: PathBuf, reason: String },
}

impl SaveError {
    pub fn io(path: &Path, error: std::io::Error) -> SaveError {
        SaveError::Io { path: path.to_path_buf(), error }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human_sizes() {
        assert_eq!(human_bytes(12), "12 bytes");
        assert_eq!(human_bytes(256 << 20), "256.0 MiB");
        assert_eq!(human_bytes(3 << 29), "1.5 GiB");
    }

    #[test]
    fn messages_name_the_file() {
        let e = LoadError::invalid(Path::new("/data/a.nrrd"), "bad sizes");
        assert_eq!(e.to_string(), "/data/a.nrrd: bad sizes");
        let e = LoadError::TooLarge {
            path: "x.mha".into(),
            dims: [100000, 100000, 1000],
            bytes_per_voxel: 2,
            bytes: 20_000_000_000_000,
            limit: 8 << 30,
            limit_source: "75% of available memory".into(),
        };
        let s = e.to_string();
        assert!(s.starts_with("x.mha: "), "{s}");
        assert!(s.contains("18.2 TiB") && s.contains("8.0 GiB"), "{s}");
    }
}
