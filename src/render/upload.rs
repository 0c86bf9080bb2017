//! Volume upload: a 3D texture of the stored values in their own type,
//! downsampled (with a warning) where it exceeds the adapter's limits or memory.

use super::{GpuContext, RenderError, SampleKind};
use crate::frame::{ValueMap, VolumeGeometry};
use crate::volume::{Volume, VoxelType};

pub struct GpuVolume {
    pub view: wgpu::TextureView,
    pub kind: SampleKind,
    pub geometry: VolumeGeometry,
    pub bytes: u64,
}

fn texel_format(t: VoxelType) -> wgpu::TextureFormat {
    use wgpu::TextureFormat as F;
    match t {
        VoxelType::U8 => F::R8Uint,
        VoxelType::I8 => F::R8Sint,
        VoxelType::U16 => F::R16Uint,
        VoxelType::I16 => F::R16Sint,
        VoxelType::U32 => F::R32Uint,
        VoxelType::I32 => F::R32Sint,
        VoxelType::F32 => F::R32Float,
    }
}

/// Bytes per upload call: large volumes go up in slabs, never staged whole.
const SLAB_BYTES: usize = 64 << 20;
/// Do not shrink below this many voxels per axis while retrying after out-of-memory.
const MIN_DIM: usize = 16;

/// Uploads `volume`; returns the texture and what had to be given up.
pub fn upload(ctx: &GpuContext, volume: &Volume) -> Result<(GpuVolume, Vec<String>), RenderError> {
    let mut warnings = Vec::new();
    let max = ctx.limits.max_texture_dimension_3d as usize;
    let dims = volume.dims();
    let mut factors = dims.map(|d| d.div_ceil(max).max(1));
    loop {
        let shrunk;
        let v = if factors == [1, 1, 1] {
            volume
        } else {
            shrunk = volume.downsampled(factors);
            &shrunk
        };
        let d = v.dims();
        if factors != [1, 1, 1] && warnings.is_empty() && dims.iter().any(|&x| x > max) {
            warnings.push(format!(
                "volume {}×{}×{} exceeds the adapter's 3D texture limit of {max}: rendering a {}×{}×{} downsampled copy",
                dims[0], dims[1], dims[2], d[0], d[1], d[2]
            ));
        }
        match create_and_fill(ctx, v) {
            Ok((texture, bytes)) => {
                let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
                let geometry = VolumeGeometry {
                    dims: d,
                    world_from_index: v.world_from_index(),
                    min_spacing_mm: volume.spacing_mm().min_element(),
                    // The original's range: the transfer function applies as on the full volume.
                    value_map: ValueMap::for_volume(volume),
                };
                return Ok((
                    GpuVolume {
                        view,
                        kind: SampleKind::of(v.voxel_type()),
                        geometry,
                        bytes,
                    },
                    warnings,
                ));
            }
            Err(RenderError::OutOfMemory(what)) if d.iter().all(|&x| x >= 2 * MIN_DIM) => {
                factors = factors.map(|f| f * 2);
                warnings.push(format!("out of GPU memory for {what}: retrying at half resolution"));
            }
            Err(e) => return Err(e),
        }
    }
}

fn create_and_fill(ctx: &GpuContext, v: &Volume) -> Result<(wgpu::Texture, u64), RenderError> {
    let d = v.dims();
    let format = texel_format(v.voxel_type());
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("volume"),
        size: wgpu::Extent3d {
            width: d[0] as u32,
            height: d[1] as u32,
            depth_or_array_layers: d[2] as u32,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(RenderError::OutOfMemory(format!(
            "a {}×{}×{} {} texture: {e}",
            d[0],
            d[1],
            d[2],
            v.voxel_type()
        )));
    }
    let bytes = v.voxels().as_bytes();
    let row = d[0] * v.voxel_type().size_bytes();
    let slice = row * d[1];
    let slab = (SLAB_BYTES / slice).max(1);
    for z0 in (0..d[2]).step_by(slab) {
        let n = slab.min(d[2] - z0);
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: 0,
                    y: 0,
                    z: z0 as u32,
                },
                aspect: wgpu::TextureAspect::All,
            },
            &bytes[z0 * slice..(z0 + n) * slice],
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row as u32),
                rows_per_image: Some(d[1] as u32),
            },
            wgpu::Extent3d {
                width: d[0] as u32,
                height: d[1] as u32,
                depth_or_array_layers: n as u32,
            },
        );
    }
    Ok((texture, bytes.len() as u64))
}
