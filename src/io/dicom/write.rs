//! Writes a volume as a DICOM series: one single-frame image per slice,
//! Explicit VR Little Endian, 16-bit samples, geometry in IPP/IOP/PixelSpacing.
//! Used by `penumbra convert --format dicom` and by tests that need series
//! with known defects.

use crate::io::SaveError;
use crate::io::save::write_atomically;
use crate::volume::{Modality, Volume, VoxelData};
use dicom_core::value::{C, DataSetSequence, PrimitiveValue};
use dicom_core::{DataElement, Tag, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::InMemDicomObject;
use dicom_object::meta::FileMetaTableBuilder;
use std::hash::{BuildHasher, Hasher};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Default)]
pub struct DicomWriteOptions {
    /// Series Instance UID; a new `2.25.` UID when `None`.
    pub series_uid: Option<String>,
    pub study_uid: Option<String>,
    pub series_description: Option<String>,
}

/// A new UID under the `2.25` root (PS3.5 B.2: a UUID as a decimal integer).
pub fn new_uid() -> String {
    let random = |salt: u64| {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(salt);
        h.write_u128(
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0),
        );
        h.write_u32(std::process::id());
        h.finish()
    };
    let value = ((random(1) as u128) << 64 | random(2) as u128) >> 2;
    format!("2.25.{value}")
}

/// A Decimal String of at most 16 characters (PS3.5 6.2).
fn ds(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 16 {
        return plain;
    }
    (0..=10)
        .rev()
        .map(|decimals| format!("{v:.decimals$}"))
        .find(|s| s.len() <= 16)
        .unwrap_or_else(|| format!("{v:.6e}"))
}

fn strs(values: impl IntoIterator<Item = String>) -> PrimitiveValue {
    PrimitiveValue::Strs(values.into_iter().collect())
}

fn element(tag: Tag, vr: VR, value: PrimitiveValue) -> DataElement<InMemDicomObject> {
    DataElement::new(tag, vr, value)
}

/// The voxels as DICOM's 16-bit samples (signed ones by their bits).
fn samples_u16(volume: &Volume, dir: &Path) -> Result<Vec<u16>, SaveError> {
    Ok(match volume.voxels() {
        VoxelData::U8(v) => v.iter().map(|&x| x as u16).collect(),
        VoxelData::I8(v) => v.iter().map(|&x| x as i16 as u16).collect(),
        VoxelData::U16(v) => v.clone(),
        VoxelData::I16(v) => v.iter().map(|&x| x as u16).collect(),
        other => {
            return Err(SaveError::Unsupported {
                path: dir.to_path_buf(),
                reason: format!(
                    "DICOM export writes 8- and 16-bit integer volumes; this one is {}",
                    other.voxel_type()
                ),
            });
        }
    })
}

/// The SOP class and Modality a volume of `modality` is written with: one
/// image per slice, or one enhanced multi-frame image (PS3.3 A.38 Enhanced
/// CT, A.36 Enhanced MR, A.59 Enhanced US Volume).
fn storage_class(modality: Modality, multiframe: bool) -> (&'static str, &'static str) {
    let pick = |single, multi| if multiframe { multi } else { single };
    match modality {
        Modality::Ct => (pick(uids::CT_IMAGE_STORAGE, uids::ENHANCED_CT_IMAGE_STORAGE), "CT"),
        Modality::Mr => (pick(uids::MR_IMAGE_STORAGE, uids::ENHANCED_MR_IMAGE_STORAGE), "MR"),
        Modality::Us => (pick(uids::ULTRASOUND_IMAGE_STORAGE, uids::ENHANCED_US_VOLUME_STORAGE), "US"),
        // A dose grid is written as images, not as an RT Dose object.
        Modality::RtDose => (pick(uids::SECONDARY_CAPTURE_IMAGE_STORAGE, MULTI_FRAME_SC), "RTDOSE"),
        Modality::Other => (pick(uids::SECONDARY_CAPTURE_IMAGE_STORAGE, MULTI_FRAME_SC), "OT"),
    }
}

const MULTI_FRAME_SC: &str = uids::MULTI_FRAME_GRAYSCALE_WORD_SECONDARY_CAPTURE_IMAGE_STORAGE;

/// Writes `volume` into `dir` as `IM00001.dcm` … and returns the files.
/// `dir` is created; an existing non-empty folder needs `overwrite`.
pub fn write_series(
    volume: &Volume,
    dir: &Path,
    options: &DicomWriteOptions,
    overwrite: bool,
) -> Result<Vec<PathBuf>, SaveError> {
    write_time_points(std::slice::from_ref(volume), None, dir, options, overwrite)
}

/// The identity, pixel format and geometry every image written shares.
struct Common<'a> {
    first: &'a Volume,
    options: &'a DicomWriteOptions,
    series_uid: String,
    study_uid: String,
    frame_uid: String,
}

impl<'a> Common<'a> {
    fn new(first: &'a Volume, options: &'a DicomWriteOptions) -> Common<'a> {
        Common {
            first,
            options,
            series_uid: options.series_uid.clone().unwrap_or_else(new_uid),
            study_uid: options.study_uid.clone().unwrap_or_else(new_uid),
            frame_uid: new_uid(),
        }
    }

    /// Patient, study, series, frame of reference and image pixel modules.
    fn elements(&self, sop_class: &str, modality: &str) -> Vec<DataElement<InMemDicomObject>> {
        let [nx, ny, _] = self.first.dims();
        let signed = matches!(self.first.voxels(), VoxelData::I8(_) | VoxelData::I16(_));
        let description = self.options.series_description.as_deref().unwrap_or("penumbra export");
        vec![
            element(tags::SOP_CLASS_UID, VR::UI, PrimitiveValue::from(sop_class)),
            element(tags::MODALITY, VR::CS, PrimitiveValue::from(modality)),
            element(tags::SERIES_DESCRIPTION, VR::LO, PrimitiveValue::from(description)),
            element(tags::PATIENT_NAME, VR::PN, PrimitiveValue::from("PENUMBRA^EXPORT")),
            element(tags::PATIENT_ID, VR::LO, PrimitiveValue::from("PENUMBRA")),
            element(tags::STUDY_INSTANCE_UID, VR::UI, PrimitiveValue::from(self.study_uid.as_str())),
            element(tags::SERIES_INSTANCE_UID, VR::UI, PrimitiveValue::from(self.series_uid.as_str())),
            element(tags::SERIES_NUMBER, VR::IS, PrimitiveValue::from("1")),
            element(tags::FRAME_OF_REFERENCE_UID, VR::UI, PrimitiveValue::from(self.frame_uid.as_str())),
            element(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
            element(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, PrimitiveValue::from("MONOCHROME2")),
            element(tags::ROWS, VR::US, PrimitiveValue::from(ny as u16)),
            element(tags::COLUMNS, VR::US, PrimitiveValue::from(nx as u16)),
            element(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)),
            element(tags::BITS_STORED, VR::US, PrimitiveValue::from(16u16)),
            element(tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16)),
            element(tags::PIXEL_REPRESENTATION, VR::US, PrimitiveValue::from(signed as u16)),
        ]
    }

    fn orientation(&self) -> PrimitiveValue {
        let d = self.first.direction();
        strs(d.x_axis.to_array().into_iter().chain(d.y_axis.to_array()).map(ds))
    }

    fn pixel_spacing(&self) -> PrimitiveValue {
        let spacing = self.first.spacing_mm();
        strs([ds(spacing.y), ds(spacing.x)])
    }

    /// The distance between slices along the planes' normal.
    fn thickness(&self) -> f64 {
        let d = self.first.direction();
        self.first.world_from_index().matrix3.z_axis.dot(d.x_axis.cross(d.y_axis)).abs()
    }

    fn position(&self, k: usize) -> PrimitiveValue {
        let p = self.first.world_from_index().transform_point3(glam::DVec3::new(0.0, 0.0, k as f64));
        strs(p.to_array().map(ds))
    }

    fn write(&self, obj: InMemDicomObject, path: &Path, overwrite: bool) -> Result<(), SaveError> {
        let file = obj
            .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
            .map_err(|e| SaveError::Unsupported { path: path.to_path_buf(), reason: crate::io::error_chain(&e) })?;
        write_atomically(path, overwrite, |out| {
            file.write_all(out).map_err(|e| std::io::Error::other(crate::io::error_chain(&e)))
        })
    }
}

fn first_of<'a>(volumes: &'a [Volume], path: &Path) -> Result<&'a Volume, SaveError> {
    volumes.first().ok_or_else(|| SaveError::io(path, std::io::Error::other("no time points to write")))
}

/// [`write_series`] for one volume per time point on the first's geometry:
/// one classic series whose slices repeat their positions, each with its
/// Temporal Position Identifier and (with `step_s`) Trigger Time.
pub fn write_time_points(
    volumes: &[Volume],
    step_s: Option<f64>,
    dir: &Path,
    options: &DicomWriteOptions,
    overwrite: bool,
) -> Result<Vec<PathBuf>, SaveError> {
    let volume = first_of(volumes, dir)?;
    if dir.exists() && !overwrite && std::fs::read_dir(dir).map_err(|e| SaveError::io(dir, e))?.next().is_some() {
        return Err(SaveError::Exists { path: dir.to_path_buf() });
    }
    std::fs::create_dir_all(dir).map_err(|e| SaveError::io(dir, e))?;

    let common = Common::new(volume, options);
    let [nx, ny, nz] = volume.dims();
    let (sop_class, modality) = storage_class(volume.modality(), false);
    let mut written = Vec::with_capacity(nz * volumes.len());
    for (t, frame) in volumes.iter().enumerate() {
        let samples = samples_u16(frame, dir)?;
        let rescale = frame.rescale();
        for k in 0..nz {
            let n = t * nz + k + 1;
            let sop_uid = format!("{}.{n}", common.series_uid);
            let pixels: C<u16> = samples[k * nx * ny..(k + 1) * nx * ny].iter().copied().collect();
            let mut obj = InMemDicomObject::from_element_iter(common.elements(sop_class, modality));
            for e in [
                element(tags::SOP_INSTANCE_UID, VR::UI, PrimitiveValue::from(sop_uid.as_str())),
                element(tags::INSTANCE_NUMBER, VR::IS, PrimitiveValue::from(n.to_string())),
                element(tags::IMAGE_POSITION_PATIENT, VR::DS, common.position(k)),
                element(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, common.orientation()),
                element(tags::SLICE_THICKNESS, VR::DS, PrimitiveValue::from(ds(common.thickness()))),
                element(tags::PIXEL_SPACING, VR::DS, common.pixel_spacing()),
                element(tags::RESCALE_INTERCEPT, VR::DS, PrimitiveValue::from(ds(rescale.intercept))),
                element(tags::RESCALE_SLOPE, VR::DS, PrimitiveValue::from(ds(rescale.slope))),
                element(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(pixels)),
            ] {
                obj.put(e);
            }
            put_time_point(&mut obj, t, volumes.len(), step_s);
            let path = dir.join(format!("IM{n:05}.dcm"));
            common.write(obj, &path, overwrite)?;
            written.push(path);
        }
    }
    Ok(written)
}

fn sequence(tag: Tag, items: Vec<InMemDicomObject>) -> DataElement<InMemDicomObject> {
    DataElement::new(tag, VR::SQ, DataSetSequence::from(items))
}

fn item(elements: impl IntoIterator<Item = DataElement<InMemDicomObject>>) -> InMemDicomObject {
    InMemDicomObject::from_element_iter(elements)
}

fn rescale_group(rescale: crate::volume::Rescale) -> DataElement<InMemDicomObject> {
    sequence(
        tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE,
        vec![item([
            element(tags::RESCALE_INTERCEPT, VR::DS, PrimitiveValue::from(ds(rescale.intercept))),
            element(tags::RESCALE_SLOPE, VR::DS, PrimitiveValue::from(ds(rescale.slope))),
            element(tags::RESCALE_TYPE, VR::LO, PrimitiveValue::from("US")),
        ])],
    )
}

/// One enhanced multi-frame image (`path`, a file) holding every slice of
/// every time point: frame `t·nz + k` is slice k of time point t, placed by
/// its Plane Position, timed by Frame Content's Temporal Position Index and
/// (with `step_s`) its cardiac trigger delay; the dimensions (time point,
/// slice) declared in the Dimension Index Sequence.
pub fn write_enhanced(
    volumes: &[Volume],
    step_s: Option<f64>,
    path: &Path,
    options: &DicomWriteOptions,
    overwrite: bool,
) -> Result<Vec<PathBuf>, SaveError> {
    let volume = first_of(volumes, path)?;
    let common = Common::new(volume, options);
    let nz = volume.dims()[2];
    let frames = nz * volumes.len();
    if frames > u16::MAX as usize {
        return Err(SaveError::Unsupported {
            path: path.to_path_buf(),
            reason: format!("{frames} frames are more than one multi-frame image holds (65535)"),
        });
    }
    let mut samples = Vec::with_capacity(volume.voxel_count() * volumes.len());
    for v in volumes {
        samples.extend(samples_u16(v, path)?);
    }
    let one_rescale = volumes.iter().all(|v| v.rescale() == volume.rescale());
    let mut shared = vec![
        sequence(
            tags::PIXEL_MEASURES_SEQUENCE,
            vec![item([
                element(tags::PIXEL_SPACING, VR::DS, common.pixel_spacing()),
                element(tags::SLICE_THICKNESS, VR::DS, PrimitiveValue::from(ds(common.thickness()))),
                element(tags::SPACING_BETWEEN_SLICES, VR::DS, PrimitiveValue::from(ds(common.thickness()))),
            ])],
        ),
        sequence(
            tags::PLANE_ORIENTATION_SEQUENCE,
            vec![item([element(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, common.orientation())])],
        ),
    ];
    if one_rescale {
        shared.push(rescale_group(volume.rescale()));
    }
    let per_frame = (0..frames)
        .map(|f| {
            let (t, k) = (f / nz, f % nz);
            let mut groups = vec![
                sequence(tags::FRAME_CONTENT_SEQUENCE, vec![frame_content(t, k, volumes.len())]),
                sequence(
                    tags::PLANE_POSITION_SEQUENCE,
                    vec![item([element(tags::IMAGE_POSITION_PATIENT, VR::DS, common.position(k))])],
                ),
            ];
            if let (Some(step), true) = (step_s, volumes.len() > 1) {
                groups.push(sequence(
                    tags::CARDIAC_SYNCHRONIZATION_SEQUENCE,
                    vec![item([element(
                        tags::NOMINAL_CARDIAC_TRIGGER_DELAY_TIME,
                        VR::FD,
                        PrimitiveValue::from(t as f64 * step * 1e3),
                    )])],
                ));
            }
            if !one_rescale {
                groups.push(rescale_group(volumes[t].rescale()));
            }
            item(groups)
        })
        .collect();
    let (sop_class, modality) = storage_class(volume.modality(), true);
    let mut obj = InMemDicomObject::from_element_iter(common.elements(sop_class, modality));
    for e in [
        element(tags::SOP_INSTANCE_UID, VR::UI, PrimitiveValue::from(format!("{}.1", common.series_uid))),
        element(tags::INSTANCE_NUMBER, VR::IS, PrimitiveValue::from("1")),
        element(tags::IMAGE_TYPE, VR::CS, strs(["DERIVED", "PRIMARY", "VOLUME", "NONE"].map(String::from))),
        element(tags::NUMBER_OF_FRAMES, VR::IS, PrimitiveValue::from(frames.to_string())),
        sequence(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE, vec![item(shared)]),
        sequence(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE, per_frame),
        element(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(samples.into())),
    ]
    .into_iter()
    .chain(dimensions(&common.series_uid, volumes.len()))
    {
        obj.put(e);
    }
    common.write(obj, path, overwrite)?;
    Ok(vec![path.to_path_buf()])
}

/// Frame Content for slice `k` of time point `t` of `count`: its stack
/// position, and with several time points its Temporal Position Index; the
/// Dimension Index Values in the order [`dimensions`] declares.
fn frame_content(t: usize, k: usize, count: usize) -> InMemDicomObject {
    let (t, k) = ((t + 1) as u32, (k + 1) as u32);
    let mut content = vec![
        element(tags::STACK_ID, VR::SH, PrimitiveValue::from("1")),
        element(tags::IN_STACK_POSITION_NUMBER, VR::UL, PrimitiveValue::from(k)),
    ];
    if count > 1 {
        content.push(element(tags::TEMPORAL_POSITION_INDEX, VR::UL, PrimitiveValue::from(t)));
        content.push(element(tags::DIMENSION_INDEX_VALUES, VR::UL, PrimitiveValue::U32([t, k].into())));
    } else {
        content.push(element(tags::DIMENSION_INDEX_VALUES, VR::UL, PrimitiveValue::from(k)));
    }
    item(content)
}

/// The Multi-frame Dimension module (PS3.3 C.7.6.17): time point (with
/// several), then the position in the stack, both in Frame Content.
fn dimensions(series_uid: &str, count: usize) -> [DataElement<InMemDicomObject>; 2] {
    let organization =
        || element(tags::DIMENSION_ORGANIZATION_UID, VR::UI, PrimitiveValue::from(format!("{series_uid}.9")));
    let index = |pointer: Tag| {
        item([
            organization(),
            element(tags::DIMENSION_INDEX_POINTER, VR::AT, PrimitiveValue::from(pointer)),
            element(tags::FUNCTIONAL_GROUP_POINTER, VR::AT, PrimitiveValue::from(tags::FRAME_CONTENT_SEQUENCE)),
        ])
    };
    let mut indices = Vec::new();
    if count > 1 {
        indices.push(index(tags::TEMPORAL_POSITION_INDEX));
    }
    indices.push(index(tags::IN_STACK_POSITION_NUMBER));
    [
        sequence(tags::DIMENSION_ORGANIZATION_SEQUENCE, vec![item([organization()])]),
        sequence(tags::DIMENSION_INDEX_SEQUENCE, indices),
    ]
}

/// Time point `t` of `count` (none for one): its Temporal Position
/// Identifier, the count, and its Trigger Time `step_s` apart.
fn put_time_point(obj: &mut InMemDicomObject, t: usize, count: usize, step_s: Option<f64>) {
    if count < 2 {
        return;
    }
    obj.put(element(tags::TEMPORAL_POSITION_IDENTIFIER, VR::IS, PrimitiveValue::from((t + 1).to_string())));
    obj.put(element(tags::NUMBER_OF_TEMPORAL_POSITIONS, VR::IS, PrimitiveValue::from(count.to_string())));
    if let Some(step) = step_s {
        obj.put(element(tags::TRIGGER_TIME, VR::DS, PrimitiveValue::from(ds(t as f64 * step * 1e3))));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_strings_fit_sixteen_characters() {
        assert_eq!(ds(3.0), "3");
        assert_eq!(ds(-275.0), "-275");
        assert!(ds(std::f64::consts::PI * 1000.0).len() <= 16);
        assert!(ds(-1.0e-20).len() <= 16);
        assert!(ds(123456789012345678.0).len() <= 16);
    }

    #[test]
    fn uids_are_unique_and_valid() {
        let a = new_uid();
        let b = new_uid();
        assert_ne!(a, b);
        assert!(a.len() <= 64 && a.starts_with("2.25.") && a[5..].chars().all(|c| c.is_ascii_digit()), "{a}");
    }
}
