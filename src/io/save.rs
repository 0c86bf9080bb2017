//! Writing volumes: NRRD, MetaImage or a DICOM series, always through a
//! temporary file renamed into place, never over an existing file unless asked.

use super::SaveError;
use crate::volume::{Rescale, Volume, VoxelData, VoxelType};
use rayon::prelude::*;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SaveFormat {
    Nrrd,
    MetaImage,
    /// A folder of single-frame DICOM files, one per slice.
    Dicom,
}

impl SaveFormat {
    /// From the output path: `.nrrd`, `.mha`; anything else is `None`.
    pub fn from_path(path: &Path) -> Option<SaveFormat> {
        let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
        match ext.as_str() {
            "nrrd" => Some(SaveFormat::Nrrd),
            "mha" => Some(SaveFormat::MetaImage),
            _ => None,
        }
    }
}

/// Saves `volume` to `path`. Files hold physical values (HU for CT), so
/// other tools read them right without knowing the rescale.
pub fn save(volume: &Volume, path: &Path, format: SaveFormat, overwrite: bool) -> Result<Vec<PathBuf>, SaveError> {
    if format == SaveFormat::Dicom {
        return super::dicom::write_series(volume, path, &Default::default(), overwrite);
    }
    let physical = physical_voxels(volume);
    let voxels = physical.as_ref().unwrap_or(volume.voxels());
    write_atomically(path, overwrite, |out| match format {
        SaveFormat::Nrrd => super::nrrd::write(volume, voxels, out),
        SaveFormat::MetaImage => super::metaimage::write(volume, voxels, out),
        SaveFormat::Dicom => unreachable!("handled above"),
    })?;
    Ok(vec![path.to_path_buf()])
}

/// Writes through `<path>.partial` and renames, so a crash or a full disk
/// leaves no half-written file under the final name.
pub fn write_atomically(
    path: &Path,
    overwrite: bool,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), SaveError> {
    if !overwrite && path.exists() {
        return Err(SaveError::Exists { path: path.to_path_buf() });
    }
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let result = (|| {
        let file = std::fs::File::create(&partial)?;
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        SaveError::io(path, e)
    })
}

/// The voxels mapped to physical values, in the narrowest type that holds
/// them exactly; `None` when the stored values already are physical.
pub fn physical_voxels(volume: &Volume) -> Option<VoxelData> {
    let rescale = volume.rescale();
    if rescale.is_identity() {
        return None;
    }
    let range = volume.value_range();
    let integral =
        rescale.slope.fract() == 0.0 && rescale.intercept.fract() == 0.0 && volume.voxel_type() != VoxelType::F32;
    let target = if !integral {
        VoxelType::F32
    } else if range.min >= i16::MIN as f64 && range.max <= i16::MAX as f64 {
        VoxelType::I16
    } else if range.min >= i32::MIN as f64 && range.max <= i32::MAX as f64 {
        VoxelType::I32
    } else {
        VoxelType::F32
    };
    Some(map_voxels(volume.voxels(), rescale, target))
}

fn map_voxels(data: &VoxelData, rescale: Rescale, target: VoxelType) -> VoxelData {
    use crate::volume::Voxel;
    fn convert<S: Voxel, T: Voxel>(src: &[S], rescale: Rescale) -> Vec<T> {
        src.par_iter().map(|v| T::from_f64(rescale.apply(v.to_f64()))).collect()
    }
    crate::with_voxels!(data, |s| match target {
        VoxelType::I16 => VoxelData::I16(convert(s, rescale)),
        VoxelType::I32 => VoxelData::I32(convert(s, rescale)),
        _ => VoxelData::F32(convert(s, rescale)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn ct() -> Volume {
        Volume::axis_aligned([2, 1, 1], VoxelData::U16(vec![0, 2000]), DVec3::ONE, DVec3::ZERO)
            .unwrap()
            .with_rescale(Rescale { slope: 1.0, intercept: -1024.0 })
    }

    #[test]
    fn physical_values_use_the_narrowest_exact_type() {
        assert_eq!(physical_voxels(&ct()), Some(VoxelData::I16(vec![-1024, 976])));
        let v = ct().with_rescale(Rescale { slope: 0.5, intercept: 0.0 });
        assert_eq!(physical_voxels(&v), Some(VoxelData::F32(vec![0.0, 1000.0])));
        let v = ct().with_rescale(Rescale::IDENTITY);
        assert_eq!(physical_voxels(&v), None);
    }

    #[test]
    fn never_overwrites_without_asking() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.nrrd");
        std::fs::write(&path, b"precious").unwrap();
        let e = save(&ct(), &path, SaveFormat::Nrrd, false).unwrap_err();
        assert!(matches!(e, SaveError::Exists { .. }), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), b"precious");
        save(&ct(), &path, SaveFormat::Nrrd, true).unwrap();
        assert_ne!(std::fs::read(&path).unwrap(), b"precious");
        assert!(!dir.path().join("v.nrrd.partial").exists());
    }
}
