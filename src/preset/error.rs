//! Preset errors name the file, the preset and the field.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}{}: {reason}", .path.display(), context(.preset, .field))]
    Invalid { path: PathBuf, preset: Option<String>, field: Option<String>, reason: String },
    #[error("{}: {reason}", .path.display())]
    Refused { path: PathBuf, reason: String },
    #[error("no preset named '{name}' (see `penumbra presets list`)")]
    NotFound { name: String },
}

fn context(preset: &Option<String>, field: &Option<String>) -> String {
    let mut s = String::new();
    if let Some(p) = preset {
        s.push_str(&format!(": preset '{p}'"));
    }
    if let Some(f) = field {
        s.push_str(&format!(": field '{f}'"));
    }
    s
}

impl PresetError {
    pub fn invalid(path: &Path, preset: Option<&str>, field: Option<&str>, reason: impl Into<String>) -> PresetError {
        PresetError::Invalid {
            path: path.to_path_buf(),
            preset: preset.map(str::to_string),
            field: field.map(str::to_string),
            reason: reason.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_file_preset_and_field() {
        let e = PresetError::invalid(Path::new("p.xml"), Some("CT-Bone"), Some("scalarOpacity"), "odd count");
        assert_eq!(e.to_string(), "p.xml: preset 'CT-Bone': field 'scalarOpacity': odd count");
    }
}
