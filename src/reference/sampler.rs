//! Per-sample work of the CPU reference: where a pixel's sample lies on a
//! slice, trilinear interpolation, classification, gradient shading.
//! Keep in sync with `shaders/common/*.wgsl` (names match).

use super::Occupancy;
use super::occupancy::Groups;
use crate::frame::{FramePlan, PixelRect};
use crate::shading::SurfaceField;
use crate::transfer::GradientTable;
use crate::volume::{Lanes, Trilinear, Voxel};
use glam::{Vec2, Vec3, Vec4, Vec4Swizzles};

pub struct Sampler<'a, T> {
    grid: Trilinear<'a, T>,
    lut: &'a [[f32; 4]],
    /// In orthographic views every step has the same length: the table's
    /// opacities corrected for it once per frame, instead of a `powf` per
    /// sample (interpolating corrected entries differs from correcting the
    /// interpolated opacity by < 1e-5 at the table's resolution).
    corrected: Option<Vec<[f32; 4]>>,
    /// With `corrected` and occlusion: each corrected entry's
    /// `Occlusion::own_occlusion`, interpolated as the entries are (a
    /// logarithm per entry instead of per sample; it differs from the
    /// logarithm of the interpolated opacity by < 1e-3 of a sample's depth).
    own_occlusion: Option<Vec<f32>>,
    /// What a sample adds to the opacity buffer (mdos, dos).
    occlusion: Option<crate::shading::Occlusion>,
    /// The transfer function's opacity factor by gradient magnitude.
    gradient_opacity: Option<&'a GradientTable>,
    /// Only with gradient specular.
    surface: Option<&'a SurfaceField>,
    occupancy: &'a Occupancy<'a>,
    plan: &'a FramePlan,
}

/// Ray casting stops once the accumulated opacity reaches this: later
/// samples could add at most half an 8-bit level. Same in `raycast.wgsl`;
/// the CPU's slices stop sampling a pixel there in every mode without
/// occlusion.
pub const EARLY_TERMINATION_ALPHA: f32 = 1.0 - 0.5 / 255.0;

/// How far (index units, each axis) a pixel's sample found along its ray
/// may lie from the one its row finds: the two are the same affine map,
/// evaluated in f32 in different orders (≈ 1e-4 apart in a 512³ volume).
const RAY_ROUNDING: f32 = 1.0 / 64.0;

/// A classified sample: colour before occlusion, corrected opacity, and
/// what it adds to the opacity buffer (0 in modes without occlusion).
pub struct Sample {
    pub colour: Vec3,
    pub alpha: f32,
    pub own: f32,
}

/// Samples taken together by [`Sampler::row_samples`] and
/// [`Sampler::row_owns`]: eight f32 lanes fill an AVX register.
pub const LANES: usize = 8;

/// The index points of pixels `xs` (`LANES` of them) of `row`, `deeper`
/// slices beyond it where given:
/// start + step · x (+ (deeper_start + deeper_step · x) · deeper), as
/// `Sampler::row_samples` and `row_owns` take them one by one.
#[inline(always)]
fn lane_points<const L: usize>(row: &Row, xs: &[u32], deeper: Option<f32>) -> Lanes<L> {
    let mut idx = [[0.0f32; L]; 3];
    for l in 0..L {
        let x = xs[l] as f32;
        let mut p = row.start + row.step * x;
        if let Some(d) = deeper {
            p += (row.deeper_start + row.deeper_step * x) * d;
        }
        (idx[0][l], idx[1][l], idx[2][l]) = (p.x, p.y, p.z);
    }
    idx
}

/// [`Sampler::row_samples`] `LANES` pixels at a time, the table's entries
/// holding the step's opacity (the light on a gradient, where the mode has
/// it, pixel by pixel after). Compiled for the CPU's widest vectors too.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn classified_lanes<T: Voxel>(s: &Sampler<T>, row: &Row, xs: &[u32], lut: &[[f32; 4]], out: &mut Vec<Sample>) {
    let (full, rest) = xs.split_at(xs.len() / LANES * LANES);
    for chunk in full.chunks_exact(LANES) {
        classified_batch::<T, LANES>(s, row, chunk, lut, out);
    }
    // The last few one lane at a time: a batch would take all its lanes'
    // work for them (filled up with the last pixel, a batch from 4 took
    // more instructions than 4 to 7 one by one; batches of 4 for them, too).
    for x in rest {
        classified_batch::<T, 1>(s, row, std::slice::from_ref(x), lut, out);
    }
}

/// The samples of the `L` pixels `chunk` ([`classified_lanes`]).
#[inline(always)]
fn classified_batch<T: Voxel, const L: usize>(
    s: &Sampler<T>,
    row: &Row,
    chunk: &[u32],
    lut: &[[f32; 4]],
    out: &mut Vec<Sample>,
) {
    let idx = lane_points::<L>(row, chunk, None);
    let (i0, i1, f) = s.table_positions(&idx, lut.len());
    let kept = s.kept_lanes(&idx);
    let first = out.len();
    for l in 0..L {
        out.push(if kept[l] {
            let c = Vec4::from_array(lut[i0[l]]) * (1.0 - f[l]) + Vec4::from_array(lut[i1[l]]) * f[l];
            let own = s.own_occlusion.as_ref().map_or(0.0, |t| t[i0[l]] * (1.0 - f[l]) + t[i1[l]] * f[l]);
            Sample { colour: c.xyz(), alpha: c.w, own }
        } else {
            Sample { colour: Vec3::ZERO, alpha: 0.0, own: 0.0 }
        });
    }
    if s.lit() {
        // The gradient and the light, pixel by pixel.
        for (l, sample) in out[first..].iter_mut().enumerate().filter(|(l, _)| kept[*l]) {
            let p = Vec3::new(idx[0][l], idx[1][l], idx[2][l]);
            let pixel = Vec2::new(chunk[l] as f32 + 0.5, row.y as f32 + 0.5);
            sample.colour = s.shaded(sample.colour, sample.alpha, p, pixel, row.slice, || s.gradient(p));
        }
    }
}

/// What the `L` pixels `chunk` add to the buffer ([`own_lanes`]).
#[inline(always)]
fn own_batch<T: Voxel, const L: usize>(
    s: &Sampler<T>,
    row: &Row,
    chunk: &[u32],
    deeper: f32,
    (lut, own): (&[[f32; 4]], &[f32]),
    out: &mut Vec<f32>,
) {
    let idx = lane_points::<L>(row, chunk, Some(deeper));
    let (i0, i1, f) = s.table_positions(&idx, lut.len());
    let kept = s.kept_lanes(&idx);
    out.extend((0..L).map(|l| if kept[l] { own[i0[l]] * (1.0 - f[l]) + own[i1[l]] * f[l] } else { 0.0 }));
}

/// [`Sampler::row_owns`] `LANES` pixels at a time from the corrected table
/// and its `own` column. Compiled for the CPU's widest vectors too.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn own_lanes<T: Voxel>(
    s: &Sampler<T>,
    row: &Row,
    xs: &[u32],
    deeper: f32,
    (lut, own): (&[[f32; 4]], &[f32]),
    out: &mut Vec<f32>,
) {
    let (full, rest) = xs.split_at(xs.len() / LANES * LANES);
    for chunk in full.chunks_exact(LANES) {
        own_batch::<T, LANES>(s, row, chunk, deeper, (lut, own), out);
    }
    for x in rest {
        own_batch::<T, 1>(s, row, std::slice::from_ref(x), deeper, (lut, own), out);
    }
}

/// One row of pixels on one slice: index point = start + step · x; one
/// slice deeper, it moves by deeper_start + deeper_step · x.
pub struct Row {
    y: u32,
    slice: u32,
    start: Vec3,
    step: Vec3,
    deeper_start: Vec3,
    deeper_step: Vec3,
}

impl Row {
    pub fn y(&self) -> u32 {
        self.y
    }
}

impl<'a, T: Voxel> Sampler<'a, T> {
    pub fn new(
        values: &'a [T],
        lut: &'a [[f32; 4]],
        gradient_opacity: Option<&'a GradientTable>,
        surface: Option<&'a SurfaceField>,
        occupancy: &'a Occupancy<'a>,
        plan: &'a FramePlan,
        occlusion: Option<crate::shading::Occlusion>,
    ) -> Self {
        // With gradient opacity the factor comes before the correction.
        let corrected = (!plan.perspective() && gradient_opacity.is_none()).then(|| {
            let (step, reference) = (plan.slice_spacing_mm, plan.opacity_reference_mm);
            lut.iter().map(|&[r, g, b, a]| [r, g, b, crate::shading::correct_opacity(a, step, reference)]).collect()
        });
        let own_occlusion = occlusion
            .zip(corrected.as_ref())
            .map(|(model, table): (_, &Vec<[f32; 4]>)| table.iter().map(|e| model.own_occlusion(e[3])).collect());
        Sampler {
            grid: Trilinear::new(values, plan.dims.map(|d| d as usize)),
            lut,
            corrected,
            own_occlusion,
            occlusion,
            gradient_opacity,
            surface,
            occupancy,
            plan,
        }
    }

    /// Where row `y`'s samples on slice `i` lie in index space. A sample's
    /// index point is affine in x along a row (in perspective too: a slice
    /// is one depth), so a row costs one transform, not one per pixel.
    pub fn row(&self, y: u32, i: u32) -> Row {
        let at = |x: f32, depth: f32| self.index_point(self.view_point(Vec2::new(x, y as f32 + 0.5), depth));
        let (depth, deeper) = (self.plan.slice_depth(i), self.plan.slice_depth(i + 1));
        let (start, next) = (at(0.5, depth), at(0.5, deeper));
        let step = at(1.5, depth) - start;
        Row { y, slice: i, start, step, deeper_start: next - start, deeper_step: at(1.5, deeper) - next - step }
    }

    /// The end of the slices whose samples at pixel (x, y) may lie in a
    /// visible brick (0: none). A pixel's sample is affine in the slice
    /// (a slice is a depth on its ray), so its ray is walked brick by
    /// brick, from the back to the first visible one; one slice of margin
    /// beyond the walk's own for the rows' rounding.
    pub fn visible_end(&self, x: u32, y: u32) -> u32 {
        let n = self.plan.slice_count;
        let (last, back, span) = self.ray_backwards(x, y);
        self.occupancy.first_visible_run(last, back, span).map_or(0, |r| (n - r.start + 1).min(n))
    }

    /// [`Sampler::visible_end`] to the cells: the end of the slices whose
    /// samples at pixel (x, y) may lie in a cell that may show
    /// ([`Groups`]), the cells within [`RAY_ROUNDING`] of each sample
    /// tested. Tighter, and dearer: a ray tests its samples in its visible
    /// bricks one by one.
    pub fn shown_end(&self, x: u32, y: u32, groups: &Groups) -> u32 {
        let n = self.plan.slice_count;
        let range = |first, last| self.grid.box_range(first, last);
        groups.first_shown(self.ray_backwards(x, y), RAY_ROUNDING, range).map_or(0, |t| (n - t + 1).min(n))
    }

    /// Pixel (x, y)'s ray from the last slice to the first: its sample on
    /// the last slice, the step to the slice before (t = n − 1 − slice), and
    /// the t that may lie inside the volume.
    fn ray_backwards(&self, x: u32, y: u32) -> (Vec3, Vec3, std::ops::Range<u32>) {
        let n = self.plan.slice_count;
        let at = |i: u32| {
            let pixel = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            self.index_point(self.view_point(pixel, self.plan.slice_depth(i)))
        };
        let (last, first) = (at(n - 1), at(0));
        let back = (first - last) / (n - 1).max(1) as f32;
        (last, back, self.line_span(last, back, 0..n))
    }

    /// The pixels of `row` within `rect` whose sample may lie inside the
    /// volume, as a range of x (see [`Sampler::line_span`]).
    pub fn row_span(&self, row: &Row, rect: &PixelRect) -> std::ops::Range<u32> {
        self.line_span(row.start, row.step, rect.x0..rect.x1)
    }

    /// The t in `range` for which start + step · t may lie inside the
    /// volume: where the line crosses the box, widened by one each side
    /// (each sample is still tested exactly).
    fn line_span(&self, start: Vec3, step: Vec3, range: std::ops::Range<u32>) -> std::ops::Range<u32> {
        let (lo, hi) = (Vec3::splat(-0.5), self.grid.max_index + 0.5);
        let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
        for k in 0..3 {
            if step[k].abs() < 1e-12 {
                if start[k] < lo[k] || start[k] > hi[k] {
                    return 0..0;
                }
            } else {
                let (a, b) = ((lo[k] - start[k]) / step[k], (hi[k] - start[k]) / step[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return 0..0;
        }
        let first = (t0.floor() - 1.0).max(range.start as f32) as u32;
        let end = (t1.ceil() + 2.0).min(range.end as f32).max(first as f32) as u32;
        first..end
    }

    pub fn occupancy(&self) -> &Occupancy<'a> {
        self.occupancy
    }

    /// The ranges of x in `span` whose samples on `row` lie in visible bricks.
    pub fn visible_runs(&self, row: &Row, span: std::ops::Range<u32>, runs: &mut Vec<std::ops::Range<u32>>) {
        self.occupancy.visible_runs(row.start, row.step, span, runs);
    }

    /// `slice_sample` of each pixel x in `xs` of `row` (in its visible
    /// runs), into `out`, with the index point from the row's line: the
    /// same samples, found without a transform per pixel. Their bricks are
    /// not tested again: a sample in a transparent brick classifies as
    /// transparent. Where every ray has one step length (orthographic, no
    /// gradient opacity) `LANES` pixels at a time, each step over all of
    /// them (it vectorises); else pixel by pixel.
    pub fn row_samples(&self, row: &Row, xs: &[u32], out: &mut Vec<Sample>) {
        out.clear();
        match &self.corrected {
            Some(lut) => classified_lanes(self, row, xs, lut, out),
            None => out.extend(xs.iter().map(|&x| self.row_sample(row, x))),
        }
    }

    /// `slice_sample` of pixel x of `row` (see [`Sampler::row_samples`]).
    #[inline(always)]
    fn row_sample(&self, row: &Row, x: u32) -> Sample {
        let idx = row.start + row.step * x as f32;
        if !self.inside(idx) || self.clipped(idx) {
            return Sample { colour: Vec3::ZERO, alpha: 0.0, own: 0.0 };
        }
        let pixel = Vec2::new(x as f32 + 0.5, row.y as f32 + 0.5);
        self.classified_sample(idx, pixel, row.slice)
    }

    /// What the sample of each pixel x in `xs`, `deeper` slices beyond
    /// `row`, adds to the opacity buffer, without its colour, into `out`:
    /// [`Sampler::row_samples`]'s `own` there, for pixels whose colour is
    /// saturated (nothing shows their later samples, but their occlusion
    /// still reaches their neighbours).
    pub fn row_owns(&self, row: &Row, xs: &[u32], deeper: f32, out: &mut Vec<f32>) {
        out.clear();
        match (&self.corrected, &self.own_occlusion) {
            (Some(lut), Some(own)) => own_lanes(self, row, xs, deeper, (lut, own), out),
            _ => out.extend(xs.iter().map(|&x| self.row_own(row, x, deeper))),
        }
    }

    /// One pixel's [`Sampler::row_owns`] where the lanes do not apply (no
    /// corrected table: perspective, gradient opacity).
    #[inline(always)]
    fn row_own(&self, row: &Row, x: u32, deeper: f32) -> f32 {
        let x_f = x as f32;
        let idx = row.start + row.step * x_f + (row.deeper_start + row.deeper_step * x_f) * deeper;
        if !self.inside(idx) || self.clipped(idx) {
            return 0.0;
        }
        self.classified_sample(idx, Vec2::new(x_f + 0.5, row.y as f32 + 0.5), row.slice).own
    }

    /// `physical_value` at each lane's point, placed in the transfer
    /// function's table of `len` entries (`transfer::table_position`).
    #[inline(always)]
    fn table_positions<const L: usize>(&self, idx: &Lanes<L>, len: usize) -> ([usize; L], [usize; L], [f32; L]) {
        let stored = self.grid.stored_lanes(idx);
        let m = &self.plan.value_map;
        let last = (len - 1) as f32;
        let (mut i0, mut i1, mut f) = ([0usize; L], [0usize; L], [0.0f32; L]);
        for l in 0..L {
            // (A NaN voxel reads the first entry: max before min.)
            let u = ((stored[l] * m.slope + m.intercept - m.lut_min) * m.lut_scale).max(0.0).min(last);
            let (first, i) = crate::volume::floor_small(u);
            (i0[l], i1[l], f[l]) = (i as usize, (i as usize + 1).min(len - 1), u - first);
        }
        (i0, i1, f)
    }

    /// Whether each lane's point is inside the volume and kept by the clipping.
    #[inline(always)]
    fn kept_lanes<const L: usize>(&self, idx: &Lanes<L>) -> [bool; L] {
        // A loop, not `array::from_fn` (a function of its own, as `map` in
        // `Trilinear::stored_lanes`).
        let mut kept = [false; L];
        for (l, kept) in kept.iter_mut().enumerate() {
            let p = Vec3::new(idx[0][l], idx[1][l], idx[2][l]);
            *kept = self.inside(p) && !self.clipped(p);
        }
        kept
    }

    /// The index point of `pixel`'s sample on slice `i` (the tests'
    /// unoptimised path).
    #[cfg(test)]
    pub fn index_point_of(&self, pixel: Vec2, i: u32) -> Vec3 {
        self.index_point(self.view_point(pixel, self.plan.slice_depth(i)))
    }

    /// The opacity of pixel (x, y)'s sample on slice `i`, as its row takes it.
    #[cfg(test)]
    pub fn sample_alpha(&self, x: u32, y: u32, i: u32) -> f32 {
        self.row_sample(&self.row(y, i), x).alpha
    }

    /// Whether `idx` is inside the volume (the tests' unoptimised path).
    #[cfg(test)]
    pub fn grid_inside(&self, idx: Vec3) -> bool {
        self.inside(idx)
    }

    /// `view_point`: the view-space point seen through `pixel` at `depth`.
    fn view_point(&self, pixel: Vec2, depth: f32) -> Vec3 {
        let v = &self.plan.canvas;
        let ndc =
            Vec2::new(pixel.x * (1.0 / v.width as f32) * 2.0 - 1.0, 1.0 - pixel.y * (1.0 / v.height as f32) * 2.0);
        let [sx, sy] = self.plan.view_scale();
        let scale = if self.plan.perspective() { depth } else { 1.0 };
        Vec3::new(ndc.x * sx * scale, ndc.y * sy * scale, -depth)
    }

    /// `index_point`
    fn index_point(&self, view: Vec3) -> Vec3 {
        (self.plan.index_from_view * view.extend(1.0)).xyz()
    }

    /// `inside_volume`: within the box the voxels fill.
    fn inside(&self, idx: Vec3) -> bool {
        self.grid.inside(idx)
    }

    /// `physical_value`
    fn physical(&self, idx: Vec3) -> f32 {
        let m = &self.plan.value_map;
        self.grid.stored(idx) * m.slope + m.intercept
    }

    /// `classify`: linear RGB and reference opacity from the lookup table.
    fn classify(&self, value: f32) -> Vec4 {
        Self::classify_in(self.lut, &self.plan.value_map, value)
    }

    #[inline]
    fn classify_in(lut: &[[f32; 4]], m: &crate::frame::ValueMap, value: f32) -> Vec4 {
        let (i0, i1, f) = crate::transfer::table_position((value - m.lut_min) * m.lut_scale, lut.len());
        let a = Vec4::from_array(lut[i0]);
        let b = Vec4::from_array(lut[i1]);
        a * (1.0 - f) + b * f
    }

    /// `step_length`: the distance between slices along this pixel's ray.
    fn step_length(&self, pixel: Vec2) -> f32 {
        let d = self.plan.slice_spacing_mm;
        if self.plan.perspective() {
            let v = self.view_point(pixel, 1.0);
            d * v.length() / v.z.abs()
        } else {
            d
        }
    }

    /// `gradient_in_view`: central differences over ±1 voxel, in view space.
    /// Away from the faces from the voxels the six samples share
    /// ([`Trilinear::central_differences`], the slope applied to the
    /// stored differences): the same to float rounding, at 40 % of the
    /// instructions.
    fn gradient(&self, idx: Vec3) -> Vec3 {
        if let Some(d) = self.grid.central_differences(idx) {
            return self.plan.normal_from_index * (d * self.plan.value_map.slope);
        }
        let reach = 1.0;
        let g = Vec3::new(
            self.physical(idx + Vec3::X * reach) - self.physical(idx - Vec3::X * reach),
            self.physical(idx + Vec3::Y * reach) - self.physical(idx - Vec3::Y * reach),
            self.physical(idx + Vec3::Z * reach) - self.physical(idx - Vec3::Z * reach),
        ) * (0.5 / reach);
        self.plan.normal_from_index * g
    }

    /// `clipped`
    fn clipped(&self, idx: Vec3) -> bool {
        !crate::geometry::kept(&self.plan.clip_half_spaces[..self.plan.clip_half_spaces.len().min(16)], idx)
    }

    /// `to_eye`
    fn to_eye(&self, view: Vec3) -> Vec3 {
        if self.plan.perspective() { -view.normalize() } else { Vec3::Z }
    }

    /// `facing_normal`
    fn facing_normal(g: Vec3, eye: Vec3) -> Vec3 {
        let normal = if g.length() > 1e-6 { -g.normalize() } else { eye };
        if normal.dot(eye) < 0.0 { -normal } else { normal }
    }

    /// `specular_weight`: WGSL's smoothstep of the surface field.
    fn specular_weight(&self, idx: Vec3) -> f32 {
        self.surface.map_or(0.0, |s| crate::shading::specular_weight(s.sample(idx)))
    }

    /// `specular_term`
    fn specular_term(&self, normal: Vec3, eye: Vec3) -> f32 {
        let sh = &self.plan.params.shading;
        let half = (self.plan.light.direction_in_view.as_vec3() + eye).normalize();
        sh.specular * normal.dot(half).max(0.0).powf(sh.specular_power)
    }

    /// `blinn_phong`: two-sided, the light from the plan.
    fn blinn_phong(&self, colour: Vec3, idx: Vec3, gradient: Vec3, view: Vec3) -> Vec3 {
        let sh = &self.plan.params.shading;
        let eye = self.to_eye(view);
        let normal = Self::facing_normal(gradient, eye);
        let diffuse = normal.dot(self.plan.light.direction_in_view.as_vec3()).max(0.0);
        let mut specular = self.specular_term(normal, eye);
        if self.plan.params.gradient_specular {
            specular *= self.specular_weight(idx);
        }
        colour * (sh.ambient + sh.diffuse * diffuse) + Vec3::splat(specular)
    }

    /// `gradient_specular`
    fn gradient_specular(&self, idx: Vec3, gradient: impl FnOnce() -> Vec3, view: Vec3) -> f32 {
        let eye = self.to_eye(view);
        let weight = self.specular_weight(idx);
        if weight <= 0.0 {
            return 0.0;
        }
        self.specular_term(Self::facing_normal(gradient(), eye), eye) * weight
    }

    /// `slice_sample`: colour (before occlusion) and corrected opacity of
    /// `pixel`'s sample on slice `i`; zero opacity outside the volume.
    #[cfg(test)]
    pub fn slice_sample(&self, pixel: Vec2, i: u32) -> (Vec3, f32) {
        let view = self.view_point(pixel, self.plan.slice_depth(i));
        let idx = self.index_point(view);
        // Transparent bricks first: the cheapest test that skips the most.
        if !self.inside(idx) || !self.occupancy.visible(idx) || self.clipped(idx) {
            return (Vec3::ZERO, 0.0);
        }
        let s = self.classified_sample(idx, pixel, i);
        (s.colour, s.alpha)
    }

    /// The part of `slice_sample` after the sample was found inside, kept
    /// and visible.
    #[inline(always)]
    fn classified_sample(&self, idx: Vec3, pixel: Vec2, i: u32) -> Sample {
        // The gradient, once: gradient opacity and the shading may both need it.
        let mut gradient = None;
        let mut gradient_at = || *gradient.get_or_insert_with(|| self.gradient(idx));
        let (c, alpha, own) = match &self.corrected {
            Some(lut) => {
                let m = &self.plan.value_map;
                let (i0, i1, f) =
                    crate::transfer::table_position((self.physical(idx) - m.lut_min) * m.lut_scale, lut.len());
                let c = Vec4::from_array(lut[i0]) * (1.0 - f) + Vec4::from_array(lut[i1]) * f;
                let own = self.own_occlusion.as_ref().map_or(0.0, |t| t[i0] * (1.0 - f) + t[i1] * f);
                (c, c.w, own)
            }
            None => {
                let c = self.classify(self.physical(idx));
                let reference = match self.gradient_opacity {
                    Some(table) => c.w * table.factor(gradient_at().length()), // `gradient_factor`
                    None => c.w,
                };
                let alpha =
                    crate::shading::correct_opacity(reference, self.step_length(pixel), self.plan.opacity_reference_mm);
                (c, alpha, self.occlusion.map_or(0.0, |model| model.own_occlusion(alpha)))
            }
        };
        let colour = self.shaded(c.xyz(), alpha, idx, pixel, i, gradient_at);
        Sample { colour, alpha, own }
    }

    /// The colour `colour` of `pixel`'s sample at `idx` on slice `i` with
    /// opacity `alpha`, lit as the mode says (the gradient from `gradient`).
    #[inline(always)]
    fn shaded(
        &self,
        colour: Vec3,
        alpha: f32,
        idx: Vec3,
        pixel: Vec2,
        i: u32,
        gradient: impl FnOnce() -> Vec3,
    ) -> Vec3 {
        if alpha <= 0.0 {
            colour
        } else if self.plan.params.mode.gradient_lit() {
            self.blinn_phong(colour, idx, gradient(), self.view_point(pixel, self.plan.slice_depth(i)))
        } else if self.plan.params.gradient_specular {
            let view = self.view_point(pixel, self.plan.slice_depth(i));
            colour + Vec3::splat(self.gradient_specular(idx, gradient, view))
        } else {
            colour
        }
    }

    /// Whether a sample's colour needs its gradient (`shaded`).
    fn lit(&self) -> bool {
        self.plan.params.mode.gradient_lit() || self.plan.params.gradient_specular
    }

    /// The largest physical value of the samples of pixel (x, y) that are
    /// inside and kept, over all slices (−∞ for none): a walk through the
    /// bricks along the ray, sampling only those that could raise it, and
    /// stopping once it reaches `ceiling` (the volume's largest physical
    /// value, which no sample exceeds).
    pub fn ray_maximum(&self, x: u32, y: u32, ceiling: f32) -> f32 {
        let pixel = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let at = |i: u32| self.index_point(self.view_point(pixel, self.plan.slice_depth(i)));
        // The index point is affine in the slice number (a ray is a line).
        let start = at(0);
        let step = at(1) - start;
        let slices = self.line_span(start, step, 0..self.plan.slice_count);
        let m = &self.plan.value_map;
        let leaping = m.slope > 0.0;
        let mut best = f32::NEG_INFINITY;
        self.occupancy.walk(
            start,
            step,
            slices,
            |_| true,
            |brick, run| {
                if leaping && self.occupancy.brick_max(brick) * m.slope + m.intercept <= best {
                    return true;
                }
                for i in run {
                    let idx = start + step * i as f32;
                    if self.inside(idx) && !self.clipped(idx) {
                        best = best.max(self.physical(idx));
                    }
                }
                !(leaping && best >= ceiling)
            },
        );
        best
    }

    /// `fs_mip`'s colour: the transfer function's at the maximum, premultiplied.
    pub fn mip_colour(&self, best: f32) -> Vec4 {
        let c = self.classify(best);
        (c.xyz() * c.w).extend(c.w)
    }

    /// `mip`: the transfer function's colour and opacity at the ray's
    /// maximum, one ray at a time as `fs_mip` walks it (the tests' reference).
    #[cfg(test)]
    pub fn mip(&self, pixel: Vec2) -> Vec4 {
        let mut best = f32::NEG_INFINITY;
        for i in 0..self.plan.slice_count {
            let idx = self.index_point(self.view_point(pixel, self.plan.slice_depth(i)));
            if self.inside(idx) && !self.clipped(idx) {
                best = best.max(self.physical(idx));
            }
        }
        if best == f32::NEG_INFINITY {
            return Vec4::ZERO;
        }
        let c = self.classify(best);
        (c.xyz() * c.w).extend(c.w)
    }
}
