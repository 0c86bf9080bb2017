//! Figures of a shadow in an image: how dark, where, how soft — measured
//! the same way on the oracle's image and on a renderer's, so their
//! differences are the renderer's error.

use glam::DVec2;

/// How much darker `shaded` is than `plain` (the same view without the
/// occluder), per pixel: 1 − shaded/plain where `plain` shows a lit surface
/// (luminance ≥ 0.2: a grazing light dims it) outside the `exclude` disc (the occluder itself);
/// `None` elsewhere.
pub struct Darkening {
    width: u32,
    height: u32,
    values: Vec<Option<f64>>,
}

/// Mean of R, G, B in [0, 1].
pub fn luminance(img: &image::RgbaImage, x: u32, y: u32) -> f64 {
    let p = img.get_pixel(x, y);
    (p[0] as f64 + p[1] as f64 + p[2] as f64) / (3.0 * 255.0)
}

impl Darkening {
    pub fn of(shaded: &image::RgbaImage, plain: &image::RgbaImage, exclude: (DVec2, f64)) -> Darkening {
        let (width, height) = shaded.dimensions();
        let values = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| {
                let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let base = luminance(plain, x, y);
                ((p - exclude.0).length() >= exclude.1 && base >= 0.2)
                    .then(|| (1.0 - luminance(shaded, x, y) / base).max(0.0))
            })
            .collect();
        Darkening { width, height, values }
    }

    fn at(&self, x: i64, y: i64) -> Option<f64> {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return None;
        }
        self.values[(y as u64 * self.width as u64 + x as u64) as usize]
    }

    /// Bilinear between pixel centres; `None` where any of the four is.
    pub fn sample(&self, p: DVec2) -> Option<f64> {
        let q = p - DVec2::splat(0.5);
        let (x, y) = (q.x.floor(), q.y.floor());
        let (fx, fy) = (q.x - x, q.y - y);
        let (x, y) = (x as i64, y as i64);
        let (a, b, c, d) = (self.at(x, y)?, self.at(x + 1, y)?, self.at(x, y + 1)?, self.at(x + 1, y + 1)?);
        Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
    }

    /// Mean |Δ| over the pixels both measure (0 for none).
    pub fn mean_abs_difference(&self, other: &Darkening) -> f64 {
        let d: Vec<f64> = self
            .values
            .iter()
            .zip(&other.values)
            .filter_map(|(a, b)| Some((a.as_ref()? - b.as_ref()?).abs()))
            .collect();
        if d.is_empty() { 0.0 } else { d.iter().sum::<f64>() / d.len() as f64 }
    }

    /// Centroid and total of the darkening above `threshold`.
    pub fn centroid(&self, threshold: f64) -> Option<(DVec2, f64)> {
        let (mut total, mut sum) = (0.0, DVec2::ZERO);
        for y in 0..self.height {
            for x in 0..self.width {
                if let Some(d) = self.at(x as i64, y as i64).filter(|d| *d > threshold) {
                    total += d;
                    sum += DVec2::new(x as f64 + 0.5, y as f64 + 0.5) * d;
                }
            }
        }
        (total > 0.0).then(|| (sum / total, total))
    }
}

/// One shadow's figures, in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shadow {
    pub centroid_px: DVec2,
    /// The darkening at the centroid.
    pub core: f64,
    /// Across the shadow through its centroid, the distance over which the
    /// darkening falls from 80 % to 20 % of the core's, both sides averaged.
    pub edge_width_px: f64,
}

/// Step of the profiles across a shadow, pixels.
const PROFILE_STEP: f64 = 0.25;

impl Shadow {
    /// The shadow in `darkening`, its edges measured along ± `across`
    /// (unit, pixels, y down); `None` without a shadow or without both edges.
    pub fn measure(darkening: &Darkening, across: DVec2) -> Option<Shadow> {
        let (centroid_px, _) = darkening.centroid(0.1)?;
        let core = darkening.sample(centroid_px)?;
        if core < 0.2 {
            return None;
        }
        let mut widths = Vec::new();
        for side in [1.0, -1.0] {
            let crossing = |level: f64| -> Option<f64> {
                let mut last = (0.0, core);
                for n in 1..4000 {
                    let t = n as f64 * PROFILE_STEP;
                    let d = darkening.sample(centroid_px + across * side * t)?;
                    if d < level * core {
                        // Linear between the samples either side of the level.
                        let (t0, d0) = last;
                        return Some(t0 + (d0 - level * core) / (d0 - d).max(1e-12) * (t - t0));
                    }
                    last = (t, d);
                }
                None
            };
            widths.push(crossing(0.2)? - crossing(0.8)?);
        }
        Some(Shadow { centroid_px, core, edge_width_px: 0.5 * (widths[0] + widths[1]) })
    }
}

/// Per-pixel difference of two images in 8-bit levels (the largest over
/// the colour channels), over the pixels where either is not `background`.
pub fn level_errors(a: &image::RgbaImage, b: &image::RgbaImage, background: [u8; 4]) -> Vec<f64> {
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| p.0 != background || q.0 != background)
        .map(|(p, q)| (0..3).map(|c| p[c].abs_diff(q[c]) as f64).fold(0.0, f64::max))
        .collect()
}

/// Mean and the `q` quantile of `errors` (0 for none).
pub fn mean_and_quantile(errors: &[f64], q: f64) -> (f64, f64) {
    if errors.is_empty() {
        return (0.0, 0.0);
    }
    let mut sorted = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mean = sorted.iter().sum::<f64>() / sorted.len() as f64;
    (mean, sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A half-plane shadow with a linear ramp of known width.
    #[test]
    fn edge_width_of_a_linear_ramp() {
        let (w, h) = (80, 40);
        let plain = image::RgbaImage::from_pixel(w, h, image::Rgba([200, 200, 200, 255]));
        let mut shaded = plain.clone();
        // Dark (core 1) for |x − 40| < 10, ramping to 0 over 10 px beyond.
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f64 + 0.5 - 40.0).abs() - 10.0).clamp(0.0, 10.0);
                let dark = 1.0 - d / 10.0;
                let v = (200.0 * (1.0 - dark)).round() as u8;
                shaded.put_pixel(x, y, image::Rgba([v, v, v, 255]));
            }
        }
        let s = Shadow::measure(&Darkening::of(&shaded, &plain, (DVec2::ZERO, 0.0)), DVec2::X).unwrap();
        assert!((s.centroid_px - DVec2::new(40.0, 20.0)).length() < 0.5, "{}", s.centroid_px);
        assert!((s.edge_width_px - 6.0).abs() < 0.3, "80→20 % of a 10 px ramp: {}", s.edge_width_px);
    }
}
