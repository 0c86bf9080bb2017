//! 4D volumes: a NIfTI file's time points, chosen with --time-point,
//! reported by `info`, and drawn one per frame by `movie --time`.

mod common;

use image::AnimationDecoder;
use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

const DIMS: [i16; 4] = common::DIMS_4D;
use common::write_4d_nifti;

fn run(args: &[&OsStr]) -> (Option<i32>, String, String) {
    common::run(args, Duration::from_secs(120))
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

#[test]
fn info_reports_the_time_points_and_loads_the_one_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cine.nii");
    write_4d_nifti(&path);
    let (code, out, err) = run(&[os("info"), path.as_os_str(), os("--json")]);
    assert_eq!(code, Some(0), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["dims"], serde_json::json!([8, 6, 4]));
    assert_eq!(j["time_points"], 3);
    assert_eq!(j["time_point"], 0);
    assert_eq!(j["time_s"], serde_json::json!([0.0, 0.5, 1.0]));
    assert_eq!(j["value_range"], serde_json::json!([0.0, 7.0]));
    assert_eq!(j["warnings"], serde_json::json!([]), "a time axis is not a warning");

    let (code, out, err) = run(&[os("info"), path.as_os_str(), os("--json"), os("--time-point"), os("2")]);
    assert_eq!(code, Some(0), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["time_point"], 2);
    assert_eq!(j["value_range"], serde_json::json!([200.0, 207.0]), "the third time point's voxels");

    let (code, _, err) = run(&[os("info"), path.as_os_str(), os("--time-point"), os("3")]);
    assert_ne!(code, Some(0));
    assert!(err.contains("cine.nii") && err.contains("time point 3") && err.contains("holds 3"), "{err}");
}

#[test]
fn a_movie_of_every_time_point() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cine.nii");
    write_4d_nifti(&path);
    let out = dir.path().join("cine.gif");
    let (code, _, err) = run(&[
        os("movie"),
        path.as_os_str(),
        os("--time"),
        os("--size"),
        os("40x30"),
        os("--mode"),
        os("mip"),
        os("--backend"),
        os("cpu"),
        os("-o"),
        out.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let decoder = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
    let frames = decoder.unwrap().into_frames().collect_frames().unwrap();
    assert_eq!(frames.len(), 3, "one frame per time point");
    assert!(frames.iter().all(|f| f.buffer().dimensions() == (40, 30)));

    // A 3D input has nothing to play.
    let flat = dir.path().join("flat.nrrd");
    let (code, _, err) = run(&[os("phantom"), os("shepp-logan"), os("--size"), os("8"), os("-o"), flat.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let (code, _, err) = run(&[
        os("movie"),
        flat.as_os_str(),
        os("--time"),
        os("--backend"),
        os("cpu"),
        os("-o"),
        dir.path().join("x.gif").as_os_str(),
    ]);
    assert_ne!(code, Some(0));
    assert!(err.contains("--time needs a 4D input"), "{err}");
}

/// The same 4D data as `write_4d_nifti` as NRRD: attached raw or gzip, or
/// detached as one file per time point or per slice of each time point.
fn write_4d_nrrd(dir: &Path, layout: &str) -> std::path::PathBuf {
    use std::io::Write;
    let [nx, ny, nz, nt] = DIMS.map(|d| d as usize);
    let mut data = Vec::new();
    for t in 0..nt {
        for _ in 0..ny * nz {
            for x in 0..nx {
                data.extend_from_slice(&((100 * t + x) as i16).to_le_bytes());
            }
        }
    }
    let encoding = if layout == "gzip" { "gzip" } else { "raw" };
    let mut header = format!(
        "NRRD0004\ntype: short\ndimension: 4\nsizes: {nx} {ny} {nz} {nt}\nendian: little\nencoding: {encoding}\n\
         space: left-posterior-superior\nspace directions: (2,0,0) (0,2,0) (0,0,2) none\n\
         kinds: domain domain domain time\nspacings: nan nan nan 0.5\nunits: \"mm\" \"mm\" \"mm\" \"s\"\n"
    );
    let path = dir.join(format!("cine-{layout}.nhdr"));
    let chunks = |n: usize| data.chunks(data.len() / n).map(<[u8]>::to_vec).collect::<Vec<_>>();
    match layout {
        "raw" | "gzip" => {
            let bytes = if layout == "gzip" {
                let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
                e.write_all(&data).unwrap();
                e.finish().unwrap()
            } else {
                data.clone()
            };
            let mut file = header.into_bytes();
            file.push(b'\n');
            file.extend(bytes);
            let path = dir.join(format!("cine-{layout}.nrrd"));
            std::fs::write(&path, file).unwrap();
            return path;
        }
        "per-time-point" | "per-slice" => {
            let n = if layout == "per-time-point" { nt } else { nt * nz };
            header += "data file: LIST\n";
            for (i, chunk) in chunks(n).into_iter().enumerate() {
                let name = format!("{layout}-{i:03}.raw");
                std::fs::write(dir.join(&name), chunk).unwrap();
                header += &format!("{name}\n");
            }
        }
        _ => unreachable!(),
    }
    std::fs::write(&path, header).unwrap();
    path
}

#[test]
fn a_4d_nrrd_gives_each_time_point_as_the_nifti_does() {
    use penumbra::io::{self, LoadOptions};
    let dir = tempfile::tempdir().unwrap();
    let nifti = dir.path().join("cine.nii");
    write_4d_nifti(&nifti);
    let at = |path: &Path, t: usize| io::load(path, &LoadOptions { time_point: Some(t), ..Default::default() });
    for layout in ["raw", "gzip", "per-time-point", "per-slice"] {
        let nrrd = write_4d_nrrd(dir.path(), layout);
        for t in 0..DIMS[3] as usize {
            let (a, b) = (at(&nrrd, t).unwrap_or_else(|e| panic!("{layout}, t = {t}: {e}")), at(&nifti, t).unwrap());
            assert_eq!(a.dims(), b.dims(), "{layout}");
            assert_eq!(a.voxels().as_bytes(), b.voxels().as_bytes(), "{layout}, time point {t}");
            assert_eq!(a.spacing_mm(), b.spacing_mm(), "{layout}");
            assert_eq!(a.time().index, t);
            assert_eq!(a.time().count, 3);
            assert_eq!(a.time().times_s, Some(vec![0.0, 0.5, 1.0]), "{layout}");
        }
        let e = at(&nrrd, 3).unwrap_err().to_string();
        assert!(e.contains("time point 3 does not exist: the file holds 3"), "{layout}: {e}");
    }
    // Voxels with several values and text data are refused by name.
    let colour = dir.path().join("colour.nrrd");
    std::fs::write(
        &colour,
        "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 3 4 4 4\nencoding: raw\nkinds: RGB-color domain domain domain\n\n",
    )
    .unwrap();
    let e = at(&colour, 0).unwrap_err().to_string();
    assert!(e.contains("first axis is 'rgb-color'") && e.contains("colour.nrrd"), "{e}");
    let text = dir.path().join("text.nrrd");
    std::fs::write(&text, "NRRD0004\ntype: short\ndimension: 4\nsizes: 1 1 1 2\nencoding: text\n\n1 2\n").unwrap();
    let e = at(&text, 1).unwrap_err().to_string();
    assert!(e.contains("text-encoded 4D NRRD is not read"), "{e}");
}

/// The same 4D data as MetaImage: `.mha` raw or zlib, or `.mhd` with one
/// data file per slice of every time point (a `%d` pattern).
fn write_4d_metaimage(dir: &Path, layout: &str) -> std::path::PathBuf {
    use std::io::Write;
    let [nx, ny, nz, nt] = DIMS.map(|d| d as usize);
    let data: Vec<u8> =
        (0..nt * ny * nz * nx).flat_map(|i| ((100 * (i / (nx * ny * nz)) + i % nx) as i16).to_le_bytes()).collect();
    let mut header = format!(
        "ObjectType = Image\nNDims = 4\nDimSize = {nx} {ny} {nz} {nt}\nElementType = MET_SHORT\n\
         ElementSpacing = 2 2 2 0.5\nOffset = 0 0 0 0\n\
         TransformMatrix = 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\nBinaryDataByteOrderMSB = False\n"
    );
    match layout {
        "raw" | "zlib" => {
            let payload = if layout == "zlib" {
                let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
                z.write_all(&data).unwrap();
                header += "CompressedData = True\n";
                z.finish().unwrap()
            } else {
                data
            };
            header += "ElementDataFile = LOCAL\n";
            let path = dir.join(format!("cine-{layout}.mha"));
            std::fs::write(&path, [header.into_bytes(), payload].concat()).unwrap();
            path
        }
        _ => {
            let slice = nx * ny * 2;
            for (i, chunk) in data.chunks(slice).enumerate() {
                std::fs::write(dir.join(format!("slice{i:03}.raw")), chunk).unwrap();
            }
            header += &format!("ElementDataFile = slice%03d.raw 0 {} 1\n", nz * nt - 1);
            let path = dir.join("cine.mhd");
            std::fs::write(&path, header).unwrap();
            path
        }
    }
}

#[test]
fn a_4d_metaimage_gives_each_time_point_as_the_nifti_does() {
    use penumbra::io::{self, LoadOptions};
    let dir = tempfile::tempdir().unwrap();
    let nifti = dir.path().join("cine.nii");
    write_4d_nifti(&nifti);
    let at = |path: &Path, t: usize| io::load(path, &LoadOptions { time_point: Some(t), ..Default::default() });
    for layout in ["raw", "zlib", "slices"] {
        let mha = write_4d_metaimage(dir.path(), layout);
        for t in 0..DIMS[3] as usize {
            let (a, b) = (at(&mha, t).unwrap_or_else(|e| panic!("{layout}, t = {t}: {e}")), at(&nifti, t).unwrap());
            assert_eq!(a.dims(), b.dims(), "{layout}");
            assert_eq!(a.voxels().as_bytes(), b.voxels().as_bytes(), "{layout}, time point {t}");
            assert_eq!(a.spacing_mm(), b.spacing_mm(), "{layout}");
            assert_eq!((a.time().index, a.time().count), (t, 3));
            assert_eq!(a.time().times_s, Some(vec![0.0, 0.5, 1.0]), "{layout}");
        }
        let e = at(&mha, 3).unwrap_err().to_string();
        assert!(e.contains("time point 3 does not exist: the file holds 3"), "{layout}: {e}");
    }
}

/// Fluid voxels of `v`: darker than 15 % of the tissue's mean echo (fluid
/// echoes at 8 %; under 2 % of tissue speckle is that dark), within reach
/// of the largest cavity.
fn fluid_voxels(v: &penumbra::volume::Volume, scene: &penumbra::phantom::UltrasoundScene) -> f64 {
    let reach = scene.cavity_radii_mm * 1.3 + scene.wall_thickness_mm;
    let [nx, ny, nz] = v.dims();
    let mut count = 0;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let p = v.world_from_index().transform_point3(glam::DVec3::new(i as f64, j as f64, k as f64));
                let d = (p - scene.cavity_centre_mm) / reach;
                let value = v.value(i, j, k);
                if d.length() < 1.0 && scene.in_fan(p) && value < 0.15 * scene.tissue_mean {
                    count += 1;
                }
            }
        }
    }
    count as f64
}

#[test]
fn the_beating_ultrasound_phantom_follows_its_law_in_every_4d_format_and_dicom() {
    use penumbra::io::{self, LoadOptions};
    use penumbra::phantom::ultrasound::beat_scale;
    let dir = tempfile::tempdir().unwrap();
    let scene = penumbra::phantom::UltrasoundScene::default();
    let n = 6;
    for name in ["beat.nrrd", "beat.mha", "beat.nii.gz", "beat.dcm", "beat-dicom"] {
        let path = dir.path().join(name);
        let (code, _, err) = match name.strip_suffix("-dicom") {
            // The NRRD converted into a DICOM series repeating its positions.
            Some(_) => {
                let nrrd = dir.path().join("beat.nrrd");
                run(&[os("convert"), nrrd.as_os_str(), os("--format"), os("dicom"), os("-o"), path.as_os_str()])
            }
            None => run(&[
                os("phantom"),
                os("ultrasound"),
                os("--size"),
                os("48"),
                os("--time-points"),
                os(&n.to_string()),
                os("-o"),
                path.as_os_str(),
            ]),
        };
        assert_eq!(code, Some(0), "{name}: {err}");
        let volumes: Vec<_> = (0..n)
            .map(|t| io::load(&path, &LoadOptions { time_point: Some(t), ..Default::default() }).unwrap())
            .collect();
        assert!(volumes.iter().all(|v| v.time().count == n), "{name}");
        let first = fluid_voxels(&volumes[0], &scene);
        for (t, v) in volumes.iter().enumerate() {
            let expected = beat_scale(t, n).powi(3);
            let measured = fluid_voxels(v, &scene) / first;
            assert!(
                (measured / expected - 1.0).abs() < 0.15,
                "{name}, time point {t}: cavity × {measured:.3}, the law says × {expected:.3}"
            );
        }
        let times = volumes[0].time().times_s.clone().unwrap();
        assert!((times[1] - 1.0 / n as f64).abs() < 1e-6, "{name}: {times:?}");
    }
    // Only the ultrasound phantom beats.
    let (code, _, err) = run(&[os("phantom"), os("shepp-logan"), os("--time-points"), os("4"), os("-o"), os("x.nrrd")]);
    assert!(code == Some(1) && err.contains("only the ultrasound phantom beats"), "{err}");
}

/// A classic DICOM series whose slices repeat their positions, once per
/// time point (4D CT, cine MR): each time point a volume of its own values.
#[test]
fn a_dicom_series_that_repeats_its_positions_gives_time_points() {
    use dicom_core::{DataElement, VR, dicom_value};
    use dicom_dictionary_std::tags;
    use penumbra::io::{self, LoadOptions};
    let dir = tempfile::tempdir().unwrap();
    let series = io::dicom::DicomWriteOptions {
        series_uid: Some("2.25.4242".into()),
        study_uid: Some("2.25.4243".into()),
        series_description: Some("cine".into()),
    };
    let phases: Vec<_> = [0.8, 1.0, 1.2]
        .iter()
        .map(|s| {
            let scene = penumbra::phantom::UltrasoundScene::default();
            let v = penumbra::phantom::UltrasoundScene { cavity_radii_mm: scene.cavity_radii_mm * *s, ..scene };
            v.generate([24, 20, 10])
        })
        .collect();
    for (t, volume) in phases.iter().enumerate() {
        let folder = dir.path().join(format!("phase{t}"));
        io::dicom::write_series(volume, &folder, &series, false).unwrap();
        for (n, entry) in std::fs::read_dir(&folder).unwrap().enumerate() {
            common::edit_dicom(&entry.unwrap().path(), |obj| {
                // The writer derives instance UIDs from the series': each phase's own.
                let uid = format!("2.25.4242.{t}.{n}");
                obj.put(DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, dicom_value!(Str, uid.as_str())));
                obj.put(DataElement::new(
                    tags::TEMPORAL_POSITION_IDENTIFIER,
                    VR::IS,
                    dicom_value!(Str, (t + 1).to_string()),
                ));
                obj.put(DataElement::new(tags::TRIGGER_TIME, VR::DS, dicom_value!(Str, (400 * t).to_string())));
            });
        }
    }
    for t in 0..phases.len() {
        let v = io::load(dir.path(), &LoadOptions { time_point: Some(t), ..Default::default() })
            .unwrap_or_else(|e| panic!("time point {t}: {e}"));
        // Each time point is its phase's files loaded alone.
        let phase = io::load(&dir.path().join(format!("phase{t}")), &LoadOptions::default()).unwrap();
        assert_eq!(v.dims(), phase.dims());
        assert_eq!(v.world_from_index(), phase.world_from_index());
        assert!(v.voxels().as_bytes() == phase.voxels().as_bytes(), "time point {t}: other values");
        assert_eq!((v.time().index, v.time().count), (t, 3));
        assert_eq!(v.time().times_s, Some(vec![0.0, 0.4, 0.8]));
        assert!(v.warnings().is_empty(), "{:?}", v.warnings());
    }
    let (code, out, err) = run(&[os("info"), dir.path().as_os_str(), os("--json"), os("--time-point"), os("2")]);
    assert_eq!(code, Some(0), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!((j["time_points"].as_u64(), j["time_point"].as_u64()), (Some(3), Some(2)));
}

#[test]
fn convert_writes_every_time_point_or_a_range_as_4d_nrrd_metaimage_nifti_or_dicom() {
    use penumbra::io::{self, LoadOptions};
    let dir = tempfile::tempdir().unwrap();
    let nifti = dir.path().join("cine.nii");
    write_4d_nifti(&nifti);
    let at =
        |path: &Path, t: usize| io::load(path, &LoadOptions { time_point: Some(t), ..Default::default() }).unwrap();
    // Converted into `name`: every time point's stored values and times the
    // NIfTI's, its geometry within `tolerance` mm (0: exactly).
    let converted_alike = |name: &str, tolerance: f64| {
        let path = dir.path().join(name);
        let (code, _, err) = run(&[os("convert"), nifti.as_os_str(), os("-o"), path.as_os_str()]);
        assert_eq!(code, Some(0), "{name}: {err}");
        for t in 0..3 {
            let (a, b) = (at(&path, t), at(&nifti, t));
            assert_eq!(a.voxels().as_bytes(), b.voxels().as_bytes(), "{name}, time point {t}");
            assert!(a.world_from_index().abs_diff_eq(b.world_from_index(), tolerance), "{name}");
            assert_eq!(a.time().times_s, b.time().times_s, "{name}");
            assert!(a.warnings().is_empty(), "{name}: {:?}", a.warnings());
        }
    };
    converted_alike("all.nrrd", 0.0);
    let part = dir.path().join("part.nrrd");
    let (code, _, err) =
        run(&[os("convert"), nifti.as_os_str(), os("--time-range"), os("1..2"), os("-o"), part.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(at(&part, 0).time().count, 2);
    assert_eq!(at(&part, 0).voxels().as_bytes(), at(&nifti, 1).voxels().as_bytes());
    // A range past the end, and 4D into a format without time, are refused.
    let (code, _, err) =
        run(&[os("convert"), nifti.as_os_str(), os("--time-range"), os("1..5"), os("-o"), os("x.nrrd")]);
    assert!(code == Some(1) && err.contains("holds 3 time points"), "{err}");
    // 4D MetaImage too, and NIfTI, gzip-compressed (the geometry within
    // NIfTI's f32 sform).
    converted_alike("all.mha", 0.0);
    converted_alike("all.nii.gz", 1e-5);
    // A DICOM series repeating its positions, a time point per repeat, and
    // one enhanced multi-frame image (`.dcm`) holding every frame.
    let series = dir.path().join("series");
    let (code, _, err) =
        run(&[os("convert"), nifti.as_os_str(), os("--format"), os("dicom"), os("-o"), series.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let enhanced = dir.path().join("cine.dcm");
    let (code, _, err) = run(&[os("convert"), nifti.as_os_str(), os("-o"), enhanced.as_os_str()]);
    assert_eq!(code, Some(0), "{err}");
    let obj = dicom_object::open_file(&enhanced).unwrap();
    let frames = obj.element(dicom_dictionary_std::tags::NUMBER_OF_FRAMES).unwrap().to_int::<u32>().unwrap();
    assert_eq!(frames, 3 * 4, "one file, every slice of every time point");
    for (t, path) in (0..3).flat_map(|t| [(t, &series), (t, &enhanced)]) {
        let (a, b) = (at(path, t), at(&nifti, t));
        assert!(a.world_from_index().abs_diff_eq(b.world_from_index(), 1e-9), "{}", path.display());
        assert!(a.warnings().is_empty(), "{}: {:?}", path.display(), a.warnings());
        let [nx, ny, nz] = b.dims();
        assert_eq!(a.dims(), b.dims());
        let same = (0..nz).all(|k| (0..ny).all(|j| (0..nx).all(|i| a.value(i, j, k) == b.value(i, j, k))));
        assert!(same, "time point {t}: other values");
        assert_eq!((a.time().index, a.time().count), (t, 3));
        assert_eq!(a.time().times_s, b.time().times_s);
    }
}

#[test]
fn movie_time_draws_a_range_of_time_points() {
    let dir = tempfile::tempdir().unwrap();
    let nifti = dir.path().join("cine.nii");
    write_4d_nifti(&nifti);
    let gif = dir.path().join("part.gif");
    let (code, _, err) = run(&[
        os("movie"),
        nifti.as_os_str(),
        os("--time"),
        os("--time-range"),
        os("1..2"),
        os("--size"),
        os("32x24"),
        os("--backend"),
        os("cpu"),
        os("-o"),
        gif.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&gif).unwrap()))
        .unwrap()
        .into_frames()
        .count();
    assert_eq!(frames, 2);
}

/// `render --time-point`: the beating phantom's images follow its law. The
/// cavity's radius is × 1, 1.2, 1, 0.8 at time points 0–3 of 4 and nothing
/// else moves, so time points 0 and 2 draw the same image, and the images
/// of different radii differ only within the silhouette of the largest
/// cavity and its wall (plus the reach of interpolation and gradients).
#[test]
fn render_time_points_differ_only_where_the_cavity_beats() {
    use penumbra::frame::{FrameParams, FramePlan, VolumeGeometry};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("beat.nrrd");
    let (code, _, err) = run(&[
        os("phantom"),
        os("ultrasound"),
        os("--size"),
        os("48"),
        os("--time-points"),
        os("4"),
        os("-o"),
        path.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let (w, h) = (96u32, 80u32);
    let images: Vec<image::RgbaImage> = (0..4)
        .map(|t| {
            let png = dir.path().join(format!("t{t}.png"));
            let (code, _, err) = run(&[
                os("render"),
                path.as_os_str(),
                os("--time-point"),
                os(&t.to_string()),
                os("--mode"),
                os("raycast"),
                os("--backend"),
                os("cpu"),
                os("--size"),
                os(&format!("{w}x{h}")),
                os("-o"),
                png.as_os_str(),
            ]);
            assert_eq!(code, Some(0), "time point {t}: {err}");
            image::open(&png).unwrap().to_rgba8()
        })
        .collect();
    assert!(images[0] == images[2], "time points 0 and 2 share the cavity's radius: the same image");

    // The silhouette's bounding rectangle: the box around the largest cavity
    // and its wall, three voxels wider, in the render's view.
    let volume = penumbra::io::load(&path, &Default::default()).unwrap();
    let scene = penumbra::phantom::UltrasoundScene::default();
    let view =
        FramePlan::view_of(&VolumeGeometry::of(&volume), &FrameParams { width: w, height: h, ..Default::default() });
    let reach = scene.cavity_radii_mm * 1.2 + scene.wall_thickness_mm + 3.0 * volume.spacing_mm().max_element();
    let corners = (0..8).map(|c| {
        let sign = glam::DVec3::new([-1.0, 1.0][c & 1], [-1.0, 1.0][c >> 1 & 1], [-1.0, 1.0][c >> 2 & 1]);
        view.pixel_of(view.view_from_world.transform_point3(scene.cavity_centre_mm + sign * reach))
    });
    let (lo, hi) = corners
        .fold((glam::DVec2::splat(f64::MAX), glam::DVec2::splat(f64::MIN)), |(lo, hi), p| (lo.min(p), hi.max(p)));
    let inside = |x: u32, y: u32| {
        let p = glam::DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
        p.cmpge(lo).all() && p.cmple(hi).all()
    };
    let area = ((hi - lo).x * (hi - lo).y).max(1.0);
    assert!(area < 0.6 * (w * h) as f64, "the silhouette is a part of the view: {lo} … {hi}");
    for (a, b) in [(0, 1), (0, 3), (1, 3)] {
        let differing: Vec<(u32, u32)> = images[a]
            .enumerate_pixels()
            .filter(|&(x, y, p)| images[b].get_pixel(x, y) != p)
            .map(|(x, y, _)| (x, y))
            .collect();
        let outside: Vec<_> = differing.iter().filter(|&&(x, y)| !inside(x, y)).collect();
        assert!(outside.is_empty(), "time points {a} and {b} differ outside the cavity's reach at {outside:?}");
        assert!(
            differing.len() as f64 > 0.1 * area,
            "time points {a} and {b}: other radii, yet only {} pixels differ",
            differing.len()
        );
    }
}

/// Loading several time points checks the memory ceiling over all of them
/// before loading any but the first, naming the numbers; `convert` to an
/// output written from a copy of each (one multi-frame DICOM image) counts
/// the copies too.
#[test]
fn time_points_together_over_the_memory_ceiling_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let nifti = dir.path().join("cine.nii");
    write_4d_nifti(&nifti); // 3 time points of 8×6×4 int16: 384 B each
    let out = |name: &str| dir.path().join(name);
    let convert = |output: &Path, extra: &[&str]| {
        let mut args =
            vec![os("convert"), nifti.as_os_str(), os("-o"), output.as_os_str(), os("--max-memory"), os("1KiB")];
        args.extend(extra.iter().map(|a| os(a)));
        run(&args)
    };
    let (code, _, err) = convert(&out("all.nrrd"), &[]);
    assert_eq!(code, Some(1), "{err}");
    for part in ["3 time points of 384 bytes", "1.1 KiB together", "1.0 KiB ceiling", "--time-range"] {
        assert!(err.contains(part), "missing {part:?}: {err}");
    }
    assert!(!out("all.nrrd").exists(), "nothing written");
    let (code, _, err) = convert(&out("two.nrrd"), &["--time-range", "0..1"]);
    assert_eq!(code, Some(0), "two time points fit: {err}");
    let (code, _, err) = convert(&out("two.dcm"), &["--time-range", "0..1"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("with the copy the output is written from") && err.contains("1.5 KiB together"), "{err}");
    let (code, _, err) = run(&[
        os("movie"),
        nifti.as_os_str(),
        os("--time"),
        os("--max-memory"),
        os("1KiB"),
        os("--size"),
        os("16x12"),
        os("-o"),
        out("cine.gif").as_os_str(),
    ]);
    assert!(code == Some(1) && err.contains("3 time points of 384 bytes"), "{err}");
}
