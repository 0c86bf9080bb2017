//! Headless device creation: a real GPU when there is one, else Mesa's
//! lavapipe (software Vulkan); `WGPU_BACKEND` narrows the backends.

use super::RenderError;

/// Which adapter to prefer when several are present.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPreference {
    /// Discrete, then integrated, then virtual GPUs, then software.
    HighPerformance,
    /// The software rasteriser first: deterministic images for tests.
    Software,
}

/// A device, its queue and what the adapter can do.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    pub features: wgpu::Features,
}

impl GpuContext {
    pub fn headless(preference: AdapterPreference) -> Result<GpuContext, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all());
        let adapters = pollster::block_on(instance.enumerate_adapters(backends));
        let rank = |a: &wgpu::Adapter| {
            let info = a.get_info();
            let device = match (preference, info.device_type) {
                (AdapterPreference::Software, wgpu::DeviceType::Cpu) => 0,
                (_, wgpu::DeviceType::DiscreteGpu) => 1,
                (_, wgpu::DeviceType::IntegratedGpu) => 2,
                (_, wgpu::DeviceType::VirtualGpu) => 3,
                (_, wgpu::DeviceType::Cpu) => 4,
                (_, wgpu::DeviceType::Other) => 5,
            };
            // GL's 3D textures stop at 2048 and it lacks float32 blending: Vulkan first.
            let backend = if info.backend == wgpu::Backend::Gl { 1 } else { 0 };
            (device, backend)
        };
        let adapter = adapters.into_iter().min_by_key(rank).ok_or(RenderError::NoAdapter)?;
        GpuContext::from_adapter(&adapter)
    }

    /// Opens a device with the adapter's own limits (3D textures up to what
    /// it supports, not wgpu's default 2048) and the features penumbra uses.
    pub fn from_adapter(adapter: &wgpu::Adapter) -> Result<GpuContext, RenderError> {
        // Float32 blending keeps the colour sum exact; 16-bit normalised and
        // filterable float formats let the texture unit interpolate the volume.
        let wanted = wgpu::Features::FLOAT32_BLENDABLE
            | wgpu::Features::TEXTURE_FORMAT_16BIT_NORM
            | wgpu::Features::FLOAT32_FILTERABLE;
        let features = adapter.features() & wanted;
        let limits = adapter.limits();
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("penumbra"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&descriptor)).map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(GpuContext { device, queue, info: adapter.get_info(), limits, features })
    }

    /// "llvmpipe (LLVM 15.0.6, 256 bits), Vulkan, Mesa 22.3.6 (LLVM 15.0.6)".
    pub fn describe(&self) -> String {
        let i = &self.info;
        let mut s = format!("{}, {:?}", i.name, i.backend);
        if !i.driver_info.is_empty() {
            s.push_str(&format!(", {}", i.driver_info));
        }
        s
    }

    /// Whether the adapter is a software rasteriser (lavapipe, llvmpipe, WARP).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}
