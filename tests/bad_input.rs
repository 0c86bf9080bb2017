//! Bad input through the CLI: a clear error naming the file and the
//! reason, exit code 1, no panic, no hang, no huge allocation.

mod common;

use dicom_core::value::PrimitiveValue;
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use penumbra::io::dicom::{DicomWriteOptions, write_series};
use penumbra::io::{SaveFormat, save};
use penumbra::phantom::PhantomKind;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// `penumbra info ARGS…` must fail cleanly with a message containing each of `expected`.
fn expect_error(args: &[&OsStr], expected: &[&str]) -> String {
    let mut full: Vec<&OsStr> = vec![OsStr::new("info")];
    full.extend_from_slice(args);
    let (code, _, err) = common::run(&full, Duration::from_secs(20));
    assert_eq!(code, Some(1), "exit code for {args:?}; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for e in expected {
        assert!(err.contains(e), "expected '{e}' in: {err}");
    }
    err
}

fn phantom_file(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(name);
    let format = SaveFormat::from_path(&path).unwrap();
    save(&PhantomKind::ShadowScene.generate([32, 32, 32]), &path, format, false).unwrap();
    path
}

fn truncate(path: &Path, keep: f64) {
    let bytes = std::fs::read(path).unwrap();
    std::fs::write(path, &bytes[..(bytes.len() as f64 * keep) as usize]).unwrap();
}

fn dicom_series(dir: &Path, uid: &str) -> Vec<PathBuf> {
    let options = DicomWriteOptions { series_uid: Some(uid.into()), ..Default::default() };
    write_series(&PhantomKind::ShadowScene.generate([16, 16, 4]), dir, &options, false).unwrap()
}

/// A DICOM object with no image: a Basic Text SR, or a DICOMDIR.
fn non_image(path: &Path, sop_class: &str) {
    let obj = InMemDicomObject::from_element_iter([
        DataElement::new(tags::SOP_CLASS_UID, VR::UI, PrimitiveValue::from(sop_class)),
        DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, PrimitiveValue::from("2.25.42")),
        DataElement::new(tags::MODALITY, VR::CS, PrimitiveValue::from("SR")),
    ]);
    obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap()
        .write_to_file(path)
        .unwrap();
}

#[test]
fn truncated_files_of_every_format() {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = phantom_file(dir.path(), "cut.nrrd");
    truncate(&nrrd, 0.5);
    expect_error(&[nrrd.as_os_str()], &["cut.nrrd", "compressed data"]);
    let mha = phantom_file(dir.path(), "cut.mha");
    truncate(&mha, 0.5);
    expect_error(&[mha.as_os_str()], &["cut.mha"]);
    let series = dicom_series(&dir.path().join("dcm"), "2.25.100");
    truncate(&series[0], 0.6);
    expect_error(&[series[0].as_os_str()], &["IM00001.dcm"]);
    truncate(&series[1], 0.05);
    expect_error(&[series[1].as_os_str()], &["IM00002.dcm"]);
    let nii = dir.path().join("cut.nii");
    std::fs::write(&nii, [0x5c, 0x01, 0, 0, 0, 0]).unwrap();
    expect_error(&[nii.as_os_str()], &["cut.nii", "348-byte NIfTI header"]);
}

#[test]
fn non_image_dicom_files() {
    let dir = tempfile::tempdir().unwrap();
    let sr = dir.path().join("report.dcm");
    non_image(&sr, uids::BASIC_TEXT_SR_STORAGE);
    expect_error(&[sr.as_os_str()], &["report.dcm", "not an image", "Basic Text SR"]);
    let dicomdir = dir.path().join("DICOMDIR");
    non_image(&dicomdir, uids::MEDIA_STORAGE_DIRECTORY_STORAGE);
    expect_error(&[dicomdir.as_os_str()], &["DICOMDIR", "not an image", "Directory"]);
}

#[test]
fn a_folder_without_images() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    non_image(&dir.path().join("sub/report.dcm"), uids::BASIC_TEXT_SR_STORAGE);
    expect_error(
        &[dir.path().as_os_str()],
        &["no DICOM images found", "2 files searched", "1 not DICOM", "1 without pixel data"],
    );
    let empty = tempfile::tempdir().unwrap();
    expect_error(&[empty.path().as_os_str()], &["no DICOM images found", "0 files searched"]);
}

#[test]
fn mixed_series_without_a_choice() {
    let dir = tempfile::tempdir().unwrap();
    dicom_series(&dir.path().join("a"), "2.25.201");
    dicom_series(&dir.path().join("b"), "2.25.202");
    let err = expect_error(&[dir.path().as_os_str()], &["2 series found", "--series", "2.25.201", "2.25.202"]);
    assert!(err.contains(&dir.path().display().to_string()));
    let (code, out, _) = common::run(
        &[OsStr::new("info"), dir.path().as_os_str(), OsStr::new("--series"), OsStr::new("2.25.202")],
        Duration::from_secs(20),
    );
    assert_eq!(code, Some(0));
    assert!(out.contains("2.25.202"));
}

#[test]
fn mismatched_rows_and_columns() {
    let dir = tempfile::tempdir().unwrap();
    let files = dicom_series(dir.path(), "2.25.300");
    common::edit_dicom(&files[2], |obj| {
        obj.put(DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(8u16)));
    });
    expect_error(&[dir.path().as_os_str()], &["mismatched Rows/Columns", "IM00003.dcm"]);
}

#[test]
fn header_dims_that_do_not_match_the_data() {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = dir.path().join("short.nrrd");
    let mut bytes = b"NRRD0004\ntype: short\ndimension: 3\nsizes: 4 4 4\nendian: little\nencoding: raw\n\n".to_vec();
    bytes.extend_from_slice(&[0; 100]);
    std::fs::write(&nrrd, bytes).unwrap();
    expect_error(&[nrrd.as_os_str()], &["short.nrrd", "100 bytes", "128 bytes"]);

    let raw = dir.path().join("data.raw");
    std::fs::write(&raw, [0u8; 1000]).unwrap();
    expect_error(
        &[raw.as_os_str(), OsStr::new("--dims"), OsStr::new("10,10,10"), OsStr::new("--type"), OsStr::new("i16")],
        &["data.raw", "1000 bytes", "2000 bytes"],
    );

    let mhd = dir.path().join("v.mhd");
    std::fs::write(dir.path().join("v.raw"), [0u8; 10]).unwrap();
    std::fs::write(
        &mhd,
        "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = v.raw\n",
    )
    .unwrap();
    expect_error(&[mhd.as_os_str()], &["v.raw", "10 bytes", "8 bytes"]);
}

#[test]
fn huge_or_overflowing_dims_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let huge = dir.path().join("huge.nrrd");
    std::fs::write(
        &huge,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nendian: little\nencoding: raw\n\n",
    )
    .unwrap();
    expect_error(&[huge.as_os_str()], &["huge.nrrd", "refused before allocating", "of memory available"]);
    let overflow = dir.path().join("overflow.mha");
    std::fs::write(&overflow, "ObjectType = Image\nNDims = 3\nDimSize = 4294967295 4294967295 4294967295\nElementType = MET_DOUBLE\nElementDataFile = LOCAL\n").unwrap();
    expect_error(&[overflow.as_os_str()], &["overflow.mha", "overflow"]);
    let raw = dir.path().join("tiny.raw");
    std::fs::write(&raw, [0u8; 8]).unwrap();
    expect_error(
        &[
            raw.as_os_str(),
            OsStr::new("--dims"),
            OsStr::new("65536,65536,65536"),
            OsStr::new("--type"),
            OsStr::new("u16"),
        ],
        &["tiny.raw", "refused before allocating"],
    );
}

#[test]
fn the_memory_ceiling_is_configurable() {
    let dir = tempfile::tempdir().unwrap();
    // 32³ voxels of i16: 64 KiB.
    let v = phantom_file(dir.path(), "v.nrrd");
    let info = |args: &[&str], env: Option<&str>| {
        let mut cmd = common::penumbra();
        cmd.arg("info").arg(&v).args(args);
        match env {
            Some(limit) => cmd.env("PENUMBRA_MAX_MEMORY", limit),
            None => cmd.env_remove("PENUMBRA_MAX_MEMORY"),
        };
        common::run_command(&mut cmd, Duration::from_secs(20))
    };
    let (code, _, err) = info(&["--max-memory", "32KiB"], None);
    assert_eq!(code, Some(1), "{err}");
    for part in ["v.nrrd", "64.0 KiB", "limit of 32.0 KiB (the configured limit)", "--max-memory"] {
        assert!(err.contains(part), "expected '{part}' in: {err}");
    }
    let (code, _, err) = info(&[], Some("40KiB"));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("limit of 40.0 KiB (PENUMBRA_MAX_MEMORY=40KiB)"), "{err}");
    // The flag wins over the environment; a generous limit loads.
    let (code, _, err) = info(&["--max-memory", "1MiB"], Some("40KiB"));
    assert_eq!(code, Some(0), "{err}");
    let (code, _, err) = info(&["--max-memory", "lots"], None);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("'lots' is not a size"), "{err}");
}

#[test]
fn an_unknown_transfer_syntax() {
    let dir = tempfile::tempdir().unwrap();
    let files = dicom_series(dir.path(), "2.25.400");
    // Same length as Explicit VR Little Endian's UID, so the meta group stays valid.
    let mut bytes = std::fs::read(&files[0]).unwrap();
    let explicit = uids::EXPLICIT_VR_LITTLE_ENDIAN.as_bytes();
    let at = bytes.windows(explicit.len()).position(|w| w == explicit).unwrap();
    bytes[at..at + explicit.len()].copy_from_slice(b"1.2.840.99999.9.9.9");
    std::fs::write(&files[0], bytes).unwrap();
    expect_error(&[files[0].as_os_str()], &["IM00001.dcm", "transfer syntax 1.2.840.99999.9.9.9", "not supported"]);
}

#[test]
fn a_directory_that_cannot_be_read() {
    let base = tempfile::tempdir().unwrap();
    let locked = base.path().join("locked");
    std::fs::create_dir(&locked).unwrap();
    dicom_series(&locked.join("inner"), "2.25.500");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(base.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
    let root = std::process::Command::new("id").arg("-u").output().map(|o| o.stdout == b"0\n").unwrap_or(false);
    let mut cmd = if root {
        // Root reads any directory: run as nobody to see the permission error.
        let mut c = std::process::Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", env!("CARGO_BIN_EXE_penumbra")]);
        c
    } else {
        common::penumbra()
    };
    cmd.arg("info").arg(&locked);
    let (code, _, err) = common::run_command(&mut cmd, Duration::from_secs(20));
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("locked") && err.contains("Permission denied"), "{err}");
}
