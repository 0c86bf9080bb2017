//! Volume upload: a 3D texture of the stored values in their own type,
//! downsampled (with a warning) where it exceeds the adapter's limits or memory.

use super::occupancy::Occupancy;
use super::{GpuContext, RenderError, SampleKind};
use crate::frame::{ValueMap, VolumeGeometry};
use crate::shading::SurfaceField;
use crate::volume::{Volume, VoxelType};

pub struct GpuVolume {
    pub view: wgpu::TextureView,
    pub kind: SampleKind,
    /// Stored value per texel unit (a normalised format reads s / (2ⁿ⁻¹ − 1)).
    pub texel_scale: f32,
    /// The surface field weighting gradient specular (R8Unorm, ⌈dims / 2⌉).
    pub surface: wgpu::TextureView,
    pub geometry: VolumeGeometry,
    pub bytes: u64,
    /// Every voxel as the volume holds it: neither downsampled (texture
    /// limit, out of memory) nor a 32-bit integer narrowed to f32.
    pub exact: bool,
    /// Bricked volumes: the pool (`view`), its page table and what it holds
    /// (`None` for a plain texture).
    pub bricks: Option<Box<super::brick_pool::BrickPool>>,
    /// Which bricks can show under the transfer function (`None` for
    /// bricked volumes, whose page table skips their empty pages).
    pub occupancy: Option<Occupancy>,
}

/// How a voxel type goes to the GPU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexelLayout {
    pub format: wgpu::TextureFormat,
    pub kind: SampleKind,
    pub texel_scale: f32,
    /// Converted to f32 while uploading (32-bit integers, or 16-bit ones
    /// where the adapter lacks 16-bit normalised formats).
    pub to_f32: bool,
}

/// Filterable formats where the adapter has them, exact-load formats otherwise.
pub fn texel_layout(t: VoxelType, features: wgpu::Features) -> TexelLayout {
    use wgpu::TextureFormat as F;
    let norm16 = features.contains(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM);
    let float_filter = features.contains(wgpu::Features::FLOAT32_FILTERABLE);
    let filtered = |format, texel_scale| TexelLayout { format, kind: SampleKind::Filtered, texel_scale, to_f32: false };
    let float =
        TexelLayout { format: F::R32Float, kind: SampleKind::Filtered, texel_scale: 1.0, to_f32: t != VoxelType::F32 };
    let exact = |format| TexelLayout { format, kind: SampleKind::exact(t), texel_scale: 1.0, to_f32: false };
    match t {
        VoxelType::U8 => filtered(F::R8Unorm, 255.0),
        VoxelType::I8 => filtered(F::R8Snorm, 127.0),
        VoxelType::U16 if norm16 => filtered(F::R16Unorm, 65535.0),
        VoxelType::I16 if norm16 => filtered(F::R16Snorm, 32767.0),
        _ if float_filter => float,
        VoxelType::U16 => exact(F::R16Uint),
        VoxelType::I16 => exact(F::R16Sint),
        VoxelType::U32 => exact(F::R32Uint),
        VoxelType::I32 => exact(F::R32Sint),
        VoxelType::F32 => exact(F::R32Float),
    }
}

/// Bytes per upload call: large volumes go up in slabs, never staged whole.
const SLAB_BYTES: usize = 64 << 20;
/// Do not shrink below this many voxels per axis while retrying after out-of-memory.
const MIN_DIM: usize = 16;

/// Bytes the textures of a `dims` volume take: its texels and the surface
/// field at half resolution.
fn texture_bytes(dims: [usize; 3], layout: TexelLayout) -> u64 {
    let texel = layout.format.block_copy_size(None).unwrap_or(4) as u64;
    let voxels: u64 = dims.iter().map(|&d| d as u64).product();
    let surface: u64 = dims.iter().map(|&d| d.div_ceil(2) as u64).product();
    voxels * texel + surface
}

/// Downsampling factors (powers of 2 per axis) for textures within
/// `budget` bytes: the axes longer than [`MIN_DIM`] halve together, as in
/// a pyramid, until it fits or none can.
fn budget_factors(dims: [usize; 3], start: [usize; 3], layout: TexelLayout, budget: u64) -> [usize; 3] {
    let mut factors = start;
    loop {
        let d: [usize; 3] = std::array::from_fn(|a| dims[a].div_ceil(factors[a]));
        if texture_bytes(d, layout) <= budget || d.iter().all(|&n| n <= MIN_DIM) {
            return factors;
        }
        factors = std::array::from_fn(|a| if d[a] > MIN_DIM { factors[a] * 2 } else { factors[a] });
    }
}

/// How a volume over its GPU memory budget is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverBudget {
    /// Bricks of the levels the budget allows, none where nothing is
    /// visible ([`super::bricks`]).
    Bricks,
    /// One copy downsampled by the mean that fits.
    Downsampled,
}

/// A budget for the volume's textures and how to keep within it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    pub bytes: u64,
    pub over: OverBudget,
}

/// What the volume of `dims` gave up to fit `budget`: a copy of `d`.
fn downsampled_for_budget(dims: [usize; 3], d: [usize; 3], layout: TexelLayout, budget: u64) -> String {
    format!(
        "volume {}×{}×{} needs {} of GPU memory, over the --gpu-memory budget of {}: rendering a {}×{}×{} copy \
         downsampled by the mean ({})",
        dims[0],
        dims[1],
        dims[2],
        crate::io::human_bytes(texture_bytes(dims, layout)),
        crate::io::human_bytes(budget),
        d[0],
        d[1],
        d[2],
        crate::io::human_bytes(texture_bytes(d, layout))
    )
}

/// Uploads `volume`, within `budget` where given (bricks chosen for `tf`);
/// returns the texture and what had to be given up.
pub fn upload(
    ctx: &GpuContext,
    volume: &Volume,
    budget: Option<Budget>,
    tf: &crate::transfer::TransferFunction,
) -> Result<(GpuVolume, Vec<String>), RenderError> {
    let mut warnings = Vec::new();
    let max = ctx.limits.max_texture_dimension_3d as usize;
    let dims = volume.dims();
    let mut factors = dims.map(|d| d.div_ceil(max).max(1));
    if let Some(Budget { bytes: budget, over }) = budget {
        let layout = texel_layout(volume.voxel_type(), ctx.features);
        let fitted = budget_factors(dims, factors, layout, budget);
        if fitted != factors
            && over == OverBudget::Bricks
            && let Some(bricked) = super::brick_pool::upload(ctx, volume, layout, budget, tf)?
        {
            return Ok(bricked);
        }
        if fitted != factors {
            let d: [usize; 3] = std::array::from_fn(|a| dims[a].div_ceil(fitted[a]));
            warnings.push(downsampled_for_budget(dims, d, layout, budget));
            factors = fitted;
        }
    }
    loop {
        let shrunk;
        let v = if factors == [1, 1, 1] {
            volume
        } else {
            shrunk = volume.downsampled(factors);
            &shrunk
        };
        let d = v.dims();
        if dims.iter().any(|&x| x > max) && !warnings.iter().any(|w| w.contains("texture limit")) {
            warnings.push(format!(
                "volume {}×{}×{} exceeds the adapter's 3D texture limit of {max}: rendering a {}×{}×{} downsampled copy",
                dims[0], dims[1], dims[2], d[0], d[1], d[2]
            ));
        }
        let layout = texel_layout(v.voxel_type(), ctx.features);
        match create_and_fill(ctx, v, layout)
            .and_then(|(t, bytes)| Ok((t, surface_texture(ctx, &SurfaceField::of(v))?, Occupancy::of(ctx, v)?, bytes)))
        {
            Ok((texture, (surface, surface_bytes), occupancy, bytes)) => {
                let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
                let bytes = bytes + surface_bytes + occupancy.bytes();
                let geometry = VolumeGeometry {
                    dims: d,
                    world_from_index: v.world_from_index(),
                    min_spacing_mm: volume.spacing_mm().min_element(),
                    // The original's range: the transfer function applies as on the full volume.
                    value_map: ValueMap::for_volume(volume),
                };
                let narrowed = layout.to_f32 && matches!(v.voxel_type(), VoxelType::U32 | VoxelType::I32);
                let exact = factors == [1, 1, 1] && !narrowed;
                let volume = GpuVolume {
                    view,
                    kind: layout.kind,
                    texel_scale: layout.texel_scale,
                    surface,
                    geometry,
                    bytes,
                    exact,
                    bricks: None,
                    occupancy: Some(occupancy),
                };
                return Ok((volume, warnings));
            }
            Err(RenderError::OutOfMemory(what)) if d.iter().all(|&x| x >= 2 * MIN_DIM) => {
                factors = factors.map(|f| f * 2);
                warnings.push(format!("out of GPU memory for {what}: retrying at half resolution"));
            }
            Err(e) => return Err(e),
        }
    }
}

/// An empty `dims` 3D texture in `format` to sample and fill, or the
/// out-of-memory error naming `what` it was for.
pub(super) fn texture_3d(
    ctx: &GpuContext,
    label: &str,
    what: &str,
    dims: [usize; 3],
    format: wgpu::TextureFormat,
) -> Result<wgpu::Texture, RenderError> {
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: extent(dims),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(RenderError::OutOfMemory(format!("a {}×{}×{} {what}: {e}", dims[0], dims[1], dims[2])));
    }
    Ok(texture)
}

fn extent(dims: [usize; 3]) -> wgpu::Extent3d {
    wgpu::Extent3d { width: dims[0] as u32, height: dims[1] as u32, depth_or_array_layers: dims[2] as u32 }
}

/// [`texture_3d`] filled with `data` in one write (rows of `texel`-byte texels).
pub(super) fn filled_texture(
    ctx: &GpuContext,
    label: &str,
    dims: [usize; 3],
    format: wgpu::TextureFormat,
    texel: usize,
    data: &[u8],
) -> Result<wgpu::Texture, RenderError> {
    let texture = texture_3d(ctx, label, label, dims, format)?;
    ctx.queue.write_texture(
        texture.as_image_copy(),
        data,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some((dims[0] * texel) as u32),
            rows_per_image: Some(dims[1] as u32),
        },
        extent(dims),
    );
    Ok(texture)
}

/// The texture of a surface field (of the uploaded volume, or of a copy
/// that fits a budget), and its bytes.
pub(super) fn surface_texture(ctx: &GpuContext, field: &SurfaceField) -> Result<(wgpu::TextureView, u64), RenderError> {
    let texture = filled_texture(ctx, "surface field", field.dims, wgpu::TextureFormat::R8Unorm, 1, &field.strength)?;
    Ok((texture.create_view(&wgpu::TextureViewDescriptor::default()), field.bytes() as u64))
}

fn create_and_fill(ctx: &GpuContext, v: &Volume, layout: TexelLayout) -> Result<(wgpu::Texture, u64), RenderError> {
    let d = v.dims();
    let texture = texture_3d(ctx, "volume", &format!("{} texture", v.voxel_type()), d, layout.format)?;
    let texel_bytes = if layout.to_f32 { 4 } else { v.voxel_type().size_bytes() };
    let row = d[0] * texel_bytes;
    let slice_voxels = d[0] * d[1];
    let slab = (SLAB_BYTES / (slice_voxels * texel_bytes)).max(1);
    for z0 in (0..d[2]).step_by(slab) {
        let n = slab.min(d[2] - z0);
        let voxels = z0 * slice_voxels..(z0 + n) * slice_voxels;
        let converted: Vec<f32>;
        let data: &[u8] = if layout.to_f32 {
            converted = voxels.map(|i| v.voxels().get_f64(i) as f32).collect();
            bytemuck::cast_slice(&converted)
        } else {
            let size = v.voxel_type().size_bytes();
            &v.voxels().as_bytes()[voxels.start * size..voxels.end * size]
        };
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d { x: 0, y: 0, z: z0 as u32 },
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row as u32),
                rows_per_image: Some(d[1] as u32),
            },
            wgpu::Extent3d { width: d[0] as u32, height: d[1] as u32, depth_or_array_layers: n as u32 },
        );
    }
    Ok((texture, (v.voxel_count() * texel_bytes) as u64))
}
