// Single-pass ray casting and maximum intensity projection over the
// footprint: one fragment walks its ray through the same sample points
// as the slice passes. Output: premultiplied RGBA (no blending).
// Mirrors `raycast` and `mip` in `src/reference/sampler.rs`.

// Later samples could add at most half an 8-bit level.
const EARLY_TERMINATION_ALPHA: f32 = 1.0 - 0.5 / 255.0;

@fragment
fn fs_raycast(in: VertexOut) -> @location(0) vec4<f32> {
    var acc = vec4<f32>(0.0);
    let count = u32(frame.slices.z);
    for (var i = 0u; i < count; i = i + 1u) {
        // Only where the sample's brick may show (`may_show`).
        if (may_show(slice_index(in.position.xy, i))) {
            let s = slice_sample(in.position.xy, i);
            acc = under(acc, vec4<f32>(s.rgb * s.a, s.a));
        }
        if (acc.a >= EARLY_TERMINATION_ALPHA) {
            break;
        }
    }
    return acc;
}

@fragment
fn fs_mip(in: VertexOut) -> @location(0) vec4<f32> {
    var best = -3.4e38;
    var hit = false;
    let count = u32(frame.slices.z);
    for (var i = 0u; i < count; i = i + 1u) {
        let idx = index_point(view_point(in.position.xy, slice_depth(i)));
        if (inside_volume(idx) && !clipped(idx)) {
            best = max(best, physical_value(idx));
            hit = true;
        }
    }
    if (!hit) {
        return vec4<f32>(0.0);
    }
    let c = classify(best);
    return vec4<f32>(c.rgb * c.a, c.a);
}
