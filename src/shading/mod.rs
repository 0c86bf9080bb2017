//! The pure maths of the optical model (DESIGN.md §1): the elliptical
//! kernel's axes, its placement along the projected light, the weights of
//! eq. 10–11, and opacity correction. Shared by the GPU and CPU renderers.

mod kernel;
mod surface;

pub use kernel::{Falloff, Kernel, KernelShape, Tap};
pub use surface::{SPECULAR_RAMP, SurfaceField, specular_weight};

/// Semi-axes of the cone's section with the previous slice, by the paper's
/// chain of eq. 2–9. Returns (A, B, |OC|) in the units of `d`.
pub fn axes_by_chain(d: f64, aperture_rad: f64, tilt_rad: f64) -> (f64, f64, f64) {
    let (theta, alpha) = (aperture_rad, tilt_rad);
    let r = d * theta.tan() / alpha.cos(); // eq. 2
    let a1 = r * theta.cos() / (alpha - theta).cos(); // eq. 3: near end, towards p
    let a2 = r * theta.cos() / (alpha + theta).cos(); // eq. 4: far end, towards the light
    let a = (a1 + a2) / 2.0; // eq. 5
    let oc = (a2 - a1) / 2.0;
    let d_prime = oc * alpha.sin(); // eq. 6
    let r_prime = r + d_prime * theta.tan(); // eq. 7, 8
    let b = (r_prime * r_prime - oc * oc + d_prime * d_prime).sqrt(); // eq. 9
    (a, b, oc)
}

/// The same semi-axes in closed form:
/// A = d sinθ cosθ / (cos²α − sin²θ), B = d sinθ / √(cos²α − sin²θ).
pub fn axes_closed_form(d: f64, aperture_rad: f64, tilt_rad: f64) -> (f64, f64) {
    let (st, ct) = aperture_rad.sin_cos();
    let ca = tilt_rad.cos();
    let q = ca * ca - st * st;
    (d * st * ct / q, d * st / q.sqrt())
}

/// Distance from the point straight ahead of p to O, the point where the
/// cone axis meets the previous slice: d·tan α (towards the light).
pub fn axis_offset(d: f64, tilt_rad: f64) -> f64 {
    d * tilt_rad.tan()
}

/// Opacity for a sample step `step` when `alpha_ref` is the opacity over
/// `reference`: α = 1 − (1 − α_ref)^(step / reference).
pub fn correct_opacity(alpha_ref: f32, step: f32, reference: f32) -> f32 {
    if alpha_ref >= 1.0 {
        1.0
    } else if alpha_ref <= 0.0 {
        0.0
    } else {
        1.0 - (1.0 - alpha_ref).powf(step / reference)
    }
}

/// eq. 13: the visibility of a sample behind blurred occlusion `blurred`.
pub fn visibility(blurred: f32) -> f32 {
    1.0 / (1.0 + blurred)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_and_closed_forms_agree_over_a_grid() {
        for t in 1..=60 {
            let theta = (t as f64).to_radians();
            let max_alpha = std::f64::consts::FRAC_PI_2 - theta;
            for s in 0..20 {
                let alpha = max_alpha * s as f64 / 20.0 * 0.98;
                let (a, b, _) = axes_by_chain(1.7, theta, alpha);
                let (ac, bc) = axes_closed_form(1.7, theta, alpha);
                assert!((a - ac).abs() < 1e-9 * ac.max(1.0), "A θ={t}° α={alpha}");
                assert!((b - bc).abs() < 1e-9 * bc.max(1.0), "B θ={t}° α={alpha}");
            }
        }
    }

    #[test]
    fn no_tilt_is_the_headlight_circle() {
        let (a, b, oc) = axes_by_chain(2.0, 0.5, 0.0);
        let r = 2.0 * 0.5f64.tan();
        assert!((a - r).abs() < 1e-12 && (b - r).abs() < 1e-12 && oc.abs() < 1e-12);
        assert_eq!(axis_offset(2.0, 0.0), 0.0);
    }

    #[test]
    fn tilt_stretches_and_shifts_the_ellipse() {
        let (a0, _, _) = axes_by_chain(1.0, 0.4, 0.0);
        let (a, b, oc) = axes_by_chain(1.0, 0.4, 0.6);
        assert!(a > a0 && a > b && oc > 0.0);
    }

    #[test]
    fn opacity_correction_composes() {
        // Two half steps give the opacity of one full step.
        let half = correct_opacity(0.5, 0.5, 1.0);
        assert!(((1.0 - (1.0 - half) * (1.0 - half)) - 0.5).abs() < 1e-6);
        assert_eq!(correct_opacity(1.0, 0.1, 1.0), 1.0);
        assert_eq!(correct_opacity(0.0, 3.0, 1.0), 0.0);
        assert_eq!(visibility(0.0), 1.0);
        assert_eq!(visibility(1.0), 0.5);
    }
}
