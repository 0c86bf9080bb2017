//! A 3D Shepp–Logan head in Hounsfield units.
//!
//! The ten ellipsoids of the 3D "modified Shepp–Logan" phantom (Toft 1996;
//! the parameter table of Schabel's `phantom3d`, in a head of half-width 1),
//! with the original's additive intensities replaced by HU contributions so
//! that each region reads as its tissue would: air −1000, skull +1000,
//! brain 40, ventricles (CSF) 10, and small lesions at 70.
//! Normalised +x is the patient's left, +y anterior, +z superior.

use super::shapes::{Scene, Shape};
use crate::volume::Volume;
use glam::{DMat3, DVec3};

/// Field of view: the head's half-width 1 is 120 mm, in a 256 mm box.
const FIELD_OF_VIEW_MM: f64 = 256.0;
const HALF_WIDTH_MM: f64 = 120.0;

/// (HU contribution, semi-axes a b c, centre x y z, Euler angles φ θ ψ in degrees).
type Ellipsoid = (f64, [f64; 3], [f64; 3], [f64; 3]);

const ELLIPSOIDS: [Ellipsoid; 10] = [
    (2000.0, [0.69, 0.92, 0.81], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]), // skull: air → bone
    (-960.0, [0.6624, 0.874, 0.78], [0.0, -0.0184, 0.0], [0.0, 0.0, 0.0]), // brain
    (-30.0, [0.11, 0.31, 0.22], [0.22, 0.0, 0.0], [-18.0, 0.0, 10.0]), // right ventricle
    (-30.0, [0.16, 0.41, 0.28], [-0.22, 0.0, 0.0], [18.0, 0.0, 10.0]), // left ventricle
    (30.0, [0.21, 0.25, 0.41], [0.0, 0.35, -0.15], [0.0, 0.0, 0.0]),
    (30.0, [0.046, 0.046, 0.05], [0.0, 0.1, 0.25], [0.0, 0.0, 0.0]),
    (30.0, [0.046, 0.046, 0.05], [0.0, -0.1, 0.25], [0.0, 0.0, 0.0]),
    (30.0, [0.046, 0.023, 0.05], [-0.08, -0.605, 0.0], [0.0, 0.0, 0.0]),
    (30.0, [0.023, 0.023, 0.02], [0.0, -0.606, 0.0], [0.0, 0.0, 0.0]),
    (30.0, [0.023, 0.046, 0.02], [0.06, -0.605, 0.0], [0.0, 0.0, 0.0]),
];

/// The z-x-z Euler rotation of `phantom3d` (its matrix maps world to local;
/// ours maps local to world, hence the transpose).
fn rotation(angles_deg: [f64; 3]) -> DMat3 {
    let [phi, theta, psi] = angles_deg.map(f64::to_radians);
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (ss, cs) = psi.sin_cos();
    let world_to_local = DMat3::from_cols(
        DVec3::new(cs * cp - ct * sp * ss, -ss * cp - ct * sp * cs, st * sp),
        DVec3::new(cs * sp + ct * cp * ss, -ss * sp + ct * cp * cs, -st * cp),
        DVec3::new(ss * st, cs * st, ct),
    );
    world_to_local.transpose()
}

/// The scene in patient mm (LPS), centred on the origin.
pub fn scene() -> Scene {
    let mut scene = Scene::new(-1000.0);
    // Normalised (x, y anterior, z) → LPS (x, −y, z).
    let to_lps = DVec3::new(1.0, -1.0, 1.0);
    for (hu, radii, centre, angles) in ELLIPSOIDS {
        let flip = DMat3::from_diagonal(to_lps);
        scene.add(
            Shape::Ellipsoid {
                centre_mm: DVec3::from_array(centre) * to_lps * HALF_WIDTH_MM,
                radii_mm: DVec3::from_array(radii) * HALF_WIDTH_MM,
                rotation: flip * rotation(angles) * flip,
            },
            hu,
        );
    }
    scene
}

pub fn generate(dims: [usize; 3]) -> Volume {
    let spacing = FIELD_OF_VIEW_MM / dims.iter().copied().max().unwrap_or(1) as f64;
    scene().ct_volume(dims, DVec3::splat(spacing))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Modality;

    #[test]
    fn regions_have_their_tissue_values() {
        let s = scene();
        let at = |x: f64, y: f64, z: f64| s.value_at(DVec3::new(x, y, z) * HALF_WIDTH_MM, 0.01);
        assert_eq!(at(0.0, 0.0, 0.95), -1000.0, "air above the head");
        assert_eq!(at(0.0, 0.0, 0.8), 1000.0, "skull");
        assert_eq!(at(0.0, 0.0, 0.5), 40.0, "brain");
        assert_eq!(at(0.22, 0.0, 0.0), 10.0, "ventricle (CSF)");
    }

    #[test]
    fn generated_volume_is_ct_in_hu() {
        let v = generate([64, 64, 64]);
        assert_eq!(v.modality(), Modality::Ct);
        assert_eq!(v.spacing_mm(), DVec3::splat(4.0));
        let r = v.value_range();
        // The skull is 3–6 mm thick: partial volume keeps 4 mm voxels below 1000.
        assert_eq!(r.min, -1000.0);
        assert!(r.max > 800.0 && r.max <= 1000.0, "{r:?}");
        assert_eq!(v.value(32, 32, 40), 40.0, "brain at the centre, above the ventricles");
    }
}
