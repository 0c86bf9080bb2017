//! Headless device creation: a real GPU when there is one, else Mesa's
//! lavapipe (software Vulkan); `WGPU_BACKEND` narrows the backends.

use super::RenderError;
use std::sync::{Arc, Mutex};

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
    /// What the device reported outside an error scope (wgpu's default
    /// handler would panic on it): its loss, and the first uncaught error.
    failures: Arc<Mutex<Failures>>,
}

#[derive(Default)]
struct Failures {
    lost: Option<String>,
    error: Option<String>,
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
        let failures: Arc<Mutex<Failures>> = Arc::default();
        let slot = failures.clone();
        device.set_device_lost_callback(move |reason, message| {
            let lost = match message.as_str() {
                "" => format!("the device was lost ({reason:?})"),
                _ => format!("the device was lost ({reason:?}: {message})"),
            };
            slot.lock().unwrap_or_else(|e| e.into_inner()).lost.get_or_insert(lost);
        });
        let slot = failures.clone();
        device.on_uncaptured_error(Arc::new(move |e| {
            slot.lock().unwrap_or_else(|e| e.into_inner()).error.get_or_insert(format!("GPU error: {e}"));
        }));
        Ok(GpuContext { device, queue, info: adapter.get_info(), limits, features, failures })
    }

    /// The error for a failed device call: the device's own report of what
    /// happened (a loss) when it has one, else `e`. A destroyed device
    /// reports its loss only at the next poll, so it is polled first.
    pub fn device_error(&self, e: impl std::fmt::Display) -> RenderError {
        let _ = self.poll(wgpu::PollType::Poll);
        match self.check() {
            Err(reported) => reported,
            Ok(()) => RenderError::Device(e.to_string()),
        }
    }

    /// Maps `slice` of a MAP_READ buffer and waits until it is readable.
    pub fn map_read(&self, slice: &wgpu::BufferSlice) -> Result<(), RenderError> {
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = sender.send(r);
        });
        self.poll(wgpu::PollType::wait_indefinitely())?;
        receiver.recv().map_err(|e| self.device_error(e))?.map_err(|e| self.device_error(e))
    }

    /// Polls the device. wgpu 30 treats a device lost during a poll as fatal
    /// and panics (`handle_error_fatal`); here that panic is the device's
    /// loss, recorded as the device-lost callback would.
    pub fn poll(&self, poll: wgpu::PollType) -> Result<(), RenderError> {
        match crate::panics::quietly(|| self.device.poll(poll)) {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(e)) => Err(RenderError::Device(e.to_string())),
            Err(panic) => {
                let lost = format!("the device was lost ({panic})");
                self.failures.lock().unwrap_or_else(|e| e.into_inner()).lost.get_or_insert(lost.clone());
                Err(RenderError::Device(lost))
            }
        }
    }

    /// Fails once the device has been lost or reported an error that no
    /// error scope caught; the device is of no further use then. A loss is
    /// the news: the errors after it (objects made invalid) follow from it.
    pub fn check(&self) -> Result<(), RenderError> {
        let failures = self.failures.lock().unwrap_or_else(|e| e.into_inner());
        match failures.lost.as_ref().or(failures.error.as_ref()) {
            Some(what) => Err(RenderError::Device(what.clone())),
            None => Ok(()),
        }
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
