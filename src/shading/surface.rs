//! Where a volume looks like a surface: the field that weights gradient
//! specular, so surfaces shine while homogeneous regions and speckle stay matte.
//!
//! The central difference the shaders take for normals sees ultrasound
//! speckle nearly as steep as a wall (on the speckle phantom a ±2-voxel
//! difference gave speckle a mean highlight of 7 grey levels, with the ramp
//! below in its own units). Averaging first separates them: the field is the gradient
//! magnitude of the volume's 2×2×2 block means, differenced over ±1 block
//! (±2 voxels), so each difference compares means of 8 voxels and speckle's
//! spread shrinks by √8 while a wall's step stays whole.
//!
//! Values are in units of a full-range step as that difference sees it
//! (the volume's contrast range / 4 voxels of the finest spacing),
//! quantised to 8 bits: the
//! GPU holds it as an `R8Unorm` texture of an eighth of the voxels and both
//! renderers interpolate the same bytes.

use crate::volume::{Trilinear, Volume};
use glam::Vec3;
use rayon::prelude::*;

/// The specular weight rises from 0 to 1 between these field values
/// (fractions of a full-range step). Measured on the 64³ speckle phantom:
/// tissue speckle has median 0.14, 90th percentile 0.19, 99th 0.24; its
/// cavity wall's outer edge median 0.34 (10th percentile 0.24). A bone or
/// skin edge of 1000 HU in the pancreas CT's −1000…1365 HU is 0.42.
pub const SPECULAR_RAMP: [f32; 2] = [0.2, 0.4];

#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceField {
    /// Blocks per axis: ⌈dims / 2⌉.
    pub dims: [usize; 3],
    /// Strength per block, x fastest; 255 is a full-range step or more.
    pub strength: Vec<u8>,
}

impl SurfaceField {
    pub fn of(volume: &Volume) -> SurfaceField {
        let d = volume.dims();
        let dims = d.map(|n| n.div_ceil(2));
        let means = block_means(volume, dims);
        let linear = volume.world_from_index().matrix3;
        // Gradients transform by the inverse transpose of the index → world map.
        let normal_from_index = linear.inverse().transpose();
        let full_step = contrast_range(volume) / (4.0 * volume.spacing_mm().min_element());
        let scale = if full_step > 0.0 { 1.0 / full_step } else { 0.0 };
        let [nx, ny, nz] = dims;
        let at = |i: usize, j: usize, k: usize| means[i + nx * (j + ny * k)] as f64;
        let mut strength = vec![0u8; nx * ny * nz];
        strength.par_chunks_mut(nx * ny).enumerate().for_each(|(k, plane)| {
            for j in 0..ny {
                for i in 0..nx {
                    // ±1 block is ±2 voxels; clamped at the edges like a texture.
                    let diff = |n: usize, c: usize, f: &dyn Fn(usize) -> f64| {
                        (f((c + 1).min(n - 1)) - f(c.saturating_sub(1))) / 4.0
                    };
                    let g = glam::DVec3::new(
                        diff(nx, i, &|x| at(x, j, k)),
                        diff(ny, j, &|y| at(i, y, k)),
                        diff(nz, k, &|z| at(i, j, z)),
                    );
                    let s = ((normal_from_index * g).length() * scale).clamp(0.0, 1.0);
                    plane[i + nx * j] = (s * 255.0).round() as u8;
                }
            }
        });
        SurfaceField { dims, strength }
    }

    pub fn bytes(&self) -> usize {
        self.strength.len()
    }

    #[cfg(test)]
    fn load(&self, i: usize, j: usize, k: usize) -> f32 {
        self.strength[i + self.dims[0] * (j + self.dims[1] * k)] as f32 / 255.0
    }

    /// `surface_strength` of `volume.wgsl`: trilinear between block centres
    /// (block b's centre is voxel index 2b + 0.5), clamped at the edges.
    pub fn sample(&self, idx: Vec3) -> f32 {
        Trilinear::new(&self.strength, self.dims).stored(idx * 0.5 - Vec3::splat(0.25)) / 255.0
    }
}

/// A CT's contrast range, HU: from air (−1000) to dense bone. The range
/// of the pancreas CT the ramp was measured on (−1000…1365 HU).
const CT_CONTRAST_HU: f64 = 2365.0;

/// The share of voxels at either end of the value range that
/// [`contrast_range`] leaves out where it takes percentiles.
const CONTRAST_TAIL: f64 = 1e-4;

/// What a surface's step is measured against: for CT a fixed range in HU;
/// for 8-bit voxels (ultrasound's echo amplitudes) the type's full scale;
/// otherwise the width of the values from their 0.01th to their 99.99th
/// percentile. Not the min–max range, so that a few outliers (a metal
/// implant's voxels, a padding value) do not change which surfaces shine.
fn contrast_range(volume: &Volume) -> f64 {
    use crate::volume::{Modality, VoxelData};
    if volume.modality() == Modality::Ct {
        return CT_CONTRAST_HU;
    }
    if matches!(volume.voxels(), VoxelData::U8(_) | VoxelData::I8(_)) {
        return 255.0 * volume.rescale().slope.abs();
    }
    let h = volume.histogram(4096);
    let width = h.quantile(1.0 - CONTRAST_TAIL) - h.quantile(CONTRAST_TAIL);
    if width > 0.0 { width } else { volume.value_range().width() }
}

/// Mean physical value of each 2×2×2 block (blocks at an odd edge hold
/// fewer voxels); f32, as the field is quantised to 8 bits anyway, so the
/// temporary is half a voxel's worth of bytes per block.
fn block_means(volume: &Volume, dims: [usize; 3]) -> Vec<f32> {
    let d = volume.dims();
    let [nx, ny, _] = dims;
    let mut means = vec![0.0; dims.iter().product()];
    means.par_chunks_mut(nx * ny).enumerate().for_each(|(bk, plane)| {
        for bj in 0..ny {
            for bi in 0..nx {
                let (mut sum, mut n) = (0.0, 0u32);
                for k in 2 * bk..(2 * bk + 2).min(d[2]) {
                    for j in 2 * bj..(2 * bj + 2).min(d[1]) {
                        for i in 2 * bi..(2 * bi + 2).min(d[0]) {
                            sum += volume.value(i, j, k);
                            n += 1;
                        }
                    }
                }
                plane[bi + nx * bj] = (sum / n as f64) as f32;
            }
        }
    });
    means
}

/// WGSL's smoothstep of the field over [`SPECULAR_RAMP`].
pub fn specular_weight(strength: f32) -> f32 {
    let [lo, hi] = SPECULAR_RAMP;
    let t = ((strength - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::VoxelData;
    use glam::DVec3;

    fn volume(dims: [usize; 3], spacing: f64, f: impl Fn(usize, usize, usize) -> f32) -> Volume {
        let mut values = Vec::with_capacity(dims.iter().product());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    values.push(f(i, j, k));
                }
            }
        }
        Volume::new(dims, VoxelData::F32(values), glam::DAffine3::from_scale(DVec3::splat(spacing))).unwrap()
    }

    #[test]
    fn a_homogeneous_volume_has_no_surface() {
        let v = volume([9, 8, 7], 1.0, |i, _, _| if i == 0 { 100.0 } else { 0.0 });
        // Only the blocks next to the edge voxel see a gradient.
        let f = SurfaceField::of(&v);
        assert_eq!(f.dims, [5, 4, 4]);
        assert!(f.sample(Vec3::new(7.0, 4.0, 3.0)) == 0.0);
    }

    #[test]
    fn a_full_range_step_is_full_strength_and_the_spacing_cancels() {
        for spacing in [0.5, 2.0] {
            let v = volume([16, 8, 8], spacing, |i, _, _| if i < 8 { 0.0 } else { 1000.0 });
            let f = SurfaceField::of(&v);
            // Blocks 3 and 4 straddle the step: (1000 − 0) / 4 voxels = a full step.
            assert_eq!(f.strength[3], 255, "spacing {spacing}");
            assert_eq!(f.strength[4], 255);
            assert_eq!(f.strength[1], 0);
            assert!((f.sample(Vec3::new(7.5, 4.0, 4.0)) - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn a_few_outlying_voxels_change_no_surface() {
        let step = |i: usize| if i < 8 { 0.0 } else { 1000.0 };
        let plain = SurfaceField::of(&volume([32, 32, 32], 1.0, |i, _, _| step(i)));
        // One metal voxel, 30 times brighter than the bone, far from the step.
        let metal_at = |i, j, k| if (i, j, k) == (30, 30, 30) { 30000.0 } else { step(i) };
        let metal = SurfaceField::of(&volume([32, 32, 32], 1.0, metal_at));
        let at_step = |f: &SurfaceField| f.sample(Vec3::new(7.5, 4.0, 4.0));
        assert!((at_step(&plain) - at_step(&metal)).abs() < 0.02, "{} vs {}", at_step(&plain), at_step(&metal));
    }

    #[test]
    fn a_ct_step_is_measured_in_hounsfield_units() {
        let ct = |top: f32| {
            let v = volume([16, 8, 8], 1.0, move |i, _, _| if i < 8 { -1000.0 } else { top });
            SurfaceField::of(&v.with_modality(crate::volume::Modality::Ct)).sample(Vec3::new(7.5, 4.0, 4.0))
        };
        // Air to soft tissue: 1040 HU of 2365, whatever else the volume holds.
        assert!((ct(40.0) - 1040.0 / CT_CONTRAST_HU as f32).abs() < 1.0 / 255.0, "{}", ct(40.0));
    }

    #[test]
    fn an_eight_bit_step_is_measured_against_the_full_scale() {
        let values: Vec<u8> = (0..16 * 8 * 8).map(|n| if n % 16 < 8 { 0 } else { 51 }).collect();
        let v = Volume::new([16, 8, 8], VoxelData::U8(values), glam::DAffine3::IDENTITY).unwrap();
        // 51 of 255 is a fifth of a full step, whatever the volume's own range.
        assert!((SurfaceField::of(&v).sample(Vec3::new(7.5, 4.0, 4.0)) - 0.2).abs() < 1.0 / 255.0);
    }

    #[test]
    fn the_strength_is_measured_in_patient_space() {
        // A step along y of an anisotropic, rotated volume: only the physical
        // distance counts (spacing 3 mm along y, finest 1 mm).
        let affine = glam::DAffine3::from_mat3(
            glam::DMat3::from_rotation_z(0.6) * glam::DMat3::from_diagonal(DVec3::new(1.0, 3.0, 1.0)),
        );
        let values: Vec<f32> = (0..16 * 16 * 4).map(|n| if (n / 16) % 16 < 8 { 0.0 } else { 1200.0 }).collect();
        let v = Volume::new([16, 16, 4], VoxelData::F32(values), affine).unwrap();
        let f = SurfaceField::of(&v);
        let s = f.strength[3 + 8 * 3 + 64] as f64 / 255.0;
        // 1200 over 4 voxels of 3 mm = 100 /mm; full step 1200 / 4 mm = 300 /mm.
        assert!((s - 1.0 / 3.0).abs() < 1.0 / 255.0, "{s}");
    }

    #[test]
    fn uncorrelated_speckle_is_weaker_than_a_wall_of_the_same_contrast() {
        // Rayleigh-like speckle (mean 50) against a wall twice as bright.
        let mut seed = 12345u64;
        let mut rng = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut noise = Vec::new();
        for _ in 0..32 * 32 * 32 {
            let u: f64 = rng().max(1e-12);
            noise.push((50.0 / 1.2533 * (-2.0 * u.ln()).sqrt()).min(255.0) as f32);
        }
        let v = volume([32, 32, 32], 1.0, |i, j, k| noise[i + 32 * (j + 32 * k)] + if i < 16 { 0.0 } else { 120.0 });
        let f = SurfaceField::of(&v);
        let (mut speckle, mut n) = (0.0, 0);
        for k in 0..16 {
            for j in 0..16 {
                for i in 1..6 {
                    speckle += specular_weight(f.load(i, j, k));
                    n += 1;
                }
            }
        }
        let wall: f32 = (0..16).map(|j| specular_weight(f.load(7, j, 8)).min(specular_weight(f.load(8, j, 8)))).sum();
        assert!(speckle / (n as f32) < 0.05, "mean weight on speckle {}", speckle / n as f32);
        assert!(wall / 16.0 > 0.6, "mean weight on the wall {}", wall / 16.0);
    }
}
