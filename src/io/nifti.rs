//! NIfTI-1 (`.nii`, `.nii.gz`, and `.hdr`/`.img` pairs), either byte order;
//! written as one `.nii` (3D, or 4D with `dim[4]` time points), the sform in
//! RAS, penumbra's modality noted in `descrip`.
//!
//! NIfTI world space is RAS+; penumbra's is LPS, so the x and y rows of the
//! affine are negated. The affine is the sform when `sform_code > 0`, else the
//! qform (quaternion) when `qform_code > 0`, else the pixdim scaling
//! ("method 1" of the NIfTI-1 header notes), with a warning.

use super::samples::{Endian, Layout, SampleType, read_fully, read_voxels};
use super::{LoadError, LoadOptions, limits};
use crate::volume::{Rescale, Volume, VoxelType};
use crate::volume::{TimePoint, Warning};
use glam::{DAffine3, DMat3, DQuat, DVec3};
use std::io::{BufReader, Read};
use std::path::Path;

const HEADER_BYTES: usize = 348;

/// The NIfTI-1 header fields penumbra uses, decoded in the file's byte order.
#[derive(Debug)]
struct Header {
    endian: Endian,
    dim: [i16; 8],
    datatype: i16,
    pixdim: [f32; 8],
    vox_offset: f32,
    scl_slope: f32,
    scl_inter: f32,
    xyzt_units: u8,
    qform_code: i16,
    sform_code: i16,
    quatern: [f32; 3],
    qoffset: [f32; 3],
    srow: [[f32; 4]; 3],
    single_file: bool,
    /// The free-text description (`descrip`), where penumbra notes the modality.
    descrip: String,
}

fn parse_header(path: &Path, b: &[u8; HEADER_BYTES]) -> Result<Header, LoadError> {
    let endian =
        match (i32::from_le_bytes(b[0..4].try_into().unwrap()), i32::from_be_bytes(b[0..4].try_into().unwrap())) {
            (348, _) => Endian::Little,
            (_, 348) => Endian::Big,
            _ => return Err(LoadError::invalid(path, "not a NIfTI-1 file (sizeof_hdr is not 348)")),
        };
    let magic = &b[344..348];
    let single_file = match magic {
        b"n+1\0" => true,
        b"ni1\0" => false,
        _ => {
            return Err(LoadError::invalid(
                path,
                "not a NIfTI-1 file (no n+1 / ni1 magic; ANALYZE 7.5 is not supported)",
            ));
        }
    };
    let i16_at = |o: usize| {
        let v = [b[o], b[o + 1]];
        if endian == Endian::Little { i16::from_le_bytes(v) } else { i16::from_be_bytes(v) }
    };
    let f32_at = |o: usize| {
        let v: [u8; 4] = b[o..o + 4].try_into().unwrap();
        if endian == Endian::Little { f32::from_le_bytes(v) } else { f32::from_be_bytes(v) }
    };
    Ok(Header {
        endian,
        dim: std::array::from_fn(|i| i16_at(40 + 2 * i)),
        datatype: i16_at(70),
        pixdim: std::array::from_fn(|i| f32_at(76 + 4 * i)),
        vox_offset: f32_at(108),
        scl_slope: f32_at(112),
        scl_inter: f32_at(116),
        xyzt_units: b[123],
        qform_code: i16_at(252),
        sform_code: i16_at(254),
        quatern: [f32_at(256), f32_at(260), f32_at(264)],
        qoffset: [f32_at(268), f32_at(272), f32_at(276)],
        srow: std::array::from_fn(|r| std::array::from_fn(|c| f32_at(280 + 16 * r + 4 * c))),
        single_file,
        descrip: String::from_utf8_lossy(&b[148..228]).trim_end_matches('\0').to_string(),
    })
}

fn sample_type(path: &Path, datatype: i16) -> Result<SampleType, LoadError> {
    let t = match datatype {
        2 => VoxelType::U8,
        4 => VoxelType::I16,
        8 => VoxelType::I32,
        16 => VoxelType::F32,
        64 => return Ok(SampleType::F64),
        256 => VoxelType::I8,
        512 => VoxelType::U16,
        768 => VoxelType::U32,
        other => {
            return Err(LoadError::invalid(
                path,
                format!("NIfTI datatype {other} is not supported (complex, RGB and 64-bit integers are not)"),
            ));
        }
    };
    Ok(SampleType::Stored(t))
}

/// Millimetres per spatial unit of `xyzt_units`.
fn unit_mm(xyzt_units: u8) -> f64 {
    match xyzt_units & 0x07 {
        1 => 1000.0, // metre
        3 => 0.001,  // micron
        _ => 1.0,    // mm, or unknown (mm by the NIfTI convention)
    }
}

/// World-from-index in LPS mm.
fn affine(h: &Header, warnings: &mut Vec<Warning>) -> DAffine3 {
    let to_mm = unit_mm(h.xyzt_units);
    let ras = if h.sform_code > 0 {
        let r = h.srow.map(|row| row.map(|v| v as f64));
        DAffine3::from_mat3_translation(
            DMat3::from_cols(
                DVec3::new(r[0][0], r[1][0], r[2][0]),
                DVec3::new(r[0][1], r[1][1], r[2][1]),
                DVec3::new(r[0][2], r[1][2], r[2][2]),
            ),
            DVec3::new(r[0][3], r[1][3], r[2][3]),
        )
    } else {
        let pix = DVec3::new(h.pixdim[1] as f64, h.pixdim[2] as f64, h.pixdim[3] as f64).abs();
        let pix = DVec3::select(pix.cmpgt(DVec3::ZERO), pix, DVec3::ONE);
        if h.qform_code > 0 {
            let [b, c, d] = h.quatern.map(|v| v as f64);
            let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
            let rotation = DMat3::from_quat(DQuat::from_xyzw(b, c, d, a).normalize());
            let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
            let scale = DMat3::from_diagonal(DVec3::new(pix.x, pix.y, pix.z * qfac));
            DAffine3::from_mat3_translation(rotation * scale, DVec3::from_array(h.qoffset.map(|v| v as f64)))
        } else {
            warnings.push(Warning::NoTransform);
            DAffine3::from_mat3(DMat3::from_diagonal(pix))
        }
    };
    let lps_from_ras = DAffine3::from_mat3(DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)));
    DAffine3::from_mat3(DMat3::from_diagonal(DVec3::splat(to_mm))) * lps_from_ras * ras
}

/// Opens a file, transparently gunzipping `.gz`.
fn open(path: &Path) -> Result<Box<dyn Read>, LoadError> {
    let file = crate::io::open_source(path)?;
    let reader = BufReader::new(file);
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz")) {
        Ok(Box::new(flate2::bufread::MultiGzDecoder::new(reader)))
    } else {
        Ok(Box::new(reader))
    }
}

pub fn load(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    let mut reader = open(path)?;
    let mut bytes = [0u8; HEADER_BYTES];
    let n = read_fully(&mut reader, &mut bytes)
        .map_err(|e| LoadError::invalid(path, format!("cannot read the NIfTI header: {e}")))?;
    if n < HEADER_BYTES {
        return Err(LoadError::invalid(path, format!("file ends after {n} bytes, inside the 348-byte NIfTI header")));
    }
    let h = parse_header(path, &bytes)?;
    let mut warnings = Vec::new();

    let ndim = h.dim[0];
    if !(1..=7).contains(&ndim) {
        return Err(LoadError::invalid(path, format!("NIfTI dim[0] = {ndim} is not in 1..7")));
    }
    let extent = |i: usize| if (i as i16) <= ndim { h.dim[i] } else { 1 };
    if (1..=7).any(|i| extent(i) < 1) {
        return Err(LoadError::invalid(
            path,
            format!("NIfTI dims {:?} contain a zero or negative size", &h.dim[1..=ndim as usize]),
        ));
    }
    // dim[4] is time (NIfTI-1); dims 5–7 hold more values per voxel.
    let frames = extent(4) as u64;
    let extra: u64 = (5..=7).map(|i| extent(i) as u64).product();
    if extra > 1 {
        warnings.push(Warning::ExtraVolumes { count: extra, dims: h.dim[1..=ndim as usize].to_vec() });
    }
    let dims = [extent(1) as u64, extent(2) as u64, extent(3) as u64];
    let sample = sample_type(path, h.datatype)?;
    let (dims, _) = limits::check_dims(path, dims, sample.storage(), options)?;
    let layout = Layout { sample_type: sample, dims, endian: h.endian, options };
    let t = limits::time_point(path, options.time_point, frames as usize, "file")? as u64;
    // The time points before `t`, stepped over (a .gz stream cannot seek).
    let before = t * dims.iter().product::<usize>() as u64 * sample.size_bytes() as u64;
    let last = t + 1 == frames && extra == 1;

    let voxels = if h.single_file {
        if !(h.vox_offset >= HEADER_BYTES as f32 && h.vox_offset < (1u64 << 32) as f32) {
            return Err(LoadError::invalid(path, format!("NIfTI vox_offset {} is not usable", h.vox_offset)));
        }
        let skip = h.vox_offset as u64 - HEADER_BYTES as u64 + before;
        step_over(path, &mut reader, skip)?;
        read_voxels(path, &mut reader, layout, last)?
    } else {
        let img = image_path(path);
        let mut data = open(&img)?;
        step_over(&img, &mut data, before)?;
        read_voxels(&img, &mut data, layout, last)?
    };
    let world_from_index = affine(&h, &mut warnings);
    warnings.extend(sample.conversion_warning());

    let mut volume =
        Volume::new(dims, voxels, world_from_index).map_err(|e| LoadError::invalid(path, e.to_string()))?;
    let slope = h.scl_slope as f64;
    if slope != 0.0 && slope.is_finite() && h.scl_inter.is_finite() {
        volume = volume.with_rescale(Rescale { slope, intercept: h.scl_inter as f64 });
    }
    // NIfTI has no modality field: penumbra writes one into `descrip`.
    if let Some(m) = h.descrip.split_whitespace().find_map(|w| w.strip_prefix("modality=")) {
        volume = volume.with_modality(crate::volume::Modality::from_dicom(m));
        if volume.modality() == crate::volume::Modality::Ct {
            volume = volume.with_unit(crate::volume::ValueUnit::Hounsfield);
        }
    }
    for w in warnings {
        volume.push_warning(w);
    }
    Ok(volume.with_time(TimePoint { index: t as usize, count: frames as usize, times_s: times_s(&h, frames) }))
}

/// Skips `bytes` of `reader`, failing (naming `path`) if it ends first.
fn step_over(path: &Path, reader: &mut impl Read, bytes: u64) -> Result<(), LoadError> {
    let skipped = std::io::copy(&mut reader.take(bytes), &mut std::io::sink()).map_err(|e| LoadError::io(path, e))?;
    if skipped < bytes {
        return Err(LoadError::invalid(path, format!("the file ends {} bytes before its data", bytes - skipped)));
    }
    Ok(())
}

/// Each time point's time from the first: `pixdim[4]` in xyzt_units' time
/// unit (s, ms or µs); `None` for one time point or an unknown step.
fn times_s(h: &Header, frames: u64) -> Option<Vec<f64>> {
    let unit = match h.xyzt_units & 0x38 {
        8 => 1.0,
        16 => 1e-3,
        24 => 1e-6,
        _ => return None,
    };
    let step = h.pixdim[4] as f64 * unit;
    (frames > 1 && step.is_finite() && step > 0.0).then(|| (0..frames).map(|i| i as f64 * step).collect())
}

/// `x.hdr` → `x.img` (`x.hdr.gz` → `x.img.gz`).
fn image_path(header: &Path) -> std::path::PathBuf {
    let name = header.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let img = if let Some(stem) = name.strip_suffix(".hdr.gz") {
        format!("{stem}.img.gz")
    } else if let Some(stem) = name.strip_suffix(".hdr") {
        format!("{stem}.img")
    } else {
        format!("{name}.img")
    };
    header.with_file_name(img)
}

/// The NIfTI-1 datatype code and bits per voxel of a voxel type.
fn datatype_of(t: crate::volume::VoxelType) -> (i16, i16) {
    use crate::volume::VoxelType;
    match t {
        VoxelType::U8 => (2, 8),
        VoxelType::I16 => (4, 16),
        VoxelType::I32 => (8, 32),
        VoxelType::F32 => (16, 32),
        VoxelType::I8 => (256, 8),
        VoxelType::U16 => (512, 16),
        VoxelType::U32 => (768, 32),
    }
}

/// Writes a single-file NIfTI-1 (`.nii`) of the voxels given (physical
/// values), one volume per time point on `volume`'s geometry (`dim[4]`,
/// `step_s` seconds apart where given; 3D for one). The geometry is the
/// sform in RAS (as NIfTI has it: LPS with x and y negated), in mm.
pub fn write_time_points(
    volume: &Volume,
    frames: &[&crate::volume::VoxelData],
    step_s: Option<f64>,
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    let d = volume.dims();
    let too_large = |n: usize| n > i16::MAX as usize;
    if d.iter().any(|&n| too_large(n)) || too_large(frames.len()) {
        return Err(std::io::Error::other(format!(
            "NIfTI-1 holds at most {} voxels per axis and time points; {:?} × {} do not fit",
            i16::MAX,
            d,
            frames.len()
        )));
    }
    let mut h = [0u8; HEADER_BYTES];
    let mut put = |at: usize, bytes: &[u8]| h[at..at + bytes.len()].copy_from_slice(bytes);
    put(0, &(HEADER_BYTES as i32).to_ne_bytes());
    let four = frames.len() > 1;
    let dims = [if four { 4 } else { 3 }, d[0] as i16, d[1] as i16, d[2] as i16, frames.len() as i16, 1, 1, 1];
    for (i, v) in dims.iter().enumerate() {
        put(40 + 2 * i, &v.to_ne_bytes());
    }
    let (datatype, bitpix) = datatype_of(frames[0].voxel_type());
    put(70, &datatype.to_ne_bytes());
    put(72, &bitpix.to_ne_bytes());
    let m = volume.world_from_index();
    let spacing = [m.matrix3.x_axis.length(), m.matrix3.y_axis.length(), m.matrix3.z_axis.length()];
    let pixdim = [1.0, spacing[0], spacing[1], spacing[2], step_s.unwrap_or(0.0), 0.0, 0.0, 0.0];
    for (i, v) in pixdim.iter().enumerate() {
        put(76 + 4 * i, &(*v as f32).to_ne_bytes());
    }
    put(108, &352f32.to_ne_bytes()); // vox_offset: the header and an empty extension flag
    put(112, &1f32.to_ne_bytes()); // scl_slope: the values are physical already
    put(123, &[2 | 8]); // xyzt_units: mm and seconds
    put(254, &1i16.to_ne_bytes()); // sform_code: scanner coordinates
    // RAS = LPS with x and y negated; srow r = row r of [matrix | origin].
    for (r, flip) in [-1.0, -1.0, 1.0].into_iter().enumerate() {
        let row = [m.matrix3.x_axis[r], m.matrix3.y_axis[r], m.matrix3.z_axis[r], m.translation[r]];
        for (c, v) in row.iter().enumerate() {
            put(280 + 16 * r + 4 * c, &((flip * v) as f32).to_ne_bytes());
        }
    }
    // NIfTI has no modality field: noted in `descrip` for penumbra to read back.
    if volume.modality() != crate::volume::Modality::Other {
        let descrip = format!("penumbra modality={}", volume.modality());
        put(148, &descrip.as_bytes()[..descrip.len().min(79)]);
    }
    put(344, b"n+1\0");
    out.write_all(&h)?;
    out.write_all(&[0; 4])?; // no extensions
    for voxels in frames {
        out.write_all(voxels.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::VoxelData;

    /// A minimal NIfTI-1 single file in the given byte order.
    fn nifti(big: bool, datatype: i16, dims: [i16; 3], data: &[u8], sform: Option<[[f32; 4]; 3]>) -> Vec<u8> {
        let mut b = vec![0u8; 352];
        let put_i32 = |b: &mut Vec<u8>, o: usize, v: i32| {
            b[o..o + 4].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
        };
        let put_i16 = |b: &mut Vec<u8>, o: usize, v: i16| {
            b[o..o + 2].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
        };
        let put_f32 = |b: &mut Vec<u8>, o: usize, v: f32| {
            b[o..o + 4].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() });
        };
        put_i32(&mut b, 0, 348);
        put_i16(&mut b, 40, 3);
        for (i, d) in dims.iter().enumerate() {
            put_i16(&mut b, 42 + 2 * i, *d);
        }
        put_i16(&mut b, 70, datatype);
        for i in 0..4 {
            put_f32(&mut b, 76 + 4 * i, 1.0);
        }
        put_f32(&mut b, 108, 352.0);
        if let Some(s) = sform {
            put_i16(&mut b, 254, 1);
            for (r, row) in s.iter().enumerate() {
                for (c, v) in row.iter().enumerate() {
                    put_f32(&mut b, 280 + 16 * r + 4 * c, *v);
                }
            }
        }
        b[344..348].copy_from_slice(b"n+1\0");
        b.extend_from_slice(data);
        b
    }

    #[test]
    fn both_byte_orders_give_the_same_volume() {
        let dir = tempfile::tempdir().unwrap();
        let values = [1i16, -2, 300, -400];
        let sform = [[-2.0, 0.0, 0.0, 32.0], [0.0, 2.0, 0.0, -40.0], [0.0, 0.0, 2.0, -16.0]];
        for big in [false, true] {
            let data: Vec<u8> =
                values.iter().flat_map(|v| if big { v.to_be_bytes() } else { v.to_le_bytes() }).collect();
            let path = dir.path().join(format!("v{big}.nii"));
            std::fs::write(&path, nifti(big, 4, [2, 2, 1], &data, Some(sform))).unwrap();
            let v = load(&path, &LoadOptions::default()).unwrap();
            assert_eq!(v.voxels(), &VoxelData::I16(values.to_vec()));
            // RAS diag(-2, 2, 2) + (32, -40, -16) is LPS diag(2, -2, 2) + (-32, 40, -16).
            assert_eq!(v.world_from_index().matrix3, DMat3::from_diagonal(DVec3::new(2.0, -2.0, 2.0)));
            assert_eq!(v.origin_mm(), DVec3::new(-32.0, 40.0, -16.0));
        }
    }

    #[test]
    fn qform_rotation_and_gzip() {
        let dir = tempfile::tempdir().unwrap();
        let mut b = nifti(false, 2, [1, 1, 1], &[42], None);
        b[252..254].copy_from_slice(&1i16.to_le_bytes());
        // 90° about z: quaternion (b, c, d) = (0, 0, sin 45°).
        b[264..268].copy_from_slice(&(std::f32::consts::FRAC_1_SQRT_2).to_le_bytes());
        let path = dir.path().join("q.nii.gz");
        let mut gz = flate2::write::GzEncoder::new(std::fs::File::create(&path).unwrap(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, &b).unwrap();
        gz.finish().unwrap();
        let v = load(&path, &LoadOptions::default()).unwrap();
        assert_eq!(v.voxels(), &VoxelData::U8(vec![42]));
        // RAS i axis → +y (anterior) → LPS −y.
        let i_axis = v.world_from_index().matrix3.x_axis;
        assert!((i_axis - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-6, "{i_axis}");
    }

    #[test]
    fn truncated_header_and_data_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.nii");
        std::fs::write(&path, &nifti(false, 4, [2, 2, 2], &[0; 16], None)[..200]).unwrap();
        let e = load(&path, &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().contains("348-byte"), "{e}");
        std::fs::write(&path, nifti(false, 4, [2, 2, 2], &[0; 10], None)).unwrap();
        let e = load(&path, &LoadOptions::default()).unwrap_err();
        assert!(matches!(e, LoadError::DataLength { expected: 16, actual: 10, .. }), "{e}");
    }
}
