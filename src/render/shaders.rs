//! WGSL sources, embedded at compile time and composed from the shared
//! pieces in `shaders/common/` (WGSL has no includes).

use crate::volume::VoxelType;

const FRAME: &str = include_str!("../../shaders/common/frame.wgsl");
const FOOTPRINT: &str = include_str!("../../shaders/common/footprint.wgsl");
const VOLUME: &str = include_str!("../../shaders/common/volume.wgsl");
const SAMPLE_FILTERED: &str = include_str!("../../shaders/common/sample_filtered.wgsl");
const SAMPLE_EXACT: &str = include_str!("../../shaders/common/sample_exact.wgsl");
const SAMPLE_BRICKED: &str = include_str!("../../shaders/common/sample_bricked.wgsl");
const SPACE: &str = include_str!("../../shaders/common/space.wgsl");
const OCCLUSION: &str = include_str!("../../shaders/common/occlusion.wgsl");
const SLICE: &str = include_str!("../../shaders/slice.wgsl");
const OCCLUSION_PASS: &str = include_str!("../../shaders/occlusion.wgsl");
const RAYCAST: &str = include_str!("../../shaders/raycast.wgsl");
const RESOLVE: &str = include_str!("../../shaders/resolve.wgsl");
const RESLICE: &str = include_str!("../../shaders/reslice.wgsl");

/// How volume texels are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleKind {
    /// Hardware trilinear filtering of a normalised or float texture.
    Filtered,
    /// Exact loads and trilinear in the shader, from a texture of this type.
    Float,
    Uint,
    Sint,
    /// Hardware trilinear filtering within the bricks of a pool, found
    /// through a page table ([`super::bricks`]).
    Bricked,
}

impl SampleKind {
    pub const ALL: [SampleKind; 5] =
        [SampleKind::Filtered, SampleKind::Float, SampleKind::Uint, SampleKind::Sint, SampleKind::Bricked];

    /// The exact-load kind for a voxel type.
    pub fn exact(voxel_type: VoxelType) -> SampleKind {
        match voxel_type {
            VoxelType::U8 | VoxelType::U16 | VoxelType::U32 => SampleKind::Uint,
            VoxelType::I8 | VoxelType::I16 | VoxelType::I32 => SampleKind::Sint,
            VoxelType::F32 => SampleKind::Float,
        }
    }

    fn wgsl_type(self) -> &'static str {
        match self {
            SampleKind::Filtered | SampleKind::Float | SampleKind::Bricked => "texture_3d<f32>",
            SampleKind::Uint => "texture_3d<u32>",
            SampleKind::Sint => "texture_3d<i32>",
        }
    }

    fn sampling(self) -> &'static str {
        match self {
            SampleKind::Filtered => SAMPLE_FILTERED,
            SampleKind::Bricked => SAMPLE_BRICKED,
            _ => SAMPLE_EXACT,
        }
    }
}

/// The shader programs, each one WGSL module.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Program {
    /// fs_slice.
    Slice,
    /// cs_occlusion (compute).
    Occlusion,
    /// fs_raycast, fs_mip.
    Raycast,
    /// fs_resolve, fs_resolve_buffer.
    Resolve,
    /// cs_reslice (compute): MPR slices and slabs.
    Reslice,
}

impl Program {
    pub const ALL: [Program; 5] =
        [Program::Slice, Program::Occlusion, Program::Raycast, Program::Resolve, Program::Reslice];
}

/// The composed source of `program` for volumes read as `kind`.
pub fn source(program: Program, kind: SampleKind) -> String {
    let sampling = kind.sampling();
    let parts: &[&str] = match program {
        Program::Slice => &[FRAME, SPACE, FOOTPRINT, sampling, VOLUME, SLICE],
        Program::Occlusion => &[FRAME, SPACE, sampling, VOLUME, OCCLUSION, OCCLUSION_PASS],
        Program::Raycast => &[FRAME, SPACE, FOOTPRINT, sampling, VOLUME, RAYCAST],
        Program::Resolve => &[FRAME, SPACE, FOOTPRINT, RESOLVE],
        Program::Reslice => &[RESLICE, SPACE, sampling],
    };
    // The texture's type follows the voxels' (no override can set a type).
    parts.join("\n").replace("VOLUME_TEXTURE", kind.wgsl_type())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every composed module parses and validates with naga, so a broken
    /// shader fails `cargo test` without a GPU.
    #[test]
    fn every_shader_validates() {
        use wgpu::naga;
        for program in Program::ALL {
            for kind in SampleKind::ALL {
                // MPR slices are never drawn from bricks (the CPU reslices).
                if (program, kind) == (Program::Reslice, SampleKind::Bricked) {
                    continue;
                }
                let src = source(program, kind);
                let module = naga::front::wgsl::parse_str(&src)
                    .unwrap_or_else(|e| panic!("{program:?}/{kind:?}: {}", e.emit_to_string(&src)));
                let info = validator()
                    .validate(&module)
                    .unwrap_or_else(|e| panic!("{program:?}/{kind:?}: {}", e.emit_to_string(&src)));
                if !matches!(program, Program::Slice | Program::Occlusion | Program::Raycast) {
                    continue;
                }
                // Every specialisation too, as wgpu makes it at pipeline
                // creation (the occlusion program's for every RUN).
                use super::super::pipelines::{MAX_RUN, Variant};
                let runs = if program == Program::Occlusion { 1..=MAX_RUN } else { 0..=0 };
                for (variant, run) in Variant::all().flat_map(|v| runs.clone().map(move |r| (v, r))) {
                    let mut constants: naga::back::PipelineConstants =
                        variant.constants().iter().map(|(name, v)| (name.to_string(), *v)).collect();
                    if run > 0 {
                        constants.insert("RUN".to_string(), run as f64);
                    }
                    let (specialised, _) =
                        naga::back::pipeline_constants::process_overrides(&module, &info, None, &constants)
                            .unwrap_or_else(|e| panic!("{program:?}/{kind:?}/{variant:?}/{run}: {e}"));
                    validator().validate(&specialised).unwrap_or_else(|e| {
                        panic!("{program:?}/{kind:?}/{variant:?}/{run}: {}", e.emit_to_string(&src))
                    });
                }
            }
        }
    }

    /// The constants the shaders and the Rust side must agree on.
    #[test]
    fn the_shared_constants_match() {
        use super::super::{occupancy, pipelines};
        let occlusion = include_str!("../../shaders/occlusion.wgsl");
        let window = pipelines::ROW_WINDOW;
        assert!(occlusion.contains(&format!("const ROW_WINDOW: i32 = {window};")), "the row window is another");
        let cells = occupancy::CELLS;
        assert!(VOLUME.contains(&format!("const OCCUPANCY_CELLS: u32 = {cells}u;")), "the bricks are another size");
    }

    fn validator() -> wgpu::naga::valid::Validator {
        use wgpu::naga::valid::{Capabilities, ValidationFlags, Validator};
        Validator::new(ValidationFlags::all(), Capabilities::all())
    }
}
