// The elliptical blur of the opacity buffer (G_ε ∗ O, eq. 13–14).
//
// Bindings: @group(0) @binding(3) taps (x, y: integer pixel offset; z:
// weight), @binding(4) kernel_ranges (per slice: first tap, tap count),
// @group(1) @binding(0) occlusion: two viewport-sized opacity buffers one
// after the other (row-major, pixels); slice i reads buffer i % 2 and writes
// the other. Storage, not render targets: one colour target per pass, as in
// plain slicing. Mirrors `blur` in `src/reference/mod.rs`.

@group(0) @binding(3) var<storage, read> taps: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> kernel_ranges: array<vec2<u32>>;
@group(1) @binding(0) var<storage, read_write> occlusion: array<f32>;

fn occlusion_index(pixel: vec2<i32>, buffer: u32) -> u32 {
    let size = vec2<u32>(frame.viewport.xy);
    return buffer * size.x * size.y + u32(pixel.y) * size.x + u32(pixel.x);
}

fn blur_occlusion(pixel: vec2<i32>, slice: u32) -> f32 {
    let range = kernel_ranges[slice];
    let size = vec2<i32>(frame.viewport.xy);
    let buffer = slice % 2u;
    var sum = 0.0;
    for (var t = range.x; t < range.x + range.y; t = t + 1u) {
        let tap = taps[t];
        let q = pixel + vec2<i32>(tap.xy);
        if (all(q >= vec2<i32>(0)) && all(q < size)) {
            sum = sum + tap.z * occlusion[occlusion_index(q, buffer)];
        }
    }
    return sum;
}

fn store_occlusion(pixel: vec2<i32>, slice: u32, value: f32) {
    occlusion[occlusion_index(pixel, (slice + 1u) % 2u)] = value;
}
