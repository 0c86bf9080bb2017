//! Bind group layouts and render pipelines.

use super::shaders::{Program, SampleKind, source};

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

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(
    binding: u32,
    sample_type: wgpu::TextureSampleType,
    dim: wgpu::TextureViewDimension,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: dim, multisampled: false },
        count: None,
    }
}

const UNFILTERED: wgpu::TextureSampleType = wgpu::TextureSampleType::Float { filterable: false };

/// Pipelines that read a volume of one sample kind.
pub struct VolumePipelines {
    pub frame_layout: wgpu::BindGroupLayout,
    pub slice: wgpu::RenderPipeline,
    pub occlusion: wgpu::RenderPipeline,
    pub raycast: wgpu::RenderPipeline,
    pub mip: wgpu::RenderPipeline,
}

pub fn occlusion_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("occlusion"),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    })
}

pub fn resolve_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("resolve"),
        entries: &[uniform_entry(0), texture_entry(1, UNFILTERED, wgpu::TextureViewDimension::D2)],
    })
}

fn module(device: &wgpu::Device, program: Program, kind: SampleKind) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("{program:?}")),
        source: wgpu::ShaderSource::Wgsl(source(program, kind).into()),
    })
}

fn pipeline(
    device: &wgpu::Device,
    layouts: &[Option<&wgpu::BindGroupLayout>],
    module: &wgpu::ShaderModule,
    entry: (&str, &str),
    targets: &[Option<wgpu::ColorTargetState>],
) -> wgpu::RenderPipeline {
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry.1),
        bind_group_layouts: layouts,
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(entry.1),
        layout: Some(&layout),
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
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn target(format: wgpu::TextureFormat, blend: Option<wgpu::BlendState>) -> Option<wgpu::ColorTargetState> {
    Some(wgpu::ColorTargetState { format, blend, write_mask: wgpu::ColorWrites::ALL })
}

impl VolumePipelines {
    pub fn new(
        device: &wgpu::Device,
        kind: SampleKind,
        accum: wgpu::TextureFormat,
        occlusion: &wgpu::BindGroupLayout,
    ) -> Self {
        let sample_type = match kind {
            SampleKind::Filtered => wgpu::TextureSampleType::Float { filterable: true },
            SampleKind::Float => UNFILTERED,
            SampleKind::Uint => wgpu::TextureSampleType::Uint,
            SampleKind::Sint => wgpu::TextureSampleType::Sint,
        };
        let mut entries = vec![
            uniform_entry(0),
            texture_entry(1, sample_type, wgpu::TextureViewDimension::D3),
            storage_entry(2),
            storage_entry(3),
            storage_entry(4),
        ];
        if kind == SampleKind::Filtered {
            entries.push(wgpu::BindGroupLayoutEntry {
                binding: 5,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            });
        }
        let frame_layout = device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("frame"), entries: &entries });
        let slice_module = module(device, Program::Slice, kind);
        let ray_module = module(device, Program::Raycast, kind);
        let one = [Some(&frame_layout)];
        let two = [Some(&frame_layout), Some(occlusion)];
        VolumePipelines {
            slice: pipeline(device, &one, &slice_module, ("vs_footprint", "fs_slice"), &[target(accum, Some(UNDER))]),
            occlusion: pipeline(
                device,
                &two,
                &slice_module,
                ("vs_footprint", "fs_occlusion"),
                &[target(accum, Some(UNDER))],
            ),
            raycast: pipeline(device, &one, &ray_module, ("vs_footprint", "fs_raycast"), &[target(accum, None)]),
            mip: pipeline(device, &one, &ray_module, ("vs_footprint", "fs_mip"), &[target(accum, None)]),
            frame_layout,
        }
    }
}

pub fn resolve_pipeline(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> wgpu::RenderPipeline {
    // The resolve program reads no volume; its sample kind is irrelevant.
    let m = module(device, Program::Resolve, SampleKind::Float);
    pipeline(device, &[Some(layout)], &m, ("vs_fullscreen", "fs_resolve"), &[target(OUTPUT_FORMAT, None)])
}
