//! 4D volumes: a NIfTI file's time points, chosen with --time-point,
//! reported by `info`, and drawn one per frame by `movie --time`.

mod common;

use image::AnimationDecoder;
use std::ffi::OsStr;
use std::path::Path;
use std::time::Duration;

const DIMS: [i16; 4] = [8, 6, 4, 3];

/// A little-endian int16 NIfTI-1 file of `DIMS` (x, y, z, t), 2 mm voxels,
/// time points 0.5 s apart; voxel values 100·t + x, so each time point differs.
fn write_4d_nifti(path: &Path) {
    let mut b = vec![0u8; 352];
    let put_i16 = |b: &mut Vec<u8>, o: usize, v: i16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
    let put_f32 = |b: &mut Vec<u8>, o: usize, v: f32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
    b[0..4].copy_from_slice(&348i32.to_le_bytes());
    put_i16(&mut b, 40, 4);
    for (i, d) in DIMS.iter().enumerate() {
        put_i16(&mut b, 42 + 2 * i, *d);
    }
    put_i16(&mut b, 70, 4); // int16
    put_i16(&mut b, 72, 16);
    for (i, p) in [1.0f32, 2.0, 2.0, 2.0, 0.5].iter().enumerate() {
        put_f32(&mut b, 76 + 4 * i, *p);
    }
    put_f32(&mut b, 108, 352.0);
    b[123] = 2 | 8; // mm and seconds
    put_i16(&mut b, 252, 1); // a qform: no rotation, at the origin
    b[344..348].copy_from_slice(b"n+1\0");
    let [nx, ny, nz, nt] = DIMS.map(|d| d as usize);
    for t in 0..nt {
        for _ in 0..ny * nz {
            for x in 0..nx {
                b.extend_from_slice(&((100 * t + x) as i16).to_le_bytes());
            }
        }
    }
    std::fs::write(path, b).unwrap();
}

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
