//! An orbit camera around the volume, orthographic or perspective.

use glam::{DAffine3, DMat3, DVec2, DVec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    Orthographic,
    /// Vertical field of view.
    Perspective {
        fov_y_rad: f64,
    },
}

/// Where the camera is, as a user moves it: orbit angles about the volume's
/// centre, zoom and pan. Azimuth 0, elevation 0 is the anterior view (the
/// camera in front of the patient, superior up, the patient's left on the
/// right of the screen); elevation 90° looks down from superior.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
    /// 1 fits the volume's bounding sphere to the view height; larger is closer.
    pub zoom: f64,
    /// Offset of the view centre, as a fraction of the view height (x right, y up).
    pub pan: DVec2,
    pub projection: Projection,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            azimuth_rad: 0.0,
            elevation_rad: 0.0,
            zoom: 1.0,
            pan: DVec2::ZERO,
            projection: Projection::Orthographic,
        }
    }
}

/// A camera placed for one volume and viewport: everything needed to map
/// between world, view and pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub view_from_world: DAffine3,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Orthographic: half the view height in mm. Perspective: tan(fov_y / 2).
    pub half_height: f64,
    /// Distance from the eye to the orbit centre (perspective only matters).
    pub distance_mm: f64,
}

impl Camera {
    /// Unit vector from the orbit centre towards the eye, in world space.
    pub fn eye_direction(&self) -> DVec3 {
        let (sa, ca) = self.azimuth_rad.sin_cos();
        let (se, ce) = self.elevation_rad.sin_cos();
        DVec3::new(sa * ce, -ca * ce, se)
    }

    /// The world direction shown as "up" on screen; never parallel to the
    /// eye direction, also looking straight down.
    pub fn up_direction(&self) -> DVec3 {
        let (sa, ca) = self.azimuth_rad.sin_cos();
        let (se, ce) = self.elevation_rad.sin_cos();
        DVec3::new(-sa * se, ca * se, ce)
    }

    /// Places the camera to look at a bounding sphere (`centre`, `radius`) in
    /// a `width`×`height` viewport.
    pub fn view(&self, centre: DVec3, radius: f64, width: u32, height: u32) -> View {
        let radius = radius.max(1e-6);
        let aspect = width as f64 / height.max(1) as f64;
        // Fit the sphere to the smaller of the two view extents.
        let fit = radius / self.zoom.max(1e-6) / aspect.min(1.0);
        let (half_height, distance_mm) = match self.projection {
            Projection::Orthographic => (fit, 3.0 * radius),
            Projection::Perspective { fov_y_rad } => {
                let t = (fov_y_rad / 2.0).tan();
                (t, fit / (fov_y_rad / 2.0).sin())
            }
        };
        let back = self.eye_direction();
        let up = self.up_direction();
        let right = up.cross(back);
        // Pan moves the view centre within the view plane.
        let pan_mm = match self.projection {
            Projection::Orthographic => self.pan * half_height,
            Projection::Perspective { .. } => self.pan * half_height * distance_mm,
        };
        let eye = centre + back * distance_mm + right * pan_mm.x + up * pan_mm.y;
        let world_from_view = DAffine3::from_mat3_translation(DMat3::from_cols(right, up, back), eye);
        View {
            view_from_world: world_from_view.inverse(),
            projection: self.projection,
            width,
            height,
            half_height,
            distance_mm,
        }
    }
}

impl View {
    pub fn aspect(&self) -> f64 {
        self.width as f64 / self.height.max(1) as f64
    }

    /// Pixels per mm at view depth `depth_mm` (distance in front of the eye).
    pub fn pixels_per_mm(&self, depth_mm: f64) -> f64 {
        let h = self.height as f64 / 2.0;
        match self.projection {
            Projection::Orthographic => h / self.half_height,
            Projection::Perspective { .. } => h / (self.half_height * depth_mm.max(1e-6)),
        }
    }

    /// The view-space point on the plane at `depth_mm` seen through the
    /// pixel position `pixel` (continuous pixel coordinates).
    pub fn view_point(&self, pixel: DVec2, depth_mm: f64) -> DVec3 {
        let ndc = DVec2::new(pixel.x / self.width as f64 * 2.0 - 1.0, 1.0 - pixel.y / self.height as f64 * 2.0);
        let scale = match self.projection {
            Projection::Orthographic => self.half_height,
            Projection::Perspective { .. } => self.half_height * depth_mm,
        };
        DVec3::new(ndc.x * scale * self.aspect(), ndc.y * scale, -depth_mm)
    }

    /// Continuous pixel position of a view-space point (y down).
    pub fn pixel_of(&self, view_point: DVec3) -> DVec2 {
        let depth = -view_point.z;
        let scale = match self.projection {
            Projection::Orthographic => self.half_height,
            Projection::Perspective { .. } => self.half_height * depth.max(1e-9),
        };
        let ndc = DVec2::new(view_point.x / (scale * self.aspect()), view_point.y / scale);
        DVec2::new((ndc.x + 1.0) / 2.0 * self.width as f64, (1.0 - ndc.y) / 2.0 * self.height as f64)
    }

    /// A direction from view space to screen pixels (y down), not normalised.
    pub fn screen_direction(view_dir: DVec3) -> DVec2 {
        DVec2::new(view_dir.x, -view_dir.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_the_anterior_view() {
        let c = Camera::default();
        assert!((c.eye_direction() - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-12);
        let v = c.view(DVec3::ZERO, 10.0, 100, 100);
        // Patient's left (+x) is screen right; superior (+z) is up.
        let right = v.view_from_world.transform_vector3(DVec3::X);
        let up = v.view_from_world.transform_vector3(DVec3::Z);
        assert!((right - DVec3::X).length() < 1e-12 && (up - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn top_view_has_posterior_up() {
        let c = Camera { elevation_rad: std::f64::consts::FRAC_PI_2, ..Default::default() };
        let v = c.view(DVec3::ZERO, 10.0, 100, 100);
        let towards_eye = v.view_from_world.transform_vector3(DVec3::Z);
        assert!((towards_eye - DVec3::Z).length() < 1e-12);
        assert!((v.view_from_world.transform_vector3(DVec3::Y) - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn pixels_and_view_points_round_trip() {
        for projection in [Projection::Orthographic, Projection::Perspective { fov_y_rad: 0.6 }] {
            let c = Camera { azimuth_rad: 0.4, elevation_rad: -0.3, zoom: 1.7, pan: DVec2::new(0.1, -0.2), projection };
            let v = c.view(DVec3::new(5.0, 6.0, 7.0), 50.0, 320, 200);
            let p = v.view_point(DVec2::new(33.5, 150.25), 120.0);
            assert!((v.pixel_of(p) - DVec2::new(33.5, 150.25)).length() < 1e-9, "{projection:?}");
            assert!((-p.z - 120.0).abs() < 1e-12);
        }
    }

    #[test]
    fn zoom_one_fits_the_sphere() {
        let v = Camera::default().view(DVec3::ZERO, 10.0, 200, 100);
        // The sphere's top touches the top edge: 10 mm is 50 pixels.
        assert!((v.pixels_per_mm(30.0) * 10.0 - 50.0).abs() < 1e-9);
        let tall = Camera::default().view(DVec3::ZERO, 10.0, 100, 200);
        assert!((tall.pixels_per_mm(30.0) * 10.0 - 50.0).abs() < 1e-9, "fits the width when narrower");
    }
}
