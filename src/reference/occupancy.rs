//! Empty-space skipping for the CPU renderer: the volume in bricks of
//! [`BRICK`]³ cells, each with the range of stored values any trilinear
//! sample inside it can take; classified against a transfer function, a
//! brick whose whole range maps to zero opacity holds nothing to draw.
//!
//! Exact, not an approximation: a sample in a transparent brick has
//! opacity 0 and adds nothing to the colour or the occlusion buffer, so
//! skipping it leaves the image unchanged.

use crate::frame::ValueMap;
use crate::volume::Voxel;
use glam::Vec3;
use rayon::prelude::*;

/// Cells per brick edge.
pub const BRICK: usize = 8;

/// Per brick, the least and greatest stored value of the voxels its cells
/// interpolate between (its own and the next voxel along each axis).
pub struct ValueBricks {
    bricks: [usize; 3],
    ranges: Vec<(f32, f32)>,
}

/// Which bricks can hold a visible sample under one transfer function.
pub struct Occupancy {
    bricks: [usize; 3],
    visible: Vec<bool>,
    /// The largest stored value in each brick, for MIP's leaping.
    max: Vec<f32>,
    max_index: Vec3,
}

impl ValueBricks {
    pub fn of<T: Voxel>(values: &[T], dims: [usize; 3]) -> ValueBricks {
        let bricks = dims.map(|d| d.max(1).div_ceil(BRICK));
        let load = |i: usize, j: usize, k: usize| values[i + dims[0] * (j + dims[1] * k)].to_f64() as f32;
        let ranges = (0..bricks[0] * bricks[1] * bricks[2])
            .into_par_iter()
            .map(|b| {
                let (bi, bj, bk) = (b % bricks[0], (b / bricks[0]) % bricks[1], b / (bricks[0] * bricks[1]));
                // Cells 8b…8b+7 read voxels 8b…8b+8 (the last one clamped).
                let span = |b: usize, d: usize| b * BRICK..=((b + 1) * BRICK).min(d - 1);
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for k in span(bk, dims[2]) {
                    for j in span(bj, dims[1]) {
                        for i in span(bi, dims[0]) {
                            let v = load(i, j, k);
                            lo = lo.min(v);
                            hi = hi.max(v);
                        }
                    }
                }
                (lo, hi)
            })
            .collect();
        ValueBricks { bricks, ranges }
    }

    /// Classifies every brick: visible when some lookup-table entry that a
    /// value in its range can reach (interpolation included) has opacity > 0.
    pub fn classify(&self, lut: &[[f32; 4]], map: &ValueMap, dims: [usize; 3]) -> Occupancy {
        // opaque_before[n]: how many of the first n entries have opacity > 0.
        let mut opaque_before = Vec::with_capacity(lut.len() + 1);
        opaque_before.push(0u32);
        for entry in lut {
            opaque_before.push(opaque_before.last().unwrap() + (entry[3] > 0.0) as u32);
        }
        let last = (lut.len() - 1) as f32;
        let entry = |stored: f32| ((stored * map.slope + map.intercept - map.lut_min) * map.lut_scale).clamp(0.0, last);
        let visible = self
            .ranges
            .iter()
            .map(|&(lo, hi)| {
                let (a, b) = (entry(lo), entry(hi));
                let (first, end) = (a.min(b).floor() as usize, (a.max(b).ceil() as usize + 1).min(lut.len()));
                opaque_before[end] > opaque_before[first]
            })
            .collect();
        let max = self.ranges.iter().map(|r| r.1).collect();
        Occupancy {
            bricks: self.bricks,
            visible,
            max,
            max_index: Vec3::new(dims[0] as f32 - 1.0, dims[1] as f32 - 1.0, dims[2] as f32 - 1.0),
        }
    }
}

impl Occupancy {
    /// The brick of the cell a trilinear sample at `idx` reads (clamped as
    /// `Trilinear::stored` clamps).
    #[inline]
    fn brick(&self, idx: Vec3) -> usize {
        let p = idx.clamp(Vec3::ZERO, self.max_index);
        let b = |v: f32, n: usize| ((v as usize) / BRICK).min(n - 1);
        let [nx, ny, nz] = self.bricks;
        b(p.x, nx) + nx * (b(p.y, ny) + ny * b(p.z, nz))
    }

    /// Whether a sample at `idx` can have opacity > 0.
    #[inline]
    pub fn visible(&self, idx: Vec3) -> bool {
        self.visible[self.brick(idx)]
    }

    /// An upper bound on the stored value of a sample at `idx`.
    #[inline]
    pub fn max_stored(&self, idx: Vec3) -> f32 {
        self.max[self.brick(idx)]
    }

    /// Every brick visible, no value bound: no skipping at all (the tests'
    /// unoptimised path).
    #[cfg(test)]
    pub fn everything(dims: [usize; 3]) -> Occupancy {
        let bricks = dims.map(|d| d.max(1).div_ceil(BRICK));
        let n = bricks[0] * bricks[1] * bricks[2];
        Occupancy {
            bricks,
            visible: vec![true; n],
            max: vec![f32::INFINITY; n],
            max_index: Vec3::new(dims[0] as f32 - 1.0, dims[1] as f32 - 1.0, dims[2] as f32 - 1.0),
        }
    }

    /// The share of bricks that can hold a visible sample.
    pub fn visible_share(&self) -> f64 {
        self.visible.iter().filter(|v| **v).count() as f64 / self.visible.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> ValueMap {
        ValueMap { slope: 1.0, intercept: 0.0, lut_min: 0.0, lut_scale: 1.0 }
    }

    #[test]
    fn a_brick_is_visible_when_its_range_reaches_an_opaque_entry() {
        // 16³ voxels: two bricks per axis; value 100 only at voxel (12, 3, 3).
        let dims = [16, 16, 16];
        let mut values = vec![0u8; 16 * 16 * 16];
        values[12 + 16 * (3 + 16 * 3)] = 100;
        let bricks = ValueBricks::of(&values, dims);
        let mut lut = vec![[1.0, 1.0, 1.0, 0.0]; 256];
        lut[100][3] = 0.5;
        let occ = bricks.classify(&lut, &map(), dims);
        assert!(occ.visible(Vec3::new(12.0, 3.0, 3.0)));
        assert!(!occ.visible(Vec3::new(3.0, 3.0, 3.0)), "brick 0 never reads voxel 12");
        assert!(!occ.visible(Vec3::new(12.0, 12.0, 12.0)));
        assert_eq!(occ.max_stored(Vec3::new(9.0, 1.0, 7.5)), 100.0);
        // Interpolation reaches values between entries: 99.5 reads entries 99 and 100.
        let mut lut = vec![[1.0, 1.0, 1.0, 0.0]; 256];
        lut[50][3] = 1.0;
        assert!(bricks.classify(&lut, &map(), dims).visible(Vec3::new(12.0, 3.0, 3.0)), "0…100 spans entry 50");
        assert!(!bricks.classify(&lut, &map(), dims).visible(Vec3::new(1.0, 1.0, 1.0)));
    }

    #[test]
    fn the_apron_covers_the_next_voxel() {
        // A bright voxel at x = 8 is read by the cells at x = 7 (brick 0).
        let dims = [16, 1, 1];
        let mut values = vec![0u16; 16];
        values[8] = 1000;
        let bricks = ValueBricks::of(&values, dims);
        let mut lut = vec![[0.0; 4]; 1001];
        lut[1000][3] = 1.0;
        let occ = bricks.classify(&lut, &map(), dims);
        assert!(occ.visible(Vec3::new(7.5, 0.0, 0.0)) && occ.visible(Vec3::new(8.5, 0.0, 0.0)));
    }

    #[test]
    fn a_negative_slope_swaps_the_range() {
        let dims = [8, 8, 8];
        let values = vec![10i16; 512];
        let bricks = ValueBricks::of(&values, dims);
        let mut lut = vec![[0.0; 4]; 256];
        lut[245][3] = 1.0; // physical 255 − 10
        let m = ValueMap { slope: -1.0, intercept: 255.0, lut_min: 0.0, lut_scale: 1.0 };
        assert!(bricks.classify(&lut, &m, dims).visible(Vec3::splat(3.0)));
    }
}
