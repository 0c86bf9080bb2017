//! The elliptical blur kernel G_ε in screen pixels, as integer-offset taps.
//!
//! The continuous kernel (eq. 10–11 over the ellipse ε) is sampled on a fine
//! grid and each sample is spread onto its four neighbouring pixels with
//! bilinear weights. Convolving with these taps equals sampling the opacity
//! buffer bilinearly at every fine sample, but needs only one exact texel
//! load per tap — so the GPU and the CPU reference compute the same sum, and
//! sub-pixel kernels (the usual case at half-voxel slice spacing) keep their
//! sub-pixel shift towards the light.

use glam::DVec2;
use std::collections::BTreeMap;

/// Fall-off of the weights from O to the ellipse's border (paper fig. 7).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Falloff {
    /// W = 1 − k (eq. 10).
    Linear,
    /// W = exp(−k² / 2σ²) with σ = ½, zero beyond the border.
    Gaussian,
}

/// The kernel's shape in pixels for one slice: semi-axes, centre offset and
/// the projected light direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KernelShape {
    /// Semi-major axis A (along the light).
    pub a_px: f64,
    /// Semi-minor axis B.
    pub b_px: f64,
    /// |OC|: from the axis point O to the ellipse centre C, towards the light.
    pub oc_px: f64,
    /// From the pixel to O: d·tan α, towards the light.
    pub offset_px: f64,
    /// Unit direction towards the light on screen (pixels, y down).
    pub towards_light: DVec2,
}

/// One term of the convolution: weight × O_prev at (pixel + (dx, dy)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tap {
    pub dx: i32,
    pub dy: i32,
    pub weight: f32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Kernel {
    pub taps: Vec<Tap>,
}

/// Adds a sample at pixel offset `p` to its four neighbouring taps, bilinearly.
fn spread(weights: &mut BTreeMap<(i32, i32), f64>, p: DVec2, w: f64) {
    let base = p.floor();
    let f = p - base;
    let (i, j) = (base.x as i32, base.y as i32);
    for (di, dj, wb) in
        [(0, 0, (1.0 - f.x) * (1.0 - f.y)), (1, 0, f.x * (1.0 - f.y)), (0, 1, (1.0 - f.x) * f.y), (1, 1, f.x * f.y)]
    {
        if wb > 0.0 {
            *weights.entry((i + di, j + dj)).or_insert(0.0) += w * wb;
        }
    }
}

/// Fine samples per pixel along each axis, and the cap on samples per axis.
const SAMPLES_PER_PIXEL: f64 = 4.0;
const MAX_SAMPLES_PER_AXIS: usize = 96;
/// Taps lighter than this share of the total are dropped (and the rest
/// renormalised): a sub-pixel kernel spreads thin tails onto up to a dozen
/// pixels, and every tap is a load per pixel per slice.
const MIN_TAP_WEIGHT: f64 = 0.005;

/// The larger real root k of eq. 11, (x − (1−k)|OC|)²/A² + y²/B² = k², in the
/// frame centred at C with x from C towards O; `None` outside ε (k > 1).
pub fn weight_root(x: f64, y: f64, a: f64, b: f64, oc: f64) -> Option<f64> {
    // Expanding: k²(|OC|²/A² − 1) + k·2(x − |OC|)|OC|/A² + ((x − |OC|)²/A² + y²/B²) = 0.
    let u = x - oc;
    let qa = oc * oc / (a * a) - 1.0;
    let qb = 2.0 * u * oc / (a * a);
    let qc = u * u / (a * a) + y * y / (b * b);
    let k = if qa.abs() < 1e-12 {
        -qc / qb
    } else {
        let disc = (qb * qb - 4.0 * qa * qc).max(0.0).sqrt();
        let r1 = (-qb + disc) / (2.0 * qa);
        let r2 = (-qb - disc) / (2.0 * qa);
        r1.max(r2)
    };
    (k.is_finite() && k <= 1.0).then_some(k.max(0.0))
}

impl Falloff {
    /// eq. 10 (linear) or its Gaussian smoothing, for k in [0, 1].
    pub fn weight(self, k: f64) -> f64 {
        match self {
            Falloff::Linear => 1.0 - k,
            Falloff::Gaussian => (-k * k / (2.0 * 0.25)).exp(),
        }
    }
}

impl Kernel {
    /// No blur: O passes through unchanged (plain slicing has no kernel).
    pub fn identity() -> Kernel {
        Kernel { taps: vec![Tap { dx: 0, dy: 0, weight: 1.0 }] }
    }

    pub fn build(shape: KernelShape, falloff: Falloff) -> Kernel {
        let KernelShape { a_px: a, b_px: b, oc_px: oc, offset_px, towards_light } = shape;
        let along = towards_light.normalize_or(DVec2::X);
        let across = along.perp();
        let centre = along * (offset_px + oc);
        let mut weights: BTreeMap<(i32, i32), f64> = BTreeMap::new();
        if a < 1e-6 || b < 1e-6 {
            // A point kernel: a pure shift to O.
            spread(&mut weights, along * offset_px, 1.0);
        } else {
            let n_a = ((2.0 * a * SAMPLES_PER_PIXEL).ceil() as usize).clamp(4, MAX_SAMPLES_PER_AXIS);
            let n_b = ((2.0 * b * SAMPLES_PER_PIXEL).ceil() as usize).clamp(4, MAX_SAMPLES_PER_AXIS);
            for s in 0..n_a {
                // x runs from C towards O, i.e. against `along`.
                let x = -a + (s as f64 + 0.5) * 2.0 * a / n_a as f64;
                for t in 0..n_b {
                    let y = -b + (t as f64 + 0.5) * 2.0 * b / n_b as f64;
                    if let Some(k) = weight_root(x, y, a, b, oc) {
                        spread(&mut weights, centre - along * x + across * y, falloff.weight(k));
                    }
                }
            }
            if weights.is_empty() {
                spread(&mut weights, along * offset_px, 1.0);
            }
        }
        let total: f64 = weights.values().sum();
        let kept: Vec<((i32, i32), f64)> = weights.into_iter().filter(|(_, w)| *w >= MIN_TAP_WEIGHT * total).collect();
        let kept_total: f64 = kept.iter().map(|(_, w)| w).sum();
        Kernel { taps: kept.into_iter().map(|((dx, dy), w)| Tap { dx, dy, weight: (w / kept_total) as f32 }).collect() }
    }

    /// The farthest any tap reaches, in whole pixels (Chebyshev distance).
    pub fn reach_px(&self) -> u32 {
        self.taps.iter().map(|t| t.dx.unsigned_abs().max(t.dy.unsigned_abs())).max().unwrap_or(0)
    }

    /// Weighted mean offset of the taps, in pixels.
    pub fn centroid(&self) -> DVec2 {
        self.taps.iter().map(|t| DVec2::new(t.dx as f64, t.dy as f64) * t.weight as f64).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_are_zero_at_o_and_one_on_the_border() {
        let (a, b, oc) = (3.0, 2.0, 1.0);
        assert!(weight_root(oc, 0.0, a, b, oc).unwrap().abs() < 1e-12, "O is k = 0");
        for (x, y) in [(a, 0.0), (-a, 0.0), (0.0, b), (0.0, -b)] {
            assert!((weight_root(x, y, a, b, oc).unwrap() - 1.0).abs() < 1e-9, "({x}, {y}) on ε");
        }
        assert_eq!(weight_root(a + 0.1, 0.0, a, b, oc), None);
        // A circle centred on O: k is the radius fraction.
        assert!((weight_root(1.0, 0.0, 2.0, 2.0, 0.0).unwrap() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn weights_are_normalised_and_point_to_the_light() {
        let shape =
            KernelShape { a_px: 3.0, b_px: 2.0, oc_px: 1.0, offset_px: 2.0, towards_light: DVec2::new(-1.0, -1.0) };
        for falloff in [Falloff::Linear, Falloff::Gaussian] {
            let k = Kernel::build(shape, falloff);
            let sum: f32 = k.taps.iter().map(|t| t.weight).sum();
            assert!((sum - 1.0).abs() < 1e-5);
            let c = k.centroid();
            assert!(c.x < -1.5 && c.y < -1.5, "centroid {c} lies towards the top-left light");
            assert!(k.reach_px() <= 8);
        }
    }

    #[test]
    fn sub_pixel_kernels_keep_their_shift() {
        let shape = KernelShape { a_px: 0.3, b_px: 0.2, oc_px: 0.1, offset_px: 0.25, towards_light: DVec2::X };
        let k = Kernel::build(shape, Falloff::Linear);
        assert!(k.taps.len() <= 6, "{:?}", k.taps);
        let c = k.centroid();
        // The weights peak at O (0.25 px) and spread towards C (0.35 px).
        assert!(c.x > 0.2 && c.x < 0.4 && c.y.abs() < 1e-6, "{c}");
    }

    #[test]
    fn headlight_kernel_is_symmetric() {
        let shape = KernelShape { a_px: 2.0, b_px: 2.0, oc_px: 0.0, offset_px: 0.0, towards_light: DVec2::X };
        let k = Kernel::build(shape, Falloff::Linear);
        assert!(k.centroid().length() < 1e-6);
    }
}
