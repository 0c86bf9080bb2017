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
    /// The opacity buffers, bound two at a time with the colour buffer.
    pub opacity: OpacityBuffers,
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
        let opacity = OpacityBuffers::new(device, canvas, &accum_buffer, layouts.occlusion);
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
            opacity,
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
        let (w, h) = (self.canvas.0 + 2 * OPACITY_APRON, self.canvas.1 + 2 * OPACITY_APRON);
        let opacity = w as u64 * h as u64 * 4 * Opacity::ALL.len() as u64;
        accum + output + self.accum_buffer.size() + opacity + self.readback.size()
    }
}

/// The texels of zeros the opacity textures have on each side of the
/// canvas (`OPACITY_APRON` in `shaders/common/occlusion.wgsl`): kernels
/// that reach no farther from the footprint read them without a test.
pub const OPACITY_APRON: u32 = 64;

/// One of the opacity buffers (`shaders/common/occlusion.wgsl`): the two
/// a light pass's dispatches write in turn, the row pass's of a separable blur,
/// and one never written, which a light pass's first step reads as the
/// opacity before it (zero: wgpu clears a texture before its first use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Opacity {
    Zero,
    Even,
    Odd,
    Rows,
}

impl Opacity {
    const ALL: [Opacity; 4] = [Opacity::Zero, Opacity::Even, Opacity::Odd, Opacity::Rows];

    /// The buffer a dispatch writes when the one before it wrote `before`
    /// (`Zero` at a light pass's start), which it reads: another.
    pub fn after(before: Opacity) -> Opacity {
        if before == Opacity::Even { Opacity::Odd } else { Opacity::Even }
    }
}

/// The opacity buffers as R32Float textures of the canvas and the apron,
/// and a bind group for each pair a dispatch reads and writes (with the
/// colour buffer).
pub struct OpacityBuffers {
    groups: [[Option<wgpu::BindGroup>; 4]; 4],
    /// Those the passes write (all but `Zero`).
    written: Vec<wgpu::TextureView>,
}

impl OpacityBuffers {
    fn new(
        device: &wgpu::Device,
        (width, height): (u32, u32),
        accum: &wgpu::Buffer,
        layout: &wgpu::BindGroupLayout,
    ) -> OpacityBuffers {
        let (width, height) = (width + 2 * OPACITY_APRON, height + 2 * OPACITY_APRON);
        let views = Opacity::ALL.map(|o| {
            let usage = match o {
                Opacity::Zero => wgpu::TextureUsages::TEXTURE_BINDING,
                _ => {
                    wgpu::TextureUsages::TEXTURE_BINDING
                        | wgpu::TextureUsages::STORAGE_BINDING
                        | wgpu::TextureUsages::RENDER_ATTACHMENT
                }
            };
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("opacity"),
                    size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::R32Float,
                    usage,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        });
        let group = |read: Opacity, write: Opacity| {
            (read != write && write != Opacity::Zero).then(|| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("occlusion"),
                    layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::TextureView(&views[read as usize]),
                        },
                        wgpu::BindGroupEntry { binding: 1, resource: accum.as_entire_binding() },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::TextureView(&views[write as usize]),
                        },
                    ],
                })
            })
        };
        let groups = Opacity::ALL.map(|read| Opacity::ALL.map(|write| group(read, write)));
        let written = Opacity::ALL.iter().zip(views).filter(|(o, _)| **o != Opacity::Zero).map(|(_, v)| v).collect();
        OpacityBuffers { groups, written }
    }

    /// The buffers the passes write (cleared before a frame's passes).
    pub fn written(&self) -> Vec<&wgpu::TextureView> {
        self.written.iter().collect()
    }

    /// The bind group of a dispatch that reads `read` and writes `write`.
    pub fn group(&self, read: Opacity, write: Opacity) -> &wgpu::BindGroup {
        self.groups[read as usize][write as usize].as_ref().expect("a dispatch writes another buffer than it reads")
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

#[cfg(test)]
mod tests {
    use super::Opacity;

    #[test]
    fn a_dispatch_writes_another_buffer_than_the_one_before_wrote() {
        let mut written = Opacity::Zero;
        for _ in 0..6 {
            let next = Opacity::after(written);
            assert_ne!(next, written, "a dispatch reads and writes one buffer");
            assert!(
                matches!(next, Opacity::Even | Opacity::Odd),
                "{next:?}: the zero and the rows' buffers stay theirs"
            );
            written = next;
        }
    }
}
