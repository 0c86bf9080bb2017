//! A 3D ultrasound-like volume: fully developed speckle (Rayleigh envelope)
//! inside a pyramidal fan from a probe at the top, a dark fluid-filled
//! cavity with bright walls (a heart chamber), zero outside the fan.
//!
//! Speckle is the magnitude of a complex Gaussian field, the sum of many
//! random phasors; smoothing both parts with a small kernel gives it a grain
//! of about two voxels and keeps the envelope exactly Rayleigh (a linear
//! filter of Gaussians is Gaussian). Values are linear echo amplitude (no
//! log compression), clipped to 8 bits.

use super::random::normal_pair;
use super::shapes::{Shape, coverage};
use crate::volume::{Modality, Volume, VoxelData};
use glam::DVec3;
use rayon::prelude::*;

pub const BOX_MM: f64 = 96.0;

/// Geometry and echo levels, in patient mm with the volume centred on the origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UltrasoundScene {
    /// The probe face's centre; the beam points along +y (posterior, deeper).
    pub apex_mm: DVec3,
    pub lateral_half_angle_deg: f64,
    pub elevation_half_angle_deg: f64,
    pub min_depth_mm: f64,
    pub max_depth_mm: f64,
    pub cavity_centre_mm: DVec3,
    pub cavity_radii_mm: DVec3,
    pub wall_thickness_mm: f64,
    /// Mean 8-bit amplitude of tissue speckle.
    pub tissue_mean: f64,
    /// Echogenicity relative to tissue.
    pub wall_echo: f64,
    pub fluid_echo: f64,
    pub seed: u64,
}

impl Default for UltrasoundScene {
    fn default() -> Self {
        UltrasoundScene {
            apex_mm: DVec3::new(0.0, -BOX_MM / 2.0, 0.0),
            lateral_half_angle_deg: 38.0,
            elevation_half_angle_deg: 32.0,
            min_depth_mm: 4.0,
            max_depth_mm: BOX_MM - 4.0,
            cavity_centre_mm: DVec3::new(0.0, 6.0, 0.0),
            cavity_radii_mm: DVec3::new(15.0, 20.0, 13.0),
            wall_thickness_mm: 4.0,
            tissue_mean: 50.0,
            wall_echo: 2.4,
            fluid_echo: 0.08,
            seed: 0x5EC7,
        }
    }
}

impl UltrasoundScene {
    /// Whether `p` lies inside the imaged fan.
    pub fn in_fan(&self, p: DVec3) -> bool {
        let d = p - self.apex_mm;
        let depth = d.length();
        if d.y <= 0.0 || depth < self.min_depth_mm || depth > self.max_depth_mm {
            return false;
        }
        d.x.atan2(d.y).abs().to_degrees() <= self.lateral_half_angle_deg
            && d.z.atan2(d.y).abs().to_degrees() <= self.elevation_half_angle_deg
    }

    /// Echogenicity (tissue = 1) at `p`, edges smoothed over `voxel_mm`.
    pub fn echo_at(&self, p: DVec3, voxel_mm: f64) -> f64 {
        let inner = Shape::ellipsoid(self.cavity_centre_mm, self.cavity_radii_mm);
        let outer = Shape::ellipsoid(self.cavity_centre_mm, self.cavity_radii_mm + self.wall_thickness_mm);
        let in_outer = coverage(outer.distance_mm(p), voxel_mm);
        let in_inner = coverage(inner.distance_mm(p), voxel_mm);
        let wall = in_outer - in_inner;
        1.0 * (1.0 - in_outer) + self.wall_echo * wall + self.fluid_echo * in_inner
    }

    /// The scene at time point `t` of `n` of one heartbeat: the cavity's
    /// radii scaled by [`beat_scale`] (its wall as thick, the speckle the same).
    pub fn beating(&self, t: usize, n: usize) -> UltrasoundScene {
        UltrasoundScene { cavity_radii_mm: self.cavity_radii_mm * beat_scale(t, n), ..*self }
    }

    pub fn generate(&self, dims: [usize; 3]) -> Volume {
        let spacing = BOX_MM / dims.iter().copied().max().unwrap_or(1) as f64;
        let origin = -(DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 1.0) * spacing / 2.0;
        let n = dims[0] * dims[1] * dims[2];
        let (mut re, mut im): (Vec<f32>, Vec<f32>) = (0..n as u64)
            .into_par_iter()
            .map(|i| {
                let (a, b) = normal_pair(self.seed, i);
                (a as f32, b as f32)
            })
            .unzip();
        for axis in 0..3 {
            smooth(&mut re, dims, axis);
            smooth(&mut im, dims, axis);
        }
        // Each smoothing pass [1/4, 1/2, 1/4] scales the variance by 3/8.
        let sigma = (0.375f64).powi(3).sqrt();
        // Rayleigh mean is σ·√(π/2): scale so tissue averages `tissue_mean`.
        let gain = self.tissue_mean / (sigma * (std::f64::consts::PI / 2.0).sqrt());
        let values: Vec<u8> = (0..n)
            .into_par_iter()
            .map(|idx| {
                let (i, j, k) = (idx % dims[0], (idx / dims[0]) % dims[1], idx / (dims[0] * dims[1]));
                let p = origin + DVec3::new(i as f64, j as f64, k as f64) * spacing;
                if !self.in_fan(p) {
                    return 0;
                }
                let envelope = (re[idx] as f64).hypot(im[idx] as f64);
                (gain * self.echo_at(p, spacing) * envelope).round().clamp(1.0, 255.0) as u8
            })
            .collect();
        Volume::axis_aligned(dims, VoxelData::U8(values), DVec3::splat(spacing), origin)
            .expect("phantom dims and spacing are valid")
            .with_modality(Modality::Us)
    }
}

/// The beating law: time point `t` of `n` scales the cavity's radii by
/// 1 + 0.2 · sin(2π t / n) (so its volume by the cube).
pub fn beat_scale(t: usize, n: usize) -> f64 {
    1.0 + 0.2 * (std::f64::consts::TAU * t as f64 / n.max(1) as f64).sin()
}

/// [1/4, 1/2, 1/4] filter along one axis (edges clamped).
fn smooth(values: &mut [f32], dims: [usize; 3], axis: usize) {
    let stride = [1, dims[0], dims[0] * dims[1]][axis];
    let len = dims[axis];
    let src = values.to_vec();
    values.par_iter_mut().enumerate().for_each(|(idx, v)| {
        let t = (idx / stride) % len;
        let prev = if t > 0 { idx - stride } else { idx };
        let next = if t + 1 < len { idx + stride } else { idx };
        *v = 0.25 * src[prev] + 0.5 * src[idx] + 0.25 * src[next];
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tissue_speckle_is_rayleigh() {
        let scene = UltrasoundScene::default();
        let v = scene.generate([64, 64, 64]);
        // Homogeneous tissue: in the fan, outside the cavity and its wall.
        let mut samples = Vec::new();
        let w = v.world_from_index();
        for k in 0..64 {
            for j in 0..64 {
                for i in 0..64 {
                    let p = w.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                    let outer =
                        Shape::ellipsoid(scene.cavity_centre_mm, scene.cavity_radii_mm + scene.wall_thickness_mm + 3.0);
                    if scene.in_fan(p) && outer.distance_mm(p) > 0.0 {
                        samples.push(v.stored(i, j, k));
                    }
                }
            }
        }
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let sd = (samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        // Rayleigh: mean / sd = √(π/2) / √(2 − π/2) ≈ 1.913.
        assert!((mean - 50.0).abs() < 3.0, "tissue mean {mean}");
        assert!((mean / sd - 1.913).abs() < 0.1, "SNR {} over {n} voxels", mean / sd);
    }

    #[test]
    fn cavity_is_dark_wall_bright_outside_fan_zero() {
        let scene = UltrasoundScene::default();
        let v = scene.generate([48, 48, 48]);
        let at = |p: DVec3| {
            let i = v.index_from_world().transform_point3(p).round();
            v.stored(i.x as usize, i.y as usize, i.z as usize)
        };
        let mean_around = |c: DVec3| {
            let mut s = 0.0;
            for d in [-1.0, 0.0, 1.0] {
                for e in [-1.0, 0.0, 1.0] {
                    s += at(c + DVec3::new(d, 0.0, e) * 2.0);
                }
            }
            s / 9.0
        };
        let c = scene.cavity_centre_mm;
        let wall = c + DVec3::new(scene.cavity_radii_mm.x + scene.wall_thickness_mm / 2.0, 0.0, 0.0);
        assert!(mean_around(c) < 15.0, "fluid {}", mean_around(c));
        assert!(mean_around(wall) > 70.0, "wall {}", mean_around(wall));
        assert_eq!(at(DVec3::new(-45.0, -45.0, 0.0)), 0.0, "outside the fan");
    }

    #[test]
    fn same_seed_same_volume() {
        let a = UltrasoundScene::default().generate([16, 16, 16]);
        let b = UltrasoundScene::default().generate([16, 16, 16]);
        assert_eq!(a.voxels(), b.voxels());
        let c = UltrasoundScene { seed: 1, ..Default::default() }.generate([16, 16, 16]);
        assert_ne!(a.voxels(), c.voxels());
    }
}
