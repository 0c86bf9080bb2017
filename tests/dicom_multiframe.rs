//! Enhanced multi-frame DICOM (per-frame and shared functional groups,
//! PS3.3 C.7.6.16), deflated data sets, and the loader's progress reports.

mod common;

use dicom_core::value::{DataSetSequence, PrimitiveValue};
use dicom_core::{DataElement, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use glam::DVec3;
use penumbra::io::dicom::{DicomWriteOptions, write_series};
use penumbra::io::{self, LoadOptions, Progress};
use penumbra::phantom::PhantomKind;
use penumbra::volume::{Modality, Rescale};
use std::path::Path;
use std::sync::{Arc, Mutex};

fn ds(values: &[f64]) -> PrimitiveValue {
    PrimitiveValue::Strs(values.iter().map(|v| v.to_string()).collect())
}

fn item(elements: Vec<DataElement<InMemDicomObject>>) -> InMemDicomObject {
    InMemDicomObject::from_element_iter(elements)
}

fn sequence(tag: dicom_core::Tag, items: Vec<InMemDicomObject>) -> DataElement<InMemDicomObject> {
    DataElement::new(tag, VR::SQ, DataSetSequence::from(items))
}

/// Three 4×2 frames stored out of order (z = 6, 0, 3); frame f holds value 10·(f+1).
fn enhanced_ct(path: &Path) {
    enhanced(path, &[(6.0, None), (0.0, None), (3.0, None)]);
}

/// 4×2 frames at z, each with its Temporal Position Index and cardiac
/// trigger delay (ms) where given; frame f holds value 10·(f+1).
fn enhanced(path: &Path, frames: &[(f64, Option<(u32, f64)>)]) {
    let per_frame = frames
        .iter()
        .map(|(z, time)| {
            let mut groups = vec![sequence(
                tags::PLANE_POSITION_SEQUENCE,
                vec![item(vec![DataElement::new(tags::IMAGE_POSITION_PATIENT, VR::DS, ds(&[-5.0, -6.0, *z]))])],
            )];
            if let Some((index, delay_ms)) = time {
                groups.push(sequence(
                    tags::FRAME_CONTENT_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::TEMPORAL_POSITION_INDEX,
                        VR::UL,
                        PrimitiveValue::from(*index),
                    )])],
                ));
                groups.push(sequence(
                    tags::CARDIAC_SYNCHRONIZATION_SEQUENCE,
                    vec![item(vec![DataElement::new(
                        tags::NOMINAL_CARDIAC_TRIGGER_DELAY_TIME,
                        VR::FD,
                        PrimitiveValue::from(*delay_ms),
                    )])],
                ));
            }
            item(groups)
        })
        .collect();
    let n = frames.len() as u16;
    let shared = item(vec![
        sequence(
            tags::PIXEL_MEASURES_SEQUENCE,
            vec![item(vec![
                DataElement::new(tags::PIXEL_SPACING, VR::DS, ds(&[0.5, 0.25])),
                DataElement::new(tags::SLICE_THICKNESS, VR::DS, ds(&[3.0])),
            ])],
        ),
        sequence(
            tags::PLANE_ORIENTATION_SEQUENCE,
            vec![item(vec![DataElement::new(
                tags::IMAGE_ORIENTATION_PATIENT,
                VR::DS,
                ds(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            )])],
        ),
        sequence(
            tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE,
            vec![item(vec![
                DataElement::new(tags::RESCALE_INTERCEPT, VR::DS, ds(&[-100.0])),
                DataElement::new(tags::RESCALE_SLOPE, VR::DS, ds(&[2.0])),
            ])],
        ),
    ]);
    let pixels: dicom_core::value::C<u16> = (0..n).flat_map(|f| std::iter::repeat_n(10 * (f + 1), 8)).collect();
    let obj = InMemDicomObject::from_element_iter([
        DataElement::new(tags::SOP_CLASS_UID, VR::UI, PrimitiveValue::from(uids::ENHANCED_CT_IMAGE_STORAGE)),
        DataElement::new(tags::SOP_INSTANCE_UID, VR::UI, PrimitiveValue::from("2.25.77.1")),
        DataElement::new(tags::MODALITY, VR::CS, PrimitiveValue::from("CT")),
        DataElement::new(tags::SERIES_INSTANCE_UID, VR::UI, PrimitiveValue::from("2.25.77")),
        DataElement::new(tags::NUMBER_OF_FRAMES, VR::IS, PrimitiveValue::from(n.to_string())),
        sequence(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE, vec![shared]),
        sequence(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE, per_frame),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, PrimitiveValue::from("MONOCHROME2")),
        DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(2u16)),
        DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(4u16)),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)),
        DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(12u16)),
        DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(11u16)),
        DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, PrimitiveValue::from(0u16)),
        DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(pixels)),
    ]);
    obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap()
        .write_to_file(path)
        .unwrap();
}

#[test]
fn enhanced_ct_geometry_comes_from_functional_groups() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("enhanced.dcm");
    enhanced_ct(&path);
    let v = io::load(&path, &LoadOptions::default()).unwrap();
    assert_eq!(v.dims(), [4, 2, 3]);
    assert_eq!(v.spacing_mm(), DVec3::new(0.25, 0.5, 3.0));
    assert_eq!(v.origin_mm(), DVec3::new(-5.0, -6.0, 0.0));
    assert_eq!(v.rescale(), Rescale { slope: 2.0, intercept: -100.0 });
    assert_eq!(v.modality(), Modality::Ct);
    // Sorted by position: z = 0 is frame 2 (value 20), z = 3 frame 3, z = 6 frame 1.
    assert_eq!([v.stored(0, 0, 0), v.stored(0, 0, 1), v.stored(3, 1, 2)], [20.0, 30.0, 10.0]);
    assert_eq!(v.value(0, 0, 0), -60.0);
    assert!(v.warnings().is_empty(), "{:?}", v.warnings());
}

/// An enhanced multi-frame image of two time points (Frame Content's
/// Temporal Position Index), its frames interleaved and out of order.
#[test]
fn enhanced_frames_with_temporal_positions_are_time_points() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("enhanced-4d.dcm");
    // Frames 1–6: (z, time point, delay): values 10 … 60.
    let frames = [(3.0, 2, 350.0), (0.0, 1, 0.0), (6.0, 1, 0.0), (0.0, 2, 350.0), (3.0, 1, 0.0), (6.0, 2, 350.0)];
    enhanced(&path, &frames.map(|(z, t, d)| (z, Some((t, d)))));
    for (t, expected) in [(0, [20.0, 50.0, 30.0]), (1, [40.0, 10.0, 60.0])] {
        let v = io::load(&path, &LoadOptions { time_point: Some(t), ..Default::default() }).unwrap();
        assert_eq!(v.dims(), [4, 2, 3]);
        assert_eq!([v.stored(0, 0, 0), v.stored(0, 0, 1), v.stored(0, 0, 2)], expected, "time point {t}");
        assert_eq!((v.time().index, v.time().count), (t, 2));
        assert_eq!(v.time().times_s, Some(vec![0.0, 0.35]));
        assert!(v.warnings().is_empty(), "{:?}", v.warnings());
    }
}

#[test]
fn deflated_explicit_little_endian_loads() {
    let dir = tempfile::tempdir().unwrap();
    let volume = PhantomKind::SheppLogan.generate([12, 10, 3]);
    let files = write_series(&volume, &dir.path().join("s"), &DicomWriteOptions::default(), false).unwrap();
    for f in &files {
        common::edit_dicom(f, |obj| {
            obj.meta_mut().set_transfer_syntax(
                &dicom_transfer_syntax_registry::entries::DEFLATED_EXPLICIT_VR_LITTLE_ENDIAN.erased(),
            );
        });
    }
    let meta = dicom_object::open_file(&files[0]).unwrap().meta().transfer_syntax().trim_end_matches('\0').to_string();
    assert_eq!(meta, uids::DEFLATED_EXPLICIT_VR_LITTLE_ENDIAN);
    let back = io::load(&dir.path().join("s"), &LoadOptions::default()).unwrap();
    assert_eq!(back.voxels(), volume.voxels());
}

/// A deflated series of the Shepp–Logan phantom, one file per slice.
fn deflated_series(dir: &Path, dims: [usize; 3]) -> Vec<std::path::PathBuf> {
    let volume = PhantomKind::SheppLogan.generate(dims);
    let files = write_series(&volume, &dir.join("s"), &DicomWriteOptions::default(), false).unwrap();
    for f in &files {
        common::edit_dicom(f, |obj| {
            obj.meta_mut().set_transfer_syntax(
                &dicom_transfer_syntax_registry::entries::DEFLATED_EXPLICIT_VR_LITTLE_ENDIAN.erased(),
            );
        });
    }
    files
}

/// Inflates a deflated file's data set, edits it and deflates it back.
fn edit_inflated(path: &Path, edit: impl FnOnce(&mut Vec<u8>)) {
    use std::io::{Read, Write};
    let bytes = std::fs::read(path).unwrap();
    let meta_end = 144 + u32::from_le_bytes(bytes[140..144].try_into().unwrap()) as usize;
    let mut body = Vec::new();
    flate2::read::DeflateDecoder::new(&bytes[meta_end..]).read_to_end(&mut body).unwrap();
    edit(&mut body);
    let mut deflater = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
    deflater.write_all(&body).unwrap();
    std::fs::write(path, [&bytes[..meta_end], &deflater.finish().unwrap()[..]].concat()).unwrap();
}

#[test]
fn a_lying_length_inside_a_deflated_data_set_is_refused_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let file = deflated_series(dir.path(), [12, 10, 2]).swap_remove(0);
    edit_inflated(&file, |body| {
        // Pixel Data (7FE0,0010) OW: its 32-bit length now claims 2 GB.
        let at = body.windows(4).position(|w| w == [0xE0, 0x7F, 0x10, 0x00]).expect("pixel data");
        body[at + 8..at + 12].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
    });
    let err = io::load(&file, &LoadOptions::default()).expect_err("a lying length");
    let message = err.to_string();
    assert!(message.contains(&file.file_name().unwrap().to_string_lossy().to_string()), "{message}");
    assert!(message.contains("of the inflated data set") && message.contains("claims 2147483632 bytes"), "{message}");
}

#[test]
fn a_deflated_data_set_inflating_past_the_memory_limit_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // One slice of 256 × 256 × 2 bytes inflates to 128 KiB and more; the limit is 64 KiB.
    let file = deflated_series(dir.path(), [256, 256, 2]).swap_remove(0);
    let options = LoadOptions { max_bytes: Some(64 << 10), ..Default::default() };
    let message = io::load(&file, &options).expect_err("over the limit").to_string();
    assert!(message.contains("inflates to more than 64.0 KiB"), "{message}");
    // Under a limit it fits, the same file loads.
    let options = LoadOptions { max_bytes: Some(1 << 20), ..Default::default() };
    assert_eq!(io::load(&file, &options).unwrap().dims(), [256, 256, 1]);
}

#[test]
fn progress_reaches_every_slice() {
    let dir = tempfile::tempdir().unwrap();
    write_series(&PhantomKind::ShadowScene.generate([8, 8, 6]), dir.path(), &DicomWriteOptions::default(), false)
        .unwrap();
    let seen: Arc<Mutex<Vec<Progress>>> = Arc::default();
    let sink = seen.clone();
    let options = LoadOptions { progress: Some(Arc::new(move |p| sink.lock().unwrap().push(p))), ..Default::default() };
    io::load(dir.path(), &options).unwrap();
    let seen = seen.lock().unwrap();
    for stage in ["reading headers", "decoding slices"] {
        let done: Vec<u64> = seen.iter().filter(|p| p.stage == stage).map(|p| p.done).collect();
        assert_eq!(done.len(), 6, "{stage}: {seen:?}");
        assert_eq!(done.iter().max(), Some(&6));
        assert!(seen.iter().filter(|p| p.stage == stage).all(|p| p.total == 6));
    }
}

#[test]
fn a_cancelled_load_stops_at_the_next_file() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let dir = tempfile::tempdir().unwrap();
    write_series(&PhantomKind::ShadowScene.generate([8, 8, 40]), dir.path(), &DicomWriteOptions::default(), false)
        .unwrap();
    // Cancelled from the progress callback once three slices are decoded.
    let cancel = Arc::new(AtomicBool::new(false));
    let decoded = Arc::new(Mutex::new(0u64));
    let (flag, count) = (cancel.clone(), decoded.clone());
    let options = LoadOptions {
        progress: Some(Arc::new(move |p: Progress| {
            if p.stage == "decoding slices" {
                *count.lock().unwrap() += 1;
                if p.done >= 3 {
                    flag.store(true, Ordering::Relaxed);
                }
            }
        })),
        cancel: Some(cancel.clone()),
        ..Default::default()
    };
    let err = io::load(dir.path(), &options).expect_err("cancelled");
    assert!(matches!(err, io::LoadError::Cancelled { .. }), "{err}");
    assert!(err.to_string().ends_with("loading cancelled"), "{err}");
    let decoded = *decoded.lock().unwrap();
    // Slices decode in parallel: those already started finish, no more.
    assert!((3..=3 + rayon::current_num_threads() as u64).contains(&decoded), "{decoded} of 40 slices decoded");
    // Cancelled before it starts: not one header is read.
    let reports = Arc::new(Mutex::new(0));
    let count = reports.clone();
    let options = LoadOptions {
        progress: Some(Arc::new(move |_| *count.lock().unwrap() += 1)),
        cancel: Some(cancel),
        ..Default::default()
    };
    let err = io::load(dir.path(), &options).expect_err("cancelled");
    assert!(matches!(err, io::LoadError::Cancelled { .. }), "{err}");
    assert_eq!(*reports.lock().unwrap(), 0, "headers were read after the cancel");
}
