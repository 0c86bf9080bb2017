//! OME-Zarr (NGFF 0.4 on Zarr v2, 0.5 on Zarr v3) multiscale images, from
//! a folder (`*.zarr`, `*.ome.zarr`) or over HTTP(S) ([`http_store`]);
//! written by [`write()`] as 0.5 with a pyramid.
//!
//! The arrays are read with `zarrs` (every codec ome-zarr-py, ngff-zarr and
//! tensorstore write: blosc, zstd, gzip, sharding); the NGFF metadata is
//! parsed by [`metadata`]. A load takes one time point and one channel of
//! one level: the finest that fits the memory ceiling unless a level is
//! asked for, read slab by slab (progress, cancel). The space axes (z, y,
//! x) become penumbra's (k, j, i); `scale` and `translation` in the axes'
//! units become spacing and origin in mm, axis-aligned in LPS unless the
//! store carries penumbra's patient frame.

mod cached;
mod http_store;
pub mod metadata;
mod write;

pub use cached::CachedStore;
pub use write::write;

use super::{LoadError, LoadOptions, limits};
use crate::volume::{Level, Modality, TimePoint, ValueUnit, Volume, VoxelData, VoxelType, Warning};
use glam::{DAffine3, DMat3, DVec3};
use metadata::{AxisKind, Multiscale};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use zarrs::array::{Array, ArrayBytes, data_type};
use zarrs::storage::ReadableStorageTraits;

/// The largest chunk (or shard) accepted: decoding one allocates it whole.
const CHUNK_CEILING_BYTES: u64 = 2 << 30;
/// The most voxel bytes decoded in one read of a level.
const SLAB_BYTES: u64 = 64 << 20;
/// More time points than this in one store are refused (their times alone
/// would take memory out of proportion).
const MAX_TIME_POINTS: u64 = 1 << 20;

/// Where a store lies: a folder or a URL (errors name it).
#[derive(Clone, Debug)]
pub enum Location {
    Folder(PathBuf),
    Url(String),
}

impl Location {
    fn error(&self, reason: impl Into<String>) -> LoadError {
        match self {
            Location::Folder(path) => LoadError::invalid(path, reason),
            Location::Url(url) => LoadError::remote(url, reason),
        }
    }

    fn path(&self) -> PathBuf {
        match self {
            Location::Folder(path) => path.clone(),
            Location::Url(url) => PathBuf::from(url),
        }
    }
}

/// Whether the folder at `path` is a Zarr store: named `*.zarr` or holding
/// Zarr metadata at its root.
pub fn is_store(path: &Path) -> bool {
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    name.ends_with(".zarr") || ["zarr.json", ".zgroup", ".zattrs"].iter().any(|f| path.join(f).is_file())
}

type Storage = Arc<dyn ReadableStorageTraits>;

fn open_storage(location: &Location, options: &LoadOptions) -> Result<Storage, LoadError> {
    match location {
        Location::Folder(path) => {
            let store = zarrs::filesystem::FilesystemStore::new(path)
                .map_err(|e| location.error(format!("cannot open the store: {e}")))?;
            Ok(Arc::new(store))
        }
        Location::Url(url) => {
            let ceiling = limits::memory_limit(options).0;
            Ok(Arc::new(http_store::HttpStore::new(url, &options.network, ceiling)))
        }
    }
}

/// An opened image: its metadata and each level's array.
struct Image {
    multiscale: Multiscale,
    arrays: Vec<Array<dyn ReadableStorageTraits>>,
    voxel_type: SourceType,
}

/// The arrays' element type as read, and as penumbra keeps it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum SourceType {
    Stored(VoxelType),
    /// Narrowed to f32 with a warning.
    F64,
}

fn source_type(array: &Array<dyn ReadableStorageTraits>) -> Option<SourceType> {
    let t = array.data_type();
    let table = [
        (data_type::uint8(), VoxelType::U8),
        (data_type::int8(), VoxelType::I8),
        (data_type::uint16(), VoxelType::U16),
        (data_type::int16(), VoxelType::I16),
        (data_type::uint32(), VoxelType::U32),
        (data_type::int32(), VoxelType::I32),
        (data_type::float32(), VoxelType::F32),
    ];
    if *t == data_type::float64() {
        return Some(SourceType::F64);
    }
    table.into_iter().find(|(d, _)| d == t).map(|(_, v)| SourceType::Stored(v))
}

fn open_image(location: &Location, storage: Storage) -> Result<Image, LoadError> {
    let group = zarrs::group::Group::open(storage.clone(), "/")
        .map_err(|e| location.error(format!("not a Zarr group at the store's root: {e}")))?;
    let attributes = serde_json::Value::Object(group.attributes().clone());
    let multiscale = metadata::parse(&attributes).map_err(|e| location.error(e))?;
    let mut arrays = Vec::with_capacity(multiscale.datasets.len());
    let mut voxel_type = None;
    for dataset in &multiscale.datasets {
        let fail = |why: String| location.error(format!("level '{}': {why}", dataset.path));
        let array = Array::open(storage.clone(), &format!("/{}", dataset.path)).map_err(|e| fail(e.to_string()))?;
        if array.dimensionality() != multiscale.axes.len() {
            return Err(fail(format!(
                "the array has {} dimensions but the metadata names {} axes",
                array.dimensionality(),
                multiscale.axes.len()
            )));
        }
        let t = source_type(&array).ok_or_else(|| {
            fail(format!(
                "data type {} is not read (u8, i8, u16, i16, u32, i32, f32 and f64 are)",
                array.data_type().name_v3().unwrap_or_default()
            ))
        })?;
        if voxel_type.is_some_and(|v| v != t) {
            return Err(fail("its data type differs from the finer levels'".to_string()));
        }
        voxel_type = Some(t);
        let chunk = array.chunk_shape(&vec![0; array.dimensionality()]).map_err(|e| fail(e.to_string()))?;
        let bytes = chunk.iter().try_fold(bytes_per_voxel(t), |n, d| n.checked_mul(d.get()));
        if bytes.is_none_or(|b| b > CHUNK_CEILING_BYTES) {
            let shape: Vec<u64> = chunk.iter().map(|d| d.get()).collect();
            return Err(fail(format!(
                "chunks of {shape:?} voxels are too large to decode (over {}): rewrite the store with smaller chunks",
                crate::io::human_bytes(CHUNK_CEILING_BYTES)
            )));
        }
        arrays.push(array);
    }
    let voxel_type = voxel_type.expect("the metadata has at least one level");
    Ok(Image { multiscale, arrays, voxel_type })
}

impl SourceType {
    /// The voxel type penumbra keeps it as.
    fn kept(self) -> VoxelType {
        match self {
            SourceType::Stored(v) => v,
            SourceType::F64 => VoxelType::F32,
        }
    }
}

fn bytes_per_voxel(t: SourceType) -> u64 {
    match t {
        SourceType::Stored(v) => v.size_bytes() as u64,
        SourceType::F64 => 8,
    }
}

/// Index of the axes of a kind (at most one time and one channel axis).
fn axis_of(m: &Multiscale, kind: AxisKind) -> Option<usize> {
    m.axes.iter().position(|a| a.kind == kind)
}

/// A level's dims as penumbra's (x, y, z) (1 for a 2D image's z).
fn spatial_dims(m: &Multiscale, shape: &[u64]) -> [u64; 3] {
    let space: Vec<u64> =
        m.axes.iter().zip(shape).filter(|(a, _)| a.kind == AxisKind::Space).map(|(_, n)| *n).collect();
    let mut dims = [1u64; 3];
    for (d, n) in dims.iter_mut().zip(space.iter().rev()) {
        *d = *n;
    }
    dims
}

/// Per-axis values of the space axes as (x, y, z), in mm where the axis has
/// a unit (else as given: mm assumed); `missing` fills a 2D image's z.
fn spatial(m: &Multiscale, values: &[f64], missing: f64) -> DVec3 {
    let space: Vec<f64> = m
        .axes
        .iter()
        .zip(values)
        .filter(|(a, _)| a.kind == AxisKind::Space)
        .map(|(a, v)| v * a.to_mm_or_s.unwrap_or(1.0))
        .collect();
    let mut xyz = [missing; 3];
    for (d, v) in xyz.iter_mut().zip(space.iter().rev()) {
        *d = *v;
    }
    DVec3::from_array(xyz)
}

/// Every level's dims and spacing, finest first.
fn levels(image: &Image) -> Vec<Level> {
    let m = &image.multiscale;
    image
        .arrays
        .iter()
        .zip(&m.datasets)
        .map(|(a, d)| Level {
            dims: spatial_dims(m, a.shape()).map(|n| n as usize),
            spacing_mm: spatial(m, &d.scale, 1.0).to_array(),
        })
        .collect()
}

/// World-from-index of `level`: NGFF's scale and translation on LPS axes,
/// or penumbra's patient frame moved by the level's translation.
fn geometry(m: &Multiscale, level: usize) -> DAffine3 {
    let d = &m.datasets[level];
    let spacing = spatial(m, &d.scale, 1.0);
    let translation = spatial(m, &d.translation, 0.0);
    match &m.patient {
        None => DAffine3::from_mat3_translation(DMat3::from_diagonal(spacing), translation),
        Some(p) => {
            let direction = DMat3::from_cols_array_2d(&p.direction);
            let shift = translation - spatial(m, &m.datasets[0].translation, 0.0);
            let origin = DVec3::from_array(p.origin_mm) + direction * shift;
            DAffine3::from_mat3_translation(direction * DMat3::from_diagonal(spacing), origin)
        }
    }
}

/// The level to load: the one asked for (refused when it does not fit),
/// else the finest that fits the memory ceiling.
fn choose_level(image: &Image, location: &Location, options: &LoadOptions) -> Result<usize, LoadError> {
    let m = &image.multiscale;
    let levels = image.arrays.len();
    let stored = image.voxel_type.kept();
    let fits =
        |l: usize| limits::check_dims(&location.path(), spatial_dims(m, image.arrays[l].shape()), stored, options);
    if let Some(l) = options.part.level {
        if l >= levels {
            return Err(location.error(format!("level {l} does not exist: the store has {levels} (0–{})", levels - 1)));
        }
        return fits(l).map(|_| l);
    }
    let mut refusal = None;
    for l in 0..levels {
        match fits(l) {
            Ok(_) => return Ok(l),
            Err(e) => refusal = Some(e),
        }
    }
    Err(refusal.expect("at least one level"))
}

/// An opened store: its metadata and arrays, read from on demand.
pub struct Store {
    location: Location,
    image: Image,
}

/// A box of voxel indices, x y z, each axis `start..end`.
pub type Region = [std::ops::Range<usize>; 3];

impl Store {
    /// Opens the store at `location`: its metadata and every level's array
    /// header, no voxels.
    pub fn open(location: &Location, options: &LoadOptions) -> Result<Store, LoadError> {
        let storage = open_storage(location, options)?;
        Ok(Store { location: location.clone(), image: open_image(location, storage)? })
    }

    /// Every level's dims and spacing, finest first.
    pub fn levels(&self) -> Vec<Level> {
        levels(&self.image)
    }

    /// World-from-index of `level`.
    pub fn world_from_index(&self, level: usize) -> DAffine3 {
        geometry(&self.image.multiscale, level)
    }

    /// The level to load: the one asked for, else the finest that fits the
    /// memory ceiling.
    pub fn choose_level(&self, options: &LoadOptions) -> Result<usize, LoadError> {
        choose_level(&self.image, &self.location, options)
    }

    /// The time point and channel `options` ask for of `level`, the
    /// voxels of `region` only where given (its first voxel the volume's
    /// first): only the chunks it touches are read.
    pub fn read(&self, level: usize, region: Option<Region>, options: &LoadOptions) -> Result<Volume, LoadError> {
        let full = self.level_dims(level);
        let region = region.unwrap_or([0..full[0], 0..full[1], 0..full[2]]);
        let voxels = self.read_voxels(level, &region, options)?;
        self.volume(level, &region, voxels, options)
    }

    /// The space dims of `level`, x y z.
    fn level_dims(&self, level: usize) -> [usize; 3] {
        spatial_dims(&self.image.multiscale, self.image.arrays[level].shape()).map(|n| n as usize)
    }

    /// The chunks' (or shards') edges along x, y, z of `level` (1 for an
    /// axis a 2D image lacks).
    fn space_chunks(&self, level: usize) -> [u64; 3] {
        let (m, array) = (&self.image.multiscale, &self.image.arrays[level]);
        let chunk = array
            .chunk_shape(&vec![0; array.dimensionality()])
            .map_or_else(|_| vec![1; array.dimensionality()], |c| c.iter().map(|n| n.get()).collect());
        let space: Vec<u64> =
            m.axes.iter().zip(&chunk).filter(|(a, _)| a.kind == AxisKind::Space).map(|(_, n)| *n).collect();
        let mut edges = [1u64; 3];
        for (e, n) in edges.iter_mut().zip(space.iter().rev()) {
            *e = *n;
        }
        edges
    }

    /// The dims of `region` of `level`: refused where it is not inside the
    /// level or its voxels would not fit the memory ceiling.
    fn checked_region(&self, level: usize, region: &Region, options: &LoadOptions) -> Result<[usize; 3], LoadError> {
        let full = self.level_dims(level);
        if region.iter().zip(full).any(|(r, n)| r.start >= r.end || r.end > n) {
            let why = format!("the region {region:?} is not inside the level's {full:?} voxels");
            return Err(self.location.error(why));
        }
        let dims = region.clone().map(|r| r.len());
        limits::check_dims(&self.location.path(), dims.map(|n| n as u64), self.image.voxel_type.kept(), options)?;
        Ok(dims)
    }

    /// [`Store::read`]'s voxels alone, x fastest.
    fn read_voxels(&self, level: usize, region: &Region, options: &LoadOptions) -> Result<VoxelData, LoadError> {
        let (m, location) = (&self.image.multiscale, &self.location);
        let array = &self.image.arrays[level];
        self.checked_region(level, region, options)?;
        let t = self.time_point(options)?.0;
        let channel = self.channel(array.shape(), options)?;
        // Per array axis: the fixed time point and channel, the region on
        // space axes (x last; a 2D image's y and x take the region's y and x).
        let spaces = m.axes.iter().filter(|a| a.kind == AxisKind::Space).count();
        let mut space = region[..spaces].iter().rev();
        let ranges: Vec<std::ops::Range<u64>> = m
            .axes
            .iter()
            .map(|a| match a.kind {
                AxisKind::Time => t as u64..t as u64 + 1,
                AxisKind::Channel => channel as u64..channel as u64 + 1,
                AxisKind::Space => space.next().map_or(0..1, |r| r.start as u64..r.end as u64),
            })
            .collect();
        let name = &m.datasets[level].path;
        read_ranges(location, name, array, &ranges, self.image.voxel_type, options, SLAB_BYTES)
    }

    /// The time point `options` ask for, and how many the store has.
    fn time_point(&self, options: &LoadOptions) -> Result<(usize, usize), LoadError> {
        let location = &self.location;
        let shape = self.image.arrays[0].shape();
        let count = axis_of(&self.image.multiscale, AxisKind::Time).map_or(1, |a| shape[a]);
        if count > MAX_TIME_POINTS {
            return Err(location.error(format!("{count} time points: more than {MAX_TIME_POINTS} are refused")));
        }
        let count = count as usize;
        Ok((limits::time_point(&location.path(), options.time_point, count, "store")?, count))
    }

    /// `voxels` of `region` of `level` as a volume: placed in the patient
    /// frame, with the store's modality, times and levels.
    fn volume(
        &self,
        level: usize,
        region: &Region,
        voxels: VoxelData,
        options: &LoadOptions,
    ) -> Result<Volume, LoadError> {
        let (m, location) = (&self.image.multiscale, &self.location);
        let dims = region.clone().map(|r| r.len());
        let start = DVec3::new(region[0].start as f64, region[1].start as f64, region[2].start as f64);
        let world = geometry(m, level) * DAffine3::from_translation(start);
        let mut volume = Volume::new(dims, voxels, world).map_err(|e| location.error(e.to_string()))?;
        if let Some(modality) = m.patient.as_ref().and_then(|p| p.modality.as_deref()) {
            volume = volume.with_modality(Modality::from_dicom(modality));
            if volume.modality() == Modality::Ct {
                volume = volume.with_unit(ValueUnit::Hounsfield);
            }
        }
        let no_unit: Vec<String> = m
            .axes
            .iter()
            .filter(|a| a.kind == AxisKind::Space && a.to_mm_or_s.is_none())
            .map(|a| a.name.clone())
            .collect();
        if !no_unit.is_empty() {
            volume.push_warning(Warning::NoUnit { axes: no_unit });
        }
        if self.image.voxel_type == SourceType::F64 {
            volume.push_warning(Warning::NarrowedToF32);
        }
        let (t, count) = self.time_point(options)?;
        let times_s = axis_of(m, AxisKind::Time).and_then(|a| {
            let step = m.datasets[level].scale[a] * m.axes[a].to_mm_or_s?;
            (count > 1).then(|| (0..count).map(|i| i as f64 * step).collect())
        });
        Ok(volume.with_time(TimePoint { index: t, count, times_s }).with_levels(self.levels(), level))
    }

    /// The channel `options` ask for: required where there are several.
    fn channel(&self, shape: &[u64], options: &LoadOptions) -> Result<usize, LoadError> {
        let location = &self.location;
        match axis_of(&self.image.multiscale, AxisKind::Channel).map(|a| shape[a]) {
            None | Some(1) => match options.part.channel {
                Some(c) if c > 0 => Err(location.error(format!("channel {c} does not exist: the image has one"))),
                _ => Ok(0),
            },
            Some(0) => Err(location.error("the channel axis is empty")),
            Some(n) => match options.part.channel {
                Some(c) if (c as u64) < n => Ok(c),
                Some(c) => Err(location.error(format!("channel {c} does not exist: the image has {n} (0–{})", n - 1))),
                None => {
                    Err(location.error(format!("the image has {n} channels: choose one with --channel (0–{})", n - 1)))
                }
            },
        }
    }
}

/// Loads one time point and channel of one level of the OME-Zarr image at
/// `location`: the level asked for, else the finest that fits the memory
/// ceiling.
pub fn load(location: &Location, options: &LoadOptions) -> Result<Volume, LoadError> {
    let store = Store::open(location, options)?;
    let level = store.choose_level(options)?;
    let mut volume = store.read(level, None, options)?;
    if level > 0 && options.part.level.is_none() {
        let levels = store.levels();
        volume.push_warning(Warning::CoarserLevel { level, dims: levels[level].dims, finest: levels[0].dims });
    }
    Ok(volume)
}

/// The voxels of `ranges` (one per array axis; the time point and channel
/// one wide), read in pieces: whole chunks (or shards) along the slowest
/// space axis, and along the next as many chunk-aligned rows as keep a
/// piece within `slab_bytes` ([`SLAB_BYTES`]), so that each chunk is decoded once (progress
/// and cancel between pieces).
fn read_ranges(
    location: &Location,
    name: &str,
    array: &Array<dyn ReadableStorageTraits>,
    ranges: &[std::ops::Range<u64>],
    source: SourceType,
    options: &LoadOptions,
    slab_bytes: u64,
) -> Result<VoxelData, LoadError> {
    let n = ranges.len();
    let width = |a: usize| ranges[a].end - ranges[a].start;
    // The slowest space axis wider than one voxel (z, or y of a 2D image
    // or a thin slab), and the next one.
    let slow = (0..n).find(|&a| width(a) > 1).unwrap_or(n - 1);
    let second = (slow + 1..n).find(|&a| width(a) > 1);
    let chunk = array.chunk_shape(&vec![0; n]).map_err(|e| location.error(e.to_string()))?;
    let voxel = bytes_per_voxel(source);
    let per_slab: u64 = (slow + 1..n).map(width).product();
    let (per_row, step) = match second {
        None => (per_slab, 1),
        Some(a) => {
            let per_row: u64 = (a + 1..n).map(width).product();
            // Inner chunks of shards are commonly 64 voxels.
            let align = chunk[a].get().min(64);
            let fit = slab_bytes / (chunk[slow].get() * per_row * voxel).max(1);
            (per_row, (fit / align * align).max(align))
        }
    };
    let stored = source.kept();
    let mut voxels = VoxelData::zeroed(stored, (width(slow) * per_slab) as usize);
    let along = |a: usize, size: u64| {
        let (first, last) = (ranges[a].start, ranges[a].end);
        let mut cuts = vec![first];
        while let Some(&at) = cuts.last().filter(|&&at| at < last) {
            cuts.push(((at / size + 1) * size).min(last));
        }
        cuts.windows(2).map(|w| w[0]..w[1]).collect::<Vec<_>>()
    };
    let slabs = along(slow, chunk[slow].get());
    let rows: Vec<std::ops::Range<u64>> = second.map_or_else(|| std::iter::once(0..1).collect(), |a| along(a, step));
    for (done, z) in slabs.iter().enumerate() {
        for y in &rows {
            if options.cancelled() {
                return Err(LoadError::Cancelled { path: location.path() });
            }
            let mut subset = ranges.to_vec();
            subset[slow] = z.clone();
            if let Some(a) = second {
                subset[a] = y.clone();
            }
            let decoded: ArrayBytes = array.retrieve_array_subset(&subset).map_err(|e| {
                location.error(format!("level '{name}', voxels {subset:?}: {}", crate::io::error_chain(&e)))
            })?;
            let bytes =
                decoded.into_fixed().map_err(|_| location.error("the array's elements are not of a fixed size"))?;
            let run = match second {
                Some(_) => ((y.end - y.start) * per_row) as usize,
                None => per_slab as usize,
            };
            let runs = (z.end - z.start) as usize;
            if bytes.len() != run * runs * voxel as usize {
                let expected = run * runs * voxel as usize;
                return Err(location.error(format!("{subset:?} decoded to {} bytes, not {expected}", bytes.len())));
            }
            // zarrs decodes to native byte order; one run per slow index.
            let second_start = second.map_or(0, |a| ranges[a].start);
            for k in 0..runs {
                let at = ((z.start - ranges[slow].start + k as u64) * per_slab + (y.start - second_start) * per_row)
                    as usize;
                let piece = &bytes[k * run * voxel as usize..(k + 1) * run * voxel as usize];
                copy_run(&mut voxels, at, piece, source);
            }
        }
        options.report("reading chunks", done as u64 + 1, slabs.len() as u64);
    }
    Ok(voxels)
}

/// Decoded `bytes` into `voxels` from index `at` (f64 narrowed to f32).
fn copy_run(voxels: &mut VoxelData, at: usize, bytes: &[u8], source: SourceType) {
    match (voxels, source) {
        (VoxelData::F32(out), SourceType::F64) => {
            let wide: Vec<f64> = bytemuck::pod_collect_to_vec(bytes);
            out[at..at + wide.len()].iter_mut().zip(wide).for_each(|(o, v)| *o = v as f32);
        }
        (out, _) => {
            let size = out.voxel_type().size_bytes();
            out.as_bytes_mut()[at * size..at * size + bytes.len()].copy_from_slice(bytes);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_in_small_pieces_are_the_same_as_in_one() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/omezarr/ct-anisotropic-v04.ome.zarr");
        let location = Location::Folder(path);
        let options = LoadOptions::default();
        let store = Store::open(&location, &options).unwrap();
        let array = &store.image.arrays[0];
        let source = store.image.voxel_type;
        // z 3..19 over chunks of 8, y 5..30 over chunks of 16: pieces of a row of 16 or less.
        let ranges = [3..19, 5..30, 0..40];
        let whole = read_ranges(&location, "s0", array, &ranges, source, &options, SLAB_BYTES).unwrap();
        let pieces = read_ranges(&location, "s0", array, &ranges, source, &options, 1000).unwrap();
        assert_eq!(whole, pieces);
        let region = store.read(0, Some([0..40, 5..30, 3..19]), &options).unwrap();
        assert_eq!(region.voxels(), &whole);
    }
}
