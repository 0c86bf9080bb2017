//! The pure maths of the optical model (DESIGN.md §1): the elliptical
//! kernel's axes, its placement along the projected light, the weights of
//! eq. 10–11, and opacity correction. Shared by the GPU and CPU renderers.

mod kernel;
mod surface;

use glam::Vec4;

pub use kernel::{ConeSection, Falloff, Kernel, Tap, discrete_gaussian};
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

/// Optical depth per reference distance above which a sample counts as
/// opaque: ln 255 (a transmittance of 1/255), where α reaches 1.
pub const MAX_OPTICAL_DEPTH: f32 = 5.541_264;

/// What a sample adds to the opacity buffer: its optical depth
/// −ln(1 − α), which is proportional to the step (α was corrected for it),
/// so the buffer — and the shadows — do not change with the slice spacing.
/// An opaque sample counts `MAX_OPTICAL_DEPTH` per reference distance:
/// `step_over_reference` is the slice spacing over that distance.
/// Mirrors `optical_depth` in `shaders/common/volume.wgsl`.
pub fn optical_depth(alpha: f32, step_over_reference: f32) -> f32 {
    if alpha <= 0.0 {
        return 0.0;
    }
    (-(1.0 - alpha).max(1e-30).ln()).min(MAX_OPTICAL_DEPTH * step_over_reference)
}

/// How a frame's samples feed the opacity buffer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occlusion {
    /// The slice spacing over the opacity reference distance.
    pub depth_per_slice: f32,
    /// The light's path per unit of view depth, averaged over the cone's
    /// part the pass carries (its mean secant to the view axis, grazing
    /// directions counted at 65°): light crossing the slab between two
    /// slices at α from the view axis travels d / cos α through it.
    pub path_per_depth: f32,
    /// Whether the light enters a slab through its back (slices drawn back
    /// to front, the light behind the view plane).
    pub from_behind: bool,
}

impl Occlusion {
    /// What a sample adds to the opacity buffer: the optical depth the
    /// light meets crossing its slab.
    pub fn own_occlusion(&self, alpha: f32) -> f32 {
        optical_depth(alpha, self.depth_per_slice) * self.path_per_depth
    }

    /// [`slab_visibility`] of a sample that adds `own`.
    pub fn visibility(&self, blurred: f32, own: f32) -> f32 {
        slab_visibility(blurred, own, self.path_per_depth, self.from_behind)
    }
}

/// Sub-slabs [`slab_visibility`] lights a slab's emission in (its four
/// lanes).
pub const SLAB_PARTS: u32 = 4;

/// eq. 13 over a sample's slab: the visibility 1 / (1 + depth) averaged
/// over where the slab's light comes from, behind blurred occlusion
/// `blurred` (everything nearer the light) plus the way into the slab
/// itself. `own` is the slab's optical depth along the light
/// ([`Occlusion::own_occlusion`]), `path_per_depth` its ratio to the depth
/// along the view. Treated as a uniform slab, its emission falls off as
/// e^(−τx) over its depth x ∈ [0, 1] from its front, and the light at x
/// has crossed `own`·x of it when it enters through the front, `own`·(1 − x)
/// through the back (`from_behind`: a light behind the view plane): a thin
/// slab is lit at its middle, an opaque one near its front — brightly from
/// the front, darkly from behind, where its light has crossed all of it.
/// Averaging 1 / (1 + depth) —
/// not taking it at the mean depth — over `SLAB_PARTS` parts, each lit at
/// its own emission centroid, keeps an opaque surface as bright at 1 voxel
/// spacing as at ¼ (the integral starts at the sample, not at the previous
/// slice). Mirrors `slab_visibility` in `shaders/occlusion.wgsl`.
pub fn slab_visibility(blurred: f32, own: f32, path_per_depth: f32, from_behind: bool) -> f32 {
    let tau = own / path_per_depth.max(1e-6);
    if tau < 1e-3 {
        return 1.0 / (1.0 + blurred + 0.5 * own);
    }
    let n = SLAB_PARTS as f32;
    let t = tau / n;
    // A part's share of the slab's emission, the first's; each next is
    // e^(−t) of it, so the first's is 1 / Σ e^(−jt): one exponential per
    // sample, not four.
    let decay = (-t).exp();
    let decays = Vec4::new(1.0, decay, decay * decay, decay * decay * decay);
    let shares = decays / decays.element_sum();
    // Where in its part a part's emission lies on average (0 front, 1
    // back): 1/t − 1/(e^t − 1), with e^t − 1 = (1 − e^(−t)) / e^(−t).
    let centroid = 1.0 / t - decay / (1.0 - decay);
    // How much of the slab each part's light has crossed, the four parts
    // at once (one vector division).
    let crossed = if from_behind {
        Vec4::new(4.0, 3.0, 2.0, 1.0) - Vec4::splat(centroid)
    } else {
        Vec4::new(0.0, 1.0, 2.0, 3.0) + centroid
    };
    (shares / (Vec4::splat(1.0 + blurred) + crossed * (own / n))).element_sum()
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
    fn optical_depth_adds_up_over_half_steps() {
        // Two half steps of a corrected opacity carry the full step's depth.
        let (full, half) = (correct_opacity(0.6, 1.0, 1.0), correct_opacity(0.6, 0.5, 1.0));
        assert!((2.0 * optical_depth(half, 0.5) - optical_depth(full, 1.0)).abs() < 1e-5);
        // Opaque samples count ln 255 per reference distance, whatever the step.
        assert!((2.0 * optical_depth(1.0, 0.5) - optical_depth(1.0, 1.0)).abs() < 1e-6);
        assert_eq!(optical_depth(0.0, 0.5), 0.0);
    }

    /// An opaque half-space lit from the eye: ∫ e^(−u) / (1 + u) du = e·E1(1).
    #[test]
    fn slab_visibility_integrates_an_opaque_surface() {
        let exact = std::f32::consts::E * 0.219_383_93;
        for slabs_per_unit in [0.5f32, 1.0, 2.0, 4.0] {
            let tau = 1.0 / slabs_per_unit;
            let (mut seen, mut keep, mut depth) = (0.0, 1.0, 0.0);
            for _ in 0..200 {
                let alpha = -(-tau).exp_m1();
                seen += keep * alpha * slab_visibility(depth, tau, 1.0, false);
                keep *= 1.0 - alpha;
                depth += tau;
            }
            assert!((seen - exact).abs() < 0.03 * exact, "{slabs_per_unit} slabs per unit depth: {seen} vs {exact}");
        }
    }

    #[test]
    fn opacity_correction_composes() {
        // Two half steps give the opacity of one full step.
        let half = correct_opacity(0.5, 0.5, 1.0);
        assert!(((1.0 - (1.0 - half) * (1.0 - half)) - 0.5).abs() < 1e-6);
        assert_eq!(correct_opacity(1.0, 0.1, 1.0), 1.0);
        assert_eq!(correct_opacity(0.0, 3.0, 1.0), 0.0);
        assert_eq!(slab_visibility(0.0, 0.0, 1.0, false), 1.0);
        assert_eq!(slab_visibility(1.0, 0.0, 1.0, false), 0.5);
    }

    /// Lit from behind, an opaque slab shows the face its light crossed the
    /// whole slab to reach: far darker than lit from the front; a thin slab
    /// is lit at its middle either way.
    #[test]
    fn a_slab_lit_from_behind_shows_its_dark_side() {
        let (front, back) = (slab_visibility(0.0, 8.0, 1.0, false), slab_visibility(0.0, 8.0, 1.0, true));
        assert!(front > 0.5 && back < 0.15 && front > 4.0 * back, "front {front}, back {back}");
        let thin = |from_behind| slab_visibility(0.3, 2e-3, 1.0, from_behind);
        assert!((thin(false) - thin(true)).abs() < 1e-3 * thin(false), "{} {}", thin(false), thin(true));
        // In between, more of the slab lies between the light and the emission.
        for own in [0.1f32, 0.5, 1.0, 3.0] {
            assert!(slab_visibility(0.2, own, 1.0, true) < slab_visibility(0.2, own, 1.0, false), "own {own}");
        }
    }
}
