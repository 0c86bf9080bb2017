//! A corrupted-file corpus: broken variants derived from valid files (the
//! real ones of ../shared/data where present, and files written from
//! phantoms always), each loaded in-process. Every variant must load (with
//! warnings) or fail with an error naming the file — never panic, never run
//! past 10 s, never allocate what a lying header claims.

mod common;

use common::dicom_files::{Encoding, RtDose};
use penumbra::io::{LoadOptions, SaveFormat, load_paths, save};
use penumbra::phantom::PhantomKind;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Decoded volumes above this are refused (well under the test machine's memory).
const LIMIT_BYTES: u64 = 256 << 20;
const TIME_LIMIT: Duration = Duration::from_secs(10);

struct Variant {
    name: String,
    paths: Vec<PathBuf>,
    /// The file the error must name (any of `paths` when `None`).
    culprit: Option<PathBuf>,
}

fn rewrite(src: &Path, dst: &Path, edit: impl FnOnce(&mut Vec<u8>)) {
    let mut bytes = std::fs::read(src).unwrap();
    edit(&mut bytes);
    std::fs::write(dst, bytes).unwrap();
}

/// Where a text header ends (the blank line of NRRD, ElementDataFile of MHA).
fn header_len(bytes: &[u8]) -> usize {
    if let Some(i) = bytes.windows(2).position(|w| w == b"\n\n") {
        return i + 2;
    }
    if let Some(i) = bytes.windows(15).position(|w| w == b"ElementDataFile") {
        return bytes[i..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |n| i + n + 1);
    }
    348.min(bytes.len()) // NIfTI-1
}

/// Replaces the first occurrence of `from` in a text header.
fn replace_in(bytes: &mut Vec<u8>, from: &str, to: &str) -> bool {
    let Some(i) = bytes.windows(from.len()).position(|w| w == from.as_bytes()) else { return false };
    bytes.splice(i..i + from.len(), to.bytes());
    true
}

/// Byte-level variants of one single-file volume.
fn file_variants(src: &Path, out: &Path, tag: &str) -> Vec<Variant> {
    let bytes = std::fs::read(src).unwrap();
    let header = header_len(&bytes);
    let ext = src.file_name().unwrap().to_string_lossy().split_once('.').map_or(String::new(), |(_, e)| e.to_string());
    let mut v = Vec::new();
    let mut add = |name: String, edit: &dyn Fn(&mut Vec<u8>)| {
        let dst = out.join(format!("{tag}-{}.{ext}", v.len()));
        rewrite(src, &dst, |b| edit(b));
        v.push(Variant { name: format!("{tag}: {name}"), paths: vec![dst.clone()], culprit: Some(dst) });
    };
    // Truncations: inside the header, at its end, in the data, one byte short.
    for cut in
        [0, 7, header / 2, header.saturating_sub(1), header, header + (bytes.len() - header) / 2, bytes.len() - 1]
    {
        add(format!("truncated at {cut} of {}", bytes.len()), &|b: &mut Vec<u8>| b.truncate(cut));
    }
    // Flipped bytes in the header.
    for at in [0, 4, header / 3, header / 2, 2 * header / 3, header.saturating_sub(2)] {
        add(format!("header byte {at} flipped"), &|b: &mut Vec<u8>| {
            if at < b.len() {
                b[at] ^= 0xA5;
            }
        });
    }
    // A run of garbage over the start of the data.
    add("garbage over the data".into(), &|b: &mut Vec<u8>| {
        let end = (header + 64).min(b.len());
        for (i, x) in b[header..end].iter_mut().enumerate() {
            *x = (i as u8).wrapping_mul(97) ^ 0x5A;
        }
    });
    // Extra trailing bytes.
    add("trailing bytes".into(), &|b: &mut Vec<u8>| b.extend_from_slice(&[0xAB; 777]));
    v
}

/// Header edits that make the dims or sizes lie.
fn lying_headers(src: &Path, out: &Path, tag: &str, edits: &[(&str, &str)]) -> Vec<Variant> {
    let ext = src.file_name().unwrap().to_string_lossy().split_once('.').map_or(String::new(), |(_, e)| e.to_string());
    let mut v = Vec::new();
    for (i, (from, to)) in edits.iter().enumerate() {
        let dst = out.join(format!("{tag}-lie{i}.{ext}"));
        let mut bytes = std::fs::read(src).unwrap();
        assert!(replace_in(&mut bytes, from, to), "{tag}: {from:?} not in the header");
        std::fs::write(&dst, bytes).unwrap();
        v.push(Variant { name: format!("{tag}: {from:?} → {to:?}"), paths: vec![dst.clone()], culprit: Some(dst) });
    }
    v
}

/// NIfTI-1: dim[1..3] are i16 at bytes 42, 44, 46 (little endian here).
fn nifti_variants(src: &Path, out: &Path) -> Vec<Variant> {
    let mut v = Vec::new();
    for (i, (field, value)) in
        [(42usize, i16::MAX), (44, -3), (46, 0), (40, 9), (70, 999), (108, -1), (72, 3)].iter().enumerate()
    {
        let dst = out.join(format!("nifti-field{i}.nii"));
        rewrite(src, &dst, |b| {
            let bytes =
                if *field == 108 { (*value as f32).to_le_bytes().to_vec() } else { value.to_le_bytes().to_vec() };
            // The file may be big-endian: write the value in its own byte order.
            let big = i32::from_le_bytes([b[0], b[1], b[2], b[3]]) != 348;
            let bytes: Vec<u8> = if big { bytes.into_iter().rev().collect() } else { bytes };
            b[*field..*field + bytes.len()].copy_from_slice(&bytes);
        });
        v.push(Variant {
            name: format!("nifti: header field at {field} = {value}"),
            paths: vec![dst.clone()],
            culprit: Some(dst),
        });
    }
    v
}

/// Series-level variants of a DICOM folder: slices removed, duplicated,
/// from another series, with other Rows, with broken element lengths.
fn series_variants(files: &[PathBuf], other_series: &[PathBuf], out: &Path) -> Vec<Variant> {
    let mut v = Vec::new();
    let n = files.len();
    let mut set = |name: &str, paths: Vec<PathBuf>, culprit: Option<PathBuf>| {
        v.push(Variant { name: format!("dicom: {name}"), paths, culprit });
    };
    set(
        "a slice removed",
        files.iter().enumerate().filter(|(i, _)| *i != n / 2).map(|(_, p)| p.clone()).collect(),
        None,
    );
    let mut dup = files.to_vec();
    dup.push(files[n / 3].clone());
    set("a slice given twice", dup, None);
    let mut mixed = files.to_vec();
    mixed.push(other_series[0].clone());
    set("a slice of another series mixed in", mixed, None);
    for (i, (what, edit)) in [
        ("Rows changed on one slice", 0usize),
        ("a value length runs past the file", 1),
        ("pixel data cut short", 2),
        ("the preamble's DICM magic lost", 3),
        ("an odd element length", 4),
    ]
    .into_iter()
    .enumerate()
    {
        let bad = out.join(format!("dicom-edit{i}.dcm"));
        rewrite(&files[1], &bad, |b| match edit {
            0 => {
                // (0028,0010) US Rows: the value follows the tag after 4 bytes
                // in both encodings ("US" + u16 length, or a u32 length).
                if let Some(p) = b.windows(4).position(|w| w == [0x28, 0x00, 0x10, 0x00]) {
                    b[p + 8] = b[p + 8].wrapping_add(7);
                }
            }
            1 => {
                // The first (0008,xxxx) element's length set to 0x7FFFFFF0.
                if let Some(p) = b[132..].windows(2).position(|w| w == [0x08, 0x00]).map(|p| p + 132) {
                    let len_at = if b[p + 4].is_ascii_uppercase() { p + 6 } else { p + 4 };
                    b[len_at..len_at + 2].copy_from_slice(&[0xF0, 0xFF]);
                }
            }
            2 => b.truncate(b.len() - b.len() / 4),
            3 => b[128] = b'X',
            _ => {
                if let Some(p) = b[132..].windows(4).position(|w| w == [0x10, 0x00, 0x10, 0x00]).map(|p| p + 132) {
                    let len_at = if b[p + 4].is_ascii_uppercase() { p + 6 } else { p + 4 };
                    b[len_at] |= 1;
                }
            }
        });
        let mut paths = files.to_vec();
        paths[1] = bad.clone();
        set(what, paths, Some(bad));
    }
    v
}

/// Loads `v` on a thread: no panic, within the time limit; a failure names the file.
fn check(v: &Variant) -> Result<&'static str, String> {
    let paths = v.paths.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let start = Instant::now();
    std::thread::spawn(move || {
        let options = LoadOptions { max_bytes: Some(LIMIT_BYTES), ..Default::default() };
        let load = std::panic::AssertUnwindSafe(|| load_paths(&paths, &options).map(|vol| vol.warnings().len()));
        let result = std::panic::catch_unwind(load);
        let _ = tx.send(result.map(|r| r.map_err(|e| e.to_string())));
    });
    let outcome = rx.recv_timeout(TIME_LIMIT).map_err(|_| format!("{}: still running after {TIME_LIMIT:?}", v.name))?;
    let elapsed = start.elapsed();
    match outcome {
        Err(_) => Err(format!("{}: panicked", v.name)),
        Ok(Ok(0)) => Ok("loaded"),
        Ok(Ok(_)) => Ok("loaded with warnings"),
        Ok(Err(message)) => {
            let names = |p: &PathBuf| {
                let name = p.file_name().unwrap().to_string_lossy();
                message.contains(&*name) || message.contains(&*p.parent().unwrap().to_string_lossy())
            };
            let named = match &v.culprit {
                Some(c) => names(c),
                None => v.paths.iter().any(names),
            };
            if !named {
                return Err(format!("{}: the error does not name the file: {message}", v.name));
            }
            if message.trim().len() < 20 {
                return Err(format!("{}: the error gives no reason: {message}", v.name));
            }
            assert!(elapsed < TIME_LIMIT);
            Ok("refused")
        }
    }
}

fn dicom_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
}

/// Corrupted variants of files written from phantoms (NRRD, MetaImage,
/// DICOM series and slices, deflated, the codecs penumbra decodes
/// itself), and a second DICOM series to mix in.
fn phantom_variants(out: &Path) -> (Vec<Variant>, PathBuf) {
    let mut variants = Vec::new();
    let phantom = PhantomKind::SheppLogan.generate([24, 20, 16]);
    let nrrd = out.join("base.nrrd");
    let mha = out.join("base.mha");
    save(&phantom, &nrrd, SaveFormat::Nrrd, false).unwrap();
    save(&phantom, &mha, SaveFormat::MetaImage, false).unwrap();
    variants.extend(file_variants(&nrrd, out, "nrrd"));
    variants.extend(file_variants(&mha, out, "mha"));
    variants.extend(lying_headers(
        &nrrd,
        out,
        "nrrd",
        &[
            ("sizes: 24 20 16", "sizes: 100000 100000 100000"),
            ("sizes: 24 20 16", "sizes: 24 20 1600"),
            ("sizes: 24 20 16", "sizes: 24 20 -16"),
            ("sizes: 24 20 16", "sizes: 18446744073709551615 2 2"),
            ("dimension: 3", "dimension: 9"),
            ("encoding: gzip", "encoding: bzip2"),
        ],
    ));
    variants.extend(lying_headers(
        &mha,
        out,
        "mha",
        &[
            ("DimSize = 24 20 16", "DimSize = 90000 90000 90000"),
            ("DimSize = 24 20 16", "DimSize = 24 20 99"),
            ("DimSize = 24 20 16", "DimSize = 0 20 16"),
            ("NDims = 3", "NDims = 2"),
        ],
    ));
    // 4D: a NRRD with three time points, a NIfTI with three; their time
    // dimension lies, the files are cut and flipped.
    let nrrd4 = out.join("base4d.nrrd");
    let phases: Vec<_> = (0..3).map(|_| phantom.clone()).collect();
    penumbra::io::save_time_points(&phases, Some(0.5), &nrrd4, SaveFormat::Nrrd, false).unwrap();
    variants.extend(file_variants(&nrrd4, out, "nrrd-4d"));
    variants.extend(lying_headers(
        &nrrd4,
        out,
        "nrrd-4d",
        &[
            ("sizes: 24 20 16 3", "sizes: 24 20 16 0"),
            ("sizes: 24 20 16 3", "sizes: 24 20 16 18446744073709551615"),
            ("sizes: 24 20 16 3", "sizes: 24 20 16 3000000"),
            ("kinds: domain domain domain time", "kinds: 3-vector domain domain time"),
            ("dimension: 4", "dimension: 3"),
        ],
    ));
    let nii4 = out.join("base4d.nii");
    common::write_4d_nifti(&nii4);
    variants.extend(file_variants(&nii4, out, "nifti-4d"));
    let series_dir = out.join("series");
    let other_dir = out.join("other");
    save(&phantom, &series_dir, SaveFormat::Dicom, false).unwrap();
    save(&PhantomKind::SheppLogan.generate([24, 20, 6]), &other_dir, SaveFormat::Dicom, false).unwrap();
    variants.extend(series_variants(&dicom_files(&series_dir), &dicom_files(&other_dir), out));
    variants.extend(file_variants(&dicom_files(&series_dir)[3], out, "dicom-slice"));
    // The same slice deflated: cuts and flips land in the deflate stream.
    let deflated = out.join("deflated.dcm");
    std::fs::copy(dicom_files(&series_dir)[3].clone(), &deflated).unwrap();
    common::edit_dicom(&deflated, |obj| {
        obj.meta_mut()
            .set_transfer_syntax(&dicom_transfer_syntax_registry::entries::DEFLATED_EXPLICIT_VR_LITTLE_ENDIAN.erased());
    });
    variants.extend(file_variants(&deflated, out, "dicom-deflated"));
    // The encodings penumbra decodes itself: 12-bit JPEG, JPEG-LS
    // near-lossless (committed, made by dcmtk), a 32-bit RT Dose natively
    // and in RLE.
    let codecs = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/codecs");
    for name in ["ct12-jpeg-extended.dcm", "ct12-jpegls-near.dcm", "us8-jpeg-baseline.dcm"] {
        variants.extend(file_variants(&codecs.join(name), out, name));
    }
    let grid: Vec<f64> = (0..RtDose::FRAMES).map(|k| 5.0 * k as f64).collect();
    for (encoding, name) in [(Encoding::Native, "rtdose-native.dcm"), (Encoding::Rle, "rtdose-rle.dcm")] {
        let path = out.join(name);
        RtDose::write(&path, encoding, &grid);
        variants.extend(file_variants(&path, out, name));
    }
    (variants, other_dir)
}

/// Corrupted variants of the shared data set's real files.
fn real_file_variants(data: &Path, out: &Path, other_dir: &Path) -> Vec<Variant> {
    let mut variants = Vec::new();
    variants.extend(file_variants(&data.join("nrrd_tooth/tooth.nrrd"), out, "tooth"));
    variants.extend(file_variants(&data.join("mr_brain_nrrd/brain1_image.nrrd"), out, "brain"));
    variants.extend(file_variants(&data.join("us3d_spine_phantom/SpinePhantomFreehandReconstructed.mha"), out, "us"));
    let nii = data.join("nifti_bigendian/anatomical.nii");
    variants.extend(file_variants(&nii, out, "nifti"));
    variants.extend(nifti_variants(&nii, out));
    for syntax in ["uncompressed", "jpeg_lossless_sv1", "jpegls_lossless", "rle_lossless"] {
        let files: Vec<PathBuf> = dicom_files(&data.join("ct_pancreas_philips").join(syntax))
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "dcm"))
            .take(6)
            .collect();
        let sub = out.join(syntax);
        std::fs::create_dir_all(&sub).unwrap();
        for v in series_variants(&files, &dicom_files(other_dir), &sub) {
            variants.push(Variant { name: format!("{syntax} {}", v.name), ..v });
        }
    }
    for name in ["emri_small.dcm", "emri_small_RLE.dcm", "emri_small_jpeg_ls_lossless.dcm", "emri_small_big_endian.dcm"]
    {
        variants.extend(file_variants(&data.join("mr_emri_multiframe_dicom").join(name), out, name));
    }
    variants
}

#[test]
fn every_corrupted_variant_loads_or_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    // Files written from phantoms: always there.
    let (mut variants, other_dir) = phantom_variants(out);
    let phantom_only = variants.len();
    // The real files, where present.
    if let Some(data) = common::shared_data("corrupted corpus from real files") {
        variants.extend(real_file_variants(&data, out, &other_dir));
    }

    assert!(phantom_only >= 50, "only {phantom_only} variants without the data set");
    let mut failures = Vec::new();
    let mut tally = std::collections::BTreeMap::new();
    for v in &variants {
        match check(v) {
            Ok(outcome) => *tally.entry(outcome).or_insert(0) += 1,
            Err(e) => failures.push(e),
        }
    }
    eprintln!("{} variants ({phantom_only} from phantom-written files): {tally:?}", variants.len());
    assert!(
        failures.is_empty(),
        "{} of {} variants misbehaved:\n{}",
        failures.len(),
        variants.len(),
        failures.join("\n")
    );
}

#[test]
fn pipes_and_devices_are_refused_not_waited_on() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.nrrd");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
    assert!(made, "mkfifo (coreutils) is needed for this test");
    let nhdr = dir.path().join("zero.nhdr");
    std::fs::write(&nhdr, "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: /dev/zero\n\n")
        .unwrap();
    let mhd = dir.path().join("zero.mhd");
    std::fs::write(&mhd, "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = /dev/zero\n").unwrap();
    let folder = dir.path().join("series");
    std::fs::create_dir(&folder).unwrap();
    let made = std::process::Command::new("mkfifo").arg(folder.join("slice.dcm")).status().map(|s| s.success());
    assert!(made.unwrap_or(false));
    for (v, culprit) in
        [(&fifo, &fifo), (&nhdr, &PathBuf::from("/dev/zero")), (&mhd, &PathBuf::from("/dev/zero")), (&folder, &folder)]
    {
        let variant = Variant { name: v.display().to_string(), paths: vec![v.clone()], culprit: Some(culprit.clone()) };
        assert_eq!(check(&variant), Ok("refused"), "{}", v.display());
    }
    // A preset "file" that is a pipe: refused, not read forever.
    let preset = dir.path().join("preset.json");
    assert!(std::process::Command::new("mkfifo").arg(&preset).status().is_ok_and(|s| s.success()));
    let err = penumbra::preset::import_file(&preset).expect_err("a pipe");
    assert!(err.to_string().contains("preset.json") && err.to_string().contains("not a regular file"), "{err}");
}
