// Slice passes over the footprint, front to back.
//
// fs_slice (slicing, phong): all slices in one pass; the colour target
// blends front to back (src × (1 − dst.a) + dst).
// fs_occlusion (mdos, dos): one pass per slice, reading the previous
// opacity buffer and writing the next one (group 1, storage).
// Inputs: VertexOut from vs_footprint (slice = instance index).

@fragment
fn fs_slice(in: VertexOut) -> @location(0) vec4<f32> {
    let s = slice_sample(in.position.xy, in.slice);
    return vec4<f32>(s.rgb * s.a, s.a);
}

@fragment
fn fs_occlusion(in: VertexOut) -> @location(0) vec4<f32> {
    let pixel = vec2<i32>(floor(in.position.xy));
    let blurred = blur_occlusion(pixel, in.slice);
    let s = slice_sample(in.position.xy, in.slice);
    store_occlusion(pixel, in.slice, blurred + s.a); // eq. 14
    let lambda = 1.0 / (1.0 + blurred); // eq. 13
    return vec4<f32>(s.rgb * lambda * s.a, s.a);
}
