//! `penumbra presets …` and `render --preset` end to end, with a private
//! configuration folder.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

fn presets(config: &Path, args: &[&OsStr]) -> (Option<i32>, String, String) {
    let mut cmd = common::penumbra();
    cmd.env("PENUMBRA_CONFIG_DIR", config).arg("presets").args(args);
    common::run_command(&mut cmd, Duration::from_secs(60))
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

#[test]
fn list_json_groups_every_builtin() {
    let config = tempfile::tempdir().unwrap();
    let (code, out, err) = presets(config.path(), &[os("list"), os("--json")]);
    assert_eq!(code, Some(0), "{err}");
    let list: Vec<serde_json::Value> = serde_json::from_str(&out).unwrap();
    assert!(list.len() >= 20);
    for item in &list {
        for key in ["name", "modality", "source", "builtin"] {
            assert!(item.get(key).is_some(), "{key} in {item}");
        }
    }
    let (_, text, _) = presets(config.path(), &[os("list")]);
    for group in ["CT", "CTA", "MR", "US", "micro-CT"] {
        assert!(text.lines().any(|l| l == group), "group {group} in:\n{text}");
    }
}

#[test]
fn export_import_show_and_never_clobber() {
    let config = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let file = work.path().join("bone.json");
    let (code, _, err) = presets(config.path(), &[os("export"), os("CT Bone"), os("-o"), file.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    // Its name is a built-in's (3D Slicer's "CT-Bone" is another name): importing it as it is must be refused.
    let (code, _, err) = presets(config.path(), &[os("import"), file.as_os_str()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("built-in"), "{err}");
    // Renamed, it imports once; again only with --force.
    let text = std::fs::read_to_string(&file).unwrap().replace("\"CT Bone\"", "\"My Bone\"");
    std::fs::write(&file, text).unwrap();
    let (code, _, err) = presets(config.path(), &[os("import"), file.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let (code, _, err) = presets(config.path(), &[os("import"), file.as_os_str()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--force"), "{err}");
    let (code, _, err) = presets(config.path(), &[os("import"), file.as_os_str(), os("--force")]);
    assert_eq!(code, Some(0), "{err}");
    let (code, out, _) = presets(config.path(), &[os("show"), os("my bone")]);
    assert_eq!(code, Some(0));
    assert!(out.contains("\"My Bone\""));
    let (_, out, _) = presets(config.path(), &[os("list"), os("--json")]);
    assert!(out.contains("\"My Bone\"") && out.contains("\"builtin\": false"));
    // Export never overwrites without --force.
    let (code, _, err) = presets(
        config.path(),
        &[os("export"), os("CT Bone"), os("--format"), os("paraview"), os("-o"), file.as_os_str()],
    );
    assert_eq!(code, Some(1));
    assert!(err.contains("already exists"), "{err}");
    let (code, _, _) = presets(config.path(), &[os("show"), os("No Such Preset")]);
    assert_eq!(code, Some(1));
}

/// A misspelt mode, fall-off or light frame is refused, naming the file,
/// the field and the names it takes — not read as the default.
#[test]
fn a_misspelt_name_is_refused_naming_the_field() {
    let config = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let file = work.path().join("bone.json");
    let (code, _, err) = presets(config.path(), &[os("export"), os("CT Bone"), os("-o"), file.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let exported = std::fs::read_to_string(&file).unwrap().replace("\"CT Bone\"", "\"My Bone\"");
    for (field, good, bad, names) in [
        ("light.falloff", "\"falloff\": \"linear\"", "\"falloff\": \"gaussain\"", "linear, gaussian"),
        ("shading.mode", "\"mode\": \"mdos\"", "\"mode\": \"mdoss\"", "mdos, dos, slicing"),
        ("light.frame", "\"frame\": \"camera\"", "\"frame\": \"patiant\"", "camera, patient"),
    ] {
        assert!(exported.contains(good), "{good} in the exported preset:\n{exported}");
        std::fs::write(&file, exported.replace(good, bad)).unwrap();
        let (code, _, err) = presets(config.path(), &[os("import"), file.as_os_str()]);
        assert_eq!(code, Some(1), "{field}: {err}");
        assert!(err.contains("bone.json") && err.contains(field) && err.contains(names), "{field}: {err}");
    }
    let (_, out, _) = presets(config.path(), &[os("list"), os("--json")]);
    assert!(!out.contains("\"My Bone\""), "nothing was imported");
}

#[test]
fn slicer_file_imports_every_preset() {
    let Some(data) = common::shared_data("cli_presets_slicer") else { return };
    let config = tempfile::tempdir().unwrap();
    let (code, _, err) = presets(config.path(), &[os("import"), data.join("presets/slicer-presets.xml").as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("31 of 31 presets imported"), "{err}");
    assert_eq!(std::fs::read_dir(config.path().join("presets")).unwrap().count(), 31);
}

#[test]
fn render_with_a_preset_by_name_or_file() {
    let config = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let png = work.path().join("r.png");
    let render = |preset: &OsStr| {
        let mut cmd = common::penumbra();
        cmd.env("PENUMBRA_CONFIG_DIR", config.path()).args([
            os("render"),
            os("--phantom"),
            os("ultrasound"),
            os("--phantom-size"),
            os("32"),
            os("--size"),
            os("64x48"),
            os("--preset"),
            preset,
            os("-o"),
            png.as_os_str(),
            os("--force"),
        ]);
        common::run_command(&mut cmd, Duration::from_secs(120))
    };
    let (code, _, err) = render(os("US Generic"));
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("preset: US Generic (US)"), "{err}");
    let file = work.path().join("us.json");
    let (code, _, _) = presets(config.path(), &[os("export"), os("US Fetal"), os("-o"), file.as_os_str()]);
    assert_eq!(code, Some(0));
    let (code, _, err) = render(file.as_os_str());
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("preset: US Fetal"), "{err}");
    let (code, _, err) = render(os("nonexistent preset"));
    assert_eq!(code, Some(1));
    assert!(err.contains("no preset named"), "{err}");
}
