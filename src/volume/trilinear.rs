//! Trilinear interpolation of stored values in the same f32 arithmetic as the
//! shaders' `sample_exact.wgsl` (WGSL `mix`, clamped at the edges), shared by
//! the CPU renderer and the CPU reslice.

use super::Voxel;
use glam::Vec3;

/// WGSL's `mix`: a·(1 − t) + b·t (not a + (b − a)·t, which rounds differently).
#[inline]
pub fn mix(a: f32, b: f32, t: f32) -> f32 {
    a * (1.0 - t) + b * t
}

/// `Trilinear::stored`'s interpolation at fractions `f` in the cell whose
/// first voxel is `v(o)`: the same mixes in the same order.
#[inline(always)]
fn cell(v: &impl Fn(usize, usize, usize) -> f32, o: [usize; 3], f: Vec3) -> f32 {
    let [i, j, k] = o;
    let c00 = mix(v(i, j, k), v(i + 1, j, k), f.x);
    let c10 = mix(v(i, j + 1, k), v(i + 1, j + 1, k), f.x);
    let c01 = mix(v(i, j, k + 1), v(i + 1, j, k + 1), f.x);
    let c11 = mix(v(i, j + 1, k + 1), v(i + 1, j + 1, k + 1), f.x);
    mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z)
}

/// Stored voxel values on a grid, sampled at fractional voxel indices.
pub struct Trilinear<'a, T> {
    values: &'a [T],
    dims: [usize; 3],
    pub max_index: Vec3,
}

impl<'a, T: Voxel> Trilinear<'a, T> {
    pub fn new(values: &'a [T], dims: [usize; 3]) -> Self {
        let max_index = Vec3::new(dims[0] as f32 - 1.0, dims[1] as f32 - 1.0, dims[2] as f32 - 1.0);
        Trilinear { values, dims, max_index }
    }

    /// Within the box the voxels fill (half a voxel beyond the outer centres).
    pub fn inside(&self, idx: Vec3) -> bool {
        idx.cmpge(Vec3::splat(-0.5)).all() && idx.cmple(self.max_index + 0.5).all()
    }

    /// The least and greatest stored value of the voxels from `first` to
    /// `last` (inclusive, each axis).
    pub fn box_range(&self, first: [usize; 3], last: [usize; 3]) -> (f32, f32) {
        let [nx, ny, _] = self.dims;
        let mut range = (f32::INFINITY, f32::NEG_INFINITY);
        for z in first[2]..=last[2] {
            for y in first[1]..=last[1] {
                let row = nx * (y + ny * z);
                for v in &self.values[row + first[0]..=row + last[0]] {
                    let v = v.to_f32();
                    range = (range.0.min(v), range.1.max(v));
                }
            }
        }
        range
    }

    /// `sample_texel` of `sample_exact.wgsl`: trilinear, clamped at the edges.
    #[inline(always)]
    pub fn stored(&self, idx: Vec3) -> f32 {
        let p = idx.clamp(Vec3::ZERO, self.max_index);
        // p ≥ 0, so truncation is floor: without SSE4.1 (the x86-64
        // baseline) `floor` is a call into libm, in the hottest loop; and
        // to i32, not usize, is one instruction per axis.
        let (x0, y0, z0) = (p.x as i32 as usize, p.y as i32 as usize, p.z as i32 as usize);
        let f = p - Vec3::new(x0 as f32, y0 as f32, z0 as f32);
        let [nx, ny, nz] = self.dims;
        // The next voxel along each axis, or the same one at the last (as
        // the clamped texture coordinate reads it).
        let dx = (x0 + 1 < nx) as usize;
        let dy = if y0 + 1 < ny { nx } else { 0 };
        let dz = if z0 + 1 < nz { nx * ny } else { 0 };
        let base = x0 + nx * (y0 + ny * z0);
        // One bounds check for the cell's eight voxels, not eight.
        let cell = &self.values[base..=base + dz + dy + dx];
        let load = |offset: usize| cell.get(offset).map_or(0.0, |v| v.to_f32());
        let c00 = mix(load(0), load(dx), f.x);
        let c10 = mix(load(dy), load(dy + dx), f.x);
        let c01 = mix(load(dz), load(dz + dx), f.x);
        let c11 = mix(load(dz + dy), load(dz + dy + dx), f.x);
        mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z)
    }
}

/// ⌊p⌋ for 0 ≤ p < 2²³ (every voxel index and table position), as a float
/// and as an integer, by float and bit operations only: they vectorise,
/// where Rust's float-to-integer cast saturates lane by lane. Adding 2²³
/// leaves p's integer part, rounded, in the mantissa.
#[inline(always)]
pub fn floor_small(p: f32) -> (f32, u32) {
    const SHIFT: f32 = 8_388_608.0;
    let rounded = (p + SHIFT) - SHIFT;
    let floor = if rounded > p { rounded - 1.0 } else { rounded };
    (floor, (floor + SHIFT).to_bits() & 0x7f_ffff)
}

/// Index points of a batch of samples, one axis per array (lane l is
/// `(x[l], y[l], z[l])`): the layout the compiler turns into vector code.
pub type Lanes<const L: usize> = [[f32; L]; 3];

impl<T: Voxel> Trilinear<'_, T> {
    /// The central differences of [`Trilinear::stored`] over ±1 voxel at
    /// `idx`, ((s(p + x) − s(p − x)) / 2, …), with one floor of `idx` and
    /// the voxels the six samples share loaded once (32, where six samples
    /// one by one take 48 loads and six floors). The same mixes in the same
    /// order as each sample; only the fraction along the axis moved is
    /// `idx`'s own, where `stored` takes it from idx ± 1 (an ulp apart at
    /// most). `None` within a voxel of the faces, where the samples are
    /// clamped: there, take them one by one.
    #[inline(always)]
    pub fn central_differences(&self, idx: Vec3) -> Option<Vec3> {
        if !(idx.cmpge(Vec3::ONE).all() && idx.cmplt(self.max_index - Vec3::ONE).all()) {
            return None;
        }
        let [nx, ny, _] = self.dims;
        let (x0, y0, z0) = (idx.x as i32 as usize, idx.y as i32 as usize, idx.z as i32 as usize);
        let f = idx - Vec3::new(x0 as f32, y0 as f32, z0 as f32);
        // The block from (x0 − 1, y0 − 1, z0 − 1) to (x0 + 2, y0 + 2, z0 + 2),
        // inside by the test above; one bounds check for all of it.
        let (sy, sz) = (nx, nx * ny);
        let first = x0 - 1 + sy * (y0 - 1) + sz * (z0 - 1);
        let block = &self.values[first..=first + 3 + 3 * sy + 3 * sz];
        // rows[j][k]: the block's row (y0 + j − 1, z0 + k − 1), for the 12
        // rows the samples read (four voxels each, converted together).
        let mut rows = [[[0.0f32; 4]; 4]; 4];
        for (j, k) in [(1, 1), (2, 1), (1, 2), (2, 2), (0, 1), (3, 1), (0, 2), (3, 2), (1, 0), (2, 0), (1, 3), (2, 3)] {
            let r = &block[j * sy + k * sz..][..4];
            rows[j][k] = [r[0].to_f32(), r[1].to_f32(), r[2].to_f32(), r[3].to_f32()];
        }
        let v = |i: usize, j: usize, k: usize| rows[j][k][i];
        let d = |plus: [usize; 3], minus: [usize; 3]| (cell(&v, plus, f) - cell(&v, minus, f)) * 0.5;
        Some(Vec3::new(d([2, 1, 1], [0, 1, 1]), d([1, 2, 1], [1, 0, 1]), d([1, 1, 2], [1, 1, 0])))
    }

    /// [`Trilinear::stored`] of `L` points at once, the same arithmetic
    /// lane by lane, written step by step over the lanes so that each step
    /// vectorises (the loads stay one per voxel: there is no gather of
    /// 8- and 16-bit voxels).
    #[inline(always)]
    pub fn stored_lanes<const L: usize>(&self, idx: &Lanes<L>) -> [f32; L] {
        let [nx, ny, nz] = self.dims;
        let max = self.max_index.to_array();
        // Every offset below stays within the cell, so within the values:
        // clamping to the last keeps the compiler from a check per load.
        let last = self.values.len() - 1;
        // Axis by axis over the lanes, so that the clamp and the floor
        // vectorise (no `[0, 1, 2].map(…)`: `map` is a function of its own,
        // which the compiler inlined or not as the crate changed, and
        // outside the AVX2 version when not).
        let (mut f, mut cell) = ([[0.0f32; L]; 3], [[0u32; L]; 3]);
        for k in 0..3 {
            for l in 0..L {
                let p = idx[k][l].max(0.0).min(max[k]);
                let (floor, i) = floor_small(p);
                (f[k][l], cell[k][l]) = (p - floor, i);
            }
        }
        let (mut base, mut dx, mut dy, mut dz) = ([0usize; L], [0; L], [0; L], [0; L]);
        for l in 0..L {
            let (x0, y0, z0) = (cell[0][l] as usize, cell[1][l] as usize, cell[2][l] as usize);
            dx[l] = (x0 + 1 < nx) as usize;
            dy[l] = if y0 + 1 < ny { nx } else { 0 };
            dz[l] = if z0 + 1 < nz { nx * ny } else { 0 };
            base[l] = x0 + nx * (y0 + ny * z0);
        }
        let load = |l: usize, offset: usize| self.values[(base[l] + offset).min(last)].to_f32();
        let mut out = [0.0; L];
        for l in 0..L {
            let (dx, dy, dz) = (dx[l], dy[l], dz[l]);
            let c00 = mix(load(l, 0), load(l, dx), f[0][l]);
            let c10 = mix(load(l, dy), load(l, dy + dx), f[0][l]);
            let c01 = mix(load(l, dz), load(l, dz + dx), f[0][l]);
            let c11 = mix(load(l, dz + dy), load(l, dz + dy + dx), f[0][l]);
            out[l] = mix(mix(c00, c10, f[1][l]), mix(c01, c11, f[1][l]), f[2][l]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_small_is_the_cast() {
        for n in 0..20_000 {
            let p = n as f32 * 0.37 + (n % 7) as f32 * 1e-4;
            let (floor, i) = floor_small(p);
            assert_eq!((floor.to_bits(), i), ((p as i32 as f32).to_bits(), p as u32), "{p}");
        }
        for p in [0.0, 0.5, 0.999_999_94, 1.0, 4_095.0, 4_094.999_5, 8_388_607.0, 8_388_606.5] {
            assert_eq!(floor_small(p), (p as i32 as f32, p as u32), "{p}");
        }
    }

    /// Away from the faces the shared voxels give the six samples'
    /// differences (to float rounding: the fraction along the axis moved
    /// is the point's own); within a voxel of a face, none.
    #[test]
    fn central_differences_are_the_six_samples() {
        let dims = [7, 6, 5];
        let values: Vec<i16> = (0..210).map(|n| ((n * 7919) % 211) as i16 - 100).collect();
        let grid = Trilinear::new(&values, dims);
        let mut inside = 0;
        for n in 0..500 {
            let t = n as f32;
            let p = Vec3::new((t * 0.37) % 6.9 - 0.2, (t * 0.53) % 5.9 - 0.2, (t * 0.29) % 4.9 - 0.2);
            let six = |axis: Vec3| (grid.stored(p + axis) - grid.stored(p - axis)) * 0.5;
            let expected = Vec3::new(six(Vec3::X), six(Vec3::Y), six(Vec3::Z));
            let near_face = p.cmplt(Vec3::ONE).any() || p.cmpge(grid.max_index - Vec3::ONE).any();
            match grid.central_differences(p) {
                Some(d) => {
                    assert!(!near_face, "{p}");
                    assert!((d - expected).abs().max_element() < 1e-4, "{d} against {expected} at {p}");
                    inside += 1;
                }
                None => assert!(near_face, "{p}"),
            }
        }
        assert!(inside > 50, "{inside} points inside");
        // On a cell's corner too (integer points, fraction 0).
        let p = Vec3::new(3.0, 2.0, 2.0);
        let d = grid.central_differences(p).expect("inside");
        let x = (grid.stored(p + Vec3::X) - grid.stored(p - Vec3::X)) * 0.5;
        assert_eq!(d.x, x);
    }

    /// Lane by lane, the batch is the single sample to the bit: inside, on
    /// the last voxels (no neighbour beyond) and outside (clamped).
    #[test]
    fn a_batch_of_samples_is_each_sample() {
        let dims = [5, 4, 3];
        let values: Vec<i16> = (0..60).map(|n| ((n * 7919) % 211) as i16 - 100).collect();
        let grid = Trilinear::new(&values, dims);
        let points: Vec<Vec3> = (0..64)
            .map(|n| {
                let t = n as f32;
                Vec3::new((t * 0.37) % 5.6 - 0.3, (t * 0.53) % 4.4 - 0.2, (t * 0.29) % 3.5 - 0.25)
            })
            .chain([Vec3::new(4.0, 3.0, 2.0), Vec3::new(4.4, 3.49, 2.5), Vec3::ZERO, Vec3::splat(-0.5)])
            .collect();
        for chunk in points.chunks(8) {
            let mut lanes: Lanes<8> = [[0.0; 8]; 3];
            for (l, p) in chunk.iter().enumerate() {
                (lanes[0][l], lanes[1][l], lanes[2][l]) = (p.x, p.y, p.z);
            }
            let batch = grid.stored_lanes(&lanes);
            for (l, p) in chunk.iter().enumerate() {
                assert_eq!(batch[l].to_bits(), grid.stored(*p).to_bits(), "{p}");
            }
        }
    }
}
