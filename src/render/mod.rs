//! The GPU renderer (wgpu): device creation, volume upload, the slice,
//! ray and resolve passes, read-back. Never imports egui.

mod context;
mod passes;
mod pipelines;
mod renderer;
mod reslice;
mod shaders;
mod targets;
mod uniforms;
mod upload;

pub use context::{AdapterPreference, GpuContext};
pub use renderer::{RenderedFrame, Renderer};
pub use shaders::{Program, SampleKind, source};
pub use uniforms::{FrameUniforms, kernel_arrays};

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU adapter found (not even a software one such as Mesa's lavapipe)")]
    NoAdapter,
    #[error("the GPU device could not be used: {0}")]
    Device(String),
    #[error("out of GPU memory: {0}")]
    OutOfMemory(String),
    #[error("no volume has been uploaded")]
    NoVolume,
}
