//! Bind group layouts and pipelines.
//!
//! Group 0 (`frame`): uniforms, the volume, the lookup table, kernel taps
//! and ranges (+ the sampler for filtered volumes). Group 1 (`occlusion`):
//! the opacity texture a dispatch reads, the compute passes' colour buffer
//! and the opacity texture it writes. Group 2 (`pass_info`): an occlusion
//! dispatch's step over the frame's light passes and its kernel's block,
//! by dynamic offsets.

use super::shaders::{Program, SampleKind, source};
use super::uniforms::KERNEL_BLOCK_BYTES;
use crate::frame::FramePlan;
use std::collections::HashMap;

/// Front-to-back compositing in the blend unit: dst + src × (1 − dst.a).
const UNDER: wgpu::BlendState = wgpu::BlendState {
    color: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
    alpha: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
};

pub const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Every stage that reads the frame's bindings.
const ALL_STAGES: wgpu::ShaderStages = wgpu::ShaderStages::VERTEX_FRAGMENT.union(wgpu::ShaderStages::COMPUTE);
const UNFILTERED: wgpu::TextureSampleType = wgpu::TextureSampleType::Float { filterable: false };

fn buffer_entry(
    binding: u32,
    ty: wgpu::BufferBindingType,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

fn uniform(binding: u32) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, wgpu::BufferBindingType::Uniform, ALL_STAGES)
}

fn storage(binding: u32, read_only: bool, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, wgpu::BufferBindingType::Storage { read_only }, visibility)
}

fn texture(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
    dim: wgpu::TextureViewDimension,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: ALL_STAGES,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: dim, multisampled: false },
        count: None,
    }
}

fn layout(device: &wgpu::Device, label: &str, entries: &[wgpu::BindGroupLayoutEntry]) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries })
}

fn volume_sample_type(kind: SampleKind) -> wgpu::TextureSampleType {
    match kind {
        SampleKind::Filtered | SampleKind::Bricked => wgpu::TextureSampleType::Float { filterable: true },
        SampleKind::Float => UNFILTERED,
        SampleKind::Uint => wgpu::TextureSampleType::Uint,
        SampleKind::Sint => wgpu::TextureSampleType::Sint,
    }
}

fn sampler_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// The MPR reslice pass for volumes read as one kind.
pub struct ReslicePipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
}

impl ReslicePipeline {
    pub fn new(device: &wgpu::Device, kind: SampleKind) -> ReslicePipeline {
        let compute = wgpu::ShaderStages::COMPUTE;
        let mut entries = vec![
            buffer_entry(0, wgpu::BufferBindingType::Uniform, compute),
            texture(1, volume_sample_type(kind), wgpu::TextureViewDimension::D3),
            storage(7, false, compute),
        ];
        if kind == SampleKind::Filtered {
            entries.push(sampler_entry(5, compute));
        }
        let layout = layout(device, "reslice", &entries);
        let module = module(device, Program::Reslice, kind);
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("cs_reslice"),
            layout: Some(&pipeline_layout(device, "reslice", &[Some(&layout)])),
            module: &module,
            entry_point: Some("cs_reslice"),
            compilation_options: Default::default(),
            cache: None,
        });
        ReslicePipeline { layout, pipeline }
    }
}

pub fn occlusion_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let compute = wgpu::ShaderStages::COMPUTE;
    let opacity_in = wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: compute,
        ty: wgpu::BindingType::Texture {
            sample_type: UNFILTERED,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    };
    let opacity_out = wgpu::BindGroupLayoutEntry {
        binding: 2,
        visibility: compute,
        ty: wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: wgpu::TextureFormat::R32Float,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
        count: None,
    };
    layout(device, "occlusion", &[opacity_in, storage(1, false, compute), opacity_out])
}

/// An occlusion dispatch's step index and its kernel's block, each at a
/// dynamic offset.
pub fn pass_info_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let entry = |binding, size| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: true,
            min_binding_size: wgpu::BufferSize::new(size),
        },
        count: None,
    };
    layout(device, "pass info", &[entry(0, 16), entry(1, KERNEL_BLOCK_BYTES)])
}

pub fn resolve_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    layout(
        device,
        "resolve",
        &[
            uniform(0),
            texture(1, UNFILTERED, wgpu::TextureViewDimension::D2),
            storage(2, true, wgpu::ShaderStages::FRAGMENT),
        ],
    )
}

fn module(device: &wgpu::Device, program: Program, kind: SampleKind) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("{program:?}")),
        source: wgpu::ShaderSource::Wgsl(source(program, kind).into()),
    })
}

fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    groups: &[Option<&wgpu::BindGroupLayout>],
) -> wgpu::PipelineLayout {
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: groups,
        immediate_size: 0,
    })
}

fn render_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    entry: (&str, &str),
    target: wgpu::ColorTargetState,
    options: wgpu::PipelineCompilationOptions,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(entry.1),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(entry.0),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(entry.1),
            compilation_options: options,
            targets: &[Some(target)],
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn target(format: wgpu::TextureFormat, blend: Option<wgpu::BlendState>) -> wgpu::ColorTargetState {
    wgpu::ColorTargetState { format, blend, write_mask: wgpu::ColorWrites::ALL }
}

/// A kind of frame, for pipelines specialised to it by the shaders'
/// override constants (SHADING, PERSPECTIVE, CLIPPING, GRADIENT_OPACITY;
/// the occlusion program's RUN is set per pipeline, [`MAX_RUN`]):
/// only the code such
/// frames run is in them. [`Variant::GENERAL`] decides per frame instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    /// The shaders' SHADING: 0 none, 1 Blinn–Phong, 2 Blinn–Phong with
    /// gradient-weighted specular, 3 that specular alone, 4 per frame.
    pub shading: u8,
    /// The shaders' PERSPECTIVE: 0 orthographic, 1 perspective, 2 per frame.
    pub perspective: u8,
    pub clipping: bool,
    /// The shaders' GRADIENT_OPACITY: 0 none, 1 applied, 2 per frame.
    pub gradient_opacity: u8,
}

impl Variant {
    /// Every branch present, chosen from the uniforms per frame.
    pub const GENERAL: Variant = Variant { shading: 4, perspective: 2, clipping: true, gradient_opacity: 2 };

    /// The variant that draws `plan`, with or without gradient opacity.
    pub fn of(plan: &FramePlan, gradient_opacity: bool) -> Variant {
        let p = &plan.params;
        let shading = match (p.mode.gradient_lit(), p.gradient_specular) {
            (true, false) => 1,
            (true, true) => 2,
            (false, true) => 3,
            (false, false) => 0,
        };
        Variant {
            shading,
            perspective: plan.perspective() as u8,
            clipping: !plan.clip_half_spaces.is_empty(),
            gradient_opacity: gradient_opacity as u8,
        }
    }

    /// Every variant (for validation).
    #[cfg(test)]
    pub fn all() -> impl Iterator<Item = Variant> {
        (0..5).flat_map(|shading| {
            (0..3).flat_map(move |perspective| {
                [false, true].into_iter().flat_map(move |clipping| {
                    (0..3).map(move |gradient_opacity| Variant { shading, perspective, clipping, gradient_opacity })
                })
            })
        })
    }

    /// The values of the override constants, by name.
    pub fn constants(&self) -> [(&'static str, f64); 4] {
        [
            ("SHADING", self.shading as f64),
            ("PERSPECTIVE", self.perspective as f64),
            ("CLIPPING", self.clipping as u8 as f64),
            ("GRADIENT_OPACITY", self.gradient_opacity as f64),
        ]
    }
}

/// The most steps one occlusion dispatch draws (the shader's RUN, written
/// out in `light_steps`, shaders/occlusion.wgsl): the step and the steps
/// after it that leave the buffer as it is (`LightPass::runs`). Eight
/// cover a blur and the steps until the next on the bench's views (four
/// and five); each length is a pipeline of its own, compiled with the
/// variant.
pub const MAX_RUN: u32 = 8;

/// The pixels side by side that one invocation of the block row pass sums
/// (`cs_blur_rows_block`, shaders/occlusion.wgsl, whose `ROW_WINDOW` this
/// must equal): each texel it fetches enters all of their sums.
pub const ROW_WINDOW: u32 = 8;

/// The most steps a dispatch draws from a step that only moves the buffer:
/// where the buffer moves between blurs it moves every few steps
/// (`frame::plan`'s `buffer_offsets`), so longer runs would be pipelines
/// that no frame takes.
pub const MAX_MOVED_RUN: u32 = 4;

/// The pipelines of one variant.
pub struct VariantPipelines {
    pub slice: wgpu::RenderPipeline,
    pub occlusion: wgpu::ComputePipeline,
    /// The row pass of a separable occlusion blur.
    pub blur_rows: wgpu::ComputePipeline,
    /// The same passes with the step's kernel from its uniform block
    /// (`render::passes`): the column taps, or a kernel that only moves
    /// the buffer, each drawing 1 to [`MAX_RUN`] (or [`MAX_MOVED_RUN`])
    /// steps (index: the count − 1); the row pass.
    pub occlusion_block: Vec<wgpu::ComputePipeline>,
    pub occlusion_moved: Vec<wgpu::ComputePipeline>,
    pub blur_rows_block: wgpu::ComputePipeline,
    pub raycast: wgpu::RenderPipeline,
    pub mip: wgpu::RenderPipeline,
}

/// Pipelines that read a volume of one sample kind: the shader modules
/// once, and a pipeline set per variant, made when a frame first needs it.
pub struct VolumePipelines {
    pub frame_layout: wgpu::BindGroupLayout,
    slice_module: wgpu::ShaderModule,
    ray_module: wgpu::ShaderModule,
    occlusion_module: wgpu::ShaderModule,
    frame_only: wgpu::PipelineLayout,
    with_occlusion: wgpu::PipelineLayout,
    accum: wgpu::TextureFormat,
    variants: HashMap<Variant, VariantPipelines>,
}

impl VolumePipelines {
    pub fn new(
        device: &wgpu::Device,
        kind: SampleKind,
        accum: wgpu::TextureFormat,
        occlusion: &wgpu::BindGroupLayout,
        pass_info: &wgpu::BindGroupLayout,
    ) -> Self {
        let read = wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE;
        let mut entries = vec![
            uniform(0),
            texture(1, volume_sample_type(kind), wgpu::TextureViewDimension::D3),
            storage(2, true, read),
            storage(3, true, read),
            storage(4, true, read),
            texture(6, UNFILTERED, wgpu::TextureViewDimension::D3),
            texture(7, wgpu::TextureSampleType::Uint, wgpu::TextureViewDimension::D3),
        ];
        if matches!(kind, SampleKind::Filtered | SampleKind::Bricked) {
            entries.push(sampler_entry(5, read));
        }
        if kind == SampleKind::Bricked {
            entries.push(texture(8, wgpu::TextureSampleType::Uint, wgpu::TextureViewDimension::D3));
        }
        let frame_layout = layout(device, "frame", &entries);
        let frame_only = pipeline_layout(device, "frame", &[Some(&frame_layout)]);
        let with_occlusion =
            pipeline_layout(device, "occlusion", &[Some(&frame_layout), Some(occlusion), Some(pass_info)]);
        VolumePipelines {
            slice_module: module(device, Program::Slice, kind),
            ray_module: module(device, Program::Raycast, kind),
            occlusion_module: module(device, Program::Occlusion, kind),
            frame_layout,
            frame_only,
            with_occlusion,
            accum,
            variants: HashMap::new(),
        }
    }

    /// The pipelines of `variant`, made the first time it is asked for.
    pub fn variant(&mut self, device: &wgpu::Device, variant: Variant) -> &VariantPipelines {
        if !self.variants.contains_key(&variant) {
            let made = self.make(device, variant);
            self.variants.insert(variant, made);
        }
        &self.variants[&variant]
    }

    fn make(&self, device: &wgpu::Device, variant: Variant) -> VariantPipelines {
        let constants = variant.constants();
        let options = || wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() };
        let accum = self.accum;
        let compute_run = |entry: &str, run: u32| {
            let constants: Vec<(&str, f64)> = constants.iter().copied().chain([("RUN", run as f64)]).collect();
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&self.with_occlusion),
                module: &self.occlusion_module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
                cache: None,
            })
        };
        let compute = |entry: &str| compute_run(entry, 1);
        let runs = |entry: &str, most: u32| (1..=most).map(|run| compute_run(entry, run)).collect();
        VariantPipelines {
            slice: render_pipeline(
                device,
                &self.frame_only,
                &self.slice_module,
                ("vs_footprint", "fs_slice"),
                target(accum, Some(UNDER)),
                options(),
            ),
            occlusion: compute("cs_occlusion"),
            blur_rows: compute("cs_blur_rows"),
            occlusion_block: runs("cs_occlusion_block", MAX_RUN),
            occlusion_moved: runs("cs_occlusion_moved", MAX_MOVED_RUN),
            blur_rows_block: compute("cs_blur_rows_block"),
            raycast: render_pipeline(
                device,
                &self.frame_only,
                &self.ray_module,
                ("vs_footprint", "fs_raycast"),
                target(accum, None),
                options(),
            ),
            mip: render_pipeline(
                device,
                &self.frame_only,
                &self.ray_module,
                ("vs_footprint", "fs_mip"),
                target(accum, None),
                options(),
            ),
        }
    }
}

/// The resolve pipelines: from the colour target, and from the compute passes' buffer.
pub fn resolve_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    // The resolve program reads no volume; its sample kind is irrelevant.
    let m = module(device, Program::Resolve, SampleKind::Float);
    let l = pipeline_layout(device, "resolve", &[Some(layout)]);
    (
        render_pipeline(
            device,
            &l,
            &m,
            ("vs_fullscreen", "fs_resolve"),
            target(OUTPUT_FORMAT, None),
            Default::default(),
        ),
        render_pipeline(
            device,
            &l,
            &m,
            ("vs_fullscreen", "fs_resolve_buffer"),
            target(OUTPUT_FORMAT, None),
            Default::default(),
        ),
    )
}
