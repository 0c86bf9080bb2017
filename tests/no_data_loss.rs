//! Nothing the user had is changed: loading, rendering, slicing and
//! converting leave the source folder exactly as it was (no file added,
//! none modified), and no output replaces an existing file without --force.

mod common;

use penumbra::io::dicom::{DicomWriteOptions, write_series};
use penumbra::io::{SaveFormat, save};
use penumbra::phantom::PhantomKind;
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// Every file under `dir`: its bytes and modification time.
fn snapshot(dir: &Path) -> BTreeMap<String, (Vec<u8>, SystemTime)> {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let modified = std::fs::metadata(&path).unwrap().modified().unwrap();
                files.insert(path.display().to_string(), (std::fs::read(&path).unwrap(), modified));
            }
        }
    }
    files
}

fn run(args: &[&str], limit: Duration) -> (Option<i32>, String) {
    let args: Vec<&OsStr> = args.iter().map(OsStr::new).collect();
    let (code, _, stderr) = common::run(&args, limit);
    (code, stderr)
}

fn succeeds(args: &[&str]) {
    let (code, stderr) = run(args, Duration::from_secs(120));
    assert_eq!(code, Some(0), "penumbra {args:?}: {stderr}");
}

fn text(path: &Path) -> &str {
    path.to_str().expect("temporary paths are UTF-8")
}

#[test]
fn reading_leaves_the_source_folder_untouched() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let volume = PhantomKind::ShadowScene.generate([24, 24, 12]);
    let series = data.path().join("series");
    write_series(&volume, &series, &DicomWriteOptions::default(), false).unwrap();
    save(&volume, &data.path().join("v.nrrd"), SaveFormat::Nrrd, false).unwrap();
    save(&volume, &data.path().join("v.mha"), SaveFormat::MetaImage, false).unwrap();
    let before = snapshot(data.path());
    std::thread::sleep(Duration::from_millis(20));
    for input in [series.clone(), data.path().join("v.nrrd"), data.path().join("v.mha")] {
        let i = text(&input);
        let o = |name: &str| out.path().join(name).display().to_string();
        succeeds(&["info", i]);
        succeeds(&["render", i, "--size", "32x24", "-o", &o("r.png"), "--force"]);
        succeeds(&["slice", i, "--size", "32x32", "-o", &o("s.png"), "--force"]);
        succeeds(&["convert", i, "-o", &o("c.nrrd"), "--force"]);
        penumbra::io::load(&input, &Default::default()).unwrap();
    }
    assert!(before == snapshot(data.path()), "the source folder changed");
}

#[test]
fn no_output_replaces_a_file_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("v.nrrd");
    save(&PhantomKind::ShadowScene.generate([16, 16, 16]), &input, SaveFormat::Nrrd, false).unwrap();
    let precious = dir.path().join("precious");
    std::fs::create_dir(&precious).unwrap();
    for (name, command) in [("r.png", "render"), ("s.png", "slice"), ("c.nrrd", "convert"), ("series", "convert")] {
        let target = precious.join(name);
        if name == "series" {
            std::fs::create_dir(&target).unwrap();
            std::fs::write(target.join("note.txt"), b"mine").unwrap();
        } else {
            std::fs::write(&target, b"mine").unwrap();
        }
        let before = snapshot(&precious);
        let mut args = vec![command, text(&input), "-o", text(&target)];
        if name == "series" {
            args.extend(["--format", "dicom"]);
        }
        let (code, stderr) = run(&args, Duration::from_secs(60));
        assert_eq!(code, Some(1), "{command} onto {name}: {stderr}");
        assert!(stderr.contains("--force"), "{command} onto {name}: {stderr}");
        assert!(before == snapshot(&precious), "{command} changed {name}");
    }
}
