//! MetaImage (`.mha` with the data after the header, `.mhd` with a separate
//! data file), as ITK's MetaIO reads and writes it.
//!
//! World coordinates are LPS (ITK's convention). `TransformMatrix` lists the
//! direction of index axis 0, then 1, then 2 (ITK's MetaImageIO reads it so);
//! `Offset` is the centre of voxel 0. `AnatomicalOrientation` is informative
//! only, as in ITK. NDims 4 is a volume per time point (time last; its
//! matrix and offset's spatial part is the geometry), read one at a time.

use super::samples::{Endian, Layout, SampleType, read_part, read_voxels};
use super::{LoadError, LoadOptions, limits};
use crate::volume::{Modality, TimePoint, ValueUnit, Volume, VoxelData, VoxelType};
use glam::{DAffine3, DMat3, DVec3};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

const MAX_HEADER_BYTES: u64 = 1 << 20;

struct Header {
    fields: Vec<(String, String)>,
    header_len: u64,
}

impl Header {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields.iter().find(|(k, _)| k.eq_ignore_ascii_case(key)).map(|(_, v)| v.as_str())
    }

    fn flag(&self, key: &str) -> bool {
        self.get(key).is_some_and(|v| v.eq_ignore_ascii_case("true"))
    }
}

/// Reads `Key = Value` lines up to and including `ElementDataFile`.
fn read_header(path: &Path, reader: &mut impl BufRead) -> Result<Header, LoadError> {
    let mut fields = Vec::new();
    let mut header_len = 0u64;
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = reader
            .take(MAX_HEADER_BYTES.saturating_sub(header_len))
            .read_until(b'\n', &mut line)
            .map_err(|e| LoadError::io(path, e))?;
        if n == 0 {
            return Err(LoadError::invalid(path, "MetaImage header ends without an ElementDataFile line"));
        }
        header_len += n as u64;
        let text = String::from_utf8_lossy(&line);
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        let Some((k, v)) = text.split_once('=') else {
            return Err(LoadError::invalid(path, format!("malformed MetaImage header line '{text}'")));
        };
        let key = k.trim().to_string();
        let done = key.eq_ignore_ascii_case("ElementDataFile");
        fields.push((key, v.trim().to_string()));
        if done {
            return Ok(Header { fields, header_len });
        }
    }
}

fn numbers(path: &Path, h: &Header, key: &str, count: usize) -> Result<Option<Vec<f64>>, LoadError> {
    let Some(v) = h.get(key) else { return Ok(None) };
    let values: Vec<f64> = v
        .split_whitespace()
        .map(|s| {
            s.parse::<f64>().map_err(|_| LoadError::invalid(path, format!("MetaImage {key}: '{s}' is not a number")))
        })
        .collect::<Result<_, _>>()?;
    if values.len() != count {
        return Err(LoadError::invalid(path, format!("MetaImage {key} has {} values, expected {count}", values.len())));
    }
    Ok(Some(values))
}

fn sample_type(path: &Path, name: &str) -> Result<SampleType, LoadError> {
    let t = match name {
        "MET_UCHAR" => VoxelType::U8,
        "MET_CHAR" => VoxelType::I8,
        "MET_USHORT" => VoxelType::U16,
        "MET_SHORT" => VoxelType::I16,
        "MET_UINT" | "MET_ULONG" => VoxelType::U32,
        "MET_INT" | "MET_LONG" => VoxelType::I32,
        "MET_FLOAT" => VoxelType::F32,
        "MET_DOUBLE" => return Ok(SampleType::F64),
        other => {
            return Err(LoadError::invalid(path, format!("MetaImage ElementType '{other}' is not supported")));
        }
    };
    Ok(SampleType::Stored(t))
}

fn element_type_name(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "MET_UCHAR",
        VoxelType::I8 => "MET_CHAR",
        VoxelType::U16 => "MET_USHORT",
        VoxelType::I16 => "MET_SHORT",
        VoxelType::U32 => "MET_UINT",
        VoxelType::I32 => "MET_INT",
        VoxelType::F32 => "MET_FLOAT",
    }
}

pub fn load(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    let file = crate::io::open_source(path)?;
    let mut reader = BufReader::new(file);
    let h = read_header(path, &mut reader)?;
    let mut warnings = Vec::new();

    let ndims = h
        .get("NDims")
        .and_then(|v| v.parse::<usize>().ok())
        .ok_or_else(|| LoadError::invalid(path, "MetaImage header has no valid NDims"))?;
    if !(2..=4).contains(&ndims) {
        return Err(LoadError::invalid(
            path,
            format!("MetaImage NDims {ndims} is not supported (2, 3, or 4 with time last)"),
        ));
    }
    let size = numbers(path, &h, "DimSize", ndims)?
        .ok_or_else(|| LoadError::invalid(path, "MetaImage header has no DimSize"))?;
    let dims = limits::whole_dims(path, &size[..ndims.min(3)], "MetaImage DimSize")?;
    // The fourth axis is time: one volume per time point.
    let frames = match size.get(3) {
        Some(&n) if n >= 1.0 && n.fract() == 0.0 && n <= u32::MAX as f64 => n as usize,
        Some(n) => return Err(LoadError::invalid(path, format!("MetaImage DimSize gives {n} time points"))),
        None => 1,
    };
    let t = limits::time_point(path, options.time_point, frames, "file")?;
    if let Some(c) = h.get("ElementNumberOfChannels")
        && c.trim() != "1"
    {
        return Err(LoadError::invalid(path, format!("MetaImage with {c} channels per voxel is not supported")));
    }
    let sample = sample_type(
        path,
        h.get("ElementType").ok_or_else(|| LoadError::invalid(path, "MetaImage header has no ElementType"))?,
    )?;
    let (dims, count) = limits::check_dims(path, dims, sample.storage(), options)?;
    let msb = h.flag("BinaryDataByteOrderMSB") || h.flag("ElementByteOrderMSB");
    let endian = if msb { Endian::Big } else { Endian::Little };
    let world_from_index = geometry(path, &h, ndims)?;

    let layout = Layout { sample_type: sample, dims, endian, options };
    let voxels = read_time_point(path, reader, &h, layout, count, (t, frames))?;
    warnings.extend(sample.conversion_warning());

    let mut volume =
        Volume::new(dims, voxels, world_from_index).map_err(|e| LoadError::invalid(path, e.to_string()))?;
    if let Some(m) = h.get("Modality") {
        let modality = match m {
            "MET_MOD_CT" => Modality::Ct,
            "MET_MOD_MR" => Modality::Mr,
            "MET_MOD_US" => Modality::Us,
            _ => Modality::Other,
        };
        volume = volume.with_modality(modality);
        if modality == Modality::Ct {
            volume = volume.with_unit(ValueUnit::Hounsfield);
        }
    }
    for w in warnings {
        volume.push_warning(w);
    }
    if ndims == 4 {
        let step = numbers(path, &h, "ElementSpacing", 4)?.map(|s| s[3]).filter(|s| s.is_finite() && *s > 0.0);
        // ITK writes the time axis's spacing in its own unit; seconds is its convention.
        let times_s = step.filter(|_| frames > 1).map(|d| (0..frames).map(|i| i as f64 * d).collect());
        volume = volume.with_time(TimePoint { index: t, count: frames, times_s });
    }
    Ok(volume)
}

/// Time point `t` of `frames` (the whole data of a 3D file), from the data
/// after the header, one separate file, or a file per slice.
fn read_time_point(
    path: &Path,
    reader: BufReader<std::fs::File>,
    h: &Header,
    layout: Layout,
    count: usize,
    time: (usize, usize),
) -> Result<VoxelData, LoadError> {
    let ((t, frames), options) = (time, layout.options);
    let compressed = h.flag("CompressedData");
    let data_spec = h.get("ElementDataFile").unwrap_or("LOCAL");
    Ok(if data_spec.eq_ignore_ascii_case("LOCAL") {
        read_payload(path, reader, h, layout, compressed, time)?
    } else {
        let files = data_files(path, data_spec)?;
        if files.len() == 1 {
            let file = crate::io::open_source(&files[0])?;
            let mut r = BufReader::new(file);
            r.seek(SeekFrom::Start(0)).map_err(|e| LoadError::io(&files[0], e))?;
            let h0 = Header { fields: h.fields.clone(), header_len: 0 };
            read_payload(&files[0], r, &h0, layout, compressed, time)?
        } else {
            // The files of every time point in order: this one's share of them.
            if !files.len().is_multiple_of(frames) {
                return Err(LoadError::invalid(
                    path,
                    format!("{} MetaImage data files cannot share {frames} time points", files.len()),
                ));
            }
            let per_time_point = files.len() / frames;
            let own = &files[t * per_time_point..(t + 1) * per_time_point];
            if let [one] = own {
                // A file per time point: raw or zlib, as a single data file.
                let r = BufReader::new(crate::io::open_source(one)?);
                let h0 = Header { fields: h.fields.clone(), header_len: 0 };
                return read_payload(one, r, &h0, layout, compressed, (0, 1));
            }
            read_slices(path, own, layout, count, compressed, options)?
        }
    })
}

fn geometry(path: &Path, h: &Header, ndims: usize) -> Result<DAffine3, LoadError> {
    let spacing = numbers(path, h, "ElementSpacing", ndims)?
        .or(numbers(path, h, "ElementSize", ndims)?)
        .unwrap_or(vec![1.0; ndims]);
    if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(LoadError::invalid(path, format!("MetaImage ElementSpacing {spacing:?} must be positive")));
    }
    let matrix = ["TransformMatrix", "Rotation", "Orientation"]
        .iter()
        .find_map(|k| numbers(path, h, k, ndims * ndims).transpose())
        .transpose()?;
    let offset =
        ["Offset", "Position", "Origin"].iter().find_map(|k| numbers(path, h, k, ndims).transpose()).transpose()?;
    let mut axes = [DVec3::X, DVec3::Y, DVec3::Z];
    // A 4D header's matrix and offset include the time axis: the spatial
    // 3 × 3 block and the first three components are the geometry.
    let spatial = ndims.min(3);
    if let Some(m) = matrix {
        for (i, axis) in axes.iter_mut().enumerate().take(spatial) {
            let mut v = DVec3::ZERO;
            for j in 0..spatial {
                v[j] = m[i * ndims + j];
            }
            *axis = v;
        }
    }
    for (axis, s) in axes.iter_mut().zip(&spacing) {
        *axis *= *s;
    }
    let mut origin = DVec3::ZERO;
    if let Some(o) = offset {
        for (i, v) in o.iter().enumerate().take(spatial) {
            origin[i] = *v;
        }
    }
    Ok(DAffine3::from_mat3_translation(DMat3::from_cols(axes[0], axes[1], axes[2]), origin))
}

/// The data after a header (or a whole separate file), raw or zlib: time
/// point `t` of `frames` (the whole data of a 3D file).
fn read_payload(
    path: &Path,
    mut reader: BufReader<std::fs::File>,
    h: &Header,
    layout: Layout,
    compressed: bool,
    (t, frames): (usize, usize),
) -> Result<VoxelData, LoadError> {
    let header_size: i64 = h.get("HeaderSize").and_then(|v| v.parse().ok()).unwrap_or(0);
    let count = layout.dims.iter().product::<usize>();
    let bytes = (count * layout.sample_type.size_bytes()) as u64;
    let (before, last) = (t as u64 * bytes, t + 1 == frames);
    let short = |actual: u64| LoadError::DataLength {
        path: path.to_path_buf(),
        dims: layout.dims,
        sample_type: layout.sample_type.name().into(),
        expected: bytes.saturating_mul(frames as u64),
        actual,
    };
    if compressed {
        let skip = header_size.max(0) as u64;
        reader.seek(SeekFrom::Start(h.header_len + skip)).map_err(|e| LoadError::io(path, e))?;
        let mut z = flate2::bufread::ZlibDecoder::new(reader);
        // The time points before `t`, stepped over (a zlib stream cannot seek).
        let stepped = std::io::copy(&mut (&mut z).take(before), &mut std::io::sink())
            .map_err(|e| LoadError::invalid(path, format!("corrupt zlib data: {e}")))?;
        if stepped < before {
            return Err(short(stepped));
        }
        return read_voxels(path, &mut z, layout, last);
    }
    let len = reader.get_ref().metadata().map_err(|e| LoadError::io(path, e))?.len();
    let all = bytes.checked_mul(frames as u64).ok_or_else(|| {
        LoadError::invalid(path, format!("MetaImage DimSize: {frames} time points of {bytes} bytes overflow"))
    })?;
    // HeaderSize = -1: the data are the last bytes of the file.
    let start = if header_size == -1 { len.saturating_sub(all) } else { h.header_len + header_size.max(0) as u64 };
    if len.saturating_sub(start) != all {
        return Err(short(len.saturating_sub(start)));
    }
    reader.seek(SeekFrom::Start(start + before)).map_err(|e| LoadError::io(path, e))?;
    read_voxels(path, &mut reader, layout, last)
}

/// `ElementDataFile` as a file name or a `%d` pattern with `min max step`.
fn data_files(path: &Path, spec: &str) -> Result<Vec<PathBuf>, LoadError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let parts: Vec<&str> = spec.split_whitespace().collect();
    if parts.len() >= 3 && parts[0].contains('%') {
        let n = |s: &str| {
            s.parse::<i64>()
                .map_err(|_| LoadError::invalid(path, format!("MetaImage ElementDataFile: '{s}' is not an integer")))
        };
        let (min, max) = (n(parts[1])?, n(parts[2])?);
        let step = if parts.len() > 3 { n(parts[3])? } else { 1 };
        let names = super::pattern::numbered_names(parts[0], min, max, step)
            .map_err(|why| LoadError::invalid(path, format!("MetaImage ElementDataFile: {why}")))?;
        return Ok(names.into_iter().map(|name| dir.join(name)).collect());
    }
    if spec.eq_ignore_ascii_case("LIST") {
        return Err(LoadError::invalid(path, "MetaImage ElementDataFile LIST is not supported; use a %d pattern"));
    }
    Ok(vec![dir.join(spec)])
}

fn read_slices(
    path: &Path,
    files: &[PathBuf],
    layout: Layout,
    count: usize,
    compressed: bool,
    options: &LoadOptions,
) -> Result<VoxelData, LoadError> {
    if compressed || !count.is_multiple_of(files.len()) {
        return Err(LoadError::invalid(
            path,
            format!("{} MetaImage data files cannot share {count} voxels", files.len()),
        ));
    }
    let per_file = count / files.len();
    let mut data = VoxelData::zeroed(layout.sample_type.storage(), count);
    for (n, f) in files.iter().enumerate() {
        options.check_cancelled(f)?;
        let file = crate::io::open_source(f)?;
        read_part(f, &mut BufReader::new(file), &mut data, n * per_file, per_file, layout, true)?;
        options.report("reading MetaImage data files", n as u64 + 1, files.len() as u64);
    }
    Ok(data)
}

/// ITK's three-letter orientation code: for each index axis, the patient
/// side it starts from (an axis pointing to the left, +x, starts at R).
pub fn anatomical_orientation(direction: DMat3) -> String {
    [direction.x_axis, direction.y_axis, direction.z_axis]
        .iter()
        .map(|axis| {
            let a = axis.abs();
            let (i, positive) = if a.x >= a.y && a.x >= a.z {
                (0, axis.x > 0.0)
            } else if a.y >= a.z {
                (1, axis.y > 0.0)
            } else {
                (2, axis.z > 0.0)
            };
            match (i, positive) {
                (0, true) => 'R',
                (0, false) => 'L',
                (1, true) => 'A',
                (1, false) => 'P',
                (_, true) => 'I',
                (_, false) => 'S',
            }
        })
        .collect()
}

/// Writes a single-file `.mha`, zlib-compressed.
pub fn write(volume: &Volume, voxels: &VoxelData, out: &mut impl Write) -> std::io::Result<()> {
    write_time_points(volume, &[voxels], None, out)
}

/// [`write()`] for one volume per time point on `volume`'s geometry:
/// NDims 4 with time last, `step_s` seconds apart (1 when not given; 3D
/// for one time point).
pub fn write_time_points(
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let d = volume.dims();
    let s = volume.spacing_mm();
    let dir = volume.direction();
    let o = volume.origin_mm();
    let mut compressed = Vec::new();
    {
        let mut z = flate2::write::ZlibEncoder::new(&mut compressed, flate2::Compression::fast());
        for voxels in frames {
            z.write_all(voxels.as_bytes())?;
        }
        z.finish()?;
    }
    let axes = [dir.x_axis, dir.y_axis, dir.z_axis];
    let four = frames.len() > 1;
    // A 4D matrix holds the spatial one and the time axis's own direction.
    let matrix: Vec<String> = match four {
        false => axes.iter().flat_map(|a| a.to_array()).map(|v| v.to_string()).collect(),
        true => {
            axes.iter().flat_map(|a| [a.x, a.y, a.z, 0.0]).chain([0.0, 0.0, 0.0, 1.0]).map(|v| v.to_string()).collect()
        }
    };
    let (ndims, time_origin, time_spacing, time_size) = match four {
        true => ("4", " 0".to_string(), format!(" {}", step_s.unwrap_or(1.0)), format!(" {}", frames.len())),
        false => ("3", String::new(), String::new(), String::new()),
    };
    writeln!(out, "ObjectType = Image")?;
    writeln!(out, "NDims = {ndims}")?;
    writeln!(out, "BinaryData = True")?;
    writeln!(out, "BinaryDataByteOrderMSB = {}", if Endian::NATIVE == Endian::Big { "True" } else { "False" })?;
    writeln!(out, "CompressedData = True")?;
    writeln!(out, "CompressedDataSize = {}", compressed.len())?;
    writeln!(out, "TransformMatrix = {}", matrix.join(" "))?;
    writeln!(out, "Offset = {} {} {}{time_origin}", o.x, o.y, o.z)?;
    if !four {
        writeln!(out, "CenterOfRotation = 0 0 0")?;
        writeln!(out, "AnatomicalOrientation = {}", anatomical_orientation(dir))?;
    }
    writeln!(out, "ElementSpacing = {} {} {}{time_spacing}", s.x, s.y, s.z)?;
    writeln!(out, "DimSize = {} {} {}{time_size}", d[0], d[1], d[2])?;
    match volume.modality() {
        Modality::Ct => writeln!(out, "Modality = MET_MOD_CT")?,
        Modality::Mr => writeln!(out, "Modality = MET_MOD_MR")?,
        Modality::Us => writeln!(out, "Modality = MET_MOD_US")?,
        Modality::RtDose | Modality::Other => {}
    }
    writeln!(out, "ElementType = {}", element_type_name(frames[0].voxel_type()))?;
    writeln!(out, "ElementDataFile = LOCAL")?;
    out.write_all(&compressed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_codes_follow_itk() {
        assert_eq!(anatomical_orientation(DMat3::IDENTITY), "RAI");
        let flipped = DMat3::from_cols(-DVec3::X, -DVec3::Y, DVec3::Z);
        assert_eq!(anatomical_orientation(flipped), "LPI");
    }

    #[test]
    fn uncompressed_with_transform_and_separate_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("d.raw"), [1u8, 0, 2, 0, 3, 0, 4, 0]).unwrap();
        let mhd = dir.path().join("v.mhd");
        std::fs::write(
            &mhd,
            "ObjectType = Image\nNDims = 3\nDimSize = 2 2 1\nElementType = MET_USHORT\n\
             TransformMatrix = 0 1 0 -1 0 0 0 0 1\nOffset = 5 6 7\nElementSpacing = 0.5 2 3\n\
             ElementDataFile = d.raw\n",
        )
        .unwrap();
        let v = load(&mhd, &LoadOptions::default()).unwrap();
        assert_eq!(v.voxels(), &VoxelData::U16(vec![1, 2, 3, 4]));
        let m = v.world_from_index().matrix3;
        assert_eq!(m.x_axis, DVec3::new(0.0, 0.5, 0.0));
        assert_eq!(m.y_axis, DVec3::new(-2.0, 0.0, 0.0));
        assert_eq!(v.origin_mm(), DVec3::new(5.0, 6.0, 7.0));
    }

    #[test]
    fn write_then_read_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mha");
        let voxels = VoxelData::F32((0..24).map(|v| v as f32 * 0.25).collect());
        let v = Volume::axis_aligned([4, 3, 2], voxels, DVec3::new(0.3, 0.4, 1.5), DVec3::new(-1.0, 2.0, -3.0))
            .unwrap()
            .with_modality(Modality::Us);
        let mut f = std::fs::File::create(&path).unwrap();
        write(&v, v.voxels(), &mut f).unwrap();
        drop(f);
        let back = load(&path, &LoadOptions::default()).unwrap();
        assert_eq!(back.voxels(), v.voxels());
        assert!((back.spacing_mm() - v.spacing_mm()).length() < 1e-12);
        assert_eq!(back.origin_mm(), v.origin_mm());
        assert_eq!(back.modality(), Modality::Us);
    }

    #[test]
    fn truncated_compressed_data_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mha");
        let v = Volume::axis_aligned(
            [16, 16, 16],
            VoxelData::U8((0..4096).map(|i| (i * 7 % 251) as u8).collect()),
            DVec3::ONE,
            DVec3::ZERO,
        )
        .unwrap();
        let mut bytes = Vec::new();
        write(&v, v.voxels(), &mut bytes).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
        let e = load(&path, &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("r.mha"), "{e}");
    }
}
