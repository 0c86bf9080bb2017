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
