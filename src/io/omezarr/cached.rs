//! Reads of a store through a bounded cache of chunk-aligned blocks: what
//! the viewer's slice views read as the user pages through a store larger
//! than memory. Neighbouring slices share blocks, so paging decodes each
//! block once while it stays in the cache; the least recently used go
//! first once the cache holds more than its capacity.

use super::{Region, Store};
use crate::io::{LoadError, LoadOptions};
use crate::volume::{Level, Volume, VoxelData};
use glam::DAffine3;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

/// A block's edge in voxels where the store's chunks are larger (shards
/// commonly hold 64³ inner chunks, read alone) or a multiple of smaller ones.
const BLOCK_EDGE: u64 = 64;

/// One time point and channel of a store, read region by region through
/// the cache.
pub struct CachedStore {
    store: Store,
    /// The time point, channel and network settings every read takes.
    options: LoadOptions,
    capacity_bytes: u64,
    blocks: Mutex<Blocks>,
}

/// The cached blocks by level and block index, each with when it was last used.
#[derive(Default)]
struct Blocks {
    by_key: HashMap<(usize, [usize; 3]), (Arc<VoxelData>, u64)>,
    bytes: u64,
    clock: u64,
    /// Blocks decoded so far (a block read again after eviction counts again).
    decoded: u64,
}

impl CachedStore {
    /// `store`'s time point and channel of `options` (its progress and
    /// cancel dropped: reads are short), caching up to `capacity_bytes`.
    pub fn new(store: Store, options: &LoadOptions, capacity_bytes: u64) -> CachedStore {
        let options = LoadOptions { progress: None, cancel: None, ..options.clone() };
        CachedStore { store, options, capacity_bytes, blocks: Mutex::default() }
    }

    /// Every level's dims and spacing, finest first.
    pub fn levels(&self) -> Vec<Level> {
        self.store.levels()
    }

    pub fn world_from_index(&self, level: usize) -> DAffine3 {
        self.store.world_from_index(level)
    }

    /// How many blocks were decoded from the store so far.
    pub fn blocks_decoded(&self) -> u64 {
        self.lock().decoded
    }

    /// The bytes the cache holds now.
    pub fn cached_bytes(&self) -> u64 {
        self.lock().bytes
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Blocks> {
        self.blocks.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The voxels of `region` of `level` as a volume (as [`Store::read`]),
    /// from cached blocks where it can.
    pub fn read(&self, level: usize, region: &Region) -> Result<Volume, LoadError> {
        let dims = self.store.checked_region(level, region, &self.options)?;
        let full = self.store.level_dims(level);
        let edge = self.block_edges(level);
        let mut voxels = VoxelData::zeroed(self.store.image.voxel_type.kept(), dims.iter().product());
        let size = voxels.voxel_type().size_bytes();
        let blocks = |axis: usize| region[axis].start / edge[axis]..(region[axis].end - 1) / edge[axis] + 1;
        for bz in blocks(2) {
            for by in blocks(1) {
                for bx in blocks(0) {
                    let index = [bx, by, bz];
                    let block_region: Region =
                        std::array::from_fn(|a| index[a] * edge[a]..((index[a] + 1) * edge[a]).min(full[a]));
                    let block = self.block(level, index, &block_region)?;
                    copy_overlap(&block, &block_region, &mut voxels, region, size);
                }
            }
        }
        self.store.volume(level, region, voxels, &self.options)
    }

    /// The voxels a plane through `point_mm` along `normal` (and `half_mm`
    /// either side, for a slab) samples, with the level they come from:
    /// the finest level below `coarser_than` whose blocks under the plane
    /// fit in the cache (a plane of a level too wide for it would evict
    /// its own blocks). `None` where the plane misses the volume or no
    /// such level is small enough.
    pub fn plane(
        &self,
        point_mm: glam::DVec3,
        normal: glam::DVec3,
        half_mm: f64,
        coarser_than: usize,
    ) -> Option<Result<(Volume, usize), LoadError>> {
        let levels = self.levels();
        (0..coarser_than.min(levels.len())).find_map(|level| {
            let dims = levels[level].dims;
            let region = crate::mpr::plane_region(dims, self.world_from_index(level), point_mm, normal, half_mm)?;
            let edge = self.block_edges(level);
            let size = self.store.image.voxel_type.kept().size_bytes() as u64;
            let block_bytes: u64 = (0..3)
                .map(|a| {
                    let (first, end) = (region[a].start / edge[a] * edge[a], region[a].end.div_ceil(edge[a]) * edge[a]);
                    (end.min(dims[a]) - first) as u64
                })
                .product::<u64>()
                * size;
            (block_bytes <= self.capacity_bytes).then(|| self.read(level, &region).map(|v| (v, level)))
        })
    }

    /// A block's edges along x, y, z on `level`: the chunks' where they
    /// are [`BLOCK_EDGE`] or more (then [`BLOCK_EDGE`]), else the most
    /// whole chunks within it.
    fn block_edges(&self, level: usize) -> [usize; 3] {
        self.store.space_chunks(level).map(|c| {
            let edge = if c >= BLOCK_EDGE { BLOCK_EDGE } else { c * (BLOCK_EDGE / c) };
            edge as usize
        })
    }

    /// Block `index` of `level` (voxels `region`), decoded once while cached.
    fn block(&self, level: usize, index: [usize; 3], region: &Region) -> Result<Arc<VoxelData>, LoadError> {
        let key = (level, index);
        {
            let mut blocks = self.lock();
            blocks.clock += 1;
            let now = blocks.clock;
            if let Some((voxels, used)) = blocks.by_key.get_mut(&key) {
                *used = now;
                return Ok(voxels.clone());
            }
        }
        // Decoded without the lock held.
        let voxels = Arc::new(self.store.read_voxels(level, region, &self.options)?);
        let mut blocks = self.lock();
        let bytes = voxels.as_bytes().len() as u64;
        blocks.decoded += 1;
        blocks.clock += 1;
        let now = blocks.clock;
        if blocks.by_key.insert(key, (voxels.clone(), now)).is_none() {
            blocks.bytes += bytes;
        }
        while blocks.bytes > self.capacity_bytes && blocks.by_key.len() > 1 {
            let oldest = blocks.by_key.iter().min_by_key(|(_, (_, used))| *used).map(|(k, _)| *k);
            let Some((gone, _)) = oldest.and_then(|k| blocks.by_key.remove(&k)) else { break };
            blocks.bytes -= gone.as_bytes().len() as u64;
        }
        Ok(voxels)
    }
}

/// Copies the voxels `block` (of `block_region`) shares with `region` into
/// `out` (of `region`), x runs at a time; `size`: bytes per voxel.
fn copy_overlap(block: &VoxelData, block_region: &Region, out: &mut VoxelData, region: &Region, size: usize) {
    let overlap: Region =
        std::array::from_fn(|a| block_region[a].start.max(region[a].start)..block_region[a].end.min(region[a].end));
    if overlap.iter().any(|r| r.is_empty()) {
        return;
    }
    let width = |r: &Region, a: usize| r[a].end - r[a].start;
    let at = |r: &Region, x: usize, y: usize, z: usize| {
        ((z - r[2].start) * width(r, 1) + (y - r[1].start)) * width(r, 0) + (x - r[0].start)
    };
    let run = width(&overlap, 0) * size;
    let (from, to) = (block.as_bytes(), out.as_bytes_mut());
    for z in overlap[2].clone() {
        for y in overlap[1].clone() {
            let (a, b) = (at(block_region, overlap[0].start, y, z) * size, at(region, overlap[0].start, y, z) * size);
            to[b..b + run].copy_from_slice(&from[a..a + run]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::omezarr::Location;

    /// A store of 100×70×66 distinct values in 64³ chunks (2×2×2 blocks).
    fn fixture(dir: &std::path::Path) -> (Store, LoadOptions) {
        let path = dir.join("blocks.ome.zarr");
        if !path.exists() {
            let values: Vec<i16> = (0..100 * 70 * 66).map(|i| (i % 6007) as i16 - 3000).collect();
            let v = Volume::axis_aligned([100, 70, 66], VoxelData::I16(values), glam::DVec3::ONE, glam::DVec3::ZERO)
                .unwrap();
            super::super::write(&v, &[v.voxels()], None, &path, false).unwrap();
        }
        let options = LoadOptions::default();
        (Store::open(&Location::Folder(path), &options).unwrap(), options)
    }

    /// Regions across block borders read the store's own voxels and
    /// geometry; read again, nothing is decoded; over capacity the least
    /// recently used blocks go, and a block read again is decoded again.
    #[test]
    fn cached_reads_are_the_stores_and_stay_within_capacity() {
        let dir = tempfile::tempdir().unwrap();
        let fixture = || fixture(dir.path());
        let (store, options) = fixture();
        let dims = store.levels()[0].dims;
        let whole = store.read(0, None, &options).unwrap();
        let edges = CachedStore::new(fixture().0, &options, u64::MAX).block_edges(0);
        assert_eq!(edges, [64; 3]);
        let cached = CachedStore::new(store, &options, u64::MAX);
        let regions: [Region; 3] = [
            [0..dims[0], 0..dims[1], 0..dims[2]],
            [3..dims[0] - 2, 5..dims[1].min(70), 1..dims[2] - 1],
            [dims[0] - 1..dims[0], 0..1, dims[2] / 2..dims[2] / 2 + 1],
        ];
        for region in &regions {
            let expected = fixture().0.read(0, Some(region.clone()), &options).unwrap();
            let got = cached.read(0, region).unwrap();
            assert_eq!(got.voxels(), expected.voxels(), "{region:?}");
            assert_eq!(got.dims(), expected.dims());
            assert_eq!(got.world_from_index(), expected.world_from_index());
        }
        let after_first = cached.blocks_decoded();
        let blocks: usize = (0..3).map(|a| dims[a].div_ceil(edges[a])).product();
        assert_eq!(after_first, blocks as u64, "every block once (edges {edges:?})");
        let again = fixture().0.read(0, Some(regions[1].clone()), &options).unwrap();
        assert_eq!(cached.read(0, &regions[1]).unwrap().voxels(), again.voxels());
        assert_eq!(cached.blocks_decoded(), after_first, "read again from the cache");

        // Room for about one block: the cache never holds much more than that.
        let (store, _) = fixture();
        let one_block = (edges.iter().product::<usize>() * whole.voxel_type().size_bytes()) as u64;
        let small = CachedStore::new(store, &options, one_block);
        assert_eq!(small.read(0, &regions[0]).unwrap().voxels(), whole.voxels());
        assert!(small.cached_bytes() <= one_block, "{} bytes cached", small.cached_bytes());
        let decoded = small.blocks_decoded();
        small.read(0, &regions[0]).unwrap();
        assert!(small.blocks_decoded() > decoded, "evicted blocks are decoded again");
    }

    #[test]
    fn a_region_outside_the_level_is_refused_with_the_store_named() {
        let dir = tempfile::tempdir().unwrap();
        let (store, options) = fixture(dir.path());
        let dims = store.levels()[0].dims;
        let cached = CachedStore::new(store, &options, 1 << 20);
        let e = cached.read(0, &[0..dims[0] + 1, 0..1, 0..1]).unwrap_err().to_string();
        assert!(e.contains("blocks.ome.zarr") && e.contains("not inside"), "{e}");
    }
}
