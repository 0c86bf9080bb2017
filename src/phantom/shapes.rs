//! Geometric primitives with signed distances in mm, and rasterisation with
//! partial-volume edges (a voxel half inside gets half the value), so that
//! gradients and shading tests see smooth surfaces, not staircases.

use crate::volume::{Modality, ValueUnit, Volume, Voxel};
use glam::{DMat3, DVec3};
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Axis lengths `radii_mm` along the columns of `rotation`.
    Ellipsoid { centre_mm: DVec3, radii_mm: DVec3, rotation: DMat3 },
    /// All points within `radius_mm` of the segment `a`–`b`.
    Capsule { a_mm: DVec3, b_mm: DVec3, radius_mm: f64 },
    /// A cylinder with flat ends, from `a` to `b`.
    Cylinder { a_mm: DVec3, b_mm: DVec3, radius_mm: f64 },
    /// An axis-aligned box.
    Cuboid { centre_mm: DVec3, half_size_mm: DVec3 },
}

impl Shape {
    pub fn sphere(centre_mm: DVec3, radius_mm: f64) -> Shape {
        Shape::Ellipsoid { centre_mm, radii_mm: DVec3::splat(radius_mm), rotation: DMat3::IDENTITY }
    }

    pub fn ellipsoid(centre_mm: DVec3, radii_mm: DVec3) -> Shape {
        Shape::Ellipsoid { centre_mm, radii_mm, rotation: DMat3::IDENTITY }
    }

    /// Signed distance in mm: negative inside. Exact for spheres, capsules,
    /// cylinders and boxes; first-order (value over gradient) for ellipsoids,
    /// which is exact on the surface, where edges are drawn.
    pub fn distance_mm(&self, p: DVec3) -> f64 {
        match *self {
            Shape::Ellipsoid { centre_mm, radii_mm, rotation } => {
                let local = rotation.transpose() * (p - centre_mm);
                if radii_mm.x == radii_mm.y && radii_mm.y == radii_mm.z {
                    return local.length() - radii_mm.x;
                }
                let q = local / radii_mm;
                let f = q.length_squared() - 1.0;
                let grad = 2.0 * local / (radii_mm * radii_mm);
                let g = grad.length();
                if g < 1e-12 { -radii_mm.min_element() } else { f / g }
            }
            Shape::Capsule { a_mm, b_mm, radius_mm } => {
                let ab = b_mm - a_mm;
                let t = ((p - a_mm).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
                (p - (a_mm + ab * t)).length() - radius_mm
            }
            Shape::Cylinder { a_mm, b_mm, radius_mm } => {
                let axis = b_mm - a_mm;
                let len = axis.length();
                let dir = axis / len.max(1e-12);
                let t = (p - a_mm).dot(dir);
                let radial = (p - a_mm - dir * t).length() - radius_mm;
                let along = (t - len / 2.0).abs() - len / 2.0;
                let outside = DVec3::new(radial.max(0.0), along.max(0.0), 0.0).length();
                outside + radial.max(along).min(0.0)
            }
            Shape::Cuboid { centre_mm, half_size_mm } => {
                let d = (p - centre_mm).abs() - half_size_mm;
                d.max(DVec3::ZERO).length() + d.max_element().min(0.0)
            }
        }
    }

    /// Conservative bounds, to skip the distance where a voxel is far away.
    pub fn bounds_mm(&self) -> (DVec3, DVec3) {
        let (lo, hi) = match *self {
            Shape::Ellipsoid { centre_mm, radii_mm, .. } => {
                let r = DVec3::splat(radii_mm.max_element());
                (centre_mm - r, centre_mm + r)
            }
            Shape::Capsule { a_mm, b_mm, radius_mm } | Shape::Cylinder { a_mm, b_mm, radius_mm } => {
                (a_mm.min(b_mm) - radius_mm, a_mm.max(b_mm) + radius_mm)
            }
            Shape::Cuboid { centre_mm, half_size_mm } => (centre_mm - half_size_mm, centre_mm + half_size_mm),
        };
        (lo, hi)
    }
}

/// Fraction of a voxel of size `voxel_mm` inside a surface at signed distance `d`.
#[inline]
pub fn coverage(distance_mm: f64, voxel_mm: f64) -> f64 {
    (0.5 - distance_mm / voxel_mm).clamp(0.0, 1.0)
}

/// How a shape combines with what is already there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Blend {
    /// Replace the value (weighted by coverage): opaque objects in order.
    Paint,
    /// Add the value (weighted by coverage): Shepp–Logan's sums of ellipsoids.
    Add,
}

/// A list of shapes painted over a background value.
#[derive(Clone, Debug)]
pub struct Scene {
    pub background: f64,
    pub shapes: Vec<(Shape, f64, Blend)>,
}

impl Scene {
    pub fn new(background: f64) -> Scene {
        Scene { background, shapes: Vec::new() }
    }

    pub fn paint(&mut self, shape: Shape, value: f64) -> &mut Self {
        self.shapes.push((shape, value, Blend::Paint));
        self
    }

    pub fn add(&mut self, shape: Shape, value: f64) -> &mut Self {
        self.shapes.push((shape, value, Blend::Add));
        self
    }

    /// The value at `p`, edges smoothed over `voxel_mm`.
    pub fn value_at(&self, p: DVec3, voxel_mm: f64) -> f64 {
        let mut v = self.background;
        for (shape, value, blend) in &self.shapes {
            let (lo, hi) = shape.bounds_mm();
            if p.cmplt(lo - voxel_mm).any() || p.cmpgt(hi + voxel_mm).any() {
                continue;
            }
            let c = coverage(shape.distance_mm(p), voxel_mm);
            if c > 0.0 {
                v = match blend {
                    Blend::Paint => v + (value - v) * c,
                    Blend::Add => v + value * c,
                };
            }
        }
        v
    }
}

impl Scene {
    /// The scene as a CT volume in HU (i16), as [`Self::rasterize`] makes it.
    pub fn ct_volume(&self, dims: [usize; 3], spacing_mm: DVec3) -> Volume {
        self.rasterize::<i16>(dims, spacing_mm).with_modality(Modality::Ct).with_unit(ValueUnit::Hounsfield)
    }

    /// An axis-aligned volume centred on the world origin: `dims` voxels of
    /// `spacing_mm`, each set to the scene's value at its centre. Each row of
    /// voxels only visits the shapes whose bounds it crosses.
    pub fn rasterize<T: Voxel>(&self, dims: [usize; 3], spacing_mm: DVec3) -> Volume {
        let origin = -(DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 1.0) * spacing_mm / 2.0;
        let voxel_mm = spacing_mm.element_product().cbrt();
        let margin = spacing_mm.max_element();
        let mut values = vec![T::from_f64(0.0); dims[0] * dims[1] * dims[2]];
        values.par_chunks_mut(dims[0]).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % dims[1], row / dims[1]);
            let y = origin.y + j as f64 * spacing_mm.y;
            let z = origin.z + k as f64 * spacing_mm.z;
            let row_scene = Scene {
                background: self.background,
                shapes: self
                    .shapes
                    .iter()
                    .filter(|(shape, _, _)| {
                        let (lo, hi) = shape.bounds_mm();
                        y >= lo.y - margin && y <= hi.y + margin && z >= lo.z - margin && z <= hi.z + margin
                    })
                    .copied()
                    .collect(),
            };
            for (i, o) in out.iter_mut().enumerate() {
                let p = DVec3::new(origin.x + i as f64 * spacing_mm.x, y, z);
                *o = T::from_f64(row_scene.value_at(p, voxel_mm).round());
            }
        });
        Volume::axis_aligned(dims, T::wrap(values), spacing_mm, origin).expect("phantom dims and spacing are valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_are_signed_and_exact_where_it_matters() {
        let s = Shape::sphere(DVec3::ZERO, 10.0);
        assert!((s.distance_mm(DVec3::new(13.0, 0.0, 0.0)) - 3.0).abs() < 1e-12);
        assert!((s.distance_mm(DVec3::new(0.0, -4.0, 0.0)) + 6.0).abs() < 1e-12);
        let e = Shape::ellipsoid(DVec3::ZERO, DVec3::new(10.0, 5.0, 2.0));
        assert!(e.distance_mm(DVec3::new(10.0, 0.0, 0.0)).abs() < 1e-12);
        assert!(e.distance_mm(DVec3::new(0.0, 0.0, 2.0)).abs() < 1e-12);
        let c = Shape::Cylinder { a_mm: DVec3::ZERO, b_mm: DVec3::new(0.0, 0.0, 10.0), radius_mm: 2.0 };
        assert!((c.distance_mm(DVec3::new(5.0, 0.0, 5.0)) - 3.0).abs() < 1e-12);
        assert!((c.distance_mm(DVec3::new(0.0, 0.0, 12.0)) - 2.0).abs() < 1e-12);
        assert!((c.distance_mm(DVec3::new(0.0, 0.0, 9.0)) + 1.0).abs() < 1e-12);
        let b = Shape::Cuboid { centre_mm: DVec3::ZERO, half_size_mm: DVec3::new(1.0, 2.0, 3.0) };
        assert!((b.distance_mm(DVec3::new(4.0, 0.0, 0.0)) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn edges_are_partial_volume() {
        assert_eq!(coverage(-1.0, 1.0), 1.0);
        assert_eq!(coverage(0.0, 1.0), 0.5);
        assert_eq!(coverage(1.0, 1.0), 0.0);
        let mut scene = Scene::new(-1000.0);
        scene.paint(Shape::sphere(DVec3::ZERO, 5.0), 1000.0);
        assert_eq!(scene.value_at(DVec3::ZERO, 1.0), 1000.0);
        assert_eq!(scene.value_at(DVec3::new(5.0, 0.0, 0.0), 1.0), 0.0);
        assert_eq!(scene.value_at(DVec3::new(9.0, 0.0, 0.0), 1.0), -1000.0);
    }

    #[test]
    fn rasterize_centres_the_volume() {
        let mut scene = Scene::new(0.0);
        scene.paint(
            Shape::Cuboid { centre_mm: DVec3::new(1.5, 0.0, 0.0), half_size_mm: DVec3::new(1.0, 9.0, 9.0) },
            100.0,
        );
        let v = scene.rasterize::<i16>([4, 3, 2], DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(v.origin_mm(), DVec3::new(-1.5, -2.0, -1.5));
        assert_eq!(v.stored(0, 0, 0), 0.0);
        assert_eq!(v.stored(3, 2, 1), 100.0);
        assert_eq!(v.stored(1, 1, 1), 0.0);
        assert_eq!(v.stored(2, 1, 1), 50.0, "a voxel centre on the face is half covered");
    }
}
