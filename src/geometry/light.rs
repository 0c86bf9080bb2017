//! The MDOS light: a cone of half-angle θ (aperture) around a direction
//! tilted by α from the direction towards the eye, rotated by φ on screen — anywhere
//! on the sphere: tilts past 90° put the light behind the volume, and the
//! occlusion modes then draw their slices back to front
//! ([`crate::frame::Traversal`]).

use glam::{DAffine3, DVec3};

/// Whether the light moves with the camera or stays put relative to the patient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightFrame {
    Camera,
    /// The light direction in world (patient) space, towards the light.
    Patient {
        direction_in_world: DVec3,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Cone half-angle θ.
    pub aperture_rad: f64,
    /// Angle α between the light direction and the direction towards the
    /// eye, 0 (a headlight) to π (straight from behind).
    pub tilt_rad: f64,
    /// Angle φ of the light projected onto the screen, from screen right,
    /// counter-clockwise (135° = top-left).
    pub rotation_rad: f64,
    pub frame: LightFrame,
}

impl Default for Light {
    /// The medical-illustration convention: from the top left, tilted 37°,
    /// aperture 37° (the paper's figures).
    fn default() -> Self {
        Light {
            aperture_rad: 37f64.to_radians(),
            tilt_rad: 37f64.to_radians(),
            rotation_rad: 135f64.to_radians(),
            frame: LightFrame::Camera,
        }
    }
}

/// The light as the renderer uses it for one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedLight {
    /// Unit vector towards the light, view space (z > 0 faces the viewer).
    pub direction_in_view: DVec3,
    pub aperture_rad: f64,
    /// 0 to π: past π/2 the light is behind the view plane.
    pub tilt_rad: f64,
    /// Rotation on screen, from +x counter-clockwise.
    pub rotation_rad: f64,
}

impl ResolvedLight {
    /// Whether the light is behind the view plane (tilt past 90°).
    pub fn from_behind(&self) -> bool {
        self.direction_in_view.z < 0.0
    }
}

impl Light {
    /// The largest aperture: the cone stays within a hemisphere.
    pub const MAX_APERTURE_RAD: f64 = 89.0 * std::f64::consts::PI / 180.0;

    /// A camera-fixed light's direction in view space.
    pub fn direction_in_view(tilt_rad: f64, rotation_rad: f64) -> DVec3 {
        let (st, ct) = tilt_rad.sin_cos();
        let (sr, cr) = rotation_rad.sin_cos();
        DVec3::new(st * cr, st * sr, ct)
    }

    /// The patient-space direction of tilt and rotation taken in the
    /// anterior view (view x = patient +x, y = +z superior, z = −y anterior):
    /// how presets, the CLI and the viewer fix a light to the patient.
    pub fn patient_direction_from_anterior(tilt_rad: f64, rotation_rad: f64) -> DVec3 {
        let d = Light::direction_in_view(tilt_rad, rotation_rad);
        DVec3::new(d.x, -d.z, d.y)
    }

    /// The light's direction, tilt and rotation for the current view.
    pub fn resolve(&self, view_from_world: DAffine3) -> ResolvedLight {
        // Not a number (from the library's callers; the CLI, presets and
        // the viewer refuse it) counts as none: a headlight, a thin cone.
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        let aperture = finite(self.aperture_rad).clamp(0.0, Light::MAX_APERTURE_RAD);
        let (tilt, rotation) = match self.frame {
            LightFrame::Camera => (finite(self.tilt_rad).clamp(0.0, std::f64::consts::PI), finite(self.rotation_rad)),
            LightFrame::Patient { direction_in_world } => {
                let d = view_from_world.transform_vector3(direction_in_world).normalize_or(DVec3::Z);
                (d.z.clamp(-1.0, 1.0).acos(), d.y.atan2(d.x))
            }
        };
        ResolvedLight {
            direction_in_view: Light::direction_in_view(tilt, rotation),
            aperture_rad: aperture,
            tilt_rad: tilt,
            rotation_rad: rotation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_comes_from_the_top_left() {
        let l = Light::default().resolve(DAffine3::IDENTITY);
        let d = l.direction_in_view;
        assert!(d.x < 0.0 && d.y > 0.0 && d.z > 0.0, "{d}");
        assert!((d.length() - 1.0).abs() < 1e-12);
        assert!(!l.from_behind());
    }

    #[test]
    fn any_tilt_up_to_straight_behind_is_kept() {
        for tilt_deg in [70.0, 89.0, 91.0, 150.0, 180.0] {
            let l =
                Light { aperture_rad: 40f64.to_radians(), tilt_rad: f64::to_radians(tilt_deg), ..Default::default() };
            let r = l.resolve(DAffine3::IDENTITY);
            assert!((r.tilt_rad.to_degrees() - tilt_deg).abs() < 1e-9, "{tilt_deg}°");
            assert_eq!(r.from_behind(), tilt_deg > 90.0, "{tilt_deg}°");
        }
        let beyond = Light { tilt_rad: 4.0, ..Default::default() }.resolve(DAffine3::IDENTITY);
        assert_eq!(beyond.tilt_rad, std::f64::consts::PI);
        let nan =
            Light { tilt_rad: f64::NAN, aperture_rad: f64::NAN, ..Default::default() }.resolve(DAffine3::IDENTITY);
        assert_eq!((nan.tilt_rad, nan.aperture_rad), (0.0, 0.0), "not a number is no tilt");
    }

    #[test]
    fn a_patient_light_behind_the_volume_resolves_past_ninety_degrees() {
        let l = Light {
            frame: LightFrame::Patient { direction_in_world: DVec3::new(0.0, 0.5, -1.0) },
            ..Default::default()
        };
        let r = l.resolve(DAffine3::IDENTITY);
        assert!(r.from_behind() && r.tilt_rad > std::f64::consts::FRAC_PI_2, "{}", r.tilt_rad);
        assert!(r.direction_in_view.distance(DVec3::new(0.0, 0.5, -1.0).normalize()) < 1e-12);
    }

    #[test]
    fn patient_light_follows_the_patient() {
        let l = Light { frame: LightFrame::Patient { direction_in_world: DVec3::X }, ..Default::default() };
        // A view that maps world +x to view +z: the light is a headlight.
        let view = DAffine3::from_mat3(glam::DMat3::from_cols(DVec3::Z, DVec3::Y, DVec3::NEG_X));
        let r = l.resolve(view);
        assert!(r.tilt_rad.abs() < 1e-9, "{}", r.tilt_rad);
    }
}
