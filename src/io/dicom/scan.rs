//! Header scan: reads each file up to (not including) Pixel Data and
//! extracts what series assembly needs, one [`SliceHeader`] per frame.

use super::series::{PixelFormat, SliceHeader, SliceTime};
use crate::io::LoadError;
use crate::volume::{Rescale, ValueUnit};
use dicom_core::value::{PrimitiveValue, Value as DicomValue};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::tags;
use dicom_object::mem::InMemDicomObject;
use dicom_object::meta::FileMetaTable;
use dicom_object::{OpenFileOptions, StandardDataDictionary};
use glam::DVec3;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

type Object = InMemDicomObject<StandardDataDictionary>;

/// Why a file found while scanning a folder does not contribute slices.
#[derive(Debug)]
pub enum Skip {
    /// No `DICM` marker at byte 128: any other file in a DICOM folder.
    NotDicom,
    /// A DICOM object without an image (DICOMDIR, structured report, …).
    NotImage(LoadError),
    /// A DICOM image that cannot be read (truncated, unsupported encoding, …).
    Failed(LoadError),
}

/// Scans one file: its frames' headers, or why it has none. A deflated data
/// set may inflate to at most `max_inflated` bytes.
pub fn scan_file(path: &Path, max_inflated: u64) -> Result<Vec<SliceHeader>, Skip> {
    let file = crate::io::open_source(path).map_err(Skip::Failed)?;
    let mut reader = BufReader::new(file);
    let mut preamble = [0u8; 132];
    let n =
        crate::io::samples::read_fully(&mut reader, &mut preamble).map_err(|e| Skip::Failed(LoadError::io(path, e)))?;
    if n < 132 || &preamble[128..132] != b"DICM" {
        return Err(Skip::NotDicom);
    }
    let failed = |reason: String| Skip::Failed(LoadError::invalid(path, reason));
    super::structure::check_meta(path).map_err(Skip::Failed)?;
    reader.seek(SeekFrom::Start(128)).map_err(|e| Skip::Failed(LoadError::io(path, e)))?;
    let meta = FileMetaTable::from_reader(&mut reader)
        .map_err(|e| failed(format!("unreadable DICOM file meta group: {}", crate::io::error_chain(&e))))?;
    check_transfer_syntax(path, &meta).map_err(Skip::Failed)?;
    let transfer_syntax = meta.transfer_syntax().trim_end_matches('\0').to_string();
    let structure = super::structure::check(path, &transfer_syntax, max_inflated).map_err(Skip::Failed)?;
    let valid_len = (structure.trailing > 0).then_some(structure.valid_len);
    reader.seek(SeekFrom::Start(128)).map_err(|e| Skip::Failed(LoadError::io(path, e)))?;
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .from_reader(reader.by_ref().take(valid_len.map_or(u64::MAX, |n| n - 128)))
        .map_err(|e| failed(format!("unreadable DICOM header: {}", crate::io::error_chain(&e))))?;
    let sop_class = meta.media_storage_sop_class_uid().trim_end_matches('\0').to_string();
    let file_len = reader.get_ref().metadata().map_err(|e| Skip::Failed(LoadError::io(path, e)))?.len();
    let mut frames = headers(path, file_len, &obj, &sop_class, &transfer_syntax)?;
    for f in &mut frames {
        f.valid_len = valid_len;
    }
    Ok(frames)
}

/// Fails for a transfer syntax penumbra cannot decode pixels of.
pub fn check_transfer_syntax(path: &Path, meta: &FileMetaTable) -> Result<(), LoadError> {
    use dicom_encoding::transfer_syntax::TransferSyntaxIndex;
    let uid = meta.transfer_syntax().trim_end_matches('\0');
    let unsupported = |name: &str| LoadError::UnsupportedTransferSyntax {
        path: path.to_path_buf(),
        uid: uid.to_string(),
        name: name.to_string(),
    };
    match dicom_transfer_syntax_registry::TransferSyntaxRegistry.get(uid) {
        // Registered as stubs without CharLS; decoded by super::codec.
        Some(_) if super::codec::decodes(uid) => Ok(()),
        None => Err(unsupported("unknown")),
        Some(ts) if !ts.can_decode_dataset() || ts.is_unsupported_pixel_encapsulation() => Err(unsupported(ts.name())),
        Some(_) => Ok(()),
    }
}

/// The bytes of an element stored with VR UN (some transcoders write
/// standard attributes so; PS3.5 6.2.2 says to read them by the dictionary VR).
fn unknown_vr_bytes(obj: &Object, tag: Tag) -> Option<&[u8]> {
    let e = obj.get(tag)?;
    if e.vr() != VR::UN {
        return None;
    }
    match e.value() {
        DicomValue::Primitive(PrimitiveValue::U8(bytes)) => Some(bytes),
        _ => None,
    }
}

fn text(obj: &Object, tag: Tag) -> Option<String> {
    let s = match unknown_vr_bytes(obj, tag) {
        Some(bytes) => String::from_utf8_lossy(bytes).into_owned(),
        None => obj.get(tag)?.to_str().ok()?.into_owned(),
    };
    let s = s.trim_matches(|c: char| c.is_whitespace() || c == '\0').to_string();
    (!s.is_empty()).then_some(s)
}

/// Integer attributes: US in binary, IS as text; either may come as UN.
fn int(obj: &Object, tag: Tag) -> Option<i64> {
    if let Some(bytes) = unknown_vr_bytes(obj, tag) {
        return match bytes {
            [a, b] if BINARY_US.contains(&tag) => Some(u16::from_le_bytes([*a, *b]) as i64),
            _ => String::from_utf8_lossy(bytes).trim_matches(|c: char| c.is_whitespace() || c == '\0').parse().ok(),
        };
    }
    obj.get(tag)?.to_int::<i64>().ok()
}

/// The US attributes read here, for decoding them from UN.
const BINARY_US: [Tag; 7] = [
    tags::ROWS,
    tags::COLUMNS,
    tags::BITS_ALLOCATED,
    tags::BITS_STORED,
    tags::HIGH_BIT,
    tags::PIXEL_REPRESENTATION,
    tags::SAMPLES_PER_PIXEL,
];

fn floats(obj: &Object, tag: Tag) -> Option<Vec<f64>> {
    let v = match unknown_vr_bytes(obj, tag) {
        Some(bytes) => String::from_utf8_lossy(bytes)
            .split('\\')
            .map(|s| s.trim_matches(|c: char| c.is_whitespace() || c == '\0').parse::<f64>().ok())
            .collect::<Option<Vec<f64>>>()?,
        None => obj.get(tag)?.to_multi_float64().ok()?,
    };
    (!v.is_empty() && v.iter().all(|x| x.is_finite())).then_some(v)
}

/// The first value of a decimal attribute, if finite.
fn number(obj: &Object, tag: Tag) -> Option<f64> {
    floats(obj, tag)?.first().copied().filter(|v| v.is_finite())
}

/// Acquisition Time (TM, `HHMMSS.ffffff`, parts may be left off) in
/// seconds since midnight.
fn acquisition_time_s(obj: &Object) -> Option<f64> {
    let tm = text(obj, tags::ACQUISITION_TIME)?;
    let (whole, fraction) = tm.split_once('.').unwrap_or((&tm, ""));
    if whole.len() < 2 || whole.len() % 2 != 0 || whole.len() > 6 || !whole.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let part = |i: usize| whole.get(2 * i..2 * i + 2).map_or(Some(0.0), |p| p.parse::<f64>().ok());
    let fraction: f64 = if fraction.is_empty() { 0.0 } else { format!("0.{fraction}").parse().ok()? };
    Some(part(0)? * 3600.0 + part(1)? * 60.0 + part(2)? + fraction)
}

fn vec3(obj: &Object, tag: Tag) -> Option<DVec3> {
    match floats(obj, tag)?.as_slice() {
        [x, y, z] => Some(DVec3::new(*x, *y, *z)),
        _ => None,
    }
}

fn orientation(obj: &Object) -> Option<[DVec3; 2]> {
    match floats(obj, tags::IMAGE_ORIENTATION_PATIENT)?.as_slice() {
        [a, b, c, d, e, f] => Some([DVec3::new(*a, *b, *c), DVec3::new(*d, *e, *f)]),
        _ => None,
    }
}

fn pixel_spacing(obj: &Object) -> Option<[f64; 2]> {
    match floats(obj, tags::PIXEL_SPACING)?.as_slice() {
        [r, c] if *r > 0.0 && *c > 0.0 => Some([*r, *c]),
        _ => None,
    }
}

fn positive(obj: &Object, tag: Tag) -> Option<f64> {
    floats(obj, tag)?.first().copied().filter(|v| *v > 0.0)
}

fn rescale(obj: &Object) -> Option<Rescale> {
    let slope = floats(obj, tags::RESCALE_SLOPE).and_then(|v| v.first().copied());
    let intercept = floats(obj, tags::RESCALE_INTERCEPT).and_then(|v| v.first().copied());
    if slope.is_none() && intercept.is_none() {
        return None;
    }
    let slope = slope.filter(|s| s.is_finite() && *s != 0.0).unwrap_or(1.0);
    Some(Rescale { slope, intercept: intercept.filter(|i| i.is_finite()).unwrap_or(0.0) })
}

/// The first item of a sequence element, if any.
fn first_item(obj: &Object, tag: Tag) -> Option<&Object> {
    obj.get(tag)?.items()?.first()
}

/// Geometry and rescale that an enhanced multi-frame object keeps in
/// functional groups (PS3.3 C.7.6.16): per frame, falling back to shared.
#[derive(Default, Clone)]
struct FrameGroups {
    position: Option<DVec3>,
    orientation: Option<[DVec3; 2]>,
    pixel_spacing: Option<[f64; 2]>,
    spacing_between: Option<f64>,
    thickness: Option<f64>,
    rescale: Option<Rescale>,
    /// Frame Content's Temporal Position Index; the cardiac trigger delay.
    time: SliceTime,
}

fn frame_groups(item: Option<&Object>) -> FrameGroups {
    let Some(item) = item else {
        return FrameGroups::default();
    };
    let position = first_item(item, tags::PLANE_POSITION_SEQUENCE).and_then(|p| vec3(p, tags::IMAGE_POSITION_PATIENT));
    let orientation = first_item(item, tags::PLANE_ORIENTATION_SEQUENCE).and_then(orientation);
    let measures = first_item(item, tags::PIXEL_MEASURES_SEQUENCE);
    let rescale = first_item(item, tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE).and_then(rescale);
    let cardiac = first_item(item, tags::CARDIAC_SYNCHRONIZATION_SEQUENCE);
    let time = SliceTime {
        index: first_item(item, tags::FRAME_CONTENT_SEQUENCE).and_then(|c| int(c, tags::TEMPORAL_POSITION_INDEX)),
        seconds: cardiac.and_then(|c| number(c, tags::NOMINAL_CARDIAC_TRIGGER_DELAY_TIME)).map(|ms| ms / 1e3),
    };
    FrameGroups {
        position,
        orientation,
        pixel_spacing: measures.and_then(pixel_spacing),
        spacing_between: measures.and_then(|m| positive(m, tags::SPACING_BETWEEN_SLICES)),
        thickness: measures.and_then(|m| positive(m, tags::SLICE_THICKNESS)),
        rescale,
        time,
    }
}

impl FrameGroups {
    fn or(self, other: &FrameGroups) -> FrameGroups {
        FrameGroups {
            position: self.position.or(other.position),
            orientation: self.orientation.or(other.orientation),
            pixel_spacing: self.pixel_spacing.or(other.pixel_spacing),
            spacing_between: self.spacing_between.or(other.spacing_between),
            thickness: self.thickness.or(other.thickness),
            rescale: self.rescale.or(other.rescale),
            time: SliceTime {
                index: self.time.index.or(other.time.index),
                seconds: self.time.seconds.or(other.time.seconds),
            },
        }
    }
}

fn headers(
    path: &Path,
    file_len: u64,
    obj: &Object,
    sop_class: &str,
    transfer_syntax: &str,
) -> Result<Vec<SliceHeader>, Skip> {
    let (Some(rows), Some(columns)) = (int(obj, tags::ROWS), int(obj, tags::COLUMNS)) else {
        return Err(Skip::NotImage(LoadError::NotAnImage {
            path: path.to_path_buf(),
            what: describe_sop_class(sop_class),
        }));
    };
    let failed = |reason: String| Skip::Failed(LoadError::invalid(path, reason));
    if !(1..=65535).contains(&rows) || !(1..=65535).contains(&columns) {
        return Err(failed(format!("Rows × Columns {rows}×{columns} is not a valid image size")));
    }
    let bits_allocated = int(obj, tags::BITS_ALLOCATED).unwrap_or(16) as u16;
    let pixel = PixelFormat {
        bits_allocated,
        bits_stored: int(obj, tags::BITS_STORED).map(|b| b as u16).unwrap_or(bits_allocated),
        high_bit: int(obj, tags::HIGH_BIT).map(|b| b as u16).unwrap_or(bits_allocated.saturating_sub(1)),
        signed: int(obj, tags::PIXEL_REPRESENTATION) == Some(1),
        samples_per_pixel: int(obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1) as u16,
    };
    pixel.validate().map_err(failed)?;
    let frames = int(obj, tags::NUMBER_OF_FRAMES).unwrap_or(1);
    if !(1..=1 << 16).contains(&frames) {
        return Err(failed(format!("NumberOfFrames {frames} is not usable")));
    }
    // One header is made per declared frame, so the declaration is held
    // against what the file can hold before they are made (found by
    // scripts/fuzz-peaks: 65 024 frames declared in 1.5 KB cost 65 MB of
    // headers): native pixels take their full size, an encapsulated frame at
    // least an 8-byte item. A deflated data set is exempt (it inflates).
    let native = matches!(transfer_syntax, "1.2.840.10008.1.2" | "1.2.840.10008.1.2.1" | "1.2.840.10008.1.2.2");
    let min_frame_bytes = if native {
        (rows as u64 * columns as u64 * pixel.samples_per_pixel as u64 * pixel.bits_allocated as u64).div_ceil(8)
    } else {
        8
    };
    if transfer_syntax != super::structure::DEFLATED && frames as u64 * min_frame_bytes > file_len {
        return Err(failed(format!(
            "NumberOfFrames {frames} of at least {min_frame_bytes} bytes each cannot fit in the file's {file_len} bytes"
        )));
    }
    let base = SliceHeader {
        path: path.to_path_buf(),
        frame: 0,
        frames_in_file: frames as u32,
        sop_instance_uid: text(obj, tags::SOP_INSTANCE_UID).unwrap_or_else(|| path.display().to_string()),
        series_uid: text(obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        series_description: text(obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        modality: text(obj, tags::MODALITY).unwrap_or_default(),
        instance_number: int(obj, tags::INSTANCE_NUMBER),
        rows: rows as u32,
        columns: columns as u32,
        pixel,
        photometric: text(obj, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_else(|| "MONOCHROME2".into()),
        transfer_syntax: transfer_syntax.to_string(),
        position_mm: vec3(obj, tags::IMAGE_POSITION_PATIENT),
        orientation: orientation(obj),
        pixel_spacing_mm: pixel_spacing(obj),
        spacing_between_slices_mm: positive(obj, tags::SPACING_BETWEEN_SLICES),
        slice_thickness_mm: positive(obj, tags::SLICE_THICKNESS),
        rescale: rescale(obj).or_else(|| dose_grid_scaling(obj)),
        unit: unit(obj),
        valid_len: None,
        time: slice_time(obj),
    };
    if frames == 1 && obj.get(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE).is_none() {
        return Ok(vec![base]);
    }
    frame_headers(obj, &base, frames as u32).map_err(failed)
}

/// A classic image's place in time.
fn slice_time(obj: &Object) -> SliceTime {
    SliceTime {
        index: int(obj, tags::TEMPORAL_POSITION_IDENTIFIER),
        seconds: number(obj, tags::TRIGGER_TIME).map(|ms| ms / 1e3).or_else(|| acquisition_time_s(obj)),
    }
}

/// One header per frame of a multi-frame image: functional groups per
/// frame, else shared, else the top level's (`base`).
fn frame_headers(obj: &Object, base: &SliceHeader, frames: u32) -> Result<Vec<SliceHeader>, String> {
    let shared = frame_groups(first_item(obj, tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE));
    let per_frame = obj.get(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE).and_then(|e| e.items());
    let grid = grid_frame_positions(obj, base, frames as usize)?;
    Ok((0..frames)
        .map(|f| {
            let own = frame_groups(per_frame.and_then(|items| items.get(f as usize)));
            let g = own.or(&shared);
            let top_level = if frames == 1 { base.position_mm } else { grid.as_ref().map(|p| p[f as usize]) };
            SliceHeader {
                frame: f,
                position_mm: g.position.or(top_level),
                orientation: g.orientation.or(base.orientation),
                pixel_spacing_mm: g.pixel_spacing.or(base.pixel_spacing_mm),
                spacing_between_slices_mm: g.spacing_between.or(base.spacing_between_slices_mm),
                slice_thickness_mm: g.thickness.or(base.slice_thickness_mm),
                rescale: g.rescale.or(base.rescale),
                time: SliceTime {
                    index: g.time.index.or(base.time.index),
                    seconds: g.time.seconds.or(base.time.seconds),
                },
                ..base.clone()
            }
        })
        .collect())
}

/// Frame positions of a multi-frame image placed by Grid Frame Offset
/// Vector (3004,000C; RT Dose, PS3.3 C.8.8.3.2): frame f lies at the
/// top-level Image Position plus (offset_f − offset_0) along the normal of
/// Image Orientation. The vector is relative when its first value is 0 and
/// holds z coordinates when that value is the position's z (axial only);
/// both come to the same difference. `None` without such a vector.
fn grid_frame_positions(obj: &Object, base: &SliceHeader, frames: usize) -> Result<Option<Vec<DVec3>>, String> {
    let Some(offsets) = floats(obj, tags::GRID_FRAME_OFFSET_VECTOR) else {
        return Ok(None);
    };
    if offsets.len() != frames {
        return Err(format!("GridFrameOffsetVector has {} values for {frames} frames", offsets.len()));
    }
    let (Some(origin), Some([row, column])) = (base.position_mm, base.orientation) else {
        return Ok(None);
    };
    let normal = row.cross(column).normalize_or_zero();
    if normal == DVec3::ZERO {
        return Ok(None);
    }
    if offsets[0] != 0.0 && ((offsets[0] - origin.z).abs() > 1e-3 || normal.z.abs() < 1.0 - 1e-6) {
        return Err(format!(
            "GridFrameOffsetVector starts at {} mm: neither 0 (relative) nor the position's z {} mm of an axial grid",
            offsets[0], origin.z
        ));
    }
    Ok(Some(offsets.iter().map(|o| origin + normal * (o - offsets[0])).collect()))
}

/// Dose Grid Scaling (3004,000E): stored values × scaling = dose.
fn dose_grid_scaling(obj: &Object) -> Option<Rescale> {
    let scaling = floats(obj, tags::DOSE_GRID_SCALING)?.first().copied()?;
    (scaling != 0.0).then_some(Rescale { slope: scaling, intercept: 0.0 })
}

/// The unit of the physical values: HU for CT, Gy for an RT Dose in GY.
fn unit(obj: &Object) -> ValueUnit {
    match text(obj, tags::MODALITY).as_deref() {
        Some("CT") => ValueUnit::Hounsfield,
        Some("RTDOSE") if text(obj, tags::DOSE_UNITS).as_deref() == Some("GY") => ValueUnit::Gray,
        _ => ValueUnit::Arbitrary,
    }
}

/// `1.2.840.10008.5.1.4.1.1.88.11 (Basic Text SR Storage)`.
pub fn describe_sop_class(uid: &str) -> String {
    use dicom_core::dictionary::UidDictionary;
    let name = dicom_dictionary_std::sop_class::StandardSopClassDictionary
        .by_uid(uid)
        .map(|e| e.name)
        .unwrap_or("unknown SOP class");
    format!("SOP class {uid}, {name}; no pixel data")
}

/// All files under `root`, recursively, in a stable order.
pub fn walk(root: &Path, options: &crate::io::LoadOptions) -> Result<Vec<PathBuf>, LoadError> {
    let mut files = Vec::new();
    let mut pending = vec![root.to_path_buf()];
    while let Some(dir) = pending.pop() {
        // A folder opened by mistake (a home folder, a whole disk) can hold
        // millions of files: the walk stops when the load is cancelled.
        options.check_cancelled(root)?;
        let entries = std::fs::read_dir(&dir).map_err(|e| LoadError::io(&dir, e))?;
        for (n, entry) in entries.enumerate() {
            if n % 1024 == 1023 {
                options.check_cancelled(root)?;
            }
            let entry = entry.map_err(|e| LoadError::io(&dir, e))?;
            let kind = entry.file_type().map_err(|e| LoadError::io(&entry.path(), e))?;
            let path = entry.path();
            if kind.is_dir() {
                pending.push(path);
            } else if kind.is_file() || (kind.is_symlink() && path.is_file()) {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(files)
}
