//! The linked cursor of the MPR views: one patient-space point that every
//! view passes through, moved by clicking in a view or scrolling it, and
//! the outlines of the slice planes for the 3D view.

use super::{Orientation, SliceGeometry, box_corners, slice_step_mm};
use glam::{DAffine3, DVec3};

/// The crosshair shared by all views, in patient mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkedCursor {
    pub point_mm: DVec3,
}

impl LinkedCursor {
    /// At the centre of a volume's voxel grid.
    pub fn centred(dims: [usize; 3], world_from_index: DAffine3) -> LinkedCursor {
        let mid = (DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 1.0) / 2.0;
        LinkedCursor { point_mm: world_from_index.transform_point3(mid) }
    }

    /// The view of `orientation` through the cursor.
    pub fn view(
        &self,
        orientation: Orientation,
        dims: [usize; 3],
        world_from_index: DAffine3,
        size: (u32, u32),
    ) -> SliceGeometry {
        SliceGeometry::fit(orientation, self.point_mm, dims, world_from_index, size)
    }

    /// A click at pixel position (x, y) of `view` moves the cursor there;
    /// the view's own plane does not move, the others follow.
    pub fn click(&mut self, view: &SliceGeometry, x: f64, y: f64) {
        let on_plane = view.patient_at(x, y);
        // patient_at lies on the view's plane; keep exactly the cursor's depth.
        let n = view.normal();
        self.point_mm = on_plane + n * (self.point_mm - on_plane).dot(n);
    }

    /// The mouse wheel: `steps` voxel layers along the view's normal.
    pub fn scroll(&mut self, view: &SliceGeometry, steps: f64, world_from_index: DAffine3) {
        let n = view.normal();
        self.point_mm += n * (steps * slice_step_mm(n, world_from_index));
    }

    /// Where the crosshair's lines cross in `view` (pixel position).
    pub fn in_view(&self, view: &SliceGeometry) -> (f64, f64) {
        view.pixel_of(self.point_mm)
    }
}

/// The polygon where the plane through `point` with `normal` cuts the
/// volume's box, in order around the plane (empty if it misses the box).
pub fn plane_outline(point: DVec3, normal: DVec3, dims: [usize; 3], world_from_index: DAffine3) -> Vec<DVec3> {
    let n = normal.normalize();
    let c = box_corners(dims, world_from_index);
    // The box's 12 edges: corner pairs differing in one index bit.
    let mut hits = Vec::new();
    for a in 0..8usize {
        for bit in [1usize, 2, 4] {
            let b = a | bit;
            if b == a {
                continue;
            }
            let (da, db) = ((c[a] - point).dot(n), (c[b] - point).dot(n));
            if (da <= 0.0) != (db <= 0.0) {
                let t = da / (da - db);
                hits.push(c[a] + (c[b] - c[a]) * t);
            }
        }
    }
    if hits.len() < 3 {
        return Vec::new();
    }
    let centre = hits.iter().copied().sum::<DVec3>() / hits.len() as f64;
    let u = (hits[0] - centre).normalize_or_zero();
    let v = n.cross(u);
    hits.sort_by(|p, q| {
        let angle = |p: &DVec3| (*p - centre).dot(v).atan2((*p - centre).dot(u));
        angle(p).total_cmp(&angle(q))
    });
    hits.dedup_by(|a, b| (*a - *b).length() < 1e-9);
    hits
}

/// Distance between two patient points, in mm.
pub fn distance_mm(a: DVec3, b: DVec3) -> f64 {
    (a - b).length()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    fn volume_frame() -> ([usize; 3], DAffine3) {
        (
            [100, 80, 40],
            DAffine3::from_mat3_translation(
                DMat3::from_diagonal(DVec3::new(0.5, 0.5, 2.0)),
                DVec3::new(-25.0, -20.0, -40.0),
            ),
        )
    }

    #[test]
    fn a_click_in_one_view_moves_the_other_views_planes() {
        let (dims, w) = volume_frame();
        let mut cursor = LinkedCursor::centred(dims, w);
        let size = (200, 200);
        let axial = cursor.view(Orientation::Axial, dims, w, size);
        let before_axial_z = cursor.point_mm.z;
        cursor.click(&axial, 150.5, 60.5);
        let p = axial.patient_at(150.5, 60.5);
        assert!((cursor.point_mm.x - p.x).abs() < 1e-9 && (cursor.point_mm.y - p.y).abs() < 1e-9);
        assert!((cursor.point_mm.z - before_axial_z).abs() < 1e-9, "the clicked view's plane stays");
        // The coronal view now passes through the clicked y, the sagittal through the clicked x.
        let coronal = cursor.view(Orientation::Coronal, dims, w, size);
        let sagittal = cursor.view(Orientation::Sagittal, dims, w, size);
        assert!((coronal.centre_mm.y - p.y).abs() < 1e-9);
        assert!((sagittal.centre_mm.x - p.x).abs() < 1e-9);
        // And the crosshair is drawn where it was clicked.
        let (x, y) = cursor.in_view(&cursor.view(Orientation::Axial, dims, w, size));
        assert!((x - 150.5).abs() < 1e-9 && (y - 60.5).abs() < 1e-9);
    }

    #[test]
    fn scrolling_steps_one_voxel_layer_along_the_normal() {
        let (dims, w) = volume_frame();
        let mut cursor = LinkedCursor::centred(dims, w);
        let start = cursor.point_mm;
        let axial = cursor.view(Orientation::Axial, dims, w, (64, 64));
        cursor.scroll(&axial, 3.0, w);
        assert!((cursor.point_mm - start - DVec3::new(0.0, 0.0, 6.0)).length() < 1e-9);
        let coronal = cursor.view(Orientation::Coronal, dims, w, (64, 64));
        cursor.scroll(&coronal, -2.0, w);
        assert!((cursor.point_mm - start - DVec3::new(0.0, -1.0, 6.0)).length() < 1e-9);
    }

    #[test]
    fn plane_outlines_are_the_box_sections() {
        let (dims, w) = volume_frame();
        // Box: x −25.25…24.75, y −20.25…19.75, z −41…39.
        let axial = plane_outline(DVec3::new(0.0, 0.0, 3.0), DVec3::Z, dims, w);
        assert_eq!(axial.len(), 4);
        assert!(axial.iter().all(|p| (p.z - 3.0).abs() < 1e-9));
        let area = |poly: &[DVec3], n: DVec3| {
            (0..poly.len()).map(|i| poly[i].cross(poly[(i + 1) % poly.len()])).sum::<DVec3>().dot(n).abs() / 2.0
        };
        assert!((area(&axial, DVec3::Z) - 50.0 * 40.0).abs() < 1e-6);
        // A corner-cutting oblique plane: a triangle.
        let corner = w.transform_point3(DVec3::splat(-0.5));
        let tri = plane_outline(corner + DVec3::splat(1.0), DVec3::ONE, dims, w);
        assert_eq!(tri.len(), 3);
        assert!(plane_outline(DVec3::new(0.0, 0.0, 100.0), DVec3::Z, dims, w).is_empty());
        assert_eq!(distance_mm(DVec3::ZERO, DVec3::new(3.0, 4.0, 0.0)), 5.0);
    }
}
