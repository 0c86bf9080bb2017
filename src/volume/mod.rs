//! The `Volume`: a 3D grid of typed voxels placed in DICOM patient space.
//!
//! World space is DICOM patient space (LPS: +x towards the patient's left,
//! +y posterior, +z superior), in millimetres. Index space has voxel centres
//! at integer coordinates (i, j, k) with i fastest in memory.

mod resample;
mod stats;
mod trilinear;
mod voxels;
mod warning;

use glam::{DAffine3, DMat3, DVec3};
use std::fmt;

pub use resample::downsample_voxels;
pub use stats::{Histogram, ValueRange};
pub use trilinear::{Lanes, Trilinear, floor_small, mix};
pub use voxels::{Voxel, VoxelData, VoxelType};
pub use warning::Warning;

/// The imaging modality, as far as it changes defaults (transfer functions,
/// window presets, value units).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Modality {
    Ct,
    Mr,
    Us,
    /// RT Dose: a dose grid from treatment planning.
    RtDose,
    Other,
}

impl Modality {
    /// From a DICOM Modality (0008,0060) code string.
    pub fn from_dicom(code: &str) -> Modality {
        match code.trim().to_ascii_uppercase().as_str() {
            "CT" => Modality::Ct,
            "MR" => Modality::Mr,
            "US" | "IVUS" => Modality::Us,
            "RTDOSE" => Modality::RtDose,
            _ => Modality::Other,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Modality::Ct => "CT",
            Modality::Mr => "MR",
            Modality::Us => "US",
            Modality::RtDose => "RTDOSE",
            Modality::Other => "other",
        }
    }
}

impl fmt::Display for Modality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The linear mapping from stored to physical values (DICOM Rescale
/// Slope/Intercept, C.11.1.1.2; NIfTI scl_slope/scl_inter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    pub const IDENTITY: Rescale = Rescale { slope: 1.0, intercept: 0.0 };

    #[inline]
    pub fn apply(&self, stored: f64) -> f64 {
        stored * self.slope + self.intercept
    }

    pub fn is_identity(&self) -> bool {
        *self == Rescale::IDENTITY
    }
}

impl Default for Rescale {
    fn default() -> Self {
        Rescale::IDENTITY
    }
}

/// What the physical values mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueUnit {
    /// Hounsfield units (CT after rescale).
    Hounsfield,
    /// Gray: absorbed dose (RT Dose with DoseUnits GY).
    Gray,
    /// No calibrated unit: MR signal, ultrasound echo, raw values.
    Arbitrary,
}

impl ValueUnit {
    pub fn symbol(self) -> &'static str {
        match self {
            ValueUnit::Hounsfield => "HU",
            ValueUnit::Gray => "Gy",
            ValueUnit::Arbitrary => "",
        }
    }
}

/// A volume: dims, placement in patient space, typed voxels and their meaning.
#[derive(Clone, Debug)]
pub struct Volume {
    dims: [usize; 3],
    world_from_index: DAffine3,
    voxels: VoxelData,
    stored_range: ValueRange,
    rescale: Rescale,
    unit: ValueUnit,
    modality: Modality,
    series_uid: Option<String>,
    time: TimePoint,
    levels: Levels,
    warnings: Vec<Warning>,
}

/// Which time point of its file a volume is, of how many: 4D files
/// (cardiac and fetal echo, 4D CT/MR) hold a volume per time point on
/// one geometry; a 3D file is time point 0 of 1.
#[derive(Clone, Debug, PartialEq)]
pub struct TimePoint {
    /// 0-based, in the file's own numbering.
    pub index: usize,
    pub count: usize,
    /// Each time point's time in seconds from the first, where the file
    /// says (NIfTI `pixdim[4]` with its time unit).
    pub times_s: Option<Vec<f64>>,
}

/// One resolution level of a multiscale source (an OME-Zarr pyramid).
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    /// Voxels per axis, x y z.
    pub dims: [usize; 3],
    pub spacing_mm: [f64; 3],
}

/// The levels of the source a volume was read from, finest first, and
/// which one it is; none for a single-resolution file.
#[derive(Clone, Debug, Default, PartialEq)]
struct Levels {
    all: Vec<Level>,
    loaded: usize,
}

impl Default for TimePoint {
    fn default() -> TimePoint {
        TimePoint { index: 0, count: 1, times_s: None }
    }
}

/// Why a `Volume` could not be built from its parts.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VolumeError {
    #[error("dims {dims:?} hold {expected} voxels but {actual} were given")]
    LengthMismatch { dims: [usize; 3], expected: usize, actual: usize },
    #[error("dims {0:?} contain a zero or overflow")]
    BadDims([usize; 3]),
    #[error("world_from_index is singular or not finite (a zero or NaN spacing?)")]
    BadGeometry,
}

impl Volume {
    /// Builds a volume; `world_from_index` maps voxel indices to patient mm
    /// (columns = direction cosines × spacing, translation = centre of voxel 0).
    pub fn new(dims: [usize; 3], voxels: VoxelData, world_from_index: DAffine3) -> Result<Volume, VolumeError> {
        let expected = voxel_count(dims).ok_or(VolumeError::BadDims(dims))?;
        if expected == 0 {
            return Err(VolumeError::BadDims(dims));
        }
        if voxels.len() != expected {
            return Err(VolumeError::LengthMismatch { dims, expected, actual: voxels.len() });
        }
        let det = world_from_index.matrix3.determinant();
        if !det.is_finite() || det == 0.0 || !world_from_index.translation.is_finite() {
            return Err(VolumeError::BadGeometry);
        }
        let stored_range = ValueRange::of(&voxels);
        Ok(Volume {
            dims,
            world_from_index,
            voxels,
            stored_range,
            rescale: Rescale::IDENTITY,
            unit: ValueUnit::Arbitrary,
            modality: Modality::Other,
            series_uid: None,
            time: TimePoint::default(),
            levels: Levels::default(),
            warnings: Vec::new(),
        })
    }

    /// An axis-aligned volume: identity directions, given spacing and origin.
    pub fn axis_aligned(
        dims: [usize; 3],
        voxels: VoxelData,
        spacing_mm: DVec3,
        origin_mm: DVec3,
    ) -> Result<Volume, VolumeError> {
        Volume::new(dims, voxels, DAffine3::from_mat3_translation(DMat3::from_diagonal(spacing_mm), origin_mm))
    }

    pub fn with_rescale(mut self, rescale: Rescale) -> Self {
        self.rescale = rescale;
        self
    }

    pub fn with_unit(mut self, unit: ValueUnit) -> Self {
        self.unit = unit;
        self
    }

    pub fn with_modality(mut self, modality: Modality) -> Self {
        self.modality = modality;
        self
    }

    pub fn with_series_uid(mut self, uid: impl Into<String>) -> Self {
        self.series_uid = Some(uid.into());
        self
    }

    /// This volume as time point `time.index` of a 4D file.
    pub fn with_time(mut self, time: TimePoint) -> Self {
        self.time = time;
        self
    }

    /// Marks the volume as level `loaded` of a source with these `levels`.
    pub fn with_levels(mut self, levels: Vec<Level>, loaded: usize) -> Self {
        self.levels = Levels { all: levels, loaded };
        self
    }

    /// The source's resolution levels, finest first (this volume's alone
    /// for a single-resolution file), and which of them this volume is.
    pub fn levels(&self) -> (Vec<Level>, usize) {
        match self.levels.all.is_empty() {
            true => (vec![Level { dims: self.dims, spacing_mm: self.spacing_mm().to_array() }], 0),
            false => (self.levels.all.clone(), self.levels.loaded),
        }
    }

    pub fn time(&self) -> &TimePoint {
        &self.time
    }

    pub fn push_warning(&mut self, warning: Warning) {
        self.warnings.push(warning);
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    pub fn world_from_index(&self) -> DAffine3 {
        self.world_from_index
    }

    pub fn index_from_world(&self) -> DAffine3 {
        self.world_from_index.inverse()
    }

    /// Voxel spacing along i, j, k in mm (the lengths of the affine's columns).
    pub fn spacing_mm(&self) -> DVec3 {
        let m = self.world_from_index.matrix3;
        DVec3::new(m.x_axis.length(), m.y_axis.length(), m.z_axis.length())
    }

    /// Unit direction of each index axis in patient space (columns of the matrix).
    pub fn direction(&self) -> DMat3 {
        let m = self.world_from_index.matrix3;
        DMat3::from_cols(m.x_axis.normalize(), m.y_axis.normalize(), m.z_axis.normalize())
    }

    /// Patient position of the centre of voxel (0, 0, 0), in mm.
    pub fn origin_mm(&self) -> DVec3 {
        self.world_from_index.translation
    }

    /// The volume's extent along each index axis, from first to last voxel
    /// centre plus one voxel (the box the voxels fill), in mm.
    pub fn extent_mm(&self) -> DVec3 {
        let d = self.dims;
        self.spacing_mm() * DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64)
    }

    pub fn voxels(&self) -> &VoxelData {
        &self.voxels
    }

    pub fn voxel_type(&self) -> VoxelType {
        self.voxels.voxel_type()
    }

    pub fn rescale(&self) -> Rescale {
        self.rescale
    }

    pub fn unit(&self) -> ValueUnit {
        self.unit
    }

    pub fn modality(&self) -> Modality {
        self.modality
    }

    pub fn series_uid(&self) -> Option<&str> {
        self.series_uid.as_deref()
    }

    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn linear_index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// The stored value at voxel (i, j, k).
    pub fn stored(&self, i: usize, j: usize, k: usize) -> f64 {
        self.voxels.get_f64(self.linear_index(i, j, k))
    }

    /// The physical value (HU for CT) at voxel (i, j, k).
    pub fn value(&self, i: usize, j: usize, k: usize) -> f64 {
        self.rescale.apply(self.stored(i, j, k))
    }

    /// Range of stored values (NaN ignored).
    pub fn stored_range(&self) -> ValueRange {
        self.stored_range
    }

    /// Range of physical values (after rescale), in [`Self::unit`].
    pub fn value_range(&self) -> ValueRange {
        let a = self.rescale.apply(self.stored_range.min);
        let b = self.rescale.apply(self.stored_range.max);
        ValueRange { min: a.min(b), max: a.max(b) }
    }

    /// Histogram of physical values over [`Self::value_range`].
    pub fn histogram(&self, bins: usize) -> Histogram {
        Histogram::of(&self.voxels, self.rescale, self.value_range(), bins)
    }
}

/// Product of dims, `None` on overflow.
pub fn voxel_count(dims: [usize; 3]) -> Option<usize> {
    dims[0].checked_mul(dims[1])?.checked_mul(dims[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Volume {
        let v: Vec<i16> = (0..24).map(|x| x as i16 - 4).collect();
        Volume::axis_aligned([2, 3, 4], VoxelData::I16(v), DVec3::new(0.5, 0.7, 3.0), DVec3::new(-10.0, 5.0, 2.0))
            .unwrap()
            .with_rescale(Rescale { slope: 2.0, intercept: -1000.0 })
    }

    #[test]
    fn geometry_accessors_follow_the_affine() {
        let v = small();
        assert_eq!(v.spacing_mm(), DVec3::new(0.5, 0.7, 3.0));
        assert_eq!(v.origin_mm(), DVec3::new(-10.0, 5.0, 2.0));
        assert_eq!(v.direction(), DMat3::IDENTITY);
        let p = v.world_from_index().transform_point3(DVec3::new(1.0, 2.0, 3.0));
        assert!((p - DVec3::new(-9.5, 6.4, 11.0)).length() < 1e-12);
        let back = v.index_from_world().transform_point3(p);
        assert!((back - DVec3::new(1.0, 2.0, 3.0)).length() < 1e-12);
    }

    #[test]
    fn values_apply_the_rescale() {
        let v = small();
        assert_eq!(v.stored(1, 0, 0), -3.0);
        assert_eq!(v.value(1, 0, 0), -1006.0);
        assert_eq!(v.stored_range(), ValueRange { min: -4.0, max: 19.0 });
        assert_eq!(v.value_range(), ValueRange { min: -1008.0, max: -962.0 });
    }

    #[test]
    fn negative_slope_keeps_range_ordered() {
        let v = small().with_rescale(Rescale { slope: -1.0, intercept: 0.0 });
        assert_eq!(v.value_range(), ValueRange { min: -19.0, max: 4.0 });
    }

    #[test]
    fn rejects_inconsistent_parts() {
        let e = Volume::axis_aligned([2, 2, 2], VoxelData::U8(vec![0; 7]), DVec3::ONE, DVec3::ZERO);
        assert!(matches!(e, Err(VolumeError::LengthMismatch { expected: 8, actual: 7, .. })));
        let e = Volume::axis_aligned([0, 2, 2], VoxelData::U8(vec![]), DVec3::ONE, DVec3::ZERO);
        assert!(matches!(e, Err(VolumeError::BadDims(_))));
        let e = Volume::axis_aligned([1, 1, 1], VoxelData::U8(vec![0]), DVec3::new(1.0, 0.0, 1.0), DVec3::ZERO);
        assert!(matches!(e, Err(VolumeError::BadGeometry)));
        assert_eq!(voxel_count([usize::MAX, 2, 1]), None);
    }

    #[test]
    fn modality_codes() {
        assert_eq!(Modality::from_dicom("CT "), Modality::Ct);
        assert_eq!(Modality::from_dicom("mr"), Modality::Mr);
        assert_eq!(Modality::from_dicom("US"), Modality::Us);
        assert_eq!(Modality::from_dicom("PT"), Modality::Other);
    }
}
