// The elliptical blur of the opacity buffer (G_ε ∗ O, eq. 13–14).
//
// Bindings: @group(0) @binding(3) taps (x, y: integer pixel offset; z:
// weight), @binding(4) kernel_ranges (per slice: first tap, tap count),
// @group(1) @binding(0) occlusion_prev (r32float, the previous slice's O).
// Mirrors `blur` in `src/reference/mod.rs`.

@group(0) @binding(3) var<storage, read> taps: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> kernel_ranges: array<vec2<u32>>;
@group(1) @binding(0) var occlusion_prev: texture_2d<f32>;

fn blur_occlusion(pixel: vec2<i32>, slice: u32) -> f32 {
    let range = kernel_ranges[slice];
    let size = vec2<i32>(frame.viewport.xy);
    var sum = 0.0;
    for (var t = range.x; t < range.x + range.y; t = t + 1u) {
        let tap = taps[t];
        let q = pixel + vec2<i32>(tap.xy);
        if (all(q >= vec2<i32>(0)) && all(q < size)) {
            sum = sum + tap.z * textureLoad(occlusion_prev, q, 0).x;
        }
    }
    return sum;
}
