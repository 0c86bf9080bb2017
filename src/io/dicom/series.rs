//! Series assembly, pure: group slice headers into stacks, sort them along
//! the slice normal, derive the geometry from positions, and find what is
//! wrong with the stack (duplicates, gaps, uneven spacing, tilt, mixed sizes).
//! No I/O here; [`super::decode`] fills the planned volume.

use super::super::{LoadError, SeriesSummary, limits};
use crate::volume::{Rescale, TimePoint, ValueUnit, VoxelType, Warning};
use glam::{DAffine3, DMat3, DVec3};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// How the samples of one frame are laid out (PS3.3 C.7.6.3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelFormat {
    pub bits_allocated: u16,
    pub bits_stored: u16,
    pub high_bit: u16,
    pub signed: bool,
    pub samples_per_pixel: u16,
}

impl PixelFormat {
    pub fn validate(&self) -> Result<(), String> {
        if ![8, 16, 32].contains(&self.bits_allocated) {
            return Err(format!("BitsAllocated {} is not supported (8, 16 or 32)", self.bits_allocated));
        }
        if self.bits_stored == 0
            || self.bits_stored > self.bits_allocated
            || self.high_bit >= self.bits_allocated
            || self.high_bit + 1 < self.bits_stored
        {
            return Err(format!(
                "BitsStored {} / HighBit {} do not fit BitsAllocated {}",
                self.bits_stored, self.high_bit, self.bits_allocated
            ));
        }
        if ![1, 3].contains(&self.samples_per_pixel) || (self.samples_per_pixel == 3 && self.bits_allocated != 8) {
            return Err(format!(
                "SamplesPerPixel {} with BitsAllocated {} is not supported",
                self.samples_per_pixel, self.bits_allocated
            ));
        }
        Ok(())
    }

    /// The type stored values are kept in (colour is reduced to 8-bit grey).
    pub fn voxel_type(&self) -> VoxelType {
        match (self.bits_allocated, self.signed) {
            (8, false) => VoxelType::U8,
            (8, true) => VoxelType::I8,
            (16, false) => VoxelType::U16,
            (16, true) => VoxelType::I16,
            (_, false) => VoxelType::U32,
            (_, true) => VoxelType::I32,
        }
    }

    /// The smallest and largest stored value the format can hold.
    pub fn stored_limits(&self) -> (f64, f64) {
        let bits = self.bits_stored as i32;
        if self.signed { (-(2f64.powi(bits - 1)), 2f64.powi(bits - 1) - 1.0) } else { (0.0, 2f64.powi(bits) - 1.0) }
    }
}

/// What the header scan learnt about one frame (a single-frame file is one).
#[derive(Clone, Debug, PartialEq)]
pub struct SliceHeader {
    pub path: PathBuf,
    pub frame: u32,
    pub frames_in_file: u32,
    pub sop_instance_uid: String,
    pub series_uid: String,
    pub series_description: String,
    pub modality: String,
    pub instance_number: Option<i64>,
    pub rows: u32,
    pub columns: u32,
    pub pixel: PixelFormat,
    pub photometric: String,
    pub transfer_syntax: String,
    pub position_mm: Option<DVec3>,
    /// Image Orientation (Patient): the row direction (along increasing
    /// column index) and the column direction (along increasing row index).
    pub orientation: Option<[DVec3; 2]>,
    /// Pixel Spacing: [between rows, between columns] in mm.
    pub pixel_spacing_mm: Option<[f64; 2]>,
    pub spacing_between_slices_mm: Option<f64>,
    pub slice_thickness_mm: Option<f64>,
    pub rescale: Option<Rescale>,
    /// What the physical values measure (HU for CT, Gy for RT Dose).
    pub unit: ValueUnit,
    /// Set when junk follows the data set: the bytes of DICOM to read.
    pub valid_len: Option<u64>,
    /// Where the slice lies in time, for series that repeat their positions.
    pub time: SliceTime,
}

/// A slice's place in time (4D series): what orders the repeats of one
/// position into time points.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SliceTime {
    /// Temporal Position Identifier, or an enhanced frame's Temporal Position Index.
    pub index: Option<i64>,
    /// Trigger Time (or Nominal Cardiac Trigger Delay Time), else
    /// Acquisition Time, in seconds.
    pub seconds: Option<f64>,
}

/// Slices of one series sharing one orientation: one candidate volume.
#[derive(Clone, Debug)]
pub struct Stack {
    pub series_uid: String,
    pub slices: Vec<SliceHeader>,
}

impl Stack {
    pub fn summary(&self) -> SeriesSummary {
        let first = &self.slices[0];
        SeriesSummary {
            uid: self.series_uid.clone(),
            modality: first.modality.clone(),
            description: first.series_description.clone(),
            slices: self.slices.len(),
            rows: first.rows,
            columns: first.columns,
        }
    }
}

/// Orientations closer than this (in direction-cosine units) are the same.
const ORIENTATION_TOLERANCE: f64 = 1e-3;

/// Groups slices by Series Instance UID, then by orientation; largest first.
pub fn group(slices: Vec<SliceHeader>) -> Vec<Stack> {
    let mut by_key: BTreeMap<(String, [i64; 6]), Vec<SliceHeader>> = BTreeMap::new();
    for s in slices {
        let o = s.orientation.map(|[r, c]| [r.x, r.y, r.z, c.x, c.y, c.z]).unwrap_or([0.0; 6]);
        let key = o.map(|v| (v / ORIENTATION_TOLERANCE).round() as i64);
        by_key.entry((s.series_uid.clone(), key)).or_default().push(s);
    }
    let mut stacks: Vec<Stack> =
        by_key.into_iter().map(|((series_uid, _), slices)| Stack { series_uid, slices }).collect();
    stacks.sort_by_key(|s| std::cmp::Reverse(s.slices.len()));
    stacks
}

/// How stored values become physical ones across the stack.
#[derive(Clone, Debug, PartialEq)]
pub enum RescalePlan {
    /// Every slice has the same rescale: keep stored values.
    Uniform(Rescale),
    /// Slices differ: decode to physical values in this type.
    PerSlice(VoxelType),
}

/// A sorted, checked stack with the volume's geometry.
#[derive(Clone, Debug)]
pub struct SeriesPlan {
    pub dims: [usize; 3],
    pub world_from_index: DAffine3,
    /// For each k, the slice that fills it; `None` for a missing slice.
    pub slots: Vec<Option<SliceHeader>>,
    pub rescale: RescalePlan,
    pub voxel_type: VoxelType,
    pub modality: String,
    pub series_uid: String,
    pub warnings: Vec<Warning>,
    /// Which time point of a 4D series this is.
    pub time: TimePoint,
}

/// Relative spacing error tolerated before a gap counts as uneven.
const SPACING_TOLERANCE: f64 = 0.01;
/// Gaps of up to this many missing slices are filled; larger ones are uneven spacing.
const MAX_FILLED_GAP: usize = 16;

fn name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

/// Sorts and checks a stack (of a 4D series: time point `time_point`, by
/// default the first); `origin` names the input in errors.
pub fn plan(stack: Stack, origin: &Path, time_point: Option<usize>) -> Result<SeriesPlan, LoadError> {
    let mut warnings = Vec::new();
    let slices = dedupe(stack.slices, &mut warnings);
    check_uniform(&slices, origin)?;
    let first = slices[0].clone();

    let [row_dir, col_dir] = match first.orientation {
        Some([r, c]) if r.length() > 0.5 && c.length() > 0.5 => {
            if r.dot(c).abs() > 1e-3 {
                warnings.push(Warning::NotPerpendicular { cos: r.dot(c) });
            }
            [r.normalize(), c.normalize()]
        }
        _ => {
            warnings.push(Warning::NoOrientation);
            [DVec3::X, DVec3::Y]
        }
    };
    let normal = row_dir.cross(col_dir).normalize();
    let (slices, time) = time_point_of(slices, normal, time_point, origin)?;
    let pixel_spacing = first.pixel_spacing_mm.unwrap_or_else(|| {
        warnings.push(Warning::NoPixelSpacing);
        [1.0, 1.0]
    });

    let (sorted, positions) = sort_slices(slices, normal, &mut warnings);
    check_duplicate_positions(&sorted, &positions, origin)?;
    let (slots, step, origin_mm) = place(sorted, &positions, normal, &first, &mut warnings);

    let rescales: Vec<Rescale> = slots.iter().flatten().map(|s| s.rescale.unwrap_or_default()).collect();
    let rescale = if rescales.windows(2).all(|w| w[0] == w[1]) {
        RescalePlan::Uniform(rescales[0])
    } else {
        let t = per_slice_type(&first.pixel, &rescales);
        warnings.push(Warning::RescaleDiffers { voxel_type: t });
        RescalePlan::PerSlice(t)
    };
    let voxel_type = match &rescale {
        RescalePlan::Uniform(_) => first.pixel.voxel_type(),
        RescalePlan::PerSlice(t) => *t,
    };
    let matrix = DMat3::from_cols(row_dir * pixel_spacing[1], col_dir * pixel_spacing[0], step);
    Ok(SeriesPlan {
        dims: [first.columns as usize, first.rows as usize, slots.len()],
        world_from_index: DAffine3::from_mat3_translation(matrix, origin_mm),
        slots,
        rescale,
        voxel_type,
        modality: first.modality.clone(),
        series_uid: stack.series_uid,
        warnings,
        time,
    })
}

/// A 4D series repeats each slice position once per time point: the
/// repeats at every position, put in time order (by index, then time),
/// make the time points — the n-th of each position is time point n. A
/// series whose positions do not repeat is one time point; one that
/// repeats them without saying when is left to the duplicate check.
fn time_point_of(
    slices: Vec<SliceHeader>,
    normal: DVec3,
    wanted: Option<usize>,
    origin: &Path,
) -> Result<(Vec<SliceHeader>, TimePoint), LoadError> {
    let at = |s: &SliceHeader| s.position_mm.map(|p| (p.dot(normal) * 1e3).round() as i64);
    let timed = slices.iter().all(|s| s.time.index.is_some() || s.time.seconds.is_some());
    let mut by_position: BTreeMap<i64, Vec<SliceHeader>> = BTreeMap::new();
    let mut untimed = slices.len() < 2 || !timed;
    for s in &slices {
        match at(s) {
            Some(key) => by_position.entry(key).or_default().push(s.clone()),
            None => untimed = true,
        }
    }
    let count = by_position.values().map(Vec::len).max().unwrap_or(1);
    if untimed || count == 1 {
        limits::time_point(origin, wanted, 1, "series")?;
        return Ok((slices, TimePoint::default()));
    }
    let series = &slices[0].series_uid;
    // A few repeated slices in a 3D series (most positions once) are
    // duplicates, for the duplicate check to name, not time points.
    let repeated = by_position.values().filter(|v| v.len() == count).count();
    if 2 * repeated < by_position.len() {
        return Ok((slices, TimePoint::default()));
    }
    if let Some((_, odd)) = by_position.iter().find(|(_, v)| v.len() != count) {
        return Err(LoadError::invalid(
            origin,
            format!(
                "series {series} repeats its slice positions as time points, but {} holds {} of them where others hold {count}",
                describe(&odd[0]),
                odd.len()
            ),
        ));
    }
    let t = limits::time_point(origin, wanted, count, "series")?;
    let order = |s: &SliceHeader| (s.time.index.unwrap_or(i64::MIN), s.time.seconds.unwrap_or(f64::NEG_INFINITY));
    let earlier =
        |a: &SliceHeader, b: &SliceHeader| order(a).0.cmp(&order(b).0).then(order(a).1.total_cmp(&order(b).1));
    let mut points: Vec<Vec<SliceHeader>> = vec![Vec::new(); count];
    for mut repeats in by_position.into_values() {
        repeats.sort_by(earlier);
        // Repeats the times do not tell apart: not time points (the
        // duplicate check names them).
        if repeats.windows(2).any(|w| earlier(&w[0], &w[1]).is_eq()) {
            return Ok((slices, TimePoint::default()));
        }
        for (n, s) in repeats.into_iter().enumerate() {
            points[n].push(s);
        }
    }
    // Each time point's time: its earliest slice's, from the first's.
    let start = |p: &Vec<SliceHeader>| p.iter().map(|s| s.time.seconds).try_fold(f64::INFINITY, |m, v| Some(m.min(v?)));
    let starts: Option<Vec<f64>> = points.iter().map(start).collect();
    let times_s = starts.map(|s| s.iter().map(|v| v - s[0]).collect());
    Ok((points.swap_remove(t), TimePoint { index: t, count, times_s }))
}

/// Drops repeated SOP Instance UIDs (the same image loaded twice, e.g. from
/// two copies of a folder), keeping the first.
fn dedupe(slices: Vec<SliceHeader>, warnings: &mut Vec<Warning>) -> Vec<SliceHeader> {
    let mut seen = HashSet::new();
    let mut kept = Vec::with_capacity(slices.len());
    let mut dropped = Vec::new();
    for s in slices {
        if seen.insert((s.sop_instance_uid.clone(), s.frame)) {
            kept.push(s);
        } else {
            dropped.push(s);
        }
    }
    if let Some(d) = dropped.first() {
        let original =
            kept.iter().find(|k| k.sop_instance_uid == d.sop_instance_uid && k.frame == d.frame).expect("kept first");
        warnings.push(Warning::DuplicateInstances {
            count: dropped.len(),
            uid: d.sop_instance_uid.clone(),
            kept: original.path.clone(),
            dropped: d.path.clone(),
        });
    }
    kept
}

fn check_uniform(slices: &[SliceHeader], origin: &Path) -> Result<(), LoadError> {
    let first = &slices[0];
    if let Some(other) = slices.iter().find(|s| (s.rows, s.columns) != (first.rows, first.columns)) {
        return Err(LoadError::invalid(
            origin,
            format!(
                "series {}: mismatched Rows/Columns: {}×{} in {} but {}×{} in {}",
                first.series_uid,
                first.columns,
                first.rows,
                name(&first.path),
                other.columns,
                other.rows,
                name(&other.path)
            ),
        ));
    }
    let layout = |p: &PixelFormat| (p.bits_allocated, p.signed, p.samples_per_pixel);
    if let Some(other) = slices.iter().find(|s| layout(&s.pixel) != layout(&first.pixel)) {
        return Err(LoadError::invalid(
            origin,
            format!(
                "series {}: mixed pixel formats: {:?} in {} but {:?} in {}",
                first.series_uid,
                first.pixel,
                name(&first.path),
                other.pixel,
                name(&other.path)
            ),
        ));
    }
    Ok(())
}

/// Sorts by position along the normal (C.7.6.2.1.1), or by instance and
/// frame number where positions are missing. Returns the distance of each
/// slice along the normal, `None` if unknown.
fn sort_slices(
    mut slices: Vec<SliceHeader>,
    normal: DVec3,
    warnings: &mut Vec<Warning>,
) -> (Vec<SliceHeader>, Option<Vec<f64>>) {
    let by_number = |a: &SliceHeader, b: &SliceHeader| {
        (a.instance_number, &a.path, a.frame).cmp(&(b.instance_number, &b.path, b.frame))
    };
    if slices.iter().all(|s| s.position_mm.is_some()) {
        let along = |s: &SliceHeader| s.position_mm.expect("checked").dot(normal);
        slices.sort_by(|a, b| along(a).total_cmp(&along(b)).then_with(|| by_number(a, b)));
        let d = slices.iter().map(along).collect();
        (slices, Some(d))
    } else {
        if slices.len() > 1 {
            warnings.push(Warning::NoPositions);
        }
        slices.sort_by(by_number);
        (slices, None)
    }
}

fn check_duplicate_positions(
    slices: &[SliceHeader],
    positions: &Option<Vec<f64>>,
    origin: &Path,
) -> Result<(), LoadError> {
    let Some(d) = positions else { return Ok(()) };
    for (i, w) in d.windows(2).enumerate() {
        if (w[1] - w[0]).abs() < 1e-3 {
            let (a, b) = (&slices[i], &slices[i + 1]);
            return Err(LoadError::invalid(
                origin,
                format!(
                    "series {}: {} and {} are both at {:.3} mm along the slice normal (different SOP Instance UIDs): the input mixes acquisitions; load one folder or choose the files",
                    a.series_uid,
                    describe(a),
                    describe(b),
                    w[0]
                ),
            ));
        }
    }
    Ok(())
}

fn describe(s: &SliceHeader) -> String {
    if s.frames_in_file > 1 { format!("{} frame {}", name(&s.path), s.frame + 1) } else { name(&s.path) }
}

/// Lays the sorted slices on a regular grid along k. Returns the slots
/// (with `None` for filled gaps), the step from one slot to the next in
/// patient mm, and the position of slot 0.
fn place(
    sorted: Vec<SliceHeader>,
    positions: &Option<Vec<f64>>,
    normal: DVec3,
    first: &SliceHeader,
    warnings: &mut Vec<Warning>,
) -> (Vec<Option<SliceHeader>>, DVec3, DVec3) {
    let fallback_spacing = || first.spacing_between_slices_mm.or(first.slice_thickness_mm).unwrap_or(1.0);
    let Some(d) = positions.as_ref().filter(|d| d.len() > 1) else {
        let spacing = fallback_spacing();
        if sorted.len() > 1 {
            let source = if first.spacing_between_slices_mm.is_some() {
                "SpacingBetweenSlices"
            } else if first.slice_thickness_mm.is_some() {
                "SliceThickness"
            } else {
                "a default"
            };
            warnings.push(Warning::PositionsUnknown { spacing_mm: spacing, source });
        }
        let origin = sorted[0].position_mm.unwrap_or(DVec3::ZERO);
        return (sorted.into_iter().map(Some).collect(), normal * spacing, origin);
    };
    let gaps: Vec<f64> = d.windows(2).map(|w| w[1] - w[0]).collect();
    let spacing = median(&gaps);
    let first_pos = sorted[0].position_mm.expect("positions known");
    let last_pos = sorted[sorted.len() - 1].position_mm.expect("positions known");

    // Gaps that are whole multiples of the spacing are missing slices.
    let mut missing = Vec::new();
    let mut uneven = false;
    for (i, g) in gaps.iter().enumerate() {
        let ratio = g / spacing;
        let whole = ratio.round();
        if (ratio - 1.0).abs() <= SPACING_TOLERANCE {
            continue;
        }
        if whole >= 2.0 && (ratio - whole).abs() <= SPACING_TOLERANCE * whole && (whole as usize - 1) <= MAX_FILLED_GAP
        {
            missing.push((i, whole as usize - 1));
        } else {
            uneven = true;
        }
    }
    let total_missing: usize = missing.iter().map(|m| m.1).sum();
    if uneven || total_missing > sorted.len() {
        let (lo, hi) = gaps.iter().fold((f64::MAX, f64::MIN), |(lo, hi), g| (lo.min(*g), hi.max(*g)));
        let mean = (d[d.len() - 1] - d[0]) / (d.len() - 1) as f64;
        warnings.push(Warning::UnevenSpacing { min_mm: lo, max_mm: hi, mean_mm: mean });
        let step = (last_pos - first_pos) / (sorted.len() - 1) as f64;
        return (sorted.into_iter().map(Some).collect(), step, first_pos);
    }
    let mut slots: Vec<Option<SliceHeader>> = Vec::with_capacity(sorted.len() + total_missing);
    let mut next_gap = missing.iter().peekable();
    for (i, s) in sorted.iter().enumerate() {
        slots.push(Some(s.clone()));
        if let Some((_, count)) = next_gap.next_if(|(g, _)| *g == i) {
            warnings.push(Warning::MissingSlices {
                count: *count,
                after: describe(s),
                before: describe(&sorted[i + 1]),
                gap_mm: gaps[i],
                spacing_mm: spacing,
            });
            slots.extend(std::iter::repeat_n(None, *count));
        }
    }
    let step = (last_pos - first_pos) / (slots.len() - 1) as f64;
    let tilt_deg = step.normalize().dot(normal).clamp(-1.0, 1.0).acos().to_degrees();
    let step = if tilt_deg > 0.01 {
        warnings.push(Warning::Sheared { tilt_deg });
        step
    } else {
        normal * step.dot(normal)
    };
    (slots, step, first_pos)
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The narrowest type holding every slice's physical range exactly.
fn per_slice_type(pixel: &PixelFormat, rescales: &[Rescale]) -> VoxelType {
    let (lo, hi) = pixel.stored_limits();
    let integral = rescales.iter().all(|r| r.slope.fract() == 0.0 && r.intercept.fract() == 0.0);
    let (min, max) = rescales.iter().fold((f64::MAX, f64::MIN), |(min, max), r| {
        let (a, b) = (r.apply(lo), r.apply(hi));
        (min.min(a.min(b)), max.max(a.max(b)))
    });
    if !integral {
        VoxelType::F32
    } else if min >= i16::MIN as f64 && max <= i16::MAX as f64 {
        VoxelType::I16
    } else if min >= i32::MIN as f64 && max <= i32::MAX as f64 {
        VoxelType::I32
    } else {
        VoxelType::F32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slice(n: i64, z: f64) -> SliceHeader {
        SliceHeader {
            path: PathBuf::from(format!("s{n}.dcm")),
            frame: 0,
            frames_in_file: 1,
            sop_instance_uid: format!("1.2.3.{n}"),
            series_uid: "1.2.3".into(),
            series_description: String::new(),
            modality: "CT".into(),
            instance_number: Some(n),
            rows: 4,
            columns: 5,
            pixel: PixelFormat {
                bits_allocated: 16,
                bits_stored: 12,
                high_bit: 11,
                signed: false,
                samples_per_pixel: 1,
            },
            photometric: "MONOCHROME2".into(),
            transfer_syntax: "1.2.840.10008.1.2".into(),
            position_mm: Some(DVec3::new(-10.0, -20.0, z)),
            orientation: Some([DVec3::X, DVec3::Y]),
            pixel_spacing_mm: Some([0.7, 0.6]),
            spacing_between_slices_mm: None,
            slice_thickness_mm: Some(3.0),
            rescale: Some(Rescale { slope: 1.0, intercept: -1000.0 }),
            unit: ValueUnit::Hounsfield,
            valid_len: None,
            time: SliceTime::default(),
        }
    }

    fn stack(slices: Vec<SliceHeader>) -> Stack {
        Stack { series_uid: "1.2.3".into(), slices }
    }

    #[test]
    fn sorts_by_position_not_instance_number() {
        // Instance numbers increase as z decreases, as in the Philips series.
        let slices = vec![slice(1, 9.0), slice(3, 3.0), slice(2, 6.0), slice(4, 0.0)];
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        let order: Vec<i64> = p.slots.iter().map(|s| s.as_ref().unwrap().instance_number.unwrap()).collect();
        assert_eq!(order, vec![4, 3, 2, 1]);
        assert_eq!(p.dims, [5, 4, 4]);
        let m = p.world_from_index.matrix3;
        assert_eq!(m.x_axis, DVec3::new(0.6, 0.0, 0.0), "columns step by the column spacing");
        assert_eq!(m.y_axis, DVec3::new(0.0, 0.7, 0.0), "rows step by the row spacing");
        assert!((m.z_axis - DVec3::new(0.0, 0.0, 3.0)).length() < 1e-12);
        assert_eq!(p.world_from_index.translation, DVec3::new(-10.0, -20.0, 0.0));
        assert_eq!(p.rescale, RescalePlan::Uniform(Rescale { slope: 1.0, intercept: -1000.0 }));
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    }

    #[test]
    fn missing_slices_are_filled_and_reported() {
        let slices = vec![slice(1, 0.0), slice(2, 3.0), slice(5, 12.0), slice(6, 15.0)];
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        assert_eq!(p.dims[2], 6);
        assert_eq!(p.slots.iter().filter(|s| s.is_none()).count(), 2);
        assert!(p.slots[2].is_none() && p.slots[3].is_none());
        assert!(
            p.warnings.iter().any(|w| matches!(w, Warning::MissingSlices { count: 2, after, before, .. } if after == "s2.dcm" && before == "s5.dcm")),
            "{:?}",
            p.warnings
        );
    }

    #[test]
    fn uneven_spacing_is_reported() {
        let slices = vec![slice(1, 0.0), slice(2, 3.0), slice(3, 7.0), slice(4, 10.0)];
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        assert_eq!(p.dims[2], 4);
        assert!(
            p.warnings.iter().any(|w| matches!(w, Warning::UnevenSpacing { min_mm: 3.0, max_mm: 4.0, .. })),
            "{:?}",
            p.warnings
        );
    }

    #[test]
    fn duplicates_are_dropped_with_a_warning() {
        let mut copy = slice(2, 3.0);
        copy.path = PathBuf::from("copy/s2.dcm");
        let slices = vec![slice(1, 0.0), slice(2, 3.0), copy, slice(3, 6.0)];
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        assert_eq!(p.dims[2], 3);
        assert!(
            p.warnings.iter().any(|w| matches!(w, Warning::DuplicateInstances { count: 1, .. })),
            "{:?}",
            p.warnings
        );
    }

    #[test]
    fn repeated_positions_with_times_are_time_points() {
        use super::SliceTime;
        // Three positions at three times, shuffled; each time point's slices
        // acquired 0.1 s apart, time points 0.5 s apart.
        let mut slices = Vec::new();
        for t in [2, 0, 1] {
            for k in [1, 0, 2] {
                let mut s = slice(10 * t + k, k as f64 * 2.5);
                s.time = SliceTime { index: None, seconds: Some(36_000.0 + 0.5 * t as f64 + 0.1 * k as f64) };
                slices.push(s);
            }
        }
        for t in 0..3 {
            let p = plan(stack(slices.clone()), Path::new("cine"), Some(t)).unwrap();
            let numbers: Vec<i64> = p.slots.iter().flatten().map(|s| s.instance_number.unwrap()).collect();
            assert_eq!(numbers, [0, 1, 2].map(|k| 10 * t as i64 + k), "time point {t}");
            assert_eq!((p.time.index, p.time.count), (t, 3));
            let times = p.time.times_s.unwrap();
            assert!(times.iter().zip([0.0, 0.5, 1.0]).all(|(a, b)| (a - b).abs() < 1e-9), "{times:?}");
        }
        let e = plan(stack(slices.clone()), Path::new("cine"), Some(3)).unwrap_err().to_string();
        assert!(e.contains("time point 3 does not exist: the series holds 3"), "{e}");
        // One slice twice in a 3D series whose slices all carry a time:
        // a duplicate, named as such, not a broken 4D series.
        let mut single: Vec<SliceHeader> = (0..5)
            .map(|k| {
                let mut s = slice(k, k as f64 * 2.5);
                s.time.seconds = Some(100.0 + k as f64);
                s
            })
            .collect();
        let mut again = slice(9, 5.0);
        again.time.seconds = Some(109.0);
        single.push(again);
        let e = plan(stack(single), Path::new("ct"), None).unwrap_err().to_string();
        assert!(e.contains("mixes acquisitions"), "{e}");
        // Repeats with the same time are not time points.
        for s in &mut slices {
            s.time.seconds = Some(1.0);
        }
        assert!(plan(stack(slices), Path::new("cine"), None).unwrap_err().to_string().contains("mixes acquisitions"));
    }

    #[test]
    fn same_position_twice_is_an_error() {
        let mut other = slice(9, 3.0);
        other.sop_instance_uid = "9.9.9".into();
        let e = plan(stack(vec![slice(1, 0.0), slice(2, 3.0), other]), Path::new("dir"), None).unwrap_err();
        assert!(e.to_string().contains("mixes acquisitions"), "{e}");
    }

    #[test]
    fn mismatched_rows_columns_name_both_files() {
        let mut odd = slice(2, 3.0);
        odd.rows = 8;
        let e = plan(stack(vec![slice(1, 0.0), odd]), Path::new("dir"), None).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("mismatched Rows/Columns") && s.contains("s1.dcm") && s.contains("s2.dcm"), "{s}");
    }

    #[test]
    fn gantry_tilt_gives_a_sheared_affine() {
        // Each slice shifted 0.5 mm in y per 3 mm in z: about 9.46°.
        let slices: Vec<_> = (0..4)
            .map(|k| {
                let mut s = slice(k, 3.0 * k as f64);
                s.position_mm = Some(DVec3::new(-10.0, -20.0 + 0.5 * k as f64, 3.0 * k as f64));
                s
            })
            .collect();
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        assert!((p.world_from_index.matrix3.z_axis - DVec3::new(0.0, 0.5, 3.0)).length() < 1e-12);
        assert!(
            p.warnings.iter().any(|w| matches!(w, Warning::Sheared { tilt_deg } if (tilt_deg - 9.46).abs() < 0.005)),
            "{:?}",
            p.warnings
        );
    }

    #[test]
    fn differing_rescales_convert_to_physical() {
        let mut b = slice(2, 3.0);
        b.rescale = Some(Rescale { slope: 2.0, intercept: -1024.0 });
        let p = plan(stack(vec![slice(1, 0.0), b]), Path::new("dir"), None).unwrap();
        // 12-bit unsigned × 2 − 1024 reaches 7166: fits i16.
        assert_eq!(p.rescale, RescalePlan::PerSlice(VoxelType::I16));
        let mut c = slice(3, 6.0);
        c.rescale = Some(Rescale { slope: 0.5, intercept: 0.0 });
        let p = plan(stack(vec![slice(1, 0.0), c]), Path::new("dir"), None).unwrap();
        assert_eq!(p.rescale, RescalePlan::PerSlice(VoxelType::F32));
    }

    #[test]
    fn groups_by_series_and_orientation() {
        let mut other_series = slice(5, 0.0);
        other_series.series_uid = "4.5.6".into();
        let mut sagittal = slice(6, 0.0);
        sagittal.orientation = Some([DVec3::Y, -DVec3::Z]);
        let stacks = group(vec![slice(1, 0.0), slice(2, 3.0), other_series, sagittal]);
        assert_eq!(stacks.len(), 3);
        assert_eq!(stacks[0].slices.len(), 2);
    }

    #[test]
    fn missing_positions_fall_back_to_spacing_between_slices() {
        let slices: Vec<_> = (0..3)
            .map(|k| {
                let mut s = slice(k, 0.0);
                s.position_mm = None;
                s.spacing_between_slices_mm = Some(1.2);
                s
            })
            .collect();
        let p = plan(stack(slices), Path::new("dir"), None).unwrap();
        assert!((p.world_from_index.matrix3.z_axis - DVec3::new(0.0, 0.0, 1.2)).length() < 1e-12);
        assert!(
            p.warnings.contains(&Warning::PositionsUnknown { spacing_mm: 1.2, source: "SpacingBetweenSlices" }),
            "{:?}",
            p.warnings
        );
    }
}
