//! Where a reformatted slice lies in patient space and how it is laid on
//! screen: radiological convention for the standard planes, orientation
//! letters, the fit of the volume into the view, and the slice step.
//!
//! Patient space is LPS: +x towards the patient's left, +y posterior,
//! +z superior.

use glam::{DAffine3, DQuat, DVec3};
use std::fmt;
use std::str::FromStr;

/// Which plane a view shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Orientation {
    /// Seen from the feet: patient's left on screen right, anterior up.
    Axial,
    /// Seen from the front: patient's left on screen right, superior up.
    Coronal,
    /// Seen from the patient's left: anterior on screen left, superior up.
    Sagittal,
    /// Any plane, given by its normal (patient space); laid out like the
    /// standard plane nearest to it.
    Oblique { normal: DVec3 },
}

impl Orientation {
    pub const STANDARD: [Orientation; 3] = [Orientation::Axial, Orientation::Coronal, Orientation::Sagittal];

    pub fn name(&self) -> &'static str {
        match self {
            Orientation::Axial => "axial",
            Orientation::Coronal => "coronal",
            Orientation::Sagittal => "sagittal",
            Orientation::Oblique { .. } => "oblique",
        }
    }

    /// Screen right and screen down, unit vectors in patient space.
    pub fn axes(&self) -> (DVec3, DVec3) {
        match *self {
            Orientation::Axial => (DVec3::X, DVec3::Y),
            Orientation::Coronal => (DVec3::X, -DVec3::Z),
            Orientation::Sagittal => (DVec3::Y, -DVec3::Z),
            Orientation::Oblique { normal } => {
                let n = normal.normalize();
                // The standard plane nearest to n, turned by the smallest
                // rotation that takes its normal onto n: an almost-axial
                // oblique reads like an axial.
                let nearest = Orientation::STANDARD
                    .into_iter()
                    .max_by(|a, b| a.normal().dot(n).abs().total_cmp(&b.normal().dot(n).abs()))
                    .expect("three planes");
                let base = nearest.normal() * nearest.normal().dot(n).signum();
                let turn = DQuat::from_rotation_arc(base, n);
                let (right, down) = nearest.axes();
                let sign = nearest.normal().dot(n).signum();
                // Keep right × down = n.
                let (right, down) = if sign < 0.0 { (right, -down) } else { (right, down) };
                (turn * right, turn * down)
            }
        }
    }

    /// right × down (axial: superior, coronal: posterior, sagittal: right).
    pub fn normal(&self) -> DVec3 {
        let (r, d) = self.axes();
        r.cross(d).normalize()
    }
}

impl fmt::Display for Orientation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Orientation::Oblique { normal } => write!(f, "oblique:{},{},{}", normal.x, normal.y, normal.z),
            o => f.write_str(o.name()),
        }
    }
}

impl FromStr for Orientation {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "axial" => Ok(Orientation::Axial),
            "coronal" => Ok(Orientation::Coronal),
            "sagittal" => Ok(Orientation::Sagittal),
            other => {
                let rest = other
                    .strip_prefix("oblique:")
                    .ok_or_else(|| format!("unknown plane {s:?}: use axial, coronal, sagittal or oblique:nx,ny,nz"))?;
                let parts: Vec<f64> = rest
                    .split(',')
                    .map(|p| p.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("oblique normal {rest:?}: give three numbers nx,ny,nz"))?;
                let normal = match parts[..] {
                    [x, y, z] => DVec3::new(x, y, z),
                    _ => return Err(format!("oblique normal {rest:?}: give three numbers nx,ny,nz")),
                };
                if !normal.is_finite() || normal.length() < 1e-9 {
                    return Err(format!("oblique normal {rest:?}: must be finite and non-zero"));
                }
                Ok(Orientation::Oblique { normal: normal.normalize() })
            }
        }
    }
}

/// The letters of the patient directions a screen direction points to,
/// strongest first (e.g. "L", or "LA" for a direction between left and
/// anterior); components under 0.3 of the unit vector are left out.
pub fn direction_letters(d: DVec3) -> String {
    let d = d.normalize_or_zero();
    let mut parts: Vec<(f64, char)> = [(d.x, 'L', 'R'), (d.y, 'P', 'A'), (d.z, 'S', 'I')]
        .into_iter()
        .filter(|(c, _, _)| c.abs() >= 0.3)
        .map(|(c, pos, neg)| (c.abs(), if c > 0.0 { pos } else { neg }))
        .collect();
    parts.sort_by(|a, b| b.0.total_cmp(&a.0));
    parts.into_iter().map(|(_, c)| c).collect()
}

/// Orientation letters on the four edges of a view.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EdgeLetters {
    pub left: String,
    pub right: String,
    pub top: String,
    pub bottom: String,
}

/// A slice laid on screen: the patient point at the view's centre, the
/// patient directions of screen right and down, the size of a pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliceGeometry {
    pub orientation: Orientation,
    pub centre_mm: DVec3,
    pub right: DVec3,
    pub down: DVec3,
    pub pixel_mm: f64,
    pub width: u32,
    pub height: u32,
}

impl SliceGeometry {
    /// The view of `orientation` through `through_mm`, sized `width`×`height`
    /// and zoomed to show the whole of the volume's box, centred on it.
    pub fn fit(
        orientation: Orientation,
        through_mm: DVec3,
        dims: [usize; 3],
        world_from_index: DAffine3,
        (width, height): (u32, u32),
    ) -> SliceGeometry {
        let (right, down) = orientation.axes();
        let corners = box_corners(dims, world_from_index);
        let span = |axis: DVec3| {
            let proj = corners.iter().map(|c| c.dot(axis));
            let (lo, hi) = proj.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
            (lo, hi)
        };
        let (r0, r1) = span(right);
        let (d0, d1) = span(down);
        // In-plane: the middle of the box's shadow; through-plane: the point given.
        let centre = through_mm
            + right * ((r0 + r1) / 2.0 - through_mm.dot(right))
            + down * ((d0 + d1) / 2.0 - through_mm.dot(down));
        let pixel_mm = ((r1 - r0) / width.max(1) as f64).max((d1 - d0) / height.max(1) as f64).max(1e-6);
        SliceGeometry { orientation, centre_mm: centre, right, down, pixel_mm, width, height }
    }

    pub fn normal(&self) -> DVec3 {
        self.right.cross(self.down).normalize()
    }

    /// The patient point under a pixel position (pixel centres at +0.5).
    pub fn patient_at(&self, x: f64, y: f64) -> DVec3 {
        self.centre_mm
            + self.right * ((x - self.width as f64 / 2.0) * self.pixel_mm)
            + self.down * ((y - self.height as f64 / 2.0) * self.pixel_mm)
    }

    /// The pixel position of a patient point's projection on the slice.
    pub fn pixel_of(&self, p: DVec3) -> (f64, f64) {
        let d = p - self.centre_mm;
        (
            d.dot(self.right) / self.pixel_mm + self.width as f64 / 2.0,
            d.dot(self.down) / self.pixel_mm + self.height as f64 / 2.0,
        )
    }

    pub fn letters(&self) -> EdgeLetters {
        EdgeLetters {
            left: direction_letters(-self.right),
            right: direction_letters(self.right),
            top: direction_letters(-self.down),
            bottom: direction_letters(self.down),
        }
    }

    /// The same view moved `mm` along its normal.
    pub fn moved(&self, mm: f64) -> SliceGeometry {
        SliceGeometry { centre_mm: self.centre_mm + self.normal() * mm, ..*self }
    }
}

/// The distance along `normal` that crosses one voxel layer: the step
/// after which the fastest-changing voxel index along the normal has moved by
/// one (the slice spacing for a standard plane of an axis-aligned volume).
pub fn slice_step_mm(normal: DVec3, world_from_index: DAffine3) -> f64 {
    let per_mm = world_from_index.matrix3.inverse() * normal.normalize();
    1.0 / per_mm.abs().max_element().max(1e-12)
}

/// The voxel axis whose direction is nearest to `normal`.
pub fn nearest_index_axis(normal: DVec3, world_from_index: DAffine3) -> usize {
    let m = world_from_index.matrix3;
    let score = |a: usize| m.col(a).normalize().dot(normal).abs();
    (0..3).max_by(|&a, &b| score(a).total_cmp(&score(b))).expect("three axes")
}

/// The voxels a plane (through `point` along `normal`, and `half_mm`
/// either side of it for a slab) can sample, trilinear neighbours
/// included: index ranges per axis, `None` where the plane misses the
/// volume. What a store reads for one slice (the rest stays on disk).
pub fn plane_region(
    dims: [usize; 3],
    world_from_index: DAffine3,
    point: DVec3,
    normal: DVec3,
    half_mm: f64,
) -> Option<[std::ops::Range<usize>; 3]> {
    let n = normal.normalize();
    // Signed distance to the plane, as a linear function of the index.
    let a = world_from_index.matrix3.transpose() * n;
    let b = n.dot(world_from_index.translation - point);
    let distance = |idx: DVec3| a.dot(idx) + b;
    // The box the voxels fill: half a voxel beyond the outer centres, as
    // the reslice samples it.
    let hi = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 0.5;
    let pick = |bit: usize, axis: usize| if bit != 0 { hi[axis] } else { -0.5 };
    let corner = |c: usize| DVec3::new(pick(c & 1, 0), pick(c & 2, 1), pick(c & 4, 2));
    let mut inside: Vec<DVec3> = (0..8).map(corner).filter(|&c| distance(c).abs() <= half_mm).collect();
    // Where the box's edges cross the slab's two faces.
    for c in 0..8 {
        for axis in 0..3 {
            if c & (1 << axis) != 0 {
                continue;
            }
            let (p, q) = (corner(c), corner(c | (1 << axis)));
            let (dp, dq) = (distance(p), distance(q));
            for face in [-half_mm, half_mm] {
                if (dp - face) * (dq - face) < 0.0 {
                    inside.push(p + (q - p) * ((face - dp) / (dq - dp)));
                }
            }
        }
    }
    let first = *inside.first()?;
    let (lo, up) = inside.iter().fold((first, first), |(lo, up), &p| (lo.min(p), up.max(p)));
    Some(std::array::from_fn(|axis| {
        let start = ((lo[axis].floor() - 1.0).max(0.0) as usize).min(dims[axis] - 1);
        let end = ((up[axis].floor() + 2.0).max(1.0) as usize).min(dims[axis]).max(start + 1);
        start..end
    }))
}

/// Corners of the box the voxels fill (half a voxel beyond the outer centres).
pub fn box_corners(dims: [usize; 3], world_from_index: DAffine3) -> [DVec3; 8] {
    let hi = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 0.5;
    std::array::from_fn(|n| {
        let pick = |bit: usize, axis: usize| if n & bit != 0 { hi[axis] } else { -0.5 };
        world_from_index.transform_point3(DVec3::new(pick(1, 0), pick(2, 1), pick(4, 2)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    fn letters(o: Orientation) -> [String; 4] {
        let (right, down) = o.axes();
        let g =
            SliceGeometry { orientation: o, centre_mm: DVec3::ZERO, right, down, pixel_mm: 1.0, width: 1, height: 1 };
        let l = g.letters();
        [l.left, l.right, l.top, l.bottom]
    }

    #[test]
    fn standard_planes_follow_the_radiological_convention() {
        assert_eq!(letters(Orientation::Axial), ["R", "L", "A", "P"]);
        assert_eq!(letters(Orientation::Coronal), ["R", "L", "S", "I"]);
        assert_eq!(letters(Orientation::Sagittal), ["A", "P", "S", "I"]);
        assert_eq!(Orientation::Axial.normal(), DVec3::Z);
        assert_eq!(Orientation::Coronal.normal(), DVec3::Y);
        assert_eq!(Orientation::Sagittal.normal(), -DVec3::X);
    }

    #[test]
    fn an_oblique_plane_reads_like_the_standard_plane_nearest_to_it() {
        // Axial tilted 30° about the left-right axis: anterior-up turns towards superior.
        let n = DVec3::new(0.0, -(30f64.to_radians().sin()), 30f64.to_radians().cos());
        let o = Orientation::Oblique { normal: n };
        let (right, down) = o.axes();
        assert!((right - DVec3::X).length() < 1e-12);
        assert!(right.cross(down).dot(n) > 0.999_999);
        // The top edge points anterior and 30° inferior: both are named.
        assert_eq!(letters(o), ["R", "L", "AI", "PS"]);
        // 45° between axial and coronal: two letters on the tilted edges.
        let o = Orientation::Oblique { normal: DVec3::new(0.0, 1.0, 1.0).normalize() };
        let l = letters(o);
        assert_eq!((l[0].as_str(), l[1].as_str()), ("R", "L"));
        assert!(l[2].len() == 2 && l[2].contains('A') && l[2].contains('S'), "{l:?}");
        // A normal opposite to a standard one keeps right × down = n.
        let o = Orientation::Oblique { normal: -DVec3::Z };
        assert!((o.normal() + DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn direction_letters_name_the_strong_components() {
        assert_eq!(direction_letters(DVec3::new(-1.0, 0.0, 0.0)), "R");
        assert_eq!(direction_letters(DVec3::new(0.2, -0.9, 0.1)), "A");
        assert_eq!(direction_letters(DVec3::new(0.5, 0.7, -0.5)), "PLI");
    }

    #[test]
    fn fit_shows_the_whole_box_and_maps_pixels_both_ways() {
        // 100 × 50 × 20 voxels of 1 × 2 × 3 mm: 100 × 100 × 60 mm.
        let w = DAffine3::from_scale_rotation_translation(
            DVec3::new(1.0, 2.0, 3.0),
            DQuat::IDENTITY,
            DVec3::new(10.0, 0.0, 0.0),
        );
        let g = SliceGeometry::fit(Orientation::Coronal, DVec3::new(0.0, 40.0, 0.0), [100, 50, 20], w, (200, 100));
        // Coronal: 100 mm wide, 60 mm tall → 0.6 mm per pixel fits the height.
        assert!((g.pixel_mm - 0.6).abs() < 1e-12, "{}", g.pixel_mm);
        assert!((g.centre_mm - DVec3::new(59.5, 40.0, 28.5)).length() < 1e-9, "{}", g.centre_mm);
        let p = g.patient_at(17.5, 80.5);
        let (x, y) = g.pixel_of(p);
        assert!((x - 17.5).abs() < 1e-9 && (y - 80.5).abs() < 1e-9);
        assert!((g.moved(3.0).centre_mm - g.centre_mm - DVec3::Y * 3.0).length() < 1e-12);
    }

    #[test]
    fn the_slice_step_is_one_voxel_layer() {
        let w = DAffine3::from_mat3(DMat3::from_diagonal(DVec3::new(0.7, 0.7, 2.5)));
        assert!((slice_step_mm(DVec3::Z, w) - 2.5).abs() < 1e-12);
        assert!((slice_step_mm(-DVec3::X, w) - 0.7).abs() < 1e-12);
        // Rotated volume, oblique plane: still one layer of the axis that changes fastest.
        let r = DAffine3::from_mat3(DMat3::from_rotation_z(0.4) * DMat3::from_diagonal(DVec3::new(1.0, 1.0, 2.0)));
        let n = DVec3::new(0.4f64.cos(), 0.4f64.sin(), 0.0);
        assert!((slice_step_mm(n, r) - 1.0).abs() < 1e-12);
        assert_eq!(nearest_index_axis(DVec3::Z, r), 2);
        assert_eq!(nearest_index_axis(n, r), 0);
    }

    #[test]
    fn plane_names_parse_and_bad_ones_say_why() {
        assert_eq!("Axial".parse::<Orientation>(), Ok(Orientation::Axial));
        let o: Orientation = "oblique:0,0,2".parse().unwrap();
        assert_eq!(o, Orientation::Oblique { normal: DVec3::Z });
        assert!("oblique:0,0".parse::<Orientation>().unwrap_err().contains("three numbers"));
        assert!("oblique:0,0,0".parse::<Orientation>().unwrap_err().contains("non-zero"));
        assert!("transverse".parse::<Orientation>().unwrap_err().contains("axial, coronal"));
    }

    #[test]
    fn a_planes_region_is_the_voxels_near_it() {
        let w = DAffine3::from_mat3_translation(
            DMat3::from_diagonal(DVec3::new(0.5, 0.5, 2.0)),
            DVec3::new(0.0, 0.0, 10.0),
        );
        let dims = [100, 80, 50];
        // Axial at z index 20.25: layers 19..22 (20 and 21 sampled, one either side).
        let z = 10.0 + 2.0 * 20.25;
        assert_eq!(plane_region(dims, w, DVec3::new(0.0, 0.0, z), DVec3::Z, 0.0), Some([0..100, 0..80, 19..22]));
        // A 10 mm slab: ±2.5 layers more.
        assert_eq!(plane_region(dims, w, DVec3::new(0.0, 0.0, z), DVec3::Z, 5.0), Some([0..100, 0..80, 16..24]));
        // In the outer half-voxel (z index 49.3 of 0..49): the last layers.
        let edge = DVec3::new(0.0, 0.0, 10.0 + 2.0 * 49.3);
        assert_eq!(plane_region(dims, w, edge, DVec3::Z, 0.0), Some([0..100, 0..80, 48..50]));
        // Outside the volume: nothing.
        assert_eq!(plane_region(dims, w, DVec3::new(0.0, 0.0, -5.0), DVec3::Z, 0.0), None);
        // Oblique through a corner: only the corner's neighbourhood.
        let corner = w.transform_point3(DVec3::new(99.0, 79.0, 49.0));
        let r = plane_region(dims, w, corner - DVec3::splat(0.3), DVec3::ONE, 0.0).unwrap();
        assert!(r.iter().zip(dims).all(|(r, n)| r.end == n && r.start > n / 2), "{r:?}");
        // Sagittal: an x slab of the full y and z.
        let x = w.transform_point3(DVec3::new(42.0, 0.0, 0.0)).x;
        assert_eq!(plane_region(dims, w, DVec3::new(x, 0.0, 0.0), DVec3::X, 0.0), Some([41..44, 0..80, 0..50]));
    }
}
