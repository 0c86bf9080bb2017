//! Value range and histogram, computed in parallel over the typed voxels.

use super::{Rescale, Voxel, VoxelData};
use crate::with_voxels;
use rayon::prelude::*;

/// A closed interval of values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueRange {
    pub min: f64,
    pub max: f64,
}

impl ValueRange {
    /// Min and max over all voxels, NaN ignored; `[0, 0]` if all are NaN.
    pub fn of(data: &VoxelData) -> ValueRange {
        with_voxels!(data, |s| range_of(s))
    }

    pub fn width(&self) -> f64 {
        self.max - self.min
    }
}

fn range_of<T: Voxel>(values: &[T]) -> ValueRange {
    let (min, max) = values
        .par_chunks(1 << 16)
        .map(|chunk| {
            chunk.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                let x = v.to_f64();
                // NaN compares false both ways and so never wins.
                (if x < lo { x } else { lo }, if x > hi { x } else { hi })
            })
        })
        .reduce(|| (f64::INFINITY, f64::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)));
    if min > max { ValueRange { min: 0.0, max: 0.0 } } else { ValueRange { min, max } }
}

/// Counts of physical values in equal-width bins over `range`.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    pub range: ValueRange,
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn of(data: &VoxelData, rescale: Rescale, range: ValueRange, bins: usize) -> Histogram {
        let bins = bins.max(1);
        let counts = with_voxels!(data, |s| count_bins(s, rescale, range, bins));
        Histogram { range, counts }
    }

    pub fn bin_width(&self) -> f64 {
        self.range.width() / self.counts.len() as f64
    }

    /// Centre of bin `i`, in physical units.
    pub fn bin_centre(&self, i: usize) -> f64 {
        self.range.min + (i as f64 + 0.5) * self.bin_width()
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The value below which a fraction `q` of the voxels lie (to a bin).
    pub fn quantile(&self, q: f64) -> f64 {
        let target = (q.clamp(0.0, 1.0) * self.total() as f64).ceil() as u64;
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= target.max(1) {
                return self.bin_centre(i);
            }
        }
        self.range.max
    }
}

fn count_bins<T: Voxel>(values: &[T], rescale: Rescale, range: ValueRange, bins: usize) -> Vec<u64> {
    let width = range.width();
    let scale = if width > 0.0 { bins as f64 / width } else { 0.0 };
    values
        .par_chunks(1 << 16)
        .fold(
            || vec![0u64; bins],
            |mut counts, chunk| {
                for v in chunk {
                    let x = rescale.apply(v.to_f64());
                    if x.is_nan() {
                        continue;
                    }
                    let bin = ((x - range.min) * scale).floor();
                    // The maximum falls on the upper edge and belongs to the last bin.
                    let bin = (bin.max(0.0) as usize).min(bins - 1);
                    counts[bin] += 1;
                }
                counts
            },
        )
        .reduce(
            || vec![0u64; bins],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_ignores_nan() {
        let d = VoxelData::F32(vec![f32::NAN, 3.0, -1.0, f32::NAN]);
        assert_eq!(ValueRange::of(&d), ValueRange { min: -1.0, max: 3.0 });
        let d = VoxelData::F32(vec![f32::NAN]);
        assert_eq!(ValueRange::of(&d), ValueRange { min: 0.0, max: 0.0 });
    }

    #[test]
    fn histogram_counts_every_voxel_in_physical_units() {
        let d = VoxelData::U8((0..=255).collect());
        let rescale = Rescale { slope: 2.0, intercept: -100.0 };
        let range = ValueRange { min: -100.0, max: 410.0 };
        let h = Histogram::of(&d, rescale, range, 51);
        assert_eq!(h.total(), 256);
        // Each bin is 10 units wide: 5 stored values each.
        assert!(h.counts.iter().all(|&c| c == 5 || c == 6));
        assert_eq!(h.counts[50], 6, "the maximum lands in the last bin");
        assert!((h.bin_centre(0) - -95.0).abs() < 1e-12);
    }

    #[test]
    fn constant_volume_has_one_full_bin() {
        let d = VoxelData::I16(vec![7; 100]);
        let h = Histogram::of(&d, Rescale::IDENTITY, ValueRange { min: 7.0, max: 7.0 }, 4);
        assert_eq!(h.counts, vec![100, 0, 0, 0]);
    }
}
