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
