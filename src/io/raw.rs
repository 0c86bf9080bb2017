//! Headerless raw volumes: the layout comes from the caller.

use super::samples::{Endian, Layout, SampleType, read_voxels};
use super::{LoadError, LoadOptions, limits};
use crate::volume::{Modality, Volume, VoxelType};
use glam::DVec3;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Layout of a headerless raw file (x fastest, then y, then z).
#[derive(Clone, Debug, PartialEq)]
pub struct RawOptions {
    pub dims: [u64; 3],
    pub voxel_type: VoxelType,
    pub spacing_mm: [f64; 3],
    pub endian: Endian,
    /// Bytes to skip before the first voxel.
    pub header_bytes: u64,
    /// Whether the file is gzip-compressed (as the `.gz` extension says by default).
    pub gzip: bool,
    pub modality: Modality,
}

impl RawOptions {
    pub fn new(dims: [u64; 3], voxel_type: VoxelType) -> RawOptions {
        RawOptions {
            dims,
            voxel_type,
            spacing_mm: [1.0; 3],
            endian: Endian::Little,
            header_bytes: 0,
            gzip: false,
            modality: Modality::Other,
        }
    }
}

pub fn load(path: &Path, raw: &RawOptions, options: &LoadOptions) -> Result<Volume, LoadError> {
    let (dims, _) = limits::check_dims(path, raw.dims, raw.voxel_type, options)?;
    if raw.spacing_mm.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(LoadError::invalid(path, format!("spacing {:?} mm must be positive", raw.spacing_mm)));
    }
    let layout = Layout { sample_type: SampleType::Stored(raw.voxel_type), dims, endian: raw.endian, options };
    let mut file = crate::io::open_source(path)?;
    let gzip = raw.gzip || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    let voxels = if gzip {
        let mut decoder = flate2::read::MultiGzDecoder::new(std::io::BufReader::new(file));
        std::io::copy(&mut (&mut decoder).take(raw.header_bytes), &mut std::io::sink())
            .map_err(|e| LoadError::io(path, e))?;
        read_voxels(path, &mut decoder, layout, true)?
    } else {
        let len = file.metadata().map_err(|e| LoadError::io(path, e))?.len();
        let expected = raw.header_bytes + (dims.iter().product::<usize>() * raw.voxel_type.size_bytes()) as u64;
        if len != expected {
            return Err(LoadError::DataLength {
                path: path.to_path_buf(),
                dims,
                sample_type: raw.voxel_type.name().to_string(),
                expected: expected - raw.header_bytes,
                actual: len.saturating_sub(raw.header_bytes),
            });
        }
        file.seek(SeekFrom::Start(raw.header_bytes)).map_err(|e| LoadError::io(path, e))?;
        read_voxels(path, &mut std::io::BufReader::new(file), layout, true)?
    };
    let spacing = DVec3::from_array(raw.spacing_mm);
    let mut volume = Volume::axis_aligned(dims, voxels, spacing, DVec3::ZERO)
        .map_err(|e| LoadError::invalid(path, e.to_string()))?
        .with_modality(raw.modality);
    volume.push_warning(crate::volume::Warning::RawOrientation);
    Ok(volume)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::VoxelData;

    #[test]
    fn loads_with_header_offset_and_big_endian() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.raw");
        let mut bytes = vec![0xAAu8; 3];
        for v in [1i16, -2, 300, 4, 5, 6, 7, 8] {
            bytes.extend(v.to_be_bytes());
        }
        std::fs::write(&path, &bytes).unwrap();
        let mut raw = RawOptions::new([2, 2, 2], VoxelType::I16);
        raw.endian = Endian::Big;
        raw.header_bytes = 3;
        raw.spacing_mm = [0.5, 0.5, 2.0];
        let v = load(&path, &raw, &LoadOptions::default()).unwrap();
        assert_eq!(v.voxels(), &VoxelData::I16(vec![1, -2, 300, 4, 5, 6, 7, 8]));
        assert_eq!(v.spacing_mm(), DVec3::new(0.5, 0.5, 2.0));
    }

    #[test]
    fn wrong_size_names_both_lengths() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.raw");
        std::fs::write(&path, [0u8; 10]).unwrap();
        let raw = RawOptions::new([2, 2, 2], VoxelType::U16);
        let e = load(&path, &raw, &LoadOptions::default()).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("v.raw") && s.contains("10 bytes") && s.contains("16 bytes"), "{s}");
    }
}
