//! Empty-space skipping on the GPU: per brick of [`CELLS`]³ cells of the
//! uploaded volume, whether a sample inside can be visible under the
//! current transfer function ([`ValueBricks`] classified, as the CPU
//! renderer skips), as an R8Uint 3D texture the shaders test before they
//! sample (`may_show`, shaders/common/volume.wgsl).
//!
//! Exact: a sample in a transparent brick has opacity 0, which adds nothing
//! to the colour or to the occlusion buffer, so skipping it leaves the
//! image as it was (`tests/shader_variants.rs` compares with no skipping).

use super::upload::filled_texture;
use super::{GpuContext, RenderError};
use crate::frame::ValueMap;
use crate::reference::ValueBricks;
use crate::volume::Volume;

/// Cells per brick edge. Keep in sync with `OCCUPANCY_CELLS` in
/// shaders/common/volume.wgsl.
pub const CELLS: usize = 8;

/// Table entries either side of a brick's value range that count as
/// reached: the GPU's sample may stray a rounding outside the range its
/// voxels span (a normalised texel scaled back, the sampler's weights in
/// float giving a voxel beyond the cell a weight of ~1e-7), which could
/// tip it into the next entry.
const MARGIN_ENTRIES: usize = 1;

/// The occupancy texture and what it is classified from.
pub struct Occupancy {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    values: ValueBricks,
}

impl Occupancy {
    /// The bricks of the volume as uploaded (`volume`: the texture's
    /// voxels, a downsampled copy where the original did not fit), every
    /// brick shown until [`Occupancy::classify`].
    pub fn of(ctx: &GpuContext, volume: &Volume) -> Result<Occupancy, RenderError> {
        let dims = volume.dims();
        let values = crate::with_voxels!(volume.voxels(), |v| ValueBricks::of(v, dims, [CELLS; 3]));
        let bricks = values.bricks();
        let shown = vec![1u8; bricks.iter().product()];
        let texture = filled_texture(ctx, "occupancy", bricks, wgpu::TextureFormat::R8Uint, 1, &shown)?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Occupancy { texture, view, values })
    }

    /// Marks the bricks where a sample can be visible under `lut` (the
    /// baked colour table) with `map`, and returns how many cannot. A
    /// table entry beside a brick's range counts too (`MARGIN_ENTRIES`).
    pub fn classify(&self, queue: &wgpu::Queue, lut: &[[f32; 4]], map: &ValueMap) -> usize {
        let occupancy = self.values.classify_with_margin(lut, map, MARGIN_ENTRIES);
        let shown: Vec<u8> = occupancy.visible_bricks().iter().map(|&v| v as u8).collect();
        write(queue, &self.texture, &shown);
        shown.iter().filter(|&&v| v == 0).count()
    }

    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// The texture's bytes on the GPU.
    pub fn bytes(&self) -> u64 {
        let size = self.texture.size();
        size.width as u64 * size.height as u64 * size.depth_or_array_layers as u64
    }
}

/// One brick that shows everywhere (the shaders clamp to the texture): for
/// volumes drawn from bricks, whose page table skips their empty pages,
/// and for frames drawn without skipping.
pub fn everywhere(device: &wgpu::Device, queue: &wgpu::Queue) -> wgpu::TextureView {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("occupancy everywhere"),
        size: wgpu::Extent3d { width: 1, height: 1, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format: wgpu::TextureFormat::R8Uint,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    write(queue, &texture, &[1]);
    texture.create_view(&wgpu::TextureViewDescriptor::default())
}

fn write(queue: &wgpu::Queue, texture: &wgpu::Texture, shown: &[u8]) {
    let size = texture.size();
    let layout =
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(size.width), rows_per_image: Some(size.height) };
    queue.write_texture(texture.as_image_copy(), shown, layout, size);
}
