// The slice pass over the footprint, front to back (slicing, phong): all
// slices in one render pass, one instance each; the colour target blends
// front to back (src × (1 − dst.a) + dst), in instance order.
// Inputs: VertexOut from vs_footprint (slice = instance index).

@fragment
fn fs_slice(in: VertexOut) -> @location(0) vec4<f32> {
    // Nothing to blend where the sample's brick cannot show (`may_show`):
    // a fragment discarded, not a zero blended, as a software rasteriser
    // ends a block's shader once every lane of it is discarded.
    if (!may_show(slice_index(in.position.xy, in.slice))) {
        discard;
    }
    let s = slice_sample(in.position.xy, in.slice);
    return vec4<f32>(s.rgb * s.a, s.a);
}
