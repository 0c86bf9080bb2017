//! The encodings penumbra decodes itself (src/io/dicom/codec): 12-bit JPEG
//! Extended, JPEG-LS near-lossless, RLE at 32 bits, and the RT Dose grid
//! that uses them. Compared against dcmtk, an independent decoder: the
//! committed files in tests/codecs were encoded and decoded by it (see
//! `make_codec_fixtures`), and where dcmtk is installed (CI) it encodes
//! and decodes anew.

mod common;

use common::dicom_files::{self, Encoding, Image, RtDose};
use penumbra::io::{self, LoadOptions};
use penumbra::volume::Warning;
use penumbra::volume::{Modality, ValueUnit, Volume};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn load(path: &Path) -> Volume {
    io::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/codecs").join(name)
}

fn stored(v: &Volume) -> Vec<f64> {
    let [nx, ny, nz] = v.dims();
    let mut out = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                out.push(v.stored(i, j, k));
            }
        }
    }
    out
}

fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Peak signal-to-noise ratio in dB for samples of `bits` bits.
fn psnr(a: &[f64], b: &[f64], bits: u32) -> f64 {
    let mse = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64;
    let peak = 2f64.powi(bits as i32) - 1.0;
    10.0 * (peak * peak / mse).log10()
}

const FRAMES: u32 = 2;
const SIZE: u16 = 64;
const MULTI_FRAME_WORD_SC: &str = "1.2.840.10008.5.1.4.1.1.7.3";
const MULTI_FRAME_BYTE_SC: &str = "1.2.840.10008.5.1.4.1.1.7.2";

/// A deterministic texture: ±`amplitude` of hashed noise.
fn noise(n: usize, amplitude: f64) -> f64 {
    let h = (n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    ((h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * amplitude
}

/// Stored values of slices 3 and 4 of a phantom, `value(voxel, n)` for the
/// n-th value written.
fn phantom_slices(kind: penumbra::phantom::PhantomKind, value: impl Fn(f64, usize) -> f64, max: f64) -> Vec<u32> {
    let v = kind.generate([SIZE as usize, SIZE as usize, 8]);
    let mut values = Vec::new();
    for k in [3, 4] {
        for j in 0..SIZE as usize {
            for i in 0..SIZE as usize {
                values.push(value(v.value(i, j, k), values.len()).round().clamp(0.0, max) as u32);
            }
        }
    }
    values
}

/// A CT-like 12-bit source: the Shepp–Logan head in HU + 1024 with noise.
fn ct12_values() -> Vec<u32> {
    phantom_slices(penumbra::phantom::PhantomKind::SheppLogan, |hu, n| hu + noise(n, 15.0) + 1024.0, 4095.0)
}

/// An 8-bit ultrasound-like source.
fn us8_values() -> Vec<u32> {
    phantom_slices(penumbra::phantom::PhantomKind::Ultrasound, |v, _| v, 255.0)
}

fn write_source(path: &Path, values: &[u32], bits: u16) {
    let image = Image {
        rows: SIZE,
        columns: SIZE,
        frames: FRAMES,
        bits_allocated: if bits > 8 { 16 } else { 8 },
        bits_stored: bits,
        signed: false,
        values,
    };
    let sop_class = if bits > 8 { MULTI_FRAME_WORD_SC } else { MULTI_FRAME_BYTE_SC };
    dicom_files::write(path, &image, Encoding::Native, sop_class, |_| {});
}

/// The committed fixtures: each source, its encoding by dcmtk, and dcmtk's
/// decoding of that. Run by hand when they must change:
/// `cargo test --test dicom_codecs -- --ignored make_codec_fixtures`.
#[test]
#[ignore = "writes tests/codecs with dcmtk; run by hand"]
fn make_codec_fixtures() {
    let dir = fixture("");
    write_source(&dir.join("ct12.dcm"), &ct12_values(), 12);
    write_source(&dir.join("us8.dcm"), &us8_values(), 8);
    for (source, name, encoder, decoder, options) in CASES {
        encode_and_decode(&dir, source, name, encoder, decoder, options);
    }
    // A seed for the fuzzers (scripts/fuzz): RLE at 32 bits, placed by the grid vector.
    RtDose::write(&dir.join("rtdose-rle.dcm"), Encoding::Rle, &offsets(0.0, 5.0));
}

/// `encoder` writes `{name}.dcm` from `source`, `decoder` decodes it into
/// `{name}-{decoder}.dcm`.
fn encode_and_decode(dir: &Path, source: &str, name: &str, encoder: &str, decoder: &str, options: &[&str]) {
    let (source, encoded) = (dir.join(source), dir.join(format!("{name}.dcm")));
    let mut args: Vec<&OsStr> = options.iter().map(OsStr::new).collect();
    args.extend([source.as_os_str(), encoded.as_os_str()]);
    common::run_tool(Path::new(encoder), &args);
    let decoded = dir.join(format!("{name}-{decoder}.dcm"));
    common::run_tool(Path::new(decoder), &[encoded.as_os_str(), decoded.as_os_str()]);
}

/// (source, name, dcmtk encoder, dcmtk decoder, encoder options).
const CASES: [(&str, &str, &str, &str, &[&str]); 4] = [
    ("ct12.dcm", "ct12-jpeg-extended", "dcmcjpeg", "dcmdjpeg", &["+ee", "+q", "85"]),
    ("ct12.dcm", "ct12-jpeg-lossless", "dcmcjpeg", "dcmdjpeg", &["+el"]),
    ("ct12.dcm", "ct12-jpegls-near", "dcmcjpls", "dcmdjpls", &["+en", "+md", "3"]),
    ("us8.dcm", "us8-jpeg-baseline", "dcmcjpeg", "dcmdjpeg", &["+eb", "+q", "85"]),
];

/// How closely penumbra must match dcmtk's decode (stored units), and the
/// encoding the source (PSNR in dB at least, or max |Δ| at most).
struct Expectation {
    against_dcmtk: f64,
    min_psnr_db: f64,
    max_error: f64,
}

fn expectation(name: &str) -> Expectation {
    match name {
        // Lossy DCT: the two decoders' IDCTs may round differently.
        "ct12-jpeg-extended" => Expectation { against_dcmtk: 2.0, min_psnr_db: 45.0, max_error: 4095.0 },
        "us8-jpeg-baseline" => Expectation { against_dcmtk: 2.0, min_psnr_db: 28.0, max_error: 255.0 },
        // Lossless and near-lossless decode exactly; NEAR bounds the error.
        "ct12-jpeg-lossless" => Expectation { against_dcmtk: 0.0, min_psnr_db: f64::INFINITY, max_error: 0.0 },
        "ct12-jpegls-near" => Expectation { against_dcmtk: 0.0, min_psnr_db: 50.0, max_error: 3.0 },
        other => panic!("no expectation for {other}"),
    }
}

fn check_case(dir: &Path, source: &str, name: &str, decoder: &str) {
    let bits = if source.starts_with("ct12") { 12 } else { 8 };
    let original = stored(&load(&dir.join(source)));
    let ours = stored(&load(&dir.join(format!("{name}.dcm"))));
    let theirs = stored(&load(&dir.join(format!("{name}-{decoder}.dcm"))));
    let e = expectation(name);
    let against_dcmtk = max_abs_difference(&ours, &theirs);
    let error = max_abs_difference(&ours, &original);
    let db = psnr(&ours, &original, bits);
    eprintln!("{name}: max |penumbra − {decoder}| {against_dcmtk}, max |penumbra − source| {error}, PSNR {db:.1} dB");
    assert!(against_dcmtk <= e.against_dcmtk, "{name}: {against_dcmtk} from {decoder}'s decode");
    assert!(error <= e.max_error, "{name}: max error {error}");
    assert!(db >= e.min_psnr_db, "{name}: PSNR {db:.1} dB");
}

#[test]
fn committed_encodings_decode_as_dcmtk_decodes_them() {
    let dir = fixture("");
    for (source, name, _, decoder, _) in CASES {
        check_case(&dir, source, name, decoder);
    }
    // The 12-bit stream really is process 4, not silently 8 bits.
    let v = load(&dir.join("ct12-jpeg-extended.dcm"));
    assert!(v.stored_range().max > 1500.0, "{:?}", v.stored_range());
}

#[test]
fn dcmtk_encodes_and_decodes_anew() {
    let (Some(_), Some(_), Some(_), Some(_)) = (
        common::tool("dcmcjpeg", "dcmtk_encodes_and_decodes_anew"),
        common::tool("dcmdjpeg", "dcmtk_encodes_and_decodes_anew"),
        common::tool("dcmcjpls", "dcmtk_encodes_and_decodes_anew"),
        common::tool("dcmdjpls", "dcmtk_encodes_and_decodes_anew"),
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let dir = dir.path();
    write_source(&dir.join("ct12.dcm"), &ct12_values(), 12);
    write_source(&dir.join("us8.dcm"), &us8_values(), 8);
    for (source, name, encoder, decoder, options) in CASES {
        encode_and_decode(dir, source, name, encoder, decoder, options);
        check_case(dir, source, name, decoder);
    }
    // Without a Basic Offset Table the frames are found all the same.
    encode_and_decode(dir, "ct12.dcm", "no-table", "dcmcjpeg", "dcmdjpeg", &["+ee", "+q", "85", "-ot"]);
    assert_eq!(stored(&load(&dir.join("no-table.dcm"))), stored(&load(&dir.join("ct12-jpeg-extended.dcm"))));
}

fn offsets(first: f64, step: f64) -> Vec<f64> {
    (0..RtDose::FRAMES).map(|k| first + step * k as f64).collect()
}

fn check_rt_dose(v: &Volume, z0: f64) {
    assert_eq!(v.dims(), [RtDose::COLUMNS as usize, RtDose::ROWS as usize, RtDose::FRAMES as usize]);
    let s = v.spacing_mm();
    assert!((s.x - 2.5).abs() < 1e-9 && (s.y - 3.0).abs() < 1e-9 && (s.z - 5.0).abs() < 1e-9, "{s}");
    let o = v.origin_mm();
    let [x, y, _] = RtDose::ORIGIN;
    assert!((o.x - x).abs() < 1e-9 && (o.y - y).abs() < 1e-9 && (o.z - z0).abs() < 1e-9, "{o}");
    assert_eq!(v.modality(), Modality::RtDose);
    assert_eq!(v.unit(), ValueUnit::Gray);
    let about_positions = |w: &Warning| matches!(w, Warning::NoPositions | Warning::PositionsUnknown { .. });
    assert!(!v.warnings().iter().any(about_positions), "{:?}", v.warnings());
}

#[test]
fn rt_dose_frames_are_placed_by_the_grid_frame_offset_vector_in_gray() {
    let dir = tempfile::tempdir().unwrap();
    // Relative offsets (first 0): frames from the position along the normal.
    let relative = dir.path().join("relative.dcm");
    RtDose::write(&relative, Encoding::Native, &offsets(0.0, 5.0));
    let v = load(&relative);
    check_rt_dose(&v, 12.0);
    let peak = v.value(6, 5, 2);
    assert!((peak - 70.0).abs() < 1e-6, "peak {peak} Gy");
    assert!((v.value(0, 0, 5) - RtDose::stored(0, 0, 5) as f64 * 1e-6).abs() < 1e-9);
    assert!(v.stored_range().max > 65536.0, "32-bit values kept: {:?}", v.stored_range());

    // Absolute z coordinates (first = the position's z): the same grid.
    let absolute = dir.path().join("absolute.dcm");
    RtDose::write(&absolute, Encoding::Native, &offsets(12.0, 5.0));
    assert_eq!(stored(&load(&absolute)), stored(&v));
    check_rt_dose(&load(&absolute), 12.0);

    // Decreasing offsets: the frames are sorted, the lowest z first.
    let down = dir.path().join("down.dcm");
    RtDose::write(&down, Encoding::Native, &offsets(0.0, -5.0));
    let d = load(&down);
    check_rt_dose(&d, 12.0 - 25.0);
    assert_eq!(d.stored(6, 5, 5), v.stored(6, 5, 0));
}

#[test]
fn rt_dose_rle_decodes_to_the_native_values() {
    let dir = tempfile::tempdir().unwrap();
    let native = dir.path().join("native.dcm");
    let rle = dir.path().join("rle.dcm");
    RtDose::write(&native, Encoding::Native, &offsets(0.0, 5.0));
    RtDose::write(&rle, Encoding::Rle, &offsets(0.0, 5.0));
    let n = load(&native);
    let r = load(&rle);
    check_rt_dose(&r, 12.0);
    assert_eq!(stored(&r), stored(&n));
    assert_eq!(r.rescale(), n.rescale());

    // dcmtk agrees: its decode of our RLE, and our decode of its RLE.
    let (Some(dcmdrle), Some(dcmcrle)) = (
        common::tool("dcmdrle", "rt_dose_rle_decodes_to_the_native_values"),
        common::tool("dcmcrle", "rt_dose_rle_decodes_to_the_native_values"),
    ) else {
        return;
    };
    let theirs_decoded = dir.path().join("dcmdrle.dcm");
    common::run_tool(&dcmdrle, &[rle.as_os_str(), theirs_decoded.as_os_str()]);
    assert_eq!(stored(&load(&theirs_decoded)), stored(&n));
    let theirs_encoded = dir.path().join("dcmcrle.dcm");
    common::run_tool(&dcmcrle, &[native.as_os_str(), theirs_encoded.as_os_str()]);
    assert_eq!(stored(&load(&theirs_encoded)), stored(&n));
}

#[test]
fn rt_dose_with_a_wrong_offset_vector_is_refused_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let short = dir.path().join("short.dcm");
    RtDose::write(&short, Encoding::Native, &[0.0, 5.0]);
    let e = io::load(&short, &LoadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("short.dcm") && e.contains("GridFrameOffsetVector has 2 values for 6 frames"), "{e}");
    let stray = dir.path().join("stray.dcm");
    RtDose::write(&stray, Encoding::Native, &offsets(7.0, 5.0));
    let e = io::load(&stray, &LoadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("stray.dcm") && e.contains("neither 0"), "{e}");
}

#[test]
fn info_json_names_the_rt_dose_and_its_unit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dose.dcm");
    RtDose::write(&path, Encoding::Rle, &offsets(0.0, 5.0));
    let (code, out, err) =
        common::run(&[OsStr::new("info"), path.as_os_str(), OsStr::new("--json")], std::time::Duration::from_secs(30));
    assert_eq!(code, Some(0), "{err}");
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["modality"], "RTDOSE");
    assert_eq!(json["unit"], "Gy");
    assert_eq!(json["spacing_mm"][2].as_f64(), Some(5.0));
    let max = json["value_range"][1].as_f64().or(json["value_range"]["max"].as_f64()).unwrap();
    assert!((max - 70.0).abs() < 1e-6, "{json}");
}
