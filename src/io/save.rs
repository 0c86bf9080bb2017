//! Writing volumes: NRRD, MetaImage, NIfTI, a DICOM series, one
//! enhanced multi-frame DICOM image or an OME-Zarr store, always through a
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
    /// NIfTI-1, one file (`.nii`, or gzip-compressed `.nii.gz`).
    Nifti,
    /// A folder of single-frame DICOM files, one per slice.
    Dicom,
    /// One enhanced multi-frame DICOM file (`.dcm`) holding every slice.
    DicomMultiframe,
    /// An OME-Zarr 0.5 store (a `.zarr` / `.ome.zarr` folder) with a pyramid.
    OmeZarr,
}

impl SaveFormat {
    /// From the output path: `.nrrd`, `.mha`, `.nii`, `.nii.gz`, `.dcm`,
    /// `.zarr` (`.ome.zarr`); anything else is `None`.
    pub fn from_path(path: &Path) -> Option<SaveFormat> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
        match ext.as_str() {
            "nrrd" => Some(SaveFormat::Nrrd),
            "mha" => Some(SaveFormat::MetaImage),
            "nii" => Some(SaveFormat::Nifti),
            "gz" if name.ends_with(".nii.gz") => Some(SaveFormat::Nifti),
            "dcm" => Some(SaveFormat::DicomMultiframe),
            "zarr" => Some(SaveFormat::OmeZarr),
            _ => None,
        }
    }
}

/// Saves `volume` to `path`. Files hold physical values (HU for CT), so
/// other tools read them right without knowing the rescale.
pub fn save(volume: &Volume, path: &Path, format: SaveFormat, overwrite: bool) -> Result<Vec<PathBuf>, SaveError> {
    if matches!(format, SaveFormat::Dicom | SaveFormat::DicomMultiframe | SaveFormat::OmeZarr) {
        return save_time_points(std::slice::from_ref(volume), None, path, format, overwrite);
    }
    let physical = physical_voxels(volume);
    let voxels = physical.as_ref().unwrap_or(volume.voxels());
    write_atomically(path, overwrite, |out| match format {
        SaveFormat::Nrrd => super::nrrd::write(volume, voxels, out),
        SaveFormat::MetaImage => super::metaimage::write(volume, voxels, out),
        SaveFormat::Nifti => write_nifti(path, volume, &[voxels], None, out),
        SaveFormat::Dicom | SaveFormat::DicomMultiframe | SaveFormat::OmeZarr => unreachable!("handled above"),
    })?;
    Ok(vec![path.to_path_buf()])
}

/// Saves one volume per time point (each on the first's geometry) as a 4D
/// NRRD, MetaImage or NIfTI, a DICOM series repeating its positions, an
/// enhanced multi-frame DICOM image or an OME-Zarr store with a `t` axis,
/// `step_s` seconds apart where given.
pub fn save_time_points(
    volumes: &[Volume],
    step_s: Option<f64>,
    path: &Path,
    format: SaveFormat,
    overwrite: bool,
) -> Result<Vec<PathBuf>, SaveError> {
    let first = volumes.first().ok_or_else(|| SaveError::io(path, std::io::Error::other("no time points to write")))?;
    if volumes.iter().any(|v| v.dims() != first.dims() || v.world_from_index() != first.world_from_index()) {
        return Err(SaveError::io(path, std::io::Error::other("the time points do not share one geometry")));
    }
    match format {
        SaveFormat::Dicom => {
            return super::dicom::write_time_points(volumes, step_s, path, &Default::default(), overwrite);
        }
        SaveFormat::DicomMultiframe => {
            return super::dicom::write_enhanced(volumes, step_s, path, &Default::default(), overwrite);
        }
        _ => {}
    }
    let physical: Vec<Option<VoxelData>> = volumes.iter().map(physical_voxels).collect();
    let frames: Vec<&VoxelData> =
        volumes.iter().zip(&physical).map(|(v, p)| p.as_ref().unwrap_or(v.voxels())).collect();
    if frames.iter().any(|f| f.voxel_type() != frames[0].voxel_type()) {
        return Err(SaveError::io(path, std::io::Error::other("the time points do not share one voxel type")));
    }
    if format == SaveFormat::OmeZarr {
        return super::omezarr::write(first, &frames, step_s, path, overwrite);
    }
    write_atomically(path, overwrite, |out| match format {
        SaveFormat::Nrrd => super::nrrd::write_time_points(first, &frames, step_s, out),
        SaveFormat::MetaImage => super::metaimage::write_time_points(first, &frames, step_s, out),
        SaveFormat::Nifti => write_nifti(path, first, &frames, step_s, out),
        SaveFormat::Dicom | SaveFormat::DicomMultiframe | SaveFormat::OmeZarr => unreachable!("handled above"),
    })?;
    Ok(vec![path.to_path_buf()])
}

/// NIfTI, gzip-compressed when `path` ends in `.gz`.
fn write_nifti(
    path: &Path,
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    out: &mut impl std::io::Write,
) -> std::io::Result<()> {
    if !path.to_string_lossy().to_ascii_lowercase().ends_with(".gz") {
        return super::nifti::write_time_points(volume, frames, step_s, out);
    }
    let mut gz = flate2::write::GzEncoder::new(out, flate2::Compression::fast());
    super::nifti::write_time_points(volume, frames, step_s, &mut gz)?;
    gz.finish().map(|_| ())
}

/// Writes to a fresh hidden file beside `path` and moves it into place, so a
/// crash or a full disk leaves no half-written file under the final name.
/// Without `overwrite` the move is a hard link, which fails if `path` has
/// appeared meanwhile (no check-then-replace race); filesystems without hard
/// links get a rename after a last check.
pub fn write_atomically(
    path: &Path,
    overwrite: bool,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), SaveError> {
    let exists = || SaveError::Exists { path: path.to_path_buf() };
    if !overwrite && path.exists() {
        return Err(exists());
    }
    let (partial, file) = partial_file(path).map_err(|e| SaveError::io(path, e))?;
    let written = (|| {
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()
    })();
    let placed = written.map_err(|e| SaveError::io(path, e)).and_then(|()| {
        if overwrite {
            return std::fs::rename(&partial, path).map_err(|e| SaveError::io(path, e));
        }
        match std::fs::hard_link(&partial, path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Err(exists()),
            Err(_) if path.exists() => Err(exists()),
            Err(_) => std::fs::rename(&partial, path).map_err(|e| SaveError::io(path, e)),
        }
    });
    let _ = std::fs::remove_file(&partial);
    placed
}

/// A new temporary file beside `path`.
fn partial_file(path: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    partial(path, |p| std::fs::OpenOptions::new().write(true).create_new(true).open(p))
}

/// `.<name>.<pid>-<n>.partial` in `path`'s folder, made by `create` (a file
/// or a folder), which fails with `AlreadyExists` for one that exists,
/// whoever made it: the next name is tried.
pub(crate) fn partial<T>(path: &Path, create: impl Fn(&Path) -> std::io::Result<T>) -> std::io::Result<(PathBuf, T)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    loop {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let partial = path.with_file_name(format!(".{name}.{}-{n}.partial", std::process::id()));
        match create(&partial) {
            Ok(made) => return Ok((partial, made)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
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
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, ["v.nrrd"], "no temporary file is left behind");
    }

    #[test]
    fn a_users_file_named_like_a_temporary_one_is_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.png");
        let theirs = dir.path().join("out.png.partial");
        std::fs::write(&theirs, b"theirs").unwrap();
        write_atomically(&path, false, |out| std::io::Write::write_all(out, b"ours")).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"ours");
        assert_eq!(std::fs::read(&theirs).unwrap(), b"theirs");
        // A write that fails leaves neither a final nor a temporary file.
        let failed = dir.path().join("failed.png");
        let e = write_atomically(&failed, false, |_| Err(std::io::Error::other("disk full"))).unwrap_err();
        assert!(e.to_string().contains("failed.png") && e.to_string().contains("disk full"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }
}
