//! The `Renderer`: long-lived pipelines, textures and buffers; a frame is
//! drawn from a plain [`FrameParams`] value.

use super::pipelines::{self, OUTPUT_FORMAT, VolumePipelines};
use super::upload::{GpuVolume, upload};
use super::{FrameUniforms, GpuContext, RenderError, SampleKind, kernel_arrays};
use crate::frame::{FrameParams, FramePlan, Mode};
use crate::transfer::{LUT_SIZE, TransferFunction};
use crate::volume::Volume;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// A rendered frame read back from the GPU.
pub struct RenderedFrame {
    pub image: image::RgbaImage,
    /// From submission until the image was in host memory.
    pub gpu_time: Duration,
    pub slices: u32,
    pub warnings: Vec<String>,
}

/// Viewport-sized textures, recreated when the size changes.
struct Targets {
    width: u32,
    height: u32,
    accum: wgpu::TextureView,
    /// Two opacity buffers of width × height f32, one after the other.
    occlusion: wgpu::Buffer,
    occlusion_bind_group: wgpu::BindGroup,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    resolve: wgpu::BindGroup,
    readback: wgpu::Buffer,
    padded_row: u32,
}

pub struct Renderer {
    ctx: GpuContext,
    accum_format: wgpu::TextureFormat,
    occlusion_layout: wgpu::BindGroupLayout,
    resolve_layout: wgpu::BindGroupLayout,
    resolve_pipeline: wgpu::RenderPipeline,
    pipelines: HashMap<SampleKind, VolumePipelines>,
    uniforms: wgpu::Buffer,
    /// Trilinear, clamped to the edge texels (filtered volumes).
    sampler: wgpu::Sampler,
    lut: wgpu::Buffer,
    taps: wgpu::Buffer,
    ranges: wgpu::Buffer,
    volume: Option<GpuVolume>,
    frame_bind_group: Option<wgpu::BindGroup>,
    targets: Option<Targets>,
    transfer: Option<TransferFunction>,
}

fn buffer(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: usage | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Renderer {
    pub fn new(ctx: GpuContext) -> Renderer {
        let device = &ctx.device;
        // Float32 blending keeps the colour sum exact enough to match the
        // CPU reference; without it the sum is kept in half floats.
        let accum_format = if ctx.features.contains(wgpu::Features::FLOAT32_BLENDABLE) {
            wgpu::TextureFormat::Rgba32Float
        } else {
            wgpu::TextureFormat::Rgba16Float
        };
        let occlusion_layout = pipelines::occlusion_layout(device);
        let resolve_layout = pipelines::resolve_layout(device);
        let resolve_pipeline = pipelines::resolve_pipeline(device, &resolve_layout);
        let storage = wgpu::BufferUsages::STORAGE;
        Renderer {
            uniforms: buffer(device, "frame", size_of::<FrameUniforms>() as u64, wgpu::BufferUsages::UNIFORM),
            lut: buffer(device, "lut", (LUT_SIZE * 16) as u64, storage),
            sampler: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("volume"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            }),
            taps: buffer(device, "taps", 1024 * 16, storage),
            ranges: buffer(device, "kernel ranges", 1024 * 8, storage),
            accum_format,
            occlusion_layout,
            resolve_layout,
            resolve_pipeline,
            pipelines: HashMap::new(),
            volume: None,
            frame_bind_group: None,
            targets: None,
            transfer: None,
            ctx,
        }
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Bytes of GPU memory held for the volume and the viewport targets.
    pub fn gpu_bytes(&self) -> u64 {
        let volume = self.volume.as_ref().map_or(0, |v| v.bytes);
        let targets = self.targets.as_ref().map_or(0, |t| {
            let px = t.width as u64 * t.height as u64;
            px * (self.accum_format.block_copy_size(None).unwrap_or(16) as u64 + 4)
                + t.occlusion.size()
                + t.readback.size()
        });
        volume + targets + self.lut.size() + self.taps.size() + self.ranges.size()
    }

    /// Uploads a volume (replacing the previous one); returns warnings such
    /// as a downsampling to fit the adapter.
    pub fn set_volume(&mut self, volume: &Volume) -> Result<Vec<String>, RenderError> {
        self.volume = None;
        self.frame_bind_group = None;
        let (gpu, warnings) = upload(&self.ctx, volume)?;
        let kind = gpu.kind;
        if !self.pipelines.contains_key(&kind) {
            let p = VolumePipelines::new(&self.ctx.device, kind, self.accum_format, &self.occlusion_layout);
            self.pipelines.insert(kind, p);
        }
        self.volume = Some(gpu);
        let tf = self
            .transfer
            .clone()
            .unwrap_or_else(|| TransferFunction::default_for(volume.modality(), volume.value_range()));
        self.set_transfer_function(&tf, volume.value_range());
        Ok(warnings)
    }

    /// Bakes `tf` over `range` (the volume's physical value range).
    pub fn set_transfer_function(&mut self, tf: &TransferFunction, range: crate::volume::ValueRange) {
        let lut = tf.bake(range, LUT_SIZE);
        self.ctx.queue.write_buffer(&self.lut, 0, bytemuck::cast_slice(&lut));
        self.transfer = Some(tf.clone());
    }

    /// The plan the next frame with `params` would be drawn from.
    pub fn plan(&self, params: &FrameParams) -> Result<FramePlan, RenderError> {
        let volume = self.volume.as_ref().ok_or(RenderError::NoVolume)?;
        Ok(FramePlan::new(&volume.geometry, params))
    }

    /// Renders one frame and reads it back.
    pub fn render(&mut self, params: &FrameParams) -> Result<RenderedFrame, RenderError> {
        let plan = self.plan(params)?;
        let start = Instant::now();
        self.submit(&plan, true)?;
        let image = self.read_back()?;
        Ok(RenderedFrame { image, gpu_time: start.elapsed(), slices: plan.slice_count, warnings: plan.warnings })
    }

    /// Renders one frame and waits for the GPU to finish, without reading
    /// the image back (for benchmarks: the viewer does not read back either).
    pub fn render_and_wait(&mut self, params: &FrameParams) -> Result<Duration, RenderError> {
        let plan = self.plan(params)?;
        let start = Instant::now();
        self.submit(&plan, false)?;
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(start.elapsed())
    }

    fn submit(&mut self, plan: &FramePlan, copy_out: bool) -> Result<(), RenderError> {
        self.prepare(plan);
        let mut encoder =
            self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.encode(&mut encoder, plan);
        if copy_out {
            let t = self.targets.as_ref().expect("prepared");
            encoder.copy_texture_to_buffer(
                t.output.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &t.readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(t.padded_row),
                        rows_per_image: Some(t.height),
                    },
                },
                wgpu::Extent3d { width: t.width, height: t.height, depth_or_array_layers: 1 },
            );
        }
        self.ctx.queue.submit([encoder.finish()]);
        Ok(())
    }

    /// Writes the plan's uniforms and kernels; sizes the targets.
    fn prepare(&mut self, plan: &FramePlan) {
        let (w, h) = (plan.view.width, plan.view.height);
        if self.targets.as_ref().is_none_or(|t| (t.width, t.height) != (w, h)) {
            self.targets = Some(self.create_targets(w, h));
        }
        let queue = &self.ctx.queue;
        queue.write_buffer(
            &self.uniforms,
            0,
            bytemuck::bytes_of(&FrameUniforms::new(plan, self.volume.as_ref().map_or(1.0, |v| v.texel_scale))),
        );
        let (taps, ranges) = kernel_arrays(plan);
        let (tap_bytes, range_bytes) = ((taps.len() * 16) as u64, (ranges.len() * 8) as u64);
        if tap_bytes > self.taps.size() || range_bytes > self.ranges.size() || self.frame_bind_group.is_none() {
            let device = &self.ctx.device;
            let storage = wgpu::BufferUsages::STORAGE;
            if tap_bytes > self.taps.size() {
                self.taps = buffer(device, "taps", tap_bytes.next_power_of_two(), storage);
            }
            if range_bytes > self.ranges.size() {
                self.ranges = buffer(device, "kernel ranges", range_bytes.next_power_of_two(), storage);
            }
            self.frame_bind_group = Some(self.create_frame_bind_group());
        }
        queue.write_buffer(&self.taps, 0, bytemuck::cast_slice(&taps));
        queue.write_buffer(&self.ranges, 0, bytemuck::cast_slice(&ranges));
    }

    fn create_frame_bind_group(&self) -> wgpu::BindGroup {
        let volume = self.volume.as_ref().expect("a volume is set");
        let layout = &self.pipelines[&volume.kind].frame_layout;
        let mut entries = vec![
            wgpu::BindGroupEntry { binding: 0, resource: self.uniforms.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&volume.view) },
            wgpu::BindGroupEntry { binding: 2, resource: self.lut.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: self.taps.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 4, resource: self.ranges.as_entire_binding() },
        ];
        if volume.kind == SampleKind::Filtered {
            entries.push(wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(&self.sampler) });
        }
        self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout,
            entries: &entries,
        })
    }

    fn create_targets(&self, width: u32, height: u32) -> Targets {
        let device = &self.ctx.device;
        let texture = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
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
        let attach_and_read = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let view = |t: wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        let accum = view(texture("accum", self.accum_format, attach_and_read));
        let occlusion = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("occlusion"),
            size: 2 * 4 * width as u64 * height as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let occlusion_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("occlusion"),
            layout: &self.occlusion_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: occlusion.as_entire_binding() }],
        });
        let output =
            texture("output", OUTPUT_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let output_view = output.create_view(&wgpu::TextureViewDescriptor::default());
        let resolve = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("resolve"),
            layout: &self.resolve_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&accum) },
            ],
        });
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row as u64 * height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Targets {
            width,
            height,
            accum,
            occlusion,
            occlusion_bind_group,
            output,
            output_view,
            resolve,
            readback,
            padded_row,
        }
    }

    /// Records the frame's passes: the mode's passes into the colour buffer,
    /// then the resolve into the output texture.
    fn encode(&self, encoder: &mut wgpu::CommandEncoder, plan: &FramePlan) {
        let t = self.targets.as_ref().expect("prepared");
        let volume = self.volume.as_ref().expect("a volume is set");
        let p = &self.pipelines[&volume.kind];
        let frame = self.frame_bind_group.as_ref().expect("prepared");
        let clear =
            wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store };
        let keep = wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store };
        let attachment =
            |view, ops| Some(wgpu::RenderPassColorAttachment { view, depth_slice: None, resolve_target: None, ops });
        let pass = |encoder: &mut wgpu::CommandEncoder, attachments: &[Option<wgpu::RenderPassColorAttachment>]| {
            encoder
                .begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: None,
                    color_attachments: attachments,
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                })
                .forget_lifetime()
        };
        let drawable = !plan.footprint.is_empty();
        match plan.params.mode {
            Mode::Mdos | Mode::Dos => {
                // Both opacity buffers start at zero; outside the footprint they stay so.
                encoder.clear_buffer(&t.occlusion, 0, None);
                pass(encoder, &[attachment(&t.accum, clear)]);
                if drawable {
                    // One pass per slice: slice i reads the opacity slice i − 1 wrote.
                    for i in 0..plan.slice_count {
                        let mut rp = pass(encoder, &[attachment(&t.accum, keep)]);
                        rp.set_pipeline(&p.occlusion);
                        rp.set_bind_group(0, frame, &[]);
                        rp.set_bind_group(1, &t.occlusion_bind_group, &[]);
                        rp.draw(0..6, i..i + 1);
                    }
                }
            }
            mode => {
                let mut rp = pass(encoder, &[attachment(&t.accum, clear)]);
                if drawable {
                    let (pipeline, instances) = match mode {
                        Mode::Slicing | Mode::Phong => (&p.slice, plan.slice_count),
                        Mode::Raycast => (&p.raycast, 1),
                        _ => (&p.mip, 1),
                    };
                    rp.set_pipeline(pipeline);
                    rp.set_bind_group(0, frame, &[]);
                    // Instances are blended in order: slice 0, the nearest, first.
                    rp.draw(0..6, 0..instances);
                }
            }
        }
        let mut rp = pass(encoder, &[attachment(&t.output_view, clear)]);
        rp.set_pipeline(&self.resolve_pipeline);
        rp.set_bind_group(0, &t.resolve, &[]);
        rp.draw(0..3, 0..1);
    }

    fn read_back(&self) -> Result<image::RgbaImage, RenderError> {
        let t = self.targets.as_ref().expect("prepared");
        let slice = t.readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| RenderError::Device(e.to_string()))?;
        receiver
            .recv()
            .map_err(|e| RenderError::Device(e.to_string()))?
            .map_err(|e| RenderError::Device(e.to_string()))?;
        let mut image = image::RgbaImage::new(t.width, t.height);
        {
            let data = slice.get_mapped_range().map_err(|e| RenderError::Device(e.to_string()))?;
            let row = (t.width * 4) as usize;
            for (y, dst) in image.chunks_mut(row).enumerate() {
                let start = y * t.padded_row as usize;
                dst.copy_from_slice(&data[start..start + row]);
            }
        }
        t.readback.unmap();
        Ok(image)
    }
}
