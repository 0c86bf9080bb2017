// The blur of the opacity buffer between slices (G ∗ O, eq. 13–14).
//
// Bindings: @group(0) @binding(3) taps (x, y: integer pixel offset; z:
// weight; w: a row tap's magnification, 1 for none), @binding(4) kernel_ranges (per step of the traversal: first tap, tap
// count, first row tap, row tap count), @group(1) @binding(0) occlusion:
// three canvas-sized buffers one after the other (row-major, pixels) — step
// j reads buffer j % 2 and writes the other; buffer 2 holds the row pass of a
// separable blur (`cs_blur_rows`), which the slice's taps then read
// instead. Storage, not render targets: one colour target per pass, as in
// plain slicing. Mirrors `Blur` and `blur_row` in `src/reference/mod.rs`.

@group(0) @binding(3) var<storage, read> taps: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> kernel_ranges: array<vec4<u32>>;
@group(1) @binding(0) var<storage, read_write> occlusion: array<f32>;

const ROWS_BUFFER: u32 = 2u;

fn occlusion_index(pixel: vec2<i32>, buffer: u32) -> u32 {
    let size = vec2<u32>(frame.canvas.xy);
    return buffer * size.x * size.y + u32(pixel.y) * size.x + u32(pixel.x);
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

// The sum of `count` taps from `first` over `buffer`, taps outside the
// canvas reading 0 (the taps from workgroup memory, as `share_taps` left
// them, where there is room).
fn sum_taps(pixel: vec2<i32>, first: u32, count: u32, buffer: u32) -> f32 {
    let size = vec2<i32>(frame.canvas.xy);
    var sum = 0.0;
    if (count <= SHARED_TAPS) {
        for (var t = 0u; t < count; t = t + 1u) {
            let tap = shared_taps[t];
            let q = pixel + vec2<i32>(tap.xy);
            if (all(q >= vec2<i32>(0)) && all(q < size)) {
                sum = sum + tap.z * occlusion[occlusion_index(q, buffer)];
            }
        }
        return sum;
    }
    for (var t = first; t < first + count; t = t + 1u) {
        let tap = taps[t];
        let q = pixel + vec2<i32>(tap.xy);
        if (all(q >= vec2<i32>(0)) && all(q < size)) {
            sum = sum + tap.z * occlusion[occlusion_index(q, buffer)];
        }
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

// `sum_taps` with the block's column taps, straight from `buffer`.
fn sum_block_taps(pixel: vec2<i32>, buffer: u32) -> f32 {
    var sum = 0.0;
    for (var t = 0u; t < kernel.counts.x; t = t + 1u) {
        let tap = kernel.taps[t];
        sum = sum + tap.z * occlusion_or_zero(pixel + vec2<i32>(tap.xy), buffer);
    }
    return sum;
}

fn occlusion_or_zero(q: vec2<i32>, buffer: u32) -> f32 {
    let size = vec2<i32>(frame.canvas.xy);
    if (all(q >= vec2<i32>(0)) && all(q < size)) {
        return occlusion[occlusion_index(q, buffer)];
    }
    return 0.0;
}

// The row pass of step `step`'s blur at `pixel` (none: 0 taps). In
// perspective its row taps' w may magnify the read about the canvas's
// centre (`Kernel::magnify`; `blur_rows` in src/reference/mod.rs).
fn blur_rows(pixel: vec2<i32>, step: u32) -> f32 {
    let range = kernel_ranges[step];
    let buffer = step % 2u;
    if (!perspective() || range.w == 0u || taps[range.z].w == 1.0) {
        return sum_taps(pixel, range.z, range.w, buffer);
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
        let top = occlusion_or_zero(vec2<i32>(x, b.y), buffer) * (1.0 - f.x)
            + occlusion_or_zero(vec2<i32>(x + 1, b.y), buffer) * f.x;
        let bottom = occlusion_or_zero(vec2<i32>(x, b.y + 1), buffer) * (1.0 - f.x)
            + occlusion_or_zero(vec2<i32>(x + 1, b.y + 1), buffer) * f.x;
        sum = sum + taps[range.z + j].z * (top * (1.0 - f.y) + bottom * f.y);
    }
    return sum;
}

// The buffer a step's taps read: the row pass's, if it has one.
fn blurred_buffer(step: u32, has_rows: bool) -> u32 {
    return select(step % 2u, ROWS_BUFFER, has_rows);
}

fn blur_occlusion(pixel: vec2<i32>, step: u32) -> f32 {
    let range = kernel_ranges[step];
    return sum_taps(pixel, range.x, range.y, blurred_buffer(step, range.w > 0u));
}

fn store_occlusion(pixel: vec2<i32>, step: u32, value: f32) {
    occlusion[occlusion_index(pixel, (step + 1u) % 2u)] = value;
}

fn store_rows(pixel: vec2<i32>, value: f32) {
    occlusion[occlusion_index(pixel, ROWS_BUFFER)] = value;
}
