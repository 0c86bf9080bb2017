//! The blur that carries occlusion from slice to slice, as integer-offset taps.
//!
//! The light reaching a point arrives through a cone about the light
//! direction (aperture θ). Seen from one slice, the cone's directions cross
//! the previous slice (d nearer the eye) spread about a mean — the shift
//! towards the light, d·tan α at small apertures — with a covariance that
//! grows with θ ([`ConeSection`]). One slice's step of the recursion
//! `O_i = G ∗ O_{i−1} + τ_i` is that shift and that spread, and a chain of
//! steps adds their means and their covariances. So the kernels keep both
//! exactly, and nothing else:
//!
//! - the shift is carried in whole pixels: each step moves by the change of
//!   the rounded total shift, so no step resamples the buffer (a bilinear
//!   re-sample every slice adds its own blur, which depends on the light's
//!   rotation and swamps a small aperture's);
//! - the spread is a Gaussian of the accumulated covariance, applied every
//!   few slices rather than every slice, as a row pass and a sheared column
//!   pass (separable, so its cost grows with its width, not its area), each
//!   discrete kernel with exactly the wanted variance.

use glam::{DMat2, DVec2, DVec3, IVec2};

/// Fall-off of the weights from the cone's axis to its border (paper fig. 7).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Falloff {
    /// W = 1 − k (eq. 10), k the angle from the axis over the aperture.
    Linear,
    /// W = exp(−k² / 2σ²) with σ = ½, zero beyond the border.
    Gaussian,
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

/// Where the light cone's directions cross a plane one unit of depth
/// nearer the light, weighted by the fall-off and solid angle: their mean
/// and covariance, in view-space units (x right, y up) per unit of depth.
/// The frame is the traversal's: z towards where the slices are drawn from
/// (the eye when they are drawn front to back), and only the cone's part
/// ahead of the slice planes (z > 0) counts — a cone reaching past them
/// (tilts near 90°) is two parts, each carried by the traversal from its
/// side, and `share` says how much of the light this part brings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeSection {
    pub mean: DVec2,
    pub covariance: DMat2,
    /// The mean path length of the directions per unit of depth (secant).
    pub path_per_depth: f64,
    /// The part's share of the whole cone's light: 1 for a cone ahead of
    /// the slice planes, 0 for one behind them.
    pub share: f64,
}

/// Directions farther than 65° from the traversal's axis (the cosine of
/// that) count as if they were at 65°: a grazing direction's crossing point
/// runs off to infinity, and the two moments the slices carry follow it —
/// long, wide, dark shadows, and blurs so wide that every slice needs one.
/// Chosen by `penumbra validate` (docs/shadows.md): against 85°, cones that
/// reach past 65° agree better with the oracle (aperture 40° at tilt 45°:
/// darkening error 12.9 → 4.8 %), those within it are unchanged, and a
/// light across the view plane draws 5× faster.
const MIN_DEPTH_COSINE: f64 = 0.422_618_261_740_699_4;

impl ConeSection {
    /// By quadrature over the cone about `towards_light` (traversal frame)
    /// with half-angle `aperture_rad`, its part ahead of the slice planes.
    pub fn of(towards_light: DVec3, aperture_rad: f64, falloff: Falloff) -> ConeSection {
        let axis = towards_light.normalize();
        let cross = |w: DVec3| w.truncate() / w.z.max(MIN_DEPTH_COSINE);
        if aperture_rad < 1e-9 {
            let share = if axis.z > 0.0 { 1.0 } else { 0.0 };
            return ConeSection { mean: cross(axis), covariance: DMat2::ZERO, path_per_depth: secant(axis), share };
        }
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        const RINGS: usize = 32;
        const SPOKES: usize = 64;
        let (mut whole, mut total, mut first, mut second, mut path) = (0.0, 0.0, DVec2::ZERO, DMat2::ZERO, 0.0);
        for r in 0..RINGS {
            let k = (r as f64 + 0.5) / RINGS as f64;
            let psi = k * aperture_rad;
            let weight = falloff.weight(k) * psi.sin();
            for s in 0..SPOKES {
                let phi = std::f64::consts::TAU * (s as f64 + 0.5) / SPOKES as f64;
                let w = axis * psi.cos() + (u * phi.cos() + v * phi.sin()) * psi.sin();
                whole += weight;
                if w.z <= 0.0 {
                    continue; // the other traversal's
                }
                let p = cross(w);
                total += weight;
                first += p * weight;
                second += outer(p, p) * weight;
                path += secant(w) * weight;
            }
        }
        if total <= 0.0 {
            return ConeSection { mean: DVec2::ZERO, covariance: DMat2::ZERO, path_per_depth: 1.0, share: 0.0 };
        }
        let mean = first / total;
        ConeSection {
            mean,
            covariance: second * (1.0 / total) - outer(mean, mean),
            path_per_depth: path / total,
            share: total / whole,
        }
    }
}

/// Path length per unit of depth along unit `w`.
fn secant(w: DVec3) -> f64 {
    1.0 / w.z.max(MIN_DEPTH_COSINE)
}

fn outer(a: DVec2, b: DVec2) -> DMat2 {
    DMat2::from_cols(a * b.x, a * b.y)
}

/// One term of the convolution: weight × buffer at (pixel + (dx, dy)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tap {
    pub dx: i32,
    pub dy: i32,
    pub weight: f32,
}

/// One slice's blur: `taps` over the opacity buffer, or, when `row_taps`
/// is not empty, `taps` over the buffer's rows convolved with `row_taps`
/// first (the separable Gaussian's two passes).
#[derive(Clone, Debug, PartialEq)]
pub struct Kernel {
    pub taps: Vec<Tap>,
    /// Offsets −n..=n along x, weights in that order (empty: no row pass).
    pub row_taps: Vec<f32>,
    /// The row pass reads the buffer at c + (p − c) · `magnify` (bilinear;
    /// p the pixel's centre, c the canvas's): in perspective, light rays
    /// seen from the eye spread from the view's centre with depth. 1: none.
    pub magnify: f32,
    /// The whole pixels the kernel moves the buffer by, which `taps`
    /// include: their centroid (the spread about it is symmetric).
    pub offset: IVec2,
}

/// Taps lighter than this share of a 1D kernel's largest are dropped
/// before its variance is fitted (the taps end near 2.3 σ). The variance
/// stays exact, and a shadow is the sum of many blurs, whose shape tends
/// to the Gaussian whatever each one's tails: against the oracle
/// (`penumbra validate`) this cut and one at 1e-3 (3.7 σ) differ by at most
/// 0.07 levels of mean error and 0.11 px of edge width, while a blur takes
/// about 40 % fewer taps (BENCHMARKS.md). At 0.1 the light crossing the
/// view plane (`tests/back_light.rs`) jumped as much as 4° of tilt
/// elsewhere: no margin left.
const MIN_TAP_SHARE: f64 = 0.07;

/// Normalised weights on −n..=n with mean 0 and variance exactly
/// `variance`: a sampled Gaussian whose width is fitted so that the
/// discrete weights have it. A sub-pixel variance gives three taps.
pub fn discrete_gaussian(variance: f64) -> Vec<f64> {
    if variance <= 1e-9 {
        return vec![1.0];
    }
    // On −n..=n with n = 4σ, then without the light tails, fitted again on
    // what is left: never on fewer than ±2σ, where even flat weights would
    // fall short of the variance (on −n..=n at most n(n + 1)/3).
    let sigma = variance.sqrt();
    let wide = fit_gaussian(variance, (4.0 * sigma).ceil().max(1.0) as i32);
    let max = wide.iter().copied().fold(0.0, f64::max);
    let cut = wide.iter().position(|x| *x >= MIN_TAP_SHARE * max).unwrap_or(0);
    fit_gaussian(variance, (wide.len() / 2 - cut).max((2.0 * sigma).ceil() as usize) as i32)
}

/// Normalised exp(−t²/2s²) on −n..=n with s chosen for variance `variance`
/// (as near as the support allows).
fn fit_gaussian(variance: f64, n: i32) -> Vec<f64> {
    // The discrete variance rises with s from 0: bisect, one exponential
    // per try (a plan fits a kernel for every blurred slice).
    let (mut lo, mut hi) = (1e-3, variance.sqrt() + 1.0);
    while sampled_gaussian_variance(hi, n) < variance && hi < 1e6 {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if sampled_gaussian_variance(mid, n) < variance {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let sigma = 0.5 * (lo + hi);
    let w: Vec<f64> = (-n..=n).map(|t| (-(t * t) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = w.iter().sum();
    w.into_iter().map(|x| x / sum).collect()
}

/// The variance of exp(−t²/2s²) on −n..=n, normalised: its weights by
/// the recurrence q^((t+1)²) = q^(t²) · q^(2t+1) with q = exp(−1/2s²).
fn sampled_gaussian_variance(sigma: f64, n: i32) -> f64 {
    let q = (-1.0 / (2.0 * sigma * sigma)).exp();
    let (mut weight, mut step, q2) = (1.0f64, q, q * q);
    let (mut sum, mut second) = (1.0f64, 0.0f64);
    for t in 1..=n {
        weight *= step; // q^(t²)
        step *= q2; // q^(2t+1)
        sum += 2.0 * weight;
        second += 2.0 * weight * (t * t) as f64;
    }
    second / sum
}

impl Kernel {
    /// No blur: O passes through unchanged (plain slicing has no kernel).
    pub fn identity() -> Kernel {
        Kernel::shift(IVec2::ZERO)
    }

    /// A move by whole pixels: the buffer read at pixel + `by`.
    pub fn shift(by: IVec2) -> Kernel {
        Kernel { taps: vec![Tap { dx: by.x, dy: by.y, weight: 1.0 }], row_taps: Vec::new(), magnify: 1.0, offset: by }
    }

    /// Whether the kernel only moves the buffer, by `offset`.
    pub fn only_moves(&self) -> bool {
        self.row_taps.is_empty() && self.magnify == 1.0 && self.taps.len() == 1 && self.taps[0].weight == 1.0
    }

    /// Whether the kernel leaves the buffer as it is: each pixel's opacity
    /// stays its own.
    pub fn is_identity(&self) -> bool {
        self.only_moves() && self.offset == IVec2::ZERO
    }

    /// This kernel with its row pass reading the buffer magnified by
    /// `magnify` about the canvas's centre (a row pass of one tap where it
    /// had none).
    pub fn magnified(self, magnify: f32) -> Kernel {
        let row_taps = if self.row_taps.is_empty() { vec![1.0] } else { self.row_taps };
        Kernel { row_taps, magnify, ..self }
    }

    /// A move by `by` and a Gaussian of `covariance` (pixels², y down):
    /// a row pass of variance Σxx − Σxy²/Σyy, then a column pass of
    /// variance Σyy sheared by Σxy/Σyy per row, which adds the rest
    /// (the shear's sub-pixel x is split linearly between two taps, and
    /// the variance that adds is taken from the row pass).
    pub fn gaussian(covariance: DMat2, by: IVec2) -> Kernel {
        let (sxx, sxy, syy) = (covariance.x_axis.x, covariance.y_axis.x, covariance.y_axis.y);
        let column = discrete_gaussian(syy);
        let shear = if syy > 1e-9 { sxy / syy } else { 0.0 };
        let half = (column.len() / 2) as i32;
        let mut taps = Vec::new();
        let mut added = 0.0;
        for (i, w) in column.iter().enumerate() {
            let t = i as i32 - half;
            let x = shear * t as f64;
            let (x0, f) = (x.floor(), x - x.floor());
            added += w * f * (1.0 - f);
            for (dx, share) in [(x0 as i32, 1.0 - f), (x0 as i32 + 1, f)] {
                if share * w > 0.0 {
                    taps.push(Tap { dx: dx + by.x, dy: t + by.y, weight: (w * share) as f32 });
                }
            }
        }
        let row_variance = (sxx - sxy * shear - added).max(0.0);
        let rows = discrete_gaussian(row_variance);
        let row_taps = if rows.len() > 1 { rows.iter().map(|w| *w as f32).collect() } else { Vec::new() };
        Kernel { taps, row_taps, magnify: 1.0, offset: by }
    }

    /// This kernel moving the buffer by `by` more: [`Kernel::gaussian`]
    /// with `by` added is the Gaussian at zero moved.
    pub fn moved(mut self, by: IVec2) -> Kernel {
        for t in &mut self.taps {
            (t.dx, t.dy) = (t.dx + by.x, t.dy + by.y);
        }
        Kernel { offset: self.offset + by, ..self }
    }

    /// The farthest any tap reaches, in whole pixels (Chebyshev distance,
    /// the row pass included; a magnified read one pixel more, which the
    /// plan keeps it within over the volume's projection).
    pub fn reach_px(&self) -> u32 {
        let row = (self.row_taps.len() / 2) as u32;
        let taps = self.taps.iter().map(|t| (t.dx.unsigned_abs() + row).max(t.dy.unsigned_abs())).max();
        taps.unwrap_or(0) + (self.magnify != 1.0) as u32
    }

    /// Weighted mean offset of the whole kernel, in pixels.
    pub fn centroid(&self) -> DVec2 {
        self.taps.iter().map(|t| DVec2::new(t.dx as f64, t.dy as f64) * t.weight as f64).sum()
    }

    /// The whole kernel's covariance, in pixels² (y down).
    pub fn covariance(&self) -> DMat2 {
        let c = self.centroid();
        let taps: DMat2 = self
            .taps
            .iter()
            .map(|t| {
                let p = DVec2::new(t.dx as f64, t.dy as f64) - c;
                outer(p, p) * t.weight as f64
            })
            .fold(DMat2::ZERO, |a, b| a + b);
        let half = (self.row_taps.len() / 2) as i32;
        let rows: f64 =
            self.row_taps.iter().enumerate().map(|(i, w)| *w as f64 * ((i as i32 - half) as f64).powi(2)).sum();
        taps + DMat2::from_cols(DVec2::new(rows, 0.0), DVec2::ZERO)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_gaussians_have_the_asked_variance() {
        for v in [0.0, 0.01, 0.1, 0.3, 0.6, 0.7, 0.9, 2.5, 10.0, 40.0] {
            let w = discrete_gaussian(v);
            let n = (w.len() / 2) as i32;
            let sum: f64 = w.iter().sum();
            let mean: f64 = w.iter().enumerate().map(|(i, x)| x * (i as i32 - n) as f64).sum();
            let var: f64 = w.iter().enumerate().map(|(i, x)| x * ((i as i32 - n) as f64).powi(2)).sum();
            assert!((sum - 1.0).abs() < 1e-12 && mean.abs() < 1e-12, "{v}");
            assert!((var - v).abs() < 1e-3 * v.max(0.01), "variance {var} for {v}");
            assert!(w.iter().all(|x| *x >= 0.0));
        }
        assert_eq!(discrete_gaussian(0.05).len(), 3, "a sub-pixel spread is three taps");
        // The light tails are cut: σ = 4 px ends at ±9 (2.3 σ), not at ±15
        // as a cut at 1e-3 of the peak would.
        assert_eq!(discrete_gaussian(16.0).len(), 19);
    }

    #[test]
    fn gaussian_kernels_keep_mean_and_covariance() {
        for (cov, by) in [
            (DMat2::from_cols_array(&[0.02, 0.0, 0.0, 0.02]), IVec2::ZERO),
            (DMat2::from_cols_array(&[0.3, 0.12, 0.12, 0.1]), IVec2::new(1, 0)),
            (DMat2::from_cols_array(&[4.0, -2.5, -2.5, 3.0]), IVec2::new(-2, 3)),
            (DMat2::from_cols_array(&[9.0, 0.0, 0.0, 1.0]), IVec2::new(0, -1)),
        ] {
            let k = Kernel::gaussian(cov, by);
            let total: f32 = k.taps.iter().map(|t| t.weight).sum::<f32>() * k.row_taps.iter().sum::<f32>().max(1.0);
            assert!((total - 1.0).abs() < 1e-5, "weights sum to {total}");
            assert!((k.centroid() - by.as_dvec2()).length() < 1e-5, "{} for {by}", k.centroid());
            let got = k.covariance();
            let err = (got - cov).to_cols_array().iter().fold(0.0f64, |m, e| m.max(e.abs()));
            assert!(err < 2e-3 * cov.x_axis.x.max(cov.y_axis.y).max(0.1), "{got} for {cov}");
        }
    }

    /// The plan fits each spread once and moves it (`Kernel::moved`).
    #[test]
    fn a_gaussian_moved_is_the_gaussian_fitted_with_the_move() {
        let cov = DMat2::from_cols_array(&[4.0, -2.5, -2.5, 3.0]);
        for by in [IVec2::new(-2, 3), IVec2::new(1, 0), IVec2::ZERO] {
            assert_eq!(Kernel::gaussian(cov, IVec2::ZERO).moved(by), Kernel::gaussian(cov, by), "{by}");
        }
        assert_eq!(Kernel::shift(IVec2::new(1, 2)).moved(IVec2::new(-1, 1)), Kernel::shift(IVec2::new(0, 3)));
    }

    #[test]
    fn a_headlight_cone_is_centred_and_round() {
        let c = ConeSection::of(DVec3::Z, 0.3, Falloff::Linear);
        assert!(c.mean.length() < 1e-9);
        let (xx, yy, xy) = (c.covariance.x_axis.x, c.covariance.y_axis.y, c.covariance.y_axis.x);
        assert!((xx - yy).abs() < 1e-9 && xy.abs() < 1e-9 && xx > 0.0);
        // Linear fall-off over small angles: E[ψ²] = 0.3 θ², half per axis.
        assert!((xx / (0.15 * 0.3f64.powi(2)) - 1.0).abs() < 0.05, "{xx}");
    }

    #[test]
    fn a_tilted_cone_shifts_by_tan_tilt_and_stretches_towards_the_light() {
        let tilt = 0.5f64;
        let light = DVec3::new(tilt.sin(), 0.0, tilt.cos());
        let narrow = ConeSection::of(light, 1e-4, Falloff::Linear);
        assert!((narrow.mean.x - tilt.tan()).abs() < 1e-6 && narrow.mean.y.abs() < 1e-12);
        let wide = ConeSection::of(light, 0.4, Falloff::Linear);
        assert!(wide.mean.x > tilt.tan(), "the far side of a tilted cone reaches farther");
        assert!(wide.covariance.x_axis.x > wide.covariance.y_axis.y, "longer along the light");
    }
}
