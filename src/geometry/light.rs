//! The MDOS light: a cone of half-angle θ (aperture) around a direction
//! tilted by α from the view direction, rotated by φ on screen.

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
    /// Angle α between the light direction and the view direction.
    pub tilt_rad: f64,
    /// Angle φ of the light projected onto the screen, from screen right,
    /// counter-clockwise (135° = top-left).
    pub rotation_rad: f64,
    pub frame: LightFrame,
}

/// Tilts within this of the limit count as at the limit (the ellipse
/// degenerates to a parabola at α = π/2 − θ).
const TILT_MARGIN_RAD: f64 = 0.5f64 * std::f64::consts::PI / 180.0;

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
    /// The tilt used, after clamping below π/2 − θ.
    pub tilt_rad: f64,
    /// Rotation on screen, from +x counter-clockwise.
    pub rotation_rad: f64,
    /// Set when the requested tilt was reduced, with the message to show.
    pub clamped: Option<String>,
}

impl Light {
    /// The largest tilt for an aperture: the cone's section stays an ellipse.
    pub fn max_tilt_rad(aperture_rad: f64) -> f64 {
        (std::f64::consts::FRAC_PI_2 - aperture_rad - TILT_MARGIN_RAD).max(0.0)
    }

    /// A camera-fixed light's direction in view space.
    pub fn direction_in_view(tilt_rad: f64, rotation_rad: f64) -> DVec3 {
        let (st, ct) = tilt_rad.sin_cos();
        let (sr, cr) = rotation_rad.sin_cos();
        DVec3::new(st * cr, st * sr, ct)
    }

    /// The light's direction, tilt and rotation for the current view, with
    /// the tilt clamped below π/2 − θ.
    pub fn resolve(&self, view_from_world: DAffine3) -> ResolvedLight {
        let aperture = self.aperture_rad.clamp(0.0, 89f64.to_radians());
        let (tilt, rotation) = match self.frame {
            LightFrame::Camera => (self.tilt_rad.max(0.0), self.rotation_rad),
            LightFrame::Patient { direction_in_world } => {
                let d = view_from_world.transform_vector3(direction_in_world).normalize_or(DVec3::Z);
                (d.z.clamp(-1.0, 1.0).acos(), d.y.atan2(d.x))
            }
        };
        let max = Light::max_tilt_rad(aperture);
        let clamped = (tilt > max).then(|| {
            format!(
                "light tilt {:.1}° clamped to {:.1}° (it must stay below 90° − aperture {:.1}°)",
                tilt.to_degrees(),
                max.to_degrees(),
                aperture.to_degrees()
            )
        });
        let tilt = tilt.min(max);
        ResolvedLight {
            direction_in_view: Light::direction_in_view(tilt, rotation),
            aperture_rad: aperture,
            tilt_rad: tilt,
            rotation_rad: rotation,
            clamped,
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
        assert!(l.clamped.is_none());
    }

    #[test]
    fn tilt_is_clamped_and_reported() {
        let l = Light { aperture_rad: 40f64.to_radians(), tilt_rad: 70f64.to_radians(), ..Default::default() };
        let r = l.resolve(DAffine3::IDENTITY);
        assert!(r.tilt_rad < 50f64.to_radians());
        assert!(r.clamped.unwrap().contains("clamped"));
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
