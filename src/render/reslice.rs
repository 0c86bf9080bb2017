//! The GPU side of MPR: `cs_reslice` over the uploaded volume texture, one
//! invocation per pixel, read back as values and coverage.

use super::pipelines::ReslicePipeline;
use super::uniforms::SpaceUniforms;
use super::upload::GpuVolume;
use super::{GpuContext, RenderError, SampleKind};
use crate::mpr::{Coverage, ReslicePlan, ResliceRequest, SliceValues};
use std::collections::HashMap;

/// Mirrors `struct Reslice` of `reslice.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ResliceUniforms {
    origin: [f32; 4],
    step_x: [f32; 4],
    step_y: [f32; 4],
    step_t: [f32; 4],
    value_map: [f32; 4],
    size: [u32; 4],
    space: SpaceUniforms,
}

// `struct Reslice` is six vec4s and the space block, counted by hand: a
// field added to this mirror alone fails the build here (one added to the
// WGSL alone fails when wgpu binds a buffer of the old size).
const _: () = assert!(size_of::<ResliceUniforms>() == 16 * 6 + size_of::<SpaceUniforms>());

/// `reslice.wgsl`'s uniforms for `plan` of `volume`.
fn reslice_uniforms(plan: &ReslicePlan, volume: &GpuVolume) -> ResliceUniforms {
    let geometry = &volume.geometry;
    let d = geometry.dims.map(|d| d as u32);
    let v4 = |v: glam::Vec3| [v.x, v.y, v.z, 0.0];
    ResliceUniforms {
        origin: v4(plan.origin),
        step_x: v4(plan.step_x),
        step_y: v4(plan.step_y),
        step_t: v4(plan.step_t),
        value_map: [geometry.value_map.slope * volume.texel_scale, geometry.value_map.intercept, 0.0, 0.0],
        size: [plan.width, plan.height, plan.samples, plan.mode_code()],
        space: SpaceUniforms::new(d, &plan.half_spaces),
    }
}

/// The shader's (value, coverage code) pairs as values (NaN outside) and coverage.
fn decode(pairs: &[[f32; 2]]) -> (Vec<f32>, Vec<Coverage>) {
    pairs
        .iter()
        .map(|&[v, c]| {
            let c = match c as u32 {
                1 => Coverage::Kept,
                2 => Coverage::Clipped,
                _ => Coverage::Outside,
            };
            (if c == Coverage::Outside { f32::NAN } else { v }, c)
        })
        .unzip()
}

#[derive(Default)]
pub struct Reslicer {
    pipelines: HashMap<SampleKind, ReslicePipeline>,
}

impl Reslicer {
    pub fn run(
        &mut self,
        ctx: &GpuContext,
        volume: &GpuVolume,
        sampler: &wgpu::Sampler,
        request: &ResliceRequest,
    ) -> Result<SliceValues, RenderError> {
        let device = &ctx.device;
        let pipeline = self.pipelines.entry(volume.kind).or_insert_with(|| ReslicePipeline::new(device, volume.kind));
        let geometry = &volume.geometry;
        let plan = ReslicePlan::new(request, geometry.world_from_index, geometry.min_spacing_mm);
        let uniforms = reslice_uniforms(&plan, volume);
        let pixels = plan.width as u64 * plan.height as u64;
        let bytes = (pixels * 8).max(16);
        let uniform_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("reslice"),
            size: size_of::<ResliceUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue.write_buffer(&uniform_buffer, 0, bytemuck::bytes_of(&uniforms));
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let output = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("reslice output"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("reslice readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::OutOfMemory(format!("a {}×{} slice: {e}", plan.width, plan.height)));
        }
        let mut entries = vec![
            wgpu::BindGroupEntry { binding: 0, resource: uniform_buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&volume.view) },
            wgpu::BindGroupEntry { binding: 7, resource: output.as_entire_binding() },
        ];
        if volume.kind == SampleKind::Filtered {
            entries.push(wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(sampler) });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("reslice"),
            layout: &pipeline.layout,
            entries: &entries,
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("reslice") });
        {
            let mut pass = encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("reslice"), timestamp_writes: None });
            pass.set_pipeline(&pipeline.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(plan.width.div_ceil(8), plan.height.div_ceil(8), 1);
        }
        encoder.copy_buffer_to_buffer(&output, 0, &readback, 0, bytes);
        ctx.queue.submit([encoder.finish()]);
        let slice = readback.slice(..);
        ctx.map_read(&slice)?;
        let data = slice.get_mapped_range().map_err(|e| ctx.device_error(e))?;
        let pairs: &[[f32; 2]] = bytemuck::cast_slice(&data[..(pixels * 8) as usize]);
        let (values, coverage) = decode(pairs);
        Ok(SliceValues { geometry: request.geometry, values, coverage })
    }
}
