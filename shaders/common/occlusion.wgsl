// The blur of the opacity buffer between slices (G ∗ O, eq. 13–14).
//
// Bindings: @group(0) @binding(3) taps (x, y: integer pixel offset; z:
// weight; w: a row tap's magnification, 1 for none), @binding(4)
// kernel_ranges (per step of the traversal: first tap, tap count, first
// row tap, row tap count), @group(1) @binding(0) opacity_in and
// @binding(2) opacity_out: R32Float textures (the canvas and an apron,
// below), the buffer a dispatch reads and the one it writes
// (`render::passes`: a dispatch reads the one the dispatch before wrote, or
// its row pass's, and writes another; a light pass's first step reads one
// never written, zero). Textures, not
// storage: on lavapipe a texel fetch is a vector gather, a storage load a
// loop over the lanes. Mirrors `Blur` and `blur_row` in
// `src/reference/mod.rs`.

@group(0) @binding(3) var<storage, read> taps: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> kernel_ranges: array<vec4<u32>>;
@group(1) @binding(0) var opacity_in: texture_2d<f32>;
@group(1) @binding(2) var opacity_out: texture_storage_2d<r32float, write>;

// The textures hold the canvas with OPACITY_APRON texels around it, canvas
// pixel p at p + OPACITY_APRON, and are cleared before each frame's
// passes, which write only the footprint: beyond it they read 0.
// Keep in sync with `render::targets::OPACITY_APRON`.
const OPACITY_APRON: i32 = 64;

// The buffer read at `q`, anywhere: 0 outside the footprint.
fn opacity_at(q: vec2<i32>) -> f32 {
    let inside = all(vec2<f32>(q) >= frame.footprint.xy) && all(vec2<f32>(q) < frame.footprint.zw);
    let texel = clamp(q + vec2<i32>(OPACITY_APRON), vec2<i32>(0), vec2<i32>(textureDimensions(opacity_in)) - 1);
    return select(0.0, textureLoad(opacity_in, texel, 0).x, inside);
}

// `opacity_at` for `q` within OPACITY_APRON pixels of the footprint, where
// the apron's zeros make the test needless (the kernels in blocks,
// `render::uniforms::kernel_blocks`): on lavapipe the test cost a tenth of
// a frame.
fn opacity_near(q: vec2<i32>) -> f32 {
    return textureLoad(opacity_in, q + vec2<i32>(OPACITY_APRON), 0).x;
}

// A dispatch's taps, copied into workgroup memory once per workgroup
// (`share_taps`): every invocation reads the same taps, and on a software
// rasteriser a storage load per tap and pixel cost more than the sum.
const SHARED_TAPS: u32 = 256u;
var<workgroup> shared_taps: array<vec4<f32>, 256>;

// Called by every invocation of a 64-invocation workgroup, in uniform
// control flow, before `sum_taps` reads taps `first`.. `first + count`.
fn share_taps(local_index: u32, first: u32, count: u32) {
    if (count <= SHARED_TAPS) {
        for (var t = local_index; t < count; t = t + 64u) {
            shared_taps[t] = taps[first + t];
        }
    }
    workgroupBarrier();
}

// The sum of `count` taps from `first` over the buffer read, taps outside
// the footprint reading 0 (the taps from workgroup memory, as `share_taps`
// left them, where there is room).
fn sum_taps(pixel: vec2<i32>, first: u32, count: u32) -> f32 {
    var sum = 0.0;
    if (count <= SHARED_TAPS) {
        for (var t = 0u; t < count; t = t + 1u) {
            let tap = shared_taps[t];
            sum = sum + tap.z * opacity_at(pixel + vec2<i32>(tap.xy));
        }
        return sum;
    }
    for (var t = first; t < first + count; t = t + 1u) {
        let tap = taps[t];
        sum = sum + tap.z * opacity_at(pixel + vec2<i32>(tap.xy));
    }
    return sum;
}

// A step's kernel as one uniform block (`render::uniforms::kernel_blocks`),
// bound at the kernel's offset for each dispatch of the entry points that
// read it (`render::passes`): on lavapipe a uniform load at an index the
// whole dispatch shares is one scalar load, where a storage or workgroup
// load is a loop over the lanes. Kernels with more taps than a block holds
// take `taps` and the general entry points.
struct KernelBlock {
    // Column taps, row taps (after them in `taps`).
    counts: vec4<u32>,
    taps: array<vec4<f32>, 1023>,
}

@group(2) @binding(1) var<uniform> kernel: KernelBlock;

// `sum_taps` with the block's column taps.
fn sum_block_taps(pixel: vec2<i32>) -> f32 {
    var sum = 0.0;
    for (var t = 0u; t < kernel.counts.x; t = t + 1u) {
        let tap = kernel.taps[t];
        sum = sum + tap.z * opacity_near(pixel + vec2<i32>(tap.xy));
    }
    return sum;
}

// The row pass of step `step`'s blur at `pixel` (none: 0 taps). In
// perspective its row taps' w may magnify the read about the canvas's
// centre (`Kernel::magnify`; `blur_rows` in src/reference/mod.rs).
fn blur_rows(pixel: vec2<i32>, step: u32) -> f32 {
    let range = kernel_ranges[step];
    if (!perspective() || range.w == 0u || taps[range.z].w == 1.0) {
        return sum_taps(pixel, range.z, range.w);
    }
    let m = taps[range.z].w;
    let centre = frame.canvas.xy * 0.5;
    let q = centre + (vec2<f32>(pixel) + vec2<f32>(0.5) - centre) * m - vec2<f32>(0.5);
    let base = floor(q);
    let f = q - base;
    let b = vec2<i32>(base);
    let half = i32(range.w / 2u);
    var sum = 0.0;
    for (var j = 0u; j < range.w; j = j + 1u) {
        let x = b.x + i32(j) - half;
        let top = opacity_at(vec2<i32>(x, b.y)) * (1.0 - f.x) + opacity_at(vec2<i32>(x + 1, b.y)) * f.x;
        let bottom = opacity_at(vec2<i32>(x, b.y + 1)) * (1.0 - f.x) + opacity_at(vec2<i32>(x + 1, b.y + 1)) * f.x;
        sum = sum + taps[range.z + j].z * (top * (1.0 - f.y) + bottom * f.y);
    }
    return sum;
}

fn blur_occlusion(pixel: vec2<i32>, step: u32) -> f32 {
    let range = kernel_ranges[step];
    return sum_taps(pixel, range.x, range.y);
}

// Into the buffer written: a step's opacity (eq. 14) or its row pass.
fn store_opacity(pixel: vec2<i32>, value: f32) {
    textureStore(opacity_out, pixel + vec2<i32>(OPACITY_APRON), vec4<f32>(value, 0.0, 0.0, 0.0));
}
