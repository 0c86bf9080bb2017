//! What one frame needs, for any renderer: [`FrameParams`] is what the user
//! or the CLI sets; [`FramePlan`] is derived from it for one volume — view,
//! slice stack, screen footprint, kernels, value mapping. The GPU renderer
//! and the CPU reference both draw from the same plan, which is why their
//! images can agree to within a grey level.

mod plan;

pub use plan::{FramePlan, LightPass, MAX_SLICES, PixelRect, Traversal, ValueMap, VolumeGeometry};

use crate::geometry::{Camera, Clipping, Light};
use crate::shading::Falloff;
use std::fmt;
use std::str::FromStr;

/// Rendering modes: same data, same transfer function (DESIGN.md §1 table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Multidirectional occlusion shading: the product.
    Mdos,
    /// Directional occlusion with the light at the eye (Schott 2009).
    Dos,
    /// Plain front-to-back slicing, unshaded.
    Slicing,
    /// Slicing with gradient Blinn–Phong.
    Phong,
    /// Single-pass ray casting with Blinn–Phong.
    Raycast,
    /// Maximum intensity projection.
    Mip,
}

impl Mode {
    pub const ALL: [Mode; 6] = [Mode::Mdos, Mode::Dos, Mode::Slicing, Mode::Phong, Mode::Raycast, Mode::Mip];

    pub fn name(self) -> &'static str {
        match self {
            Mode::Mdos => "mdos",
            Mode::Dos => "dos",
            Mode::Slicing => "slicing",
            Mode::Phong => "phong",
            Mode::Raycast => "raycast",
            Mode::Mip => "mip",
        }
    }

    /// Whether the mode carries an occlusion buffer from slice to slice.
    pub fn occlusion(self) -> bool {
        matches!(self, Mode::Mdos | Mode::Dos)
    }

    /// Whether the mode shades with gradients (Blinn–Phong).
    pub fn gradient_lit(self) -> bool {
        matches!(self, Mode::Phong | Mode::Raycast)
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown mode '{s}' (expected mdos, dos, slicing, phong, raycast or mip)"))
    }
}

/// Blinn–Phong coefficients (the `phong` and `raycast` modes, and
/// gradient specular), as frames take them and presets store them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Shading {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub specular_power: f32,
}

impl Default for Shading {
    /// 3D Slicer's CT presets: ambient 0.1, diffuse 0.9, specular 0.2, power 10.
    fn default() -> Self {
        Shading { ambient: 0.1, diffuse: 0.9, specular: 0.2, specular_power: 10.0 }
    }
}

/// Everything that may change from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameParams {
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    pub light: Light,
    pub mode: Mode,
    pub falloff: Falloff,
    /// Distance between slices; `None` is half the smallest voxel spacing.
    pub slice_spacing_mm: Option<f64>,
    pub shading: Shading,
    /// Specular highlights weighted by gradient magnitude: added to the
    /// shaded colour in mdos, dos and slicing, and weighting Blinn–Phong's
    /// specular term in phong and raycast.
    pub gradient_specular: bool,
    /// Clip planes and crop box, in every mode and in the occlusion.
    pub clipping: Clipping,
    /// Linear RGBA behind the volume; alpha 0 renders a transparent background.
    pub background: [f32; 4],
}

impl Default for FrameParams {
    fn default() -> Self {
        FrameParams {
            width: 768,
            height: 407,
            camera: Camera::default(),
            light: Light::default(),
            mode: Mode::Mdos,
            falloff: Falloff::Linear,
            slice_spacing_mm: None,
            shading: Shading::default(),
            gradient_specular: false,
            clipping: Clipping::default(),
            background: [0.0, 0.0, 0.0, 1.0],
        }
    }
}
