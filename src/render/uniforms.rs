//! GPU mirrors of the per-frame data.

use super::targets::OPACITY_APRON;
use crate::frame::{FramePlan, Traversal};
use crate::transfer::{GradientTable, LUT_SIZE};

/// Keep in sync with `shaders/common/frame.wgsl` (struct Frame).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameUniforms {
    pub index_from_view: [[f32; 4]; 4],
    /// mat3x3 columns, each padded to 16 bytes.
    pub normal_from_index: [[f32; 4]; 3],
    pub canvas: [f32; 4],
    pub view_scale: [f32; 4],
    pub slices: [f32; 4],
    pub footprint: [f32; 4],
    pub value_map: [f32; 4],
    pub light: [f32; 4],
    pub shading: [f32; 4],
    pub background: [f32; 4],
    pub mode: [u32; 4],
    pub specular_ramp: [f32; 4],
    pub shown: [u32; 4],
    pub gradient_opacity: [f32; 4],
    /// Per light pass: share, path per depth, 1 when back to front, 0.
    pub passes: [[f32; 4]; MAX_LIGHT_PASSES as usize],
    pub space: SpaceUniforms,
}

/// The volume's box and clip half-spaces, the last block of every
/// program's uniforms. Keep in sync with `shaders/common/space.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SpaceUniforms {
    /// The largest voxel index per axis; w unused.
    pub volume_max: [f32; 4],
    /// x: the half-spaces in use.
    pub counts: [u32; 4],
    /// Kept where dot(xyz, idx) + w ≥ 0.
    pub clip: [[f32; 4]; MAX_HALF_SPACES],
}

impl SpaceUniforms {
    pub fn new(dims: [u32; 3], half_spaces: &[[f32; 4]]) -> SpaceUniforms {
        let [x, y, z] = dims.map(|d| d as f32 - 1.0);
        SpaceUniforms {
            volume_max: [x, y, z, 0.0],
            counts: [half_spaces.len().min(MAX_HALF_SPACES) as u32, 0, 0, 0],
            clip: std::array::from_fn(|i| half_spaces.get(i).copied().unwrap_or([0.0; 4])),
        }
    }
}

/// A frame's light passes at most (`FramePlan::passes`): one from each
/// side of the view plane.
pub const MAX_LIGHT_PASSES: u32 = 2;

/// User planes and the crop box's six.
pub const MAX_HALF_SPACES: usize = 16;

// The WGSL structs' sizes, counted by hand: a field added to a Rust mirror
// alone fails the build here (one added to the WGSL alone fails when wgpu
// binds a buffer of the old size).
const _: () = assert!(size_of::<SpaceUniforms>() == 32 + 16 * MAX_HALF_SPACES);
const _: () = assert!(size_of::<FrameUniforms>() == 336 + size_of::<SpaceUniforms>());

impl FrameUniforms {
    /// `texel_scale`: stored value per texel unit of the volume texture;
    /// `gradient_opacity`: the transfer function's table, if any.
    pub fn new(plan: &FramePlan, texel_scale: f32, gradient_opacity: Option<&GradientTable>) -> FrameUniforms {
        let (w, h) = (plan.canvas.width as f32, plan.canvas.height as f32);
        let n = plan.normal_from_index;
        let r = plan.footprint;
        let l = plan.light.direction_in_view.as_vec3();
        let s = plan.params.shading;
        let m = plan.value_map;
        let [sx, sy] = plan.view_scale();
        FrameUniforms {
            index_from_view: plan.index_from_view.to_cols_array_2d(),
            normal_from_index: [n.x_axis.extend(0.0).into(), n.y_axis.extend(0.0).into(), n.z_axis.extend(0.0).into()],
            canvas: [w, h, 1.0 / w, 1.0 / h],
            view_scale: [sx, sy, if plan.perspective() { 1.0 } else { 0.0 }, 0.0],
            slices: [plan.first_depth_mm, plan.slice_spacing_mm, plan.slice_count as f32, plan.opacity_reference_mm],
            footprint: [r.x0 as f32, r.y0 as f32, r.x1 as f32, r.y1 as f32],
            value_map: [m.slope * texel_scale, m.intercept, m.lut_min, m.lut_scale],
            light: [l.x, l.y, l.z, 0.0],
            shading: [s.ambient, s.diffuse, s.specular, s.specular_power],
            background: plan.params.background,
            mode: [
                plan.params.mode.gradient_lit() as u32,
                plan.params.gradient_specular as u32,
                0,
                (LUT_SIZE - 1) as u32,
            ],
            specular_ramp: [crate::shading::SPECULAR_RAMP[0], crate::shading::SPECULAR_RAMP[1], 0.0, 0.0],
            shown: [plan.shown.x0, plan.shown.y0, plan.shown.width(), plan.shown.height()],
            gradient_opacity: gradient_opacity
                .map_or([0.0; 4], |t| [t.entries_per_unit, (t.factors.len() - 1) as f32, 1.0, 0.0]),
            passes: std::array::from_fn(|k| {
                plan.passes.get(k).map_or([0.0; 4], |p| {
                    [p.share, p.path_per_depth, (p.traversal == Traversal::BackToFront) as u32 as f32, 0.0]
                })
            }),
            space: SpaceUniforms::new(plan.dims, &plan.clip_half_spaces),
        }
    }
}

/// The kernels of a plan as GPU arrays: taps (dx, dy, weight, 0) and, per
/// step of each light pass's traversal, one pass after the other, (first
/// tap, tap count, first row tap, row tap count); row taps
/// are taps (dx, 0, weight, magnification) in the same array.
pub fn kernel_arrays(plan: &FramePlan) -> (Vec<[f32; 4]>, Vec<[u32; 4]>) {
    let mut taps = Vec::new();
    let mut ranges = Vec::with_capacity(plan.passes.len() * plan.slice_count as usize);
    for pass in &plan.passes {
        let starts = kernel_taps(&pass.kernels, &mut taps);
        ranges.extend(pass.kernel_of_step.iter().map(|&k| starts[k as usize]));
    }
    (taps, ranges)
}

/// Appends `kernels`' taps to `taps`; returns each kernel's ranges.
fn kernel_taps(kernels: &[crate::shading::Kernel], taps: &mut Vec<[f32; 4]>) -> Vec<[u32; 4]> {
    let mut starts = Vec::with_capacity(kernels.len());
    for k in kernels {
        let first = taps.len() as u32;
        taps.extend(k.taps.iter().map(|t| [t.dx as f32, t.dy as f32, t.weight, 0.0]));
        let half = (k.row_taps.len() / 2) as i32;
        let first_row = taps.len() as u32;
        taps.extend(k.row_taps.iter().enumerate().map(|(j, w)| [(j as i32 - half) as f32, 0.0, *w, k.magnify]));
        starts.push([first, k.taps.len() as u32, first_row, k.row_taps.len() as u32]);
    }
    starts
}

/// The taps one kernel block holds, its column and row taps together: keep
/// in sync with `shaders/common/occlusion.wgsl` (`KernelBlock`).
pub const BLOCK_TAPS: usize = 1023;

/// A kernel block's size: a header of one vec4 and the taps (16 KiB, the
/// smallest uniform binding every adapter allows).
pub const KERNEL_BLOCK_BYTES: u64 = 16 + 16 * BLOCK_TAPS as u64;

/// The kernels of a plan as uniform blocks (`KernelBlock` in
/// `shaders/common/occlusion.wgsl`: column and row tap counts, then the
/// column taps and the row taps as in [`kernel_arrays`]),
/// each at a multiple of `alignment` bytes.
pub struct KernelBlocks {
    /// Every block, and room after the last for a whole block's binding.
    pub bytes: Vec<u8>,
    /// Per step of each light pass's traversal, one pass after the other:
    /// its kernel's block, `None` for a kernel with more taps than a block
    /// holds or reaching farther than the opacity textures' apron
    /// ([`OPACITY_APRON`]: the block's entry points read without a test).
    pub offsets: Vec<Option<u32>>,
}

pub fn kernel_blocks(plan: &FramePlan, alignment: u32) -> KernelBlocks {
    let mut bytes: Vec<u8> = Vec::new();
    let mut offsets = Vec::with_capacity(plan.passes.len() * plan.slice_count as usize);
    let mut last = 0;
    for pass in &plan.passes {
        let starts: Vec<Option<u32>> = pass
            .kernels
            .iter()
            .map(|k| {
                if k.taps.len() + k.row_taps.len() > BLOCK_TAPS || k.reach_px() > OPACITY_APRON {
                    return None;
                }
                let start = bytes.len().next_multiple_of(alignment as usize);
                bytes.resize(start, 0);
                let counts = [k.taps.len() as u32, k.row_taps.len() as u32, 0, 0];
                bytes.extend_from_slice(bytemuck::cast_slice(&counts));
                let half = (k.row_taps.len() / 2) as i32;
                let column = k.taps.iter().map(|t| [t.dx as f32, t.dy as f32, t.weight, 0.0]);
                let rows = k.row_taps.iter().enumerate().map(|(j, w)| [(j as i32 - half) as f32, 0.0, *w, k.magnify]);
                for tap in column.chain(rows) {
                    bytes.extend_from_slice(bytemuck::cast_slice(&tap));
                }
                last = start;
                Some(start as u32)
            })
            .collect();
        offsets.extend(pass.kernel_of_step.iter().map(|&k| starts[k as usize]));
    }
    bytes.resize(last + KERNEL_BLOCK_BYTES as usize, 0);
    KernelBlocks { bytes, offsets }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FrameParams, Mode, VolumeGeometry};
    use crate::shading::{Kernel, Tap};

    fn mdos_plan() -> FramePlan {
        let dims = [64, 64, 64];
        let voxels = crate::volume::VoxelData::U8(vec![0; 64 * 64 * 64]);
        let volume = crate::volume::Volume::axis_aligned(dims, voxels, glam::DVec3::ONE, glam::DVec3::ZERO).unwrap();
        let params = FrameParams { width: 200, height: 150, mode: Mode::Mdos, ..Default::default() };
        FramePlan::new(&VolumeGeometry::of(&volume), &params)
    }

    /// The block's taps of `step` (over the light passes), if it has one.
    fn block_taps(blocks: &KernelBlocks, step: usize) -> Option<([u32; 2], Vec<[f32; 4]>)> {
        let start = blocks.offsets[step]? as usize;
        let block = &blocks.bytes[start..start + KERNEL_BLOCK_BYTES as usize];
        let counts: [u32; 4] = bytemuck::pod_read_unaligned(&block[..16]);
        let taps = block[16..16 + 16 * (counts[0] + counts[1]) as usize]
            .chunks(16)
            .map(bytemuck::pod_read_unaligned)
            .collect();
        Some(([counts[0], counts[1]], taps))
    }

    #[test]
    fn every_step_finds_its_kernels_taps_in_its_block() {
        let plan = mdos_plan();
        let (taps, ranges) = kernel_arrays(&plan);
        let blocks = kernel_blocks(&plan, 256);
        assert_eq!(blocks.offsets.len(), ranges.len());
        let mut blurs = 0;
        for (step, range) in ranges.iter().enumerate() {
            let (counts, in_block) = block_taps(&blocks, step).expect("a small kernel fits its block");
            assert_eq!(blocks.offsets[step].unwrap() % 256, 0, "aligned for a dynamic offset");
            assert_eq!(counts, [range[1], range[3]]);
            let column = &taps[range[0] as usize..(range[0] + range[1]) as usize];
            let rows = &taps[range[2] as usize..(range[2] + range[3]) as usize];
            assert_eq!(in_block, [column, rows].concat(), "step {step}");
            blurs += (range[3] > 0) as usize;
        }
        assert!(blurs > 0, "no step blurs: the test would not see a row tap");
    }

    #[test]
    fn a_kernel_reaching_past_the_apron_has_no_block() {
        let mut plan = mdos_plan();
        let far = OPACITY_APRON as i32 + 1;
        plan.passes[0].kernels[0] = Kernel::shift(glam::IVec2::new(far, 0));
        let blocks = kernel_blocks(&plan, 256);
        let pass = &plan.passes[0];
        for (step, &k) in pass.kernel_of_step.iter().enumerate() {
            assert_eq!(blocks.offsets[step].is_none(), k == 0, "step {step}");
        }
        let wgsl = include_str!("../../shaders/common/occlusion.wgsl");
        assert!(
            wgsl.contains(&format!("const OPACITY_APRON: i32 = {OPACITY_APRON};")),
            "the shader's apron is another"
        );
    }

    #[test]
    fn a_kernel_with_more_taps_than_a_block_has_none() {
        let mut plan = mdos_plan();
        let tap = Tap { dx: 0, dy: 0, weight: 1.0 / BLOCK_TAPS as f32 };
        let pass = &mut plan.passes[0];
        pass.kernels[0] = Kernel { taps: vec![tap; BLOCK_TAPS], row_taps: vec![1.0], ..Kernel::identity() };
        let blocks = kernel_blocks(&plan, 256);
        let pass = &plan.passes[0];
        assert!(pass.kernel_of_step.contains(&0) && pass.kernel_of_step.iter().any(|&k| k != 0));
        for (step, &k) in pass.kernel_of_step.iter().enumerate() {
            assert_eq!(blocks.offsets[step].is_none(), k == 0, "step {step}");
        }
    }
}
