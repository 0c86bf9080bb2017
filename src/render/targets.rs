//! Canvas- and output-sized textures and buffers, recreated when a size changes.

use super::pipelines::OUTPUT_FORMAT;

pub struct Targets {
    /// The output image's size (the view's).
    pub width: u32,
    pub height: u32,
    /// The canvas's (`FramePlan::canvas`): the colour and opacity buffers'.
    pub canvas: (u32, u32),
    /// Light passes the compute colour buffer has room for.
    pub passes: u32,
    /// The render passes' colour (slicing, phong, raycast, mip).
    pub accum: wgpu::TextureView,
    /// The compute passes' colour (mdos, dos): premultiplied RGBA per
    /// pixel, a canvas for each light pass, one after the other.
    pub accum_buffer: wgpu::Buffer,
    /// Three opacity buffers of the canvas's size in f32, one after the other.
    pub occlusion: wgpu::Buffer,
    pub occlusion_bind_group: wgpu::BindGroup,
    pub output: wgpu::Texture,
    pub output_view: wgpu::TextureView,
    pub resolve: wgpu::BindGroup,
    pub readback: wgpu::Buffer,
    pub padded_row: u32,
}

/// What the targets are made with.
pub struct TargetLayouts<'a> {
    pub accum_format: wgpu::TextureFormat,
    pub occlusion: &'a wgpu::BindGroupLayout,
    pub resolve: &'a wgpu::BindGroupLayout,
    pub uniforms: &'a wgpu::Buffer,
}

fn storage_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Targets {
    pub fn new(
        device: &wgpu::Device,
        (width, height): (u32, u32),
        canvas: (u32, u32),
        passes: u32,
        layouts: &TargetLayouts,
    ) -> Targets {
        let texture = |label: &str, (width, height): (u32, u32), format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let pixels = canvas.0 as u64 * canvas.1 as u64;
        let accum = texture(
            "accum",
            canvas,
            layouts.accum_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        let accum_buffer = storage_buffer(device, "accum", 16 * pixels * passes.max(1) as u64);
        // Two opacity buffers ping-ponged, and one for a separable blur's row pass.
        let occlusion = storage_buffer(device, "occlusion", 3 * 4 * pixels);
        let occlusion_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("occlusion"),
            layout: layouts.occlusion,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: occlusion.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: accum_buffer.as_entire_binding() },
            ],
        });
        let output = texture(
            "output",
            (width, height),
            OUTPUT_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let output_view = output.create_view(&wgpu::TextureViewDescriptor::default());
        let resolve = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("resolve"),
            layout: layouts.resolve,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: layouts.uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&accum) },
                wgpu::BindGroupEntry { binding: 2, resource: accum_buffer.as_entire_binding() },
            ],
        });
        let (readback, padded_row) = readback_buffer(device, "readback", width, height);
        Targets {
            width,
            height,
            canvas,
            passes,
            accum,
            accum_buffer,
            occlusion,
            occlusion_bind_group,
            output,
            output_view,
            resolve,
            readback,
            padded_row,
        }
    }

    /// GPU memory held, in bytes.
    pub fn bytes(&self, accum_format: wgpu::TextureFormat) -> u64 {
        let canvas = self.canvas.0 as u64 * self.canvas.1 as u64;
        let accum = canvas * accum_format.block_copy_size(None).unwrap_or(16) as u64;
        let output = self.width as u64 * self.height as u64 * 4;
        accum + output + self.accum_buffer.size() + self.occlusion.size() + self.readback.size()
    }
}

/// A buffer to read an RGBA8 image of `width`×`height` back into, and its
/// rows' length in bytes (padded to wgpu's copy alignment).
pub(super) fn readback_buffer(device: &wgpu::Device, label: &str, width: u32, height: u32) -> (wgpu::Buffer, u32) {
    let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: padded_row as u64 * height as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    (buffer, padded_row)
}
