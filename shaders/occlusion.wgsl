// The occlusion passes (mdos, dos) as compute dispatches, one per slice,
// all in one compute pass: a software rasteriser (lavapipe) pays several
// milliseconds per render pass, a dispatch costs next to nothing, and the
// colour is composited here, so no blending is needed.
//
// Per pixel of the footprint, slice by slice (eq. 13–14):
//   blurred = G_ε ∗ O_{i−1};  O_i = blurred + α_i;
//   colour += (1 − A) · c_i · α_i / (1 + blurred);  A += (1 − A) · α_i.
//
// Bindings: @group(1) @binding(1) accum (premultiplied RGBA per pixel,
// row-major over the viewport), @group(2) @binding(0) pass_info (x: the
// slice, by dynamic offset). Uses blur_occlusion / store_occlusion
// (common/occlusion.wgsl) and slice_sample (common/volume.wgsl).

@group(1) @binding(1) var<storage, read_write> accum: array<vec4<f32>>;
@group(2) @binding(0) var<uniform> pass_info: vec4<u32>;

@compute @workgroup_size(8, 8, 1)
fn cs_occlusion(@builtin(global_invocation_id) id: vec3<u32>) {
    let pixel = vec2<i32>(id.xy) + vec2<i32>(frame.footprint.xy);
    if (any(vec2<f32>(pixel) >= frame.footprint.zw)) {
        return;
    }
    let slice = pass_info.x;
    let blurred = blur_occlusion(pixel, slice);
    let s = slice_sample(vec2<f32>(pixel) + vec2<f32>(0.5), slice);
    store_occlusion(pixel, slice, blurred + s.a); // eq. 14
    let lambda = 1.0 / (1.0 + blurred); // eq. 13
    let i = u32(pixel.y) * u32(frame.viewport.x) + u32(pixel.x);
    accum[i] = under(accum[i], vec4<f32>(s.rgb * lambda * s.a, s.a));
}
