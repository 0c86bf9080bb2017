//! Deterministic synthetic volumes with known geometry, for tests, demos
//! and benchmarks. Each kind documents what it contains in its module.

mod gecko;
mod random;
pub mod shadow_scene;
mod shapes;
mod shepp_logan;
pub mod ultrasound;

pub use shadow_scene::ShadowScene;
pub use shapes::{Blend, Scene, Shape, coverage};
pub use ultrasound::UltrasoundScene;

use crate::volume::Volume;
use std::fmt;
use std::str::FromStr;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PhantomKind {
    /// A 3D Shepp–Logan head in HU (skull, brain, ventricles, lesions).
    SheppLogan,
    /// An opaque sphere above a plate and a rod, in faint soft tissue.
    ShadowScene,
    /// Rayleigh speckle in a fan, a dark cavity with bright walls.
    Ultrasound,
    /// A CT-like lizard at the paper's benchmark size, 512×512×88.
    GeckoLike,
}

impl PhantomKind {
    pub const ALL: [PhantomKind; 4] =
        [PhantomKind::SheppLogan, PhantomKind::ShadowScene, PhantomKind::Ultrasound, PhantomKind::GeckoLike];

    pub fn name(self) -> &'static str {
        match self {
            PhantomKind::SheppLogan => "shepp-logan",
            PhantomKind::ShadowScene => "shadow-scene",
            PhantomKind::Ultrasound => "ultrasound",
            PhantomKind::GeckoLike => "gecko-like",
        }
    }

    pub fn description(self) -> &'static str {
        match self {
            PhantomKind::SheppLogan => "3D Shepp–Logan head in HU: skull 1000, brain 40, ventricles 10, lesions 70",
            PhantomKind::ShadowScene => {
                "opaque sphere floating above a plate, plus a rod, inside faint soft tissue (HU)"
            }
            PhantomKind::Ultrasound => {
                "Rayleigh speckle in a pyramidal fan, dark fluid cavity with bright walls (8-bit)"
            }
            PhantomKind::GeckoLike => "CT-like lizard on a bed, anisotropic voxels, bone/tissue/lung in HU",
        }
    }

    /// The size generated when none is asked for.
    pub fn default_dims(self) -> [usize; 3] {
        match self {
            PhantomKind::GeckoLike => gecko::DIMS,
            _ => [128, 128, 128],
        }
    }

    pub fn generate(self, dims: [usize; 3]) -> Volume {
        match self {
            PhantomKind::SheppLogan => shepp_logan::generate(dims),
            PhantomKind::ShadowScene => ShadowScene::default().generate(dims),
            PhantomKind::Ultrasound => UltrasoundScene::default().generate(dims),
            PhantomKind::GeckoLike => gecko::generate(dims),
        }
    }
}

impl fmt::Display for PhantomKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PhantomKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PhantomKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            let names: Vec<&str> = PhantomKind::ALL.iter().map(|k| k.name()).collect();
            format!("unknown phantom '{s}' (expected one of {})", names.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_generates_at_a_small_size() {
        for kind in PhantomKind::ALL {
            let v = kind.generate([24, 20, 16]);
            assert_eq!(v.dims(), [24, 20, 16], "{kind}");
            assert!(v.value_range().width() > 0.0, "{kind} is not constant");
            assert_eq!(kind.name().parse::<PhantomKind>(), Ok(kind));
        }
        assert!("cube".parse::<PhantomKind>().is_err());
    }
}
