//! An independent reference of the optical model: what MDOS approximates,
//! computed directly, slowly, in world space.
//!
//! For every pixel a ray is marched front to back through the volume (its
//! own trilinear sampling and classification, no slices, no footprint, no
//! kernels). Every sample that shows is lit by the light arriving through
//! the cone about the light direction: for each of a set of directions in
//! the cone (weighted by the fall-off and by solid angle) the optical depth
//! along that direction is integrated out of the volume, and the sample's
//! visibility is 1 / (1 + the weighted mean depth) — the model's eq. 13,
//! with the occlusion the cone actually meets instead of a blurred buffer.
//!
//! It shares no code with `frame`, `shading` or the renderers: it is the
//! yardstick for their shadows (offset, penumbra, darkness), which must not
//! depend on slice spacing, zoom or pan. `measure` turns images of the
//! shadow scene into the figures `penumbra validate` tabulates.

pub mod measure;

use crate::geometry::{Projection, View};
use crate::shading::Falloff;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use glam::{DAffine3, DVec2, DVec3};
use rayon::prelude::*;

/// A directional light seen through a cone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeLight {
    /// Unit vector towards the light, world space.
    pub towards_light: DVec3,
    /// Half-angle of the cone.
    pub aperture_rad: f64,
    pub falloff: Falloff,
}

impl ConeLight {
    /// The light at `tilt_rad` from the direction towards the eye, turned
    /// by `rotation_rad` about it from the screen's +x towards its +y (up).
    pub fn in_view(view: &View, tilt_rad: f64, rotation_rad: f64, aperture_rad: f64, falloff: Falloff) -> ConeLight {
        let world_from_view = view.view_from_world.inverse();
        let (st, ct) = tilt_rad.sin_cos();
        let in_view = DVec3::new(st * rotation_rad.cos(), st * rotation_rad.sin(), ct);
        ConeLight { towards_light: world_from_view.transform_vector3(in_view).normalize(), aperture_rad, falloff }
    }
}

/// Quality knobs: finer is slower and closer to the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quality {
    /// Eye-ray step, in units of the smallest voxel spacing.
    pub ray_step: f64,
    /// Light-ray step, in the same units.
    pub light_step: f64,
    /// The cone's directions lie on rings this many degrees apart at most
    /// (spokes on a ring as far apart as the rings): a shadow is the sum
    /// of one sharp shadow per direction, smooth only when they overlap.
    pub direction_spacing_deg: f64,
    /// But on no more rings than this (≈ π·rings² directions).
    pub max_rings: usize,
}

impl Default for Quality {
    fn default() -> Self {
        Quality { ray_step: 0.125, light_step: 0.5, direction_spacing_deg: 2.0, max_rings: 8 }
    }
}

/// Opacity ln 255 per reference distance counts as opaque (the renderers'
/// convention, restated here: transmittance 1/255).
const MAX_DEPTH_PER_REFERENCE: f64 = 5.541_263_545_158_426;

/// Rays stop when this opaque: later samples add less than 0.3 of a level.
const OPAQUE: f64 = 0.999;

/// The volume as the oracle reads it: physical values, trilinear, with
/// extinction per mm from the transfer function.
struct Field<'a> {
    values: Vec<f32>,
    dims: [usize; 3],
    index_from_world: DAffine3,
    tf: &'a TransferFunction,
    /// Opacity reference distance (the smallest spacing), mm.
    reference_mm: f64,
    /// Whether any voxel of the brick (8³, with its neighbours) can hold
    /// extinction: light rays cross empty bricks in one step.
    dense: Vec<bool>,
    brick_dims: [usize; 3],
}

const BRICK: usize = 8;

impl<'a> Field<'a> {
    fn new(volume: &Volume, tf: &'a TransferFunction) -> Field<'a> {
        let dims = volume.dims();
        let rescale = volume.rescale();
        let values: Vec<f32> =
            (0..volume.voxel_count()).map(|n| rescale.apply(volume.voxels().get_f64(n)) as f32).collect();
        let brick_dims = dims.map(|d| d.div_ceil(BRICK));
        // A brick is dense when a voxel that samples in it interpolate from
        // (its own and the next one up each axis, so one voxel beyond) can
        // be opaque.
        let mut dense = vec![false; brick_dims.iter().product()];
        let bricks_of = |v: usize, n: usize| (v.saturating_sub(1) / BRICK)..=((v / BRICK).min(n - 1));
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let v = values[i + dims[0] * (j + dims[1] * k)];
                    if tf.evaluate(v as f64)[3] <= 0.0 {
                        continue;
                    }
                    for bk in bricks_of(k, brick_dims[2]) {
                        for bj in bricks_of(j, brick_dims[1]) {
                            for bi in bricks_of(i, brick_dims[0]) {
                                dense[bi + brick_dims[0] * (bj + brick_dims[1] * bk)] = true;
                            }
                        }
                    }
                }
            }
        }
        Field {
            values,
            dims,
            index_from_world: volume.index_from_world(),
            tf,
            reference_mm: volume.spacing_mm().min_element(),
            dense,
            brick_dims,
        }
    }

    fn inside(&self, idx: DVec3) -> bool {
        (0..3).all(|a| idx[a] >= -0.5 && idx[a] <= self.dims[a] as f64 - 0.5)
    }

    /// Trilinear physical value at a continuous index (edges clamped).
    fn value(&self, idx: DVec3) -> f64 {
        let [nx, ny, nz] = self.dims;
        let clamp = |v: f64, n: usize| v.clamp(0.0, (n - 1) as f64);
        let p = DVec3::new(clamp(idx.x, nx), clamp(idx.y, ny), clamp(idx.z, nz));
        let base = p.floor();
        let f = p - base;
        let (i, j, k) = (base.x as usize, base.y as usize, base.z as usize);
        let (i1, j1, k1) = ((i + 1).min(nx - 1), (j + 1).min(ny - 1), (k + 1).min(nz - 1));
        let at = |i: usize, j: usize, k: usize| self.values[i + nx * (j + ny * k)] as f64;
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let x00 = lerp(at(i, j, k), at(i1, j, k), f.x);
        let x10 = lerp(at(i, j1, k), at(i1, j1, k), f.x);
        let x01 = lerp(at(i, j, k1), at(i1, j, k1), f.x);
        let x11 = lerp(at(i, j1, k1), at(i1, j1, k1), f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z)
    }

    /// Extinction per mm for opacity `alpha_ref` over the reference distance.
    fn extinction(&self, alpha_ref: f64) -> f64 {
        if alpha_ref <= 0.0 {
            return 0.0;
        }
        (-(1.0 - alpha_ref).max(0.0).ln()).min(MAX_DEPTH_PER_REFERENCE) / self.reference_mm
    }

    /// The brick a sample at `idx` reads from (edges clamped).
    fn brick_of(&self, idx: DVec3) -> [usize; 3] {
        std::array::from_fn(|a| ((idx[a].max(0.0) as usize) / BRICK).min(self.brick_dims[a] - 1))
    }

    fn dense(&self, b: [usize; 3]) -> bool {
        let [bx, by, _] = self.brick_dims;
        self.dense[b[0] + bx * (b[1] + by * b[2])]
    }

    /// Optical depth from world point `from` along unit `direction` to the
    /// volume's edge, by the midpoint rule with step `step_mm`; bricks that
    /// cannot hold extinction are crossed without sampling.
    fn depth_along(&self, from: DVec3, direction: DVec3, step_mm: f64) -> f64 {
        let start = self.index_from_world.transform_point3(from);
        let step = self.index_from_world.transform_vector3(direction) * step_mm;
        let mut depth = 0.0;
        let mut s = 0.5;
        loop {
            let idx = start + step * s;
            if !self.inside(idx) {
                return depth;
            }
            let b = self.brick_of(idx);
            if self.dense(b) {
                depth += self.extinction(self.tf.evaluate(self.value(idx))[3]) * step_mm;
                s += 1.0;
                continue;
            }
            // The steps to this brick's far side.
            let mut to_exit = f64::INFINITY;
            for a in 0..3 {
                if step[a].abs() > 1e-12 {
                    let side = if step[a] > 0.0 { ((b[a] + 1) * BRICK) as f64 } else { (b[a] * BRICK) as f64 };
                    to_exit = to_exit.min((side - idx[a]) / step[a]);
                }
            }
            s += to_exit.max(0.0).floor() + 1.0;
        }
    }
}

/// The cone's directions and their normalised weights.
fn cone_directions(light: &ConeLight, q: &Quality) -> Vec<(DVec3, f64)> {
    let axis = light.towards_light.normalize();
    if light.aperture_rad < 1e-9 {
        return vec![(axis, 1.0)];
    }
    let u = axis.any_orthonormal_vector();
    let v = axis.cross(u);
    let mut dirs = Vec::new();
    let rings =
        ((light.aperture_rad.to_degrees() / q.direction_spacing_deg).ceil() as usize).clamp(3, q.max_rings.max(3));
    for r in 0..rings {
        let k = (r as f64 + 0.5) / rings as f64;
        let psi = k * light.aperture_rad;
        // As many spokes as keep them a ring spacing apart, six at least.
        let spokes = ((std::f64::consts::TAU * (r as f64 + 0.5)).round() as usize).max(6);
        // Each direction stands for its share of the ring's solid angle.
        let w = light.falloff.weight(k) * psi.sin() / spokes as f64;
        for s in 0..spokes {
            let phi = std::f64::consts::TAU * (s as f64 + 0.5 * (r % 2) as f64) / spokes as f64;
            dirs.push((axis * psi.cos() + (u * phi.cos() + v * phi.sin()) * psi.sin(), w));
        }
    }
    let total: f64 = dirs.iter().map(|d| d.1).sum();
    dirs.into_iter().map(|(d, w)| (d, w / total)).collect()
}

/// The image MDOS approximates: unshaded colours lit through the cone,
/// composited front to back over `background` (linear RGBA, straight), as
/// straight-alpha RGBA8.
pub fn render(
    volume: &Volume,
    tf: &TransferFunction,
    view: &View,
    light: &ConeLight,
    background: [f32; 4],
    quality: &Quality,
) -> image::RgbaImage {
    let field = Field::new(volume, tf);
    let directions = cone_directions(light, quality);
    let (w, h) = (view.width, view.height);
    let world_from_view = view.view_from_world.inverse();
    let reference = field.reference_mm;
    let (ray_step, light_step) = (quality.ray_step * reference, quality.light_step * reference);
    let pixels: Vec<[f64; 4]> = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let ndc = DVec2::new((x as f64 + 0.5) / w as f64 * 2.0 - 1.0, 1.0 - (y as f64 + 0.5) / h as f64 * 2.0);
            let aspect = w as f64 / h as f64;
            let lateral = DVec2::new(ndc.x * aspect, ndc.y) * view.half_height;
            let (origin, dir) = match view.projection {
                Projection::Orthographic => (DVec3::new(lateral.x, lateral.y, 0.0), DVec3::NEG_Z),
                Projection::Perspective { .. } => (DVec3::ZERO, DVec3::new(lateral.x, lateral.y, -1.0).normalize()),
            };
            let (origin, dir) = (world_from_view.transform_point3(origin), world_from_view.transform_vector3(dir));
            let Some((t0, t1)) = box_span(&field, origin, dir) else {
                return [0.0; 4];
            };
            let mut acc = [0.0f64; 4];
            let mut t = t0 + 0.5 * ray_step;
            while t < t1 && acc[3] < OPAQUE {
                let p = origin + dir * t;
                let c = tf.evaluate(field.value(field.index_from_world.transform_point3(p)));
                let alpha = 1.0 - (1.0 - c[3].min(1.0)).powf(ray_step / reference);
                if alpha > 0.0 {
                    let depth: f64 = directions.iter().map(|(d, wt)| wt * field.depth_along(p, *d, light_step)).sum();
                    let lambda = 1.0 / (1.0 + depth);
                    let keep = 1.0 - acc[3];
                    for ch in 0..3 {
                        acc[ch] += keep * c[ch] * lambda * alpha;
                    }
                    acc[3] += keep * alpha;
                }
                t += ray_step;
            }
            acc
        })
        .collect();
    let bg = background.map(|v| v as f64);
    let mut img = image::RgbaImage::new(w, h);
    for (px, c) in img.pixels_mut().zip(&pixels) {
        let keep = 1.0 - c[3];
        let a = c[3] + keep * bg[3];
        let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        let straight = |ch: usize| if a > 0.0 { (c[ch] + keep * bg[ch] * bg[3]) / a } else { 0.0 };
        *px = image::Rgba([q(straight(0)), q(straight(1)), q(straight(2)), q(a)]);
    }
    img
}

/// Where the ray `origin + t · dir` (world, unit `dir`) is inside the
/// volume's box, t ≥ 0.
fn box_span(field: &Field, origin: DVec3, dir: DVec3) -> Option<(f64, f64)> {
    let (o, d) = (field.index_from_world.transform_point3(origin), field.index_from_world.transform_vector3(dir));
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let (lo, hi) = (-0.5, field.dims[a] as f64 - 0.5);
        if d[a].abs() < 1e-12 {
            if o[a] < lo || o[a] > hi {
                return None;
            }
        } else {
            let (p, q) = ((lo - o[a]) / d[a], (hi - o[a]) / d[a]);
            t0 = t0.max(p.min(q));
            t1 = t1.min(p.max(q));
        }
    }
    (t0 < t1).then_some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{Volume, VoxelData};

    /// A slab of extinction: the depth along a direction is its thickness
    /// over the cosine.
    #[test]
    fn depth_through_a_slab_is_thickness_over_cosine() {
        let dims = [32, 32, 32];
        let mut v = vec![0i16; 32 * 32 * 32];
        for k in 10..14 {
            for j in 0..32 {
                for i in 0..32 {
                    v[i + 32 * (j + 32 * k)] = 100;
                }
            }
        }
        let volume = Volume::axis_aligned(dims, VoxelData::I16(v), DVec3::ONE, DVec3::ZERO).unwrap();
        let tf = TransferFunction::new(
            vec![crate::transfer::ColourPoint::new(0.0, [1.0; 3])],
            vec![crate::transfer::OpacityPoint::new(0.0, 0.0), crate::transfer::OpacityPoint::new(100.0, 0.5)],
        );
        let field = Field::new(&volume, &tf);
        let from = DVec3::new(16.0, 16.0, 4.0);
        let straight = field.depth_along(from, DVec3::Z, 0.1);
        // Three voxel lengths at σ = ln 2 between the first and last full
        // voxel's centres, and a ramp either side where the value (so α)
        // rises linearly: ∫₀¹ −ln(1 − u/2) du = 2(½ + ½ ln ½) = 0.3069.
        let ramp = 2.0 * (0.5 + 0.5 * 0.5f64.ln());
        let expected = 3.0 * 2f64.ln() + 2.0 * ramp;
        assert!((straight - expected).abs() < 0.01 * expected, "{straight} vs {expected}");
        let tilted = field.depth_along(from, DVec3::new(0.6, 0.0, 0.8), 0.1);
        assert!((tilted / straight - 1.0 / 0.8).abs() < 0.02, "{tilted} vs {straight}");
        assert_eq!(field.depth_along(DVec3::new(16.0, 16.0, 20.0), DVec3::Z, 0.1), 0.0);
    }

    #[test]
    fn cone_weights_sum_to_one_about_the_axis() {
        let light = ConeLight {
            towards_light: DVec3::new(0.3, 0.1, 1.0).normalize(),
            aperture_rad: 0.4,
            falloff: Falloff::Linear,
        };
        let dirs = cone_directions(&light, &Quality::default());
        let total: f64 = dirs.iter().map(|d| d.1).sum();
        let mean: DVec3 = dirs.iter().map(|(d, w)| *d * *w).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert!(mean.normalize().dot(light.towards_light) > 0.9999);
        assert!(dirs.iter().all(|(d, _)| d.dot(light.towards_light) >= 0.4f64.cos() - 1e-9));
    }
}
