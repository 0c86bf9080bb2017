//! Reformatting: the values of a volume on a slice (or through a slab) in
//! patient space. [`ReslicePlan`] puts a request in the volume's index space
//! once; the CPU path here and the GPU pass (`shaders/reslice.wgsl`) walk
//! the same plan in the same f32 arithmetic.

use super::SliceGeometry;
use crate::geometry::{Clipping, kept};
use crate::volume::{Trilinear, Volume, Voxel};
use glam::{DAffine3, DVec3, Vec3};
use rayon::prelude::*;
use std::fmt;
use std::str::FromStr;

/// How the samples across a slab's thickness combine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SlabMode {
    /// Maximum intensity.
    Mip,
    /// Minimum intensity.
    MinIp,
    /// Average.
    Mean,
}

impl SlabMode {
    pub fn name(self) -> &'static str {
        match self {
            SlabMode::Mip => "mip",
            SlabMode::MinIp => "minip",
            SlabMode::Mean => "mean",
        }
    }

    /// `reslice.wgsl`'s `size.w`.
    pub fn code(self) -> u32 {
        match self {
            SlabMode::Mip => 0,
            SlabMode::MinIp => 1,
            SlabMode::Mean => 2,
        }
    }
}

impl fmt::Display for SlabMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SlabMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "mip" => Ok(SlabMode::Mip),
            "minip" => Ok(SlabMode::MinIp),
            "mean" | "average" => Ok(SlabMode::Mean),
            _ => Err(format!("unknown slab mode {s:?}: use mip, minip or mean")),
        }
    }
}

/// A thick slice: `thickness_mm` centred on the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slab {
    pub thickness_mm: f64,
    pub mode: SlabMode,
}

/// What to reformat.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResliceRequest {
    pub geometry: SliceGeometry,
    pub slab: Option<Slab>,
    /// Clipped-away parts are still sampled, and marked so views can dim them.
    pub clipping: Clipping,
}

/// What lies under a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Coverage {
    /// Outside the volume: no value.
    Outside = 0,
    Kept = 1,
    /// Inside, but cut away by a clip plane or the crop box.
    Clipped = 2,
}

/// The slice's physical values, row-major from the top left; NaN outside.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceValues {
    pub geometry: SliceGeometry,
    pub values: Vec<f32>,
    pub coverage: Vec<Coverage>,
}

impl SliceValues {
    pub fn value_at_pixel(&self, x: u32, y: u32) -> Option<f32> {
        let i = (y * self.geometry.width + x) as usize;
        (self.coverage[i] != Coverage::Outside).then(|| self.values[i])
    }
}

/// Most samples across a slab (the thickest slab is the volume's diagonal).
pub const MAX_SLAB_SAMPLES: u32 = 1024;

/// A request in a volume's index space (f32, as the GPU sees it): sample
/// (x, y, i) of pixel (x, y) lies at `origin + x·step_x + y·step_y + i·step_t`.
#[derive(Clone, Debug, PartialEq)]
pub struct ReslicePlan {
    pub width: u32,
    pub height: u32,
    pub origin: Vec3,
    pub step_x: Vec3,
    pub step_y: Vec3,
    pub step_t: Vec3,
    pub samples: u32,
    pub mode: SlabMode,
    pub half_spaces: Vec<[f32; 4]>,
}

impl ReslicePlan {
    pub fn new(request: &ResliceRequest, world_from_index: DAffine3, min_spacing_mm: f64) -> ReslicePlan {
        let g = &request.geometry;
        let index_from_world = world_from_index.inverse();
        let to_idx = |p: DVec3| index_from_world.transform_point3(p);
        let to_idx_dir = |d: DVec3| index_from_world.transform_vector3(d);
        let (samples, mode, step_mm) = match request.slab {
            Some(s) if s.thickness_mm > 0.0 => {
                // Samples at most the finest spacing apart, both faces included.
                let n = ((s.thickness_mm / min_spacing_mm).ceil() as u32 + 1).clamp(2, MAX_SLAB_SAMPLES);
                (n, s.mode, s.thickness_mm / (n - 1) as f64)
            }
            _ => (1, SlabMode::Mean, 0.0),
        };
        let normal = g.normal();
        let first = g.patient_at(0.5, 0.5) - normal * (step_mm * (samples - 1) as f64 / 2.0);
        ReslicePlan {
            width: g.width,
            height: g.height,
            origin: to_idx(first).as_vec3(),
            step_x: to_idx_dir(g.right * g.pixel_mm).as_vec3(),
            step_y: to_idx_dir(g.down * g.pixel_mm).as_vec3(),
            step_t: to_idx_dir(normal * step_mm).as_vec3(),
            samples,
            mode,
            half_spaces: request
                .clipping
                .index_half_spaces(world_from_index)
                .iter()
                .map(|h| h.map(|v| v as f32))
                .collect(),
        }
    }

    pub fn mode_code(&self) -> u32 {
        self.mode.code()
    }

    /// Index point of pixel (x, y)'s sample `i` (`reslice.wgsl`'s `sample_point`).
    pub fn sample_point(&self, x: u32, y: u32, i: f32) -> Vec3 {
        self.origin + self.step_x * x as f32 + self.step_y * y as f32 + self.step_t * i
    }
}

/// The CPU reslice: for every pixel the slab's samples, trilinear in
/// physical units, combined; mirrors `cs_reslice`.
pub fn reslice(volume: &Volume, request: &ResliceRequest) -> SliceValues {
    let plan = ReslicePlan::new(request, volume.world_from_index(), volume.spacing_mm().min_element());
    let rescale = volume.rescale();
    let (slope, intercept) = (rescale.slope as f32, rescale.intercept as f32);
    let (w, h) = (plan.width as usize, plan.height as usize);
    let mut values = vec![f32::NAN; w * h];
    let mut coverage = vec![Coverage::Outside; w * h];
    crate::with_voxels!(volume.voxels(), |data| {
        let grid = Trilinear::new(data, volume.dims());
        values.par_chunks_mut(w).zip(coverage.par_chunks_mut(w)).enumerate().for_each(|(y, (vals, covs))| {
            for x in 0..w {
                let (v, c) = pixel(&grid, &plan, x as u32, y as u32, slope, intercept);
                vals[x] = v;
                covs[x] = c;
            }
        });
    });
    SliceValues { geometry: request.geometry, values, coverage }
}

fn pixel<T: Voxel>(
    grid: &Trilinear<T>,
    plan: &ReslicePlan,
    x: u32,
    y: u32,
    slope: f32,
    intercept: f32,
) -> (f32, Coverage) {
    let (mut acc, mut count) = (0.0f32, 0u32);
    for i in 0..plan.samples {
        let idx = plan.sample_point(x, y, i as f32);
        if !grid.inside(idx) {
            continue;
        }
        let v = grid.stored(idx) * slope + intercept;
        acc = match (count, plan.mode) {
            (0, _) => v,
            (_, SlabMode::Mip) => acc.max(v),
            (_, SlabMode::MinIp) => acc.min(v),
            (_, SlabMode::Mean) => acc + v,
        };
        count += 1;
    }
    if count == 0 {
        return (f32::NAN, Coverage::Outside);
    }
    if plan.mode == SlabMode::Mean {
        acc /= count as f32;
    }
    let centre = plan.sample_point(x, y, (plan.samples - 1) as f32 * 0.5);
    let coverage = if kept(&plan.half_spaces, centre) { Coverage::Kept } else { Coverage::Clipped };
    (acc, coverage)
}

/// The physical value at a patient point (trilinear; `None` outside the volume).
pub fn value_at(volume: &Volume, p_mm: DVec3) -> Option<f64> {
    let idx = volume.index_from_world().transform_point3(p_mm).as_vec3();
    crate::with_voxels!(volume.voxels(), |data| {
        let grid = Trilinear::new(data, volume.dims());
        grid.inside(idx).then(|| volume.rescale().apply(grid.stored(idx) as f64))
    })
}
