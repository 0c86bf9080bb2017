//! User presets in the configuration folder: listed with the built-ins,
//! never replacing one, written atomically.

use super::model::Preset;
use super::{PresetError, builtin};
use std::path::{Path, PathBuf};

/// A folder of penumbra preset files.
#[derive(Clone, Debug)]
pub struct PresetStore {
    pub dir: PathBuf,
}

/// `CT Bone (false colour)` → `ct-bone-false-colour`.
pub fn slug(name: &str) -> String {
    let mut s = String::new();
    for c in name.chars() {
        if c.is_alphanumeric() {
            s.extend(c.to_lowercase());
        } else if !s.ends_with('-') {
            s.push('-');
        }
    }
    s.trim_matches('-').to_string()
}

impl PresetStore {
    /// `$PENUMBRA_CONFIG_DIR/presets`, else `$XDG_CONFIG_HOME/penumbra/presets`,
    /// else `~/.config/penumbra/presets`.
    pub fn user() -> Option<PresetStore> {
        let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
        let config = env("PENUMBRA_CONFIG_DIR")
            .or_else(|| env("XDG_CONFIG_HOME").map(|d| d.join("penumbra")))
            .or_else(|| env("HOME").map(|h| h.join(".config/penumbra")))?;
        Some(PresetStore { dir: config.join("presets") })
    }

    /// Every preset file in the folder (a missing folder holds none), each
    /// with its path and what reading it gave.
    pub fn presets(&self) -> Vec<(PathBuf, Result<Preset, PresetError>)> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else { return Vec::new() };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .collect();
        files.sort();
        files
            .into_iter()
            .map(|path| {
                let preset = super::import_file(&path).and_then(|(mut presets, _)| {
                    presets.pop().ok_or_else(|| PresetError::invalid(&path, None, None, "holds no preset"))
                });
                (path, preset)
            })
            .collect()
    }

    /// Where a user preset of this name is (or would be) kept.
    pub fn path_for(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{}.json", slug(name)))
    }

    /// Saves `preset` as `<slug>.json`. Refuses a built-in's name, and an
    /// existing user preset of that name unless `force`.
    pub fn save(&self, preset: &Preset, force: bool) -> Result<PathBuf, PresetError> {
        let path = self.path_for(&preset.name);
        if builtin().iter().any(|b| b.name.eq_ignore_ascii_case(&preset.name)) {
            return Err(PresetError::Refused {
                path,
                reason: format!(
                    "'{}' is the name of a built-in preset; user presets never replace built-ins — rename it",
                    preset.name
                ),
            });
        }
        std::fs::create_dir_all(&self.dir).map_err(|e| PresetError::Io { path: self.dir.clone(), source: e })?;
        let text = preset.to_json();
        crate::io::write_atomically(&path, force, |out| std::io::Write::write_all(out, text.as_bytes())).map_err(
            |e| match e {
                crate::io::SaveError::Exists { path } => PresetError::Refused {
                    path,
                    reason: format!("a user preset '{}' exists (pass --force to replace it)", preset.name),
                },
                other => PresetError::invalid(&path, Some(&preset.name), None, other.to_string()),
            },
        )?;
        Ok(path)
    }
}

/// A preset by name: the exact name (ignoring case) first, then ignoring
/// punctuation too; built-ins before the user's.
pub fn find(name: &str, store: Option<&PresetStore>) -> Result<Preset, PresetError> {
    let mut all: Vec<Preset> = builtin().to_vec();
    if let Some(store) = store {
        all.extend(store.presets().into_iter().filter_map(|(_, p)| p.ok()));
    }
    let exact = all.iter().position(|p| p.name.eq_ignore_ascii_case(name));
    let loose = || all.iter().position(|p| slug(&p.name) == slug(name));
    match exact.or_else(loose) {
        Some(i) => Ok(all.swap_remove(i)),
        None => Err(PresetError::NotFound { name: name.to_string() }),
    }
}

/// The store in a given folder (tests, `--config-dir`).
pub fn store_at(dir: &Path) -> PresetStore {
    PresetStore { dir: dir.to_path_buf() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs() {
        assert_eq!(slug("CT Bone (false colour)"), "ct-bone-false-colour");
        assert_eq!(slug("  MR-T2 Brain "), "mr-t2-brain");
    }
}
