//! Camera, light and volume-box geometry. Pure maths, no GPU.
//!
//! View space is right-handed: +x right, +y up, the camera looks along −z.
//! Pixels have (0, 0) at the top-left corner, y down; pixel (i, j) has its
//! centre at (i + ½, j + ½).

mod camera;
mod clip;
pub mod light;

pub use camera::{Camera, Projection, View};
pub use clip::{ClipPlane, Clipping, CropBox, CropSpace, IndexHalfSpace, MAX_CLIP_PLANES, kept};
pub use light::{Light, LightFrame};

use glam::{DAffine3, DVec3};

/// The eight corners of the box the voxels fill (index −½ … dim − ½), in world mm.
pub fn box_corners(dims: [usize; 3], world_from_index: DAffine3) -> [DVec3; 8] {
    let hi = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 0.5;
    std::array::from_fn(|n| {
        let corner = DVec3::new(
            if n & 1 == 0 { -0.5 } else { hi.x },
            if n & 2 == 0 { -0.5 } else { hi.y },
            if n & 4 == 0 { -0.5 } else { hi.z },
        );
        world_from_index.transform_point3(corner)
    })
}

/// Centre of the box and half its diagonal, in mm.
pub fn bounding_sphere(dims: [usize; 3], world_from_index: DAffine3) -> (DVec3, f64) {
    let corners = box_corners(dims, world_from_index);
    let centre = corners.iter().copied().sum::<DVec3>() / 8.0;
    let radius = corners.iter().map(|c| (*c - centre).length()).fold(0.0, f64::max);
    (centre, radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn corners_cover_the_voxel_box() {
        let w = DAffine3::from_mat3_translation(
            DMat3::from_diagonal(DVec3::new(1.0, 2.0, 3.0)),
            DVec3::new(10.0, 0.0, 0.0),
        );
        let c = box_corners([4, 1, 2], w);
        assert_eq!(c[0], DVec3::new(9.5, -1.0, -1.5));
        assert_eq!(c[7], DVec3::new(13.5, 1.0, 4.5));
        let (centre, r) = bounding_sphere([4, 1, 2], w);
        assert_eq!(centre, DVec3::new(11.5, 0.0, 1.5));
        assert!((r - (4.0f64 + 1.0 + 9.0).sqrt()).abs() < 1e-12);
    }
}
