//! The GPU side of [`super::bricks`]: the pool texture filled from the
//! volume's pyramid, the page table, and a surface field that fits beside
//! them.

use super::bricks::{self, BRICK, EMPTY, Plan, SLOT};
use super::upload::{GpuVolume, TexelLayout, filled_texture, surface_texture};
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

/// The pool's bytes: slot n holds brick n's level voxels (clamped at the
/// level's edges), one apron voxel each side.
fn pool_data(volume: &Volume, plan: &Plan, grid: [usize; 3], texel: usize) -> Vec<u8> {
    let dims = grid.map(|g| g * SLOT);
    let mut data = vec![0u8; dims[0] * dims[1] * dims[2] * texel];
    let mut levels: Vec<Option<Volume>> = Vec::new();
    for (slot, brick) in plan.bricks.iter().enumerate() {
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
        let at = [slot % grid[0], (slot / grid[0]) % grid[1], slot / (grid[0] * grid[1])].map(|s| s * SLOT);
        for z in 0..SLOT {
            for y in 0..SLOT {
                for x in 0..SLOT {
                    let src: [usize; 3] =
                        std::array::from_fn(|a| (start[a] + [x, y, z][a] as i64).clamp(0, ld[a] as i64 - 1) as usize);
                    let from = (src[0] + ld[0] * (src[1] + ld[1] * src[2])) * texel;
                    let to = ((at[0] + x) + dims[0] * ((at[1] + y) + dims[1] * (at[2] + z))) * texel;
                    data[to..to + texel].copy_from_slice(&bytes[from..from + texel]);
                }
            }
        }
    }
    data
}

/// The page table: per page its brick's slot (x, y, z) and level, or
/// [`EMPTY`] and a value (texel units) that draws nothing there.
fn page_table(plan: &Plan, grid: [usize; 3], values: &ValueBricks, texel_scale: f32) -> Vec<u8> {
    let entries: Vec<[u32; 4]> = plan
        .table
        .iter()
        .enumerate()
        .map(|(page, entry)| match entry {
            Some((slot, level)) => [
                (slot % grid[0]) as u32,
                ((slot / grid[0]) % grid[1]) as u32,
                (slot / (grid[0] * grid[1])) as u32,
                *level,
            ],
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

/// What the bricks hold, for the warning.
fn describe(dims: [usize; 3], plan: &Plan, empty_pages: usize, bytes: u64) -> String {
    let levels = plan.bricks.iter().map(|b| b.level);
    let (finest, coarsest) = (levels.clone().min().unwrap_or(0), levels.max().unwrap_or(0));
    format!(
        "volume {}×{}×{} drawn from {} bricks of {BRICK}³ (levels {finest}–{coarsest}; {empty_pages} of {} pages hold \
         nothing visible) in {} of GPU memory",
        dims[0],
        dims[1],
        dims[2],
        plan.bricks.len(),
        plan.table.len(),
        crate::io::human_bytes(bytes)
    )
}

/// Uploads `volume` as bricks within `budget` bytes, planned for `tf`
/// (what is transparent under it takes no room); `None` where bricks cannot
/// help (an exact-load format, or not even one brick fits).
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
    // Fewer bricks until the pool's grid of slots fits the room.
    let (mut plan, mut grid);
    let mut room_slots = slots;
    loop {
        plan = bricks::plan(&visibility, room_slots);
        grid = pool_grid(plan.bricks.len().max(1), max_dim);
        match grid {
            Some(g) if g.iter().product::<usize>() <= slots => break,
            Some(g) if room_slots > 1 => room_slots -= (g.iter().product::<usize>() - slots).min(room_slots - 1),
            // More bricks than the largest 3D texture holds: as many as it does.
            None if room_slots > (max_dim / SLOT).pow(3) => room_slots = (max_dim / SLOT).pow(3),
            _ => return Ok(None),
        }
    }
    let grid = grid.expect("a grid that fits");

    let pool = filled_texture(
        ctx,
        "brick pool",
        grid.map(|g| g * SLOT),
        layout.format,
        texel,
        &pool_data(volume, &plan, grid, texel),
    )?;
    let table = page_table(&plan, grid, &values, layout.texel_scale);
    let pages_texture = filled_texture(ctx, "page table", pages, wgpu::TextureFormat::Rgba32Uint, 16, &table)?;
    let (surface, _) = surface_texture(ctx, &field)?;
    let pool_bytes = (grid.iter().product::<usize>() * SLOT.pow(3) * texel) as u64;
    let bytes = pool_bytes + table_bytes + surface_bytes;
    let warning = describe(dims, &plan, visibility.visible.iter().filter(|v| !**v).count(), bytes);
    let geometry = VolumeGeometry {
        dims,
        world_from_index: volume.world_from_index(),
        min_spacing_mm: volume.spacing_mm().min_element(),
        value_map: map,
    };
    let gpu = GpuVolume {
        view: pool.create_view(&Default::default()),
        kind: SampleKind::Bricked,
        texel_scale: layout.texel_scale,
        surface,
        geometry,
        bytes,
        exact: false,
        pages: Some(pages_texture.create_view(&Default::default())),
        planned_for: Some(tf.clone()),
    };
    Ok(Some((gpu, vec![warning])))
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
