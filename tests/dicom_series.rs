//! DICOM series assembly on series written by penumbra, then edited to have
//! the defects real exports have.

mod common;

use dicom_dictionary_std::tags;
use glam::{DAffine3, DMat3, DQuat, DVec3};
use penumbra::io::dicom::{self, DicomWriteOptions};
use penumbra::io::{self, LoadError, LoadOptions};
use penumbra::phantom::PhantomKind;
use penumbra::volume::Warning;
use penumbra::volume::{Modality, Rescale, Volume, VoxelData};
use std::path::{Path, PathBuf};

fn load(path: &Path) -> Result<Volume, LoadError> {
    io::load(path, &LoadOptions::default())
}

fn write(volume: &Volume, dir: &Path, series_uid: &str) -> Vec<PathBuf> {
    let options = DicomWriteOptions { series_uid: Some(series_uid.into()), ..Default::default() };
    dicom::write_series(volume, dir, &options, false).unwrap()
}

fn phantom() -> Volume {
    PhantomKind::ShadowScene.generate([16, 12, 8])
}

fn assert_affine_close(a: DAffine3, b: DAffine3) {
    let d = (a.matrix3 - b.matrix3).to_cols_array().iter().map(|x| x.abs()).fold(0.0, f64::max);
    assert!(d < 1e-6 && (a.translation - b.translation).length() < 1e-4, "{a:?} vs {b:?}");
}

#[test]
fn written_series_loads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let v = phantom();
    let files = write(&v, dir.path(), "2.25.1");
    assert_eq!(files.len(), 8);
    let back = load(dir.path()).unwrap();
    assert_eq!(back.voxels(), v.voxels());
    assert_affine_close(back.world_from_index(), v.world_from_index());
    assert_eq!(back.modality(), Modality::Ct);
    assert_eq!(back.series_uid(), Some("2.25.1"));
    assert!(back.warnings().is_empty(), "{:?}", back.warnings());
    // A list of files is the same input.
    let listed = io::load_paths(&files, &LoadOptions::default()).unwrap();
    assert_eq!(listed.voxels(), v.voxels());
}

#[test]
fn oblique_and_flipped_geometry_survives() {
    let dir = tempfile::tempdir().unwrap();
    let rotation = DMat3::from_quat(DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.2, 2.5));
    let flip = DMat3::from_diagonal(DVec3::new(1.0, -1.0, 1.0));
    let m = rotation * flip * DMat3::from_diagonal(DVec3::new(0.7, 0.9, 2.5));
    let v = Volume::new(
        [6, 5, 4],
        VoxelData::I16((0..120).collect()),
        DAffine3::from_mat3_translation(m, DVec3::new(10.0, -20.0, 30.0)),
    )
    .unwrap();
    // A left-handed index frame: DICOM's k axis is always row × column, so
    // slices come back in the opposite order.
    write(&v, dir.path(), "2.25.2");
    let back = load(dir.path()).unwrap();
    let world = |vol: &Volume, i: usize, j: usize, k: usize| {
        vol.world_from_index().transform_point3(DVec3::new(i as f64, j as f64, k as f64))
    };
    for (i, j, k) in [(0, 0, 0), (5, 4, 3), (2, 1, 3)] {
        let p = world(&v, i, j, k);
        let idx = back.index_from_world().transform_point3(p).round();
        let (bi, bj, bk) = (idx.x as usize, idx.y as usize, idx.z as usize);
        assert!((world(&back, bi, bj, bk) - p).length() < 1e-4);
        assert_eq!(back.stored(bi, bj, bk), v.stored(i, j, k), "voxel ({i}, {j}, {k}) lands where it was");
    }
}

#[test]
fn a_removed_slice_is_filled_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let files = write(&phantom(), dir.path(), "2.25.3");
    std::fs::remove_file(&files[3]).unwrap();
    let back = load(dir.path()).unwrap();
    assert_eq!(back.dims(), [16, 12, 8], "geometry stays exact");
    assert!(
        back.warnings().iter().any(|w| matches!(w, Warning::MissingSlices { count: 1, after, before, .. } if after == "IM00003.dcm" && before == "IM00005.dcm")),
        "{:?}",
        back.warnings()
    );
    let lowest = back.stored_range().min;
    assert!((0..16).all(|i| back.stored(i, 5, 3) == lowest));
}

#[test]
fn a_copied_file_is_a_duplicate_not_a_slice() {
    let dir = tempfile::tempdir().unwrap();
    let files = write(&phantom(), dir.path(), "2.25.4");
    std::fs::copy(&files[2], dir.path().join("copy.dcm")).unwrap();
    let back = load(dir.path()).unwrap();
    assert_eq!(back.dims()[2], 8);
    assert!(
        back.warnings().iter().any(|w| matches!(w, Warning::DuplicateInstances { count: 1, .. })),
        "{:?}",
        back.warnings()
    );
}

#[test]
fn uneven_spacing_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let v = phantom();
    let files = write(&v, dir.path(), "2.25.5");
    let p = v.world_from_index().transform_point3(DVec3::new(0.0, 0.0, 4.3));
    common::edit_dicom(&files[4], |obj| common::put_ds(obj, tags::IMAGE_POSITION_PATIENT, &p.to_array()));
    let back = load(dir.path()).unwrap();
    assert!(back.warnings().iter().any(|w| matches!(w, Warning::UnevenSpacing { .. })), "{:?}", back.warnings());
}

#[test]
fn gantry_tilt_is_placed_exactly_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let shear = DMat3::from_cols(DVec3::X, DVec3::Y, DVec3::new(0.0, 0.6, 2.0));
    let v = Volume::new([4, 4, 5], VoxelData::U16((0..80).collect()), DAffine3::from_mat3(shear)).unwrap();
    write(&v, dir.path(), "2.25.6");
    let back = load(dir.path()).unwrap();
    assert_affine_close(back.world_from_index(), v.world_from_index());
    assert_eq!(back.voxels(), v.voxels());
    assert!(back.warnings().iter().any(|w| matches!(w, Warning::Sheared { .. })), "{:?}", back.warnings());
}

#[test]
fn several_series_need_a_choice() {
    let dir = tempfile::tempdir().unwrap();
    let a = phantom();
    let b = PhantomKind::SheppLogan.generate([10, 10, 3]);
    write(&a, &dir.path().join("a"), "2.25.71");
    write(&b, &dir.path().join("b"), "2.25.72");
    let e = load(dir.path()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, LoadError::MultipleSeries { .. }), "{msg}");
    assert!(msg.contains("2.25.71") && msg.contains("2.25.72") && msg.contains("--series"), "{msg}");
    let chosen =
        io::load(dir.path(), &LoadOptions { series_uid: Some("2.25.72".into()), ..Default::default() }).unwrap();
    assert_eq!(chosen.voxels(), b.voxels());
    let e = io::load(dir.path(), &LoadOptions { series_uid: Some("9.9".into()), ..Default::default() }).unwrap_err();
    assert!(matches!(e, LoadError::SeriesNotFound { .. }), "{e}");
}

#[test]
fn mismatched_rows_and_columns_are_an_error() {
    let dir = tempfile::tempdir().unwrap();
    write(&phantom(), dir.path(), "2.25.8");
    // One more slice of the same series, 10×10, above the others.
    let odd = Volume::axis_aligned([10, 10, 1], VoxelData::I16(vec![0; 100]), DVec3::ONE, DVec3::new(0.0, 0.0, 500.0))
        .unwrap();
    let odd_dir = dir.path().join("odd");
    let files = dicom::write_series(
        &odd,
        &odd_dir,
        &DicomWriteOptions { series_uid: Some("2.25.8".into()), ..Default::default() },
        false,
    )
    .unwrap();
    common::edit_dicom(&files[0], |obj| {
        obj.put(dicom_core::DataElement::new(
            tags::SOP_INSTANCE_UID,
            dicom_core::VR::UI,
            dicom_core::value::PrimitiveValue::from("2.25.8.99"),
        ));
    });
    let e = load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("mismatched Rows/Columns") && e.contains("10×10") && e.contains("16×12"), "{e}");
}

#[test]
fn per_slice_rescale_becomes_physical_values() {
    let dir = tempfile::tempdir().unwrap();
    let v = Volume::axis_aligned([2, 2, 3], VoxelData::U16(vec![100; 12]), DVec3::ONE, DVec3::ZERO)
        .unwrap()
        .with_modality(Modality::Ct)
        .with_rescale(Rescale { slope: 1.0, intercept: -1024.0 });
    let files = write(&v, dir.path(), "2.25.9");
    common::edit_dicom(&files[1], |obj| common::put_ds(obj, tags::RESCALE_SLOPE, &[2.0]));
    let back = load(dir.path()).unwrap();
    assert_eq!(back.rescale(), Rescale::IDENTITY);
    assert_eq!(back.value(0, 0, 0), -924.0);
    assert_eq!(back.value(0, 0, 1), -824.0, "2 × 100 − 1024");
    assert!(back.warnings().iter().any(|w| matches!(w, Warning::RescaleDiffers { .. })), "{:?}", back.warnings());
}

#[test]
fn two_orientations_of_one_series_load_the_largest() {
    let dir = tempfile::tempdir().unwrap();
    write(&phantom(), dir.path(), "2.25.10");
    let sagittal = Volume::new(
        [12, 8, 2],
        VoxelData::I16(vec![0; 192]),
        DAffine3::from_mat3(DMat3::from_cols(DVec3::Y, -DVec3::Z, DVec3::X)),
    )
    .unwrap();
    let files = dicom::write_series(
        &sagittal,
        &dir.path().join("localizer"),
        &DicomWriteOptions { series_uid: Some("2.25.10".into()), ..Default::default() },
        false,
    )
    .unwrap();
    for (n, f) in files.iter().enumerate() {
        common::edit_dicom(f, |obj| {
            obj.put(dicom_core::DataElement::new(
                tags::SOP_INSTANCE_UID,
                dicom_core::VR::UI,
                dicom_core::value::PrimitiveValue::from(format!("2.25.10.9{n}")),
            ));
        });
    }
    let back = load(dir.path()).unwrap();
    assert_eq!(back.dims(), [16, 12, 8]);
    assert!(
        back.warnings().iter().any(|w| matches!(w, Warning::SeveralOrientations { stacks, .. } if stacks.len() == 2)),
        "{:?}",
        back.warnings()
    );
}
