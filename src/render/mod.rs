//! The GPU renderer (wgpu): device creation, volume upload, the slice,
//! ray and resolve passes, read-back; and the choice between it and the
//! CPU renderer. Never imports egui.

mod backend;
mod brick_pool;
pub mod bricks;
mod context;
pub mod link_cost;
mod occupancy;
mod passes;
mod pipelines;
mod renderer;
mod reslice;
mod shaders;
mod targets;
mod uniforms;
mod upload;

pub use backend::{BackendChoice, Chosen, choose};
pub use context::{AdapterPreference, GpuContext};
pub use pipelines::Variant;
pub use renderer::{RenderedFrame, Renderer};
pub use shaders::{Program, SampleKind, source};
pub use uniforms::{FrameUniforms, KernelBlocks, kernel_arrays, kernel_blocks};
pub use upload::{Budget, OverBudget};

/// `PENUMBRA_SIMULATE_GPU_LOSS=1` makes the CLI and the viewer destroy their
/// device right after the first volume upload, as a driver reset would: the
/// switch the fallback tests (and anyone checking a deployment) use.
pub fn simulate_gpu_loss() -> bool {
    std::env::var_os("PENUMBRA_SIMULATE_GPU_LOSS").is_some_and(|v| v == "1")
}

/// Runs GPU work with a panic inside it (wgpu treats some device losses as
/// fatal) counted as a device failure like any other.
pub fn contained<T>(gpu_work: impl FnOnce() -> Result<T, RenderError>) -> Result<T, RenderError> {
    crate::panics::quietly(gpu_work).unwrap_or_else(|panic| Err(RenderError::Device(panic)))
}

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
    #[error("{0}")]
    Unsupported(String),
}
