// The slice pass over the footprint, front to back (slicing, phong): all
// slices in one render pass, one instance each; the colour target blends
// front to back (src × (1 − dst.a) + dst), in instance order.
// Inputs: VertexOut from vs_footprint (slice = instance index).

@fragment
fn fs_slice(in: VertexOut) -> @location(0) vec4<f32> {
    let s = slice_sample(in.position.xy, in.slice);
    return vec4<f32>(s.rgb * s.a, s.a);
}
