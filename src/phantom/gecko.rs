//! A gecko-like CT volume of the size of the paper's benchmark data set
//! (512×512×88, anisotropic voxels): a lizard lying on a bed, soft tissue
//! with lungs, a skull, a spine running into a curled tail, ribs, and four
//! splayed legs with long bones and toes — in HU, so bone presets apply.
//!
//! The anatomy is fixed in mm (128 × 128 × 70.4 mm); the voxel count only
//! changes the sampling, so small test volumes show the same animal.

use super::shapes::{Scene, Shape};
use crate::volume::Volume;
use glam::DVec3;

pub const DIMS: [usize; 3] = [512, 512, 88];
pub const EXTENT_MM: [f64; 3] = [128.0, 128.0, 70.4];

const AIR: f64 = -1000.0;
const BED: f64 = 100.0;
const TISSUE: f64 = 40.0;
const LUNG: f64 = -750.0;
const BRAIN: f64 = 30.0;
const EYE: f64 = 10.0;
const SPONGY_BONE: f64 = 700.0;
const CORTICAL_BONE: f64 = 1200.0;

/// The spine's midline: neck → trunk → tail curling to one side.
fn spine_point(t: f64) -> DVec3 {
    // t in [0, 1]: 0 at the skull, 1 at the tail tip.
    let x = 28.0 - t * 92.0;
    let curl = if x < -26.0 { ((-26.0 - x) / 38.0).powi(2) * 18.0 } else { 0.0 };
    DVec3::new(x, curl, -10.0 - 4.0 * t)
}

pub fn scene() -> Scene {
    let mut s = Scene::new(AIR);
    s.paint(Shape::Cuboid { centre_mm: DVec3::new(0.0, 0.0, -32.5), half_size_mm: DVec3::new(62.0, 62.0, 2.0) }, BED);
    // Soft tissue: trunk, neck, head, tail.
    s.paint(Shape::ellipsoid(DVec3::new(0.0, 0.0, -14.0), DVec3::new(28.0, 11.0, 7.0)), TISSUE);
    s.paint(
        Shape::Capsule { a_mm: DVec3::new(20.0, 0.0, -13.0), b_mm: DVec3::new(32.0, 0.0, -12.0), radius_mm: 6.0 },
        TISSUE,
    );
    s.paint(Shape::ellipsoid(DVec3::new(38.0, 0.0, -12.0), DVec3::new(12.0, 8.0, 6.0)), TISSUE);
    let tail_segments = 12;
    for n in 0..tail_segments {
        let (t0, t1) = (0.5 + 0.5 * n as f64 / tail_segments as f64, 0.5 + 0.5 * (n + 1) as f64 / tail_segments as f64);
        let radius = 5.5 - 4.5 * (n as f64 / tail_segments as f64);
        s.paint(
            Shape::Capsule {
                a_mm: spine_point(t0) - DVec3::Z * 2.0,
                b_mm: spine_point(t1) - DVec3::Z * 2.0,
                radius_mm: radius,
            },
            TISSUE,
        );
    }
    // Legs: shoulder/hip → knee/elbow (out and up) → foot on the bed.
    for (x, side) in [(16.0, 1.0), (16.0, -1.0), (-18.0, 1.0), (-18.0, -1.0)] {
        let hip = DVec3::new(x, side * 8.0, -15.0);
        let knee = DVec3::new(x + 4.0, side * 22.0, -12.0);
        let foot = DVec3::new(x + 2.0, side * 28.0, -29.0);
        s.paint(Shape::Capsule { a_mm: hip, b_mm: knee, radius_mm: 3.2 }, TISSUE);
        s.paint(Shape::Capsule { a_mm: knee, b_mm: foot, radius_mm: 2.6 }, TISSUE);
        s.paint(Shape::ellipsoid(foot, DVec3::new(4.0, 3.5, 1.5)), TISSUE);
        for toe in 0..5 {
            let angle = (toe as f64 - 2.0) * 0.45;
            let dir = DVec3::new(angle.sin(), side * angle.cos(), 0.0);
            let tip = foot + dir * 7.0 - DVec3::Z * 0.5;
            s.paint(Shape::Capsule { a_mm: foot, b_mm: tip, radius_mm: 0.9 }, TISSUE);
            s.paint(Shape::Capsule { a_mm: foot + dir * 1.5, b_mm: tip - dir * 0.6, radius_mm: 0.35 }, CORTICAL_BONE);
        }
        s.paint(Shape::Capsule { a_mm: hip.lerp(knee, 0.1), b_mm: hip.lerp(knee, 0.9), radius_mm: 1.0 }, CORTICAL_BONE);
        s.paint(
            Shape::Capsule { a_mm: knee.lerp(foot, 0.1), b_mm: knee.lerp(foot, 0.9), radius_mm: 0.75 },
            CORTICAL_BONE,
        );
        s.paint(Shape::Capsule { a_mm: hip, b_mm: DVec3::new(x, 0.0, -10.5), radius_mm: 0.9 }, SPONGY_BONE);
    }
    // Lungs in the front half of the trunk.
    for side in [1.0, -1.0] {
        s.paint(Shape::ellipsoid(DVec3::new(8.0, side * 5.0, -13.0), DVec3::new(11.0, 4.0, 4.0)), LUNG);
    }
    // Skull: a bone shell around the brain, with eye sockets and a jaw.
    s.paint(Shape::ellipsoid(DVec3::new(39.0, 0.0, -11.0), DVec3::new(10.5, 6.8, 4.8)), SPONGY_BONE);
    s.paint(Shape::ellipsoid(DVec3::new(38.0, 0.0, -10.8), DVec3::new(8.5, 5.2, 3.6)), BRAIN);
    for side in [1.0, -1.0] {
        s.paint(Shape::sphere(DVec3::new(43.0, side * 5.5, -9.5), 2.6), EYE);
        s.paint(
            Shape::Capsule {
                a_mm: DVec3::new(30.0, side * 5.0, -15.0),
                b_mm: DVec3::new(48.5, side * 1.0, -15.5),
                radius_mm: 0.8,
            },
            CORTICAL_BONE,
        );
    }
    // Spine: vertebrae along the midline, ribs from the trunk's vertebrae.
    let vertebrae = 42;
    for n in 0..vertebrae {
        let t = n as f64 / (vertebrae - 1) as f64;
        let p = spine_point(t);
        let radius = 1.7 - 1.3 * t.max(0.45).powi(2);
        s.paint(Shape::sphere(p, radius), SPONGY_BONE);
        if (-16.0..14.0).contains(&p.x) && n % 2 == 0 {
            for side in [1.0, -1.0] {
                let tip = DVec3::new(p.x - 2.0, side * 10.0, -17.0);
                s.paint(
                    Shape::Capsule { a_mm: p, b_mm: DVec3::new(p.x - 1.0, side * 8.0, -9.0), radius_mm: 0.45 },
                    CORTICAL_BONE,
                );
                s.paint(
                    Shape::Capsule { a_mm: DVec3::new(p.x - 1.0, side * 8.0, -9.0), b_mm: tip, radius_mm: 0.45 },
                    CORTICAL_BONE,
                );
            }
        }
    }
    s
}

/// The gecko at `dims` voxels over the fixed extent.
pub fn generate(dims: [usize; 3]) -> Volume {
    let spacing = DVec3::from_array(EXTENT_MM) / DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
    scene().ct_volume(dims, spacing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn has_bone_tissue_lung_and_air() {
        let v = generate([128, 128, 22]);
        assert_eq!(v.spacing_mm(), DVec3::new(1.0, 1.0, 3.2));
        let h = v.histogram(64);
        let count_in = |lo: f64, hi: f64| -> u64 {
            (0..h.counts.len()).filter(|&i| (lo..hi).contains(&h.bin_centre(i))).map(|i| h.counts[i]).sum()
        };
        assert!(count_in(-1000.0, -900.0) > 0, "air");
        assert!(count_in(-800.0, -600.0) > 0, "lung");
        assert!(count_in(0.0, 80.0) > 0, "soft tissue");
        assert!(count_in(500.0, 1300.0) > 0, "bone");
    }
}
