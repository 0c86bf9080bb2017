//! GPU mirrors of the per-frame data.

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
