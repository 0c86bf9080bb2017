//! Transfer functions: colour and opacity over physical values (HU for CT,
//! stored values for MR and US), piecewise with VTK's per-segment midpoint
//! and sharpness, optional gradient opacity, baked into a lookup table for
//! the renderers; and window/level for the slice views.

mod piecewise;
mod window;

pub use piecewise::Segment;
pub use window::{CT_WINDOWS, WindowLevel};

use crate::volume::{Modality, ValueRange};

/// Entries of a baked lookup table (the renderers interpolate between them).
pub const LUT_SIZE: usize = 4096;

/// A colour control point: value → linear RGB in [0, 1]. `segment` shapes
/// the way to the next point (linear by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourPoint {
    pub value: f64,
    pub rgb: [f64; 3],
    pub segment: Segment,
}

/// An opacity control point: value → opacity per reference distance (or,
/// for gradient opacity, |∇| in value units per mm → opacity factor).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpacityPoint {
    pub value: f64,
    pub alpha: f64,
    pub segment: Segment,
}

impl ColourPoint {
    pub fn new(value: f64, rgb: [f64; 3]) -> ColourPoint {
        ColourPoint { value, rgb, segment: Segment::LINEAR }
    }
}

impl OpacityPoint {
    pub fn new(value: f64, alpha: f64) -> OpacityPoint {
        OpacityPoint { value, alpha, segment: Segment::LINEAR }
    }
}

/// Entries in the gradient-opacity table (`TransferFunction::bake_gradient_opacity`).
pub const GRADIENT_TABLE_SIZE: usize = 256;

/// Opacity factors at evenly spaced gradient magnitudes from 0: entry i is
/// the factor at |∇| = i / `entries_per_unit` (physical units per mm).
#[derive(Clone, Debug, PartialEq)]
pub struct GradientTable {
    pub factors: Vec<f32>,
    pub entries_per_unit: f32,
}

impl GradientTable {
    /// The factor at gradient magnitude `g`, linear between entries (the
    /// shaders' `gradient_factor`).
    pub fn factor(&self, g: f32) -> f32 {
        let (i0, i1, f) = table_position(g * self.entries_per_unit, self.factors.len());
        let (a, b) = (self.factors[i0], self.factors[i1]);
        a + (b - a) * f
    }
}

/// Where the continuous coordinate `u` falls in a table of `len` entries,
/// clamped to it: the entries either side and the second's share (the
/// shaders' `table_position`). Every table lookup of the renderers.
#[inline]
pub fn table_position(u: f32, len: usize) -> (usize, usize, f32) {
    let last = (len - 1) as f32;
    let u = u.clamp(0.0, last);
    let i0 = u as u32 as f32; // u ≥ 0: floor without a libm call
    (i0 as usize, (i0 + 1.0).min(last) as usize, u - i0)
}

/// A 1D transfer function. Points are kept sorted by value; outside the
/// first and last point the end values hold.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    colour: Vec<ColourPoint>,
    opacity: Vec<OpacityPoint>,
    /// Opacity factor by gradient magnitude; empty means 1 everywhere.
    gradient_opacity: Vec<OpacityPoint>,
}

impl TransferFunction {
    pub fn new(mut colour: Vec<ColourPoint>, mut opacity: Vec<OpacityPoint>) -> TransferFunction {
        colour.sort_by(|a, b| a.value.total_cmp(&b.value));
        opacity.sort_by(|a, b| a.value.total_cmp(&b.value));
        TransferFunction { colour, opacity, gradient_opacity: Vec::new() }
    }

    pub fn with_gradient_opacity(mut self, mut points: Vec<OpacityPoint>) -> TransferFunction {
        points.sort_by(|a, b| a.value.total_cmp(&b.value));
        self.gradient_opacity = points;
        self
    }

    pub fn colour_points(&self) -> &[ColourPoint] {
        &self.colour
    }

    pub fn opacity_points(&self) -> &[OpacityPoint] {
        &self.opacity
    }

    pub fn gradient_opacity_points(&self) -> &[OpacityPoint] {
        &self.gradient_opacity
    }

    /// Whether the gradient opacity changes anything (it is often constant 1).
    pub fn has_gradient_opacity(&self) -> bool {
        self.gradient_opacity.iter().any(|p| (p.alpha - 1.0).abs() > 1e-9)
    }

    /// Linear RGB and opacity at `value`.
    pub fn evaluate(&self, value: f64) -> [f64; 4] {
        let rgb = piecewise::evaluate(&self.colour, value, |p| (p.value, p.segment), |p| p.rgb).unwrap_or([1.0; 3]);
        let alpha =
            piecewise::evaluate(&self.opacity, value, |p| (p.value, p.segment), |p| [p.alpha]).map_or(0.0, |a| a[0]);
        [rgb[0], rgb[1], rgb[2], alpha.clamp(0.0, 1.0)]
    }

    /// The gradient-opacity factor at gradient magnitude `g` (1 when there is none).
    pub fn gradient_factor(&self, g: f64) -> f64 {
        piecewise::evaluate(&self.gradient_opacity, g, |p| (p.value, p.segment), |p| [p.alpha])
            .map_or(1.0, |a| a[0].clamp(0.0, 1.0))
    }

    /// `n` RGBA entries evenly spaced over `range` (first entry at `range.min`,
    /// last at `range.max`).
    pub fn bake(&self, range: ValueRange, n: usize) -> Vec<[f32; 4]> {
        let n = n.max(2);
        (0..n)
            .map(|i| {
                let value = range.min + range.width() * i as f64 / (n - 1) as f64;
                self.evaluate(value).map(|c| c as f32)
            })
            .collect()
    }

    /// The gradient opacity as a table of `n` factors over |∇| from 0 to
    /// its last point (the factor beyond holds), `None` when it changes
    /// nothing: what the renderers multiply a sample's opacity by.
    pub fn bake_gradient_opacity(&self, n: usize) -> Option<GradientTable> {
        if !self.has_gradient_opacity() {
            return None;
        }
        let n = n.max(2);
        let last = self.gradient_opacity.last().map_or(0.0, |p| p.value).max(1e-9);
        let factors = (0..n).map(|i| self.gradient_factor(last * i as f64 / (n - 1) as f64) as f32).collect();
        Some(GradientTable { factors, entries_per_unit: ((n - 1) as f64 / last) as f32 })
    }

    /// 3D Slicer's "CT-Bone" preset exactly as published (presets.xml): the
    /// bone-like function of the paper's benchmarks, and of
    /// `../shared/peers/vtk_bench.py`, so both render the same look.
    pub fn slicer_ct_bone() -> TransferFunction {
        TransferFunction::new(
            vec![
                ColourPoint::new(-3024.0, [0.0, 0.0, 0.0]),
                ColourPoint::new(-16.4458, [0.729412, 0.254902, 0.301961]),
                ColourPoint::new(641.385, [0.905882, 0.815686, 0.552941]),
                ColourPoint::new(3071.0, [1.0, 1.0, 1.0]),
            ],
            vec![
                OpacityPoint::new(-3024.0, 0.0),
                OpacityPoint::new(-16.4458, 0.0),
                OpacityPoint::new(641.385, 0.715686),
                OpacityPoint::new(3071.0, 0.705882),
            ],
        )
    }

    /// A sensible look for a modality when no preset is given: for CT, bone
    /// (opacity rising from 250 to 800 HU, Slicer's CT-Bone colours);
    /// otherwise a ramp over the upper part of `range` in warm grey.
    pub fn default_for(modality: Modality, range: ValueRange) -> TransferFunction {
        match modality {
            // Slicer's CT-Bone opacity ramp starts at −16 HU, which turns a
            // whole abdomen's soft tissue into haze; bone here starts at
            // 250 HU (trabecular bone; contrast-filled vessels and organs
            // stay below).
            Modality::Ct => TransferFunction::new(
                TransferFunction::slicer_ct_bone().colour,
                vec![
                    OpacityPoint::new(-3024.0, 0.0),
                    OpacityPoint::new(250.0, 0.0),
                    OpacityPoint::new(800.0, 0.715686),
                    OpacityPoint::new(3071.0, 0.705882),
                ],
            ),
            _ => {
                let at = |f: f64| range.min + f * range.width();
                TransferFunction::new(
                    vec![ColourPoint::new(at(0.0), [0.55, 0.45, 0.4]), ColourPoint::new(at(1.0), [1.0, 0.95, 0.9])],
                    vec![
                        OpacityPoint::new(at(0.0), 0.0),
                        OpacityPoint::new(at(0.25), 0.0),
                        OpacityPoint::new(at(0.6), 0.3),
                        OpacityPoint::new(at(1.0), 0.6),
                    ],
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> TransferFunction {
        TransferFunction::new(
            vec![ColourPoint::new(100.0, [1.0, 0.0, 0.0]), ColourPoint::new(0.0, [0.0, 0.0, 1.0])],
            vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(100.0, 0.8)],
        )
    }

    #[test]
    fn interpolates_and_holds_the_ends() {
        let tf = ramp();
        assert_eq!(tf.evaluate(50.0), [0.5, 0.0, 0.5, 0.4]);
        assert_eq!(tf.evaluate(-10.0), [0.0, 0.0, 1.0, 0.0]);
        assert_eq!(tf.evaluate(1e9), [1.0, 0.0, 0.0, 0.8]);
    }

    #[test]
    fn bake_spans_the_range_inclusive() {
        let lut = ramp().bake(ValueRange { min: 0.0, max: 100.0 }, 5);
        assert_eq!(lut.len(), 5);
        assert_eq!(lut[0], [0.0, 0.0, 1.0, 0.0]);
        assert_eq!(lut[2], [0.5, 0.0, 0.5, 0.4]);
        assert_eq!(lut[4], [1.0, 0.0, 0.0, 0.8]);
    }

    #[test]
    fn ct_default_shows_bone_not_soft_tissue() {
        let tf = TransferFunction::default_for(Modality::Ct, ValueRange { min: -1000.0, max: 2000.0 });
        assert_eq!(tf.evaluate(40.0)[3], 0.0);
        assert!(tf.evaluate(900.0)[3] > 0.7);
    }

    #[test]
    fn the_gradient_table_follows_the_points_and_holds_the_last() {
        let tf = ramp().with_gradient_opacity(vec![OpacityPoint::new(10.0, 0.0), OpacityPoint::new(50.0, 1.0)]);
        let t = tf.bake_gradient_opacity(GRADIENT_TABLE_SIZE).expect("a table");
        for g in [0.0, 10.0, 20.0, 30.0, 45.0, 50.0, 80.0] {
            let wanted = tf.gradient_factor(g) as f32;
            assert!((t.factor(g as f32) - wanted).abs() < 2e-3, "at {g}: {} vs {wanted}", t.factor(g as f32));
        }
        assert_eq!(t.factor(1e6), 1.0);
        assert!(ramp().bake_gradient_opacity(16).is_none(), "no points: nothing to apply");
    }

    #[test]
    fn gradient_opacity_defaults_to_one() {
        let tf = ramp();
        assert_eq!(tf.gradient_factor(123.0), 1.0);
        assert!(!tf.has_gradient_opacity());
        let tf = tf.with_gradient_opacity(vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(100.0, 1.0)]);
        assert!(tf.has_gradient_opacity());
        assert_eq!(tf.gradient_factor(25.0), 0.25);
    }
}
