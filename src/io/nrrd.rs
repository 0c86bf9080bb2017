//! NRRD (`.nrrd` with attached data, `.nhdr` with detached data files),
//! following the teem format specification, NRRD0001–NRRD0005.
//!
//! Read: dimension 2 or 3, or 4 with time (or a list of volumes) last, one
//! time point at a time; raw, gzip and text encodings; endian; sizes,
//! spacings, space directions / origin in LPS, RAS or LAS; detached data as one
//! file, a `LIST`, or a `%d` pattern (one slice per file); line and byte
//! skip. Written: attached gzip, LPS, physical values.

use super::samples::{Endian, Layout, SampleType, read_part};
use super::{LoadError, LoadOptions, limits};
use crate::volume::{Modality, Volume, VoxelData, VoxelType};
use crate::volume::{TimePoint, Warning};
use glam::{DAffine3, DMat3, DVec3};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Headers larger than this are not NRRD headers (binary data, most likely).
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// The fields of a NRRD header that penumbra uses.
#[derive(Debug, Default)]
struct Header {
    fields: Vec<(String, String)>,
    key_values: Vec<(String, String)>,
    /// Filenames after `data file: LIST`.
    list_files: Vec<String>,
    /// Bytes from the file start to the attached data.
    header_len: u64,
}

impl Header {
    fn get(&self, name: &str) -> Option<&str> {
        self.fields.iter().find(|(k, _)| k == name).map(|(_, v)| v.as_str())
    }

    fn key_value(&self, key: &str) -> Option<&str> {
        self.key_values.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

fn read_header(path: &Path, reader: &mut impl BufRead) -> Result<Header, LoadError> {
    let mut header = Header::default();
    let mut line = Vec::new();
    let mut first = true;
    let mut in_list = false;
    loop {
        line.clear();
        let n = reader
            .take(MAX_HEADER_BYTES.saturating_sub(header.header_len))
            .read_until(b'\n', &mut line)
            .map_err(|e| LoadError::io(path, e))?;
        header.header_len += n as u64;
        if n == 0 {
            if header.header_len >= MAX_HEADER_BYTES {
                return Err(LoadError::invalid(path, "NRRD header does not end within 1 MiB"));
            }
            break; // EOF: a detached header
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end_matches(['\n', '\r']);
        if first {
            if !text.starts_with("NRRD000") {
                return Err(LoadError::invalid(path, "not a NRRD file (no NRRD000x magic line)"));
            }
            first = false;
            continue;
        }
        if text.is_empty() {
            break; // the blank line before attached data
        }
        if text.starts_with('#') {
            continue;
        }
        if in_list {
            header.list_files.push(text.trim().to_string());
            continue;
        }
        if let Some((k, v)) = text.split_once(":=") {
            header.key_values.push((k.to_string(), v.to_string()));
        } else if let Some((k, v)) = text.split_once(": ") {
            let k = k.trim().to_ascii_lowercase();
            let v = v.trim().to_string();
            in_list = (k == "data file" || k == "datafile") && v.starts_with("LIST");
            header.fields.push((k, v));
        } else {
            return Err(LoadError::invalid(path, format!("malformed NRRD header line '{text}'")));
        }
    }
    Ok(header)
}

fn sample_type(path: &Path, name: &str) -> Result<SampleType, LoadError> {
    let t = match name.to_ascii_lowercase().as_str() {
        "signed char" | "int8" | "int8_t" => SampleType::Stored(VoxelType::I8),
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::Stored(VoxelType::U8),
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            SampleType::Stored(VoxelType::I16)
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            SampleType::Stored(VoxelType::U16)
        }
        "int" | "signed int" | "int32" | "int32_t" => SampleType::Stored(VoxelType::I32),
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::Stored(VoxelType::U32),
        "float" => SampleType::Stored(VoxelType::F32),
        "double" => SampleType::F64,
        other => {
            return Err(LoadError::invalid(path, format!("NRRD type '{other}' is not supported")));
        }
    };
    Ok(t)
}

fn parse_numbers(path: &Path, field: &str, value: &str) -> Result<Vec<f64>, LoadError> {
    value
        .split(|c: char| c.is_whitespace() || c == ',' || c == '(' || c == ')')
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .map_err(|_| LoadError::invalid(path, format!("NRRD field '{field}': '{s}' is not a number")))
        })
        .collect()
}

/// `(1,0,0) (0,1,0) none` → one entry per axis.
fn parse_vectors(path: &Path, field: &str, value: &str) -> Result<Vec<Option<DVec3>>, LoadError> {
    value
        .split_whitespace()
        .map(|token| {
            if token == "none" {
                return Ok(None);
            }
            let v = parse_numbers(path, field, token)?;
            match v.as_slice() {
                [x, y, z] => Ok(Some(DVec3::new(*x, *y, *z))),
                _ => Err(LoadError::invalid(path, format!("NRRD field '{field}': '{token}' is not a 3-vector"))),
            }
        })
        .collect()
}

/// Sign flips taking the header's space to LPS, or `None` for a space that
/// is not a patient frame.
fn space_to_lps(space: &str) -> Option<DVec3> {
    match space.to_ascii_lowercase().as_str() {
        "left-posterior-superior" | "lps" => Some(DVec3::new(1.0, 1.0, 1.0)),
        "right-anterior-superior" | "ras" => Some(DVec3::new(-1.0, -1.0, 1.0)),
        "left-anterior-superior" | "las" => Some(DVec3::new(1.0, -1.0, 1.0)),
        _ => None,
    }
}

/// Geometry from `space directions` / `spacings`, `space origin`, `space`.
fn geometry(path: &Path, h: &Header, ndim: usize, warnings: &mut Vec<Warning>) -> Result<DAffine3, LoadError> {
    let flip = match h.get("space") {
        Some(space) => space_to_lps(space).unwrap_or_else(|| {
            warnings.push(Warning::SpaceNotPatient { space: space.to_string() });
            DVec3::ONE
        }),
        None => DVec3::ONE,
    };
    let mut axes = [DVec3::X, DVec3::Y, DVec3::Z];
    if let Some(dirs) = h.get("space directions") {
        let dirs = parse_vectors(path, "space directions", dirs)?;
        if dirs.len() != ndim {
            return Err(LoadError::invalid(
                path,
                format!("NRRD 'space directions' has {} entries for dimension {ndim}", dirs.len()),
            ));
        }
        for (axis, d) in axes.iter_mut().zip(&dirs) {
            *axis = d
                .ok_or_else(|| LoadError::invalid(path, "NRRD 'space directions' has 'none' for a spatial axis"))?
                * flip;
        }
        if ndim == 2 {
            axes[2] = axes[0].cross(axes[1]).normalize_or(DVec3::Z);
        }
    } else if let Some(spacings) = h.get("spacings") {
        let s = parse_numbers(path, "spacings", spacings)?;
        if s.len() != ndim {
            return Err(LoadError::invalid(
                path,
                format!("NRRD 'spacings' has {} entries for dimension {ndim}", s.len()),
            ));
        }
        for (axis, v) in axes.iter_mut().zip(&s) {
            *axis *= if v.is_finite() && *v > 0.0 { *v } else { 1.0 };
        }
    } else {
        warnings.push(Warning::NoSpacing);
    }
    let origin = match h.get("space origin") {
        Some(o) => {
            let v = parse_numbers(path, "space origin", o)?;
            if v.len() != 3 {
                return Err(LoadError::invalid(path, "NRRD 'space origin' is not a 3-vector"));
            }
            DVec3::new(v[0], v[1], v[2]) * flip
        }
        None => DVec3::ZERO,
    };
    Ok(DAffine3::from_mat3_translation(DMat3::from_cols(axes[0], axes[1], axes[2]), origin))
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Text,
}

fn encoding(path: &Path, h: &Header) -> Result<Encoding, LoadError> {
    let value = h.get("encoding").ok_or_else(|| LoadError::invalid(path, "NRRD header has no 'encoding'"))?;
    match value.to_ascii_lowercase().as_str() {
        "raw" => Ok(Encoding::Raw),
        "gzip" | "gz" => Ok(Encoding::Gzip),
        "text" | "txt" | "ascii" => Ok(Encoding::Text),
        other => {
            Err(LoadError::invalid(path, format!("NRRD encoding '{other}' is not supported (use raw, gzip or text)")))
        }
    }
}

/// The data files of a detached header, each holding an equal share of the voxels.
fn data_files(path: &Path, h: &Header) -> Result<Option<Vec<PathBuf>>, LoadError> {
    let Some(spec) = h.get("data file").or_else(|| h.get("datafile")) else {
        return Ok(None);
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut parts = spec.split_whitespace();
    let first = parts.next().unwrap_or("");
    let names: Vec<String> = if first == "LIST" {
        h.list_files.clone()
    } else if first.contains('%') {
        let nums: Vec<i64> = parts
            .take(3)
            .map(|s| {
                s.parse()
                    .map_err(|_| LoadError::invalid(path, format!("NRRD 'data file' pattern: '{s}' is not an integer")))
            })
            .collect::<Result<_, _>>()?;
        let [min, max, step] = nums[..] else {
            return Err(LoadError::invalid(path, "NRRD 'data file' pattern needs <min> <max> <step>"));
        };
        super::pattern::numbered_names(first, min, max, step)
            .map_err(|why| LoadError::invalid(path, format!("NRRD 'data file': {why}")))?
    } else {
        vec![spec.to_string()]
    };
    if names.is_empty() {
        return Err(LoadError::invalid(path, "NRRD 'data file' names no files"));
    }
    Ok(Some(names.into_iter().map(|n| dir.join(n)).collect()))
}

pub fn load(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    let file = crate::io::open_source(path)?;
    let mut reader = BufReader::new(file);
    let header = read_header(path, &mut reader)?;
    let mut warnings = Vec::new();

    let ndim: usize = header
        .get("dimension")
        .ok_or_else(|| LoadError::invalid(path, "NRRD header has no 'dimension'"))?
        .parse()
        .map_err(|_| LoadError::invalid(path, "NRRD 'dimension' is not an integer"))?;
    if !(2..=4).contains(&ndim) {
        return Err(LoadError::invalid(
            path,
            format!("NRRD dimension {ndim} is not supported (2, 3, or 4 with time last)"),
        ));
    }
    let sizes = parse_numbers(
        path,
        "sizes",
        header.get("sizes").ok_or_else(|| LoadError::invalid(path, "NRRD header has no 'sizes'"))?,
    )?;
    if sizes.len() != ndim {
        return Err(LoadError::invalid(path, format!("NRRD 'sizes' has {} entries for dimension {ndim}", sizes.len())));
    }
    let frames = match ndim {
        4 => time_axis(path, &header, sizes[3])?,
        _ => 1,
    };
    let dims = limits::whole_dims(path, &sizes[..ndim.min(3)], "NRRD 'sizes'")?;
    let sample =
        sample_type(path, header.get("type").ok_or_else(|| LoadError::invalid(path, "NRRD header has no 'type'"))?)?;
    let (dims, count) = limits::check_dims(path, dims, sample.storage(), options)?;
    let endian = match header.get("endian") {
        Some(e) => e.parse().map_err(|e: String| LoadError::invalid(path, e))?,
        None if sample.size_bytes() > 1 && encoding(path, &header)? != Encoding::Text => {
            return Err(LoadError::invalid(path, "NRRD header has no 'endian' for multi-byte samples"));
        }
        None => Endian::NATIVE,
    };
    let world_from_index = geometry(path, &header, ndim, &mut warnings)?;
    let t = limits::time_point(path, options.time_point, frames, "file")?;
    let layout = Layout { sample_type: sample, dims, endian, options };
    let total = frames.checked_mul(count).ok_or_else(|| {
        LoadError::invalid(path, format!("NRRD 'sizes': {frames} time points of {count} voxels overflow"))
    })?;
    let wanted = TimeSlab { first: t * count, count, total };
    let voxels = read_data(path, &header, &mut reader, layout, wanted, options)?;
    warnings.extend(sample.conversion_warning());

    let mut volume =
        Volume::new(dims, voxels, world_from_index).map_err(|e| LoadError::invalid(path, e.to_string()))?;
    if let Some(m) = header.key_value("modality") {
        volume = volume.with_modality(Modality::from_dicom(m));
        if volume.modality() == Modality::Ct {
            volume = volume.with_unit(crate::volume::ValueUnit::Hounsfield);
        }
    }
    for w in warnings {
        volume.push_warning(w);
    }
    if ndim == 4 {
        volume = volume.with_time(TimePoint { index: t, count: frames, times_s: times_s(&header, frames) });
    }
    Ok(volume)
}

/// The number of time points of a 4D NRRD, whose last axis must be time
/// (or a list of volumes): voxels with several values (colours, vectors,
/// tensors — a non-spatial first axis) are refused by name.
fn time_axis(path: &Path, header: &Header, size: f64) -> Result<usize, LoadError> {
    let kinds: Vec<String> =
        header.get("kinds").map(|k| k.split_whitespace().map(str::to_ascii_lowercase).collect()).unwrap_or_default();
    let spatial = |k: &str| matches!(k, "domain" | "space");
    if let Some(first) = kinds.first().filter(|k| !spatial(k)) {
        return Err(LoadError::invalid(
            path,
            format!(
                "NRRD's first axis is '{first}': voxels with several values are not read (a 4D NRRD must have time last)"
            ),
        ));
    }
    if let Some(last) = kinds.get(3).filter(|k| !matches!(k.as_str(), "time" | "list" | "domain")) {
        return Err(LoadError::invalid(path, format!("NRRD's fourth axis is '{last}', not time or a list of volumes")));
    }
    if kinds.len() > 3 && kinds[..3].iter().any(|k| !spatial(k)) {
        return Err(LoadError::invalid(path, "a 4D NRRD needs its first three axes spatial (kinds)"));
    }
    match size {
        n if n >= 1.0 && n.fract() == 0.0 && n <= u32::MAX as f64 => Ok(n as usize),
        n => Err(LoadError::invalid(path, format!("NRRD 'sizes' gives {n} time points"))),
    }
}

/// The time of each time point in seconds from the first, where the
/// header gives the fourth axis a spacing and a time unit.
fn times_s(header: &Header, frames: usize) -> Option<Vec<f64>> {
    let spacing: f64 = header.get("spacings")?.split_whitespace().nth(3)?.parse().ok()?;
    let units = header.get("units")?;
    // Quoted ("" "" "" "s": the quoted strings are every other piece) or bare.
    let unit = match units.contains('"') {
        true => units.split('"').skip(1).step_by(2).nth(3)?,
        false => units.split_whitespace().nth(3)?,
    };
    let scale = match unit.trim() {
        "s" | "sec" | "second" | "seconds" => 1.0,
        "ms" | "msec" => 1e-3,
        "us" | "µs" | "usec" => 1e-6,
        _ => return None,
    };
    (frames > 1 && spacing.is_finite() && spacing > 0.0)
        .then(|| (0..frames).map(|i| i as f64 * spacing * scale).collect())
}

/// Which voxels of the data to read: `count` from voxel `first` of `total`
/// (a time point of a 4D file; the whole data of a 3D one).
#[derive(Clone, Copy)]
struct TimeSlab {
    first: usize,
    count: usize,
    total: usize,
}

fn read_data(
    path: &Path,
    header: &Header,
    attached: &mut BufReader<std::fs::File>,
    layout: Layout,
    wanted: TimeSlab,
    options: &LoadOptions,
) -> Result<VoxelData, LoadError> {
    let count = wanted.count;
    let encoding = encoding(path, header)?;
    let line_skip: u64 = parse_skip(path, header, "line skip")?.max(0) as u64;
    let byte_skip = parse_skip(path, header, "byte skip")?;
    if byte_skip < 0 && (byte_skip != -1 || encoding != Encoding::Raw) {
        return Err(LoadError::invalid(path, "NRRD 'byte skip' may only be -1, and only with raw encoding"));
    }
    let mut data = VoxelData::zeroed(layout.sample_type.storage(), count);
    let Some(files) = data_files(path, header)? else {
        if header.header_len >= attached.get_ref().metadata().map_err(|e| LoadError::io(path, e))?.len() && count > 0 {
            return Err(LoadError::DataLength {
                path: path.to_path_buf(),
                dims: layout.dims,
                sample_type: layout.sample_type.name().into(),
                expected: (count * layout.sample_type.size_bytes()) as u64,
                actual: 0,
            });
        }
        let part = Part { first: 0, count, skip: wanted.first, file_voxels: wanted.total, line_skip, byte_skip };
        read_piece(path, attached, &mut data, part, layout, encoding)?;
        return Ok(data);
    };
    let total = wanted.total;
    if !total.is_multiple_of(files.len()) {
        return Err(LoadError::invalid(
            path,
            format!("{} data files cannot share {total} voxels equally", files.len()),
        ));
    }
    // Only the files that hold the wanted voxels are read.
    let per_file = total / files.len();
    let needed = wanted.first / per_file..(wanted.first + count).div_ceil(per_file);
    for n in needed.clone() {
        let file_path = &files[n];
        options.check_cancelled(file_path)?;
        let file = crate::io::open_source(file_path)?;
        let (start, end) = ((n * per_file).max(wanted.first), ((n + 1) * per_file).min(wanted.first + count));
        let part = Part {
            first: start - wanted.first,
            count: end - start,
            skip: start - n * per_file,
            file_voxels: per_file,
            line_skip,
            byte_skip,
        };
        read_piece(file_path, &mut BufReader::new(file), &mut data, part, layout, encoding)?;
        options.report("reading NRRD data files", (n - needed.start) as u64 + 1, needed.len() as u64);
    }
    Ok(data)
}

fn parse_skip(path: &Path, header: &Header, field: &str) -> Result<i64, LoadError> {
    header
        .get(field)
        .map(|v| v.parse::<i64>().map_err(|_| LoadError::invalid(path, format!("NRRD '{field}' is not an integer"))))
        .transpose()
        .map(|v| v.unwrap_or(0))
}

/// Where one data file's voxels go, and what to skip before them.
struct Part {
    /// Where in the volume the `count` voxels read go.
    first: usize,
    count: usize,
    /// Voxels of the file before them (earlier time points).
    skip: usize,
    /// The voxels the whole file holds.
    file_voxels: usize,
    line_skip: u64,
    byte_skip: i64,
}

/// Reads one data file's share of the voxels, positioned at its start.
fn read_piece(
    path: &Path,
    reader: &mut BufReader<std::fs::File>,
    data: &mut VoxelData,
    part: Part,
    layout: Layout,
    encoding: Encoding,
) -> Result<(), LoadError> {
    for _ in 0..part.line_skip {
        let mut skipped = Vec::new();
        reader.read_until(b'\n', &mut skipped).map_err(|e| LoadError::io(path, e))?;
    }
    let size = layout.sample_type.size_bytes() as u64;
    let (bytes, skipped) = (part.file_voxels as u64 * size, part.skip as u64 * size);
    // The file's end must follow the last voxel read only when it is the file's last.
    let to_the_end = part.skip + part.count == part.file_voxels;
    match encoding {
        Encoding::Raw => {
            let start = reader.stream_position().map_err(|e| LoadError::io(path, e))?;
            let len = reader.get_ref().metadata().map_err(|e| LoadError::io(path, e))?.len();
            let start = if part.byte_skip == -1 { len.saturating_sub(bytes) } else { start + part.byte_skip as u64 };
            if len.saturating_sub(start) != bytes {
                return Err(LoadError::DataLength {
                    path: path.to_path_buf(),
                    dims: layout.dims,
                    sample_type: layout.sample_type.name().into(),
                    expected: bytes,
                    actual: len.saturating_sub(start),
                });
            }
            reader.seek(SeekFrom::Start(start + skipped)).map_err(|e| LoadError::io(path, e))?;
            read_part(path, reader, data, part.first, part.count, layout, to_the_end)
        }
        Encoding::Gzip => {
            let mut decoder = flate2::bufread::MultiGzDecoder::new(reader);
            let before = part.byte_skip as u64 + skipped;
            let stepped = std::io::copy(&mut (&mut decoder).take(before), &mut std::io::sink())
                .map_err(|e| LoadError::invalid(path, format!("corrupt gzip data: {e}")))?;
            if stepped < before {
                return Err(LoadError::DataLength {
                    path: path.to_path_buf(),
                    dims: layout.dims,
                    sample_type: layout.sample_type.name().into(),
                    expected: bytes,
                    actual: stepped.saturating_sub(part.byte_skip as u64),
                });
            }
            read_part(path, &mut decoder, data, part.first, part.count, layout, to_the_end)
        }
        Encoding::Text if part.skip > 0 || !to_the_end => {
            Err(LoadError::invalid(path, "a text-encoded 4D NRRD is not read (convert it to raw or gzip)"))
        }
        Encoding::Text => read_text(path, reader, data, part, layout),
    }
}

/// Whitespace-separated numbers, converted to the sample type.
fn read_text(
    path: &Path,
    reader: &mut impl Read,
    data: &mut VoxelData,
    part: Part,
    layout: Layout,
) -> Result<(), LoadError> {
    use crate::volume::Voxel;
    fn fill<T: Voxel>(path: &Path, text: &str, out: &mut [T]) -> Result<usize, LoadError> {
        let mut n = 0;
        for token in text.split_ascii_whitespace() {
            let v: f64 = token
                .parse()
                .map_err(|_| LoadError::invalid(path, format!("'{token}' in NRRD text data is not a number")))?;
            *out.get_mut(n)
                .ok_or_else(|| LoadError::invalid(path, "NRRD text data has more values than the header's dims"))? =
                T::from_f64(v);
            n += 1;
        }
        Ok(n)
    }
    let mut text = String::new();
    // 32 bytes per value is far more than any number needs; bounds the read.
    let limit = (part.count as u64).saturating_mul(32) + 4096;
    let mut bytes = Vec::new();
    reader.take(limit).read_to_end(&mut bytes).map_err(|e| LoadError::io(path, e))?;
    text.push_str(&String::from_utf8_lossy(&bytes));
    let range = part.first..part.first + part.count;
    let n = crate::with_voxels!(data, |s| fill(path, &text, &mut s[range]))?;
    if n != part.count {
        return Err(LoadError::invalid(
            path,
            format!("NRRD text data has {n} values; the header's dims {:?} need {}", layout.dims, part.count),
        ));
    }
    Ok(())
}

fn nrrd_type(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "uint8",
        VoxelType::I8 => "int8",
        VoxelType::U16 => "uint16",
        VoxelType::I16 => "int16",
        VoxelType::U32 => "uint32",
        VoxelType::I32 => "int32",
        VoxelType::F32 => "float",
    }
}

/// Writes an attached, gzip-compressed NRRD in LPS with the voxels given
/// (the caller has already mapped them to physical values).
pub fn write(volume: &Volume, voxels: &VoxelData, out: &mut impl Write) -> std::io::Result<()> {
    write_time_points(volume, &[voxels], None, out)
}

/// [`write()`] for one volume per time point on `volume`'s geometry: a 4D
/// NRRD with time last, `step_s` seconds apart where given (3D for one).
pub fn write_time_points(
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let d = volume.dims();
    let m = volume.world_from_index().matrix3;
    let o = volume.origin_mm();
    let vec = |v: DVec3| format!("({},{},{})", v.x, v.y, v.z);
    let four = frames.len() > 1;
    let (time_size, time_direction, time_kind) =
        if four { (format!(" {}", frames.len()), " none", " time") } else { (String::new(), "", "") };
    writeln!(out, "NRRD0004")?;
    writeln!(out, "# written by penumbra {}", env!("CARGO_PKG_VERSION"))?;
    writeln!(out, "type: {}", nrrd_type(frames[0].voxel_type()))?;
    writeln!(out, "dimension: {}", if four { 4 } else { 3 })?;
    writeln!(out, "space: left-posterior-superior")?;
    writeln!(out, "sizes: {} {} {}{time_size}", d[0], d[1], d[2])?;
    writeln!(out, "space directions: {} {} {}{time_direction}", vec(m.x_axis), vec(m.y_axis), vec(m.z_axis))?;
    writeln!(out, "kinds: domain domain domain{time_kind}")?;
    if let (true, Some(step)) = (four, step_s) {
        writeln!(out, "spacings: nan nan nan {step}")?;
        writeln!(out, "units: \"\" \"\" \"\" \"s\"")?;
    }
    writeln!(out, "endian: {}", if Endian::NATIVE == Endian::Little { "little" } else { "big" })?;
    writeln!(out, "encoding: gzip")?;
    writeln!(out, "space origin: {}", vec(o))?;
    if volume.modality() != Modality::Other {
        writeln!(out, "modality:={}", volume.modality())?;
    }
    writeln!(out)?;
    let mut gz = flate2::write::GzEncoder::new(out, flate2::Compression::fast());
    for voxels in frames {
        gz.write_all(voxels.as_bytes())?;
    }
    gz.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_text(dir: &Path, name: &str, header: &str, data: &[u8]) -> Result<Volume, LoadError> {
        let path = dir.join(name);
        let mut bytes = header.as_bytes().to_vec();
        bytes.extend_from_slice(data);
        std::fs::write(&path, bytes).unwrap();
        load(&path, &LoadOptions::default())
    }

    #[test]
    fn ras_space_is_flipped_to_lps() {
        let dir = tempfile::tempdir().unwrap();
        let v = load_text(
            dir.path(),
            "a.nrrd",
            "NRRD0004\ntype: uint8\ndimension: 3\nspace: right-anterior-superior\nsizes: 2 1 1\n\
             space directions: (0.5,0,0) (0,2,0) (0,0,3)\nspace origin: (10,20,30)\nencoding: raw\n\n",
            &[7, 9],
        )
        .unwrap();
        assert_eq!(v.origin_mm(), DVec3::new(-10.0, -20.0, 30.0));
        assert_eq!(v.world_from_index().matrix3.x_axis, DVec3::new(-0.5, 0.0, 0.0));
        assert_eq!(v.spacing_mm(), DVec3::new(0.5, 2.0, 3.0));
        assert_eq!(v.voxels(), &VoxelData::U8(vec![7, 9]));
    }

    #[test]
    fn text_encoding_and_2d() {
        let dir = tempfile::tempdir().unwrap();
        let v = load_text(
            dir.path(),
            "t.nrrd",
            "NRRD0001\ntype: short\ndimension: 2\nsizes: 3 2\nspacings: 0.5 0.25\nencoding: ascii\n\n",
            b"1 -2 3\n4 5 -600\n",
        )
        .unwrap();
        assert_eq!(v.dims(), [3, 2, 1]);
        assert_eq!(v.voxels(), &VoxelData::I16(vec![1, -2, 3, 4, 5, -600]));
        assert_eq!(v.spacing_mm(), DVec3::new(0.5, 0.25, 1.0));
    }

    #[test]
    fn pattern_data_files_and_index_formatting() {
        let dir = tempfile::tempdir().unwrap();
        for k in 1..=3u8 {
            std::fs::write(dir.path().join(format!("s{k}.raw")), [k, k + 10]).unwrap();
        }
        let v = load_text(
            dir.path(),
            "h.nhdr",
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 1 3\nencoding: raw\ndata file: s%d.raw 1 3 1\n",
            b"",
        )
        .unwrap();
        assert_eq!(v.voxels(), &VoxelData::U8(vec![1, 11, 2, 12, 3, 13]));
    }

    #[test]
    fn header_errors_name_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let e = load_text(
            dir.path(),
            "a.nrrd",
            "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2\nencoding: raw\n\n",
            &[0; 4],
        )
        .unwrap_err();
        assert!(e.to_string().contains("'sizes'"), "{e}");
        let e = load_text(
            dir.path(),
            "b.nrrd",
            "NRRD0004\ntype: complex\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\n",
            &[0],
        )
        .unwrap_err();
        assert!(e.to_string().contains("complex"), "{e}");
        let e = load_text(
            dir.path(),
            "c.nrrd",
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 1 1\nencoding: raw\n\n",
            &[0; 4],
        )
        .unwrap_err();
        assert!(e.to_string().contains("endian"), "{e}");
        let e = load_text(
            dir.path(),
            "d.nrrd",
            "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n",
            &[0; 5],
        )
        .unwrap_err();
        assert!(matches!(e, LoadError::DataLength { expected: 8, actual: 5, .. }), "{e}");
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.nrrd");
        let m = DMat3::from_cols(DVec3::new(0.0, 0.7, 0.0), DVec3::new(-0.7, 0.0, 0.0), DVec3::new(0.0, 0.0, 2.5));
        let voxels = VoxelData::I16((0..24).map(|v| v * 100 - 1000).collect());
        let v = Volume::new([2, 3, 4], voxels, DAffine3::from_mat3_translation(m, DVec3::new(1.0, -2.0, 3.0)))
            .unwrap()
            .with_modality(Modality::Ct);
        let mut f = std::fs::File::create(&path).unwrap();
        write(&v, v.voxels(), &mut f).unwrap();
        drop(f);
        assert!(std::fs::read(&path).unwrap().starts_with(b"NRRD0004\n"));
        let back = load(&path, &LoadOptions::default()).unwrap();
        assert_eq!(back.voxels(), v.voxels());
        assert_eq!(back.world_from_index(), v.world_from_index());
        assert_eq!(back.modality(), Modality::Ct);
    }
}
