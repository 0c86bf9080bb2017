// The occlusion passes (mdos, dos) as compute dispatches, one per slice,
// all in one compute pass: a software rasteriser (lavapipe) pays several
// milliseconds per render pass, a dispatch costs next to nothing, and the
// colour is composited here, so no blending is needed.
//
// Per pixel of the footprint, slice by slice away from the light (front to
// back, or back to front for a light behind the view plane), eq. 13–14:
//   blurred = G ∗ O_{i−1};  O_i = blurred + τ_i (τ: the optical depth the
//   light meets crossing the sample's slab, −ln(1 − α) × its path per depth);
//   the sample c_i · α_i · slab_visibility(blurred, τ_i) composited under
//   the colour in front of it (front to back) or over the colour behind it.
//
// A light whose cone reaches past the view plane takes two light passes,
// one from each side, each with its part of the light (frame.passes): the
// colour scaled by the part's share, into its own canvas of accum.
//
// Bindings: @group(1) @binding(1) accum (premultiplied RGBA per pixel,
// row-major over the canvas, a canvas per light pass), @group(2)
// @binding(0) pass_info (x: the step's index over the light passes, pass
// k's step j at k · slice count + j, by dynamic offset) and @binding(1) the
// step's kernel block (common/occlusion.wgsl). A slice whose blur is
// separable is preceded by a row pass over the footprint. The general entry
// points (cs_occlusion, cs_blur_rows) read the kernels from `taps` and take
// any; the `_block` and `_moved` ones read the step's block, which
// `render::passes` picks where the kernel fits it, and draw RUN steps.
// Uses blur_occlusion / store_opacity (common/occlusion.wgsl) and
// slice_sample (common/volume.wgsl).

@group(1) @binding(1) var<storage, read_write> accum: array<vec4<f32>>;
@group(2) @binding(0) var<uniform> pass_info: vec4<u32>;

// eq. 13 over a sample's slab, behind `blurred`, the slab adding `own`
// (`slab_visibility`, src/shading/mod.rs: 4 parts, each lit at its own
// emission centroid by the light entering through the slab's front, or its
// back when `from_behind`).
fn slab_visibility(blurred: f32, own: f32, path_per_depth: f32, from_behind: bool) -> f32 {
    let tau = own / max(path_per_depth, 1e-6);
    if (tau < 1e-3) {
        return 1.0 / (1.0 + blurred + 0.5 * own);
    }
    let t = tau / 4.0;
    let decay = exp(-t);
    var share = 1.0 / (1.0 + decay * (1.0 + decay * (1.0 + decay)));
    let centroid = 1.0 / t - decay / (1.0 - decay);
    // How much of the slab part j's light has crossed, in quarters:
    // j + centroid through the front, 4 − j − centroid through the back.
    let first = select(centroid, 4.0 - centroid, from_behind);
    let next = select(1.0, -1.0, from_behind);
    var sum = 0.0;
    for (var j = 0u; j < 4u; j = j + 1u) {
        sum = sum + share / (1.0 + blurred + own * (first + f32(j) * next) / 4.0);
        share = share * decay;
    }
    return sum;
}

@compute @workgroup_size(8, 8, 1)
fn cs_occlusion(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let index = pass_info.x;
    let range = kernel_ranges[index];
    share_taps(local, range.x, range.y);
    let pixel = vec2<i32>(id.xy) + vec2<i32>(frame.footprint.xy);
    if (any(vec2<f32>(pixel) >= frame.footprint.zw)) {
        return;
    }
    light_steps(pixel, index, blur_occlusion(pixel, index));
}

// cs_occlusion with the column taps from the step's kernel block, for the
// kernels that fit it (`render::passes`): the same sums, and the step's run.
@compute @workgroup_size(8, 8, 1)
fn cs_occlusion_block(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = pass_info.x;
    let pixel = vec2<i32>(id.xy) + vec2<i32>(frame.footprint.xy);
    if (any(vec2<f32>(pixel) >= frame.footprint.zw)) {
        return;
    }
    light_steps(pixel, index, sum_block_taps(pixel));
}

// cs_occlusion for the steps whose kernel only moves the buffer
// (`Kernel::only_moves`: most steps, between the blurs): its one tap from
// the block, and the step's run.
@compute @workgroup_size(8, 8, 1)
fn cs_occlusion_moved(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = pass_info.x;
    let pixel = vec2<i32>(id.xy) + vec2<i32>(frame.footprint.xy);
    if (any(vec2<f32>(pixel) >= frame.footprint.zw)) {
        return;
    }
    light_steps(pixel, index, opacity_near(pixel + vec2<i32>(kernel.taps[0].xy)));
}

// The steps a dispatch of the `_block` and `_moved` entry points draws: the
// step and RUN − 1 after it whose kernel leaves the buffer as it is (a
// pipeline per count, `LightPass::runs` and `render::passes`); the general
// entry point draws one. Between them the opacity and the colour stay in
// registers, where a dispatch per step would store and load them again.
override RUN: u32 = 1u;

// What a step hands the next at a pixel: the colour so far and the opacity
// in front of the next slice. The colour is read from `accum` by the first
// step whose sample may show (`read`), and written back only then: a run
// in empty space leaves it as it was without touching it (on lavapipe a
// storage load or store is a loop over the lanes).
struct Carried {
    colour: vec4<f32>,
    opacity: f32,
    read: bool,
}

// A step at `pixel`, the opacity in front of its slice blurred: the sample,
// its opacity added to the buffer (eq. 14), its colour lit (eq. 13) and
// composited. Where the sample's brick cannot show (`may_show`) its opacity
// is 0 and the step changes nothing, so the sample and the light are taken
// only where it may show.
fn light_step(pixel: vec2<i32>, i: u32, k: u32, step: u32, before: Carried) -> Carried {
    // The slice of light pass k's step (`LightPass::slice_of_step`).
    let count = u32(frame.slices.z);
    let light = frame.passes[k];
    let from_behind = light.z > 0.5;
    let slice = select(step, count - 1u - step, from_behind);
    let centre = vec2<f32>(pixel) + vec2<f32>(0.5);
    var after = before;
    if (may_show(slice_index(centre, slice))) {
        var front = before.colour;
        if (!before.read) {
            front = accum[i];
        }
        let s = slice_sample(centre, slice);
        let own = optical_depth(s.a) * light.y;
        let lambda = slab_visibility(before.opacity, own, light.y, from_behind); // eq. 13
        let lit = vec4<f32>(s.rgb * lambda * s.a * light.x, s.a);
        // Under the colour in front, or over the colour behind.
        let colour = select(under(front, lit), over(front, lit), from_behind);
        after = Carried(colour, before.opacity + own, true); // eq. 14
    }
    return after;
}

// RUN steps from step `index` (over the light passes) at `pixel`, the
// opacity in front of the first blurred. Written out rather than as a
// loop: on lavapipe a loop keeps its lane masks, and whether the compiler
// unrolls it depends on the size of its body (RUN is a constant, so the
// steps beyond it are gone from the pipeline).
fn light_steps(pixel: vec2<i32>, index: u32, blurred: f32) {
    let count = u32(frame.slices.z);
    let k = index / count;
    let first = index % count;
    let canvas = u32(frame.canvas.x) * u32(frame.canvas.y);
    let i = k * canvas + u32(pixel.y) * u32(frame.canvas.x) + u32(pixel.x);
    var c = light_step(pixel, i, k, first, Carried(vec4<f32>(0.0), blurred, false));
    if (RUN > 1u) {
        c = light_step(pixel, i, k, first + 1u, c);
    }
    if (RUN > 2u) {
        c = light_step(pixel, i, k, first + 2u, c);
    }
    if (RUN > 3u) {
        c = light_step(pixel, i, k, first + 3u, c);
    }
    if (RUN > 4u) {
        c = light_step(pixel, i, k, first + 4u, c);
    }
    if (RUN > 5u) {
        c = light_step(pixel, i, k, first + 5u, c);
    }
    if (RUN > 6u) {
        c = light_step(pixel, i, k, first + 6u, c);
    }
    if (RUN > 7u) {
        c = light_step(pixel, i, k, first + 7u, c);
    }
    store_opacity(pixel, c.opacity);
    if (c.read) {
        accum[i] = c.colour;
    }
}

// The pixels side by side an invocation of cs_blur_rows_block sums. Keep in
// sync with `render::pipelines::ROW_WINDOW`.
const ROW_WINDOW: i32 = 8;

// The weight row pixel `n` of a window gives the window's read `m` (its
// tap m − n; 0 outside its taps).
fn row_weight(m: u32, n: u32) -> f32 {
    let j = m - n; // wraps past the taps where m < n
    let tap = kernel.taps[kernel.counts.x + min(j, kernel.counts.y - 1u)];
    return select(0.0, tap.z, j < kernel.counts.y);
}

fn row_weights(m: u32, n: u32) -> vec4<f32> {
    return vec4<f32>(row_weight(m, n), row_weight(m, n + 1u), row_weight(m, n + 2u), row_weight(m, n + 3u));
}

// cs_blur_rows with the row taps from the step's kernel block, for the
// kernels that fit it, unmagnified and reaching at most OPACITY_APRON −
// ROW_WINDOW + 1 pixels (`render::passes`): an invocation sums ROW_WINDOW
// pixels side by side, each texel fetched once for all the sums it enters,
// not once per tap and pixel (on lavapipe a fetch costs far more than the
// product it feeds). Each sum takes its taps in the same order as a sum
// of its own would; the weights outside a sum's taps are 0, and every
// texel read is finite (the apron holds every read), so they add nothing.
@compute @workgroup_size(8, 8, 1)
fn cs_blur_rows_block(@builtin(global_invocation_id) id: vec3<u32>) {
    let first = vec2<i32>(i32(id.x) * ROW_WINDOW, i32(id.y)) + vec2<i32>(frame.footprint.xy);
    if (any(vec2<f32>(first) >= frame.footprint.zw)) {
        return;
    }
    let half = i32(kernel.counts.y / 2u);
    // The window's sums, pixels 0–3 and 4–7.
    var low = vec4<f32>(0.0);
    var high = vec4<f32>(0.0);
    for (var m = 0u; m < kernel.counts.y + u32(ROW_WINDOW) - 1u; m = m + 1u) {
        let read = opacity_near(vec2<i32>(first.x + i32(m) - half, first.y));
        low = low + row_weights(m, 0u) * read;
        high = high + row_weights(m, 4u) * read;
    }
    for (var n = 0; n < 4; n = n + 1) {
        store_row_sum(first + vec2<i32>(n, 0), low[n]);
        store_row_sum(first + vec2<i32>(n + 4, 0), high[n]);
    }
}

// A window's sum, where its pixel is in the footprint (all a pass writes).
fn store_row_sum(pixel: vec2<i32>, sum: f32) {
    if (f32(pixel.x) < frame.footprint.z) {
        store_opacity(pixel, sum);
    }
}

// The row pass of a separable blur, for the slice that follows, on a run
// of 64 pixels of one row: the run and its taps' reach are read into
// workgroup memory once (each pixel's sum then takes its taps from there, in
// the same order), not a read of the buffer per tap and pixel. Magnified reads
// (perspective) and kernels wider than the apron take `blur_rows`.
const ROW_RUN: i32 = 64;
const ROW_APRON: i32 = 64;
var<workgroup> shared_row: array<f32, 192>;

@compute @workgroup_size(64, 1, 1)
fn cs_blur_rows(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let step = pass_info.x; // over the light passes
    let range = kernel_ranges[step];
    share_taps(local, range.z, range.w);
    let half = i32(range.w / 2u);
    let magnified = perspective() && range.w > 0u && taps[range.z].w != 1.0;
    let in_workgroup = !magnified && half <= ROW_APRON && range.w <= SHARED_TAPS;
    let pixel = vec2<i32>(id.xy) + vec2<i32>(frame.footprint.xy);
    if (in_workgroup) {
        let first = pixel.x - i32(local) - half;
        for (var k = i32(local); k < ROW_RUN + 2 * half; k = k + ROW_RUN) {
            shared_row[k] = opacity_at(vec2<i32>(first + k, pixel.y));
        }
    }
    workgroupBarrier();
    if (any(vec2<f32>(pixel) >= frame.footprint.zw)) {
        return;
    }
    if (!in_workgroup) {
        store_opacity(pixel, blur_rows(pixel, step));
        return;
    }
    var sum = 0.0;
    for (var j = 0u; j < range.w; j = j + 1u) {
        sum = sum + shared_taps[j].z * shared_row[local + j];
    }
    store_opacity(pixel, sum);
}
