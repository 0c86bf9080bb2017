// Slice passes over the footprint, front to back.
//
// fs_slice (slicing, phong): all slices in one pass; the colour target
// blends front to back (src × (1 − dst.a) + dst).
// fs_occlusion (mdos, dos): one pass per slice, reading the previous
// opacity buffer (group 1) and writing the next one at location 1.
// Inputs: VertexOut from vs_footprint (slice = instance index).

@fragment
fn fs_slice(in: VertexOut) -> @location(0) vec4<f32> {
    let s = slice_sample(in.position.xy, in.slice);
    return vec4<f32>(s.rgb * s.a, s.a);
}

struct OcclusionOut {
    @location(0) colour: vec4<f32>,
    @location(1) occlusion: f32,
}

@fragment
fn fs_occlusion(in: VertexOut) -> OcclusionOut {
    let blurred = blur_occlusion(vec2<i32>(floor(in.position.xy)), in.slice);
    let s = slice_sample(in.position.xy, in.slice);
    let lambda = 1.0 / (1.0 + blurred); // eq. 13
    return OcclusionOut(vec4<f32>(s.rgb * lambda * s.a, s.a), blurred + s.a); // eq. 14
}
