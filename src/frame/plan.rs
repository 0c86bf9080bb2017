//! Deriving a frame's plan from its parameters and a volume's geometry.

use super::{FrameParams, Mode};
use crate::geometry::{self, Projection, View, light::ResolvedLight};
use crate::shading::{self, Kernel, KernelShape};
use crate::transfer::LUT_SIZE;
use crate::volume::Volume;
use glam::{DMat3, DVec2, Mat3, Mat4};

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
    /// Pixels the volume (and its blurred occlusion) can touch.
    pub footprint: PixelRect,
    pub light: ResolvedLight,
    /// Distinct kernels, and for each slice which one it uses.
    pub kernels: Vec<Kernel>,
    pub kernel_of_slice: Vec<u32>,
    /// The distance the transfer function's opacities refer to (the
    /// smallest voxel spacing, as 3D Slicer sets VTK's unit distance).
    pub opacity_reference_mm: f32,
    pub value_map: ValueMap,
    /// The kept region: n · idx + d ≥ 0 for every entry (index space).
    pub clip_half_spaces: Vec<[f32; 4]>,
    pub warnings: Vec<String>,
}

impl FramePlan {
    pub fn for_volume(volume: &Volume, params: &FrameParams) -> FramePlan {
        FramePlan::new(&VolumeGeometry::of(volume), params)
    }

    pub fn new(volume: &VolumeGeometry, params: &FrameParams) -> FramePlan {
        let dims = volume.dims;
        let world_from_index = volume.world_from_index;
        let (centre, radius) = geometry::bounding_sphere(dims, world_from_index);
        let width = params.width.max(1);
        let height = params.height.max(1);
        let view = params.camera.view(centre, radius, width, height);
        let mut warnings = Vec::new();

        let index_from_view = world_from_index.inverse() * view.view_from_world.inverse();
        let linear: DMat3 = index_from_view.matrix3;
        let min_spacing = volume.min_spacing_mm;

        // Slices span the box's depth range in front of the eye.
        let corners = geometry::box_corners(dims, world_from_index).map(|c| view.view_from_world.transform_point3(c));
        let near_limit = match view.projection {
            Projection::Orthographic => f64::NEG_INFINITY,
            Projection::Perspective { .. } => radius * 1e-3,
        };
        let depths = corners.map(|c| -c.z);
        let nearest = depths.iter().copied().fold(f64::INFINITY, f64::min).max(near_limit);
        let farthest = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut spacing = params.slice_spacing_mm.unwrap_or(0.5 * min_spacing).max(1e-6);
        let mut count = ((farthest - nearest) / spacing).ceil().max(1.0);
        if count > MAX_SLICES as f64 {
            let wanted = spacing;
            spacing = (farthest - nearest) / MAX_SLICES as f64;
            count = MAX_SLICES as f64;
            warnings.push(format!(
                "slice spacing {wanted:.4} mm would need more than {MAX_SLICES} slices; using {spacing:.4} mm"
            ));
        }
        let slice_count = count as u32;
        let first_depth = nearest + 0.5 * spacing;

        let mut light = params.light.resolve(view.view_from_world);
        if params.mode == Mode::Dos {
            // DOS is the headlight case (Schott 2009): its kernel and its
            // specular both take the light at the eye, whatever is set.
            light = ResolvedLight { direction_in_view: glam::DVec3::Z, tilt_rad: 0.0, clamped: None, ..light };
        }
        warnings.extend(light.clamped.clone());
        let (kernels, kernel_of_slice) = kernels(params.mode, &view, &light, spacing, first_depth, slice_count, params);
        let reach = kernels.iter().map(Kernel::reach_px).max().unwrap_or(0);
        let footprint = footprint(&view, &corners, reach + 1);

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
            footprint,
            light,
            kernels,
            kernel_of_slice,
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

    pub fn kernel(&self, slice: u32) -> &Kernel {
        &self.kernels[self.kernel_of_slice[slice as usize] as usize]
    }

    /// Half-extents of the view at unit depth (perspective) or in mm
    /// (orthographic), x then y: a view point is (ndc · scale, −depth).
    pub fn view_scale(&self) -> [f32; 2] {
        let h = self.view.half_height as f32;
        [h * self.view.aspect() as f32, h]
    }

    pub fn perspective(&self) -> bool {
        matches!(self.view.projection, Projection::Perspective { .. })
    }
}

/// Kernels per slice: one for orthographic views; for perspective views the
/// pixel size of the slice spacing changes with depth, so slices at
/// different depths may need their own (shared when within 1 % in scale).
fn kernels(
    mode: Mode,
    view: &View,
    light: &ResolvedLight,
    spacing: f64,
    first_depth: f64,
    count: u32,
    params: &FrameParams,
) -> (Vec<Kernel>, Vec<u32>) {
    if !mode.occlusion() {
        return (vec![Kernel::identity()], vec![0; count as usize]);
    }
    let (aperture, tilt) = (light.aperture_rad, light.tilt_rad);
    let (a, b) = shading::axes_closed_form(spacing, aperture, tilt);
    let (_, _, oc) = shading::axes_by_chain(spacing, aperture, tilt);
    let offset = shading::axis_offset(spacing, tilt);
    let towards_light = View::screen_direction(light.direction_in_view).truncate_or_x();
    let mut kernels: Vec<(f64, Kernel)> = Vec::new();
    let mut of_slice = Vec::with_capacity(count as usize);
    for i in 0..count {
        // The ellipse lies on the previous slice, one spacing nearer.
        let depth = first_depth + (i as f64 - 1.0) * spacing;
        let scale = view.pixels_per_mm(depth.max(1e-6));
        let index = match kernels.iter().position(|(s, _)| (s / scale - 1.0).abs() < 0.01) {
            Some(n) => n,
            None => {
                let shape = KernelShape {
                    a_px: a * scale,
                    b_px: b * scale,
                    oc_px: oc * scale,
                    offset_px: offset * scale,
                    towards_light,
                };
                kernels.push((scale, Kernel::build(shape, params.falloff)));
                kernels.len() - 1
            }
        };
        of_slice.push(index as u32);
    }
    (kernels.into_iter().map(|(_, k)| k).collect(), of_slice)
}

trait UnitOrX {
    fn truncate_or_x(self) -> DVec2;
}

impl UnitOrX for DVec2 {
    /// The unit vector, or +x for a (near) zero vector (a headlight has no direction on screen).
    fn truncate_or_x(self) -> DVec2 {
        self.try_normalize().unwrap_or(DVec2::X)
    }
}

/// The bounding rectangle of the box's projection, grown by `margin` pixels
/// (the blur's reach), clipped to the viewport. A box reaching behind a
/// perspective eye covers the whole viewport.
fn footprint(view: &View, corners_in_view: &[glam::DVec3; 8], margin: u32) -> PixelRect {
    let full = PixelRect { x0: 0, y0: 0, x1: view.width, y1: view.height };
    if matches!(view.projection, Projection::Perspective { .. }) && corners_in_view.iter().any(|c| -c.z <= 1e-9) {
        return full;
    }
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for c in corners_in_view {
        let p = view.pixel_of(*c);
        lo = lo.min(p);
        hi = hi.max(p);
    }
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
        assert_eq!(p.kernels.len(), 1);
        assert!(p.warnings.is_empty());
    }

    #[test]
    fn perspective_kernels_grow_towards_the_eye() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let params = FrameParams {
            width: 200,
            height: 200,
            camera: Camera { projection: Projection::Perspective { fov_y_rad: 0.8 }, ..Default::default() },
            ..Default::default()
        };
        let p = FramePlan::for_volume(&v, &params);
        assert!(p.kernels.len() > 1);
        let first = p.kernel(0).centroid().length();
        let last = p.kernel(p.slice_count - 1).centroid().length();
        assert!(first > last, "nearer slices have larger kernels: {first} vs {last}");
    }

    #[test]
    fn dos_is_lit_from_the_eye_whatever_the_light() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let mut params = FrameParams { mode: Mode::Dos, ..Default::default() };
        params.light.tilt_rad = 1.2; // beyond the limit: no clamping warning either
        params.light.rotation_rad = 2.0;
        let p = FramePlan::for_volume(&v, &params);
        assert_eq!((p.light.direction_in_view, p.light.tilt_rad), (glam::DVec3::Z, 0.0));
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        // A headlight's kernel does not shift: its centroid stays on the pixel.
        assert!(p.kernel(1).centroid().length() < 0.05, "{}", p.kernel(1).centroid());
        let mdos = FramePlan::for_volume(&v, &FrameParams { mode: Mode::Mdos, ..params });
        assert!(mdos.light.tilt_rad > 0.0 && mdos.light.direction_in_view != glam::DVec3::Z);
    }

    #[test]
    fn plain_modes_have_no_blur() {
        let v = PhantomKind::ShadowScene.generate([16, 16, 16]);
        let p = FramePlan::for_volume(&v, &FrameParams { mode: Mode::Slicing, ..Default::default() });
        assert_eq!(p.kernels, vec![Kernel::identity()]);
    }
}
