//! What a loader could not take at face value: each warning a variant
//! (tests and callers match on it), its `Display` the sentence users read.

use super::VoxelType;
use std::fmt;
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq)]
pub enum Warning {
    /// DICOM: ImageOrientationPatient's rows and columns are not perpendicular.
    NotPerpendicular { cos: f64 },
    /// DICOM: no ImageOrientationPatient (axial assumed).
    NoOrientation,
    /// DICOM: no PixelSpacing (1 mm assumed).
    NoPixelSpacing,
    /// DICOM: the same SOP Instance UID (and frame) more than once; the first kept.
    DuplicateInstances { count: usize, uid: String, kept: PathBuf, dropped: PathBuf },
    /// DICOM: not every slice has ImagePositionPatient (ordered by number).
    NoPositions,
    /// DICOM: no slice positions at all: stacked `spacing_mm` apart, the
    /// spacing taken from `source`.
    PositionsUnknown { spacing_mm: f64, source: &'static str },
    /// DICOM: gaps between slices that are no multiple of one spacing.
    UnevenSpacing { min_mm: f64, max_mm: f64, mean_mm: f64 },
    /// DICOM: `count` slices missing between two (filled with the lowest value).
    MissingSlices { count: usize, after: String, before: String, gap_mm: f64, spacing_mm: f64 },
    /// DICOM: slices stacked off their normal (gantry tilt), placed exactly.
    Sheared { tilt_deg: f64 },
    /// DICOM: rescale slope/intercept differ between slices.
    RescaleDiffers { voxel_type: VoxelType },
    /// DICOM: files whose bytes after the pixel data are not DICOM.
    TrailingBytes { files: Vec<String> },
    /// DICOM: files that could not be read, skipped; `first` says why.
    SkippedFiles { count: usize, first: String },
    /// DICOM: a series of several orientations (stack sizes); the largest loaded.
    SeveralOrientations { series_uid: String, stacks: Vec<usize> },
    /// NRRD: a `space` that is not a patient frame (taken as LPS).
    SpaceNotPatient { space: String },
    /// NRRD: neither space directions nor spacings (1 mm assumed).
    NoSpacing,
    /// NIfTI: more than one value per voxel and time point (dims beyond the
    /// fourth); the first shown.
    ExtraVolumes { count: u64, dims: Vec<i16> },
    /// NIfTI: neither sform nor qform.
    NoTransform,
    /// f64 samples stored as f32.
    NarrowedToF32,
    /// Raw data: no orientation (axis-aligned LPS, origin 0).
    RawOrientation,
    /// OME-Zarr: space axes without a unit (millimetres assumed).
    NoUnit { axes: Vec<String> },
    /// OME-Zarr: the finest level does not fit the memory ceiling; a
    /// coarser one was loaded.
    CoarserLevel { level: usize, dims: [usize; 3], finest: [usize; 3] },
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::NotPerpendicular { cos } => {
                write!(f, "ImageOrientationPatient rows and columns are not perpendicular (cos = {cos:.4})")
            }
            Warning::NoOrientation => f.write_str("no ImageOrientationPatient: axial orientation assumed"),
            Warning::NoPixelSpacing => f.write_str("no PixelSpacing: 1 mm assumed"),
            Warning::DuplicateInstances { count, uid, kept, dropped } => write!(
                f,
                "{count} duplicate SOP Instance UID{} ignored (e.g. {uid} in both {} and {})",
                plural(*count),
                kept.display(),
                dropped.display()
            ),
            Warning::NoPositions => {
                f.write_str("no ImagePositionPatient for every slice: slices ordered by instance / frame number")
            }
            Warning::PositionsUnknown { spacing_mm, source } => {
                write!(f, "slice positions unknown: slices stacked along the normal at {spacing_mm} mm ({source})")
            }
            Warning::UnevenSpacing { min_mm, max_mm, mean_mm } => write!(
                f,
                "non-uniform slice spacing ({min_mm:.3}–{max_mm:.3} mm): the volume uses the mean spacing \
                 {mean_mm:.3} mm, so slice positions are approximate"
            ),
            Warning::MissingSlices { count, after, before, gap_mm, spacing_mm } => write!(
                f,
                "{count} missing slice{} between {after} and {before} ({gap_mm:.3} mm gap, spacing \
                 {spacing_mm:.3} mm): filled with the lowest value",
                plural(*count)
            ),
            Warning::Sheared { tilt_deg } => write!(
                f,
                "slices are stacked at {tilt_deg:.2}° to their normal (gantry tilt or a sheared stack): placed \
                 exactly with a sheared world_from_index"
            ),
            Warning::RescaleDiffers { voxel_type } => write!(
                f,
                "rescale slope/intercept differ between slices: values converted to {voxel_type} physical values"
            ),
            Warning::TrailingBytes { files } => write!(
                f,
                "{} file(s) end in bytes that are not DICOM after the pixel data; they were ignored: {}",
                files.len(),
                files.join(", ")
            ),
            Warning::SkippedFiles { count, first } => {
                write!(f, "{count} DICOM file{} could not be read and were skipped; the first: {first}", plural(*count))
            }
            Warning::SeveralOrientations { series_uid, stacks } => {
                let sizes: Vec<String> = stacks.iter().map(usize::to_string).collect();
                write!(
                    f,
                    "series {series_uid} has {} orientations (stacks of {} slices, e.g. a localizer): the largest \
                     is loaded",
                    stacks.len(),
                    sizes.join(", ")
                )
            }
            Warning::SpaceNotPatient { space } => {
                write!(f, "NRRD space '{space}' is not a patient frame; treated as LPS")
            }
            Warning::NoSpacing => f.write_str("NRRD header gives no spacing; 1 mm assumed"),
            Warning::ExtraVolumes { count, dims } => {
                write!(f, "NIfTI holds {count} volumes per time point (dims {dims:?}); the first is shown")
            }
            Warning::NoTransform => {
                f.write_str("NIfTI header has neither sform nor qform; orientation unknown, pixdim scaling used")
            }
            Warning::NarrowedToF32 => f.write_str("f64 samples stored as f32 (about 7 significant digits kept)"),
            Warning::RawOrientation => {
                f.write_str("raw data: orientation unknown, assumed axis-aligned LPS with origin 0")
            }
            Warning::NoUnit { .. } | Warning::CoarserLevel { .. } => self.fmt_multiscale(f),
        }
    }
}

impl Warning {
    /// The multiscale stores' (OME-Zarr) warnings.
    fn fmt_multiscale(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::NoUnit { axes } => {
                write!(f, "axes {} have no unit: millimetres assumed", axes.join(", "))
            }
            Warning::CoarserLevel { level, dims, finest } => write!(
                f,
                "the finest level ({} voxels) does not fit the memory ceiling: level {level} ({} voxels) loaded \
                     (--max-memory raises the ceiling, --level chooses a level)",
                finest.map(|n| n.to_string()).join(" × "),
                dims.map(|n| n.to_string()).join(" × ")
            ),
            _ => unreachable!("only the multiscale warnings"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_warning_reads_as_a_sentence_with_its_numbers() {
        let w = Warning::MissingSlices {
            count: 2,
            after: "a.dcm".into(),
            before: "d.dcm".into(),
            gap_mm: 7.5,
            spacing_mm: 2.5,
        };
        assert_eq!(
            w.to_string(),
            "2 missing slices between a.dcm and d.dcm (7.500 mm gap, spacing 2.500 mm): filled with the lowest value"
        );
        let w = Warning::SeveralOrientations { series_uid: "1.2".into(), stacks: vec![40, 3] };
        assert_eq!(
            w.to_string(),
            "series 1.2 has 2 orientations (stacks of 40, 3 slices, e.g. a localizer): the largest is loaded"
        );
        assert_eq!(
            Warning::SkippedFiles { count: 1, first: "x".into() }.to_string().split(';').next(),
            Some("1 DICOM file could not be read and were skipped")
        );
    }
}
