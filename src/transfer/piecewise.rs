//! Piecewise interpolation with VTK's per-segment shape: a midpoint (where
//! the value is halfway, as a fraction of the segment) and a sharpness (0
//! linear, 1 a step), as vtkPiecewiseFunction and vtkColorTransferFunction
//! define them and ParaView and 3D Slicer store them.

/// The shape of the way from a point to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub midpoint: f64,
    pub sharpness: f64,
}

impl Segment {
    pub const LINEAR: Segment = Segment { midpoint: 0.5, sharpness: 0.0 };

    pub fn is_linear(&self) -> bool {
        *self == Segment::LINEAR
    }

    /// The fraction of the way from the first to the second value at
    /// fraction `t` of the segment.
    pub fn blend(&self, t: f64) -> f64 {
        let m = self.midpoint.clamp(1e-5, 1.0 - 1e-5);
        let s = self.sharpness.clamp(0.0, 1.0);
        // Move the midpoint to ½.
        let t = if t < m { 0.5 * t / m } else { 0.5 + 0.5 * (t - m) / (1.0 - m) };
        if s >= 0.99 {
            return if t < 0.5 { 0.0 } else { 1.0 };
        }
        if s <= 0.01 {
            return t;
        }
        // Sharpen around the midpoint, then a Hermite curve whose end
        // tangents shrink with sharpness (vtkPiecewiseFunction::GetTable).
        let t = if t < 0.5 {
            0.5 * (2.0 * t).powf(1.0 + 10.0 * s)
        } else if t > 0.5 {
            1.0 - 0.5 * (2.0 * (1.0 - t)).powf(1.0 + 10.0 * s)
        } else {
            t
        };
        let (t2, t3) = (t * t, t * t * t);
        let h2 = -2.0 * t3 + 3.0 * t2;
        let h3 = t3 - 2.0 * t2 + t;
        let h4 = t3 - t2;
        let tangent = 1.0 - s;
        (h2 + (h3 + h4) * tangent).clamp(0.0, 1.0)
    }
}

/// Interpolates `get` between the points around `x`; `at` gives a point's
/// position and the shape of the segment it starts.
pub fn evaluate<P, const N: usize>(
    points: &[P],
    x: f64,
    at: impl Fn(&P) -> (f64, Segment),
    get: impl Fn(&P) -> [f64; N],
) -> Option<[f64; N]> {
    let first = points.first()?;
    let last = points.last()?;
    if x <= at(first).0 {
        return Some(get(first));
    }
    if x >= at(last).0 {
        return Some(get(last));
    }
    let i = points.partition_point(|p| at(p).0 <= x);
    let (a, b) = (&points[i - 1], &points[i]);
    let ((xa, segment), (xb, _)) = (at(a), at(b));
    let span = xb - xa;
    let t = if span > 0.0 { (x - xa) / span } else { 1.0 };
    let f = if segment.is_linear() { t } else { segment.blend(t) };
    let (ga, gb) = (get(a), get(b));
    Some(std::array::from_fn(|k| ga[k] + (gb[k] - ga[k]) * f))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn midpoint_and_sharpness() {
        assert_eq!(Segment::LINEAR.blend(0.3), 0.3);
        let early = Segment { midpoint: 0.25, sharpness: 0.0 };
        assert!((early.blend(0.25) - 0.5).abs() < 1e-12, "halfway at the midpoint");
        let step = Segment { midpoint: 0.5, sharpness: 1.0 };
        assert_eq!((step.blend(0.49), step.blend(0.51)), (0.0, 1.0));
        let soft = Segment { midpoint: 0.5, sharpness: 0.5 };
        assert!((soft.blend(0.5) - 0.5).abs() < 1e-9);
        assert!(soft.blend(0.1) < 0.1 && soft.blend(0.9) > 0.9, "sharper than linear");
        for t in [0.0, 0.2, 0.7, 1.0] {
            let v = soft.blend(t);
            assert!((0.0..=1.0).contains(&v));
        }
    }
}
