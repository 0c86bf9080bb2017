//! Loaders: DICOM series, raw, NRRD, MetaImage, NIfTI and OME-Zarr, behind
//! one [`load`] entry (and DICOMweb series or OME-Zarr stores by URL,
//! [`dicomweb`], [`omezarr`]); writers for
//! NRRD, MetaImage, NIfTI (3D and 4D), DICOM series and OME-Zarr.
//!
//! Every loader checks the header's dims against the memory limit before it
//! allocates ([`limits`]), reads samples straight into typed storage
//! ([`samples`]) and names the file in every error ([`LoadError`]).

pub mod dicom;
pub mod dicomweb;
mod error;
mod http;
mod limits;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod omezarr;
mod pattern;
pub mod raw;
mod samples;
mod save;

pub use error::{LoadError, SaveError, SeriesSummary, error_chain, human_bytes};
pub use limits::{MAX_MEMORY_VAR, available_memory_bytes, memory_limit, parse_bytes};
pub use raw::RawOptions;
pub use samples::Endian;
pub use save::{SaveFormat, save, save_time_points, write_atomically};

use crate::volume::Volume;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Progress of a long load: `done` of `total` units (slices, bytes) of `stage`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    pub stage: &'static str,
    pub done: u64,
    pub total: u64,
}

/// Called from loader threads, possibly several at once.
pub type ProgressFn = Arc<dyn Fn(Progress) + Send + Sync>;

/// How to load. The default loads whatever the path holds.
#[derive(Clone, Default)]
pub struct LoadOptions {
    /// Read the file as headerless raw voxels with this layout.
    pub raw: Option<RawOptions>,
    /// With several DICOM series in the input, the one to load.
    pub series_uid: Option<String>,
    /// Ceiling on the decoded volume's bytes; by default a share of available memory.
    pub max_bytes: Option<u64>,
    pub progress: Option<ProgressFn>,
    /// Set to stop the load: it ends with [`LoadError::Cancelled`] at the next
    /// file (DICOM slices, NRRD and MetaImage data files), freeing its memory.
    pub cancel: Option<Arc<std::sync::atomic::AtomicBool>>,
    /// The time point of a 4D file to load (0-based, in the file's own
    /// numbering; `None`: the first).
    pub time_point: Option<usize>,
    /// The channel and resolution level of a multiscale image.
    pub part: Part,
    /// Timeouts, credentials and cache for inputs given as URLs.
    pub network: dicomweb::NetworkOptions,
}

/// Which image of a multi-channel, multiscale store (OME-Zarr) to load.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Part {
    /// The channel (`c` axis); required where there are several.
    pub channel: Option<usize>,
    /// The resolution level (0 = finest; `None`: the finest that fits the
    /// memory ceiling).
    pub level: Option<usize>,
}

impl LoadOptions {
    fn report(&self, stage: &'static str, done: u64, total: u64) {
        if let Some(progress) = &self.progress {
            progress(Progress { stage, done, total });
        }
    }

    pub(crate) fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Fails once the load has been cancelled; called before each file.
    pub(crate) fn check_cancelled(&self, path: &Path) -> Result<(), LoadError> {
        match self.cancelled() {
            true => Err(LoadError::Cancelled { path: path.to_path_buf() }),
            false => Ok(()),
        }
    }
}

/// A file format penumbra reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Dicom,
    Nrrd,
    MetaImage,
    Nifti,
    OmeZarr,
    Raw,
}

/// Loads the volume at `path`: a DICOM folder (searched recursively) or file,
/// a `.nrrd`/`.nhdr`, `.mha`/`.mhd`, `.nii`/`.nii.gz`, an OME-Zarr store
/// (a `*.zarr` folder), or raw data when `options.raw` is set; a URL is a
/// DICOMweb series or an OME-Zarr store.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Volume, LoadError> {
    if let Some(url) = path.to_str().filter(|p| dicomweb::is_url(p)) {
        return load_url(url, options);
    }
    match detect_format(path, options)? {
        Format::Dicom => dicom::load(&[path.to_path_buf()], options),
        Format::Nrrd => nrrd::load(path, options),
        Format::MetaImage => metaimage::load(path, options),
        Format::Nifti => nifti::load(path, options),
        Format::OmeZarr => omezarr::load(&omezarr::Location::Folder(path.to_path_buf()), options),
        Format::Raw => {
            let raw = options
                .raw
                .as_ref()
                .ok_or_else(|| LoadError::invalid(path, "raw data needs --dims, --type and --spacing"))?;
            raw::load(path, raw, options)
        }
    }
}

/// An http(s) input: a DICOMweb series (`…/studies/<uid>/series/<uid>`);
/// any other URL, an OME-Zarr store.
fn load_url(url: &str, options: &LoadOptions) -> Result<Volume, LoadError> {
    match store_location(Path::new(url)) {
        Some(store) => omezarr::load(&store, options),
        None => dicomweb::load(url, options),
    }
}

/// Where `path` names an OME-Zarr store: a `*.zarr` folder (or one with
/// Zarr metadata), or a URL that is not a DICOMweb series.
pub fn store_location(path: &Path) -> Option<omezarr::Location> {
    match path.to_str() {
        Some(url) if dicomweb::is_url(url) => {
            let series = dicomweb::SeriesUrl::parse(url);
            let other = series.is_err_and(|why| why.starts_with("not a DICOMweb series URL"));
            other.then(|| omezarr::Location::Url(url.to_string()))
        }
        _ => (path.is_dir() && omezarr::is_store(path)).then(|| omezarr::Location::Folder(path.to_path_buf())),
    }
}

/// Opens a source file read-only. Anything but a regular file (a pipe, a
/// socket, a device such as /dev/zero) is refused first: opening a pipe
/// blocks, and reading a device never ends.
pub(crate) fn open_source(path: &Path) -> Result<std::fs::File, LoadError> {
    let meta = std::fs::metadata(path).map_err(|e| LoadError::io(path, e))?;
    if !meta.is_file() {
        return Err(LoadError::invalid(path, "not a regular file (a folder, pipe, socket or device): refused"));
    }
    std::fs::File::open(path).map_err(|e| LoadError::io(path, e))
}

/// Loads several paths as one input: DICOM files and folders of one series
/// (a single non-DICOM path, or a URL, is loaded as by [`load`]).
pub fn load_paths(paths: &[PathBuf], options: &LoadOptions) -> Result<Volume, LoadError> {
    match paths {
        [] => Err(LoadError::invalid(Path::new("."), "no input given")),
        [one] => load(one, options),
        many => {
            if let Some(url) = many.iter().find_map(|p| p.to_str().filter(|p| dicomweb::is_url(p))) {
                return Err(LoadError::remote(url, "a URL must be the only input"));
            }
            for p in many {
                if detect_format(p, options)? != Format::Dicom {
                    return Err(LoadError::invalid(p, "only DICOM files and folders can be combined into one volume"));
                }
            }
            dicom::load(many, options)
        }
    }
}

/// Decides the format from the path (folders are DICOM), the extension, and
/// failing those, the file's first bytes.
pub fn detect_format(path: &Path, options: &LoadOptions) -> Result<Format, LoadError> {
    let meta = std::fs::metadata(path).map_err(|e| LoadError::io(path, e))?;
    if meta.is_dir() {
        return Ok(if omezarr::is_store(path) { Format::OmeZarr } else { Format::Dicom });
    }
    if options.raw.is_some() {
        return Ok(Format::Raw);
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let by_extension = [
        (".nrrd", Format::Nrrd),
        (".nhdr", Format::Nrrd),
        (".mha", Format::MetaImage),
        (".mhd", Format::MetaImage),
        (".nii", Format::Nifti),
        (".nii.gz", Format::Nifti),
        (".hdr", Format::Nifti),
        (".dcm", Format::Dicom),
        (".dicom", Format::Dicom),
        (".ima", Format::Dicom),
    ];
    if let Some((_, f)) = by_extension.iter().find(|(ext, _)| name.ends_with(ext)) {
        return Ok(*f);
    }
    sniff(path)
}

fn sniff(path: &Path) -> Result<Format, LoadError> {
    let mut head = [0u8; 348];
    let mut file = crate::io::open_source(path)?;
    let n = samples::read_fully(&mut file, &mut head).map_err(|e| LoadError::io(path, e))?;
    let head = &head[..n];
    let text = String::from_utf8_lossy(&head[..n.min(64)]);
    if head.starts_with(b"NRRD") {
        Ok(Format::Nrrd)
    } else if head.len() >= 132 && &head[128..132] == b"DICM" {
        Ok(Format::Dicom)
    } else if head.len() == 348 && (&head[344..347] == b"n+1" || &head[344..347] == b"ni1") {
        Ok(Format::Nifti)
    } else if ["ObjectType", "NDims"].iter().any(|k| text.trim_start().starts_with(k)) {
        Ok(Format::MetaImage)
    } else {
        Err(LoadError::UnknownFormat {
            path: path.to_path_buf(),
            reason:
                "not a DICOM, NRRD, MetaImage or NIfTI file; for headerless raw data give --dims, --type and --spacing"
                    .into(),
        })
    }
}
