//! The preset files the viewer reads and writes: the list it offers
//! (built in and the user's, parsed again only when the user's folder
//! changes), and saving, exporting and importing — a write over an
//! existing file waits for the user's "Replace" (`PendingReplace`).

use super::Viewer;
use crate::preset::{Preset, PresetStore, builtin, to_paraview_json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// A write whose target exists: done only once the user says "Replace".
pub struct PendingReplace {
    pub path: PathBuf,
    pub write: PendingWrite,
}

pub enum PendingWrite {
    /// Over the user preset of the same name.
    Preset(Box<Preset>),
    /// Bytes of an exported file.
    File(Vec<u8>),
}

/// The presets the panel offers, kept between repaints.
#[derive(Default)]
pub struct PresetList {
    presets: Vec<Preset>,
    /// The user folder's files (name, modified, length) when last parsed.
    parsed: Option<Vec<(PathBuf, Option<SystemTime>, u64)>>,
    /// When the folder was last looked at (at most once a second).
    looked: Option<Instant>,
}

impl PresetList {
    /// Built-in presets, then those in `store` (the user's); its folder is
    /// listed at most once a second and its files parsed again only when
    /// the listing (names, times, sizes) changed.
    pub fn presets(&mut self, store: Option<&PresetStore>) -> &[Preset] {
        self.presets_at(store, Instant::now())
    }

    /// [`PresetList::presets`] as of `now`.
    fn presets_at(&mut self, store: Option<&PresetStore>, now: Instant) -> &[Preset] {
        if self.looked.is_none_or(|t| now.saturating_duration_since(t) >= Duration::from_secs(1)) {
            self.looked = Some(now);
            let listing = store.map(|s| listing(&s.dir)).unwrap_or_default();
            if self.parsed.as_ref() != Some(&listing) {
                let mut all = builtin().to_vec();
                if let Some(store) = store {
                    all.extend(store.presets().into_iter().filter_map(|(_, p)| p.ok()));
                }
                self.presets = all;
                self.parsed = Some(listing);
            }
        }
        &self.presets
    }

    /// Parses the folder again on the next look (after the viewer wrote to it).
    pub fn changed(&mut self) {
        self.looked = None;
        self.parsed = None;
    }
}

fn listing(dir: &Path) -> Vec<(PathBuf, Option<SystemTime>, u64)> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut files: Vec<_> = entries
        .filter_map(Result::ok)
        .filter_map(|e| e.metadata().ok().map(|m| (e.path(), m.modified().ok(), m.len())))
        .collect();
    files.sort();
    files
}

const NO_FOLDER: &str = "no preset folder (set XDG_CONFIG_HOME or HOME)";

/// Saves the current look as the user preset named in the name field.
pub fn save_preset(app: &mut Viewer) {
    let name = app.ui.new_preset_name.trim().to_string();
    let (Some(store), Some(preset)) = (PresetStore::user(), app.study.capture(&name)) else {
        app.ui.preset_status = Some(format!("{NO_FOLDER} or no volume"));
        return;
    };
    let path = store.path_for(&name);
    let builtin_name = builtin().iter().any(|b| b.name.eq_ignore_ascii_case(&name));
    if path.exists() && !builtin_name {
        app.ui.pending_replace = Some(PendingReplace { path, write: PendingWrite::Preset(Box::new(preset)) });
        return;
    }
    finish_save(app, &store, &preset, false);
}

fn finish_save(app: &mut Viewer, store: &PresetStore, preset: &Preset, replace: bool) {
    app.ui.preset_status = Some(match store.save(preset, replace) {
        Ok(path) => {
            app.study.preset_name = preset.name.clone();
            format!("saved {}", path.display())
        }
        Err(e) => e.to_string(),
    });
    app.ui.presets.changed();
}

/// Writes the current look to the export folder as penumbra or ParaView JSON.
pub fn export_preset(app: &mut Viewer, paraview: bool) {
    let name = if app.study.preset_name.is_empty() { &app.ui.new_preset_name } else { &app.study.preset_name };
    let Some(preset) = app.study.capture(name) else { return };
    let slug = crate::preset::slug(&preset.name);
    let file = if paraview { format!("{slug}.paraview.json") } else { format!("{slug}.json") };
    let path = PathBuf::from(&app.settings.export_dir).join(file);
    let text = if paraview { to_paraview_json(&preset) } else { preset.to_json() };
    if path.exists() {
        app.ui.pending_replace = Some(PendingReplace { path, write: PendingWrite::File(text.into_bytes()) });
        return;
    }
    finish_export(app, &path, text.as_bytes(), false);
}

fn finish_export(app: &mut Viewer, path: &Path, bytes: &[u8], replace: bool) {
    let result = crate::io::write_atomically(path, replace, |out| std::io::Write::write_all(out, bytes));
    app.ui.preset_status = Some(match result {
        Ok(()) => format!("exported {}", path.display()),
        Err(e) => format!("{}: {e}", path.display()),
    });
}

/// The user's answer to "Replace the file?": write the pending file, or keep the old one.
pub fn answer_replace(app: &mut Viewer, replace: bool) {
    let Some(pending) = app.ui.pending_replace.take() else { return };
    if !replace {
        app.ui.preset_status = Some(format!("kept {}; nothing written", pending.path.display()));
        return;
    }
    match pending.write {
        PendingWrite::Preset(preset) => match PresetStore::user() {
            Some(store) => finish_save(app, &store, &preset, true),
            None => app.ui.preset_status = Some(NO_FOLDER.into()),
        },
        PendingWrite::File(bytes) => finish_export(app, &pending.path, &bytes, true),
    }
}

/// Imports a penumbra, Slicer or ParaView preset file: its presets join
/// the user's (none replaced), the first is applied.
pub fn import_preset(app: &mut Viewer, path: &Path) {
    match crate::preset::import_file(path) {
        Ok((presets, format)) => {
            let store = PresetStore::user();
            let saved = presets.iter().filter(|p| store.as_ref().is_some_and(|s| s.save(p, false).is_ok())).count();
            if let Some(first) = presets.first() {
                app.apply_preset(first);
            }
            app.ui.preset_status =
                Some(format!("imported {} presets ({format:?}); {saved} added to your presets", presets.len()));
            app.ui.presets.changed();
        }
        Err(e) => app.ui.preset_status = Some(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_preset_list_is_parsed_again_only_when_the_folder_changes() {
        let dir = std::env::temp_dir().join(format!("penumbra-preset-list-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let store = crate::preset::store_at(&dir);
        let mut list = PresetList::default();
        let builtins = builtin().len();
        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        assert_eq!(list.presets_at(Some(&store), at(0.0)).len(), builtins);
        let mut mine = builtin()[0].clone();
        mine.name = "Mine".into();
        store.save(&mine, false).unwrap();
        // Within the second, the folder is not looked at again.
        assert_eq!(list.presets_at(Some(&store), at(0.5)).len(), builtins);
        // The viewer says when it wrote.
        list.changed();
        assert!(list.presets_at(Some(&store), at(0.6)).iter().any(|p| p.name == "Mine"));
        // A file changed from elsewhere shows a second later.
        std::fs::remove_file(store.path_for("Mine")).unwrap();
        assert_eq!(list.presets_at(Some(&store), at(0.9)).len(), builtins + 1, "not looked at yet");
        assert_eq!(list.presets_at(Some(&store), at(1.7)).len(), builtins, "a removed file leaves the list");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
