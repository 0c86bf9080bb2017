//! Transfer functions: piecewise-linear colour and opacity over physical
//! values (HU for CT, stored values for MR and US), baked into a lookup
//! table for the renderers.

use crate::volume::{Modality, ValueRange};

/// Entries of a baked lookup table (the renderers interpolate between them).
pub const LUT_SIZE: usize = 4096;

/// A colour control point: value → linear RGB in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourPoint {
    pub value: f64,
    pub rgb: [f64; 3],
}

/// An opacity control point: value → opacity per reference distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpacityPoint {
    pub value: f64,
    pub alpha: f64,
}

/// A 1D transfer function. Points are kept sorted by value; outside the
/// first and last point the end values hold.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    colour: Vec<ColourPoint>,
    opacity: Vec<OpacityPoint>,
}

impl TransferFunction {
    pub fn new(mut colour: Vec<ColourPoint>, mut opacity: Vec<OpacityPoint>) -> TransferFunction {
        colour.sort_by(|a, b| a.value.total_cmp(&b.value));
        opacity.sort_by(|a, b| a.value.total_cmp(&b.value));
        TransferFunction { colour, opacity }
    }

    pub fn colour_points(&self) -> &[ColourPoint] {
        &self.colour
    }

    pub fn opacity_points(&self) -> &[OpacityPoint] {
        &self.opacity
    }

    /// Linear RGB and opacity at `value`.
    pub fn evaluate(&self, value: f64) -> [f64; 4] {
        let rgb = piecewise(&self.colour, value, |p| p.value, |p| p.rgb).unwrap_or([1.0; 3]);
        let alpha = piecewise(&self.opacity, value, |p| p.value, |p| [p.alpha]).map_or(0.0, |a| a[0]);
        [rgb[0], rgb[1], rgb[2], alpha.clamp(0.0, 1.0)]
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

    /// 3D Slicer's "CT-Bone" preset exactly as published (presets.xml): the
    /// bone-like function of the paper's benchmarks, and of
    /// `../shared/peers/vtk_bench.py`, so both render the same look.
    pub fn slicer_ct_bone() -> TransferFunction {
        TransferFunction::new(
            vec![
                ColourPoint { value: -3024.0, rgb: [0.0, 0.0, 0.0] },
                ColourPoint { value: -16.4458, rgb: [0.729412, 0.254902, 0.301961] },
                ColourPoint { value: 641.385, rgb: [0.905882, 0.815686, 0.552941] },
                ColourPoint { value: 3071.0, rgb: [1.0, 1.0, 1.0] },
            ],
            vec![
                OpacityPoint { value: -3024.0, alpha: 0.0 },
                OpacityPoint { value: -16.4458, alpha: 0.0 },
                OpacityPoint { value: 641.385, alpha: 0.715686 },
                OpacityPoint { value: 3071.0, alpha: 0.705882 },
            ],
        )
    }

    /// A sensible look for a modality when no preset is given: for CT, bone
    /// (opacity rising from 250 to 800 HU, Slicer's CT-Bone colours);
    /// otherwise a ramp over the upper part of `range` in warm grey.
    pub fn default_for(modality: Modality, range: ValueRange) -> TransferFunction {
        match modality {
            // 3D Slicer's CT-Bone colours (presets.xml, VolumeProperty
            // "CT-Bone"); its opacity ramp starts at −16 HU, which turns a
            // whole abdomen's soft tissue opaque, so bone here starts at 250 HU
            // (trabecular bone; contrast-filled vessels and organs stay below).
            Modality::Ct => {
                let bone = TransferFunction::slicer_ct_bone();
                TransferFunction::new(
                    bone.colour.clone(),
                    vec![
                        OpacityPoint { value: -3024.0, alpha: 0.0 },
                        OpacityPoint { value: 250.0, alpha: 0.0 },
                        OpacityPoint { value: 800.0, alpha: 0.715686 },
                        OpacityPoint { value: 3071.0, alpha: 0.705882 },
                    ],
                )
            }
            _ => {
                let at = |f: f64| range.min + f * range.width();
                TransferFunction::new(
                    vec![
                        ColourPoint { value: at(0.0), rgb: [0.55, 0.45, 0.4] },
                        ColourPoint { value: at(1.0), rgb: [1.0, 0.95, 0.9] },
                    ],
                    vec![
                        OpacityPoint { value: at(0.0), alpha: 0.0 },
                        OpacityPoint { value: at(0.25), alpha: 0.0 },
                        OpacityPoint { value: at(0.6), alpha: 0.3 },
                        OpacityPoint { value: at(1.0), alpha: 0.6 },
                    ],
                )
            }
        }
    }
}

/// Linear interpolation of `get` between the points around `x`.
fn piecewise<P, const N: usize>(
    points: &[P],
    x: f64,
    at: impl Fn(&P) -> f64,
    get: impl Fn(&P) -> [f64; N],
) -> Option<[f64; N]> {
    let first = points.first()?;
    let last = points.last()?;
    if x <= at(first) {
        return Some(get(first));
    }
    if x >= at(last) {
        return Some(get(last));
    }
    let i = points.partition_point(|p| at(p) <= x);
    let (a, b) = (&points[i - 1], &points[i]);
    let span = at(b) - at(a);
    let t = if span > 0.0 { (x - at(a)) / span } else { 1.0 };
    let (ga, gb) = (get(a), get(b));
    Some(std::array::from_fn(|k| ga[k] + (gb[k] - ga[k]) * t))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> TransferFunction {
        TransferFunction::new(
            vec![ColourPoint { value: 100.0, rgb: [1.0, 0.0, 0.0] }, ColourPoint { value: 0.0, rgb: [0.0, 0.0, 1.0] }],
            vec![OpacityPoint { value: 0.0, alpha: 0.0 }, OpacityPoint { value: 100.0, alpha: 0.8 }],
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
}
