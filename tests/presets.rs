//! Presets: every built-in renders on a matching volume (real data where
//! `../shared/data` has one, a phantom otherwise) to an image that is
//! neither empty nor saturated; every 3D Slicer preset imports and renders;
//! import → export → import round trips; malformed files name the problem.

mod common;

use common::render::draw;
use penumbra::frame::FrameParams;
use penumbra::geometry::Camera;
use penumbra::io::{self, LoadOptions};
use penumbra::phantom::PhantomKind;
use penumbra::preset::{self, ImportFormat, Preset, PresetModality};
use penumbra::volume::{Rescale, Volume};
use std::path::{Path, PathBuf};

fn data() -> Option<PathBuf> {
    common::shared_data("presets (real volumes; phantoms stand in)")
}

fn load(path: &Path) -> Volume {
    io::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// A volume whose values suit presets of `group` (16-bit micro-CT, FA maps
/// and the rest by modality), small enough to render quickly.
fn volume_for(group: PresetModality, name: &str) -> Volume {
    let real = data();
    let shrink = |v: Volume, f: [usize; 3]| v.downsampled(f);
    match group {
        PresetModality::Ct | PresetModality::Cta => match &real {
            Some(d) => shrink(load(&d.join("ct_pancreas_philips/uncompressed")), [4, 4, 1]),
            None => PhantomKind::SheppLogan.generate([64, 64, 64]),
        },
        PresetModality::Mr if name.contains("DTI") => {
            // Fractional anisotropy lies in 0 … 1.
            let v = match &real {
                Some(d) => shrink(load(&d.join("mr_brain_nrrd/brain1_image.nrrd")), [4, 4, 1]),
                None => PhantomKind::SheppLogan.generate([64, 64, 64]),
            };
            let r = v.stored_range();
            v.clone().with_rescale(Rescale { slope: 1.0 / r.width(), intercept: -r.min / r.width() })
        }
        PresetModality::Mr | PresetModality::Other => match &real {
            Some(d) => shrink(load(&d.join("mr_brain_nrrd/brain1_image.nrrd")), [4, 4, 1]),
            // MR-like values: the head phantom shifted to 0 … 2000.
            None => {
                PhantomKind::SheppLogan.generate([64, 64, 64]).with_rescale(Rescale { slope: 1.0, intercept: 1000.0 })
            }
        },
        PresetModality::Us => match &real {
            Some(d) => load(&d.join("us3d_spine_phantom/SpinePhantomFreehandReconstructed.mha")),
            None => PhantomKind::Ultrasound.generate([64, 64, 64]),
        },
        PresetModality::MicroCt => {
            let tooth = match &real {
                Some(d) => load(&d.join("nrrd_tooth/tooth.nrrd")),
                None => PhantomKind::Ultrasound.generate([64, 64, 64]),
            };
            // The 16-bit presets expect a 16-bit scanner's range: the same
            // 8-bit data read as its top byte.
            if name.contains("16") { tooth.with_rescale(Rescale { slope: 256.0, intercept: 0.0 }) } else { tooth }
        }
    }
}

/// Renders `p` on `v` with the preset's own mode and light.
fn render(p: &Preset, v: &Volume) -> image::RgbaImage {
    let base = FrameParams {
        width: 96,
        height: 72,
        camera: Camera { azimuth_rad: 0.5, elevation_rad: 0.3, zoom: 1.3, ..Default::default() },
        ..Default::default()
    };
    let params = p.apply(base, v.spacing_mm().min_element());
    draw(v, &p.transfer_function(), &params)
}

/// Fraction of pixels the volume changed, and their mean brightness.
fn coverage(img: &image::RgbaImage) -> (f64, f64) {
    let lit: Vec<f64> = img
        .pixels()
        .filter(|p| p.0 != [0, 0, 0, 255])
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / (3.0 * 255.0))
        .collect();
    let fraction = lit.len() as f64 / (img.width() * img.height()) as f64;
    let mean = if lit.is_empty() { 0.0 } else { lit.iter().sum::<f64>() / lit.len() as f64 };
    (fraction, mean)
}

#[test]
fn every_builtin_renders_neither_empty_nor_saturated() {
    let mut failures = Vec::new();
    for p in preset::builtin() {
        let v = volume_for(p.modality, &p.name);
        let (fraction, mean) = coverage(&render(p, &v));
        eprintln!("{:<28} lit {:5.1} %  mean {:.2}", p.name, fraction * 100.0, mean);
        if !(0.01..0.99).contains(&fraction) || !(0.02..0.98).contains(&mean) {
            failures.push(format!("{}: {:.1} % lit, mean brightness {mean:.2}", p.name, fraction * 100.0));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_slicer_preset_imports_and_renders() {
    let Some(d) = data() else { return };
    let (presets, format) = preset::import_file(&d.join("presets/slicer-presets.xml")).unwrap();
    assert_eq!(format, ImportFormat::SlicerXml);
    assert_eq!(presets.len(), 31);
    let mut empty = Vec::new();
    for p in &presets {
        let v = volume_for(p.modality, &p.name);
        let (fraction, _) = coverage(&render(p, &v));
        if fraction < 0.01 {
            empty.push(p.name.clone());
        }
    }
    assert!(empty.is_empty(), "rendered empty: {empty:?}");
    // Import → export → import gives the same preset, in both export formats.
    let dir = tempfile::tempdir().unwrap();
    for p in &presets {
        let file = dir.path().join("p.json");
        std::fs::write(&file, p.to_json()).unwrap();
        assert_eq!(&preset::import_file(&file).unwrap().0[0], p, "{}", p.name);
        std::fs::write(&file, preset::to_paraview_json(p)).unwrap();
        let back = preset::import_file(&file).unwrap().0.remove(0);
        assert_eq!(back.transfer_function.colour, p.transfer_function.colour, "{}", p.name);
        assert_eq!(back.transfer_function.opacity, p.transfer_function.opacity, "{}", p.name);
    }
    let xray = presets.iter().find(|p| p.name == "CT-X-ray").unwrap();
    assert_eq!(xray.shading.mode, penumbra::frame::Mode::Slicing, "its malformed effectiveRange is tolerated");
}

#[test]
fn slicer_vp_and_vp_json_import() {
    if let Some(d) = data() {
        let (p, format) = preset::import_file(&d.join("presets/slicer-VolumeProperty.vp")).unwrap();
        assert_eq!(format, ImportFormat::SlicerVp);
        assert_eq!((p[0].shading.phong.diffuse, p[0].shading.phong.ambient), (0.42, 0.44));
        assert_eq!(p[0].transfer_function.colour.len(), 7);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("look.vp.json");
    std::fs::write(
        &path,
        r#"{"volumeProperties": [{"effectiveRange": [0, 255], "components": [{"shade": true,
            "lighting": {"ambient": 0.3, "diffuse": 0.6, "specular": 0.1, "specularPower": 20},
            "rgbTransferFunction": {"points": [{"x": 0, "color": [0, 0, 0]}, {"x": 255, "color": [1, 0.9, 0.8], "midpoint": 0.4, "sharpness": 0.2}]},
            "scalarOpacity": {"points": [{"x": 0, "y": 0}, {"x": 255, "y": 0.8}]}}]}]}"#,
    )
    .unwrap();
    let (p, format) = preset::import_file(&path).unwrap();
    assert_eq!(format, ImportFormat::SlicerVpJson);
    assert_eq!(p[0].name, "look");
    assert_eq!(p[0].shading.phong.specular_power, 20.0);
    assert_eq!(p[0].transfer_function.colour[1], vec![255.0, 1.0, 0.9, 0.8, 0.4, 0.2]);
}

#[test]
fn round_trips_through_penumbra_and_paraview_json() {
    let dir = tempfile::tempdir().unwrap();
    for p in preset::builtin() {
        let own = dir.path().join("p.json");
        std::fs::write(&own, p.to_json()).unwrap();
        let (back, format) = preset::import_file(&own).unwrap();
        assert_eq!(format, ImportFormat::Penumbra);
        assert_eq!(&back[0], p, "{}", p.name);

        let pv = dir.path().join("pv.json");
        std::fs::write(&pv, preset::to_paraview_json(p)).unwrap();
        let (back, format) = preset::import_file(&pv).unwrap();
        assert_eq!(format, ImportFormat::ParaView);
        let (a, b) = (&back[0], p);
        assert_eq!((&a.name, a.modality), (&b.name, b.modality));
        assert_eq!(a.transfer_function.colour, b.transfer_function.colour, "{}", p.name);
        assert_eq!(a.transfer_function.opacity, b.transfer_function.opacity, "{}", p.name);
    }
}

#[test]
fn malformed_files_name_file_preset_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "a.xml",
            r#"<VolumeProperty name="Broken" scalarOpacity="4 0 0 1" colorTransfer="4 0 0 0 0"/>"#,
            ["a.xml", "'Broken'", "'scalarOpacity'"],
        ),
        (
            "b.json",
            r#"[{"Name": "Odd", "RGBPoints": [0, 1, 1], "Points": [0, 0, 0.5, 0]}]"#,
            ["b.json", "'Odd'", "'RGBPoints'"],
        ),
        (
            "c.json",
            r#"{"name": "Mine", "modality": "CT", "source": "x", "transfer_function": {"colour": [[0, 1, 1, 1]], "opacity": [[0]]}}"#,
            ["c.json", "'Mine'", "'opacity'"],
        ),
        ("d.vp", "1\n1\n0.5\n", ["d.vp", "'d'", "missing"]),
    ];
    for (name, text, expected) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = preset::import_file(&path).unwrap_err().to_string();
        for x in expected {
            assert!(e.contains(x), "{name}: '{x}' in {e}");
        }
    }
}
