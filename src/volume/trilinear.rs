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
