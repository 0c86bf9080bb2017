//! The `penumbra` command end to end: info (text and JSON), phantom, convert.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

fn ok(args: &[&OsStr]) -> (String, String) {
    let (code, out, err) = common::run(args, Duration::from_secs(60));
    assert_eq!(code, Some(0), "penumbra {args:?} failed: {err}");
    (out, err)
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

fn info_json(path: &Path) -> serde_json::Value {
    let (out, err) = ok(&[os("info"), path.as_os_str(), os("--json")]);
    assert!(err.is_empty(), "nothing on stderr when it is not a terminal: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

#[test]
fn info_json_has_the_documented_keys() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.nrrd");
    ok(&[os("phantom"), os("shadow-scene"), os("--size"), os("32,24,16"), os("-o"), path.as_os_str()]);
    let j = info_json(&path);
    for key in [
        "dims",
        "spacing_mm",
        "origin_mm",
        "direction",
        "voxel_type",
        "value_range",
        "modality",
        "series_uid",
        "warnings",
    ] {
        assert!(j.get(key).is_some(), "missing {key}: {j}");
    }
    assert_eq!(j["dims"], serde_json::json!([32, 24, 16]));
    assert_eq!(j["spacing_mm"], serde_json::json!([4.0, 4.0, 4.0]));
    assert_eq!(j["origin_mm"], serde_json::json!([-62.0, -46.0, -30.0]));
    assert_eq!(j["direction"], serde_json::json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]));
    assert_eq!(j["voxel_type"], "i16");
    assert_eq!(j["value_range"], serde_json::json!([-1000.0, 1000.0]));
    assert_eq!(j["modality"], "CT");
    assert_eq!(j["series_uid"], serde_json::Value::Null);
    assert_eq!(j["warnings"], serde_json::json!([]));
    assert_eq!((j["time_points"].clone(), j["time_s"].clone()), (serde_json::json!(1), serde_json::Value::Null));
}

#[test]
fn info_text_reports_geometry_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.mha");
    ok(&[os("phantom"), os("ultrasound"), os("--size"), os("24"), os("-o"), path.as_os_str()]);
    let (out, _) = ok(&[os("info"), path.as_os_str()]);
    for expected in [
        "dims         24 × 24 × 24 voxels",
        "spacing      4.0000 × 4.0000 × 4.0000 mm",
        "voxel type   u8",
        "modality     US",
        "warnings     none",
    ] {
        assert!(out.contains(expected), "'{expected}' in:\n{out}");
    }
}

#[test]
fn phantom_never_overwrites_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.nrrd");
    std::fs::write(&path, "keep me").unwrap();
    let (code, _, err) = common::run(
        &[os("phantom"), os("shepp-logan"), os("--size"), os("16"), os("-o"), path.as_os_str()],
        Duration::from_secs(60),
    );
    assert_eq!(code, Some(1));
    assert!(err.contains("already exists") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "keep me");
    ok(&[os("phantom"), os("shepp-logan"), os("--size"), os("16"), os("-o"), path.as_os_str(), os("--force")]);
    assert_eq!(info_json(&path)["dims"], serde_json::json!([16, 16, 16]));
}

#[test]
fn every_phantom_kind_writes() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ["shepp-logan", "shadow-scene", "ultrasound", "gecko-like"] {
        let path = dir.path().join(format!("{kind}.nrrd"));
        ok(&[os("phantom"), os(kind), os("--size"), os("20,18,12"), os("-o"), path.as_os_str()]);
        let j = info_json(&path);
        assert_eq!(j["dims"], serde_json::json!([20, 18, 12]), "{kind}");
    }
    let (code, _, err) = common::run(&[os("phantom"), os("cube"), os("-o"), os("x.nrrd")], Duration::from_secs(10));
    assert_eq!(code, Some(2));
    assert!(err.contains("unknown phantom 'cube'"), "{err}");
}

#[test]
fn convert_round_trips_through_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = dir.path().join("a.nrrd");
    ok(&[os("phantom"), os("gecko-like"), os("--size"), os("32,32,8"), os("-o"), nrrd.as_os_str()]);
    let mha = dir.path().join("b.mha");
    ok(&[os("convert"), nrrd.as_os_str(), os("-o"), mha.as_os_str()]);
    let nii = dir.path().join("b.nii");
    ok(&[os("convert"), mha.as_os_str(), os("-o"), nii.as_os_str()]);
    let series = dir.path().join("series");
    ok(&[os("convert"), nii.as_os_str(), os("-o"), series.as_os_str(), os("--format"), os("dicom")]);
    let back = dir.path().join("c.nrrd");
    ok(&[os("convert"), series.as_os_str(), os("-o"), back.as_os_str()]);
    let (a, c) = (info_json(&nrrd), info_json(&back));
    for key in ["dims", "voxel_type", "value_range", "modality"] {
        assert_eq!(a[key], c[key], "{key}");
    }
    let close = |x: &serde_json::Value, y: &serde_json::Value| {
        x.as_array()
            .unwrap()
            .iter()
            .zip(y.as_array().unwrap())
            .all(|(p, q)| (p.as_f64().unwrap() - q.as_f64().unwrap()).abs() < 1e-4)
    };
    assert!(close(&a["spacing_mm"], &c["spacing_mm"]) && close(&a["origin_mm"], &c["origin_mm"]), "{a} vs {c}");
    let (code, _, err) =
        common::run(&[os("convert"), nrrd.as_os_str(), os("-o"), os("out.xyz")], Duration::from_secs(10));
    assert_eq!(code, Some(1));
    assert!(err.contains("cannot tell the output format"), "{err}");
}

#[test]
fn real_ct_series_converts_to_hu_nrrd() {
    let Some(data) = common::shared_data("cli_real_ct") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ct.nrrd");
    ok(&[os("convert"), data.join("ct_pancreas_philips/rle_lossless").as_os_str(), os("-o"), out.as_os_str()]);
    let j = info_json(&out);
    // Stored u16 with intercept −1000 is written as HU in i16.
    assert_eq!(j["voxel_type"], "i16");
    assert_eq!(j["value_range"], serde_json::json!([-1000.0, 1365.0]));
    assert_eq!(j["modality"], "CT");
}

#[test]
fn render_takes_a_back_light_and_refuses_a_tilt_off_the_sphere() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("back.png");
    let args = |tilt: &'static str| {
        [
            os("render"),
            os("--phantom"),
            os("shadow-scene"),
            os("--phantom-size"),
            os("24"),
            os("--size"),
            os("48x32"),
            os("--backend"),
            os("cpu"),
            os("--tilt-deg"),
            os(tilt),
            os("-o"),
            out.as_os_str(),
        ]
    };
    let (_, err) = ok(&args("150"));
    assert!(!err.contains("clamped"), "a back light is not clamped: {err}");
    assert_eq!(image::open(&out).unwrap().width(), 48);
    std::fs::remove_file(&out).unwrap();
    let (code, _, err) = common::run(&args("200"), Duration::from_secs(60));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--tilt-deg") && err.contains("outside 0–180"), "{err}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn a_misspelt_choice_is_refused_with_the_choices() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    for (flag, wrong, choices) in [
        ("--falloff", "gaussain", "linear, gaussian"),
        ("--light", "patiant", "camera, patient"),
        ("--mode", "mdso", "mdos"),
        ("--backend", "gpuu", "auto"),
    ] {
        let args = [os("render"), os("--phantom"), os("shadow-scene"), os(flag), os(wrong), os("-o"), out.as_os_str()];
        let (code, _, err) = common::run(&args, Duration::from_secs(60));
        assert_eq!(code, Some(2), "{flag} {wrong}: {err}");
        assert!(err.contains(flag) && err.contains(wrong) && err.contains(choices), "{flag} {wrong}: {err}");
    }
    let nrrd = dir.path().join("p.nrrd");
    ok(&[os("phantom"), os("shepp-logan"), os("--size"), os("8"), os("-o"), nrrd.as_os_str()]);
    let (code, _, err) = common::run(
        &[os("convert"), nrrd.as_os_str(), os("--format"), os("vtk"), os("-o"), dir.path().join("q").as_os_str()],
        Duration::from_secs(60),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("nrrd, mha, nifti, dicom"), "{err}");
    assert!(!out.exists(), "nothing written");
}
