//! Box-filter downsampling, for volumes larger than a GPU's 3D textures.

use super::{Volume, Voxel, VoxelData};
use glam::{DAffine3, DMat3, DVec3};
use rayon::prelude::*;

impl Volume {
    /// Averages blocks of `factors` voxels (partial blocks at the far edges
    /// average what they have). Voxel centres move to the blocks' centres,
    /// so the volume stays where it was in patient space.
    pub fn downsampled(&self, factors: [usize; 3]) -> Volume {
        let f = factors.map(|x| x.max(1));
        let d = self.dims();
        let (voxels, out_dims) = downsample_voxels(self.voxels(), d, f);
        let scale = DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64);
        let index_of_new = DAffine3::from_mat3_translation(DMat3::from_diagonal(scale), (scale - 1.0) / 2.0);
        let mut v = Volume::new(out_dims, voxels, self.world_from_index() * index_of_new)
            .expect("downsampled dims and geometry stay valid")
            .with_rescale(self.rescale())
            .with_unit(self.unit())
            .with_modality(self.modality())
            .with_time(self.time().clone());
        if let Some(uid) = self.series_uid() {
            v = v.with_series_uid(uid);
        }
        for w in self.warnings() {
            v.push_warning(w.clone());
        }
        v
    }
}

/// The voxels of a `dims` grid averaged in blocks of `factors` (each at
/// least 1), and the dims they make.
pub fn downsample_voxels(data: &VoxelData, dims: [usize; 3], factors: [usize; 3]) -> (VoxelData, [usize; 3]) {
    let out: [usize; 3] = std::array::from_fn(|a| dims[a].div_ceil(factors[a]));
    (crate::with_voxels!(data, |values| average(values, dims, out, factors)), out)
}

fn average<T: Voxel>(values: &[T], d: [usize; 3], out: [usize; 3], f: [usize; 3]) -> VoxelData {
    let mut result = vec![T::from_f64(0.0); out[0] * out[1] * out[2]];
    result.par_chunks_mut(out[0]).enumerate().for_each(|(row, dst)| {
        let (j, k) = (row % out[1], row / out[1]);
        for (i, o) in dst.iter_mut().enumerate() {
            let (mut sum, mut n) = (0.0, 0usize);
            for z in k * f[2]..((k + 1) * f[2]).min(d[2]) {
                for y in j * f[1]..((j + 1) * f[1]).min(d[1]) {
                    for x in i * f[0]..((i + 1) * f[0]).min(d[0]) {
                        sum += values[x + d[0] * (y + d[1] * z)].to_f64();
                        n += 1;
                    }
                }
            }
            let mean = sum / n as f64;
            *o = T::from_f64(if T::TYPE == super::VoxelType::F32 { mean } else { mean.round() });
        }
    });
    T::wrap(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halves_and_keeps_the_box_in_place() {
        let v = Volume::axis_aligned(
            [4, 2, 3],
            VoxelData::I16((0..24).collect()),
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::new(10.0, 0.0, 0.0),
        )
        .unwrap();
        let h = v.downsampled([2, 2, 2]);
        assert_eq!(h.dims(), [2, 1, 2]);
        // Block (0,0,0) holds 0, 1, 4, 5, 8, 9, 12, 13: mean 6.5 → 7 (rounded).
        assert_eq!(h.stored(0, 0, 0), 7.0);
        // The last z block has one slice (z = 2): 16, 17, 20, 21 → 18.5 → 19.
        assert_eq!(h.stored(0, 0, 1), 19.0);
        assert_eq!(h.spacing_mm(), DVec3::new(2.0, 4.0, 6.0));
        assert_eq!(h.origin_mm(), DVec3::new(10.5, 1.0, 1.5));
    }
}
