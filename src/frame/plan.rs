//! Deriving a frame's plan from its parameters and a volume's geometry.

use super::{FrameParams, Mode};
use crate::geometry::{self, Projection, View, light::ResolvedLight};
use crate::shading::{self, Kernel};
use crate::transfer::LUT_SIZE;
use crate::volume::Volume;
use glam::{DMat2, DMat3, DVec2, DVec3, IVec2, Mat3, Mat4, UVec2};

/// A rectangle of whole pixels, `x0..x1` × `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixelRect {
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    /// Grown by `margin` on every side (saturating at 0).
    pub fn grown(&self, margin: u32) -> PixelRect {
        PixelRect {
            x0: self.x0.saturating_sub(margin),
            y0: self.y0.saturating_sub(margin),
            x1: self.x1.saturating_add(margin),
            y1: self.y1.saturating_add(margin),
        }
    }

    /// The pixels in both (empty when they do not overlap).
    pub fn intersection(&self, other: &PixelRect) -> PixelRect {
        let (x0, y0) = (self.x0.max(other.x0), self.y0.max(other.y0));
        PixelRect { x0, y0, x1: self.x1.min(other.x1).max(x0), y1: self.y1.min(other.y1).max(y0) }
    }

    /// Moved by `by` pixels.
    pub fn offset(&self, by: UVec2) -> PixelRect {
        PixelRect { x0: self.x0 + by.x, y0: self.y0 + by.y, x1: self.x1 + by.x, y1: self.y1 + by.y }
    }

    /// The smallest rectangle holding both.
    pub fn union(&self, other: &PixelRect) -> PixelRect {
        PixelRect {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }
}

/// Stored texel value → physical value → lookup-table coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueMap {
    pub slope: f32,
    pub intercept: f32,
    /// Physical value of the table's first entry.
    pub lut_min: f32,
    /// Table entries per physical unit.
    pub lut_scale: f32,
}

impl ValueMap {
    pub fn for_volume(volume: &Volume) -> ValueMap {
        let r = volume.rescale();
        let range = volume.value_range();
        let width = range.width();
        ValueMap {
            slope: r.slope as f32,
            intercept: r.intercept as f32,
            lut_min: range.min as f32,
            lut_scale: if width > 0.0 { ((LUT_SIZE - 1) as f64 / width) as f32 } else { 0.0 },
        }
    }
}

/// What a plan needs of a volume: its grid and value mapping, not its voxels.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeGeometry {
    pub dims: [usize; 3],
    pub world_from_index: glam::DAffine3,
    pub min_spacing_mm: f64,
    pub value_map: ValueMap,
}

impl VolumeGeometry {
    pub fn of(volume: &Volume) -> VolumeGeometry {
        VolumeGeometry {
            dims: volume.dims(),
            world_from_index: volume.world_from_index(),
            min_spacing_mm: volume.spacing_mm().min_element(),
            value_map: ValueMap::for_volume(volume),
        }
    }
}

/// Upper bound on slices per frame: a finer spacing is coarsened, with a warning.
pub const MAX_SLICES: u32 = 8192;

/// Everything a renderer needs to draw one frame of one volume.
#[derive(Clone, Debug)]
pub struct FramePlan {
    pub params: FrameParams,
    pub view: View,
    pub dims: [u32; 3],
    /// View-space point → continuous voxel index.
    pub index_from_view: Mat4,
    /// Index-space gradient → view-space gradient (the transpose of
    /// `index_from_view`'s linear part).
    pub normal_from_index: Mat3,
    pub slice_spacing_mm: f32,
    /// View depth of slice 0, the nearest; slice i is at first + i·spacing.
    pub first_depth_mm: f32,
    pub slice_count: u32,
    /// What the renderers draw: the view, widened in the occlusion modes by
    /// a margin on every side where occluders off screen can shadow what is
    /// on it (same pixel size, same centre). The image shown is the
    /// canvas's pixels `shown`.
    pub canvas: View,
    /// Where the view lies on the canvas (canvas pixels).
    pub shown: PixelRect,
    /// Canvas pixels the volume (and its blurred occlusion) can touch.
    pub footprint: PixelRect,
    pub light: ResolvedLight,
    /// The traversals that draw the frame, their images summed: one, or,
    /// in the occlusion modes when the light's cone reaches past the view
    /// plane, one from each side, each carrying its part of the light.
    pub passes: Vec<LightPass>,
    /// The distance the transfer function's opacities refer to (the
    /// smallest voxel spacing, as 3D Slicer sets VTK's unit distance).
    pub opacity_reference_mm: f32,
    pub value_map: ValueMap,
    /// The kept region: n · idx + d ≥ 0 for every entry (index space).
    pub clip_half_spaces: Vec<[f32; 4]>,
    pub warnings: Vec<String>,
}

/// The order a frame's slices are drawn in. The occlusion modes carry the
/// opacity buffer away from the light: front to back for a light in front
/// of the view plane (the colour composited "under" what is in front),
/// back to front for one behind it ("over" what is behind) — the same
/// image of the same samples, lit from the other side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Traversal {
    FrontToBack,
    BackToFront,
}

impl Traversal {
    /// The slice (0 the nearest) drawn at step `step` of `count`.
    pub fn slice_of_step(self, step: u32, count: u32) -> u32 {
        match self {
            Traversal::FrontToBack => step,
            Traversal::BackToFront => count - 1 - step,
        }
    }

    /// Composites premultiplied sample `src` into `dst`: under what is in
    /// front of it, or over what is behind it.
    #[inline]
    pub fn composite(self, dst: glam::Vec4, src: glam::Vec4) -> glam::Vec4 {
        match self {
            Traversal::FrontToBack => dst + src * (1.0 - dst.w),
            Traversal::BackToFront => src + dst * (1.0 - src.w),
        }
    }
}

/// One traversal of the slices and the part of the light it carries.
#[derive(Clone, Debug, PartialEq)]
pub struct LightPass {
    pub traversal: Traversal,
    /// The part's share of the light: the pass's colour is scaled by it
    /// (the shares of a frame's passes sum to 1).
    pub share: f32,
    /// The part's mean light path per unit of view depth (`shading::Occlusion`).
    pub path_per_depth: f32,
    /// Distinct kernels, and for each step of the traversal (the slice
    /// [`LightPass::slice_of_step`]) which one carries the opacity buffer
    /// to it from the slice drawn before.
    pub kernels: Vec<Kernel>,
    pub kernel_of_step: Vec<u32>,
}

impl LightPass {
    /// The single front-to-back pass of the modes without occlusion.
    fn plain(count: u32) -> LightPass {
        LightPass {
            traversal: Traversal::FrontToBack,
            share: 1.0,
            path_per_depth: 1.0,
            kernels: vec![Kernel::identity()],
            kernel_of_step: vec![0; count as usize],
        }
    }

    /// The slice drawn at step `step` of `count`.
    pub fn slice_of_step(&self, step: u32, count: u32) -> u32 {
        self.traversal.slice_of_step(step, count)
    }

    /// The kernel that carries the opacity buffer to step `step`'s slice.
    pub fn kernel(&self, step: u32) -> &Kernel {
        &self.kernels[self.kernel_of_step[step as usize] as usize]
    }

    /// Per step, how many steps from it on keep each pixel's opacity its
    /// own: the step and the steps right after it whose kernel is the
    /// identity. A GPU dispatch draws them together, the opacity and the
    /// colour kept per pixel between them (`shaders/occlusion.wgsl`).
    pub fn runs(&self) -> Vec<u32> {
        let mut runs = vec![1; self.kernel_of_step.len()];
        for step in (0..runs.len().saturating_sub(1)).rev() {
            if self.kernels[self.kernel_of_step[step + 1] as usize].is_identity() {
                runs[step] += runs[step + 1];
            }
        }
        runs
    }
}

/// A part of the cone with less of the light than this is given to the
/// other part (it would cost a second pass for little): the image changes
/// by at most this share of the difference between the two traversals'
/// images where the part appears.
const MIN_PASS_SHARE: f64 = 0.05;

/// The slices of a frame in the order they are drawn.
#[derive(Clone, Copy)]
struct Stack {
    first_depth: f64,
    spacing: f64,
    count: u32,
    traversal: Traversal,
}

impl Stack {
    /// View depth of the slice drawn at `step`.
    fn depth_of_step(&self, step: u32) -> f64 {
        self.first_depth + self.traversal.slice_of_step(step, self.count) as f64 * self.spacing
    }
}

/// The slices: `wanted` mm apart (farther if that would take more than
/// [`MAX_SLICES`], with a warning) across the box's depth range in front
/// of the eye. Returns the spacing, the count and the first slice's depth.
fn slice_stack(
    view: &View,
    corners: &[DVec3; 8],
    wanted: f64,
    radius: f64,
    warnings: &mut Vec<String>,
) -> (f64, u32, f64) {
    let near_limit = match view.projection {
        Projection::Orthographic => f64::NEG_INFINITY,
        Projection::Perspective { .. } => radius * 1e-3,
    };
    let depths = corners.map(|c| -c.z);
    let nearest = depths.iter().copied().fold(f64::INFINITY, f64::min).max(near_limit);
    let farthest = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let wanted = wanted.max(1e-6);
    let mut spacing = wanted;
    let mut count = ((farthest - nearest) / spacing).ceil().max(1.0);
    if count > MAX_SLICES as f64 {
        spacing = (farthest - nearest) / MAX_SLICES as f64;
        count = MAX_SLICES as f64;
        warnings.push(format!(
            "slice spacing {wanted:.4} mm would need more than {MAX_SLICES} slices; using {spacing:.4} mm"
        ));
    }
    (spacing, count as u32, nearest + 0.5 * spacing)
}

/// The occlusion modes' passes, each carrying light from slice to slice
/// away from the light: the part of its cone in front of the view plane
/// front to back, the part behind it back to front (a part under
/// [`MIN_PASS_SHARE`] goes to the other).
fn light_passes(
    view: &View,
    corners: &[DVec3; 8],
    light: &ResolvedLight,
    falloff: shading::Falloff,
    stack: &Stack,
    penumbra_distance: f64,
) -> Vec<LightPass> {
    let spread_from_centre = perspective_reach(view, corners);
    let parts = [Traversal::FrontToBack, Traversal::BackToFront].map(|traversal| {
        // In the traversal's frame: z towards where the slices come from.
        let d = light.direction_in_view;
        let towards_light = if traversal == Traversal::BackToFront { d * glam::DVec3::new(1.0, 1.0, -1.0) } else { d };
        (traversal, shading::ConeSection::of(towards_light, light.aperture_rad, falloff))
    });
    let kept: f64 = parts.iter().map(|(_, c)| c.share).filter(|&s| s >= MIN_PASS_SHARE).sum();
    parts
        .into_iter()
        .filter(|(_, cone)| cone.share >= MIN_PASS_SHARE)
        .map(|(traversal, cone)| {
            let stack = Stack { traversal, ..*stack };
            let (kernels, kernel_of_step) = kernels(view, &cone, &stack, penumbra_distance, spread_from_centre);
            LightPass {
                traversal,
                share: (cone.share / kept) as f32,
                path_per_depth: cone.path_per_depth as f32,
                kernels,
                kernel_of_step,
            }
        })
        .collect()
}

impl FramePlan {
    pub fn for_volume(volume: &Volume, params: &FrameParams) -> FramePlan {
        FramePlan::new(&VolumeGeometry::of(volume), params)
    }

    /// The view a frame with `params` shows `volume` in: all of a plan a
    /// view's overlays need, without its slices and kernels.
    pub fn view_of(volume: &VolumeGeometry, params: &FrameParams) -> View {
        let (centre, radius) = geometry::bounding_sphere(volume.dims, volume.world_from_index);
        params.camera.view(centre, radius, params.width.max(1), params.height.max(1))
    }

    pub fn new(volume: &VolumeGeometry, params: &FrameParams) -> FramePlan {
        let dims = volume.dims;
        let world_from_index = volume.world_from_index;
        let (_, radius) = geometry::bounding_sphere(dims, world_from_index);
        let view = FramePlan::view_of(volume, params);
        let mut warnings = Vec::new();

        let index_from_view = world_from_index.inverse() * view.view_from_world.inverse();
        let linear: DMat3 = index_from_view.matrix3;
        let min_spacing = volume.min_spacing_mm;

        let corners = geometry::box_corners(dims, world_from_index).map(|c| view.view_from_world.transform_point3(c));
        let (spacing, slice_count, first_depth) =
            slice_stack(&view, &corners, params.slice_spacing_mm.unwrap_or(0.5 * min_spacing), radius, &mut warnings);

        let mut light = params.light.resolve(view.view_from_world);
        if params.mode == Mode::Dos {
            // DOS is the headlight case (Schott 2009): its kernel and its
            // specular both take the light at the eye, whatever is set.
            light = ResolvedLight { direction_in_view: glam::DVec3::Z, tilt_rad: 0.0, ..light };
        }
        let passes = if params.mode.occlusion() {
            let stack = Stack { first_depth, spacing, count: slice_count, traversal: Traversal::FrontToBack };
            light_passes(&view, &corners, &light, params.falloff, &stack, PENUMBRA_DISTANCE_OF_RADIUS * radius)
        } else {
            vec![LightPass::plain(slice_count)]
        };
        let reach = passes.iter().flat_map(|p| p.kernels.iter().map(Kernel::reach_px)).max().unwrap_or(0);
        let margin = if params.mode.occlusion() { canvas_margin(&view, &corners, &passes, reach) } else { UVec2::ZERO };
        let canvas = widened(&view, margin);
        let shown = PixelRect { x0: margin.x, y0: margin.y, x1: margin.x + view.width, y1: margin.y + view.height };
        let footprint = footprint(&canvas, &corners, reach + 1);

        FramePlan {
            params: *params,
            view,
            dims: dims.map(|d| d as u32),
            index_from_view: Mat4::from_cols_array(
                &glam::DMat4::from(index_from_view).to_cols_array().map(|v| v as f32),
            ),
            normal_from_index: Mat3::from_cols_array(&linear.transpose().to_cols_array().map(|v| v as f32)),
            slice_spacing_mm: spacing as f32,
            first_depth_mm: first_depth as f32,
            slice_count,
            canvas,
            shown,
            footprint,
            light,
            passes,
            opacity_reference_mm: min_spacing as f32,
            value_map: volume.value_map,
            clip_half_spaces: params
                .clipping
                .index_half_spaces(world_from_index)
                .iter()
                .map(|h| h.map(|v| v as f32))
                .collect(),
            warnings,
        }
    }

    /// View depth of slice `i`.
    pub fn slice_depth(&self, i: u32) -> f32 {
        self.first_depth_mm + i as f32 * self.slice_spacing_mm
    }

    /// How `pass`'s samples feed its opacity buffer.
    pub fn occlusion_model(&self, pass: &LightPass) -> shading::Occlusion {
        shading::Occlusion {
            depth_per_slice: self.slice_spacing_mm / self.opacity_reference_mm,
            path_per_depth: pass.path_per_depth,
            from_behind: pass.traversal == Traversal::BackToFront,
        }
    }

    /// Half-extents of the canvas at unit depth (perspective) or in mm
    /// (orthographic), x then y: a view point is (ndc · scale, −depth),
    /// ndc over the canvas.
    pub fn view_scale(&self) -> [f32; 2] {
        let h = self.canvas.half_height as f32;
        [h * self.canvas.aspect() as f32, h]
    }

    pub fn perspective(&self) -> bool {
        matches!(self.view.projection, Projection::Perspective { .. })
    }
}

/// The occluder distance, as a share of the volume's bounding radius, at
/// which a shadow's penumbra is as wide as the cone's. The blur carried
/// from slice to slice widens a shadow with the square root of the
/// distance to its occluder, where the cone widens it in proportion: nearer
/// occluders' shadows come out softer than the cone's, farther ones
/// sharper. Chosen by `penumbra validate`'s error table (docs/shadows.md).
pub const PENUMBRA_DISTANCE_OF_RADIUS: f64 = 0.25;

/// The spread the blur may gather before it is applied, in pixels²
/// (largest axis): between blurs the buffer only moves by whole pixels.
/// A separable blur's cost grows with its width, so fewer, wider blurs
/// cost less (on the gecko view: every slice at 1 px², 42 taps per slice;
/// every 4th at 16 px², 23).
const BLUR_AT_VARIANCE_PX2: f64 = 16.0;

/// At most this share of the penumbra distance passes between blurs: the
/// occlusion from the slices since the last blur has not spread yet.
const BLUR_EVERY_OF_DISTANCE: f64 = 0.125;

/// The light rays' spread from the view's centre (perspective) is applied
/// once it moves the volume's projection's farthest pixel this far: each
/// magnified read resamples the buffer bilinearly, which blurs it by up to
/// ¼ px², so fewer, larger ones blur less; until then a pixel's shadow may
/// lie up to this far off (less nearer the centre). On the shadow scene
/// in a 60° view, 2 px put the shadow 0.6 px from the oracle's where a
/// single offset for every pixel put it 7 px off, and widened a 5°
/// penumbra to 2.5 px (1.5 px the oracle's, 2.0 px without magnifying;
/// 0.5 px at every px: 2.7 px).
const MAGNIFY_AT_PX: f64 = 2.0;

/// In perspective, the farthest pixel of the volume's projection from the
/// view's centre (twice the view's half-diagonal where the eye is inside
/// the box); `None` in orthographic views.
fn perspective_reach(view: &View, corners_in_view: &[glam::DVec3; 8]) -> Option<f64> {
    if !matches!(view.projection, Projection::Perspective { .. }) {
        return None;
    }
    let centre = DVec2::new(view.width as f64, view.height as f64) / 2.0;
    Some(match projected_bounds(view, corners_in_view) {
        Some((lo, hi)) => (lo - centre).abs().max((hi - centre).abs()).length(),
        None => 2.0 * centre.length(),
    })
}

/// Kernels per step of the traversal (module `shading::kernel`): step j's
/// moves the buffer by whole pixels as it follows the total shift towards
/// the light (`buffer_offsets`) and, every few steps, blurs it by the
/// spread gathered since the last blur — so the buffer's content has, after
/// any run of slices, the cone's mean shift (to within `MOVE_AT_PX`) and a
/// spread ∝ the distance.
/// `cone` is in the traversal's frame (its z towards the slice drawn
/// before). In perspective views the pixel size of a slice step changes
/// with depth (each step is measured at the depth of the slice drawn
/// before), and a light ray crosses deeper slices farther from the view's
/// centre, by the ratio of the depths: the buffer is read magnified (or,
/// drawn back to front, shrunk) by it, once it would move a pixel of the
/// volume's projection by `MAGNIFY_AT_PX`. Identical kernels are shared.
fn kernels(
    view: &View,
    cone: &shading::ConeSection,
    stack: &Stack,
    penumbra_distance: f64,
    spread_from_centre: Option<f64>,
) -> (Vec<Kernel>, Vec<u32>) {
    // View x right, y up → pixels x right, y down.
    let mean_px = DVec2::new(cone.mean.x, -cone.mean.y);
    let c = cone.covariance;
    let cov_px = DMat2::from_cols(DVec2::new(c.x_axis.x, -c.x_axis.y), DVec2::new(-c.y_axis.x, c.y_axis.y));
    let spacing = stack.spacing;
    let blur_every = ((BLUR_EVERY_OF_DISTANCE * penumbra_distance / spacing).floor() as u32).max(1);
    // Each step's total shift, blur and magnification first: where the
    // blurs fall does not depend on how the buffer moves. Step 0 has none:
    // nothing lies nearer the light than the first slice.
    let mut steps = Vec::with_capacity(stack.count.saturating_sub(1) as usize);
    let mut total = DVec2::ZERO;
    let (mut pending, mut since) = (DMat2::ZERO, 0u32);
    let mut magnify = 1.0f64;
    for j in 1..stack.count {
        // The step ends on the slice drawn before, one spacing nearer the light.
        let (before, depth) = (stack.depth_of_step(j - 1).max(1e-6), stack.depth_of_step(j));
        let scale = view.pixels_per_mm(before);
        total += mean_px * (spacing * scale);
        pending += cov_px * (spacing * penumbra_distance * scale * scale);
        since += 1;
        if spread_from_centre.is_some() {
            magnify *= depth / before;
        }
        let largest = pending.x_axis.x.max(pending.y_axis.y);
        let blur = (largest >= BLUR_AT_VARIANCE_PX2 || (since >= blur_every && largest > 1e-6)).then(|| {
            since = 0;
            std::mem::replace(&mut pending, DMat2::ZERO)
        });
        let magnify_due = spread_from_centre.is_some_and(|r| (magnify - 1.0).abs() * r >= MAGNIFY_AT_PX);
        let magnify = magnify_due.then(|| std::mem::replace(&mut magnify, 1.0) as f32);
        steps.push((total, blur, magnify));
    }
    let totals: Vec<DVec2> = steps.iter().map(|s| s.0).collect();
    let blurs: Vec<bool> = steps.iter().map(|s| s.1.is_some()).collect();
    let mut kernels: Vec<Kernel> = vec![Kernel::identity()];
    let mut of_step = vec![0];
    let mut carried = IVec2::ZERO;
    // Blurs of one spread differ only in their move (in orthographic views
    // every blur has one spread): each is fitted once.
    let mut fitted: Vec<(DMat2, Kernel)> = Vec::new();
    for ((_, blur, magnify), offset) in steps.into_iter().zip(buffer_offsets(&totals, &blurs)) {
        let by = offset - std::mem::replace(&mut carried, offset);
        let mut kernel = match blur {
            Some(spread) => {
                let still = match fitted.iter().find(|(s, _)| *s == spread) {
                    Some((_, k)) => k.clone(),
                    None => {
                        let k = Kernel::gaussian(spread, IVec2::ZERO);
                        fitted.push((spread, k.clone()));
                        k
                    }
                };
                still.moved(by)
            }
            None => Kernel::shift(by),
        };
        if let Some(m) = magnify {
            kernel = kernel.magnified(m);
        }
        let index = kernels.iter().position(|k| *k == kernel).unwrap_or_else(|| {
            kernels.push(kernel);
            kernels.len() - 1
        });
        of_step.push(index as u32);
    }
    (kernels, of_step)
}

/// How far the buffer may lag or lead the total shift towards the light
/// between two blurs that it does not move between (whole pixels moved
/// against the cone's mean; largest axis). Elsewhere it is within half a
/// pixel.
const MOVE_AT_PX: f64 = 1.0;

/// Where the buffer lies on each step, in whole pixels, given the total
/// shift after each (`totals`) and the steps that blur (`blurs`). A move
/// between blurs takes a step of its own (a dispatch on the GPU), and
/// where the light's x and y shifts round on different slices there are
/// twice as many; a blur moves the buffer for free (its taps are offset).
/// So where the shift drifts by no more than a pixel until the next blur,
/// the blur moves the buffer to the middle of that drift, rounded, and it
/// stays there — lagging or leading the shift by at most `MOVE_AT_PX`; a
/// faster drift moves it on every step to the rounded shift.
fn buffer_offsets(totals: &[DVec2], blurs: &[bool]) -> Vec<IVec2> {
    // Per step, the total on the last step before the next blur.
    let mut last = totals.to_vec();
    for j in (0..totals.len().saturating_sub(1)).rev() {
        if !blurs[j + 1] {
            last[j] = last[j + 1];
        }
    }
    let (mut at, mut held) = (IVec2::ZERO, false);
    let mut offsets = Vec::with_capacity(totals.len());
    for (j, total) in totals.iter().enumerate() {
        if blurs[j] {
            let drift = last[j] - *total;
            held = drift.abs().max_element() <= 2.0 * (MOVE_AT_PX - 0.5);
            if held {
                at = (*total + drift * 0.5).round().as_ivec2();
            }
        }
        if !held {
            at = total.round().as_ivec2();
        }
        offsets.push(at);
    }
    offsets
}

/// The canvas may hold this many times the view's pixels, or
/// `MIN_CANVAS_PIXELS` where that is more (small views), but no more than
/// `MAX_CANVAS_PIXELS` (unless the view itself has more): beyond, occluders
/// farther off screen cast nothing. The occlusion passes' cost and memory
/// grow with the canvas.
const MAX_CANVAS_OF_VIEW: f64 = 4.0;
const MIN_CANVAS_PIXELS: f64 = 1024.0 * 1024.0;
const MAX_CANVAS_PIXELS: f64 = 8.0 * 1024.0 * 1024.0;

/// The margin (x, y) the canvas adds on each side of the view: as far as
/// the volume's projection (and the blur's reach) runs past the view's
/// edges, but no farther than the light carries a shadow across the whole
/// stack — its total shift, three standard deviations of its total spread
/// and one kernel's reach — and within the canvas's pixel budget.
fn canvas_margin(view: &View, corners_in_view: &[glam::DVec3; 8], passes: &[LightPass], reach: u32) -> UVec2 {
    let size = DVec2::new(view.width as f64, view.height as f64);
    let grown = (reach + 1) as f64;
    let overhang = match projected_bounds(view, corners_in_view) {
        Some((lo, hi)) => (DVec2::splat(grown) - lo).max(hi + grown - size).max(DVec2::ZERO),
        None => DVec2::splat(f64::INFINITY),
    };
    // The farthest any light pass carries a shadow, per axis.
    let carried = passes.iter().fold(DVec2::ZERO, |most, pass| {
        let moments: Vec<(DVec2, DMat2)> = pass.kernels.iter().map(|k| (k.centroid(), k.covariance())).collect();
        let (shift, spread) = pass
            .kernel_of_step
            .iter()
            .map(|&k| moments[k as usize])
            .fold((DVec2::ZERO, DMat2::ZERO), |(m, c), (dm, dc)| (m + dm, c + dc));
        let sigma = DVec2::new(spread.x_axis.x, spread.y_axis.y).max(DVec2::ZERO);
        most.max(shift.abs() + 3.0 * DVec2::new(sigma.x.sqrt(), sigma.y.sqrt()) + grown)
    });
    let wanted = overhang.min(carried).ceil();
    if wanted == DVec2::ZERO {
        return UVec2::ZERO;
    }
    // The largest s ≤ 1 with (w + 2 s mx)(h + 2 s my) within the budget.
    let pixels = size.x * size.y;
    let budget = (MAX_CANVAS_OF_VIEW * pixels).clamp(MIN_CANVAS_PIXELS, MAX_CANVAS_PIXELS).max(pixels);
    let (a, b, c) = (4.0 * wanted.x * wanted.y, 2.0 * (size.x * wanted.y + size.y * wanted.x), pixels - budget);
    let s = if a + b + c <= 0.0 {
        1.0
    } else if a > 0.0 {
        (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
    } else {
        -c / b
    };
    (wanted * s.clamp(0.0, 1.0)).floor().as_uvec2()
}

/// The view grown by `margin` pixels on every side: the same pixels, more of them.
fn widened(view: &View, margin: UVec2) -> View {
    let (width, height) = (view.width + 2 * margin.x, view.height + 2 * margin.y);
    View { width, height, half_height: view.half_height * height as f64 / view.height.max(1) as f64, ..*view }
}

/// The box's projection's bounding rectangle (continuous pixels), or
/// `None` when it reaches behind a perspective eye.
fn projected_bounds(view: &View, corners_in_view: &[glam::DVec3; 8]) -> Option<(DVec2, DVec2)> {
    if matches!(view.projection, Projection::Perspective { .. }) && corners_in_view.iter().any(|c| -c.z <= 1e-9) {
        return None;
    }
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for c in corners_in_view {
        let p = view.pixel_of(*c);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    Some((lo, hi))
}

/// The bounding rectangle of the box's projection, grown by `margin` pixels
/// (the blur's reach), clipped to the viewport. A box reaching behind a
/// perspective eye covers the whole viewport.
fn footprint(view: &View, corners_in_view: &[glam::DVec3; 8], margin: u32) -> PixelRect {
    let full = PixelRect { x0: 0, y0: 0, x1: view.width, y1: view.height };
    let Some((lo, hi)) = projected_bounds(view, corners_in_view) else {
        return full;
    };
    let m = margin as f64;
    let clamp_x = |v: f64| v.clamp(0.0, view.width as f64) as u32;
    let clamp_y = |v: f64| v.clamp(0.0, view.height as f64) as u32;
    PixelRect {
        x0: clamp_x((lo.x - m).floor()),
        y0: clamp_y((lo.y - m).floor()),
        x1: clamp_x((hi.x + m).ceil()),
        y1: clamp_y((hi.y + m).ceil()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Camera;
    use crate::phantom::PhantomKind;

    #[test]
    fn slices_cover_the_box_at_half_voxel_spacing() {
        let v = PhantomKind::ShadowScene.generate([32, 32, 32]);
        let p = FramePlan::for_volume(&v, &FrameParams { width: 64, height: 64, ..Default::default() });
        assert_eq!(p.slice_spacing_mm, 2.0, "half of 4 mm voxels");
        // The box is 128 mm deep seen from the front: 64 slices.
        assert_eq!(p.slice_count, 64);
        assert!(!p.footprint.is_empty());
        assert!(
            p.passes[0].kernels.len() <= 8,
            "whole-pixel moves and one blur: {} kernels",
            p.passes[0].kernels.len()
        );
        assert!(p.warnings.is_empty());
    }

    /// The sum of every slice's move and the sum of their spreads.
    fn totals(p: &FramePlan) -> (DVec2, DMat2) {
        (0..p.slice_count)
            .map(|i| (p.passes[0].kernel(i).centroid(), p.passes[0].kernel(i).covariance()))
            .fold((DVec2::ZERO, DMat2::ZERO), |(m, c), (dm, dc)| (m + dm, c + dc))
    }

    fn mdos(tilt_deg: f64, rotation_deg: f64, spacing_mm: f64) -> FramePlan {
        let v = PhantomKind::ShadowScene.generate([32, 32, 32]);
        let mut params =
            FrameParams { width: 128, height: 128, slice_spacing_mm: Some(spacing_mm), ..Default::default() };
        params.light.tilt_rad = tilt_deg.to_radians();
        params.light.rotation_rad = rotation_deg.to_radians();
        params.light.aperture_rad = 20f64.to_radians();
        FramePlan::for_volume(&v, &params)
    }

    #[test]
    fn the_kernels_move_by_the_cones_mean_in_whole_pixels() {
        for tilt in [0.0, 15.0, 30.0, 45.0] {
            let p = mdos(tilt, 135.0, 1.0);
            for k in &p.passes[0].kernels {
                assert!(k.centroid().distance(k.centroid().round()) < 1e-5, "a whole-pixel move: {}", k.centroid());
            }
            let cone =
                crate::shading::ConeSection::of(p.light.direction_in_view, p.light.aperture_rad, p.params.falloff);
            let depth = (p.slice_count - 1) as f64 * p.slice_spacing_mm as f64;
            let wanted = DVec2::new(cone.mean.x, -cone.mean.y) * depth * p.view.pixels_per_mm(1.0);
            let (moved, _) = totals(&p);
            let off = (moved - wanted).abs().max_element();
            assert!(off <= MOVE_AT_PX + 1e-6, "tilt {tilt}°: moved {moved}, the cone's mean {wanted}");
        }
    }

    /// A shift drifting `per_step` pixels a step, blurred every `every` steps.
    fn offsets(per_step: DVec2, every: usize, count: usize) -> (Vec<DVec2>, Vec<bool>, Vec<IVec2>) {
        let totals: Vec<DVec2> = (1..=count).map(|j| per_step * j as f64).collect();
        let blurs: Vec<bool> = (1..=count).map(|j| j % every == 0).collect();
        let offsets = buffer_offsets(&totals, &blurs);
        (totals, blurs, offsets)
    }

    #[test]
    fn the_buffer_holds_still_between_blurs_where_the_shift_drifts_a_pixel_at_most() {
        // 0.15 px a step, a blur every 4th: a drift of 0.45 px over each.
        let (totals, blurs, at) = offsets(DVec2::new(0.15, -0.1), 4, 400);
        for j in 0..totals.len() {
            let lag = (totals[j] - at[j].as_dvec2()).abs().max_element();
            assert!(lag <= MOVE_AT_PX + 1e-9, "step {j}: the buffer {} against the shift {}", at[j], totals[j]);
            if j > 0 && !blurs[j] && blurs[..j].contains(&true) {
                assert_eq!(at[j], at[j - 1], "step {j}: a move between blurs");
            }
        }
        // Not vacuous: the buffer follows the shift, it moves at blurs.
        assert!(at.last().unwrap().as_dvec2().distance(*totals.last().unwrap()) <= 1.5);
        assert!(at.windows(2).filter(|w| w[0] != w[1]).count() > 40);
    }

    #[test]
    fn a_faster_drift_moves_the_buffer_to_the_rounded_shift_on_every_step() {
        // 0.45 px a step: 1.35 px over a blur's interval, too far to hold.
        let (totals, _, at) = offsets(DVec2::new(0.45, 0.2), 4, 200);
        for j in 0..totals.len() {
            assert_eq!(at[j], totals[j].round().as_ivec2(), "step {j}");
        }
    }

    #[test]
    fn a_run_is_a_step_and_the_identity_steps_right_after_it() {
        let p = mdos(30.0, 135.0, 1.0);
        let pass = &p.passes[0];
        let identity = |step: u32| pass.kernel(step).is_identity();
        let runs = pass.runs();
        let (mut step, mut fused) = (0, 0);
        while step < p.slice_count {
            let run = runs[step as usize];
            let end = step + run;
            assert!(
                (step + 1..end).all(identity),
                "steps {step}..{end}: a run holds only identity steps after its first"
            );
            assert!(end == p.slice_count || !identity(end), "step {end}: the run could go on");
            fused += run - 1;
            step = end;
        }
        assert_eq!(step, p.slice_count, "the runs cover the steps once");
        assert!(fused > 0 && fused < p.slice_count - 1, "some steps fused, some not: {fused} of {}", p.slice_count);
    }

    #[test]
    fn spread_grows_with_depth_not_with_slices_nor_the_lights_rotation() {
        let spread = |p: &FramePlan| {
            let (_, c) = totals(p);
            let (tr, det) = (c.x_axis.x + c.y_axis.y, c.determinant());
            let root = (tr * tr / 4.0 - det).max(0.0).sqrt();
            (tr / 2.0 + root, tr / 2.0 - root) // the covariance's axes
        };
        let base = spread(&mdos(30.0, 135.0, 1.0));
        for other in [mdos(30.0, 135.0, 0.5), mdos(30.0, 0.0, 1.0), mdos(30.0, 180.0, 0.5), mdos(30.0, 250.0, 2.0)] {
            let s = spread(&other);
            // The last blur may gather a few slices less, and each step adds a slice's share.
            let close = |a: f64, b: f64| (a / b - 1.0).abs() < 0.06;
            assert!(close(s.0, base.0) && close(s.1, base.1), "axes {s:?} vs {base:?}");
        }
        assert!(base.0 > base.1, "longer along the tilted light");
    }

    #[test]
    fn perspective_steps_are_larger_towards_the_eye() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let params = FrameParams {
            width: 200,
            height: 200,
            camera: Camera { projection: Projection::Perspective { fov_y_rad: 0.8 }, ..Default::default() },
            ..Default::default()
        };
        let p = FramePlan::for_volume(&v, &params);
        let half = p.slice_count / 2;
        let moved = |r: std::ops::Range<u32>| r.map(|i| p.passes[0].kernel(i).centroid()).sum::<DVec2>().length();
        let (near, far) = (moved(0..half), moved(half..2 * half));
        assert!(near > far, "nearer slices move farther in pixels: {near} vs {far}");
    }

    #[test]
    fn perspective_reads_magnify_by_the_ratio_of_depths() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let camera = Camera { projection: Projection::Perspective { fov_y_rad: 1.0 }, ..Default::default() };
        let p = FramePlan::for_volume(&v, &FrameParams { width: 200, height: 200, camera, ..Default::default() });
        let total: f64 = (0..p.slice_count).map(|i| p.passes[0].kernel(i).magnify as f64).product();
        let whole = p.slice_depth(p.slice_count - 1) as f64 / p.slice_depth(0) as f64;
        assert!(total > 1.0 && total <= whole * 1.0001, "magnified {total} of the depths' ratio {whole}");
        // What is left unapplied moves the farthest pixel less than MAGNIFY_AT_PX.
        let reach = perspective_reach(&p.view, &[glam::DVec3::ZERO; 8]).unwrap();
        assert!((whole / total - 1.0) * reach < MAGNIFY_AT_PX * 2.0, "left {}", whole / total);
        let ortho = FramePlan::for_volume(&v, &FrameParams { width: 200, height: 200, ..Default::default() });
        assert!(ortho.passes[0].kernels.iter().all(|k| k.magnify == 1.0));
    }

    #[test]
    fn dos_is_lit_from_the_eye_whatever_the_light() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let mut params = FrameParams { mode: Mode::Dos, ..Default::default() };
        params.light.tilt_rad = 1.2; // DOS ignores the light, and says nothing about it
        params.light.rotation_rad = 2.0;
        let p = FramePlan::for_volume(&v, &params);
        assert_eq!((p.light.direction_in_view, p.light.tilt_rad), (glam::DVec3::Z, 0.0));
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        // A headlight's kernel does not shift: its centroid stays on the pixel.
        assert!(p.passes[0].kernel(1).centroid().length() < 0.05, "{}", p.passes[0].kernel(1).centroid());
        let mdos = FramePlan::for_volume(&v, &FrameParams { mode: Mode::Mdos, ..params });
        assert!(mdos.light.tilt_rad > 0.0 && mdos.light.direction_in_view != glam::DVec3::Z);
    }

    #[test]
    fn the_canvas_widens_the_view_only_where_off_screen_occluders_can_shadow_it() {
        let v = PhantomKind::ShadowScene.generate([32, 32, 32]);
        let params = |mode, zoom| {
            let mut p = FrameParams { mode, width: 120, height: 80, ..Default::default() };
            p.camera.zoom = zoom;
            p.light.tilt_rad = 40f64.to_radians();
            p
        };
        let fits = FramePlan::for_volume(&v, &params(Mode::Mdos, 0.8));
        assert_eq!((fits.canvas, fits.shown), (fits.view, PixelRect { x0: 0, y0: 0, x1: 120, y1: 80 }));
        let zoomed = FramePlan::for_volume(&v, &params(Mode::Mdos, 4.0));
        let (c, s) = (zoomed.canvas, zoomed.shown);
        assert!(s.x0 > 0 && s.y0 > 0, "margins {s:?}");
        assert_eq!((c.width, c.height), (120 + 2 * s.x0, 80 + 2 * s.y0), "symmetric margins");
        assert!((c.pixels_per_mm(1.0) - zoomed.view.pixels_per_mm(1.0)).abs() < 1e-9, "the same pixel size");
        // A canvas pixel and the view's pixel it shows see the same point.
        let p = DVec2::new(17.5, 33.5);
        let q = p + DVec2::new(s.x0 as f64, s.y0 as f64);
        assert!(zoomed.view.view_point(p, 50.0).distance(c.view_point(q, 50.0)) < 1e-9);
        assert!((c.width * c.height) as f64 <= MIN_CANVAS_PIXELS.max(MAX_CANVAS_OF_VIEW * 120.0 * 80.0));
        // Close up, the light carries shadows farther than the budget allows.
        let near = FramePlan::for_volume(&v, &params(Mode::Mdos, 40.0)).canvas;
        assert!((near.width * near.height) as f64 <= MIN_CANVAS_PIXELS, "{}×{}", near.width, near.height);
        let plain = FramePlan::for_volume(&v, &params(Mode::Slicing, 4.0));
        assert_eq!(plain.canvas, plain.view, "plain modes draw the view alone");
    }

    #[test]
    fn plain_modes_have_no_blur() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let p = FramePlan::for_volume(&v, &FrameParams { mode: Mode::Slicing, ..Default::default() });
        assert_eq!(p.passes[0].kernels, vec![Kernel::identity()]);
    }
}
