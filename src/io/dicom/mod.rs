//! DICOM: series from folders or file lists, single- and multi-frame.
//!
//! Three steps, each its own module: [`scan`] reads headers only (up to
//! Pixel Data), [`series`] groups, sorts and checks them without I/O, and
//! [`decode`] decodes pixel data in parallel into the planned volume.
//! [`write`](mod@write) writes a volume as a series or one enhanced
//! multi-frame image (for tests and export).

mod codec;
mod decode;
mod scan;
pub mod series;
mod structure;
mod write;

pub use scan::describe_sop_class;
pub use write::{DicomWriteOptions, write_enhanced, write_series, write_time_points};

use super::{LoadError, LoadOptions, limits};
use crate::volume::Warning;
use crate::volume::{Modality, Rescale, Volume};
use rayon::prelude::*;
use scan::Skip;
use series::{RescalePlan, SliceHeader, Stack};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Loads one series from DICOM files and folders (searched recursively).
pub fn load(paths: &[PathBuf], options: &LoadOptions) -> Result<Volume, LoadError> {
    let origin = paths.first().map(PathBuf::as_path).unwrap_or(Path::new("."));
    let mut files = Vec::new();
    let mut explicit_file = None;
    for p in paths {
        if p.is_dir() {
            files.extend(scan::walk(p, options)?);
        } else {
            std::fs::metadata(p).map_err(|e| LoadError::io(p, e))?;
            explicit_file = Some(p.clone());
            files.push(p.clone());
        }
    }
    let (slices, skipped) = scan_all(&files, options);
    options.check_cancelled(origin)?;
    if slices.is_empty() {
        return Err(no_images(origin, &files, explicit_file.is_some() && paths.len() == 1, skipped));
    }
    let (stack, mut warnings) = choose_stack(origin, series::group(slices), options)?;
    warnings.extend(skipped_warning(&skipped));
    let plan = series::plan(stack, origin, options.time_point)?;
    let mut junk: Vec<String> =
        plan.slots.iter().flatten().filter(|s| s.valid_len.is_some()).map(|s| s.path.display().to_string()).collect();
    junk.dedup();
    if !junk.is_empty() {
        warnings.push(Warning::TrailingBytes { files: junk });
    }
    let dims = plan.dims.map(|d| d as u64);
    limits::check_dims(origin, dims, plan.voxel_type, options)?;
    let voxels = decode::decode(&plan, options)?;

    let modality = Modality::from_dicom(&plan.modality);
    let rescale = match plan.rescale {
        RescalePlan::Uniform(r) => r,
        RescalePlan::PerSlice(_) => Rescale::IDENTITY,
    };
    let mut volume = Volume::new(plan.dims, voxels, plan.world_from_index)
        .map_err(|e| LoadError::invalid(origin, e.to_string()))?
        .with_rescale(rescale)
        .with_modality(modality)
        .with_series_uid(plan.series_uid.clone());
    if let Some(first) = plan.slots.iter().flatten().next() {
        volume = volume.with_unit(first.unit);
    }
    for w in warnings.into_iter().chain(plan.warnings) {
        volume.push_warning(w);
    }
    Ok(volume.with_time(plan.time))
}

/// Scans headers in parallel; returns every frame found and the files skipped.
fn scan_all(files: &[PathBuf], options: &LoadOptions) -> (Vec<SliceHeader>, Vec<(PathBuf, Skip)>) {
    let done = AtomicU64::new(0);
    let total = files.len() as u64;
    let (max_inflated, _) = crate::io::limits::memory_limit(options);
    let results: Vec<_> = files
        .par_iter()
        .map(|f| {
            if options.cancelled() {
                return (f, Err(Skip::NotDicom));
            }
            let r = scan::scan_file(f, max_inflated);
            options.report("reading headers", done.fetch_add(1, Ordering::Relaxed) + 1, total);
            (f, r)
        })
        .collect();
    let mut slices = Vec::new();
    let mut skipped = Vec::new();
    for (f, r) in results {
        match r {
            Ok(s) => slices.extend(s),
            Err(skip) => skipped.push((f.clone(), skip)),
        }
    }
    (slices, skipped)
}

/// The error for an input without images: the file's own error when one
/// file was given, else a count of what was found.
fn no_images(origin: &Path, files: &[PathBuf], single_file: bool, mut skipped: Vec<(PathBuf, Skip)>) -> LoadError {
    if single_file && !skipped.is_empty() {
        let (path, skip) = skipped.swap_remove(0);
        return match skip {
            Skip::NotDicom => LoadError::invalid(&path, "not a DICOM file (no DICM marker at byte 128)"),
            Skip::NotImage(e) | Skip::Failed(e) => e,
        };
    }
    let not_dicom = skipped.iter().filter(|(_, s)| matches!(s, Skip::NotDicom)).count();
    let mut not_image =
        skipped.iter().filter_map(|(_, s)| if let Skip::NotImage(e) = s { Some(e) } else { None }).peekable();
    let failed: Vec<&LoadError> =
        skipped.iter().filter_map(|(_, s)| if let Skip::Failed(e) = s { Some(e) } else { None }).collect();
    if let (Some(first), true) = (failed.first(), not_dicom == 0 && not_image.peek().is_none()) {
        // Every candidate was an image that could not be read: that is the news.
        return match failed.len() {
            1 => LoadError::invalid(first.path(), first.to_string()),
            n => LoadError::invalid(origin, format!("none of {n} DICOM images could be read; the first: {first}")),
        };
    }
    let mut details = format!("{} file{} searched", files.len(), if files.len() == 1 { "" } else { "s" });
    if not_dicom > 0 {
        details.push_str(&format!(", {not_dicom} not DICOM"));
    }
    let not_image: Vec<&LoadError> = not_image.collect();
    if let Some(e) = not_image.first() {
        details.push_str(&format!(", {} without pixel data (e.g. {e})", not_image.len()));
    }
    if let Some(e) = failed.first() {
        details.push_str(&format!(", {} unreadable (e.g. {e})", failed.len()));
    }
    LoadError::NoImages { path: origin.to_path_buf(), details }
}

fn skipped_warning(skipped: &[(PathBuf, Skip)]) -> Option<Warning> {
    let failed: Vec<&LoadError> =
        skipped.iter().filter_map(|(_, s)| if let Skip::Failed(e) = s { Some(e) } else { None }).collect();
    failed.first().map(|e| Warning::SkippedFiles { count: failed.len(), first: e.to_string() })
}

/// Picks the stack to load: the requested series, or the only one.
fn choose_stack(origin: &Path, stacks: Vec<Stack>, options: &LoadOptions) -> Result<(Stack, Vec<Warning>), LoadError> {
    let mut uids: Vec<&str> = stacks.iter().map(|s| s.series_uid.as_str()).collect();
    uids.sort();
    uids.dedup();
    let summaries = || stacks.iter().map(Stack::summary).collect::<Vec<_>>();
    let wanted = match &options.series_uid {
        Some(uid) => {
            if !uids.contains(&uid.as_str()) {
                return Err(LoadError::SeriesNotFound {
                    path: origin.to_path_buf(),
                    uid: uid.clone(),
                    series: summaries(),
                });
            }
            uid.clone()
        }
        None if uids.len() > 1 => {
            return Err(LoadError::MultipleSeries { path: origin.to_path_buf(), series: summaries() });
        }
        None => uids[0].to_string(),
    };
    let mut candidates: Vec<Stack> = stacks.into_iter().filter(|s| s.series_uid == wanted).collect();
    let mut warnings = Vec::new();
    if candidates.len() > 1 {
        let stacks = candidates.iter().map(|s| s.slices.len()).collect();
        warnings.push(Warning::SeveralOrientations { series_uid: wanted.clone(), stacks });
    }
    Ok((candidates.swap_remove(0), warnings))
}
