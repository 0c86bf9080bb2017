//! The shading test scene: an opaque sphere floating above a plate, and a
//! rod standing on the plate, inside a faint soft-tissue ball — in HU.
//!
//! The plate lies across z (its top faces +z, superior); the sphere and the
//! rod's top are above it. Looking down from +z, a light tilted away from the
//! view direction throws the sphere's shadow onto the plate beside it;
//! [`ShadowScene`] gives the geometry so tests can predict where.

use super::shapes::{Scene, Shape};
use crate::volume::Volume;
use glam::DVec3;

/// The box is this many mm along its longest axis, whatever the voxel count.
pub const BOX_MM: f64 = 128.0;

/// The scene's geometry in patient mm (LPS), the volume centred on the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowScene {
    pub sphere_centre_mm: DVec3,
    pub sphere_radius_mm: f64,
    /// Centre of the plate; it is a box of `plate_half_size_mm` about it.
    pub plate_centre_mm: DVec3,
    pub plate_half_size_mm: DVec3,
    /// The plate's top surface faces this way.
    pub plate_normal: DVec3,
    pub rod_base_mm: DVec3,
    pub rod_top_mm: DVec3,
    pub rod_radius_mm: f64,
    /// Radius of the soft-tissue ball around everything.
    pub tissue_radius_mm: f64,
    pub air_hu: f64,
    pub tissue_hu: f64,
    /// Sphere, plate and rod (cortical bone).
    pub object_hu: f64,
}

impl Default for ShadowScene {
    fn default() -> Self {
        ShadowScene {
            sphere_centre_mm: DVec3::new(-8.0, -8.0, 12.0),
            sphere_radius_mm: 18.0,
            plate_centre_mm: DVec3::new(0.0, 0.0, -36.0),
            plate_half_size_mm: DVec3::new(50.0, 50.0, 4.0),
            plate_normal: DVec3::Z,
            rod_base_mm: DVec3::new(30.0, 30.0, -32.0),
            rod_top_mm: DVec3::new(30.0, 30.0, 16.0),
            rod_radius_mm: 5.0,
            tissue_radius_mm: 62.0,
            air_hu: -1000.0,
            tissue_hu: 20.0,
            object_hu: 1000.0,
        }
    }
}

impl ShadowScene {
    /// Height of the plate's top surface along z.
    pub fn plate_top_z_mm(&self) -> f64 {
        self.plate_centre_mm.z + self.plate_half_size_mm.z
    }

    /// Where a ray from `point` away from a light in direction `to_light`
    /// meets the plate's top surface (the centre of a shadow, for the
    /// sphere's centre).
    pub fn shadow_on_plate(&self, point: DVec3, to_light: DVec3) -> Option<DVec3> {
        let away = -to_light.normalize();
        if away.z >= 0.0 {
            return None;
        }
        let t = (self.plate_top_z_mm() - point.z) / away.z;
        Some(point + away * t)
    }

    pub fn scene(&self) -> Scene {
        let mut scene = Scene::new(self.air_hu);
        scene
            .paint(Shape::sphere(DVec3::ZERO, self.tissue_radius_mm), self.tissue_hu)
            .paint(
                Shape::Cuboid { centre_mm: self.plate_centre_mm, half_size_mm: self.plate_half_size_mm },
                self.object_hu,
            )
            .paint(Shape::sphere(self.sphere_centre_mm, self.sphere_radius_mm), self.object_hu)
            .paint(
                Shape::Cylinder { a_mm: self.rod_base_mm, b_mm: self.rod_top_mm, radius_mm: self.rod_radius_mm },
                self.object_hu,
            );
        scene
    }

    pub fn generate(&self, dims: [usize; 3]) -> Volume {
        let spacing = BOX_MM / dims.iter().copied().max().unwrap_or(1) as f64;
        self.scene().ct_volume(dims, DVec3::splat(spacing))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_floats_above_the_plate() {
        let s = ShadowScene::default();
        let gap = s.sphere_centre_mm.z - s.sphere_radius_mm - s.plate_top_z_mm();
        assert!(gap > 10.0, "a visible gap between sphere and plate: {gap} mm");
        let v = s.generate([64, 64, 64]);
        let idx = v.index_from_world().transform_point3(s.sphere_centre_mm).round();
        assert_eq!(v.value(idx.x as usize, idx.y as usize, idx.z as usize), 1000.0);
        let gap_point =
            v.index_from_world().transform_point3(s.sphere_centre_mm - DVec3::Z * (s.sphere_radius_mm + 5.0)).round();
        assert_eq!(v.value(gap_point.x as usize, gap_point.y as usize, gap_point.z as usize), 20.0, "tissue between");
    }

    #[test]
    fn shadow_falls_away_from_the_light() {
        let s = ShadowScene::default();
        let straight = s.shadow_on_plate(s.sphere_centre_mm, DVec3::Z).unwrap();
        assert_eq!(straight.truncate(), s.sphere_centre_mm.truncate());
        // Light from +x and above: the shadow moves to −x.
        let tilted = s.shadow_on_plate(s.sphere_centre_mm, DVec3::new(1.0, 0.0, 1.0)).unwrap();
        assert!(tilted.x < s.sphere_centre_mm.x - 40.0);
        assert_eq!(s.shadow_on_plate(s.sphere_centre_mm, -DVec3::Z), None);
    }
}
