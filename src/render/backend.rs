//! Which renderer draws a frame: the GPU passes or the CPU renderer
//! (`crate::reference`). On a real GPU the passes win by far; on a
//! software rasteriser (Mesa's lavapipe, llvmpipe, WARP) the CPU renderer
//! is several times faster than the same machine emulating a GPU
//! (BENCHMARKS.md), so `auto` draws there with the CPU.

use super::{AdapterPreference, GpuContext};
use std::fmt;
use std::str::FromStr;

/// What the user asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A hardware GPU when there is one, else the CPU renderer.
    #[default]
    Auto,
    /// Any GPU adapter, software ones included; the CPU only without one.
    Gpu,
    /// The CPU renderer.
    Cpu,
}

impl BackendChoice {
    pub const ALL: [BackendChoice; 3] = [BackendChoice::Auto, BackendChoice::Gpu, BackendChoice::Cpu];

    pub fn name(self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Gpu => "gpu",
            BackendChoice::Cpu => "cpu",
        }
    }
}

impl fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BackendChoice::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| format!("unknown backend '{s}' (expected auto, gpu or cpu)"))
    }
}

/// What was chosen, and for the CPU why.
pub enum Chosen {
    Gpu(Box<GpuContext>),
    Cpu { why: String },
}

impl Chosen {
    /// One line for stderr and the status bar: `GPU, <adapter>` or `CPU renderer (<why>)`.
    pub fn describe(&self) -> String {
        match self {
            Chosen::Gpu(ctx) => format!("GPU, {}", ctx.describe()),
            Chosen::Cpu { why } => format!("CPU renderer, {} threads ({why})", rayon::current_num_threads()),
        }
    }
}

/// Opens the backend `choice` asks for on this machine.
pub fn choose(choice: BackendChoice) -> Chosen {
    if choice == BackendChoice::Cpu {
        return Chosen::Cpu { why: "asked for".into() };
    }
    match GpuContext::headless(AdapterPreference::HighPerformance) {
        Ok(ctx) if choice == BackendChoice::Auto && ctx.is_software() => Chosen::Cpu {
            why: format!("the only adapter, {}, is a software rasteriser, slower than the CPU renderer", ctx.info.name),
        },
        Ok(ctx) => Chosen::Gpu(Box::new(ctx)),
        Err(e) => Chosen::Cpu { why: e.to_string() },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for b in BackendChoice::ALL {
            assert_eq!(b.name().parse::<BackendChoice>(), Ok(b));
        }
        assert!("metal".parse::<BackendChoice>().unwrap_err().contains("auto, gpu or cpu"));
        assert_eq!(BackendChoice::default(), BackendChoice::Auto);
    }

    #[test]
    fn cpu_is_never_a_device() {
        assert!(matches!(choose(BackendChoice::Cpu), Chosen::Cpu { .. }));
    }
}
