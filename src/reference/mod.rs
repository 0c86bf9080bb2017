//! The CPU renderer: the same discrete algorithm as the GPU passes, in the
//! same f32 arithmetic, slice by slice over the same footprint with the same
//! kernel taps (rayon over rows). It is the oracle the GPU images are tested
//! against, and the renderer on machines without a GPU adapter.
//!
//! Keep in sync with `shaders/`: each step names the WGSL function it mirrors.
//!
//! What the GPU computes for every footprint pixel of every slice, the CPU
//! computes only where it can matter, with the same result: samples in
//! bricks the transfer function makes transparent are skipped
//! ([`occupancy`]), each row's samples are taken only where its ray is
//! inside the volume, the occlusion buffer is blurred only where it can be
//! non-zero (the region it has reached, grown by the kernel's reach each
//! slice) and never copied to move it ([`LightFrame`]), and pixels whose
//! colour is saturated take no more samples where nothing else reads them
//! and, in mdos and dos, where only the opacity buffer reads them, a new
//! one every few slices for the buffer alone ([`Sampling`]). A row's
//! samples on a slice are taken together, eight lanes at a time, and the
//! blur's passes and those batches are compiled for AVX2 too, chosen at run
//! time (`multiversion`): the same arithmetic, in vector registers.

mod occupancy;
mod sampler;

use occupancy::Occupancy;
pub use occupancy::ValueBricks;
use sampler::EARLY_TERMINATION_ALPHA;

use crate::frame::{FramePlan, LightPass, Mode, PixelRect, Traversal};
use crate::shading::{Kernel, SurfaceField};
use crate::transfer::{GRADIENT_TABLE_SIZE, LUT_SIZE, TransferFunction};
use crate::volume::{Volume, Voxel};
use glam::{UVec2, Vec2, Vec3, Vec4};
use rayon::prelude::*;
use sampler::Sampler;
use std::sync::OnceLock;

/// What the CPU renderer derives from a volume once, for every frame: the
/// value range of each brick, and (when gradient specular first asks for
/// it) the surface field.
pub struct Prepared {
    bricks: ValueBricks,
    surface: OnceLock<SurfaceField>,
}

impl Prepared {
    pub fn of(volume: &Volume) -> Prepared {
        let size = occupancy::brick_size(volume.spacing_mm().to_array());
        let bricks = crate::with_voxels!(volume.voxels(), |values| ValueBricks::of(values, volume.dims(), size));
        Prepared { bricks, surface: OnceLock::new() }
    }

    fn surface(&self, volume: &Volume) -> &SurfaceField {
        self.surface.get_or_init(|| SurfaceField::of(volume))
    }
}

/// A rendered frame in linear premultiplied RGBA, before the background.
pub struct Accumulation {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<Vec4>,
}

impl Accumulation {
    /// Two passes' colours over the same samples added: the colour of both
    /// parts of the light, the opacity of either (`resolve.wgsl` likewise).
    fn plus(mut self, other: Accumulation) -> Accumulation {
        for (a, b) in self.rgba.iter_mut().zip(&other.rgba) {
            *a = (a.truncate() + b.truncate()).extend(a.w);
        }
        self
    }

    /// The pixels of `rect` (the canvas's part shown, `FramePlan::shown`).
    pub fn cropped(self, rect: &PixelRect) -> Accumulation {
        if (rect.x0, rect.y0, rect.width(), rect.height()) == (0, 0, self.width, self.height) {
            return self;
        }
        let w = self.width as usize;
        let rgba = (rect.y0 as usize..rect.y1 as usize)
            .flat_map(|y| self.rgba[y * w + rect.x0 as usize..y * w + rect.x1 as usize].iter().copied())
            .collect();
        Accumulation { width: rect.width(), height: rect.height(), rgba }
    }
}

/// Which samples the CPU renderer takes behind a saturated pixel (one
/// whose accumulated opacity is within half an 8-bit level of 1, drawn
/// front to back), where no later sample can show.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sampling {
    /// None without occlusion; with it (mdos, dos) only what they add to
    /// the opacity buffer — hidden material still shadows what shows beside
    /// it — taken every `HIDDEN_STRIDE` slices and interpolated in between,
    /// slice by slice across edges (each slice still adds its part, so the
    /// buffer keeps its depth profile). Within mean 0.5/255 and p99.9 4/255 of
    /// [`Sampling::Every`] (`tests/hidden_samples.rs`).
    #[default]
    Skipping,
    /// Every sample of every slice, composited: the unoptimised path the
    /// skipping is measured against.
    Every,
}

/// Renders `plan` of `volume` with `tf`; returns the straight-alpha RGBA8 image.
pub fn render(volume: &Volume, tf: &TransferFunction, plan: &FramePlan) -> image::RgbaImage {
    render_prepared(volume, &Prepared::of(volume), tf, plan)
}

/// [`render`] with what was derived from the volume kept from frame to frame.
pub fn render_prepared(
    volume: &Volume,
    prepared: &Prepared,
    tf: &TransferFunction,
    plan: &FramePlan,
) -> image::RgbaImage {
    render_with(volume, prepared, tf, plan, Sampling::Skipping)
}

/// [`render_prepared`] taking the samples `sampling` says.
pub fn render_with(
    volume: &Volume,
    prepared: &Prepared,
    tf: &TransferFunction,
    plan: &FramePlan,
    sampling: Sampling,
) -> image::RgbaImage {
    let lut = tf.bake(volume.value_range(), LUT_SIZE);
    let gradient_opacity = tf.bake_gradient_opacity(GRADIENT_TABLE_SIZE);
    let occupancy = prepared.bricks.classify(&lut, &plan.value_map);
    let surface = plan.params.gradient_specular.then(|| prepared.surface(volume));
    // The frame runs on one of rayon's threads, so each slice's parallel
    // rows start from a worker that takes its share at once: from any
    // other thread every slice's rows are handed to the pool and the
    // caller sleeps until they are done, two context switches a slice
    // (the foot's frame: ≈ 1 100 → ≈ 130 switches, 8–10 % of its time).
    let acc = rayon::scope(|_| {
        crate::with_voxels!(volume.voxels(), |values| {
            accumulate(plan, sampling, |model| {
                Sampler::new(values, &lut, gradient_opacity.as_ref(), surface, &occupancy, plan, model)
            })
        })
    });
    resolve(&acc.cropped(&plan.shown), plan.params.background)
}

/// The frame's passes; `sampler` makes the sampler for a pass's
/// occlusion model (none in the modes without occlusion).
fn accumulate<'a, T: Voxel>(
    plan: &FramePlan,
    sampling: Sampling,
    sampler: impl Fn(Option<crate::shading::Occlusion>) -> Sampler<'a, T>,
) -> Accumulation {
    match plan.params.mode {
        // Each pass carries its part of the light: their colours add.
        Mode::Mdos | Mode::Dos => plan
            .passes
            .iter()
            .map(|pass| slices(&sampler(Some(plan.occlusion_model(pass))), plan, pass, true, sampling))
            .reduce(Accumulation::plus)
            .expect("a frame has a pass"),
        // A ray that stops once opaque takes exactly the samples that
        // slicing takes before its pixel saturates (the same threshold),
        // so the ray caster's image is Phong slicing's.
        Mode::Slicing | Mode::Phong | Mode::Raycast => slices(&sampler(None), plan, &plan.passes[0], false, sampling),
        Mode::Mip => mip(&sampler(None), plan),
    }
}

/// Slice by slice over the footprint in `pass`'s order; with `occlusion`,
/// the opacity buffer is blurred and carried (eq. 13, 14), and the colour
/// scaled by the pass's share of the light. Mirrors `slice.wgsl` and
/// `occlusion.wgsl`.
fn slices<T: Voxel>(
    s: &Sampler<T>,
    plan: &FramePlan,
    pass: &LightPass,
    occlusion: bool,
    sampling: Sampling,
) -> Accumulation {
    let (w, h) = (plan.canvas.width as usize, plan.canvas.height as usize);
    let rect = plan.footprint;
    let mut rgba = vec![Vec4::ZERO; w * h];
    let model = plan.occlusion_model(pass);
    let visible = Visible::of(plan, s.occupancy());
    let mut buffer = occlusion.then(|| LightFrame::new(plan, pass));
    let (traversal, share) = (pass.traversal, pass.share);
    // Pixels saturate drawn front to back only: back to front, a
    // saturated pixel's later samples lie in front of it.
    let skipping = sampling == Sampling::Skipping && traversal == Traversal::FrontToBack;
    let mut open = skipping.then(|| Open::of(s, visible.ends, w, occlusion));
    let visible = visible.rects;
    let (mut held, held_per_row) = Held::per_pixel(occlusion && skipping, w, rect.height() as usize);
    // Without occlusion nothing but what may show is sampled (with it,
    // saturated pixels still add to the buffer).
    let mut spans = Open::spans(open.as_ref().filter(|_| !occlusion), w, h);
    for step in 0..plan.slice_count {
        let i = pass.slice_of_step(step, plan.slice_count);
        // Row y's samples on this slice within `span`, its visible runs in `scratch`.
        let row_of = |scratch: &mut Scratch, y: usize, span: &std::ops::Range<u32>| {
            let row = s.row(y as u32, i);
            match visible[i as usize] {
                Some(v) if (v.y0..v.y1).contains(&(y as u32)) => {
                    let x0 = v.x0.max(span.start);
                    let v = PixelRect { x0, x1: v.x1.min(span.end).max(x0), ..v };
                    s.visible_runs(&row, s.row_span(&row, &v), &mut scratch.runs);
                }
                _ => scratch.runs.clear(),
            }
            row
        };
        let rgba_rows = rgba.par_chunks_mut(w).enumerate().skip(rect.y0 as usize).take(rect.height() as usize);
        match &mut buffer {
            None => {
                let ends = open.as_ref().map(|open| &open.ends[..]);
                let spans = spans.par_iter_mut().skip(rect.y0 as usize);
                rgba_rows.zip(spans).for_each_init(Reused::take, |Reused(scratch), ((y, rgba_row), span)| {
                    if let Some(ends) = ends {
                        *span = Open::narrowed(span.clone(), &ends[y * w..(y + 1) * w], rgba_row, step);
                    }
                    let row = row_of(scratch, y, span);
                    let row_pass =
                        Pass { occlusion: Occlusion::None, model, traversal, share, skipping, step, held: &mut [] };
                    row_pass.row(s, &row, scratch, rgba_row);
                });
            }
            Some(buffer) => {
                let update = buffer.step(pass.kernel(step));
                let origin = buffer.origin;
                let LightFrame { values, next, rows, width, .. } = buffer;
                // In place, the samples add to `values`; a blur writes `next` from
                // `values` or from its row pass.
                let (stored, blur) = match &update {
                    Step::InPlace { .. } => (values, None),
                    Step::Blurred { taps, blurred, from_rows, window } => {
                        let source: &[f32] = if *from_rows { rows } else { values };
                        (next, Some((source, Blur { taps, width: *width, window: *window }, *blurred)))
                    }
                };
                let stored_rows = stored.par_chunks_mut(*width).skip(origin.y as usize + rect.y0 as usize);
                let held_rows = held.par_chunks_mut(held_per_row);
                let lit = rgba_rows
                    .zip(stored_rows)
                    .zip(held_rows)
                    .map_init(Reused::take, |Reused(scratch), (((y, rgba_row), stored_row), held)| {
                        let row = row_of(scratch, y, &(0..w as u32));
                        let occlusion = match &blur {
                            Some((source, blur, blurred)) => {
                                Occlusion::Blurred { source, blur, blurred: *blurred, origin, next_row: stored_row }
                            }
                            None => Occlusion::InPlace { row: stored_row, x0: origin.x as usize },
                        };
                        let held = if skipping { held } else { &mut [] };
                        Pass { occlusion, model, traversal, share, skipping, step, held }
                            .row(s, &row, scratch, rgba_row)
                    })
                    .reduce(Lit::default, Lit::union);
                buffer.finish(update, lit);
            }
        }
        // Nothing that can still show reads what is left: the pass is drawn.
        if open.as_mut().is_some_and(|open| !open.after(s, step, &rgba)) {
            break;
        }
    }
    Accumulation { width: w as u32, height: h as u32, rgba }
}

/// The opacity buffer, kept in the light's frame. Each slice's kernel
/// moves the buffer by whole pixels (its offset) and, every few slices,
/// blurs it; instead of moving the values, the canvas moves over them:
/// canvas pixel p of slice i is stored at p + `origin`, the offsets summed
/// so far. So a slice whose kernel only moves the buffer touches nothing
/// but its own samples' pixels. Outside the footprint the buffer is zero,
/// as the GPU's (whatever moves out of it is cleared).
struct LightFrame {
    /// Stored pixels per row and rows: the canvas and how far the origin moves.
    width: usize,
    /// The canvas's size and footprint (canvas pixels).
    canvas: UVec2,
    footprint: PixelRect,
    /// Where canvas pixel (0, 0) is stored on the current slice.
    origin: UVec2,
    /// The buffer after the previous slice.
    values: Vec<f32>,
    /// A blurring slice's buffer (swapped with `values` after it).
    next: Vec<f32>,
    /// The row pass of a separable blur (`cs_blur_rows`).
    rows: Vec<f32>,
    /// Where `values` may be non-zero, stored pixels. Whatever `next`
    /// still holds lies within it or outside the footprint.
    reached: Option<PixelRect>,
}

/// How one slice updates the opacity buffer.
enum Step {
    /// The kernel only moves the buffer: each sample adds to it where it
    /// is (`previous`: the previous slice's footprint, stored pixels).
    InPlace { previous: PixelRect },
    /// Blurred by `taps` (relative to the kernel's offset, stored pixels)
    /// from `values` or, after a row pass, from `rows`, reading 0 outside
    /// `window` (the previous slice's footprint), into `next`.
    Blurred { taps: Vec<crate::shading::Tap>, blurred: Option<PixelRect>, from_rows: bool, window: PixelRect },
}

impl LightFrame {
    fn new(plan: &FramePlan, pass: &LightPass) -> LightFrame {
        let (mut at, mut lo, mut hi) = (glam::IVec2::ZERO, glam::IVec2::ZERO, glam::IVec2::ZERO);
        for step in 0..plan.slice_count {
            at += pass.kernel(step).offset;
            (lo, hi) = (lo.min(at), hi.max(at));
        }
        let span = (hi - lo).as_uvec2();
        let (width, height) = ((plan.canvas.width + span.x) as usize, (plan.canvas.height + span.y) as usize);
        LightFrame {
            width,
            canvas: UVec2::new(plan.canvas.width, plan.canvas.height),
            footprint: plan.footprint,
            origin: (-lo).as_uvec2(),
            values: filled(0.0, width * height),
            next: filled(0.0, width * height),
            rows: filled(0.0, width * height),
            reached: None,
        }
    }

    /// The footprint on the current slice, stored pixels.
    fn window(&self) -> PixelRect {
        self.footprint.offset(self.origin)
    }

    /// Moves the canvas by `kernel`'s offset, clears what leaves the
    /// footprint, and prepares the blur (with its row pass) when the kernel
    /// has one.
    fn step(&mut self, kernel: &Kernel) -> Step {
        let previous = self.window();
        self.origin = (self.origin.as_ivec2() + kernel.offset).as_uvec2();
        let window = self.window();
        // `values` is read over the previous footprint: cleared after the slice.
        clear_outside(&mut self.next, self.width, &previous, &window);
        if kernel.only_moves() {
            return Step::InPlace { previous };
        }
        let taps: Vec<_> = kernel
            .taps
            .iter()
            .map(|t| crate::shading::Tap { dx: t.dx - kernel.offset.x, dy: t.dy - kernel.offset.y, ..*t })
            .collect();
        let blurred = self.reached.map(|r| r.grown(kernel.reach_px()).intersection(&window));
        let from_rows = !kernel.row_taps.is_empty();
        if let (Some(b), true) = (blurred, from_rows) {
            // Every pixel the column taps read from the row pass.
            let column_reach = taps.iter().map(|t| t.dx.unsigned_abs().max(t.dy.unsigned_abs())).max();
            let read = b.grown(column_reach.unwrap_or(0)).intersection(&previous);
            let xs = read.x0 as usize..read.x1 as usize;
            // The canvas's centre where the previous slice stored it.
            let centre = self.canvas.as_vec2() * 0.5 + (self.origin.as_ivec2() - kernel.offset).as_vec2();
            let (values, width) = (&self.values, self.width);
            self.rows
                .par_chunks_mut(width)
                .enumerate()
                .skip(read.y0 as usize)
                .take(read.height() as usize)
                .for_each(|(y, out)| blur_rows(values, width, y, kernel, centre, xs.clone(), out));
        }
        Step::Blurred { taps, blurred, from_rows, window: previous }
    }

    /// After the slice: clears what left the footprint and notes where the
    /// buffer may now be non-zero.
    fn finish(&mut self, step: Step, lit: Lit) {
        let window = self.window();
        let before = match step {
            Step::InPlace { previous } => {
                clear_outside(&mut self.values, self.width, &previous, &window);
                self.reached
            }
            Step::Blurred { blurred, window: previous, .. } => {
                clear_outside(&mut self.values, self.width, &previous, &window);
                std::mem::swap(&mut self.values, &mut self.next);
                blurred
            }
        };
        let lit = lit.rect().map(|r| r.offset(self.origin));
        self.reached = [before.map(|r| r.intersection(&window)), lit]
            .into_iter()
            .flatten()
            .filter(|r| !r.is_empty())
            .reduce(|a, b| a.union(&b));
    }
}

/// `n` copies of `value`, written by both threads: a frame's buffers of a
/// few MiB are fresh memory each frame, and on this machine's virtual
/// memory each page's first touch costs a microsecond or more (the foot's
/// opacity buffers and held samples: 2.5 ms of its frame on one thread).
fn filled<T: Clone + Send>(value: T, n: usize) -> Vec<T> {
    let mut v = Vec::new();
    v.par_extend(rayon::iter::repeat_n(value, n));
    v
}

/// Zeroes the pixels of `from` that are not in `to` (two rectangles of
/// the same size) in the `width`-wide `buffer`.
fn clear_outside(buffer: &mut [f32], width: usize, from: &PixelRect, to: &PixelRect) {
    for y in from.y0 as usize..from.y1 as usize {
        let row = &mut buffer[y * width..(y + 1) * width];
        let (x0, x1) = (from.x0 as usize, from.x1 as usize);
        if !(to.y0 as usize..to.y1 as usize).contains(&y) {
            row[x0..x1].fill(0.0);
            continue;
        }
        row[x0..(to.x0 as usize).clamp(x0, x1)].fill(0.0);
        row[(to.x1 as usize).clamp(x0, x1)..x1].fill(0.0);
    }
}

/// Where a frame's samples may lie in a visible brick: each visible
/// brick's box projected to the screen over the slices its depth range
/// crosses. Rows and slices outside take no sample at all.
struct Visible {
    /// Per slice, the pixels (`None`: none).
    rects: Vec<Option<PixelRect>>,
    /// Per canvas pixel, the end of the slices where it may (0: none).
    ends: Vec<u32>,
}

impl Visible {
    fn of(plan: &FramePlan, occupancy: &Occupancy<'_>) -> Visible {
        let mut rects: Vec<Option<PixelRect>> = vec![None; plan.slice_count as usize];
        let w = plan.canvas.width as usize;
        let mut ends = vec![0; w * plan.canvas.height as usize];
        let view_from_index = plan.index_from_view.inverse();
        let full = plan.footprint;
        for (lo, hi) in occupancy.visible_boxes() {
            let corners = (0..8).map(|c| {
                let pick = |bit: u32, a: f32, b: f32| if c & bit == 0 { a } else { b };
                let idx = Vec3::new(pick(1, lo.x, hi.x), pick(2, lo.y, hi.y), pick(4, lo.z, hi.z));
                view_from_index.transform_point3(idx).as_dvec3()
            });
            let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut p0, mut p1) = (glam::DVec2::splat(f64::INFINITY), glam::DVec2::splat(f64::NEG_INFINITY));
            let mut behind_eye = false;
            for v in corners {
                near = near.min(-v.z);
                far = far.max(-v.z);
                behind_eye |= plan.perspective() && -v.z <= 1e-6;
                let p = plan.canvas.pixel_of(v);
                p0 = p0.min(p);
                p1 = p1.max(p);
            }
            let rect = if behind_eye {
                full
            } else {
                let clamp = |v: f64, hi: u32| v.clamp(0.0, hi as f64) as u32;
                PixelRect {
                    x0: clamp(p0.x - 2.0, full.x1),
                    y0: clamp(p0.y - 2.0, full.y1),
                    x1: clamp(p1.x + 3.0, full.x1),
                    y1: clamp(p1.y + 3.0, full.y1),
                }
                .intersection(&full)
            };
            if rect.is_empty() {
                continue;
            }
            let (first, step) = (plan.first_depth_mm as f64, plan.slice_spacing_mm as f64);
            let i0 = ((near - first) / step - 1.0).ceil().max(0.0) as usize;
            let i1 = (((far - first) / step + 1.0).floor().max(-1.0) + 1.0) as usize;
            let (i0, i1) = (i0.min(plan.slice_count as usize), i1.min(plan.slice_count as usize));
            if i0 >= i1 {
                continue;
            }
            for r in &mut rects[i0..i1] {
                *r = Some(r.map_or(rect, |r| r.union(&rect)));
            }
            for y in rect.y0 as usize..rect.y1 as usize {
                for end in &mut ends[y * w + rect.x0 as usize..y * w + rect.x1 as usize] {
                    *end = (*end).max(i1 as u32);
                }
            }
        }
        Visible { rects, ends }
    }
}

/// The pixels that may still show a sample, drawn front to back with
/// skipping: those not saturated with a sample ahead on their ray that may
/// show (by its brick; once few pixels are left, by its cell).
/// Once none is left, no later sample shows and nothing that shows reads
/// the opacity buffer: the pass is drawn (the image is the one that drawing
/// every slice gives, to the bit). A pixel once closed stays closed
/// (saturation and the slices only go on), so each is dropped once.
/// (Telling the last pixels their last sample with opacity, sampled along
/// their rays between slices, ended the head's pass 90 slices sooner but
/// cost the gecko's frame half as much again: measured and dropped.)
struct Open {
    /// The pixels not yet found closed, canvas indices.
    pixels: Vec<u32>,
    /// Per canvas pixel, the end of the slices whose samples may show along
    /// its ray: where its visible bricks end, then where its cells do.
    ends: Vec<u32>,
    /// Canvas pixels per row.
    width: usize,
    /// Once no more pixels than this are open (checked every
    /// [`REFINE_EVERY`] slices), their ends are found to the cells of their
    /// rays ([`Sampler::shown_end`]); 0 once done. The rays around an
    /// object's outline pass visible bricks but miss what shows in them;
    /// by then they are most of what keeps the pass open, and few.
    refine_at: usize,
}

/// Slices between counts of the open pixels, until their ends are refined.
const REFINE_EVERY: u32 = 8;

/// The share of the pixels first open at which the rest are refined: the
/// head's pass is then mostly its outline's rays (a few thousand); the
/// gecko's, whose pixels stay open to its last slices, never refines.
const REFINE_SHARE: usize = 8;

impl Open {
    /// Every pixel with a visible brick somewhere: where the boxes'
    /// projection reaches (`Visible::ends`, canvas rows of `width`), its
    /// own ray, walked, says where the bricks end (the two bounds' nearer).
    /// Only passes that can end early walk them; those `refining` find the
    /// last open pixels' ends to their cells too: passes with occlusion,
    /// where each slice costs the buffer's work over the whole footprint
    /// however few pixels are open (a plain pass's last slices cost those
    /// pixels' samples, less than walking their rays again).
    fn of<T: Voxel>(s: &Sampler<T>, mut ends: Vec<u32>, width: usize, refining: bool) -> Open {
        ends.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
            for (x, end) in row.iter_mut().enumerate().filter(|(_, end)| **end > 0) {
                *end = (*end).min(s.visible_end(x as u32, y as u32));
            }
        });
        let pixels: Vec<u32> = (0..ends.len() as u32).filter(|&p| ends[p as usize] > 0).collect();
        let refine_at = if refining { pixels.len() / REFINE_SHARE } else { 0 };
        Open { pixels, ends, width, refine_at }
    }

    /// Per canvas row (`width` × `height`), the pixels between its first
    /// and last with a visible brick ahead (`open`; all without).
    fn spans(open: Option<&Open>, width: usize, height: usize) -> Vec<std::ops::Range<u32>> {
        match open {
            Some(open) => {
                open.ends.chunks(width).map(|ends| narrowed(0..width as u32, |x| ends[x as usize] > 0)).collect()
            }
            None => vec![0..width as u32; height],
        }
    }

    /// A row's `span` without the pixels at its ends that can show nothing
    /// on `step` (the row's `ends` and colours).
    fn narrowed(span: std::ops::Range<u32>, ends: &[u32], rgba: &[Vec4], step: u32) -> std::ops::Range<u32> {
        narrowed(span, |x| ends[x as usize] > step && rgba[x as usize].w < SATURATED)
    }

    /// Whether pixel `p` may show a sample after `step`.
    fn may_show(&self, p: u32, step: u32, rgba: &[Vec4]) -> bool {
        self.ends[p as usize] > step + 1 && rgba[p as usize].w < SATURATED
    }

    /// Whether a pixel may show a sample after `step`: drops closed ones
    /// until it finds one that may.
    fn after<T: Voxel>(&mut self, s: &Sampler<T>, step: u32, rgba: &[Vec4]) -> bool {
        if self.refine_at > 0 && step.is_multiple_of(REFINE_EVERY) {
            // Counted on every 16th candidate first: the gecko's 100 000
            // stay open, and counting them all was 3 % of its frame.
            let sampled = self.pixels.iter().step_by(16).filter(|&&p| self.may_show(p, step, rgba)).count();
            if sampled * 16 <= self.refine_at * 2 {
                let mut pixels = std::mem::take(&mut self.pixels);
                pixels.retain(|&p| self.may_show(p, step, rgba));
                if pixels.len() <= self.refine_at {
                    self.refine(s, &pixels);
                }
                self.pixels = pixels;
            }
        }
        while let Some(&p) = self.pixels.last() {
            if self.may_show(p, step, rgba) {
                return true;
            }
            self.pixels.pop();
        }
        false
    }

    /// `pixels`' ends found to the cells of their rays.
    fn refine<T: Voxel>(&mut self, s: &Sampler<T>, pixels: &[u32]) {
        let groups = occupancy::Groups::of(s.occupancy());
        let w = self.width as u32;
        let ends: Vec<u32> = pixels.par_iter().map(|&p| s.shown_end(p % w, p / w, &groups)).collect();
        for (&p, end) in pixels.iter().zip(ends) {
            let kept = &mut self.ends[p as usize];
            *kept = (*kept).min(end);
        }
        self.refine_at = 0;
    }
}

/// A worker's buffers, reused from row to row.
#[derive(Default)]
struct Scratch {
    /// The row's visible runs.
    runs: Vec<std::ops::Range<u32>>,
    taken: Taken,
}

thread_local! {
    /// Each thread's [`Scratch`], kept from slice to slice: a fresh one
    /// for each job of each slice's rows cost their allocations (a slice
    /// is split into several jobs, a frame has hundreds of slices; 3 % of
    /// the foot's frame went to malloc and free).
    static SCRATCH: std::cell::RefCell<Scratch> = Default::default();
}

/// The thread's [`Scratch`] while a job holds it, handed back when the job ends.
struct Reused(Scratch);

impl Reused {
    fn take() -> Reused {
        Reused(SCRATCH.take())
    }
}

impl Drop for Reused {
    fn drop(&mut self) {
        SCRATCH.set(std::mem::take(&mut self.0));
    }
}

/// The samples a row takes on a slice ([`Pass::take`]).
#[derive(Default)]
struct Taken {
    /// The runs' pixels whose samples show, and their samples.
    shown: Vec<u32>,
    samples: Vec<sampler::Sample>,
    /// The runs' saturated pixels that take a new sample for the buffer
    /// (`HIDDEN_STRIDE` − 1 slices ahead; on this slice after a gap,
    /// [`Due`]), and what each adds to it.
    hidden: [Vec<u32>; 2],
    owns: [Vec<f32>; 2],
    /// What each pixel of the runs' extent adds to the buffer (`own[0]`
    /// is the first run's first pixel).
    own: Vec<f32>,
}

/// What one row of a slice's pass does with the opacity buffer.
enum Occlusion<'a> {
    /// Modes without occlusion.
    None,
    /// The kernel only moves the buffer: the samples read and add to the
    /// stored row in place (canvas pixel x at `x0 + x`).
    InPlace { row: &'a mut [f32], x0: usize },
    /// The buffer is blurred from `source` where it can be non-zero
    /// (`blurred`, stored pixels) into `next_row`, the row's stored row.
    Blurred {
        source: &'a [f32],
        blur: &'a Blur<'a>,
        blurred: Option<PixelRect>,
        origin: UVec2,
        next_row: &'a mut [f32],
    },
}

/// One row of a slice's pass.
struct Pass<'a> {
    occlusion: Occlusion<'a>,
    model: crate::shading::Occlusion,
    traversal: Traversal,
    /// The light pass's share of the light (`LightPass::share`).
    share: f32,
    /// Whether samples behind saturated pixels are skipped ([`Sampling`]).
    skipping: bool,
    /// The pass's step (the slice's place in its traversal).
    step: u32,
    /// The row's pixels' last contributions to the buffer (with occlusion
    /// and skipping; else empty).
    held: &'a mut [Held],
}

impl Pass<'_> {
    /// Samples `row`'s visible runs, composites them and, with occlusion,
    /// writes the buffer's row: blurred + α wherever either can be
    /// non-zero. Returns the pixels that got opacity.
    fn row<T: Voxel>(
        mut self,
        s: &Sampler<T>,
        row: &sampler::Row,
        scratch: &mut Scratch,
        rgba_row: &mut [Vec4],
    ) -> Lit {
        let Scratch { runs, taken } = scratch;
        // The lit pixels' extent along the row, from the hidden ones on.
        let (mut lo, mut hi) = self.take(s, row, runs, taken, rgba_row);
        let Pass { occlusion, model, traversal, share, .. } = self;
        let y = row.y();
        let with_occlusion = !matches!(occlusion, Occlusion::None);
        let hull_start = runs.first().map_or(0, |r| r.start);
        let Taken { shown, samples, own, .. } = taken;
        // Composites the shown samples, each behind `blurred(x)` (eq. 13).
        let mut composite = |blurred: &dyn Fn(u32) -> f32| {
            for (&x, sample) in shown.iter().zip(samples.iter()) {
                if sample.alpha <= 0.0 {
                    continue;
                }
                let lambda = if with_occlusion { model.visibility(blurred(x), sample.own) } else { 1.0 };
                let c = &mut rgba_row[x as usize];
                *c = traversal.composite(*c, (sample.colour * lambda * sample.alpha * share).extend(sample.alpha));
                (lo, hi) = (lo.min(x), hi.max(x + 1));
            }
        };
        match occlusion {
            Occlusion::None => composite(&|_| 0.0),
            Occlusion::InPlace { row: stored, x0 } => {
                composite(&|x| stored[x0 + x as usize]);
                // eq. 14 (pixels between the runs add 0).
                let hull = &mut stored[x0 + hull_start as usize..][..own.len()];
                for (at, o) in hull.iter_mut().zip(own.iter()) {
                    *at += o;
                }
            }
            Occlusion::Blurred { source, blur, blurred, origin, next_row } => {
                let (ox, stored_y) = (origin.x as usize, y + origin.y);
                let blurred_xs = match blurred {
                    Some(r) if (r.y0..r.y1).contains(&stored_y) => r.x0 - origin.x..r.x1 - origin.x,
                    _ => 0..0,
                };
                if blurred_xs.is_empty() {
                    // No occlusion reaches this row: the visible runs are all there is.
                    composite(&|_| 0.0);
                    for r in runs.iter() {
                        let (from, to) = ((r.start - hull_start) as usize, (r.end - hull_start) as usize);
                        next_row[ox + r.start as usize..ox + r.end as usize].copy_from_slice(&own[from..to]); // eq. 14 with G∗O = 0
                    }
                    return Lit::row(lo..hi, y);
                }
                // eq. 14: blurred + own wherever either may be non-zero
                // (0 + own and blurred + 0 are exact); the blur sums
                // straight into the row, composited before own is added.
                let xs = runs.iter().fold(blurred_xs.clone(), |all, r| union(&all, r));
                let next = &mut next_row[ox + xs.start as usize..ox + xs.end as usize];
                next.fill(0.0);
                let stored_xs = blurred_xs.start as usize + ox..blurred_xs.end as usize + ox;
                let in_next = (blurred_xs.start - xs.start) as usize..(blurred_xs.end - xs.start) as usize;
                blur.row(source, stored_y as usize, stored_xs, &mut next[in_next]);
                let blurred_at = |x: u32| if blurred_xs.contains(&x) { next[(x - xs.start) as usize] } else { 0.0 };
                composite(&blurred_at);
                if !own.is_empty() {
                    for (at, o) in next[(hull_start - xs.start) as usize..].iter_mut().zip(own.iter()) {
                        *at += o;
                    }
                }
            }
        }
        Lit::row(lo..hi, y)
    }
}

impl Pass<'_> {
    /// Takes the samples of `row` on the pass's step into `taken`: each
    /// pixel of the visible `runs` that shows (all but the saturated ones
    /// when skipping) into `shown` and `samples`; saturated ones add to the
    /// buffer what they held, a new sample where due (`hidden`, `owns`;
    /// [`Held`]). Fills `own` (with occlusion); returns the first and the end of the
    /// pixels that add something when saturated ones are held (else
    /// `(u32::MAX, 0)`, none).
    fn take<T: Voxel>(
        &mut self,
        s: &Sampler<T>,
        row: &sampler::Row,
        runs: &[std::ops::Range<u32>],
        taken: &mut Taken,
        rgba_row: &[Vec4],
    ) -> (u32, u32) {
        let Taken { shown, samples, hidden, owns, own } = taken;
        let (skipping, step, held) = (self.skipping, self.step, &mut *self.held);
        // Nothing shows a saturated pixel's later samples: without
        // occlusion they are not taken; with it only what they add to the
        // buffer, a new one every `HIDDEN_STRIDE` slices and the slices
        // between interpolated.
        let hull_start = runs.first().map_or(0, |r| r.start);
        own.clear();
        shown.clear();
        let [ahead, restarted] = hidden;
        ahead.clear();
        restarted.clear();
        let shows = |x: u32| !(skipping && rgba_row[x as usize].w >= SATURATED);
        if matches!(self.occlusion, Occlusion::None) {
            // Nothing reads what the samples add to a buffer.
            for r in runs {
                shown.extend(r.clone().filter(|&x| shows(x)));
            }
            s.row_samples(row, shown, samples);
            return (u32::MAX, 0);
        }
        own.resize((runs.last().map_or(0, |r| r.end) - hull_start) as usize, 0.0);
        for r in runs {
            for x in r.clone() {
                if shows(x) {
                    shown.push(x);
                } else if let Some(last) = held.get_mut(x as usize) {
                    match last.on(step) {
                        Hidden::Adds(o) => own[(x - hull_start) as usize] = o,
                        Hidden::SampleAhead => ahead.push(x),
                        Hidden::SampleNow => restarted.push(x),
                    }
                }
            }
        }
        s.row_samples(row, shown, samples);
        let [ahead_owns, restarted_owns] = owns;
        s.row_owns(row, ahead, (HIDDEN_STRIDE - 1) as f32, ahead_owns);
        for (&x, &o) in ahead.iter().zip(ahead_owns.iter()) {
            let last = &mut held[x as usize];
            if last.ahead_taken(o, step) {
                own[(x - hull_start) as usize] = last.at(step);
            } else {
                restarted.push(x);
            }
        }
        s.row_owns(row, restarted, 0.0, restarted_owns);
        for (&x, &o) in restarted.iter().zip(restarted_owns.iter()) {
            held[x as usize].sampled(o, step);
            own[(x - hull_start) as usize] = o;
        }
        for (&x, sample) in shown.iter().zip(samples.iter()) {
            if let Some(last) = held.get_mut(x as usize) {
                *last = Held::exact(sample.own, step);
            }
            if sample.alpha > 0.0 {
                own[(x - hull_start) as usize] = sample.own;
            }
        }
        if held.is_empty() {
            return (u32::MAX, 0);
        }
        let adds = |o: &f32| *o > 0.0;
        match (own.iter().position(adds), own.iter().rposition(adds)) {
            (Some(first), Some(last)) => (hull_start + first as u32, hull_start + last as u32 + 1),
            _ => (u32::MAX, 0),
        }
    }
}

/// A pixel whose accumulated opacity is this close to 1 shows no later
/// sample: they add at most half an 8-bit level. The ray caster's
/// threshold, so that its rays and the slices take the same samples.
const SATURATED: f32 = EARLY_TERMINATION_ALPHA;

/// Behind a saturated pixel a new sample is taken every this many slices
/// (`Sampling::Skipping`), and the slices between take the linear
/// interpolation of the two around them. Measured against every sample
/// (BENCHMARKS.md, `tests/hidden_samples.rs`). Holding one sample for the
/// slices instead (the sample halfway, as before) met the bound at 2 but
/// not at 4: it put the hidden ends of opaque objects up to 2 slices off,
/// which showed as contact shadows 10 levels off where they meet what
/// lies below.
const HIDDEN_STRIDE: u32 = 8;

/// The largest change in a hidden pixel's contribution to the buffer over
/// `HIDDEN_STRIDE` slices that is interpolated; a larger one (an edge)
/// is sampled slice by slice.
const HIDDEN_JUMP: f32 = 0.02;

/// What a pixel adds to the opacity buffer behind its saturated colour:
/// its samples on steps `from` and `to`, the steps between interpolated
/// (`from == to`: one sample, that step's).
#[derive(Clone, Copy)]
struct Held {
    from: u32,
    to: u32,
    own_from: f32,
    /// The change per step from `own_from` (0 for one sample).
    per_step: f32,
    /// A sample taken ahead across an edge, not yet interpolated to.
    ahead: Option<Ahead>,
}

/// What a pixel adds to the buffer on a later `step`.
#[derive(Clone, Copy)]
struct Ahead {
    step: u32,
    own: f32,
}

/// Whether a pixel behind its saturated colour takes a new sample on a step.
enum Due {
    /// No: its samples span the step.
    No,
    /// Yes, `HIDDEN_STRIDE` − 1 steps ahead: the last one was the step before.
    Ahead,
    /// Yes, on the step itself: the pixel took no sample on the steps
    /// before (outside the visible bricks), so there is none to start from.
    Restart,
}

/// What a pixel behind its saturated colour does on a step ([`Held::on`]).
enum Hidden {
    /// Adds this to the buffer, without a sample.
    Adds(f32),
    /// Takes a sample `HIDDEN_STRIDE` − 1 steps ahead ([`Held::ahead_taken`]).
    SampleAhead,
    /// Takes the step's own sample ([`Held::sampled`]).
    SampleNow,
}

impl Held {
    /// Per pixel of `rows` rows of `width` where `per_pixel` (a pass with
    /// occlusion, skipping), else a placeholder per row: its last sample's
    /// contribution to the buffer and the step it was taken at; and the
    /// entries per row.
    fn per_pixel(per_pixel: bool, width: usize, rows: usize) -> (Vec<Held>, usize) {
        let per_row = if per_pixel { width } else { 1 };
        (filled(Held::default(), per_row * rows), per_row)
    }

    /// What the pixel does on `step`. Its samples span the step: it adds
    /// their interpolation. The step after its last: it samples ahead,
    /// unless it holds a sample taken ahead across an edge, which it
    /// interpolates to once what lies before no longer jumps (or adds on
    /// its step); till then each step takes its own. After a gap it
    /// samples the step.
    fn on(&mut self, step: u32) -> Hidden {
        match (self.due(step), self.ahead) {
            (Due::No, _) => Hidden::Adds(self.at(step)),
            (Due::Ahead, Some(a)) if a.step == step => {
                *self = Held::exact(a.own, step);
                Hidden::Adds(a.own)
            }
            (Due::Ahead, Some(a)) if (a.own - self.last()).abs() <= HIDDEN_JUMP => {
                *self = self.then(a.own, a.step);
                Hidden::Adds(self.at(step))
            }
            (Due::Ahead, Some(_)) | (Due::Restart, _) => Hidden::SampleNow,
            (Due::Ahead, None) => Hidden::SampleAhead,
        }
    }

    /// The sample `own` taken on `step` for `HIDDEN_STRIDE` − 1 steps
    /// ahead: interpolated to, or, where it jumps from the last (an edge,
    /// which the interpolation would smear over the stride), kept for later
    /// and false: the step takes its own sample.
    fn ahead_taken(&mut self, own: f32, step: u32) -> bool {
        let to = step + HIDDEN_STRIDE - 1;
        if (own - self.last()).abs() > HIDDEN_JUMP {
            self.ahead = Some(Ahead { step: to, own });
            return false;
        }
        *self = self.then(own, to);
        true
    }

    /// The step's own sample `own` (a sample held ahead is kept).
    fn sampled(&mut self, own: f32, step: u32) {
        let ahead = self.ahead.filter(|a| a.step > step);
        *self = Held { ahead, ..Held::exact(own, step) };
    }

    /// The sample of a step.
    fn exact(own: f32, step: u32) -> Held {
        Held { from: step, to: step, own_from: own, per_step: 0.0, ahead: None }
    }

    fn due(&self, step: u32) -> Due {
        match step.wrapping_sub(self.to) {
            0 => Due::No,
            d if d > u32::MAX / 2 => Due::No,
            1 => Due::Ahead,
            _ => Due::Restart,
        }
    }

    /// What it adds on step `to`.
    fn last(&self) -> f32 {
        self.at(self.to)
    }

    /// From the last sample to a new one, `own` on step `to`.
    fn then(self, own: f32, to: u32) -> Held {
        let own_from = self.last();
        Held { from: self.to, to, own_from, per_step: (own - own_from) / to.wrapping_sub(self.to) as f32, ahead: None }
    }

    /// What it adds on `step` (between `from` and `to`).
    fn at(&self, step: u32) -> f32 {
        self.own_from + self.per_step * step.wrapping_sub(self.from) as f32
    }
}

impl Default for Held {
    /// No sample yet: a pixel is shown before it saturates.
    fn default() -> Self {
        Held::exact(0.0, u32::MAX)
    }
}

/// `span` without the pixels at either end that `may_show` says cannot.
fn narrowed(mut span: std::ops::Range<u32>, may_show: impl Fn(u32) -> bool) -> std::ops::Range<u32> {
    while span.start < span.end && !may_show(span.start) {
        span.start += 1;
    }
    while span.end > span.start && !may_show(span.end - 1) {
        span.end -= 1;
    }
    span
}

/// The smallest range holding both (contiguous, so it may hold more).
fn union(a: &std::ops::Range<u32>, b: &std::ops::Range<u32>) -> std::ops::Range<u32> {
    match (a.is_empty(), b.is_empty()) {
        (true, _) => b.clone(),
        (_, true) => a.clone(),
        _ => a.start.min(b.start)..a.end.max(b.end),
    }
}

/// The bounding rectangle of the pixels a slice gave opacity.
#[derive(Clone, Copy, Default)]
struct Lit(Option<PixelRect>);

impl Lit {
    /// Pixels `xs` of row `y` (none when `xs` is empty).
    fn row(xs: std::ops::Range<u32>, y: u32) -> Lit {
        Lit((!xs.is_empty()).then_some(PixelRect { x0: xs.start, y0: y, x1: xs.end, y1: y + 1 }))
    }

    fn union(self, other: Lit) -> Lit {
        match (self.0, other.0) {
            (Some(a), Some(b)) => Lit(Some(a.union(&b))),
            (a, b) => Lit(a.or(b)),
        }
    }

    fn rect(self) -> Option<PixelRect> {
        self.0
    }
}

/// The row pass of a separable blur (`cs_blur_rows`) for pixels `xs` of
/// row `y` of the `w`-wide buffer `occ`: the kernel's row taps along the
/// row, read magnified about `centre` (the canvas's, in the buffer's
/// pixels) where `kernel.magnify` is not 1 (bilinear, reads outside the
/// buffer giving 0).
fn blur_rows(
    occ: &[f32],
    w: usize,
    y: usize,
    kernel: &Kernel,
    centre: Vec2,
    xs: std::ops::Range<usize>,
    out: &mut [f32],
) {
    if kernel.magnify == 1.0 {
        return blur_row(&occ[y * w..(y + 1) * w], &kernel.row_taps, xs, out);
    }
    let (wi, hi) = (w as i64, (occ.len() / w) as i64);
    let at = |x: i64, y: i64| if x >= 0 && y >= 0 && x < wi && y < hi { occ[(y * wi + x) as usize] } else { 0.0 };
    let m = kernel.magnify;
    let qy = centre.y + (y as f32 + 0.5 - centre.y) * m - 0.5;
    let (y0, fy) = (qy.floor() as i64, qy - qy.floor());
    let half = (kernel.row_taps.len() / 2) as i64;
    for x in xs {
        let qx = centre.x + (x as f32 + 0.5 - centre.x) * m - 0.5;
        let (x0, fx) = (qx.floor() as i64, qx - qx.floor());
        let mut sum = 0.0f32;
        for (j, weight) in kernel.row_taps.iter().enumerate() {
            let tx = x0 + j as i64 - half;
            let top = at(tx, y0) * (1.0 - fx) + at(tx + 1, y0) * fx;
            let bottom = at(tx, y0 + 1) * (1.0 - fx) + at(tx + 1, y0 + 1) * fx;
            sum += weight * (top * (1.0 - fy) + bottom * fy);
        }
        out[x] = sum;
    }
}

/// The row pass of a separable blur for pixels `xs` of one buffer row:
/// `taps` over offsets −n..=n, reads outside the row giving 0. Tap by tap
/// over the row, as [`Blur::row`]. Mirrors `cs_blur_rows`.
/// Compiled for the CPU's widest vectors too.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn blur_row(row: &[f32], taps: &[f32], xs: std::ops::Range<usize>, out: &mut [f32]) {
    let (w, half) = (row.len(), taps.len() / 2);
    // The pixels all of whose taps land inside the row, `BLOCK` at once
    // with their sums in registers (the same terms in the same order).
    let inner_start = xs.start.max(half).min(xs.end);
    let inner = inner_start..xs.end.min(w.saturating_sub(half)).max(inner_start);
    let blocks = inner.len() / BLOCK;
    for b in 0..blocks {
        let x = inner.start + b * BLOCK;
        let mut sum = [0.0f32; BLOCK];
        for (j, weight) in taps.iter().enumerate() {
            let source: &[f32; BLOCK] = row[x + j - half..][..BLOCK].try_into().expect("a block");
            for (s, o) in sum.iter_mut().zip(source) {
                *s += weight * *o;
            }
        }
        out[x..x + BLOCK].copy_from_slice(&sum);
    }
    let blocked = inner.start..inner.start + blocks * BLOCK;
    blur_row_tap_by_tap(row, taps, xs.start..blocked.start, out);
    blur_row_tap_by_tap(row, taps, blocked.end..xs.end, out);
}

/// [`blur_row`] for pixels `xs`, tap by tap over the row.
#[inline(always)]
fn blur_row_tap_by_tap(row: &[f32], taps: &[f32], xs: std::ops::Range<usize>, out: &mut [f32]) {
    if xs.is_empty() {
        return;
    }
    let (w, half) = (row.len() as i64, (taps.len() / 2) as i64);
    out[xs.clone()].fill(0.0);
    for (j, weight) in taps.iter().enumerate() {
        let dx = j as i64 - half;
        let (lo, hi) = ((xs.start as i64).max(-dx), (xs.end as i64).min(w - dx));
        if lo >= hi {
            continue;
        }
        let source = &row[(lo + dx) as usize..(hi + dx) as usize];
        for (sum, o) in out[lo as usize..hi as usize].iter_mut().zip(source) {
            *sum += weight * *o;
        }
    }
}

/// One slice's kernel over the `width`-wide opacity buffer, which reads 0
/// outside `window`.
struct Blur<'a> {
    taps: &'a [crate::shading::Tap],
    width: usize,
    window: PixelRect,
}

impl Blur<'_> {
    /// G_ε ∗ O for pixels `xs` of row `y` into `out` (`out[i]` is pixel
    /// `xs.start + i`), taps outside the window reading 0 (`blur_occlusion`).
    /// A few taps at a time over the whole row: each pixel's sum takes the
    /// same terms in the same order as one pixel at a time, and the inner
    /// loop over contiguous pixels vectorises. (Summing blocks of pixels
    /// over every tap in registers, as the row pass does, took more
    /// instructions here: the sheared column taps land on a different row
    /// each; eight taps a pass took more than four.)
    fn row(&self, occ: &[f32], y: usize, xs: std::ops::Range<usize>, out: &mut [f32]) {
        out.fill(0.0);
        blur_taps(self, occ, y, xs, out);
    }
}

/// [`Blur::row`]'s sums (into `out`, zeroed), compiled for the CPU's widest
/// vectors too. `FUSED` taps at a time: where all of them land inside the
/// window, one pass over the pixels adds them in order (the sum's memory
/// is read and written once for them); elsewhere each adds its part.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn blur_taps(blur: &Blur, occ: &[f32], y: usize, xs: std::ops::Range<usize>, out: &mut [f32]) {
    let (w, r) = (blur.width as i64, &blur.window);
    let mut group: [TapSpan; FUSED] = Default::default();
    let mut grouped = 0;
    for t in blur.taps {
        let (dx, ty) = (t.dx as i64, y as i64 + t.dy as i64);
        let (lo, hi) = ((xs.start as i64).max(r.x0 as i64 - dx), (xs.end as i64).min(r.x1 as i64 - dx));
        if ty < r.y0 as i64 || ty >= r.y1 as i64 || lo >= hi {
            continue;
        }
        let target = (lo - xs.start as i64) as usize..(hi - xs.start as i64) as usize;
        group[grouped] = TapSpan { weight: t.weight, target, source: (ty * w + lo + dx) as usize };
        grouped += 1;
        if grouped == FUSED {
            add_fused(&group, occ, out);
            grouped = 0;
        }
    }
    for span in &group[..grouped] {
        span.add(occ, out, span.target.clone());
    }
}

/// One column tap on a row: its weight, the pixels (of the row's sums)
/// whose tap lands inside the window, and where the first of them reads.
#[derive(Clone, Default)]
struct TapSpan {
    weight: f32,
    target: std::ops::Range<usize>,
    source: usize,
}

impl TapSpan {
    /// Adds the tap to the sums of the pixels `part` of its target.
    #[inline(always)]
    fn add(&self, occ: &[f32], out: &mut [f32], part: std::ops::Range<usize>) {
        let from = self.source + (part.start - self.target.start);
        for (sum, o) in out[part.clone()].iter_mut().zip(&occ[from..from + part.len()]) {
            *sum += self.weight * *o;
        }
    }
}

/// `FUSED` taps added in order: where all land inside the window in one
/// pass over the pixels, elsewhere each its part.
#[inline(always)]
fn add_fused(group: &[TapSpan; FUSED], occ: &[f32], out: &mut [f32]) {
    let common = group.iter().fold(0..out.len(), |c, t| c.start.max(t.target.start)..c.end.min(t.target.end));
    if common.is_empty() {
        for span in group {
            span.add(occ, out, span.target.clone());
        }
        return;
    }
    for span in group {
        span.add(occ, out, span.target.start..common.start);
        span.add(occ, out, common.end..span.target.end);
    }
    let n = common.len();
    let at = |k: usize| &occ[group[k].source + (common.start - group[k].target.start)..][..n];
    let (o0, o1, o2, o3) = (at(0), at(1), at(2), at(3));
    let [w0, w1, w2, w3] = [0, 1, 2, 3].map(|k| group[k].weight);
    let sums = &mut out[common][..n];
    for i in 0..n {
        sums[i] = sums[i] + w0 * o0[i] + w1 * o1[i] + w2 * o2[i] + w3 * o3[i];
    }
}

/// Column taps [`blur_taps`] adds in one pass.
const FUSED: usize = 4;

/// Pixels the row pass sums at once, in registers: two AVX registers of f32.
const BLOCK: usize = 16;

/// Maximum intensity projection, one ray per pixel (`fs_mip`): the
/// largest physical value along it, classified at the end. The ray walks
/// from brick to brick and samples only the bricks whose largest value can
/// beat its maximum so far (space leaping; for a positive slope, where
/// physical values rise with stored ones) — the same maximum as every sample.
fn mip<T: Voxel>(s: &Sampler<T>, plan: &FramePlan) -> Accumulation {
    let (w, h) = (plan.canvas.width as usize, plan.canvas.height as usize);
    let rect = plan.footprint;
    let mut rgba = vec![Vec4::ZERO; w * h];
    let m = &plan.value_map;
    let ceiling = s.occupancy().max_value() * m.slope + m.intercept;
    rgba.par_chunks_mut(w).enumerate().skip(rect.y0 as usize).take(rect.height() as usize).for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate().take(rect.x1 as usize).skip(rect.x0 as usize) {
            let best = s.ray_maximum(x as u32, y as u32, ceiling);
            *out = if best == f32::NEG_INFINITY { Vec4::ZERO } else { s.mip_colour(best) };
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
        // The background lies behind everything: "under" the colour.
        let out = Traversal::FrontToBack.composite(*c, bg_premultiplied);
        let straight = if out.w > 0.0 { out.truncate() / out.w } else { Vec3::ZERO };
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        *px = image::Rgba([q(straight.x), q(straight.y), q(straight.z), q(out.w)]);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::FrameParams;
    use crate::geometry::{Camera, ClipPlane, Projection};
    use crate::phantom::PhantomKind;

    /// One independent computation per footprint pixel (the tests' MIP by ray).
    fn per_ray<T: Voxel>(
        s: &Sampler<T>,
        plan: &FramePlan,
        f: impl Fn(&Sampler<T>, Vec2) -> Vec4 + Sync,
    ) -> Accumulation {
        let (w, h) = (plan.canvas.width as usize, plan.canvas.height as usize);
        let rect = plan.footprint;
        let mut rgba = vec![Vec4::ZERO; w * h];
        rgba.par_chunks_mut(w).enumerate().skip(rect.y0 as usize).take(rect.height() as usize).for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate().take(rect.x1 as usize).skip(rect.x0 as usize) {
                *out = f(s, Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            }
        });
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

    /// A hidden pixel's samples: due the step after its last, ahead; after
    /// a gap, on the step; the steps between two samples interpolated.
    #[test]
    fn hidden_samples_are_due_once_a_stride_and_interpolated_between() {
        let shown = Held::exact(0.3, 5);
        assert!(matches!(shown.due(5), Due::No));
        assert!(matches!(shown.due(6), Due::Ahead));
        assert!(matches!(shown.due(9), Due::Restart));
        let held = shown.then(1.0, 6 + HIDDEN_STRIDE - 1);
        assert_eq!(held.at(5), 0.3);
        assert!((held.last() - 1.0).abs() < 1e-6);
        let halfway = 5 + (held.to - 5) / 2;
        let expected = 0.3 + 0.7 * (halfway - 5) as f32 / (held.to - 5) as f32;
        assert!((held.at(halfway) - expected).abs() < 1e-6);
        for step in 6..=held.to {
            assert!(matches!(held.due(step), Due::No), "step {step}");
        }
        assert!(matches!(held.due(held.to + 1), Due::Ahead));
    }

    /// Behind a saturated pixel along a ray whose contribution rises
    /// linearly and jumps at an edge: every step adds what its own sample
    /// would (the pieces are linear), the edge's steps take one sample each
    /// (the one taken ahead across it is kept, not taken again), and away
    /// from it one sample a stride.
    #[test]
    fn across_an_edge_each_step_takes_one_sample_and_the_one_ahead_is_kept() {
        let edge = 40;
        let truth = |step: u32| 0.002 * step as f32 + if step >= edge { 0.5 } else { 0.0 };
        let (first, end) = (10, 100);
        let mut held = Held::exact(truth(first - 1), first - 1);
        let mut samples = Vec::new();
        for step in first..end {
            let adds = match held.on(step) {
                Hidden::Adds(o) => o,
                Hidden::SampleAhead => {
                    samples.push(step + HIDDEN_STRIDE - 1);
                    if held.ahead_taken(truth(step + HIDDEN_STRIDE - 1), step) {
                        held.at(step)
                    } else {
                        samples.push(step);
                        held.sampled(truth(step), step);
                        truth(step)
                    }
                }
                Hidden::SampleNow => {
                    samples.push(step);
                    held.sampled(truth(step), step);
                    truth(step)
                }
            };
            assert!((adds - truth(step)).abs() < 1e-5, "step {step}: {adds} for {}", truth(step));
        }
        let near_edge = |s: &&u32| (edge - HIDDEN_STRIDE..=edge).contains(*s);
        let at_edge: Vec<u32> = samples.iter().filter(near_edge).copied().collect();
        let mut unique = at_edge.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), at_edge.len(), "a step sampled twice: {samples:?}");
        assert!(at_edge.len() <= HIDDEN_STRIDE as usize + 1, "{samples:?}");
        let away = samples.iter().filter(|s| !near_edge(s)).count();
        let strides = (end - first) as usize / (HIDDEN_STRIDE - 1) as usize;
        assert!(away <= strides + 2, "{away} samples away from the edge: {samples:?}");
    }

    #[test]
    fn a_row_of_blur_is_the_per_pixel_blur_to_the_bit() {
        use crate::shading::Tap;
        let (w, h) = (23, 9);
        let occ: Vec<f32> = (0..w * h).map(|n| ((n * 7919) % 101) as f32 / 37.0).collect();
        let taps = [
            Tap { dx: 0, dy: 0, weight: 0.31 },
            Tap { dx: -3, dy: 1, weight: 0.27 },
            Tap { dx: 4, dy: -2, weight: 0.22 },
            Tap { dx: 1, dy: 5, weight: 0.2 },
        ];
        let window = PixelRect { x0: 0, y0: 0, x1: w as u32, y1: h as u32 };
        let b = Blur { taps: &taps, width: w, window };
        for y in 0..h {
            for xs in [0..w, 2..19, 20..23, 5..5] {
                let mut out = vec![f32::NAN; xs.len()];
                b.row(&occ, y, xs.clone(), &mut out);
                for (i, x) in xs.enumerate() {
                    assert_eq!(out[i].to_bits(), blur(&occ, w, h, x, y, &taps).to_bits(), "({x}, {y})");
                }
            }
        }
    }

    /// The algorithm as the GPU runs it: every footprint pixel of every
    /// slice sampled and blurred, no brick skipped, no pixel saturated (ray
    /// casting as slices composited without early termination).
    fn unoptimised(volume: &Volume, tf: &TransferFunction, plan: &FramePlan) -> Vec<Vec4> {
        let lut = tf.bake(volume.value_range(), LUT_SIZE);
        let unbounded = ValueBricks::unbounded(volume.dims());
        let occupancy = unbounded.classify(&lut, &plan.value_map);
        let surface = SurfaceField::of(volume);
        crate::with_voxels!(volume.voxels(), |values| {
            let gradient_opacity = tf.bake_gradient_opacity(GRADIENT_TABLE_SIZE);
            let occlusion = plan.params.mode.occlusion();
            let sampler = |pass: &LightPass| {
                let model = occlusion.then(|| plan.occlusion_model(pass));
                Sampler::new(values, &lut, gradient_opacity.as_ref(), Some(&surface), &occupancy, plan, model)
            };
            if plan.params.mode == Mode::Mip {
                // Without leaping: no value bound.
                return per_ray(&sampler(&plan.passes[0]), plan, |s, pixel| s.mip(pixel)).rgba;
            }
            let (w, h) = (plan.canvas.width as usize, plan.canvas.height as usize);
            let rect = plan.footprint;
            let mut total: Option<Accumulation> = None;
            for pass in &plan.passes {
                let s = sampler(pass);
                let (mut rgba, mut occ, mut next) = (vec![Vec4::ZERO; w * h], vec![0f32; w * h], vec![0f32; w * h]);
                let mut rows_blurred = vec![0f32; w * h];
                let model = plan.occlusion_model(pass);
                for step in 0..plan.slice_count {
                    let (i, kernel) = (pass.slice_of_step(step, plan.slice_count), pass.kernel(step));
                    if !kernel.row_taps.is_empty() {
                        for y in rect.y0 as usize..rect.y1 as usize {
                            let xs = rect.x0 as usize..rect.x1 as usize;
                            let centre = Vec2::new(w as f32, h as f32) * 0.5;
                            blur_rows(&occ, w, y, kernel, centre, xs, &mut rows_blurred[y * w..(y + 1) * w]);
                        }
                    }
                    let source = if kernel.row_taps.is_empty() { &occ } else { &rows_blurred };
                    for y in rect.y0 as usize..rect.y1 as usize {
                        for x in rect.x0 as usize..rect.x1 as usize {
                            let blurred = if occlusion { blur(source, w, h, x, y, &kernel.taps) } else { 0.0 };
                            let (colour, alpha) = s.slice_sample(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), i);
                            let own = if occlusion && alpha > 0.0 { model.own_occlusion(alpha) } else { 0.0 };
                            next[y * w + x] = blurred + own;
                            let lambda = if occlusion { model.visibility(blurred, own) } else { 1.0 };
                            let lit = (colour * lambda * alpha * pass.share).extend(alpha);
                            rgba[y * w + x] = pass.traversal.composite(rgba[y * w + x], lit);
                        }
                    }
                    std::mem::swap(&mut occ, &mut next);
                }
                let acc = Accumulation { width: w as u32, height: h as u32, rgba };
                total = Some(match total {
                    None => acc,
                    Some(t) => t.plus(acc),
                });
            }
            total.expect("a frame has a pass").rgba
        })
    }

    fn optimised(volume: &Volume, tf: &TransferFunction, plan: &FramePlan, sampling: Sampling) -> Vec<Vec4> {
        let lut = tf.bake(volume.value_range(), LUT_SIZE);
        let prepared = Prepared::of(volume);
        let occupancy = prepared.bricks.classify(&lut, &plan.value_map);
        let surface = prepared.surface(volume);
        crate::with_voxels!(volume.voxels(), |values| {
            let gradient_opacity = tf.bake_gradient_opacity(GRADIENT_TABLE_SIZE);
            accumulate(plan, sampling, |model| {
                Sampler::new(values, &lut, gradient_opacity.as_ref(), Some(surface), &occupancy, plan, model)
            })
            .rgba
        })
    }

    /// Skipping transparent bricks, rows outside the volume and the blur
    /// where the occlusion buffer is still zero changes nothing; the row's
    /// index points (start + step · x, not a transform per pixel) round
    /// differently by ~1e-4 of a level's worth. Skipping behind saturated
    /// pixels in modes without occlusion adds < 0.5/255 (with occlusion it
    /// is measured in `tests/hidden_samples.rs`).
    #[test]
    fn skipping_changes_nothing_but_saturated_pixels() {
        let v = PhantomKind::ShadowScene.generate([40, 36, 44]);
        let tf = TransferFunction::default_for(v.modality(), v.value_range());
        let perspective = Camera { projection: Projection::Perspective { fov_y_rad: 0.7 }, ..Camera::default() };
        let centre = v.world_from_index().transform_point3(glam::DVec3::new(20.0, 18.0, 22.0));
        let mut clipped = FrameParams { width: 72, height: 60, ..Default::default() };
        clipped.clipping.push(ClipPlane::new(centre, glam::DVec3::new(0.3, 1.0, 0.2)));
        for mode in Mode::ALL {
            for params in [
                FrameParams { mode, width: 80, height: 64, ..Default::default() },
                FrameParams {
                    mode,
                    width: 64,
                    height: 64,
                    camera: perspective,
                    gradient_specular: true,
                    ..Default::default()
                },
                FrameParams { mode, ..clipped },
            ] {
                let plan = FramePlan::for_volume(&v, &params);
                let a = unoptimised(&v, &tf, &plan);
                let worst =
                    |b: Vec<Vec4>| a.iter().zip(&b).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0, f32::max);
                let rounding = 0.25 / 255.0;
                let every = worst(optimised(&v, &tf, &plan, Sampling::Every));
                assert!(every <= rounding, "{mode}: differs by {every}");
                if !mode.occlusion() {
                    let skipping = worst(optimised(&v, &tf, &plan, Sampling::Skipping));
                    assert!(skipping <= rounding + 0.5 / 255.0, "{mode}, skipping: differs by {skipping}");
                }
                assert!(a.iter().filter(|p| p.w > 0.5).count() > 50, "{mode}: the test image is nearly empty");
            }
        }
    }

    /// A row's span loses the pixels at its ends that cannot show, not
    /// those between.
    #[test]
    fn a_span_narrows_to_its_first_and_last_pixel_that_may_show() {
        let shows = [false, false, true, false, true, false];
        assert_eq!(narrowed(0..6, |x| shows[x as usize]), 2..5);
        assert_eq!(narrowed(3..6, |x| shows[x as usize]), 4..5);
        assert!(narrowed(0..6, |_| false).is_empty());
    }

    /// A pixel's `visible_end` bounds its samples in visible bricks: on
    /// every slice from it on, the pixel's sample lies outside the volume
    /// or in a transparent brick (so its pass may end there). Its
    /// `shown_end` bounds its samples with opacity, and is tighter.
    #[test]
    fn no_visible_sample_lies_beyond_a_pixels_visible_end() {
        let v = PhantomKind::ShadowScene.generate([40, 36, 44]);
        let tf = TransferFunction::default_for(v.modality(), v.value_range());
        let lut = tf.bake(v.value_range(), LUT_SIZE);
        let bricks = Prepared::of(&v).bricks;
        let perspective = Camera { projection: Projection::Perspective { fov_y_rad: 0.7 }, ..Camera::default() };
        for camera in
            [Camera::default(), Camera { azimuth_rad: 0.7, elevation_rad: 0.4, ..Camera::default() }, perspective]
        {
            let plan = FramePlan::for_volume(&v, &FrameParams { width: 48, height: 40, camera, ..Default::default() });
            let occupancy = bricks.classify(&lut, &plan.value_map);
            let groups = occupancy::Groups::of(&occupancy);
            crate::with_voxels!(v.voxels(), |values| {
                let s = Sampler::new(values, &lut, None, None, &occupancy, &plan, None);
                let (mut ended, mut visible, mut tighter) = (0, 0, 0);
                for (x, y) in (0..48).flat_map(|x| (0..40).map(move |y| (x, y))) {
                    let (end, shown_end) = (s.visible_end(x, y), s.shown_end(x, y, &groups));
                    assert!(shown_end <= end, "pixel ({x}, {y}): cells end {shown_end} after bricks {end}");
                    tighter += u32::from(shown_end < end);
                    let sample = |i: u32| s.index_point_of(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), i);
                    let last_visible = (0..plan.slice_count).rev().find(|&i| {
                        let idx = sample(i);
                        s.grid_inside(idx) && occupancy.visible(idx)
                    });
                    if let Some(i) = last_visible {
                        assert!(i < end, "pixel ({x}, {y}): slice {i} is visible, end {end}");
                        visible += 1;
                        ended += u32::from(end < plan.slice_count);
                    }
                    if let Some(i) = (0..plan.slice_count).rev().find(|&i| s.sample_alpha(x, y, i) > 0.0) {
                        assert!(i < shown_end, "pixel ({x}, {y}): slice {i} has opacity, cells end {shown_end}");
                    }
                }
                // Not vacuous: visible pixels, many ending before the last
                // slice, and cells ending before bricks.
                assert!(visible > 100 && ended * 4 > visible, "{visible} visible, {ended} end early");
                assert!(tighter * 10 > visible, "{tighter} of {visible} end sooner by their cells");
            });
        }
    }

    /// A pass drawn front to back stays open exactly while a pixel not
    /// saturated may show a sample ahead (by its bricks, then, once few are
    /// left, by its cells): never before its last sample with opacity.
    #[test]
    fn a_pass_is_open_while_an_unsaturated_pixel_may_show_a_sample_ahead() {
        let v = PhantomKind::ShadowScene.generate([40, 36, 44]);
        let tf = TransferFunction::default_for(v.modality(), v.value_range());
        let lut = tf.bake(v.value_range(), LUT_SIZE);
        let bricks = Prepared::of(&v).bricks;
        let (w, h) = (48u32, 40u32);
        for camera in [Camera::default(), Camera { azimuth_rad: 0.7, elevation_rad: 0.4, ..Camera::default() }] {
            let plan = FramePlan::for_volume(&v, &FrameParams { width: w, height: h, camera, ..Default::default() });
            let occupancy = bricks.classify(&lut, &plan.value_map);
            crate::with_voxels!(v.voxels(), |values| {
                let s = Sampler::new(values, &lut, None, None, &occupancy, &plan, None);
                // The left half saturated, the right half clear.
                let rgba: Vec<Vec4> = (0..w * h).map(|p| Vec4::W * f32::from(u8::from(p % w < w / 2))).collect();
                let last = (w / 2..w)
                    .flat_map(|x| (0..h).map(move |y| (x, y)))
                    .filter_map(|(x, y)| (0..plan.slice_count).rev().find(|&i| s.sample_alpha(x, y, i) > 0.0))
                    .max()
                    .expect("the clear half shows something");
                assert!(last + 1 < plan.slice_count, "the scene reaches the last slice");
                let mut open = Open::of(&s, Visible::of(&plan, &occupancy).ends, w as usize, true);
                let beyond = |open: &Open| (0..w * h).filter(|p| p % w >= w / 2).map(|p| open.ends[p as usize]).max();
                let bricks_end = beyond(&open).unwrap_or(0);
                let mut refined = false;
                for step in 0..plan.slice_count {
                    let is_open = open.after(&s, step, &rgba);
                    refined |= open.refine_at == 0;
                    let end = beyond(&open).unwrap_or(0);
                    assert_eq!(is_open, step + 1 < end, "step {step}, the clear pixels' ends {end}");
                    assert!(is_open || step >= last, "step {step}: closed before slice {last} is drawn");
                }
                assert!(refined, "the last open pixels' ends were refined (first {bricks_end})");
            });
        }
    }
}
