//! `penumbra slice` end to end: planes, positions, windows, slabs, both
//! backends, and clear errors for bad arguments.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

fn slice(args: &[&str]) -> (Option<i32>, String) {
    let args: Vec<&OsStr> = std::iter::once("slice").chain(args.iter().copied()).map(OsStr::new).collect();
    let (code, _, err) = common::run(&args, Duration::from_secs(60));
    (code, err)
}

fn png(path: &Path) -> image::RgbaImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8()
}

#[test]
fn every_plane_writes_an_annotated_png_of_the_requested_size() {
    let dir = tempfile::tempdir().unwrap();
    for plane in ["axial", "coronal", "sagittal", "oblique:0.2,-0.3,1"] {
        let out = dir.path().join(format!("{}.png", plane.replace([':', ','], "_")));
        let (code, err) = slice(&[
            "--phantom",
            "shepp-logan",
            "--phantom-size",
            "48",
            "--plane",
            plane,
            "--size",
            "200x150",
            "--window",
            "200/40",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, Some(0), "{plane}: {err}");
        assert!(err.contains("left R right L") || plane == "sagittal", "{plane}: {err}");
        let img = png(&out);
        assert_eq!(img.dimensions(), (200, 150));
        // The annotation colour is there (letters, scale bar), and the head too.
        assert!(img.pixels().any(|p| p.0 == [255, 220, 80, 255]), "{plane}: no annotations");
        assert!(img.pixels().filter(|p| p[0] > 100 && p[0] == p[2]).count() > 1000, "{plane}: no head");
    }
}

#[test]
fn index_at_mm_slab_and_backends_agree_with_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec!["--phantom", "shepp-logan", "--phantom-size", "48", "--size", "96x96", "--no-annotations"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out.to_str().unwrap()]);
        let (code, err) = slice(&args);
        assert_eq!(code, Some(0), "{extra:?}: {err}");
        (png(&out), err)
    };
    // Index 24 of 48 is the plane at z = 0.5 voxel above the centre.
    let v = penumbra::phantom::PhantomKind::SheppLogan.generate([48, 48, 48]);
    let z = v.world_from_index().transform_point3(glam::DVec3::new(0.0, 0.0, 24.0)).z;
    let (by_index, _) = run("index.png", &["--index", "24", "--backend", "cpu"]);
    let (by_mm, _) = run("mm.png", &["--at-mm", &z.to_string(), "--backend", "cpu"]);
    assert_eq!(by_index, by_mm, "--index 24 and --at-mm {z} are the same plane");
    if common::render::gpu_context("index_at_mm_slab_and_backends_agree_with_the_library").is_some() {
        let (gpu, err) = run("gpu.png", &["--index", "24", "--backend", "gpu"]);
        assert!(err.contains("backend: GPU"), "{err}");
        let d = common::render::difference(&gpu, &by_index);
        assert!(d.mean <= 1.0 && d.p999 <= 4.0, "GPU vs CPU: mean {:.3}, p99.9 {}", d.mean, d.p999);
    }
    let (thin, _) = run("thin.png", &["--backend", "cpu"]);
    let (mip, _) = run("mip.png", &["--slab-mm", "30", "--slab", "mip", "--backend", "cpu"]);
    let (minip, _) = run("minip.png", &["--slab-mm", "30", "--slab", "minip", "--backend", "cpu"]);
    let sum = |img: &image::RgbaImage| img.pixels().map(|p| p[0] as u64).sum::<u64>();
    assert!(sum(&mip) > sum(&thin) && sum(&thin) > sum(&minip), "MIP ≥ thin ≥ MinIP");
}

#[test]
fn bad_arguments_are_named_and_nothing_is_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.png");
    let o = out.to_str().unwrap();
    let base = ["--phantom", "shepp-logan", "--phantom-size", "32", "-o", o];
    let cases: &[(&[&str], &str)] = &[
        (&["--plane", "transverse"], "axial, coronal, sagittal or oblique"),
        (&["--plane", "oblique:0,0,0"], "non-zero"),
        (&["--index", "32"], "indices are 0..=31"),
        (&["--window", "wide"], "WIDTH/LEVEL"),
        (&["--window", "-5/40"], "positive width"),
        (&["--slab-mm", "-2"], "thickness"),
        (&["--slab", "max"], "slab"),
        (&["--size", "0x10"], "WIDTHxHEIGHT"),
        (&["--crop", "40:50,0:10,0:10"], "--crop"),
    ];
    for (extra, reason) in cases {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let (code, err) = slice(&args);
        assert_ne!(code, Some(0), "{extra:?} should fail");
        assert!(err.contains(reason), "{extra:?}: expected {reason:?} in {err}");
        assert!(!out.exists(), "{extra:?} wrote an output");
    }
    std::fs::write(&out, b"keep me").unwrap();
    let (code, err) = slice(&base);
    assert_eq!(code, Some(1));
    assert!(err.contains("already exists") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    let (code, err) = slice(&[&base[..], &["--force"]].concat());
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(png(&out).dimensions(), (512, 512));
}
