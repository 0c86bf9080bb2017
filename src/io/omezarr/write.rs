//! Writing OME-Zarr 0.5 (Zarr v3): a pyramid that halves every axis longer
//! than [`COARSEST`] voxels per level (by the mean) until none is, in
//! [`CHUNK`]³ chunks compressed with zstd, sharded where a level has many
//! chunks. Scale and translation say where every level lies for any
//! reader; penumbra's patient frame (direction, origin, modality) rides
//! along in the root's `"penumbra"` attributes so it reads its own stores
//! back exactly. Written into a hidden folder beside the output and moved
//! into place.

use crate::io::SaveError;
use crate::volume::{Volume, VoxelData, VoxelType, downsample_voxels};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use zarrs::array::{ArrayBuilder, codec::ZstdCodec, data_type};

/// Levels halve axes until every one is at most this long.
pub const COARSEST: usize = 64;
/// Chunk edge, voxels.
pub const CHUNK: u64 = 64;
/// Chunks per level above which a level is sharded (fewer, larger files:
/// object stores and file systems handle those better).
const SHARD_ABOVE_CHUNKS: u64 = 512;
/// Shard edge in chunks.
const SHARD_CHUNKS: u64 = 4;
const ZSTD_LEVEL: i32 = 3;

/// A coarser level's voxels per time point, its dims and the factor each
/// axis has been shrunk by from the finest.
struct LevelData {
    frames: Vec<VoxelData>,
    dims: [usize; 3],
    factor: [usize; 3],
}

/// The dims of each pyramid level, finest first: an axis longer than
/// [`COARSEST`] halves (rounding up) per level.
pub fn pyramid_dims(dims: [usize; 3]) -> Vec<[usize; 3]> {
    let mut levels = vec![dims];
    while let Some(&last) = levels.last().filter(|d| d.iter().any(|&n| n > COARSEST)) {
        levels.push(last.map(|n| if n > COARSEST { n.div_ceil(2) } else { n }));
    }
    levels
}

/// The coarser levels (level 0 is the frames themselves), each halving
/// the previous one's long axes by the mean.
fn coarser_levels(frames: &[&VoxelData], dims: [usize; 3]) -> Vec<LevelData> {
    let all = pyramid_dims(dims);
    let mut out: Vec<LevelData> = Vec::new();
    for pair in all.windows(2) {
        let halve: [usize; 3] = std::array::from_fn(|a| if pair[1][a] != pair[0][a] { 2 } else { 1 });
        let frames = match out.last() {
            None => frames.iter().map(|f| downsample_voxels(f, pair[0], halve).0).collect(),
            Some(prev) => prev.frames.iter().map(|f| downsample_voxels(f, pair[0], halve).0).collect(),
        };
        let factor = std::array::from_fn(|a| out.last().map_or(1, |p: &LevelData| p.factor[a]) * halve[a]);
        out.push(LevelData { frames, dims: pair[1], factor });
    }
    out
}

fn zarr_type(t: VoxelType) -> zarrs::array::DataType {
    match t {
        VoxelType::U8 => data_type::uint8(),
        VoxelType::I8 => data_type::int8(),
        VoxelType::U16 => data_type::uint16(),
        VoxelType::I16 => data_type::int16(),
        VoxelType::U32 => data_type::uint32(),
        VoxelType::I32 => data_type::int32(),
        VoxelType::F32 => data_type::float32(),
    }
}

/// Chunk and (where sharded) shard shape for an array of `shape`
/// (`[t,] z, y, x`): a time point per chunk, [`CHUNK`]³ voxels.
fn layout(shape: &[u64], shard_above: u64) -> (Vec<u64>, Option<Vec<u64>>) {
    let n = shape.len();
    let chunk: Vec<u64> = shape.iter().enumerate().map(|(a, &s)| if a + 3 < n { 1 } else { s.min(CHUNK) }).collect();
    let chunks: u64 = shape.iter().zip(&chunk).map(|(s, c)| s.div_ceil(*c)).product();
    if chunks <= shard_above {
        return (chunk, None);
    }
    let shard = shape.iter().zip(&chunk).map(|(&s, &c)| (c * SHARD_CHUNKS).min(s.div_ceil(c) * c)).collect();
    // With sharding the array's chunk grid is the shards; the inner chunks are the codec's.
    (shard, Some(chunk))
}

/// The NGFF metadata: axes, each level's scale and translation (z y x in
/// mm, t in s), and penumbra's patient frame.
fn attributes(volume: &Volume, factors: &[[usize; 3]], times: usize, step_s: Option<f64>, name: &str) -> Value {
    let spacing = volume.spacing_mm();
    let origin = volume.origin_mm();
    let mut axes = Vec::new();
    if times > 1 {
        axes.push(match step_s {
            Some(_) => json!({"name": "t", "type": "time", "unit": "second"}),
            None => json!({"name": "t", "type": "time"}),
        });
    }
    for a in ["z", "y", "x"] {
        axes.push(json!({"name": a, "type": "space", "unit": "millimeter"}));
    }
    let datasets: Vec<Value> = factors
        .iter()
        .enumerate()
        .map(|(l, factor)| {
            // z y x: the coarse voxel's centre is the mean of the fine voxels it covers.
            let mut scale: Vec<f64> = (0..3).rev().map(|a| spacing[a] * factor[a] as f64).collect();
            let mut translation: Vec<f64> =
                (0..3).rev().map(|a| origin[a] + 0.5 * (factor[a] as f64 - 1.0) * spacing[a]).collect();
            if times > 1 {
                scale.insert(0, step_s.unwrap_or(1.0));
                translation.insert(0, 0.0);
            }
            json!({"path": format!("s{l}"), "coordinateTransformations": [
                {"type": "scale", "scale": scale},
                {"type": "translation", "translation": translation},
            ]})
        })
        .collect();
    let d = volume.direction();
    let direction = [d.x_axis.to_array(), d.y_axis.to_array(), d.z_axis.to_array()].concat();
    let mut penumbra = json!({
        "direction": direction,
        "origin_mm": origin.to_array(),
    });
    if volume.modality() != crate::volume::Modality::Other {
        penumbra["modality"] = json!(volume.modality().to_string());
    }
    json!({
        "ome": {"version": "0.5", "multiscales": [{"name": name, "axes": axes, "datasets": datasets, "type": "mean"}]},
        "penumbra": penumbra,
    })
}

/// Writes one OME-Zarr store of `frames` (one per time point, physical
/// values, on `volume`'s geometry) to `path`; an existing `path` only with
/// `overwrite`.
pub fn write(
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    path: &Path,
    overwrite: bool,
) -> Result<Vec<PathBuf>, SaveError> {
    write_with(volume, frames, step_s, path, overwrite, SHARD_ABOVE_CHUNKS)
}

fn write_with(
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    path: &Path,
    overwrite: bool,
    shard_above: u64,
) -> Result<Vec<PathBuf>, SaveError> {
    if !overwrite && std::fs::symlink_metadata(path).is_ok() {
        return Err(SaveError::Exists { path: path.to_path_buf() });
    }
    let (partial, ()) =
        crate::io::save::partial(path, |p| std::fs::create_dir(p)).map_err(|e| SaveError::io(path, e))?;
    let written = write_store(volume, frames, step_s, &partial, path, shard_above);
    let placed = written.and_then(|()| place(&partial, path, overwrite));
    if placed.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    placed.map(|()| vec![path.to_path_buf()])
}

fn write_store(
    volume: &Volume,
    frames: &[&VoxelData],
    step_s: Option<f64>,
    dir: &Path,
    path: &Path,
    shard_above: u64,
) -> Result<(), SaveError> {
    let fail = |e: &dyn std::error::Error| SaveError::io(path, std::io::Error::other(crate::io::error_chain(e)));
    let store = Arc::new(zarrs::filesystem::FilesystemStore::new(dir).map_err(|e| fail(&e))?);
    let coarser = coarser_levels(frames, volume.dims());
    let finest = std::iter::once((frames.to_vec(), volume.dims()));
    let levels = finest.chain(coarser.iter().map(|l| (l.frames.iter().collect::<Vec<_>>(), l.dims)));
    let times = frames.len();
    let name = path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let name = name.trim_end_matches(".zarr").trim_end_matches(".ome").to_string();
    for (l, (level_frames, dims)) in levels.enumerate() {
        let [nx, ny, nz] = dims.map(|n| n as u64);
        let shape: Vec<u64> = if times > 1 { vec![times as u64, nz, ny, nx] } else { vec![nz, ny, nx] };
        let (grid, inner) = layout(&shape, shard_above);
        let names: Vec<&str> = if times > 1 { vec!["t", "z", "y", "x"] } else { vec!["z", "y", "x"] };
        let voxel_type = level_frames[0].voxel_type();
        let array = ArrayBuilder::new(shape.clone(), grid, zarr_type(voxel_type), zero(voxel_type))
            .subchunk_shape(inner)
            .bytes_to_bytes_codecs(vec![Arc::new(ZstdCodec::new(ZSTD_LEVEL, false))])
            .dimension_names(Some(names))
            .build(store.clone(), &format!("/s{l}"))
            .map_err(|e| fail(&e))?;
        array.store_metadata().map_err(|e| fail(&e))?;
        for (t, frame) in level_frames.iter().enumerate() {
            let mut subset: Vec<std::ops::Range<u64>> = vec![0..nz, 0..ny, 0..nx];
            if times > 1 {
                subset.insert(0, t as u64..t as u64 + 1);
            }
            let stored = crate::with_voxels!(frame, |s| array.store_array_subset(&subset, s.as_slice()));
            stored.map_err(|e| fail(&e))?;
        }
    }
    let factors: Vec<[usize; 3]> = std::iter::once([1; 3]).chain(coarser.iter().map(|l| l.factor)).collect();
    let attributes = attributes(volume, &factors, times, step_s, &name);
    let Value::Object(attributes) = attributes else { unreachable!("an object") };
    zarrs::group::GroupBuilder::new()
        .attributes(attributes)
        .build(store, "/")
        .map_err(|e| fail(&e))?
        .store_metadata()
        .map_err(|e| fail(&e))?;
    Ok(())
}

fn zero(t: VoxelType) -> zarrs::array::FillValue {
    zarrs::array::FillValue::new(vec![0; t.size_bytes()])
}

/// Moves the written store into place; what was at `path` (with
/// `overwrite`) is moved aside first and removed only once the new one is
/// there.
fn place(partial: &Path, path: &Path, overwrite: bool) -> Result<(), SaveError> {
    let existed = std::fs::symlink_metadata(path).ok();
    if existed.is_some() && !overwrite {
        return Err(SaveError::Exists { path: path.to_path_buf() });
    }
    let aside = partial.with_extension("old");
    if existed.is_some() {
        std::fs::rename(path, &aside).map_err(|e| SaveError::io(path, e))?;
    }
    if let Err(e) = std::fs::rename(partial, path) {
        if existed.is_some() {
            let _ = std::fs::rename(&aside, path);
        }
        return Err(SaveError::io(path, e));
    }
    match existed {
        Some(m) if m.is_dir() => std::fs::remove_dir_all(&aside).map_err(|e| SaveError::io(&aside, e)),
        Some(_) => std::fs::remove_file(&aside).map_err(|e| SaveError::io(&aside, e)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pyramid_halves_long_axes_until_none_passes_64() {
        assert_eq!(pyramid_dims([64, 10, 1]), [[64, 10, 1]]);
        assert_eq!(pyramid_dims([512, 300, 65]), [[512, 300, 65], [256, 150, 33], [128, 75, 33], [64, 38, 33]]);
    }

    #[test]
    fn many_chunks_are_sharded() {
        assert_eq!(layout(&[3, 40, 100, 100], 512), (vec![1, 40, 64, 64], None));
        let (grid, inner) = layout(&[1000, 1000, 1000], 512);
        assert_eq!((grid, inner), (vec![256, 256, 256], Some(vec![64, 64, 64])));
        let (grid, inner) = layout(&[100, 600, 600], 64);
        assert_eq!((grid, inner), (vec![128, 256, 256], Some(vec![64, 64, 64])));
    }

    #[test]
    fn a_sharded_store_reads_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let dims = [100, 70, 66];
        let values: Vec<i16> = (0..100 * 70 * 66).map(|i| (i % 6007) as i16 - 3000).collect();
        let v = Volume::axis_aligned(dims, VoxelData::I16(values), glam::DVec3::new(0.5, 0.6, 0.7), glam::DVec3::ONE)
            .unwrap();
        let path = dir.path().join("s.ome.zarr");
        write_with(&v, &[v.voxels()], None, &path, false, 4).unwrap();
        let meta = std::fs::read_to_string(path.join("s0/zarr.json")).unwrap();
        assert!(meta.contains("sharding_indexed"), "{meta}");
        let back = crate::io::load(&path, &Default::default()).unwrap();
        assert_eq!((back.voxels(), back.world_from_index()), (v.voxels(), v.world_from_index()));
        assert_eq!(back.levels().0.len(), pyramid_dims(dims).len());
    }
}
