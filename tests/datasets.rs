//! Every dataset of `../shared/data` loads with the dims, spacing, value
//! range and geometry its MANIFEST.md states.

mod common;

use glam::{DMat3, DVec3};
use penumbra::io::{self, LoadOptions};
use penumbra::volume::Warning;
use penumbra::volume::{Modality, ValueRange, ValueUnit, Volume, VoxelType};
use std::path::Path;

fn load(path: &Path) -> Volume {
    io::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: DVec3, b: DVec3) -> bool {
    (a - b).length() < 1e-4
}

/// Asserts what every dataset entry of the manifest states.
fn check(v: &Volume, dims: [usize; 3], spacing: [f64; 3], voxel_type: VoxelType, range: [f64; 2]) {
    assert_eq!(v.dims(), dims);
    assert!(close(v.spacing_mm(), DVec3::from_array(spacing)), "spacing {}", v.spacing_mm());
    assert_eq!(v.voxel_type(), voxel_type);
    assert_eq!(v.value_range(), ValueRange { min: range[0], max: range[1] });
}

#[test]
fn ct_pancreas_every_transfer_syntax_loads_to_identical_voxels() {
    let Some(data) = common::shared_data("ct_pancreas") else {
        return;
    };
    let dir = data.join("ct_pancreas_philips");
    let reference = load(&dir.join("uncompressed"));
    check(&reference, [512, 512, 32], [1.07421875, 1.07421875, 3.0], VoxelType::U16, [-1000.0, 1365.0]);
    assert_eq!(reference.stored_range(), ValueRange { min: 0.0, max: 2365.0 });
    assert_eq!(reference.modality(), Modality::Ct);
    assert_eq!(reference.unit(), ValueUnit::Hounsfield);
    // Sorted on position: slice 0 is the lowest z (1-083.dcm at z = 238.91).
    assert!(close(reference.origin_mm(), DVec3::new(-275.0, -178.1, 238.91)));
    assert_eq!(reference.direction(), DMat3::IDENTITY);
    assert!(reference.warnings().is_empty(), "{:?}", reference.warnings());
    for variant in ["jpeg_lossless_sv1", "jpegls_lossless", "j2k_lossless", "rle_lossless"] {
        let v = load(&dir.join(variant));
        assert_eq!(v.voxels(), reference.voxels(), "{variant}");
        assert_eq!(v.world_from_index(), reference.world_from_index(), "{variant}");
        assert_eq!(v.rescale(), reference.rescale(), "{variant}");
        assert_eq!(v.series_uid(), reference.series_uid(), "{variant}");
        assert_eq!(v.modality(), Modality::Ct, "{variant}");
    }
}

#[test]
fn ct_pancreas_all_variants_at_once_dedupe_by_sop_instance_uid() {
    let Some(data) = common::shared_data("ct_pancreas_dedupe") else {
        return;
    };
    let v = load(&data.join("ct_pancreas_philips"));
    assert_eq!(v.dims(), [512, 512, 32]);
    let duplicates = |w: &Warning| matches!(w, Warning::DuplicateInstances { count: 128, .. });
    assert!(v.warnings().iter().any(duplicates), "{:?}", v.warnings());
}

#[test]
fn single_signed_ct_slice() {
    let Some(data) = common::shared_data("dicom_single_ct_signed") else {
        return;
    };
    let v = load(&data.join("dicom_single_ct_signed/CT_small.dcm"));
    check(&v, [128, 128, 1], [0.661468, 0.661468, 5.0], VoxelType::I16, [128.0 - 1024.0, 2191.0 - 1024.0]);
    assert_eq!(v.stored_range(), ValueRange { min: 128.0, max: 2191.0 });
}

#[test]
fn enhanced_mr_multiframe_four_encodings() {
    let Some(data) = common::shared_data("mr_emri_multiframe") else {
        return;
    };
    let dir = data.join("mr_emri_multiframe_dicom");
    let reference = load(&dir.join("emri_small.dcm"));
    check(&reference, [64, 64, 10], [1.0, 1.0, 1.2], VoxelType::U16, [0.0, 467.0]);
    assert_eq!(reference.modality(), Modality::Mr);
    // No pixel measures or functional groups: the defaults are reported.
    let w = reference.warnings();
    assert!(w.contains(&Warning::NoPixelSpacing), "{w:?}");
    assert!(w.iter().any(|w| matches!(w, Warning::PositionsUnknown { source: "SpacingBetweenSlices", .. })), "{w:?}");
    for name in ["emri_small_RLE.dcm", "emri_small_jpeg_ls_lossless.dcm", "emri_small_big_endian.dcm"] {
        let v = load(&dir.join(name));
        assert_eq!(v.voxels(), reference.voxels(), "{name}");
        assert_eq!(v.world_from_index(), reference.world_from_index(), "{name}");
    }
}

#[test]
fn ultrasound_metaimage_with_zlib() {
    let Some(data) = common::shared_data("us3d_spine_phantom") else {
        return;
    };
    let v = load(&data.join("us3d_spine_phantom/SpinePhantomFreehandReconstructed.mha"));
    check(&v, [147, 106, 104], [0.5, 0.5, 0.5], VoxelType::U8, [0.0, 251.0]);
    assert!(close(v.origin_mm(), DVec3::new(-74.5217, 165.573, 29.072)));
    assert_eq!(v.direction(), DMat3::IDENTITY);
    // ~71 % of the box was never hit by the sweep and is 0.
    let h = v.histogram(252);
    let zero_fraction = h.counts[0] as f64 / h.total() as f64;
    assert!((0.6..0.8).contains(&zero_fraction), "{zero_fraction}");
}

#[test]
fn engine_gzip_raw_with_detached_header() {
    let Some(data) = common::shared_data("raw_engine") else {
        return;
    };
    let v = load(&data.join("raw_engine/engine_256x256x128_uint8.nhdr"));
    check(&v, [256, 256, 128], [1.0, 1.0, 1.0], VoxelType::U8, [0.0, 255.0]);
}

#[test]
fn engine_as_headerless_raw() {
    let Some(data) = common::shared_data("raw_engine_raw") else {
        return;
    };
    let path = data.join("raw_engine/engine_256x256x128_uint8.raw.gz");
    let options = LoadOptions { raw: Some(io::RawOptions::new([256, 256, 128], VoxelType::U8)), ..Default::default() };
    let v = io::load(&path, &options).unwrap();
    let from_header = load(&data.join("raw_engine/engine_256x256x128_uint8.nhdr"));
    assert_eq!(v.voxels(), from_header.voxels());
}

#[test]
fn headsq_slice_stack_both_headers() {
    let Some(data) = common::shared_data("raw_headsq") else {
        return;
    };
    let fixed = load(&data.join("raw_headsq/headsq_fixed.nhdr"));
    check(&fixed, [64, 64, 93], [3.2, 3.2, 1.5], VoxelType::I16, [0.0, 3926.0]);
    // The original header's `space: 3D-left-handed` loads too, with a warning.
    let original = load(&data.join("raw_headsq/quarter.nhdr"));
    assert_eq!(original.voxels(), fixed.voxels());
    let space = Warning::SpaceNotPatient { space: "3D-left-handed".into() };
    assert!(original.warnings().contains(&space), "{:?}", original.warnings());
    // One slice as headerless raw: quarter.1 is the first z slice.
    let options = LoadOptions { raw: Some(io::RawOptions::new([64, 64, 1], VoxelType::I16)), ..Default::default() };
    let first = io::load(&data.join("raw_headsq/quarter.1"), &options).unwrap();
    for i in [0, 17, 2000, 4095] {
        assert_eq!(first.voxels().get_f64(i), fixed.voxels().get_f64(i));
    }
}

#[test]
fn tooth_nrrd_raw() {
    let Some(data) = common::shared_data("nrrd_tooth") else {
        return;
    };
    let v = load(&data.join("nrrd_tooth/tooth.nrrd"));
    check(&v, [103, 94, 161], [1.0, 1.0, 1.0], VoxelType::U8, [0.0, 255.0]);
    assert_eq!(v.origin_mm(), DVec3::ZERO);
}

#[test]
fn brain_mr_nrrd_gzip_with_negative_y_direction() {
    let Some(data) = common::shared_data("mr_brain_nrrd") else {
        return;
    };
    let v = load(&data.join("mr_brain_nrrd/brain1_image.nrrd"));
    check(&v, [256, 256, 25], [0.78125, 0.78125, 6.5], VoxelType::I16, [0.0, 3057.0]);
    assert!(close(v.world_from_index().matrix3.y_axis, DVec3::new(0.0, -0.78125, 0.0)));
    assert!(close(v.origin_mm(), DVec3::new(-99.609375, 99.609375, -78.0)));
}

#[test]
fn big_endian_nifti_in_lps() {
    let Some(data) = common::shared_data("nifti_bigendian") else {
        return;
    };
    let v = load(&data.join("nifti_bigendian/anatomical.nii"));
    check(&v, [33, 41, 25], [2.0, 2.0, 2.0], VoxelType::I16, [-610.0, 30393.0]);
    // RAS affine diag(−2, 2, 2) + (32, −40, −16) is LPS diag(2, −2, 2) + (−32, 40, −16).
    assert_eq!(v.world_from_index().matrix3, DMat3::from_diagonal(DVec3::new(2.0, -2.0, 2.0)));
    assert!(close(v.origin_mm(), DVec3::new(-32.0, 40.0, -16.0)));
}
