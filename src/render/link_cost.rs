//! What moving a finished frame into the viewer's window costs the way the
//! viewer does it: read back from the render thread's device (texture →
//! buffer → map → rows copied out) and uploaded again into a texture on
//! the window's device (`write_texture`, as egui-wgpu does for a
//! `TextureHandle::set`). Sharing the window's device would save at most
//! these two; `penumbra bench` measures them (docs/architecture.md).

use super::{GpuContext, RenderError};
use std::time::Instant;

/// Median milliseconds per frame of `width`×`height` RGBA8.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct LinkCost {
    pub width: u32,
    pub height: u32,
    pub read_back_ms: f64,
    pub upload_ms: f64,
}

/// Measures both steps `rounds` times on `ctx` (one device standing in for
/// both: the copies are the same) and takes the medians.
pub fn measure(ctx: &GpuContext, width: u32, height: u32, rounds: usize) -> Result<LinkCost, RenderError> {
    let device = &ctx.device;
    let extent = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("link cost"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let (readback, padded_row) = super::targets::readback_buffer(device, "link cost readback", width, height);
    let pixels: Vec<u8> = (0..width * height * 4).map(|i| (i % 251) as u8).collect();
    let mut frame = vec![0u8; pixels.len()];
    let (mut read_back, mut upload) = (Vec::new(), Vec::new());
    for _ in 0..rounds.max(1) {
        let start = Instant::now();
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &pixels,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(width * 4), rows_per_image: Some(height) },
            extent,
        );
        ctx.queue.submit([]);
        ctx.poll(wgpu::PollType::wait_indefinitely())?;
        upload.push(start.elapsed().as_secs_f64() * 1000.0);

        let start = Instant::now();
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("link cost") });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row),
                    rows_per_image: Some(height),
                },
            },
            extent,
        );
        ctx.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        ctx.map_read(&slice)?;
        {
            let data = slice.get_mapped_range().map_err(|e| ctx.device_error(e))?;
            let row = (width * 4) as usize;
            for (y, dst) in frame.chunks_mut(row).enumerate() {
                let at = y * padded_row as usize;
                dst.copy_from_slice(&data[at..at + row]);
            }
        }
        readback.unmap();
        read_back.push(start.elapsed().as_secs_f64() * 1000.0);
    }
    if frame != pixels {
        return Err(RenderError::Device("the link measurement read back other bytes than it uploaded".into()));
    }
    Ok(LinkCost { width, height, read_back_ms: median(&mut read_back), upload_ms: median(&mut upload) })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
