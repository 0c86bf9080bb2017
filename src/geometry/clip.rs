//! Clip planes and the crop box. A plane keeps the half-space its normal
//! points into (`flip` keeps the other one); the crop box keeps an
//! axis-aligned box, in voxel indices or in patient mm. Renderers test
//! samples against the planes in index space, where the crop box of an
//! oblique volume is as easy as any plane.

use glam::{DAffine3, DVec3};

/// At most this many user planes (the crop box adds six more).
pub const MAX_CLIP_PLANES: usize = 8;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    pub point_mm: DVec3,
    pub normal: DVec3,
    pub enabled: bool,
    pub flip: bool,
}

impl ClipPlane {
    pub fn new(point_mm: DVec3, normal: DVec3) -> ClipPlane {
        ClipPlane { point_mm, normal, enabled: true, flip: false }
    }
}

/// Where a crop box's bounds are given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CropSpace {
    /// Voxel indices, inclusive at both ends.
    Index,
    /// Patient mm (LPS), axis-aligned in patient space.
    Patient,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CropBox {
    pub min: DVec3,
    pub max: DVec3,
    pub space: CropSpace,
}

/// What is cut away in a frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Clipping {
    pub planes: [Option<ClipPlane>; MAX_CLIP_PLANES],
    pub crop: Option<CropBox>,
}

/// A half-space in index space: kept where n · idx + d ≥ 0.
pub type IndexHalfSpace = [f64; 4];

impl Clipping {
    /// Adds a plane in the first free slot; `false` when all are taken.
    pub fn push(&mut self, plane: ClipPlane) -> bool {
        match self.planes.iter_mut().find(|p| p.is_none()) {
            Some(slot) => {
                *slot = Some(plane);
                true
            }
            None => false,
        }
    }

    pub fn is_active(&self) -> bool {
        self.crop.is_some() || self.planes.iter().flatten().any(|p| p.enabled)
    }

    /// This clipping for a volume placed by `to`, given for one placed by
    /// `from` (a store's finer level, or part of it): planes are in patient
    /// space already; an index crop box is moved to `to`'s indices, the same
    /// cells in patient space. `None` where that is no box (their axes
    /// differ, as no two levels of a store's do).
    pub fn reindexed(&self, from: DAffine3, to: DAffine3) -> Option<Clipping> {
        let Some(crop) = self.crop.filter(|c| c.space == CropSpace::Index) else { return Some(*self) };
        let m = to.inverse() * from;
        let scale = DVec3::new(m.matrix3.x_axis.x, m.matrix3.y_axis.y, m.matrix3.z_axis.z);
        let off_diagonal = [m.matrix3.x_axis.y, m.matrix3.x_axis.z, m.matrix3.y_axis.x, m.matrix3.y_axis.z]
            .into_iter()
            .chain([m.matrix3.z_axis.x, m.matrix3.z_axis.y])
            .any(|v| v.abs() > 1e-9 * scale.abs().max_element());
        if off_diagonal || scale.min_element() <= 0.0 {
            return None;
        }
        // Cells min − ½ … max + ½ in `from`'s indices, voxels again in `to`'s.
        let min = m.transform_point3(crop.min - 0.5) + 0.5;
        let max = m.transform_point3(crop.max + 0.5) - 0.5;
        Some(Clipping { crop: Some(CropBox { min, max, space: CropSpace::Index }), ..*self })
    }

    /// The kept region as half-spaces in index space, for a volume placed by
    /// `world_from_index`.
    pub fn index_half_spaces(&self, world_from_index: DAffine3) -> Vec<IndexHalfSpace> {
        let linear = world_from_index.matrix3;
        // A world plane n·(x − p) ≥ 0 with x = M·i + t becomes (Mᵀn)·i + n·(t − p) ≥ 0.
        let to_index = |point: DVec3, normal: DVec3| {
            let n = linear.transpose() * normal;
            let d = normal.dot(world_from_index.translation - point);
            let scale = n.length().max(1e-12);
            [n.x / scale, n.y / scale, n.z / scale, d / scale]
        };
        let mut out = Vec::new();
        for p in self.planes.iter().flatten().filter(|p| p.enabled) {
            let n = if p.flip { -p.normal } else { p.normal };
            if n.length() > 0.0 {
                out.push(to_index(p.point_mm, n));
            }
        }
        if let Some(c) = self.crop {
            for axis in 0..3 {
                let mut e = DVec3::ZERO;
                e[axis] = 1.0;
                match c.space {
                    // Voxels min..=max: their cells span min − ½ … max + ½.
                    CropSpace::Index => {
                        out.push([e.x, e.y, e.z, -(c.min[axis] - 0.5)]);
                        out.push([-e.x, -e.y, -e.z, c.max[axis] + 0.5]);
                    }
                    CropSpace::Patient => {
                        out.push(to_index(c.min, e));
                        out.push(to_index(c.max, -e));
                    }
                }
            }
        }
        out
    }
}

/// Whether index point `idx` is kept by every half-space.
pub fn kept(half_spaces: &[[f32; 4]], idx: glam::Vec3) -> bool {
    half_spaces.iter().all(|h| h[0] * idx.x + h[1] * idx.y + h[2] * idx.z + h[3] >= 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    /// An index crop box moved to another level's part keeps the same
    /// patient-space cut: every point is kept by both or by neither.
    #[test]
    fn an_index_crop_reindexed_cuts_the_same_cells() {
        let from = DAffine3::from_scale_rotation_translation(
            DVec3::new(2.0, 2.0, 3.0),
            glam::DQuat::from_rotation_z(0.3),
            DVec3::new(5.0, -1.0, 2.0),
        );
        // Twice as fine, starting at voxel (10, 4, 6) of that level.
        let to =
            from * DAffine3::from_scale(DVec3::splat(0.5)) * DAffine3::from_translation(DVec3::new(10.0, 4.0, 6.0));
        let mut clip = Clipping {
            crop: Some(CropBox {
                min: DVec3::new(8.0, 3.0, 4.0),
                max: DVec3::new(20.0, 9.0, 11.0),
                space: CropSpace::Index,
            }),
            ..Default::default()
        };
        clip.push(ClipPlane::new(DVec3::new(30.0, 10.0, 20.0), DVec3::new(1.0, 0.2, 0.0)));
        let moved = clip.reindexed(from, to).unwrap();
        let (a, b) = (clip.index_half_spaces(from), moved.index_half_spaces(to));
        let a: Vec<[f32; 4]> = a.iter().map(|h| h.map(|v| v as f32)).collect();
        let b: Vec<[f32; 4]> = b.iter().map(|h| h.map(|v| v as f32)).collect();
        let to_from = from.inverse() * to;
        for i in 0..4000 {
            let t = i as f64;
            let idx = DVec3::new((t * 0.37) % 60.0 - 5.0, (t * 0.73) % 30.0 - 5.0, (t * 0.11) % 30.0 - 5.0);
            let there = to_from.transform_point3(idx);
            assert_eq!(kept(&b, idx.as_vec3()), kept(&a, there.as_vec3()), "{idx}");
        }
        let turned = to * DAffine3::from_rotation_z(0.5);
        assert_eq!(clip.reindexed(from, turned), None, "a crop box along other axes is no box");
        assert_eq!(Clipping::default().reindexed(from, turned), Some(Clipping::default()));
    }

    #[test]
    fn world_planes_become_index_half_spaces() {
        let w = DAffine3::from_mat3_translation(
            DMat3::from_diagonal(DVec3::new(2.0, 1.0, 1.0)),
            DVec3::new(10.0, 0.0, 0.0),
        );
        let mut c = Clipping::default();
        // Keep x ≥ 14 mm, i.e. index i ≥ 2.
        assert!(c.push(ClipPlane::new(DVec3::new(14.0, 0.0, 0.0), DVec3::X)));
        let h: Vec<[f32; 4]> = c.index_half_spaces(w).iter().map(|v| v.map(|x| x as f32)).collect();
        assert!(kept(&h, glam::Vec3::new(2.5, 0.0, 0.0)));
        assert!(!kept(&h, glam::Vec3::new(1.5, 0.0, 0.0)));
        let mut flipped = c;
        flipped.planes[0].as_mut().unwrap().flip = true;
        let h: Vec<[f32; 4]> = flipped.index_half_spaces(w).iter().map(|v| v.map(|x| x as f32)).collect();
        assert!(kept(&h, glam::Vec3::new(1.5, 0.0, 0.0)));
    }

    #[test]
    fn crop_boxes_in_both_spaces() {
        let w = DAffine3::from_mat3_translation(DMat3::from_diagonal(DVec3::splat(2.0)), DVec3::ZERO);
        let index = Clipping {
            crop: Some(CropBox { min: DVec3::ONE, max: DVec3::splat(3.0), space: CropSpace::Index }),
            ..Default::default()
        };
        let h: Vec<[f32; 4]> = index.index_half_spaces(w).iter().map(|v| v.map(|x| x as f32)).collect();
        assert_eq!(h.len(), 6);
        assert!(kept(&h, glam::Vec3::splat(0.6)) && kept(&h, glam::Vec3::splat(3.4)));
        assert!(!kept(&h, glam::Vec3::splat(0.4)) && !kept(&h, glam::Vec3::splat(3.6)));
        let patient = Clipping {
            crop: Some(CropBox { min: DVec3::splat(2.0), max: DVec3::splat(6.0), space: CropSpace::Patient }),
            ..Default::default()
        };
        let h: Vec<[f32; 4]> = patient.index_half_spaces(w).iter().map(|v| v.map(|x| x as f32)).collect();
        assert!(
            kept(&h, glam::Vec3::splat(2.0)) && !kept(&h, glam::Vec3::splat(0.9)) && !kept(&h, glam::Vec3::splat(3.1))
        );
    }

    #[test]
    fn at_most_eight_planes() {
        let mut c = Clipping::default();
        for _ in 0..MAX_CLIP_PLANES {
            assert!(c.push(ClipPlane::new(DVec3::ZERO, DVec3::X)));
        }
        assert!(!c.push(ClipPlane::new(DVec3::ZERO, DVec3::X)));
        assert!(c.is_active());
    }
}
