//! The GPU side of [`super::bricks`]: the pool texture filled from the
//! volume's pyramid, the page table, and a surface field that fits beside
//! them. The pool keeps what each slot holds, so a new plan — another
//! transfer function, another view — uploads only the bricks it adds
//! ([`BrickPool::update`]): bricks stream in as the user looks around.

use super::bricks::{self, BRICK, Brick, EMPTY, Plan, SLOT, Visibility};
use super::upload::{GpuVolume, TexelLayout, filled_texture, surface_texture, texture_3d};
use super::{GpuContext, RenderError, SampleKind};
use crate::frame::{ValueMap, VolumeGeometry};
use crate::reference::ValueBricks;
use crate::transfer::{LUT_SIZE, TransferFunction};
use crate::volume::Volume;

/// Share of the budget the surface field may take (the rest holds bricks).
const SURFACE_SHARE: u64 = 8;

/// Slots per axis for `n` bricks within the adapter's 3D texture limit,
/// as few as can hold them (the pool's memory is the product).
fn pool_grid(n: usize, max_dim: usize) -> Option<[usize; 3]> {
    let per_axis = (max_dim / SLOT).max(1);
    let mut best: Option<[usize; 3]> = None;
    for x in 1..=per_axis.min(n) {
        for y in x..=per_axis.min(n.div_ceil(x)) {
            let z = n.div_ceil(x * y);
            let fits = z <= per_axis;
            let fewer = best.is_none_or(|b| x * y * z < b.iter().product::<usize>());
            if fits && fewer {
                best = Some([x, y, z]);
            }
        }
    }
    best
}

/// Brick `brick`'s texels for its slot: its level's voxels (clamped at the
/// level's edges), one apron voxel each side; `levels` keeps the pyramid's
/// coarser levels as they are first needed.
fn brick_texels(volume: &Volume, levels: &mut Vec<Option<Volume>>, brick: Brick, texel: usize) -> Vec<u8> {
    let l = brick.level as usize;
    if levels.len() <= l {
        levels.resize_with(l + 1, || None);
    }
    let level = match l {
        0 => volume,
        _ => &*levels[l].get_or_insert_with(|| volume.downsampled([1 << l; 3])),
    };
    let (ld, bytes) = (level.dims(), level.voxels().as_bytes());
    // The brick's first voxel in its level: origin pages × BRICK / 2^l.
    let start: [i64; 3] = std::array::from_fn(|a| ((brick.origin[a] * BRICK) >> l) as i64 - 1);
    let mut data = vec![0u8; SLOT.pow(3) * texel];
    for z in 0..SLOT {
        for y in 0..SLOT {
            for x in 0..SLOT {
                let src: [usize; 3] =
                    std::array::from_fn(|a| (start[a] + [x, y, z][a] as i64).clamp(0, ld[a] as i64 - 1) as usize);
                let from = (src[0] + ld[0] * (src[1] + ld[1] * src[2])) * texel;
                let to = (x + SLOT * (y + SLOT * z)) * texel;
                data[to..to + texel].copy_from_slice(&bytes[from..from + texel]);
            }
        }
    }
    data
}

/// The page table: per page its brick's slot (x, y, z) and level, or
/// [`EMPTY`] and a value (texel units) that draws nothing there; `slot_of`
/// gives the pool slot of the plan's brick n.
fn page_table(plan: &Plan, slot_of: &[usize], grid: [usize; 3], values: &ValueBricks, texel_scale: f32) -> Vec<u8> {
    let entries: Vec<[u32; 4]> = plan
        .table
        .iter()
        .enumerate()
        .map(|(page, entry)| match entry.map(|(n, level)| (slot_position(slot_of[n], grid), level)) {
            Some(([x, y, z], level)) => [x as u32, y as u32, z as u32, level],
            None => [(values.range(page).0 / texel_scale).to_bits(), 0, 0, EMPTY],
        })
        .collect();
    bytemuck::cast_slice(&entries).to_vec()
}

/// The surface field of `volume`, from a copy downsampled until the field
/// takes at most `bytes` and fits a 3D texture of `max_dim` (the shader
/// finds its scale from the sizes).
fn surface_within(volume: &Volume, bytes: u64, max_dim: usize) -> crate::shading::SurfaceField {
    let dims = volume.dims();
    let mut factor = 1usize;
    let field = |f: usize| dims.map(|d| d.div_ceil(2 * f));
    while (field(factor).iter().map(|&d| d as u64).product::<u64>() > bytes
        || field(factor).iter().any(|&d| d > max_dim))
        && dims.iter().any(|&d| d > 2 * factor)
    {
        factor *= 2;
    }
    let copy = (factor > 1).then(|| volume.downsampled([factor; 3]));
    crate::shading::SurfaceField::of(copy.as_ref().unwrap_or(volume))
}

/// Where slot `slot` lies in a pool of `grid` slots per axis (x fastest), in slots.
fn slot_position(slot: usize, grid: [usize; 3]) -> [usize; 3] {
    [slot % grid[0], (slot / grid[0]) % grid[1], slot / (grid[0] * grid[1])]
}

/// What the bricks hold (`added` of them just uploaded), for the warning.
fn describe(dims: [usize; 3], plan: &Plan, empty_pages: usize, bytes: u64, added: usize) -> String {
    let levels = plan.bricks.iter().map(|b| b.level);
    let (finest, coarsest) = (levels.clone().min().unwrap_or(0), levels.max().unwrap_or(0));
    format!(
        "volume {}×{}×{} drawn from {} bricks of {BRICK}³ (levels {finest}–{coarsest}; {empty_pages} of {} pages hold \
         nothing visible; {added} uploaded) in {} of GPU memory",
        dims[0],
        dims[1],
        dims[2],
        plan.bricks.len(),
        plan.table.len(),
        crate::io::human_bytes(bytes)
    )
}

/// A volume's bricks on the GPU and what each slot holds.
pub struct BrickPool {
    pool: wgpu::Texture,
    pages: wgpu::Texture,
    pages_view: wgpu::TextureView,
    /// Slots per axis.
    grid: [usize; 3],
    texel: usize,
    texel_scale: f32,
    values: ValueBricks,
    map: ValueMap,
    visibility: Visibility,
    /// The transfer function `visibility` was classified under.
    planned_for: TransferFunction,
    /// Per slot, the brick it holds.
    slots: Vec<Option<Brick>>,
    /// Per page, the level of the brick it reads (`None`: nothing visible).
    page_levels: Vec<Option<u32>>,
    /// The pyramid's coarser levels, made as bricks first need them.
    levels: Vec<Option<Volume>>,
    /// The volume's textures' bytes but the pool's (page table, surface field).
    other_bytes: u64,
    /// The slots of the largest pool the budget allows: the pool holds
    /// fewer where the transfer function it was made for shows less.
    room: usize,
}

impl BrickPool {
    /// The page table's view (binding 8).
    pub fn pages_view(&self) -> &wgpu::TextureView {
        &self.pages_view
    }

    /// The bricks the pool holds.
    pub fn resident(&self) -> Vec<Brick> {
        self.slots.iter().flatten().copied().collect()
    }

    /// The transfer function the bricks were chosen for.
    pub fn planned_for(&self) -> &TransferFunction {
        &self.planned_for
    }

    /// The bricks `volume` (the one uploaded) needs under `tf` where each
    /// needs no finer level than `need` says, within the pool: the bricks
    /// it already holds stay, the others are uploaded into the slots given
    /// back; the page table is written again. Under the same transfer
    /// function a plan that is nowhere finer than what the pool holds (a
    /// coarser view, an interactive frame) leaves it as it is. A
    /// description of what the pool holds where anything changed.
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        volume: &Volume,
        tf: &TransferFunction,
        need: impl Fn(Brick) -> u32,
    ) -> Option<String> {
        let reclassified = self.classify(volume, tf);
        let plan = bricks::plan(&self.visibility, self.slots.len(), need);
        let levels = plan.table.iter().map(|e| e.map(|(_, level)| level));
        let finer_somewhere = levels.clone().zip(&self.page_levels).any(|(new, held)| match (new, held) {
            (Some(new), Some(held)) => new < *held,
            (new, held) => new.is_some() != held.is_some(),
        });
        if !reclassified && !finer_somewhere && !self.page_levels.is_empty() {
            return None;
        }
        self.page_levels = levels.collect();
        let wanted: std::collections::BTreeSet<Brick> = plan.bricks.iter().copied().collect();
        let before = self.slots.iter().flatten().count();
        let mut slot_of_brick: std::collections::BTreeMap<Brick, usize> = std::collections::BTreeMap::new();
        for (slot, held) in self.slots.iter_mut().enumerate() {
            match held {
                Some(b) if wanted.contains(b) => {
                    slot_of_brick.insert(*b, slot);
                }
                _ => *held = None,
            }
        }
        let added: Vec<Brick> = plan.bricks.iter().copied().filter(|b| !slot_of_brick.contains_key(b)).collect();
        let kept = self.slots.iter().flatten().count();
        let free: Vec<usize> = (0..self.slots.len()).filter(|&s| self.slots[s].is_none()).collect();
        debug_assert!(added.len() <= free.len(), "the plan fits the pool");
        for (brick, &slot) in added.iter().zip(&free) {
            self.write_brick(ctx, volume, *brick, slot);
            self.slots[slot] = Some(*brick);
            slot_of_brick.insert(*brick, slot);
        }
        let slot_of: Vec<usize> = plan.bricks.iter().map(|b| slot_of_brick[b]).collect();
        let table = page_table(&plan, &slot_of, self.grid, &self.values, self.texel_scale);
        ctx.queue.write_texture(
            self.pages.as_image_copy(),
            &table,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some((plan.pages[0] * 16) as u32),
                rows_per_image: Some(plan.pages[1] as u32),
            },
            self.pages.size(),
        );
        let changed = !added.is_empty() || kept != before;
        let empty_pages = self.visibility.visible.iter().filter(|v| !**v).count();
        changed.then(|| describe(volume.dims(), &plan, empty_pages, self.bytes(), added.len()))
    }

    /// Pages visible under `tf` (kept until it changes again); whether
    /// they were classified again.
    fn classify(&mut self, volume: &Volume, tf: &TransferFunction) -> bool {
        if *tf == self.planned_for {
            return false;
        }
        let lut = tf.bake(volume.value_range(), LUT_SIZE);
        self.visibility = bricks::visibility(&self.values, &lut, &self.map);
        self.planned_for = tf.clone();
        // What was planned for the old one no longer says what the pool should hold.
        self.page_levels.clear();
        true
    }

    /// Whether `tf`, a transfer function other than the one the pool was
    /// last classified under, shows more than it holds at the finest level
    /// while the budget has room for a larger one (upload the volume again).
    pub fn outgrown(&mut self, volume: &Volume, tf: &TransferFunction) -> bool {
        // The full plan is only made when the transfer function changed, not every frame.
        self.classify(volume, tf) && self.slots.len() < self.room && finest_bricks(&self.visibility) > self.slots.len()
    }

    /// The pool's, the page table's and the surface field's bytes.
    pub fn bytes(&self) -> u64 {
        (self.slots.len() * SLOT.pow(3) * self.texel) as u64 + self.other_bytes
    }

    fn write_brick(&mut self, ctx: &GpuContext, volume: &Volume, brick: Brick, slot: usize) {
        let data = brick_texels(volume, &mut self.levels, brick, self.texel);
        let at = slot_position(slot, self.grid).map(|s| (s * SLOT) as u32);
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.pool,
                mip_level: 0,
                origin: wgpu::Origin3d { x: at[0], y: at[1], z: at[2] },
                aspect: wgpu::TextureAspect::All,
            },
            &data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some((SLOT * self.texel) as u32),
                rows_per_image: Some(SLOT as u32),
            },
            wgpu::Extent3d { width: SLOT as u32, height: SLOT as u32, depth_or_array_layers: SLOT as u32 },
        );
    }
}

/// The grid of the most slots, `n` or fewer, whose product is within `slots`.
fn grid_within(mut n: usize, slots: usize, max_dim: usize) -> Option<[usize; 3]> {
    loop {
        match pool_grid(n, max_dim) {
            Some(g) if g.iter().product::<usize>() <= slots => return Some(g),
            _ if n > 1 => n -= 1,
            _ => return None,
        }
    }
}

/// The bricks of a plan with every visible page at the finest level.
fn finest_bricks(visibility: &Visibility) -> usize {
    bricks::plan(visibility, usize::MAX, |_| 0).bricks.len()
}

/// Uploads `volume` as bricks within `budget` bytes, planned for `tf`
/// (what is transparent under it takes no room) with every visible page
/// as fine as the pool allows (a frame's view refines them further:
/// [`BrickPool::update`]); `None` where bricks cannot help (an exact-load
/// format, or not even one brick fits).
pub fn upload(
    ctx: &GpuContext,
    volume: &Volume,
    layout: TexelLayout,
    budget: u64,
    tf: &TransferFunction,
) -> Result<Option<(GpuVolume, Vec<String>)>, RenderError> {
    if layout.kind != SampleKind::Filtered || layout.to_f32 {
        return Ok(None);
    }
    let texel = volume.voxel_type().size_bytes();
    let dims = volume.dims();
    let pages = dims.map(|d| d.div_ceil(BRICK));
    let table_bytes = (pages.iter().product::<usize>() * 16) as u64;
    let max_dim = ctx.limits.max_texture_dimension_3d as usize;
    let field = surface_within(volume, budget / SURFACE_SHARE, max_dim);
    let surface_bytes = field.bytes() as u64;
    let room = budget.saturating_sub(table_bytes + surface_bytes);
    let slots = (room / (SLOT.pow(3) * texel) as u64) as usize;
    if slots == 0 {
        return Ok(None);
    }
    let values = crate::with_voxels!(volume.voxels(), |v| ValueBricks::of(v, dims, [BRICK; 3]));
    let map = ValueMap::for_volume(volume);
    let lut = tf.bake(volume.value_range(), LUT_SIZE);
    let visibility = bricks::visibility(&values, &lut, &map);
    // As many slots as the room holds (more than the largest 3D texture
    // holds: as many as it does), or fewer where every visible page at the
    // finest level takes fewer, in a grid within the texture limit.
    let Some(full) = grid_within(slots.min((max_dim / SLOT).pow(3)), slots, max_dim) else { return Ok(None) };
    let room = full.iter().product();
    let finest = finest_bricks(&visibility);
    let grid = match grid_within(finest.clamp(1, room), slots, max_dim) {
        Some(g) if g.iter().product::<usize>() >= finest => g,
        _ => full,
    };
    let pool = texture_3d(ctx, "brick pool", "brick pool", grid.map(|g| g * SLOT), layout.format)?;
    let pages_texture = filled_texture(
        ctx,
        "page table",
        pages,
        wgpu::TextureFormat::Rgba32Uint,
        16,
        &vec![0u8; pages.iter().product::<usize>() * 16],
    )?;
    let (surface, _) = surface_texture(ctx, &field)?;
    let mut bricks = BrickPool {
        pool,
        pages_view: pages_texture.create_view(&Default::default()),
        pages: pages_texture,
        grid,
        texel,
        texel_scale: layout.texel_scale,
        values,
        map,
        visibility,
        planned_for: tf.clone(),
        slots: vec![None; grid.iter().product()],
        page_levels: Vec::new(),
        levels: Vec::new(),
        other_bytes: table_bytes + surface_bytes,
        room,
    };
    let warning = bricks.update(ctx, volume, tf, |_| 0);
    // Planned for no view: the first frame's plan replaces it whatever it is.
    bricks.page_levels.clear();
    let geometry = VolumeGeometry {
        dims,
        world_from_index: volume.world_from_index(),
        min_spacing_mm: volume.spacing_mm().min_element(),
        value_map: map,
    };
    let gpu = GpuVolume {
        view: bricks.pool.create_view(&Default::default()),
        kind: SampleKind::Bricked,
        texel_scale: layout.texel_scale,
        surface,
        geometry,
        bytes: bricks.bytes(),
        exact: false,
        bricks: Some(Box::new(bricks)),
        occupancy: None,
    };
    Ok(Some((gpu, warning.into_iter().collect())))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_pool_grid_holds_every_brick_within_the_limit() {
        for n in [1, 2, 7, 8, 9, 13, 100, 1000] {
            let g = super::pool_grid(n, 2048).unwrap();
            let slots: usize = g.iter().product();
            assert!(slots >= n && g.iter().all(|&s| s * super::SLOT <= 2048), "{n}: {g:?}");
            assert!(slots <= n + n / 8 + 1, "{n}: {g:?} wastes {} slots", slots - n);
        }
        assert_eq!(super::pool_grid(1_000_000, 340), None, "10 slots per axis hold 1000 bricks");
    }
}
