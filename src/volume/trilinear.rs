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

    fn load(&self, i: usize, j: usize, k: usize) -> f32 {
        self.values[i + self.dims[0] * (j + self.dims[1] * k)].to_f64() as f32
    }

    /// `sample_texel` of `sample_exact.wgsl`: trilinear, clamped at the edges.
    pub fn stored(&self, idx: Vec3) -> f32 {
        let p = idx.clamp(Vec3::ZERO, self.max_index);
        let i0 = p.floor();
        let f = p - i0;
        let i1 = (i0 + 1.0).min(self.max_index);
        let (x0, y0, z0) = (i0.x as usize, i0.y as usize, i0.z as usize);
        let (x1, y1, z1) = (i1.x as usize, i1.y as usize, i1.z as usize);
        let c00 = mix(self.load(x0, y0, z0), self.load(x1, y0, z0), f.x);
        let c10 = mix(self.load(x0, y1, z0), self.load(x1, y1, z0), f.x);
        let c01 = mix(self.load(x0, y0, z1), self.load(x1, y0, z1), f.x);
        let c11 = mix(self.load(x0, y1, z1), self.load(x1, y1, z1), f.x);
        mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z)
    }
}
