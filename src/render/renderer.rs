//! The `Renderer`: long-lived pipelines, textures and buffers; a frame is
//! drawn from a plain [`FrameParams`] value.

use super::occupancy;
use super::passes::{PassInputs, encode};
use super::pipelines::{self, Variant, VolumePipelines};
use super::reslice::Reslicer;
use super::targets::{TargetLayouts, Targets};
use super::uniforms::{KERNEL_BLOCK_BYTES, MAX_LIGHT_PASSES};
use super::upload::{Budget, GpuVolume, OverBudget, upload};
use super::{FrameUniforms, GpuContext, RenderError, SampleKind, kernel_arrays, kernel_blocks};
use crate::frame::{FrameParams, FramePlan, MAX_SLICES};
use crate::mpr::{ResliceRequest, SliceValues};
use crate::transfer::{GRADIENT_TABLE_SIZE, GradientTable, LUT_SIZE, TransferFunction};
use crate::volume::{ValueRange, Volume};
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

pub struct Renderer {
    ctx: GpuContext,
    accum_format: wgpu::TextureFormat,
    occlusion_layout: wgpu::BindGroupLayout,
    resolve_layout: wgpu::BindGroupLayout,
    resolve_texture: wgpu::RenderPipeline,
    resolve_buffer: wgpu::RenderPipeline,
    pipelines: HashMap<SampleKind, VolumePipelines>,
    uniforms: wgpu::Buffer,
    /// Trilinear, clamped to the edge texels (filtered volumes).
    sampler: wgpu::Sampler,
    lut: wgpu::Buffer,
    taps: wgpu::Buffer,
    ranges: wgpu::Buffer,
    /// Step indices over the light passes for the occlusion dispatches, one
    /// per `pass_info_stride` bytes (written once), and the frame's kernel
    /// blocks (`kernel_blocks`), bound together as `pass_info`.
    pass_info_buffer: wgpu::Buffer,
    pass_info_stride: u32,
    kernel_blocks: wgpu::Buffer,
    pass_info: wgpu::BindGroup,
    /// The current frame's kernel block per step ([`super::KernelBlocks`]).
    kernel_offsets: Vec<Option<u32>>,
    volume: Option<GpuVolume>,
    frame_bind_group: Option<wgpu::BindGroup>,
    targets: Option<Targets>,
    transfer: Option<TransferFunction>,
    /// The transfer function's gradient-opacity table, when it has one
    /// (stored after the colour table in `lut`).
    gradient_opacity: Option<GradientTable>,
    reslicer: Reslicer,
    /// Pipelines specialised per kind of frame (else the general ones).
    specialised: bool,
    /// Samples skipped in bricks that cannot show (`GpuVolume::occupancy`),
    /// else tested against [`Renderer::everywhere`], which shows everywhere.
    skip_empty: bool,
    everywhere: wgpu::TextureView,
    /// The bricks of the volume that cannot show under the transfer
    /// function (`None`: no occupancy, a bricked volume).
    transparent_bricks: Option<usize>,
    /// The most bytes the volume's textures may take (`--gpu-memory`) and
    /// how to keep within them; `None`: as much as the adapter allows.
    volume_budget: Option<Budget>,
    /// A bricked volume planned for another transfer function than the
    /// current one: upload it again before drawing.
    stale_bricks: bool,
}

/// The pass info's bind group: a step's index and its kernel's block.
fn pass_info_group(device: &wgpu::Device, indices: &wgpu::Buffer, blocks: &wgpu::Buffer) -> wgpu::BindGroup {
    let binding = |binding, buffer, size| wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer,
            offset: 0,
            size: wgpu::BufferSize::new(size),
        }),
    };
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("pass info"),
        layout: &pipelines::pass_info_layout(device),
        entries: &[binding(0, indices, 16), binding(1, blocks, KERNEL_BLOCK_BYTES)],
    })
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
        let (resolve_texture, resolve_buffer) = pipelines::resolve_pipelines(device, &resolve_layout);
        let storage = wgpu::BufferUsages::STORAGE;
        // Every step's index (over the light passes, `passes::encode`) at
        // its own aligned offset, written once.
        let stride = ctx.limits.min_uniform_buffer_offset_alignment.max(16);
        let indices: Vec<u8> = (0..MAX_LIGHT_PASSES * MAX_SLICES)
            .flat_map(|i| {
                let mut entry = vec![0u8; stride as usize];
                entry[..4].copy_from_slice(&i.to_ne_bytes());
                entry
            })
            .collect();
        let pass_info_buffer = buffer(device, "pass info", indices.len() as u64, wgpu::BufferUsages::UNIFORM);
        ctx.queue.write_buffer(&pass_info_buffer, 0, &indices);
        let kernel_blocks = buffer(device, "kernel blocks", 4 * KERNEL_BLOCK_BYTES, wgpu::BufferUsages::UNIFORM);
        let pass_info = pass_info_group(device, &pass_info_buffer, &kernel_blocks);
        Renderer {
            uniforms: buffer(device, "frame", size_of::<FrameUniforms>() as u64, wgpu::BufferUsages::UNIFORM),
            sampler: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("volume"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            }),
            lut: buffer(device, "lut", ((LUT_SIZE + GRADIENT_TABLE_SIZE) * 16) as u64, storage),
            taps: buffer(device, "taps", 1024 * 16, storage),
            ranges: buffer(device, "kernel ranges", 1024 * 8, storage),
            pass_info,
            pass_info_buffer,
            pass_info_stride: stride,
            kernel_blocks,
            kernel_offsets: Vec::new(),
            accum_format,
            occlusion_layout,
            resolve_layout,
            resolve_texture,
            resolve_buffer,
            pipelines: HashMap::new(),
            volume: None,
            frame_bind_group: None,
            targets: None,
            transfer: None,
            gradient_opacity: None,
            reslicer: Reslicer::default(),
            specialised: true,
            skip_empty: true,
            everywhere: occupancy::everywhere(device, &ctx.queue),
            transparent_bricks: None,
            volume_budget: None,
            stale_bricks: false,
            ctx,
        }
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// Destroys the device as a driver reset would: every later call fails
    /// with [`RenderError::Device`]. For failure tests and the
    /// `PENUMBRA_SIMULATE_GPU_LOSS` switch of the CLI and the viewer.
    pub fn lose_device(&self) {
        self.ctx.device.destroy();
    }

    /// Bytes of GPU memory held for the volume, the targets and the tables.
    pub fn gpu_bytes(&self) -> u64 {
        let volume = self.volume.as_ref().map_or(0, |v| v.bytes);
        let targets = self.targets.as_ref().map_or(0, |t| t.bytes(self.accum_format));
        volume + targets + self.lut.size() + self.taps.size() + self.ranges.size()
    }

    /// Limits the GPU memory the volumes uploaded from now on take (the
    /// volume, its surface field and any page table): a larger one is drawn
    /// from bricks chosen for the current transfer function (set it first),
    /// else from a copy downsampled by the mean that fits.
    pub fn set_volume_budget(&mut self, bytes: Option<u64>) {
        self.volume_budget = bytes.map(|bytes| Budget { bytes, over: OverBudget::Bricks });
    }

    /// Whether the volume's bricks must be chosen again before a frame
    /// ([`Renderer::stream_bricks`], or an upload): they were chosen for
    /// another transfer function than the current one.
    pub fn needs_upload(&self) -> bool {
        self.stale_bricks
    }

    /// The bricks the GPU holds of a volume drawn from bricks (`None` for
    /// a plain texture).
    pub fn resident_bricks(&self) -> Option<Vec<super::bricks::Brick>> {
        self.volume.as_ref().and_then(|v| v.bricks.as_ref()).map(|pool| pool.resident())
    }

    /// For a volume drawn from bricks, the bricks frame `params` needs:
    /// under the current transfer function, each no finer than its size on
    /// screen asks for ([`super::bricks::needed_level`]) and as fine as the pool
    /// allows; only those the pool lacks are uploaded from `volume` (the
    /// one uploaded). Returns what the pool holds where that changed.
    pub fn stream_bricks(&mut self, volume: &Volume, params: &FrameParams) -> Result<Option<String>, RenderError> {
        let tf = self.transfer.clone();
        let Some(gpu) = self.volume.as_mut() else { return Err(RenderError::NoVolume) };
        let Some(pool) = gpu.bricks.as_mut() else { return Ok(None) };
        let tf = tf.unwrap_or_else(|| pool.planned_for().clone());
        if pool.outgrown(volume, &tf) {
            // A larger pool for what this transfer function shows (made as
            // large as it needs or the budget allows: not outgrown again).
            self.set_volume(volume)?;
        }
        let Some(gpu) = self.volume.as_mut() else { return Err(RenderError::NoVolume) };
        let Some(pool) = gpu.bricks.as_mut() else { return Ok(None) };
        let frame = FramePlan::new(&gpu.geometry, params);
        let dims = gpu.geometry.dims;
        let change = pool.update(&self.ctx, volume, &tf, |b| super::bricks::needed_level(&frame, dims, b));
        gpu.bytes = pool.bytes();
        self.stale_bricks = false;
        self.ctx.check()?;
        Ok(change)
    }

    /// [`Renderer::set_volume_budget`] choosing how to keep within it (the
    /// tests compare bricks with the one downsampled copy).
    pub fn set_volume_budget_as(&mut self, budget: Option<Budget>) {
        self.volume_budget = budget;
    }

    /// Bytes the uploaded volume's textures take.
    pub fn volume_bytes(&self) -> u64 {
        self.volume.as_ref().map_or(0, |v| v.bytes)
    }

    /// Uploads a volume (replacing the previous one); returns warnings such
    /// as a downsampling to fit the adapter or the budget.
    pub fn set_volume(&mut self, volume: &Volume) -> Result<Vec<String>, RenderError> {
        self.volume = None;
        self.frame_bind_group = None;
        self.transparent_bricks = None;
        self.ctx.check()?;
        let tf = self
            .transfer
            .clone()
            .unwrap_or_else(|| TransferFunction::default_for(volume.modality(), volume.value_range()));
        let (gpu, warnings) = upload(&self.ctx, volume, self.volume_budget, &tf)?;
        self.stale_bricks = false;
        let kind = gpu.kind;
        if !self.pipelines.contains_key(&kind) {
            let p = VolumePipelines::new(
                &self.ctx.device,
                kind,
                self.accum_format,
                &self.occlusion_layout,
                &pipelines::pass_info_layout(&self.ctx.device),
            );
            self.pipelines.insert(kind, p);
        }
        self.ctx.check()?;
        self.volume = Some(gpu);
        self.set_transfer_function(&tf, volume.value_range());
        Ok(warnings)
    }

    /// Bakes `tf` over `range` (the volume's physical value range).
    pub fn set_transfer_function(&mut self, tf: &TransferFunction, range: ValueRange) {
        if let Some(pool) = self.volume.as_ref().and_then(|v| v.bricks.as_ref()) {
            self.stale_bricks = pool.planned_for() != tf;
        }
        let lut = tf.bake(range, LUT_SIZE);
        self.ctx.queue.write_buffer(&self.lut, 0, bytemuck::cast_slice(&lut));
        self.transparent_bricks = self.volume.as_ref().and_then(|volume| {
            let occupancy = volume.occupancy.as_ref()?;
            Some(occupancy.classify(&self.ctx.queue, &lut, &volume.geometry.value_map))
        });
        self.gradient_opacity = tf.bake_gradient_opacity(GRADIENT_TABLE_SIZE);
        if let Some(table) = &self.gradient_opacity {
            let entries: Vec<[f32; 4]> = table.factors.iter().map(|&f| [f, 0.0, 0.0, 0.0]).collect();
            self.ctx.queue.write_buffer(&self.lut, (LUT_SIZE * 16) as u64, bytemuck::cast_slice(&entries));
        }
        self.transfer = Some(tf.clone());
    }

    /// Reformats the uploaded volume on the GPU (`cs_reslice`).
    /// Whether the uploaded volume holds every voxel exactly (not a
    /// downsampled or narrowed copy): only then does [`Renderer::reslice`]
    /// show what the CPU's reslice of the volume shows.
    pub fn holds_volume_exactly(&self) -> bool {
        self.volume.as_ref().is_some_and(|v| v.exact)
    }

    pub fn reslice(&mut self, request: &ResliceRequest) -> Result<SliceValues, RenderError> {
        let volume = self.volume.as_ref().ok_or(RenderError::NoVolume)?;
        if volume.bricks.is_some() {
            return Err(RenderError::Unsupported("MPR slices are not drawn from bricks: resliced on the CPU".into()));
        }
        self.ctx.check()?;
        let values = self.reslicer.run(&self.ctx, volume, &self.sampler, request)?;
        self.ctx.check()?;
        Ok(values)
    }

    /// The plan the next frame with `params` would be drawn from.
    pub fn plan(&self, params: &FrameParams) -> Result<FramePlan, RenderError> {
        let volume = self.volume.as_ref().ok_or(RenderError::NoVolume)?;
        if self.stale_bricks {
            return Err(RenderError::Unsupported(
                "the volume's bricks were chosen for another transfer function: upload the volume again".into(),
            ));
        }
        Ok(FramePlan::new(&volume.geometry, params))
    }

    /// Whether frames are drawn with pipelines specialised to their kind
    /// (the default) or with the general ones, which carry every branch:
    /// the same images, for tests and benchmarks to compare.
    pub fn set_specialised(&mut self, specialised: bool) {
        self.specialised = specialised;
    }

    /// How many bricks of the volume (8³ cells each) the shaders skip
    /// under the current transfer function (`None` for a bricked volume).
    pub fn transparent_bricks(&self) -> Option<usize> {
        self.transparent_bricks
    }

    /// Whether samples in bricks that cannot show under the transfer
    /// function are skipped (the default) or all taken: the same images,
    /// for tests and benchmarks to compare.
    pub fn set_empty_space_skipping(&mut self, skip: bool) {
        if skip != self.skip_empty {
            self.skip_empty = skip;
            self.frame_bind_group = None;
        }
    }

    /// Renders one frame and reads it back.
    pub fn render(&mut self, params: &FrameParams) -> Result<RenderedFrame, RenderError> {
        let plan = self.plan(params)?;
        self.ctx.check()?;
        let start = Instant::now();
        self.submit(&plan, true);
        let image = self.read_back()?;
        self.ctx.check()?;
        Ok(RenderedFrame { image, gpu_time: start.elapsed(), slices: plan.slice_count, warnings: plan.warnings })
    }

    /// Renders one frame and waits for the GPU to finish, without reading
    /// the image back (for benchmarks: the viewer does not read back either).
    pub fn render_and_wait(&mut self, params: &FrameParams) -> Result<Duration, RenderError> {
        let plan = self.plan(params)?;
        self.ctx.check()?;
        let start = Instant::now();
        self.submit(&plan, false);
        self.ctx.poll(wgpu::PollType::wait_indefinitely())?;
        self.ctx.check()?;
        Ok(start.elapsed())
    }

    fn submit(&mut self, plan: &FramePlan, copy_out: bool) {
        self.prepare(plan);
        let mut encoder =
            self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        let t = self.targets.as_ref().expect("prepared");
        let kind = self.volume.as_ref().expect("a volume is set").kind;
        let variant =
            if self.specialised { Variant::of(plan, self.gradient_opacity.is_some()) } else { Variant::GENERAL };
        let pipelines = self.pipelines.get_mut(&kind).expect("made at upload").variant(&self.ctx.device, variant);
        let inputs = PassInputs {
            pipelines,
            frame: self.frame_bind_group.as_ref().expect("prepared"),
            pass_info: &self.pass_info,
            pass_info_stride: self.pass_info_stride,
            kernel_blocks: self.specialised.then_some(self.kernel_offsets.as_slice()),
            resolve_texture: &self.resolve_texture,
            resolve_buffer: &self.resolve_buffer,
        };
        encode(&mut encoder, plan, t, &inputs);
        if copy_out {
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
    }

    /// Writes the plan's uniforms and kernels; sizes the targets.
    fn prepare(&mut self, plan: &FramePlan) {
        let size = (plan.view.width, plan.view.height);
        let canvas = (plan.canvas.width, plan.canvas.height);
        let passes = plan.passes.len() as u32;
        if self.targets.as_ref().is_none_or(|t| ((t.width, t.height), t.canvas, t.passes) != (size, canvas, passes)) {
            let layouts = TargetLayouts {
                accum_format: self.accum_format,
                occlusion: &self.occlusion_layout,
                resolve: &self.resolve_layout,
                uniforms: &self.uniforms,
            };
            self.targets = Some(Targets::new(&self.ctx.device, size, canvas, passes, &layouts));
        }
        let queue = &self.ctx.queue;
        let texel_scale = self.volume.as_ref().map_or(1.0, |v| v.texel_scale);
        queue.write_buffer(
            &self.uniforms,
            0,
            bytemuck::bytes_of(&FrameUniforms::new(plan, texel_scale, self.gradient_opacity.as_ref())),
        );
        let (taps, ranges) = kernel_arrays(plan);
        let (tap_bytes, range_bytes) = ((taps.len() * 16) as u64, (ranges.len() * 16) as u64);
        if tap_bytes > self.taps.size() || range_bytes > self.ranges.size() || self.frame_bind_group.is_none() {
            let storage = wgpu::BufferUsages::STORAGE;
            if tap_bytes > self.taps.size() {
                self.taps = buffer(&self.ctx.device, "taps", tap_bytes.next_power_of_two(), storage);
            }
            if range_bytes > self.ranges.size() {
                self.ranges = buffer(&self.ctx.device, "kernel ranges", range_bytes.next_power_of_two(), storage);
            }
            self.frame_bind_group = Some(self.create_frame_bind_group());
        }
        let queue = &self.ctx.queue;
        queue.write_buffer(&self.taps, 0, bytemuck::cast_slice(&taps));
        queue.write_buffer(&self.ranges, 0, bytemuck::cast_slice(&ranges));
        let blocks = kernel_blocks(plan, self.pass_info_stride);
        if blocks.bytes.len() as u64 > self.kernel_blocks.size() {
            let size = (blocks.bytes.len() as u64).next_power_of_two();
            self.kernel_blocks = buffer(&self.ctx.device, "kernel blocks", size, wgpu::BufferUsages::UNIFORM);
            self.pass_info = pass_info_group(&self.ctx.device, &self.pass_info_buffer, &self.kernel_blocks);
        }
        self.ctx.queue.write_buffer(&self.kernel_blocks, 0, &blocks.bytes);
        self.kernel_offsets = blocks.offsets;
    }

    fn create_frame_bind_group(&self) -> wgpu::BindGroup {
        let volume = self.volume.as_ref().expect("a volume is set");
        let layout = &self.pipelines[&volume.kind].frame_layout;
        let occupancy = volume.occupancy.as_ref().filter(|_| self.skip_empty).map_or(&self.everywhere, |o| o.view());
        let mut entries = vec![
            wgpu::BindGroupEntry { binding: 0, resource: self.uniforms.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&volume.view) },
            wgpu::BindGroupEntry { binding: 2, resource: self.lut.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: self.taps.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 4, resource: self.ranges.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 6, resource: wgpu::BindingResource::TextureView(&volume.surface) },
            wgpu::BindGroupEntry { binding: 7, resource: wgpu::BindingResource::TextureView(occupancy) },
        ];
        if matches!(volume.kind, SampleKind::Filtered | SampleKind::Bricked) {
            entries.push(wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(&self.sampler) });
        }
        if let Some(pool) = &volume.bricks {
            let pages = pool.pages_view();
            entries.push(wgpu::BindGroupEntry { binding: 8, resource: wgpu::BindingResource::TextureView(pages) });
        }
        self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout,
            entries: &entries,
        })
    }

    fn read_back(&self) -> Result<image::RgbaImage, RenderError> {
        let t = self.targets.as_ref().expect("prepared");
        let slice = t.readback.slice(..);
        self.ctx.map_read(&slice)?;
        let mut image = image::RgbaImage::new(t.width, t.height);
        {
            let data = slice.get_mapped_range().map_err(|e| self.ctx.device_error(e))?;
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
