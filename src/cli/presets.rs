//! `penumbra presets`: list, show, export and import presets.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use penumbra::preset::{self, Preset, PresetModality, PresetStore};
use serde_json::json;
use std::path::PathBuf;

#[derive(Args)]
pub struct PresetsArgs {
    #[command(subcommand)]
    command: PresetsCommand,
}

#[derive(Subcommand)]
enum PresetsCommand {
    /// The built-in and user presets, grouped by modality.
    List {
        /// One JSON array of {name, modality, source, builtin}.
        #[arg(long)]
        json: bool,
    },
    /// A preset as penumbra JSON.
    Show { name: String },
    /// Write a preset to a file.
    Export {
        name: String,
        #[arg(long, value_enum, default_value_t = PresetFormat::Penumbra)]
        format: PresetFormat,
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
    /// Add every preset of a file (penumbra, 3D Slicer .xml/.vp/.vp.json,
    /// ParaView/VolView JSON) to the user presets.
    Import {
        file: PathBuf,
        /// Replace user presets of the same name (built-ins are never replaced).
        #[arg(long)]
        force: bool,
    },
}

fn store() -> Result<PresetStore> {
    PresetStore::user().context("no configuration folder: set HOME, XDG_CONFIG_HOME or PENUMBRA_CONFIG_DIR")
}

/// Built-ins and readable user presets, with a flag for built-ins; warnings for unreadable user files.
fn all_presets() -> Vec<(Preset, bool)> {
    let mut all: Vec<(Preset, bool)> = preset::builtin().iter().map(|p| (p.clone(), true)).collect();
    if let Some(store) = PresetStore::user() {
        for (path, p) in store.presets() {
            match p {
                Ok(p) => all.push((p, false)),
                Err(e) => eprintln!("warning: skipping user preset {}: {e}", path.display()),
            }
        }
    }
    all
}

/// A preset by name, or read from a file when `name_or_file` is one.
pub fn resolve(name_or_file: &str) -> Result<Preset> {
    let path = std::path::Path::new(name_or_file);
    if path.is_file() {
        let (mut presets, _) = preset::import_file(path)?;
        if presets.len() > 1 {
            eprintln!(
                "note: {} holds {} presets; using the first, '{}'",
                path.display(),
                presets.len(),
                presets[0].name
            );
        }
        return Ok(presets.swap_remove(0));
    }
    Ok(preset::find(name_or_file, PresetStore::user().as_ref())?)
}

pub fn run(args: PresetsArgs) -> Result<()> {
    match args.command {
        PresetsCommand::List { json } => list(json),
        PresetsCommand::Show { name } => {
            println!("{}", resolve(&name)?.to_json());
            Ok(())
        }
        PresetsCommand::Export { name, format, output, force } => {
            let p = resolve(&name)?;
            let (text, what) = match format {
                PresetFormat::Paraview => (preset::to_paraview_json(&p), "paraview"),
                PresetFormat::Penumbra => (p.to_json(), "penumbra"),
            };
            penumbra::io::write_atomically(&output, force, |out| std::io::Write::write_all(out, text.as_bytes()))?;
            eprintln!("wrote {} ({what})", output.display());
            Ok(())
        }
        PresetsCommand::Import { file, force } => {
            let (presets, format) = preset::import_file(&file)?;
            let store = store()?;
            let mut failures = 0;
            for p in &presets {
                match store.save(p, force) {
                    Ok(path) => eprintln!("imported '{}' → {}", p.name, path.display()),
                    Err(e) => {
                        eprintln!("not imported: {e}");
                        failures += 1;
                    }
                }
            }
            eprintln!(
                "{} of {} presets imported from {} ({format:?})",
                presets.len() - failures,
                presets.len(),
                file.display()
            );
            if failures > 0 {
                bail!("{failures} presets were not imported");
            }
            Ok(())
        }
    }
}

fn list(as_json: bool) -> Result<()> {
    let all = all_presets();
    if as_json {
        let items: Vec<_> = all
            .iter()
            .map(|(p, builtin)| json!({ "name": p.name, "modality": p.modality.name(), "source": p.source, "builtin": builtin, "mode": p.shading.mode.name() }))
            .collect();
        println!("{}", serde_json::to_string_pretty(&items)?);
        return Ok(());
    }
    for group in PresetModality::ALL {
        let members: Vec<&(Preset, bool)> = all.iter().filter(|(p, _)| p.modality == group).collect();
        if members.is_empty() {
            continue;
        }
        println!("{}", group.name());
        for (p, builtin) in members {
            println!("  {:<30} {:<8} {}", p.name, p.shading.mode.name(), if *builtin { "built-in" } else { "user" });
        }
    }
    Ok(())
}

/// `presets export --format`: penumbra's JSON or ParaView's colour map JSON.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum PresetFormat {
    Penumbra,
    Paraview,
}
