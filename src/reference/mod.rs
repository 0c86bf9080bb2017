//! The CPU renderer: the same discrete algorithm as the GPU passes, in the
//! same f32 arithmetic, slice by slice over the same footprint with the same
//! kernel taps (rayon over rows). It is the oracle the GPU images are tested
//! against, and the renderer on machines without a GPU adapter.
//!
//! Keep in sync with `shaders/`: each step names the WGSL function it mirrors.

mod sampler;

use crate::frame::{FramePlan, Mode};
use crate::shading::SurfaceField;
use crate::transfer::{LUT_SIZE, TransferFunction};
use crate::volume::{Volume, Voxel};
use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;
use sampler::Sampler;

/// A rendered frame in linear premultiplied RGBA, before the background.
pub struct Accumulation {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<Vec4>,
}

/// Renders `plan` of `volume` with `tf`; returns the straight-alpha RGBA8 image.
pub fn render(volume: &Volume, tf: &TransferFunction, plan: &FramePlan) -> image::RgbaImage {
    let lut = tf.bake(volume.value_range(), LUT_SIZE);
    let surface = SurfaceField::of(volume);
    let acc = crate::with_voxels!(volume.voxels(), |values| accumulate(values, &lut, &surface, plan));
    resolve(&acc, plan.params.background)
}

fn accumulate<T: Voxel>(values: &[T], lut: &[[f32; 4]], surface: &SurfaceField, plan: &FramePlan) -> Accumulation {
    let sampler = Sampler::new(values, lut, surface, plan);
    match plan.params.mode {
        Mode::Mdos | Mode::Dos => slices(&sampler, plan, true),
        Mode::Slicing | Mode::Phong => slices(&sampler, plan, false),
        Mode::Raycast => per_ray(&sampler, plan, |s, pixel| s.raycast(pixel)),
        Mode::Mip => per_ray(&sampler, plan, |s, pixel| s.mip(pixel)),
    }
}

/// Front-to-back "under" compositing of a premultiplied sample (the GPU's
/// blend state: src × (1 − dst.a) + dst).
#[inline]
pub fn under(dst: Vec4, src: Vec4) -> Vec4 {
    dst + src * (1.0 - dst.w)
}

/// Slice by slice over the footprint; with `occlusion`, the opacity buffer
/// is blurred and carried (eq. 13, 14). Mirrors `slice.wgsl`.
fn slices<T: Voxel>(s: &Sampler<T>, plan: &FramePlan, occlusion: bool) -> Accumulation {
    let (w, h) = (plan.view.width as usize, plan.view.height as usize);
    let rect = plan.footprint;
    let mut rgba = vec![Vec4::ZERO; w * h];
    let mut occ = vec![0f32; w * h];
    let mut next = vec![0f32; w * h];
    for i in 0..plan.slice_count {
        let taps = &plan.kernel(i).taps;
        let rows = rgba.par_chunks_mut(w).zip(next.par_chunks_mut(w)).enumerate();
        rows.skip(rect.y0 as usize).take(rect.height() as usize).for_each(|(y, (rgba_row, next_row))| {
            for x in rect.x0 as usize..rect.x1 as usize {
                let pixel = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let blurred = if occlusion { blur(&occ, w, h, x, y, taps) } else { 0.0 };
                let (colour, alpha) = s.slice_sample(pixel, i);
                if occlusion {
                    next_row[x] = blurred + alpha; // eq. 14
                }
                let lambda = crate::shading::visibility(blurred); // eq. 13
                rgba_row[x] = under(rgba_row[x], (colour * lambda * alpha).extend(alpha));
            }
        });
        if occlusion {
            std::mem::swap(&mut occ, &mut next);
        }
    }
    Accumulation { width: w as u32, height: h as u32, rgba }
}

/// G_ε ∗ O at pixel (x, y): taps outside the viewport read 0. Mirrors `blur_occlusion`.
fn blur(occ: &[f32], w: usize, h: usize, x: usize, y: usize, taps: &[crate::shading::Tap]) -> f32 {
    let mut sum = 0.0f32;
    for t in taps {
        let (tx, ty) = (x as i32 + t.dx, y as i32 + t.dy);
        if tx >= 0 && ty >= 0 && (tx as usize) < w && (ty as usize) < h {
            sum += t.weight * occ[ty as usize * w + tx as usize];
        }
    }
    sum
}

/// One independent computation per footprint pixel (ray casting, MIP).
fn per_ray<T: Voxel>(s: &Sampler<T>, plan: &FramePlan, f: impl Fn(&Sampler<T>, Vec2) -> Vec4 + Sync) -> Accumulation {
    let (w, h) = (plan.view.width as usize, plan.view.height as usize);
    let rect = plan.footprint;
    let mut rgba = vec![Vec4::ZERO; w * h];
    rgba.par_chunks_mut(w).enumerate().skip(rect.y0 as usize).take(rect.height() as usize).for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate().take(rect.x1 as usize).skip(rect.x0 as usize) {
            *out = f(s, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
        }
    });
    Accumulation { width: w as u32, height: h as u32, rgba }
}

/// Over the background, to straight-alpha RGBA8. Mirrors `resolve.wgsl`.
pub fn resolve(acc: &Accumulation, background: [f32; 4]) -> image::RgbaImage {
    let bg = Vec4::from_array(background);
    let bg_premultiplied = (bg.truncate() * bg.w).extend(bg.w);
    let mut img = image::RgbaImage::new(acc.width, acc.height);
    for (px, c) in img.pixels_mut().zip(&acc.rgba) {
        let out = under(*c, bg_premultiplied);
        let straight = if out.w > 0.0 { out.truncate() / out.w } else { Vec3::ZERO };
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        *px = image::Rgba([q(straight.x), q(straight.y), q(straight.z), q(out.w)]);
    }
    img
}
