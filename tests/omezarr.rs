//! OME-Zarr (issue 21): reference stores written by ome-zarr-py
//! (tests/omezarr/, `scripts/make-omezarr-fixtures`) read with their dims,
//! spacing, levels, time points, channels and every value; penumbra's own
//! stores round-trip exactly and ome-zarr-py reads them; stores over HTTP
//! (Python's http.server, and a server that answers Range requests) open
//! the same as on disk; bad stores get clear errors.

mod common;

use glam::DVec3;
use penumbra::io::{self, LoadError, LoadOptions, SaveFormat};
use penumbra::volume::{Modality, Rescale, Volume, VoxelData, Warning};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/omezarr").join(name)
}

/// The value `scripts/make-omezarr-fixtures` wrote at (t, c, z, y, x).
fn expected(t: usize, c: usize, z: usize, y: usize, x: usize) -> f64 {
    ((x * 7 + y * 3 + z * 11 + t * 101 + c * 257) % 3000) as f64 - 1000.0
}

fn load(path: &Path, options: LoadOptions) -> Result<Volume, LoadError> {
    io::load(path, &options)
}

/// Options loading resolution level `l`.
fn level(l: usize) -> LoadOptions {
    LoadOptions { part: io::Part { level: Some(l), ..Default::default() }, ..Default::default() }
}

/// Options loading channel `c`.
fn channel(c: usize) -> LoadOptions {
    LoadOptions { part: io::Part { channel: Some(c), ..Default::default() }, ..Default::default() }
}

fn every_voxel(v: &Volume, value: impl Fn(usize, usize, usize) -> f64, what: &str) {
    let [nx, ny, nz] = v.dims();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                assert_eq!(v.stored(x, y, z), value(x, y, z), "{what}: voxel ({x}, {y}, {z})");
            }
        }
    }
}

fn assert_close(a: DVec3, b: DVec3, what: &str) {
    assert!((a - b).abs().max_element() < 1e-9, "{what}: {a} vs {b}");
}

#[test]
fn ome_zarr_py_stores_read_with_their_dims_spacing_levels_and_values() {
    for name in ["ct-anisotropic-v05.ome.zarr", "ct-anisotropic-v04.ome.zarr", "ct-sharded-v05.ome.zarr"] {
        let v = load(&fixture(name), LoadOptions::default()).unwrap();
        assert_eq!(v.dims(), [40, 30, 20], "{name}");
        assert_close(v.spacing_mm(), DVec3::new(0.5, 0.7, 2.5), name);
        assert_close(v.origin_mm(), DVec3::ZERO, name);
        assert!(v.warnings().is_empty(), "{name}: {:?}", v.warnings());
        every_voxel(&v, |x, y, z| expected(0, 0, z, y, x), name);
        let (levels, loaded) = v.levels();
        let dims: Vec<[usize; 3]> = levels.iter().map(|l| l.dims).collect();
        assert_close(DVec3::from(levels[1].spacing_mm), DVec3::new(1.0, 1.4, 5.0), name);
        if name.contains("sharded") {
            assert_eq!((dims, loaded), (vec![[40, 30, 20], [20, 15, 10]], 0), "{name}");
            continue;
        }
        assert_eq!((dims, loaded), (vec![[40, 30, 20], [20, 15, 10], [10, 7, 5], [5, 3, 2]], 0), "{name}");

        // A level asked for: its dims, spacing and translation (µm → mm).
        let l2 = load(&fixture(name), level(2)).unwrap();
        assert_eq!(l2.dims(), [10, 7, 5], "{name}");
        assert_close(l2.spacing_mm(), DVec3::new(2.0, 3.0, 10.0), name);
        assert_close(l2.origin_mm(), DVec3::new(0.75, 1.15, 3.75), name);
        let (lo, hi) = (v.stored_range(), l2.stored_range());
        assert!(hi.min >= lo.min && hi.max <= lo.max, "{name}: level 2's values come from level 0's");
        let e = load(&fixture(name), level(4)).unwrap_err();
        assert!(e.to_string().contains("level 4 does not exist: the store has 4 (0–3)"), "{e}");

        // The finest level that fits the memory ceiling, with a warning;
        // none fitting is refused.
        let small = load(&fixture(name), LoadOptions { max_bytes: Some(10_000), ..Default::default() }).unwrap();
        assert_eq!(small.dims(), [20, 15, 10], "{name}");
        assert!(
            small.warnings().iter().any(|w| matches!(w, Warning::CoarserLevel { level: 1, .. })),
            "{name}: {:?}",
            small.warnings()
        );
        let e = load(&fixture(name), LoadOptions { max_bytes: Some(40), ..Default::default() }).unwrap_err();
        assert!(matches!(e, LoadError::TooLarge { .. }), "{e}");
    }

    let us = fixture("us-time-v04.ome.zarr");
    for t in 0..3 {
        let v = load(&us, LoadOptions { time_point: Some(t), ..Default::default() }).unwrap();
        assert_eq!(v.dims(), [20, 16, 12]);
        assert_close(v.spacing_mm(), DVec3::new(0.2, 0.3, 0.4), "us");
        assert_eq!((v.time().index, v.time().count), (t, 3));
        let times = v.time().times_s.clone().unwrap();
        assert!(times.iter().zip([0.0, 0.05, 0.1]).all(|(a, b)| (a - b).abs() < 1e-12), "{times:?}");
        every_voxel(&v, |x, y, z| (expected(t, 0, z, y, x) as i64).rem_euclid(256) as f64, "us");
    }
    let e = load(&us, LoadOptions { time_point: Some(3), ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("time point 3 does not exist: the store holds 3"), "{e}");

    // A 2D image: one slice, its y and x.
    let flat = load(&fixture("slice-2d-v05.ome.zarr"), LoadOptions::default()).unwrap();
    assert_eq!(flat.dims(), [40, 30, 1]);
    assert_close(flat.spacing_mm(), DVec3::new(0.25, 0.5, 1.0), "2D");
    every_voxel(&flat, |x, y, _| (expected(0, 0, 0, y, x) as i64).rem_euclid(256) as f64, "2D");

    let channels = fixture("channels-no-unit-v05.ome.zarr");
    let e = load(&channels, LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("has 2 channels: choose one with --channel (0–1)"), "{e}");
    assert!(e.to_string().contains("channels-no-unit-v05.ome.zarr"), "the error names the store: {e}");
    let v = load(&channels, channel(1)).unwrap();
    assert_eq!(v.dims(), [12, 10, 8]);
    every_voxel(&v, |x, y, z| expected(0, 1, z, y, x) + 1000.0, "channel 1");
    assert_eq!(v.warnings(), [Warning::NoUnit { axes: vec!["z".into(), "y".into(), "x".into()] }]);
    let e = load(&channels, channel(2)).unwrap_err();
    assert!(e.to_string().contains("channel 2 does not exist"), "{e}");
}

/// An oblique, rescaled CT-like volume whose every voxel differs.
fn oblique_ct(dims: [usize; 3]) -> Volume {
    let [nx, ny, nz] = dims;
    let values: Vec<u16> = (0..nx * ny * nz).map(|i| ((i * 37) % 4000) as u16).collect();
    let rotation = glam::DMat3::from_rotation_z(0.3) * glam::DMat3::from_rotation_x(-0.2);
    let spacing = DVec3::new(0.8, 0.9, 1.7);
    let m = glam::DAffine3::from_mat3_translation(
        rotation * glam::DMat3::from_diagonal(spacing),
        DVec3::new(-12.5, 30.0, 7.25),
    );
    Volume::new(dims, VoxelData::U16(values), m)
        .unwrap()
        .with_rescale(Rescale { slope: 1.0, intercept: -1024.0 })
        .with_modality(Modality::Ct)
}

#[test]
fn penumbras_stores_round_trip_exactly_with_a_mean_pyramid() {
    let dir = tempfile::tempdir().unwrap();
    let original = oblique_ct([150, 90, 40]);
    let path = dir.path().join("ct.ome.zarr");
    io::save(&original, &path, SaveFormat::OmeZarr, false).unwrap();
    let back = load(&path, LoadOptions::default()).unwrap();
    assert_eq!(back.dims(), original.dims());
    assert_eq!(back.modality(), Modality::Ct);
    assert!(back.warnings().is_empty(), "{:?}", back.warnings());
    every_voxel(&back, |x, y, z| original.value(x, y, z), "level 0 holds the physical values");
    for corner in [DVec3::ZERO, DVec3::new(149.0, 89.0, 39.0), DVec3::new(3.0, 50.0, 20.0)] {
        let (a, b) = (original.world_from_index(), back.world_from_index());
        assert_close(a.transform_point3(corner), b.transform_point3(corner), "the patient frame");
    }
    let (levels, _) = back.levels();
    let dims: Vec<[usize; 3]> = levels.iter().map(|l| l.dims).collect();
    assert_eq!(dims, [[150, 90, 40], [75, 45, 40], [38, 45, 40]]);

    // Level 2: x halved twice, y once; each voxel the mean of those it
    // covers, placed at their centre.
    let l2 = load(&path, level(2)).unwrap();
    let mean = |x: usize, y: usize, z: usize| {
        let xs = (4 * x)..(4 * x + 4).min(150);
        let ys = (2 * y)..(2 * y + 2);
        let values: Vec<f64> =
            xs.flat_map(|i| ys.clone().map(move |j| (i, j))).map(|(i, j)| original.value(i, j, z)).collect();
        values.iter().sum::<f64>() / values.len() as f64
    };
    let [nx, ny, nz] = l2.dims();
    for z in (0..nz).step_by(7) {
        for y in (0..ny).step_by(5) {
            for x in 0..nx {
                // Level 1 rounds its means, level 2 the means of those.
                let got = l2.stored(x, y, z);
                assert!((got - mean(x, y, z)).abs() <= 1.0, "level 2 ({x}, {y}, {z}): {got} vs {}", mean(x, y, z));
            }
        }
    }
    let centre = original.world_from_index().transform_point3(DVec3::new(1.5, 0.5, 0.0));
    assert_close(l2.world_from_index().transform_point3(DVec3::ZERO), centre, "level 2's first voxel");

    // Never over an existing store without asking; with --force, replaced whole.
    let e = io::save(&original, &path, SaveFormat::OmeZarr, false).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");
    let small = oblique_ct([10, 9, 8]);
    io::save(&small, &path, SaveFormat::OmeZarr, true).unwrap();
    assert_eq!(load(&path, LoadOptions::default()).unwrap().dims(), [10, 9, 8]);
    assert!(!path.join("s1").exists(), "the old store's levels are gone");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["ct.ome.zarr"], "no temporary folder is left behind");
}

/// A Python with ome-zarr-py: `PENUMBRA_PYTHON` (.ci/run makes a venv),
/// else `python3` if it imports `ome_zarr`; `None` with SKIPPED printed
/// (a failure under PENUMBRA_REQUIRE_TOOLS).
fn python_with_ome_zarr(test: &str) -> Option<PathBuf> {
    let python = std::env::var_os("PENUMBRA_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from);
    let imports = std::process::Command::new(&python)
        .args(["-c", "import ome_zarr, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !imports {
        assert!(
            std::env::var_os("PENUMBRA_REQUIRE_TOOLS").is_none(),
            "{test}: {} cannot import ome_zarr, and PENUMBRA_REQUIRE_TOOLS is set (.ci/run installs it in a venv)",
            python.display()
        );
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: no Python with ome-zarr-py (set PENUMBRA_PYTHON, or pip install ome-zarr)"
        );
        return None;
    }
    Some(python)
}

/// ome-zarr-py's reader on a penumbra store: the levels' shapes, axes,
/// units, scales and translations as written; level 0 the raw voxels
/// beside it, level 1 numpy's mean of level 0 (rounded half away from 0).
const READ_BACK: &str = r#"
import json, sys
import numpy as np
from ome_zarr.io import parse_url
from ome_zarr.reader import Reader
store, raw, want = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
image = list(Reader(parse_url(store))())[0]
shapes = [list(d.shape) for d in image.data]
assert shapes == want["shapes"], (shapes, want["shapes"])
axes = image.metadata["axes"]
assert [a["name"] for a in axes] == ["z", "y", "x"], axes
assert all(a["unit"] == "millimeter" and a["type"] == "space" for a in axes), axes
for level, transforms in enumerate(image.metadata["coordinateTransformations"]):
    scale = [t for t in transforms if t["type"] == "scale"][0]["scale"]
    assert np.allclose(scale, want["scales"][level]), (level, scale)
level0 = np.asarray(image.data[0])
assert level0.dtype == np.int16, level0.dtype
assert np.array_equal(level0, np.fromfile(raw, dtype="<i2").reshape(level0.shape)), "level 0"
z, y, x = level0.shape
pairs = level0.astype(np.float64).reshape(z, y // 2, 2, x // 2, 2).mean(axis=(2, 4))
mean = np.sign(pairs) * np.floor(np.abs(pairs) + 0.5)
assert np.array_equal(np.asarray(image.data[1]), mean.astype(np.int16)), "level 1"
print("ome-zarr-py read it")
"#;

#[test]
fn ome_zarr_py_reads_penumbras_stores() {
    const TEST: &str = "ome_zarr_py_reads_penumbras_stores";
    let Some(python) = python_with_ome_zarr(TEST) else { return };
    let dir = tempfile::tempdir().unwrap();
    let volume = oblique_ct([130, 100, 30]);
    let path = dir.path().join("ct.ome.zarr");
    io::save(&volume, &path, SaveFormat::OmeZarr, false).unwrap();
    let physical: Vec<u8> = (0..130 * 100 * 30)
        .flat_map(|i| ((volume.value(i % 130, (i / 130) % 100, i / 13000)) as i16).to_le_bytes())
        .collect();
    let raw = dir.path().join("level0.raw");
    std::fs::write(&raw, physical).unwrap();
    let s = volume.spacing_mm();
    let want = serde_json::json!({
        "shapes": [[30, 100, 130], [30, 50, 65], [30, 50, 33]],
        "scales": [[s.z, s.y, s.x], [s.z, 2.0 * s.y, 2.0 * s.x], [s.z, 2.0 * s.y, 4.0 * s.x]],
    });
    let out = std::process::Command::new(&python)
        .args(["-c", READ_BACK])
        .arg(&path)
        .arg(&raw)
        .arg(want.to_string())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

/// A static file server for `root` on 127.0.0.1 that answers Range
/// requests with 206 and logs each request's path and range.
/// Each request's path and Range header.
type RequestLog = Arc<Mutex<Vec<(String, Option<String>)>>>;

fn range_server(root: PathBuf) -> (String, RequestLog) {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let log = Arc::new(Mutex::new(Vec::new()));
    let seen = log.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let (root, seen) = (root.clone(), seen.clone());
            std::thread::spawn(move || {
                let mut head = Vec::new();
                let mut byte = [0u8];
                while !head.ends_with(b"\r\n\r\n") && stream.read(&mut byte).is_ok_and(|n| n == 1) {
                    head.push(byte[0]);
                }
                let head = String::from_utf8_lossy(&head).to_string();
                let path = head.split_whitespace().nth(1).unwrap_or("/").to_string();
                let range = head
                    .lines()
                    .find_map(|l| l.strip_prefix("Range: bytes=").or_else(|| l.strip_prefix("range: bytes=")))
                    .map(str::to_string);
                seen.lock().unwrap().push((path.clone(), range.clone()));
                let answer = match std::fs::read(root.join(path.trim_start_matches('/'))) {
                    Err(_) => b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n".to_vec(),
                    Ok(body) => {
                        let (status, part) = match range.as_deref().map(|r| r.split_once('-').unwrap()) {
                            None => ("200 OK", body.clone()),
                            Some(("", n)) => {
                                ("206 Partial Content", body[body.len() - n.parse::<usize>().unwrap()..].to_vec())
                            }
                            Some((a, "")) => ("206 Partial Content", body[a.parse::<usize>().unwrap()..].to_vec()),
                            Some((a, b)) => (
                                "206 Partial Content",
                                body[a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap()].to_vec(),
                            ),
                        };
                        let mut out =
                            format!("HTTP/1.1 {status}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n", part.len())
                                .into_bytes();
                        out.extend_from_slice(&part);
                        out
                    }
                };
                let _ = stream.write_all(&answer);
            });
        }
    });
    (format!("http://127.0.0.1:{port}"), log)
}

fn assert_same(a: &Volume, b: &Volume, what: &str) {
    assert_eq!(a.dims(), b.dims(), "{what}");
    assert_eq!(a.voxels(), b.voxels(), "{what}");
    assert_eq!(a.world_from_index(), b.world_from_index(), "{what}");
    assert_eq!(a.levels(), b.levels(), "{what}");
    assert_eq!(a.time(), b.time(), "{what}");
}

#[test]
fn stores_over_http_open_the_same_as_on_disk() {
    let root = fixture("");
    // Python's http.server: a plain static server (no Range support).
    if let Some(python) = common::tool("python3", "stores_over_http_open_the_same_as_on_disk") {
        let log = tempfile::NamedTempFile::new().unwrap();
        let mut server = std::process::Command::new(python)
            .args(["-u", "-m", "http.server", "0", "--bind", "127.0.0.1", "--directory"])
            .arg(&root)
            .stdout(std::process::Stdio::piped())
            .stderr(log.reopen().unwrap())
            .spawn()
            .unwrap();
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(server.stdout.take().unwrap()), &mut line).unwrap();
        let port: u16 = line.split("port ").nth(1).and_then(|p| p.split_whitespace().next()).unwrap().parse().unwrap();
        for name in [
            "ct-anisotropic-v04.ome.zarr",
            "us-time-v04.ome.zarr",
            "ct-anisotropic-v05.ome.zarr",
            "ct-sharded-v05.ome.zarr",
        ] {
            let url = format!("http://127.0.0.1:{port}/{name}");
            let options =
                || LoadOptions { time_point: Some(1).filter(|_| name.starts_with("us")), ..Default::default() };
            let remote = load(Path::new(&url), options()).unwrap();
            assert_same(&remote, &load(&fixture(name), options()).unwrap(), &url);
        }
        let _ = server.kill();
        let _ = server.wait();
        // It ignores Range: each shard is fetched once, its inner chunks cut from it.
        let requests = std::fs::read_to_string(log.path()).unwrap();
        let shards: Vec<&str> = requests
            .lines()
            .filter_map(|l| l.split('"').nth(1))
            .filter(|r| r.contains("/ct-sharded-v05.ome.zarr/s0/c/"))
            .collect();
        let distinct: std::collections::BTreeSet<&&str> = shards.iter().collect();
        assert!(!shards.is_empty() && shards.len() == distinct.len(), "shards fetched again: {shards:?}");
    }

    // A server answering Range requests, with a chunk missing: the same
    // voxels, the missing chunk's the fill value.
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("ct.ome.zarr");
    copy_dir(&fixture("ct-anisotropic-v04.ome.zarr"), &store);
    std::fs::remove_file(store.join("s0/0/0/0")).unwrap();
    let (base, log) = range_server(dir.path().to_path_buf());
    let url = format!("{base}/ct.ome.zarr/");
    let remote = load(Path::new(&url), LoadOptions::default()).unwrap();
    let local = load(&store, LoadOptions::default()).unwrap();
    assert_same(&remote, &local, &url);
    every_voxel(&remote, |x, y, z| if x < 16 && y < 16 && z < 8 { 0.0 } else { expected(0, 0, z, y, x) }, &url);
    assert!(log.lock().unwrap().iter().any(|(p, _)| p == "/ct.ome.zarr/s0/0/0/0"), "the missing chunk was asked for");

    // A sharded store: the shard indexes and inner chunks fetched by range.
    let url = format!("{base}/sharded.ome.zarr");
    copy_dir(&fixture("ct-sharded-v05.ome.zarr"), &dir.path().join("sharded.ome.zarr"));
    let remote = load(Path::new(&url), LoadOptions::default()).unwrap();
    assert_same(&remote, &load(&fixture("ct-sharded-v05.ome.zarr"), LoadOptions::default()).unwrap(), &url);
    every_voxel(&remote, |x, y, z| expected(0, 0, z, y, x), &url);
    let ranged =
        log.lock().unwrap().iter().filter(|(p, r)| p.starts_with("/sharded.ome.zarr/s0/c/") && r.is_some()).count();
    assert!(ranged > 0, "the shards were read by range: {:?}", log.lock().unwrap());

    // Failures name the URL and say what happened.
    let e = load(Path::new(&format!("{base}/nothing.zarr")), LoadOptions::default()).unwrap_err();
    assert!(
        e.to_string().contains(&format!("{base}/nothing.zarr")) && e.to_string().contains("not a Zarr group"),
        "{e}"
    );
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("http://127.0.0.1:{closed}/ct.ome.zarr");
    let e = load(Path::new(&url), LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains(&url) && e.to_string().contains("connection refused"), "{e}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// Rewrites the JSON file at `path` with `edit`.
fn edit_json(path: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(path, serde_json::to_vec(&v).unwrap()).unwrap();
}

#[test]
fn bad_stores_get_clear_errors_naming_the_store() {
    type Damage = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Damage, &str)> = vec![
        (
            "an unread data type",
            Box::new(|s| edit_json(&s.join("s0/.zarray"), |v| v["dtype"] = "<i8".into())),
            "level 's0': data type int64 is not read",
        ),
        (
            "a level of another type",
            Box::new(|s| edit_json(&s.join("s1/.zarray"), |v| v["dtype"] = "<i4".into())),
            "differs from the finer levels'",
        ),
        (
            "absurd chunks",
            Box::new(|s| {
                edit_json(&s.join("s0/.zarray"), |v| v["chunks"] = serde_json::json!([100000, 100000, 100000]));
            }),
            "too large to decode",
        ),
        (
            "chunks that are not the size the metadata says",
            Box::new(|s| edit_json(&s.join("s0/.zarray"), |v| v["chunks"] = serde_json::json!([8, 16, 17]))),
            "level 's0', voxels [0..8, 0..30, 0..40]: the size of a decoded chunk is 4096, expected 4352",
        ),
        (
            "axes the arrays do not have",
            Box::new(|s| {
                edit_json(&s.join(".zattrs"), |v| {
                    let m = &mut v["multiscales"][0];
                    m["axes"].as_array_mut().unwrap().insert(0, serde_json::json!({"name": "t", "type": "time"}));
                    for d in m["datasets"].as_array_mut().unwrap() {
                        for t in d["coordinateTransformations"].as_array_mut().unwrap() {
                            let key = t["type"].as_str().unwrap().to_string();
                            t[&key].as_array_mut().unwrap().insert(0, 1.0.into());
                        }
                    }
                });
            }),
            "the array has 3 dimensions but the metadata names 4 axes",
        ),
        (
            "a corrupt chunk",
            Box::new(|s| std::fs::write(s.join("s0/1/0/0"), b"not blosc").unwrap()),
            "level 's0', voxels [8..16, 0..30, 0..40]: blosc encoded value is invalid",
        ),
        ("no multiscales", Box::new(|s| std::fs::write(s.join(".zattrs"), b"{}").unwrap()), "no OME-Zarr multiscales"),
        ("no group", Box::new(|s| std::fs::remove_file(s.join(".zgroup")).unwrap()), "not a Zarr group"),
        ("a level that is not there", Box::new(|s| std::fs::remove_dir_all(s.join("s3")).unwrap()), "level 's3'"),
    ];
    for (what, damage, expected) in cases {
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("bad.ome.zarr");
        copy_dir(&fixture("ct-anisotropic-v04.ome.zarr"), &store);
        damage(&store);
        let e = load(&store, LoadOptions::default()).unwrap_err().to_string();
        assert!(e.contains(&store.display().to_string()) && e.contains(expected), "{what}: {e}");
    }
}

#[test]
fn the_commands_take_and_write_stores() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (nrrd, store, png, again) = (path("head.nrrd"), path("head-store"), path("head.png"), path("again.nrrd"));
    penumbra_ok(&["phantom", "shepp-logan", "--size", "80", "-o", &nrrd]);
    // `--format ome-zarr` names the format whatever the folder is called.
    penumbra_ok(&["convert", &nrrd, "-o", &store, "--format", "ome-zarr"]);
    let (out, _) = penumbra_ok(&["info", "--json", &store]);
    let info: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        info["levels"],
        serde_json::json!([
            {"dims": [80, 80, 80], "spacing_mm": info["spacing_mm"]},
            {"dims": [40, 40, 40], "spacing_mm": info["levels"][1]["spacing_mm"]},
        ])
    );
    assert_eq!((info["level"].as_u64(), info["modality"].as_str()), (Some(0), Some("CT")));
    penumbra_ok(&["render", &store, "-o", &png, "--size", "64x64", "--backend", "cpu"]);
    assert!(image::open(&png).is_ok(), "render wrote an image");
    // And back: the NRRD from the store equals the first.
    penumbra_ok(&["convert", &store, "-o", &again]);
    let (a, b) = (
        load(Path::new(&nrrd), LoadOptions::default()).unwrap(),
        load(Path::new(&again), LoadOptions::default()).unwrap(),
    );
    assert_eq!((a.dims(), a.world_from_index()), (b.dims(), b.world_from_index()));
    every_voxel(&b, |x, y, z| a.value(x, y, z), "NRRD → OME-Zarr → NRRD");
}

/// Runs `penumbra args`, which must succeed within two minutes: its stdout and stderr.
fn penumbra_ok(args: &[&str]) -> (String, String) {
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_ref()).collect();
    let (code, out, err) = common::run(&args, std::time::Duration::from_secs(120));
    assert_eq!(code, Some(0), "penumbra {args:?}: {err}");
    (out, err)
}

#[test]
fn a_slice_of_a_store_reads_only_the_chunks_the_plane_crosses() {
    let dir = tempfile::tempdir().unwrap();
    let volume = oblique_ct([150, 90, 200]);
    let store = dir.path().join("ct.ome.zarr");
    io::save(&volume, &store, SaveFormat::OmeZarr, false).unwrap();
    let nrrd = dir.path().join("ct.nrrd");
    io::save(&volume, &nrrd, SaveFormat::Nrrd, false).unwrap();
    let slice = |input: &str, extra: &[&str], out: &str| {
        let out = dir.path().join(out);
        let mut args = vec!["slice", input, "-o", out.to_str().unwrap(), "--size", "200x160", "--backend", "cpu"];
        args.extend_from_slice(extra);
        let (_, err) = penumbra_ok(&args);
        (image::open(&out).unwrap().to_rgba8(), err)
    };
    let planes: [&[&str]; 4] = [
        &["--window", "400/40"],
        &["--plane", "sagittal", "--index", "10", "--window", "400/40"],
        &["--plane", "oblique:1,1,1", "--slab-mm", "6", "--window", "400/40"],
        &["--plane", "coronal", "--at-mm", "-500", "--window", "400/40"],
    ];
    for (i, plane) in planes.iter().enumerate() {
        let (lazy, said) = slice(store.to_str().unwrap(), plane, &format!("lazy{i}.png"));
        let (whole, _) = slice(nrrd.to_str().unwrap(), plane, &format!("whole{i}.png"));
        assert!(said.contains("the plane's chunks"), "{said}");
        assert_eq!(lazy, whole, "{plane:?}: the store's slice is the whole volume's");
    }

    // Over HTTP: an axial slice through the middle asks for one row of chunks.
    let (base, log) = range_server(dir.path().to_path_buf());
    let url = format!("{base}/ct.ome.zarr");
    let (remote, _) = slice(&url, planes[0], "remote.png");
    assert_eq!(remote, slice(nrrd.to_str().unwrap(), planes[0], "whole-again.png").0);
    let chunks: std::collections::BTreeSet<String> =
        log.lock().unwrap().iter().map(|(p, _)| p.clone()).filter(|p| p.contains("/s0/c/")).collect();
    // Level 0 has 3 × 2 × 4 chunks of 64³; the plane lies in z chunk 1.
    assert_eq!(chunks.len(), 6, "{chunks:?}");
    assert!(chunks.iter().all(|c| c.contains("/s0/c/1/")), "{chunks:?}");
}
